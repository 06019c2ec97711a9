"""Tests for TDM's locomotion tasks (Half-Cheetah goal velocity, Ant goal position, Ant goal position and velocity)
and their evaluators. MuJoCo is not imported here directly: the task module imports it first, after choosing the
headless rendering backend."""

from __future__ import annotations

from typing import Any

import goalbench.envs  # noqa: F401
import gymnasium as gym
import numpy as np
import pytest
from goalbench.benchmark.protocol import rollout_goal_reaching
from goalbench.benchmark.tdm_locomotion import (
    AntGoalPositionProtocol,
    AntGoalPositionVelocityProtocol,
    HalfCheetahGoalVelocityProtocol,
)
from goalbench.envs.tdm_locomotion import (
    POSITION_VELOCITY_SUCCESS_DISTANCE,
    AntGoalPositionEnv,
    AntGoalPositionVelocityEnv,
    HalfCheetahGoalVelocityEnv,
)
from helpers import assert_each_refused, assert_renders_rgb_array
from locomotion_policies import AntGaitAgent, CheetahGaitAgent
from policies import AgentMethod, PolicyMethod, random_actions
from rendering import requires_gl

CHEETAH = "goalbench/HalfCheetahGoalVelocity-v1"
POSITION = "goalbench/AntGoalPosition-v1"
POSITION_5 = "goalbench/AntGoalPositionMax5-v1"
POSITION_VELOCITY = "goalbench/AntGoalPositionVelocity-v1"
TASKS = {  # id -> (horizon, smoke horizon, observation size, goal size, action size)
    CHEETAH: (99, 30, 17, 1, 6),
    POSITION: (50, 15, 29, 2, 8),
    POSITION_5: (50, 15, 29, 2, 8),
    POSITION_VELOCITY: (50, 15, 31, 4, 8),
}


def _task(task_id: str) -> Any:
    """The task behind ``task_id`` (its attributes beyond ``gym.Env``'s are the tests' subject)."""
    return gym.make(task_id).unwrapped


# --- models, spaces, names ------------------------------------------------------------------------------


def test_models_are_gyms_half_cheetah_and_ant_with_gear_30():
    cheetah, gym_cheetah = _task(CHEETAH), _task("HalfCheetah-v5")
    np.testing.assert_array_equal(cheetah.model.actuator_gear, gym_cheetah.model.actuator_gear)
    np.testing.assert_array_equal(cheetah.model.body_mass, gym_cheetah.model.body_mass)
    observation, _ = cheetah.reset(seed=3)
    gym_cheetah.reset(seed=0)
    gym_cheetah.set_state(cheetah.data.qpos, cheetah.data.qvel)
    np.testing.assert_array_equal(observation["observation"], gym_cheetah._get_obs())  # Gym's 17-D observation
    assert observation["achieved_goal"][0] == observation["observation"][8]  # the authors' obs[8]
    ant, gym_ant = _task(POSITION), _task("Ant-v5")
    np.testing.assert_array_equal(ant.model.actuator_gear[:, 0], np.full(8, 30.0))
    np.testing.assert_array_equal(ant.model.body_mass, gym_ant.model.body_mass)
    for task in (cheetah, ant):
        time = task.data.time
        task.step(np.zeros(task.action_space.shape))
        assert task.data.time - time == pytest.approx(0.05)


@pytest.mark.parametrize("task_id", TASKS)
def test_spaces_horizons_and_named_goal_dimensions(task_id):
    horizon, smoke_horizon, observation_size, goal_size, action_size = TASKS[task_id]
    env = gym.make(task_id)
    task = _task(task_id)
    smoke = task_id.replace("-v1", "-smoke-v1")
    assert task.max_episode_steps == horizon and gym.spec(smoke).max_episode_steps == smoke_horizon
    assert {key: space.shape for key, space in task.observation_space.spaces.items()} == {
        "observation": (observation_size,),
        "achieved_goal": (goal_size,),
        "desired_goal": (goal_size,),
    }
    assert env.action_space.shape == (action_size,)
    assert len(task.observation_names) == observation_size and len(task.goal_names) == goal_size
    indices = task.observation_indices(task.goal_names)
    observation, _ = task.reset(seed=0)
    policy = random_actions(action_size, 0)
    for _ in range(5):  # the goal's dimensions are the named state dimensions, at every step
        np.testing.assert_array_equal(observation["observation"][indices], observation["achieved_goal"])
        observation, *_ = task.step(policy(observation))
    with pytest.raises(ValueError, match=r"unknown observation dimension name\(s\) \['speed'\]; valid names"):
        task.observation_indices(["speed"])


