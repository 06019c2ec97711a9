"""State-based Skew-Fit on the Ant labyrinth (Fig 3.12): p_skewed favours rarely reached goals, α = 0 is uniform,
exploration and relabelling goals come from the ``propose_goals`` hook, resuming is exact, the goal-entropy
diagnostic, the density-free variant for the baselines, Table C.5's defaults and bad configs."""

from __future__ import annotations

import copy

import numpy as np
import pytest
import torch
from goalbench.baselines.core.replay import Strategy
from goalbench.baselines.skewfit_state import SkewFitState, SkewFitStateConfig
from goalbench.benchmark.interfaces import make_config
from goalbench.benchmark.registry import protocol_for
from helpers import SKEWFIT_STATE_SMALL, SKEWFIT_STATE_TASK, fill_unbalanced, in_sparse_room

TASK, SMALL = SKEWFIT_STATE_TASK, SKEWFIT_STATE_SMALL


def skewfit(method_class: type = SkewFitState, seed: int = 0, **overrides) -> SkewFitState:
    return method_class(TASK, make_config(SkewFitStateConfig, {**SMALL, **overrides}), seed=seed)


def test_p_skewed_puts_more_mass_per_goal_on_the_rarely_reached_room():
    method = skewfit(vae_hidden_sizes=[64, 64], vae_initial_train_batches=400, num_latents=10)
    fill_unbalanced(method, np.random.default_rng(0))
    assert not method.skew_ready
    method._train_vae(round_step=0)  # an MLE round (before start_skew_steps)
    assert method.skew_ready and len(method.candidate_goals) == len(method.buffer) == 500  # all goals, weight 1
    np.testing.assert_array_equal(method.candidate_log_weights, 0.0)
    sparse = in_sparse_room(method.candidate_goals)
    assert sparse.sum() == 50
    density_ratio = method.candidate_log_densities[~sparse].mean() - method.candidate_log_densities[sparse].mean()
    assert density_ratio > 1.0  # the VAE finds the start region denser
    per_goal_sparse = method.skewed_probabilities[sparse].mean()
    per_goal_dense = method.skewed_probabilities[~sparse].mean()
    assert per_goal_sparse > 10 * per_goal_dense
    # SIR draws of p_skewed (what exploration, relabelling and skewed VAE rounds use) follow it: the far room holds
    # a tenth of the buffer but most of the goals.
    goals = method.propose_goals(4000, np.random.default_rng(1))
    assert np.mean(in_sparse_room(goals)) > 0.5


def test_alpha_zero_is_uniform_over_the_buffer_and_subsamples_carry_their_weight():
    method = skewfit(alpha=0.0)
    fill_unbalanced(method, np.random.default_rng(0))
    method._train_vae(round_step=0)
    np.testing.assert_allclose(method.skewed_probabilities, 1 / 500)
    # A subsample of 100 of the 500 goals stands for 5 each; an episode added after the round weighs 1.
    method = skewfit(alpha=0.0, density_candidates=100)
    fill_unbalanced(method, np.random.default_rng(0))
    method._train_vae(round_step=0)
    assert len(method.candidate_goals) == 100 and len(np.unique(method.candidate_goals, axis=0)) == 100
    method._add_candidates(np.zeros((50, 2)))
    np.testing.assert_allclose(method.skewed_probabilities[:100], 5 / 550)
    np.testing.assert_allclose(method.skewed_probabilities[100:], 1 / 550)


class ConstantProposal(SkewFitState):
    """A goal-proposal baseline that always proposes one goal, recording each call's size."""

    GOAL = np.array([2.0, -6.0], dtype=np.float32)

    def __init__(self, *args, **kwargs) -> None:
        self.calls: list[int] = []
        self.episodes_observed: list[tuple[np.ndarray, np.ndarray]] = []
        super().__init__(*args, **kwargs)

    def propose_goals(self, n: int, rng: np.random.Generator) -> np.ndarray:
        self.calls.append(n)
        return np.tile(self.GOAL, (n, 1))

    def observe_episode(self, achieved_goals, desired_goal, infos) -> None:
        self.episodes_observed.append((achieved_goals, desired_goal))


