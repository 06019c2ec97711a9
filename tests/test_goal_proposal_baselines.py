"""The goal-proposal baselines of Figs 3.12/3.14 built on Skew-Fit's RIG loop: Rank-Based Priority (goals ∝ novelty
rank of the VAE density) and DISCERN-g (a non-parametric buffer of past observations): where their goals come
from, their bookkeeping, resumption, bad configs."""

from __future__ import annotations

import copy

import numpy as np
import pytest
from goalbench.baselines.discern import DISCERNImages, DISCERNImagesConfig
from goalbench.baselines.discern_g import DISCERNGoals, DISCERNGoalsConfig
from goalbench.baselines.rank_priority import RankPriority, RankPriorityConfig, rank_probabilities
from goalbench.benchmark.interfaces import make_config
from helpers import SKEWFIT_SMALL
from rendering import requires_gl

TASK = "goalbench/VisualReacher-smoke-v1"  # 48 px, horizon 15
SMALL = {**SKEWFIT_SMALL, "vae_initial_train_batches": 3, "vae_train_batches": 2, "num_latents": 4}


def test_rank_probabilities_favour_rare_states_by_rank_not_by_ratio():
    probabilities = rank_probabilities(np.array([-10.0, -1e6, -20.0]))
    assert probabilities == pytest.approx(np.array([1, 3, 2]) / 6)  # the rarest (−1e6) gets rank 3, not all mass
    assert rank_probabilities(np.array([-5.0, -5.0])) == pytest.approx([0.5, 0.5])  # ties share their rank
    with pytest.raises(ValueError, match="finite"):
        rank_probabilities(np.array([np.nan]))


@requires_gl
def test_rank_priority_proposes_stored_latents_by_novelty_rank():
    method = RankPriority(TASK, make_config(RankPriorityConfig, SMALL), seed=0)
    method.train(45)
    assert method.vae_data.skew_started and method.config.alpha == 0.0
    rows = method.buffer.state_rows()
    state = method.vae_data.sampler.state_dict()
    state["log_densities"][rows] = -1e4
    rare = rows[5]
    state["log_densities"][rare] = -2e4  # one state far rarer than the rest
    method.vae_data.sampler.load_state_dict(state)
    goals = method.propose_goals(4000, np.random.default_rng(0))
    hits = np.mean(np.all(goals == method.buffer.latents_at([rare]).astype(np.float32), axis=1))
    # rank n of n rows with the other n − 1 tied at average rank n/2: p = n / (n + (n − 1) n / 2) = 2 / (n + 1)
    assert hits == pytest.approx(2 / (len(rows) + 1), rel=0.5)
    assert hits > 2 / len(rows)  # more often than a uniform draw, far less often than q̂^α would make it


@requires_gl
def test_discern_g_goals_come_from_its_goal_buffer_and_follow_the_encoder():
    method = DISCERNGoals(
        TASK, make_config(DISCERNGoalsConfig, {**SMALL, "goal_buffer_size": 8, "goal_submit_probability": 0.5}), seed=0
    )
    method.train(75)  # 5 episodes of 16 states: about 40 candidates for 8 entries
    assert len(method.goals.goal_images) == 8
    assert method.vae_data.sampler.log_densities.size == 0  # no density estimated
    goals = method.propose_goals(64, np.random.default_rng(1))
    assert all(any(np.array_equal(goal, entry) for entry in method.goals.goal_latents) for goal in goals)
    np.testing.assert_allclose(method.goals.goal_latents, method.encode(method.goals.goal_images)[0], atol=1e-5)


@requires_gl
@pytest.mark.parametrize(
    "method_class, config_class",
    [(RankPriority, RankPriorityConfig), (DISCERNGoals, DISCERNGoalsConfig), (DISCERNImages, DISCERNImagesConfig)],
)
def test_resumed_run_matches_the_uninterrupted_one(method_class, config_class):
    config = make_config(config_class, SMALL)
    method = method_class(TASK, config, seed=3)
    method.train(45)
    checkpoint = copy.deepcopy(method.state_dict())
    expected = method.train(30)
    resumed = method_class(TASK, config, seed=3)
    resumed.load_state_dict(checkpoint)
    timing = "skew_time_share"  # wall time, the one value that may differ
    assert {key: value for key, value in resumed.train(30).items() if key != timing} == pytest.approx(
        {key: value for key, value in expected.items() if key != timing}, nan_ok=True
    )
    np.testing.assert_array_equal(
        resumed.buffer.latents_at(resumed.buffer.state_rows()), method.buffer.latents_at(method.buffer.state_rows())
    )


def test_discern_g_refuses_bad_configs():
    with pytest.raises(ValueError, match="alpha must be 0"):
        make_config(DISCERNGoalsConfig, {"alpha": -1.0})
    with pytest.raises(ValueError, match="goal_buffer_size"):
        make_config(DISCERNGoalsConfig, {"goal_buffer_size": 0})
    with pytest.raises(ValueError, match="goal_submit_probability"):
        make_config(DISCERNGoalsConfig, {"goal_submit_probability": 0.0})


@requires_gl
def test_discern_on_images_learns_its_reward_on_latents_and_proposes_from_its_goal_buffer():
    method = DISCERNImages(TASK, make_config(DISCERNImagesConfig, {**SMALL, "num_decoys": 7}), seed=0)
    diagnostics = method.train(60)  # SAC updates from the third episode on (the buffer then holds a batch)
    assert np.isfinite(diagnostics["discriminator_loss"]) and 0.0 <= diagnostics["discern_reward"]
    assert method.learner.embedding.net[0].in_features == method.config.latent_dim
    goals = method.propose_goals(16, np.random.default_rng(0))
    assert all(any(np.array_equal(goal, entry) for entry in method.goals.goal_latents) for goal in goals)


def test_discern_on_images_refuses_settings_its_discriminator_cannot_use():
    with pytest.raises(ValueError, match="num_decoys"):
        make_config(DISCERNImagesConfig, {"num_decoys": 1024, "sac": {"batch_size": 32}})
    with pytest.raises(ValueError, match="learner must be 'sac'"):
        make_config(DISCERNImagesConfig, {"learner": "td3"})
    with pytest.raises(ValueError, match="hindsight"):
        make_config(DISCERNImagesConfig, {"relabel": {"env": 1.0}})
