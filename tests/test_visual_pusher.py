"""RIG's Visual Pusher and its state version: the authors' layout, separated goals, goal images, the evaluator."""

from __future__ import annotations

import goalbench.envs  # noqa: F401
import gymnasium as gym
import numpy as np
import pytest
from goalbench.benchmark.sawyer_push import SawyerPushRIGProtocol, SawyerPushTwoPucksProtocol, variable_object_cases
from goalbench.envs.sawyer_push import LAYOUTS, MIN_START_SEPARATION, sample_layout_goals
from policies import PolicyMethod, layout_push_policy
from rendering import requires_gl

STATE = "goalbench/SawyerPushRIG-v1"
IMAGE = "goalbench/VisualPusher-v1"
RIG = LAYOUTS["rig"]


rig_push_policy = layout_push_policy(RIG)


def test_the_authors_start_and_step_size():
    env = gym.make(STATE).unwrapped
    observation, _ = env.reset(seed=0)
    np.testing.assert_allclose(observation["observation"], [0.0, 0.5, 0.0, 0.6], atol=0.005)
    hands = [env.step(np.array([1.0, 0.0]))[0]["observation"][:2] for _ in range(5)]
    np.testing.assert_allclose(np.diff(hands, axis=0)[1:, 0], 0.02, atol=0.002)
    assert env.desired_goal is None  # each reset draws its goal


def test_goals_lie_in_their_boxes_apart_from_each_other_and_each_reset_draws_one():
    goals = sample_layout_goals(RIG, 4000, np.random.default_rng(0))
    assert np.all(goals[:, :2] >= RIG.hand_goal_box[0]) and np.all(goals[:, :2] <= RIG.hand_goal_box[1])
    assert np.all(goals[:, 2:] >= RIG.puck_goal_boxes[0][0]) and np.all(goals[:, 2:] <= RIG.puck_goal_boxes[0][1])
    assert np.linalg.norm(goals[:, :2] - goals[:, 2:], axis=1).min() >= MIN_START_SEPARATION
    env = gym.make(STATE).unwrapped
    first = env.reset(seed=1)[0]["desired_goal"]
    assert not np.array_equal(first, env.reset(seed=2)[0]["desired_goal"])
    np.testing.assert_array_equal(first, env.reset(seed=1)[0]["desired_goal"])
    with pytest.raises(ValueError, match="at least 0.075 m"):
        env.view_start_for_goal(np.array([0.0, 0.6, 0.02, 0.6]))  # hand on the puck: no image can show it


@requires_gl
def test_goal_image_is_the_view_of_the_goal_state():
    env = gym.make(IMAGE).unwrapped
    goal = np.array([0.04, 0.56, -0.12, 0.66])
    observation, _ = env.reset(seed=0, options={"goal": goal})
    assert observation["desired_goal"].shape == (84, 84, 3)
    start_gap = -float(env.compute_reward(observation["achieved_goal"], observation["desired_goal"], None))
    shown, _ = env.reset(seed=0, options={"goal": goal, "start_state": goal})  # the live sim set to the goal state
    assert -float(env.compute_reward(shown["achieved_goal"], shown["desired_goal"], None)) < 0.25 * start_gap


def test_evaluator_reports_ground_truth_hand_and_puck_distances():
    protocol = SawyerPushRIGProtocol("goalbench/SawyerPushRIG-smoke-v1")
    protocol.verify()
    goals = protocol.cases()["goals"]
    np.testing.assert_array_equal(goals, SawyerPushRIGProtocol("goalbench/VisualPusher-smoke-v1").cases()["goals"])
    idle = protocol.evaluate(PolicyMethod(lambda o: np.zeros(2)))
    np.testing.assert_allclose(
        idle.artifacts["per_episode/puck_distance"], np.linalg.norm(goals[:, 2:] - [0.0, 0.6], axis=1), atol=0.005
    )
    np.testing.assert_allclose(
        idle.artifacts["per_episode/hand_distance"], np.linalg.norm(goals[:, :2] - [0.0, 0.5], axis=1), atol=0.005
    )


def test_evaluator_separates_a_scripted_pusher_from_an_idle_hand():
    protocol = SawyerPushRIGProtocol(STATE)
    idle = protocol.evaluate(PolicyMethod(lambda o: np.zeros(2))).metrics["puck_distance"]
    pushed = protocol.evaluate(PolicyMethod(rig_push_policy)).metrics["puck_distance"]
    assert pushed < 0.7 * idle, (pushed, idle)


TWO = "goalbench/SawyerPushTwoPucks-v1"


def test_two_pucks_start_and_aim_in_their_own_halves_apart_from_each_other_and_the_hand():
    env = gym.make(TWO).unwrapped
    assert env.observation_space["observation"].shape == (6,) and env.pucks == ["puck_1", "puck_2"]
    starts = []
    for seed in range(6):
        observation, info = env.reset(seed=seed)
        state, goal = observation["observation"], observation["desired_goal"]
        assert state[2] <= 0.005 and state[4] >= -0.005  # puck 1 left of x = 0, puck 2 right of it
        assert goal[2] <= 0.0 and goal[4] >= 0.0
        np.testing.assert_allclose(state[:2], [0.0, 0.5], atol=0.005)
        assert set(info) == {"is_success", "hand_distance", "puck_1_distance", "puck_2_distance"}
        starts.append(state[2:])
    assert len({tuple(np.round(start, 3)) for start in starts}) == 6  # each reset places the pucks anew
    goals = sample_layout_goals(LAYOUTS["rig_two_pucks"], 2000, np.random.default_rng(0))
    assert np.linalg.norm(goals[:, 2:4] - goals[:, 4:6], axis=1).min() >= 0.09
    with pytest.raises(ValueError, match=r"puck_2 XY in x ∈ \[0.00, 0.20\]"):
        env.reset(options={"goal": np.array([0.0, 0.6, -0.1, 0.6, -0.1, 0.7])})  # puck 2's goal in the left half


