"""Tests for continuous Box 2D (thesis Fig 2.4 / Table 2.1 "2D"): geometry, collisions, noise, evaluator."""

from __future__ import annotations

import goalbench.envs  # noqa: F401
import gymnasium as gym
import numpy as np
import pytest
from goalbench.benchmark.box2d import REWARD_GRID, Box2DProtocol, reward_slopes
from goalbench.envs.box2d import BLOCKED_HALF_EXTENT, Box2DEnv, in_blocked_square, move
from policies import PolicyMethod

TASK = "goalbench/Box2D-v1"
SMOKE = "goalbench/Box2D-smoke-v1"


def _task(task_id: str = TASK, **kwargs) -> Box2DEnv:
    return gym.make(task_id, **kwargs).unwrapped


def around_the_box(observation: dict[str, np.ndarray]) -> np.ndarray:
    """Scripted: up the left side above the box (y = 3), across the top, then straight to the goal."""
    position, goal = observation["observation"], observation["desired_goal"]
    if position[0] < BLOCKED_HALF_EXTENT and position[1] < 2.9:
        target = np.array([position[0] if position[0] < -BLOCKED_HALF_EXTENT else -3.0, 3.0])
    elif position[0] < BLOCKED_HALF_EXTENT + 0.2:
        target = np.array([3.5, 3.0])
    else:
        target = goal
    return np.clip((target - position) / 0.2, -1.0, 1.0)


def test_layout_start_goal_and_spaces():
    for task_id, horizon in ((TASK, 100), (SMOKE, 30)):
        env = gym.make(task_id)
        assert env.spec.max_episode_steps == horizon
        observation, info = env.reset(seed=0)
        np.testing.assert_array_equal(observation["observation"], [-3.5, -2.0])
        np.testing.assert_array_equal(observation["achieved_goal"], [-3.5, -2.0])
        np.testing.assert_array_equal(observation["desired_goal"], [3.5, 2.0])
        assert not info["is_success"]
        assert env.action_space.shape == (2,) and env.observation_space["observation"].shape == (2,)


def test_motion_is_velocity_with_ten_percent_noise_and_capped():
    task = _task()
    task.reset(seed=1, options={"start_state": [-3.8, 3.5]})  # above the box: free motion to the right
    steps = []
    for _ in range(400):
        before = task._position.copy()
        task.step(np.array([0.5, 0.0]))
        steps.append(task._position - before)
        if task._position[0] > 3.5:
            task.reset(options={"start_state": [-3.8, 3.5]})
    steps = np.array(steps)
    np.testing.assert_allclose(steps.mean(axis=0), [0.1, 0.0], atol=0.004)  # 0.5 × 0.2, zero-mean noise
    np.testing.assert_allclose(steps.std(axis=0), [0.02, 0.02], rtol=0.15)  # 10% of the maximum velocity
    task.reset(seed=2, options={"start_state": [-3.5, 3.5]})
    for _ in range(50):
        before = task._position.copy()
        task.step(np.array([5.0, -5.0]))  # commands beyond the range are clipped, then the noisy velocity
        assert np.all(np.abs(task._position - before) <= 0.2 + 1e-12)


def test_collision_stops_at_the_crossed_face_and_slides():
    # Moving right into the left face: x stops at −2.5, y keeps its motion.
    np.testing.assert_allclose(move(np.array([-2.6, 0.0]), np.array([0.2, 0.15])), [-2.5, 0.15])
    # Moving down onto the top face from above: y stops at 2.5.
    np.testing.assert_allclose(move(np.array([1.0, 2.6]), np.array([0.1, -0.2])), [1.1, 2.5])
    # Diagonal at the corner: the segment from (−2.6, 2.55) by (0.2, −0.2) reaches x = −2.5 at t = 0.5 and
    # y = 2.5 at t = 0.25, so it enters through the left face (the later one).
    np.testing.assert_allclose(move(np.array([-2.6, 2.55]), np.array([0.2, -0.2])), [-2.5, 2.35])
    # Free motion and the arena clip.
    np.testing.assert_allclose(move(np.array([-3.0, -3.0]), np.array([0.1, 0.1])), [-2.9, -2.9])
    np.testing.assert_allclose(move(np.array([3.9, -3.95]), np.array([0.2, -0.2])), [4.0, -4.0])

    task = _task()
    task.reset(seed=3)
    for _ in range(20):  # straight at the goal: blocked by the box's left face, sliding up it
        task.step(np.array([1.0, 0.6]))
        assert not in_blocked_square(task._position)
    assert task._position[0] == pytest.approx(-BLOCKED_HALF_EXTENT)


