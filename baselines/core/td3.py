"""Goal-conditioned TD3 (Fujimoto et al. 2018): the learner of RIG (Table C.1) and LEAP's baselines (Table D.1).

One :meth:`TD3.update` on a batch (s, g, a, r, s′, terminal):

    ε  = clip(target_noise · N(0, I), ±target_noise_clip) · half_range   (target policy smoothing; noise is in
                                                                         units of the half action range)
    a′ = clip(μ̄(s′, g) + ε, action bounds)
    y  = reward_scale · r + γ (1 − terminal) min_i Q̄_i(s′, g, a′)
    critic loss  Σ_i mean (Q_i(s, g, a) − y)²
    and every ``policy_delay``-th update (counting from the first):
    actor loss   −mean Q_1(s, g, μ(s, g))                    (gradient to the actor only)
    then μ̄ ← (1 − τ) μ̄ + τ μ and Q̄ ← (1 − τ) Q̄ + τ Q.

Table C.1's "Target Update Period: 2 time steps" is read as TD3's delay d = 2 for both the actor and the targets.
Both losses use the parameters from before the update (rlkit's TD3 computes the actor loss after the critic step;
the difference is one critic step), so one finite check guards both steps and a failing update raises
``FloatingPointError`` leaving the learner unchanged.

Exploration noise is an object the learner is given (``core/exploration.py``: Gaussian, or RIG's
Ornstein-Uhlenbeck); ``act(..., explore=True, generator=...)`` adds it to μ, ``explore=False`` is μ itself.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass
from typing import Any

import torch

from .networks import (
    ActorCriticLearner,
    DeterministicActor,
    Inputs,
    Transitions,
    adam,
    check_batch,
    check_learner_config,
    raise_if_not_finite,
    soft_update,
    standard_normal,
    update_generator,
)


@dataclass
class TD3Config:
    # Table D.1: Q network and policy hidden sizes [400, 300], ReLU (RIG's sizes are [NS]).
    hidden_sizes: tuple[int, ...] = (400, 300)
    # Table C.1: actor and critic learning rates 1e-3, Adam (Table D.1: 0.001 for all networks).
    actor_lr: float = 1e-3
    critic_lr: float = 1e-3
    # Table C.1: discount factor 0.99.
    gamma: float = 0.99
    # Table C.1: target update rate τ = 1e-2 (Table D.1 and the released RIG code use 0.005).
    tau: float = 0.01
    # Table C.1: target update period 2; the actor is updated at the same period (TD3's delay d).
    policy_delay: int = 2
    # Table C.1: target policy noise 0.2, clipped at 0.5 (units of the half action range).
    target_noise: float = 0.2
    target_noise_clip: float = 0.5
    # Tables C.1 and D.1: batch size 128 (what the training loop samples; update accepts any size).
    batch_size: int = 128
    # [NS] Table C.1 prints 10^-4 for RIG, but the released RIG code (rlkit) uses 1; methods set
    # their own.
    reward_scale: float = 1.0

    def __post_init__(self) -> None:
        check_learner_config(self, positive=("actor_lr", "critic_lr"))
        if self.policy_delay < 1:
            raise ValueError(f"policy_delay must be a positive integer, got {self.policy_delay}")
        if self.target_noise < 0 or self.target_noise_clip < 0:
            raise ValueError(
                f"target_noise and target_noise_clip must be >= 0, got {self.target_noise}, {self.target_noise_clip}"
            )


class TD3(ActorCriticLearner):
    """TD3 on goal-conditioned inputs; actions lie in [action_low, action_high]."""

    normalises_inputs = False  # no input statistics for the loop to update (DDPG's ``normalise_inputs``)
    actor_class = DeterministicActor
    actor: DeterministicActor
    config: TD3Config

    def set_up(self, generator: torch.Generator) -> None:
        """The actor's target, an optimiser each and target policy smoothing's noise stream."""
        self.actor_target = copy.deepcopy(self.actor).requires_grad_(False)
        self.actor_optimizer = adam(self.actor.parameters(), self.config.actor_lr)
        self.critic_optimizer = adam(self.critic.parameters(), self.config.critic_lr)
        self.generator = update_generator(generator, self.device)

    def update(self, batch: Transitions) -> dict[str, float]:
        """One critic step (and, every ``policy_delay`` updates, an actor step and the target updates).

        Returns ``critic_loss`` and ``q_mean``, plus ``actor_loss`` on the updates that step the actor.
        """
        check_batch(batch, self.observation_dim, self.goal_dim, self.action_dim)
        config = self.config
        update_actor = self.num_updates % config.policy_delay == 0

        with torch.no_grad():
            noise = standard_normal((batch.action.shape[0], self.action_dim), self.generator, self.device)
            smoothing = (config.target_noise * noise).clamp(-config.target_noise_clip, config.target_noise_clip)
            next_action = self.actor_target(batch.next_observation, batch.desired_goal)
            next_action = self.actor.clamp(next_action + smoothing * self.actor.half_range)
            next_q = self.critic_target(batch.next_observation, batch.desired_goal, next_action).min(dim=0).values
            target = config.reward_scale * batch.reward + config.gamma * (1.0 - batch.terminal) * next_q

        q = self.critic(batch.observation, batch.desired_goal, batch.action)
        critic_loss = (q - target).square().mean(dim=1).sum()
        losses = [critic_loss, q.mean()]
        actor_loss = None
        if update_actor:
            action = self.actor(batch.observation, batch.desired_goal)
            actor_loss = -self.critic.q1(batch.observation, batch.desired_goal, action).mean()
            losses.append(actor_loss)

        # One device sync for the check and the diagnostics together.
        diagnostics: dict[str, float] = dict(zip(("critic_loss", "q_mean", "actor_loss"), torch.stack(losses).tolist()))
        raise_if_not_finite("TD3", {name: value for name, value in diagnostics.items() if name != "q_mean"}, batch)

        self.apply_losses(critic_loss, actor_loss)
        return diagnostics

    def apply_losses(self, critic_loss: torch.Tensor, actor_loss: torch.Tensor | None) -> None:
        """One Adam step on the critics and, given an ``actor_loss`` (the updates that step the actor), one on the
        actor and the targets' Polyak averaging; both gradients from the parameters before the update. TDM's TD3
        update (``baselines/tdm.py``) ends with it too."""
        self.critic_optimizer.zero_grad(set_to_none=True)
        critic_loss.backward(inputs=self._critic_parameters)
        if actor_loss is not None:
            self.actor_optimizer.zero_grad(set_to_none=True)
            actor_loss.backward(inputs=self._actor_parameters)
        self.critic_optimizer.step()
        if actor_loss is not None:
            self.actor_optimizer.step()
            soft_update(self.actor_target, self.actor, self.config.tau)
            soft_update(self.critic_target, self.critic, self.config.tau)
        self.num_updates += 1

    @torch.no_grad()
    def act(
        self, observation: Inputs, goal: Inputs, *, explore: bool, generator: torch.Generator | None = None
    ) -> torch.Tensor:
        """μ(s, g) on the learner's device (the evaluation action), plus the ``exploration`` noise (drawn with
        ``generator``; none: μ itself) when ``explore``."""
        action = self.actor.act(observation, goal)
        return self.with_exploration(action, self.actor, generator) if explore else action

    def _parts(self) -> dict[str, Any]:
        """Everything the state holds, by name: what :func:`snapshot` copies and :func:`restore` loads."""
        return {
            "actor": self.actor,
            "actor_target": self.actor_target,
            "critic": self.critic,
            "critic_target": self.critic_target,
            "actor_optimizer": self.actor_optimizer,
            "critic_optimizer": self.critic_optimizer,
            "generator": self.generator,
            "num_updates": self.num_updates,
        }
