"""AutoGoal GAN on the state-based Ant labyrinth (Fig 3.12): the GAN initialised on warm-up achieved goals, exploration
and relabelling goals as GAN samples in the goal-space box, GOID labels from the episodes' final XY, the replay of good
goals, resuming mid-iteration and bad configs."""

from __future__ import annotations

import copy

import numpy as np
import pytest
import torch
from goalbench.baselines.autogoal_gan import AutoGoalGANState, AutoGoalGANStateConfig
from goalbench.baselines.core.skew import grid_entropy
from goalbench.baselines.skewfit_state import ENTROPY_SEED
from goalbench.benchmark.interfaces import make_config
from goalbench.envs.ant_maze import SUCCESS_DISTANCE

TASK = "goalbench/AntLabyrinth-smoke-v1"  # horizon 50
HORIZON = 50
SMALL = {
    "warmup_steps": 50,
    "buffer_capacity": 2_000,
    "sac": {"hidden_sizes": [32, 32], "batch_size": 32},
    "gan": {"generator_sizes": [32, 32], "discriminator_sizes": [32, 32], "batch_size": 32},
    "goals_per_iteration": 3,
    "episodes_per_goal": 2,
    "gan_training_goals": 20,
    "goal_replay_capacity": 20,
    "gan_init_iterations": 20,
    "gan_iterations": 10,
}
ITERATION = 3 * 2 * HORIZON  # env steps of one GAN iteration


def autogoal(seed: int = 0, **overrides) -> AutoGoalGANState:
    return AutoGoalGANState(TASK, make_config(AutoGoalGANStateConfig, {**SMALL, **overrides}), seed=seed)


def in_box(method: AutoGoalGANState, goals: np.ndarray) -> bool:
    return bool(np.all((goals >= method.goal_low) & (goals <= method.goal_high)))


def test_the_gan_starts_after_the_warm_up_on_stored_achieved_goals():
    method = autogoal(warmup_steps=100)
    assert method.vae is None and not method.estimates_densities
    method.train(HORIZON)
    assert not method.goals.gan_ready and method.goals.episode_goal == -1
    method.train(HORIZON)  # the episode that ends at the warm-up's last step
    assert method.goals.gan_ready and len(method.goals.labelled) == 20 and method.goals.labelled_good.all()
    stored = method.buffer._achieved_goals[:2, 1:].reshape(-1, 2)  # s_1 .. s_T: what sample_achieved_goals draws
    assert all(np.any(np.all(stored == goal, axis=1)) for goal in method.goals.labelled.goals)
    np.testing.assert_array_equal(method.goals.gan.state_dict()["centre"], [0.0, 0.0])  # the [−16, 16]² box
    np.testing.assert_array_equal(method.goals.gan.state_dict()["scale"], [16.0, 16.0])


def test_exploration_and_relabelling_goals_are_gan_samples_within_the_box():
    method = autogoal()
    method.train(HORIZON)  # the warm-up episode; the GAN is initialised after it
    assert method.goals.gan_ready
    expected = copy.deepcopy(method.goals.gan).sample(3, noise=0.1)  # the iteration's new goals: G's next, perturbed
    expected = np.clip(expected, method.goal_low, method.goal_high).astype(np.float32)
    diagnostics = method.train(ITERATION)
    goals = method.buffer._desired_goals[1:7, 0]
    np.testing.assert_array_equal(goals, np.repeat(expected, 2, axis=0))  # each goal for 2 consecutive episodes
    np.testing.assert_array_equal(method.buffer._desired_goals[1:7, -1], goals)  # the whole episode's goal
    assert diagnostics["gan_iterations"] == 1.0 and np.isfinite(diagnostics["gan_discriminator_loss"])
    assert 0.0 <= diagnostics["gan_good_fraction"] <= 1.0 and 0.0 <= diagnostics["gan_success_rate"] <= 1.0
    assert diagnostics["gan_success_radius"] == SUCCESS_DISTANCE
    np.testing.assert_array_equal(method.goals.labelled.goals[:3], expected)  # the labelled goals replaced the oldest
    # The relabelling's sampler share and the coverage entropy draw G's samples, inside the box.
    assert method.buffer.proposal == method.propose_goals
    state = copy.deepcopy(method.rng.bit_generator.state)
    relabelled = method.propose_goals(4, method.rng)
    method.rng.bit_generator.state = state
    np.testing.assert_array_equal(relabelled, method.goals.gan.sample(4, method.rng))
    assert in_box(method, method.propose_goals(5_000, np.random.default_rng(1)))
    samples = method.goals.gan.sample(method.config.entropy_samples, np.random.default_rng(ENTROPY_SEED))
    assert diagnostics["goal_coverage_entropy"] == grid_entropy(
        samples.astype(np.float64), method.goal_low, method.goal_high, 16
    )


