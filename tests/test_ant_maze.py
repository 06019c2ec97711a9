"""Tests for the Ant labyrinth (Skew-Fit Fig 3.12): the thesis's Ant in gymnasium-robotics' medium maze.

MuJoCo is imported by the task module first, after it chooses the headless rendering backend.
"""

from __future__ import annotations

import goalbench.envs  # noqa: F401
import gymnasium as gym
import numpy as np
import pytest
from goalbench.benchmark.ant_maze import AntMazeProtocol
from goalbench.envs import ant_full_state
from goalbench.envs.ant_maze import (
    CELL_SIZE,
    MAZE,
    START_XY,
    TORSO_RADIUS,
    WALL_CLEARANCE,
    AntLabyrinthEnv,
    cell_center,
    wall_clearance,
)
from gymnasium_robotics.envs.maze.maps import MEDIUM_MAZE_DIVERSE_G, RESET
from helpers import assert_each_refused, assert_renders_rgb_array, observation_rows
from policies import PolicyMethod, random_actions
from rendering import requires_gl

TASK = "goalbench/AntLabyrinth-v1"
SMOKE = "goalbench/AntLabyrinth-smoke-v1"
FREE_CELLS = [(i, j) for i, row in enumerate(MAZE) for j, wall in enumerate(row) if not wall]


def _task(task_id: str = TASK, **kwargs) -> AntLabyrinthEnv:
    return gym.make(task_id, **kwargs).unwrapped


def _cell_of(xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(row, column) of XY points, computed independently of the task's wall geometry."""
    half = 0.5 * CELL_SIZE * len(MAZE)
    rows, columns = np.floor((half - xy[..., 1]) / CELL_SIZE), np.floor((xy[..., 0] + half) / CELL_SIZE)
    return rows.astype(int), columns.astype(int)


def _launched(start_xy: tuple[float, float], velocity_xy: tuple[float, float], steps: int = 60):
    """Torso XY over ``steps`` zero-torque steps of the ant thrown from ``start_xy`` at ``velocity_xy`` (m/s), in
    the maze and on AntFullState's open floor (the same ant and physics without walls)."""
    state = np.concatenate([_task().nominal_start, np.zeros(14)])
    state[:2], state[15:17] = start_xy, velocity_xy
    paths = []
    for task in (_task(), gym.make("goalbench/AntFullState-v1").unwrapped):
        task.reset(options={"start_state": state})
        paths.append(np.array([task.step(np.zeros(8))[0]["achieved_goal"][:2] for _ in range(steps)]))
    return paths


# --- model and spaces ----------------------------------------------------------------------------------


def test_layout_is_gymnasium_robotics_medium_maze_and_the_ant_is_the_thesis_ant():
    assert len(MAZE) == 8 and all(len(row) == 8 for row in MAZE) and all(MAZE[0]) and all(MAZE[-1])  # walled
    assert MEDIUM_MAZE_DIVERSE_G[1][1] == RESET  # the start cell
    task = _task()
    model = task.model
    walls = [model.geom(g).name for g in range(model.ngeom) if model.geom(g).name.startswith("wall_")]
    assert len(walls) == sum(map(sum, MAZE))
    reference = ant_full_state.build_model()  # AntFullState's ant: same body, gear 120, RK4, dt 0.01
    np.testing.assert_array_equal(model.actuator_gear, reference.actuator_gear)
    np.testing.assert_array_equal(model.body_mass, reference.body_mass)
    np.testing.assert_array_equal(model.jnt_range, reference.jnt_range)
    assert model.opt.integrator == reference.opt.integrator == 1 and model.opt.timestep == 0.01
    np.testing.assert_array_equal(START_XY, [-10.0, 10.0])  # cell (1, 1), the top-left corner
    np.testing.assert_array_equal(cell_center(6, 6), [10.0, -10.0])
    task.reset(seed=0)
    time = task.data.time
    task.step(np.zeros(8))
    assert task.data.time - time == pytest.approx(0.05)


@pytest.mark.parametrize("task_id,horizon", [(TASK, 300), (SMOKE, 50)])
def test_spaces_observation_and_truncation_only_at_the_horizon(task_id, horizon):
    env = gym.make(task_id)
    task = env.unwrapped
    assert env.spec.max_episode_steps == horizon and task.max_episode_steps == horizon
    assert {k: s.shape for k, s in env.observation_space.spaces.items()} == {
        "observation": (29,),
        "achieved_goal": (2,),
        "desired_goal": (2,),
    }
    assert env.action_space.shape == (8,)
    task.reset(seed=1)
    policy = random_actions(8, 1)
    flags = []
    for _ in range(horizon):
        observation, reward, terminated, truncated, _ = task.step(policy(None))
        flags.append((terminated, truncated))
    assert flags == [(False, False)] * (horizon - 1) + [(False, True)]
    data = task.data  # 29-D: position, orientation, joint angles and every velocity
    np.testing.assert_array_equal(observation["observation"], np.concatenate([data.qpos, data.qvel]))
    np.testing.assert_array_equal(observation["achieved_goal"], data.qpos[:2])
    assert reward == pytest.approx(-np.linalg.norm(data.qpos[:2] - observation["desired_goal"]))


# --- walls ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "start,velocity,face",
    [
        ((-11.0, 10.0), (-8.0, 0.0), -12.0),  # west into the outer wall of cell (1, 0)
        ((-6.0, 10.0), (8.0, 0.0), -4.0),  # east into the inner wall block (1, 3)
    ],
)
def test_walls_stop_an_ant_thrown_at_them(start, velocity, face):
    in_maze, in_the_open = _launched(start, velocity)
    direction = np.sign(velocity[0])
    assert (direction * (in_the_open[:, 0] - face)).max() > 2.0  # without walls it flies on past the face
    assert (direction * (in_maze[:, 0] - face)).max() < -TORSO_RADIUS  # the wall holds torso and legs back
    assert wall_clearance(in_maze).min() > TORSO_RADIUS


