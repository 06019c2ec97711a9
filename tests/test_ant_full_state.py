"""Tests for the Ant, full-state goal task (ODAC; Gym's Ant with gear 120, no contact forces, no termination).

MuJoCo is not imported here directly: the task module must import it first, after choosing the headless
rendering backend.
"""

from __future__ import annotations

import goalbench.envs  # noqa: F401
import gymnasium as gym
import numpy as np
import pytest
from goalbench.benchmark.ant_full_state import AntFullStateProtocol, probe_discount
from goalbench.benchmark.protocol import rollout_goal_reaching
from goalbench.envs.ant_full_state import (
    GOAL_OFFSET,
    GOAL_REGION_HALF_EXTENT,
    SUCCESS_DISTANCE,
    AntFullStateEnv,
    settle,
    torso_up,
)
from helpers import assert_each_refused, assert_renders_rgb_array, observation_rows
from policies import PolicyMethod, random_actions
from rendering import requires_gl

TASK = "goalbench/AntFullState-v1"
SMOKE = "goalbench/AntFullState-smoke-v1"
UPSIDE_DOWN = np.array([0.0, 0.0, 0.6, 0.0, 1.0, 0.0, 0.0] + [0.0, 0.6, 0.0, -0.6, 0.0, -0.6, 0.0, 0.6])


def _task(task_id: str = TASK, **kwargs) -> AntFullStateEnv:
    return gym.make(task_id, **kwargs).unwrapped


def _at_rest_after(task: AntFullStateEnv, pose: np.ndarray, steps: int) -> float:
    """Largest change of the pose over ``steps`` zero-torque steps started at rest in ``pose``."""
    task.reset(options={"start_state": pose})
    for _ in range(steps):
        task.step(np.zeros(8))
    return float(np.abs(task.data.qpos - pose).max())


# --- model and spaces ----------------------------------------------------------------------------------


def test_model_is_gyms_ant_with_gear_120_and_the_authors_physics():
    task = _task()
    model = task.model
    np.testing.assert_array_equal(model.actuator_gear[:, 0], np.full(8, 120.0))
    assert model.opt.integrator == 1 and model.opt.timestep == 0.01  # 1: mjINT_RK4
    gym_ant = gym.make("Ant-v5").unwrapped.model  # the same body: only the gear differs
    np.testing.assert_array_equal(gym_ant.actuator_gear[:, 0], np.full(8, 150.0))
    np.testing.assert_array_equal(model.body_mass, gym_ant.body_mass)
    np.testing.assert_array_equal(model.jnt_range, gym_ant.jnt_range)
    task.reset(seed=0)
    time = task.data.time
    task.step(np.zeros(8))
    assert task.data.time - time == pytest.approx(0.05)  # frame skip 5


@pytest.mark.parametrize("task_id,horizon", [(TASK, 100), (SMOKE, 25)])
def test_spaces_observation_and_truncation_only_at_the_horizon(task_id, horizon):
    env = gym.make(task_id)
    task = env.unwrapped
    assert env.spec.max_episode_steps == horizon and task.max_episode_steps == horizon
    assert {k: s.shape for k, s in env.observation_space.spaces.items()} == {
        "observation": (23,),
        "achieved_goal": (15,),
        "desired_goal": (15,),
    }
    assert env.action_space.shape == (8,)
    observation, _ = task.reset(seed=1)
    flags = []
    for _ in range(horizon):
        observation, _, terminated, truncated, _ = task.step(task.action_space.sample())
        flags.append((terminated, truncated))
    assert flags == [(False, False)] * (horizon - 1) + [(False, True)]
    # 23-D: qpos and the joint velocities; no torso velocities and no contact forces (cfrc_ext).
    data = task.data
    np.testing.assert_array_equal(observation["observation"], np.concatenate([data.qpos, data.qvel[6:]]))
    np.testing.assert_array_equal(observation["achieved_goal"], data.qpos)


def test_no_termination_when_the_ant_is_flipped_over():
    task = _task()
    task.reset(seed=0, options={"start_state": UPSIDE_DOWN})
    assert torso_up(task.data.qpos) == pytest.approx(-1.0)
    policy = random_actions(8, 0)
    steps = 0
    while True:
        observation, _, terminated, truncated, _ = task.step(policy(None))
        steps += 1
        assert not terminated
        if truncated:
            break
    assert steps == 100
    assert torso_up(observation["achieved_goal"]) < 0  # still on its back: Ant-v3 would have ended the episode


