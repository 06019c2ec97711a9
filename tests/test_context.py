"""PEARL's task inference (baselines/core/context.py; thesis §5.2.3, Eqs. 5.8-5.10): the posterior as the normalised
product of per-transition Gaussian factors (order-free), its KL to the prior, the evaluation-time history that loses no
transition, and an encoder with SMAC's reward decoder that learns to tell the toy family's directions apart."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from goalbench.baselines.core.context import (
    ContextEncoder,
    ContextHistory,
    RewardDecoder,
    kl_to_prior,
    sample_latent,
    transition_features,
)
from goalbench.benchmark.meta import PointDirectionProtocol
from goalbench.envs.meta_tasks import POINT_DIRECTIONS
from policies import AgentMethod

FEATURES = 2 + 2 + 1 + 2  # the toy family's [s; a; r; s′]


def encoder(latent_dim=3, seed=0):
    return ContextEncoder(FEATURES, latent_dim, [32], generator=torch.Generator().manual_seed(seed))


def test_the_posterior_is_the_normalised_product_of_the_factors_whatever_their_order():
    model = encoder()
    context = torch.randn(4, 9, FEATURES, generator=torch.Generator().manual_seed(1))
    mean, variance = model.posterior(context)
    factor_means, factor_variances = model.factors(context)
    precision = (1 / factor_variances).sum(dim=1)
    torch.testing.assert_close(variance, 1 / precision)
    torch.testing.assert_close(mean, (factor_means / factor_variances).sum(dim=1) / precision)
    shuffled = context[:, torch.randperm(9, generator=torch.Generator().manual_seed(2))]
    torch.testing.assert_close(model.posterior(shuffled), (mean, variance))
    one_mean, one_variance = model.posterior(context[:, :1])
    torch.testing.assert_close((one_mean, one_variance), (factor_means[:, 0], factor_variances[:, 0]))
    assert (variance < factor_variances.min(dim=1).values).all()  # more evidence, a narrower posterior
    with pytest.raises(ValueError, match="at least one transition per task"):
        model.posterior(context[:, :0])
    with pytest.raises(ValueError, match=r"must have 7 features \(\[s; a; r; s′\]\), got 6"):
        model.posterior(context[..., :6])


def test_kl_to_the_prior_is_the_closed_form():
    mean, variance = torch.randn(5, 3), torch.rand(5, 3) + 0.1
    expected = torch.distributions.kl_divergence(
        torch.distributions.Normal(mean, variance.sqrt()), torch.distributions.Normal(0.0, 1.0)
    ).sum(dim=-1)
    torch.testing.assert_close(kl_to_prior(mean, variance), expected)


class HistoryAgent:
    def __init__(self) -> None:
        self.history = ContextHistory()

    def reset(self, observation, horizon):
        self.history.start_episode(observation)

    def act(self, observation):
        self.history.observe(observation)
        action = np.array([0.6, -0.8])
        self.history.acted(observation, action)
        return action


def test_an_agent_s_history_holds_every_transition_of_its_task_with_the_task_s_rewards():
    protocol = PointDirectionProtocol("goalbench/PointDirection-smoke-v1")  # 3 episodes of 10 steps per task
    agents: list[HistoryAgent] = []
    protocol.evaluate(AgentMethod(lambda: agents.append(HistoryAgent()) or agents[-1]))
    context = agents[0].history.context()
    # [s; a; r; s′] with the toy's 1-D clock for s: every step but the last episode's last (no reset follows it)
    assert context is not None and context.shape == (1, 29, 1 + 2 + 1 + 1)
    direction = protocol.cases()["tasks"][0]
    np.testing.assert_allclose(context[0, :, 1:3], np.tile([0.6, -0.8], (29, 1)), rtol=1e-6)
    np.testing.assert_allclose(context[0, :, 3], np.full(29, np.array([0.6, -0.8]) @ direction), rtol=1e-6)
    np.testing.assert_allclose(context[0, :, 4] - context[0, :, 0], np.full(29, 0.1), atol=1e-6)  # the clock's step


def toy_contexts(tasks: np.ndarray, transitions: int, rng: np.random.Generator) -> torch.Tensor:
    """Random-action transitions of each toy task (a ∈ [−1, 1]², unit-disc velocities), (tasks, N, features)."""
    actions = rng.uniform(-1, 1, size=(len(tasks), transitions, 2))
    velocity = actions / np.maximum(1.0, np.linalg.norm(actions, axis=-1, keepdims=True))
    states = rng.uniform(-2, 2, size=actions.shape)
    rewards = np.einsum("tnk,tk->tn", velocity, tasks)
    return transition_features(states, actions, rewards, states + 0.1 * velocity)


def test_the_encoder_learns_with_the_reward_decoder_to_tell_the_directions_apart():
    torch.manual_seed(0)
    rng, generator = np.random.default_rng(0), torch.Generator().manual_seed(0)
    model = encoder(latent_dim=2)
    decoder = RewardDecoder(2 + 2 + 2 + 2, [64, 64], generator=generator)
    optimiser = torch.optim.Adam([*model.parameters(), *decoder.parameters()], lr=3e-3)
    train = POINT_DIRECTIONS.tasks("train")
    for _ in range(800):
        tasks = train[rng.integers(len(train), size=16)]
        context, batch = toy_contexts(tasks, 32, rng), toy_contexts(tasks, 32, rng)
        mean, variance = model.posterior(context)
        latent = sample_latent(mean, variance, generator)[:, None].expand(-1, 32, -1)
        predicted = decoder(batch[..., :2], batch[..., 2:4], batch[..., 5:], latent)
        # KL weight 0.01: at 0.1 the posterior collapsed to the prior here (KL 0.01 nats, the rewards unexplained).
        loss = (predicted - batch[..., 4]).square().mean() + 0.01 * kl_to_prior(mean, variance).mean()
        optimiser.zero_grad()
        loss.backward()
        optimiser.step()
    # Unseen directions: rewards of fresh transitions, decoded with z inferred from another context of the same
    # task, against the same decoder given the prior's mean (no task information).
    test = POINT_DIRECTIONS.tasks("test")
    with torch.no_grad():
        mean, _ = model.posterior(toy_contexts(test, 32, rng))
        batch = toy_contexts(test, 64, rng)
        rewards = batch[..., 4]

        def explained(latent):
            predicted = decoder(batch[..., :2], batch[..., 2:4], batch[..., 5:], latent[:, None].expand(-1, 64, -1))
            return 1 - float((predicted - rewards).square().mean() / rewards.var())

        assert explained(mean) > 0.8 and explained(torch.zeros_like(mean)) < 0.2
