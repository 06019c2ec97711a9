"""Rewards a method computes from the task's goals, in place of the task's own reward.

The replay buffer recomputes rewards for relabelled goals through a ``RelabelTask`` (``compute_reward``,
``compute_terminated``, ``sample_goals``, batched). :class:`DistanceReward` is the task seen through a reward
that is a function of the task's goal distance, vectorised over the batch:

* :func:`sparse_reward` — HER's −1 unless within ε, then 0 (Andrychowicz et al.; thesis Fig 2.4);
* :func:`negative_distance` — the hand-crafted −‖achieved − desired‖ of the thesis's SAC oracle (Fig 2.4).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from ...envs.core import GoalTask


def sparse_reward(threshold: float) -> Callable[[np.ndarray], np.ndarray]:
    """distance -> −[distance ≥ ε] as float32."""
    if not threshold > 0:
        raise ValueError(f"the sparse reward's threshold must be positive, got {threshold}")
    return lambda distance: -(distance >= threshold).astype(np.float32)


def negative_distance(distance: np.ndarray) -> np.ndarray:
    return -np.asarray(distance, dtype=np.float32)


class DistanceReward:
    """A task whose reward is ``transform(goal distance)``; goals, termination and sizes stay the task's."""

    def __init__(self, task: GoalTask, transform: Callable[[np.ndarray], np.ndarray]) -> None:
        self.task = task
        self.transform = transform

    def compute_reward(self, achieved_goal: np.ndarray, desired_goal: np.ndarray, info: Any) -> np.ndarray:
        return self.transform(self.task.goal_distance(achieved_goal, desired_goal)["distance"])

    def compute_terminated(self, achieved_goal: np.ndarray, desired_goal: np.ndarray, info: Any) -> np.ndarray:
        return self.task.compute_terminated(achieved_goal, desired_goal, info)

    def sample_goals(self, n: int, rng: np.random.Generator) -> np.ndarray:
        return self.task.sample_goals(n, rng)
