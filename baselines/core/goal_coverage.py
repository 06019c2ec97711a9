"""Coverage of proposed goals in ground-truth state space: the number behind "the goal distribution collapses".

The thesis shows Skew-Fit's effect on its visual tasks only as image grids (Figs C.8, C.9) and says the most common
failure of the prior methods is a collapsed goal distribution (claim C-3.14b). Issue 6 asks for a quantitative
proxy: the entropy, in ground-truth state space, of the goals a method proposes, logged per iteration for every
method. ``GoalCoverage`` is that measure for the latent-goal methods (RIG and everything built on it):

* the ground-truth state of every stored buffer row is kept beside the buffer (the image task's
  ``info["state_achieved_goal"]``: a diagnostic, never an input to learning), restricted to the task's
  ``coverage_dims`` (door angle, puck XY, object YZ);
* a proposed goal is a latent; its ground truth is that of the stored state whose latent is nearest (Euclidean).
  For goals that are stored latents (p_skewed, Rank-Based Priority, DISCERN-g, HER's buffer goals) that is exactly
  the proposed state; for goals generated in latent space (RIG's prior, AutoGoal GAN) it is the closest state the
  agent has seen, an approximation that can only under-state how far generated goals stray;
* the entropy is ``grid_entropy`` (nats) on ``bins`` equal cells per coverage dimension over the task's goal-space
  bounds (states a hair outside are clipped onto the edge cells). [NS] 11 cells per dimension, Fig 3.11's grid; the
  largest value is log(11) = 2.40 on the door's angle, log(121) = 4.80 on a 2-D coverage space.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .skew import grid_entropy

COVERAGE_BINS = 11  # [NS] cells per coverage dimension: Fig 3.11's 11 x 11 grid
COVERAGE_SAMPLES = 1_000  # proposed goals drawn per measurement
_NEAREST_CHUNK = 256  # proposed goals per distance block (memory only: 256 x 1e5 rows of float32)


class GoalCoverage:
    """Ground-truth coverage states of a latent buffer's rows and the entropy of goals mapped onto them."""

    def __init__(
        self,
        num_rows: int,
        coverage_dims: tuple[int, ...],
        low: np.ndarray,
        high: np.ndarray,
        bins: int = COVERAGE_BINS,
    ) -> None:
        if not coverage_dims:
            raise ValueError("coverage_dims is empty: the task defines no ground-truth coverage space")
        low, high = np.asarray(low, np.float64), np.asarray(high, np.float64)
        if low.shape != (len(coverage_dims),) or high.shape != low.shape or not np.all(high > low):
            raise ValueError(f"need one bound per coverage dimension with high > low, got low {low}, high {high}")
        if isinstance(bins, bool) or not isinstance(bins, int) or bins < 1:
            raise ValueError(f"bins must be a positive integer, got {bins!r}")
        self.coverage_dims, self.low, self.high, self.bins = tuple(coverage_dims), low, high, bins
        self.states = np.zeros((num_rows, len(coverage_dims)))

    @classmethod
    def for_task(cls, task: Any, num_rows: int) -> GoalCoverage | None:
        """Coverage over ``task``'s ``coverage_dims`` and its goal-space bounds, or None when it has none."""
        dims = tuple(getattr(task, "coverage_dims", ()))
        state_task = getattr(task, "state_task", task)  # an image task's bounds are its state task's
        if not dims:
            return None
        space = state_task.observation_space["desired_goal"]
        return cls(num_rows, dims, space.low[list(dims)], space.high[list(dims)])

    def record(self, rows: np.ndarray, states: np.ndarray) -> None:
        """Store the ground-truth achieved goals ``states`` (n, state_dim) of buffer ``rows`` (n,)."""
        states = np.asarray(states, np.float64)
        if states.ndim != 2 or len(states) != len(rows) or states.shape[1] <= max(self.coverage_dims):
            raise ValueError(f"states must be (len(rows), state_dim > {max(self.coverage_dims)}), got {states.shape}")
        self.states[np.asarray(rows, np.int64)] = states[:, self.coverage_dims]

    def entropy(self, states: np.ndarray) -> float:
        """``grid_entropy`` of coverage states (n, len(coverage_dims)), clipped onto the grid."""
        return grid_entropy(np.clip(states, self.low, self.high), self.low, self.high, self.bins)

    def entropy_of_latents(self, goals: np.ndarray, rows: np.ndarray, latents: np.ndarray) -> float:
        """Entropy of proposed goal latents (n, d), each mapped to the stored row among ``rows`` whose latent
        (``latents``, one per row) is nearest."""
        goals, latents = np.asarray(goals, np.float32), np.asarray(latents, np.float32)
        if len(rows) == 0 or len(goals) == 0:
            raise ValueError("need at least one stored row and one goal")
        squared_norms = np.sum(latents**2, axis=1)
        nearest = np.concatenate(
            [
                np.argmin(squared_norms[None] - 2.0 * block @ latents.T, axis=1)  # ‖g‖² is the same along a row
                for block in np.array_split(goals, max(1, len(goals) // _NEAREST_CHUNK))
            ]
        )
        return self.entropy(self.states[np.asarray(rows)[nearest]])

    def state_dict(self) -> dict[str, Any]:
        return {"states": self.states.copy()}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        if np.shape(state["states"]) != self.states.shape:
            raise ValueError(f"coverage states have shape {np.shape(state['states'])}, expected {self.states.shape}")
        self.states[:] = state["states"]