def test_exploration_and_relabelling_goals_come_from_propose_goals():
    method = skewfit(ConstantProposal, relabel={"sampler": 1.0}, vae_train_every=10_000)
    method.train(150)
    first_start = method.buffer._achieved_goals[0, 0]
    np.testing.assert_array_equal(method.buffer._desired_goals[0], np.tile(first_start, (50, 1)))  # empty buffer
    np.testing.assert_array_equal(method.buffer._desired_goals[1:3], np.tile(ConstantProposal.GOAL, (2, 50, 1)))
    assert method.calls[0] == 1 and method.calls.count(1) == 2  # the exploration goals of episodes 2 and 3
    assert method.learner.num_updates > 0 and method.calls[-1] == 1000  # train()'s goal-entropy draw
    assert set(method.calls[:-1]) == {1, 32}  # and otherwise one call per relabelled batch
    batch = method.buffer.sample(32, np.random.default_rng(0))
    np.testing.assert_array_equal(batch.desired_goal, np.tile(ConstantProposal.GOAL, (32, 1)))
    assert np.all(batch.strategy == Strategy.SAMPLER)
    np.testing.assert_allclose(
        batch.reward, -np.linalg.norm(batch.next_achieved_goal - ConstantProposal.GOAL, axis=1), rtol=1e-6
    )  # the task's own reward
    assert len(method.episodes_observed) == 3
    achieved, goal = method.episodes_observed[1]
    assert achieved.shape == (51, 2) and np.array_equal(goal, ConstantProposal.GOAL)


def test_skewed_vae_rounds_and_exploration_goals_use_p_skewed():
    method = skewfit()
    method.train(50)  # an MLE round at step 50; p_skewed from then on
    assert method.vae_rounds == 1 and method.vae_diagnostics["vae_skewed_round"] == 0.0
    diagnostics = method.train(50)  # the round at step 100 = start_skew_steps is skewed
    assert diagnostics["vae_skewed_round"] == 1.0 and np.isfinite(diagnostics["vae_loss"])
    assert 0.0 < diagnostics["skew_time_share"] < 1.0 and 0.0 < diagnostics["vae_time_share"] < 1.0
    candidates = method.candidate_goals.copy()
    method.train(50)
    goal = method.buffer._desired_goals[2, 0]
    assert np.any(np.all(candidates == goal, axis=1))  # episode 3's goal is a candidate of p_skewed
    assert np.isfinite(protocol_for(TASK).evaluate(method).metrics["final_distance"])  # the evaluation agent


def test_resuming_from_a_checkpoint_equals_the_uninterrupted_run():
    overrides = {"seed": 3, "density_candidates": 60}  # subsampled candidates from the second round on
    whole = skewfit(**overrides)
    whole.train(100)
    whole_diagnostics = whole.train(100)
    first = skewfit(**overrides)
    first.train(100)
    resumed = skewfit(**overrides)
    resumed.load_state_dict(copy.deepcopy(first.state_dict()))
    resumed_diagnostics = resumed.train(100)
    for a, b in zip(
        [*whole.learner.actor.parameters(), *whole.vae.parameters()],
        [*resumed.learner.actor.parameters(), *resumed.vae.parameters()],
    ):
        torch.testing.assert_close(a, b, rtol=0, atol=0)
    np.testing.assert_array_equal(whole.buffer._observations, resumed.buffer._observations)
    np.testing.assert_array_equal(whole.buffer._desired_goals, resumed.buffer._desired_goals)
    np.testing.assert_array_equal(whole.candidate_goals, resumed.candidate_goals)
    np.testing.assert_array_equal(whole.skewed_probabilities, resumed.skewed_probabilities)
    assert whole.rng.bit_generator.state == resumed.rng.bit_generator.state
    for key in ("vae_loss", "goal_coverage_entropy", "episode_return", "critic_loss"):
        assert whole_diagnostics[key] == resumed_diagnostics[key]