# --- the goal pose and the goal distribution ---------------------------------------------------------


def test_goal_is_a_settled_pose_5m_down_and_right_of_the_start():
    task = _task()
    goal = task.desired_goal
    observation, _ = task.reset(seed=0)
    np.testing.assert_array_equal(observation["desired_goal"], goal)
    np.testing.assert_allclose(goal[:2] - task.nominal_start[:2], GOAL_OFFSET, atol=1e-6)  # (+5, −5) m
    assert 0.3 < goal[2] < 0.45 and torso_up(goal) == pytest.approx(1.0)  # standing upright
    np.testing.assert_allclose(goal[7::2], 0.0, atol=1e-6)  # hips straight
    np.testing.assert_allclose(np.abs(goal[8::2]), np.deg2rad(30.0), atol=1e-3)  # ankles at their rest limit
    assert _at_rest_after(task, goal, 40) < 1e-5  # two more seconds without torques: it does not move
    # Dropping Gym's own nominal pose at the target (slowly) comes to the same rest pose.
    dropped = task.nominal_start.copy()
    dropped[:2] += GOAL_OFFSET
    np.testing.assert_allclose(settle(task.model, _task().data, dropped), goal, atol=1e-6)
    initial = np.linalg.norm(observation["achieved_goal"] - goal)
    assert 7.0 < initial < 7.3  # ‖(5, −5)‖ = 7.07 plus the pose difference


def test_sampled_goals_are_rest_poses_spread_over_the_region():
    task = _task()
    goals = task.sample_goals(2000, np.random.default_rng(3))
    assert goals.shape == (2000, 15)
    np.testing.assert_array_equal(goals, task.sample_goals(2000, np.random.default_rng(3)))
    np.testing.assert_allclose(np.linalg.norm(goals[:, 3:7], axis=1), 1.0, atol=1e-12)
    assert np.abs(goals[:, :2]).max() <= GOAL_REGION_HALF_EXTENT and np.abs(goals[:, :2]).max() > 5.9
    np.testing.assert_allclose(goals[:, :2].mean(axis=0), 0.0, atol=0.3)
    assert np.all(torso_up(goals) > 0.999)  # upright, at any yaw
    yaw = 2 * np.arctan2(goals[:, 6], goals[:, 3])
    assert np.ptp(np.cos(yaw)) > 1.9 and np.ptp(np.sin(yaw)) > 1.9
    assert np.ptp(goals[:, 7::2], axis=0).min() > 0.8  # hips spread over their ±30° range
    for pose in goals[:4]:  # translated and turned rest poses are still at rest
        assert _at_rest_after(task, pose, 20) < 1e-4
    assert task.sample_goals(0, np.random.default_rng(0)).shape == (0, 15)
    with pytest.raises(ValueError, match="non-negative integer"):
        task.sample_goals(-1, np.random.default_rng(0))


def test_batched_reward_equals_a_loop_and_reports_the_torso_xy_distance():
    task = _task()
    rng = np.random.default_rng(1)
    achieved, desired = task.sample_goals(300, rng), task.sample_goals(300, rng)
    rewards = task.compute_reward(achieved, desired, {})
    looped = np.array([task.compute_reward(a, g, {}) for a, g in zip(achieved, desired, strict=True)])
    np.testing.assert_array_equal(rewards, looped)
    np.testing.assert_allclose(rewards, -np.linalg.norm(achieved - desired, axis=1))
    np.testing.assert_array_equal(
        task.compute_reward(achieved.reshape(3, 100, 15), desired.reshape(3, 100, 15), {}), rewards.reshape(3, 100)
    )
    np.testing.assert_array_equal(
        task.compute_reward(achieved, task.desired_goal, {}),  # one goal, broadcast
        task.compute_reward(achieved, np.tile(task.desired_goal, (300, 1)), {}),
    )
    components = task.goal_distance(achieved, desired)
    np.testing.assert_allclose(components["position"], np.linalg.norm(achieved[:, :2] - desired[:, :2], axis=1))
    assert np.all(components["position"] <= components["distance"])
    with pytest.raises(ValueError, match="last axis of size 15"):
        task.compute_reward(achieved[:, :2], desired[:, :2], {})


# --- resets, options and seeding ---------------------------------------------------------------------


