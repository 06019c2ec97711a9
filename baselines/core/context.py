"""Task inference from context, as PEARL does it (Rakelly et al., 2019) and SMAC, PEARL and meta behaviour cloning share
(thesis §5.2.3, Eqs. 5.8-5.10, App. E.2.1).

A context c is a set of transitions c_n = (s, a, r, s′) of one task. The encoder maps each to a Gaussian factor and
multiplies them, so the posterior does not depend on their order:

    q_φ(z | c) ∝ ∏_n N(z; μ_φ(c_n), σ²_φ(c_n)),   σ² = 1 / Σ_n σ_n⁻²,   μ = σ² Σ_n μ_n / σ_n²   (per dimension)
    KL(q_φ(z | c) ‖ N(0, I)) = ½ Σ_d (σ_d² + μ_d² − 1 − log σ_d²)

``ContextEncoder`` batches over tasks: a context tensor (tasks, transitions, transition_dim) gives a posterior per
task. SMAC's reward decoder r̂_ψ(s, a, s′, z) (``RewardDecoder``) is trained with the encoder on
‖r̂ − r‖² + β KL (Eq. 5.9), which is how its encoder learns without a critic gradient; PEARL's learns from the critic.

``ContextHistory`` is what an agent keeps at evaluation (``benchmark/meta.py``): every transition of the task so far,
built from what the meta-evaluator shows (the previous reward) and the agent's own last observation and action;
``ContextAgent`` acts on it by PEARL's posterior sampling.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np
import torch
from torch import nn

from .networks import materialise, mlp, standard_normal

MIN_VARIANCE = 1e-7  # a factor's variance floor: PEARL's, which keeps 1 / σ_n² finite


def transition_features(
    observation: np.ndarray | torch.Tensor,
    action: np.ndarray | torch.Tensor,
    reward: np.ndarray | torch.Tensor,
    next_observation: np.ndarray | torch.Tensor,
) -> torch.Tensor:
    """c_n = [s; a; r; s′] over leading axes (rewards have no trailing axis), float32."""
    parts = [torch.as_tensor(np.asarray(part) if not torch.is_tensor(part) else part) for part in
             (observation, action, reward, next_observation)]  # fmt: skip
    parts[2] = parts[2].unsqueeze(-1)
    return torch.cat([part.to(torch.float32) for part in parts], dim=-1)


class ContextEncoder(nn.Module):
    """q_φ(z | c): an MLP from each transition to a factor's mean and (softplus) variance, multiplied (module
    docstring)."""

    def __init__(
        self,
        transition_dim: int,
        latent_dim: int,
        hidden_sizes: Sequence[int],
        *,
        generator: torch.Generator,
        device: torch.device | str = "cpu",
    ) -> None:
        super().__init__()
        if latent_dim < 1 or transition_dim < 1:
            raise ValueError(f"latent_dim and transition_dim must be positive, got {latent_dim}, {transition_dim}")
        self.transition_dim, self.latent_dim = int(transition_dim), int(latent_dim)
        self.net = mlp([transition_dim, *hidden_sizes, 2 * latent_dim])
        materialise(self.net, generator, torch.device(device))

    def factors(self, context: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Each transition's factor: means and variances, (..., N, latent_dim) each."""
        if context.shape[-1] != self.transition_dim:
            raise ValueError(
                f"context transitions must have {self.transition_dim} features ([s; a; r; s′]), got {context.shape[-1]}"
            )
        mean, raw_variance = self.net(context).chunk(2, dim=-1)
        return mean, nn.functional.softplus(raw_variance).clamp(min=MIN_VARIANCE)

    def posterior(self, context: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """q_φ(z | c) per task of a context (tasks, N, transition_dim), N >= 1: means and variances (tasks, latent)."""
        if context.ndim != 3 or context.shape[1] < 1:
            raise ValueError(
                "a context is (tasks, transitions, features) with at least one transition per task, got shape "
                f"{tuple(context.shape)}"
            )
        means, variances = self.factors(context)
        precision = (1.0 / variances).sum(dim=1)
        variance = 1.0 / precision
        return variance * (means / variances).sum(dim=1), variance


def sample_latent(mean: torch.Tensor, variance: torch.Tensor, generator: torch.Generator) -> torch.Tensor:
    """z ~ N(mean, variance), reparameterised (gradients reach the encoder)."""
    return mean + variance.sqrt() * standard_normal(tuple(mean.shape), generator, mean.device)


def kl_to_prior(mean: torch.Tensor, variance: torch.Tensor) -> torch.Tensor:
    """KL(N(mean, variance) ‖ N(0, I)) per row, summed over the latent dimensions."""
    return 0.5 * (variance + mean.square() - 1.0 - variance.log()).sum(dim=-1)


class RewardDecoder(nn.Module):
    """SMAC's r̂_ψ(s, a, s′, z): an MLP on [s; a; s′; z] to one reward."""

    def __init__(
        self,
        input_dim: int,
        hidden_sizes: Sequence[int],
        *,
        generator: torch.Generator,
        device: torch.device | str = "cpu",
    ) -> None:
        super().__init__()
        self.net = mlp([input_dim, *hidden_sizes, 1])
        materialise(self.net, generator, torch.device(device))

    def forward(
        self, observation: torch.Tensor, action: torch.Tensor, next_observation: torch.Tensor, latent: torch.Tensor
    ) -> torch.Tensor:
        return self.net(torch.cat([observation, action, next_observation, latent], dim=-1)).squeeze(-1)


class ContextHistory:
    """One task's transitions so far at evaluation, from the meta-evaluator's observations (module docstring)."""

    def __init__(self) -> None:
        self.transitions: list[np.ndarray] = []
        self._last: tuple[np.ndarray, np.ndarray] | None = None  # (observation, action) awaiting its reward

    def start_episode(self, observation: dict[str, np.ndarray]) -> None:
        """A reset: the previous episode's last transition, from the reward and final state the reset shows."""
        if self._last is not None and "previous_final_observation" in observation:
            self._record(observation["previous_reward"], observation["previous_final_observation"])
        self._last = None

    def observe(self, observation: dict[str, np.ndarray]) -> None:
        """Record the transition the previous action made, now that its reward and next state are shown."""
        if self._last is not None:
            self._record(observation["previous_reward"], observation["observation"])

    def _record(self, reward: np.ndarray, next_state: np.ndarray) -> None:
        assert self._last is not None
        state, action = self._last
        reward = np.asarray(reward, dtype=np.float64).reshape(())
        self.transitions.append(transition_features(state, action, reward, next_state).numpy())

    def acted(self, observation: dict[str, np.ndarray], action: np.ndarray) -> None:
        self._last = (np.asarray(observation["observation"], dtype=np.float64), np.asarray(action, dtype=np.float64))

    def context(self) -> torch.Tensor | None:
        """The transitions as one task's context (1, N, features), or None before any."""
        return torch.as_tensor(np.stack(self.transitions))[None] if self.transitions else None


class ContextAgent:
    """The evaluation agent of the context-based meta-RL methods (PEARL's posterior sampling): a fresh one per test
    task; its first episode acts on z from the prior, every later one on z drawn from q_φ(z | the task's history so
    far); within an episode it acts deterministically, ``act(s, z)`` (the policy's mean). Its draws come from its own
    generator, seeded by ``seed``, so an evaluation repeats exactly."""

    def __init__(self, act: Callable[[torch.Tensor, torch.Tensor], torch.Tensor], encoder: ContextEncoder, seed: int):
        self._act, self._encoder = act, encoder
        self._generator = torch.Generator().manual_seed(seed)
        self.history = ContextHistory()
        self.latent = torch.zeros(encoder.latent_dim)

    @torch.no_grad()
    def reset(self, observation: dict[str, np.ndarray], horizon: int) -> None:
        self.history.start_episode(observation)
        context = self.history.context()
        if context is None:
            mean, variance = torch.zeros(1, self._encoder.latent_dim), torch.ones(1, self._encoder.latent_dim)
        else:
            device = next(self._encoder.parameters()).device
            mean, variance = self._encoder.posterior(context.to(device))
            mean, variance = mean.cpu(), variance.cpu()
        self.latent = sample_latent(mean, variance, self._generator)[0]

    @torch.no_grad()
    def act(self, observation: dict[str, np.ndarray]) -> np.ndarray:
        self.history.observe(observation)
        state = torch.as_tensor(observation["observation"], dtype=torch.float32)[None]
        action = self._act(state, self.latent[None])[0].cpu().numpy().astype(np.float64)
        self.history.acted(observation, action)
        return action
