"""AutoGoal GAN with RIG (Fig 3.14): exploration goals from the GAN's iterations, GOID labels from the episodes'
successes, the replay of good goals, goals re-encoded after VAE rounds, resuming, the registry and bad configs."""

from __future__ import annotations

import copy

import numpy as np
import pytest
import torch
from goalbench.baselines.autogoal_gan import AutoGoalGAN, AutoGoalGANConfig
from goalbench.benchmark.interfaces import make_config
from goalbench.benchmark.registry import load_method
from helpers import SKEWFIT_SMALL
from rendering import requires_gl

TASK = "goalbench/VisualReacher-smoke-v1"  # 48 px, horizon 15
HORIZON = 15
SMALL = {
    **SKEWFIT_SMALL,
    "vae_train_every": 0,
    "td3": {"hidden_sizes": [32, 32], "batch_size": 32},
    "gan": {"generator_sizes": [32, 32], "discriminator_sizes": [32, 32], "batch_size": 32},
    "goals_per_iteration": 3,
    "episodes_per_goal": 2,
    "gan_training_goals": 20,
    "goal_replay_capacity": 20,
    "gan_init_iterations": 20,
    "gan_iterations": 10,
    "gan_refit_iterations": 10,
}
ITERATION = 3 * 2 * HORIZON  # env steps of one GAN iteration


def autogoal(seed: int = 0, **overrides) -> AutoGoalGAN:
    return AutoGoalGAN(TASK, make_config(AutoGoalGANConfig, {**SMALL, **overrides}), seed=seed)


def episode_goals(method: AutoGoalGAN, first: int, count: int) -> np.ndarray:
    """The stored goal latents of episodes first .. first + count − 1 (in a buffer that has not wrapped)."""
    return method.buffer._desired_goals[first : first + count, 0].copy()


@requires_gl
def test_exploration_goals_come_from_the_gan_each_for_consecutive_episodes():
    method = autogoal()  # vae_train_every = 0: the latents never move, so stored goals can be compared
    method.train(30)  # the warm-up; the GAN is initialised after its last episode on 20 stored states
    assert method.goals.gan_ready and len(method.goals.labelled) == 20 and method.goals.labelled_good.all()
    expected = copy.deepcopy(method.goals.gan).sample(3, noise=0.1)  # the iteration's new goals: G's next, perturbed
    diagnostics = method.train(ITERATION)
    goals = episode_goals(method, 2, 6)
    np.testing.assert_array_equal(goals, np.repeat(expected, 2, axis=0))  # each goal for 2 consecutive episodes
    assert diagnostics["gan_iterations"] == 1.0 and np.isfinite(diagnostics["gan_discriminator_loss"])
    assert 0.0 <= diagnostics["gan_good_fraction"] <= 1.0
    np.testing.assert_array_equal(method.goals.labelled.goals[:3], expected)  # the labelled goals replaced the oldest
    # Relabelling's "env" goals are GAN samples too.
    state = copy.deepcopy(method.rng.bit_generator.state)
    relabelled = method.goal_reward.sample_goals(4, method.rng)
    method.rng.bit_generator.state = state
    np.testing.assert_array_equal(relabelled, method.goals.gan.sample(4, method.rng))


@requires_gl
def test_goals_reached_every_time_are_too_easy_and_intermediate_ones_are_replayed():
    easy = autogoal(success_radius=1e6)  # every episode succeeds: success rate 1 > R_max
    easy.train(30 + ITERATION)
    assert (
        easy.goals.gan_diagnostics["gan_good_fraction"] == 0.0 and easy.goals.gan_diagnostics["gan_success_rate"] == 1.0
    )
    assert not easy.goals.labelled_good[:3].any() and len(easy.goals.goal_replay) == 0

    method = autogoal(success_radius=1e6, success_max=1.0)  # now a sure success counts as intermediate
    method.train(30 + ITERATION)
    assert method.goals.gan_diagnostics["gan_good_fraction"] == 1.0 and method.goals.labelled_good[:3].all()
    # The replay keeps good goals more than ε apart: with ε huge, only the first.
    assert len(method.goals.goal_replay) == 1
    np.testing.assert_array_equal(method.goals.goal_replay.goals[0], method.goals.labelled.goals[0])
    np.testing.assert_array_equal(method.goals.replay_images[0], method.goals.labelled_images[0])
    recording = method.recording()  # decoded GAN samples as the imagined goals, and the replayed goals' images
    assert recording["goal_replay_images"].shape == (1, 48, 48, 3)
    assert recording["vae_imagined_goals"].shape == (8, 48, 48, 3)
    method.train(HORIZON)  # the second iteration: two new goals and one old one (a third), from the replay
    np.testing.assert_array_equal(method.goals.iteration_goals[2], method.goals.goal_replay.goals[0])
    np.testing.assert_array_equal(method.goals.iteration_images[2], method.goals.replay_images[0])


