"""Ant labyrinth: the Skew-Fit state-based ant exploration task (thesis Fig 3.12, §3.2.4,
App. C.2.4, Table C.5).

The thesis gives the observation, action, goal, reward and path length; the labyrinth itself (layout, start,
wall coordinates) is [NS] beyond the figure. The authors' released code gives numbers only for their LEAP
U-shaped long wall (not a labyrinth); their ``maze-med`` labyrinth is named but its walls are not listed. So the
layout is gymnasium-robotics' (D4RL's) AntMaze ``MEDIUM_MAZE``, an 8×8 block map (outer ring of walls, 6×6
interior with inner walls; 1 = wall), read from the installed, pinned gymnasium-robotics (the physics
fingerprint test notices if it changes), at that package's ant scale: cells of **4 m** and walls 2 m high (``maze_size_scaling`` 4, ``maze_height`` 0.5), so the
maze spans [−16, 16]² with 4 m wide corridors. Block (row, column) is centred at
x = 4·(column + 0.5) − 16, y = 16 − 4·(row + 0.5) (row 0 at the top, +y), gymnasium-robotics' convention.
The **start** is the reset cell ``R`` of the same package's ``MEDIUM_MAZE_DIVERSE_G`` (D4RL's), (1, 1), the
top-left corner, centred at (−10, 10); the far corner cell (6, 6) is reached only around the inner walls.

Model: the thesis's Ant of ``goalbench.envs.ant_full_state`` (gymnasium's Ant asset, gear 120, RK4,
timestep 0.01, frame skip 5: 0.05 s per step; the Skew-Fit ant's own gear and timestep are [NS]), with one
box geom per wall block added to the asset's world body (gymnasium-robotics builds its walls the same way)
and a fixed overhead camera ``maze`` for rendering. gymnasium-robotics' AntMaze is not wrapped: it runs the
same asset through gymnasium's Ant-v5 with gear 150, an observation without the torso XY and a sparse reward
by default, each of which would have to be undone to get the thesis's ant and its 29-D observation.

Spaces (float64 observations):

* ``observation`` (29-D): ``qpos`` + ``qvel``: torso XYZ (3), orientation quaternion w, x, y, z (4), the 8 joint
  angles, torso linear and angular velocities (6), the 8 joint velocities. This is the thesis's "3D position
  and velocities, orientation, joint angles, and velocity of the joint angles", and its count, 29.
* ``achieved_goal`` / ``desired_goal`` (2-D): torso XY, the thesis's "target XY position".
* Action (8-D): motor commands in [−1, 1], as ``AntFullStateEnv``'s.

Reward: −‖achieved XY − desired XY‖ (thesis). Success ([NS] in the thesis): XY distance below 1.5 m, the
authors' LEAP ant-maze ``xy-success`` threshold. Horizon 300 (Table C.5); no termination.

Goals (``sample_goals``, the valid-goal set an oracle or evaluator may use; the agent never gets it): uniform
over the maze's free area, keeping points at least 0.75 m (the authors' LEAP ``wall_radius``, "ant radius")
from every wall block, by rejection sampling from the maze's square. The default goal of a reset is one such
goal, drawn from the env's seeded generator.

Start: the ant's nominal pose (upright, joints 0, torso 0.75 m high) at the start cell's centre plus Ant-v3's
reset noise (U(−0.1, 0.1) on ``qpos``, 0.1·N(0, 1) on ``qvel``, quaternion renormalised), as AntFullState.

Reset options: ``goal``, a finite 2-D XY inside the maze's free space; ``start_state``, a 15-D pose (started
at rest) or the 29-D ``qpos`` + ``qvel``, with a unit quaternion and the torso centre at least its radius
(0.25 m) from every wall; started without noise. Rendering (``rgb_array``) looks straight down on the maze.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import mujoco
import numpy as np
from gymnasium_robotics.envs.maze.maps import MEDIUM_MAZE

from .ant_full_state import FRAME_SKIP, GEAR, STATE_DIM, TIMESTEP, AntTask, asset_root, walled_model
from .core import deprecated_alias
from .renderers import ModelCamera

# The layout (1 = wall, row 0 at +y), read from the installed gymnasium-robotics so it is theirs exactly.
MAZE = tuple(tuple(int(cell) for cell in row) for row in MEDIUM_MAZE)
CELL_SIZE = 4.0  # gymnasium-robotics' ant maze_size_scaling
WALL_HEIGHT = 2.0  # maze_height 0.5 × scaling 4: far above the ant's torso (0.75 m)
START_CELL = (1, 1)  # the reset cell R of gymnasium-robotics' MEDIUM_MAZE_DIVERSE_G
WALL_CLEARANCE = 0.75  # goals this far from any wall: the authors' LEAP ant radius
TORSO_RADIUS = 0.25  # the asset's torso sphere: a start closer to a wall than this overlaps it
SUCCESS_DISTANCE = 1.5  # XY metres; the authors' LEAP ant-maze xy-success threshold ([NS] in the thesis)
GOAL_DIM = 2
_HALF_EXTENT = 0.5 * CELL_SIZE * len(MAZE)  # the maze spans [−16, 16]²


def cell_center(row: int, column: int) -> np.ndarray:
    """XY of a block's centre, gymnasium-robotics' convention (row 0 at the top)."""
    return np.array([(column + 0.5) * CELL_SIZE - _HALF_EXTENT, _HALF_EXTENT - (row + 0.5) * CELL_SIZE])


WALL_CENTERS = np.array([cell_center(i, j) for i, row in enumerate(MAZE) for j, wall in enumerate(row) if wall])
START_XY = cell_center(*START_CELL)


def wall_clearance(xy: np.ndarray) -> np.ndarray:
    """Distance from XY points (..., 2) to the nearest wall block (0 inside one), batched."""
    offset = np.abs(np.asarray(xy, dtype=np.float64)[..., None, :] - WALL_CENTERS) - 0.5 * CELL_SIZE
    return np.linalg.norm(np.maximum(offset, 0.0), axis=-1).min(axis=-1)


def build_model() -> mujoco.MjModel:
    """The thesis's Ant (``ant_full_state``'s physics) with the labyrinth's wall blocks and an overhead camera."""
    blocks = np.array([(centre, (CELL_SIZE / 2, CELL_SIZE / 2)) for centre in WALL_CENTERS])
    return walled_model(asset_root(GEAR, TIMESTEP), blocks, WALL_HEIGHT, "maze", 2.6 * _HALF_EXTENT)


