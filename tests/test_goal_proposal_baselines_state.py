"""The state-based (Ant labyrinth, Fig 3.12) goal-proposal baselines built on ``SkewFitState``: Rank-Based Priority
(goals ∝ weight · novelty rank of the candidates), DISCERN-g (a non-parametric buffer of achieved goals) and
#-Exploration (HER's goals plus a SimHash count bonus in the relabelled reward): where their goals and rewards come
from, resumption, bad configs."""

from __future__ import annotations

import copy

import numpy as np
import pytest
import torch
from goalbench.baselines.core.hash_count import count_bonus
from goalbench.baselines.discern_g import DISCERNGoalsState, DISCERNGoalsStateConfig, GoalBuffer
from goalbench.baselines.hash_exploration import HashExplorationState, HashExplorationStateConfig
from goalbench.baselines.rank_priority import RankPriorityState, RankPriorityStateConfig, rank_probabilities
from goalbench.benchmark.interfaces import make_config
from helpers import SKEWFIT_STATE_SMALL, SKEWFIT_STATE_TASK, fill_unbalanced, in_sparse_room

TASK, SMALL = SKEWFIT_STATE_TASK, SKEWFIT_STATE_SMALL
CONFIGS = {
    RankPriorityState: RankPriorityStateConfig,
    DISCERNGoalsState: DISCERNGoalsStateConfig,
    HashExplorationState: HashExplorationStateConfig,
}


def build(method_class: type, seed: int = 0, **overrides):
    return method_class(TASK, make_config(CONFIGS[method_class], {**SMALL, **overrides}), seed=seed)


# --- Rank-Based Priority -------------------------------------------------------------------------------------


def test_weighted_ranks_count_each_candidate_as_the_goals_it_stands_for():
    log_densities = np.array([-3.0, -1.0, -7.0, -1.0])
    np.testing.assert_allclose(rank_probabilities(log_densities, np.ones(4)), rank_probabilities(log_densities))
    # A candidate of weight 3 is three goals of its density: it gets the total probability of those three rows.
    weights = np.array([3.0, 1.0, 2.0, 1.0])
    expanded = rank_probabilities(np.repeat(log_densities, weights.astype(int)))
    owner = np.repeat(np.arange(4), weights.astype(int))
    np.testing.assert_allclose(rank_probabilities(log_densities, weights), np.bincount(owner, weights=expanded))
    with pytest.raises(ValueError, match="weights must be finite positive"):
        rank_probabilities(log_densities, np.array([1.0, 0.0, 1.0, 1.0]))
    with pytest.raises(ValueError, match="weights must be finite positive"):
        rank_probabilities(log_densities, np.ones(3))


def test_rank_priority_state_proposes_rarer_goals_more_often_but_bounded_by_rank():
    method = build(RankPriorityState, vae_hidden_sizes=[64, 64], vae_initial_train_batches=400, num_latents=10)
    assert method.config.alpha == 0.0
    fill_unbalanced(method, np.random.default_rng(0))
    state = copy.deepcopy(method.rng.bit_generator.state)  # before densities: uniform stored goals
    goals = method.propose_goals(5, method.rng)
    method.rng.bit_generator.state = state
    np.testing.assert_array_equal(goals, method.buffer.sample_achieved_goals(5, method.rng))
    method._train_vae(round_step=0)
    sparse = in_sparse_room(method.candidate_goals)
    assert len(sparse) == 500 and sparse.sum() == 50
    # The far room is a tenth of the goals; ranked rarest, its 50 goals hold ranks 451..500: 18.98 % of Σ rank at
    # most, whatever its density ratio (p_skewed's q̂^α has no such bound).
    rank_bound = np.arange(451, 501).sum() / np.arange(1, 501).sum()
    share = method.goals.goal_probabilities[sparse].sum()
    assert 0.15 < share <= rank_bound + 1e-12
    proposed = method.propose_goals(4000, np.random.default_rng(1))
    assert 0.12 < np.mean(in_sparse_room(proposed)) < rank_bound + 0.03
    # One candidate made far rarer than all others, tied at one density: rank n against n/2, p = 2 / (n + 1).
    method.candidate_log_densities = np.where(np.arange(500) == 7, -1e4, -1.0)
    method._update_skewed_probabilities()
    assert method.goals.goal_probabilities[7] == pytest.approx(2 / 501)
    hits = np.mean(np.all(method.propose_goals(20_000, np.random.default_rng(2)) == method.candidate_goals[7], axis=1))
    assert hits == pytest.approx(2 / 501, rel=0.3)


def test_rank_priority_state_weighs_subsampled_candidates():
    method = build(RankPriorityState, density_candidates=100)
    fill_unbalanced(method, np.random.default_rng(0))
    method._train_vae(round_step=0)
    method._add_candidates(np.zeros((50, 2)))  # a later episode's goals: weight 1 against the subsample's 5
    np.testing.assert_allclose(np.exp(method.candidate_log_weights[:100]), 5.0)
    np.testing.assert_array_equal(
        method.goals.goal_probabilities,
        rank_probabilities(method.candidate_log_densities, np.exp(method.candidate_log_weights)),
    )


