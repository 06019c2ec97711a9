"""Dyna (Table B.1): the whole-state Laplace model, the mixed real/imagined batch, training and checkpoints."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from goalbench.baselines.dyna import Dyna, DynaConfig, TransitionModel
from goalbench.baselines.odac import gaussian_log_prob, laplace_log_prob
from goalbench.benchmark.interfaces import make_config

TASK = "goalbench/SawyerPush-smoke-v1"  # observation (hand, puck) and achieved goal are both 4-D; horizon 40
SMALL = {
    "warmup_steps": 80,
    "buffer_capacity": 4_000,
    "sac": {"hidden_sizes": [32, 32], "batch_size": 40},
    "model_hidden_sizes": [16, 16],
    "updates_per_step": 1.0,
}


def dyna(seed: int = 0, **overrides) -> Dyna:
    return Dyna(TASK, make_config(DynaConfig, {**SMALL, **overrides}), seed=seed)


def test_model_samples_follow_its_laplace_and_its_goal_part_is_the_reward_marginal():
    generator = torch.Generator().manual_seed(0)
    model = TransitionModel(3, 2, 2, (8,), 2.0, "laplace", generator=generator, device="cpu")
    observation, action, achieved = torch.randn(1, 3), torch.randn(1, 2), torch.randn(1, 2)
    location, log_scale = model._location_and_log_scale(observation, action, achieved)
    repeat = lambda x: x.expand(200_000, -1)
    next_observation, next_achieved = model.sample(repeat(observation), repeat(action), repeat(achieved), generator)
    drawn = torch.cat([next_observation, next_achieved], dim=-1)
    # A Laplace's median is its location and its mean absolute deviation from it is its scale b.
    torch.testing.assert_close(drawn.median(dim=0).values, location[0], atol=0.02, rtol=0.0)
    torch.testing.assert_close((drawn - location).abs().mean(dim=0), log_scale[0].exp(), atol=0.02, rtol=0.02)
    goal = torch.randn(1, 2)
    expected = laplace_log_prob(goal, location[:, 3:], log_scale[:, 3:])
    torch.testing.assert_close(model.log_prob(observation, action, achieved, goal), expected)


def test_a_gaussian_model_samples_its_gaussian_and_scores_with_it():
    generator = torch.Generator().manual_seed(1)
    model = TransitionModel(3, 2, 2, (8,), 2.0, "gaussian", generator=generator, device="cpu")
    observation, action, achieved = torch.randn(1, 3), torch.randn(1, 2), torch.randn(1, 2)
    location, log_scale = model._location_and_log_scale(observation, action, achieved)
    repeat = lambda x: x.expand(200_000, -1)
    drawn = torch.cat(model.sample(repeat(observation), repeat(action), repeat(achieved), generator), dim=-1)
    torch.testing.assert_close(drawn.mean(dim=0), location[0], atol=0.02, rtol=0.0)
    torch.testing.assert_close(drawn.std(dim=0), log_scale[0].exp(), atol=0.02, rtol=0.02)
    goal = torch.randn(1, 2)
    expected = gaussian_log_prob(goal, location[:, 3:], log_scale[:, 3:])
    torch.testing.assert_close(model.log_prob(observation, action, achieved, goal), expected)


def test_critic_batch_keeps_the_real_fraction_and_imagines_the_rest_from_the_same_states():
    method = dyna(real_ratio=0.25)
    method.train(120)  # 80 warm-up steps, then updates
    batch = method.buffer.sample(40, method.rng).to_torch("cpu")
    mixed = method.learner.critic_batch(batch)
    real = 10
    for name in ("observation", "achieved_goal", "desired_goal"):
        torch.testing.assert_close(getattr(mixed, name), getattr(batch, name))  # rollouts start at real states
    for name in ("action", "next_observation", "next_achieved_goal"):
        torch.testing.assert_close(getattr(mixed, name)[:real], getattr(batch, name)[:real])
        assert not torch.equal(getattr(mixed, name)[real:], getattr(batch, name)[real:])
    low, high = (
        torch.as_tensor(bound, dtype=torch.float32)
        for bound in (method.env.action_space.low, method.env.action_space.high)
    )
    assert bool(((mixed.action >= low) & (mixed.action <= high)).all())
    assert float(mixed.terminal[real:].abs().sum()) == 0.0


def test_dyna_learns_its_model_and_resumes_from_a_checkpoint_exactly():
    first = dyna(seed=3)
    first.train(120)
    state = first.state_dict()
    first.train(80)
    second = dyna(seed=3)
    second.load_state_dict(state)
    second.train(80)
    for (name, a), b in zip(first.learner.model.state_dict().items(), second.learner.model.state_dict().values()):
        torch.testing.assert_close(a, b, msg=name)
    for a, b in zip(first.learner.actor.parameters(), second.learner.actor.parameters()):
        torch.testing.assert_close(a, b)
    assert np.isfinite(first.last_diagnostics["model_loss"])


def test_dyna_model_fits_real_transitions_better_after_training():
    method = dyna(seed=1)
    method.train(80)
    batch = method.buffer.sample(200, np.random.default_rng(0)).to_torch("cpu")
    before = float(method.learner.model_loss(batch).detach())
    method.train(400)
    after = float(method.learner.model_loss(batch).detach())
    assert after < before - 1.0, (before, after)


def test_dyna_refuses_a_fixed_model_and_a_bad_real_ratio():
    with pytest.raises(ValueError, match="dynamics must be 'learned'"):
        make_config(DynaConfig, {"dynamics": "fixed"})
    with pytest.raises(ValueError, match=r"real_ratio must be in \[0, 1\]"):
        make_config(DynaConfig, {"real_ratio": 1.5})