def test_goal_boxes_and_the_fig_d1_variant():
    rng = np.random.default_rng(0)
    for task_id, bound in ((CHEETAH, [6.0]), (POSITION, [6.0, 6.0]), (POSITION_5, [5.0, 5.0])):
        goals = _task(task_id).sample_goals(4000, rng)
        assert np.abs(goals).max(axis=0) == pytest.approx(bound, abs=0.02) and np.all(np.abs(goals) <= bound)
    goals = _task(POSITION_VELOCITY).sample_goals(4000, rng)
    assert np.abs(goals).max(axis=0) == pytest.approx([1.0, 1.0, 0.05, 0.05], rel=0.01)
    assert _task(CHEETAH).reset(seed=1)[0]["desired_goal"] != _task(CHEETAH).reset(seed=2)[0]["desired_goal"]


def test_distances_are_the_thesis_l1_norms_batched():
    rng = np.random.default_rng(1)
    for task_id in TASKS:
        task = _task(task_id)
        achieved, desired = task.sample_goals(200, rng), task.sample_goals(200, rng)
        rewards = task.compute_reward(achieved, desired, {})
        looped = np.array([task.compute_reward(a, g, {}) for a, g in zip(achieved, desired, strict=True)])
        np.testing.assert_array_equal(rewards, looped)
        difference = np.abs(achieved - desired)
        expected = difference.sum(axis=1)
        if task_id == POSITION_VELOCITY:  # velocity weighted 0.9, position 0.1
            expected = 0.1 * difference[:, :2].sum(axis=1) + 0.9 * difference[:, 2:].sum(axis=1)
        np.testing.assert_allclose(-rewards, expected, rtol=1e-12)
        np.testing.assert_array_equal(task.compute_terminated(achieved, desired, {}), expected < task.success_distance)
        np.testing.assert_array_equal(
            task.compute_reward(achieved.reshape(2, 100, -1), desired.reshape(2, 100, -1), {}), rewards.reshape(2, 100)
        )


def test_ant_velocity_is_the_torso_displacement_per_step():
    task = _task(POSITION_VELOCITY)
    observation, _ = task.reset(seed=0)
    np.testing.assert_array_equal(observation["achieved_goal"][2:], [0.0, 0.0])  # none before the first step
    before = task.data.qpos[:2].copy()
    observation, *_ = task.step(np.full(8, 0.5))
    np.testing.assert_allclose(observation["achieved_goal"][2:], task.data.qpos[:2] - before, atol=1e-15)
    np.testing.assert_array_equal(observation["observation"][-2:], observation["achieved_goal"][2:])


@pytest.mark.parametrize("task_id", [CHEETAH, POSITION])
def test_an_episode_ends_when_the_goal_is_reached(task_id):
    task = _task(task_id)
    start = np.concatenate([task.data.qpos, np.zeros(task.model.nv)]) if task_id == CHEETAH else None
    options = {"start_state": start} if start is not None else {}
    task.reset(seed=0, options={**options, "goal": np.zeros_like(task.goal_low)})  # draws as the reset below
    reached_after_one_step = task.step(np.zeros(task.action_space.shape))[0]["achieved_goal"]
    task.reset(seed=0, options={**options, "goal": reached_after_one_step})
    _, reward, terminated, truncated, info = task.step(np.zeros(task.action_space.shape))
    assert terminated and info["is_success"] and not truncated and reward == pytest.approx(0.0, abs=1e-12)
    far = task.goal_high.copy()
    task.reset(seed=0, options={**options, "goal": far})
    flags = [task.step(np.zeros(task.action_space.shape))[2:4] for _ in range(task.max_episode_steps)]
    assert flags == [(False, False)] * (task.max_episode_steps - 1) + [(False, True)]  # the horizon, no other end


