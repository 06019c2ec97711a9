"""Sawyer Pickup and Visual Pickup: grasping in the y-z plane, presampled goals, goal images, the fixed evaluator."""

from __future__ import annotations

import goalbench.envs  # noqa: F401
import gymnasium as gym
import numpy as np
import pytest
from goalbench.benchmark.sawyer_presampled import SawyerPickupProtocol
from goalbench.envs.goal_sets import GOAL_SETS, load_goal_set
from goalbench.envs.sawyer_pickup import (
    HAND_HIGH,
    HAND_LOW,
    PICKUP_HEIGHT,
    START_STATE,
    TABLE_OBJECT_Z,
    drive_to_goals,
    drive_to_test_goals,
    held,
)
from policies import AgentMethod, PolicyMethod, ScriptedPickupAgent
from rendering import requires_gl

STATE = "goalbench/SawyerPickup-v1"
IMAGE = "goalbench/VisualPickup-v1"


def test_the_claws_pick_the_object_up_and_hold_it():
    env = gym.make(STATE).unwrapped
    observation, _ = env.reset(options={"goal": START_STATE})
    np.testing.assert_allclose(observation["achieved_goal"], START_STATE, atol=0.005)
    for _ in range(4):
        observation, *_ = env.step(np.array([0.0, -1.0, -1.0]))
    for _ in range(4):
        observation, *_ = env.step(np.array([0.0, 0.0, 1.0]))
    assert observation["observation"][4] < 0.03  # the claws closed on it
    for _ in range(4):
        observation, _, _, _, info = env.step(np.array([0.5, 1.0, 1.0]))
    for _ in range(10):
        observation, _, _, _, info = env.step(np.array([0.0, 0.0, 1.0]))
    assert info["picked_up"] and observation["achieved_goal"][3] > 0.07
    assert abs(observation["achieved_goal"][2] - observation["achieved_goal"][0]) < 0.01  # in the hand
    for _ in range(5):
        observation, _, _, _, info = env.step(np.array([0.0, 0.0, -1.0]))
    assert not info["picked_up"] and observation["achieved_goal"][3] < TABLE_OBJECT_Z + 0.003  # dropped


def test_the_object_stays_in_the_y_z_plane_and_the_hand_in_its_box():
    env = gym.make(STATE).unwrapped
    env.reset(options={"goal": START_STATE})
    for _ in range(10):
        observation, *_ = env.step(np.array([1.0, -1.0, -1.0]))  # sweeps the object along the table
    np.testing.assert_allclose(observation["achieved_goal"][:2], [HAND_HIGH[0], HAND_LOW[1]], atol=0.01)
    assert env.scene.body_position("object")[0] == 0.0
    with pytest.raises(ValueError, match="dy, dz, gripper"):
        env.step(np.zeros(2))


def test_bad_reset_options_are_refused_with_what_is_valid():
    env = gym.make(STATE).unwrapped
    with pytest.raises(ValueError, match="on or above the table"):
        env.reset(options={"goal": START_STATE, "start_state": np.r_[START_STATE[:2], 0.9, 0.02]})
    with pytest.raises(ValueError, match="outside the hand box"):
        env.reset(options={"goal": np.r_[0.8, START_STATE[1:]]})


def test_goal_sets_are_stored_with_their_hashes_regenerate_exactly_and_split_75_25():
    train, test = load_goal_set("sawyer_pickup_train"), load_goal_set("sawyer_pickup_test")
    np.testing.assert_allclose(drive_to_goals(4, GOAL_SETS["sawyer_pickup_train"].seed), train[:4], atol=1e-9)
    np.testing.assert_allclose(drive_to_test_goals(4, GOAL_SETS["sawyer_pickup_test"].seed), test[:4], atol=1e-9)
    in_air = np.array([held(goal) for goal in test])
    assert in_air.sum() == 75 and np.all(test[in_air, 3] > PICKUP_HEIGHT)
    assert np.all(np.abs(test[~in_air, 3] - TABLE_OBJECT_Z) < 0.003)
    assert 0.7 < np.mean([held(goal) for goal in train]) < 0.8


def test_a_reset_to_a_goal_reproduces_it_and_keeps_a_held_object_in_the_hand():
    env = gym.make(STATE).unwrapped
    for goal in load_goal_set("sawyer_pickup_test")[:12]:
        observation, _ = env.reset(options={"goal": goal, "start_state": env.view_start_for_goal(goal)})
        np.testing.assert_allclose(observation["achieved_goal"], goal, atol=0.003)
        if held(goal):
            for _ in range(5):
                observation, *_ = env.step(np.array([0.0, 0.0, 1.0]))
            assert observation["achieved_goal"][3] > PICKUP_HEIGHT


def test_the_evaluator_scores_a_scripted_picker_far_better_than_standing_still():
    protocol = SawyerPickupProtocol(STATE)
    protocol.verify()
    scripted = protocol.evaluate(AgentMethod(ScriptedPickupAgent)).metrics
    still = protocol.evaluate(PolicyMethod(lambda observation: np.zeros(3))).metrics
    assert scripted["object_distance"] < 0.02 and still["object_distance"] > 0.04
    assert set(scripted) >= {"final_distance", "object_distance", "hand_distance", "success_final"}


@requires_gl
def test_visual_pickup_shows_the_goal_state():
    env = gym.make(IMAGE).unwrapped
    goals = load_goal_set("sawyer_pickup_test")
    observation, _ = env.reset(options={"goal": goals[0], "start_state": goals[0]})
    assert observation["observation"].shape == (48, 48, 3)
    np.testing.assert_array_equal(observation["observation"], observation["desired_goal"])
    lifted, on_table = goals[0], goals[3]
    assert held(lifted) and not held(on_table)
    assert np.abs(env.goal_image(lifted).astype(int) - env.goal_image(on_table).astype(int)).sum() > 0
