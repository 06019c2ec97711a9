"""Tabular Box 2D: the 8×8 grid world of thesis Fig 2.1 (App. B.3, "Description of Figure 2.1").

Geometry (lead's decisions, thesis §2.3.5 / App. B.4.1, whose "4x4 with a 2x2 box" cannot hold its own start and goal):

* The continuous Box 2D arena is [−4, 4]² with a box obstacle [−2, 2]² (multiworld's ``box`` wall with
  half-extent 2). The thesis says "a 4x4 with a 2x2 box", which cannot hold its own start (−3.5, −2) and
  goal (3.5, 2); scaled ×2 it fits both, and App. B.3 discretises it into an 8×8 grid.
* Cells are unit squares; cell (column i, row j) covers [−4+i, −3+i] × [−4+j, −3+j]. The 16 cells inside
  the box are walls, leaving 48 free cells (the tabular states).
* Start cell: the cell of (−3.5, −2.0), taking the cell (column 0, row 2) for y = −2 on the boundary of
  rows 1 and 2. Goal cell: its point mirror, (column 7, row 5). The continuous goal (3.5, 2) lies on the
  boundary of rows 5 and 6, so it does not pick a cell by itself; the mirror keeps the task symmetric. Both
  cells sit beside the box, on opposite sides, so the agent must go around it (shortest path 12 moves).
  Both are fixed: every reset (without a ``goal`` or ``start_state`` option) starts in the start cell with the
  goal cell as its goal, whatever the seed; only the slips are random.

Dynamics exactly as App. B.3: actions Discrete(4) = up (+y), down (−y), left (−x), right (+x). With
probability 1 − ε (ε = 0.1) the commanded move is made; with probability ε the action is ignored and the
next cell is drawn uniformly from the current cell and its 4 neighbours (5 candidates). [NS] The thesis says
"a neighboring state grid (including the current state)"; the 4-neighbourhood is chosen because it is the
set of cells one move can reach. A move into a wall or the arena boundary, commanded or slipped, leaves
the agent in place (App. B.3 says so for commanded moves; using the same rule for slips is the natural
reading), so a blocked neighbour's share of the slip probability goes to the current cell.

Observations: ``observation`` and ``achieved_goal`` are the current cell's centre in arena coordinates,
``desired_goal`` is the goal cell's centre. Reward is the Fig 2.1 "sparse" reward: 0 in the goal cell, −1
elsewhere. Success means the same cell (Euclidean distance below 0.5 between cell centres).

Convention for arrays over the grid (``wall_mask()``): indexed ``[row, column]``, row 0 at the bottom
(y = −4), so ``imshow(..., origin="lower")`` draws the arena the right way up.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from .core import GoalTask, euclidean_goal_distance

GRID_SIZE = 8  # App. B.3: "an 8 × 8 grid of states"
ARENA_HALF_EXTENT = 4.0  # [−4, 4]², lead's decision (fits start (−3.5, −2) and goal (3.5, 2))
BOX_HALF_EXTENT = 2.0  # box obstacle [−2, 2]², lead's decision (multiworld ``box`` wall)
SLIP_PROBABILITY = 0.1  # App. B.3: ε = 0.1
START_CELL = (0, 2)  # (column, row) of (−3.5, −2.0); lead's decision, see module docstring
GOAL_CELL = (7, 5)  # point mirror of the start cell; lead's decision, see module docstring
SUCCESS_DISTANCE = 0.5  # same cell: distinct cell centres are at least 1 apart

ACTION_NAMES = ("up", "down", "left", "right")
# Cell offsets (d_column, d_row). Index 0 is "stay" (a slip to the current cell); 1..4 are the actions.
_OFFSETS = np.array([[0, 0], [0, 1], [0, -1], [-1, 0], [1, 0]], dtype=np.int64)


def _wall_mask() -> np.ndarray:
    centres = np.arange(GRID_SIZE) - ARENA_HALF_EXTENT + 0.5
    inside = np.abs(centres) < BOX_HALF_EXTENT
    return inside[:, None] & inside[None, :]  # [row, column]


class Box2DGridEnv(GoalTask):
    """8×8 grid version of Box 2D with slip noise and a sparse goal reward (thesis Fig 2.1)."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 4}

    def __init__(self, max_episode_steps: int, render_mode: str | None = None) -> None:
        self._set_episode_settings(max_episode_steps, render_mode)

        self._walls = _wall_mask()
        rows, columns = np.nonzero(~self._walls)
        self._free_cells = np.stack([columns, rows], axis=1)  # (S, 2) as (column, row), row-major order
        self._index_of = np.full((GRID_SIZE, GRID_SIZE), -1, dtype=np.int64)  # [row, column] -> state index
        self._index_of[rows, columns] = np.arange(len(rows))
        self._centres = self._free_cells - ARENA_HALF_EXTENT + 0.5
        # _next_index[s, d]: the state reached from s by offset d (0 = stay, 1..4 = up, down, left, right).
        self._next_index = self._move_all()

        self.start_index = int(self._index_of[START_CELL[1], START_CELL[0]])
        self.goal_index = int(self._index_of[GOAL_CELL[1], GOAL_CELL[0]])

        point = gym.spaces.Box(-ARENA_HALF_EXTENT, ARENA_HALF_EXTENT, shape=(2,), dtype=np.float64)
        self.observation_space = gym.spaces.Dict({"observation": point, "achieved_goal": point, "desired_goal": point})
        self.action_space = gym.spaces.Discrete(len(ACTION_NAMES))

        self._state = self.start_index
        self._goal = self.goal_index
        self._steps = 0

    # --- grid helpers (public: the tabular method and the evaluator use them) -----------------------

    @property
    def num_states(self) -> int:
        return len(self._free_cells)

    def free_cells(self) -> np.ndarray:
        """(S, 2) integer (column, row) of every free cell; row i is state index i."""
        return self._free_cells.copy()

    def cell_centres(self) -> np.ndarray:
        """(S, 2) arena coordinates of the free cells' centres, in state-index order."""
        return self._centres.copy()

    def wall_mask(self) -> np.ndarray:
        """(8, 8) boolean, ``[row, column]``, True on the 16 box cells."""
        return self._walls.copy()

    def state_index(self, obs_or_cells: Any) -> np.ndarray:
        """State indices of arena points (float, shape (..., 2)), cells (integer (column, row), shape
        (..., 2)) or an observation dict (its ``observation``). Raises on points outside the arena or
        in a wall cell."""
        if isinstance(obs_or_cells, dict):
            obs_or_cells = obs_or_cells["observation"]
        values = np.asarray(obs_or_cells)
        if values.shape[-1:] != (2,):
            raise ValueError(f"expected points or cells with a last axis of size 2, got shape {values.shape}")
        if np.issubdtype(values.dtype, np.integer):
            cells = values.astype(np.int64)
            if np.any((cells < 0) | (cells >= GRID_SIZE)):
                raise ValueError(f"cells must have column and row in [0, {GRID_SIZE - 1}], got {values.tolist()}")
        else:
            points = values.astype(np.float64)
            if not np.all(np.isfinite(points)) or np.any(np.abs(points) > ARENA_HALF_EXTENT):
                raise ValueError(
                    f"points must lie in the arena [-{ARENA_HALF_EXTENT}, {ARENA_HALF_EXTENT}]², got {points.tolist()}"
                )
            # Floor snapping; the arena's top/right edge belongs to the last cell.
            cells = np.minimum(np.floor(points + ARENA_HALF_EXTENT), GRID_SIZE - 1).astype(np.int64)
        indices = self._index_of[cells[..., 1], cells[..., 0]]
        if np.any(indices < 0):
            raise ValueError(
                f"{values.tolist()} falls in a wall cell of the box [-{BOX_HALF_EXTENT}, {BOX_HALF_EXTENT}]²"
            )
        return indices

    def transition_matrix(self) -> np.ndarray:
        """True dynamics P[s, a, s'] over free cells, shape (S, 4, S), computed from the rule in closed form."""
        num_states = self.num_states
        states = np.arange(num_states)
        matrix = np.zeros((num_states, len(ACTION_NAMES), num_states))
        for action in range(len(ACTION_NAMES)):
            matrix[states, action, self._next_index[:, action + 1]] += 1.0 - SLIP_PROBABILITY
            for offset in range(len(_OFFSETS)):
                np.add.at(matrix[:, action], (states, self._next_index[:, offset]), SLIP_PROBABILITY / len(_OFFSETS))
        return matrix

    def _move_all(self) -> np.ndarray:
        targets = self._free_cells[:, None, :] + _OFFSETS[None, :, :]  # (S, 5, 2)
        inside = np.all((targets >= 0) & (targets < GRID_SIZE), axis=-1)
        clipped = np.clip(targets, 0, GRID_SIZE - 1)
        target_index = self._index_of[clipped[..., 1], clipped[..., 0]]
        stay = np.broadcast_to(np.arange(self.num_states)[:, None], target_index.shape)
        return np.where(inside & (target_index >= 0), target_index, stay)

    # --- GoalTask contract ----------------------------------------------------------------------------

    def compute_reward(self, achieved_goal: np.ndarray, desired_goal: np.ndarray, info: Any) -> np.ndarray:
        distance = self.goal_distance(achieved_goal, desired_goal)["distance"]
        return np.where(distance < SUCCESS_DISTANCE, 0.0, -1.0)

    def goal_distance(self, achieved_goal: np.ndarray, desired_goal: np.ndarray) -> dict[str, np.ndarray]:
        return euclidean_goal_distance(achieved_goal, desired_goal)

    def sample_goals(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """Centres of free cells drawn uniformly (with replacement), shape (n, 2)."""
        return self._centres[rng.integers(self.num_states, size=n)].copy()

    def evaluation_state(self) -> dict[str, np.ndarray]:
        return {
            "achieved_goal": self._centres[self._state].copy(),
            "desired_goal": self._centres[self._goal].copy(),
            "cell": self._free_cells[self._state].copy(),
        }

    # --- Gymnasium API --------------------------------------------------------------------------------

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        options = self._reset_options(options)
        self._goal = self._single_index(options["goal"], "goal") if "goal" in options else self.goal_index
        self._state = (
            self._single_index(options["start_state"], "start_state") if "start_state" in options else self.start_index
        )
        self._steps = 0
        return self._observation(), self._info()

    def step(self, action: Any):
        if not self.action_space.contains(action):
            raise ValueError(
                f"action must be an integer in [0, {len(ACTION_NAMES) - 1}] ({ACTION_NAMES}), got {action!r}"
            )
        if self.np_random.random() < SLIP_PROBABILITY:
            offset = int(self.np_random.integers(len(_OFFSETS)))  # the action is ignored
        else:
            offset = int(action) + 1
        self._state = int(self._next_index[self._state, offset])
        return self._step_result()

    def render(self) -> np.ndarray | None:
        if self.render_mode != "rgb_array":
            return None
        image = np.full((GRID_SIZE, GRID_SIZE, 3), 255, dtype=np.uint8)
        image[self._walls] = (60, 60, 60)
        goal, agent = self._free_cells[self._goal], self._free_cells[self._state]
        image[goal[1], goal[0]] = (40, 180, 40)
        image[agent[1], agent[0]] = (200, 40, 40)
        # Row 0 is the bottom of the arena; images are drawn top row first.
        return np.repeat(np.repeat(image[::-1], 16, axis=0), 16, axis=1)

    def _single_index(self, value: Any, name: str) -> int:
        point = np.asarray(value, dtype=np.float64)
        if point.shape != (2,):
            raise ValueError(f"reset option {name!r} must be a 2-D arena point, got shape {point.shape}")
        try:
            return int(self.state_index(point))
        except ValueError as error:
            raise ValueError(f"reset option {name!r}: {error}") from None

    def _observation(self) -> dict[str, np.ndarray]:
        position = self._centres[self._state].copy()
        return {
            "observation": position,
            "achieved_goal": position.copy(),
            "desired_goal": self._centres[self._goal].copy(),
        }

    def _info(self) -> dict[str, Any]:
        return {"is_success": bool(self._state == self._goal), "cell": self._free_cells[self._state].copy()}