class AntLabyrinthEnv(AntTask):
    """The thesis's Ant in a walled labyrinth; the goal is a torso XY in the maze's free space."""

    coverage_dims = (0, 1)  # the torso XY: the goal itself
    metadata = {"render_modes": ["rgb_array"], "render_fps": int(round(1.0 / (TIMESTEP * FRAME_SKIP)))}
    render_camera = "maze"  # straight down on the whole labyrinth

    def __init__(
        self, max_episode_steps: int, render_mode: str | None = None, width: int = 480, height: int = 480
    ) -> None:
        self._set_episode_settings(max_episode_steps, render_mode)
        self._set_frame_size(width, height)
        self.model = build_model()
        self.data = mujoco.MjData(self.model)
        xy = gym.spaces.Box(-_HALF_EXTENT, _HALF_EXTENT, shape=(GOAL_DIM,), dtype=np.float64)
        self.observation_space = gym.spaces.Dict(
            {
                "observation": gym.spaces.Box(-np.inf, np.inf, shape=(STATE_DIM,), dtype=np.float64),
                "achieved_goal": xy,
                "desired_goal": xy,
            }
        )
        self.action_space = gym.spaces.Box(-1.0, 1.0, shape=(self.model.nu,), dtype=np.float32)
        self.nominal_start = self.model.qpos0.copy()  # the asset's pose, moved to the start cell
        self.nominal_start[:2] = START_XY
        self._goal = START_XY.copy()
        self.camera = ModelCamera(self.model, self.render_camera, self.height, self.width)
        self._steps = 0
        self.data.qpos[:] = self.nominal_start  # the nominal start until the first reset
        mujoco.mj_forward(self.model, self.data)

    # --- GoalTask contract ----------------------------------------------------------------------------

    def compute_reward(self, achieved_goal: np.ndarray, desired_goal: np.ndarray, info: Any) -> np.ndarray:
        return -self.goal_distance(achieved_goal, desired_goal)["distance"]

    def goal_distance(self, achieved_goal: np.ndarray, desired_goal: np.ndarray) -> dict[str, np.ndarray]:
        difference = np.asarray(achieved_goal, dtype=np.float64) - np.asarray(desired_goal, dtype=np.float64)
        if difference.shape[-1:] != (GOAL_DIM,):
            raise ValueError(f"goals must have a last axis of size {GOAL_DIM} (torso XY), got shape {difference.shape}")
        return {"distance": np.linalg.norm(difference, axis=-1)}

    def sample_goals(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """``n`` XY goals uniform over the free area at least ``WALL_CLEARANCE`` from the walls, (n, 2)."""
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 0:
            raise ValueError(f"n must be a non-negative integer, got {n!r}")
        goals = np.empty((0, GOAL_DIM))
        while len(goals) < n:  # about a quarter of the square is kept: batches of 8n take one or two rounds
            candidates = rng.uniform(-_HALF_EXTENT, _HALF_EXTENT, size=(8 * int(n), GOAL_DIM))
            goals = np.concatenate([goals, candidates[wall_clearance(candidates) >= WALL_CLEARANCE]])
        return goals[:n]

    def evaluation_state(self) -> dict[str, np.ndarray]:
        return {"achieved_goal": self.data.qpos[:2].copy(), "desired_goal": self._goal.copy()}

    # --- Gymnasium API --------------------------------------------------------------------------------

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        options = self._reset_options(options)
        self._goal = (
            self._checked_goal(options["goal"]) if "goal" in options else self.sample_goals(1, self.np_random)[0]
        )
        self._start(options)
        return self._observation(), self._info()

    def _checked_goal(self, value: Any) -> np.ndarray:
        goal = np.asarray(value, dtype=np.float64)
        if goal.shape != (GOAL_DIM,) or not np.all(np.isfinite(goal)):
            raise ValueError(f"reset option 'goal' must be a finite 2-D torso XY, got {value!r}")
        if np.abs(goal).max() > _HALF_EXTENT or wall_clearance(goal) <= 0.0:
            raise ValueError(
                f"reset option 'goal' {goal.tolist()} is inside a wall or outside the maze "
                f"[-{_HALF_EXTENT:g}, {_HALF_EXTENT:g}]^2; goals must lie in its free cells"
            )
        return goal.copy()

    def _checked_start(self, value: Any) -> tuple[np.ndarray, np.ndarray]:
        pose, velocity = super()._checked_start(value)
        if np.abs(pose[:2]).max() > _HALF_EXTENT or wall_clearance(pose[:2]) < TORSO_RADIUS:
            raise ValueError(
                f"reset option 'start_state' puts the torso at {pose[:2].tolist()}, within "
                f"{TORSO_RADIUS} m of a wall or outside the maze; start it in a free cell"
            )
        return pose, velocity

    def _observation(self) -> dict[str, np.ndarray]:
        return {
            "observation": np.concatenate([self.data.qpos, self.data.qvel]),
            "achieved_goal": self.data.qpos[:2].copy(),
            "desired_goal": self._goal.copy(),
        }

    def _info(self) -> dict[str, Any]:
        distance = self.goal_distance(self.data.qpos[:2], self._goal)["distance"]
        return {"is_success": bool(distance < SUCCESS_DISTANCE)}


def __getattr__(name: str) -> type:
    return deprecated_alias(__name__, name, {"AntMazeEnv": AntLabyrinthEnv})  # the old name, for one release
