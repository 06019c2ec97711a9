"""Skew-Fit's Visual Pusher (App. C.2.4) and its state version: ids, spaces, goal boxes, reset errors, evaluator."""

from __future__ import annotations

import goalbench.envs  # noqa: F401
import gymnasium as gym
import numpy as np
import pytest
from goalbench.benchmark.registry import protocol_for
from goalbench.benchmark.sawyer_push import SawyerPushRIGProtocol, SawyerPushSkewFitProtocol
from goalbench.envs.sawyer_push import LAYOUTS, MIN_START_SEPARATION, sample_layout_goals
from policies import PolicyMethod, layout_push_policy
from rendering import requires_gl

STATE, STATE_SMOKE = "goalbench/SawyerPushSkewFit-v1", "goalbench/SawyerPushSkewFit-smoke-v1"
IMAGE, IMAGE_SMOKE = "goalbench/VisualPusherSkewFit-v1", "goalbench/VisualPusherSkewFit-smoke-v1"
SKEWFIT = LAYOUTS["skewfit"]
HAND_GOAL_BOX = (np.array([-0.05, 0.55]), np.array([0.05, 0.65]))  # the thesis's 10 × 10 cm
PUCK_GOAL_BOX = (np.array([-0.15, 0.5]), np.array([0.15, 0.7]))  # 30 × 20 cm
START = np.array([0.0, 0.5, 0.0, 0.6])
push_policy = layout_push_policy(SKEWFIT)


def idle_policy(observation: dict[str, np.ndarray]) -> np.ndarray:
    return np.zeros(2)


def inside(points: np.ndarray, box: tuple[np.ndarray, np.ndarray]) -> bool:
    return bool(np.all((points >= box[0]) & (points <= box[1])))


# --- ids and spaces -----------------------------------------------------------------------------------


@pytest.mark.parametrize("task_id,horizon", [(STATE, 50), (STATE_SMOKE, 20)])
def test_state_ids_have_the_documented_spaces_start_step_and_horizon(task_id: str, horizon: int) -> None:
    env = gym.make(task_id)
    task = env.unwrapped
    assert env.spec.max_episode_steps == horizon and task.layout is SKEWFIT
    assert {key: space.shape for key, space in env.observation_space.spaces.items()} == {
        "observation": (4,),
        "achieved_goal": (4,),
        "desired_goal": (4,),
    }
    assert env.action_space == gym.spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
    np.testing.assert_allclose(task.scene.mocap_low[:2], [-0.1, 0.5])
    np.testing.assert_allclose(task.scene.mocap_high[:2], [0.1, 0.7])
    observation, info = env.reset(seed=0)
    np.testing.assert_allclose(observation["observation"], START, atol=0.005)  # the authors' start
    assert set(info) == {"is_success", "hand_distance", "puck_distance"}
    hands = [env.step(np.array([1.0, 0.0], dtype=np.float32))[0]["observation"][:2] for _ in range(4)]
    np.testing.assert_allclose(np.diff(hands, axis=0)[:, 0], 0.02, atol=0.002)  # 2 cm per unit action
    flags = [env.step(np.zeros(2, dtype=np.float32))[2:4] for _ in range(horizon - 4)]
    assert flags == [(False, False)] * (horizon - 5) + [(False, True)]  # truncates at the horizon only
    assert env.observation_space.contains(env.reset(seed=1)[0])
    env.close()


@requires_gl
@pytest.mark.parametrize("task_id,horizon", [(IMAGE, 50), (IMAGE_SMOKE, 20)])
def test_visual_ids_show_48_px_images_over_the_same_state_task(task_id: str, horizon: int) -> None:
    env = gym.make(task_id)
    assert env.spec.max_episode_steps == horizon and env.unwrapped.state_task.layout is SKEWFIT
    image = gym.spaces.Box(0, 255, shape=(48, 48, 3), dtype=np.uint8)
    assert dict(env.observation_space.spaces) == {"observation": image, "achieved_goal": image, "desired_goal": image}
    assert env.action_space == gym.spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
    goal = np.array([0.03, 0.56, -0.12, 0.66])
    observation, _ = env.reset(seed=0, options={"goal": goal})
    assert env.observation_space.contains(observation) and observation["observation"].std() > 0
    np.testing.assert_array_equal(env.unwrapped.evaluation_state()["desired_goal"], goal)
    start_gap = -float(env.unwrapped.compute_reward(observation["achieved_goal"], observation["desired_goal"], None))
    shown, _ = env.reset(seed=0, options={"goal": goal, "start_state": goal})  # the scene set to the goal state
    assert -float(env.unwrapped.compute_reward(shown["achieved_goal"], shown["desired_goal"], None)) < 0.25 * start_gap
    moved, *_ = env.step(np.array([1.0, 1.0], dtype=np.float32))
    assert not np.array_equal(moved["observation"], shown["observation"])
    env.close()


