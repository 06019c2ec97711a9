"""Latent-variable DisCo RL (baselines/disco_latent.py; thesis Eq. 5.4, Fig 5.4 right): ω by moment matching to the
examples' posteriors, the reward as the log-likelihood of the next latent up to a constant, the oracle reading only
the hand, VICE's classifier on the latents, and the method's run on the image Sawyer (pretraining, latents as the policy's input, bad config)."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from goalbench.baselines.disco_latent import MIN_STD, LatentGoal
from goalbench.benchmark.registry import protocol_for
from goalbench.envs.sawyer_box import HAND_TARGET
from helpers import build
from scipy.stats import multivariate_normal

SMOKE = "goalbench/SawyerBoxHandImage-smoke-v1"  # horizon 10
TINY = {
    "pretrain_images": 32,
    "pretrain_epochs": 2,
    "anneal_epochs": 1,
    "vae_batch_size": 8,
    "latent_dim": 4,
    "warmup_steps": 10,
    "buffer_capacity": 200,
    "sac": {"hidden_sizes": [16, 16], "batch_size": 8},
}


def test_moment_matching_is_eq_5_4s_closed_form_and_the_reward_is_the_log_likelihood_up_to_a_constant():
    rng = np.random.default_rng(0)
    means, log_variances = rng.normal(size=(30, 3)), rng.normal(-1.0, 0.3, size=(30, 3))
    goal = LatentGoal(3, "likelihood", HAND_TARGET)
    goal.fit(means, log_variances)
    # The mixture (1/K) Σ_k N(μ_k, σ_k²)'s mean and per-dimension variance, by sampling it.
    picks = rng.integers(30, size=400_000)
    samples = means[picks] + np.exp(0.5 * log_variances[picks]) * rng.normal(size=(400_000, 3))
    np.testing.assert_allclose(goal.mean, samples.mean(axis=0), atol=0.01)
    np.testing.assert_allclose(goal.std, samples.std(axis=0), rtol=0.01)
    latents = rng.normal(size=(50, 3))
    rows = np.concatenate([latents, rng.normal(size=(50, 2))], axis=1)
    reward = goal.compute_reward(rows, None, None)
    exact = multivariate_normal(goal.mean, np.diag(goal.std**2)).logpdf(latents)
    np.testing.assert_allclose(reward - exact, np.full(50, (reward - exact)[0]), atol=1e-9)  # a constant apart
    assert not goal.compute_terminated(rows, None, None).any()


def test_the_oracle_reads_the_hand_and_the_likelihood_the_latent_only():
    rows = np.array([[0.0, 0.0, *HAND_TARGET], [0.0, 0.0, 0.0, 0.0], [3.0, 3.0, *HAND_TARGET]])
    oracle = LatentGoal(2, "oracle", HAND_TARGET).compute_reward(rows, None, None)
    np.testing.assert_allclose(oracle, [0.0, -np.linalg.norm(HAND_TARGET), 0.0])
    likelihood = LatentGoal(2, "likelihood", HAND_TARGET).compute_reward(rows, None, None)  # N(0, I) before a fit
    np.testing.assert_allclose(likelihood, [0.0, 0.0, -9.0])


def test_a_dimension_the_examples_agree_on_keeps_a_floored_std():
    goal = LatentGoal(2, "likelihood", HAND_TARGET)
    goal.fit(np.array([[1.0, 0.0], [1.0, 2.0]]), np.full((2, 2), -80.0))
    assert goal.std[0] == MIN_STD and goal.std[1] == pytest.approx(1.0)


def test_the_method_pretrains_fits_the_examples_and_learns_on_latents():
    method = build("disco-latent", SMOKE, TINY)
    assert method.learner.act(np.zeros((1, 4)), np.zeros((1, 8)), explore=False).shape == (1, 3)  # on [z; ω]
    before = method.goal.mean.copy()
    diagnostics = method.train(20)
    assert method.started and len(method.pretraining_losses) == 2 * 32 // 8
    assert not np.allclose(method.goal.mean, before)  # ω fitted from the example images' latents
    assert method.buffer.observation_dim == 4 and len(method.buffer) == 20
    assert "critic_loss" in diagnostics  # SAC updated on latent batches
    metrics = protocol_for(SMOKE).evaluate(method).metrics
    assert {"final_distance", "normalised_final_distance", "success_final"} <= set(metrics)
    method.close()


def test_it_evaluates_before_any_training():
    method = build("disco-latent", SMOKE, TINY)
    assert not method.started
    assert protocol_for(SMOKE).evaluate(method).metrics["final_distance"] > 0
    method.close()


def test_vices_classifier_on_latents_tells_the_example_latents_from_the_buffers_and_is_the_reward():
    config = {**TINY, "reward": "classifier", "classifier_updates": 2, "classifier_batch_size": 16}
    method = build("disco-latent", SMOKE, config)
    method.train(40)
    assert method.example_latents.shape == (30, 4)
    batch = method.training_batch()
    with torch.no_grad():
        assert method.classifier is not None
        logits = method.classifier(torch.as_tensor(batch.next_observation)).squeeze(-1).numpy()
    np.testing.assert_allclose(batch.reward, logits, rtol=1e-6)  # r = f(e(s′)), recomputed per batch
    # A tiny VAE's latents hardly differ, so give the examples latents apart from every visited one: the classifier
    # must learn to score them above the buffer's.
    method.example_latents = method.example_latents + 1.0
    for _ in range(150):
        method.classifier_update()
    visited = method.logits(method.buffer.sample(64, np.random.default_rng(0)).next_observation).mean()
    assert method.logits(method.example_latents).mean() > visited + 0.5
    method.close()


@pytest.mark.parametrize(
    ("config", "message"),
    [
        ({"reward": "dense"}, r"reward must be one of \['likelihood', 'oracle', 'classifier'\]"),
        ({"classifier_batch_size": 7}, r"classifier_batch_size must be an even number"),
        ({"examples": "nope"}, r"examples must name a goal set"),
        ({"latent_dim": 0}, r"latent_dim must be a positive integer"),
        ({"anneal_epochs": 5, "pretrain_epochs": 2}, r"anneal_epochs must be in 0 .. pretrain_epochs = 2"),
        ({"relabel": {"future": 0.5}}, r"nothing to relabel"),
    ],
)
def test_bad_config_says_what_is_valid(config, message):
    with pytest.raises(ValueError, match=message):
        build("disco-latent", SMOKE, {**TINY, **config})


@pytest.mark.parametrize("task_id", ["goalbench/VisualReacher-smoke-v1", "goalbench/SawyerBoxRedBlock-smoke-v1"])
def test_it_refuses_a_task_without_images_and_one_fixed_place(task_id):
    with pytest.raises(ValueError, match=r"needs an image task with one fixed goal place"):
        build("disco-latent", task_id, TINY)
