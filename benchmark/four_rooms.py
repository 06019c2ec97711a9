"""Goal-coverage evaluator for Four Rooms: the entropy of a method's goal distribution (thesis Fig 3.11).

The thesis measures "the entropy of the goal distribution" after "discretization onto an 11x11 grid"
(§3.2.4, Fig 3.11). This protocol draws a fixed number of goals from ``method.goal_distribution()`` with its
own fixed seed, projects them onto the valid set (the state the oracle policy is commanded to reach, as in
the experiment itself), histograms them on the 11×11 grid of the 11-unit arena and reports, in nats:

* ``goal_entropy``: −Σ p log p over cells of the projected samples (at most log 104 ≈ 4.64, uniform over
  the 104 valid cells; the thesis's log base is [NS], nats chosen);
* ``goal_entropy_fraction``: ``goal_entropy`` / log(104);
* ``goal_entropy_raw``: the same for the unprojected samples clipped to the arena, over all 121 cells;
* ``valid_cell_coverage``: the fraction of valid cells holding at least one projected sample.

Artifacts: ``goal_histogram``, the (11, 11) counts indexed ``[row, column]`` with row 0 at the bottom.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from .. import envs  # noqa: F401  (registers the task ids)
from ..envs.four_rooms import GRID_SIZE, FourRoomsEnv
from .interfaces import Method
from .protocol import EvaluationProtocol, EvaluationResult

# task id -> goal samples per evaluation (full: the estimate's bias is < 0.01 nats at 104 cells; smoke: CI)
NUM_SAMPLES = {"goalbench/FourRooms-v1": 10_000, "goalbench/FourRooms-smoke-v1": 2_000}
_MAX_RECORDED = 2000  # goal samples kept for the recording


def entropy(counts: np.ndarray) -> float:
    """Entropy in nats of the empirical distribution given by non-negative ``counts``."""
    probabilities = counts[counts > 0] / counts.sum()
    return float(-np.sum(probabilities * np.log(probabilities))) + 0.0  # + 0.0 turns −0.0 into 0.0


class FourRoomsCoverageProtocol(EvaluationProtocol):
    """Entropy of q_G on the 11×11 grid, from a fixed number of samples drawn with the protocol's seed."""

    version = 1
    seed = 311  # fixed evaluator seed (named after Fig 3.11)
    capabilities = ("goal_distribution",)

    def __init__(self, task_id: str) -> None:
        self.num_samples = self.cases_for(task_id, NUM_SAMPLES, "FourRooms coverage")
        self.task_id = task_id
        env = gym.make(task_id).unwrapped
        assert isinstance(env, FourRoomsEnv)
        self.env = env

    def parameters(self) -> dict[str, Any]:
        return {"num_samples": self.num_samples, "grid_size": GRID_SIZE, "env_size": self.env.size}

    def cases(self) -> dict[str, np.ndarray]:
        return {"sample_seed": np.array([self.seed], dtype=np.int64)}

    def evaluate(self, method: Method) -> EvaluationResult:
        sampler = method.goal_distribution()
        samples = np.asarray(sampler.sample(self.num_samples, np.random.default_rng(self.seed)), dtype=np.float64)
        if samples.shape != (self.num_samples, 2):
            raise ValueError(f"goal sampler returned shape {samples.shape}, expected ({self.num_samples}, 2)")
        if not np.all(np.isfinite(samples)):
            raise ValueError(f"goal sampler of method {method.name!r} returned non-finite goals")
        valid = self.env.valid_mask()
        histogram = self._histogram(self.env.project_to_valid(samples))
        raw_histogram = self._histogram(np.clip(samples, 0.0, self.env.size))
        goal_entropy = entropy(histogram)
        metrics = {
            "goal_entropy": goal_entropy,
            "goal_entropy_fraction": goal_entropy / float(np.log(valid.sum())),
            "goal_entropy_raw": entropy(raw_histogram),
            "valid_cell_coverage": float(np.mean(histogram[valid] > 0)),
        }
        return EvaluationResult(
            metrics=metrics,
            artifacts={"goal_histogram": histogram},
            rollouts=[{"proposed_goals": samples[:_MAX_RECORDED].copy()}],
        )

    def _histogram(self, points: np.ndarray) -> np.ndarray:
        cells = self.env.cell_index(points)
        counts = np.zeros((GRID_SIZE, GRID_SIZE), dtype=np.int64)
        np.add.at(counts, (cells[:, 0], cells[:, 1]), 1)
        return counts