def test_a_random_policy_stays_in_the_free_space_for_a_whole_episode():
    task = _task()
    observation, _ = task.reset(seed=3)
    policy = random_actions(8, 3)
    clearance = []
    for _ in range(task.max_episode_steps):
        observation, *_ = task.step(policy(observation))
        clearance.append(wall_clearance(observation["achieved_goal"]))
    assert min(clearance) > TORSO_RADIUS


# --- goals -----------------------------------------------------------------------------------------------


def test_sampled_goals_lie_in_free_cells_away_from_walls_and_cover_the_maze():
    task = _task()
    goals = task.sample_goals(5000, np.random.default_rng(0))
    assert goals.shape == (5000, 2)
    np.testing.assert_array_equal(goals, task.sample_goals(5000, np.random.default_rng(0)))
    rows, columns = _cell_of(goals)
    assert not np.array(MAZE)[rows, columns].any()  # no goal in a wall block
    assert wall_clearance(goals).min() >= WALL_CLEARANCE
    assert set(zip(rows.tolist(), columns.tolist(), strict=True)) == set(FREE_CELLS)  # every free cell
    assert task.sample_goals(0, np.random.default_rng(0)).shape == (0, 2)
    with pytest.raises(ValueError, match="non-negative integer"):
        task.sample_goals(-1, np.random.default_rng(0))
    assert wall_clearance(task.reset(seed=5)[0]["desired_goal"]) >= WALL_CLEARANCE  # a reset's own goal


# --- resets, options and seeding ---------------------------------------------------------------------


def test_seeding_is_deterministic_and_pinned_episodes_do_not_depend_on_history():
    def trace(task: AntLabyrinthEnv, seed: int, options=None) -> np.ndarray:
        return np.concatenate(observation_rows(task, seed, random_actions(8, 5), 30, options))

    task = _task()
    first = trace(task, 3)
    np.testing.assert_array_equal(first, trace(_task(), 3))
    other = trace(task, 4)
    assert not np.array_equal(first[:29], other[:29]) and not np.array_equal(first[31:33], other[31:33])
    pinned = {"start_state": np.concatenate([task.nominal_start, np.zeros(14)]), "goal": np.array([10.0, -10.0])}
    used = _task()
    trace(used, 9)  # an earlier episode leaves solver state behind; the reset must clear it
    np.testing.assert_array_equal(trace(used, 0, pinned), trace(_task(), 1, pinned))


