"""Skew-Fit: RIG with a skewed goal distribution (Pong, Dalal, Lin et al. 2020; thesis §3.2, Alg. 3 and 9,
Eqs. 3.3-3.4, App. C.2.3, Table C.4).

RIG (``baselines/rig.py``) with Alg. 9's steps as its parts (``SkewedTraining`` for RIG's fine-tuning, ``SkewedGoals``):
the VAE is never pretrained but trained online on the buffer's images, the prior fitted on the first episode, and
goals and VAE batches come from

    p_skewed(s) = q̂(s)^α / Σ_{s'∈R} q̂(s')^α   over the stored states R,   α < 0,
    q̂(s) = E_{z~q(z|s)}[ p(s|z) p(z) / q(z|s) ]   (importance-sampled, N = ``num_latents`` = 10, App. C.2.3.1)

computed in log space and cached per stored image (``core/skew.py``'s ``SkewedSampler``). Then:

* the VAE trains on SIR samples of p_skewed (not RIG's mixture); before ``start_skew_steps`` (Alg. 9: "uniform MLE
  from R for the first 5000 total steps") its batches and the skewed goals are uniform over R (α = 0);
* exploration goals and the relabelling's "env" goals (λ = 0.5 of each batch) come from ``goal_source``:
  ``"skewed"``, z_g = μ_φ(s_g) with s_g ~ p_skewed, or ``"prior"``, RIG's fitted prior q_G (Table C.4 per task);
* VAE schedule 1 of App. C.2.3.5 (every 500 steps, 1,000 batches before the skew starts, 200 after); schedule 2
  adds ``vae_late_train_every`` from ``vae_late_start_steps`` on.

p_skewed is rebuilt after every episode (Alg. 9): the sampler estimates every new or overwritten state plus a
``density_refresh_fraction`` of the rows estimated under an older VAE, and uses only the rows of the current VAE,
each old row weighted by the inverse of the fraction re-estimated (``SkewedSampler.log_weights``).
``learner``: SAC, exploring with its stochastic policy (App. C.2.3.3), or ``"td3"`` with RIG's OU noise (Fig C.5).
The values the thesis leaves open are listed in the specs that run Skew-Fit (fig-3.14, fig-c.5).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np

from ..benchmark.interfaces import MethodVariant
from .core.goal_proposers import SkewedGoals
from .core.replay import RelabelConfig
from .core.sac import SACConfig
from .core.skew import SkewedSampler, normalised_log_weights, sample_log_weights
from .core.state import load_attributes, save_attributes
from .core.vae import ConvVAE
from .rig import RIG, FineTuning, RIGConfig

GOAL_SOURCES: tuple[str, ...] = ("prior", "skewed")


@dataclass
class SkewFitConfig(RIGConfig):
    learner: str = "sac"  # §3.2.4's runs use SAC; Fig C.5's "td3" is RIG's TD3 with OU noise
    learners: ClassVar[tuple[str, ...]] = ("sac", "td3")
    # SACConfig's defaults are the authors' (rlkit's Skew-Fit launchers: [400, 300], lr 1e-3, τ 1e-3, automatic entropy
    # tuning); [NS] (Table C.3 is missing) the RL batch: the authors' 1024.
    sac: SACConfig = field(default_factory=lambda: SACConfig(batch_size=1024))
    updates_per_step: float = 2.0  # [NS] the authors' 1000 gradient steps per 500-step epoch
    pretrain_images: int = 0  # the Skew-Fit VAE is never pre-trained (rlkit's Skew-Fit launchers)
    warmup_steps: int = 10_000  # [NS] App. C.2.3.3: all network training delayed for the first 10,000 steps
    alpha: float = -1.0  # Table C.4: −1 (Pusher, Pickup), −1/2 (Door, Real Door); the ant −2.5 (Table C.5)
    goal_source: str = "skewed"  # Table C.4 "Sample Goals From": p_skewed (Door, Pickup, Real Door); Pusher "prior"
    start_skew_steps: int = 5_000  # Alg. 9: uniform MLE for the first 5,000 steps (authors: start_skew_epoch 10)
    vae_train_every: int = 500  # App. C.2.3.5 schedules 1 and 2: every 500 steps
    vae_initial_train_batches: int = 1_000  # schedules 1 and 2: 1,000 batches per round before the skew starts
    vae_train_batches: int = 200  # schedules 1 and 2: 200 batches per round once skewing
    # Schedule 2's later period: from vae_late_start_steps on, a round every vae_late_train_every steps (Table C.4:
    # Pusher and Pickup, 1,000 after 50k); 0 keeps vae_train_every throughout (schedule 1, the default).
    vae_late_train_every: int = 0
    vae_late_start_steps: int = 50_000
    num_latents: int = 10  # App. C.2.3.1: N = 10 importance samples per density estimate
    posterior_std: float | None = None  # core/skew.py's [AMBIG] option; None: the encoder's own variance
    density_refresh_fraction: float = 0.1  # [NS] see the module docstring's refresh policy; 1.0: the authors'
    density_batch_size: int = 256  # images per density batch (memory only; the estimates do not depend on it)
    # App. C.2.3.3: 50% of the relabelled goals from the goal distribution ("env": the relabelling task's source,
    # p_skewed or the prior), 30% future, the rest the rollout's own goal (RIG's 0.5 / 0.5 is not Skew-Fit's).
    relabel: RelabelConfig = field(default_factory=lambda: RelabelConfig(future=0.3, env=0.5))

    def __post_init__(self) -> None:
        super().__post_init__()
        if not (np.isfinite(self.alpha) and self.alpha <= 0):
            raise ValueError(
                f"alpha must be a finite number <= 0 (0: no skew; Table C.4 uses -1 and -1/2), got {self.alpha!r}"
            )
        if self.goal_source not in GOAL_SOURCES:
            raise ValueError(f"unknown Skew-Fit goal_source {self.goal_source!r}; valid sources: {list(GOAL_SOURCES)}")
        if self.start_skew_steps < 0:
            raise ValueError(f"start_skew_steps must be >= 0, got {self.start_skew_steps}")
        for name in ("vae_late_train_every", "vae_late_start_steps"):
            if getattr(self, name) < 0:
                raise ValueError(f"{name} must be >= 0, got {getattr(self, name)}")
        for name in ("vae_initial_train_batches", "num_latents", "density_batch_size"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be a positive integer, got {getattr(self, name)}")
        if self.posterior_std is not None and not self.posterior_std > 0:
            raise ValueError(f"posterior_std must be positive or None, got {self.posterior_std!r}")
        if not 0 < self.density_refresh_fraction <= 1:
            raise ValueError(f"density_refresh_fraction must be in (0, 1], got {self.density_refresh_fraction}")


class SkewedTraining(FineTuning):
    """Skew-Fit's part of RIG in place of RIG's fine-tuning (Alg. 9): p_skewed over the stored images, from a cache
    of log q̂ (``sampler``) that it refreshes after every episode and around every VAE round, and the VAE trained on
    SIR samples of it on App. C.2.3.5's schedules; with the "prior" ``goal_source``, every goal from RIG's prior."""

    #: Whether the run estimates q̂ over the buffer (``UnskewedTraining``: no).
    estimates_densities: ClassVar[bool] = True
    checkpoint_attributes: ClassVar[tuple[str, ...]] = ("sampler", "densities_seen", "skew_started")

    def __init__(self, method: RIG) -> None:
        super().__init__(method)
        config: SkewFitConfig = method.config
        if not isinstance(method.vae, ConvVAE):
            raise TypeError(f"Skew-Fit's densities need RIG's β-VAE (ConvVAE), got {type(method.vae).__name__}")
        self.sampler = SkewedSampler(
            method.vae,
            alpha=config.alpha,
            num_latents=config.num_latents,
            posterior_std=config.posterior_std,
            refresh_fraction=config.density_refresh_fraction,
            batch_size=config.density_batch_size,
            device=method.device,
        )
        self.densities_seen = 0  # buffer episodes the sampler has been told about (to mark overwritten rows)
        self.skew_started = False  # set at start_skew_steps: from then on the density cache covers the buffer
        self.density_seconds = 0.0  # wall time in density estimation during the current train() call
        self.train_started = 0.0  # when the current train() call started (perf_counter)
        self.prior_goals_only = config.goal_source == "prior"

    # --- p_skewed ---------------------------------------------------------------------------------------------

    def refresh(self) -> None:
        """From ``start_skew_steps`` on, bring the density cache up to the buffer (the module docstring's policy)."""
        method = self.method
        if method.env_steps < method.config.start_skew_steps:
            return
        self.skew_started = True
        if not self.estimates_densities:
            return
        started = time.perf_counter()
        buffer = method.buffer
        rows_per_slot = buffer.max_episode_steps + 1
        for episode in range(self.densities_seen, buffer.episodes_added):
            rows = (episode % buffer.num_slots) * rows_per_slot + np.arange(rows_per_slot)
            self.sampler.mark_stale(rows[rows < len(self.sampler)])  # an overwritten slot; new slots are appended
        self.densities_seen = buffer.episodes_added
        self.sampler.refresh(buffer.stored_images(), method.generator)
        self.density_seconds += time.perf_counter() - started
        for part in method.parts:
            part.after_density_refresh()

    def _skew_inputs(self) -> tuple[np.ndarray, np.ndarray]:
        """The state rows of ``buffer.stored_images`` and their SIR log weights under the current VAE (uniform
        before the skew)."""
        rows = self.method.buffer.state_rows()
        if not (self.skew_started and self.estimates_densities):
            return rows, np.zeros(len(rows))
        return rows, self.sampler.log_weights(rows)

    def log_probabilities(self) -> tuple[np.ndarray, np.ndarray]:
        """The state rows of ``buffer.stored_images`` and their log p_skewed (uniform before the skew)."""
        rows, log_weights = self._skew_inputs()
        return rows, normalised_log_weights(log_weights)

    def sample_rows(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """SIR: ``n`` rows of ``buffer.stored_images`` from p_skewed (uniform over states before the skew)."""
        rows, log_weights = self._skew_inputs()
        return rows[sample_log_weights(log_weights, n, rng)]

    # --- the VAE's training -----------------------------------------------------------------------------------

    def round_due(self) -> bool:
        """App. C.2.3.5's schedules: every ``vae_train_every`` steps, and with schedule 2 every
        ``vae_late_train_every`` steps after ``vae_late_start_steps``."""
        config, env_steps = self.method.config, self.method.env_steps
        if config.vae_late_train_every and env_steps > config.vae_late_start_steps:
            return env_steps % config.vae_late_train_every == 0
        return super().round_due()

    def round_batches(self) -> int:
        config = self.method.config
        return config.vae_train_batches if self.skew_started else config.vae_initial_train_batches

    def training_images(self, n: int) -> np.ndarray:
        return self.method.buffer.stored_images()[self.sample_rows(n, self.method.rng)]

    def before_vae_round(self) -> None:
        self.refresh()  # the batches must see the episode just stored

    def after_vae_round(self) -> None:
        self.sampler.model_updated()
        self.refresh()  # p_skewed from the new VAE alone needs rows estimated under it

    def after_episode(self, *episode: Any) -> None:
        self.refresh()  # Alg. 9: p_skewed is rebuilt after each episode

    # --- diagnostics and checkpoints --------------------------------------------------------------------------

    def start_train(self) -> None:
        self.train_started, self.density_seconds = time.perf_counter(), 0.0

    def diagnostics(self) -> dict[str, float]:
        return {"skew_time_share": self.density_seconds / (time.perf_counter() - self.train_started)}

    def recording(self) -> dict[str, np.ndarray]:
        """Stored images resampled from p_skewed (what the VAE is trained on and, with the "skewed" source, the
        goals)."""
        if not len(self.method.buffer):
            return {}
        rows = self.sample_rows(8, np.random.default_rng(0))  # a fixed draw, as RIG's recording
        return {"skewed_images": self.method.buffer.stored_images()[rows]}

    def state_dict(self) -> dict[str, Any]:
        return save_attributes(self, self.checkpoint_attributes)

    def load_state_dict(self, state: dict[str, Any]) -> None:
        load_attributes(self, self.checkpoint_attributes, state)


class UnskewedTraining(SkewedTraining):
    """Skew-Fit's schedule with no density estimated: the VAE trains on uniform buffer samples (α = 0), for the
    goal-proposal baselines of Fig 3.14 that need no density (DISCERN-g, AutoGoal GAN, #-Exploration)."""

    estimates_densities: ClassVar[bool] = False


# RIG with the skewed training and goals from p_skewed; Fig 3.14's goal-proposal baselines are variants of it.
SkewFit = MethodVariant(
    RIG, "skew-fit", SkewFitConfig, __name__, parts={"vae_training": SkewedTraining, "goal_proposer": SkewedGoals}
)
