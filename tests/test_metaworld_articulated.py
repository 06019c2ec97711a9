"""Tests for Sawyer Window and Sawyer Faucet (Meta-World v3 scenes as 6-D goalbench tasks) and their evaluator."""

from __future__ import annotations

import pickle

import goalbench.envs  # noqa: F401
import gymnasium as gym
import numpy as np
import pytest
from goalbench.benchmark.metaworld_articulated import MetaWorldArticulatedProtocol
from goalbench.envs.core import OBSERVATION_KEYS
from goalbench.envs.metaworld_articulated import (
    HAND_START_HIGH,
    HAND_START_LOW,
    MetaWorldArticulatedEnv,
    sample_hand_starts,
)
from metaworld.env_dict import ALL_V3_ENVIRONMENTS
from metaworld.sawyer_xyz_env import SawyerXYZEnv
from metaworld.types import Task
from policies import AgentMethod, PolicyMethod, random_actions
from rendering import requires_gl

WINDOW, FAUCET = "goalbench/SawyerWindow-v1", "goalbench/SawyerFaucet-v1"
SMOKE = {WINDOW: "goalbench/SawyerWindow-smoke-v1", FAUCET: "goalbench/SawyerFaucet-smoke-v1"}
TASKS = (WINDOW, FAUCET)


@pytest.fixture(scope="module")
def tasks() -> dict[str, MetaWorldArticulatedEnv]:
    built = {task_id: gym.make(task_id).unwrapped for task_id in TASKS}
    yield built
    for task in built.values():
        task.close()


def _faucet_pivot(task: MetaWorldArticulatedEnv) -> np.ndarray:
    """The knob's hinge axis at the handle's height: midway between the handle tips at ±90°."""
    return task.end_points(np.array([-np.pi / 2, np.pi / 2])).mean(axis=0)


def _move(hand: np.ndarray, target: np.ndarray) -> np.ndarray:
    """Proportional step toward ``target``: saturates (1 cm per step) beyond 4 cm."""
    return np.clip(25.0 * (target - hand), -1.0, 1.0).astype(np.float32)


class _ScriptedAgent:
    """Move to the handle, push the window closed / turn the faucet, then bring the hand to the hand goal."""

    def __init__(self, task: MetaWorldArticulatedEnv) -> None:
        self.object_goal = task.end_points(task.scene.goal_articulation)
        self.is_window = task.scene.name == "window"
        self.pivot = _faucet_pivot(task)
        self.returning = False

    def reset(self, observation: dict[str, np.ndarray], horizon: int) -> None:
        self.returning = False

    def act(self, observation: dict[str, np.ndarray]) -> np.ndarray:
        state, goal = observation["observation"], observation["desired_goal"]
        hand, end_point = state[:3], state[3:]
        self.returning = self.returning or np.linalg.norm(end_point - self.object_goal) < 0.01
        if not self.returning:
            return self._push_window(hand, end_point) if self.is_window else self._turn_faucet(hand, end_point)
        if self.is_window and abs(hand[0] - goal[0]) > 0.01:
            return _move(hand, goal[:3] - np.array([0.0, 0.04, 0.0]))  # stay off the sash so as not to drag it
        return _move(hand, goal[:3])

    @staticmethod
    def _push_window(hand: np.ndarray, handle: np.ndarray) -> np.ndarray:
        contact = handle + np.array([0.035, -0.03, 0.0])  # on the handle's +x side: closing slides it to −x
        if abs(hand[1] - contact[1]) < 0.015 and hand[0] > handle[0] + 0.015:
            return _move(hand, contact - np.array([0.05, 0.0, 0.0]))
        return _move(hand, contact)

    def _turn_faucet(self, hand: np.ndarray, tip: np.ndarray) -> np.ndarray:
        arm = tip - self.pivot
        angle = np.arctan2(arm[0], -arm[1])  # 0: handle toward the robot (−y); counter-clockwise positive

        def behind_handle(at: float, gap: float) -> np.ndarray:  # 15 cm out on the handle, on its clockwise side
            return (
                self.pivot
                + 0.15 * np.array([np.sin(at), -np.cos(at), 0.0])
                - gap * np.array([np.cos(at), np.sin(at), 0.0])
            )

        if np.linalg.norm(hand - behind_handle(angle, 0.035)) > 0.045:
            return _move(hand, behind_handle(angle, 0.07))
        return _move(hand, behind_handle(angle + 0.3, 0.035))  # push ahead along the arc