# --- DISCERN-g -----------------------------------------------------------------------------------------------


def test_goal_buffer_appends_while_there_is_room_then_replaces_at_random():
    buffer = GoalBuffer(3, 1.0, {"goals": np.zeros((0, 1))})
    rng = np.random.default_rng(0)
    buffer.submit(rng, goals=np.array([[1.0], [2.0]]))
    np.testing.assert_array_equal(buffer.entries["goals"][:, 0], [1.0, 2.0])
    buffer.submit(rng, goals=np.array([[3.0], [4.0], [5.0]]))
    entries = buffer.entries["goals"][:, 0]
    assert len(entries) == 3 and set(entries) <= {1.0, 2.0, 3.0, 4.0, 5.0} and 5.0 in entries  # the last write
    thinned = GoalBuffer(10_000, 0.25, {"goals": np.zeros((0, 1))})
    thinned.submit(rng, goals=np.zeros((4000, 1)))
    assert len(thinned) == pytest.approx(1000, abs=100)  # submission probability 0.25 (4 σ)
    with pytest.raises(ValueError, match="candidates must have exactly the entries"):
        thinned.submit(rng, images=np.zeros((1, 1)))


def test_discern_g_state_goals_come_from_its_buffer_of_achieved_goals():
    method = build(DISCERNGoalsState, goal_buffer_size=8, goal_submit_probability=0.5)
    assert method.vae is None  # no density model
    method.train(150)  # 3 episodes of 51 achieved goals: about 75 candidates for 8 entries
    entries = method.goals.goal_buffer.entries["goals"]
    assert len(entries) == 8
    stored = method.buffer._achieved_goals[:3].reshape(-1, 2)
    assert all(np.any(np.all(stored == entry, axis=1)) for entry in entries)  # past achieved goals
    goals = method.propose_goals(64, np.random.default_rng(1))
    assert all(np.any(np.all(entries == goal, axis=1)) for goal in goals)
    # Episode 3's exploration goal was an entry of the goal buffer of its time, i.e. an achieved goal of episode 1
    # or 2 (the first episode's goal is its start).
    goal = method.buffer._desired_goals[2, 0]
    assert np.any(np.all(method.buffer._achieved_goals[:2].reshape(-1, 2) == goal, axis=1))


# --- #-Exploration -------------------------------------------------------------------------------------------


def constructed_episode(method, rng: np.random.Generator) -> tuple[dict[str, np.ndarray], np.ndarray]:
    horizon = method.horizon
    rows = {
        "observation": rng.standard_normal((horizon + 1, 29)),
        "achieved_goal": rng.uniform(-16, 16, size=(horizon + 1, 2)),
        "desired_goal": np.tile(rng.uniform(-16, 16, size=2), (horizon + 1, 1)),
    }
    return rows, np.zeros((horizon, 8))


def test_hash_bonus_enters_the_relabelled_reward_exactly_and_decays_with_visits():
    method = build(
        HashExplorationState, buffer_capacity=100, bonus_scale=0.5, hash_bits=8, relabel={"future": 0.4, "sampler": 0.3}
    )  # two slots
    assert method.vae is None and method.config.hash_bits == 8
    rng = np.random.default_rng(0)
    first_rows, actions = constructed_episode(method, rng)
    method.add_episode(first_rows, actions, [])
    first_states = first_rows["observation"].astype(np.float32).astype(np.float64)
    np.testing.assert_array_equal(method.bonus.hash_centre, first_states.mean(axis=0))  # g's statistics, then frozen
    for _ in range(2):  # the third episode overwrites the first's slot
        method.add_episode(*constructed_episode(method, rng), [])
    assert method.bonus.counter.total_visits == 3 * 51
    batch = method.buffer.sample(256, np.random.default_rng(1))
    counts = method.bonus.counter.counts(method.bonus.hash_inputs(batch.next_observation))
    assert np.all(counts >= 1)
    goal_reward = np.asarray(
        method.task.compute_reward(batch.next_achieved_goal, batch.desired_goal, {}), dtype=np.float64
    )
    np.testing.assert_array_equal(batch.reward, (goal_reward + count_bonus(counts, 0.5)).astype(np.float32))
    assert not np.allclose(batch.reward, goal_reward, atol=1e-3)  # the bonus is there (β = 0.5)
    # Visiting the newest episode's states again adds each state's share of its cell: every bonus falls.
    newest_slot = (method.buffer.episodes_added - 1) % method.buffer.num_slots
    newest_rows = newest_slot * 51 + np.arange(51)
    cells = method.bonus.row_cells[newest_rows]
    counts_before = method.bonus.counter.counts_of_cells(cells)
    bonus_before = method.bonus.of_rows(newest_rows)
    again = {
        "observation": method.buffer._observations[newest_slot].astype(np.float64),
        "achieved_goal": method.buffer._achieved_goals[newest_slot].astype(np.float64),
        "desired_goal": np.zeros((51, 2)),
    }
    method.add_episode(again, actions, [])  # into the other slot: the newest rows stay
    revisits = (cells[:, None] == cells[None, :]).sum(axis=1)
    np.testing.assert_array_equal(method.bonus.counter.counts_of_cells(cells), counts_before + revisits)
    np.testing.assert_allclose(method.bonus.of_rows(newest_rows), 0.5 / np.sqrt(counts_before + revisits), rtol=1e-12)
    assert np.all(method.bonus.of_rows(newest_rows) < bonus_before)


