"""#-Exploration: SimHash cells and counts (``core/hash_count.py``), the count bonus in the relabelled latent reward,
the per-row cell cache kept up with the buffer, the C-3.12c diagnostics, resuming and bad configs."""

from __future__ import annotations

import numpy as np
import pytest
from goalbench.baselines.core.goal_proposers import BonusStatistics
from goalbench.baselines.core.hash_count import SimHashCounter, count_bonus
from goalbench.baselines.core.latent_buffer import LatentDistanceReward, LatentReplayBuffer, NextStates
from goalbench.baselines.core.replay import RelabelConfig
from goalbench.baselines.hash_exploration import (
    HashExploration,
    HashExplorationConfig,
    grayscale_vectors,
)
from goalbench.benchmark.interfaces import make_config
from helpers import SKEWFIT_SMALL, assert_resume_equals_uninterrupted
from rendering import requires_gl

TASK = "goalbench/VisualReacher-smoke-v1"  # 48 px, horizon 15: 16 stored states per episode
SMALL = SKEWFIT_SMALL


def hash_exploration(seed: int = 0, **overrides) -> HashExploration:
    return HashExploration(TASK, make_config(HashExplorationConfig, {**SMALL, **overrides}), seed=seed)


def test_simhash_codes_are_seeded_and_similar_vectors_share_a_cell():
    vectors = np.random.default_rng(5).standard_normal((4, 10))
    first, again = (SimHashCounter(10, 16, np.random.default_rng(1)) for _ in range(2))
    other = SimHashCounter(10, 16, np.random.default_rng(2))
    np.testing.assert_array_equal(first.codes(vectors), again.codes(vectors))
    assert not np.array_equal(first.projection, other.projection)
    codes = first.codes(np.concatenate([vectors, vectors + 1e-9, -vectors]))
    assert codes.shape == (12, 2) and codes.dtype == np.uint8  # 16 bits packed in 2 bytes
    np.testing.assert_array_equal(codes[:4], codes[4:8])  # a tiny move keeps the cell
    np.testing.assert_array_equal(codes[8:], ~codes[:4])  # φ(−v) = −φ(v): every bit flips
    with pytest.raises(ValueError, match=r"vectors must have shape \(n, 10\)"):
        first.codes(np.zeros((2, 9)))


def test_counts_are_visits_per_cell_and_survive_a_checkpoint():
    counter = SimHashCounter(3, 8, np.random.default_rng(0))
    v, w = np.array([1.0, 2.0, 3.0]), np.array([-1.0, -2.0, -3.0])
    np.testing.assert_array_equal(counter.observe(np.stack([v, v, w])), [0, 0, 1])
    np.testing.assert_array_equal(counter.counts_of_cells(np.array([0, 1])), [2, 1])
    np.testing.assert_array_equal(counter.counts(np.stack([v, 2 * v, w])), [2, 2, 1])  # 2v: the same direction
    assert (counter.num_cells, counter.total_visits) == (2, 3)
    restored = SimHashCounter(3, 8, np.random.default_rng(9))
    restored.load_state_dict(counter.state_dict())
    np.testing.assert_array_equal(restored.observe(np.stack([w, v])), counter.observe(np.stack([w, v])))
    np.testing.assert_array_equal(restored.counts(np.stack([v, w])), [3, 2])
    with pytest.raises(ValueError, match="cells must be in"):
        counter.counts_of_cells(np.array([2]))
    with pytest.raises(ValueError, match="projection of shape"):
        SimHashCounter(4, 8, np.random.default_rng(0)).load_state_dict(counter.state_dict())


def test_bonus_falls_as_a_cell_is_visited_again():
    counter = SimHashCounter(2, 4, np.random.default_rng(0))
    state = np.array([[0.3, -0.7]])
    bonuses = []
    for _ in range(4):
        cell = counter.observe(state)
        bonuses.append(count_bonus(counter.counts_of_cells(cell), 0.5)[0])
    np.testing.assert_allclose(bonuses, 0.5 / np.sqrt([1, 2, 3, 4]))
    with pytest.raises(ValueError, match="every count must be >= 1"):
        count_bonus(np.array([0]), 0.5)


def test_next_states_carry_their_rows_of_the_stored_images():
    buffer = LatentReplayBuffer(
        LatentDistanceReward(np.zeros(2), np.ones(2)),
        capacity=20,
        max_episode_steps=5,
        latent_dim=2,
        action_dim=2,
        relabel=RelabelConfig(future=1.0),
        image_shape=(4, 4, 3),
    )
    seen = []

    class Recording(LatentDistanceReward):
        def compute_reward(self, achieved_goal, desired_goal, info):
            seen.append(info)
            return super().compute_reward(achieved_goal, desired_goal, info)

    buffer.task = Recording(np.zeros(2), np.ones(2))
    for episode in range(3):
        images = np.stack([np.full((4, 4, 3), 10 * episode + t, dtype=np.uint8) for t in range(6)])
        latents = images[:, 0, 0, :2].astype(np.float64)
        buffer.add_episode(
            {"observation": latents, "achieved_goal": latents, "desired_goal": latents},
            np.zeros((5, 2)),
            images=images,
            log_variances=np.zeros((6, 2)),
        )
    batch = buffer.sample(40, np.random.default_rng(0))
    rows = seen[-1].rows
    np.testing.assert_array_equal(buffer.stored_images()[rows], seen[-1].images())
    np.testing.assert_array_equal(buffer.latents_at(rows), batch.next_observation)


