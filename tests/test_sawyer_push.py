"""Tests for Sawyer Push (thesis ODAC, App. B.4.1): layout, mocap control, settling reset, goals, evaluator."""

from __future__ import annotations

import goalbench.envs  # noqa: F401
import gymnasium as gym
import numpy as np
import pytest
from goalbench.benchmark.sawyer_push import SawyerPushProtocol
from goalbench.envs.sawyer_push import (
    DESIRED_GOAL,
    HAND_HEIGHT,
    START_STATE,
    TABLE_HIGH,
    TABLE_LOW,
    SawyerPushEnv,
)
from helpers import assert_renders_rgb_array
from policies import PolicyMethod, push_policy
from rendering import requires_gl

TASK = "goalbench/SawyerPush-v1"
SMOKE = "goalbench/SawyerPush-smoke-v1"


@pytest.fixture(scope="module")
def task() -> SawyerPushEnv:
    """One env for the tests that reset it themselves (building the MuJoCo model takes most of a second)."""
    env = gym.make(TASK).unwrapped
    yield env
    env.close()


# --- layout -------------------------------------------------------------------------------------------


@pytest.mark.parametrize("task_id,horizon", [(TASK, 100), (SMOKE, 40)])
def test_spaces_and_truncation_at_the_horizon(task_id: str, horizon: int) -> None:
    env = gym.make(task_id)
    assert env.spec.max_episode_steps == horizon and env.unwrapped.max_episode_steps == horizon
    assert {k: s.shape for k, s in env.observation_space.spaces.items()} == {
        "observation": (4,),
        "achieved_goal": (4,),
        "desired_goal": (4,),
    }
    assert env.action_space.shape == (2,)
    if task_id == SMOKE:
        env.reset(seed=0)
        flags = [env.step(np.zeros(2, dtype=np.float32))[2:4] for _ in range(horizon)]
        assert flags == [(False, False)] * (horizon - 1) + [(False, True)]  # truncates at 40, never terminates


def test_start_and_goal_are_the_thesis_layout(task: SawyerPushEnv) -> None:
    observation, info = task.reset(seed=0)
    hand, puck = observation["observation"][:2], observation["observation"][2:]
    np.testing.assert_allclose(hand, START_STATE[:2], atol=1e-3)  # the settled hand is within 1 mm of its start
    np.testing.assert_allclose(puck - hand, [0.0, 0.20], atol=1e-3)  # puck 20 cm in front (+y) of the hand
    np.testing.assert_array_equal(observation["achieved_goal"], observation["observation"])
    goal = observation["desired_goal"]
    np.testing.assert_array_equal(goal, DESIRED_GOAL)
    np.testing.assert_allclose(goal[2:] - START_STATE[:2], [0.30, 0.15])  # puck: 30 cm right, 15 cm forward
    np.testing.assert_allclose(goal[:2] - START_STATE[:2], [0.20, -0.05])  # hand: 20 cm right, 5 cm back
    assert not info["is_success"] and info["puck_distance"] == pytest.approx(np.hypot(0.30, 0.05), abs=1e-3)
    # The hand moves over the thesis's 50 cm (x) by 40 cm (y) table; the physical top (z = 0) is larger.
    np.testing.assert_allclose(task.scene.mocap_high - task.scene.mocap_low, [0.50, 0.40, 0.0])
    table = task.scene.model.geom("table")
    assert table.pos[2] + table.size[2] == pytest.approx(0.0)
    assert np.all(table.pos[:2] - table.size[:2] < TABLE_LOW) and np.all(table.pos[:2] + table.size[:2] > TABLE_HIGH)
    assert task.scene.body_position("puck")[2] == pytest.approx(0.015, abs=1e-3)  # resting on the table


# --- control ------------------------------------------------------------------------------------------


def test_a_full_action_moves_the_hand_three_cm_per_step_at_a_fixed_height(task: SawyerPushEnv) -> None:
    task.reset(options={"start_state": [-0.2, 0.45, 0.15, 0.7]})  # puck out of the way
    previous, moves = task.scene.hand_position(), []
    for action in [[1.0, 0.0]] * 5 + [[0.0, 1.0]] * 5 + [[-0.5, -0.5]] * 5 + [[4.0, 0.0]] * 5 + [[0.0, 0.0]] * 2:
        task.step(np.array(action, dtype=np.float32))
        hand = task.scene.hand_position()
        moves.append(hand[:2] - previous[:2])
        previous = hand
        assert hand[2] == pytest.approx(HAND_HEIGHT, abs=0.003)  # the soft weld lets it sit ~2 mm low
    moves = np.array(moves)
    # Measured: the hand trails the steadily moving mocap by about a fifth of a step, so the first step after
    # a change of command moves it 0.8 of the new displacement plus 0.2 of the previous one; every later
    # step moves it by the commanded 0.03·a to within 1 mm. Action 4 is clipped to 1.
    commands = [(0, [0.03, 0.0]), (5, [0.0, 0.03]), (10, [-0.015, -0.015]), (15, [0.03, 0.0]), (20, [0.0, 0.0])]
    previous_command = np.zeros(2)
    for first, command in commands:
        np.testing.assert_allclose(moves[first], 0.8 * np.array(command) + 0.2 * previous_command, atol=2e-3)
        np.testing.assert_allclose(
            moves[first + 1 : first + 5], [command] * len(moves[first + 1 : first + 5]), atol=1e-3
        )
        previous_command = np.array(command)

    for _ in range(25):  # the mocap box stops the hand at the table area's corner
        task.step(np.array([1.0, 1.0], dtype=np.float32))
    np.testing.assert_allclose(task.scene.mocap_position(), [*TABLE_HIGH, HAND_HEIGHT])
    # At the far corner the arm is near its reach (Meta-World's shoulder limit): the hand lags 2-3 mm there.
    np.testing.assert_allclose(task.scene.hand_position()[:2], TABLE_HIGH, atol=3e-3)
    with pytest.raises(ValueError, match="finite hand XY displacement"):
        task.step(np.array([np.nan, 0.0]))
    with pytest.raises(ValueError, match="finite hand XY displacement"):
        task.step(np.zeros(3))