def test_reset_noise_is_ant_v3s():
    task = _task()
    positions, velocities = [], []
    for seed in range(300):
        task.reset(seed=seed)
        positions.append(task.data.qpos.copy())
        velocities.append(task.data.qvel.copy())
    offsets = np.array(positions) - task.nominal_start
    np.testing.assert_allclose(np.linalg.norm(np.array(positions)[:, 3:7], axis=1), 1.0, atol=1e-12)
    for columns in (slice(0, 3), slice(7, 15)):  # U(−0.1, 0.1) on XYZ and the joint angles
        assert np.abs(offsets[:, columns]).max() <= 0.1
        np.testing.assert_allclose(offsets[:, columns].std(axis=0), 0.2 / np.sqrt(12), rtol=0.2)
    np.testing.assert_allclose(np.array(velocities).std(axis=0), 0.1, rtol=0.25)  # 0.1·N(0, 1)


def test_seeding_is_deterministic_and_pinned_episodes_do_not_depend_on_history():
    def trace(task: AntFullStateEnv, seed: int, options=None) -> np.ndarray:
        return np.concatenate(observation_rows(task, seed, random_actions(8, 5), 30, options))

    task = _task()
    first = trace(task, 3)
    np.testing.assert_array_equal(first, trace(_task(), 3))
    assert not np.array_equal(first[:15], trace(task, 4)[:15])  # another seed, another start pose
    pinned = {"start_state": np.concatenate([task.nominal_start, np.zeros(14)])}
    used = _task()
    trace(used, 9)  # an earlier episode leaves solver state behind; the reset must clear it
    np.testing.assert_array_equal(trace(used, 0, pinned), trace(_task(), 1, pinned))


def test_reset_options_are_honoured_and_bad_input_is_rejected():
    task = _task()
    rng = np.random.default_rng(2)
    goal, start = task.sample_goals(2, rng)
    observation, info = task.reset(seed=0, options={"goal": goal, "start_state": start})
    np.testing.assert_array_equal(observation["desired_goal"], goal)
    np.testing.assert_array_equal(task.evaluation_state()["desired_goal"], goal)
    np.testing.assert_array_equal(observation["achieved_goal"], start)
    np.testing.assert_array_equal(task.data.qvel, np.zeros(14))
    assert not info["is_success"]
    _, reward, *_ = task.step(np.zeros(8))
    assert reward == pytest.approx(-np.linalg.norm(start - goal), abs=1e-3)

    velocity = np.random.default_rng(0).normal(size=14)
    task.reset(options={"start_state": np.concatenate([start, velocity])})  # the full 29-D MuJoCo state
    np.testing.assert_array_equal(task.data.qvel, velocity)
    observation, info = task.reset(options={"start_state": goal, "goal": goal})
    assert info["is_success"] and task.step(np.zeros(8))[4]["is_success"]
    np.testing.assert_array_equal(task.reset(seed=0)[0]["desired_goal"], task.desired_goal)  # back to the default

    not_unit = goal.copy()
    not_unit[3:7] *= 2.0
    assert_each_refused(
        [
            ("'goal' must be a finite 15-D pose", lambda: task.reset(options={"goal": goal[:3]})),
            ("'goal' must hold a unit quaternion", lambda: task.reset(options={"goal": not_unit})),
            ("15-D pose .* or a 29-D qpos \\+ qvel", lambda: task.reset(options={"start_state": np.zeros(23)})),
            ("'start_state' must hold a unit quaternion", lambda: task.reset(options={"start_state": not_unit})),
            (
                "finite velocities",
                lambda: task.reset(options={"start_state": np.concatenate([start, np.full(14, np.nan)])}),
            ),
            ("unknown reset option.*valid options", lambda: task.reset(options={"goal_pose": goal})),
            ("finite array of shape \\(8,\\)", lambda: task.step(np.zeros(7))),
            ("width and height", lambda: AntFullStateEnv(10, width=0)),
        ]
    )


@requires_gl
def test_rgb_array_rendering():
    assert_renders_rgb_array(TASK, width=64, height=48)


# --- evaluator -----------------------------------------------------------------------------------------


def test_protocol_cases_and_hashes():
    protocol = AntFullStateProtocol(TASK)
    cases = protocol.cases()
    assert {name: array.shape for name, array in cases.items()} == {"episode_seeds": (50,)}
    assert len(np.unique(cases["episode_seeds"])) == 50
    protocol.verify()
    AntFullStateProtocol(SMOKE).verify()
    assert protocol.content_hash() != AntFullStateProtocol(SMOKE).content_hash()
    assert protocol.parameters()["goal_offset"] == [5.0, -5.0]
    with pytest.raises(ValueError, match="valid task ids"):
        AntFullStateProtocol("goalbench/Box2D-v1")


