"""Sawyer Door and Visual Door: the hooked hand opens the door, presampled goals, goal images, the fixed evaluator."""

from __future__ import annotations

import goalbench.envs  # noqa: F401
import gymnasium as gym
import numpy as np
import pytest
from goalbench.benchmark.sawyer_presampled import SawyerDoorProtocol
from goalbench.envs import sawyer_door
from goalbench.envs.core import reset_for_next_episode
from goalbench.envs.goal_sets import GOAL_SETS, load_goal_set
from goalbench.envs.sawyer_door import HAND_HIGH, HAND_LOW, START_STATE, drive_to_goals
from policies import AgentMethod, PolicyMethod
from rendering import requires_gl

STATE = "goalbench/SawyerDoor-v1"
IMAGE = "goalbench/VisualDoor-v1"
RESET_FREE = ["goalbench/SawyerDoorResetFree-smoke-v1", "goalbench/VisualDoorResetFree-smoke-v1"]


class ScriptedDoorAgent:
    """Opens the door to the goal angle as the goal sets' drive does (hook, pull, lift), then goes to the hand goal."""

    def reset(self, observation: dict[str, np.ndarray], horizon: int) -> None:
        self.phase = "lower"
        self.lift_steps = 0

    def act(self, observation: dict[str, np.ndarray]) -> np.ndarray:
        state, goal = observation["observation"], observation["desired_goal"]
        if self.phase == "lower":
            if state[2] > sawyer_door._HOOK_HEIGHT + 0.005:
                return np.array([0.0, 0.0, -1.0])
            self.phase = "pull"
        if self.phase == "pull":
            remaining = goal[3] - state[3]
            if remaining > 0.0:
                return sawyer_door._PULL_ACTION * np.clip(remaining / sawyer_door._PULL_SLOWDOWN, 0.25, 1.0)
            self.phase = "lift"
        if self.phase == "lift" and self.lift_steps < 4:
            self.lift_steps += 1
            return np.array([0.0, 0.0, 1.0])
        return np.clip((goal[:3] - state[:3]) / sawyer_door.ACTION_SCALE, -1.0, 1.0)


def test_the_hook_pulls_the_door_open_and_the_door_keeps_its_angle():
    env = gym.make(STATE).unwrapped
    observation, _ = env.reset(options={"goal": START_STATE})
    np.testing.assert_allclose(observation["observation"], START_STATE, atol=0.005)
    for _ in range(2):
        observation, *_ = env.step(np.array([0.0, 0.0, -1.0]))
    for _ in range(20):
        observation, *_ = env.step(np.array([0.3, -1.0, 0.0]))
    assert observation["observation"][3] > 0.7  # measured 0.82
    for _ in range(4):
        env.step(np.array([0.0, 0.0, 1.0]))
    for _ in range(30):  # released, it coasts back a little (hinge damping 0.1: a time constant of about 2 s)
        env.step(np.zeros(3))
    opened = env.evaluation_state()["door_angle"][0]
    for _ in range(10):
        observation, *_ = env.step(np.zeros(3))
    assert opened > 0.7 and abs(observation["observation"][3] - opened) < 0.005  # no spring: it stays open


def test_without_the_hook_the_hand_does_not_open_the_door():
    env = gym.make(STATE).unwrapped
    env.reset(options={"goal": START_STATE})
    for _ in range(20):  # at the start height the hook's tip passes above the handle
        observation, *_ = env.step(np.array([0.3, -1.0, 0.0]))
    assert observation["observation"][3] < 0.01


def test_the_arm_has_a_hook_and_no_claws():
    scene = gym.make(STATE).unwrapped.scene
    model = scene.model
    for body in ("rightclaw", "leftclaw", "rightpad", "leftpad"):
        geoms = np.flatnonzero(model.geom_bodyid == model.body(body).id)
        assert np.all(model.geom_rgba[geoms, 3] == 0) and np.all(model.geom_contype[geoms] == 0)
    tip = scene.data.geom_xpos[model.geom("hook_tip").id]
    np.testing.assert_allclose(tip - scene.hand_position(), [0.0, 0.065, -0.03], atol=0.01)


def test_hand_stays_in_its_box_and_actions_are_checked():
    env = gym.make(STATE).unwrapped
    env.reset(options={"goal": START_STATE})
    for _ in range(15):
        observation, *_ = env.step(np.array([-1.0, -1.0, 1.0]))
    np.testing.assert_allclose(observation["observation"][:3], [HAND_LOW[0], HAND_LOW[1], HAND_HIGH[2]], atol=0.01)
    with pytest.raises(ValueError, match="shape \\(3,\\)"):
        env.step(np.zeros(2))


def test_bad_reset_options_are_refused_with_what_is_valid():
    env = gym.make(STATE).unwrapped
    with pytest.raises(ValueError, match="outside the hinge's range"):
        env.reset(options={"goal": START_STATE, "start_state": np.r_[START_STATE[:3], 1.5]})
    with pytest.raises(ValueError, match="outside the hand box"):
        env.reset(options={"goal": np.r_[0.3, START_STATE[1:]]})
    with pytest.raises(ValueError, match="valid options"):
        env.reset(options={"door": 0.3})


