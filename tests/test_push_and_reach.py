"""Tests for LEAP's Push and Reach (thesis §4.2.2, App. D.2.2; Figs 4.6, D.6): the "leap" pusher layout, its invisible
puck walls, random training episodes, 84 px images and the fixed evaluator of its five hard scenarios."""

from __future__ import annotations

import goalbench.envs  # noqa: F401
import gymnasium as gym
import numpy as np
import pytest
from goalbench.benchmark.push_and_reach import SCENARIOS, PushAndReachProtocol
from goalbench.envs.image_goal import ImageGoalEnv
from goalbench.envs.sawyer_push import LAYOUTS, LEAP_HAND_BOX, LEAP_PUCK_BOX, SawyerPushEnv, separated
from policies import PolicyMethod, layout_push_policy, random_actions

TASK, SMOKE = "goalbench/SawyerPushAndReach-v1", "goalbench/SawyerPushAndReach-smoke-v1"
IMAGE, IMAGE_SMOKE = "goalbench/VisualPushAndReach-v1", "goalbench/VisualPushAndReach-smoke-v1"
SCRIPTED = layout_push_policy(LAYOUTS["leap"], reach=True)


def _task(task_id: str = TASK) -> SawyerPushEnv:
    return gym.make(task_id).unwrapped


def _inside(points: np.ndarray, box: tuple[np.ndarray, np.ndarray], slack: float = 1e-3) -> bool:
    return bool(np.all(points >= box[0] - slack) and np.all(points <= box[1] + slack))


def test_ids_horizons_images_and_random_training_episodes():
    for task_id, horizon in ((TASK, 100), (SMOKE, 20), (IMAGE, 100), (IMAGE_SMOKE, 20)):
        assert gym.spec(task_id).max_episode_steps == horizon
    image = gym.make(IMAGE).observation_space
    assert all(image[key].shape == (84, 84, 3) and image[key].dtype == np.uint8 for key in image.spaces)
    task = _task()
    assert task.layout.action_scale == 0.02
    starts, goals = [], []
    for seed in range(10):  # training: random starts and goals, hand and puck apart
        observation, _ = task.reset(seed=seed)
        starts.append(observation["observation"])
        goals.append(observation["desired_goal"])
    for states in (np.array(starts), np.array(goals)):
        assert (
            np.all(separated(states))
            and _inside(states[:, :2], LEAP_HAND_BOX)
            and _inside(states[:, 2:], LEAP_PUCK_BOX)
        )
        assert np.ptp(states[:, 0]) > 0.15 and np.ptp(states[:, 2]) > 0.1  # spread over the 40 cm workspace


def test_invisible_walls_hold_the_puck_but_not_the_hand():
    task = _task()
    task.reset(seed=0, options={"start_state": [-0.04, 0.6, 0.05, 0.6], "goal": [0.0, 0.52, 0.0, 0.6]})
    pushed = []
    for _ in range(25):  # push the puck right, into the wall at x = 0.145 + its radius
        task.step(np.array([1.0, 0.0], dtype=np.float32))
        pushed.append(task._state()[2])
    assert max(pushed) < LEAP_PUCK_BOX[1][0] + 0.025 and pushed[-1] == pytest.approx(LEAP_PUCK_BOX[1][0], abs=0.002)
    task.reset(seed=0, options={"start_state": [0.0, 0.52, 0.0, 0.6], "goal": [0.0, 0.52, 0.0, 0.6]})
    for action in ([1.0, 0.0], [0.0, 1.0]):  # the hand passes the walls to the workspace's far corner
        for _ in range(15):
            task.step(np.array(action, dtype=np.float32))
    np.testing.assert_allclose(task._state()[:2], [0.2, 0.7], atol=0.003)
    frame = task.scene.render_view(84, 84, task.view_camera)
    assert frame.shape == (84, 84, 3)  # the walls are invisible: only the table, the hand and the puck
    hidden = task.scene.model.geom_rgba[[task.scene.model.geom(f"puck_wall_{i}").id for i in range(4)], 3]
    np.testing.assert_array_equal(hidden, np.zeros(4))


def test_bad_input_names_the_value_and_the_valid_range():
    task = _task()
    with pytest.raises(ValueError, match=r"'goal' \[0.0, 0.6, 0.3, 0.6\] is outside its region.*x ∈ \[-0.14, 0.14\]"):
        task.reset(options={"goal": [0.0, 0.6, 0.3, 0.6]})
    with pytest.raises(ValueError, match=r"x ∈ \[-0.20, 0.20\], y ∈ \[0.50, 0.70\]"):
        task.reset(options={"start_state": [0.25, 0.6, 0.0, 0.6]})
    with pytest.raises(ValueError, match="needs at least 0.075 m"):
        task.reset(options={"start_state": [0.0, 0.6, 0.0, 0.6]})
    task.reset(seed=0)
    with pytest.raises(ValueError, match=r"shape \(2,\)"):
        task.step(np.zeros(3))