def test_noisy_iteration_goals_are_clipped_onto_the_box():
    method = autogoal(proposal_noise=5.0)  # noise of 5 half-widths: most goals would leave the box
    method.train(HORIZON)
    method.goals.start_iteration()
    assert in_box(method, method.goals.iteration_goals)
    assert np.any(np.abs(method.goals.iteration_goals) == 16.0)


def final_xy_episode(start: np.ndarray, end: np.ndarray, via: np.ndarray | None = None) -> np.ndarray:
    """T + 1 achieved XY from ``start`` to ``end`` in a straight line, or through ``via`` at the middle step."""
    steps = np.linspace(0.0, 1.0, HORIZON + 1)[:, None]
    if via is None:
        return start + steps * (end - start)
    path = start + 2 * steps * (via - start)
    path[HORIZON // 2 :] = via + (2 * steps[HORIZON // 2 :] - 1) * (end - via)
    return path


@pytest.mark.parametrize("success_at, far_goal_good", [("final", False), ("any", True)])
def test_labels_come_from_the_episodes_final_xy(success_at, far_goal_good):
    method = autogoal(success_at=success_at)
    method.train(HORIZON)
    goals = np.array([[4.0, 0.0], [0.0, 6.0], [-8.0, 0.0]], dtype=np.float32)
    method.goals.set_iteration_goals(goals)
    near, off = np.array([1.4, 0.0]), np.array([1.6, 0.0])  # inside and just outside ε = 1.5 m
    start = np.zeros(2)
    # goal 0 reached twice (rate 1: too easy), goal 1 once (0.5: good; the other episode stops 1.6 m short), goal 2
    # passed through mid-episode once but never ended at (final: 0, bad; any: 0.5, good).
    episodes = [
        (goals[0] + near, None),
        (goals[0] - near, None),
        (goals[1] + near[::-1], None),
        (goals[1] - off[::-1], None),
        (start, goals[2]),
        (start, None),
    ]
    for index, (end, via) in enumerate(episodes):
        goal = method.exploration_goal({})
        np.testing.assert_array_equal(goal, goals[index // 2])
        method.observe_episode(final_xy_episode(start, end, via), goal, [])
    assert method.goals.gan_iterations_done == 1 and len(method.goals.iteration_goals) == 0  # the iteration finished
    good = np.array([False, True, far_goal_good])
    np.testing.assert_array_equal(method.goals.labelled_good[:3], good)
    np.testing.assert_array_equal(method.goals.labelled.goals[:3], goals)
    assert method.goals.gan_diagnostics["gan_good_fraction"] == pytest.approx(good.mean())
    assert method.goals.gan_diagnostics["gan_success_rate"] == pytest.approx((1.0 + 0.5 + 0.5 * far_goal_good) / 3)
    np.testing.assert_array_equal(method.goals.goal_replay.goals, goals[good])  # only good goals are replayed
    np.testing.assert_array_equal(method.recording()["goal_replay_goals"], goals[good])
    method.goals.start_iteration()  # the next iteration: two new goals and one old one, from the replay
    assert np.any(np.all(method.goals.iteration_goals[2] == goals[good], axis=1))


def test_the_replay_keeps_good_goals_more_than_epsilon_apart():
    method = autogoal(success_max=1.0)  # a sure success counts as intermediate too
    method.train(HORIZON)
    goals = np.array([[4.0, 0.0], [4.0, 1.0], [4.0, 2.0]], dtype=np.float32)  # 1 m and 2 m from the first
    method.goals.set_iteration_goals(goals)
    for index in range(6):
        goal = method.exploration_goal({})
        method.observe_episode(final_xy_episode(np.zeros(2), goals[index // 2]), goal, [])
    assert method.goals.labelled_good[:3].all()
    np.testing.assert_array_equal(method.goals.goal_replay.goals, goals[[0, 2]])  # [4, 1] is within 1.5 m of [4, 0]


def test_resuming_mid_iteration_equals_the_uninterrupted_run():
    whole = autogoal(seed=3)
    whole.train(200)
    whole_diagnostics = whole.train(200)
    first = autogoal(seed=3)
    first.train(200)  # the GAN started at 50; its first iteration is three episodes in
    assert first.goals.iteration_episodes == 3 and first.goals.episode_goal == -1
    resumed = autogoal(seed=3)
    resumed.load_state_dict(copy.deepcopy(first.state_dict()))
    resumed_diagnostics = resumed.train(200)
    for a, b in zip(
        [
            *whole.learner.actor.parameters(),
            *whole.goals.gan.generator_net.parameters(),
            *whole.goals.gan.discriminator_net.parameters(),
        ],
        [
            *resumed.learner.actor.parameters(),
            *resumed.goals.gan.generator_net.parameters(),
            *resumed.goals.gan.discriminator_net.parameters(),
        ],
    ):
        torch.testing.assert_close(a, b, rtol=0, atol=0)
    np.testing.assert_array_equal(whole.buffer._desired_goals, resumed.buffer._desired_goals)
    np.testing.assert_array_equal(whole.goals.labelled.goals, resumed.goals.labelled.goals)
    np.testing.assert_array_equal(whole.goals.goal_replay.goals, resumed.goals.goal_replay.goals)
    np.testing.assert_array_equal(whole.goals.iteration_goals, resumed.goals.iteration_goals)
    assert whole.rng.bit_generator.state == resumed.rng.bit_generator.state
    assert whole.goals.gan_iterations_done == 1
    wall_times = {"skew_time_share", "vae_time_share"}
    assert {key: value for key, value in whole_diagnostics.items() if key not in wall_times} == {
        key: value for key, value in resumed_diagnostics.items() if key not in wall_times
    }


def test_defaults():
    config = AutoGoalGANStateConfig()
    assert (config.success_min, config.success_max, config.success_radius, config.success_at) == (
        0.1,
        0.9,
        SUCCESS_DISTANCE,
        "final",
    )
    assert (config.goals_per_iteration, config.old_goals, config.episodes_per_goal, config.alpha) == (9, 3, 3, 0.0)
    assert config.learner == "sac" and config.sac.hidden_sizes == (400, 300) and config.gan.noise_dim == 4


@pytest.mark.parametrize(
    "overrides, message",
    [
        ({"alpha": -2.5}, "alpha has no effect: it must be 0"),
        ({"learner": "td3"}, "runs SAC only"),
        ({"episodes_per_goal": 0}, "episodes_per_goal must be a positive integer"),
        ({"gan_init_iterations": 0}, "gan_init_iterations must be a positive integer"),
        ({"old_goal_fraction": 0.9, "goals_per_iteration": 2}, "leave at least one new goal"),
        ({"success_min": 0.8, "success_max": 0.2}, "need 0 <= success_min <= success_max <= 1"),
        ({"success_radius": 0.0}, "success_radius .* must be a finite positive number"),
        ({"success_radius": float("nan")}, "success_radius .* must be a finite positive number"),
        ({"proposal_noise": -0.1}, "proposal_noise must be a finite number >= 0"),
        ({"success_at": "mean"}, "unknown success_at 'mean'"),
        ({"gan_training_goals": 5, "goals_per_iteration": 9}, "must hold one iteration's 9 goals"),
        ({"gan": {"noise_dim": 0}}, "noise_dim must be a positive integer"),
    ],
)
def test_bad_configs_are_refused(overrides, message):
    with pytest.raises(ValueError, match=message):
        make_config(AutoGoalGANStateConfig, overrides)
