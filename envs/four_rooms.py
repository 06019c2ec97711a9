"""Four Rooms: the 2-D point-mass arena of the idealised Skew-Fit experiment (thesis Fig 3.11, App. C.2.4).

Geometry (lead's decisions: §3.2.4 says 11 × 11 units, App. C.2.4 20 × 20; the authors' released 2-D point envs):

* The arena is the square [0, size]² (x right, y up). ``size`` = 11 units as in the main text (§3.2.4:
  "the entire environment is 11 × 11 units"), so each block of the layout, and each cell of the thesis's
  11×11 entropy grid, is exactly one unit. ``size=20.0`` gives App. C.2.4's "20 x 20" version: the blocks
  scale to 20/11 and the noise scales with them.
* The layout is the authors' four-room block matrix (multiworld ``maze/four_room.npy``): an 11×11 boolean
  wall matrix indexed ``[row, column]``, row 0 at the bottom (small y). A vertical wall fills column 5 with
  one-cell doors at rows 2 and 9; the left horizontal wall fills row 5, columns 0-4, with a door at column 1;
  the right horizontal wall fills row 6, columns 6-10, with a door at column 8. That leaves 104 valid
  cells. Walls are the closed wall-cell squares; the arena's edge is the boundary.
* The start is the centre of the bottom-right corner cell (main text: "the agent begins in the bottom-right
  room"; App. C.2.3.2's "bottom left corner" is taken as a slip).

Dynamics (App. C.2.4): the action is a target position in the arena, not a velocity: the action space is the
commanded position's box, ``Box(0, size, shape=(2,))`` (``Box(0, 11)`` per axis as registered), not the usual
symmetric [−1, 1] (``gymnasium.utils.env_checker`` warns about that; a method with [−1, 1] outputs rescales them).
The agent moves in a straight line toward it and stops at the first contact with a wall or the boundary ("if a move
would pass through or into a wall, the agent stops at the wall"), then a Gaussian displacement with std 0.0605 ×
(size / 11) is applied, and stopped by walls in the same way. The agent is a point (no radius), so every valid cell
is reachable; it may touch and slide along a wall face but never enter a wall's interior. Actions outside the arena
are clipped to it.

Observation = achieved_goal = the 2-D position; desired_goal = the 2-D goal. Reward = −Euclidean distance.
``is_success`` means distance < 0.5 × (size / 11), half a cell ([NS]: the thesis reports no success rate
for this task; half a cell is the resolution of its entropy grid).

``sample_goals`` is uniform over the valid area. ``project_to_valid`` is the oracle's reach in the idealised
Skew-Fit experiment: the free space is connected, so a near-perfect policy commanded toward any point ends at
the valid point nearest to it, whatever the start. ``move`` is the vectorised straight-line dynamics.

The valid set is the union of the closed valid-cell squares (every point the agent can be at, including the
faces of walls). On the 11×11 grid a point on a face shared by a valid and a wall cell belongs to the valid
cell (``cell_index``), so every valid point, and every output of ``project_to_valid``, maps to a valid cell.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from .core import PointGoalTask

GRID_SIZE = 11  # §3.2.4: the 11×11 layout and "discretization onto an 11x11 grid"
MAIN_TEXT_SIZE = 11.0  # §3.2.4: "the entire environment is 11 × 11 units"
DISPLACEMENT_STD = 0.0605  # App. C.2.4 (main text rounds it to 0.06), in units of the 11-unit arena
SUCCESS_CELLS = 0.5  # [NS] success radius in cells: half a cell, see module docstring
# Start: centre of the bottom-right corner cell, as (column, row).
START_CELL = (GRID_SIZE - 1, 0)
# Boundary snapping tolerance, in blocks: a point this close above a grid line may belong to the cell below.
_FACE_TOLERANCE = 1e-9


def four_room_walls() -> np.ndarray:
    """The 11×11 wall matrix, ``[row, column]``, row 0 at the bottom (multiworld ``four_room.npy``)."""
    walls = np.zeros((GRID_SIZE, GRID_SIZE), dtype=bool)
    walls[:, 5] = True
    walls[[2, 9], 5] = False  # doors between the left and right rooms
    walls[5, 0:5] = True
    walls[5, 1] = False  # door between the bottom-left and top-left rooms
    walls[6, 6:11] = True
    walls[6, 8] = False  # door between the bottom-right and top-right rooms
    return walls


def _wall_boxes(walls: np.ndarray) -> np.ndarray:
    """Wall rectangles (x_lo, y_lo, x_hi, y_hi) in blocks whose open interiors cover the walls' interior.

    Every maximal horizontal and vertical run of wall cells becomes one rectangle, so rectangles overlap at
    junctions and a path cannot slip along the seam between two wall cells. That covers the interior of the
    union exactly when no 2×2 square of cells is all wall, which holds for one-block-thick walls.
    """
    blocks = walls[:-1, :-1] & walls[1:, :-1] & walls[:-1, 1:] & walls[1:, 1:]
    if blocks.any():
        raise ValueError("wall layouts with a 2×2 block of wall cells are not supported")
    boxes = set()
    for transpose in (False, True):
        lines = walls.T if transpose else walls
        for line_index, line in enumerate(lines):
            padded = np.concatenate([[False], line, [False]])
            edges = np.flatnonzero(padded[1:] != padded[:-1])
            for start, stop in zip(edges[::2], edges[1::2]):
                if transpose:  # a vertical run in column line_index, rows start..stop-1
                    boxes.add((line_index, start, line_index + 1, stop))
                else:  # a horizontal run in row line_index, columns start..stop-1
                    boxes.add((start, line_index, stop, line_index + 1))
    # Drop runs that lie inside a longer one (a wall cell's one-cell run across a wall).
    maximal = [
        box
        for box in boxes
        if not any(
            other != box and other[0] <= box[0] and other[1] <= box[1] and other[2] >= box[2] and other[3] >= box[3]
            for other in boxes
        )
    ]
    return np.array(sorted(maximal), dtype=np.float64)


class FourRoomsEnv(PointGoalTask):
    """Point agent in four rooms; actions are target positions, stopped by walls (thesis App. C.2.4)."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 4}

    def __init__(self, max_episode_steps: int, size: float = MAIN_TEXT_SIZE, render_mode: str | None = None) -> None:
        self._set_episode_settings(max_episode_steps, render_mode)
        if not (np.isfinite(size) and size > 0):
            raise ValueError(f"size must be a positive number of units (11 main text, 20 appendix), got {size}")
        self.size = float(size)
        self.block = self.size / GRID_SIZE
        self.displacement_std = DISPLACEMENT_STD * self.block
        self.success_distance = SUCCESS_CELLS * self.block

        self._walls = four_room_walls()
        self._wall_boxes = _wall_boxes(self._walls) * self.block  # (B, 4) x_lo, y_lo, x_hi, y_hi
        rows, columns = np.nonzero(~self._walls)
        self._valid_lows = np.stack([columns, rows], axis=1) * self.block  # (104, 2) lower-left corners
        self.start_position = (np.array(START_CELL, dtype=np.float64) + 0.5) * self.block

        point = gym.spaces.Box(0.0, self.size, shape=(2,), dtype=np.float64)
        self.observation_space = gym.spaces.Dict({"observation": point, "achieved_goal": point, "desired_goal": point})
        self.action_space = gym.spaces.Box(0.0, self.size, shape=(2,), dtype=np.float64)

        self._position = self.start_position.copy()
        self._goal = self.start_position.copy()
        self._steps = 0

    # --- geometry helpers (public: the idealised Skew-Fit oracle and the coverage evaluator use them) ------

    @property
    def num_valid_cells(self) -> int:
        return len(self._valid_lows)

    def valid_mask(self) -> np.ndarray:
        """(11, 11) boolean, ``[row, column]``, True on the 104 valid (non-wall) cells."""
        return ~self._walls

    def cell_index(self, points: np.ndarray) -> np.ndarray:
        """Integer ``(row, column)`` cells of arena points, shape (..., 2) -> (..., 2).

        Points are clipped to the arena first; the top/right edge belongs to the last cell; a point on a
        face shared by a valid and a wall cell belongs to the valid cell.
        """
        points = self._as_points(points, "points")
        scaled = np.clip(points, 0.0, self.size) / self.block
        floor = np.minimum(np.floor(scaled), GRID_SIZE - 1).astype(np.int64)
        below = np.clip(np.floor(scaled - _FACE_TOLERANCE), 0, GRID_SIZE - 1).astype(np.int64)
        column, row = floor[..., 0], floor[..., 1]
        # Prefer the floor cell; otherwise the first valid neighbour across a face the point lies on.
        for candidate_column, candidate_row in (
            (below[..., 0], floor[..., 1]),
            (floor[..., 0], below[..., 1]),
            (below[..., 0], below[..., 1]),
        ):
            in_wall = self._walls[row, column]
            use = in_wall & ~self._walls[candidate_row, candidate_column]
            column, row = np.where(use, candidate_column, column), np.where(use, candidate_row, row)
        return np.stack([row, column], axis=-1)

    def room_mask(self, point: np.ndarray) -> np.ndarray:
        """(11, 11) boolean mask of the room holding a valid ``point``: the valid cells connected to its cell
        without passing through a door (a valid cell between two wall cells, left-right or above-below)."""
        row, column = self.cell_index(np.asarray(point, dtype=np.float64))
        valid = ~self._walls
        padded = np.pad(self._walls, 1, constant_values=False)
        doors = valid & ((padded[1:-1, :-2] & padded[1:-1, 2:]) | (padded[:-2, 1:-1] & padded[2:, 1:-1]))
        if not valid[row, column] or doors[row, column]:
            raise ValueError(f"point {np.asarray(point).tolist()} is not inside a room (it is in a wall or a door)")
        room = np.zeros_like(valid)
        frontier = [(row, column)]
        while frontier:
            r, c = frontier.pop()
            if 0 <= r < GRID_SIZE and 0 <= c < GRID_SIZE and valid[r, c] and not doors[r, c] and not room[r, c]:
                room[r, c] = True
                frontier += [(r + 1, c), (r - 1, c), (r, c + 1), (r, c - 1)]
        return room

    def sample_in_cells(self, mask: np.ndarray, n: int, rng: np.random.Generator) -> np.ndarray:
        """``n`` points uniform over the cells where the (11, 11) ``mask`` is True, shape (n, 2)."""
        rows, columns = np.nonzero(mask)
        if len(rows) == 0:
            raise ValueError("mask selects no cells")
        cells = rng.integers(len(rows), size=n)
        lows = np.stack([columns[cells], rows[cells]], axis=1) * self.block
        return lows + rng.random((n, 2)) * self.block

    def is_valid(self, points: np.ndarray) -> np.ndarray:
        """Whether points (..., 2) lie in the valid set (inside the arena, not in a wall's interior)."""
        points = self._as_points(points, "points")
        inside = np.all((points >= 0.0) & (points <= self.size), axis=-1)
        cells = self.cell_index(points)
        return inside & ~self._walls[cells[..., 0], cells[..., 1]]

    def project_to_valid(self, points: np.ndarray) -> np.ndarray:
        """The nearest valid point to each point (..., 2), after clipping to the arena; identity on valid points."""
        points = self._as_points(points, "points")
        flat = np.clip(points.reshape(-1, 2), 0.0, self.size)
        projected = np.empty_like(flat)
        lows, highs = self._valid_lows, self._valid_lows + self.block
        for start in range(0, len(flat), 4096):  # chunks keep the (chunk, 104, 2) temporary small
            chunk = flat[start : start + 4096]
            candidates = np.clip(chunk[:, None, :], lows[None], highs[None])  # nearest point of each valid cell
            squared = np.sum((candidates - chunk[:, None, :]) ** 2, axis=-1)
            nearest = np.argmin(squared, axis=1)
            projected[start : start + 4096] = candidates[np.arange(len(chunk)), nearest]
        return projected.reshape(points.shape)

    def move(self, positions: np.ndarray, targets: np.ndarray) -> np.ndarray:
        """Straight-line moves from valid ``positions`` toward ``targets`` (both (..., 2)), stopped at the first
        contact with a wall or the arena boundary. Touching or sliding along a wall face is allowed."""
        positions = self._as_points(positions, "positions")
        targets = self._as_points(targets, "targets")
        shape = np.broadcast_shapes(positions.shape, targets.shape)
        start = np.broadcast_to(positions, shape).reshape(-1, 2)
        delta = np.broadcast_to(targets, shape).reshape(-1, 2) - start
        with np.errstate(divide="ignore", invalid="ignore"):
            # Boundary: the largest t in [0, 1] that keeps start + t·delta in [0, size]².
            limit = np.where(delta > 0, self.size, 0.0)
            t_boundary = np.where(delta != 0, (limit - start) / delta, np.inf).min(axis=-1)
            t_stop = np.minimum(1.0, t_boundary)
            # Walls: slab test of each segment against each open wall rectangle, shape (N, B, 2).
            lows, highs = self._wall_boxes[None, :, :2], self._wall_boxes[None, :, 2:]
            moving = delta[:, None, :] != 0
            t_low = (lows - start[:, None, :]) / delta[:, None, :]
            t_high = (highs - start[:, None, :]) / delta[:, None, :]
            strictly_inside = (start[:, None, :] > lows) & (start[:, None, :] < highs)
            t_near = np.where(moving, np.minimum(t_low, t_high), np.where(strictly_inside, -np.inf, np.inf))
            t_far = np.where(moving, np.maximum(t_low, t_high), np.where(strictly_inside, np.inf, -np.inf))
        t_enter, t_exit = t_near.max(axis=-1), t_far.min(axis=-1)
        hits = (t_enter < t_exit) & (t_exit > 0.0) & (t_enter < t_stop[:, None])
        t_wall = np.where(hits, np.maximum(t_enter, 0.0), np.inf)
        blocking = np.argmin(t_wall, axis=1)
        rows = np.arange(len(start))
        wall_first = t_wall[rows, blocking] < t_stop
        t_final = np.where(wall_first, t_wall[rows, blocking], t_stop)
        final = np.clip(start + t_final[:, None] * delta, 0.0, self.size)
        # Snap the coordinate that entered the blocking wall exactly onto its face, against rounding.
        axis = np.argmax(t_near[rows, blocking], axis=-1)
        face = np.where(delta[rows, axis] > 0, self._wall_boxes[blocking, axis], self._wall_boxes[blocking, axis + 2])
        final[rows[wall_first], axis[wall_first]] = face[wall_first]
        return final.reshape(shape)

    # --- GoalTask contract --------------------------------------------------------------------------------

    def sample_goals(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """Uniform over the valid area, shape (n, 2): a valid cell uniformly (all have equal area), then a
        uniform point inside it."""
        return self.sample_in_cells(~self._walls, n, rng)

    # --- Gymnasium API ------------------------------------------------------------------------------------

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        options = self._reset_options(options)
        self._position = (
            self._single_point(options["start_state"], "start_state")
            if "start_state" in options
            else self.start_position.copy()
        )
        self._goal = (
            self._single_point(options["goal"], "goal")
            if "goal" in options
            else self.sample_goals(1, self.np_random)[0]
        )
        self._steps = 0
        return self._observation(), self._info()

    def step(self, action: Any):
        target = np.asarray(action, dtype=np.float64)
        if target.shape != (2,) or not np.all(np.isfinite(target)):
            raise ValueError(f"action must be a finite 2-D target position in [0, {self.size}]², got {action!r}")
        moved = self.move(self._position, np.clip(target, 0.0, self.size))
        displacement = self.np_random.normal(0.0, self.displacement_std, size=2)
        self._position = self.move(moved, moved + displacement)
        return self._step_result()

    def render(self) -> np.ndarray | None:
        if self.render_mode != "rgb_array":
            return None
        pixels_per_block = 24
        image = np.full((GRID_SIZE, GRID_SIZE, 3), 255, dtype=np.uint8)
        image[self._walls] = (60, 60, 60)
        image = np.repeat(np.repeat(image, pixels_per_block, axis=0), pixels_per_block, axis=1)
        for point, colour in ((self._goal, (40, 180, 40)), (self._position, (200, 40, 40))):
            column, row = np.minimum((point / self.block * pixels_per_block).astype(int), image.shape[0] - 1)
            image[max(row - 3, 0) : row + 4, max(column - 3, 0) : column + 4] = colour
        # Row 0 is the bottom of the arena; images are drawn top row first.
        return image[::-1].copy()

    def _as_points(self, value: Any, name: str) -> np.ndarray:
        points = np.asarray(value, dtype=np.float64)
        if points.shape[-1:] != (2,) or not np.all(np.isfinite(points)):
            raise ValueError(f"{name} must be finite arena points with a last axis of size 2, got shape {points.shape}")
        return points

    def _single_point(self, value: Any, name: str) -> np.ndarray:
        point = self._as_points(value, f"reset option {name!r}")
        if point.shape != (2,):
            raise ValueError(f"reset option {name!r} must be one 2-D arena point, got shape {point.shape}")
        if not self.is_valid(point):
            raise ValueError(
                f"reset option {name!r} = {point.tolist()} is not a valid position: it must lie in [0, {self.size}]² "
                "and outside the walls"
            )
        return point.copy()

    def _info(self) -> dict[str, Any]:
        distance = float(np.linalg.norm(self._position - self._goal))
        return {"is_success": distance < self.success_distance, "distance": distance}
