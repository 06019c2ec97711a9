"""PETS (Chua et al., 2018) on the ground-truth state: Fig 4.6's "PETS, state" (thesis §4.2.2; App. D.2 gives no settings).

    data    N = 1 episode of uniform random actions, then MPC; after every episode the model trains on all (s, a, s′)
    model   B = 5 networks f_b(ŝ, â) = (μ_b, ℓ_b): N(μ_b, diag e^ℓ_b) over Δ̂ = (s′ − s − μ_Δ) / σ_Δ (the model-based
            baseline's normalisation, refit on all data each round); ℓ = l + softplus(u − softplus(u − raw) − l)
    loss    Σ_b mean_{D_b, dims} [(μ_b − Δ̂)² e^{−ℓ_b} + ℓ_b] + 0.01 (Σ u − Σ l) + Σ_k λ_k ‖W_k‖² / 2, u, l learned;
            D_b member b's bootstrap (|D| draws with replacement), E = 5 epochs of minibatches of 32 (Adam 1e-3)
    TS-∞    P = 20 particles per sequence, P/B per member, each keeping its member for the whole horizon:
            s_{t+1} = s_t + μ_Δ + σ_Δ (μ_b + e^{ℓ_b / 2} ε),  ε ~ N(0, I)
    return  R = mean over particles of Σ_{t=1..H} r(s_t, g), H = 30, r the task's reward on the goal dimensions of s_t
    CEM     m ∈ R^{H×|A|} (the last plan shifted one step, the new step at the box centre), v = (high − low)² / 16;
            I = 5 times while max v > 0.001: M = 500 sequences m + √min(v, (m − low)² / 4, (high − m)² / 4) · z,
            z ~ N(0, I) truncated to ±2, all M · P particles in one batched call per horizon step; the 50 best:
            m ← α m + (1 − α) mean(elites),  v ← α v + (1 − α) var(elites),  α = 0.1
    act     a = m_0, replanned from the observed state at every step (MPC)

Every setting is [NS] (marked at ``PETSConfig``): Chua et al.'s code's (their pusher's network, 3 × 200 swish, and
weight decays; H = 30 is their half-cheetah's). Their targets are not normalised, nor initialised as the suite's.
Shared with ``model_based.py``: the episode loop, the statistics, the reward of predicted states (a task's named goal
dimensions, or its whole state where the achieved goal is the observation: 2D Navigation, Push and Reach; checked
each episode) and the agent. mbrl-lib (the maintained PETS) is not used: its last release, 0.2.0, pins gymnasium
0.26.3 (the suite's is 1.x), hydra-core 1.0.3 and omegaconf < 2.1, whose metadata pip >= 24.1 rejects, so it does
not install here; and its agent owns the env loop and draws from global RNGs, where a goalbench method is driven by
the harness and resumes bit for bit from declared state. One action is up to I · H calls on M · P = 10,000
particles, about 250 GFLOP at the defaults: a GPU method (tests/test_pets.py gives the CPU time).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np
import torch
from torch import nn
from torch.nn import functional as F

from ..benchmark.interfaces import Method
from .core.networks import adam, standard_normal
from .core.replay import EpisodeReplayBuffer, RelabelConfig
from .core.state import declared_state, load_declared_state
from .model_based import (
    CollectedEpisode,
    ModelBasedAgent,
    NormalisedTransitions,
    StateReward,
    box_goal_task,
    collect_episode,
    goal_indices,
    planning_agent,
    positive_int,
    task_state_reward,
    train_in_episodes,
)

LOG_VARIANCE_BOUNDS = (-10.0, 0.5)  # [NS] initial (l, u), Chua et al.'s
BOUNDS_WEIGHT = 0.01  # [NS] the weight of Σ u − Σ l in the loss, Chua et al.'s
TRUNCATION = 2.0  # CEM's samples: a standard normal truncated to ±2 (Chua et al.'s)

# (states (B, K, obs_dim), actions (B, K, action_dim), noise generator) -> sampled next states (B, K, obs_dim): member b
# predicts rows [b], all in one call.
ParticleDynamics = Callable[[torch.Tensor, torch.Tensor, torch.Generator], torch.Tensor]


@dataclass
class PETSConfig:
    ensemble_size: int = 5  # [NS] B, Chua et al.
    hidden_sizes: tuple[int, ...] = (200, 200, 200)  # [NS] Chua et al.'s pusher; swish
    weight_decays: tuple[float, ...] = (2.5e-4, 5e-4, 5e-4, 7.5e-4)  # [NS] one per weight layer, Chua et al.'s pusher
    learning_rate: float = 1e-3  # [NS] Adam
    batch_size: int = 32  # [NS]
    epochs_per_episode: int = 5  # [NS] E: training epochs over the bootstraps after every episode
    random_episodes: int = 1  # [NS] N
    buffer_capacity: int = 1_000_000
    particles: int = 20  # [NS] P, a multiple of B
    planning_horizon: int = 30  # [NS] H
    population: int = 500  # [NS] M
    elites: int = 50  # [NS]
    iterations: int = 5  # [NS] I
    alpha: float = 0.1  # [NS] CEM's smoothing
    variance_threshold: float = 1e-3  # [NS] CEM stops early once every variance is at most this

    def __post_init__(self) -> None:
        self.hidden_sizes = tuple(int(size) for size in self.hidden_sizes)
        self.weight_decays = tuple(float(decay) for decay in self.weight_decays)
        counts = ("ensemble_size", "batch_size", "epochs_per_episode", "random_episodes", "buffer_capacity")
        for name in (*counts, "particles", "planning_horizon", "population", "elites", "iterations"):
            positive_int(name, getattr(self, name))
        if self.particles % self.ensemble_size:
            raise ValueError(
                f"particles must be a multiple of ensemble_size = {self.ensemble_size} (each member carries "
                f"particles / ensemble_size of every sequence's particles), got {self.particles}"
            )
        if self.elites > self.population:
            raise ValueError(
                f"elites must be at most population = {self.population} (the best of one population), 1 <= elites "
                f"<= population; got {self.elites}"
            )
        if not self.hidden_sizes or min(self.hidden_sizes) < 1:
            raise ValueError(f"hidden_sizes must be positive layer widths, got {list(self.hidden_sizes)}")
        if len(self.weight_decays) != len(self.hidden_sizes) + 1 or min(self.weight_decays) < 0:
            raise ValueError(
                f"weight_decays must be {len(self.hidden_sizes) + 1} non-negative numbers, one per weight layer "
                f"(len(hidden_sizes) + 1), got {list(self.weight_decays)}"
            )
        if not 0.0 <= self.alpha < 1.0:
            raise ValueError(f"alpha must be in [0, 1) (the old distribution's share), got {self.alpha!r}")
        if not self.variance_threshold >= 0:
            raise ValueError(f"variance_threshold must be non-negative, got {self.variance_threshold!r}")
        if not self.learning_rate > 0:
            raise ValueError(f"learning_rate must be positive, got {self.learning_rate!r}")


class ProbabilisticEnsemble(NormalisedTransitions):
    """B Gaussian networks of the normalised state change, evaluated together: inputs and outputs are (B, N, ·), row
    block b for member b (module docstring's model and loss)."""

    def __init__(
        self,
        observation_dim: int,
        action_dim: int,
        config: PETSConfig,
        *,
        generator: torch.Generator,
        device: torch.device,
    ) -> None:
        super().__init__(observation_dim, action_dim, device=device)
        sizes = [observation_dim + action_dim, *config.hidden_sizes, 2 * observation_dim]
        self.weights, self.biases = nn.ParameterList(), nn.ParameterList()
        for fan_in, fan_out in zip(sizes[:-1], sizes[1:]):
            bound = 1.0 / math.sqrt(fan_in)  # the suite's initialisation (networks.materialise), per member
            for parameters, shape in ((self.weights, (fan_in, fan_out)), (self.biases, (1, fan_out))):
                values = torch.empty(config.ensemble_size, *shape).uniform_(-bound, bound, generator=generator)
                parameters.append(nn.Parameter(values.to(device)))
        low, high = LOG_VARIANCE_BOUNDS
        self.min_log_variance = nn.Parameter(torch.full((observation_dim,), low, device=device))
        self.max_log_variance = nn.Parameter(torch.full((observation_dim,), high, device=device))
        self.ensemble_size, self.observation_dim, self.weight_decays = (
            config.ensemble_size,
            observation_dim,
            config.weight_decays,
        )

    def distribution(self, states: torch.Tensor, actions: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(μ, ℓ): the mean and soft-bounded log-variance of the normalised state change, (B, N, obs_dim) each."""
        hidden = self.normalised_inputs(states, actions)
        for layer, (weight, bias) in enumerate(zip(self.weights, self.biases)):
            hidden = torch.baddbmm(bias, hidden, weight)
            if layer < len(self.weights) - 1:
                hidden = F.silu(hidden)
        mean, raw = hidden.split(self.observation_dim, dim=-1)
        log_variance = self.max_log_variance - F.softplus(self.max_log_variance - raw)
        return mean, self.min_log_variance + F.softplus(log_variance - self.min_log_variance)

    def member_nll(self, states: torch.Tensor, actions: torch.Tensor, next_states: torch.Tensor) -> torch.Tensor:
        """Each member's mean over its rows and dimensions of (μ − Δ̂)² e^{−ℓ} + ℓ (twice the Gaussian NLL less a
        constant), (B,)."""
        mean, log_variance = self.distribution(states, actions)
        error = (mean - self.normalised_target(states, next_states)).square()
        return (error * torch.exp(-log_variance) + log_variance).mean(dim=(1, 2))

    def regulariser(self) -> torch.Tensor:
        """What the loss adds to the members' summed NLLs: the bounds' penalty and the weight decay."""
        decay = sum(rate * weight.square().sum() / 2 for rate, weight in zip(self.weight_decays, self.weights))
        return BOUNDS_WEIGHT * (self.max_log_variance.sum() - self.min_log_variance.sum()) + decay

    def forward(self, states: torch.Tensor, actions: torch.Tensor, generator: torch.Generator) -> torch.Tensor:
        """Sampled next states s + μ_Δ + σ_Δ (μ + e^{ℓ/2} ε), (B, N, obs_dim): ``ParticleDynamics``."""
        mean, log_variance = self.distribution(states, actions)
        noise = standard_normal(tuple(mean.shape), generator, mean.device)
        return self.next_states(states, mean + torch.exp(0.5 * log_variance) * noise)


class CEMPlanner:
    """CEM over action sequences scored by TS-∞ particles (module docstring's TS-∞, return, CEM and act), through any
    batched ``dynamics`` of ``ensemble_size`` members. Chua et al.'s variant, bounded to the action box and smoothed by
    α, acting with the final mean; LEAP's CEM (``leap.py``) is unbounded, unsmoothed and keeps the best sample."""

    def __init__(
        self,
        dynamics: ParticleDynamics,
        reward: StateReward,
        action_low: np.ndarray,
        action_high: np.ndarray,
        *,
        ensemble_size: int,
        config: PETSConfig,
        device: torch.device,
    ) -> None:
        self.dynamics, self.reward, self.config, self.device = dynamics, reward, config, device
        self.ensemble_size = ensemble_size
        self.low = torch.as_tensor(action_low, dtype=torch.float32, device=device)
        self.high = torch.as_tensor(action_high, dtype=torch.float32, device=device)
        shape = (config.planning_horizon, len(self.low))
        self.initial_variance = ((self.high - self.low).square() / 16).expand(shape)
        self.centre = (self.low + self.high) / 2
        self.mean = self.centre.expand(shape)

    def reset(self) -> None:
        """A new episode: the first plan starts from the box centre."""
        self.mean = self.centre.expand_as(self.initial_variance)

    @torch.no_grad()
    def plan(self, state: np.ndarray, goal: np.ndarray, generator: torch.Generator) -> np.ndarray:
        """The first action of CEM's final mean, float64; keeps the rest, shifted, as the next plan's start."""
        config, mean, variance = self.config, self.mean, self.initial_variance
        goal = np.asarray(goal, dtype=np.float64)
        for _ in range(config.iterations):
            if float(variance.max()) <= config.variance_threshold:
                break
            in_box = torch.minimum((mean - self.low).square() / 4, (self.high - mean).square() / 4)
            noise = torch.empty((config.population, *mean.shape), device=generator.device)
            nn.init.trunc_normal_(noise, a=-TRUNCATION, b=TRUNCATION, generator=generator)
            sequences = mean + torch.minimum(variance, in_box).sqrt() * noise.to(self.device)
            elites = sequences[torch.topk(self.returns(state, sequences, goal, generator), config.elites).indices]
            mean = config.alpha * mean + (1 - config.alpha) * elites.mean(dim=0)
            variance = config.alpha * variance + (1 - config.alpha) * elites.var(dim=0, correction=0)
        self.mean = torch.cat([mean[1:], self.centre[None]])
        return mean[0].cpu().numpy().astype(np.float64)

    @torch.no_grad()
    def returns(
        self, state: np.ndarray, sequences: torch.Tensor, goal: np.ndarray, generator: torch.Generator
    ) -> torch.Tensor:
        """R of each sequence (M, H, action_dim) from ``state``: the particles' mean return, (M,)."""
        population, horizon, _ = sequences.shape
        per_member = self.config.particles // self.ensemble_size
        # Sequence k's particles of member b are rows (b, k·P/B ..): the member is a row's first index for all H steps.
        # Chua et al. assign particles to members by a random permutation at each plan, which also gives each member
        # P/B of a sequence's particles; those are exchangeable (same start, independent noise), so this fixed layout
        # has their distribution.
        rows = population * per_member
        states = torch.as_tensor(state, dtype=torch.float32, device=self.device).expand(self.ensemble_size, rows, -1)
        actions = sequences.repeat_interleave(per_member, dim=0).expand(self.ensemble_size, -1, -1, -1)
        predicted = []
        for step in range(horizon):  # over time only: each call predicts every particle of every sequence
            states = self.dynamics(states, actions[:, :, step], generator)
            predicted.append(states)
        rewards = np.asarray(self.reward(torch.stack(predicted).cpu().numpy(), goal), dtype=np.float64)
        particle_returns = np.nan_to_num(rewards.sum(axis=0), nan=-np.inf)  # a diverged particle: the worst return
        per_sequence = particle_returns.reshape(self.ensemble_size, population, per_member).mean(axis=(0, 2))
        return torch.as_tensor(per_sequence, device=self.device)


class PETS(Method):
    """Chua et al.'s PETS on the ground-truth state (module docstring)."""

    name = "pets"
    config_class = PETSConfig
    budget_unit = "env_steps"
    task_kinds = frozenset({"state"})
    config: PETSConfig
    checkpoint_attributes: ClassVar[tuple[str, ...]] = (
        "env_steps",
        "episodes",
        "ensemble",
        "optimizer",
        "buffer",
        "rng",
        "generator",
        "last_losses",
    )

    def __init__(self, task_id: str, config: PETSConfig, *, seed: int, device: str = "cpu") -> None:
        super().__init__(task_id, config, seed=seed, device=device)
        self.env, self.task, self.horizon, self.action_low, self.action_high = box_goal_task(self.name, task_id)
        self.goal_indices = goal_indices(self.task)
        self.buffer = EpisodeReplayBuffer.for_task(self.task, capacity=config.buffer_capacity, relabel=RelabelConfig())
        self.rng = np.random.default_rng(seed)
        self.generator = torch.Generator().manual_seed(seed)  # the ensemble's initialisation, then the planning noise
        self.torch_device = torch.device(device)
        self.ensemble = ProbabilisticEnsemble(
            self.buffer.observation_dim,
            len(self.action_low),
            config,
            generator=self.generator,
            device=self.torch_device,
        )
        self.optimizer = adam(self.ensemble.parameters(), config.learning_rate)
        self.planner = self._planner(self.ensemble, task_state_reward(self.task))
        self.env_steps = 0
        self.episodes = 0
        self.last_losses: dict[str, float] = {}

    def _planner(self, dynamics: ParticleDynamics, reward: StateReward) -> CEMPlanner:
        return CEMPlanner(
            dynamics,
            reward,
            self.action_low,
            self.action_high,
            ensemble_size=self.config.ensemble_size,
            config=self.config,
            device=self.torch_device,
        )

    @property
    def progress(self) -> int:
        return self.env_steps

    def train(self, units: int) -> dict[str, float]:
        returns = train_in_episodes(units, self.horizon, lambda: self.env_steps, self._run_episode)
        diagnostics = {"episode_return": float(np.mean(returns)), "buffer_transitions": float(len(self.buffer))}
        return diagnostics | self.last_losses

    def _run_episode(self, steps: int) -> float:
        planning = self.episodes >= self.config.random_episodes
        self.planner.reset()

        def act(observation: dict[str, np.ndarray]) -> np.ndarray:
            if planning:  # no exploration beyond CEM's sampling ([NS], as Chua et al.); termination ignored
                return self.planner.plan(observation["observation"], observation["desired_goal"], self.generator)
            return self.rng.uniform(self.action_low, self.action_high)

        def count_step() -> None:
            self.env_steps += 1

        episode = collect_episode(self.env, int(self.rng.integers(2**31)), steps, act, count_step)
        self._check_goal_dimensions(episode)
        self.buffer.add_episode(episode.rows, episode.actions)
        self.episodes += 1
        self._train_model()
        return episode.episode_return

    def _check_goal_dimensions(self, episode: CollectedEpisode) -> None:
        """The planner's reward reads the achieved goal from the state: it must be the state's goal dimensions."""
        from_state = episode.rows["observation"][:, self.goal_indices]
        if not np.array_equal(from_state, episode.rows["achieved_goal"]):
            raise ValueError(
                f"{self.task_id}: the achieved goal is not the state's dimensions {self.goal_indices.tolist()}, so "
                f"the reward of predicted states would be wrong; PETS needs a task whose goal is part of its state"
            )

    def _train_model(self) -> None:
        """One training round (module docstring's loss): statistics refit, then E epochs over each member's
        bootstrap of all stored transitions, minibatches of the same rows' positions for every member."""
        states, actions, next_states = self.buffer.transitions()
        self.ensemble.set_statistics(states, actions, next_states - states)
        data = [torch.as_tensor(rows, device=self.torch_device) for rows in (states, actions, next_states)]
        count, batch_size = len(states), self.config.batch_size
        bootstrap = self.rng.integers(count, size=(self.config.ensemble_size, count))
        losses, nlls = [], []
        for _ in range(self.config.epochs_per_episode):
            order = torch.as_tensor(self.rng.permuted(bootstrap, axis=1), device=self.torch_device)
            for first in range(0, count, batch_size):
                rows = order[:, first : first + batch_size]
                nll = self.ensemble.member_nll(*(values[rows] for values in data))
                loss = nll.sum() + self.ensemble.regulariser()
                if not torch.isfinite(loss):
                    raise FloatingPointError(f"at env step {self.env_steps}: the ensemble's loss is {loss.item()}")
                self.optimizer.zero_grad(set_to_none=True)
                loss.backward()
                self.optimizer.step()
                losses.append(loss.item())
                nlls.append(nll.mean().item())
        # Means over the round's minibatches: the loss, and the members' mean NLL (e^ℓ-weighted error + ℓ).
        self.last_losses = {"model_loss": float(np.mean(losses)), "model_nll": float(np.mean(nlls))}

    def agent(self) -> ModelBasedAgent:
        return planning_agent(self.ensemble, lambda model: self._planner(model, self.planner.reward), self.generator)

    def close(self) -> None:
        self.env.close()

    def state_dict(self) -> dict[str, Any]:
        return declared_state(self)

    def load_state_dict(self, state: dict[str, Any]) -> None:
        load_declared_state(self, state)
