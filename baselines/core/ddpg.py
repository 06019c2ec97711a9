"""Goal-conditioned DDPG (Lillicrap et al. 2016): the learner of TDM and its Ch. 4.1 baselines (App. D.1.1.2).

One :meth:`DDPG.update` on a batch (s, g, a, r, s′, terminal):

    y  = reward_scale · r + γ (1 − terminal) Q̄(s′, g, μ̄(s′, g))
    critic loss  mean (Q(s, g, a) − y)²
    actor loss   −mean Q(s, g, μ(s, g)) + action_l2 · mean (μ(s, g) / half range)²   (gradient to the actor only;
                 the penalty is OpenAI baselines HER's, which keeps a sparse-reward actor off its bounds)
    then one Adam step each, and μ̄ ← (1 − τ) μ̄ + τ μ, Q̄ ← (1 − τ) Q̄ + τ Q (every update).

Both losses use the parameters from before the update (as rlkit's DDPG trainer does), so one finite check guards
both steps and a failing update raises ``FloatingPointError`` leaving the learner unchanged.

``normalise_inputs`` (off by default) is OpenAI baselines HER's input normalisation (``normaliser.py``): every
network, the targets included, sees s, s′ and g normalised by running statistics of observations and goals, in
updates and in :meth:`DDPG.act`. The statistics change only through :meth:`DDPG.update_input_statistics`, which the
training loop calls after storing each episode (baselines' ``store_episode``), never in :meth:`DDPG.update`.

Exploration noise is an object the learner is given (``core/exploration.py``: Gaussian or Ornstein-Uhlenbeck);
``act(..., explore=True, generator=...)`` adds it to μ, ``explore=False`` is μ itself.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass
from typing import Any

import numpy as np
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
)
from .normaliser import RunningNormaliser


@dataclass
class DDPGConfig:
    # App. D.1.1.2: 2 hidden layers [300, 300], ReLU; tanh policy output, no critic output activation.
    hidden_sizes: tuple[int, ...] = (300, 300)
    # App. D.1.1.2: each of the two learning rates was chosen from {1e-4, 1e-3}, the choice is [NS]; these are
    # Lillicrap et al.'s DDPG values, one from each end of that grid.
    actor_lr: float = 1e-4
    critic_lr: float = 1e-3
    # [NS] for the DDPG baseline (TDM itself does not discount); 0.99 as in every other thesis table.
    gamma: float = 0.99
    # App. D.1.1.2: Polyak coefficient 0.999 for DDPG and TDM, i.e. τ = 0.001 (0.95 for HER and DDPG-Sparse).
    tau: float = 0.001
    # App. D.1.1.2: batch size 128 (what the training loop samples; update accepts any size).
    batch_size: int = 128
    # [NS] App. D.1.1.4 tunes it per env over {0.01, 1, 100, 10000}; methods set their own.
    reward_scale: float = 1.0
    # OpenAI baselines HER's action_l2 (1.0 there, thesis Fig C.4); 0 is plain DDPG (TDM's).
    action_l2: float = 0.0
    # OpenAI baselines HER's running normalisation of observations and goals (thesis Fig C.4's code); off is plain
    # DDPG on raw inputs (TDM's).
    normalise_inputs: bool = False

    def __post_init__(self) -> None:
        check_learner_config(self, positive=("actor_lr", "critic_lr"))


class DDPG(ActorCriticLearner):
    """DDPG on goal-conditioned inputs; actions lie in [action_low, action_high]. Deterministic updates: the only
    randomness is the exploration noise of :meth:`act`."""

    actor_class = DeterministicActor
    num_q = 1
    actor: DeterministicActor
    config: DDPGConfig

    def set_up(self, generator: torch.Generator) -> None:
        """The actor's target, an optimiser each and, with ``normalise_inputs``, the input normalisers (DDPG draws
        nothing more: its updates are deterministic)."""
        self.actor_target = copy.deepcopy(self.actor).requires_grad_(False)
        self.actor_optimizer = adam(self.actor.parameters(), self.config.actor_lr)
        self.critic_optimizer = adam(self.critic.parameters(), self.config.critic_lr)
        # One normaliser per input, shared by the networks and their targets (as baselines' o_stats and g_stats).
        self.observation_normaliser: RunningNormaliser | None = None
        self.goal_normaliser: RunningNormaliser | None = None
        if self.config.normalise_inputs:
            self.observation_normaliser = RunningNormaliser(self.observation_dim, device=self.device)
            self.goal_normaliser = RunningNormaliser(self.goal_dim, device=self.device)

    def update(self, batch: Transitions) -> dict[str, float]:
        """One critic step, one actor step and the target updates; returns diagnostics."""
        check_batch(batch, self.observation_dim, self.goal_dim, self.action_dim)
        config = self.config
        observation, next_observation, goal = batch.observation, batch.next_observation, batch.desired_goal
        if self.observation_normaliser is not None:
            assert self.goal_normaliser is not None  # the two normalisers exist together (normalise_inputs)
            observation = self.observation_normaliser(observation)
            next_observation = self.observation_normaliser(next_observation)
            goal = self.goal_normaliser(goal)

        with torch.no_grad():
            next_action = self.actor_target(next_observation, goal)
            next_q = self.critic_target.q1(next_observation, goal, next_action)
            target = config.reward_scale * batch.reward + config.gamma * (1.0 - batch.terminal) * next_q

        q = self.critic.q1(observation, goal, batch.action)
        critic_loss = (q - target).square().mean()

        action = self.actor(observation, goal)
        actor_loss = -self.critic.q1(observation, goal, action).mean()
        if config.action_l2:
            actor_loss = actor_loss + config.action_l2 * (action / self.actor.half_range).square().mean()

        # One device sync for the check and the diagnostics together.
        values = torch.stack([critic_loss, actor_loss, q.mean()]).tolist()
        diagnostics: dict[str, float] = dict(zip(("critic_loss", "actor_loss", "q_mean"), values))
        raise_if_not_finite("DDPG", {"critic_loss": values[0], "actor_loss": values[1]}, batch)
        self.apply_losses(critic_loss, actor_loss)
        return diagnostics

    def apply_losses(self, critic_loss: torch.Tensor, actor_loss: torch.Tensor) -> None:
        """One Adam step each (both gradients from the parameters before the update), then the targets' Polyak
        averaging; TDM's update ends with it too."""
        self.critic_optimizer.zero_grad(set_to_none=True)
        critic_loss.backward(inputs=self._critic_parameters)
        self.actor_optimizer.zero_grad(set_to_none=True)
        actor_loss.backward(inputs=self._actor_parameters)
        self.critic_optimizer.step()
        self.actor_optimizer.step()

        soft_update(self.actor_target, self.actor, self.config.tau)
        soft_update(self.critic_target, self.critic, self.config.tau)
        self.num_updates += 1

    @torch.no_grad()
    def act(
        self, observation: Inputs, goal: Inputs, *, explore: bool, generator: torch.Generator | None = None
    ) -> torch.Tensor:
        """μ(s, g) on the learner's device (the evaluation action), plus the ``exploration`` noise (drawn with
        ``generator``; none: μ itself) when ``explore``. Inputs are raw (normalised here when ``normalise_inputs`` is on)."""
        if self.observation_normaliser is not None:
            assert self.goal_normaliser is not None  # the two normalisers exist together (normalise_inputs)
            observation, goal = self.observation_normaliser(observation), self.goal_normaliser(goal)
        action = self.actor.act(observation, goal)
        return self.with_exploration(action, self.actor, generator) if explore else action

    @property
    def normalises_inputs(self) -> bool:
        """Whether the loop must call :meth:`update_input_statistics` after storing each episode."""
        return self.config.normalise_inputs

    def update_input_statistics(self, observations: np.ndarray, goals: np.ndarray) -> None:
        """Add raw observations (..., observation_dim) and goals (..., goal_dim) to the normalisers' statistics
        (baselines HER: the observations and relabelled goals of a sample of the episode just stored)."""
        if self.observation_normaliser is None:
            raise ValueError(
                "this DDPG does not normalise its inputs (normalise_inputs is off): no statistics to update"
            )
        assert self.goal_normaliser is not None  # the two normalisers exist together (normalise_inputs)
        self.observation_normaliser.update(observations)
        self.goal_normaliser.update(goals)

    def _parts(self) -> dict[str, Any]:
        """Everything the state holds, by name: what :func:`snapshot` copies and :func:`restore` loads."""
        return {
            "actor": self.actor,
            "actor_target": self.actor_target,
            "critic": self.critic,
            "critic_target": self.critic_target,
            "actor_optimizer": self.actor_optimizer,
            "critic_optimizer": self.critic_optimizer,
            "observation_normaliser": self.observation_normaliser,
            "goal_normaliser": self.goal_normaliser,
            "num_updates": self.num_updates,
        }
