"""Tests for TDM's Pusher (a 3-joint planar arm and a puck; the thesis's two-stage shaped reward)."""

from __future__ import annotations

import goalbench.envs  # noqa: F401
import gymnasium as gym
import numpy as np
import pytest
from goalbench.benchmark.pusher_3dof import Pusher3DofProtocol
from goalbench.envs.pusher_3dof import (
    GOAL_HIGH,
    GOAL_LOW,
    PUCK_HIGH,
    PUCK_LOW,
    Pusher3DofEnv,
    shaped_reward,
)
from helpers import assert_each_refused, assert_renders_rgb_array
from policies import PolicyMethod, PusherScriptedPolicy, random_actions
from rendering import requires_gl

TASK = "goalbench/Pusher3Dof-v1"
SMOKE = "goalbench/Pusher3Dof-smoke-v1"


def _task(task_id: str = TASK) -> Pusher3DofEnv:
    return gym.make(task_id).unwrapped


@pytest.mark.parametrize("task_id,horizon", [(TASK, 50), (SMOKE, 20)])
def test_spaces_start_and_truncation_at_the_horizon(task_id, horizon):
    env = gym.make(task_id)
    task = env.unwrapped
    assert env.spec.max_episode_steps == horizon
    assert {k: s.shape for k, s in env.observation_space.spaces.items()} == {
        "observation": (10,),
        "achieved_goal": (4,),
        "desired_goal": (4,),
    }
    assert env.action_space.shape == (3,)
    observation, _ = task.reset(seed=3)
    state = observation["observation"]
    assert np.all(state[8:] >= PUCK_LOW) and np.all(state[8:] <= PUCK_HIGH)
    assert np.linalg.norm(state[6:8] - state[8:]) > 0.3  # the hand starts clear of the puck
    goal = observation["desired_goal"]
    np.testing.assert_array_equal(goal[:2], goal[2:])  # the hand goal is the puck goal
    for step in range(horizon):
        observation, _, terminated, truncated, _ = task.step(np.zeros(3))
        assert not terminated and truncated == (step == horizon - 1)
    np.testing.assert_array_equal(observation["observation"][6:], observation["achieved_goal"])
    assert [task.observation_names.index(name) for name in task.goal_names] == [
        6,
        7,
        8,
        9,
    ]  # goals are state dimensions


def test_only_the_fingertip_touches_the_puck():
    task = _task()
    puck = np.array([0.75, 0.0])
    # The arm stretched out along +x: its links pass over the puck, the fingertip (at 1.25 m) does not reach it.
    task.reset(options={"start_state": np.r_[0.0, 0.0, 0.0, puck, np.zeros(5)]})
    for _ in range(10):
        task.step(np.zeros(3))
    np.testing.assert_allclose(task.data.qpos[3:], puck, atol=1e-12)
    # Swept through a puck on its circle (radius 1.25 m), the fingertip pushes it.
    on_circle = 1.25 * np.array([np.cos(-0.3), np.sin(-0.3)])
    task.reset(options={"start_state": np.r_[-0.6, 0.0, 0.0, on_circle, np.zeros(5)]})
    for _ in range(20):
        task.step(np.array([1.0, 0.0, 0.0]))
    assert np.linalg.norm(task.data.qpos[3:] - on_circle) > 0.1


def test_two_stage_reward_and_termination():
    task = _task()
    goal = np.array([0.9, 0.3, 0.9, 0.3])
    far = np.array([0.2, 0.5, 0.7, -0.1])  # hand 0.86 from the puck: −‖hand − puck‖ only
    touching = np.array([0.625, -0.1, 0.7, -0.1])  # hand 0.075 from the puck: plus 2 − ‖puck − goal‖
    rewards = task.compute_reward(np.stack([far, touching]), goal, {})
    np.testing.assert_allclose(rewards, [-np.hypot(0.5, 0.6), -0.075 + 2.0 - np.hypot(0.2, 0.4)])
    np.testing.assert_allclose(shaped_reward(np.array([0.6, 0.0, 0.7, 0.0]), goal), -0.1 + 2 - np.hypot(0.2, 0.3))
    batch = task.sample_goals(60, np.random.default_rng(0)).reshape(3, 20, 4)
    assert task.compute_reward(batch, batch[::-1], {}).shape == (3, 20)
    # Ends when the puck is within 0.1 of its goal, whatever the hand.
    assert task.compute_terminated(np.array([0.2, 0.5, 0.85, 0.3]), goal, {})
    assert not task.compute_terminated(touching, goal, {})
    distances = task.goal_distance(touching, goal)
    assert distances["distance"] == pytest.approx(np.hypot(0.2, 0.4))
    assert set(distances) == {"distance", "hand", "goal_space"}