# --- task --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("task_id", TASKS)
def test_spaces_and_truncation_at_the_horizon(task_id: str) -> None:
    env = gym.make(task_id)
    assert env.spec.max_episode_steps == 100 and env.unwrapped.max_episode_steps == 100
    assert {k: s.shape for k, s in env.observation_space.spaces.items()} == {key: (6,) for key in OBSERVATION_KEYS}
    assert env.action_space.shape == (3,)
    for space in env.observation_space.spaces.values():  # each XYZ half: Meta-World's bound on observed positions
        np.testing.assert_array_equal(space.low, np.tile(SawyerXYZEnv._HAND_SPACE.low, 2))
        np.testing.assert_array_equal(space.high, np.tile(SawyerXYZEnv._HAND_SPACE.high, 2))
    task = gym.make(SMOKE[task_id]).unwrapped
    task.reset(seed=0)
    flags = [task.step(np.zeros(3, dtype=np.float32))[2:4] for _ in range(30)]
    assert flags == [(False, False)] * 29 + [(False, True)]  # never terminates, truncates at the smoke horizon 30


@pytest.mark.parametrize("task_id", TASKS)
def test_state_is_read_from_the_simulator(tasks, task_id: str) -> None:
    task = tasks[task_id]
    inner, data = task._inner, task._inner.data
    observation, _ = task.reset(seed=1)
    rng = np.random.default_rng(1)
    for _ in range(30):
        hand = (data.site("rightEndEffector").xpos + data.site("leftEndEffector").xpos) / 2
        np.testing.assert_allclose(observation["observation"][:3], hand, atol=1e-12)
        np.testing.assert_allclose(observation["observation"][:3], inner.tcp_center, atol=1e-12)  # Meta-World's hand
        if task_id == WINDOW:  # the handle bar on the sliding sash: fixed in the sash body's frame
            sites = data.site("handleOpenStart").xpos + data.site("handleCloseStart").xpos
            expected = data.body("windowb_a").xpos + np.array([-0.015, -0.095, 0.0])
        else:  # the handle's tip, 0.175 m from the hinge, along the handle's (rotated) −y direction
            sites = data.site("handleStartOpen").xpos + data.site("handleStartClose").xpos
            expected = data.body("faucet_link2").xpos + data.body("faucet_link2").xmat.reshape(3, 3) @ [0, -0.175, 0]
        np.testing.assert_allclose(observation["observation"][3:], sites / 2, atol=1e-12)
        np.testing.assert_allclose(observation["observation"][3:], expected, atol=1e-9)
        np.testing.assert_allclose(observation["observation"][3:], task.end_points(task.articulation()), atol=1e-9)
        np.testing.assert_array_equal(observation["achieved_goal"], observation["observation"])
        np.testing.assert_array_equal(task.evaluation_state()["achieved_goal"], observation["observation"])
        observation, *_ = task.step(rng.uniform(-1, 1, 3))


@pytest.mark.parametrize("task_id", TASKS)
def test_an_action_moves_the_hand_one_centimetre_per_unit_per_step(tasks, task_id: str) -> None:
    task = tasks[task_id]
    action = np.array([0.5, 1.0, 0.2], dtype=np.float32)
    for scale in (1.0, 3.0):  # actions beyond [-1, 1] are clipped per axis: 3·action moves as (1, 1, 0.6)
        displacement = 0.01 * np.clip(scale * action, -1.0, 1.0)
        task.reset(seed=2)
        hands = [task._observation()["observation"][:3]]
        for _ in range(25):
            target = task.evaluation_state()["hand_target"]
            hands.append(task.step(scale * action)[0]["observation"][:3])
            # Meta-World's mocap target moves by exactly 0.01 m per unit action
            np.testing.assert_allclose(task.evaluation_state()["hand_target"] - target, displacement, atol=1e-7)
        steps = np.diff(hands, axis=0)
        np.testing.assert_allclose(steps[-5:].mean(axis=0), displacement, rtol=0.08)  # the hand's speed settles
        travelled, commanded = np.linalg.norm(hands[-1] - hands[0]), 25 * np.linalg.norm(displacement)
        assert 0.8 * commanded < travelled <= commanded  # the hand lags its target, never overtakes it


