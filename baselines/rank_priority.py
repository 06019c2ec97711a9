"""Rank-Based Priority: goals from past states ranked by novelty, with a RIG-trained policy (thesis §3.2.4, Figs 3.12
and 3.14; after Zhao & Tresp 2019, "Curiosity-Driven Experience Prioritization via Density Estimation").

Zhao & Tresp replay a trajectory with probability proportional to its rank by novelty, which is bounded where
density ratios are not. As a goal-proposal baseline the same idea picks goals: a stored state s_i is proposed, for
exploration and for the relabelling's "env" goals, with

    p(s_i) = rank(−log q̂(s_i)) / Σ_j rank(−log q̂(s_j)),     rank 1 for the densest, ties share their average rank,

q̂ the VAE's importance-sampled density that Skew-Fit uses (``baselines/core/skew.py``). So it differs from
Skew-Fit only in how novelty becomes a probability, ranks instead of q̂^α; everything else is Skew-Fit's RIG loop
(``baselines/skewfit.py``), with ``alpha`` = 0 (the VAE trained on uniform buffer samples) and goals uniform over the
stored states before any density exists.

``RankPriorityState`` (registry "rank-priority-state", Fig 3.12's Ant labyrinth) ranks ``SkewFitState``'s density
candidates (``baselines/skewfit_state.py``), a candidate of log weight log w standing for w stored goals:

    p(c) ∝ w_c · (W_before(c) + (W_group(c) + 1) / 2)

with W_before the weight of the strictly denser candidates and W_group that of c's tie group (``rank_probabilities``
with ``weights``): rank / Σ rank over the buffer, estimated from the subsample; recomputed whenever the candidates
change. The choices where the thesis is silent are listed in fig-3.14's and fig-3.12's choice tables.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.stats import rankdata

from ..benchmark.interfaces import MethodVariant
from .core.goal_proposers import GoalProposer
from .skewfit import SkewFit, SkewFitConfig
from .skewfit_state import SkewFitState, SkewFitStateConfig


@dataclass
class RankPriorityConfig(SkewFitConfig):
    alpha: float = 0.0  # the VAE's own training: plain maximum likelihood on the buffer (module docstring)


def rank_probabilities(log_densities: np.ndarray, weights: np.ndarray | None = None) -> np.ndarray:
    """p(i) = rank(i) / Σ rank over rows, rank n for the least dense row (ties averaged), float64 (n,).

    With ``weights`` (n,) > 0, row i stands for w_i rows of its density: its rank is the average rank of those rows
    among all Σ w rows and its probability their total, p(i) ∝ w_i · rank(i) (the module docstring's formula)."""
    log_densities = np.asarray(log_densities, dtype=np.float64)
    if log_densities.ndim != 1 or len(log_densities) == 0 or not np.all(np.isfinite(log_densities)):
        raise ValueError(
            f"log_densities must be a non-empty 1-D array of finite values, got shape {log_densities.shape}"
        )
    if weights is None:
        ranks = rankdata(-log_densities)  # ascending novelty: the densest row gets rank 1
        return ranks / ranks.sum()
    weights = np.asarray(weights, dtype=np.float64)
    if weights.shape != log_densities.shape or not np.all(np.isfinite(weights) & (weights > 0)):
        raise ValueError(
            f"weights must be finite positive values, one per row ({log_densities.shape}), got shape {weights.shape}"
        )
    # Groups of equal density, densest first: a group's rows hold the ranks after the weight of denser groups.
    levels, group = np.unique(-log_densities, return_inverse=True)  # levels ascend in novelty
    group_weight = np.bincount(group, weights=weights, minlength=len(levels))
    weight_before = np.cumsum(group_weight) - group_weight
    mean_rank = weight_before[group] + (group_weight[group] + 1.0) / 2.0
    mass = weights * mean_rank
    return mass / mass.sum()


class RankGoals(GoalProposer):
    """Latents of stored states drawn with probability ∝ their novelty rank under Skew-Fit's density cache (uniform
    before the densities)."""

    def propose(self, n: int, rng: np.random.Generator) -> np.ndarray:
        method = self.method
        rows = method.buffer.state_rows()
        skew = method.vae_data
        if not skew.skew_started:
            chosen = rows[rng.integers(len(rows), size=n)]
        else:
            chosen = rng.choice(rows, size=n, replace=True, p=rank_probabilities(skew.sampler.log_densities[rows]))
        return method.buffer.latents_at(chosen).astype(np.float32)


# Skew-Fit with the novelty-rank goal proposer.
RankPriority = SkewFit.variant("rank-priority", RankPriorityConfig, __name__, parts={"goal_proposer": RankGoals})


@dataclass
class RankPriorityStateConfig(SkewFitStateConfig):
    alpha: float = 0.0  # the VAE's own training: plain maximum likelihood on the buffer (module docstring)


class RankStateGoals(GoalProposer):
    """Candidate goals drawn with probability ∝ weight · novelty rank (module docstring); uniform stored goals
    before the densities. The probabilities are recomputed whenever p_skewed's candidates change."""

    def __init__(self, method: Any) -> None:
        super().__init__(method)
        self.goal_probabilities = np.zeros(0)  # over the method's candidate_goals

    def after_density_refresh(self) -> None:
        method = self.method
        self.goal_probabilities = rank_probabilities(
            method.candidate_log_densities, np.exp(method.candidate_log_weights)
        )

    def propose(self, n: int, rng: np.random.Generator) -> np.ndarray:
        method = self.method
        if not method.skew_ready:
            return method.buffer.sample_achieved_goals(n, rng)
        return method.candidate_goals[rng.choice(len(method.candidate_goals), size=n, p=self.goal_probabilities)]


# Rank-Based Priority on the state-based Ant labyrinth (Fig 3.12); the module docstring's "State version".
RankPriorityState = MethodVariant(
    SkewFitState, "rank-priority-state", RankPriorityStateConfig, __name__, parts={"goal_proposer": RankStateGoals}
)
