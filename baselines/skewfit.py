"""Skew-Fit: RIG with a skewed goal distribution (Pong, Dalal, Lin et al. 2020; thesis §3.2, Alg. 3 and 9,
Eqs. 3.3-3.4, App. C.2.3, Table C.4).

RIG's loop (``baselines/rig.py``) with Alg. 9's steps: the VAE is never pretrained but trained online on the replay
buffer's images, the prior first fitted on the first episode, and goals and VAE batches come from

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
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np

from .core.goal_proposers import GoalProposer, MethodPart, PriorGoals, RewardBonus, SkewedGoals
from .core.latent_buffer import NextStates
from .core.offpolicy import Episode
from .core.replay import GoalSource, RelabelConfig
from .core.sac import SACConfig
from .core.skew import SkewedSampler, normalised_log_weights, sample_log_weights
from .rig import RIG, LatentGoalReward, RIGConfig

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


class ProposedGoalReward(LatentGoalReward):
    """RIG's relabelling task whose goals come from ``proposed_goals`` (the method's goal proposer) and whose reward
    may carry a per-state bonus, added by ``add_bonus`` from the next states' buffer rows."""

    def __init__(
        self,
        kind: str,
        latent_dim: int,
        decode_goals: Any,
        proposed_goals: GoalSource,
        add_bonus: Callable[[np.ndarray, np.ndarray], np.ndarray] | None = None,
    ) -> None:
        super().__init__(kind, latent_dim, decode_goals)
        self._proposed_goals = proposed_goals  # (n, rng) -> goal latents (n, latent_dim)
        self._add_bonus = add_bonus  # (goal reward (n,), next-state rows (n,)) -> reward with the bonus

    def sample_goals(self, n: int, rng: np.random.Generator) -> np.ndarray:
        return self._proposed_goals(n, rng)

    def sample_prior(self, n: int, rng: np.random.Generator) -> np.ndarray:
        return super().sample_goals(n, rng)

    def compute_reward(self, achieved_goal: np.ndarray, desired_goal: np.ndarray, info: Any) -> np.ndarray:
        if self._add_bonus is None:
            return super().compute_reward(achieved_goal, desired_goal, info)
        if not isinstance(info, NextStates) or info.rows is None:
            raise ValueError(
                "a bonus reward needs the next states' buffer rows (a NextStates info from the latent buffer)"
            )
        return self._add_bonus(super().compute_reward(achieved_goal, desired_goal, info), info.rows)


