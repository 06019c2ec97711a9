"""The goal GAN core (Held et al. 2018): an LSGAN that learns to generate goals where the labels say "good", GOID
labels, the old-goal replay, exact state round trips and bad configs."""

from __future__ import annotations

import copy

import numpy as np
import pytest
import torch
from goalbench.baselines.core.goal_gan import GoalGAN, GoalGANConfig, GoalReplay, label_intermediate_difficulty
from goalbench.benchmark.interfaces import make_config

SMALL = GoalGANConfig(generator_sizes=(32, 32), discriminator_sizes=(32, 32), batch_size=32)


def ring_problem(n: int = 2000) -> tuple[np.ndarray, np.ndarray]:
    """Goals uniform on [-1, 1]², good on the ring 0.5 < |g| < 0.7 (19% of the square)."""
    goals = np.random.default_rng(0).uniform(-1.0, 1.0, (n, 2))
    radius = np.linalg.norm(goals, axis=1)
    return goals, (radius > 0.5) & (radius < 0.7)


def ring_coverage(seed: int) -> tuple[float, float, int]:
    """(on the ring before training, after, angular sectors of eight holding > 5% of generated goals) for one
    GAN trained 500 iterations on the ring problem; also checks D ranks ring goals above the others."""
    goals, labels = ring_problem()
    gan = GoalGAN(2, GoalGANConfig(), generator=torch.Generator().manual_seed(seed))
    before = np.linalg.norm(gan.sample(2000, np.random.default_rng(0)), axis=1)
    losses = gan.train(goals, labels, 500)
    assert np.isfinite(losses["gan_discriminator_loss"]) and np.isfinite(losses["gan_generator_loss"])
    # D's targets on the ring mix b (good goals) with a (generated ones); off it, only a (bad goals).
    scores = gan.score(goals)
    assert scores[labels].mean() > scores[~labels].mean() + 0.1
    generated = gan.sample(2000)
    radius = np.linalg.norm(generated, axis=1)
    sectors = np.histogram(np.arctan2(generated[:, 1], generated[:, 0]), bins=8, range=(-np.pi, np.pi))[0]
    return (
        float(np.mean((before > 0.5) & (before < 0.7))),
        float(np.mean((radius > 0.5) & (radius < 0.7))),
        int(np.sum(sectors > 0.05 * len(generated))),
    )


def test_generated_goals_move_onto_the_good_ring_and_spread_around_it():
    # A GAN run can still collapse (measured: 1 of 8 seeds ends in one sector), so two of three seeds must succeed.
    results = [ring_coverage(seed) for seed in range(3)]
    assert all(before < 0.3 for before, _, _ in results)  # the untrained G is not already there (uniform: 0.19)
    assert sum(after > 0.7 and sectors >= 4 for _, after, sectors in results) >= 2, results


def test_generated_goals_stay_in_the_goal_box():
    gan = GoalGAN(
        3,
        SMALL,
        generator=torch.Generator().manual_seed(1),
        centre=np.array([10.0, 0.0, -5.0]),
        scale=np.array([1.0, 2.0, 0.5]),
    )
    goals = gan.sample(500)
    assert goals.shape == (500, 3) and goals.dtype == np.float32
    assert np.all(np.abs(goals - [10.0, 0.0, -5.0]) <= [1.0, 2.0, 0.5])
    # Perturbed proposals: the same goals plus noise of std 0.2 box half-widths, drawn after G's noise.
    plain, noisy = (gan.sample(4000, np.random.default_rng(5), noise=noise) for noise in (0.0, 0.2))
    np.testing.assert_allclose((noisy - plain).std(axis=0), [0.2, 0.4, 0.1], rtol=0.1)


def test_sampling_with_a_numpy_generator_leaves_the_gans_generator_alone():
    gan = GoalGAN(2, SMALL, generator=torch.Generator().manual_seed(2))
    state = gan.torch_generator.get_state()
    np.testing.assert_array_equal(gan.sample(5, np.random.default_rng(7)), gan.sample(5, np.random.default_rng(7)))
    torch.testing.assert_close(gan.torch_generator.get_state(), state, rtol=0, atol=0)
    assert not np.array_equal(gan.sample(5), gan.sample(5))  # the GAN's own generator advances


