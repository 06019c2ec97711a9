"""RIG's latent replay buffer: relabelling on stored latents, images kept, re-encoding after VAE training."""

from __future__ import annotations

import numpy as np
import pytest
from goalbench.baselines.core.latent_buffer import LatentDistanceReward, LatentReplayBuffer, NextStates
from goalbench.baselines.core.replay import RelabelConfig, Strategy

SHAPE = (8, 8, 3)


def episode(seed: int, steps: int = 5):
    """Images whose pixel value encodes (episode, step), and latents = a fake encoder of them."""
    images = np.stack([np.full(SHAPE, 10 * seed + t, dtype=np.uint8) for t in range(steps + 1)])
    latents = fake_encoder(images)
    goal = np.tile(np.array([100.0 + seed, 0.0]), (steps + 1, 1))
    observations = {"observation": latents, "achieved_goal": latents, "desired_goal": goal}
    return observations, np.zeros((steps, 2)), {"images": images, "log_variances": np.full((steps + 1, 2), -seed)}


def fake_encoder(images: np.ndarray) -> np.ndarray:
    value = images[:, 0, 0, 0].astype(np.float64)
    return np.stack([value, -value], axis=1)


class RecordingReward(LatentDistanceReward):
    """Latent distance that keeps the info it was given."""

    def compute_reward(self, achieved_goal, desired_goal, info):
        self.info = info
        return super().compute_reward(achieved_goal, desired_goal, info)


def make_buffer(relabel: RelabelConfig | None = None) -> LatentReplayBuffer:
    relabel = relabel or RelabelConfig(future=0.5, env=0.5)
    return LatentReplayBuffer(
        LatentDistanceReward(np.zeros(2), np.ones(2)),
        capacity=20,
        max_episode_steps=5,
        latent_dim=2,
        action_dim=2,
        relabel=relabel,
        image_shape=SHAPE,
    )


def test_relabelled_rewards_are_latent_distances_and_prior_goals_come_from_the_fitted_prior():
    buffer = make_buffer()
    for seed in range(3):
        buffer.add_episode(*episode(seed)[:2], **episode(seed)[2])
    batch = buffer.sample(500, np.random.default_rng(0))
    np.testing.assert_allclose(
        batch.reward, -np.linalg.norm(batch.next_achieved_goal - batch.desired_goal, axis=1), rtol=1e-5
    )
    future = batch.strategy == Strategy.FUTURE
    assert future.any() and np.all(batch.desired_goal[future, 0] > batch.observation[future, 0])  # later states
    prior = batch.desired_goal[batch.strategy == Strategy.ENV]
    assert abs(prior.mean()) < 0.2 and 0.8 < prior.std() < 1.2
    assert buffer.nbytes > buffer._images.nbytes > 0


def test_rewards_see_the_next_states_log_variances_and_images():
    buffer = make_buffer(RelabelConfig(future=1.0))
    buffer.task = RecordingReward(np.zeros(2), np.ones(2))
    for seed in range(3):
        buffer.add_episode(*episode(seed)[:2], **episode(seed)[2])
    batch = buffer.sample(64, np.random.default_rng(3))
    info = buffer.task.info
    assert isinstance(info, NextStates)
    images = info.images()
    np.testing.assert_array_equal(images[:, 0, 0, 0], batch.next_observation[:, 0])  # the image of s', not of s
    np.testing.assert_array_equal(
        info.log_variance[:, 0], -(images[:, 0, 0, 0].astype(int) // 10)
    )  # its episode's log-variance


def test_refresh_re_encodes_every_stored_image_and_sampled_images_are_stored_states():
    buffer = make_buffer(RelabelConfig())
    for seed in range(5):  # 4 slots: the first episode is overwritten
        buffer.add_episode(*episode(seed)[:2], **episode(seed)[2])
    buffer.refresh(lambda images: (2.0 * fake_encoder(images), np.full((len(images), 2), 7.0)))
    batch = buffer.sample(200, np.random.default_rng(1))
    values = batch.observation[:, 0] / 2.0
    assert set(np.unique(values // 10).astype(int)) <= {1, 2, 3, 4}
    np.testing.assert_allclose(batch.observation[:, 1], -batch.observation[:, 0])
    np.testing.assert_allclose(batch.desired_goal[:, 0] - 100, values // 10)  # goal latents are not re-encoded
    assert np.all(buffer._log_variances[: buffer.num_episodes] == 7.0)
    images = buffer.sample_images(300, np.random.default_rng(2))
    assert images.shape == (300, *SHAPE) and set(np.unique(images[:, 0, 0, 0] % 10)) == set(range(6))


def test_checkpoints_keep_the_images_and_bad_input_is_refused():
    buffer = make_buffer()
    buffer.add_episode(*episode(1)[:2], **episode(1)[2])
    restored = make_buffer()
    restored.load_state_dict(buffer.state_dict())
    np.testing.assert_array_equal(
        restored.sample_images(10, np.random.default_rng(0)), buffer.sample_images(10, np.random.default_rng(0))
    )
    np.testing.assert_array_equal(restored._log_variances, buffer._log_variances)
    extras = episode(2)[2]
    with pytest.raises(ValueError, match="pass images"):
        buffer.add_episode(*episode(2)[:2])
    with pytest.raises(ValueError, match=r"uint8 of shape \(6, 8, 8, 3\)"):
        buffer.add_episode(
            *episode(2)[:2], images=extras["images"].astype(np.float32), log_variances=extras["log_variances"]
        )
    with pytest.raises(ValueError, match=r"log_variances must have shape \(6, 2\)"):
        buffer.add_episode(*episode(2)[:2], images=extras["images"], log_variances=np.zeros((6, 3)))
    with pytest.raises(ValueError, match=r"log-variances of shape \(n, 2\)"):
        buffer.refresh(lambda images: (np.zeros((len(images), 3)), np.zeros((len(images), 3))))
    with pytest.raises(ValueError, match="empty buffer"):
        make_buffer().sample_images(1, np.random.default_rng(0))