def test_goals_are_in_the_goal_box_and_bad_input_is_refused():
    task = _task()
    goals = task.sample_goals(500, np.random.default_rng(1))
    assert np.all(goals[:, 2:] >= GOAL_LOW) and np.all(goals[:, 2:] <= GOAL_HIGH)
    assert np.all(np.ptp(goals[:, 2:], axis=0) > 0.9 * (GOAL_HIGH - GOAL_LOW))
    goal, start = goals[0], np.array([0.7, 0.1])
    observation, _ = task.reset(seed=0, options={"goal": goal, "start_state": start})
    np.testing.assert_array_equal(observation["desired_goal"], goal)
    np.testing.assert_array_equal(observation["achieved_goal"][2:], start)
    np.testing.assert_array_equal(task.data.mocap_pos[0, :2], goal[2:])
    assert_each_refused(
        [
            ("'goal' must be a finite 4-D goal", lambda: task.reset(options={"goal": goal[:2]})),
            (
                "the puck goal .* outside the goal box \\[0.45..1.05",
                lambda: task.reset(options={"goal": [0.7, 0, 3, 0]}),
            ),
            ("the hand goal .* outside", lambda: task.reset(options={"goal": [-1.0, 0, 0.7, 0]})),
            ("2-D puck position or a 10-D", lambda: task.reset(options={"start_state": np.zeros(4)})),
            ("puck .* outside its start box", lambda: task.reset(options={"start_state": [0.0, 0.0]})),
            (
                "leave the joint limits",
                lambda: task.reset(options={"start_state": np.r_[3.0, 0, 0, 0.7, 0, np.zeros(5)]}),
            ),
            ("shape \\(3,\\) \\(joint torque commands in \\[-1, 1\\]", lambda: task.step(np.zeros(7))),
            ("last axis of size 4", lambda: task.compute_reward(np.zeros(3), np.zeros(3), {})),
        ]
    )


@requires_gl
def test_rgb_array_rendering():
    assert_renders_rgb_array(TASK, width=64, height=48)


def test_protocol_cases_and_hashes():
    protocol = Pusher3DofProtocol(TASK)
    cases = protocol.cases()
    assert {name: array.shape for name, array in cases.items()} == {
        "start_states": (50, 2),
        "goals": (50, 4),
        "episode_seeds": (50,),
    }
    protocol.verify()
    Pusher3DofProtocol(SMOKE).verify()


def test_evaluator_separates_a_scripted_pusher_from_random_actions():
    """Measured on the 50 test cases: the scripted approach-then-push controller ends with the puck 0.116 from its
    goal on average (success 0.82); uniform random actions leave it at 0.344-0.348 (success 0.06, the cases that start
    within 0.1 of the goal; seeds 0-2), as do zero actions (0.347). Asserted: scripted below 0.16 with success above
    0.7, random above 0.3 with success below 0.15, a gap of at least 0.15 m."""
    protocol = Pusher3DofProtocol(TASK)
    result, cases = protocol.evaluate(PolicyMethod(PusherScriptedPolicy())), protocol.cases()
    for rollout, start in zip(result.rollouts, cases["start_states"], strict=True):
        np.testing.assert_array_equal(rollout["achieved_goal"][0, 2:], start)  # the pinned puck start
    final = [np.linalg.norm(r["achieved_goal"][-1, 2:] - goal[2:]) for r, goal in zip(result.rollouts, cases["goals"])]
    np.testing.assert_allclose(result.artifacts["per_episode/final_distance"], final)  # and its pinned goal
    pushed = result.metrics
    flailing = protocol.evaluate(PolicyMethod(random_actions(3, 0))).metrics
    assert pushed["final_distance"] < 0.16 and pushed["success_final"] > 0.7
    assert flailing["final_distance"] > 0.3 and flailing["success_final"] < 0.15
    assert flailing["final_distance"] - pushed["final_distance"] > 0.15
