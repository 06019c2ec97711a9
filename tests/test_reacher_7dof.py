"""Tests for TDM's 7-DoF Reacher (Gym's striker/pusher arm; the tip to reachable targets).

MuJoCo is imported by the task module first, after it chose the headless rendering backend.
"""

from __future__ import annotations

import goalbench.envs  # noqa: F401
import gymnasium as gym
import numpy as np
import pytest
from goalbench.benchmark.reacher_7dof import Reacher7DofProtocol
from goalbench.envs.reacher_7dof import GOAL_HIGH, GOAL_LOW, SUCCESS_DISTANCE, Reacher7DofEnv, tip_position
from helpers import assert_each_refused, assert_renders_rgb_array
from policies import PolicyMethod, ReacherJacobianPolicy
from rendering import requires_gl

TASK = "goalbench/Reacher7Dof-v1"
SMOKE = "goalbench/Reacher7Dof-smoke-v1"


def _task(task_id: str = TASK) -> Reacher7DofEnv:
    return gym.make(task_id).unwrapped


def random_torques(seed: int):
    """Uniform torques over the whole action range [−2, 2]^7."""
    rng = np.random.default_rng(seed)
    return lambda observation: rng.uniform(-2.0, 2.0, 7)


def test_model_is_gyms_pusher_arm_without_puck_and_target():
    task = _task()
    gym_arm = gym.make("Pusher-v5").unwrapped.model
    assert task.model.nq == 7 and task.model.nu == 7 and task.model.nmocap == 1
    np.testing.assert_array_equal(task.model.jnt_range, gym_arm.jnt_range[:7])
    np.testing.assert_array_equal(task.model.dof_damping, gym_arm.dof_damping[:7])
    np.testing.assert_array_equal(task.model.actuator_ctrlrange, gym_arm.actuator_ctrlrange)
    links = [task.model.body(index).name for index in range(1, task.model.nbody) if task.model.body_mocapid[index] < 0]
    assert len(links) == 10 and links[-1] == "tips_arm"
    for link in links:  # the arm's bodies, unchanged
        assert task.model.body(link).mass == gym_arm.body(link).mass
    assert task.model.opt.timestep == 0.01 and not task.model.opt.gravity.any()
    task.reset(seed=0)
    time = task.data.time
    task.step(np.zeros(7))
    assert task.data.time - time == pytest.approx(0.05)  # frame skip 5


@pytest.mark.parametrize("task_id,horizon", [(TASK, 100), (SMOKE, 25)])
def test_spaces_observation_and_truncation_at_the_horizon(task_id, horizon):
    env = gym.make(task_id)
    task = env.unwrapped
    assert env.spec.max_episode_steps == horizon
    assert {k: s.shape for k, s in env.observation_space.spaces.items()} == {
        "observation": (17,),
        "achieved_goal": (3,),
        "desired_goal": (3,),
    }
    np.testing.assert_array_equal(env.action_space.high, np.full(7, 2.0))
    observation, _ = task.reset(seed=1)
    np.testing.assert_allclose(observation["achieved_goal"], [0.921, -0.6, 0.0], atol=1e-9)  # straight out
    assert np.abs(task.data.qvel).max() <= 0.005 and np.abs(task.data.qvel).max() > 0  # the authors' noise
    for step in range(horizon):
        observation, _, terminated, truncated, _ = task.step(np.zeros(7))
        assert not terminated and truncated == (step == horizon - 1)
    state = observation["observation"]
    np.testing.assert_array_equal(state[:7], task.data.qpos)
    np.testing.assert_array_equal(state[7:14], task.data.qvel)
    np.testing.assert_array_equal(state[14:], observation["achieved_goal"])
    assert [task.observation_names.index(name) for name in task.goal_names] == [
        14,
        15,
        16,
    ]  # goals are state dimensions


def test_sampled_goals_are_reachable_tip_positions_in_the_authors_box():
    task = _task()
    goals = task.sample_goals(400, np.random.default_rng(0))
    np.testing.assert_array_equal(goals, task.sample_goals(400, np.random.default_rng(0)))
    assert np.all(goals >= GOAL_LOW) and np.all(goals <= GOAL_HIGH)
    assert np.all(np.ptp(goals, axis=0) > 0.6 * (GOAL_HIGH - GOAL_LOW))  # spread over the box
    # Reachable: the scripted controller gets the tip to each (a box-uniform point is, a third of the time, not).
    reached = Reacher7DofProtocol(TASK).run_episodes(
        PolicyMethod(ReacherJacobianPolicy()),
        {"goals": goals[:10], "episode_seeds": np.arange(10)},
    )
    assert reached.metrics["success_final"] == 1.0
    assert task.sample_goals(0, np.random.default_rng(0)).shape == (0, 3)
    with pytest.raises(ValueError, match="non-negative integer"):
        task.sample_goals(-1, np.random.default_rng(0))