# --- goals ----------------------------------------------------------------------------------------------


def test_goals_are_uniform_over_the_thesis_boxes_with_hand_and_puck_apart() -> None:
    assert (SKEWFIT.hand_goal_box[1] - SKEWFIT.hand_goal_box[0]).tolist() == pytest.approx([0.10, 0.10])
    assert (SKEWFIT.puck_goal_boxes[0][1] - SKEWFIT.puck_goal_boxes[0][0]).tolist() == pytest.approx([0.30, 0.20])
    goals = sample_layout_goals(SKEWFIT, 4000, np.random.default_rng(0))
    assert inside(goals[:, :2], HAND_GOAL_BOX) and inside(goals[:, 2:], PUCK_GOAL_BOX)
    # Uniform (up to the separation rule): the boxes' edges are reached, and both are centred on (0, 0.6).
    low, high = np.r_[HAND_GOAL_BOX[0], PUCK_GOAL_BOX[0]], np.r_[HAND_GOAL_BOX[1], PUCK_GOAL_BOX[1]]
    np.testing.assert_allclose(goals.min(axis=0), low, atol=0.005)
    np.testing.assert_allclose(goals.max(axis=0), high, atol=0.005)
    np.testing.assert_allclose(goals.mean(axis=0), [0.0, 0.6, 0.0, 0.6], atol=0.006)
    assert np.linalg.norm(goals[:, :2] - goals[:, 2:], axis=1).min() >= MIN_START_SEPARATION
    env = gym.make(STATE).unwrapped
    drawn = np.array([env.reset(seed=seed)[0]["desired_goal"] for seed in range(5)])
    assert inside(drawn[:, :2], HAND_GOAL_BOX) and inside(drawn[:, 2:], PUCK_GOAL_BOX)
    assert len({tuple(goal) for goal in drawn}) == 5  # each reset draws its goal
    np.testing.assert_array_equal(drawn[1], env.reset(seed=1)[0]["desired_goal"])
    env.close()


def test_bad_reset_options_are_refused_with_what_is_valid() -> None:
    env = gym.make(STATE).unwrapped
    with pytest.raises(ValueError, match="finite 4-D point"):
        env.reset(options={"goal": [0.0, 0.6]})
    with pytest.raises(ValueError, match="finite 4-D point"):
        env.reset(options={"goal": [0.0, np.nan, 0.1, 0.6]})
    with pytest.raises(ValueError, match=r"the hand XY must lie in x ∈ \[-0.05, 0.05\], y ∈ \[0.55, 0.65\]"):
        env.reset(options={"goal": [0.08, 0.6, -0.1, 0.6]})  # in the authors' 20 cm hand box, not the thesis's
    with pytest.raises(ValueError, match=r"puck XY in x ∈ \[-0.15, 0.15\], y ∈ \[0.50, 0.70\]"):
        env.reset(options={"goal": [0.0, 0.6, 0.18, 0.6]})  # puck goal beyond its 30 cm
    with pytest.raises(ValueError, match=r"the hand XY must lie in x ∈ \[-0.10, 0.10\], y ∈ \[0.50, 0.70\]"):
        env.reset(options={"start_state": [0.0, 0.45, 0.0, 0.6]})  # hand start outside the mocap box
    with pytest.raises(ValueError, match="at least 0.075 m"):
        env.reset(options={"start_state": [0.0, 0.55, 0.0, 0.6]})  # the authors' clipped hand start: on the puck
    with pytest.raises(ValueError, match="at least 0.075 m"):
        env.view_start_for_goal(np.array([0.0, 0.6, 0.03, 0.6]))  # hand on the puck: no goal image shows it
    with pytest.raises(ValueError, match="'present_pucks' must be 1 booleans"):
        env.reset(options={"present_pucks": [1]})
    with pytest.raises(ValueError, match="unknown reset option"):
        env.reset(options={"goals": [0.0, 0.6, 0.1, 0.6]})
    env.close()