def test_goal_sets_are_stored_with_their_hashes_and_regenerate_exactly():
    for name in ("sawyer_door_train", "sawyer_door_test"):
        states = load_goal_set(name)
        assert states.shape == (GOAL_SETS[name].size, 4)
        np.testing.assert_allclose(drive_to_goals(3, GOAL_SETS[name].seed), states[:3], atol=1e-9)
    angles = load_goal_set("sawyer_door_train")[:, 3]
    assert angles.min() < 0.05 and angles.max() > 0.7  # spread over the thesis's [0, 0.83]
    assert np.histogram(angles, bins=4, range=(0.0, 0.8))[0].min() > 100


def test_every_test_goal_is_a_state_a_reset_reproduces():
    env = gym.make(STATE).unwrapped
    for goal in load_goal_set("sawyer_door_test"):
        observation, _ = env.reset(options={"goal": goal, "start_state": env.view_start_for_goal(goal)})
        np.testing.assert_allclose(observation["achieved_goal"], goal, atol=0.005)


def test_the_evaluator_scores_a_scripted_opener_far_better_than_standing_still():
    protocol = SawyerDoorProtocol(STATE)
    protocol.verify()
    scripted = protocol.evaluate(AgentMethod(ScriptedDoorAgent)).metrics
    still = protocol.evaluate(PolicyMethod(lambda observation: np.zeros(3))).metrics
    assert scripted["angle_distance"] < 0.06 and still["angle_distance"] > 0.25
    assert scripted["hand_distance"] < 0.03
    assert set(scripted) >= {"final_distance", "angle_distance", "hand_distance", "success_final"}


@requires_gl
def test_visual_door_shows_the_goal_state_and_the_door_angle():
    env = gym.make(IMAGE).unwrapped
    goals = load_goal_set("sawyer_door_test")
    closed, opened = goals[np.argmin(goals[:, 3])], goals[np.argmax(goals[:, 3])]
    observation, _ = env.reset(options={"goal": opened, "start_state": opened})
    assert observation["observation"].shape == (48, 48, 3)
    np.testing.assert_array_equal(observation["observation"], observation["desired_goal"])
    difference = np.abs(env.goal_image(closed).astype(int) - env.goal_image(opened).astype(int))
    assert (difference.sum(axis=-1) > 60).mean() > 0.05  # the door's swing is plainly visible


def _pull_the_door_open(env) -> np.ndarray:
    """Hook the handle and pull (12 steps); the state reached, with the door well open."""
    for _ in range(2):
        env.step(np.array([0.0, 0.0, -1.0]))
    for _ in range(10):
        env.step(np.array([0.3, -1.0, 0.0]))
    state = env.unwrapped.evaluation_state()["achieved_goal"]
    assert state[3] > 0.3
    return state


@pytest.mark.parametrize("task_id", RESET_FREE)
def test_the_reset_free_door_keeps_hand_and_door_and_only_draws_a_new_goal(task_id):
    env = gym.make(task_id).unwrapped
    assert env.reset_free
    env.reset(seed=0)
    left = _pull_the_door_open(env)
    goal = env.evaluation_state()["desired_goal"]
    env.reset()  # unseeded: the reset-free protocol
    # Nothing moved (positions are recomputed from the same joint state: MuJoCo's step reports them from before
    # its last integration, a fraction of a millimetre behind).
    np.testing.assert_allclose(env.evaluation_state()["achieved_goal"], left, atol=1e-3)
    assert not np.array_equal(env.evaluation_state()["desired_goal"], goal)
    env.reset(options={"start_state": START_STATE})  # the evaluator's reset is a real one
    np.testing.assert_allclose(env.evaluation_state()["achieved_goal"], START_STATE, atol=0.005)


@pytest.mark.parametrize("task_id", RESET_FREE)
def test_a_seeded_reset_of_the_reset_free_door_starts_over_as_a_fresh_env(task_id):
    fresh = gym.make(task_id).unwrapped
    expected, _ = fresh.reset(seed=7)
    env = gym.make(task_id).unwrapped
    env.reset(seed=0)
    _pull_the_door_open(env)
    observation, _ = env.reset(seed=7)
    for key in expected:
        np.testing.assert_array_equal(observation[key], expected[key])
    np.testing.assert_array_equal(env.evaluation_state()["achieved_goal"], fresh.evaluation_state()["achieved_goal"])


@pytest.mark.parametrize("task_id", RESET_FREE)
def test_a_training_loops_seeded_episodes_keep_the_reset_free_protocol(task_id):
    """reset_for_next_episode (a seed per episode, as the suite's training loops draw) carries the scene over and
    draws the goal a seeded reset draws: the door's goal from the seed is the non-reset-free door's."""
    env = gym.make(task_id)
    reset_for_next_episode(env, 0)
    left = _pull_the_door_open(env)
    reset_for_next_episode(env, 11)
    np.testing.assert_allclose(env.unwrapped.evaluation_state()["achieved_goal"], left, atol=1e-3)
    starting_over = gym.make(task_id.replace("ResetFree", "")).unwrapped
    starting_over.reset(seed=11)
    np.testing.assert_array_equal(
        env.unwrapped.evaluation_state()["desired_goal"], starting_over.evaluation_state()["desired_goal"]
    )
    plain = gym.make(STATE)
    np.testing.assert_array_equal(
        reset_for_next_episode(plain, 11)[0]["desired_goal"], plain.reset(seed=11)[0]["desired_goal"]
    )  # elsewhere it is reset(seed=...)
