"""2D Navigation: LEAP's point mass in a room with a U-shaped wall (thesis §4.2.2.1, App. D.2.2.1, Figs 4.6, 4.9, D.5).

The thesis: an 8 × 8 room, a U-shaped wall in the centre, walls 1 unit thick, the agent a circle of radius 0.5 that
"can attempt to move up to 0.15 units in either dimension" per step, Tmax = 100, 48 × 48 RGB top-down images.
Training draws random starts and goals; the fixed evaluator's hard cases are in ``benchmark/navigation2d.py``.
Choices where the thesis is silent ([NS]):

* **Layout** (y up; image row 0 is y = +4): the room [−4, 4]²; the U opens upward, its arms x ∈ ±[1.5, 2.5] for
  y ∈ [−1.5, 2.5], its base (the horizontal wall) y ∈ [−1.5, −0.5] for x ∈ [−2.5, 2.5]. It encloses the 3 × 3
  centre square (−1.5, 1.5) × (−0.5, 2.5), where evaluation starts; "below the horizontal wall" is below the base.
* **Collisions**: the whole agent stays in the room (centre in [−3.5, 3.5]²) and out of the walls: its centre never
  enters a wall inflated by the radius (square corners, so the circle never touches a wall). A step that would stop
  at the face it crosses first and keeps the other coordinate's motion, so the agent slides along walls (the slab
  rule of ``envs/box2d.py``, wall by wall). The action in [−1, 1]² (clipped) times 0.15 is the step; no noise.
* **Success** (Fig D.5: "ends below the horizontal wall and within a diameter of the intended goal"): the centre
  lower than the base's lower face (y < −1.5) and closer than 1.0 to the goal. [AMBIG] whether the centre or the
  whole circle must be below: the two differ only beside the base's ends.
* **Images**: white floor, grey walls, a blue agent whose edge is anti-aliased (pixel coverage), so a 0.15 step,
  0.9 px at 48 px, shows in the image. The agent's view never shows the goal; ``render()`` draws it in green.

Observations: ``observation`` = ``achieved_goal`` = the centre, ``desired_goal`` the goal (2-D, float64); reward
−‖achieved − desired‖. The image version (``VisualNavigation2D``) is ``envs/image_goal.py`` over this task.
"""

from __future__ import annotations

from functools import lru_cache
from typing import Any

import gymnasium as gym
import numpy as np

from .core import PointGoalTask

ROOM_HALF_EXTENT = 4.0  # App. D.2.2.1: 8 × 8 units
AGENT_RADIUS = 0.5  # App. D.2.2.1
MAX_STEP = 0.15  # App. D.2.2.1: "up to 0.15 units in either dimension"
CENTRE_LIMIT = ROOM_HALF_EXTENT - AGENT_RADIUS  # the agent's centre stays in [−3.5, 3.5]²
# The U's three walls, 1 unit thick (App. D.2.2.1), as boxes (x_low, y_low, x_high, y_high): left arm, right arm, base.
WALLS = np.array([[-2.5, -1.5, -1.5, 2.5], [1.5, -1.5, 2.5, 2.5], [-2.5, -1.5, 2.5, -0.5]])
BLOCKED = WALLS + np.array([-AGENT_RADIUS, -AGENT_RADIUS, AGENT_RADIUS, AGENT_RADIUS])  # where the centre cannot be
BELOW_WALL_Y = float(WALLS[2, 1])  # the base's lower face: success needs the centre below it
SUCCESS_DISTANCE = 2 * AGENT_RADIUS  # "within a diameter" (Fig D.5)
# Evaluation regions of centres (§4.2.2.1), as (low, high) corners: inside the centre square (the whole circle in it),
# and "directly below the U-shaped wall" (under the base's span, between it and the floor).
START_REGION = (np.array([-1.0, 0.0]), np.array([1.0, 2.0]))
GOAL_REGION = (np.array([-2.5, -CENTRE_LIMIT]), np.array([2.5, float(BLOCKED[2, 1])]))
VIEW_CAMERA = "top_down"  # the one view (the image version passes its task's camera to ``render_view``)
FLOOR, WALL, AGENT, GOAL = (255, 255, 255), (90, 90, 90), (40, 40, 200), (40, 180, 40)