def test_state_round_trip_continues_training_exactly():
    goals, labels = ring_problem(200)
    gan = GoalGAN(2, SMALL, generator=torch.Generator().manual_seed(3))
    gan.train(goals, labels, 5)
    state = copy.deepcopy(gan.state_dict())
    expected_losses = gan.train(goals, labels, 5)
    expected = gan.sample(10)
    restored = GoalGAN(2, SMALL, generator=torch.Generator().manual_seed(99))
    restored.load_state_dict(state)
    assert restored.train(goals, labels, 5) == expected_losses
    np.testing.assert_array_equal(restored.sample(10), expected)
    assert restored.train_iterations == 10


@pytest.mark.parametrize(
    "rates, expected",
    [
        ([0.0, 0.05, 0.1, 0.5, 0.9, 0.95, 1.0], [False, False, True, True, True, False, False]),
        ([1 / 3, 2 / 3], [True, True]),  # three attempts: one or two successes are intermediate
        ([], []),
    ],
)
def test_goals_of_intermediate_difficulty(rates, expected):
    np.testing.assert_array_equal(label_intermediate_difficulty(np.array(rates), 0.1, 0.9), expected)


def test_goid_labels_refuse_bad_bounds_and_rates():
    with pytest.raises(ValueError, match="0 <= r_min <= r_max <= 1"):
        label_intermediate_difficulty(np.array([0.5]), 0.9, 0.1)
    with pytest.raises(ValueError, match="success rates must be in \\[0, 1\\]"):
        label_intermediate_difficulty(np.array([1.5]))


def test_replay_keeps_distinct_goals_first_in_first_out():
    replay = GoalReplay(3, 2)
    slots = replay.add(np.array([[0.0, 0.0], [0.05, 0.0], [1.0, 0.0]]), min_distance=0.1)
    np.testing.assert_array_equal(slots, [0, -1, 1])  # the second is within 0.1 of the first
    np.testing.assert_array_equal(replay.add(np.array([[2.0, 0.0], [3.0, 0.0]])), [2, 0])  # the oldest overwritten
    np.testing.assert_array_equal(replay.goals, [[3.0, 0.0], [1.0, 0.0], [2.0, 0.0]])
    assert set(map(tuple, replay.sample(100, np.random.default_rng(0)))) == set(map(tuple, replay.goals))
    replay.replace_goals(replay.goals + 1.0)
    restored = GoalReplay(3, 2)
    restored.load_state_dict(replay.state_dict())
    np.testing.assert_array_equal(restored.goals, [[4.0, 1.0], [2.0, 1.0], [3.0, 1.0]])
    assert restored.add(np.zeros((1, 2)))[0] == 1  # the slot after the last written one
    with pytest.raises(ValueError, match="empty goal replay"):
        GoalReplay(3, 2).sample(1, np.random.default_rng(0))


@pytest.mark.parametrize(
    "overrides, message",
    [
        ({"generator_sizes": []}, "generator_sizes must be one or more positive integers"),
        ({"noise_dim": 0}, "noise_dim must be a positive integer"),
        ({"lr": 0.0}, "need lr > 0"),
        ({"bad_target": 1.0, "good_target": -1.0}, "bad target a must be below the good target b"),
    ],
)
def test_bad_configs_are_refused(overrides, message):
    with pytest.raises(ValueError, match=message):
        make_config(GoalGANConfig, overrides)


def test_bad_inputs_are_refused():
    gan = GoalGAN(2, SMALL, generator=torch.Generator().manual_seed(0))
    with pytest.raises(ValueError, match="goals must be a non-empty array"):
        gan.train(np.zeros((4, 3)), np.ones(4, dtype=bool), 1)
    with pytest.raises(ValueError, match="labels must have shape"):
        gan.train(np.zeros((4, 2)), np.ones(3, dtype=bool), 1)
    with pytest.raises(ValueError, match="finite positive scale"):
        gan.set_goal_box(np.zeros(2), np.zeros(2))