def test_reward_is_the_negative_euclidean_tip_distance_and_the_episode_ends_at_the_goal():
    task = _task()
    rng = np.random.default_rng(1)
    achieved, desired = task.sample_goals(50, rng), task.sample_goals(50, rng)
    np.testing.assert_allclose(task.compute_reward(achieved, desired, {}), -np.linalg.norm(achieved - desired, axis=1))
    near = desired + [SUCCESS_DISTANCE / 2, 0.0, 0.0]
    assert task.compute_terminated(near, desired, {}).all() and not task.compute_terminated(achieved, desired, {}).any()
    start = np.array([0.5, 0.3, 0.0, -1.0, 0.0, -0.5, 0.0])  # the tip inside the box
    task.reset(options={"start_state": start})
    tip = tip_position(task.model, task.data)
    task.reset(options={"start_state": start, "goal": tip})
    _, reward, terminated, _, info = task.step(np.zeros(7))
    assert terminated and info["is_success"] and reward == pytest.approx(0.0, abs=1e-3)


def test_reset_options_and_bad_input_are_refused_with_the_valid_range():
    task = _task()
    goal = task.sample_goals(1, np.random.default_rng(2))[0]
    start = np.concatenate([np.full(7, -0.3), np.full(7, 0.1)])
    observation, _ = task.reset(seed=0, options={"goal": goal, "start_state": start})
    np.testing.assert_array_equal(observation["desired_goal"], goal)
    np.testing.assert_array_equal(task.data.qpos, start[:7])
    np.testing.assert_array_equal(task.data.qvel, start[7:])
    np.testing.assert_array_equal(task.data.mocap_pos[0], goal)  # the marker shows the goal
    assert_each_refused(
        [
            ("'goal' must be a finite 3-D tip position", lambda: task.reset(options={"goal": goal[:2]})),
            ("outside the goal box \\[-0.75..0.75", lambda: task.reset(options={"goal": [0.0, 1.0, 0.0]})),
            ("7 finite joint angles .* or 14", lambda: task.reset(options={"start_state": np.zeros(6)})),
            ("leave the joint limits", lambda: task.reset(options={"start_state": np.full(7, 3.0)})),
            ("unknown reset option", lambda: task.reset(options={"target": goal})),
            ("shape \\(7,\\) \\(joint torque commands in \\[-2, 2\\]", lambda: task.step(np.zeros(3))),
            ("last axis of size 3", lambda: task.compute_reward(np.zeros(2), np.zeros(2), {})),
            ("width and height", lambda: Reacher7DofEnv(10, width=0)),
        ]
    )


@requires_gl
def test_rgb_array_rendering():
    assert_renders_rgb_array(TASK, width=64, height=48)


def test_protocol_cases_and_hashes():
    protocol = Reacher7DofProtocol(TASK)
    cases = protocol.cases()
    assert {name: array.shape for name, array in cases.items()} == {"goals": (50, 3), "episode_seeds": (50,)}
    protocol.verify()
    Reacher7DofProtocol(SMOKE).verify()
    with pytest.raises(ValueError, match="valid task ids"):
        Reacher7DofProtocol("goalbench/Box2D-v1")


def test_evaluator_separates_a_jacobian_controller_from_random_torques():
    """Measured on the 50 test goals: the Jacobian-transpose controller ends every episode at the goal (final tip
    distance 0.042 m, just under the 0.05 m at which an episode ends; success 1.0); uniform random torques end at
    0.67-0.72 m (success 0.02-0.04, seeds 0-2) and zero torques at 0.86 m. Asserted: the controller below 0.05 m
    and succeeding everywhere, random above 0.5 m, a margin of ten times the controller's distance."""
    protocol = Reacher7DofProtocol(TASK)
    result = protocol.evaluate(PolicyMethod(ReacherJacobianPolicy()))
    final = [
        np.linalg.norm(r["achieved_goal"][-1] - goal) for r, goal in zip(result.rollouts, protocol.cases()["goals"])
    ]
    np.testing.assert_allclose(result.artifacts["per_episode/final_distance"], final)  # scored on its pinned goals
    reached = result.metrics
    flailing = protocol.evaluate(PolicyMethod(random_torques(0))).metrics
    assert reached["final_distance"] < SUCCESS_DISTANCE and reached["success_final"] == 1.0
    assert flailing["final_distance"] > 0.5 and flailing["success_final"] < 0.1
    assert flailing["final_distance"] > 10 * reached["final_distance"]
