"""Tests for the Fetch Push task (Gymnasium-Robotics FetchPush-v4 wrapped as a goalbench task) and its evaluator."""

from __future__ import annotations

import goalbench.envs  # noqa: F401
import gymnasium as gym
import gymnasium_robotics
import numpy as np
import pytest
from goalbench.benchmark.fetch_push import FetchPushProtocol
from goalbench.envs.fetch_push import FetchPushEnv
from helpers import (
    assert_fetch_spaces_and_truncation,
    assert_renders_rgb_array,
    assert_sparse_reward_of_the_inner_env,
    assert_steps_equal_the_inner_env,
)
from policies import PolicyMethod
from rendering import requires_gl

gym.register_envs(gymnasium_robotics)

TASK = "goalbench/FetchPush-v1"
SMOKE = "goalbench/FetchPush-smoke-v1"


def _task(task_id: str = TASK, **kwargs) -> FetchPushEnv:
    return gym.make(task_id, **kwargs).unwrapped


def _push_policy(observation: dict[str, np.ndarray]) -> np.ndarray:
    """Scripted pusher: hover to a point behind the object (on the far side from the goal), descend, push.

    Actions are gripper displacements in units of 5 cm (the inner env's scale), so (target − gripper) / 0.05
    moves straight at the target; the push is capped at half speed so the object does not slide past the goal.
    """
    gripper, block, goal = observation["observation"][:3], observation["achieved_goal"], observation["desired_goal"]
    to_goal = goal[:2] - block[:2]
    if np.linalg.norm(to_goal) < 0.02:
        return np.zeros(4, dtype=np.float32)  # close enough: stop pushing
    direction = to_goal / np.linalg.norm(to_goal)
    relative = gripper[:2] - block[:2]
    along = relative @ direction
    lateral = np.linalg.norm(relative - along * direction)
    behind = block[:2] - 0.06 * direction
    if lateral < 0.02 and -0.09 < along < -0.015 and gripper[2] < block[2] + 0.02:
        target, limit = np.r_[goal[:2] - 0.045 * direction, block[2]], 0.5  # push until the object is at the goal
    elif np.linalg.norm(gripper[:2] - behind) < 0.02:
        target, limit = np.r_[behind, block[2]], 1.0  # descend behind the object
    else:
        target, limit = np.r_[behind, block[2] + 0.1], 1.0  # move above the point behind the object
    return np.r_[np.clip((target - gripper) / 0.05, -limit, limit), 0.0].astype(np.float32)


# --- task --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("task_id,horizon", [(TASK, 50), (SMOKE, 10)])
def test_spaces_and_truncation_at_the_horizon(task_id: str, horizon: int) -> None:
    assert_fetch_spaces_and_truncation(task_id, horizon)


def test_steps_equal_the_inner_env_and_are_seeded() -> None:
    assert_steps_equal_the_inner_env(TASK, "FetchPush-v4")


def test_vectorised_reward_matches_a_loop_and_the_inner_env() -> None:
    task, inner = _task(), gym.make("FetchPush-v4").unwrapped
    achieved, goals, rewards = assert_sparse_reward_of_the_inner_env(task, inner)
    distance = np.linalg.norm(achieved - goals, axis=-1)
    np.testing.assert_array_equal(rewards, np.where(distance <= 0.05, 0.0, -1.0))
    np.testing.assert_array_equal(
        rewards, [task.compute_reward(a, g, {}) for a, g in zip(achieved, goals, strict=True)]
    )
    np.testing.assert_array_equal(
        task.compute_reward(achieved.reshape(10, 20, 3), goals.reshape(10, 20, 3), {}), rewards.reshape(10, 20)
    )
    np.testing.assert_array_equal(
        task.compute_reward(achieved, goals[0], {}),  # broadcasting one goal
        inner.compute_reward(achieved, np.tile(goals[0], (200, 1)), {}),
    )
    components = task.goal_distance(achieved, goals)
    np.testing.assert_allclose(components["distance"], distance)
    np.testing.assert_array_equal(components["object"], components["distance"])
    with pytest.raises(ValueError, match="last axis of size 3"):
        task.compute_reward(achieved[:, :2], goals[:, :2], {})


