"""The skew step of Skew-Fit (thesis §3.2.2, Eqs. 3.3-3.4, App. C.2.3.1): densities, weights, resampling, entropy.

* ``log_density``: the VAE's importance-sampled marginal (App. C.2.3.1),
  q_φ(x) ≈ (1/N) Σ_i p(z_i) p_ψ(x|z_i) / q_θ(z_i|x), z_i ~ q_θ(z|x), p(z) = N(0, I), N = 10 by default, in log
  space (logsumexp): the benchmark's estimator (``benchmark/density.py``, version 1). p_ψ(x|z) is the model's own
  fixed-std Gaussian decoder summed over pixels, the likelihood ``ConvVAE.loss`` trains.
* ``skew_log_probabilities``: p_skewed ∝ w = q̂^α (Eq. 3.3-3.4) normalised in log space, softmax(α·log q̂): image
  log-densities are about −10^4, so q̂^α itself under- or overflows.
* ``sample_skewed``: sampling importance resampling (SIR): buffer indices drawn with replacement from p_skewed,
  which the thesis trains on instead of weighting the loss (IS), for its lower gradient variance (App. C.2.2.2).
* ``SkewedSampler``: a cache of log q̂ over the rows of an image store (e.g. a replay buffer's state images), so
  that p_skewed can be rebuilt after every episode (Alg. 9) without re-estimating every stored image.
* ``grid_entropy``: entropy of goal states in a ground-truth state space on a fixed grid histogram, the quantitative
  proxy for H(G) (Fig 3.11 uses an 11 × 11 grid).

[AMBIG] §3.2.3: "we model the posterior of the β-VAE as a multivariate Gaussian distribution with a fixed
variance and only learn the mean". ``ConvVAE`` already has a fixed-std decoder (App. C.2.3.5: identity variance),
the reading App. C.2.3.5 supports; the other reading, a fixed-variance *encoder* q(z|x), is the
``posterior_std`` option here: the proposal becomes N(mean, posterior_std² I). Any proposal with full support gives
an unbiased estimate of q(x), so the option changes the estimator's variance, not what it estimates.

Random draws take explicit generators (torch for the latent samples, numpy for resampling); nothing is global.
"""

from __future__ import annotations

import math

import numpy as np
import torch

from ...benchmark.density import GaussianLatentModel, importance_sampled_log_density
from .vae import images_to_tensor


