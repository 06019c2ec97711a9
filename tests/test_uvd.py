"""UVD: the future-pair sampler, the mixture density, the critic target against the written-out equations, the
model's fit, checkpoints, seeding, config errors and the non-finite guard."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from goalbench.baselines.core.replay import RelabelConfig
from goalbench.baselines.uvd import UVD, FutureReplayBuffer, MixtureGoalDensity, UVDConfig
from goalbench.benchmark.interfaces import make_config
from goalbench.benchmark.registry import load_method, protocol_for

TASK = "goalbench/Box2D-smoke-v1"  # horizon 30
SMALL = {
    "warmup_steps": 60,
    "buffer_capacity": 3_000,
    "sac": {"hidden_sizes": [32, 32], "batch_size": 64},
    "model_hidden_sizes": [32, 32],
}


def uvd(seed: int = 0, **overrides) -> UVD:
    return UVD(TASK, make_config(UVDConfig, {**SMALL, **overrides}), seed=seed)


class _NoReward:
    def compute_reward(self, achieved_goal, desired_goal, info):
        return np.zeros(len(achieved_goal))

    def compute_terminated(self, achieved_goal, desired_goal, info):
        return np.zeros(len(achieved_goal))


def test_future_pairs_come_from_the_window_of_recent_episodes_with_discounted_offsets():
    horizon, window, discount = 10, 3, 0.5
    buffer = FutureReplayBuffer(
        _NoReward(),
        capacity=5 * horizon,
        max_episode_steps=horizon,
        observation_dim=2,
        goal_dim=2,
        action_dim=1,
        relabel=RelabelConfig(),
        future_window=window,
        discount=discount,
        recent_transitions=2 * horizon,
    )
    for episode in range(4):  # achieved goal (episode, t), observation (episode, t), goal (episode, −1)
        steps = horizon if episode != 3 else 6
        states = np.stack([np.full(steps + 1, episode), np.arange(steps + 1)], axis=1).astype(float)
        goals = np.tile([episode, -1.0], (steps + 1, 1))
        buffer.add_episode(
            {"observation": states, "achieved_goal": states, "desired_goal": goals},
            np.arange(steps, dtype=float)[:, None],
        )
    pairs = buffer.sample_future_pairs(20_000, np.random.default_rng(0))
    episode, start = pairs["density_observation"].T
    offset = pairs["density_offset"]
    assert set(np.unique(episode)) == {2.0, 3.0}  # the two most recent episodes only
    np.testing.assert_array_equal(pairs["density_future_goal"], np.stack([episode, start + 1 + offset], axis=1))
    np.testing.assert_array_equal(pairs["density_action"][:, 0], start)
    np.testing.assert_array_equal(pairs["density_goal"], np.stack([episode, -np.ones_like(episode)], axis=1))
    lengths = np.where(episode == 3, 6, horizon)
    assert np.all(start + window <= lengths)  # every start has its whole window (t + K <= T)
    assert start[episode == 2].max() == horizon - window and start[episode == 3].max() == 6 - window
    frequencies = np.bincount(offset, minlength=window) / len(offset)
    np.testing.assert_allclose(frequencies, np.array([4, 2, 1]) / 7, atol=0.015)  # P(j) ∝ 0.5^j
    # Uniform over usable starts: 8 in the full episode, 4 in the short one.
    assert np.mean(episode == 3) == pytest.approx(4 / 12, abs=0.015)


def test_mixture_log_prob_matches_torch_distributions():
    config = make_config(UVDConfig, {"mixture_components": 3, "model_hidden_sizes": [8]})
    model = MixtureGoalDensity(4, 2, 3, config, generator=torch.Generator().manual_seed(0), device="cpu")
    observation, goal, action = torch.randn(6, 4), torch.randn(6, 2), torch.randn(6, 3)
    achieved, value = torch.randn(6, 2), torch.randn(6, 2)
    with torch.no_grad():
        log_weights, means, log_scales = model.mixture(observation, goal, action)
        reference = torch.distributions.MixtureSameFamily(
            torch.distributions.Categorical(logits=log_weights),
            torch.distributions.Independent(torch.distributions.Normal(achieved[:, None] + means, log_scales.exp()), 1),
        )
        log_prob = model.log_prob(observation, achieved, goal, action, value)
        torch.testing.assert_close(log_prob, reference.log_prob(value))
    assert log_scales.min() >= -6.0 and log_scales.max() <= 1.0


def test_mixture_fits_a_bimodal_distribution():
    """The next achieved goal is f(s) ± 0.5 with equal probability: the density is high at both modes, low between."""
    config = make_config(UVDConfig, {"model_hidden_sizes": [32, 32], "model_lr": 1e-2})
    model = MixtureGoalDensity(1, 1, 1, config, generator=torch.Generator().manual_seed(0), device="cpu")
    optimizer = torch.optim.Adam(model.parameters(), lr=1e-2)
    rng = torch.Generator().manual_seed(1)
    for _ in range(400):
        state = torch.rand(256, 1, generator=rng) * 2 - 1
        sign = torch.randint(0, 2, (256, 1), generator=rng) * 2 - 1
        future = state + 0.5 * sign + 0.05 * torch.randn(256, 1, generator=rng)
        loss = -model.log_prob(state, state, state, state, future).mean()
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
    state = torch.zeros(1, 1)
    with torch.no_grad():
        density = {
            point: model.log_prob(state, state, state, state, torch.tensor([[point]])).exp().item()
            for point in (-0.5, 0.0, 0.5, 2.0)
        }
    true_mode = 0.5 / math.sqrt(2 * math.pi * 0.05**2)  # ≈ 4.0
    assert density[-0.5] > 0.5 * true_mode and density[0.5] > 0.5 * true_mode, density
    assert density[0.0] < 0.1 * true_mode and density[2.0] < 1e-3, density


@pytest.mark.parametrize("relabel", [{}, {"future": 1.0}])
def test_target_is_the_max_of_bootstrap_and_density(relabel):
    method = uvd(relabel=relabel, model_lr=1e-2)
    method.train(150)
    learner = method.learner
    batch = method.buffer.sample(128, method.rng).to_torch("cpu")
    alpha = learner.log_alpha.detach().exp()
    state = learner.generator.get_state()
    with torch.no_grad():
        target, diagnostics = learner.td_target(batch, alpha)
        learner.generator.set_state(state)
        next_action, _ = learner.actor.sample(batch.next_observation, batch.desired_goal, learner.generator)
        next_q = torch.minimum(*learner.critic_target(batch.next_observation, batch.desired_goal, next_action))
        bootstrap = 0.99 * (1 - batch.terminal) * next_q  # no entropy term in UVD's target
        log_weights, means, log_scales = learner.model.mixture(batch.next_observation, batch.desired_goal, next_action)
        delta = (batch.desired_goal - batch.next_achieved_goal)[:, None]
        components = torch.exp(log_weights) * torch.prod(
            torch.exp(-0.5 * ((delta - means) / log_scales.exp()) ** 2) / (math.sqrt(2 * math.pi) * log_scales.exp()),
            dim=-1,
        )
        density = 0.1 * components.sum(-1)
    expected = torch.where(density > bootstrap, density, bootstrap)
    torch.testing.assert_close(target, expected)
    used_density = diagnostics["density_fraction"].item()
    assert used_density == pytest.approx((density > bootstrap).float().mean().item())
    if relabel:  # goals one or more steps ahead: the density term is large somewhere in the batch
        assert density.max() > 0.1
    else:  # the fixed goal (3.5, 2) is far from every state a random walk from (−3.5, −2) reaches in 30 steps
        assert density.max() < 1e-6


def test_model_loss_and_step_on_the_future_pairs():
    method = uvd()
    method.train(90)
    learner = method.learner
    batch = method.buffer.sample(64, method.rng).to_torch("cpu")
    with torch.no_grad():
        expected = -learner.model.log_prob(
            batch.density_observation,
            batch.density_achieved_goal,
            batch.density_goal,
            batch.density_action,
            batch.density_future_goal,
        ).mean()
    before = [p.detach().clone() for p in learner.model.parameters()]
    diagnostics = learner.update(batch)
    assert diagnostics["model_loss"] == pytest.approx(expected.item(), rel=1e-6)
    assert any(not torch.equal(a, b) for a, b in zip(before, learner.model.parameters(), strict=True))


def test_model_learns_the_future_of_box2d():
    """After training, the density at the true future achieved goal is far above that at a point 2 away."""
    method = uvd(model_lr=3e-3)
    method.train(60)
    batch = method.buffer.sample(256, method.rng).to_torch("cpu")
    model = method.learner.model

    def log_density(at: torch.Tensor) -> float:
        with torch.no_grad():
            return (
                model.log_prob(
                    batch.density_observation, batch.density_achieved_goal, batch.density_goal, batch.density_action, at
                )
                .mean()
                .item()
            )

    before = log_density(batch.density_future_goal)
    method.train(600)
    true, far = log_density(batch.density_future_goal), log_density(batch.density_future_goal + 2.0)
    # At most 0.8 per axis in 4 steps of Box 2D: the fitted density is sharp around the true future.
    assert true > before + 1.0 and true > far + 10.0, (before, true, far)


def test_resume_equals_uninterrupted_and_runs_are_seeded():
    straight = uvd(2, relabel={"future": 0.5})
    straight.train(120)  # updates have begun (warm-up 60, a full batch of 64 after 90)
    tail = straight.train(90)
    interrupted = uvd(2, relabel={"future": 0.5})
    interrupted.train(120)
    state = interrupted.state_dict()
    assert {"model", "model_optimizer"} <= set(state["learner"]) and state["learner"]["model_optimizer"]["state"]
    resumed = uvd(2, relabel={"future": 0.5})
    resumed.load_state_dict(state)
    assert resumed.train(90) == tail
    for a, b in zip(resumed.learner.model.parameters(), straight.learner.model.parameters(), strict=True):
        assert torch.equal(a, b)
    protocol = protocol_for(TASK)
    assert protocol.evaluate(resumed).metrics == protocol.evaluate(straight).metrics
    again = uvd(2, relabel={"future": 0.5})
    again.train(120)
    assert again.train(90) == tail
    other = uvd(3, relabel={"future": 0.5})
    other.train(120)
    assert other.train(90) != tail


def test_bad_config_is_refused_with_the_valid_values():
    with pytest.raises(ValueError, match="learner must be 'sac'"):
        make_config(UVDConfig, {"learner": "td3"})
    with pytest.raises(ValueError, match=r"unknown learner 'ppo'; valid learners: \['ddpg', 'sac', 'td3'\]"):
        make_config(UVDConfig, {"learner": "ppo"})
    with pytest.raises(ValueError, match="future_window must be a positive integer, got 0"):
        make_config(UVDConfig, {"future_window": 0})
    with pytest.raises(ValueError, match="mixture_components must be a positive integer"):
        make_config(UVDConfig, {"mixture_components": 2.5})
    with pytest.raises(ValueError, match="log_scale_min must be below log_scale_max"):
        make_config(UVDConfig, {"log_scale_min": 1.0, "log_scale_max": 0.0})
    with pytest.raises(ValueError, match="density_scale must be positive"):
        make_config(UVDConfig, {"density_scale": 0.0})
    with pytest.raises(ValueError, match=r"unknown config key\(s\) \['reward_factor'\].*valid keys.*density_scale"):
        make_config(UVDConfig, {"reward_factor": 0.1})
    with pytest.raises(ValueError, match="density_replay_size must hold at least one episode of 30 steps"):
        uvd(density_replay_size=20)
    with pytest.raises(ValueError, match="future_window must be at most the horizon 30"):
        uvd(future_window=31)
    assert load_method("uvd") is UVD


def test_non_finite_model_stops_with_the_step_and_changes_nothing():
    method = uvd()
    method.train(90)
    with torch.no_grad():
        for parameter in method.learner.model.parameters():
            parameter.fill_(float("nan"))
    critic = [p.detach().clone() for p in method.learner.critic.parameters()]
    with pytest.raises(FloatingPointError, match=r"at env step \d+: UVD model_loss is nan"):
        method.train(30)
    assert all(torch.equal(a, b) for a, b in zip(critic, method.learner.critic.parameters(), strict=True))
