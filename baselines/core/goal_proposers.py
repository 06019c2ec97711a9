"""The parts a Skew-Fit-style method is composed of (thesis §3.2.4, Figs 3.12 and 3.14): a goal proposer and an
optional reward bonus, passed to RIG (Skew-Fit on images) or ``SkewFitState`` (states) instead of subclassing them.

A goal proposer says where the method's goals come from: the exploration goal of each episode and the goals the
relabelling draws from the goal distribution (the buffer's ``env`` share on images, its ``sampler`` share on
states). A reward bonus adds a per-state term to the relabelled reward, looked up by the next state's buffer row.
Both are built from the method they serve (``part(method)``, after the method's own parts, so that their draws
from the method's generators come in a fixed order) and hold their own checkpoint state (``state_dict``), which
the method stores under the part's name.

Proposers of this module: ``PriorGoals`` (RIG's fitted prior q_G) and ``SkewedGoals`` (p_skewed over the stored
images, Eqs. 3.3-3.4); the baselines' own (novelty rank, DISCERN's goal buffer, the goal GAN) and the bonuses
(SimHash counts, Hazan et al.'s entropy gradient) live in their methods' modules.
"""

from __future__ import annotations

from typing import Any

import numpy as np


class MethodPart:
    """A part of a Skew-Fit-style method: its hooks, all optional (no-ops here), and its checkpoint state.

    Hooks, in the order the method calls them around an episode: ``episode_stored`` as the buffer stores it (state
    methods), ``after_episode`` once it is stored (and, on images, p_skewed refreshed), ``before_vae_round`` and ``after_vae_round`` around each round of VAE training
    (image methods), ``after_density_refresh`` after each refresh of the density cache; ``diagnostics`` after each
    ``train`` call, ``recording`` beside the method's own recording."""

    def __init__(self, method: Any) -> None:
        self.method = method

    def episode_stored(self) -> None:
        """Right after the buffer stored an episode (state methods), before anything samples from it."""

    def after_episode(self, *episode: Any) -> None:
        """The episode just stored: nothing on images (read it from the buffer); on states its achieved goals
        s_0 .. s_T, (T + 1, goal_dim)."""

    def before_vae_round(self) -> None:
        pass

    def after_vae_round(self) -> None:
        pass

    def after_density_refresh(self) -> None:
        pass

    def start_train(self) -> None:
        """At the start of each ``train`` call (per-call statistics start over)."""

    def diagnostics(self) -> dict[str, float]:
        return {}

    def recording(self) -> dict[str, np.ndarray]:
        return {}

    def state_dict(self) -> dict[str, Any]:
        return {}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        pass


class GoalProposer(MethodPart):
    """Where goals come from. ``propose(n, rng)`` must draw all its randomness from ``rng`` (the coverage
    diagnostics call it with their own generator); it is called only once the buffer holds an episode."""

    def propose(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """``n`` goals (n, goal_dim): the relabelling's goal-distribution share."""
        return self.method.goal_reward.sample_prior(n, rng)

    def exploration_goal(self) -> np.ndarray:
        """The goal of the next episode (the buffer holds an episode): one of the method's proposed goals, drawn
        from its rng (the method casts it to its goal type)."""
        return self.method.propose_goals(1, self.method.rng)[0]


class PriorGoals(GoalProposer):
    """RIG's imagined goals, z_g ~ q_G (the fitted prior; Table C.4's "prior" source)."""


class SkewedGoals(GoalProposer):
    """Skew-Fit's goals: z_g = μ_φ(s_g), s_g ~ p_skewed over the stored images (uniform before the skew)."""

    def propose(self, n: int, rng: np.random.Generator) -> np.ndarray:
        method = self.method
        return method.buffer.latents_at(method.vae_data.sample_rows(n, rng)).astype(np.float32)


class BonusStatistics:
    """Running sums of the goal reward and the bonus over the relabelled batches of one ``train`` call."""

    def __init__(self) -> None:
        self.rows = 0
        self.goal_sums = np.zeros(3)  # Σ r, Σ |r|, Σ r²
        self.bonus_sums = np.zeros(3)

    def add(self, goal_reward: np.ndarray, bonus: np.ndarray) -> None:
        self.rows += len(goal_reward)
        for sums, values in ((self.goal_sums, goal_reward), (self.bonus_sums, bonus)):
            sums += (values.sum(), np.abs(values).sum(), np.square(values).sum())

    def summary(self) -> dict[str, float]:
        """The means, the ratio of mean magnitudes and the ratio of standard deviations (none before a batch)."""
        if not self.rows:
            return {}
        goal_mean, goal_magnitude, goal_square = self.goal_sums / self.rows
        bonus_mean, bonus_magnitude, bonus_square = self.bonus_sums / self.rows
        goal_std = np.sqrt(max(goal_square - goal_mean**2, 0.0))
        bonus_std = np.sqrt(max(bonus_square - bonus_mean**2, 0.0))
        return {
            "goal_reward_mean": float(goal_mean),
            "bonus_mean": float(bonus_mean),
            "bonus_to_goal_reward_ratio": float(bonus_magnitude / goal_magnitude) if goal_magnitude else np.inf,
            "bonus_to_goal_reward_std_ratio": float(bonus_std / goal_std) if goal_std else np.inf,
        }


class RewardBonus(MethodPart):
    """A per-state term added to the relabelled reward: ``of_rows(rows)``, the bonus of the stored states at
    ``rows`` (the next states of a batch), already weighted; ``statistics`` compares it with the goal reward over
    one ``train`` call."""

    def __init__(self, method: Any) -> None:
        super().__init__(method)
        self.statistics = BonusStatistics()

    def of_rows(self, rows: np.ndarray) -> np.ndarray:
        return np.zeros(len(rows))

    def start_train(self) -> None:
        self.statistics = BonusStatistics()

    def add_to(self, goal_reward: np.ndarray, rows: np.ndarray) -> np.ndarray:
        """The goal reward plus the bonus of ``rows``, both float64, counted in ``statistics``."""
        goal_reward = np.asarray(goal_reward, dtype=np.float64)
        bonus = np.asarray(self.of_rows(rows), dtype=np.float64)
        self.statistics.add(goal_reward, bonus)
        return goal_reward + bonus

    def diagnostics(self) -> dict[str, float]:
        return self.statistics.summary()
