"""SMAC, semi-supervised meta actor-critic (Pong et al., 2022; thesis §5.2, Alg. 7, Eqs. 5.7-5.9, Tables E.4, E.5):
its offline phase, on a task family's offline dataset (``benchmark/offline_data.py``).

Each gradient step, for ``meta_batch`` train tasks i drawn uniformly, h_i ``context_size`` transitions of task i and
a separate RL batch of ``batch_size`` (s, a, r, s′) of task i (App. E.2.2.2):
    z_i ~ q_φ(z | h_i)                                                  (``core/context.py``, reparameterised)
    reward  Σ_{(s,a,r,s′) ∈ h_i} ‖r − r̂_ψ(s, a, s′, z_i)‖² + KL(q_φ(z | h_i) ‖ N(0, I))     (Eq. 5.9: trains φ, ψ)
    critic  Σ_j mean (Q_j(s, a, z̄) − y)²,  y = c·r + γ (min_j Q̄_j(s′, a′, z̄) − α log π(a′|s′, z̄)), a′ ~ π(·|s′, z̄)
            (Eq. 5.7 with twin critics; z̄ = z detached: "the critic loss is not backpropagated into the encoder")
    actor   −mean log π(a | s, z̄) · min(exp((Q(s, a, z̄) − V(s, z̄)) / λ), w_max),  V(s, z̄) = Q(s, ã, z̄), ã ~ π
            (Eq. 5.8, AWAC; λ Table E.5's "AWR β"; V at s, where the thesis's V(s′, z) is read as a typo)
    then one Adam step on each loss's own networks, and Q̄ ← (1 − τ) Q̄ + τ Q.
Table E.4: [300, 300, 300] policy and critics, [200, 200, 200] encoder, [64, 64] decoder, d_z = 5, lr 3e-4, τ 0.005,
γ 0.99, meta batch 4, encoder batch 64, RL batch 256. Evaluation adapts by PEARL's posterior sampling
(``ContextAgent``). One budget unit is one gradient step. The self-supervised online phase (Eq. 5.10) is not built.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass
from typing import ClassVar

import torch

from .core.context import ContextEncoder, RewardDecoder, kl_to_prior, sample_latent, transition_features
from .core.networks import TanhGaussianActor, TwinQ, adam, soft_update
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

    def __post_init__(self) -> None:
        super().__post_init__()
        if not (self.awr_temperature > 0 and self.max_weight > 0 and 0 <= self.tau <= 1):
            raise ValueError("need awr_temperature and max_weight positive and tau in [0, 1]")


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

    def _step(self) -> tuple[float, ...]:
        config = self.config
        tasks = self.rng.integers(len(self.data.tasks), size=config.meta_batch)
        context_parts = self.sample(config.context_size, tasks)
        states, actions, rewards, next_states = self.sample(config.batch_size, tasks)

        # Eq. 5.9: the encoder and the reward decoder, on the context's own transitions.
        mean, variance = self.encoder.posterior(transition_features(*context_parts))
        latent = sample_latent(mean, variance, self.generator)
        context_states, context_actions, context_rewards, context_next = context_parts
        expanded = latent[:, None].expand(-1, config.context_size, -1)
        predicted = self.decoder(context_states, context_actions, context_next, expanded)
        reward_loss = (predicted - context_rewards).square().sum(dim=1).mean()
        kl = kl_to_prior(mean, variance).mean()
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

        # Eq. 5.8 (AWAC): the dataset's actions, weighted by their advantage under the current critics.
        with torch.no_grad():
            policy_actions, _ = self.actor.sample(states, z, self.generator)
            value = self.critic(states, z, policy_actions).min(dim=0).values
            advantage = self.critic(states, z, actions).min(dim=0).values - value
            weights = (advantage / config.awr_temperature).exp().clamp(max=config.max_weight)
        actor_loss = -(self.actor.log_prob(states, z, actions) * weights).mean()
        self.actor_optimizer.zero_grad(set_to_none=True)
        actor_loss.backward()
        self.actor_optimizer.step()

        soft_update(self.critic_target, self.critic, config.tau)
        self.steps += 1
        losses = (reward_loss, kl, critic_loss, actor_loss, weights.mean())
        return tuple(float(value.detach()) for value in losses)
