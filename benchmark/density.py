"""The density estimator of the fixed density evaluators (``benchmark/door_density.py``), owned by the benchmark.

log q̂(x) of an image x under a method's Gaussian-latent model (a VAE) is the importance-sampled marginal of
Skew-Fit's App. C.2.3.1, q(x) ≈ (1/N) Σ_i p(z_i) p(x|z_i) / q(z_i|x), z_i ~ q(z|x), p(z) = N(0, I), with the model's
fixed-std Gaussian decoder p(x|z) summed over pixels, computed in log space (logsumexp). Skew-Fit's skew weights use
this computation (the method depends on the benchmark, never the other way round, so no method change can move a
frozen evaluator's numbers); a change here is a new ``version`` of the estimator, which the evaluator's protocol
version must follow (``door_density.py``).

Images are uint8 (n, H, W, 3), scaled to [0, 1] and laid out (n, 3, H, W) as the models take them. The latent noise
is drawn on the given CPU torch generator, ``batch_size`` images at a time, and moved to the model's device, so the
numbers do not depend on the device.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

import numpy as np
import torch


class GaussianLatentModel(Protocol):
    """What the estimate asks of a model: a diagonal Gaussian encoder, a decoder mean, the decoder's fixed std."""

    decoder_std: float

    def encode(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]: ...

    def decode(self, z: torch.Tensor) -> torch.Tensor: ...


def _diagonal_gaussian_log_prob(x: torch.Tensor, mean: torch.Tensor, log_var: torch.Tensor) -> torch.Tensor:
    """log N(x; mean, diag(exp(log_var))), summed over the last axis."""
    return -0.5 * ((math.log(2.0 * math.pi) + log_var + (x - mean) ** 2 / log_var.exp()).sum(dim=-1))


@dataclass(frozen=True)
class ImportanceSampledDensity:
    """Version 1: N posterior samples per image from the encoder's own q(z|x) (module docstring)."""

    num_latents: int
    batch_size: int
    version: int = 1

    @torch.no_grad()
    def log_densities(
        self, model: GaussianLatentModel, images: np.ndarray, generator: torch.Generator, device: torch.device | str
    ) -> np.ndarray:
        """log q̂ of every image, float64 (n,)."""
        batches = [
            self._batch(model, images[start : start + self.batch_size], generator, device)
            for start in range(0, len(images), self.batch_size)
        ]
        return np.concatenate(batches) if batches else np.zeros(0)

    def _batch(
        self, model: GaussianLatentModel, images: np.ndarray, generator: torch.Generator, device: torch.device | str
    ) -> np.ndarray:
        pixels = torch.as_tensor(np.asarray(images), device=device)
        if pixels.dtype != torch.uint8 or pixels.shape[-1] != 3:
            raise ValueError(f"images must be uint8 (n, H, W, 3), got {pixels.dtype} {tuple(pixels.shape)}")
        x = pixels.movedim(-1, -3).to(torch.float32) / 255.0
        return importance_sampled_log_density(model, x, generator, self.num_latents).double().cpu().numpy()


def importance_sampled_log_density(
    model: GaussianLatentModel, x: torch.Tensor, generator: torch.Generator, num_latents: int
) -> torch.Tensor:
    """log q̂ of each input of a float batch x (batch, ...) with ``num_latents`` samples from the model's q(z|x), (batch,)
    (version 1's computation; Skew-Fit's skew weights use it too, ``baselines/core/skew.py``)."""
    mean, log_var = model.encode(x)
    noise = torch.randn((num_latents, *mean.shape), generator=generator, dtype=mean.dtype)
    z = mean + (0.5 * log_var).exp() * noise.to(mean.device)  # (N, batch, latent)
    prior = _diagonal_gaussian_log_prob(z, torch.zeros_like(z), torch.zeros_like(z))
    proposal = _diagonal_gaussian_log_prob(z, mean, log_var.expand_as(z))
    decoded = model.decode(z.reshape(-1, mean.shape[-1])).reshape(num_latents, len(x), -1)
    decoder_log_var = torch.full_like(decoded, 2.0 * math.log(model.decoder_std))
    likelihood = _diagonal_gaussian_log_prob(x.reshape(len(x), -1), decoded, decoder_log_var)
    return torch.logsumexp(prior + likelihood - proposal, dim=0) - math.log(num_latents)
