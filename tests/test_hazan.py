"""The Hazan et al. baseline: Skew-Fit's reward plus λ times the standardised entropy gradient −log q̂ of the next
state, read from Skew-Fit's density cache; zero before densities exist, resuming, bad configs."""

from __future__ import annotations

import numpy as np
import pytest
from goalbench.baselines.core.goal_proposers import BonusStatistics
from goalbench.baselines.core.latent_buffer import NextStates
from goalbench.baselines.hazan import Hazan, HazanConfig
from goalbench.benchmark.interfaces import make_config
from helpers import SKEWFIT_SMALL, assert_resume_equals_uninterrupted
from rendering import requires_gl

TASK = "goalbench/VisualReacher-smoke-v1"  # 48 px, horizon 15: 16 stored states per episode
SMALL = {**SKEWFIT_SMALL, "num_latents": 4}


def hazan(seed: int = 0, **overrides) -> Hazan:
    return Hazan(TASK, make_config(HazanConfig, {**SMALL, **overrides}), seed=seed)


def set_log_densities(method: Hazan, rows: np.ndarray, values: np.ndarray) -> None:
    state = method.vae_data.sampler.state_dict()
    state["log_densities"][rows] = values
    method.vae_data.sampler.load_state_dict(state)


@requires_gl
def test_hazan_reward_is_zero_before_densities_then_lower_for_denser_states_and_enters_the_reward():
    weight = 0.5
    method = hazan(bonus_weight=weight, start_skew_steps=45, vae_train_every=0)
    method.train(30)
    rows = method.buffer.state_rows()
    assert not method.vae_data.skew_started
    np.testing.assert_array_equal(method.bonus.hazan_reward(rows), 0.0)  # no density estimated yet
    diagnostics = method.train(15)
    assert method.vae_data.skew_started  # from the refresh after the episode that reached start_skew_steps
    rows = method.buffer.state_rows()
    log_densities = method.vae_data.sampler.log_densities[rows]
    assert diagnostics["hazan_log_density_mean"] == pytest.approx(log_densities.mean())
    assert diagnostics["hazan_log_density_std"] == pytest.approx(log_densities.std())

    # Half the states 10 nats denser: standardised, −1 for them and +1 for the others.
    dense, sparse = rows[::2], rows[1::2]
    set_log_densities(method, sparse, -9000.0)
    set_log_densities(method, dense, -8990.0)
    method.bonus.update_density_statistics()
    reward = method.bonus.hazan_reward(rows)
    np.testing.assert_allclose(method.bonus.hazan_reward(dense), -1.0)
    np.testing.assert_allclose(method.bonus.hazan_reward(sparse), 1.0)
    assert reward.mean() == pytest.approx(0.0, abs=1e-12)

    # A constructed batch: reward = −‖z′ − z_g‖ + λ·r_Hazan(s′).
    chosen = rows[[0, 1, 2, 7]]
    latents = method.buffer.latents_at(chosen).astype(np.float64)
    goals = np.zeros_like(latents)
    info = NextStates(np.zeros_like(latents), lambda: method.buffer.stored_images()[chosen], chosen)
    expected = -np.linalg.norm(latents, axis=1) + weight * np.array([-1.0, 1.0, -1.0, 1.0])
    np.testing.assert_allclose(method.goal_reward.compute_reward(latents, goals, info), expected, rtol=1e-12)

    # Sampled batches: the reward minus the latent distance is ±λ, both present.
    method.bonus.statistics = BonusStatistics()
    batch = method.buffer.sample(256, np.random.default_rng(0))
    bonus = batch.reward - (-np.linalg.norm(batch.next_achieved_goal - batch.desired_goal, axis=1))
    np.testing.assert_allclose(np.abs(bonus), weight, rtol=1e-4)
    assert (bonus > 0).any() and (bonus < 0).any()
    assert method.bonus.statistics.summary()["bonus_mean"] == pytest.approx(bonus.mean(), abs=1e-5)


@requires_gl
def test_training_after_the_skew_logs_the_bonus_share():
    method = hazan(start_skew_steps=15)
    method.train(30)
    diagnostics = method.train(30)
    for key in (
        "goal_reward_mean",
        "bonus_mean",
        "bonus_to_goal_reward_ratio",
        "bonus_to_goal_reward_std_ratio",
        "critic_loss",
    ):
        assert np.isfinite(diagnostics[key]), key
    assert diagnostics["bonus_to_goal_reward_std_ratio"] > 0  # densities differ between states


@requires_gl
def test_resuming_from_a_checkpoint_equals_the_uninterrupted_run():
    overrides = {"seed": 3, "start_skew_steps": 15, "density_refresh_fraction": 0.3}
    whole, resumed = assert_resume_equals_uninterrupted(lambda: hazan(**overrides), 30)
    np.testing.assert_array_equal(whole.vae_data.sampler.log_densities, resumed.vae_data.sampler.log_densities)
    assert (whole.bonus.log_density_mean, whole.bonus.log_density_std) == (
        resumed.bonus.log_density_mean,
        resumed.bonus.log_density_std,
    )


def test_defaults():
    config = HazanConfig()
    assert (config.bonus_weight, config.goal_source, config.alpha) == (0.1, "skewed", -1.0)
    assert Hazan.part("vae_training").estimates_densities


@pytest.mark.parametrize(
    "overrides, message",
    [
        ({"bonus_weight": -0.1}, "bonus_weight must be a finite number >= 0"),
        ({"bonus_weight": float("nan")}, "bonus_weight must be a finite number >= 0"),
        ({"alpha": 0.5}, "alpha must be a finite number <= 0"),
    ],
)
def test_bad_configs_are_refused(overrides, message):
    with pytest.raises(ValueError, match=message):
        make_config(HazanConfig, overrides)