def test_pushing_carries_the_puck_along_with_the_hand(task: SawyerPushEnv) -> None:
    observation, _ = task.reset(options={"start_state": [-0.2, 0.6, -0.1, 0.6]})
    gaps = []
    for _ in range(20):  # push right, past the table area's edge (x = 0.25), where the hand stops
        observation, *_ = task.step(np.array([1.0, 0.0], dtype=np.float32))
        gaps.append(observation["observation"][2] - observation["observation"][0])
        assert abs(observation["observation"][3] - 0.6) < 0.005  # a straight push keeps the puck's y
        assert task.scene.body_position("puck")[2] == pytest.approx(0.015, abs=2e-3)  # flat on the table
    # In contact from the second step on, the puck moves with the hand at the pushing distance (radius 4 cm
    # plus the fingers' 1.5 cm half-width, less contact softness): it does not bounce ahead.
    np.testing.assert_allclose(gaps[1:], 0.052, atol=0.003)
    assert observation["observation"][0] == pytest.approx(TABLE_HIGH[0], abs=1e-3)
    assert observation["observation"][2] == pytest.approx(TABLE_HIGH[0] + 0.052, abs=0.003)  # still on the top
    assert task.observation_space.contains(observation)


# --- resets and goals ---------------------------------------------------------------------------------


def test_reset_settles_deterministically_and_honours_the_options(task: SawyerPushEnv) -> None:
    task.reset(seed=1)
    for _ in range(10):
        task.step(np.array([0.7, -0.3], dtype=np.float32))
    first_qpos = task.reset(seed=2)[0], task.scene.data.qpos.copy()
    second_qpos = task.reset(seed=3)[0], task.scene.data.qpos.copy()
    np.testing.assert_array_equal(first_qpos[1], second_qpos[1])  # the same physical start whatever came before
    fresh = SawyerPushEnv(max_episode_steps=100)
    fresh.reset(seed=4)
    np.testing.assert_array_equal(fresh.scene.data.qpos, first_qpos[1])  # and in a new env
    assert np.abs(task.scene.data.qvel).max() < 0.05  # the arm and the puck have come to rest

    start, goal = np.array([0.1, 0.45, -0.1, 0.6]), np.array([0.0, 0.7, 0.1, 0.5])
    observation, info = task.reset(options={"start_state": start, "goal": goal})
    np.testing.assert_allclose(observation["observation"], start, atol=2e-3)  # driven there and settled
    np.testing.assert_array_equal(observation["desired_goal"], goal)
    np.testing.assert_array_equal(task.evaluation_state()["desired_goal"], goal)
    np.testing.assert_allclose(task.scene.model.site("puck_goal").pos[:2], goal[2:])  # the marker follows
    _, reward, *_ = task.step(np.zeros(2, dtype=np.float32))
    assert reward == pytest.approx(-np.linalg.norm(task.evaluation_state()["achieved_goal"] - goal))

    with pytest.raises(ValueError, match="finite 4-D point"):
        task.reset(options={"goal": [0.0, 0.6]})
    with pytest.raises(
        ValueError, match=r"outside its region: the hand XY must lie in x ∈ \[-0.25, 0.25\], y ∈ \[0.40, 0.80\]"
    ):
        task.reset(options={"goal": [0.3, 0.6, 0.0, 0.6]})  # hand goal beyond the table area
    with pytest.raises(ValueError, match="outside its region"):
        task.reset(options={"start_state": [0.0, 0.5, 0.0, 0.85]})  # puck start beyond it
    with pytest.raises(ValueError, match="at least 0.075 m"):
        task.reset(options={"start_state": [0.0, 0.5, 0.0, 0.55]})  # puck under the fingers
    with pytest.raises(ValueError, match="unknown reset option"):
        task.reset(options={"goals": goal})


