"""SMAC, semi-supervised meta actor-critic (Pong et al., 2022; thesis §5.2, Alg. 7, Eqs. 5.7-5.10, Tables E.4, E.5):
an offline phase on a task family's offline dataset (``benchmark/offline_data.py``), then a self-supervised online one.

Each gradient step, for ``meta_batch`` train tasks i drawn uniformly, h_i ``context_size`` transitions of task i and
a separate RL batch of ``batch_size`` (s, a, r, s′) of task i (App. E.2.2.2):
    z_i ~ q_φ(z | h_i)                                                  (``core/context.py``, reparameterised)
    reward  Σ_{(s,a,r,s′) ∈ h_i} ‖r − r̂_ψ(s, a, s′, z_i)‖² + KL(q_φ(z | h_i) ‖ N(0, I))     (Eq. 5.9: trains φ, ψ)
    critic  Σ_j mean (Q_j(s, a, z̄) − y)²,  y = c·r + γ (min_j Q̄_j(s′, a′, z̄) − α log π(a′|s′, z̄)), a′ ~ π(·|s′, z̄)
            (Eq. 5.7 with twin critics; z̄ = z detached: "the critic loss is not backpropagated into the encoder")
    actor   −mean log π(a | s, z̄) · min(exp((Q(s, a, z̄) − V(s, z̄)) / λ), w_max),  V(s, z̄) = Q(s, ã, z̄), ã ~ π
            (Eq. 5.8, AWAC; λ Table E.5's "AWR β"; V at s, where the thesis's V(s′, z) is read as a typo)
    then one Adam step on each loss's own networks, and Q̄ ← (1 − τ) Q̄ + τ Q.
After ``offline_steps`` (Alg. 7: 50,000) the online phase (Eq. 5.10, lines 7-13): every ``updates_per_transition`` ×
H steps one episode on z ~ N(0, I) for a train task i drawn uniformly, its rewards labelled r̂_ψ(s, a, s′, z),
z ~ q_φ(z | h), h from task i's data (its dataset's alone with ``online_context = "offline"``, Cheetah's frozen
encoder buffer), added to task i's data; φ and ψ frozen; the actor's loss adds λ_pearl · mean (log π(ã | s, z̄) −
min_j Q_j(s, ã, z̄)). ``online_rewards = "ground_truth"`` labels with the task's rewards instead (the Online Oracle);
``actor = "pearl"`` uses that loss alone in both phases (the actor ablation; with the critic's α = 1, the SAC one).
Table E.4: [300, 300, 300] policy and critics, [200, 200, 200] encoder, [64, 64] decoder, d_z = 5, lr 3e-4, τ 0.005,
γ 0.99, meta batch 4, encoder batch 64, RL batch 256, 4 updates per transition. Evaluation adapts by PEARL's
posterior sampling (``ContextAgent``). One budget unit is one gradient step, in either phase.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass
from typing import Any, ClassVar, Literal, cast

import gymnasium as gym
import numpy as np
import torch

from ..benchmark.interfaces import added_later
from ..benchmark.offline_data import run_episode
from ..envs.meta_tasks import TaskFamily
from .core.context import ContextEncoder, RewardDecoder, kl_to_prior, sample_latent, transition_features
from .core.networks import TanhGaussianActor, TwinQ, adam, soft_update, standard_normal
from .core.offline_meta import OfflineMetaConfig, OfflineMetaMethod


@dataclass
class SMACConfig(OfflineMetaConfig):
    decoder_hidden_sizes: tuple[int, ...] = (64, 64)  # Table E.4
    hidden_sizes: tuple[int, ...] = (300, 300, 300)  # Table E.4: policy and Q-networks
    gamma: float = 0.99  # Table E.4
    tau: float = 0.005  # Table E.4
    reward_scale: float = 5.0  # Table E.5: Cheetah and Ant (Sawyer 1)
    awr_temperature: float = 100.0  # Table E.5's "AWR β", read as AWAC's λ dividing the advantage (Cheetah, Ant)
    max_weight: float = 20.0  # [NS]: AWAC's weights clipped, as the authors' AWAC code does
    alpha: float = 0.0  # [NS]: the critic's entropy bonus in its target (AWAC's is 0)
    offline_steps: int | None = added_later(None)  # Alg. 7: 50,000; None: the whole budget offline
    updates_per_transition: int = added_later(4)  # Table E.4: gradient steps per online transition
    lambda_pearl: float = added_later(1.0)  # Table E.5: Cheetah, Ant (Sawyer 0)
    online_context: Literal["offline", "all"] = added_later("offline")  # App. E.2.2: Cheetah "offline", Ant "all"
    online_rewards: Literal["decoder", "ground_truth"] = added_later("decoder")  # ground truth: the Online Oracle
    actor: Literal["awac", "pearl"] = added_later("awac")  # "pearl": the actor ablation

    def __post_init__(self) -> None:
        super().__post_init__()
        if not (self.awr_temperature > 0 and self.max_weight > 0 and 0 <= self.tau <= 1):
            raise ValueError("need awr_temperature and max_weight positive and tau in [0, 1]")
        if self.offline_steps is not None and (isinstance(self.offline_steps, bool) or self.offline_steps < 0):
            raise ValueError(f"offline_steps must be None or a non-negative integer, got {self.offline_steps!r}")
        if self.updates_per_transition < 1 or self.lambda_pearl < 0:
            raise ValueError("need updates_per_transition >= 1 and lambda_pearl >= 0")
        for name, valid in (("online_context", ("offline", "all")), ("online_rewards", ("decoder", "ground_truth")),
                            ("actor", ("awac", "pearl"))):  # fmt: skip
            if getattr(self, name) not in valid:
                raise ValueError(f"{name} must be one of {list(valid)}, got {getattr(self, name)!r}")


class SMAC(OfflineMetaMethod):
    name = "smac"
    config_class = SMACConfig
    checkpoint_attributes: ClassVar[tuple[str, ...]] = (
        "decoder",
        "critic",
        "critic_target",
        "model_optimizer",
        "critic_optimizer",
        "actor_optimizer",
        "data",
        "online_env_steps",
    )
    diagnostics = ("reward_loss", "kl", "critic_loss", "actor_loss", "mean_weight")
    config: SMACConfig

    def __init__(self, task_id: str, config: SMACConfig, *, seed: int, device: str = "cpu") -> None:
        super().__init__(task_id, config, seed=seed, device=device)
        data, latent, space = self.data, config.latent_dim, self.action_space
        build = {"generator": self.generator, "device": device}
        self.encoder = ContextEncoder(data.transition_dim, latent, config.encoder_hidden_sizes, **build)
        decoder_input = 2 * data.state_dim + data.action_dim + latent
        self.decoder = RewardDecoder(decoder_input, config.decoder_hidden_sizes, **build)
        self.actor = TanhGaussianActor(data.state_dim, latent, space.low, space.high, config.hidden_sizes, **build)
        self.critic = TwinQ(data.state_dim, latent, data.action_dim, config.hidden_sizes, **build)
        self.critic_target = copy.deepcopy(self.critic).requires_grad_(False)
        self.model_optimizer = adam([*self.encoder.parameters(), *self.decoder.parameters()], config.lr)
        self.critic_optimizer = adam(self.critic.parameters(), config.lr)
        self.actor_optimizer = adam(self.actor.parameters(), config.lr)
        self.online_env_steps = 0
        self._env: gym.Env | None = None  # made when the online phase starts; every episode starts from a seeded reset

    @property
    def online(self) -> bool:
        return self.config.offline_steps is not None and self.steps >= self.config.offline_steps

    def train(self, units: int) -> dict[str, float]:
        return {**super().train(units), "online_env_steps": float(self.online_env_steps)}

    def _step(self) -> tuple[float, ...]:
        config, online = self.config, self.online
        if online:
            assert config.offline_steps is not None
            env = self._online_env()
            period = cast(Any, env.unwrapped).max_episode_steps * config.updates_per_transition
            if (self.steps - config.offline_steps) % period == 0:
                self._collect(env)
        tasks = self.rng.integers(len(self.data.tasks), size=config.meta_batch)
        context_parts = self.sample(config.context_size, tasks, offline_only=config.online_context == "offline")
        states, actions, rewards, next_states = self.sample(config.batch_size, tasks)

        # Eq. 5.9: the encoder and the reward decoder, on the context's own transitions (frozen online).
        with torch.set_grad_enabled(not online):
            mean, variance = self.encoder.posterior(transition_features(*context_parts))
            latent = sample_latent(mean, variance, self.generator)
            context_states, context_actions, context_rewards, context_next = context_parts
            expanded = latent[:, None].expand(-1, config.context_size, -1)
            predicted = self.decoder(context_states, context_actions, context_next, expanded)
            reward_loss = (predicted - context_rewards).square().sum(dim=1).mean()
            kl = kl_to_prior(mean, variance).mean()
        if not online:
            self.model_optimizer.zero_grad(set_to_none=True)
            (reward_loss + kl).backward()
            self.model_optimizer.step()

        z = latent.detach()[:, None].expand(-1, config.batch_size, -1)  # no actor or critic gradient into φ
        # Eq. 5.7: the twin critics toward the target networks' soft value at s′.
        with torch.no_grad():
            next_actions, next_log_prob = self.actor.sample(next_states, z, self.generator)
            next_q = self.critic_target(next_states, z, next_actions).min(dim=0).values
            target = config.reward_scale * rewards + config.gamma * (next_q - config.alpha * next_log_prob)
        critic_loss = (self.critic(states, z, actions) - target).square().mean(dim=(1, 2)).sum()
        self.critic_optimizer.zero_grad(set_to_none=True)
        critic_loss.backward()
        self.critic_optimizer.step()

        # Eq. 5.8 (AWAC): the dataset's actions, weighted by their advantage under the current critics; online (Eq.
        # 5.10) or for the actor ablation, PEARL's reparameterised loss on the policy's own actions.
        reparameterised = online or config.actor == "pearl"
        with torch.set_grad_enabled(reparameterised):
            policy_actions, log_prob = self.actor.sample(states, z, self.generator)
        with torch.no_grad():
            value = self.critic(states, z, policy_actions).min(dim=0).values
            advantage = self.critic(states, z, actions).min(dim=0).values - value
            weights = (advantage / config.awr_temperature).exp().clamp(max=config.max_weight)
        actor_loss = torch.zeros((), device=states.device)
        if config.actor == "awac":
            actor_loss = -(self.actor.log_prob(states, z, actions) * weights).mean()
        if reparameterised:  # PEARL's KL(π ‖ exp(Q) / Z) up to a constant: entropy weight 1, as PEARL's
            pearl_loss = (log_prob - self.critic(states, z, policy_actions).min(dim=0).values).mean()
            actor_loss = actor_loss + (1.0 if config.actor == "pearl" else config.lambda_pearl) * pearl_loss
        self.actor_optimizer.zero_grad(set_to_none=True)
        actor_loss.backward()
        self.actor_optimizer.step()

        soft_update(self.critic_target, self.critic, config.tau)
        self.steps += 1
        losses = (reward_loss, kl, critic_loss, actor_loss, weights.mean())
        return tuple(float(value.detach()) for value in losses)

    def _online_env(self) -> gym.Env:
        if self._env is None:
            self._env = gym.make(self.task_id)
        return self._env

    @torch.no_grad()
    def _collect(self, env: gym.Env) -> None:
        """One online episode (Eq. 5.10): a train task drawn uniformly, the policy sampled on z ~ N(0, I), its rewards
        labelled by the decoder on z ~ q_φ(z | h) of the task's data (or the task's own), into the task's data."""
        task = int(self.rng.integers(len(self.data.tasks)))
        family: TaskFamily = cast(Any, env.unwrapped).family
        parameter = family.tasks("train")[self.data.task_ids[task]]
        prior = standard_normal((1, self.config.latent_dim), self.generator, torch.device(self.device))

        def explore(observation: dict[str, np.ndarray]) -> np.ndarray:
            state = torch.as_tensor(observation["observation"], dtype=torch.float32, device=self.device)[None]
            return self.actor.sample(state, prior, self.generator)[0][0].cpu().numpy()

        episode = run_episode(env, parameter, int(self.rng.integers(2**31)), explore)
        states = torch.as_tensor(np.asarray(episode.observations["observation"], np.float32), device=self.device)
        actions = torch.as_tensor(np.asarray(episode.actions, np.float32), device=self.device)
        if self.config.online_rewards == "ground_truth":
            rewards = torch.as_tensor(np.asarray(episode.rewards, np.float32))
        else:
            offline_only = self.config.online_context == "offline"
            context = transition_features(*self.sample(self.config.context_size, np.array([task]),
                                                       offline_only=offline_only))  # fmt: skip
            latent = sample_latent(*self.encoder.posterior(context), self.generator)
            rewards = self.decoder(states[:-1], actions, states[1:], latent.expand(len(actions), -1))
        transitions = (states[:-1], actions, rewards, states[1:])
        self.data.append(task, [part.cpu().numpy() for part in transitions])
        self.online_env_steps += len(actions)

    def load_state_dict(self, state: dict[str, Any]) -> None:
        # a checkpoint from before the online phase existed holds neither: nothing appended, no online steps
        super().load_state_dict({"data": self.data.state_dict(), "online_env_steps": 0, **state})

    def close(self) -> None:
        if self._env is not None:
            self._env.close()
