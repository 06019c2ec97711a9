"""The "Hazan et al." baseline of thesis Fig 3.14 (registry "hazan"): Skew-Fit plus a maximum-entropy reward
(Hazan, Kakade, Singh and Van Soest 2019, "Provably Efficient Maximum Entropy Exploration"; thesis §3.2.4):

    r(s′, z_g) = −‖e(s′) − z_g‖ + λ · r_Hazan(s′),     r_Hazan(s′) = −(log q̂(s′) − μ) / σ

The first term is Skew-Fit's relabelled latent reward; everything else (SAC, the online VAE trained on p_skewed,
goals from ``goal_source``) is Skew-Fit's (``baselines/skewfit.py``). Hazan et al.'s MaxEnt algorithm maximises the
entropy H(d) of the state distribution by Frank-Wolfe, each step planning for the entropy's gradient
r(s) = ∂H/∂d(s) = −log d(s) − 1. As the thesis says, d is the VAE estimate Skew-Fit uses: log q̂(s′) of the next
state, read from Skew-Fit's density cache by buffer row (``SkewedSampler.log_densities`` at ``NextStates.rows``).

r_Hazan is that gradient up to an affine map: μ and σ are the mean and standard deviation of the cached log q̂ of
every stored state, recomputed whenever the cache is refreshed, so one buffer standard deviation of log-density is
worth λ = ``bonus_weight`` in goal-reward units, rare states positive, common ones negative (the raw gradient is a
near-constant of order 10^4 on images). Before ``start_skew_steps`` no density exists and r_Hazan = 0.

Diagnostics per ``train`` call: ``goal_reward_mean``, ``bonus_mean`` (λ·r_Hazan on the sampled batches),
``bonus_to_goal_reward_ratio``, ``bonus_to_goal_reward_std_ratio``, ``hazan_log_density_mean`` and
``hazan_log_density_std`` (μ and σ). The standardisation and λ are listed in fig-3.14's choice table.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from .core.goal_proposers import RewardBonus
from .skewfit import SkewFit, SkewFitConfig


@dataclass
class HazanConfig(SkewFitConfig):
    bonus_weight: float = 0.1  # λ of §3.3: the thesis's best for Visual Pusher; 0.01 for Visual Pickup

    def __post_init__(self) -> None:
        super().__post_init__()
        if not (np.isfinite(self.bonus_weight) and self.bonus_weight >= 0):
            raise ValueError(
                f"bonus_weight must be a finite number >= 0 (the thesis tunes it in [0.0001, 100]), got "
                f"{self.bonus_weight!r}"
            )


class HazanBonus(RewardBonus):
    """λ · r_Hazan(s′) = −λ (log q̂(s′) − μ) / σ from Skew-Fit's density cache, μ and σ over the stored states
    (module docstring); 0 before the densities exist."""

    def __init__(self, method: Any) -> None:
        super().__init__(method)
        self.log_density_mean, self.log_density_std = 0.0, 1.0  # μ and σ of the buffer's cached log q̂

    def hazan_reward(self, rows: np.ndarray) -> np.ndarray:
        """r_Hazan of the stored states at ``rows`` of ``buffer.stored_images``, (n,) float64."""
        rows = np.asarray(rows, dtype=np.int64)
        if not self.method.vae_data.skew_started:
            return np.zeros(len(rows))
        return -(self.method.vae_data.sampler.log_densities[rows] - self.log_density_mean) / self.log_density_std

    def of_rows(self, rows: np.ndarray) -> np.ndarray:
        return self.method.config.bonus_weight * self.hazan_reward(rows)

    def update_density_statistics(self) -> None:
        """μ and σ of the cached log q̂ over the stored states (σ = 1 if they are all equal)."""
        log_densities = self.method.vae_data.sampler.log_densities[self.method.buffer.state_rows()]
        self.log_density_mean = float(log_densities.mean())
        std = float(log_densities.std())
        self.log_density_std = std if std > 0 else 1.0

    def after_density_refresh(self) -> None:
        self.update_density_statistics()

    def diagnostics(self) -> dict[str, float]:
        return {
            **super().diagnostics(),
            "hazan_log_density_mean": self.log_density_mean,
            "hazan_log_density_std": self.log_density_std,
        }

    def state_dict(self) -> dict[str, Any]:
        return {"log_density_statistics": (self.log_density_mean, self.log_density_std)}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.log_density_mean, self.log_density_std = (float(value) for value in state["log_density_statistics"])


# Skew-Fit with Hazan et al.'s entropy-gradient reward bonus.
Hazan = SkewFit.variant("hazan", HazanConfig, __name__, parts={"reward_bonus": HazanBonus})
