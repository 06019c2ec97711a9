"""State-based Skew-Fit on SAC: the Ant labyrinth exploration of thesis Fig 3.12 (§3.2.4, App. C.2.3, Table C.5).

SAC on the 29-D ant state and an XY goal, rewarded with the task's own −‖achieved XY − goal XY‖. The goal model q_φ
is an MLP β-VAE (``core/vae.py``) on the buffer's achieved XY goals, mapped affinely from the task's goal-space box
to [−1, 1]²; goals come from the skewed buffer distribution (Eqs. 3.3-3.4, Alg. 9)

    p_skewed(c) = w_c q̂(c)^α / Σ_c' w_c' q̂(c')^α,   α = −2.5 (Table C.5),   computed as softmax(α log q̂ + log w)

over candidate goals c, q̂ the VAE's importance-sampled density (App. C.2.3.1, N = 10). After each VAE round the
candidates are the buffer's achieved goals, or a uniform subsample of ``density_candidates`` = K of them each
standing for w = N_buffer / K stored goals; each later episode's goals join them with w = 1, so p_skewed is rebuilt
after every episode without a pass over the buffer. The task's valid-goal set is never used by the agent.

One episode: the exploration goal ~ p_skewed (before the first VAE round a uniform stored achieved goal; in the
first episode its own start XY) replaces the task's goal in what the policy sees and what is stored; SAC explores
with its stochastic policy (Table C.5). Each batch relabels 0.5 of its goals from p_skewed and 0.3 from the
episode's future; the rest keep the exploration goal. VAE schedule 3 (App. C.2.3.5): every ``vae_train_every``
steps, ``vae_initial_train_batches`` on uniform buffer samples before ``start_skew_steps``, then
``vae_train_batches`` on SIR samples of p_skewed, at the end of the episode in which the step falls.

Hooks for the goal-proposal baselines of Fig 3.12: ``propose_goals(n, rng)`` (every exploration and relabelling
goal, all randomness from ``rng``), ``observe_episode`` (after each episode), ``estimates_densities`` (False: no
VAE, uniform goals, α = 0). ``goal_coverage_entropy`` / ``buffer_coverage_entropy`` are the entropies of proposed
and of stored goals on a grid over the goal box (``core/skew.py``'s ``grid_entropy``; C-3.12b's collapse as a
number). The values the thesis leaves open are listed in fig-3.12's choice table.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np
import torch

from .core.goal_proposers import GoalProposer, MethodPart, RewardBonus
from .core.offpolicy import Episode, OffPolicyConfig, OffPolicyGoalMethod
from .core.replay import Batch, EpisodeReplayBuffer, GoalSource, RelabelConfig
from .core.sac import SACConfig
from .core.skew import grid_entropy, skew_log_probabilities
from .core.vae import VAE

ENTROPY_SEED = 312  # the goal-entropy draw's fixed seed (any constant; "312" for Fig 3.12)
_RECORDED_BUFFER_GOALS = 2000  # recording(): this many uniform buffer goals beside the proposed ones


@dataclass
class SkewFitStateConfig(OffPolicyConfig):
    # Table C.5: SAC ("Exploration Noise: None (SAC policy is stochastic)"), RL batch 512, discount 299/300,
    # reward scaling 10, policy and Q-function hidden sizes [400, 300] with ReLU.
    sac: SACConfig = field(
        default_factory=lambda: SACConfig(hidden_sizes=(400, 300), batch_size=512, gamma=299 / 300, reward_scale=10.0)
    )
    updates_per_step: float = 0.25  # Table C.5: 0.25 training batches per time step
    buffer_capacity: int = 1_000_000  # Table C.5
    warmup_steps: int = 10_000  # [NS] App. C.2.3.3: network training delayed for the first 10,000 steps
    # [NS] 0.5 from p_skewed (App. C.2.3.3 for the ant, Alg. 9) and 0.3 future (App. C.2.3.3); module docstring.
    relabel: RelabelConfig = field(default_factory=lambda: RelabelConfig(future=0.3, sampler=0.5))
    alpha: float = -2.5  # Table C.5
    latent_dim: int = 2  # Table C.5
    beta: float = 10.0  # Table C.5
    vae_hidden_sizes: tuple[int, ...] = (400, 300)  # [NS] App. C.2.3.2's state VAE
    decoder_std: float = 0.0625  # [NS] fixed decoder std in normalised goal units (1 m); module docstring
    vae_lr: float = 1e-3  # [NS] Adam's usual default, as skewfit_idealised.py
    vae_batch_size: int = 64  # Table C.5
    num_latents: int = 10  # Table C.5: N = 10 latents for estimating the density
    vae_train_every: int = 4_000  # schedule 3 (App. C.2.3.5): every 4,000 steps
    start_skew_steps: int = 40_000  # schedule 3: MLE for the first 40K steps, Skew-Fit afterwards
    vae_initial_train_batches: int = 1_000  # schedule 3: 1,000 batches per MLE round
    vae_train_batches: int = 200  # schedule 3: 200 batches per Skew-Fit round
    density_candidates: int = 50_000  # [NS] at most this many buffer goals re-estimated per round; docstring
    density_batch_size: int = 4096  # goals per density forward pass (memory only; estimates do not depend on it)
    entropy_bins: int = 16  # [NS] goal_coverage_entropy grid cells per axis (2 m in the labyrinth)
    entropy_samples: int = 1_000  # goals drawn from propose_goals (and from the buffer) for the coverage entropies

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.learner != "sac":
            raise ValueError(
                f"{type(self).__name__} runs SAC only (Table C.5; all Fig 3.12 methods use SAC); "
                f"set learner = 'sac', got {self.learner!r}"
            )
        if not (np.isfinite(self.alpha) and self.alpha <= 0):
            raise ValueError(
                f"alpha must be a finite number <= 0 (0: no skew; Table C.5 uses -2.5), got {self.alpha!r}"
            )
        positive = (
            "latent_dim",
            "vae_batch_size",
            "num_latents",
            "vae_train_every",
            "vae_initial_train_batches",
            "vae_train_batches",
            "density_candidates",
            "density_batch_size",
            "entropy_bins",
            "entropy_samples",
        )
        for name in positive:
            value = getattr(self, name)
            if isinstance(value, bool) or int(value) != value or value < 1:
                raise ValueError(f"{name} must be a positive integer, got {value!r}")
        if (
            isinstance(self.start_skew_steps, bool)
            or int(self.start_skew_steps) != self.start_skew_steps
            or self.start_skew_steps < 0
        ):
            raise ValueError(f"start_skew_steps must be a non-negative integer, got {self.start_skew_steps!r}")
        for name in ("decoder_std", "vae_lr"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be positive, got {getattr(self, name)!r}")
        if not self.beta >= 0:
            raise ValueError(f"beta must be >= 0 (Table C.5 uses 10), got {self.beta!r}")
        self.vae_hidden_sizes = tuple(self.vae_hidden_sizes)  # configs arrive from TOML/JSON as lists
        if not self.vae_hidden_sizes or any(
            isinstance(size, bool) or int(size) != size or size < 1 for size in self.vae_hidden_sizes
        ):
            raise ValueError(
                f"vae_hidden_sizes must be a non-empty list of positive integers, got {list(self.vae_hidden_sizes)!r}"
            )


class GoalProposalReplayBuffer(EpisodeReplayBuffer):
    """The relabelling buffer with the method's goal proposal as its default ``sampler`` source, and access to the
    achieved goals it stores."""

    proposal: GoalSource | None = None  # set by the method: its propose_goals
    # Set by a method with a reward bonus: (the task's rewards (n,), next-state rows (n,)) -> rewards with the bonus.
    add_bonus: Callable[[np.ndarray, np.ndarray], np.ndarray] | None = None

    def sample(
        self,
        batch_size: int,
        rng: np.random.Generator,
        goal_sampler: GoalSource | None = None,
        *,
        latest_episode: bool = False,
    ) -> Batch:
        goal_sampler = self.proposal if goal_sampler is None else goal_sampler
        return super().sample(batch_size, rng, goal_sampler, latest_episode=latest_episode)

    def achieved_goal_subsample(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """The next achieved goals s_{t+1} of all stored transitions if there are at most ``n``, else of ``n``
        transitions drawn uniformly without replacement, (min(n, len), goal_dim) float32."""
        flat = np.arange(len(self)) if len(self) <= n else np.sort(rng.choice(len(self), size=n, replace=False))
        slot = np.searchsorted(self._cumulative, flat, side="right")
        step = flat - (self._cumulative[slot] - self._lengths[slot])
        return self._achieved_goal_rows.take(slot * (self.max_episode_steps + 1) + step + 1, axis=0)

    def latest_episode_states(self) -> tuple[np.ndarray, np.ndarray]:
        """The flat state rows (slot · (T + 1) + t) of the episode stored last, s_0 .. s_T, and their observations
        as stored (float32)."""
        slot = (self.episodes_added - 1) % self.num_slots
        rows = slot * (self.max_episode_steps + 1) + np.arange(self._lengths[slot] + 1)
        return rows, self._observation_rows[rows]

    def _rewards_of(self, transition: np.ndarray, next_achieved_goal: np.ndarray, goal: np.ndarray) -> np.ndarray:
        if self.add_bonus is None:
            return super()._rewards_of(transition, next_achieved_goal, goal)
        steps = self.max_episode_steps
        next_state_rows = transition // steps * (steps + 1) + transition % steps + 1
        rewards = self.add_bonus(self.task.compute_reward(next_achieved_goal, goal, {}), next_state_rows)
        return rewards.astype(np.float32)


class SkewedStateGoals(GoalProposer):
    """Skew-Fit's goals on states: SIR draws of p_skewed over the density candidates (uniform stored achieved goals
    before the first VAE round or without densities)."""

    def propose(self, n: int, rng: np.random.Generator) -> np.ndarray:
        return self.method.sample_skewed_goals(n, rng)


class SkewFitState(OffPolicyGoalMethod):
    """Skew-Fit with SAC on a state-based goal task (thesis Fig 3.12); the module docstring has the details."""

    name = "skew-fit-state"
    config_class = SkewFitStateConfig
    #: Whether the run trains the VAE and estimates q̂; baselines whose goal proposal needs no density set it False.
    estimates_densities: ClassVar[bool] = True
    checkpoint_attributes: ClassVar[tuple[str, ...]] = (
        "vae",
        "vae_optimizer",
        "vae_generator",
        "vae_rounds",
        "candidate_goals",
        "candidate_log_densities",
        "candidate_log_weights",
        "vae_diagnostics",
        "goals",
        "bonus",
    )
    #: The parts (``core/goal_proposers.py``), built from the method: where goals come from (p_skewed here) and an
    #: optional per-state term added to the relabelled reward. Instance attributes (a variant sets them on each
    #: instance it builds), so a function part is not bound as a method.
    goal_proposer: Callable[[Any], GoalProposer] = SkewedStateGoals
    reward_bonus: Callable[[Any], RewardBonus] | None = None

    buffer: GoalProposalReplayBuffer

    def __init__(self, task_id: str, config: SkewFitStateConfig, *, seed: int, device: str = "cpu") -> None:
        super().__init__(task_id, config, seed=seed, device=device)
        space = self.observation_box("achieved_goal")
        self.goal_low, self.goal_high = (np.asarray(bound, dtype=np.float64) for bound in (space.low, space.high))
        if not (
            np.all(np.isfinite(self.goal_low))
            and np.all(np.isfinite(self.goal_high))
            and np.all(self.goal_high > self.goal_low)
        ):
            raise ValueError(
                f"{self.name} normalises goals by the task's goal-space box, but {task_id!r} has "
                f"bounds {self.goal_low.tolist()} .. {self.goal_high.tolist()}; it needs finite ones"
            )
        goal_dim = len(self.goal_low)
        # The VAE's own torch stream (initialisation, ELBO noise, importance samples), seeded from the method's seed.
        self.vae_generator = torch.Generator().manual_seed(int(self.rng.integers(2**62)))
        self.vae: VAE | None = None
        self.vae_optimizer: torch.optim.Optimizer | None = None
        if self.estimates_densities:
            self.vae = VAE(
                goal_dim,
                config.latent_dim,
                hidden_sizes=config.vae_hidden_sizes,
                decoder_std=config.decoder_std,
                generator=self.vae_generator,
            ).to(self.device)
            self.vae_optimizer = torch.optim.Adam(self.vae.parameters(), lr=config.vae_lr)
        self.vae_rounds = 0
        # p_skewed's support: candidate goals, their log q̂ and their log importance weights (module docstring).
        self.candidate_goals = np.zeros((0, goal_dim), dtype=np.float32)
        self.candidate_log_densities = np.zeros(0)
        self.candidate_log_weights = np.zeros(0)
        self.skewed_probabilities = np.zeros(0)  # derived from the three above
        self.vae_diagnostics: dict[str, float] = {}
        self.density_seconds = 0.0  # wall time estimating densities in the current train() call
        self.vae_seconds = 0.0  # wall time training the VAE in the current train() call
        self._vae_round_step: int | None = None  # within an episode: the step of a VAE round that falls in it
        # The parts; a part drawing from self.rng at construction (the SimHash projection, the GAN's seed) comes last.
        self.bonus = None if self.reward_bonus is None else self.reward_bonus(self)
        self.goals = self.goal_proposer(self)

    @property
    def parts(self) -> tuple[MethodPart, ...]:
        return (self.goals,) if self.bonus is None else (self.goals, self.bonus)

    def build_buffer(self) -> GoalProposalReplayBuffer:
        buffer = GoalProposalReplayBuffer.for_task(
            self.task, capacity=self.config.buffer_capacity, relabel=self.config.relabel
        )
        buffer.proposal = self.propose_goals
        if self.reward_bonus is not None:
            buffer.add_bonus = self._add_bonus
        return buffer

    def _add_bonus(self, goal_reward: np.ndarray, rows: np.ndarray) -> np.ndarray:
        assert self.bonus is not None  # build_buffer hooks this only with a reward bonus
        return self.bonus.add_to(goal_reward, rows)

    # --- the goal distribution -------------------------------------------------------------------------------

    @property
    def skew_ready(self) -> bool:
        """Whether p_skewed has densities: from the first VAE round on (and never without ``estimates_densities``)."""
        return len(self.skewed_probabilities) > 0

    def sample_skewed_goals(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """SIR: ``n`` goals (n, goal_dim) drawn with replacement from p_skewed over the candidates; uniform over the
        buffer's achieved goals before the first VAE round or without ``estimates_densities``."""
        if not self.skew_ready:
            return self.buffer.sample_achieved_goals(n, rng)
        return self.candidate_goals[rng.choice(len(self.candidate_goals), size=n, p=self.skewed_probabilities)]

    def propose_goals(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """``n`` goals (n, goal_dim) for exploration and for the relabelling's ``sampler`` share, all randomness from
        ``rng``: the goal proposer's (Skew-Fit's is p_skewed)."""
        return self.goals.propose(n, rng)

    def add_episode(self, rows: dict[str, np.ndarray], actions: np.ndarray, infos: list[dict[str, Any]]) -> None:
        super().add_episode(rows, actions, infos)
        for part in self.parts:
            part.episode_stored()  # e.g. count the states before any batch looks their bonus up

    def observe_episode(
        self, achieved_goals: np.ndarray, desired_goal: np.ndarray, infos: list[dict[str, Any]]
    ) -> None:
        """Called after each stored episode with its achieved goals s_0 .. s_T (T + 1, goal_dim), its exploration goal
        and the env's step infos: the parts see the achieved goals (e.g. a GAN's labels, a goal buffer's candidates)."""
        for part in self.parts:
            part.after_episode(achieved_goals)

    def exploration_goal(self, observation: dict[str, np.ndarray]) -> np.ndarray:
        """The episode's goal: from ``propose_goals`` once the buffer holds an episode, else the start XY."""
        if not len(self.buffer):
            return np.asarray(observation["achieved_goal"], dtype=np.float64).copy()
        return np.asarray(self.goals.exploration_goal(), dtype=np.float64)

    def goal_coverage_entropy(self) -> float:
        """Entropy (nats) of ``entropy_samples`` goals of ``propose_goals`` on the fixed grid (module docstring); the
        draw uses its own fixed-seed generator, so training's generators are untouched."""
        return self._grid_entropy(self.propose_goals(self.config.entropy_samples, np.random.default_rng(ENTROPY_SEED)))

    def buffer_coverage_entropy(self) -> float:
        """The same entropy of ``entropy_samples`` achieved goals drawn uniformly from the buffer (what was visited)."""
        return self._grid_entropy(
            self.buffer.sample_achieved_goals(self.config.entropy_samples, np.random.default_rng(ENTROPY_SEED))
        )

    def _grid_entropy(self, goals: np.ndarray) -> float:
        goals = np.clip(np.asarray(goals, dtype=np.float64), self.goal_low, self.goal_high)
        return grid_entropy(goals, self.goal_low, self.goal_high, self.config.entropy_bins)

    # --- the VAE and the densities ---------------------------------------------------------------------------

    def _to_unit(self, goals: np.ndarray) -> torch.Tensor:
        unit = 2.0 * (np.asarray(goals, dtype=np.float64) - self.goal_low) / (self.goal_high - self.goal_low) - 1.0
        return torch.as_tensor(unit, dtype=torch.float32, device=self.device)

    def _log_densities(self, goals: np.ndarray) -> np.ndarray:
        """log q̂ of goals (n, goal_dim), float64 (n,), timed into ``density_seconds``."""
        assert self.vae is not None  # only a method that estimates densities asks for them
        started = time.perf_counter()
        size = self.config.density_batch_size
        values = [
            self.vae.log_density(
                self._to_unit(goals[start : start + size]), self.vae_generator, self.config.num_latents
            )
            .double()
            .cpu()
            .numpy()
            for start in range(0, len(goals), size)
        ]
        self.density_seconds += time.perf_counter() - started
        return np.concatenate(values) if values else np.zeros(0)

    def _update_skewed_probabilities(self) -> None:
        """p_skewed ∝ w q̂^α over the candidates, normalised in log space."""
        log_probabilities = skew_log_probabilities(self.candidate_log_densities, self.config.alpha)
        log_probabilities = log_probabilities + self.candidate_log_weights
        probabilities = np.exp(log_probabilities - log_probabilities.max())
        self.skewed_probabilities = probabilities / probabilities.sum()
        for part in self.parts:
            part.after_density_refresh()

    def _rebuild_candidates(self) -> None:
        """After a VAE round: q̂ of all the buffer's goals, or of a uniform subsample weighted N_buffer / K."""
        goals = self.buffer.achieved_goal_subsample(self.config.density_candidates, self.rng)
        self.candidate_goals = goals
        self.candidate_log_densities = self._log_densities(goals)
        self.candidate_log_weights = np.full(len(goals), np.log(len(self.buffer) / len(goals)))
        self._update_skewed_probabilities()

    def _add_candidates(self, goals: np.ndarray) -> None:
        """An episode's achieved goals join p_skewed with weight 1 (Alg. 9 rebuilds p_skewed after each episode)."""
        goals = np.asarray(goals, dtype=np.float32)
        self.candidate_goals = np.concatenate([self.candidate_goals, goals])
        self.candidate_log_densities = np.concatenate([self.candidate_log_densities, self._log_densities(goals)])
        self.candidate_log_weights = np.concatenate([self.candidate_log_weights, np.zeros(len(goals))])
        self._update_skewed_probabilities()

    def _train_vae(self, round_step: int) -> None:
        """One round of schedule 3 (uniform MLE before ``start_skew_steps``, SIR from p_skewed after), then q̂ anew."""
        assert self.vae is not None and self.vae_optimizer is not None  # built together, when estimating densities
        config = self.config
        started = time.perf_counter()
        skewed = round_step >= config.start_skew_steps
        losses = []
        for _ in range(config.vae_train_batches if skewed else config.vae_initial_train_batches):
            goals = (
                self.sample_skewed_goals(config.vae_batch_size, self.rng)
                if skewed
                else self.buffer.sample_achieved_goals(config.vae_batch_size, self.rng)
            )
            loss = self.vae.loss(self._to_unit(goals), config.beta, self.vae_generator)
            self.vae_optimizer.zero_grad(set_to_none=True)
            loss.backward()
            self.vae_optimizer.step()
            losses.append(float(loss.detach()))
        self.vae_rounds += 1
        self.vae_seconds += time.perf_counter() - started
        self._rebuild_candidates()
        effective_sample_size = 1.0 / np.sum(self.skewed_probabilities**2)
        self.vae_diagnostics = {
            "vae_loss": float(np.mean(losses)),
            "vae_skewed_round": float(skewed),
            "mean_log_density": float(np.mean(self.candidate_log_densities)),
            "skew_weight_ess_fraction": float(effective_sample_size / len(self.candidate_goals)),
        }

    # --- the episode loop ------------------------------------------------------------------------------------

    def after_step(self) -> None:
        if self.estimates_densities and self.env_steps % self.config.vae_train_every == 0:
            self._vae_round_step = self.env_steps

    def store_episode(self, episode: Episode) -> None:
        """The episode with the method's goal in place of the task's (the task's sampled goal is ignored)."""
        achieved_goals = episode.rows("achieved_goal")
        rows = {
            "observation": episode.rows("observation"),
            "achieved_goal": achieved_goals,
            "desired_goal": np.tile(episode.goal, (len(achieved_goals), 1)),
        }
        self.add_episode(rows, np.asarray(episode.actions), episode.infos)

    def end_episode(self, episode: Episode) -> None:
        achieved_goals = episode.rows("achieved_goal")
        if self.skew_ready:  # before a round, so that its skewed batches see this episode
            self._add_candidates(achieved_goals[1:])
        if self._vae_round_step is not None:
            round_step, self._vae_round_step = self._vae_round_step, None
            self._train_vae(round_step)
        self.observe_episode(achieved_goals, episode.goal, episode.infos)

    def episode_return(self, episode: Episode) -> float:
        """The return under the task's reward for the goal pursued (the method's, not the task's)."""
        return float(np.sum(self.task.compute_reward(episode.rows("achieved_goal")[1:], episode.goal, {})))

    def train(self, units: int) -> dict[str, float]:
        for part in self.parts:
            part.start_train()
        started = time.perf_counter()
        self.density_seconds = self.vae_seconds = 0.0
        result = super().train(units)
        elapsed = time.perf_counter() - started
        result = {
            **result,
            **self.vae_diagnostics,
            "skew_time_share": self.density_seconds / elapsed,
            "vae_time_share": self.vae_seconds / elapsed,
            "density_candidates": float(len(self.candidate_goals)),
            "goal_coverage_entropy": self.goal_coverage_entropy(),
            "buffer_coverage_entropy": self.buffer_coverage_entropy(),
        }
        for part in self.parts:
            result.update(part.diagnostics())
        return result

    # --- recordings and checkpoints --------------------------------------------------------------------------

    def recording(self) -> dict[str, np.ndarray]:
        """Goals of ``propose_goals`` (the entropy draw) beside uniform buffer goals, for goal-distribution plots."""
        if not len(self.buffer):
            return {}
        rng = np.random.default_rng(ENTROPY_SEED)  # fixed draws: recordings never disturb training's generators
        proposed = self.propose_goals(self.config.entropy_samples, rng)
        arrays = {
            "proposed_goals": np.asarray(proposed, dtype=np.float32),
            "buffer_goals": self.buffer.sample_achieved_goals(_RECORDED_BUFFER_GOALS, rng),
        }
        for part in self.parts:
            arrays.update(part.recording())
        return arrays

    def after_load(self) -> None:
        self.skewed_probabilities = np.zeros(0)
        if len(self.candidate_goals):
            self._update_skewed_probabilities()