def test_window_goal_is_the_closed_window(tasks) -> None:
    task = tasks[WINDOW]
    observation, _ = task.reset(seed=0)
    start_handle = observation["observation"][3:]
    assert task.articulation() == pytest.approx(0.2)  # Meta-World window-close: open at the start
    np.testing.assert_allclose(observation["desired_goal"][:3], start_handle, atol=1e-9)  # hand: the handle's start
    closed = observation["desired_goal"][3:]
    np.testing.assert_allclose(closed, start_handle - [0.2, 0.0, 0.0], atol=1e-9)  # slid 0.2 m along −x
    pinned, _ = task.reset(options={"start_state": [0.0, 0.42, 0.2, 0.0]})  # the simulator with the window shut
    np.testing.assert_allclose(pinned["observation"][3:], closed, atol=1e-9)
    # Meta-World's own target: the closed handle lies at the window's x (within the 1 cm site offset)
    assert abs(closed[0] + 0.005 - task._inner._target_pos[0]) < 0.011
    with pytest.raises(ValueError, match=r"outside the joint range \[0.0, 0.2"):
        task.reset(options={"start_state": [0.0, 0.42, 0.2, 0.25]})


def test_faucet_goal_is_the_handle_turned_90_degrees_counter_clockwise(tasks) -> None:
    task = tasks[FAUCET]
    observation, _ = task.reset(seed=0)
    start_tip, goal_tip = observation["observation"][3:], observation["desired_goal"][3:]
    np.testing.assert_allclose(observation["desired_goal"][:3], start_tip, atol=1e-9)
    base = task._inner.data.body("faucetBase").xpos
    arm = start_tip[:2] - base[:2]
    assert arm[1] < -0.17 and abs(arm[0]) < 1e-6  # at the start the handle points at the robot (−y)
    ccw_90 = np.array([[0.0, -1.0], [1.0, 0.0]])  # +90° about +z: counter-clockwise seen from above
    np.testing.assert_allclose(goal_tip[:2], base[:2] + ccw_90 @ arm, atol=1e-6)
    assert goal_tip[2] == pytest.approx(start_tip[2])
    assert goal_tip[0] > start_tip[0] + 0.17  # the handle now points along +x
    np.testing.assert_allclose(goal_tip, task._inner._target_pos - [0, 0, 0.001], atol=1e-4)  # Meta-World's open target
    for angle in (-1.2, 0.4, 1.57):  # the kinematics match the simulator across the joint's range
        pinned, _ = task.reset(options={"start_state": [0.0, 0.42, 0.2, angle]})
        np.testing.assert_allclose(pinned["observation"][3:], task.end_points(angle), atol=1e-9)
        assert task.articulation() == angle
    np.testing.assert_allclose(task.end_points(1.57), goal_tip, atol=2e-4)  # π/2 lies 0.8 mrad past the limit


@pytest.mark.parametrize("task_id", TASKS)
def test_vectorised_reward_and_goal_samples(tasks, task_id: str) -> None:
    task = tasks[task_id]
    rng = np.random.default_rng(3)
    goals, achieved = task.sample_goals(300, rng), task.sample_goals(300, rng)
    rewards = task.compute_reward(achieved, goals, {})
    np.testing.assert_allclose(rewards, -np.linalg.norm(achieved - goals, axis=1))
    np.testing.assert_allclose(rewards, [task.compute_reward(a, g, None) for a, g in zip(achieved, goals, strict=True)])
    np.testing.assert_allclose(
        task.compute_reward(achieved.reshape(3, 100, 6), goals.reshape(3, 100, 6), {}), rewards.reshape(3, 100)
    )
    np.testing.assert_allclose(
        task.compute_reward(achieved, goals[0], {}),  # one goal broadcast over a batch
        -np.linalg.norm(achieved - goals[0], axis=1),
    )
    parts = task.goal_distance(achieved, goals)
    np.testing.assert_allclose(parts["hand"], np.linalg.norm(achieved[:, :3] - goals[:, :3], axis=1))
    np.testing.assert_allclose(parts["object"], np.linalg.norm(achieved[:, 3:] - goals[:, 3:], axis=1))
    np.testing.assert_allclose(parts["distance"] ** 2, parts["hand"] ** 2 + parts["object"] ** 2)
    with pytest.raises(ValueError, match="last axis of size 6"):
        task.compute_reward(achieved[:, :3], goals[:, :3], {})

    # Samples are reachable outcomes: the hand in the scene's box, the end point on the joint's path.
    assert np.all(goals[:, :3] >= task.scene.hand_goal_low) and np.all(goals[:, :3] <= task.scene.hand_goal_high)
    ends, start_end = goals[:, 3:], task.end_points(0.0)
    np.testing.assert_allclose(ends[:, 2], start_end[2])
    if task_id == WINDOW:
        np.testing.assert_allclose(ends[:, 1], start_end[1])
        assert ends[:, 0].min() >= start_end[0] - 1e-12 and ends[:, 0].max() <= start_end[0] + 0.2 + 1e-12
    else:
        np.testing.assert_allclose(np.linalg.norm(ends[:, :2] - _faucet_pivot(task)[:2], axis=1), 0.175, atol=1e-6)
    with pytest.raises(ValueError, match="non-negative integer"):
        task.sample_goals(-1, rng)