def in_wall(points: np.ndarray) -> np.ndarray:
    """Whether centres (shape (..., 2)) lie inside an inflated wall (open boxes: a face itself is free)."""
    points = np.asarray(points, dtype=np.float64)[..., None, :]
    inside = (points > BLOCKED[:, :2]) & (points < BLOCKED[:, 2:])
    return np.asarray(inside.all(axis=-1).any(axis=-1))


def reached(points: np.ndarray, goals: np.ndarray) -> np.ndarray:
    """The thesis's success (module docstring) of centres ``points`` for ``goals``, batched over leading axes."""
    points, goals = np.asarray(points, dtype=np.float64), np.asarray(goals, dtype=np.float64)
    near = np.linalg.norm(points - goals, axis=-1) < SUCCESS_DISTANCE
    return np.asarray(near & (points[..., 1] < BELOW_WALL_Y))


def move(position: np.ndarray, step: np.ndarray) -> np.ndarray:
    """One step of the centre from a free ``position``: clipped to the room, then stopped at each wall it would enter,
    at the face it crosses first (the slab rule), keeping the motion along that face."""
    target = np.clip(position + step, -CENTRE_LIMIT, CENTRE_LIMIT)
    for _ in range(len(BLOCKED)):  # a step into a corner of two walls is stopped by each in turn
        hits = [box for box in BLOCKED if np.all(target > box[:2]) and np.all(target < box[2:])]
        if not hits:
            return target
        low, high = hits[0][:2], hits[0][2:]
        # Axis by axis, the time the segment enters the wall's slab (−inf on an axis it starts inside): it enters the
        # box through the face of the axis it enters last.
        motion = target - position
        faces = np.where(position <= low, low, high)
        outside = (position <= low) | (position >= high)
        with np.errstate(divide="ignore", invalid="ignore"):
            entry = np.where(outside, (faces - position) / motion, -np.inf)
        axis = int(np.argmax(entry))
        target[axis] = faces[axis]
    return target if not in_wall(target) else position.copy()


class TopDownView:
    """The room seen from above, drawn in numpy: walls from a per-size cached background, the agent (and, for
    ``render()``, the goal) as anti-aliased discs. ``envs/image_goal.py`` renders through ``render_view``."""

    def __init__(self) -> None:
        self.agent = np.zeros(2)

    def render_view(self, width: int, height: int, camera: str, goal: np.ndarray | None = None) -> np.ndarray:
        """The (height, width, 3) uint8 image of the room with the agent, and the goal's disc if ``goal`` is given."""
        if camera != VIEW_CAMERA or width != height or width < 8:
            raise ValueError(
                f"the room is seen from {VIEW_CAMERA!r} in square images of at least 8 px, got camera {camera!r} at "
                f"{width}x{height}"
            )
        image = _background(int(width)).copy()
        if goal is not None:
            _draw_disc(image, goal, GOAL)
        _draw_disc(image, self.agent, AGENT)
        return image


@lru_cache(maxsize=8)
def _background(size: int) -> np.ndarray:
    """Floor and walls at ``size`` px (read-only; callers copy it)."""
    centres = (np.arange(size) + 0.5) / size * 2 * ROOM_HALF_EXTENT - ROOM_HALF_EXTENT
    x, y = centres[None, :], centres[::-1, None]
    image = np.empty((size, size, 3), dtype=np.uint8)
    image[:] = FLOOR
    for x_low, y_low, x_high, y_high in WALLS:
        image[(x > x_low) & (x < x_high) & (y > y_low) & (y < y_high)] = WALL
    image.setflags(write=False)
    return image


def _draw_disc(image: np.ndarray, centre: np.ndarray, colour: tuple[int, int, int]) -> None:
    """Blend a disc of the agent's radius at room point ``centre`` into ``image``, each pixel by its coverage
    (1 inside, 0 outside, linear over the pixel at the edge)."""
    size = image.shape[0]
    scale = size / (2 * ROOM_HALF_EXTENT)  # pixels per unit
    column, row = (centre[0] + ROOM_HALF_EXTENT) * scale, (ROOM_HALF_EXTENT - centre[1]) * scale
    radius = AGENT_RADIUS * scale
    rows = slice(max(int(row - radius - 1), 0), min(int(row + radius + 2), size))
    columns = slice(max(int(column - radius - 1), 0), min(int(column + radius + 2), size))
    distance = np.hypot(
        np.arange(columns.start, columns.stop)[None, :] + 0.5 - column,
        np.arange(rows.start, rows.stop)[:, None] + 0.5 - row,
    )
    coverage = np.clip(radius + 0.5 - distance, 0.0, 1.0)[..., None]
    window = image[rows, columns]
    window[:] = (window * (1.0 - coverage) + np.array(colour) * coverage + 0.5).astype(np.uint8)


