"""PETS (baselines/pets.py): the ensemble's NLL learns a noisy system's mean and variance, TS-∞ particles keep their
member, CEM finds a known optimum with one batched model call per horizon step, bad settings are named, it resumes
bit for bit, and it trains and is evaluated through the real evaluators of 2D Navigation and Push and Reach.

Measured at the default sizes (B = 5, P = 20, CEM 500 / 50 / 5, H = 30, 3 × 200) on one CPU core while the other ran
a reference run: 6.8 s per planned action on goalbench/Navigation2D-v1 and 6.9 s on goalbench/SawyerPushAndReach-v1
(after the random episode's training round; about 250 GFLOP an action: a GPU method).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import test_resume_contract as resume_contract
import torch
from goalbench.baselines.core.networks import adam
from goalbench.baselines.core.replay import EpisodeReplayBuffer, RelabelConfig
from goalbench.baselines.pets import PETS, CEMPlanner, PETSConfig, ProbabilisticEnsemble
from goalbench.benchmark.interfaces import make_config
from goalbench.benchmark.registry import protocol_for
from goalbench.envs.core import OBSERVATION_KEYS
from helpers import assert_same_state

NAVIGATION = "goalbench/Navigation2D-smoke-v1"  # horizon 40, 5 hard cases
PUSH_AND_REACH = "goalbench/SawyerPushAndReach-smoke-v1"  # horizon 20, 5 cases x 4 repeats
TINY = {
    "ensemble_size": 2,
    "hidden_sizes": [32, 32],
    "weight_decays": [1e-4, 1e-4, 1e-4],
    "particles": 4,
    "population": 40,
    "elites": 5,
    "iterations": 2,
    "planning_horizon": 8,
    "buffer_capacity": 2_000,
}
CPU = torch.device("cpu")


def tiny_config(**overrides) -> PETSConfig:
    return make_config(PETSConfig, {**TINY, **overrides})


def test_the_nll_recovers_a_noisy_linear_systems_mean_and_variance_in_every_member():
    # s' = s + (0.5 a + 0.1 s_0, -0.2 s_1) + N(0, diag(0.05², 0.2²)): a mean linear in (s, a), noise per dimension.
    rng = np.random.default_rng(0)
    noise_std = np.array([0.05, 0.2])

    def transitions(n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        states, actions = rng.uniform(-1, 1, size=(n, 2)), rng.uniform(-1, 1, size=(n, 1))
        mean_delta = np.stack([0.5 * actions[:, 0] + 0.1 * states[:, 0], -0.2 * states[:, 1]], axis=1)
        return states, actions, states + mean_delta + noise_std * rng.standard_normal((n, 2))

    states, actions, next_states = transitions(4_000)
    config = tiny_config(weight_decays=[0.0, 0.0, 0.0])
    ensemble = ProbabilisticEnsemble(2, 1, config, generator=torch.Generator().manual_seed(0), device=CPU)
    ensemble.set_statistics(states, actions, next_states - states)
    data = [torch.as_tensor(rows, dtype=torch.float32) for rows in (states, actions, next_states)]
    optimizer = adam(ensemble.parameters(), 3e-3)
    for _ in range(800):
        rows = torch.as_tensor(rng.integers(len(states), size=(2, 128)))  # each member its own rows
        loss = ensemble.member_nll(*(values[rows] for values in data)).sum() + ensemble.regulariser()
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()

    test_states, test_actions, _ = transitions(500)
    with torch.no_grad():
        inputs = [torch.as_tensor(rows, dtype=torch.float32).expand(2, -1, -1) for rows in (test_states, test_actions)]
        mean, log_variance = ensemble.distribution(*inputs)
    delta_std = ensemble.statistic("delta_std")
    predicted_delta = (ensemble.statistic("delta_mean") + delta_std * mean).numpy()
    predicted_std = (delta_std * torch.exp(0.5 * log_variance)).numpy()
    true_delta = np.stack([0.5 * test_actions[:, 0] + 0.1 * test_states[:, 0], -0.2 * test_states[:, 1]], axis=1)
    # Measured: mean errors 0.006-0.010 and 0.019 (noise 0.05 and 0.2), standard deviations within 1.2% in both members.
    mean_error = np.abs(predicted_delta - true_delta).mean(axis=1)  # (member, dimension)
    median_std = np.median(predicted_std, axis=1)
    assert np.all(mean_error < 0.2 * noise_std), mean_error
    np.testing.assert_allclose(median_std, np.broadcast_to(noise_std, (2, 2)), rtol=0.1)


def constant_member_ensemble(means: list[float], log_variances: list[float]) -> ProbabilisticEnsemble:
    """A 1-D ensemble whose member b predicts the state change N(means[b], e^log_variances[b]) whatever (s, a)."""
    config = tiny_config(ensemble_size=len(means), hidden_sizes=[4], weight_decays=[0.0, 0.0], particles=len(means))
    ensemble = ProbabilisticEnsemble(1, 1, config, generator=torch.Generator().manual_seed(0), device=CPU)
    with torch.no_grad():
        for weight in ensemble.weights:
            weight.zero_()
        ensemble.biases[-1][:, 0, 0] = torch.tensor(means)
        ensemble.biases[-1][:, 0, 1] = torch.tensor(log_variances)  # inside the soft bounds (−10, 0.5)
    return ensemble


def test_ts_infinity_particles_keep_their_member_for_the_whole_horizon():
    # Member 0 moves +1 per step (with noise of about 0.007), member 1 −0.5: a particle that changed member on the
    # way would take a step of the other's size. Member 2 is noisy: its particles spread as √t e^{ℓ/2}.
    ensemble = constant_member_ensemble([1.0, -0.5, 0.0], [-20.0, -20.0, -1.0])
    seen: list[np.ndarray] = []

    def reward(states: np.ndarray, goal: np.ndarray) -> np.ndarray:
        seen.append(states)
        return states[..., 0]  # R = mean over particles of Σ_t s_t

    horizon, population, particles = 6, 50, 30
    config = tiny_config(
        ensemble_size=3, particles=particles, population=population, elites=5, planning_horizon=horizon
    )
    planner = CEMPlanner(
        ensemble, reward, np.array([-1.0]), np.array([1.0]), ensemble_size=3, config=config, device=CPU
    )
    sequences = torch.zeros((population, horizon, 1))
    returns = planner.returns(np.zeros(1), sequences, np.zeros(1), torch.Generator().manual_seed(0))
    (trajectories,) = seen  # (H, B, rows, 1): one reward call on every predicted state
    assert trajectories.shape == (horizon, 3, population * particles // 3, 1)
    steps = np.diff(trajectories[..., 0], axis=0, prepend=0.0)
    np.testing.assert_allclose(steps[:, 0], 1.0, atol=0.1)  # every step of every particle of member 0
    np.testing.assert_allclose(steps[:, 1], -0.5, atol=0.1)
    with torch.no_grad():
        _, log_variance = ensemble.distribution(torch.zeros(3, 1, 1), torch.zeros(3, 1, 1))
    spread = trajectories[:, 2, :, 0].std(axis=1)  # sampled, not the mean: √t · e^{ℓ/2}
    expected_spread = np.sqrt(np.arange(1, horizon + 1)) * math.exp(0.5 * float(log_variance[2, 0, 0]))
    np.testing.assert_allclose(spread, expected_spread, rtol=0.1)
    # Sequence k's return averages its P/B particles (rows k·P/B ..) of every member.
    per_sequence = trajectories[..., 0].sum(axis=0).reshape(3, population, particles // 3).mean(axis=(0, 2))
    np.testing.assert_allclose(returns.numpy(), per_sequence, rtol=1e-6)


def test_cem_finds_a_quadratic_optimum_with_one_batched_call_per_horizon_step():
    calls: list[tuple[int, ...]] = []

    def integrator(states: torch.Tensor, actions: torch.Tensor, generator: torch.Generator) -> torch.Tensor:
        calls.append(tuple(states.shape))
        return states + actions

    goal = np.array([0.5, -0.3])

    def reward(states: np.ndarray, goal: np.ndarray) -> np.ndarray:
        return -np.square(states - goal).sum(axis=-1)

    horizon, iterations = 3, 6
    config = tiny_config(
        particles=4, population=300, elites=30, iterations=iterations, planning_horizon=horizon, variance_threshold=0.0
    )
    box = (np.array([-1.0, -1.0]), np.array([1.0, 1.0]))
    planner = CEMPlanner(integrator, reward, *box, ensemble_size=2, config=config, device=CPU)
    action = planner.plan(np.zeros(2), goal, torch.Generator().manual_seed(0))
    # One call per horizon step and iteration, each with all population x particles rows (P / B = 2 per member).
    assert calls == [(2, 300 * 2, 2)] * (horizon * iterations)
    np.testing.assert_allclose(action, goal, atol=0.05)  # the optimum: reach the goal at once, then stay
    np.testing.assert_allclose(planner.mean.numpy(), np.zeros((horizon, 2)), atol=0.05)  # the shifted plan: stay
    planner.reset()
    np.testing.assert_array_equal(planner.mean.numpy(), np.zeros((horizon, 2)))


@pytest.mark.parametrize(
    ("override", "message"),
    [
        ({"particles": 0}, r"particles must be a positive integer \(at least 1\), got 0"),
        ({"particles": 5}, r"particles must be a multiple of ensemble_size = 2 .*got 5"),
        ({"elites": 41}, r"elites must be at most population = 40 .*1 <= elites <= population; got 41"),
        ({"ensemble_size": 0}, r"ensemble_size must be a positive integer \(at least 1\), got 0"),
        ({"planning_horizon": 0}, r"planning_horizon must be a positive integer \(at least 1\), got 0"),
        ({"weight_decays": [0.0]}, r"weight_decays must be 3 non-negative numbers, one per weight layer"),
        ({"alpha": 1.0}, r"alpha must be in \[0, 1\)"),
    ],
)
def test_bad_settings_are_named_with_the_valid_range(override, message):
    with pytest.raises(ValueError, match=message):
        tiny_config(**override)


def test_the_buffer_gives_every_stored_transition_for_the_training_rounds():
    buffer = EpisodeReplayBuffer(
        None, capacity=10, max_episode_steps=5, observation_dim=1, goal_dim=1, action_dim=1, relabel=RelabelConfig()
    )
    for first, steps in ((0.0, 3), (10.0, 5)):  # episodes of different lengths: s_t = first + t, a_t = -(first + t)
        states = first + np.arange(steps + 1, dtype=np.float64)[:, None]
        buffer.add_episode({key: states for key in OBSERVATION_KEYS}, -states[:-1])
    observations, actions, next_observations = buffer.transitions()
    expected = np.array([0, 1, 2, 10, 11, 12, 13, 14], dtype=np.float32)[:, None]
    np.testing.assert_array_equal(observations, expected)
    np.testing.assert_array_equal(actions, -expected)
    np.testing.assert_array_equal(next_observations, expected + 1)


def test_resume_from_a_checkpoint_equals_the_uninterrupted_run():
    resume_contract.test_resume_from_a_pickled_state_equals_the_uninterrupted_run("pets")


def test_smoke_training_through_the_evaluator_beats_random_actions_and_leaves_training_unchanged():
    method = PETS(NAVIGATION, tiny_config(), seed=0)
    first = method.train(method.horizon)  # the random episode, then a training round
    assert set(first) == {"episode_return", "buffer_transitions", "model_loss", "model_nll"}
    trained = method.train(2 * method.horizon)  # two planned episodes
    assert trained["buffer_transitions"] == 3 * method.horizon and np.isfinite(trained["model_nll"])
    before = method.state_dict()
    protocol = protocol_for(NAVIGATION)
    planned = protocol.evaluate(method).metrics
    assert_same_state(method.state_dict(), before)  # evaluation plans on copies

    class RandomActions:
        def agent(self):
            rng = np.random.default_rng(0)

            class Agent:
                def reset(self, observation, horizon):
                    pass

                def act(self, observation):
                    return rng.uniform(-1.0, 1.0, size=2)

            return Agent()

    random = protocol.evaluate(RandomActions()).metrics
    # Measured on the 5 hard cases: 2.78 (greedy: it stops on the U's base, as straight-at-the-goal does) against
    # random's 3.54; neither succeeds.
    assert planned["final_distance"] < random["final_distance"] - 0.3, (planned, random)
    method.close()


def test_push_and_reach_trains_and_is_evaluated():
    method = PETS(PUSH_AND_REACH, tiny_config(population=20, planning_horizon=4), seed=0)
    diagnostics = method.train(2 * method.horizon)
    assert np.isfinite(diagnostics["model_nll"]) and diagnostics["buffer_transitions"] == 2 * method.horizon
    metrics = protocol_for(PUSH_AND_REACH).evaluate(method).metrics
    assert all(np.isfinite(metrics[name]) for name in ("final_distance", "puck_distance", "hand_distance"))
    method.close()