class _FixedVariancePosterior:
    """``model`` with the proposal N(mean, posterior_std² I) in place of its encoder's variance (``posterior_std``)."""

    def __init__(self, model: GaussianLatentModel, posterior_std: float) -> None:
        self.model, self.decoder_std, self.log_var = model, model.decoder_std, 2.0 * math.log(posterior_std)

    def encode(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        mean, _ = self.model.encode(x)
        return mean, torch.full_like(mean, self.log_var)

    def decode(self, z: torch.Tensor) -> torch.Tensor:
        return self.model.decode(z)


def _check_density_options(num_latents: int, posterior_std: float | None) -> None:
    if int(num_latents) != num_latents or num_latents < 1:
        raise ValueError(f"num_latents must be a positive integer, got {num_latents!r}")
    if posterior_std is not None and not posterior_std > 0:
        raise ValueError(f"posterior_std must be positive (or None for the encoder's variance), got {posterior_std!r}")


@torch.no_grad()
def log_density(
    model: GaussianLatentModel,
    x: torch.Tensor,
    generator: torch.Generator,
    *,
    num_latents: int = 10,
    posterior_std: float | None = None,
) -> torch.Tensor:
    """Importance-sampled log q(x) of a batch x (batch, ...) under ``model``, (batch,), with ``num_latents`` samples
    per input from q(z|x), or from N(mean, posterior_std² I) when ``posterior_std`` is given."""
    _check_density_options(num_latents, posterior_std)
    proposal = model if posterior_std is None else _FixedVariancePosterior(model, posterior_std)
    return importance_sampled_log_density(proposal, x, generator, num_latents)


def image_log_densities(
    model: GaussianLatentModel,
    images: np.ndarray,
    generator: torch.Generator,
    *,
    num_latents: int = 10,
    posterior_std: float | None = None,
    batch_size: int = 256,
    device: torch.device | str = "cpu",
) -> np.ndarray:
    """``log_density`` of stored uint8 images (n, H, W, 3), ``batch_size`` at a time on ``device``, as float64 (n,)."""
    _check_density_options(num_latents, posterior_std)
    if batch_size < 1:
        raise ValueError(f"batch_size must be positive, got {batch_size!r}")
    chunks = [
        log_density(
            model,
            images_to_tensor(images[start : start + batch_size], device),
            generator,
            num_latents=num_latents,
            posterior_std=posterior_std,
        )
        .double()
        .cpu()
        .numpy()
        for start in range(0, len(images), batch_size)
    ]
    return np.concatenate(chunks) if chunks else np.zeros(0)


def _check_alpha(alpha: float) -> None:
    if not np.isfinite(alpha) or alpha > 0:
        raise ValueError(f"alpha must be a finite number <= 0 (0: no skew; Skew-Fit uses [-1, 0)), got {alpha!r}")


def skew_log_probabilities(log_densities: np.ndarray, alpha: float) -> np.ndarray:
    """log p_skewed of each row: log softmax(α·log q̂) (Eqs. 3.3-3.4), float64 (n,); α = 0 is uniform.

    [NS] no clipping or tempering of the weights: the thesis normalises by Z_α only, and its variance control is SIR
    and a decoder whose likelihoods cannot collapse (§3.2.2)."""
    _check_alpha(alpha)
    log_densities = np.asarray(log_densities, dtype=np.float64)
    if log_densities.ndim != 1 or len(log_densities) == 0:
        raise ValueError(f"log_densities must be a non-empty 1-D array, got shape {log_densities.shape}")
    if not np.all(np.isfinite(log_densities)):
        raise ValueError("log_densities must be finite")
    logits = alpha * log_densities
    shifted = logits - logits.max()  # log-sum-exp shift: the largest weight becomes exp(0)
    return shifted - np.log(np.sum(np.exp(shifted)))


def sample_skewed(log_densities: np.ndarray, alpha: float, n: int, rng: np.random.Generator) -> np.ndarray:
    """SIR: ``n`` row indices drawn with replacement with probabilities p_skewed ∝ q̂^α, (n,) int64."""
    return sample_log_weights(skew_log_probabilities(log_densities, alpha), n, rng)


class SkewedSampler:
    """p_skewed over the rows of an image store, with a cache of each row's log q̂.

    Rows are the store's images in a fixed order (row i is the same image until the caller says otherwise): new rows
    are appended, overwritten rows are reported with ``mark_stale``, and ``model_updated`` says the VAE was trained.

    Refresh policy (``refresh``, e.g. after every episode, when Alg. 9 rebuilds p_skewed): estimate every new or stale
    row, plus up to ``refresh_fraction`` of all rows among those estimated under an older VAE, drawn uniformly at
    random, so the whole cache is current within ⌈1/refresh_fraction⌉ refreshes of a VAE update. Rows estimated
    under the current VAE are never re-estimated: that would only redraw the importance samples.

    p_skewed is consistent with the current VAE: ``log_weights`` (and so ``sample`` and ``log_probabilities``) use
    only rows estimated under it, never a mix of VAE versions (image log-densities of two versions differ by more
    than their spread within one). The rows re-estimated since an update are a uniform random subset of the rows
    the store held at the update, each standing for 1/π of them (π the fraction re-estimated so far), and rows that
    arrived since are all there (π = 1): resampling with weights q̂^α / π targets p_skewed over the whole store, as
    the authors' recomputation of every stored density after each VAE update does. ``recompute_all`` is that
    recomputation. Cost: with N = 10 one image's estimate is a small fraction of one VAE training batch's work, but
    re-estimating a tenth of a full 100,000-row store is comparable to a 200-batch VAE training round, and
    ``recompute_all`` ten times that.
    """

    def __init__(
        self,
        model: GaussianLatentModel,
        *,
        alpha: float,
        num_latents: int = 10,
        posterior_std: float | None = None,
        refresh_fraction: float = 0.01,
        batch_size: int = 256,
        device: torch.device | str = "cpu",
    ) -> None:
        _check_alpha(alpha)
        _check_density_options(num_latents, posterior_std)
        if not 0 < refresh_fraction <= 1:
            raise ValueError(f"refresh_fraction must be in (0, 1], got {refresh_fraction!r}")
        if batch_size < 1:
            raise ValueError(f"batch_size must be positive, got {batch_size!r}")
        self.model, self.alpha, self.num_latents, self.posterior_std = model, float(alpha), num_latents, posterior_std
        self.refresh_fraction, self.batch_size, self.device = float(refresh_fraction), batch_size, device
        self.model_version = 0
        self._log_densities = np.zeros(0)
        self._estimated_at = np.zeros(0, dtype=np.int64)  # model_version of each row's estimate; −1: none yet
        self._arrived = np.zeros(0, dtype=bool)  # the row's image arrived after the last VAE update (π = 1)

    def __len__(self) -> int:
        return len(self._log_densities)

    @property
    def log_densities(self) -> np.ndarray:
        """The cached log q̂ of every row (read-only view)."""
        view = self._log_densities.view()
        view.flags.writeable = False
        return view

    def model_updated(self) -> None:
        """The VAE changed: every cached estimate is now from an older model, every row predates it."""
        self.model_version += 1
        self._arrived[:] = False

    def mark_stale(self, rows: np.ndarray) -> None:
        """Rows whose image was replaced (a full buffer overwrote them): estimated again at the next refresh."""
        rows = np.asarray(rows, dtype=np.int64)
        if np.any((rows < 0) | (rows >= len(self))):
            raise ValueError(f"rows must index the {len(self)} cached rows, got {rows.tolist()}")
        self._estimated_at[rows] = -1
        self._arrived[rows] = True

    def _grow_to(self, images: np.ndarray) -> None:
        if len(images) < len(self):
            raise ValueError(
                f"the store has {len(images)} rows but the cache already holds {len(self)}: rows are only "
                "ever appended (replaced rows go through mark_stale)"
            )
        new = len(images) - len(self)
        self._log_densities = np.concatenate([self._log_densities, np.zeros(new)])
        self._estimated_at = np.concatenate([self._estimated_at, np.full(new, -1, dtype=np.int64)])
        self._arrived = np.concatenate([self._arrived, np.ones(new, dtype=bool)])

    def _estimate(self, images: np.ndarray, rows: np.ndarray, generator: torch.Generator) -> np.ndarray:
        for start in range(0, len(rows), self.batch_size):  # gathers one batch of images at a time, not the store
            batch = rows[start : start + self.batch_size]
            self._log_densities[batch] = image_log_densities(
                self.model,
                images[batch],
                generator,
                num_latents=self.num_latents,
                posterior_std=self.posterior_std,
                batch_size=self.batch_size,
                device=self.device,
            )
        self._estimated_at[rows] = self.model_version
        return rows

    def refresh(self, images: np.ndarray, generator: torch.Generator) -> np.ndarray:
        """Bring the cache up to the store's rows ``images`` (n, H, W, 3) uint8 by the refresh policy; returns the rows
        estimated, in increasing order."""
        self._grow_to(images)
        missing = np.flatnonzero(self._estimated_at < 0)
        older = np.flatnonzero((self._estimated_at >= 0) & (self._estimated_at < self.model_version))
        budget = math.ceil(self.refresh_fraction * len(self))
        chosen = older[torch.randperm(len(older), generator=generator).numpy()[:budget]]
        return self._estimate(images, np.sort(np.concatenate([missing, chosen])), generator)

    def recompute_all(self, images: np.ndarray, generator: torch.Generator) -> np.ndarray:
        """Estimate every row of ``images`` under the current VAE; returns the rows estimated (all of them)."""
        self._grow_to(images)
        return self._estimate(images, np.arange(len(self)), generator)

    def state_dict(self) -> dict[str, np.ndarray | int]:
        """The cache, so that a resumed run samples what the uninterrupted one would without re-estimating."""
        return {
            "model_version": self.model_version,
            "log_densities": self._log_densities.copy(),
            "estimated_at": self._estimated_at.copy(),
            "arrived": self._arrived.copy(),
        }

    def load_state_dict(self, state: dict[str, np.ndarray | int]) -> None:
        log_densities, estimated_at = np.asarray(state["log_densities"]), np.asarray(state["estimated_at"])
        if log_densities.shape != estimated_at.shape or log_densities.ndim != 1:
            raise ValueError(
                f"sampler state needs two equal 1-D arrays, got {log_densities.shape} and {estimated_at.shape}"
            )
        self.model_version = int(state["model_version"])
        self._log_densities = log_densities.astype(np.float64)
        self._estimated_at = estimated_at.astype(np.int64)
        self._arrived = np.asarray(state["arrived"], dtype=bool)

    def _check_estimated(self) -> None:
        if len(self) == 0:
            raise ValueError("the store is empty: refresh with at least one image first")
        if np.any(self._estimated_at < 0):
            raise ValueError("some rows have no density estimate yet: call refresh with the store's images first")

    def log_weights(self, rows: np.ndarray | None = None) -> np.ndarray:
        """log(q̂^α / π) of ``rows`` (default: all) estimated under the current VAE, −inf for the others (see the
        class docstring); SIR with these weights draws from p_skewed over the store."""
        self._check_estimated()
        current = self._estimated_at == self.model_version
        predating = ~self._arrived
        if not np.any(current):
            raise ValueError("no row is estimated under the current VAE: refresh after model_updated")
        fraction = np.count_nonzero(current & predating) / max(np.count_nonzero(predating), 1)
        inclusion = np.where(self._arrived, 1.0, fraction)
        with np.errstate(divide="ignore"):
            weights = np.where(current, self.alpha * self._log_densities - np.log(inclusion), -np.inf)
        return weights if rows is None else weights[rows]

    def log_probabilities(self) -> np.ndarray:
        """log p_skewed of every cached row: ``log_weights`` normalised (−inf for rows of an older VAE)."""
        return normalised_log_weights(self.log_weights())

    def sample(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """SIR: ``n`` row indices drawn with replacement from p_skewed, (n,)."""
        return sample_log_weights(self.log_weights(), n, rng)


def normalised_log_weights(log_weights: np.ndarray) -> np.ndarray:
    """log softmax of ``log_weights`` (n,), float64; −inf entries (rows left out) stay −inf."""
    log_weights = np.asarray(log_weights, dtype=np.float64)
    if log_weights.ndim != 1 or not np.any(np.isfinite(log_weights)):
        raise ValueError(f"log_weights must be a 1-D array with a finite entry, got shape {log_weights.shape}")
    shifted = log_weights - log_weights[np.isfinite(log_weights)].max()
    return shifted - np.log(np.sum(np.exp(shifted)))


def sample_log_weights(log_weights: np.ndarray, n: int, rng: np.random.Generator) -> np.ndarray:
    """``n`` indices drawn with replacement with probabilities ∝ exp(log_weights), (n,) int64."""
    if int(n) != n or n < 0:
        raise ValueError(f"n must be a non-negative integer, got {n!r}")
    probabilities = np.exp(normalised_log_weights(log_weights))
    return rng.choice(len(probabilities), size=int(n), replace=True, p=probabilities / probabilities.sum())


def grid_entropy(points: np.ndarray, low: np.ndarray, high: np.ndarray, bins: int | np.ndarray) -> float:
    """Entropy in nats of the histogram of ``points`` (n, d) on the grid of ``bins`` equal cells per axis over the box
    [low, high] (a point on the upper edge is in the last cell): log(cells) for one point per cell, 0 for one point."""
    points = np.asarray(points, dtype=np.float64)
    if points.ndim != 2 or len(points) == 0:
        raise ValueError(f"points must be a non-empty (n, d) array, got shape {points.shape}")
    low, high = (np.broadcast_to(np.asarray(bound, np.float64), points.shape[1:]) for bound in (low, high))
    bins = np.broadcast_to(np.asarray(bins), points.shape[1:])
    if not np.all(high > low):
        raise ValueError(f"high must exceed low on every axis, got low {low.tolist()}, high {high.tolist()}")
    if not np.issubdtype(bins.dtype, np.integer) or np.any(bins < 1):
        raise ValueError(f"bins must be positive integers, got {bins.tolist()}")
    if np.any((points < low) | (points > high)):
        raise ValueError("every point must lie inside the grid [low, high]")
    cells = np.minimum(((points - low) / (high - low) * bins).astype(np.int64), bins - 1)
    _, counts = np.unique(np.ravel_multi_index(cells.T, bins), return_counts=True)
    # −Σ (c/n) log(c/n) = log n − Σ c log c / n: exactly 0.0 (not −0.0) for a single point
    return float(np.log(len(points)) - np.sum(counts * np.log(counts)) / len(points))