def test_evaluation_cases_are_the_five_hard_scenarios():
    cases = PushAndReachProtocol(TASK).cases()
    assert cases["start_states"].shape == cases["goals"].shape == (20, 4) and len(cases["episode_seeds"]) == 20
    np.testing.assert_array_equal(cases["start_states"][:5], SCENARIOS[:, 0])
    np.testing.assert_array_equal(cases["goals"][5:10], SCENARIOS[:, 1])
    for start, goal in SCENARIOS:
        assert separated(start) and separated(goal)
        assert _inside(start[2:], LEAP_PUCK_BOX) and _inside(goal[2:], LEAP_PUCK_BOX)
        assert np.sign(start[0]) != np.sign(goal[0])  # the hand crosses the workspace
        assert np.linalg.norm(start[2:] - goal[2:]) >= 0.12  # the puck moves at least 12 cm
    assert len(PushAndReachProtocol(IMAGE_SMOKE).cases()["goals"]) == 5
    np.testing.assert_array_equal(PushAndReachProtocol(IMAGE).cases()["goals"], cases["goals"])


def test_evaluator_separates_the_scripted_push_and_reach_from_random_and_greedy_policies():
    """The scripted pusher (around the puck, push it onto its goal, then round the puck to the hand goal) succeeds on
    all five scenarios with a final distance under 2 cm (by step 60 of 100); random actions reach none (0.36 m);
    reaching straight for the hand goal, the greedy behaviour of claim C-4.6d, gets the hand there but not the puck."""
    protocol = PushAndReachProtocol(TASK)
    protocol.verify()
    cases = protocol.cases()
    protocol.cases = lambda: {key: value[:5] for key, value in cases.items()}  # each scenario once: deterministic
    scripted = protocol.evaluate(PolicyMethod(SCRIPTED))
    random = protocol.evaluate(PolicyMethod(random_actions(2, seed=0))).metrics
    greedy = protocol.evaluate(
        PolicyMethod(lambda o: np.clip((o["desired_goal"][:2] - o["observation"][:2]) / 0.02, -1.0, 1.0))
    ).metrics
    assert scripted.metrics["success_final"] == 1.0 and scripted.metrics["final_distance"] < 0.02
    np.testing.assert_array_equal(scripted.artifacts["per_episode/success_final"], np.ones(5))
    assert random["success_final"] == 0.0 and random["final_distance"] > 0.25 and random["puck_distance"] > 0.15
    assert greedy["hand_distance"] < 0.01 and greedy["success_final"] == 0.0 and greedy["puck_distance"] > 0.15


def test_success_is_the_puck_within_6_cm_whatever_the_hand():
    protocol = PushAndReachProtocol(SMOKE)
    protocol.cases = lambda: {
        "start_states": np.array([[0.18, 0.52, 0.05, 0.6], [0.18, 0.52, 0.12, 0.6]]),
        "goals": np.array([[-0.18, 0.68, 0.0, 0.6], [-0.18, 0.68, 0.0, 0.6]]),
        "episode_seeds": np.array([0, 1]),
    }
    result = protocol.evaluate(PolicyMethod(lambda observation: np.zeros(2)))
    np.testing.assert_array_equal(result.artifacts["per_episode/success_final"], [1.0, 0.0])  # puck 5 / 12 cm off
    assert np.all(result.artifacts["per_episode/hand_distance"] > 0.35)


def test_the_image_version_is_scored_on_ground_truth_with_84_px_goal_images():
    visual = gym.make(IMAGE_SMOKE).unwrapped
    assert isinstance(visual, ImageGoalEnv)
    start, goal = SCENARIOS[0]
    observation, _ = visual.reset(seed=0, options={"start_state": start, "goal": goal})
    assert observation["observation"].shape == observation["desired_goal"].shape == (84, 84, 3)
    assert np.abs(observation["observation"].astype(int) - observation["desired_goal"]).max() > 50
    random = PushAndReachProtocol(IMAGE_SMOKE).evaluate(PolicyMethod(random_actions(2, seed=0))).metrics
    state_random = PushAndReachProtocol(SMOKE).evaluate(PolicyMethod(random_actions(2, seed=0))).metrics
    assert random["final_distance"] == pytest.approx(state_random["final_distance"]) and random["success_final"] == 0.0
