"""The replay buffer of RIG and Skew-Fit: goal relabelling in a VAE's latent space, with the images kept.

RIG (thesis Alg. 2) learns its policy and Q-function on encoder means z = e(s) and rewards −‖z′ − z_g‖, with
goals relabelled from later states of the same episode ("future") or drawn from the VAE's fitted prior. The
authors' buffer (rlkit's online-VAE relabelling buffer) stores each state's image *and* its latent, relabels with
the stored latents (cheap: no encoding per batch), and re-encodes every stored image after the VAE is trained
again, so the latents always come from the current encoder.

``LatentReplayBuffer`` is that on goalbench's ``EpisodeReplayBuffer``: the base class holds the latents as its
``observation`` and ``achieved_goal`` rows and the episodes' goal latents as ``desired_goal``, so every relabelling
source of the shared buffer works unchanged (``future``; the prior as the ``sampler`` source); rewards come from
the relabelling task the method sets (``LatentDistanceReward``). Alongside, each state (s_0 .. s_T of each
slot) keeps its uint8 image and the log-variance of its encoding: ``refresh`` re-encodes them all with a new
encoder, and ``sample_images`` draws stored images for VAE training. Rewards that need more of the next state
than its latent (RIG's Mahalanobis and pixel rewards, Fig 3.4) get it as the ``info`` argument of
``compute_reward``: a ``NextStates`` with the log-variances, the images and the ``stored_images`` rows of the
batch's next states (the rows let a reward look up values a method caches per stored state). Goal
latents are not re-encoded: a goal drawn from the prior has no image, and it stays a sample of the prior.

Memory: one image per state, (T + 1)/T · H·W·3 bytes per transition (6.9 kB at 48 px, 21 kB at 84 px, so
100,000 transitions take 0.7 or 2.1 GB) plus the latents.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from .replay import EpisodeReplayBuffer, RelabelConfig

# uint8 images (n, H, W, 3) -> encoder means and log-variances, each (n, latent_dim)
Encoder = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]


@dataclass(frozen=True)
class NextStates:
    """What a latent reward may use about a batch's next states besides their latents (``compute_reward``'s info)."""

    log_variance: np.ndarray  # (n, latent_dim): of q(z | s') at the encoder that last encoded s'
    _images: Callable[[], np.ndarray]
    # (n,) rows of the buffer's ``stored_images`` holding s', for rewards that look up per-state values cached by
    # row (hash-cell counts, density estimates); None when the info does not come from a buffer
    rows: np.ndarray | None = None

    def images(self) -> np.ndarray:
        """The next states' stored images (n, H, W, 3) uint8, gathered only when a reward asks."""
        return self._images()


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

    def __init__(
        self,
        task: Any,
        *,
        capacity: int,
        max_episode_steps: int,
        latent_dim: int,
        action_dim: int,
        relabel: RelabelConfig,
        image_shape: tuple[int, int, int],
    ) -> None:
        super().__init__(
            task,
            capacity=capacity,
            max_episode_steps=max_episode_steps,
            observation_dim=latent_dim,
            goal_dim=latent_dim,
            action_dim=action_dim,
            relabel=relabel,
        )
        if len(image_shape) != 3 or image_shape[-1] != 3 or min(image_shape) < 1:
            raise ValueError(f"image_shape must be (H, W, 3), got {image_shape}")
        self.image_shape = tuple(int(size) for size in image_shape)
        self._images = np.zeros((self.num_slots, self.max_episode_steps + 1, *self.image_shape), dtype=np.uint8)
        self._log_variances = np.zeros_like(self._observations)
        self._image_rows = self._images.reshape(-1, *self.image_shape)
        self._log_variance_rows = self._log_variances.reshape(-1, self.observation_dim)

    @property
    def nbytes(self) -> int:
        return super().nbytes + self._images.nbytes + self._log_variances.nbytes

    def add_episode(
        self,
        observations: dict[str, np.ndarray],
        actions: np.ndarray,
        images: np.ndarray | None = None,
        log_variances: np.ndarray | None = None,
    ) -> None:
        """As ``EpisodeReplayBuffer.add_episode`` with latents (encoder means) as the observations, plus ``images``
        (T + 1, H, W, 3) uint8 of the states s_0 .. s_T and their encodings' ``log_variances`` (T + 1, latent_dim)."""
        if images is None or log_variances is None:
            raise ValueError(
                "a latent replay buffer stores each state's image and encoding log-variance: pass "
                "images (T + 1, H, W, 3) and log_variances (T + 1, latent_dim)"
            )
        images, log_variances = np.asarray(images), np.asarray(log_variances)
        steps = len(np.asarray(actions))
        if images.dtype != np.uint8 or images.shape != (steps + 1, *self.image_shape):
            raise ValueError(
                f"images must be uint8 of shape ({steps + 1}, {', '.join(map(str, self.image_shape))}) "
                f"for {steps} actions, got {images.dtype} {images.shape}"
            )
        if log_variances.shape != (steps + 1, self.observation_dim):
            raise ValueError(
                f"log_variances must have shape ({steps + 1}, {self.observation_dim}), got {log_variances.shape}"
            )
        slot = self._next_slot
        super().add_episode(observations, actions)
        self._images[slot] = 0
        self._images[slot, : steps + 1] = images
        self._log_variances[slot] = 0
        self._log_variances[slot, : steps + 1] = log_variances

    def add_latent_episode(self, latents: np.ndarray, episode: Any) -> None:
        """An off-policy loop's episode (``core/offpolicy.py``'s ``Episode``) as latents (T + 1, latent_dim), the
        policy's states and achieved goals, pursuing its goal latent, with its images and the encodings'
        log-variances its ``perceive`` kept."""
        rows = {
            "observation": latents,
            "achieved_goal": latents,
            "desired_goal": np.tile(episode.goal, (len(latents), 1)),
        }
        self.add_episode(
            rows,
            np.asarray(episode.actions),
            images=episode.rows("observation"),
            log_variances=np.asarray([perceived["log_variance"] for perceived in episode.perceived]),
        )

    def refresh(self, encode: Encoder, batch_size: int = 1024) -> None:
        """Re-encode every stored state's image with ``encode`` into its latents (observation and achieved goal)
        and log-variances."""
        for slot in range(self.num_episodes):
            length = int(self._lengths[slot])
            for start in range(0, length + 1, batch_size):
                stop = min(start + batch_size, length + 1)
                means, log_variances = (
                    np.asarray(part, dtype=np.float32) for part in encode(self._images[slot, start:stop])
                )
                expected = (stop - start, self.observation_dim)
                if means.shape != expected or log_variances.shape != expected:
                    raise ValueError(
                        f"encode must return means and log-variances of shape (n, {self.observation_dim}),"
                        f" got {means.shape} and {log_variances.shape}"
                    )
                self._observations[slot, start:stop] = means
                self._achieved_goals[slot, start:stop] = means
                self._log_variances[slot, start:stop] = log_variances

    def _rewards_of(self, transition: np.ndarray, next_achieved_goal: np.ndarray, goal: np.ndarray) -> np.ndarray:
        slot, step = np.divmod(transition, self.max_episode_steps)
        next_state = slot * (self.max_episode_steps + 1) + step + 1
        info = NextStates(
            self._log_variance_rows.take(next_state, axis=0),
            lambda: self._image_rows.take(next_state, axis=0),
            next_state,
        )
        return np.asarray(self.task.compute_reward(next_achieved_goal, goal, info), dtype=np.float32)

    def sample_images(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """``n`` stored state images drawn uniformly over all stored states, (n, H, W, 3) uint8."""
        if len(self) == 0:
            raise ValueError("cannot sample images from an empty buffer: add an episode first")
        slot, step = self._sample_transitions(n, rng)
        return self._images[slot, step + rng.integers(0, 2, size=n)]  # s_t or s_{t+1}: every state of an episode

    def stored_images(self) -> np.ndarray:
        """Every filled slot's image rows (slot · (T + 1) + step), a read-only view; rows past an episode's end are
        zero padding, ``state_rows`` lists the others."""
        view = self._image_rows[: self.num_episodes * (self.max_episode_steps + 1)].view()
        view.flags.writeable = False
        return view

    def state_rows(self) -> np.ndarray:
        """The rows of ``stored_images`` that hold a stored state (s_0 .. s_T of each filled slot), increasing."""
        steps = np.arange(self.max_episode_steps + 1)
        filled = self.num_episodes
        valid = steps[None, :] <= self._lengths[:filled, None]
        return np.flatnonzero(valid.reshape(-1))

    def latents_at(self, rows: np.ndarray) -> np.ndarray:
        """The stored latents (encoder means) of rows of ``stored_images``, (n, latent_dim)."""
        return self._observations.reshape(-1, self.observation_dim)[np.asarray(rows, dtype=np.int64)]

    def state_dict(self) -> dict[str, Any]:
        return {
            **super().state_dict(),
            "images": self._images[: self.num_episodes].copy(),
            "log_variances": self._log_variances[: self.num_episodes].copy(),
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        filled = min(int(state["episodes_added"]), self.num_slots)
        arrays = {"images": self._images, "log_variances": self._log_variances}
        for key, array in arrays.items():
            if np.shape(state[key]) != (filled, *array.shape[1:]):
                raise ValueError(
                    f"replay state {key!r} has shape {np.shape(state[key])}, expected {(filled, *array.shape[1:])}"
                )
        super().load_state_dict(state)
        for key, array in arrays.items():
            array[:filled] = state[key]
            array[filled:] = 0


def image_task_buffer(
    method: Any, latent_dim: int, kind: type[LatentReplayBuffer] = LatentReplayBuffer
) -> LatentReplayBuffer:
    """The latent buffer (of class ``kind``) of an image method on the off-policy loop (RIG's family, LEAP): episodes of
    the task's horizon with ``latent_dim`` latents, the method's capacity and relabelling, and the task's images."""
    if not hasattr(method.task, "state_task"):
        raise ValueError(
            f"{method.name} learns from images: {method.task_id!r} is not an image task (e.g. goalbench/VisualPusher-v1)"
        )
    config = method.config
    return kind(
        None,
        capacity=config.buffer_capacity,
        max_episode_steps=method.horizon,
        latent_dim=latent_dim,
        action_dim=method.action_space.shape[0],
        relabel=config.relabel,
        image_shape=method.image_shape,
    )