def test_hash_exploration_state_proposes_her_goals_and_logs_the_bonus_share():
    method = build(HashExplorationState)
    diagnostics = method.train(150)
    assert method.vae is None and not method.skew_ready
    state = copy.deepcopy(method.rng.bit_generator.state)
    goals = method.propose_goals(5, method.rng)
    method.rng.bit_generator.state = state
    np.testing.assert_array_equal(goals, method.buffer.sample_achieved_goals(5, method.rng))
    assert diagnostics["hash_visits"] == 3 * 51 and 1 <= diagnostics["hash_cells"] <= 3 * 51
    assert diagnostics["bonus_mean"] > 0 and diagnostics["goal_reward_mean"] < 0
    assert diagnostics["bonus_to_goal_reward_ratio"] == pytest.approx(
        diagnostics["bonus_mean"] / -diagnostics["goal_reward_mean"]
    )  # every bonus > 0, every goal reward < 0


# --- all three -----------------------------------------------------------------------------------------------


@pytest.mark.parametrize("method_class", [RankPriorityState, DISCERNGoalsState, HashExplorationState])
def test_resuming_from_a_checkpoint_equals_the_uninterrupted_run(method_class):
    overrides = (
        {"seed": 3, "density_candidates": 60, "goal_buffer_size": 16}
        if method_class is DISCERNGoalsState
        else {"seed": 3, "density_candidates": 60}
    )
    whole = build(method_class, **overrides)
    whole.train(100)
    whole_diagnostics = whole.train(100)
    first = build(method_class, **overrides)
    first.train(100)
    resumed = build(method_class, **overrides)
    resumed.load_state_dict(copy.deepcopy(first.state_dict()))
    resumed_diagnostics = resumed.train(100)
    for a, b in zip(whole.learner.actor.parameters(), resumed.learner.actor.parameters()):
        torch.testing.assert_close(a, b, rtol=0, atol=0)
    np.testing.assert_array_equal(whole.buffer._desired_goals, resumed.buffer._desired_goals)
    assert whole.rng.bit_generator.state == resumed.rng.bit_generator.state
    wall_times = {"skew_time_share", "vae_time_share"}
    assert {key: value for key, value in whole_diagnostics.items() if key not in wall_times} == {
        key: value for key, value in resumed_diagnostics.items() if key not in wall_times
    }
    if method_class is RankPriorityState:
        np.testing.assert_array_equal(whole.goals.goal_probabilities, resumed.goals.goal_probabilities)
    if method_class is DISCERNGoalsState:
        np.testing.assert_array_equal(
            whole.goals.goal_buffer.entries["goals"], resumed.goals.goal_buffer.entries["goals"]
        )
    if method_class is HashExplorationState:
        np.testing.assert_array_equal(whole.bonus.row_cells, resumed.bonus.row_cells)
        assert whole.bonus.counter.total_visits == resumed.bonus.counter.total_visits


@pytest.mark.parametrize(
    "config_class, overrides, message",
    [
        (RankPriorityStateConfig, {"alpha": 1.0}, "alpha must be a finite number <= 0"),
        (RankPriorityStateConfig, {"learner": "td3"}, "runs SAC only"),
        (DISCERNGoalsStateConfig, {"alpha": -2.5}, "alpha has no effect: it must be 0"),
        (DISCERNGoalsStateConfig, {"goal_buffer_size": 0}, "goal_buffer_size must be a positive integer"),
        (DISCERNGoalsStateConfig, {"goal_submit_probability": 1.5}, r"goal_submit_probability must be in \(0, 1\]"),
        (HashExplorationStateConfig, {"alpha": -2.5}, "alpha has no effect: it must be 0"),
        (HashExplorationStateConfig, {"hash_bits": 0}, "hash_bits must be a positive integer"),
        (HashExplorationStateConfig, {"bonus_scale": -0.1}, "bonus_scale must be a finite number >= 0"),
        (HashExplorationStateConfig, {"bonus_scale": float("nan")}, "bonus_scale must be a finite number >= 0"),
    ],
)
def test_bad_configs_are_refused(config_class, overrides, message):
    with pytest.raises(ValueError, match=message):
        make_config(config_class, overrides)


def test_defaults():
    assert RankPriorityStateConfig().alpha == 0.0
    discern = DISCERNGoalsStateConfig()
    assert (discern.goal_buffer_size, discern.goal_submit_probability) == (1_024, 0.1)
    hashing = HashExplorationStateConfig()
    assert (hashing.hash_bits, hashing.bonus_scale, hashing.alpha) == (32, 0.01, 0.0)
