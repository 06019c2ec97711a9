"""ODAC: the derived reward and discount against the thesis's equations, the model, ablations, checkpoints."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import torch
from goalbench.baselines.core.replay import TensorBatch
from goalbench.baselines.odac import ODAC, ODACConfig, bernoulli_kl, gaussian_log_prob, laplace_log_prob
from goalbench.benchmark.interfaces import make_config
from goalbench.benchmark.registry import load_method, protocol_for

TASK = "goalbench/Box2D-smoke-v1"  # horizon 30
SMALL = {
    "warmup_steps": 60,
    "buffer_capacity": 3_000,
    "sac": {"hidden_sizes": [32, 32], "batch_size": 64},
    "model_hidden_sizes": [16, 16],
}


def odac(seed: int = 0, **overrides) -> ODAC:
    return ODAC(TASK, make_config(ODACConfig, {**SMALL, **overrides}), seed=seed)


def batch_from(method: ODAC, size: int = 64) -> TensorBatch:
    return method.buffer.sample(size, method.rng).to_torch("cpu")


def test_laplace_and_bernoulli_kl_match_torch_distributions():
    value, location, log_scale = torch.randn(5, 3), torch.randn(5, 3), torch.randn(5, 3).clamp(-2, 2)
    expected = torch.distributions.Laplace(location, log_scale.exp()).log_prob(value).sum(-1)
    torch.testing.assert_close(laplace_log_prob(value, location, log_scale), expected)
    q = torch.tensor([0.0, 0.3, 0.99])
    expected_kl = torch.distributions.kl_divergence(
        torch.distributions.Bernoulli(probs=q.clamp(min=1e-12)), torch.distributions.Bernoulli(probs=torch.tensor(0.99))
    )
    torch.testing.assert_close(bernoulli_kl(q, 0.99), expected_kl, rtol=1e-5, atol=1e-6)
    assert bernoulli_kl(torch.tensor(0.99), 0.99).item() == pytest.approx(0.0, abs=1e-7)


def test_the_gaussian_model_matches_torch_and_box2d_specs_choose_it():
    value, location, log_scale = torch.randn(5, 3), torch.randn(5, 3), torch.randn(5, 3).clamp(-2, 2)
    expected = torch.distributions.Normal(location, log_scale.exp()).log_prob(value).sum(-1)
    torch.testing.assert_close(gaussian_log_prob(value, location, log_scale), expected)
    method = odac(model_distribution="gaussian")
    method.train(120)
    batch = batch_from(method)
    model = method.learner.model
    mean_delta, raw = model.net(torch.cat([batch.observation, batch.action], dim=-1)).split(model.goal_dim, dim=-1)
    goal = batch.desired_goal
    torch.testing.assert_close(
        model.log_prob(batch.observation, batch.action, batch.achieved_goal, goal),
        gaussian_log_prob(goal, batch.achieved_goal + mean_delta, model.log_scale_bound * torch.tanh(raw)),
    )
    with pytest.raises(ValueError, match="model_distribution"):
        make_config(ODACConfig, {"model_distribution": "cauchy"})
    from goalbench.replication.runner import plan_runs
    from goalbench.replication.spec import load_specs

    units = {(unit.variant, unit.task): unit.config for unit in plan_runs(load_specs()["fig-2.4"], "quick", 1)}
    assert units[("odac", "goalbench/Box2D-v1")]["model_distribution"] == "gaussian"
    assert units[("odac", "goalbench/AntFullState-v1")]["model_distribution"] == "laplace"


def _reference_target(learner, batch, alpha, posterior: str, normalisation: str) -> tuple[torch.Tensor, torch.Tensor]:
    """Eqs. 2.15, 2.19 and 2.22 written out once more, from the same random draws; and the next C."""
    log_p = learner.goal_log_prob(batch.observation, batch.action, batch.achieved_goal, batch.desired_goal)
    c = learner.reward_normaliser
    next_action, next_log_prob = learner.actor.sample(batch.next_observation, batch.desired_goal, learner.generator)
    next_q = torch.minimum(*learner.critic_target(batch.next_observation, batch.desired_goal, next_action))
    # Thesis: Q is in units of r̂ / C, so q̂0 compares C·Q with log p. Authors' code: everything in units of log p / C.
    ell, q_for_posterior = (log_p, c * next_q) if normalisation == "derived_reward" else (log_p / c, next_q)
    if posterior == "inferred":
        q0 = torch.minimum(torch.sigmoid(q_for_posterior - ell + math.log(0.99 / 0.01)), torch.tensor(0.99))
    else:
        q0 = torch.full_like(ell, 0.99)
    kl = q0 * torch.log(q0 / 0.99) + (1 - q0) * torch.log((1 - q0) / 0.01)
    derived = (1 - q0) * ell - kl
    if normalisation == "derived_reward":
        reward, magnitude = derived / c, derived.abs().max()
    else:
        reward, magnitude = derived, log_p.abs().max()
    return reward + q0 * (next_q - alpha * next_log_prob), 0.999 * c + 0.001 * magnitude


@pytest.mark.parametrize("normalisation", ["derived_reward", "log_likelihood"])
@pytest.mark.parametrize("posterior", ["inferred", "prior"])
@pytest.mark.parametrize("dynamics", ["learned", "fixed"])
def test_target_is_the_thesis_equations(dynamics, posterior, normalisation):
    method = odac(dynamics=dynamics, posterior=posterior, reward_normalisation=normalisation)
    method.train(120)  # past the warm-up: the critics and the model have moved from their initialisation
    learner = method.learner
    batch = batch_from(method)
    alpha = learner.log_alpha.detach().exp()
    normaliser = learner.reward_normaliser.clone()
    state = learner.generator.get_state()
    with torch.no_grad():
        target, diagnostics = learner.td_target(batch, alpha)
        learner.generator.set_state(state)
        learner.reward_normaliser = normaliser
        expected, expected_normaliser = _reference_target(learner, batch, alpha, posterior, normalisation)
    assert normaliser.item() != 1.0  # C has moved from C_0, so the scaling is exercised
    torch.testing.assert_close(target, expected)
    torch.testing.assert_close(diagnostics["reward_normaliser"], expected_normaliser)
    q0 = diagnostics["continue_probability"].item()
    assert q0 <= 0.99 + 1e-7 and (posterior == "inferred" or q0 == pytest.approx(0.99))


def test_fixed_model_is_a_laplace_at_the_current_achieved_goal():
    method = odac(dynamics="fixed", fixed_scale=0.5)
    method.train(60)
    batch = batch_from(method)
    goal = batch.desired_goal
    expected = (-(goal - batch.achieved_goal).abs() / 0.5 - math.log(2 * 0.5)).sum(-1)
    log_p = method.learner.goal_log_prob(batch.observation, batch.action, batch.achieved_goal, goal)
    torch.testing.assert_close(log_p, expected)
    assert method.learner.model is None and "model_loss" not in method.train(60)


def test_learned_model_fits_the_next_achieved_goal():
    method = odac()
    method.train(60)
    batch = batch_from(method, 256)
    with torch.no_grad():
        before = (
            method.learner.model.log_prob(
                batch.observation, batch.action, batch.achieved_goal, batch.next_achieved_goal
            )
            .mean()
            .item()
        )
    method.train(600)
    with torch.no_grad():
        after = (
            method.learner.model.log_prob(
                batch.observation, batch.action, batch.achieved_goal, batch.next_achieved_goal
            )
            .mean()
            .item()
        )
    # Box 2D moves at most 0.2 per axis with noise 0.02: a fitted Laplace is far sharper than the initial one.
    assert after > before + 1.0, (before, after)
    assert math.isfinite(after)


@pytest.mark.parametrize("variant", [{}, {"dynamics": "fixed"}, {"posterior": "prior"}])
def test_resume_equals_uninterrupted_and_runs_are_seeded(variant):
    straight = odac(2, **variant)
    straight.train(90)
    tail = straight.train(90)
    interrupted = odac(2, **variant)
    interrupted.train(90)
    resumed = odac(2, **variant)
    resumed.load_state_dict(interrupted.state_dict())
    assert resumed.train(90) == tail
    protocol = protocol_for(TASK)
    assert protocol.evaluate(resumed).metrics == protocol.evaluate(straight).metrics
    other = odac(3, **variant)
    assert other.train(180) != odac(2, **variant).train(180)


def test_bad_config_is_refused_with_the_valid_values():
    with pytest.raises(ValueError, match="learner must be 'sac'"):
        make_config(ODACConfig, {"learner": "td3"})
    with pytest.raises(ValueError, match="dynamics must be 'learned' or 'fixed'"):
        make_config(ODACConfig, {"dynamics": "oracle"})
    with pytest.raises(ValueError, match=r"prior_continue must be in \(0, 1\)"):
        make_config(ODACConfig, {"prior_continue": 1.0})
    with pytest.raises(ValueError, match=r"unknown config key\(s\) \['discount'\]"):
        make_config(ODACConfig, {"discount": 0.9})
    assert load_method("odac") is ODAC


def test_sac_oracle_rewards_are_the_negative_distance_of_the_relabelled_goal():
    oracle_class = load_method("sac-oracle")
    config = {key: value for key, value in SMALL.items() if key != "model_hidden_sizes"}
    method = oracle_class(TASK, make_config(oracle_class.config_class, config), seed=0)
    method.train(60)
    batch = method.buffer.sample(256, method.rng)
    assert batch.strategy.max() > 0  # some goals were relabelled
    distance = np.linalg.norm(batch.next_achieved_goal - batch.desired_goal, axis=1)
    np.testing.assert_allclose(batch.reward, -distance, rtol=1e-6)


def fields_of(batch: TensorBatch):
    return [(field, getattr(batch, field.name)) for field in dataclasses.fields(batch)]


def td_target_terms(learner, batch: TensorBatch, monkeypatch) -> tuple[np.ndarray, np.ndarray]:
    """(r̂, q̂0) per row as the learner's td_target computes them for its critic, one row at a time (td_target
    reports their batch means), with a′ the policy's mean action as the probes take it; C is left as it was."""
    monkeypatch.setattr(
        learner.actor,
        "sample",
        lambda observation, goal, generator: (learner.actor.mean_action(observation, goal), torch.zeros(len(goal))),
    )
    normaliser, rewards, continues = learner.reward_normaliser.clone(), [], []
    with torch.no_grad():
        for row in range(len(batch.observation)):
            learner.reward_normaliser = normaliser.clone()
            one_row = TensorBatch(**{field.name: value[row : row + 1] for field, value in fields_of(batch)})
            _, terms = learner.td_target(one_row, torch.tensor(0.0))
            rewards.append(terms["derived_reward"].item())
            continues.append(terms["continue_probability"].item())
    learner.reward_normaliser = normaliser
    monkeypatch.undo()
    return np.array(rewards), np.array(continues)


