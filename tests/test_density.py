"""The density evaluator's own estimator (``benchmark/density.py``) gives the numbers the door-density protocol gave
before it had one (``baselines/core/skew.py``'s estimate at 93d8baf), on fixed inputs: a small fixed model, fixed
images, the protocol's seed and sample count."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from goalbench.benchmark.density import ImportanceSampledDensity
from goalbench.benchmark.door_density import _DENSITY_BATCH, ESTIMATORS, NUM_LATENTS, DoorDensityProtocol

# log q̂ of the 12 images below, as the door-density protocol computed them at 93d8baf (skew.image_log_densities).
PINNED = np.array(
    [
        -90.47117614746094,
        -80.39847564697266,
        -74.02130889892578,
        -88.58842468261719,
        -76.15615844726562,
        -82.56905364990234,
        -75.2247543334961,
        -71.32595825195312,
        -72.51016998291016,
        -84.09337615966797,
        -79.67235565185547,
        -93.64042663574219,
    ]
)


class LinearGaussianModel(torch.nn.Module):
    """A Gaussian-latent model with fixed linear encoder and decoder (12×12 images, 4 latents)."""

    decoder_std = 0.3

    def __init__(self) -> None:
        super().__init__()
        weights = np.random.default_rng(0).standard_normal((3 * 12 * 12, 8)) * 0.02
        self.encoder = torch.nn.Parameter(torch.as_tensor(weights, dtype=torch.float32))
        self.decoder = torch.nn.Parameter(torch.as_tensor(weights[:, :4].T * 10.0, dtype=torch.float32))

    def encode(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        statistics = x.reshape(len(x), -1) @ self.encoder
        return statistics[:, :4], statistics[:, 4:] - 1.0

    def decode(self, z: torch.Tensor) -> torch.Tensor:
        return torch.sigmoid(z @ self.decoder).reshape(len(z), 3, 12, 12)


def _images() -> np.ndarray:
    return np.random.default_rng(1).integers(0, 256, size=(12, 12, 12, 3), dtype=np.uint8)


def _log_densities(estimator: ImportanceSampledDensity) -> np.ndarray:
    generator = torch.Generator().manual_seed(DoorDensityProtocol.seed)
    return estimator.log_densities(LinearGaussianModel(), _images(), generator, "cpu")


def test_the_evaluators_estimator_gives_the_numbers_of_before_it_had_its_own():
    estimator = ESTIMATORS[DoorDensityProtocol.version]
    assert (estimator.version, estimator.num_latents, estimator.batch_size) == (1, NUM_LATENTS, _DENSITY_BATCH)
    values = _log_densities(estimator)
    assert values.dtype == np.float64 and values.shape == (12,)
    np.testing.assert_allclose(values, PINNED, rtol=1e-6, atol=0)


def test_non_uint8_images_are_refused():
    with pytest.raises(ValueError, match="uint8"):
        ESTIMATORS[1].log_densities(LinearGaussianModel(), _images().astype(np.float32), torch.Generator(), "cpu")
