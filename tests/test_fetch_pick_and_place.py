"""Fetch Pick and Place (Fig C.4): the inner env unchanged, its goal region, pinned goals, the fingers, and the
evaluator against a scripted pick-and-place policy."""

from __future__ import annotations

import goalbench.envs  # noqa: F401
import gymnasium as gym
import gymnasium_robotics
import numpy as np
import pytest
from goalbench.benchmark.fetch_pick_and_place import FetchPickAndPlaceProtocol
from goalbench.envs.fetch_pick_and_place import FetchPickAndPlaceEnv
from helpers import (
    assert_fetch_spaces_and_truncation,
    assert_renders_rgb_array,
    assert_sparse_reward_of_the_inner_env,
    assert_steps_equal_the_inner_env,
)
from policies import PolicyMethod
from rendering import requires_gl

gym.register_envs(gymnasium_robotics)

TASK = "goalbench/FetchPickAndPlace-v1"
SMOKE = "goalbench/FetchPickAndPlace-smoke-v1"


def _task(task_id: str = TASK, **kwargs) -> FetchPickAndPlaceEnv:
    return gym.make(task_id, **kwargs).unwrapped


def _fingers(observation: dict[str, np.ndarray]) -> float:
    """The gap between the fingers: the sum of both finger joints (0 closed, about 0.1 m fully open)."""
    return float(observation["observation"][9:11].sum())


def _pick_and_place_policy(observation: dict[str, np.ndarray]) -> np.ndarray:
    """Scripted, memoryless: above the object with open fingers, descend, close, then carry it to the goal.

    Actions are gripper displacements in units of 5 cm (the inner env's scale), so (target − gripper) / 0.05 moves
    straight at the target. The object (5 cm wide) is held when it sits at the gripper and the fingers have closed
    on it (gap under 6 cm); if it slips, the policy starts over from above it.
    """
    gripper, block, goal = observation["observation"][:3], observation["achieved_goal"], observation["desired_goal"]
    offset = block - gripper
    if np.linalg.norm(offset) < 0.02 and _fingers(observation) < 0.06:
        target, fingers = goal, -1.0  # holding it: carry it to the goal
    elif np.linalg.norm(offset[:2]) > 0.01:
        target, fingers = np.r_[block[:2], block[2] + 0.08], 1.0  # above the object, opening
    elif np.linalg.norm(offset) > 0.01:
        target, fingers = block, 1.0  # descend around it
    else:
        target, fingers = gripper, -1.0  # close on it
    return np.r_[np.clip((target - gripper) / 0.05, -1.0, 1.0), fingers].astype(np.float32)


def _zero_policy(observation: dict[str, np.ndarray]) -> np.ndarray:
    return np.zeros(4, dtype=np.float32)


# --- task --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("task_id,horizon", [(TASK, 50), (SMOKE, 10)])
def test_spaces_and_truncation_at_the_horizon(task_id: str, horizon: int) -> None:
    assert_fetch_spaces_and_truncation(task_id, horizon)


def test_steps_equal_the_inner_env_and_are_seeded() -> None:
    assert_steps_equal_the_inner_env(TASK, "FetchPickAndPlace-v4")


def test_the_finger_command_opens_and_closes_the_gripper() -> None:
    task = _task()
    observation, _ = task.reset(seed=0)
    closed = _fingers(observation)
    for _ in range(3):
        observation, *_ = task.step(np.array([0.0, 0.0, 0.0, 1.0], dtype=np.float32))
    opened = _fingers(observation)
    for _ in range(3):
        observation, *_ = task.step(np.array([0.0, 0.0, 0.0, -1.0], dtype=np.float32))
    # Measured: 0.000 at the start (closed), 0.100 after three opening steps, −0.003 after three closing ones.
    assert closed < 0.01 and opened > 0.09 and _fingers(observation) < 0.01
    with pytest.raises(ValueError, match=r"finger command \(\+1 opens, -1 closes\)"):
        task.step(np.array([np.nan, 0.0, 0.0, 0.0]))
    push = gym.make("goalbench/FetchPush-v1").unwrapped
    push.reset(seed=0)
    with pytest.raises(ValueError, match="unused finger command"):  # Push blocks its gripper
        push.step(np.zeros(3))


