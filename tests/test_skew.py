"""Skew-Fit's skew step (baselines/core/skew.py): density estimate, skew weights, SIR, the density cache, entropy."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from goalbench.baselines.core.skew import (
    SkewedSampler,
    grid_entropy,
    image_log_densities,
    log_density,
    sample_skewed,
    skew_log_probabilities,
)
from goalbench.baselines.core.vae import ConvVAE, images_to_tensor

SHAPE = (3, 2, 2)  # (C, H, W) of the stub models' inputs
PIXELS = 12


class LinearGaussianModel(torch.nn.Module):
    """x = W z + b + ε, z ~ N(0, I), ε ~ N(0, σ² I), with orthogonal columns of W, so the exact posterior is a
    diagonal Gaussian: the encoder returns it, and q(x) = N(x; b, W Wᵀ + σ² I) in closed form."""

    def __init__(self, latent_dim: int = 3, decoder_std: float = 0.5) -> None:
        super().__init__()
        generator = torch.Generator().manual_seed(0)
        basis, _ = torch.linalg.qr(torch.randn(PIXELS, latent_dim, generator=generator, dtype=torch.float64))
        self.weight = basis * torch.tensor([2.0, 1.0, 0.5], dtype=torch.float64)[:latent_dim]
        self.bias = torch.rand(PIXELS, generator=generator, dtype=torch.float64)
        self.decoder_std = decoder_std

    def encode(self, x):
        precision = 1.0 + torch.sum(self.weight**2, dim=0) / self.decoder_std**2  # diagonal: WᵀW is diagonal
        mean = (x.reshape(len(x), -1) - self.bias) @ self.weight / self.decoder_std**2 / precision
        return mean, torch.broadcast_to(-torch.log(precision), mean.shape)

    def decode(self, z):
        return (z @ self.weight.T + self.bias).reshape(*z.shape[:-1], *SHAPE)

    def exact_log_density(self, x):
        covariance = self.weight @ self.weight.T + self.decoder_std**2 * torch.eye(PIXELS, dtype=torch.float64)
        return torch.distributions.MultivariateNormal(self.bias, covariance).log_prob(x.reshape(len(x), -1))


class ModeModel:
    """q(x) = Σ_k f_k N(x; mode_k, σ² I): a 1-D latent whose prior quantile picks mode k with probability f_k. The
    encoder returns the prior, so the importance weights are p(x|z) and q̂ is unbiased for the mixture."""

    decoder_std = 0.1

    def __init__(self, modes: torch.Tensor, frequencies: list[float]) -> None:
        self.modes = modes
        self.edges = torch.distributions.Normal(0.0, 1.0).icdf(torch.tensor(np.cumsum(frequencies)[:-1]).float())

    def encode(self, x):
        return torch.zeros(len(x), 1), torch.zeros(len(x), 1)

    def decode(self, z):
        return self.modes[torch.bucketize(z[..., 0], self.edges)]


def mode_images(counts: list[int]) -> tuple[np.ndarray, np.ndarray]:
    """uint8 images (sum(counts), 2, 2, 3): mode k (uniform grey 0, 128, 255, ...) repeated counts[k] times."""
    levels = np.linspace(0, 255, len(counts)).round().astype(np.uint8)
    labels = np.repeat(np.arange(len(counts)), counts)
    return np.broadcast_to(levels[labels, None, None, None], (len(labels), 2, 2, 3)).copy(), labels


def unbalanced_mode_model(counts: list[int]) -> tuple[ModeModel, np.ndarray, np.ndarray]:
    images, labels = mode_images(counts)
    modes = images_to_tensor(mode_images([1] * len(counts))[0])
    return ModeModel(modes, [count / sum(counts) for count in counts]), images, labels


def test_importance_sampled_density_is_exact_with_the_exact_posterior():
    model = LinearGaussianModel()
    x = torch.rand(5, *SHAPE, generator=torch.Generator().manual_seed(1), dtype=torch.float64)
    estimate = log_density(model, x, torch.Generator().manual_seed(2), num_latents=1)  # every weight equals q(x)
    torch.testing.assert_close(estimate, model.exact_log_density(x))


def test_importance_sampled_density_converges_with_a_fixed_variance_proposal():
    model = LinearGaussianModel()
    x = torch.rand(20, *SHAPE, generator=torch.Generator().manual_seed(1), dtype=torch.float64)
    exact = model.exact_log_density(x)
    errors = [
        torch.mean(
            torch.abs(log_density(model, x, torch.Generator().manual_seed(3), num_latents=n, posterior_std=0.5) - exact)
        ).item()
        for n in (1, 30, 30_000)
    ]
    assert errors[0] > errors[1] > errors[2]
    assert errors[2] < 0.01


def test_density_matches_the_conv_vae_own_estimate_and_likelihood():
    vae = ConvVAE(48, 16, generator=torch.Generator().manual_seed(0))
    images = np.random.default_rng(0).integers(0, 256, size=(5, 48, 48, 3), dtype=np.uint8)
    ours = image_log_densities(vae, images, torch.Generator().manual_seed(4), batch_size=5)  # one batch: same noise
    theirs = vae.log_density(images_to_tensor(images), torch.Generator().manual_seed(4))
    np.testing.assert_allclose(ours, theirs.double().numpy(), rtol=1e-6)


def test_over_represented_images_get_lower_weight_and_sir_evens_out_the_modes():
    counts = [80, 15, 5]
    model, images, labels = unbalanced_mode_model(counts)
    log_q = image_log_densities(model, images, torch.Generator().manual_seed(0), num_latents=4000)
    log_p = skew_log_probabilities(log_q, alpha=-1.0)
    per_mode = [log_p[labels == k].mean() for k in range(3)]
    assert per_mode[0] < per_mode[1] < per_mode[2]
    drawn = sample_skewed(log_q, -1.0, 30_000, np.random.default_rng(0))
    frequencies = np.bincount(labels[drawn], minlength=3) / len(drawn)
    np.testing.assert_allclose(frequencies, 1 / 3, atol=0.04)  # the data's frequencies are 0.80, 0.15, 0.05


def test_alpha_zero_samples_uniformly():
    log_q = np.array([-1e4, -2e4, -3.0, 0.0])
    np.testing.assert_allclose(np.exp(skew_log_probabilities(log_q, 0.0)), 0.25)
    drawn = sample_skewed(log_q, 0.0, 40_000, np.random.default_rng(1))
    np.testing.assert_allclose(np.bincount(drawn) / len(drawn), 0.25, atol=0.01)


def test_weights_are_normalised_in_log_space_for_image_scale_densities():
    log_q = np.array([-20_000.0, -20_001.0, -20_003.0])  # q^α alone would overflow
    probabilities = np.exp(skew_log_probabilities(log_q, -1.0))
    np.testing.assert_allclose(probabilities, np.exp([0.0, 1.0, 3.0]) / np.exp([0.0, 1.0, 3.0]).sum())


def test_sampling_is_determined_by_the_generators():
    model, images, _ = unbalanced_mode_model([6, 3, 1])

    def draw(torch_seed: int, numpy_seed: int) -> np.ndarray:
        sampler = SkewedSampler(model, alpha=-1.0, num_latents=50)
        sampler.refresh(images, torch.Generator().manual_seed(torch_seed))
        return sampler.sample(200, np.random.default_rng(numpy_seed))

    np.testing.assert_array_equal(draw(0, 0), draw(0, 0))
    assert not np.array_equal(draw(0, 0), draw(0, 1))
    assert not np.array_equal(draw(0, 0), draw(1, 0))


def test_cache_refresh_estimates_new_stale_and_a_random_share_of_older_rows():
    model, images, _ = unbalanced_mode_model([10, 10])
    generator = torch.Generator().manual_seed(0)
    sampler = SkewedSampler(model, alpha=-1.0, num_latents=20, refresh_fraction=0.25, batch_size=3)
    np.testing.assert_array_equal(sampler.refresh(images[:8], generator), np.arange(8))
    first = sampler.log_densities.copy()
    assert sampler.refresh(images[:8], generator).size == 0  # nothing new, same VAE: nothing to do
    np.testing.assert_array_equal(sampler.refresh(images[:12], generator), np.arange(8, 12))
    np.testing.assert_array_equal(sampler.log_densities[:8], first)

    sampler.model_updated()  # 12 rows from an older VAE; a quarter of the cache = 3 rows a refresh, at random
    done = set(sampler.refresh(images[:12], generator).tolist())
    assert len(done) == 3 and done <= set(range(12))
    sampler.mark_stale(np.array([10]))
    second = set(sampler.refresh(images[:12], generator).tolist())
    assert 10 in second and len(second - {10}) == 3 and not (second - {10}) & done
    estimated = done | second
    third = set(sampler.refresh(images[:16], generator).tolist())
    assert {12, 13, 14, 15} <= third and len(third - {12, 13, 14, 15}) == 4
    estimated |= third
    rest = set(sampler.refresh(images[:16], generator).tolist())
    assert estimated | rest == set(range(16)) and not estimated & rest
    assert sampler.refresh(images[:16], generator).size == 0

    sampler.model_updated()
    np.testing.assert_array_equal(sampler.recompute_all(images, generator), np.arange(20))
    assert sampler.refresh(images, generator).size == 0
    assert len(sampler) == 20 and len(sampler.sample(5, np.random.default_rng(0))) == 5


def test_p_skewed_uses_only_the_current_vae_and_weights_the_subset_it_has_re_estimated():
    model, images, labels = unbalanced_mode_model([60, 30, 10])
    generator = torch.Generator().manual_seed(1)
    sampler = SkewedSampler(model, alpha=-1.0, num_latents=50, refresh_fraction=0.4)
    sampler.refresh(images[:80], generator)
    sampler.model_updated()
    with pytest.raises(ValueError, match="current VAE"):
        sampler.sample(4, np.random.default_rng(0))
    re_estimated = sampler.refresh(images, generator)  # 20 arrived rows plus 40 of the 80 that predate the update
    arrived = np.arange(80, 100)
    assert set(arrived) <= set(re_estimated) and len(re_estimated) == 60
    weights = sampler.log_weights()
    old = np.setdiff1d(np.arange(80), re_estimated)
    assert np.all(np.isneginf(weights[old]))  # never an estimate of the older VAE
    kept = np.setdiff1d(re_estimated, arrived)
    np.testing.assert_allclose(weights[kept], -sampler.log_densities[kept] - np.log(40 / 80))
    np.testing.assert_allclose(weights[arrived], -sampler.log_densities[arrived])
    # Resampling from the re-estimated half targets p_skewed over the whole store: the modes come out near even.
    full = SkewedSampler(model, alpha=-1.0, num_latents=50)
    full.refresh(images, torch.Generator().manual_seed(2))
    target = np.bincount(labels[full.sample(40_000, np.random.default_rng(3))], minlength=3) / 40_000
    drawn = np.bincount(labels[sampler.sample(40_000, np.random.default_rng(4))], minlength=3) / 40_000
    np.testing.assert_allclose(drawn, target, atol=0.08)
    state = sampler.state_dict()
    restored = SkewedSampler(model, alpha=-1.0, num_latents=50, refresh_fraction=0.4)
    restored.load_state_dict(state)
    np.testing.assert_array_equal(restored.log_weights(), weights)


def test_grid_entropy():
    centres = (np.stack(np.meshgrid(np.arange(11), np.arange(11)), axis=-1).reshape(-1, 2) + 0.5) / 11
    assert grid_entropy(centres, 0.0, 1.0, 11) == pytest.approx(math.log(121))
    assert grid_entropy(np.array([[0.3, 0.7]]), 0.0, 1.0, 11) == 0.0
    assert grid_entropy(np.array([[0.0, 0.0], [1.0, 1.0]]), [0.0, 0.0], [1.0, 1.0], [2, 3]) == pytest.approx(
        math.log(2)
    )  # the upper edge belongs to the last cell
    assert grid_entropy(np.repeat(centres[:2], [3, 1], axis=0), 0.0, 1.0, 11) == pytest.approx(
        -(0.75 * math.log(0.75) + 0.25 * math.log(0.25))
    )


def test_bad_inputs_raise_clear_errors():
    model, images, _ = unbalanced_mode_model([2, 2])
    x = images_to_tensor(images)
    with pytest.raises(ValueError, match="alpha"):
        skew_log_probabilities(np.zeros(3), 0.5)
    with pytest.raises(ValueError, match="alpha"):
        SkewedSampler(model, alpha=1.0)
    with pytest.raises(ValueError, match="num_latents"):
        log_density(model, x, torch.Generator(), num_latents=0)
    with pytest.raises(ValueError, match="num_latents"):
        SkewedSampler(model, alpha=-1.0, num_latents=0)
    with pytest.raises(ValueError, match="posterior_std"):
        log_density(model, x, torch.Generator(), posterior_std=0.0)
    with pytest.raises(ValueError, match="refresh_fraction"):
        SkewedSampler(model, alpha=-1.0, refresh_fraction=0.0)
    with pytest.raises(ValueError, match="non-empty"):
        sample_skewed(np.zeros(0), -1.0, 4, np.random.default_rng(0))
    sampler = SkewedSampler(model, alpha=-1.0)
    with pytest.raises(ValueError, match="store is empty"):
        sampler.sample(4, np.random.default_rng(0))
    sampler.refresh(images, torch.Generator())
    with pytest.raises(ValueError, match="only ever appended"):
        sampler.refresh(images[:2], torch.Generator())
    sampler.mark_stale(np.array([0]))
    with pytest.raises(ValueError, match="refresh"):
        sampler.sample(4, np.random.default_rng(0))
    with pytest.raises(ValueError, match="index"):
        sampler.mark_stale(np.array([4]))
    with pytest.raises(ValueError, match="inside the grid"):
        grid_entropy(np.array([[1.5, 0.5]]), 0.0, 1.0, 11)
    with pytest.raises(ValueError, match="non-empty"):
        grid_entropy(np.zeros((0, 2)), 0.0, 1.0, 11)
    with pytest.raises(ValueError, match="bins"):
        grid_entropy(np.array([[0.5, 0.5]]), 0.0, 1.0, 0)
