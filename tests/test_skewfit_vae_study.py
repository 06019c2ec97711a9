"""The VAE-only Visual Door study (Fig C.7, Table C.2): its image sets, the three estimators (MLE, SIR, IS), the
gradient variance, the fixed density evaluator, resuming, a harness run and bad configs."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from goalbench.baselines.core.skew import skew_log_probabilities
from goalbench.baselines.core.vae import ConvVAE, images_to_tensor
from goalbench.baselines.skewfit_vae_study import (
    GradientMoments,
    SkewFitVAEStudy,
    SkewFitVAEStudyConfig,
    door_task,
    draw_minibatches,
    loss_weights,
    per_image_negative_elbo,
    random_policy_images,
    uniform_images,
)
from goalbench.benchmark.interfaces import CapabilityMissing, Method, make_config
from goalbench.benchmark.registry import load_method, protocol_for
from goalbench.replication.runner import RunUnit, execute_run
from goalbench.replication.store import Store
from rendering import requires_gl

TASK = "goalbench/VisualDoorDensity-smoke-v1"
METHOD_PATH = "goalbench.baselines.skewfit_vae_study:SkewFitVAEStudy"
SMALL = {"dataset_size": 96, "random_episode_steps": 48, "batch_size": 32, "latent_dim": 4, "num_latents": 2}


def study(seed: int = 0, **overrides) -> SkewFitVAEStudy:
    return SkewFitVAEStudy(TASK, make_config(SkewFitVAEStudyConfig, {**SMALL, **overrides}), seed=seed)


@pytest.fixture(scope="module")
def task():
    env = door_task(TASK)
    yield env
    env.close()


@requires_gl
def test_random_policy_images_are_reproducible_and_mostly_show_the_door_closed(task):
    images, states = random_policy_images(task, 200, 100, seed=7202)
    again, again_states = random_policy_images(task, 200, 100, seed=7202)
    assert images.shape == (200, 48, 48, 3) and images.dtype == np.uint8 and states.shape == (200, 4)
    assert np.array_equal(images, again) and np.array_equal(states, again_states)
    other, _ = random_policy_images(task, 200, 100, seed=7203)
    assert not np.array_equal(images, other)
    angles = states[:, 3]
    assert np.median(angles) < 0.05 and np.mean(angles < 0.1) > 0.7  # unbalanced: mostly closed
    assert np.max(angles) > 0.1  # ... but the door is opened in a few
    assert np.all(states[::100] == states[0])  # every episode starts at the task's start


@requires_gl
def test_uniform_images_show_the_presampled_goal_states_spread_over_the_angles(task):
    images, states = uniform_images(task, 40)
    assert images.shape == (40, 48, 48, 3) and states.shape == (40, 4)
    quarters = np.histogram(states[:, 3], np.linspace(0.0, 0.83, 5))[0]
    assert np.all(quarters >= 5)  # uniform-ish, unlike the random policy's
    assert np.array_equal(images[3], task.goal_image(states[3]))


def test_sir_samples_follow_p_skewed_and_mle_and_is_draw_uniformly():
    probabilities = np.array([0.5, 0.3, 0.15, 0.05])
    draws = draw_minibatches("sir", probabilities, 200, 100, np.random.default_rng(0))
    assert draws.shape == (200, 100)
    frequencies = np.bincount(draws.ravel(), minlength=4) / draws.size
    np.testing.assert_allclose(frequencies, probabilities, atol=0.01)  # 20,000 draws: ±0.004 standard error
    for estimator in ("mle", "is"):
        uniform = (
            np.bincount(
                draw_minibatches(estimator, probabilities, 200, 100, np.random.default_rng(0)).ravel(), minlength=4
            )
            / draws.size
        )
        np.testing.assert_allclose(uniform, 0.25, atol=0.01)


def test_is_weights_are_normalised_to_mean_one_and_proportional_to_the_skew():
    log_densities = np.array([-7000.0, -7001.0, -7003.0, -7010.0])
    for alpha in (-1.0, -2.0, -50.0):
        weights = loss_weights("is", np.exp(skew_log_probabilities(log_densities, alpha)))
        assert np.all(np.isfinite(weights)) and weights.max() <= len(weights)  # log-space: no overflow at any α
        assert math.isclose(weights.mean(), 1.0, rel_tol=1e-12)
        np.testing.assert_allclose(np.log(weights / weights[0]), alpha * (log_densities - log_densities[0]), atol=1e-9)
    assert np.array_equal(loss_weights("sir", np.full(4, 0.25)), np.ones(4))
    assert np.array_equal(loss_weights("mle", np.full(4, 0.25)), np.ones(4))


def test_gradient_variance_is_the_per_parameter_variance_averaged_over_parameters():
    gradients = np.array([[1.0, 0.0, 2.0], [3.0, 0.0, 2.0], [2.0, 3.0, 2.0], [6.0, -3.0, 2.0]])
    moments = GradientMoments()
    for gradient in gradients:
        moments.add(torch.tensor(gradient, dtype=torch.float32))
    expected = np.mean(np.var(gradients, axis=0, ddof=1))  # (14/3 + 6 + 0) / 3
    assert math.isclose(moments.mean_variance(), expected, rel_tol=1e-12)
    single = GradientMoments()
    single.add(torch.ones(3))
    with pytest.raises(ValueError, match="at least two"):
        single.mean_variance()


def test_per_image_loss_is_the_vae_loss_before_its_batch_mean():
    vae = ConvVAE(48, 4, generator=torch.Generator().manual_seed(0))
    x = images_to_tensor(np.random.default_rng(0).integers(0, 256, size=(5, 48, 48, 3), dtype=np.uint8))
    per_image = per_image_negative_elbo(vae, x, 0.5, torch.Generator().manual_seed(3))
    assert per_image.shape == (5,)
    torch.testing.assert_close(per_image.mean(), vae.loss(x, 0.5, torch.Generator().manual_seed(3)))


@requires_gl
@pytest.mark.parametrize("estimator,alpha", [("mle", 0.0), ("sir", -1.0), ("is", -1.0), ("is", -3.0)])
def test_a_short_run_of_each_estimator_gives_finite_diagnostics(estimator, alpha):
    method = study(estimator=estimator, alpha=alpha)
    assert method.batches_per_epoch == 3
    diagnostics = method.train(2)
    assert method.progress == 2
    assert all(np.isfinite(value) for value in diagnostics.values())
    assert diagnostics["gradient_variance"] > 0 and diagnostics["nonfinite_batches"] == 0
    if estimator == "mle":
        assert diagnostics["skew_weight_ess_fraction"] == pytest.approx(1.0)
        assert diagnostics["loss"] == pytest.approx(diagnostics["negative_elbo"])
    else:  # the density of the training images was estimated and skewed
        assert diagnostics["mean_log_density"] < 0 and diagnostics["skew_weight_ess_fraction"] < 1.0
        assert diagnostics["max_normalised_weight"] > 1.0
    if estimator == "sir":
        assert diagnostics["loss"] == pytest.approx(diagnostics["negative_elbo"])  # skewed by sampling only


@requires_gl
def test_the_mle_warm_up_trains_uniformly_before_the_skew():
    method = study(estimator="is", alpha=-1.0, mle_warmup_epochs=1)
    assert not method.skewing
    warm = method.train(1)
    assert method.skewing  # from the second epoch on
    assert warm["skew_weight_ess_fraction"] == pytest.approx(1.0)
    assert warm["loss"] == pytest.approx(warm["negative_elbo"])
    skewed = method.train(1)
    assert skewed["skew_weight_ess_fraction"] < 1.0 and skewed["mean_log_density"] < 0


@requires_gl
def test_resuming_from_a_checkpoint_continues_identically():
    method = study(estimator="sir", alpha=-1.0)
    with pytest.raises(ValueError, match="positive integer number of epochs"):
        method.train(0)
    method.train(1)
    state = method.state_dict()
    expected = method.train(1)
    resumed = study(seed=5, estimator="sir", alpha=-1.0)  # another seed: everything must come from the state
    resumed.load_state_dict(state)
    assert resumed.train(1) == expected
    for mine, theirs in zip(method.vae.parameters(), resumed.vae.parameters(), strict=True):
        assert torch.equal(mine, theirs)


@requires_gl
def test_the_evaluator_is_frozen_deterministic_and_leaves_training_alone():
    protocol = protocol_for(TASK)
    protocol.verify()
    assert protocol.num_images == 20 and protocol_for("goalbench/VisualDoorDensity-v1").num_images == 100
    method = study(estimator="sir", alpha=-1.0)
    before = method.state_dict()
    first = protocol.evaluate(method)
    assert protocol.evaluate(method).metrics == first.metrics
    assert set(first.metrics) == {"nll", *(f"nll_angle_bin_{k}" for k in range(1, 5))}
    assert all(np.isfinite(value) for value in first.metrics.values())  # every angle bin holds test images
    assert first.artifacts["per_image_nll"].shape == (20,)
    assert first.metrics["nll"] == pytest.approx(np.mean(first.artifacts["per_image_nll"]))
    after = method.state_dict()  # the evaluator drew nothing from the method's generators
    assert after["torch_generator"].equal(before["torch_generator"]) and after["numpy_rng"] == before["numpy_rng"]
    method.generator.manual_seed(123)  # nor does the score depend on them
    assert protocol.evaluate(method).metrics == first.metrics
    method.train(3)
    # It scores the model: three epochs lower the NLL (measured drops 454, 393, 228 nats at seeds 0, 1, 2).
    assert protocol.evaluate(method).metrics["nll"] < first.metrics["nll"] - 100.0


def test_the_evaluator_needs_a_density_model():
    class NoDensity(Method):
        name, config_class, budget_unit = "none", SkewFitVAEStudyConfig, "iterations"
        progress = 0

        def train(self, units: int) -> dict[str, float]:
            return {}

        def state_dict(self) -> dict:
            return {}

        def load_state_dict(self, state: dict) -> None:
            pass

    with pytest.raises(CapabilityMissing, match="no density model"):
        protocol_for(TASK).evaluate(NoDensity(TASK, SkewFitVAEStudyConfig(), seed=0))


@requires_gl
def test_a_harness_run_trains_evaluates_and_records_the_diagnostics(tmp_path):
    assert load_method(METHOD_PATH) is SkewFitVAEStudy
    config = {**SMALL, "estimator": "is", "alpha": -2.0}
    unit = RunUnit(
        spec_id="test",
        variant="is",
        method=METHOD_PATH,
        task=TASK,
        seed=0,
        scale="smoke",
        config=config,
        budget=2,
        eval_every=1,
        checkpoint_every=1,
        record=False,
    )
    assert execute_run(unit, str(tmp_path)) == "finished"
    store = Store(str(tmp_path))
    try:
        assert store.run(unit.run_id).status == "finished"
        curves = {name: store.curve(unit.run_id, name) for name in store.curve_names(unit.run_id)}
        artifacts = store.artifact_names(unit.run_id)
    finally:
        store.close()
    training = {
        "loss",
        "negative_elbo",
        "gradient_variance",
        "max_normalised_weight",
        "mean_log_density",
        "skew_weight_ess_fraction",
        "nonfinite_batches",
    }
    evaluation = {"nll", *(f"nll_angle_bin_{k}" for k in range(1, 5))}
    assert set(curves) == {f"train/{name}" for name in training} | {f"eval/{name}" for name in evaluation}
    for name, (steps, values) in curves.items():
        # Each epoch's diagnostics; the evaluator before training and after each epoch (eval_every = 1).
        assert steps.tolist() == ([1, 2] if name.startswith("train/") else [0, 1, 2]), name
        assert np.all(np.isfinite(values)), name
    assert curves["train/nonfinite_batches"][1].tolist() == [0.0, 0.0]
    assert curves["eval/nll"][1][-1] < curves["eval/nll"][1][0]  # measured: 7706 -> 7569 nats at seed 0
    assert {"per_image_nll", "door_angles"} <= set(artifacts)


@pytest.mark.parametrize(
    "overrides,message",
    [
        ({"estimator": "weighted"}, "valid estimators"),
        ({"training_set": "balanced"}, "valid training sets"),
        ({"estimator": "mle", "alpha": -1.0}, "alpha must be 0"),
        ({"estimator": "sir", "alpha": 0.5}, "alpha must be a finite number <= 0"),
        ({"estimator": "is", "alpha": float("-inf")}, "alpha must be a finite number <= 0"),
        ({"dataset_size": 100, "batch_size": 64}, "at least 2 \\* batch_size"),
        ({"training_set": "uniform", "dataset_size": 1001}, "at most 1000"),
        ({"batch_size": 0}, "batch_size must be a positive integer"),
        ({"num_latents": 2.5}, "num_latents must be a positive integer"),
        ({"mle_warmup_epochs": -1}, "mle_warmup_epochs must be a non-negative integer"),
    ],
)
def test_bad_configs_are_refused(overrides, message):
    with pytest.raises(ValueError, match=message):
        make_config(SkewFitVAEStudyConfig, overrides)


def test_other_tasks_are_refused():
    with pytest.raises(ValueError, match="not a Visual Door image task"):
        SkewFitVAEStudy("goalbench/VisualReacher-smoke-v1", SkewFitVAEStudyConfig(), seed=0)
    with pytest.raises(ValueError, match="not a Visual Door image task"):
        SkewFitVAEStudy("goalbench/VisualDoorResetFree-smoke-v1", SkewFitVAEStudyConfig(), seed=0)