def test_a_changed_inner_env_argument_fails_construction(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(FetchPickAndPlaceEnv.inner_arguments, "block_gripper", True)
    with pytest.raises(RuntimeError, match="no longer has the arguments this task documents"):
        FetchPickAndPlaceEnv(50)


def test_samplers_cover_the_inner_env_goal_region() -> None:
    task = _task()
    centre = task.region_centre
    np.testing.assert_allclose(centre, [1.3419, 0.7491, 0.4247], atol=1e-3)
    offsets = task.sample_goals(4000, np.random.default_rng(2)) - centre
    assert np.abs(offsets[:, :2]).max() <= 0.15 and np.abs(offsets[:, :2]).max() > 0.149
    on_table = offsets[:, 2] == 0.0
    assert 0.45 < on_table.mean() < 0.55  # half on the table, half in the air
    assert offsets[:, 2].min() == 0.0 and 0.449 < offsets[:, 2].max() <= 0.45
    np.testing.assert_allclose(offsets[~on_table, 2].mean(), 0.225, atol=0.01)  # uniform on [0, 0.45]

    # The inner env's own draws fall in the same region, about half of them in the air; object starts on the table.
    drawn, starts = [], []
    for seed in range(200):
        observation, _ = task.reset(seed=seed)
        drawn.append(observation["desired_goal"] - centre)
        starts.append(observation["achieved_goal"] - centre)
    drawn, starts = np.array(drawn), np.array(starts)
    assert np.abs(drawn[:, :2]).max() <= 0.15 and drawn[:, 2].min() >= -1e-9 and drawn[:, 2].max() <= 0.45
    assert 0.35 < np.mean(drawn[:, 2] > 1e-9) < 0.65
    np.testing.assert_allclose(starts[:, 2], 0.0, atol=1e-3)
    assert np.abs(starts[:, :2]).max() <= 0.15 and np.linalg.norm(starts[:, :2], axis=1).min() >= 0.1
    with pytest.raises(ValueError, match="non-negative integer"):
        task.sample_goals(-1, np.random.default_rng(0))


def test_a_pinned_goal_replaces_the_drawn_one_and_bad_options_are_refused() -> None:
    task = _task()
    natural, _ = task.reset(seed=5)
    centre = task.region_centre
    pinned_goal = centre + np.array([0.1, -0.12, 0.3])
    pinned, _ = task.reset(seed=5, options={"goal": pinned_goal})
    np.testing.assert_array_equal(pinned["desired_goal"], pinned_goal)
    np.testing.assert_array_equal(pinned["achieved_goal"], natural["achieved_goal"])  # the inner env's object start
    np.testing.assert_array_equal(task.evaluation_state()["desired_goal"], pinned_goal)
    np.testing.assert_array_equal(task.evaluation_state()["gripper_position"], pinned["observation"][:3])
    assert task.step(np.zeros(4, dtype=np.float32))[1] == -1.0

    on_object = pinned["achieved_goal"]  # a goal on the table, where the object rests
    _, info = task.reset(seed=5, options={"goal": on_object})
    assert info["is_success"] and task.step(np.zeros(4, dtype=np.float32))[1] == 0.0
    for bad in ([0.2, 0.0, 0.1], [0.0, 0.0, -0.05], [0.0, 0.0, 0.5]):  # off the square, under the table, too high
        with pytest.raises(ValueError, match="outside the goal region"):
            task.reset(options={"goal": centre + np.array(bad)})
    with pytest.raises(ValueError, match="finite 3-D"):
        task.reset(options={"goal": np.zeros(2)})
    with pytest.raises(ValueError, match="no 'start_state' option"):
        task.reset(options={"start_state": on_object[:2]})
    with pytest.raises(ValueError, match="unknown reset option"):
        task.reset(options={"goals": pinned_goal})


def test_vectorised_reward_matches_the_inner_env() -> None:
    task = _task()
    achieved, goals, _ = assert_sparse_reward_of_the_inner_env(task, gym.make("FetchPickAndPlace-v4").unwrapped)
    components = task.goal_distance(achieved, goals)
    np.testing.assert_array_equal(components["object"], components["distance"])


@requires_gl
def test_rgb_array_rendering() -> None:
    assert_renders_rgb_array(TASK, width=64, height=48)


# --- evaluator ---------------------------------------------------------------------------------------


def test_protocol_cases_are_the_task_samplers_draws() -> None:
    protocol, task = FetchPickAndPlaceProtocol(TASK), _task()
    cases = protocol.cases()
    assert {name: array.shape for name, array in cases.items()} == {"goal_offsets": (100, 3), "episode_seeds": (100,)}
    np.testing.assert_array_equal(
        task.goals_from_offsets(cases["goal_offsets"]), task.sample_goals(100, np.random.default_rng(protocol.seed))
    )
    assert 30 < np.sum(cases["goal_offsets"][:, 2] > 0) < 70  # goals in the air and on the table
    assert protocol.content_hash() != FetchPickAndPlaceProtocol(SMOKE).content_hash()
    protocol.verify()
    FetchPickAndPlaceProtocol(SMOKE).verify()
    with pytest.raises(ValueError, match="valid task ids"):
        FetchPickAndPlaceProtocol("goalbench/FetchPush-v1")


def test_evaluator_separates_a_scripted_pick_and_place_from_doing_nothing() -> None:
    """The full protocol (100 episodes of 50 steps, about 12 s). Measured: scripted success 1.0 (mean final distance
    0.006 m, at most 0.012; all 40 goals more than 0.1 m up reached), zero actions 0.02 (0.24 m)."""
    protocol = FetchPickAndPlaceProtocol(TASK)
    scripted = protocol.evaluate(PolicyMethod(_pick_and_place_policy))
    idle = protocol.evaluate(PolicyMethod(_zero_policy)).metrics
    metrics = scripted.metrics
    assert set(metrics) == {
        "final_distance",
        "object_distance",
        "min_distance",
        "success_final",
        "success_any",
        "return",
    }
    assert metrics["success_final"] >= 0.9 and metrics["final_distance"] < 0.02
    assert idle["success_final"] <= 0.1 and idle["final_distance"] > 0.1

    task, cases = _task(), protocol.cases()
    goals = task.goals_from_offsets(cases["goal_offsets"])
    assert len(scripted.rollouts) == 100
    in_the_air = cases["goal_offsets"][:, 2] > 0.1
    successes = scripted.artifacts["per_episode/success_final"]
    assert successes[in_the_air].mean() >= 0.9  # the object is lifted, not only pushed
    for index, rollout in enumerate(scripted.rollouts[:5]):
        assert rollout["achieved_goal"].shape == (51, 3)
        np.testing.assert_array_equal(rollout["desired_goal"], goals[index])
        final = scripted.artifacts["per_episode/final_distance"][index]
        assert final == pytest.approx(np.linalg.norm(rollout["achieved_goal"][-1] - goals[index]))