def test_sampled_goals_cover_the_free_arena_only():
    task = _task()
    goals = task.sample_goals(20_000, np.random.default_rng(4))
    assert goals.shape == (20_000, 2) and not in_blocked_square(goals).any()
    assert np.abs(goals).max() <= 4.0 and np.abs(goals).max() > 3.99
    # Uniform over the free area 64 − 25 = 39: the strip left of the inflated box (1.5 × 8) holds 12/39 of it.
    np.testing.assert_allclose((goals[:, 0] < -BLOCKED_HALF_EXTENT).mean(), 12 / 39, atol=0.01)
    np.testing.assert_allclose(goals.mean(axis=0), 0.0, atol=0.05)


def test_reset_options_and_bad_input():
    task = _task()
    observation, _ = task.reset(options={"goal": [0.0, 3.0], "start_state": [-3.0, 3.0]})
    np.testing.assert_array_equal(observation["observation"], [-3.0, 3.0])
    np.testing.assert_array_equal(task.evaluation_state()["desired_goal"], [0.0, 3.0])
    assert task.compute_reward(np.array([0.0, 3.0]), np.array([3.0, 7.0]), None) == pytest.approx(-5.0)
    with pytest.raises(ValueError, match="not a free point"):
        task.reset(options={"start_state": [0.0, 0.0]})
    with pytest.raises(ValueError, match="not a free point"):
        task.reset(options={"goal": [4.5, 0.0]})
    with pytest.raises(ValueError, match="finite 2-D point"):
        task.reset(options={"goal": [1.0, 2.0, 3.0]})
    with pytest.raises(ValueError, match="finite XY velocity"):
        task.step(np.array([np.nan, 0.0]))


def test_rendering_draws_box_ball_and_goal():
    task = _task(render_mode="rgb_array", render_size=32)
    task.reset(seed=0)
    image = task.render()
    assert image.shape == (32, 32, 3) and image.dtype == np.uint8
    assert tuple(image[16, 16]) == (60, 60, 60)  # the box at the centre

    def pixel(x: float, y: float) -> tuple[int, ...]:  # 4 pixels per unit, row 0 at y = +4
        return tuple(image[int((4 - y) * 4), int((x + 4) * 4)])

    assert pixel(-3.5, -2.0) == (40, 40, 200)  # the ball at the start
    assert pixel(3.5, 2.0) == (40, 180, 40)  # the goal
    assert pixel(-3.5, 3.5) == (255, 255, 255)


def test_evaluator_separates_scripted_greedy_and_random_policies():
    """The full protocol: going around the box succeeds; going straight at the goal stops at the box's face."""
    protocol = Box2DProtocol(TASK)
    protocol.verify()
    around = protocol.evaluate(PolicyMethod(around_the_box)).metrics
    greedy = protocol.evaluate(
        PolicyMethod(lambda o: np.clip((o["desired_goal"] - o["observation"]) / 0.2, -1, 1))
    ).metrics
    assert around["success_final"] == 1.0 and around["final_distance"] < 0.2
    assert greedy["success_final"] == 0.0 and greedy["final_distance"] == pytest.approx(6.0, abs=0.01)
    assert greedy["normalised_final_distance"] == pytest.approx(6.0 / np.hypot(7, 4), abs=0.01)
    assert set(protocol.cases()) == {"goals", "start_states", "episode_seeds"}
    with pytest.raises(ValueError, match="valid task ids"):
        Box2DProtocol("goalbench/Box2D-v9")


def test_reward_slopes_measure_the_map_gradient_near_and_far_from_the_goal():
    """Fig B.4's slopes on synthetic maps: a plane of slope 3 reads 3 in both regions; a map flat near g and
    steep far from it reads 0 near and the far region's slope."""
    x, y = np.meshgrid(REWARD_GRID, REWARD_GRID)  # [row, column] = [y, x], as the probe's map
    blocked = in_blocked_square(np.stack([x, y], axis=-1).reshape(-1, 2)).reshape(x.shape)
    plane = np.where(blocked, np.nan, -3.0 * x)
    slopes = reward_slopes(plane)
    assert slopes["reward_slope_near_goal"] == pytest.approx(3.0) and slopes["reward_slope_far"] == pytest.approx(3.0)
    distance = np.hypot(x - 3.5, y - 2.0)
    shaped = np.where(blocked, np.nan, -2.0 * np.maximum(distance - 3.0, 0.0))  # flat within 3 of g
    slopes = reward_slopes(shaped)
    assert slopes["reward_slope_near_goal"] == 0.0
    assert slopes["reward_slope_far"] == pytest.approx(2.0, abs=0.05)