class Navigation2DEnv(PointGoalTask):
    """LEAP's 2D Navigation: a point mass of radius 0.5 around a U-shaped wall (module docstring)."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}
    view_camera = VIEW_CAMERA
    coverage_dims = (0, 1)  # the agent's own position is the goal

    def __init__(self, max_episode_steps: int, render_mode: str | None = None, render_size: int = 84) -> None:
        self._set_episode_settings(max_episode_steps, render_mode)
        if isinstance(render_size, bool) or not isinstance(render_size, int) or render_size < 8:
            raise ValueError(f"render_size must be an integer number of pixels >= 8, got {render_size!r}")
        self.render_size = render_size
        point = gym.spaces.Box(-CENTRE_LIMIT, CENTRE_LIMIT, shape=(2,), dtype=np.float64)
        self.observation_space = gym.spaces.Dict({"observation": point, "achieved_goal": point, "desired_goal": point})
        self.action_space = gym.spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        self.scene = TopDownView()
        self._position = np.zeros(2)
        self._goal = np.zeros(2)
        self._steps = 0

    # --- GoalTask contract ----------------------------------------------------------------------------

    def sample_goals(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """``n`` centres uniform over the free room (outside the inflated walls), shape (n, 2): training goals."""
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 0:
            raise ValueError(f"n must be a non-negative integer, got {n!r}")
        points = rng.uniform(-CENTRE_LIMIT, CENTRE_LIMIT, size=(int(n), 2))
        rejected = in_wall(points)
        while rejected.any():
            points[rejected] = rng.uniform(-CENTRE_LIMIT, CENTRE_LIMIT, size=(int(rejected.sum()), 2))
            rejected = in_wall(points)
        return points

    def view_start_for_goal(self, goal: np.ndarray) -> np.ndarray:
        """The start that shows ``goal`` achieved: the agent at the goal (how the image version makes goal images)."""
        return self._free_point(goal, "goal")

    # --- Gymnasium API --------------------------------------------------------------------------------

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        options = self._reset_options(options)
        # Training: a random goal and a random start, both in free space (§4.2.2.1); the evaluator pins both.
        goal = options["goal"] if "goal" in options else self.sample_goals(1, self.np_random)[0]
        start = options["start_state"] if "start_state" in options else self.sample_goals(1, self.np_random)[0]
        self._goal = self._free_point(goal, "goal")
        self._place(self._free_point(start, "start_state"))
        self._steps = 0
        return self._observation(), self._info()

    def step(self, action: Any):
        action = np.asarray(action, dtype=np.float64)
        if action.shape != (2,) or not np.all(np.isfinite(action)):
            raise ValueError(
                f"action must be a finite 2-D velocity command of shape (2,) in [-1, 1] (scaled by {MAX_STEP} per "
                f"step), got {action!r} of shape {action.shape}"
            )
        self._place(move(self._position, MAX_STEP * np.clip(action, -1.0, 1.0)))
        return self._step_result()

    def render(self) -> np.ndarray | None:
        if self.render_mode is None:
            return None
        return self.scene.render_view(self.render_size, self.render_size, VIEW_CAMERA, goal=self._goal)

    # --- internals -----------------------------------------------------------------------------------

    def _place(self, position: np.ndarray) -> None:
        self._position = position
        self.scene.agent = position

    def _free_point(self, value: Any, name: str) -> np.ndarray:
        point = np.asarray(value, dtype=np.float64)
        if point.shape != (2,) or not np.all(np.isfinite(point)):
            raise ValueError(f"reset option {name!r} must be a finite 2-D point, got {value!r}")
        if np.any(np.abs(point) > CENTRE_LIMIT) or in_wall(point):
            raise ValueError(
                f"reset option {name!r} {point.tolist()} is not a free point for the agent's centre: it must lie in "
                f"[-{CENTRE_LIMIT}, {CENTRE_LIMIT}]² (the room less the agent's radius) and outside the walls "
                f"inflated by the radius, boxes (x_low, y_low, x_high, y_high) {BLOCKED.tolist()}"
            )
        return point.copy()

    def _info(self) -> dict[str, Any]:
        return {"is_success": bool(reached(self._position, self._goal))}
