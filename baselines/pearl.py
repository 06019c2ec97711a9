"""PEARL, probabilistic embeddings for actor-critic meta-RL (Rakelly et al., 2019): Fig 5.10's Online Oracle (ground-
truth rewards online) and the maker of the Cheetah Velocity and Ant Direction offline datasets (thesis §5.2.5, Table
E.5). The thesis states none of its hyperparameters ([NS]); the defaults are the PEARL authors' for cheetah-vel.

Per train task i an RL buffer B_i and an encoder buffer C_i (``core/task_buffers.py``). Each iteration (one unit):
  first iteration: every train task, ``initial_steps`` with z ~ p(z) drawn per episode, into B_i and C_i
  ``tasks_per_iteration`` tasks i drawn uniformly: C_i emptied, ``prior_steps`` with z ~ p(z) into B_i and C_i, then
      ``posterior_steps`` with z ~ q_φ(z | c), c ``context_size`` transitions of C_i drawn per episode, into B_i
  ``train_steps`` gradient steps, each on ``meta_batch`` tasks i, c_i ~ C_i and a batch (s, a, r, s′) ~ B_i:
    z_i ~ q_φ(z | c_i) reparameterised (``core/context.py``),  z̄ = z detached,  ã ~ π(· | s, z̄) reparameterised
    critic  Σ_j mean (Q_j(s, a, z) − (c·r + γ V̄(s′, z̄)))² + β Σ_i KL(q_φ(z | c_i) ‖ N(0, I))   (trains Q and φ)
    value   mean (V(s, z̄) − (min_j Q_j(s, ã, z̄) − log π(ã | s, z̄)))²
    actor   mean (log π(ã | s, z̄) − min_j Q_j(s, ã, z̄))
    V̄ ← (1 − τ) V̄ + τ V
The critic is the only loss besides the KL that reaches the encoder (SMAC's differs here: its decoder trains it).
Unlike the authors' code: every posterior episode acts on the posterior (theirs draws the first from the prior), the
context holds s′ too (``core/context.py``), and the policy's small mean and log σ penalties are left out.
Exploration samples π; evaluation adapts by posterior sampling (``ContextAgent``) and acts with π's mean.
``offline_dataset`` runs it on a task family and keeps, per train task, the first (Cheetah) or last (Ant) transitions
of B_i and the last of C_i (Table E.5: 1,200 and 400), as whole episodes.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass
from typing import Any, ClassVar, cast

import gymnasium as gym
import numpy as np
import torch
from torch import nn

from .. import envs  # noqa: F401  (registers the task ids)
from ..benchmark.interfaces import Method, make_config
from ..benchmark.offline_data import EpisodeArrays, run_episode
from ..envs.meta_tasks import TaskFamily
from .core.context import ContextAgent, ContextEncoder, kl_to_prior, sample_latent, transition_features
from .core.networks import TanhGaussianActor, TwinQ, adam, materialise, mlp, soft_update
from .core.state import declared_state, load_declared_state
from .core.task_buffers import TaskEpisodes


@dataclass
class PEARLConfig:
    latent_dim: int = 5  # PEARL's (and Table E.4's d_z)
    hidden_sizes: tuple[int, ...] = (300, 300, 300)  # PEARL's Q, V and policy networks
    encoder_hidden_sizes: tuple[int, ...] = (200, 200, 200)  # PEARL's
    meta_batch: int = 16  # PEARL's: tasks per gradient step
    context_size: int = 100  # PEARL's cheetah-vel embedding batch
    batch_size: int = 256  # PEARL's: RL batch per task
    lr: float = 3e-4  # PEARL's, every network
    gamma: float = 0.99
    tau: float = 0.005
    reward_scale: float = 5.0  # PEARL's (α = 1 with rewards scaled by 5)
    kl_weight: float = 0.1  # PEARL's β
    initial_steps: int = 2000  # per train task, first iteration
    tasks_per_iteration: int = 5
    prior_steps: int = 400
    posterior_steps: int = 600  # PEARL's cheetah-vel "extra posterior steps", into the RL buffer only
    train_steps: int = 2000  # gradient steps per iteration

    def __post_init__(self) -> None:
        positive = ("latent_dim", "meta_batch", "context_size", "batch_size", "tasks_per_iteration", "train_steps")
        for name in (*positive, "initial_steps", "prior_steps", "posterior_steps"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < (1 if name in positive else 0):
                raise ValueError(f"{name} must be a {'positive' if name in positive else 'non-negative'} integer, "
                                 f"got {value!r}")  # fmt: skip
        if self.initial_steps + self.prior_steps == 0:
            raise ValueError("initial_steps and prior_steps are both 0: the encoder buffers would stay empty")
        if not (self.lr > 0 and self.reward_scale > 0 and self.kl_weight >= 0 and 0 <= self.tau <= 1):
            raise ValueError("need lr and reward_scale positive, kl_weight >= 0 and tau in [0, 1]")


class ValueNetwork(nn.Module):
    """V(s, z): an MLP on [s; z] to one value."""

    def __init__(self, state_dim: int, latent_dim: int, hidden_sizes: tuple[int, ...], *, generator, device) -> None:
        super().__init__()
        self.net = mlp([state_dim + latent_dim, *hidden_sizes, 1])
        materialise(self.net, generator, torch.device(device))

    def forward(self, state: torch.Tensor, latent: torch.Tensor) -> torch.Tensor:
        return self.net(torch.cat([state, latent], dim=-1)).squeeze(-1)


class PEARL(Method):
    name = "pearl"
    config_class = PEARLConfig
    budget_unit = "iterations"
    task_kinds = frozenset({"state"})
    checkpoint_attributes: ClassVar[tuple[str, ...]] = (
        "encoder", "actor", "critic", "value", "value_target", "model_optimizer", "value_optimizer",
        "actor_optimizer", "rl_buffers", "encoder_buffers", "rng", "generator", "iterations", "env_steps",
    )  # fmt: skip
    diagnostics = ("critic_loss", "kl", "value_loss", "actor_loss")
    config: PEARLConfig

    def __init__(self, task_id: str, config: PEARLConfig, *, seed: int, device: str = "cpu") -> None:
        super().__init__(task_id, config, seed=seed, device=device)
        self.env = gym.make(task_id)
        self.family: TaskFamily = cast(Any, self.env.unwrapped).family
        self.train_tasks = self.family.tasks("train")
        self.horizon = int(cast(Any, self.env.unwrapped).max_episode_steps)
        spaces = self.env.observation_space
        assert isinstance(spaces, gym.spaces.Dict) and isinstance(self.env.action_space, gym.spaces.Box)
        state_dim, action_dim = int(np.prod(spaces["observation"].shape or ())), int(self.env.action_space.shape[0])
        self.generator = torch.Generator().manual_seed(seed)
        self.rng = np.random.default_rng(seed)
        build = {"generator": self.generator, "device": device}
        self.encoder = ContextEncoder(2 * state_dim + action_dim + 1, config.latent_dim, config.encoder_hidden_sizes,
                                      **build)  # fmt: skip
        space, latent = self.env.action_space, config.latent_dim
        self.actor = TanhGaussianActor(state_dim, latent, space.low, space.high, config.hidden_sizes, **build)
        self.critic = TwinQ(state_dim, latent, action_dim, config.hidden_sizes, **build)
        self.value = ValueNetwork(state_dim, latent, config.hidden_sizes, **build)
        self.value_target = copy.deepcopy(self.value).requires_grad_(False)
        self.model_optimizer = adam([*self.encoder.parameters(), *self.critic.parameters()], config.lr)
        self.value_optimizer = adam(self.value.parameters(), config.lr)
        self.actor_optimizer = adam(self.actor.parameters(), config.lr)
        self.rl_buffers = TaskEpisodes(len(self.train_tasks))
        self.encoder_buffers = TaskEpisodes(len(self.train_tasks))
        self.iterations = 0
        self.env_steps = 0

    @property
    def progress(self) -> int:
        return self.iterations

    def train(self, units: int) -> dict[str, float]:
        results = [self._iteration() for _ in range(units)]
        return {name: float(np.mean([result[name] for result in results])) for name in results[0]}

    def _iteration(self) -> dict[str, float]:
        config = self.config
        if self.iterations == 0:
            for task in range(len(self.train_tasks)):
                self.collect(task, config.initial_steps, posterior=False)
        prior_returns, posterior_returns = [], []
        for task in self.rng.integers(len(self.train_tasks), size=config.tasks_per_iteration):
            self.encoder_buffers.clear(int(task))
            prior_returns += self.collect(int(task), config.prior_steps, posterior=False)
            posterior_returns += self.collect(int(task), config.posterior_steps, posterior=True)
        losses = np.mean([self.gradient_step() for _ in range(config.train_steps)], axis=0)
        self.iterations += 1
        results: dict[str, float] = dict(zip(self.diagnostics, map(float, losses)))
        for name, returns in (("prior_return", prior_returns), ("posterior_return", posterior_returns)):
            if returns:
                results[name] = float(np.mean(returns))
        return results

    @torch.no_grad()
    def collect(self, task: int, steps: int, *, posterior: bool) -> list[float]:
        """Whole episodes of train task ``task`` until at least ``steps`` transitions (PEARL's rule): on z ~ p(z),
        stored in both buffers, or on z ~ q_φ(z | c) of the encoder buffer, stored in the RL buffer only. Their
        returns."""
        returns = []
        for _ in range(math.ceil(steps / self.horizon)):
            if posterior:
                context = transition_features(*self.encoder_buffers.sample(np.array([task]), self.config.context_size,
                                                                           self.rng))  # fmt: skip
                mean, variance = self.encoder.posterior(context.to(self.device))
            else:
                mean = torch.zeros(1, self.config.latent_dim, device=self.device)
                variance = torch.ones_like(mean)
            latent = sample_latent(mean, variance, self.generator)

            def explore(observation: dict[str, np.ndarray], latent: torch.Tensor = latent) -> np.ndarray:
                state = torch.as_tensor(observation["observation"], dtype=torch.float32, device=self.device)[None]
                return self.actor.sample(state, latent, self.generator)[0][0].cpu().numpy()

            episode = run_episode(self.env, self.train_tasks[task], int(self.rng.integers(2**31)), explore)
            self.rl_buffers.add(task, episode)
            if not posterior:
                self.encoder_buffers.add(task, episode)
            self.env_steps += len(episode.rewards)
            returns.append(float(np.sum(episode.rewards)))
        return returns

    def gradient_step(self) -> tuple[float, ...]:
        config = self.config
        tasks = self.rng.integers(len(self.train_tasks), size=config.meta_batch)
        context = transition_features(*self.encoder_buffers.sample(tasks, config.context_size, self.rng))
        states, actions, rewards, next_states = (
            part.to(self.device) for part in self.rl_buffers.sample(tasks, config.batch_size, self.rng)
        )
        mean, variance = self.encoder.posterior(context.to(self.device))
        latent = sample_latent(mean, variance, self.generator)[:, None].expand(-1, config.batch_size, -1)
        fixed = latent.detach()

        # The critic (and through it the encoder) toward the target value at s′; the KL bottleneck on the encoder.
        with torch.no_grad():
            target = config.reward_scale * rewards + config.gamma * self.value_target(next_states, fixed)
        critic_loss = (self.critic(states, latent, actions) - target).square().mean(dim=(1, 2)).sum()
        kl = kl_to_prior(mean, variance).sum()  # PEARL sums the tasks' KLs
        self.model_optimizer.zero_grad(set_to_none=True)
        (critic_loss + config.kl_weight * kl).backward()
        self.model_optimizer.step()

        new_actions, log_prob = self.actor.sample(states, fixed, self.generator)
        new_q = self.critic(states, fixed, new_actions).min(dim=0).values
        value_loss = (self.value(states, fixed) - (new_q - log_prob).detach()).square().mean()
        self.value_optimizer.zero_grad(set_to_none=True)
        value_loss.backward()
        self.value_optimizer.step()

        actor_loss = (log_prob - new_q).mean()
        self.actor_optimizer.zero_grad(set_to_none=True)
        actor_loss.backward()
        self.actor_optimizer.step()
        soft_update(self.value_target, self.value, config.tau)
        return tuple(float(value.detach()) for value in (critic_loss, kl, value_loss, actor_loss))

    def agent(self) -> ContextAgent:
        return ContextAgent(copy.deepcopy(self.actor).mean_action, copy.deepcopy(self.encoder), seed=0)

    def offline_episodes(
        self, rl_transitions: int, encoder_transitions: int, rl_end: str = "first"
    ) -> tuple[list[EpisodeArrays], list[int]]:
        """Table E.5's offline data: per train task, its RL buffer's first (``rl_end = "first"``, Cheetah) or last
        (Ant) ``rl_transitions`` transitions and its encoder buffer's last ``encoder_transitions``, as whole episodes;
        and each episode's train-task index."""
        if rl_end not in ("first", "last"):
            raise ValueError(f"rl_end must be 'first' or 'last', got {rl_end!r}")
        episodes: list[EpisodeArrays] = []
        indices: list[int] = []
        for task in range(len(self.train_tasks)):
            rl = (self.rl_buffers.first if rl_end == "first" else self.rl_buffers.last)(task, rl_transitions)
            chosen = rl + self.encoder_buffers.last(task, encoder_transitions)
            episodes += chosen
            indices += [task] * len(chosen)
        return episodes, indices

    def close(self) -> None:
        self.env.close()

    def state_dict(self) -> dict[str, Any]:
        return declared_state(self)

    def load_state_dict(self, state: dict[str, Any]) -> None:
        load_declared_state(self, state)


def offline_dataset(
    task_id: str, seed: int, iterations: int, selection: tuple[str, int, int], config: dict[str, Any]
) -> tuple[list[EpisodeArrays], list[int]]:
    """A PEARL run with ground-truth rewards on ``task_id``'s train tasks, stopped after ``iterations``, and Table
    E.5's ``selection`` of its buffers: (which end of the RL buffer, its transitions, the encoder buffer's last
    transitions) per task (``PEARL.offline_episodes``)."""
    method = PEARL(task_id, make_config(PEARLConfig, config), seed=seed)
    try:
        method.train(iterations)
        rl_end, rl_transitions, encoder_transitions = selection
        return method.offline_episodes(rl_transitions, encoder_transitions, rl_end)
    finally:
        method.close()
