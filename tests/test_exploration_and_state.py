"""Exploration noise objects (``baselines/core/exploration.py``) and declarative method state
(``baselines/core/state.py``)."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from goalbench.baselines.core.exploration import (
    GaussianActionNoise,
    OrnsteinUhlenbeckActionNoise,
    OrnsteinUhlenbeckNoise,
)
from goalbench.baselines.core.networks import DeterministicActor
from goalbench.baselines.core.offpolicy import OffPolicyGoalMethod
from goalbench.baselines.core.state import checkpoint_attributes, load_attributes, save_attributes
from goalbench.baselines.rig import RIG

LOW, HIGH = np.array([-1.0, -2.0], dtype=np.float32), np.array([1.0, 0.5], dtype=np.float32)


def actor() -> DeterministicActor:
    return DeterministicActor(3, 2, LOW, HIGH, (8,), generator=torch.Generator().manual_seed(0))


def test_gaussian_noise_is_clipped_into_the_box_and_zero_noise_draws_nothing():
    bounded, action = actor(), torch.zeros(500, 2)
    generator = torch.Generator().manual_seed(1)
    noisy = GaussianActionNoise(3.0)(action, bounded, generator)
    assert torch.all(noisy >= torch.as_tensor(LOW)) and torch.all(noisy <= torch.as_tensor(HIGH))
    assert torch.all(noisy.min(dim=0).values == torch.as_tensor(LOW))  # σ = 3 half ranges: the bounds are hit
    state = generator.get_state()
    assert GaussianActionNoise(0.0)(action, bounded, generator) is action
    assert torch.equal(generator.get_state(), state)
    with pytest.raises(ValueError, match="std >= 0"):
        GaussianActionNoise(-0.1)


def test_ornstein_uhlenbeck_noise_follows_the_process_restarts_and_round_trips():
    rng, reference_rng = np.random.default_rng(3), np.random.default_rng(3)
    noise = OrnsteinUhlenbeckActionNoise(LOW, HIGH, 0.15, 0.3, rng)
    reference = OrnsteinUhlenbeckNoise(2, 0.15, 0.3)
    mean = torch.full((1, 2), 0.2)
    for _ in range(5):
        expected = np.clip(mean[0].numpy() + reference.sample(reference_rng), LOW, HIGH).astype(np.float32)
        np.testing.assert_array_equal(noise(mean, actor(), None)[0].numpy(), expected)
    saved = noise.state_dict()
    assert np.any(saved["state"] != 0)
    noise.reset()
    assert np.all(noise.process.state == 0)
    noise.load_state_dict(saved)
    np.testing.assert_array_equal(noise.process.state, saved["state"])


def test_checkpoint_attributes_collect_every_class_once_base_first():
    names = checkpoint_attributes(RIG)
    base = OffPolicyGoalMethod.checkpoint_attributes
    assert names[: len(base)] == base and "vae" in names and "goal_reward.prior_mean" in names
    assert len(set(names)) == len(names)


class Owner:
    def __init__(self) -> None:
        self.count, self.scale, self.flag = 0, 0.0, False
        self.values = np.zeros(3, dtype=np.float32)
        self.rng = np.random.default_rng(0)
        self.generator = torch.Generator().manual_seed(0)
        self.module = torch.nn.Linear(2, 1)
        self.noise = OrnsteinUhlenbeckNoise(2)
        self.nothing = None


NAMES = ("count", "scale", "flag", "values", "rng", "generator", "module", "noise.state", "nothing")


def test_saved_attributes_are_copies_and_load_back_with_their_types():
    owner = Owner()
    owner.count, owner.scale, owner.flag = 3, 0.5, True
    owner.values[:] = [1, 2, 3]
    owner.noise.sample(owner.rng)
    saved = save_attributes(owner, NAMES)
    draws = owner.rng.random(2)
    torch.nn.init.zeros_(owner.module.weight)
    owner.values[:] = 0  # changing the owner afterwards leaves the saved state as it was
    fresh = Owner()
    load_attributes(fresh, NAMES, saved)
    assert (fresh.count, fresh.scale, fresh.flag) == (3, 0.5, True) and type(fresh.count) is int
    assert fresh.values.dtype == np.float32 and list(fresh.values) == [1, 2, 3]
    np.testing.assert_array_equal(fresh.rng.random(2), draws)
    assert torch.equal(fresh.module.weight, saved["module"]["weight"]) and not torch.all(fresh.module.weight == 0)
    np.testing.assert_array_equal(fresh.noise.state, saved["noise.state"])


def test_loading_names_every_missing_or_unexpected_key_and_a_none_mismatch():
    saved = save_attributes(Owner(), NAMES)
    with pytest.raises(ValueError, match=r"missing \['count'\], unexpected \['extra'\]"):
        load_attributes(Owner(), NAMES, {**{k: v for k, v in saved.items() if k != "count"}, "extra": 1})
    with pytest.raises(ValueError, match="state has 'nothing'.*config mismatch"):
        load_attributes(Owner(), NAMES, {**saved, "nothing": 1})