@requires_gl
def test_the_count_bonus_enters_the_relabelled_reward():
    beta = 0.5
    method = hash_exploration(bonus_scale=beta, vae_train_every=0)
    diagnostics = method.train(30)  # two episodes, no batch yet (warm-up)
    assert method.bonus.counter.total_visits == 2 * 16 and diagnostics["hash_visits"] == 32
    rows = method.buffer.state_rows()
    assert np.all(method.bonus.row_cells[rows] >= 0) and np.sum(method.bonus.row_cells >= 0) == len(rows)

    # A constructed batch: reward = −‖z′ − z_g‖ + β / sqrt(n(φ(s′))), n from hashing the stored images again.
    chosen = rows[[1, 5, 17, 30]]
    latents = method.buffer.latents_at(chosen).astype(np.float64)
    goals = latents[::-1].copy()
    images = method.buffer.stored_images()[chosen]
    info = NextStates(np.zeros_like(latents), lambda: images, chosen)
    counts = method.bonus.counter.counts(grayscale_vectors(images))
    expected = -np.linalg.norm(latents - goals, axis=1) + beta / np.sqrt(counts)
    np.testing.assert_allclose(method.goal_reward.compute_reward(latents, goals, info), expected, rtol=1e-12)

    # Visiting s′ again lowers its bonus to β / sqrt(n + 1).
    before = method.bonus.of_rows(chosen[:1])
    method.bonus.counter.observe(grayscale_vectors(images[:1]))
    np.testing.assert_allclose(method.bonus.of_rows(chosen[:1]), before * np.sqrt(counts[0] / (counts[0] + 1)))

    # Sampled batches: the reward minus the latent distance is β / sqrt(n) for a whole n >= 1.
    method.bonus.statistics = BonusStatistics()
    batch = method.buffer.sample(256, np.random.default_rng(0))
    bonus = batch.reward - (-np.linalg.norm(batch.next_achieved_goal - batch.desired_goal, axis=1))
    visits = (beta / bonus) ** 2
    np.testing.assert_allclose(visits, np.round(visits), atol=1e-3)
    assert np.all(np.round(visits) >= 1)
    assert method.bonus.statistics.summary()["bonus_mean"] == pytest.approx(bonus.mean(), rel=1e-4)


@requires_gl
def test_overwritten_slots_get_the_new_states_cells_and_training_logs_the_ratio():
    method = hash_exploration(buffer_capacity=60)  # 4 slots: episode 5 overwrites slot 0
    method.train(45)
    diagnostics = method.train(30)
    assert method.bonus.counter.total_visits == 5 * 16  # every visit counted, the overwritten episode's too
    rows = method.buffer.state_rows()
    cell_codes = method.bonus.counter._codes[method.bonus.row_cells[rows]]
    stored_codes = method.bonus.counter.codes(grayscale_vectors(method.buffer.stored_images()[rows]))
    np.testing.assert_array_equal(cell_codes, stored_codes)  # each row's cell is its current image's
    # The goal reward is never positive and the bonus always is, so the ratio of mean magnitudes is of the means.
    assert diagnostics["goal_reward_mean"] < 0 < diagnostics["bonus_mean"]
    assert diagnostics["bonus_to_goal_reward_ratio"] == pytest.approx(
        diagnostics["bonus_mean"] / -diagnostics["goal_reward_mean"], rel=1e-6
    )
    assert np.isfinite(diagnostics["bonus_to_goal_reward_std_ratio"])
    assert 1 <= diagnostics["hash_cells"] <= diagnostics["hash_visits"] == 80


@requires_gl
def test_resuming_from_a_checkpoint_equals_the_uninterrupted_run():
    whole, resumed = assert_resume_equals_uninterrupted(lambda: hash_exploration(seed=3), 30)
    np.testing.assert_array_equal(whole.bonus.row_cells, resumed.bonus.row_cells)
    for key, value in whole.bonus.counter.state_dict().items():
        np.testing.assert_array_equal(value, resumed.bonus.counter.state_dict()[key])


def test_defaults():
    config = HashExplorationConfig()
    assert (config.goal_source, config.hash_bits, config.bonus_scale, config.learner) == ("prior", 256, 0.01, "sac")
    assert not HashExploration.part("vae_training").estimates_densities


@pytest.mark.parametrize(
    "overrides, message",
    [
        ({"goal_source": "skewed"}, "goal_source must be 'prior'"),
        ({"hash_bits": 0}, "hash_bits must be a positive integer"),
        ({"hash_bits": 2.5}, "hash_bits must be a positive integer"),
        ({"bonus_scale": -0.1}, "bonus_scale must be a finite number >= 0"),
        ({"bonus_scale": float("inf")}, "bonus_scale must be a finite number >= 0"),
    ],
)
def test_bad_configs_are_refused(overrides, message):
    with pytest.raises(ValueError, match=message):
        make_config(HashExplorationConfig, overrides)


def test_bad_counter_sizes_are_refused():
    with pytest.raises(ValueError, match="code_bits must be a positive integer"):
        SimHashCounter(4, 0, np.random.default_rng(0))
    with pytest.raises(ValueError, match="input_dim must be a positive integer"):
        SimHashCounter(0, 8, np.random.default_rng(0))
