"""Box 2D: the continuous point-mass task of thesis Fig 2.4 and Table 2.1 (App. B.4.1, Table B.2).

Geometry (lead's decisions; thesis App. B.4.1, whose "4x4 with a 2x2 box" cannot hold its own start and goal):

* The thesis says "the state is a 4x4 with a 2x2 box in the middle", which cannot hold its own start
  (−3.5, −2) and desired outcome (3.5, 2). The authors' env (multiworld ``Point2D-Box-Wall``, ODAC's
  ``gcac`` branch of the authors' released code) has the arena [−4, 4]² and a box of half-extent 2 at the origin:
  the thesis's layout scaled ×2, which fits both points. That is what is built here, and it is the same
  arena and box as the tabular ``Box2DGrid`` (Fig 2.1).
* The agent is a ball of radius 0.5 (the authors' ``ball_radius``): its centre cannot enter the box
  inflated by the radius, the open square (−2.5, 2.5)². The centre is clipped to the arena [−4, 4]².
* Start (−3.5, −2) and desired outcome (3.5, 2), both fixed (App. B.4.1): every reset (without a ``goal``
  option) starts at the same point with the same goal, whatever the seed; only the action noise is random.
  ``sample_goals`` (uniform over the free arena) is for relabelling, never an episode's goal. They lie on
  opposite sides of the box, so going straight at the goal runs into the box's left face: the agent must go around it.

Dynamics (App. B.4.1): the action is an XY velocity command in [−1, 1]², scaled by the maximum velocity 0.2
per axis. Gaussian noise with standard deviation 10% of the maximum (0.02 per axis) is added, and the noisy
velocity is clipped to ±0.2 so the maximum velocity holds ([NS] whether the noise may exceed it). A step that
would enter the box stops at the face it crosses first and keeps the other coordinate's motion (the ball
slides along the face), as the authors' collision handling clamps the crossed coordinate; the face is found
by the slab rule (the axis whose face the straight segment reaches last is the one it enters through).

Observations: ``observation`` and ``achieved_goal`` are the ball's centre, ``desired_goal`` the goal (2-D,
float64). Reward: the authors' default ``dense`` reward −‖achieved − desired‖ (the thesis's hand-crafted SAC
oracle reward; HER and ODAC compute their own from the goals). Success ([NS] in the thesis): the centre within
0.5 (one ball radius) of the goal. Horizon 100 (Table B.2); no termination.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from .core import PointGoalTask

ARENA_HALF_EXTENT = 4.0  # authors' boundary_dist: the centre stays in [−4, 4]²
BOX_HALF_EXTENT = 2.0  # authors' box wall half-extent (wall_thickness 2.0)
BALL_RADIUS = 0.5  # authors' ball_radius; the box is inflated by it
BLOCKED_HALF_EXTENT = BOX_HALF_EXTENT + BALL_RADIUS  # the centre never enters the open square (−2.5, 2.5)²
MAX_VELOCITY = 0.2  # App. B.4.1: "the maximum velocity is 0.2 in each dimension"
NOISE_STD = 0.1 * MAX_VELOCITY  # App. B.4.1: Gaussian action noise, 10% of the maximum action magnitude
START = (-3.5, -2.0)  # App. B.4.1
DESIRED_GOAL = (3.5, 2.0)  # App. B.4.1
SUCCESS_DISTANCE = 0.5  # [NS]; one ball radius (the authors' leap branch used 0.5, master 0.6)


def in_blocked_square(points: np.ndarray) -> np.ndarray:
    """Whether centres (shape (..., 2)) lie inside the open inflated box, where the ball cannot be."""
    return np.all(np.abs(np.asarray(points, dtype=np.float64)) < BLOCKED_HALF_EXTENT, axis=-1)


def move(position: np.ndarray, velocity: np.ndarray) -> np.ndarray:
    """One step of the ball from a free ``position`` with ``velocity``: arena clip, then box collision."""
    target = np.clip(position + velocity, -ARENA_HALF_EXTENT, ARENA_HALF_EXTENT)
    if not in_blocked_square(target):
        return target
    # The segment enters the slab |p_axis| < B at time t_axis (−inf on an axis it starts inside); it enters
    # the square when it is inside both slabs, i.e. through the face of the axis with the later time.
    entry_times = []
    for axis in range(2):
        start, step = position[axis], target[axis] - position[axis]
        if abs(start) >= BLOCKED_HALF_EXTENT:
            entry_times.append((np.sign(start) * BLOCKED_HALF_EXTENT - start) / step)
        else:
            entry_times.append(-np.inf)
    axis = int(np.argmax(entry_times))
    target[axis] = np.sign(position[axis]) * BLOCKED_HALF_EXTENT
    return target


class Box2DEnv(PointGoalTask):
    """Continuous Box 2D point mass with a box obstacle, action noise and a fixed desired outcome."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(self, max_episode_steps: int, render_mode: str | None = None, render_size: int = 84) -> None:
        self._set_episode_settings(max_episode_steps, render_mode)
        if render_size < 8:
            raise ValueError(f"render_size must be at least 8 pixels, got {render_size}")
        self.render_size = int(render_size)
        point = gym.spaces.Box(-ARENA_HALF_EXTENT, ARENA_HALF_EXTENT, shape=(2,), dtype=np.float64)
        self.observation_space = gym.spaces.Dict({"observation": point, "achieved_goal": point, "desired_goal": point})
        self.action_space = gym.spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        self.start = np.array(START)
        self.desired_goal = np.array(DESIRED_GOAL)
        self._position = self.start.copy()
        self._goal = self.desired_goal.copy()
        self._steps = 0

    # --- GoalTask contract ----------------------------------------------------------------------------

    def sample_goals(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """``n`` points uniform over the free arena (outside the inflated box), shape (n, 2)."""
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 0:
            raise ValueError(f"n must be a non-negative integer, got {n!r}")
        points = rng.uniform(-ARENA_HALF_EXTENT, ARENA_HALF_EXTENT, size=(int(n), 2))
        rejected = in_blocked_square(points)
        while rejected.any():
            points[rejected] = rng.uniform(-ARENA_HALF_EXTENT, ARENA_HALF_EXTENT, size=(int(rejected.sum()), 2))
            rejected = in_blocked_square(points)
        return points

    # --- Gymnasium API --------------------------------------------------------------------------------

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        options = self._reset_options(options)
        self._goal = self._free_point(options["goal"], "goal") if "goal" in options else self.desired_goal.copy()
        self._position = (
            self._free_point(options["start_state"], "start_state") if "start_state" in options else self.start.copy()
        )
        self._steps = 0
        return self._observation(), self._info()

    def step(self, action: Any):
        action = np.asarray(action, dtype=np.float64)
        if action.shape != (2,) or not np.all(np.isfinite(action)):
            raise ValueError(f"action must be a finite XY velocity command of shape (2,) in [-1, 1], got {action!r}")
        velocity = MAX_VELOCITY * np.clip(action, -1.0, 1.0) + self.np_random.normal(0.0, NOISE_STD, size=2)
        self._position = move(self._position, np.clip(velocity, -MAX_VELOCITY, MAX_VELOCITY))
        return self._step_result()

    def render(self) -> np.ndarray | None:
        if self.render_mode != "rgb_array":
            return None
        size = self.render_size
        # Pixel centres in arena coordinates; row 0 is the top of the image (y = +4).
        coordinates = (np.arange(size) + 0.5) / size * 2 * ARENA_HALF_EXTENT - ARENA_HALF_EXTENT
        x, y = np.meshgrid(coordinates, coordinates[::-1])
        image = np.full((size, size, 3), 255, dtype=np.uint8)
        image[(np.abs(x) < BOX_HALF_EXTENT) & (np.abs(y) < BOX_HALF_EXTENT)] = (60, 60, 60)
        for centre, colour in ((self._goal, (40, 180, 40)), (self._position, (40, 40, 200))):
            image[np.hypot(x - centre[0], y - centre[1]) < BALL_RADIUS] = colour
        return image

    def _free_point(self, value: Any, name: str) -> np.ndarray:
        point = np.asarray(value, dtype=np.float64)
        if point.shape != (2,) or not np.all(np.isfinite(point)):
            raise ValueError(f"reset option {name!r} must be a finite 2-D point, got {value!r}")
        if np.any(np.abs(point) > ARENA_HALF_EXTENT) or in_blocked_square(point):
            raise ValueError(
                f"reset option {name!r} {point.tolist()} is not a free point: it must lie in the arena "
                f"[-{ARENA_HALF_EXTENT}, {ARENA_HALF_EXTENT}]² and outside the inflated box "
                f"(-{BLOCKED_HALF_EXTENT}, {BLOCKED_HALF_EXTENT})²"
            )
        return point.copy()

    def _info(self) -> dict[str, Any]:
        distance = float(np.linalg.norm(self._position - self._goal))
        return {"is_success": distance < SUCCESS_DISTANCE}
