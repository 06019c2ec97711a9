"""RIG's Alg. 2 steps 1-3 on the visual tasks: random-policy images, VAE pretraining, the fitted latent prior."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from goalbench.baselines.core.images import (
    OrnsteinUhlenbeckNoise,
    collect_random_images,
    fit_latent_prior,
    pretrain_vae,
)
from goalbench.baselines.core.vae import ConvVAE, images_to_tensor
from rendering import requires_gl


def test_ou_noise_is_seeded_and_has_its_stationary_spread():
    rng = np.random.default_rng(0)
    noise = OrnsteinUhlenbeckNoise(2)
    draws = np.array([noise.sample(rng) for _ in range(40_000)])[1000:]
    # Stationary variance of x' = (1 − θ) x + σ ε: σ² / (1 − (1 − θ)²).
    assert draws.var(axis=0) == pytest.approx([0.09 / (1 - 0.85**2)] * 2, rel=0.1)
    assert abs(np.corrcoef(draws[:-1, 0], draws[1:, 0])[0, 1] - 0.85) < 0.02  # correlated in time
    again = OrnsteinUhlenbeckNoise(2)
    first = again.sample(np.random.default_rng(5))
    again.reset()
    np.testing.assert_array_equal(again.sample(np.random.default_rng(5)), first)


@requires_gl
def test_random_images_are_seeded_and_show_objects_in_many_places():
    images = collect_random_images("goalbench/VisualPusher-smoke-v1", 30, seed=0, reset_every=10)
    assert images.shape == (30, 84, 84, 3) and images.dtype == np.uint8
    np.testing.assert_array_equal(
        images, collect_random_images("goalbench/VisualPusher-smoke-v1", 30, seed=0, reset_every=10)
    )
    starts = images[::10].astype(float)  # one image per reset to a sampled goal state: the puck moved
    assert min(np.abs(starts[i] - starts[j]).mean() for i in range(3) for j in range(i)) > 1.0
    with pytest.raises(ValueError, match="not an image task"):
        collect_random_images("goalbench/SawyerReachXY-smoke-v1", 5, seed=0)


@requires_gl
def test_pretraining_lowers_the_loss_and_the_prior_is_the_spread_of_the_encodings():
    images = collect_random_images("goalbench/VisualReacher-smoke-v1", 100, seed=1, reset_every=20)  # Reacher's 100
    generator = torch.Generator().manual_seed(0)
    vae = ConvVAE(48, 4, decoder_std=0.1, generator=generator)
    result = pretrain_vae(vae, images, beta=5.0, batches=150, batch_size=32, generator=generator)
    assert result.losses.shape == (150,) and np.isfinite(result.test_loss)
    assert result.losses[-10:].mean() < 0.5 * result.losses[:10].mean()
    mean, std = fit_latent_prior(vae, images)
    with torch.no_grad():
        encodings = vae.encode(images_to_tensor(images))[0].numpy()
    np.testing.assert_allclose(mean, encodings.mean(axis=0), rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(std, encodings.std(axis=0, ddof=1), rtol=1e-4, atol=1e-6)
    assert mean.shape == std.shape == (4,) and np.all(std > 0)