class SkewFit(RIG):
    """Skew-Fit on images, composed of a goal proposer and an optional reward bonus (``core/goal_proposers.py``):
    the goal-proposal baselines of Fig 3.14 are this method with other parts, declared in their own modules."""

    name = "skew-fit"
    config_class = SkewFitConfig
    #: Whether the run estimates q̂ over the buffer. The goal-proposal baselines of Fig 3.14 that need no density
    #: (DISCERN-g, AutoGoal GAN, ...) set it False: their VAE is then trained on uniform buffer samples (α = 0).
    estimates_densities: ClassVar[bool] = True
    #: Where goals come from when ``goal_source`` is "skewed" ("prior": ``PriorGoals``), built from the method.
    goal_proposer: ClassVar[Callable[[Any], GoalProposer]] = SkewedGoals
    #: A per-state term added to the relabelled reward (#-Exploration's counts, Hazan et al.'s entropy gradient).
    reward_bonus: ClassVar[Callable[[Any], RewardBonus] | None] = None
    checkpoint_attributes: ClassVar[tuple[str, ...]] = ("sampler", "densities_seen", "skew_started", "goals", "bonus")

    def __init__(self, task_id: str, config: SkewFitConfig, *, seed: int, device: str = "cpu") -> None:
        super().__init__(task_id, config, seed=seed, device=device)
        self.sampler = SkewedSampler(
            self.vae,
            alpha=config.alpha,
            num_latents=config.num_latents,
            posterior_std=config.posterior_std,
            refresh_fraction=config.density_refresh_fraction,
            batch_size=config.density_batch_size,
            device=self.device,
        )
        self.densities_seen = 0  # buffer episodes the sampler has been told about (to mark overwritten rows)
        self.skew_started = False  # set at start_skew_steps: from then on the density cache covers the buffer
        self.density_seconds = 0.0  # wall time in density estimation during the current train() call
        # The parts; a part drawing from self.rng at construction (the SimHash projection, the GAN's seed) comes last.
        self.bonus = None if self.reward_bonus is None else self.reward_bonus(self)
        self.goals = (PriorGoals if config.goal_source == "prior" else self.goal_proposer)(self)

    @property
    def parts(self) -> tuple[MethodPart, ...]:
        return (self.goals,) if self.bonus is None else (self.goals, self.bonus)

    def relabelling_task(self) -> ProposedGoalReward:
        add_bonus = None if self.reward_bonus is None else self._add_bonus
        return ProposedGoalReward(
            self.config.reward, self.config.latent_dim, self._decode, self.propose_goals, add_bonus
        )

    def _add_bonus(self, goal_reward: np.ndarray, rows: np.ndarray) -> np.ndarray:
        return self.bonus.add_to(goal_reward, rows)

    # --- p_skewed ---------------------------------------------------------------------------------------------

    def _refresh_densities(self) -> None:
        """From ``start_skew_steps`` on, bring the density cache up to the buffer (the module docstring's policy)."""
        if self.env_steps < self.config.start_skew_steps:
            return
        self.skew_started = True
        if not self.estimates_densities:
            return
        started = time.perf_counter()
        rows_per_slot = self.buffer.max_episode_steps + 1
        for episode in range(self.densities_seen, self.buffer.episodes_added):
            rows = (episode % self.buffer.num_slots) * rows_per_slot + np.arange(rows_per_slot)
            self.sampler.mark_stale(rows[rows < len(self.sampler)])  # an overwritten slot; new slots are appended
        self.densities_seen = self.buffer.episodes_added
        self.sampler.refresh(self.buffer.stored_images(), self.generator)
        self.density_seconds += time.perf_counter() - started
        for part in self.parts:
            part.after_density_refresh()

    def _skew_inputs(self) -> tuple[np.ndarray, np.ndarray]:
        """The state rows of ``buffer.stored_images`` and their SIR log weights under the current VAE (uniform
        before the skew)."""
        rows = self.buffer.state_rows()
        if not (self.skew_started and self.estimates_densities):
            return rows, np.zeros(len(rows))
        return rows, self.sampler.log_weights(rows)

    def skewed_log_probabilities(self) -> tuple[np.ndarray, np.ndarray]:
        """The state rows of ``buffer.stored_images`` and their log p_skewed (uniform before the skew)."""
        rows, log_weights = self._skew_inputs()
        return rows, normalised_log_weights(log_weights)

    def sample_skewed_rows(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """SIR: ``n`` rows of ``buffer.stored_images`` from p_skewed (uniform over states before the skew)."""
        rows, log_weights = self._skew_inputs()
        return rows[sample_log_weights(log_weights, n, rng)]

    def latest_episode_rows(self) -> np.ndarray:
        """The rows of ``buffer.stored_images`` holding the episode stored last, s_0 .. s_T."""
        rows_per_slot = self.buffer.max_episode_steps + 1
        slot = (self.buffer.episodes_added - 1) % self.buffer.num_slots
        rows = self.buffer.state_rows()
        return rows[rows // rows_per_slot == slot]

    def propose_goals(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """``n`` goal latents (n, latent_dim) from the goal proposer: the relabelling's "env" goals (and the
        exploration goals); only called once the buffer holds an episode."""
        return self.goals.propose(n, rng)

    # --- RIG's hooks ------------------------------------------------------------------------------------------

    def exploration_goal(self, observation: dict[str, np.ndarray]) -> np.ndarray:
        """The goal proposer's (p_skewed's with the "skewed" source), or RIG's z_g ~ p(z) while the buffer is empty."""
        if not len(self.buffer):
            return self.goal_reward.sample_prior(1, self.rng)[0].astype(np.float32)
        return np.asarray(self.goals.exploration_goal(), dtype=np.float32)

    def _vae_training_due(self) -> bool:
        """App. C.2.3.5's schedules: every ``vae_train_every`` steps, and with schedule 2 every
        ``vae_late_train_every`` steps after ``vae_late_start_steps``."""
        config = self.config
        if config.vae_late_train_every and self.env_steps > config.vae_late_start_steps:
            return self.env_steps % config.vae_late_train_every == 0
        return super()._vae_training_due()

    def _vae_training_batches(self) -> int:
        return self.config.vae_train_batches if self.skew_started else self.config.vae_initial_train_batches

    def _vae_training_images(self, n: int) -> np.ndarray:
        return self.buffer.stored_images()[self.sample_skewed_rows(n, self.rng)]

    def _train_vae(self) -> None:
        for part in self.parts:
            part.before_vae_round()  # e.g. score the episode before its latents move
        self._refresh_densities()  # the batches must see the episode just stored
        super()._train_vae()
        self.sampler.model_updated()
        self._refresh_densities()  # p_skewed from the new VAE alone needs rows estimated under it
        for part in self.parts:
            part.after_vae_round()  # e.g. bring goals kept as images into the new latent space

    def end_episode(self, episode: Episode) -> None:
        super().end_episode(episode)
        self._refresh_densities()  # Alg. 9: p_skewed is rebuilt after each episode
        for part in self.parts:
            part.after_episode()

    def train(self, units: int) -> dict[str, float]:
        for part in self.parts:
            part.start_train()
        started, self.density_seconds = time.perf_counter(), 0.0
        result = super().train(units)
        result["skew_time_share"] = self.density_seconds / (time.perf_counter() - started)
        for part in self.parts:
            result.update(part.diagnostics())
        return result

    # --- evaluation and checkpoints ---------------------------------------------------------------------------

    def recording(self) -> dict[str, np.ndarray]:
        """RIG's recording plus stored images resampled from p_skewed (what the VAE is trained on and, with the
        "skewed" source, the goals), and the parts' own."""
        arrays = super().recording()
        if len(self.buffer):
            rows = self.sample_skewed_rows(8, np.random.default_rng(0))  # a fixed draw, as RIG's recording
            arrays["skewed_images"] = self.buffer.stored_images()[rows]
        for part in self.parts:
            arrays.update(part.recording())
        return arrays