def test_bad_input_is_refused_with_what_is_valid():
    cheetah, ant, both = _task(CHEETAH), _task(POSITION), _task(POSITION_VELOCITY)
    assert_each_refused(
        [
            ("'goal' must be a finite 1-D forward velocity", lambda: cheetah.reset(options={"goal": [1.0, 2.0]})),
            (r"outside the task's goal box \[-6\.\.6\]", lambda: cheetah.reset(options={"goal": [7.0]})),
            (r"finite array of shape \(6,\)", lambda: cheetah.step(np.zeros(8))),
            ("9-D qpos .* or a 18-D qpos \\+ qvel", lambda: cheetah.reset(options={"start_state": np.zeros(4)})),
            ("last axis of size 1", lambda: cheetah.compute_reward(np.zeros((3, 2)), np.zeros((3, 2)), {})),
            ("'goal' must be a finite 2-D torso XY", lambda: ant.reset(options={"goal": [1.0, 2.0, 3.0]})),
            (r"outside the task's goal box \[-6\.\.6, -6\.\.6\]", lambda: ant.reset(options={"goal": [0.0, -6.5]})),
            (r"goal box \[-1\.\.1, -1\.\.1, -0\.05\.\.0\.05", lambda: both.reset(options={"goal": [0, 0, 0.1, 0]})),
            (r"finite array of shape \(8,\)", lambda: ant.step(np.zeros(6))),
            ("unit quaternion", lambda: ant.reset(options={"start_state": np.zeros(15)})),
            ("unknown reset option.*valid options", lambda: ant.reset(options={"target": [0.0, 0.0]})),
            ("max_target_distance must be a positive", lambda: AntGoalPositionEnv(50, max_target_distance=0.0)),
            ("width and height", lambda: HalfCheetahGoalVelocityEnv(10, width=0)),
            ("width and height", lambda: AntGoalPositionVelocityEnv(10, height=-1)),
            ("non-negative integer", lambda: ant.sample_goals(-1, np.random.default_rng(0))),
        ]
    )


@requires_gl
@pytest.mark.parametrize("task_id", [CHEETAH, POSITION])
def test_rgb_array_rendering(task_id):
    assert_renders_rgb_array(task_id, width=64, height=48)


# --- evaluators -----------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "protocol_class,task_id",
    [
        (HalfCheetahGoalVelocityProtocol, CHEETAH),
        (AntGoalPositionProtocol, POSITION),
        (AntGoalPositionProtocol, POSITION_5),
        (AntGoalPositionVelocityProtocol, POSITION_VELOCITY),
    ],
)
def test_protocol_cases_are_fixed_and_hashed(protocol_class, task_id):
    protocol, smoke = protocol_class(task_id), protocol_class(task_id.replace("-v1", "-smoke-v1"))
    protocol.verify()
    smoke.verify()
    cases = protocol.cases()
    goal_size = TASKS[task_id][3]
    assert {name: array.shape for name, array in cases.items()} == {"goals": (50, goal_size), "episode_seeds": (50,)}
    task = _task(task_id)
    assert np.all(cases["goals"] >= task.goal_low) and np.all(cases["goals"] <= task.goal_high)
    assert protocol.content_hash() != smoke.content_hash()
    with pytest.raises(ValueError, match="valid task ids"):
        protocol_class("goalbench/Box2D-v1")


def test_the_fig_d1_variant_has_its_own_goals():
    full, fig_d1 = (
        AntGoalPositionProtocol(POSITION).cases()["goals"],
        AntGoalPositionProtocol(POSITION_5).cases()["goals"],
    )
    assert np.abs(fig_d1).max() <= 5.0 < np.abs(full).max() and not np.array_equal(full, fig_d1)