@pytest.mark.parametrize("task_id", TASKS)
def test_reset_options_are_honoured_and_bad_input_is_rejected(tasks, task_id: str) -> None:
    task = tasks[task_id]
    goal = task.sample_goals(1, np.random.default_rng(4))[0]
    start = np.array([0.01, 0.43, 0.19, task.scene.start_articulation])
    observation, info = task.reset(seed=9, options={"goal": goal, "start_state": start})
    np.testing.assert_array_equal(observation["desired_goal"], goal)
    np.testing.assert_array_equal(task.evaluation_state()["desired_goal"], goal)
    np.testing.assert_allclose(task.evaluation_state()["hand_target"], start[:3], atol=1e-7)  # Meta-World's hand start
    np.testing.assert_allclose(observation["observation"][:3], start[:3] + [0.0, 0.0, -0.05], atol=0.01)  # tcp below
    assert task.articulation() == start[3]
    _, reward, _, _, _ = task.step(np.zeros(3))
    assert reward == pytest.approx(-np.linalg.norm(task.evaluation_state()["achieved_goal"] - goal))
    at_goal = task.reset(seed=9, options={"start_state": start})[0]["observation"]
    assert task.reset(seed=9, options={"start_state": start, "goal": at_goal})[1]["is_success"]
    np.testing.assert_array_equal(task.reset(seed=9)[0]["desired_goal"], task.desired_outcome)  # default: thesis goal

    with pytest.raises(ValueError, match=r"unknown reset option\(s\) \['goals'\]; valid options"):
        task.reset(options={"goals": goal})
    with pytest.raises(ValueError, match="'goal' must be a finite 6-D point"):
        task.reset(options={"goal": goal[:3]})
    with pytest.raises(ValueError, match="'goal' must be a finite 6-D point"):
        task.reset(options={"goal": np.full(6, np.nan)})
    with pytest.raises(ValueError, match="outside the workspace"):
        task.reset(options={"goal": goal + [0.0, 0.0, 1.0, 0.0, 0.0, 0.0]})  # the hand goal 1 m higher
    with pytest.raises(ValueError, match="'start_state' must be finite and 4-D"):
        task.reset(options={"start_state": start[:3]})
    with pytest.raises(ValueError, match="outside the hand start box"):
        task.reset(options={"start_state": [0.0, 0.6, 0.2, task.scene.start_articulation]})  # at the object
    with pytest.raises(ValueError, match="outside the joint range"):
        task.reset(options={"start_state": [0.0, 0.42, 0.2, 2.0]})
    with pytest.raises(ValueError, match=r"finite array of shape \(3,\)"):
        task.step(np.zeros(4))
    with pytest.raises(ValueError, match=r"finite array of shape \(3,\)"):
        task.step(np.array([np.inf, 0.0, 0.0]))
    with pytest.raises(RuntimeError, match="call reset"):
        gym.make(task_id).unwrapped.step(np.zeros(3))


@pytest.mark.parametrize("task_id", TASKS)
def test_seeded_starts_are_deterministic(tasks, task_id: str) -> None:
    task = tasks[task_id]
    actions = np.random.default_rng(5).uniform(-1, 1, size=(20, 3))

    def trace(seed: int) -> np.ndarray:
        rows = [task.reset(seed=seed)[0]["observation"]]
        rows += [task.step(action)[0]["observation"] for action in actions]
        return np.array(rows)

    first = trace(3)
    np.testing.assert_array_equal(first, trace(3))
    assert not np.array_equal(first[0], trace(4)[0])
    for seed in (3, 4):  # the hand start is the documented draw; the object start and the goal are fixed
        observation, _ = task.reset(seed=seed)
        drawn = sample_hand_starts(1, np.random.default_rng(seed))[0]
        assert np.all(drawn >= HAND_START_LOW) and np.all(drawn <= HAND_START_HIGH)
        np.testing.assert_allclose(task.evaluation_state()["hand_target"], drawn, atol=1e-7)
        assert task.articulation() == task.scene.start_articulation
        np.testing.assert_array_equal(observation["desired_goal"], task.desired_outcome)


