"""The convolutional β-VAE of the visual tasks: shapes at 48 and 84 px, seeded construction, it learns images; RIG's
three image models have the ``Representation`` interface."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from goalbench.baselines.core.vae import (
    ConvAutoencoder,
    ConvVAE,
    Representation,
    SpatialAutoencoder,
    images_to_tensor,
)


def square_images(n: int, size: int, seed: int) -> np.ndarray:
    """Synthetic task-like images: a bright square at a random place on a dark background, uint8 (n, H, W, 3)."""
    rng = np.random.default_rng(seed)
    images = np.full((n, size, size, 3), 30, dtype=np.uint8)
    for image, (row, column) in zip(images, rng.integers(0, size - 8, size=(n, 2))):
        image[row : row + 8, column : column + 8] = (230, 60, 40)
    return images


@pytest.mark.parametrize("size,code", [(48, (64, 3, 3)), (84, (64, 6, 6))])
def test_shapes_round_trip_at_the_thesis_resolutions(size, code):
    vae = ConvVAE(size, 4, generator=torch.Generator().manual_seed(0))
    assert vae._code_shape == code
    x = images_to_tensor(square_images(5, size, 0))
    assert x.shape == (5, 3, size, size) and 0.0 <= float(x.min()) and float(x.max()) <= 1.0
    mean, log_var = vae.encode(x)
    assert mean.shape == log_var.shape == (5, 4)
    assert vae.decode(mean).shape == (5, 3, size, size)
    assert vae.sample(2, torch.Generator().manual_seed(1)).shape == (2, 3, size, size)
    assert vae.log_density(x, torch.Generator().manual_seed(2), num_latents=3).shape == (5,)


def test_construction_is_seeded_and_bad_layouts_are_explained():
    first, second = (ConvVAE(48, 4, generator=torch.Generator().manual_seed(7)) for _ in range(2))
    for a, b in zip(first.parameters(), second.parameters(), strict=True):
        torch.testing.assert_close(a, b)
    with pytest.raises(ValueError, match="into 47 px images, not 48"):
        ConvVAE(48, 4, decoder_kernels=(3, 3, 5), generator=torch.Generator())
    with pytest.raises(ValueError, match="uint8 arrays of shape"):
        images_to_tensor(np.zeros((2, 48, 48, 3), dtype=np.float32))


def test_it_learns_to_reconstruct_and_scores_seen_images_above_noise():
    generator = torch.Generator().manual_seed(0)
    vae = ConvVAE(48, 8, decoder_std=0.1, generator=generator)
    data = images_to_tensor(square_images(256, 48, 1))
    optimizer = torch.optim.Adam(vae.parameters(), lr=1e-3)
    before = float(vae.loss(data[:64], 1.0, torch.Generator().manual_seed(3)).detach())
    for _ in range(300):
        batch = data[torch.randint(0, len(data), (64,), generator=generator)]
        optimizer.zero_grad()
        vae.loss(batch, 1.0, generator).backward()
        optimizer.step()
    after = float(vae.loss(data[:64], 1.0, torch.Generator().manual_seed(3)).detach())
    assert after < 0.5 * before, (before, after)
    noise = torch.rand((16, 3, 48, 48), generator=torch.Generator().manual_seed(4))
    seen = vae.log_density(data[:16], torch.Generator().manual_seed(5)).mean()
    assert float(seen) > float(vae.log_density(noise, torch.Generator().manual_seed(5)).mean())


@pytest.mark.parametrize(
    "representation,reconstruction",
    [(ConvVAE, (3, 48, 48)), (ConvAutoencoder, (3, 48, 48)), (SpatialAutoencoder, (1, 12, 12))],
)
def test_rigs_representations_have_the_interface_its_loop_uses(representation, reconstruction):
    model = representation(48, 4, decoder_std=1.0, generator=torch.Generator().manual_seed(0))  # RIG's call
    assert isinstance(model, Representation)
    x = images_to_tensor(square_images(5, 48, 0))
    mean, log_var = model.encode(x)
    assert mean.shape == log_var.shape == (5, 4)
    if representation is not ConvVAE:  # the deterministic codes
        assert torch.equal(log_var, torch.zeros_like(log_var))
    assert model.decode(mean).shape == (5, *reconstruction)
    loss = model.loss(x, 0.01, torch.Generator().manual_seed(1))
    assert loss.shape == () and torch.isfinite(loss)
    loss.backward()
    assert all(parameter.grad is not None for parameter in model.parameters())


def test_a_module_without_encode_decode_and_loss_is_not_a_representation():
    assert not isinstance(torch.nn.Linear(2, 2), Representation)


def test_the_bernoulli_decoder_scores_pixels_by_binary_cross_entropy():
    vae = ConvVAE(48, 4, likelihood="bernoulli", generator=torch.Generator().manual_seed(0))
    x = images_to_tensor(square_images(3, 48, 0))
    mean, log_var = vae.encode(x)
    z = mean + torch.exp(0.5 * log_var) * torch.randn(mean.shape, generator=torch.Generator().manual_seed(5))
    logits = vae.decoder(z)
    bce = torch.nn.functional.binary_cross_entropy_with_logits(logits, x, reduction="none").flatten(1).sum(1)
    kl = 0.5 * (log_var.exp() + mean**2 - 1 - log_var).sum(1)
    expected = (bce + 2.0 * kl).mean()
    torch.testing.assert_close(vae.loss(x, 2.0, torch.Generator().manual_seed(5)), expected)
    decoded = vae.decode(mean)
    torch.testing.assert_close(decoded, torch.sigmoid(vae.decoder(mean)))
    assert 0.0 <= float(decoded.min()) and float(decoded.max()) <= 1.0
    assert vae.log_density(x, torch.Generator().manual_seed(2), num_latents=3).shape == (3,)
    with pytest.raises(ValueError, match=r"likelihood must be one of \['gaussian', 'bernoulli'\], got 'mse'"):
        ConvVAE(48, 4, likelihood="mse", generator=torch.Generator())
