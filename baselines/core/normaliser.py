"""Running input normalisation as OpenAI baselines' HER does it (``baselines/her/normalizer.py``, used by its DDPG;
the thesis's Fig C.4 code is that DDPG).

One :class:`RunningNormaliser` per input (observations, goals) keeps the running sum, sum of squares and count of
every value it was given and normalises inputs x as

    clip((clip(x, ±RAW_CLIP) − mean) / std, ±NORMALISED_CLIP),   std = sqrt(max(EPS², E[x²] − mean²)),

with baselines' constants: ``clip_obs`` 200 on raw inputs, ``norm_eps`` 0.01, ``norm_clip`` 5. Before its first
update it has mean 0 and std 1, as baselines' initial values. The raw clip applies to the values the statistics
are updated with too (baselines clips them in ``_preprocess_og`` before both).

Choices where baselines is not followed bit for bit ([NS] in the thesis): the sums are float64 and the mean and
std are computed from them in float64, then cast once to float32 (baselines' are float32 throughout, where
E[x²] − mean² cancels badly for an input with a small spread around a large mean, such as the table height). The
sums stay on the host as numpy arrays (the values come from the numpy replay buffer); the mean and std are float32
tensors on the learner's device, where the inputs are normalised.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch

RAW_CLIP = 200.0  # baselines HER clip_obs: raw observations and goals are clipped to ±200 first
EPS = 0.01  # baselines HER norm_eps: the std is at least 0.01
NORMALISED_CLIP = 5.0  # baselines HER norm_clip (the normaliser's clip_range): normalised inputs lie in ±5


class RunningNormaliser:
    """Running mean and std of ``size``-D inputs, and normalisation by them (module docstring)."""

    def __init__(self, size: int, *, device: torch.device | str = "cpu") -> None:
        if isinstance(size, bool) or not isinstance(size, (int, np.integer)) or size < 1:
            raise ValueError(f"size must be a positive integer, got {size!r}")
        self.size = int(size)
        self.device = torch.device(device)
        self.sum = np.zeros(self.size, dtype=np.float64)
        self.sum_of_squares = np.zeros(self.size, dtype=np.float64)
        self.count = 0
        self._recompute()

    def update(self, values: np.ndarray) -> None:
        """Add the rows of ``values`` (..., size), raw-clipped, to the statistics and recompute the mean and std."""
        values = np.asarray(values, dtype=np.float64)
        if values.shape[-1:] != (self.size,) or not np.all(np.isfinite(values)):
            raise ValueError(
                f"normaliser update needs finite values with a last axis of size {self.size}, got shape {values.shape}"
            )
        rows = np.clip(values, -RAW_CLIP, RAW_CLIP).reshape(-1, self.size)
        self.sum += rows.sum(axis=0)
        self.sum_of_squares += np.square(rows).sum(axis=0)
        self.count += len(rows)
        self._recompute()

    def __call__(self, values: torch.Tensor | np.ndarray) -> torch.Tensor:
        """``values`` normalised, float32 on the normaliser's device."""
        values = torch.as_tensor(values, dtype=torch.float32, device=self.device)
        raw = values.clamp(-RAW_CLIP, RAW_CLIP)
        return ((raw - self.mean) / self.std).clamp(-NORMALISED_CLIP, NORMALISED_CLIP)

    def _recompute(self) -> None:
        if self.count == 0:
            mean, std = np.zeros(self.size), np.ones(self.size)
        else:
            mean = self.sum / self.count
            std = np.sqrt(np.maximum(EPS**2, self.sum_of_squares / self.count - np.square(mean)))
        self.mean = torch.as_tensor(mean, dtype=torch.float32).to(self.device)
        self.std = torch.as_tensor(std, dtype=torch.float32).to(self.device)

    def state_dict(self) -> dict[str, Any]:
        """The running sums and count (the mean and std follow from them), copied."""
        return {"sum": self.sum.copy(), "sum_of_squares": self.sum_of_squares.copy(), "count": self.count}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        sums = {name: np.asarray(state[name], dtype=np.float64) for name in ("sum", "sum_of_squares")}
        for name, value in sums.items():
            if value.shape != (self.size,):
                raise ValueError(f"normaliser state {name!r} has shape {value.shape}, expected ({self.size},)")
        self.sum, self.sum_of_squares = sums["sum"].copy(), sums["sum_of_squares"].copy()
        self.count = int(state["count"])
        self._recompute()