def test_reset_options_are_honoured_and_bad_input_is_rejected():
    task = _task()
    goal = np.array([10.0, -10.0])
    start = task.nominal_start.copy()
    start[:2] = cell_center(4, 4)
    observation, info = task.reset(seed=0, options={"goal": goal, "start_state": start})
    np.testing.assert_array_equal(observation["desired_goal"], goal)
    np.testing.assert_array_equal(task.evaluation_state()["desired_goal"], goal)
    np.testing.assert_array_equal(observation["observation"], np.concatenate([start, np.zeros(14)]))
    assert not info["is_success"]
    assert task.reset(options={"goal": start[:2] + 0.5, "start_state": start})[1]["is_success"]

    not_unit = start.copy()
    not_unit[3:7] *= 2.0
    in_wall = start.copy()
    in_wall[:2] = cell_center(1, 3)
    assert_each_refused(
        [
            ("'goal' must be a finite 2-D torso XY", lambda: task.reset(options={"goal": np.zeros(3)})),
            ("'goal' must be a finite 2-D torso XY", lambda: task.reset(options={"goal": np.array([np.nan, 0.0])})),
            ("inside a wall or outside the maze", lambda: task.reset(options={"goal": cell_center(0, 0)})),
            ("inside a wall or outside the maze", lambda: task.reset(options={"goal": np.array([30.0, 0.0])})),
            ("15-D pose .* or a 29-D qpos \\+ qvel", lambda: task.reset(options={"start_state": np.zeros(23)})),
            (
                "15-D pose .* or a 29-D qpos \\+ qvel",
                lambda: task.reset(options={"start_state": np.concatenate([start, np.full(14, np.inf)])}),
            ),
            ("unit quaternion", lambda: task.reset(options={"start_state": not_unit})),
            ("within 0.25 m of a wall or outside the maze", lambda: task.reset(options={"start_state": in_wall})),
            ("unknown reset option.*valid options", lambda: task.reset(options={"target": goal})),
            ("finite array of shape \\(8,\\)", lambda: task.step(np.zeros(7))),
            ("width and height", lambda: AntLabyrinthEnv(10, width=0)),
        ]
    )


@requires_gl
def test_rgb_array_rendering_shows_the_maze_from_above():
    assert_renders_rgb_array(TASK, width=64, height=64)


# --- evaluator -----------------------------------------------------------------------------------------


def test_protocol_cases_and_hashes():
    protocol = AntMazeProtocol(TASK)
    cases = protocol.cases()
    assert {name: array.shape for name, array in cases.items()} == {
        "goals": (50, 2),
        "start_states": (50, 29),
        "episode_seeds": (50,),
    }
    assert wall_clearance(cases["goals"]).min() >= WALL_CLEARANCE
    start = np.concatenate([_task().nominal_start, np.zeros(14)])
    np.testing.assert_array_equal(cases["start_states"], np.tile(start, (50, 1)))  # the fixed start, at rest
    assert np.linalg.norm(cases["goals"] - START_XY, axis=1).mean() > 10.0  # mostly rooms away
    protocol.verify()
    AntMazeProtocol(SMOKE).verify()
    assert protocol.content_hash() != AntMazeProtocol(SMOKE).content_hash()
    with pytest.raises(ValueError, match="valid task ids"):
        AntMazeProtocol("goalbench/AntFullState-v1")


def test_protocol_scores_a_zero_policy_as_no_progress_and_is_deterministic():
    protocol = AntMazeProtocol(SMOKE)
    first = protocol.evaluate(PolicyMethod(lambda observation: np.zeros(8)))
    second = protocol.evaluate(PolicyMethod(lambda observation: np.zeros(8)))
    assert first.metrics == second.metrics
    assert set(first.metrics) == {
        "final_distance",
        "normalised_final_distance",
        "min_distance",
        "success_final",
        "success_any",
        "return",
    }
    cases = protocol.cases()
    initial = np.linalg.norm(cases["goals"] - START_XY, axis=1)
    for rollout, goal in zip(first.rollouts, cases["goals"], strict=True):
        assert rollout["achieved_goal"].shape == (51, 2)
        np.testing.assert_array_equal(rollout["achieved_goal"][0], START_XY)
        np.testing.assert_array_equal(rollout["desired_goal"], goal)
    # The ant settles where it is dropped: the final distance is the initial one.
    assert first.metrics["final_distance"] == pytest.approx(initial.mean(), abs=0.05)
    assert first.metrics["normalised_final_distance"] == pytest.approx(1.0, abs=0.01)
    assert first.metrics["success_any"] == 0.0
