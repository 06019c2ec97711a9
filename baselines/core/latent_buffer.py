"""The replay buffer of RIG and Skew-Fit: goal relabelling in a VAE's latent space, with the images kept.

RIG (thesis Alg. 2) learns its policy and Q-function on encoder means z = e(s) and rewards −‖z′ − z_g‖, with
goals relabelled from later states of the same episode ("future") or drawn from the VAE's fitted prior. The
authors' buffer (rlkit's online-VAE relabelling buffer) stores each state's image *and* its latent, relabels with
the stored latents (cheap: no encoding per batch), and re-encodes every stored image after the VAE is trained
again, so the latents always come from the current encoder.

``LatentReplayBuffer`` is that on goalbench's ``EpisodeReplayBuffer``: the base class holds the latents as its
``observation`` and ``achieved_goal`` rows and the episodes' goal latents as ``desired_goal``, so every relabelling
source of the shared buffer works unchanged (``future``; the prior as the ``sampler`` source); rewards come from
the relabelling task the method sets (``LatentDistanceReward``). Alongside, one uint8 image per state
(s_0 .. s_T of each slot) is stored: ``refresh`` re-encodes them all with a new encoder, and
``sample_images`` draws stored images for VAE training. Goal latents are not re-encoded: a goal drawn from the
prior has no image, and it stays a sample of the prior.

Memory: one image per state, (T + 1)/T · H·W·3 bytes per transition (6.9 kB at 48 px, 21 kB at 84 px, so
100,000 transitions take 0.7 or 2.1 GB) plus the latents.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from goalbench.baselines.core.replay import EpisodeReplayBuffer, RelabelConfig

Encoder = Callable[[np.ndarray], np.ndarray]  # uint8 images (n, H, W, 3) -> latents (n, latent_dim)


class LatentDistanceReward:
    """The relabelling task of a latent buffer: reward −‖z′ − z_g‖ (RIG's Eq. 3.1 with A = I), never terminal, and
    goals from the fitted prior N(mean, diag(std²)) when the buffer's ``env`` source is used."""

    def __init__(self, prior_mean: np.ndarray, prior_std: np.ndarray) -> None:
        self.prior_mean, self.prior_std = np.asarray(prior_mean, np.float64), np.asarray(prior_std, np.float64)

    def compute_reward(self, achieved_goal: np.ndarray, desired_goal: np.ndarray, info: Any) -> np.ndarray:
        return -np.linalg.norm(np.asarray(achieved_goal) - np.asarray(desired_goal), axis=-1)

    def compute_terminated(self, achieved_goal: np.ndarray, desired_goal: np.ndarray, info: Any) -> np.ndarray:
        return np.zeros(np.shape(achieved_goal)[:-1], dtype=bool)

    def sample_goals(self, n: int, rng: np.random.Generator) -> np.ndarray:
        return self.prior_mean + self.prior_std * rng.standard_normal((n, len(self.prior_mean)))


class LatentReplayBuffer(EpisodeReplayBuffer):
    """Episodes of latents (relabelled as in ``EpisodeReplayBuffer``) with one stored image per state."""

    def __init__(self, task: Any, *, capacity: int, max_episode_steps: int, latent_dim: int, action_dim: int,
                 relabel: RelabelConfig, image_shape: tuple[int, int, int]) -> None:
        super().__init__(task, capacity=capacity, max_episode_steps=max_episode_steps, observation_dim=latent_dim,
                         goal_dim=latent_dim, action_dim=action_dim, relabel=relabel)
        if len(image_shape) != 3 or image_shape[-1] != 3 or min(image_shape) < 1:
            raise ValueError(f"image_shape must be (H, W, 3), got {image_shape}")
        self.image_shape = tuple(int(size) for size in image_shape)
        self._images = np.zeros((self.num_slots, self.max_episode_steps + 1, *self.image_shape), dtype=np.uint8)

    @property
    def nbytes(self) -> int:
        return super().nbytes + self._images.nbytes

    def add_episode(self, observations: dict[str, np.ndarray], actions: np.ndarray,
                    images: np.ndarray | None = None) -> None:
        """As ``EpisodeReplayBuffer.add_episode`` with latents as the observations, plus ``images`` (T + 1, H, W, 3)
        uint8 of the states s_0 .. s_T."""
        if images is None:
            raise ValueError("a latent replay buffer stores each state's image: pass images of shape (T + 1, H, W, 3)")
        images = np.asarray(images)
        steps = len(np.asarray(actions))
        if images.dtype != np.uint8 or images.shape != (steps + 1, *self.image_shape):
            raise ValueError(f"images must be uint8 of shape ({steps + 1}, {', '.join(map(str, self.image_shape))}) "
                             f"for {steps} actions, got {images.dtype} {images.shape}")
        slot = self._next_slot
        super().add_episode(observations, actions)
        self._images[slot] = 0
        self._images[slot, :steps + 1] = images

    def refresh(self, encode: Encoder, batch_size: int = 1024) -> None:
        """Re-encode every stored state's image with ``encode`` into its observation and achieved-goal latents."""
        for slot in range(self.num_episodes):
            length = int(self._lengths[slot])
            for start in range(0, length + 1, batch_size):
                stop = min(start + batch_size, length + 1)
                latents = np.asarray(encode(self._images[slot, start:stop]), dtype=np.float32)
                if latents.shape != (stop - start, self.observation_dim):
                    raise ValueError(f"encode must return latents of shape (n, {self.observation_dim}), got "
                                     f"{latents.shape}")
                self._observations[slot, start:stop] = latents
                self._achieved_goals[slot, start:stop] = latents

    def sample_images(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """``n`` stored state images drawn uniformly over all stored states, (n, H, W, 3) uint8."""
        if len(self) == 0:
            raise ValueError("cannot sample images from an empty buffer: add an episode first")
        slot, step = self._sample_transitions(n, rng)
        return self._images[slot, step + rng.integers(0, 2, size=n)]  # s_t or s_{t+1}: every state of an episode

    def state_dict(self) -> dict[str, Any]:
        return {**super().state_dict(), "images": self._images[:self.num_episodes].copy()}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        filled = min(int(state["episodes_added"]), self.num_slots)
        images = np.asarray(state["images"])
        if images.shape != (filled, *self._images.shape[1:]):
            raise ValueError(f"replay state 'images' has shape {images.shape}, expected {(filled, *self._images.shape[1:])}")
        super().load_state_dict(state)
        self._images[:filled] = images
        self._images[filled:] = 0