def test_goal_and_start_options_are_honoured_exactly() -> None:
    task = _task()
    natural, _ = task.reset(seed=5)  # the inner env's own draws for seed 5
    start, goal = natural["achieved_goal"][:2].copy(), natural["desired_goal"].copy()
    natural_next = task.step(np.full(4, 0.3, dtype=np.float32))[0]

    # Another seed, pinned to seed 5's start and goal, is in exactly seed 5's state.
    pinned, _ = task.reset(seed=11, options={"goal": goal, "start_state": start})
    for key in natural:
        np.testing.assert_array_equal(pinned[key], natural[key])
    for key, value in task.step(np.full(4, 0.3, dtype=np.float32))[0].items():
        np.testing.assert_array_equal(value, natural_next[key])

    # The goal option drives the observation, the evaluator's state and the reward.
    on_object = task.reset(seed=11)[0]["achieved_goal"]  # seed 11's own object start
    observation, info = task.reset(seed=11, options={"goal": on_object})
    np.testing.assert_array_equal(observation["desired_goal"], on_object)
    np.testing.assert_array_equal(task.evaluation_state()["desired_goal"], on_object)
    assert info["is_success"]
    assert task.step(np.zeros(4, dtype=np.float32))[1] == 0.0
    far = on_object + np.array([0.0, 0.3, 0.0])
    task.reset(seed=11, options={"goal": far})
    _, reward, _, _, info = task.step(np.zeros(4, dtype=np.float32))
    assert reward == -1.0 and not info["is_success"]
    state = task.evaluation_state()
    np.testing.assert_array_equal(state["gripper_position"], task._observation()["observation"][:3])

    centre = task.region_centre
    with pytest.raises(ValueError, match="finite 3-D"):
        task.reset(options={"goal": np.zeros(2)})
    with pytest.raises(ValueError, match="outside the object start region"):
        task.reset(options={"start_state": centre + np.array([0.05, 0.0])})  # under the gripper
    with pytest.raises(ValueError, match="outside the object start region"):
        task.reset(options={"start_state": centre + np.array([0.2, 0.0])})  # off the start square
    with pytest.raises(ValueError, match="unknown reset option"):
        task.reset(options={"goals": goal})
    with pytest.raises(ValueError, match="finite array of shape"):
        task.step(np.array([np.nan, 0.0, 0.0, 0.0]))


def test_samplers_cover_the_inner_env_regions() -> None:
    task = _task()
    centre, height = task.region_centre, task.table_height
    rng = np.random.default_rng(2)
    goals = task.sample_goals(4000, rng)
    assert goals.shape == (4000, 3) and np.all(goals[:, 2] == height)
    offsets = goals[:, :2] - centre
    assert np.abs(offsets).max() <= 0.15 + 1e-12 and np.abs(offsets).max() > 0.149
    np.testing.assert_allclose(offsets.mean(axis=0), 0.0, atol=0.005)
    np.testing.assert_allclose(offsets.var(axis=0), 0.3**2 / 12, rtol=0.1)  # uniform on [-0.15, 0.15]
    starts = task.sample_start_states(4000, rng) - centre
    assert np.abs(starts).max() <= 0.15 + 1e-12 and np.linalg.norm(starts, axis=1).min() >= 0.1
    assert np.linalg.norm(starts, axis=1).min() < 0.101  # the exclusion disc's edge is reached

    # The inner env's own draws fall in the same regions, at the same table height.
    inner_goals, inner_starts = [], []
    for seed in range(200):
        observation, _ = task.reset(seed=seed)
        inner_goals.append(observation["desired_goal"])
        inner_starts.append(observation["achieved_goal"][:2])
    inner_goals, inner_starts = np.array(inner_goals), np.array(inner_starts) - centre
    np.testing.assert_allclose(inner_goals[:, 2], height)
    assert np.abs(inner_goals[:, :2] - centre).max() <= 0.15
    assert np.abs(inner_starts).max() <= 0.15 and np.linalg.norm(inner_starts, axis=1).min() >= 0.1
    with pytest.raises(ValueError, match="non-negative integer"):
        task.sample_goals(-1, rng)


def test_scripted_pushing_beats_random_actions() -> None:
    """Measured over seeds 0-19: scripted final distance ≤ 0.018 m (mean 0.012), random mean 0.19 m."""
    task = _task()
    rng = np.random.default_rng(0)
    scripted, random = [], []
    for seed in range(4):
        for policy, finals in ((_push_policy, scripted), (lambda _: rng.uniform(-1, 1, 4).astype(np.float32), random)):
            observation, _ = task.reset(seed=seed)
            for _ in range(task.max_episode_steps):
                observation, *_ = task.step(policy(observation))
            finals.append(np.linalg.norm(observation["achieved_goal"] - observation["desired_goal"]))
    assert max(scripted) < 0.05  # every scripted episode ends within the success threshold
    assert np.mean(random) > 0.1  # random flailing rarely touches the object
    assert np.mean(scripted) < 0.3 * np.mean(random)