# --- evaluator ----------------------------------------------------------------------------------------


def test_evaluator_cases_are_frozen_shared_by_both_versions_and_in_the_boxes() -> None:
    for task_id in (STATE, STATE_SMOKE, IMAGE, IMAGE_SMOKE):
        protocol = protocol_for(task_id)
        assert isinstance(protocol, SawyerPushSkewFitProtocol)
        assert protocol.horizon == gym.spec(task_id).max_episode_steps
        protocol.verify()  # the cases match the stored hash
    cases = SawyerPushSkewFitProtocol(STATE).cases()
    assert cases["goals"].shape == (50, 4) and len(set(cases["episode_seeds"].tolist())) == 50
    np.testing.assert_array_equal(cases["goals"], SawyerPushSkewFitProtocol(IMAGE).cases()["goals"])
    np.testing.assert_array_equal(cases["start_states"], np.tile(START, (50, 1)))
    assert inside(cases["goals"][:, :2], HAND_GOAL_BOX) and inside(cases["goals"][:, 2:], PUCK_GOAL_BOX)
    assert np.linalg.norm(cases["goals"][:, :2] - cases["goals"][:, 2:], axis=1).min() >= MIN_START_SEPARATION
    assert SawyerPushSkewFitProtocol(STATE).content_hash() != SawyerPushSkewFitProtocol(STATE_SMOKE).content_hash()
    with pytest.raises(ValueError, match="valid task ids"):
        SawyerPushSkewFitProtocol("goalbench/SawyerPushRIG-v1")
    with pytest.raises(ValueError, match="valid task ids"):
        SawyerPushRIGProtocol(STATE)


def test_a_scripted_pusher_beats_standing_still_on_the_puck_distance() -> None:
    """Measured on the 50 test goals: scripted puck distance 0.020 m (46 of 50 within 4 cm), idle 0.113 m."""
    protocol = SawyerPushSkewFitProtocol(STATE)
    idle = protocol.evaluate(PolicyMethod(idle_policy))
    pushed = protocol.evaluate(PolicyMethod(push_policy))
    assert {"puck_distance", "hand_distance", "final_distance"} <= set(pushed.metrics)
    assert "normalised_final_distance" not in pushed.metrics  # metres, as the thesis reports
    goals = protocol.cases()["goals"]
    # Idle, the puck stays at its start: its distance is the goal's distance from (0, 0.6).
    np.testing.assert_allclose(
        idle.artifacts["per_episode/puck_distance"], np.linalg.norm(goals[:, 2:] - START[2:], axis=1), atol=0.005
    )
    assert pushed.metrics["puck_distance"] < 0.3 * idle.metrics["puck_distance"], (pushed.metrics, idle.metrics)
    assert np.mean(pushed.artifacts["per_episode/puck_distance"] < 0.04) > 0.8
    assert pushed.rollouts[0]["achieved_goal"].shape == (51, 4)  # path length 50


def test_the_evaluator_is_deterministic() -> None:
    first = SawyerPushSkewFitProtocol(STATE_SMOKE).evaluate(PolicyMethod(push_policy))
    second = SawyerPushSkewFitProtocol(STATE_SMOKE).evaluate(PolicyMethod(push_policy))
    assert first.metrics == second.metrics
    for key, value in first.artifacts.items():
        np.testing.assert_array_equal(value, second.artifacts[key])
    for one, other in zip(first.rollouts, second.rollouts, strict=True):
        np.testing.assert_array_equal(one["achieved_goal"], other["achieved_goal"])


@requires_gl
def test_the_visual_evaluator_scores_ground_truth_states_as_the_state_one() -> None:
    state = SawyerPushSkewFitProtocol(STATE_SMOKE).evaluate(PolicyMethod(idle_policy))
    image = SawyerPushSkewFitProtocol(IMAGE_SMOKE).evaluate(PolicyMethod(idle_policy))
    for key in ("puck_distance", "hand_distance", "final_distance"):
        np.testing.assert_allclose(
            image.artifacts[f"per_episode/{key}"], state.artifacts[f"per_episode/{key}"], atol=1e-9
        )
    assert image.rollouts[0]["goal_image"].shape == (48, 48, 3)
    assert image.artifacts["rollout_strips"].shape[2:] == (48, 48, 3)