@requires_gl
@pytest.mark.parametrize("success_at, succeeded", [("final", 0), ("any", 1)])
def test_success_is_the_final_latent_or_any_latent_within_epsilon(success_at, succeeded):
    method = autogoal(success_at=success_at)
    method.train(30 + HORIZON)  # the warm-up, then the first episode of the first GAN iteration
    latents = method.buffer.latents_at(method.latest_episode_rows())
    assert method.goals.iteration_episodes == 1 and len(latents) == HORIZON + 1
    assert np.linalg.norm(latents[-1] - latents[0]) > method.goals.success_radius()  # the episode moved the latent
    method.goals.iteration_goals[0] = latents[0]  # a goal the episode's first state reached, its last did not
    method.goals.episode_goal = 0
    method.goals.score_episode()
    assert method.goals.iteration_successes[0] == succeeded and method.goals.iteration_episodes == 2


@requires_gl
def test_after_a_vae_round_every_goal_is_its_image_re_encoded():
    method = autogoal(vae_train_every=45)  # rounds at 45 (mid-iteration: step 15 of 90) and 90
    method.train(30 + HORIZON)
    assert method.goals.gan_ready and len(method.goals.iteration_goals) == 3 and method.goals.iteration_episodes == 1
    encoded = method.encode(method.goals.labelled_images)[0]
    np.testing.assert_array_equal(method.goals.labelled.goals, encoded)
    np.testing.assert_array_equal(method.goals.iteration_goals, method.encode(method.goals.iteration_images)[0])
    goal_box = method.goals.gan.state_dict()
    np.testing.assert_allclose(goal_box["centre"], method.goal_reward.prior_mean, rtol=1e-6)
    np.testing.assert_allclose(goal_box["scale"], 3.0 * method.goal_reward.prior_std, rtol=1e-6)


@requires_gl
def test_resuming_mid_iteration_equals_the_uninterrupted_run():
    overrides = {"seed": 3, "vae_train_every": 30}
    whole = autogoal(**overrides)
    whole.train(60)
    whole.train(60)
    first = autogoal(**overrides)
    first.train(60)  # the GAN started at 30; its first iteration is two episodes in
    assert first.goals.iteration_episodes == 2
    resumed = autogoal(**overrides)
    resumed.load_state_dict(copy.deepcopy(first.state_dict()))
    resumed.train(60)
    for a, b in zip(
        [*whole.learner.actor.parameters(), *whole.vae.parameters(), *whole.goals.gan.generator_net.parameters()],
        [*resumed.learner.actor.parameters(), *resumed.vae.parameters(), *resumed.goals.gan.generator_net.parameters()],
    ):
        torch.testing.assert_close(a, b, rtol=0, atol=0)
    np.testing.assert_array_equal(whole.buffer._desired_goals, resumed.buffer._desired_goals)
    np.testing.assert_array_equal(whole.goals.labelled.goals, resumed.goals.labelled.goals)
    np.testing.assert_array_equal(whole.goals.iteration_goals, resumed.goals.iteration_goals)
    assert whole.goals.gan_diagnostics == resumed.goals.gan_diagnostics and whole.goals.gan_iterations_done == 1


def test_registry_and_defaults():
    assert load_method("autogoal-gan") is AutoGoalGAN
    config = AutoGoalGANConfig()
    assert (config.goal_source, config.success_min, config.success_max, config.old_goals) == ("skewed", 0.1, 0.9, 3)
    assert not AutoGoalGAN.part("vae_training").estimates_densities and config.gan.noise_dim == 4


@pytest.mark.parametrize(
    "overrides, message",
    [
        ({"goal_source": "prior"}, "goal_source 'skewed'"),
        ({"episodes_per_goal": 0}, "episodes_per_goal must be a positive integer"),
        ({"old_goal_fraction": 0.9, "goals_per_iteration": 2}, "leave at least one new goal"),
        ({"success_min": 0.8, "success_max": 0.2}, "need 0 <= success_min <= success_max <= 1"),
        ({"success_radius": 0.0}, "success_radius and goal_box_stds must be positive"),
        ({"proposal_noise": -0.1}, "proposal_noise >= 0"),
        ({"success_at": "mean"}, "unknown success_at 'mean'"),
        ({"gan_training_goals": 5, "goals_per_iteration": 9}, "must hold one iteration's 9 goals"),
        ({"gan": {"noise_dim": 0}}, "noise_dim must be a positive integer"),
    ],
)
def test_bad_configs_are_refused(overrides, message):
    with pytest.raises(ValueError, match=message):
        make_config(AutoGoalGANConfig, overrides)
