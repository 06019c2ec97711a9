"""Dyna: ODAC whose learned model also generates training transitions (thesis Table B.1).

The thesis compares ODAC, which uses its dynamics model only to compute rewards, with "a model-based baseline
that uses a 1-step look-ahead", following the training procedure of MBPO (Janner et al., 2019) with rollout
length k = 1, the same model architecture as ODAC, and 4 gradient updates per environment step for both.

What that means here, per gradient step on a replay batch (s, a, s′, g) with HER-relabelled goals:

1. the model takes one maximum-likelihood step on the real transitions (as ODAC's does);
2. for all but a ``real_ratio`` fraction of the rows, the action is replaced by a′ ~ π(·|s, g) and the next
   state by a sample from the model, (s̃′, g̃′) ~ p_ψ(· | s, a′): a k = 1 model rollout from a real state;
3. ODAC's update (derived reward from the same model, learned discount q̂0) runs on the mixed batch.

MBPO keeps its model rollouts in a second buffer that is refreshed every few hundred steps; generating them
afresh for every batch is the limit of a buffer refreshed every step (the rollouts always follow the current
policy) and needs no second buffer's size and retention, which the thesis does not give ([NS]).

The model (``TransitionModel``) is ODAC's: a factorised Laplace from one MLP on (s, a) (``model_hidden_sizes``,
ReLU, tanh-bounded log scale), but it predicts the next observation as well as the next achieved goal, since a
planning rollout needs the whole next state. Its goal part is what enters the reward, exactly as ODAC's
goal model does; on tasks whose observation is the achieved goal (Box 2D) both parts predict the same thing.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import torch

from .core.offpolicy import OffPolicyGoalMethod
from .core.replay import TensorBatch
from .odac import ODAC, ODACConfig, ODACLearner, OffsetModel, factorised_log_prob


@dataclass
class DynaConfig(ODACConfig):
    # Table B.1: 4 gradient updates per environment step for Dyna and for the ODAC it is compared with.
    updates_per_step: float = 4.0
    # [NS] in the thesis; MBPO's default: 5% of each batch is real data, the rest k = 1 model rollouts.
    real_ratio: float = 0.05

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.dynamics != "learned":
            raise ValueError(f"Dyna plans with its learned model: dynamics must be 'learned', got {self.dynamics!r}")
        if not 0.0 <= self.real_ratio <= 1.0:
            raise ValueError(f"real_ratio must be in [0, 1], got {self.real_ratio}")


class TransitionModel(OffsetModel):
    """p_ψ(s′, g′ | s, a): a factorised Laplace (or Gaussian, as ODAC's model on the task) over the next observation
    and the next achieved goal, each centred at the current one plus a learned offset."""

    predicts_observation = True

    def _location_and_log_scale(
        self, observation: torch.Tensor, action: torch.Tensor, achieved_goal: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Location and log scale over [next observation, next achieved goal], each (B, obs_dim + goal_dim)."""
        offset, log_scale = self.offset_and_log_scale(observation, action)
        return torch.cat([observation, achieved_goal], dim=-1) + offset, log_scale

    def log_prob(
        self, observation: torch.Tensor, action: torch.Tensor, achieved_goal: torch.Tensor, goal: torch.Tensor
    ) -> torch.Tensor:
        """log p_ψ(g | s, a): the goal marginal (the factorised model's goal dimensions), ODAC's reward term."""
        location, log_scale = self._location_and_log_scale(observation, action, achieved_goal)
        goal_part = slice(self.observation_dim, None)
        return factorised_log_prob(self.distribution, goal, location[:, goal_part], log_scale[:, goal_part])

    def mean_next(self, observation: torch.Tensor, action: torch.Tensor, achieved_goal: torch.Tensor) -> torch.Tensor:
        """The predicted next achieved goal (the model's location), as ODAC's reward probe needs."""
        return self._location_and_log_scale(observation, action, achieved_goal)[0][:, self.observation_dim :]

    def transition_log_prob(self, batch: TensorBatch) -> torch.Tensor:
        """log p_ψ(s′, g′ | s, a) of the batch's real next observation and achieved goal, shape (B,)."""
        location, log_scale = self._location_and_log_scale(batch.observation, batch.action, batch.achieved_goal)
        return factorised_log_prob(
            self.distribution,
            torch.cat([batch.next_observation, batch.next_achieved_goal], dim=-1),
            location,
            log_scale,
        )

    def sample(
        self, observation: torch.Tensor, action: torch.Tensor, achieved_goal: torch.Tensor, generator: torch.Generator
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """(s̃′, g̃′) ~ p_ψ(· | s, a): a Laplace by inverse CDF, location − b·sign(u)·log(1 − 2|u|), u ~ U(−½, ½);
        a Gaussian as location + σ·ε, ε ~ N(0, I)."""
        location, log_scale = self._location_and_log_scale(observation, action, achieved_goal)
        if self.distribution == "gaussian":
            noise = torch.randn(location.shape, generator=generator, device=location.device)
            next_state = location + log_scale.exp() * noise
            return next_state[:, : self.observation_dim], next_state[:, self.observation_dim :]
        uniform = torch.rand(location.shape, generator=generator, device=location.device) - 0.5
        # 1 − 2|u| > 0 except at u = −½ exactly, which rand's [0, 1) can produce: keep it off log(0).
        magnitude = torch.log1p(-2.0 * uniform.abs()).clamp(min=-50.0)
        next_state = location - log_scale.exp() * uniform.sign() * magnitude
        return next_state[:, : self.observation_dim], next_state[:, self.observation_dim :]


class DynaLearner(ODACLearner):
    """ODAC's learner with a whole-state model whose k = 1 rollouts fill most of each batch."""

    odac: DynaConfig
    model: TransitionModel  # what build_model gives; Dyna always learns it (DynaConfig checks dynamics)

    def build_model(self, observation_dim: int, goal_dim: int, generator: torch.Generator) -> TransitionModel:
        return TransitionModel(
            observation_dim,
            self.action_dim,
            goal_dim,
            self.odac.model_hidden_sizes,
            self.odac.log_scale_bound,
            self.odac.model_distribution,
            generator=generator,
            device=self.device,
        )

    def model_loss(self, batch: TensorBatch) -> torch.Tensor:
        return -self.model.transition_log_prob(batch).mean()

    @torch.no_grad()
    def critic_batch(self, batch: TensorBatch) -> TensorBatch:
        """The first ``real_ratio`` of the rows as sampled; the rest a fresh policy action and a model next state."""
        real = round(self.odac.real_ratio * batch.observation.shape[0])
        observation, achieved, goal = (batch.observation[real:], batch.achieved_goal[real:], batch.desired_goal[real:])
        action, _ = self.actor.sample(observation, goal, self.generator)
        next_observation, next_achieved = self.model.sample(observation, action, achieved, self.generator)
        imagined = {
            "action": action,
            "next_observation": next_observation,
            "next_achieved_goal": next_achieved,
            "terminal": torch.zeros_like(batch.terminal[real:]),
        }
        # ODAC's target recomputes the reward from the model, so the reward column is not read; it is zeroed
        # for the imagined rows rather than left describing another transition.
        imagined["reward"] = torch.zeros_like(batch.reward[real:])
        return dataclasses.replace(
            batch, **{name: torch.cat([getattr(batch, name)[:real], value]) for name, value in imagined.items()}
        )


class Dyna(OffPolicyGoalMethod):
    """ODAC with Dyna's learner, on the shared loop; ODAC's probes of the derived reward and learned discount."""

    name = "dyna"
    config_class = DynaConfig
    sac_learner = DynaLearner
    reward_function = ODAC.reward_function
    discount_function = ODAC.discount_function