def test_protocol_is_deterministic_and_pins_the_task_start_and_goal():
    protocol = AntFullStateProtocol(SMOKE)
    first = protocol.evaluate(PolicyMethod(random_actions(8, 0)))
    second = protocol.evaluate(PolicyMethod(random_actions(8, 0)))
    assert first.metrics == second.metrics
    assert set(first.metrics) == {
        "final_distance",
        "position_distance",
        "normalised_final_distance",
        "min_distance",
        "success_final",
        "success_any",
        "return",
        "flipped_final",
        "flipped_any",
    }
    task = _task(SMOKE)
    for rollout, seed in zip(first.rollouts, protocol.cases()["episode_seeds"], strict=True):
        assert rollout["achieved_goal"].shape == (26, 15)
        np.testing.assert_array_equal(rollout["achieved_goal"][0], task.reset(seed=int(seed))[0]["achieved_goal"])
        np.testing.assert_array_equal(rollout["desired_goal"], task.desired_goal)
    assert 0.9 < first.metrics["normalised_final_distance"] < 1.1  # random flailing does not cover 7 m
    assert first.metrics["success_any"] == 0.0


def test_evaluator_separates_a_pose_held_at_the_goal_from_random_actions():
    """Measured: started in the goal pose with zero torques, final distance ~1e-6; random actions from the true
    start over the full horizon, normalised final distance 0.96-1.01 (seeds 0-4)."""
    env = gym.make(TASK)
    task = env.unwrapped
    goals = np.tile(task.desired_goal, (3, 1))
    seeds = np.arange(3)
    common = {
        "goals": goals,
        "episode_seeds": seeds,
        "horizon": 100,
        "success_threshold": SUCCESS_DISTANCE,
        "normalise": True,
    }
    held = rollout_goal_reaching(
        env, PolicyMethod(lambda observation: np.zeros(8)).agent(), start_states=goals, **common
    )
    random = rollout_goal_reaching(env, PolicyMethod(random_actions(8, 1)).agent(), start_states=None, **common)
    assert held.metrics["final_distance"] < 1e-4 and held.metrics["success_final"] == 1.0
    assert random.metrics["success_any"] == 0.0
    assert 0.85 < random.metrics["normalised_final_distance"] < 1.15
    assert random.metrics["position_distance"] > 6.0


class _UprightDiscount(PolicyMethod):
    """A stand-in whose "learned discount" is 0.5 + 0.4 · (torso up of the next state): known per transition."""

    def discount_function(self):
        return lambda observations, achieved, actions, next_observations, next_achieved, goals: (
            0.5 + 0.4 * torso_up(next_achieved)
        )


def test_discount_probe_averages_over_upright_and_flipped_transitions_and_keeps_a_flipping_example():
    """Fig B.3's probe on two episodes: one from the true start (stays upright), one started on its back."""
    env = gym.make(SMOKE)
    method = _UprightDiscount(random_actions(8, 0))
    goal = env.unwrapped.desired_goal
    upright_start = env.unwrapped.reset(seed=0)[0]["achieved_goal"]
    result = rollout_goal_reaching(
        env,
        method.agent(),
        goals=np.tile(goal, (2, 1)),
        start_states=np.stack([upright_start, UPSIDE_DOWN]),
        episode_seeds=np.arange(2),
        horizon=25,
        success_threshold=SUCCESS_DISTANCE,
        normalise=True,
    )
    up = [torso_up(rollout["achieved_goal"]) for rollout in result.rollouts]
    assert (up[0] > 0).all() and (up[1] < 0).all()
    probe_discount(method, result, up)
    assert result.metrics["continue_probability_upright"] == pytest.approx(np.mean(0.5 + 0.4 * up[0][1:]))
    assert result.metrics["continue_probability_flipped"] == pytest.approx(np.mean(0.5 + 0.4 * up[1][1:]))
    assert result.metrics["fig_b3_episode"] == 1.0  # the first episode that flips
    np.testing.assert_allclose(result.artifacts["fig_b3/continue_probability"], 0.5 + 0.4 * up[1][1:])
    np.testing.assert_array_equal(result.artifacts["fig_b3/torso_up"], up[1][1:])
    # Without a flip the flipped mean is NaN (nothing to measure) and the example is the first episode.
    probe_discount(method, result, [up[0], up[0]])
    assert np.isnan(result.metrics["continue_probability_flipped"]) and result.metrics["fig_b3_episode"] == 0.0
