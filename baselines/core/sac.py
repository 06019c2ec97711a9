"""Goal-conditioned soft actor-critic (SAC) with twin critics and automatic entropy tuning (thesis App. B.4.3).

One :meth:`SAC.update` on a batch (s, g, a, r, s′, terminal), with α = exp(log α) held fixed inside the update:

    a′ ~ π(·|s′, g)                                            (fresh sample, no gradient)
    y  = reward_scale · r + γ (1 − terminal) [ min_i Q̄_i(s′, g, a′) − α log π(a′|s′, g) ]
    critic loss  Σ_i mean (Q_i(s, g, a) − y)²                  (both critics, one optimiser)
    ã ~ π(·|s, g)                                              (reparameterised)
    actor loss   mean [ α log π(ã|s, g) − min_i Q_i(s, g, ã) ]  (gradient to the actor only)
    alpha loss   −mean [ α (log π(ã|s, g) + H_target) ],  H_target = −dim(A)   (App. B.4.3)
    then one Adam step on all three (one optimiser, a learning rate per group), and Q̄ ← (1 − τ) Q̄ + τ Q
    (every update).

Every loss is computed from the parameters before the update (as rlkit's SAC trainer does), so one finite check
guards all three steps and a failing update raises ``FloatingPointError`` leaving the learner unchanged. The actor
loss is backpropagated to the actor's parameters only, so no critic weight gradient is computed for it.

Randomness: the update's action samples come from the learner's own generator (seeded from the construction
generator and kept in :meth:`state_dict`); :meth:`act` takes the caller's generator.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import torch

from .networks import (
    ActorCriticLearner,
    Inputs,
    TanhGaussianActor,
    Transitions,
    adam,
    check_batch,
    check_learner_config,
    raise_if_not_finite,
    soft_update,
    update_generator,
)


@dataclass
class SACConfig:
    # Tables B.2 (Ant, Sawyer), C.5 and E.3: policy and Q-function hidden sizes [400, 300] (B.2 gives [64, 64]
    # for Box 2D and Fetch Push); ReLU hidden activations (Tables B.3, C.5, E.3).
    hidden_sizes: tuple[int, ...] = (400, 300)
    # [NS] in the thesis; 1e-3 is the released code's value for policy, Q and α (rlkit's SAC launchers).
    actor_lr: float = 1e-3
    critic_lr: float = 1e-3
    alpha_lr: float = 1e-3
    # Tables B.3 and E.3: discount factor 0.99.
    gamma: float = 0.99
    # Tables B.3 and E.3: target network update speed τ = 0.001 (every update).
    tau: float = 0.001
    # Table B.3: batch size 256 (what the training loop samples; update accepts any size).
    batch_size: int = 256
    # App. B.4.3: α is tuned automatically towards the target entropy −dim(A).
    automatic_entropy_tuning: bool = True
    # [NS] None means −dim(A) (App. B.4.3); set a number to override.
    target_entropy: float | None = None
    # [NS] rlkit starts from log α = 0; with automatic tuning off α stays at this value.
    initial_alpha: float = 1.0
    # [NS] 1 is the released code's default; Table C.5 uses 10 for the Skew-Fit ant (methods set their own).
    reward_scale: float = 1.0

    def __post_init__(self) -> None:
        check_learner_config(self, positive=("actor_lr", "critic_lr", "alpha_lr", "initial_alpha"))


class SAC(ActorCriticLearner):
    """SAC on goal-conditioned inputs; actions lie in [action_low, action_high]. It explores by sampling its policy
    (App. B.4.3); an ``exploration`` noise, if given, is added to the sample."""

    normalises_inputs = False  # no input statistics for the loop to update (DDPG's ``normalise_inputs``)
    actor_class = TanhGaussianActor
    actor: TanhGaussianActor
    config: SACConfig

    def set_up(self, generator: torch.Generator) -> None:
        """α (tuned towards ``target_entropy`` or fixed), one optimiser and the update's noise stream."""
        config = self.config
        self.target_entropy = -float(self.action_dim) if config.target_entropy is None else config.target_entropy
        initial_log_alpha = torch.tensor(np.log(config.initial_alpha), dtype=torch.float32, device=self.device)
        self.log_alpha = initial_log_alpha.requires_grad_(config.automatic_entropy_tuning)
        # One Adam over three parameter groups, each with its own learning rate: the same steps as three
        # optimisers, but one fused kernel call (measured about 7% of an update at 2x256, batch 256).
        groups = [
            {"params": list(self.critic.parameters()), "lr": config.critic_lr},
            {"params": list(self.actor.parameters()), "lr": config.actor_lr},
        ]
        if config.automatic_entropy_tuning:
            groups.append({"params": [self.log_alpha], "lr": config.alpha_lr})
        self.optimizer = adam(groups, config.critic_lr)
        self.generator = update_generator(generator, self.device)

    def update(self, batch: Transitions) -> dict[str, float]:
        """One gradient step on the critics, the actor and α, then the target update; returns diagnostics."""
        check_batch(batch, self.observation_dim, self.goal_dim, self.action_dim)
        config = self.config
        alpha = self.log_alpha.detach().exp()

        with torch.no_grad():
            target, target_diagnostics = self.td_target(batch, alpha)

        q = self.critic(batch.observation, batch.desired_goal, batch.action)
        critic_loss = (q - target).square().mean(dim=1).sum()

        action, log_prob = self.actor.sample(batch.observation, batch.desired_goal, self.generator)
        q_policy = self.critic(batch.observation, batch.desired_goal, action).min(dim=0).values
        actor_loss = (alpha * log_prob - q_policy).mean()

        # App. B.4.3 writes F_α = −α (log π + H_target); rlkit multiplies by log α instead. With α = exp(log α)
        # both push log α the same way, and Adam normalises the gradient's scale.
        alpha_loss = -(self.log_alpha.exp() * (log_prob.detach() + self.target_entropy)).mean()

        # One device sync for the check and the diagnostics together.
        names = ("critic_loss", "actor_loss", "alpha_loss", "alpha", "q_mean", "entropy", *target_diagnostics)
        values = torch.stack(
            [critic_loss, actor_loss, alpha_loss, alpha, q.mean(), -log_prob.mean(), *target_diagnostics.values()]
        ).tolist()
        diagnostics = dict(zip(names, values))
        raise_if_not_finite(
            "SAC", {name: diagnostics[name] for name in ("critic_loss", "actor_loss", "alpha_loss")}, batch
        )

        self.optimizer.zero_grad(set_to_none=True)
        critic_loss.backward(inputs=self._critic_parameters)
        # Only into the actor: autograd then skips the critics' weight gradients for this loss (0.60 instead of
        # 0.67 GFLOP per update at 2x256, batch 256).
        actor_loss.backward(inputs=self._actor_parameters)
        if self.config.automatic_entropy_tuning:
            alpha_loss.backward(inputs=[self.log_alpha])
        self.optimizer.step()

        soft_update(self.critic_target, self.critic, config.tau)
        self.num_updates += 1
        return diagnostics

    def td_target(self, batch: Transitions, alpha: torch.Tensor) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
        """The critics' regression target y (no gradient) and scalar diagnostics of it (none here; methods that
        derive their own reward and discount, such as ODAC, override this and report theirs)."""
        next_action, next_log_prob = self.actor.sample(batch.next_observation, batch.desired_goal, self.generator)
        next_q = self.critic_target(batch.next_observation, batch.desired_goal, next_action).min(dim=0).values
        next_value = next_q - alpha * next_log_prob
        target = self.config.reward_scale * batch.reward + self.config.gamma * (1.0 - batch.terminal) * next_value
        return target, {}

    @torch.no_grad()
    def act(
        self, observation: Inputs, goal: Inputs, *, explore: bool, generator: torch.Generator | None = None
    ) -> torch.Tensor:
        """Actions for (batches of) observations and goals, on the learner's device: the policy mean when not
        ``explore`` (evaluation), else a sample drawn with ``generator``, plus the ``exploration`` noise if any."""
        observation = torch.as_tensor(observation, dtype=torch.float32, device=self.device)
        goal = torch.as_tensor(goal, dtype=torch.float32, device=self.device)
        if not explore:
            return self.actor.mean_action(observation, goal)
        if generator is None:
            raise ValueError("a stochastic action needs a torch.Generator (pass generator=..., or explore=False)")
        action, _ = self.actor.sample(observation, goal, generator)
        return self.with_exploration(action, self.actor, generator)

    def _parts(self) -> dict[str, Any]:
        """Everything the state holds, by name: what :func:`snapshot` copies and :func:`restore` loads."""
        return {
            "actor": self.actor,
            "critic": self.critic,
            "critic_target": self.critic_target,
            "log_alpha": self.log_alpha,
            "optimizer": self.optimizer,
            "generator": self.generator,
            "num_updates": self.num_updates,
        }