@requires_gl
def test_rgb_array_rendering() -> None:
    assert_renders_rgb_array(TASK, width=64, height=48)


# --- evaluator ---------------------------------------------------------------------------------------


def test_protocol_cases_are_the_task_samplers_draws() -> None:
    protocol, task = FetchPushProtocol(TASK), _task()
    cases = protocol.cases()
    assert {name: array.shape for name, array in cases.items()} == {
        "goal_offsets": (100, 2),
        "start_offsets": (100, 2),
        "episode_seeds": (100,),
    }
    np.testing.assert_array_equal(
        task.goals_from_offsets(cases["goal_offsets"]), task.sample_goals(100, np.random.default_rng(protocol.seed))
    )
    assert np.linalg.norm(cases["start_offsets"], axis=1).min() >= 0.1
    assert protocol.content_hash() != FetchPushProtocol(SMOKE).content_hash()
    protocol.verify()
    FetchPushProtocol(SMOKE).verify()
    with pytest.raises(ValueError, match="valid task ids"):
        FetchPushProtocol("goalbench/Box2DGrid-v1")


def test_protocol_is_deterministic_and_reads_the_pinned_episodes() -> None:
    protocol = FetchPushProtocol(SMOKE)
    first, second = protocol.evaluate(PolicyMethod(_push_policy)), protocol.evaluate(PolicyMethod(_push_policy))
    assert first.metrics == second.metrics
    for name, array in first.artifacts.items():
        np.testing.assert_array_equal(array, second.artifacts[name])
    assert set(first.metrics) == {
        "final_distance",
        "object_distance",
        "hand_distance",
        "min_distance",
        "success_final",
        "success_any",
        "return",
        "normalised_final_distance",
    }
    assert first.metrics["final_distance"] == first.metrics["object_distance"]

    task, cases = _task(SMOKE), protocol.cases()
    goals = task.goals_from_offsets(cases["goal_offsets"])
    starts = task.starts_from_offsets(cases["start_offsets"])
    assert len(first.rollouts) == 10
    for index, rollout in enumerate(first.rollouts):
        assert rollout["achieved_goal"].shape == (11, 3) and rollout["gripper_position"].shape == (11, 3)
        np.testing.assert_array_equal(rollout["achieved_goal"][0, :2], starts[index])
        np.testing.assert_array_equal(rollout["desired_goal"], goals[index])
        final = first.artifacts["per_episode/final_distance"][index]
        assert final == pytest.approx(np.linalg.norm(rollout["achieved_goal"][-1] - goals[index]))
        hand = first.artifacts["per_episode/hand_distance"][index]
        assert hand == pytest.approx(np.linalg.norm(rollout["gripper_position"][-1] - goals[index]))
    # Ten steps are too few to push the object home, but the scripted pusher moves it toward the goal.
    assert first.metrics["normalised_final_distance"] < 0.95


def test_fixed_goal_variant_keeps_one_goal_and_the_inner_env_starts() -> None:
    fixed = _task("goalbench/FetchPushFixedGoal-v1")
    plain = _task()
    expected_goal = fixed.goals_from_offsets(np.array([0.15, 0.15]))
    starts = []
    for seed in range(5):
        observation, _ = fixed.reset(seed=seed)
        np.testing.assert_array_equal(observation["desired_goal"], expected_goal)
        plain_observation, _ = plain.reset(seed=seed)  # the inner env's own draws are untouched
        np.testing.assert_array_equal(observation["achieved_goal"], plain_observation["achieved_goal"])
        starts.append(observation["achieved_goal"])
    assert len(np.unique(np.round(starts, 6), axis=0)) == 5
    pinned, _ = fixed.reset(seed=0, options={"goal": plain_observation["desired_goal"]})
    np.testing.assert_array_equal(pinned["desired_goal"], plain_observation["desired_goal"])
    with pytest.raises(ValueError, match=r"fixed_goal_offset must be an XY offset within ±0.15 m"):
        FetchPushEnv(50, fixed_goal_offset=(0.3, 0.0))

    protocol, uniform = FetchPushProtocol("goalbench/FetchPushFixedGoal-v1"), FetchPushProtocol(TASK)
    protocol.verify()
    cases, uniform_cases = protocol.cases(), uniform.cases()
    assert np.all(cases["goal_offsets"] == [0.15, 0.15])
    np.testing.assert_array_equal(cases["start_offsets"], uniform_cases["start_offsets"])
    assert protocol.content_hash() != uniform.content_hash()
