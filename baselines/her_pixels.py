"""HER on pixels: the "HER" baseline of the thesis's Fig 3.3 (§3.1.2), goal-conditioned TD3 on raw images.

What Fig 3.3 tests against RIG is learning with no representation at all: the policy and the critics see the
observation and goal *images*, and the reward is the pixel-wise distance the thesis names ("HER: pixel-wise MSE
as the metric"), r = −‖x′ − g‖ over the next image's and the goal image's pixels in [0, 1], the image tasks' own
``compute_reward`` (``envs/image_goal.py``; the root of the summed squared error, so a monotone function of the
MSE; the same formula as RIG's ``pixel_mse`` ablation).

* Learner: TD3 with RIG's Table C.1 settings (``TD3Config``'s defaults: lr 1e-3, τ 0.01, delay 2, target noise
  0.2 clipped at 0.5, batch 128, γ 0.99) and RIG's loop values (4 updates per step, 4,000 uniform-action warm-up
  steps, OU exploration noise θ 0.15, σ 0.3), taken from ``RIGConfig`` so the comparison stays like for like.
* Networks: the actor and each of the twin critics have their own convolutional encoder of the observation and
  goal images stacked as 6 channels, RIG's VAE encoder convolutions (``ConvVAE``: 16, 32, 64 filters, kernels 5,
  3, 3, strides 3, 2, 2; 576 features at 48 px, 2,304 at 84 px), then TD3's [400, 300] ReLU MLP head (the critics
  see the action beside the features).
* Replay: every image is stored once as uint8 (``ImageReplayBuffer``); HER ``future`` relabelling with k = 4
  (80% of the goals are a later image of the same episode), the pixel reward recomputed for the relabelled goal.
* Goals: as the thesis gives all prior methods, real goal images: each episode aims at the task's own goal image
  (its ``desired_goal``), and the evaluator's agent acts on the test goal image.

Image observations reach the networks as flat uint8 rows (B, H·W·3) (the shape ``TD3``'s batch checks expect,
four times smaller than floats to move to a GPU); the encoders restore (B, 6, H, W) and scale to [0, 1]. The
networks, batches and TD3's noise live on the ``device`` the harness passes (``cpu`` or ``cuda``).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch
from torch import nn

from .core.exploration import OrnsteinUhlenbeckActionNoise
from .core.networks import DeterministicActor, TwinQ, materialise
from .core.offpolicy import OffPolicyConfig, OffPolicyGoalMethod
from .core.replay import Batch, EpisodeReplayBuffer, GoalSource, RelabelConfig
from .core.td3 import TD3
from .core.vae import CONV_CHANNELS, CONV_KERNELS, CONV_STRIDES, conv_layers, conv_output_size
from .rig import RIGConfig

# float32 rows hold the image ids exactly up to 2**24
_MAX_IMAGE_ROWS = 2**24


@dataclass
class HERPixelsConfig(OffPolicyConfig):
    learner: str = "td3"  # Fig 3.3: "L&R, HER and RIG all use TD3"; TD3Config's defaults are Table C.1's
    updates_per_step: float = RIGConfig.updates_per_step  # Table C.1: 4 training batches per time step
    warmup_steps: int = RIGConfig.warmup_steps  # [NS] RIG's 4,000 uniform-action steps
    # [NS] RIG's 100k transitions (the same experience as RIG keeps), one uint8 image per state: 0.72 GB at 48 px
    # (horizon 50), 2.2 GB at 84 px (horizon 100), twice that while a checkpoint copies it. The authors' 1e6 would
    # be 22 GB at 84 px.
    buffer_capacity: int = RIGConfig.buffer_capacity
    relabel: RelabelConfig = field(default_factory=lambda: RelabelConfig.her(4))  # HER future, k = 4: 80%
    ou_theta: float = RIGConfig.ou_theta  # Table C.1: OU exploration, θ = 0.15, σ = 0.3
    ou_sigma: float = RIGConfig.ou_sigma
    # [NS] RIG's VAE encoder convolutions (Skew-Fit's App. C.2.3.5 architecture), on 6 stacked channels.
    conv_channels: tuple[int, ...] = CONV_CHANNELS
    conv_kernels: tuple[int, ...] = CONV_KERNELS
    conv_strides: tuple[int, ...] = CONV_STRIDES

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.learner != "td3":
            raise ValueError(f"HER on pixels is TD3-based like RIG (Table C.1); got learner {self.learner!r}")
        if self.relabel.env or self.relabel.sampler:
            raise ValueError(
                "HER on pixels relabels with stored images only (future, final, episode, buffer); env "
                "and sampler fractions must be 0"
            )
        if self.random_action_probability or self.repeat_action_probability:
            raise ValueError("HER on pixels explores with OU noise as RIG does; random and repeated actions must be 0")
        if self.ou_theta < 0 or self.ou_sigma < 0:
            raise ValueError(f"ou_theta and ou_sigma must be >= 0, got {self.ou_theta}, {self.ou_sigma}")
        layers = tuple(
            tuple(int(value) for value in values)  # TOML/JSON configs give lists
            for values in (self.conv_channels, self.conv_kernels, self.conv_strides)
        )
        self.conv_channels, self.conv_kernels, self.conv_strides = layers
        if len({len(values) for values in layers}) != 1 or not layers[0] or min(map(min, layers)) < 1:
            raise ValueError(
                f"conv_channels, conv_kernels and conv_strides need one positive entry per layer, got "
                f"{list(self.conv_channels)}, {list(self.conv_kernels)}, {list(self.conv_strides)}"
            )


# --- networks -------------------------------------------------------------------------------------------------


class StackedImageEncoder(nn.Module):
    """Observation and goal images stacked as 6 channels -> convolutions -> flat features.

    Stacked rather than a shared trunk embedding each image alone: the reward compares x′ and g pixel by pixel, and
    stacking lets the first convolution compare the two images at the same pixels, where a head on two separate
    embeddings can only compare what each embedding happened to keep.
    """

    def __init__(
        self,
        image_size: int,
        channels: Sequence[int],
        kernels: Sequence[int],
        strides: Sequence[int],
        *,
        generator: torch.Generator,
        device: torch.device | str,
    ) -> None:
        super().__init__()
        side = conv_output_size(image_size, kernels, strides)
        if side < 1:
            raise ValueError(
                f"{image_size} px images are too small for kernels {list(kernels)}, strides {list(strides)}"
            )
        self.image_shape = (image_size, image_size, 3)
        self.feature_dim = channels[-1] * side**2
        self.trunk = nn.Sequential(*conv_layers(6, channels, kernels, strides), nn.Flatten())
        materialise(self.trunk, generator, torch.device(device))

    def forward(self, observation: torch.Tensor, goal: torch.Tensor) -> torch.Tensor:
        """Images (B, H·W·3) or (B, H, W, 3), uint8 or floats in [0, 255] -> features (B, feature_dim)."""
        pixels = torch.cat([observation.reshape(-1, *self.image_shape), goal.reshape(-1, *self.image_shape)], dim=-1)
        return self.trunk(pixels.permute(0, 3, 1, 2).float() / 255.0)


class PixelActor(DeterministicActor):
    """μ(s, g) = centre + half_range · tanh(MLP(encoder(s, g))): TD3's actor on the stacked images' features."""

    def __init__(
        self,
        encoder: StackedImageEncoder,
        action_low: np.ndarray,
        action_high: np.ndarray,
        hidden_sizes: Sequence[int],
        *,
        generator: torch.Generator,
        device: torch.device | str,
    ) -> None:
        # The head's input is the features alone: the goal is already in them (goal_dim 0).
        super().__init__(
            encoder.feature_dim, 0, action_low, action_high, hidden_sizes, generator=generator, device=device
        )
        self.encoder = encoder

    def forward(self, observation: torch.Tensor, goal: torch.Tensor) -> torch.Tensor:
        return self.centre + self.half_range * torch.tanh(self.net(self.encoder(observation, goal)))


class PixelTwinQ(TwinQ):
    """Q_i(s, g, a) = MLP_i(encoder_i(s, g), a): TD3's twin critics, each with its own encoder (they share
    nothing, as TD3's MLP critics)."""

    def __init__(
        self,
        encoders: Sequence[StackedImageEncoder],
        action_dim: int,
        hidden_sizes: Sequence[int],
        *,
        generator: torch.Generator,
        device: torch.device | str,
    ) -> None:
        super().__init__(
            encoders[0].feature_dim,
            0,
            action_dim,
            hidden_sizes,
            generator=generator,
            device=device,
            num_q=len(encoders),
        )
        self.encoders = nn.ModuleList(encoders)

    def forward(self, observation: torch.Tensor, goal: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        return torch.stack([self._q(index, observation, goal, action) for index in range(len(self.critics))])

    def q1(self, observation: torch.Tensor, goal: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        return self._q(0, observation, goal, action)

    def _q(self, index: int, observation: torch.Tensor, goal: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        features = self.encoders[index](observation, goal)
        return self.critics[index](torch.cat([features, action], dim=-1)).squeeze(-1)


# --- replay ---------------------------------------------------------------------------------------------------


class ImageReplayBuffer(EpisodeReplayBuffer):
    """The shared episode buffer with every image stored once, as uint8.

    Image ids stand in for the images: the base buffer's observation, achieved-goal and desired-goal rows each
    hold one number, the row of ``images`` that holds the image (a slot's states s_0 .. s_T, then its episode's
    goal image). So the shared relabelling picks ``future`` goals (and the other stored sources) without copying
    an image, its relabelling task (``StoredImageTask``) turns ids into images for the rewards, and ``sample``
    returns the batch's images, as flat uint8 rows (B, H·W·3).

    Memory: (T + 2)/T · H·W·3 bytes per transition (7.2 kB at 48 px and T = 50, 21.6 kB at 84 px and T = 100).
    """

    def __init__(
        self,
        *,
        capacity: int,
        max_episode_steps: int,
        action_dim: int,
        relabel: RelabelConfig,
        image_shape: tuple[int, ...],
    ) -> None:
        super().__init__(
            None,
            capacity=capacity,
            max_episode_steps=max_episode_steps,
            observation_dim=1,
            goal_dim=1,
            action_dim=action_dim,
            relabel=relabel,
        )
        self.image_shape = tuple(int(size) for size in image_shape)
        self._images = np.zeros((self.num_slots, self.max_episode_steps + 2, *self.image_shape), dtype=np.uint8)
        self._image_rows = self._images.reshape(-1, *self.image_shape)
        if len(self._image_rows) > _MAX_IMAGE_ROWS:
            raise ValueError(
                f"{len(self._image_rows)} stored images exceed the {_MAX_IMAGE_ROWS} that float32 ids "
                "address exactly: lower buffer_capacity"
            )

    @property
    def nbytes(self) -> int:
        return super().nbytes + self._images.nbytes

    def images(self, ids: np.ndarray) -> np.ndarray:
        """The stored images (n, H, W, 3) uint8 of image ids (n, 1)."""
        return self._image_rows.take(np.asarray(ids)[:, 0].astype(np.int64), axis=0)

    def add_episode(self, observations: dict[str, np.ndarray], actions: np.ndarray) -> None:
        """Store an image episode: ``observations`` maps the GoalTask keys to (T + 1, H, W, 3) uint8 images of
        s_0 .. s_T (the achieved goal is the observation; the goal image is the episode's one)."""
        images, goals = np.asarray(observations["observation"]), np.asarray(observations["desired_goal"])
        steps = len(np.asarray(actions))
        if images.dtype != np.uint8 or images.shape != (steps + 1, *self.image_shape) or goals.shape != images.shape:
            raise ValueError(
                f"observations must be uint8 images of shape ({steps + 1}, "
                f"{', '.join(map(str, self.image_shape))}) for {steps} actions, got {images.dtype} "
                f"{images.shape} and goals {goals.shape}"
            )
        if not np.array_equal(observations["achieved_goal"], images) or not np.all(goals == goals[0]):
            raise ValueError("an image episode's achieved goals must be its observations, and its goal image fixed")
        slot = self._next_slot
        first = slot * (self.max_episode_steps + 2)
        state_ids = np.arange(first, first + steps + 1, dtype=np.float32)[:, None]
        goal_ids = np.full_like(state_ids, first + self.max_episode_steps + 1)
        super().add_episode({"observation": state_ids, "achieved_goal": state_ids, "desired_goal": goal_ids}, actions)
        self._images[slot] = 0  # as the base buffer: the arrays are a function of the stored episodes alone
        self._images[slot, : steps + 1] = images
        self._images[slot, -1] = goals[0]

    def sample(self, batch_size: int, rng: np.random.Generator, goal_sampler: GoalSource | None = None) -> Batch:
        """The base buffer's relabelled batch with its ids replaced by the images, flat uint8 (B, H·W·3)."""
        rows = super().sample(batch_size, rng, goal_sampler)
        flat = lambda ids: self.images(ids).reshape(batch_size, -1)
        observation, next_observation = flat(rows.observation), flat(rows.next_observation)
        return dataclasses.replace(
            rows,
            observation=observation,
            achieved_goal=observation,
            desired_goal=flat(rows.desired_goal),
            next_observation=next_observation,
            next_achieved_goal=next_observation,
        )

    def state_dict(self) -> dict[str, Any]:
        return {**super().state_dict(), "images": self._images[: self.num_episodes].copy()}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        filled = min(int(state["episodes_added"]), self.num_slots)
        if np.shape(state["images"]) != (filled, *self._images.shape[1:]):
            raise ValueError(
                f"replay state 'images' has shape {np.shape(state['images'])}, expected "
                f"{(filled, *self._images.shape[1:])}"
            )
        super().load_state_dict(state)
        self._images[:filled] = state["images"]
        self._images[filled:] = 0


class StoredImageTask:
    """The relabelling task of an ``ImageReplayBuffer``: its goals are image ids, and rewards and terminations are
    the image task's own on the stored images the ids name (the pixel reward −‖x′ − g‖)."""

    def __init__(self, task: Any, images: Callable[[np.ndarray], np.ndarray]) -> None:
        self.task, self.images = task, images

    def compute_reward(self, achieved_goal: np.ndarray, desired_goal: np.ndarray, info: Any) -> np.ndarray:
        return self.task.compute_reward(self.images(achieved_goal), self.images(desired_goal), info)

    def compute_terminated(self, achieved_goal: np.ndarray, desired_goal: np.ndarray, info: Any) -> np.ndarray:
        return self.task.compute_terminated(self.images(achieved_goal), self.images(desired_goal), info)


# --- the method -----------------------------------------------------------------------------------------------


class HERPixels(OffPolicyGoalMethod):
    """The shared off-policy loop with the image buffer, the convolutional TD3 and RIG's OU exploration."""

    name = "her-pixels"
    task_kinds = frozenset({"image"})
    buffer: ImageReplayBuffer  # what build_buffer gives
    config_class = HERPixelsConfig

    def build_exploration(self) -> OrnsteinUhlenbeckActionNoise:
        """RIG's exploration: μ(s, g) plus Ornstein-Uhlenbeck noise restarted every episode, clipped into the box."""
        low, high = self.action_space.low, self.action_space.high
        return OrnsteinUhlenbeckActionNoise(low, high, self.config.ou_theta, self.config.ou_sigma, self.rng)

    def build_buffer(self) -> ImageReplayBuffer:
        if not hasattr(self.task, "state_task"):
            raise ValueError(
                f"HER on pixels learns from images: {self.task_id!r} is not an image task (e.g. "
                "goalbench/VisualPusher-v1)"
            )
        return ImageReplayBuffer(
            capacity=self.config.buffer_capacity,
            max_episode_steps=self.horizon,
            action_dim=self.action_space.shape[0],
            relabel=self.config.relabel,
            image_shape=self.observation_box("observation").shape,
        )

    def relabelling_task(self) -> StoredImageTask:
        return StoredImageTask(self.task, self.buffer.images)

    def build_learner(self, observation_dim: int, goal_dim: int) -> TD3:
        """TD3 with the convolutional actor and critics, on flat image rows (the loop's dims are the images'
        first axis, so they are recomputed here)."""
        config, low, high = self.config, self.action_space.low, self.action_space.high
        image_shape = self.observation_box("observation").shape
        encoder = lambda: StackedImageEncoder(
            image_shape[0],
            config.conv_channels,
            config.conv_kernels,
            config.conv_strides,
            generator=self.generator,
            device=self.device,
        )
        hidden_sizes = config.td3.hidden_sizes
        actor = PixelActor(encoder(), low, high, hidden_sizes, generator=self.generator, device=self.device)
        critic = PixelTwinQ(
            [encoder(), encoder()], actor.action_dim, hidden_sizes, generator=self.generator, device=self.device
        )
        flat_dim = int(np.prod(image_shape))
        return TD3(
            flat_dim,
            flat_dim,
            low,
            high,
            config.td3,
            generator=self.generator,
            device=self.device,
            networks=(actor, critic),
            exploration=self.exploration,
        )