def test_cheetah_evaluator_separates_a_gait_from_random_actions():
    """On the protocol's 50 goals v* ~ U[−6, 6] (full horizon 99), measured: the feedback gait (``CheetahGaitAgent``)
    success 0.68, final |v − v*| 1.27; random actions success 0.24, 2.56; zero torques 0.06, 2.72. The gait reaches
    every goal up to |v*| = 2.58 m/s and some up to 4.59, none beyond: a coarse gait, so the margins come from the
    goals it reaches; random actions reach none beyond 2.1 m/s. Seen to fail with the cheetah's vertical velocity as
    the achieved goal (gait 0.48 vs random 0.32) and with the termination at the goal removed."""
    protocol = HalfCheetahGoalVelocityProtocol(CHEETAH)
    gait = protocol.evaluate(AgentMethod(CheetahGaitAgent)).metrics
    random = protocol.evaluate(PolicyMethod(random_actions(6, 0))).metrics
    assert gait["success_any"] > random["success_any"] + 0.25
    assert gait["final_distance"] < random["final_distance"] - 0.9
    assert set(gait) == {"final_distance", "min_distance", "success_final", "success_any", "return"}


@pytest.mark.parametrize("task_id", [POSITION, POSITION_5])
def test_ant_position_evaluator_separates_a_gait_from_random_actions(task_id):
    """Gear 30 makes the ant slow: the scripted gait (``AntGaitAgent``, turned toward the target at the start) walks
    about 1 m in the 50 steps, so targets up to 6 m away are not reached by either policy and the margin is in the
    final ℓ1 distance. Measured on the protocol's 50 goals: gait 5.75, random actions 6.74 (6 m box); gait 4.13,
    random 5.11 (Fig D.1's 5 m box); the gait ends closer than random actions on 50 and 48 of the 50 goals."""
    protocol = AntGoalPositionProtocol(task_id)
    gait = protocol.evaluate(AgentMethod(AntGaitAgent))
    random = protocol.evaluate(PolicyMethod(random_actions(8, 0)))
    assert gait.metrics["final_distance"] < random.metrics["final_distance"] - 0.7
    closer = gait.artifacts["per_episode/final_distance"] < random.artifacts["per_episode/final_distance"]
    assert closer.mean() > 0.9


def test_ant_position_velocity_evaluator_scores_a_placed_ant_against_random_actions():
    """No scripted gait holds a velocity to within the task's 0.005 (the position part of ``AntGaitAgent`` gets the
    weighted distance only from 0.147 to 0.141), so this is an evaluator-level check with states set in the
    simulator: each episode starts one step before the goal, the torso in the air (Gym's 0.75 m start height) and
    moving at the goal velocity, so with zero torques it is at the goal's position and velocity after one step and
    the episode ends there. Measured on the protocol's 50 goals: placed, final weighted distance < 1e-4, success 1;
    random actions from the task's start, 0.147, success 0. Seen to fail with the termination at the goal removed."""
    protocol = AntGoalPositionVelocityProtocol(POSITION_VELOCITY)
    cases = protocol.cases()
    env = gym.make(POSITION_VELOCITY)
    task: Any = env.unwrapped
    starts = []
    for goal in cases["goals"]:
        qpos, qvel = task.model.qpos0.copy(), np.zeros(task.model.nv)
        qpos[:2], qvel[:2] = goal[:2] - goal[2:], goal[2:] / task.model.opt.timestep / 5
        starts.append(np.concatenate([qpos, qvel]))
    placed = rollout_goal_reaching(
        env,
        PolicyMethod(lambda observation: np.zeros(8)).agent(),
        goals=cases["goals"],
        start_states=np.array(starts),
        episode_seeds=cases["episode_seeds"],
        horizon=protocol.horizon,
        success_threshold=POSITION_VELOCITY_SUCCESS_DISTANCE,
        normalise=False,
    )
    random = protocol.evaluate(PolicyMethod(random_actions(8, 0))).metrics
    assert placed.metrics["final_distance"] < 1e-3 and placed.metrics["success_final"] == 1.0
    assert all(len(rollout["action"]) == 1 for rollout in placed.rollouts)  # ended when reached
    assert random["final_distance"] > 0.1 and random["success_any"] == 0.0
    assert {"position_distance", "velocity_distance"} <= set(random)
