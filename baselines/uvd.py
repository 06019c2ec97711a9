"""UVD, universal value density estimation (Schroecker & Isbell 2020, arXiv 2002.06473): a baseline of thesis Fig 2.4
and Fig B.2 (§2.3.5), rewritten on the suite's SAC core from the authors' released code.

With a goal-reaching "reward" that is the density of reaching g, the goal-conditioned Q-function is a density over
future achieved goals. UVD learns a conditional density p_ψ of the achieved goal a few steps ahead by maximum
likelihood on pairs from the most recent ``density_replay_size`` transitions (every future achieved goal is a
training example), and lets Q bootstrap beyond the model's horizon K = ``future_window``:

    (s_t, g_t, a_t) → f(s_{t+1+j}),   j ∈ {0, .., K−1},  P(j) ∝ γ^j     (starts with fewer than K steps left unused)
    model loss  −mean log p_ψ(f(s_{t+1+j}) | s_t, g_t, a_t)
    y = max( γ (1 − terminal) min_i Q̄_i(s′, a′, g),  c · p_ψ(g | s′, g, a′) ),   a′ ~ π(·|s′, g)

f(s) is the achieved goal, g_t the goal the episode was collected for, c = ``density_scale``. Then SAC's critic,
actor and α steps on y (``baselines/core/sac.py``; y has no entropy bonus: Q stays the goal-reaching density) and
one Adam step of the model. The environment's reward is not used. p_ψ is a mixture of ``mixture_components``
diagonal Gaussians over f(s_{t+k}) − f(s_t) from one MLP on (s, g, a), log σ bounded to [``log_scale_min``,
``log_scale_max``].

The critic trains on the goal each episode was collected with (the density model is the hindsight), so the default
``relabel`` relabels nothing and UVD depends on its exploration goals (claim C-B.2b); ``relabel = {future = 0.8}``
gives a HER-relabelled variant. Where this departs from the authors' code is listed in the specs' choice tables
(fig-2.4, fig-b.2).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch

from .core.networks import adam, materialise, mlp
from .core.offpolicy import OffPolicyConfig, OffPolicyGoalMethod
from .core.replay import Batch, EpisodeReplayBuffer, GoalSource, RelabelConfig, TensorBatch
from .core.sac import SAC

_HALF_LOG_2PI = 0.5 * math.log(2.0 * math.pi)


@dataclass
class UVDConfig(OffPolicyConfig):
    # The authors' UVD critic keeps the collected goal (module docstring); set future = 0.8 for HER relabelling.
    relabel: RelabelConfig = field(default_factory=RelabelConfig)
    # The authors' sequence_length: the model predicts the achieved goal 1 .. K steps ahead.
    future_window: int = 4
    # The authors' density_replay_size: the model learns from the most recent transitions only (whole episodes).
    density_replay_size: int = 50_000
    # c, the authors' reward_factor (0.1 in their script defaults, 0.02 in their Push configs).
    density_scale: float = 0.1
    # [NS] mixture density model (the authors: RealNVP); [64, 64] as ODAC's model (App. B.4.3).
    model_hidden_sizes: tuple[int, ...] = (64, 64)
    mixture_components: int = 5  # [NS]
    # The authors' density_learning_rate (with RMSprop; Adam here, as every other network in the suite).
    model_lr: float = 2e-4
    # [NS] bounds of each component's log σ: σ from 0.0025 (the authors' flow reaches about e^-6 too) to e.
    log_scale_min: float = -6.0
    log_scale_max: float = 1.0

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.learner != "sac":
            raise ValueError(f"UVD here is SAC-based: learner must be 'sac', got {self.learner!r}")
        for name in ("future_window", "density_replay_size", "mixture_components"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"{name} must be a positive integer, got {value!r}")
        for name in ("density_scale", "model_lr"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be positive, got {getattr(self, name)}")
        if not self.log_scale_min < self.log_scale_max:
            raise ValueError(
                f"log_scale_min must be below log_scale_max, got {self.log_scale_min} and {self.log_scale_max}"
            )
        self.model_hidden_sizes = tuple(int(size) for size in self.model_hidden_sizes)


@dataclass(frozen=True)
class UVDBatch(Batch):
    """A critic batch plus the model's batch of future pairs (s_t, g_t, a_t) → f(s_{t+1+j}), numpy."""

    density_observation: np.ndarray  # (N, obs_dim) s_t
    density_achieved_goal: np.ndarray  # (N, goal_dim) f(s_t)
    density_goal: np.ndarray  # (N, goal_dim) g_t, the goal the episode was collected for
    density_action: np.ndarray  # (N, action_dim) a_t
    density_future_goal: np.ndarray  # (N, goal_dim) f(s_{t+1+j})
    density_offset: np.ndarray  # (N,) int64 j

    def to_torch(self, device: torch.device | str = "cpu") -> UVDTensorBatch:
        return UVDTensorBatch(
            **{item.name: torch.as_tensor(getattr(self, item.name), device=device) for item in dataclasses.fields(self)}
        )