def test_reward_probe_is_the_trained_reward_and_maps_box2d(monkeypatch):
    """Fig B.4's probe: r̂(s, a, g) for arbitrary states equals the reward term of td_target when the batch's
    next state is the model's mean prediction; the Box 2D evaluator maps it over the arena for a = 0."""
    method = odac()
    method.train(120)
    learner = method.learner
    batch = batch_from(method, 32)
    probe = method.reward_function()(batch.observation.numpy(), batch.action.numpy(), batch.desired_goal.numpy())
    with torch.no_grad():
        predicted = learner.model.mean_next(batch.observation, batch.action, batch.observation)
    # Box 2D's observation is its achieved goal: the probe's state s is both, and so is the predicted s′.
    at_probe = dataclasses.replace(
        batch, achieved_goal=batch.observation, next_observation=predicted, next_achieved_goal=predicted
    )
    expected, _ = td_target_terms(learner, at_probe, monkeypatch)
    np.testing.assert_allclose(probe, expected, rtol=1e-5, atol=1e-6)

    result = protocol_for(TASK).evaluate(method)
    grid = result.artifacts["reward_map"]
    assert grid.shape == (33, 33) and np.isnan(grid[16, 16]) and np.isfinite(grid[0, 0])
    assert np.isnan(grid).sum() == 19 * 19  # positions strictly inside the inflated box (−2.5, 2.5)²
    assert result.metrics["reward_far_corner"] == grid[0, 0]
    assert result.metrics["reward_map_min"] <= grid[0, 0] <= result.metrics["reward_map_max"]
    assert np.isfinite(result.metrics["reward_slope_near_goal"]) and np.isfinite(result.metrics["reward_slope_far"])
    # A method without the capability is still evaluated, without the probe.
    her_like = load_method("sac-oracle")(
        TASK,
        make_config(
            load_method("sac-oracle").config_class,
            {key: value for key, value in SMALL.items() if key != "model_hidden_sizes"},
        ),
        seed=0,
    )
    assert "reward_map" not in protocol_for(TASK).evaluate(her_like).artifacts