@pytest.mark.parametrize("task_id", TASKS)
def test_benchmark_reward_is_meta_worlds_own(tasks, task_id: str) -> None:
    task = tasks[task_id]
    inner_class = ALL_V3_ENVIRONMENTS[task.scene.inner_env]
    plain = inner_class()
    plain.set_task(
        Task(
            env_name=task.scene.inner_env,
            data=pickle.dumps(
                {"env_cls": inner_class, "rand_vec": np.array(task.scene.object_position), "partially_observable": True}
            ),
        )
    )
    _, info = task.reset(seed=6)
    plain.hand_init_pos = task.evaluation_state()["hand_target"]
    plain.reset()
    assert 0.0 <= info["benchmark_reward"] <= 10.0 and info["benchmark_success"] is False
    agent = _ScriptedAgent(task)
    observation = task._observation()
    for _ in range(100):
        action = agent.act(observation)
        observation, _, _, _, info = task.step(action)
        _, reward, _, _, plain_info = plain.step(np.append(action, np.float32(1.0)))  # the gripper held closed
        assert info["benchmark_reward"] == reward
        assert info["benchmark_success"] == bool(plain_info["success"])
    assert info["benchmark_success"]  # the scripted agent solves Meta-World's own task too
    plain.close()


@requires_gl
def test_rgb_array_rendering() -> None:
    task = gym.make(WINDOW, render_mode="rgb_array", width=64, height=48).unwrapped
    task.reset(seed=0)
    image = task.render()
    assert image.shape == (48, 64, 3) and image.dtype == np.uint8 and image.std() > 0
    task.close()


# --- evaluator ---------------------------------------------------------------------------------------


@pytest.mark.parametrize("task_id", TASKS)
def test_protocol_cases_pin_the_fixed_start_and_goal(tasks, task_id: str) -> None:
    protocol, smoke = MetaWorldArticulatedProtocol(task_id), MetaWorldArticulatedProtocol(SMOKE[task_id])
    cases = protocol.cases()
    assert {name: array.shape for name, array in cases.items()} == {"start_states": (20, 4), "episode_seeds": (20,)}
    np.testing.assert_array_equal(
        cases["start_states"][:, :3], sample_hand_starts(20, np.random.default_rng(protocol.seed))
    )
    assert np.all(cases["start_states"][:, 3] == tasks[task_id].scene.start_articulation)
    assert len(np.unique(cases["start_states"][:, 0])) == 20  # episodes differ in the hand start
    assert protocol.horizon == 100 and smoke.horizon == 30
    assert protocol.content_hash() != smoke.content_hash()
    protocol.verify()
    smoke.verify()
    with pytest.raises(ValueError, match="valid task ids"):
        MetaWorldArticulatedProtocol("goalbench/Box2D-v1")


def test_smoke_protocol_is_deterministic_and_reports_the_thesis_metrics(tasks) -> None:
    protocol = MetaWorldArticulatedProtocol(SMOKE[FAUCET])
    task = tasks[FAUCET]
    first = protocol.evaluate(AgentMethod(lambda: _ScriptedAgent(task)))
    second = protocol.evaluate(AgentMethod(lambda: _ScriptedAgent(task)))
    assert first.metrics == second.metrics
    assert set(first.metrics) == {
        "final_distance",
        "hand_distance",
        "object_distance",
        "min_distance",
        "success_final",
        "success_any",
        "return",
        "normalised_final_distance",
    }
    starts = protocol.cases()["start_states"]
    for index, rollout in enumerate(first.rollouts):
        assert rollout["achieved_goal"].shape == (31, 6)
        np.testing.assert_array_equal(rollout["desired_goal"], task.desired_outcome)
        np.testing.assert_allclose(rollout["achieved_goal"][0, :3], starts[index, :3] + [0, 0, -0.05], atol=0.01)
        initial = np.linalg.norm(rollout["achieved_goal"][0] - task.desired_outcome)
        final = first.artifacts["per_episode/final_distance"][index]
        assert first.artifacts["per_episode/normalised_final_distance"][index] == pytest.approx(final / initial)
    assert first.metrics["normalised_final_distance"] < 0.85  # 30 steps: the hand has reached the handle


def test_scripted_policy_beats_random_actions_on_the_full_protocol(tasks) -> None:
    """Measured: normalised final distance scripted 0.022 (window) and 0.011 (faucet), random 0.97 and 0.99."""
    for task_id in TASKS:
        protocol, task = MetaWorldArticulatedProtocol(task_id), tasks[task_id]
        scripted = protocol.evaluate(AgentMethod(lambda task=task: _ScriptedAgent(task))).metrics
        random = protocol.evaluate(PolicyMethod(random_actions(3, 0))).metrics
        assert scripted["success_final"] == 1.0 and scripted["normalised_final_distance"] < 0.05
        assert random["success_final"] == 0.0 and random["normalised_final_distance"] > 0.5
        assert scripted["final_distance"] < 0.1 * random["final_distance"]