def test_batched_reward_matches_a_loop_and_goals_cover_their_regions(task: SawyerPushEnv) -> None:
    rng = np.random.default_rng(0)
    goals = task.sample_goals(4000, rng)
    assert goals.shape == (4000, 4)
    assert np.all((goals >= np.tile(TABLE_LOW, 2)) & (goals <= np.tile(TABLE_HIGH, 2)))
    np.testing.assert_allclose(goals.min(axis=0), np.tile(TABLE_LOW, 2), atol=0.005)  # uniform: edges reached
    np.testing.assert_allclose(goals.max(axis=0), np.tile(TABLE_HIGH, 2), atol=0.005)
    np.testing.assert_allclose(goals.mean(axis=0), np.tile(np.add(TABLE_LOW, TABLE_HIGH) / 2, 2), atol=0.005)

    achieved = task.sample_goals(4000, rng)
    rewards = task.compute_reward(achieved, goals, {})
    looped = np.array([task.compute_reward(a, g, {}) for a, g in zip(achieved[:100], goals[:100], strict=True)])
    np.testing.assert_allclose(rewards[:100], looped)
    np.testing.assert_allclose(rewards, -np.linalg.norm(achieved - goals, axis=-1))
    np.testing.assert_allclose(
        task.compute_reward(achieved.reshape(40, 100, 4), goals.reshape(40, 100, 4), {}), rewards.reshape(40, 100)
    )
    components = task.goal_distance(achieved, goals)
    np.testing.assert_allclose(components["hand"], np.linalg.norm(achieved[:, :2] - goals[:, :2], axis=-1))
    np.testing.assert_allclose(components["puck"], np.linalg.norm(achieved[:, 2:] - goals[:, 2:], axis=-1))
    np.testing.assert_allclose(components["distance"] ** 2, components["hand"] ** 2 + components["puck"] ** 2)
    with pytest.raises(ValueError, match="last axis of size 4"):
        task.compute_reward(achieved[:, :2], goals[:, :2], {})
    with pytest.raises(ValueError, match="non-negative integer"):
        task.sample_goals(-1, rng)


def test_seeded_rollouts_repeat_exactly() -> None:
    def trace(seed: int) -> np.ndarray:
        env = gym.make(SMOKE)
        env.action_space.seed(seed)
        observation, _ = env.reset(seed=seed)
        rows = [observation["observation"]]
        for _ in range(15):
            rows.append(env.step(env.action_space.sample())[0]["observation"])
        return np.array(rows)

    first = trace(5)
    np.testing.assert_array_equal(first, trace(5))
    assert not np.array_equal(first, trace(6))


@requires_gl
def test_rgb_array_rendering() -> None:
    assert_renders_rgb_array(SMOKE, width=64, height=48)


# --- evaluator ----------------------------------------------------------------------------------------


def test_protocol_cases_are_the_fixed_start_and_goal() -> None:
    protocol = SawyerPushProtocol(TASK)
    protocol.verify()
    SawyerPushProtocol(SMOKE).verify()
    cases = protocol.cases()
    np.testing.assert_array_equal(cases["start_states"], np.tile(START_STATE, (5, 1)))
    np.testing.assert_array_equal(cases["goals"], np.tile(DESIRED_GOAL, (5, 1)))
    assert len(set(cases["episode_seeds"].tolist())) == 5
    assert protocol.content_hash() != SawyerPushProtocol(SMOKE).content_hash()
    with pytest.raises(ValueError, match="valid task ids"):
        SawyerPushProtocol("goalbench/Box2D-v1")


def test_scripted_pushing_beats_random_actions_on_the_full_protocol() -> None:
    """Measured: scripted final distance 0.010 (puck 1 cm from its goal, hand on its goal), success 1,
    normalised 0.027; random actions 0.34 (they rarely touch the puck), normalised 0.92."""
    protocol = SawyerPushProtocol(TASK)
    scripted = protocol.evaluate(PolicyMethod(push_policy))
    rng = np.random.default_rng(0)
    random = protocol.evaluate(PolicyMethod(lambda _: rng.uniform(-1.0, 1.0, 2).astype(np.float32)))
    assert set(scripted.metrics) == {
        "final_distance",
        "hand_distance",
        "puck_distance",
        "min_distance",
        "success_final",
        "success_any",
        "return",
        "normalised_final_distance",
    }
    assert scripted.metrics["success_final"] == 1.0
    assert scripted.metrics["final_distance"] < 0.03
    assert scripted.metrics["puck_distance"] < 0.02 and scripted.metrics["hand_distance"] < 0.01
    assert scripted.metrics["normalised_final_distance"] < 0.1
    assert random.metrics["final_distance"] > 0.25 and random.metrics["success_any"] == 0.0
    assert random.metrics["final_distance"] > 10 * scripted.metrics["final_distance"]
    initial = np.linalg.norm(scripted.rollouts[0]["achieved_goal"][0] - DESIRED_GOAL)
    assert initial == pytest.approx(np.linalg.norm([0.2, -0.05, 0.3, -0.05]), abs=2e-3)
    assert scripted.rollouts[0]["achieved_goal"].shape == (101, 4)