@pytest.mark.parametrize("posterior", ["inferred", "prior"])
def test_discount_probe_is_the_trained_q0_on_the_ant(posterior, monkeypatch):
    """Fig B.3's probe: q̂0 of Eq. 2.15 for the evaluator's transitions, as td_target weighs the next value with it,
    capped at p0 (= p0 under fix qT)."""
    task = "goalbench/AntFullState-smoke-v1"
    method = ODAC(task, make_config(ODACConfig, {**SMALL, "warmup_steps": 25, "posterior": posterior}), seed=0)
    method.train(50)
    result = protocol_for(task).evaluate(method)
    trace = result.artifacts["fig_b3/continue_probability"]
    rollout = result.rollouts[int(result.metrics["fig_b3_episode"])]
    tensor = lambda array: torch.as_tensor(array, dtype=torch.float32)
    observation, achieved = tensor(rollout["observation"]), tensor(rollout["achieved_goal"])
    goal = tensor(rollout["desired_goal"]).expand(25, -1)
    transitions = TensorBatch(
        observation=observation[:-1],
        achieved_goal=achieved[:-1],
        desired_goal=goal,
        action=tensor(rollout["action"]),
        reward=torch.zeros(25),
        next_observation=observation[1:],
        next_achieved_goal=achieved[1:],
        terminal=torch.zeros(25),
        strategy=torch.zeros(25, dtype=torch.int64),
    )
    _, expected = td_target_terms(method.learner, transitions, monkeypatch)
    np.testing.assert_allclose(trace, expected, rtol=1e-5)
    assert trace.shape == (25,) and np.all((trace >= 0.0) & (trace <= 0.99 + 1e-6))
    if posterior == "prior":
        np.testing.assert_allclose(trace, 0.99, rtol=1e-6)
    assert 0.0 <= result.metrics["continue_probability_mean"] <= 0.99 + 1e-6
