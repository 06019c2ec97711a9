"""Skew-Fit: RIG trained online with p_skewed (Alg. 9): skewed VAE batches and goals, the density cache kept up
with the buffer (new, overwritten and older rows), α = 0 as uniform sampling, resuming, the registry, bad configs."""

from __future__ import annotations

import copy

import numpy as np
import pytest
import torch
from goalbench.baselines.rig import RIG
from goalbench.baselines.skewfit import SkewFit, SkewFitConfig
from goalbench.benchmark.interfaces import make_config
from goalbench.benchmark.registry import load_method
from helpers import SKEWFIT_SMALL, evaluate_on_visual_reacher
from rendering import requires_gl

TASK = "goalbench/VisualReacher-smoke-v1"  # 48 px, horizon 15: 16 stored states per episode
SMALL = {**SKEWFIT_SMALL, "num_latents": 4, "td3": {"hidden_sizes": [32, 32], "batch_size": 32}}  # SAC by default


def skewfit(seed: int = 0, **overrides) -> RIG:
    return SkewFit(TASK, make_config(SkewFitConfig, {**SMALL, **overrides}), seed=seed)


def set_log_densities(method: RIG, rows: np.ndarray, values: np.ndarray) -> None:
    state = method.vae_data.sampler.state_dict()
    state["log_densities"][rows] = values
    method.vae_data.sampler.load_state_dict(state)


@requires_gl
def test_smoke_run_skews_after_the_start_and_draws_goals_from_stored_latents():
    method = skewfit(vae_train_every=0, start_skew_steps=45)  # an untrained VAE keeps the stored latents fixed
    method.train(30)
    assert not method.vae_data.skew_started  # no density estimated before start_skew_steps
    diagnostics = method.train(30)
    assert method.vae_data.skew_started and 0.0 < diagnostics["skew_time_share"] < 1.0
    rows = method.buffer.state_rows()
    assert len(rows) == 4 * 16 and len(method.vae_data.sampler) == len(method.buffer.stored_images())
    assert np.all(np.isfinite(method.vae_data.sampler.log_densities[rows]))
    stored_latents = method.buffer.latents_at(rows[: 3 * 16])  # the goal of episode 4 is a state of episodes 1-3
    goal = method.buffer._desired_goals[3, 0]
    assert np.any(np.all(stored_latents == goal, axis=1))
    assert np.isfinite(diagnostics["critic_loss"])
    recording = method.recording()
    assert recording["skewed_images"].shape == (8, 48, 48, 3) and recording["skewed_images"].dtype == np.uint8
    evaluate_on_visual_reacher(TASK, method)  # RIG's evaluator agent


@requires_gl
def test_vae_rounds_and_overwritten_slots_keep_the_density_cache_current():
    method = skewfit(buffer_capacity=60, start_skew_steps=0, density_refresh_fraction=0.01)  # 4 slots of 16 rows
    diagnostics = method.train(75)  # episode 5 overwrites slot 0, first estimated under VAE version 0
    assert (
        np.isfinite(diagnostics["vae_loss"]) and method.vae_data.sampler.model_version == 2
    )  # rounds at steps 30 and 60
    state = method.vae_data.sampler.state_dict()
    assert len(state["estimated_at"]) == 4 * 16 and np.all(state["estimated_at"] >= 0)
    assert (method.buffer.episodes_added - 1) % method.buffer.num_slots == 0
    np.testing.assert_array_equal(state["estimated_at"][:16], 2)  # all re-estimated; the rolling budget is 1 row
    assert np.any(state["estimated_at"] < 2)  # the rest is refreshed a row at a time