@dataclass(frozen=True)
class UVDTensorBatch(TensorBatch):
    """:class:`UVDBatch` as torch tensors."""

    density_observation: torch.Tensor
    density_achieved_goal: torch.Tensor
    density_goal: torch.Tensor
    density_action: torch.Tensor
    density_future_goal: torch.Tensor
    density_offset: torch.Tensor


class FutureReplayBuffer(EpisodeReplayBuffer):
    """The shared episode buffer whose ``sample`` also draws the density model's future pairs (same generator),
    so the training loop hands the learner both batches at once."""

    def __init__(self, *args: Any, future_window: int, discount: float, recent_transitions: int, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.future_window = future_window
        offsets = discount ** np.arange(future_window, dtype=np.float64)
        self.offset_probabilities = offsets / offsets.sum()
        self.recent_episodes = max(1, recent_transitions // self.max_episode_steps)

    def sample(self, batch_size: int, rng: np.random.Generator, goal_sampler: GoalSource | None = None) -> UVDBatch:
        batch = super().sample(batch_size, rng, goal_sampler)
        fields = {item.name: getattr(batch, item.name) for item in dataclasses.fields(batch)}
        return UVDBatch(**fields, **self.sample_future_pairs(batch_size, rng))

    def sample_future_pairs(self, n: int, rng: np.random.Generator) -> dict[str, np.ndarray]:
        """``n`` pairs uniform over the usable starts of the most recent episodes, offsets j with P(j) ∝ γ^j."""
        window = self.future_window
        recent = min(self.num_episodes, self.recent_episodes)
        slots = (self._next_slot - 1 - np.arange(recent)) % self.num_slots  # newest first
        usable = np.maximum(self._lengths[slots] - (window - 1), 0)  # starts t with t + K <= T
        if usable.sum() == 0:
            raise ValueError(
                f"no stored episode among the {recent} most recent has {window} steps (future_window) to predict"
            )
        cumulative = np.cumsum(usable)
        flat = rng.integers(cumulative[-1], size=n)
        pick = np.searchsorted(cumulative, flat, side="right")
        slot, step = slots[pick], flat - (cumulative[pick] - usable[pick])
        offset = rng.choice(window, size=n, p=self.offset_probabilities)
        state = slot * (self.max_episode_steps + 1) + step
        transition = slot * self.max_episode_steps + step
        return {
            "density_observation": self._observation_rows.take(state, axis=0),
            "density_achieved_goal": self._achieved_goal_rows.take(state, axis=0),
            "density_goal": self._desired_goal_rows.take(transition, axis=0),
            "density_action": self._action_rows.take(transition, axis=0),
            "density_future_goal": self._achieved_goal_rows.take(state + 1 + offset, axis=0),
            "density_offset": offset.astype(np.int64),
        }


class MixtureGoalDensity(torch.nn.Module):
    """p_ψ(g⁺ | s, g, a) = Σ_k w_k Π_d N(g⁺_d; f(s)_d + μ_kd, σ_kd²); w, μ, σ from one MLP on (s, g, a)."""

    def __init__(
        self,
        observation_dim: int,
        goal_dim: int,
        action_dim: int,
        config: UVDConfig,
        *,
        generator: torch.Generator,
        device: torch.device | str,
    ) -> None:
        super().__init__()
        self.components, self.goal_dim = config.mixture_components, goal_dim
        outputs = self.components * (1 + 2 * goal_dim)  # a logit, a mean and a log σ per dimension
        self.net = mlp([observation_dim + goal_dim + action_dim, *config.model_hidden_sizes, outputs])
        materialise(self.net, generator, torch.device(device))
        self.log_scale_min, self.log_scale_max = config.log_scale_min, config.log_scale_max

    def mixture(
        self, observation: torch.Tensor, goal: torch.Tensor, action: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Log mixture weights (B, K), mean offsets from f(s) (B, K, D) and log σ (B, K, D)."""
        k, d = self.components, self.goal_dim
        logits, means, raw_log_scales = self.net(torch.cat([observation, goal, action], dim=-1)).split(
            [k, k * d, k * d], dim=-1
        )
        span = self.log_scale_max - self.log_scale_min
        log_scales = self.log_scale_min + span * torch.sigmoid(raw_log_scales)
        return (torch.log_softmax(logits, dim=-1), means.unflatten(-1, (k, d)), log_scales.unflatten(-1, (k, d)))

    def log_prob(
        self,
        observation: torch.Tensor,
        achieved_goal: torch.Tensor,
        goal: torch.Tensor,
        action: torch.Tensor,
        value: torch.Tensor,
    ) -> torch.Tensor:
        """log p_ψ(value | s, g, a), shape (B,); ``achieved_goal`` is f(s)."""
        log_weights, means, log_scales = self.mixture(observation, goal, action)
        standardised = ((value - achieved_goal).unsqueeze(-2) - means) * torch.exp(-log_scales)
        component = (-0.5 * standardised.square() - log_scales - _HALF_LOG_2PI).sum(dim=-1)
        return torch.logsumexp(log_weights + component, dim=-1)


class UVDLearner(SAC):
    """SAC whose target is UVD's max of the bootstrapped value and the density model's short-horizon value."""

    def __init__(self, uvd: UVDConfig, *sac_arguments: Any, **sac_keywords: Any) -> None:
        """``uvd``: the method's settings; then :class:`SAC`'s arguments (its config included)."""
        self.uvd = uvd
        super().__init__(*sac_arguments, **sac_keywords)

    def set_up(self, generator: torch.Generator) -> None:
        super().set_up(generator)
        uvd = self.uvd
        self.density_scale = uvd.density_scale
        self.model = MixtureGoalDensity(
            self.observation_dim, self.goal_dim, self.action_dim, uvd, generator=generator, device=self.device
        )
        self.model_optimizer = adam(self.model.parameters(), uvd.model_lr)

    def td_target(self, batch: TensorBatch, alpha: torch.Tensor) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
        next_action, _ = self.actor.sample(batch.next_observation, batch.desired_goal, self.generator)
        next_q = self.critic_target(batch.next_observation, batch.desired_goal, next_action).min(dim=0).values
        # No entropy bonus: Q is a density of reaching g, and α only regularises the actor (module docstring).
        bootstrap = self.config.gamma * (1.0 - batch.terminal) * next_q
        # The value of reaching g within K steps of s′: the model's density at g, from s′ and the policy's a′.
        density = (
            self.density_scale
            * self.model.log_prob(
                batch.next_observation, batch.next_achieved_goal, batch.desired_goal, next_action, batch.desired_goal
            ).exp()
        )
        target = torch.maximum(bootstrap, density)
        return target, {"density_value": density.mean(), "density_fraction": (density > bootstrap).float().mean()}

    def density_loss(self, batch: UVDTensorBatch) -> torch.Tensor:
        """−mean log p_ψ(f(s_{t+1+j}) | s_t, g_t, a_t) on the batch's future pairs."""
        return -self.model.log_prob(
            batch.density_observation,
            batch.density_achieved_goal,
            batch.density_goal,
            batch.density_action,
            batch.density_future_goal,
        ).mean()

    def update(self, batch: UVDTensorBatch) -> dict[str, float]:
        model_loss = self.density_loss(batch)
        value = float(model_loss.detach())
        if not math.isfinite(value):
            raise FloatingPointError(f"UVD model_loss is {value}. No parameter was changed.")
        diagnostics = super().update(batch)  # uses the model before this step; its losses never reach the model
        self.model_optimizer.zero_grad(set_to_none=True)
        model_loss.backward(inputs=list(self.model.parameters()))
        self.model_optimizer.step()
        diagnostics["model_loss"] = value
        return diagnostics

    def _parts(self) -> dict[str, Any]:
        return {**super()._parts(), "model": self.model, "model_optimizer": self.model_optimizer}


class UVD(OffPolicyGoalMethod):
    """UVD on the shared off-policy loop: episodes aim at the task's commanded goal (module docstring)."""

    name = "uvd"
    config_class = UVDConfig
    sac_learner = UVDLearner

    def build_buffer(self) -> FutureReplayBuffer:
        """The shared buffer whose ``sample`` also draws the density model's future pairs."""
        config = self.config
        if config.density_replay_size < self.horizon:
            raise ValueError(
                f"density_replay_size must hold at least one episode of {self.horizon} steps, "
                f"got {config.density_replay_size}"
            )
        if config.future_window > self.horizon:
            raise ValueError(f"future_window must be at most the horizon {self.horizon}, got {config.future_window}")
        return FutureReplayBuffer.for_task(
            self.task,
            capacity=config.buffer_capacity,
            relabel=config.relabel,
            future_window=config.future_window,
            discount=config.sac.gamma,
            recent_transitions=config.density_replay_size,
        )
