"""ODAC, outcome-driven actor-critic (thesis §2.3, Alg. 1 and 8, Eqs. 2.15-2.22, App. B.4).

SAC whose reward and discount are derived from a variational view of goal reaching. With the learned dynamics
model p_ψ(g | s, a) over achieved goals, the prior p0 = 0.99 of "not reached yet" and a replay tuple (s, a, s′, g),
a′ ~ π(·|s′, g), one update computes (no gradient; written for C = 1):

    ℓ   = log p_ψ(g | s, a)
    q̂0  = min( σ( min_i Q̄_i(s′, a′, g) − ℓ + logit p0 ),  p0 )        Eq. 2.15, one sample, capped at p0
    r̂   = (1 − q̂0) ℓ − KL_Bern(q̂0 ‖ p0)                               Eq. 2.22 (with Theorem 1's q̂1 factor)
    y   = r̂ / C + q̂0 [ min_i Q̄_i(s′, a′, g) − α log π(a′|s′, g) ]     Eq. 2.19
    C  ← (1 − λ) C + λ max_batch |r̂|,   C_0 = 1,  λ = 0.001           App. B.4.3

then SAC's critic, actor and α steps on y (``baselines/core/sac.py``) and one maximum-likelihood step of p_ψ on the
real transition (s, a) → f(s′) (Eq. 2.21). Q is learned in units of r̂ / C, so q̂0 compares C·Q̄ with log p_ψ.
p_ψ = Laplace(f(s) + g_ψ(s, a), b_ψ(s, a)) per goal dimension from one [64, 64] ReLU MLP (App. B.4.3);
``model_distribution = "gaussian"`` is App. B.4.3's Gaussian model for 2-D navigation. The action prior is
uniform, so its KL is SAC's entropy term; SAC's ``gamma`` and ``reward_scale`` are unused.

Ablations (Table 2.1): ``dynamics = "fixed"`` replaces p_ψ by Laplace(f(s), ``fixed_scale``), never trained;
``posterior = "prior"`` fixes q̂0 = p0 (KL = 0). ``reward_normalisation = "log_likelihood"`` divides ℓ itself by a C
that tracks max |log p_ψ| (the authors' released code). The choices where the thesis is silent are listed in the
specs that run ODAC (fig-2.4, fig-b.2).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, ClassVar, Literal

import numpy as np
import torch

from ..benchmark.interfaces import CapabilityMissing, DiscountFunction, RewardFunction
from ..envs.core import PointGoalTask
from .core.networks import adam, materialise, mlp
from .core.offpolicy import OffPolicyConfig, OffPolicyGoalMethod
from .core.replay import TensorBatch
from .core.sac import SAC

_LOG_2 = math.log(2.0)
_LOG_2PI = math.log(2.0 * math.pi)


@dataclass
class ODACConfig(OffPolicyConfig):
    # Theorem 1: prior probability p(Δ=0) of not having reached the goal at each step.
    prior_continue: float = 0.99
    # App. B.4.3: dynamics model MLP [64, 64], ReLU.
    model_hidden_sizes: tuple[int, ...] = (64, 64)
    # [NS]; the learned delta models of the authors' released ODAC code use Adam at 1e-2.
    model_lr: float = 1e-2
    # [NS]; the authors bound log σ of their learned models to [−2, 2] with a tanh.
    log_scale_bound: float = 2.0
    # App. B.4.3 / Table B.3: reward scale update speed λ.
    reward_scale_momentum: float = 0.001
    # App. B.4.3 divides "the reward" r (Theorem 1's derived reward r̂) by C: "derived_reward". The authors' code
    # divides the log-likelihood log p before q̂0 and the KL: "log_likelihood". Measured on Box 2D (seed 1, 30k
    # steps, otherwise the same config): derived_reward reaches normalised distance 0.005 by 15k steps,
    # log_likelihood stays at 0.75 (it stops at the box), its per-step reward about 0.002.
    reward_normalisation: Literal["log_likelihood", "derived_reward"] = "derived_reward"
    # Table 2.1 ablations: "learned" or "fixed" (fix p̂d); "inferred" or "prior" (fix qT).
    dynamics: Literal["learned", "fixed"] = "learned"
    posterior: Literal["inferred", "prior"] = "inferred"
    # [NS] the fixed model's Laplace scale b (fix p̂d).
    fixed_scale: float = 1.0
    # App. B.4.3: the learned model is a factorised Laplace, Gaussian on the 2-D navigation task.
    model_distribution: Literal["laplace", "gaussian"] = "laplace"

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.learner != "sac":
            raise ValueError(f"ODAC is SAC-based (App. B.4.3): learner must be 'sac', got {self.learner!r}")
        if not 0.0 < self.prior_continue < 1.0:
            raise ValueError(f"prior_continue must be in (0, 1), got {self.prior_continue}")
        if self.dynamics not in ("learned", "fixed"):
            raise ValueError(f"dynamics must be 'learned' or 'fixed', got {self.dynamics!r}")
        if self.posterior not in ("inferred", "prior"):
            raise ValueError(f"posterior must be 'inferred' or 'prior', got {self.posterior!r}")
        if self.model_distribution not in MODEL_DISTRIBUTIONS:
            raise ValueError(
                f"model_distribution must be one of {list(MODEL_DISTRIBUTIONS)}, got {self.model_distribution!r}"
            )
        if self.reward_normalisation not in ("log_likelihood", "derived_reward"):
            raise ValueError(
                f"reward_normalisation must be 'log_likelihood' or 'derived_reward', got {self.reward_normalisation!r}"
            )
        for name in ("model_lr", "log_scale_bound", "fixed_scale"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be positive, got {getattr(self, name)}")
        if not 0.0 < self.reward_scale_momentum <= 1.0:
            raise ValueError(f"reward_scale_momentum must be in (0, 1], got {self.reward_scale_momentum}")
        self.model_hidden_sizes = tuple(int(size) for size in self.model_hidden_sizes)


class OffsetModel(torch.nn.Module):
    """A factorised Laplace or Gaussian (``distribution``) over next-step quantities from one MLP on concat(s, a): a
    learned offset μ(s, a) to their current values and a log scale bounded to ±``log_scale_bound`` by a tanh. What
    ODAC's goal model and Dyna's transition model share; ``predicts_observation`` says whether s′ is predicted
    along with the next achieved goal g′ (the outputs are [s′, g′] then)."""

    predicts_observation: ClassVar[bool]

    def __init__(
        self,
        observation_dim: int,
        action_dim: int,
        goal_dim: int,
        hidden_sizes: tuple[int, ...],
        log_scale_bound: float,
        distribution: str,
        *,
        generator: torch.Generator,
        device: torch.device | str,
    ) -> None:
        super().__init__()
        predicted_dim = goal_dim + (observation_dim if self.predicts_observation else 0)
        self.net = mlp([observation_dim + action_dim, *hidden_sizes, 2 * predicted_dim])
        materialise(self.net, generator, torch.device(device))
        self.observation_dim, self.goal_dim = observation_dim, goal_dim
        self.log_scale_bound, self.distribution = log_scale_bound, distribution

    def offset_and_log_scale(
        self, observation: torch.Tensor, action: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """μ(s, a) and the bounded log scale, each (B, predicted dims)."""
        offset, raw_log_scale = self.net(torch.cat([observation, action], dim=-1)).chunk(2, dim=-1)
        return offset, self.log_scale_bound * torch.tanh(raw_log_scale)


class GoalModel(OffsetModel):
    """p_ψ(g′ | s, a) = Π_d D(g′_d; f(s)_d + μ_d(s, a), b_d(s, a)), D a Laplace or a Gaussian of std b: the next
    achieved goal."""

    predicts_observation = False

    def log_prob(
        self, observation: torch.Tensor, action: torch.Tensor, achieved_goal: torch.Tensor, goal: torch.Tensor
    ) -> torch.Tensor:
        """log p_ψ(goal | s, a) summed over goal dimensions, shape (B,); ``achieved_goal`` is f(s)."""
        mean_delta, log_scale = self.offset_and_log_scale(observation, action)
        return factorised_log_prob(self.distribution, goal, achieved_goal + mean_delta, log_scale)

    def mean_next(self, observation: torch.Tensor, action: torch.Tensor, achieved_goal: torch.Tensor) -> torch.Tensor:
        """The predicted next achieved goal f(s) + μ(s, a) (the model's location)."""
        return achieved_goal + self.offset_and_log_scale(observation, action)[0]


def laplace_log_prob(value: torch.Tensor, location: torch.Tensor, log_scale: torch.Tensor | float) -> torch.Tensor:
    """Σ_d log Laplace(value_d; location_d, b_d) with log b given, shape (B,)."""
    log_scale = torch.as_tensor(log_scale, dtype=value.dtype, device=value.device)
    return (-(value - location).abs() * torch.exp(-log_scale) - log_scale - _LOG_2).sum(dim=-1)


def gaussian_log_prob(value: torch.Tensor, location: torch.Tensor, log_scale: torch.Tensor | float) -> torch.Tensor:
    """Σ_d log N(value_d; location_d, σ_d²) with log σ given, shape (B,)."""
    log_scale = torch.as_tensor(log_scale, dtype=value.dtype, device=value.device)
    return (-0.5 * ((value - location) * torch.exp(-log_scale)) ** 2 - log_scale - 0.5 * _LOG_2PI).sum(dim=-1)


MODEL_DISTRIBUTIONS = {"laplace": laplace_log_prob, "gaussian": gaussian_log_prob}


def factorised_log_prob(
    distribution: str, value: torch.Tensor, location: torch.Tensor, log_scale: torch.Tensor | float
) -> torch.Tensor:
    """Σ_d log D(value_d; location_d, scale_d) for D the named distribution (``MODEL_DISTRIBUTIONS``)."""
    return MODEL_DISTRIBUTIONS[distribution](value, location, log_scale)


def bernoulli_kl(q: torch.Tensor, p: float) -> torch.Tensor:
    """KL(Bern(q) ‖ Bern(p)) elementwise, with 0 log 0 = 0 (q may reach 0 through the sigmoid's underflow)."""
    return torch.xlogy(q, q / p) + torch.xlogy(1.0 - q, (1.0 - q) / (1.0 - p))


class ODACLearner(SAC):
    """SAC with ODAC's derived reward and learned discount (module docstring) and its dynamics model."""

    def __init__(self, odac: ODACConfig, *sac_arguments: Any, **sac_keywords: Any) -> None:
        """``odac``: the method's settings; then :class:`SAC`'s arguments (its config included)."""
        self.odac = odac
        super().__init__(*sac_arguments, **sac_keywords)

    def set_up(self, generator: torch.Generator) -> None:
        super().set_up(generator)
        odac = self.odac
        self.logit_prior = math.log(odac.prior_continue / (1.0 - odac.prior_continue))
        if odac.dynamics == "learned":
            self.model: GoalModel | None = self.build_model(self.observation_dim, self.goal_dim, generator)
            self.model_optimizer: torch.optim.Adam | None = adam(self.model.parameters(), odac.model_lr)
        else:
            self.model, self.model_optimizer = None, None
        self.reward_normaliser = torch.ones((), device=self.device)  # C_i of App. B.4.3

    def build_model(self, observation_dim: int, goal_dim: int, generator: torch.Generator) -> GoalModel:
        return GoalModel(
            observation_dim,
            self.action_dim,
            goal_dim,
            self.odac.model_hidden_sizes,
            self.odac.log_scale_bound,
            self.odac.model_distribution,
            generator=generator,
            device=self.device,
        )

    def goal_log_prob(
        self, observation: torch.Tensor, action: torch.Tensor, achieved_goal: torch.Tensor, goal: torch.Tensor
    ) -> torch.Tensor:
        """log p̂_d(goal | s, a) under the learned model, or the fixed Laplace at f(s) (fix p̂d)."""
        if self.model is None:
            return laplace_log_prob(goal, achieved_goal, math.log(self.odac.fixed_scale))
        return self.model.log_prob(observation, action, achieved_goal, goal)

    def derived_reward(self, log_prob_goal: torch.Tensor, next_q: torch.Tensor) -> tuple[torch.Tensor, ...]:
        """(q̂0, r̂ in the critic's units, the quantity C tracks) from log p̂_d(g | s, a) and min_i Q̄_i(s′, a′, g)."""
        normaliser, prior = self.reward_normaliser, self.odac.prior_continue
        if self.odac.reward_normalisation == "log_likelihood":
            # The authors' code: ℓ = log p / C, and Q is in the units of ℓ.
            log_likelihood, next_q_same_units, tracked = log_prob_goal / normaliser, next_q, log_prob_goal
        else:
            # The thesis's text: the derived reward r̂ is what is divided by C; Q is in units of r̂ / C, so q̂0
            # compares C·Q with the raw log-likelihood.
            log_likelihood, next_q_same_units = log_prob_goal, normaliser * next_q
        if self.odac.posterior == "inferred":
            continue_probability = torch.sigmoid(next_q_same_units - log_likelihood + self.logit_prior).clamp(max=prior)
        else:
            continue_probability = torch.full_like(log_prob_goal, prior)
        reward = (1.0 - continue_probability) * log_likelihood - bernoulli_kl(continue_probability, prior)
        if self.odac.reward_normalisation == "derived_reward":
            tracked, reward = reward, reward / normaliser
        return continue_probability, reward, tracked

    def td_target(self, batch: TensorBatch, alpha: torch.Tensor) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
        log_prob_goal = self.goal_log_prob(batch.observation, batch.action, batch.achieved_goal, batch.desired_goal)
        next_action, next_log_prob = self.actor.sample(batch.next_observation, batch.desired_goal, self.generator)
        next_q = self.critic_target(batch.next_observation, batch.desired_goal, next_action).min(dim=0).values
        continue_probability, reward, tracked = self.derived_reward(log_prob_goal, next_q)
        momentum = self.odac.reward_scale_momentum
        self.reward_normaliser = (1.0 - momentum) * self.reward_normaliser + momentum * tracked.abs().max()
        next_value = next_q - alpha * next_log_prob
        target = reward + continue_probability * (1.0 - batch.terminal) * next_value
        return target, {
            "continue_probability": continue_probability.mean(),
            "derived_reward": reward.mean(),
            "goal_log_prob": log_prob_goal.mean(),
            "reward_normaliser": self.reward_normaliser,
        }

    @torch.no_grad()
    def probe_reward(
        self, observation: torch.Tensor, achieved_goal: torch.Tensor, action: torch.Tensor, goal: torch.Tensor
    ) -> torch.Tensor:
        """r̂(s, a, g; q̂0) as the critic is trained on it, for states that are not in a replay batch (Fig B.4).

        The next state is the model's mean prediction (or s itself under the fixed model) and a′ the policy's
        mean action there, so the probe is deterministic; the next *observation* is taken to be that predicted
        achieved goal, which holds for tasks whose observation is their achieved goal (Box 2D)."""
        log_prob_goal = self.goal_log_prob(observation, action, achieved_goal, goal)
        next_state = achieved_goal if self.model is None else self.model.mean_next(observation, action, achieved_goal)
        next_action = self.actor.mean_action(next_state, goal)
        next_q = self.critic_target(next_state, goal, next_action).min(dim=0).values
        return self.derived_reward(log_prob_goal, next_q)[1]

    def model_loss(self, batch: TensorBatch) -> torch.Tensor:
        """Eq. 2.21 on the real transition: −log p_ψ of the next achieved goal (independent of the relabelled goal)."""
        assert self.model is not None  # called only with learned dynamics
        return -self.model.log_prob(
            batch.observation, batch.action, batch.achieved_goal, batch.next_achieved_goal
        ).mean()

    def critic_batch(self, batch: TensorBatch) -> TensorBatch:
        """The batch SAC's step trains on: the real one (Dyna mixes in model transitions)."""
        return batch

    @torch.no_grad()
    def probe_continue_probability(
        self,
        observation: torch.Tensor,
        achieved_goal: torch.Tensor,
        action: torch.Tensor,
        next_observation: torch.Tensor,
        goal: torch.Tensor,
    ) -> torch.Tensor:
        """q̂0(Δ=0) of Eq. 2.15 for observed transitions (Fig B.3), with a′ the policy's mean action at s′ so
        the probe is deterministic."""
        log_prob_goal = self.goal_log_prob(observation, action, achieved_goal, goal)
        next_action = self.actor.mean_action(next_observation, goal)
        next_q = self.critic_target(next_observation, goal, next_action).min(dim=0).values
        return self.derived_reward(log_prob_goal, next_q)[0]

    def update(self, batch: TensorBatch) -> dict[str, float]:
        if self.model is None:
            return super().update(batch)
        # Checked before any step, so a non-finite loss leaves the learner unchanged; SAC's step does not touch
        # the model, and the model steps on the real batch only.
        model_loss = self.model_loss(batch)
        value = float(model_loss.detach())
        if not math.isfinite(value):
            raise FloatingPointError(
                f"{type(self).__name__} model_loss is {value}; the learner's state is unchanged by it"
            )
        diagnostics = super().update(self.critic_batch(batch))
        assert self.model_optimizer is not None  # exists with the model
        self.model_optimizer.zero_grad(set_to_none=True)
        model_loss.backward()
        self.model_optimizer.step()
        diagnostics["model_loss"] = value
        return diagnostics

    def _parts(self) -> dict[str, Any]:
        return {
            **super()._parts(),
            "model": self.model,
            "model_optimizer": self.model_optimizer,
            "reward_normaliser": self.reward_normaliser,
        }


class ODAC(OffPolicyGoalMethod):
    """ODAC on the shared off-policy loop: episodes aim at the task's commanded goal, HER ``future`` relabelling."""

    name = "odac"
    config_class = ODACConfig
    sac_learner = ODACLearner
    learner: ODACLearner  # built from sac_learner

    def reward_function(self) -> RewardFunction:
        """ODAC's derived reward r̂(s, a, g) now (thesis Fig B.4), on tasks whose observation is the achieved goal."""
        if not isinstance(self.task, PointGoalTask):
            raise CapabilityMissing(
                f"ODAC's reward probe needs a task whose observation is its achieved goal "
                f"(a PointGoalTask such as Box 2D); {self.task_id} is not one"
            )
        learner = self.learner

        def reward(states: np.ndarray, actions: np.ndarray, goals: np.ndarray) -> np.ndarray:
            as_tensor = lambda array: torch.as_tensor(np.asarray(array), dtype=torch.float32, device=learner.device)
            state = as_tensor(states)
            return learner.probe_reward(state, state, as_tensor(actions), as_tensor(goals)).cpu().numpy()

        return reward

    def discount_function(self) -> DiscountFunction:
        """ODAC's inferred q̂0(Δ=0) per transition (thesis Fig B.3): its learned, state-dependent discount."""
        learner = self.learner

        def discount(
            observations: np.ndarray,
            achieved_goals: np.ndarray,
            actions: np.ndarray,
            next_observations: np.ndarray,
            next_achieved_goals: np.ndarray,
            goals: np.ndarray,
        ) -> np.ndarray:
            as_tensor = lambda array: torch.as_tensor(np.asarray(array), dtype=torch.float32, device=learner.device)
            return (
                learner.probe_continue_probability(
                    as_tensor(observations),
                    as_tensor(achieved_goals),
                    as_tensor(actions),
                    as_tensor(next_observations),
                    as_tensor(goals),
                )
                .cpu()
                .numpy()
            )

        return discount