@requires_gl
def test_alpha_zero_is_uniform_and_vae_batches_are_resampled_from_p_skewed():
    uniform = skewfit(alpha=0.0, start_skew_steps=0, vae_train_every=0)
    uniform.train(30)
    rows, log_probabilities = uniform.vae_data.log_probabilities()
    np.testing.assert_allclose(log_probabilities, -np.log(len(rows)))

    method = skewfit(alpha=-1.0, start_skew_steps=0, vae_train_every=0)
    method.train(30)
    rows = method.buffer.state_rows()
    # Half the rows twice as probable under the model (an over-represented image): α = −1 halves their weight,
    # so they make up 1/3 of the resampled batches rather than their share of 1/2.
    dense = rows[::2]
    set_log_densities(method, rows, -5000.0)
    set_log_densities(method, dense, -5000.0 + np.log(2.0))
    state = copy.deepcopy(method.rng.bit_generator.state)
    images = method.vae_data.training_images(3000)
    method.rng.bit_generator.state = state
    drawn = method.vae_data.sample_rows(3000, method.rng)
    np.testing.assert_array_equal(images, method.buffer.stored_images()[drawn])  # VAE batches are SIR draws
    assert np.isin(drawn, rows).all()
    assert np.mean(np.isin(drawn, dense)) == pytest.approx(1 / 3, abs=0.03)


@requires_gl
def test_prior_goal_source_relabels_with_rigs_fitted_prior():
    method = skewfit(goal_source="prior", vae_train_every=0)
    method.train(15)
    state = copy.deepcopy(method.rng.bit_generator.state)
    goals = method.goal_reward.sample_goals(5, method.rng)
    method.rng.bit_generator.state = state
    expected = method.goal_reward.prior_mean + method.goal_reward.prior_std * method.rng.standard_normal((5, 4))
    np.testing.assert_array_equal(goals, expected)


@requires_gl
def test_resuming_with_td3_equals_the_uninterrupted_run():
    """Fig C.5's TD3 learner (the resume contract, tests/test_resume_contract.py, runs Skew-Fit with SAC)."""
    overrides = {"seed": 3, "start_skew_steps": 15, "density_refresh_fraction": 0.3, "learner": "td3"}
    whole = skewfit(**overrides)
    whole.train(30)
    whole.train(30)
    first = skewfit(**overrides)
    first.train(30)
    resumed = skewfit(**overrides)
    resumed.load_state_dict(first.state_dict())
    resumed.train(30)
    for a, b in zip(
        [*whole.learner.actor.parameters(), *whole.vae.parameters()],
        [*resumed.learner.actor.parameters(), *resumed.vae.parameters()],
    ):
        torch.testing.assert_close(a, b, rtol=0, atol=0)
    np.testing.assert_array_equal(whole.buffer._observations, resumed.buffer._observations)
    np.testing.assert_array_equal(whole.buffer._desired_goals, resumed.buffer._desired_goals)
    np.testing.assert_array_equal(whole.vae_data.sampler.log_densities, resumed.vae_data.sampler.log_densities)


def test_registry_and_defaults():
    assert load_method("skew-fit") is SkewFit
    config = SkewFitConfig()
    assert (config.learner, config.pretrain_images, config.alpha, config.goal_source, config.start_skew_steps) == (
        "sac",
        0,
        -1.0,
        "skewed",
        5_000,
    )


@pytest.mark.parametrize(
    "overrides, message",
    [
        ({"alpha": 0.5}, "alpha must be a finite number <= 0"),
        ({"goal_source": "vae"}, "unknown Skew-Fit goal_source 'vae'"),
        ({"start_skew_steps": -1}, "start_skew_steps must be >= 0"),
        ({"density_refresh_fraction": 0.0}, "density_refresh_fraction"),
        ({"num_latents": 0}, "num_latents must be a positive integer"),
        ({"posterior_std": -1.0}, "posterior_std"),
        ({"learner": "ddpg"}, "SkewFitConfig supports learners \\['sac', 'td3'\\]"),
    ],
)
def test_bad_configs_are_refused(overrides, message):
    with pytest.raises(ValueError, match=message):
        make_config(SkewFitConfig, overrides)


@requires_gl
def test_schedule_two_trains_the_vae_less_often_after_its_switch(monkeypatch):
    method = skewfit(warmup_steps=200, vae_train_every=15, vae_late_train_every=30, vae_late_start_steps=30)
    rounds = []
    monkeypatch.setattr(method, "_train_vae", lambda: rounds.append(method.env_steps))
    method.train(90)  # rounds after steps 15 and 30, then only every 30 steps: 60 and 90
    assert rounds == [15, 30, 60, 90]