def test_two_puck_evaluator_pins_random_starts_and_reports_each_puck():
    protocol = SawyerPushTwoPucksProtocol("goalbench/SawyerPushTwoPucks-smoke-v1")
    protocol.verify()
    cases = protocol.cases()
    assert cases["start_states"].shape == (5, 6) and len(np.unique(cases["start_states"][:, 2])) == 5
    idle = protocol.evaluate(PolicyMethod(lambda o: np.zeros(2)))
    for index in (1, 2):
        expected = np.linalg.norm(
            cases["goals"][:, 2 * index : 2 * index + 2] - cases["start_states"][:, 2 * index : 2 * index + 2], axis=1
        )
        np.testing.assert_allclose(idle.artifacts[f"per_episode/puck_{index}_distance"], expected, atol=0.005)


def orange_pixels(image: np.ndarray) -> int:
    """Pixels of puck 2's colour (orange)."""
    red, green, blue = (image[..., channel].astype(int) for channel in range(3))
    return int(np.sum((red > 170) & (green > 80) & (green < 170) & (blue < 80)))


@requires_gl
def test_an_absent_puck_is_invisible_touches_nothing_and_adds_no_distance():
    env = gym.make("goalbench/VisualMultiObjectPusher-v1").unwrapped
    goal = np.array([0.0, 0.62, -0.12, 0.56, 0.13, 0.55])
    start = np.array([0.0, 0.5, -0.1, 0.66, 0.1, 0.62])
    observation, _ = env.reset(seed=0, options={"goal": goal, "start_state": start})
    assert orange_pixels(observation["observation"]) > 10 and orange_pixels(observation["desired_goal"]) > 10
    observation, info = env.reset(
        seed=0, options={"goal": goal, "start_state": start, "present_pucks": np.array([True, False])}
    )
    assert orange_pixels(observation["observation"]) == 0 and orange_pixels(observation["desired_goal"]) == 0
    assert info["puck_2_distance"] == 0.0 and info["puck_1_distance"] > 0.0
    for _ in range(12):  # the hand sweeps through where puck 2 is; it stays put
        env.step(np.array([1.0, 1.0], dtype=np.float32))
    state = env.evaluation_state()
    np.testing.assert_allclose(state["achieved_goal"][4:], start[4:], atol=1e-6)
    assert env.goal_distance(state["achieved_goal"], state["desired_goal"])["puck_2"] == pytest.approx(0.0, abs=1e-6)
    observation, _ = env.reset(seed=0, options={"goal": goal, "start_state": start})  # shown again
    assert orange_pixels(observation["observation"]) > 10
    with pytest.raises(ValueError, match="'present_pucks' must be 2 booleans"):
        env.reset(options={"present_pucks": [1, 0]})


def test_variable_object_episodes_hold_0_1_or_2_pucks_and_report_per_object_distances():
    protocol = SawyerPushTwoPucksProtocol("goalbench/SawyerPushTwoPucks-v1")
    protocol.verify()
    cases = variable_object_cases(protocol)
    counts = cases["present_pucks"].sum(axis=1)
    assert np.bincount(counts).tolist() == [17, 17, 16] and cases["goals"].shape == (50, 6)
    idle = protocol.evaluate(PolicyMethod(lambda o: np.zeros(2)))
    metrics, artifacts = idle.metrics, idle.artifacts
    assert {"object_distance", "variable_objects/object_distance", "variable_objects/final_distance"} <= set(metrics)
    # Idle, each episode's distance is the distance from the start state: absent pucks count as zero.
    expected_final = []
    for goal, start, present in zip(cases["goals"], cases["start_states"], cases["present_pucks"]):
        gaps = [np.linalg.norm(goal[:2] - start[:2])] + [
            np.linalg.norm(goal[2 + 2 * i : 4 + 2 * i] - start[2 + 2 * i : 4 + 2 * i]) for i in range(2) if present[i]
        ]
        expected_final.append(np.mean(gaps))
    np.testing.assert_allclose(artifacts["variable_objects/per_episode/object_distance"], expected_final, atol=0.005)


def test_fig_c3_easier_pusher_has_three_quarters_of_the_lateral_goal_space():
    easy, full = LAYOUTS["rig_easy"], LAYOUTS["rig"]
    for part in range(2):
        width = lambda box: box[1][0] - box[0][0]
        boxes = (easy.hand_goal_box, easy.puck_goal_boxes[0]), (full.hand_goal_box, full.puck_goal_boxes[0])
        assert width(boxes[0][part]) == pytest.approx(0.75 * width(boxes[1][part]))
    goals = gym.make("goalbench/SawyerPushRIGEasy-v1").unwrapped.sample_goals(500, np.random.default_rng(0))
    assert np.abs(goals[:, 0]).max() <= 0.0375 and np.abs(goals[:, 2]).max() <= 0.15
    SawyerPushRIGProtocol("goalbench/VisualPusherEasy-v1").verify()