def test_goal_coverage_entropy_is_bounded_and_leaves_the_training_generators_alone():
    method = skewfit()
    diagnostics = method.train(100)
    cells = method.config.entropy_bins**2
    assert 0.0 <= diagnostics["goal_coverage_entropy"] <= np.log(cells)
    rng_state, torch_state = copy.deepcopy(method.rng.bit_generator.state), method.vae_generator.get_state()
    assert method.goal_coverage_entropy() == diagnostics["goal_coverage_entropy"]  # a fixed draw of the same p_skewed
    assert method.rng.bit_generator.state == rng_state and torch.equal(method.vae_generator.get_state(), torch_state)
    # One goal everywhere is zero entropy; a grid-filling proposal reaches log(cells).
    constant = skewfit(ConstantProposal)
    constant.train(50)
    assert constant.goal_coverage_entropy() == 0.0
    centres = (np.arange(16) + 0.5) * 2.0 - 16.0
    grid = np.stack(np.meshgrid(centres, centres), axis=-1).reshape(-1, 2)
    constant.propose_goals = lambda n, rng: grid[np.arange(n) % len(grid)]
    assert constant.goal_coverage_entropy() == pytest.approx(np.log(cells), abs=0.01)


class UniformBufferGoals(SkewFitState):
    """HER's goal distribution: no density model, uniform stored goals (α = 0)."""

    estimates_densities = False


def test_without_densities_there_is_no_vae_and_goals_are_uniform_buffer_goals():
    method = skewfit(UniformBufferGoals)
    diagnostics = method.train(100)
    assert method.vae is None and not method.skew_ready and "vae_loss" not in diagnostics
    assert diagnostics["skew_time_share"] == 0.0
    state = copy.deepcopy(method.rng.bit_generator.state)
    goals = method.propose_goals(5, method.rng)
    method.rng.bit_generator.state = state
    np.testing.assert_array_equal(goals, method.buffer.sample_achieved_goals(5, method.rng))
    resumed = skewfit(UniformBufferGoals)
    resumed.load_state_dict(method.state_dict())
    with pytest.raises(ValueError, match="state lacks 'vae'"):
        skewfit().load_state_dict(method.state_dict())


def test_defaults_are_table_c5():
    config = SkewFitStateConfig()
    assert (config.updates_per_step, config.sac.batch_size, config.sac.gamma, config.sac.reward_scale) == (
        0.25,
        512,
        299 / 300,
        10.0,
    )
    assert (tuple(config.sac.hidden_sizes), config.buffer_capacity, config.vae_batch_size, config.num_latents) == (
        (400, 300),
        1_000_000,
        64,
        10,
    )
    assert (config.beta, config.latent_dim, config.alpha) == (10.0, 2, -2.5)
    assert (
        config.vae_train_every,
        config.start_skew_steps,
        config.vae_initial_train_batches,
        config.vae_train_batches,
    ) == (4_000, 40_000, 1_000, 200)  # schedule 3
    assert (config.relabel.sampler, config.relabel.future) == (0.5, 0.3)


@pytest.mark.parametrize(
    "overrides, message",
    [
        ({"alpha": 0.5}, "alpha must be a finite number <= 0"),
        ({"alpha": float("nan")}, "alpha must be a finite number <= 0"),
        ({"learner": "td3"}, "runs SAC only"),
        ({"latent_dim": 0}, "latent_dim must be a positive integer"),
        ({"vae_train_every": 0}, "vae_train_every must be a positive integer"),
        ({"density_candidates": 1.5}, "density_candidates must be a positive integer"),
        ({"entropy_bins": 0}, "entropy_bins must be a positive integer"),
        ({"start_skew_steps": -1}, "start_skew_steps must be a non-negative integer"),
        ({"decoder_std": 0.0}, "decoder_std must be positive"),
        ({"beta": -1.0}, "beta must be >= 0"),
        ({"vae_hidden_sizes": []}, "vae_hidden_sizes must be a non-empty list"),
        ({"relabel": {"sampler": 0.8, "future": 0.3}}, "must sum to at most 1"),
    ],
)
def test_bad_configs_are_refused(overrides, message):
    with pytest.raises(ValueError, match=message):
        make_config(SkewFitStateConfig, overrides)
