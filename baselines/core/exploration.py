"""Exploration noise: what a learner adds to its action when it explores (``act(..., explore=True)``).

* :class:`GaussianActionNoise`: a + σ · half_range · ε, ε ~ N(0, I), clipped into the action box (TD3, DDPG; σ in
  half action ranges, TD3's usual 0.1); drawn from the torch generator passed to ``act``.
* :class:`OrnsteinUhlenbeckActionNoise`: a + x_t clipped into the box, x_t the Ornstein-Uhlenbeck process of
  :class:`OrnsteinUhlenbeckNoise` (RIG's Table C.1: θ = 0.15, σ = 0.3), restarted at 0 every episode and drawn from
  the numpy generator it is given (the method's own).

Each noise object has ``reset()`` (called at the start of every episode), ``state_dict()`` and ``load_state_dict()``
(the OU process's position; Gaussian noise has none).
"""

from __future__ import annotations

from typing import Any, Protocol

import numpy as np
import torch

from .networks import standard_normal


class BoundedActor(Protocol):
    """What Gaussian noise needs of the actor: its half action range and its clamp into the action box."""

    half_range: torch.Tensor

    def clamp(self, action: torch.Tensor) -> torch.Tensor: ...


class ActionNoise(Protocol):
    def reset(self) -> None: ...

    def __call__(self, action: torch.Tensor, actor: BoundedActor, generator: torch.Generator | None) -> torch.Tensor:
        """``action`` (..., action_dim) with the noise added, inside the action box, on ``action``'s device."""
        ...

    def state_dict(self) -> dict[str, Any]: ...

    def load_state_dict(self, state: dict[str, Any]) -> None: ...


class GaussianActionNoise:
    """Clipped Gaussian noise of std ``std`` half action ranges; ``std = 0`` adds nothing and draws nothing."""

    def __init__(self, std: float) -> None:
        if not std >= 0:
            raise ValueError(f"Gaussian exploration noise needs std >= 0, got {std}")
        self.std = float(std)

    def reset(self) -> None:
        pass

    def __call__(self, action: torch.Tensor, actor: BoundedActor, generator: torch.Generator | None) -> torch.Tensor:
        if self.std == 0:
            return action
        if generator is None:
            raise ValueError("Gaussian exploration noise needs a torch.Generator (pass generator=...)")
        noise = standard_normal(tuple(action.shape), generator, action.device)
        return actor.clamp(action + self.std * actor.half_range * noise)

    def state_dict(self) -> dict[str, Any]:
        return {}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        pass


class OrnsteinUhlenbeckNoise:
    """x ← x + θ(μ − x) + σ·ε per step, ε ~ N(0, I), starting at μ = 0 (rlkit's OU strategy, dt = 1)."""

    def __init__(self, dim: int, theta: float = 0.15, sigma: float = 0.3) -> None:
        if dim < 1 or theta < 0 or sigma < 0:
            raise ValueError(f"need dim >= 1, theta >= 0 and sigma >= 0, got {dim}, {theta}, {sigma}")
        self.theta, self.sigma = float(theta), float(sigma)
        self.state = np.zeros(dim)

    def reset(self) -> None:
        self.state[:] = 0.0

    def sample(self, rng: np.random.Generator) -> np.ndarray:
        self.state += self.theta * (0.0 - self.state) + self.sigma * rng.standard_normal(self.state.shape)
        return self.state.copy()


class OrnsteinUhlenbeckActionNoise:
    """a + x_t, clipped into [low, high] (the env's action box) and cast to float32; x_t drawn from ``rng``."""

    def __init__(self, low: np.ndarray, high: np.ndarray, theta: float, sigma: float, rng: np.random.Generator) -> None:
        self.low, self.high = np.asarray(low), np.asarray(high)
        self.process = OrnsteinUhlenbeckNoise(self.low.shape[0], theta, sigma)
        self.rng = rng

    def reset(self) -> None:
        self.process.reset()

    def __call__(self, action: torch.Tensor, actor: BoundedActor, generator: torch.Generator | None) -> torch.Tensor:
        noisy = np.clip(action.cpu().numpy() + self.process.sample(self.rng), self.low, self.high)
        return torch.as_tensor(noisy.astype(np.float32), device=action.device)

    def state_dict(self) -> dict[str, Any]:
        return {"state": self.process.state.copy()}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.process.state[:] = state["state"]
