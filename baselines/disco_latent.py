"""DisCo RL with the latent-variable family (thesis §5.1.3, Eq. 5.4; Fig 5.4 right, App. E.1.2), on SAC.

The agent sees 48 × 48 images only; the goal is a distribution over the latents of a β-VAE, fitted from example images:
    1. ``pretrain_images`` images under uniformly random actions (the tray and blocks at new places each episode), and
       the β-VAE q_φ(z | s) fitted to them, the KL weight annealed from 0 to β (App. E.1.2);
    2. ω = (μ_z, σ_z) by moment matching to the examples' posteriors q_φ(z | s_k) = N(μ_k, σ_k²) (Eq. 5.4):
           μ_z = mean_k μ_k,   σ_z² = mean_k (σ_k² + μ_k²) − μ_z²   (per latent dimension)
    3. SAC on z = e(s), the encoder mean, with the policy and Q seeing [z; μ_z; log σ_z] and the reward
           r(s′; ω) = log N(e(s′); μ_z, diag σ_z²) = −½ Σ_d ((e_d(s′) − μ_z,d) / σ_z,d)²   (constants dropped)
One fixed distribution, so nothing is relabelled; the VAE is not trained after step 1 (the thesis describes no
online training for DisCo). The panel's baselines on the same latents: ``reward = "oracle"``, SAC with
r = −‖hand′ − place‖ (the task's ground truth, which only this reward reads); ``reward = "classifier"``, VICE
(``vice.py``'s classifier step: D = σ(f(z) − log π(a | z, ω)) on mixup pairs of example latents and the buffer's,
r = f(e(s′)), its settings VICE's). Evaluation encodes every frame and acts deterministically. The VAE's layers are
RIG's 48 px β-VAE (``core/vae.py``), not App. E.1.2's residual one, its latent 64-D as App. E.1.2's, and its KL weight
β = 0.01, not 1: choices and deviations the spec (fig-5.4-image) records with what was measured.
"""

from __future__ import annotations

import copy
import dataclasses
from dataclasses import dataclass, field
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
import torch

from ..envs.goal_sets import GOAL_SETS, load_goal_set
from .core.images import pretrain_vae
from .core.networks import adam, materialise, mlp
from .core.offpolicy import Episode, Learner, OffPolicyConfig, OffPolicyGoalMethod, PolicyAgent
from .core.replay import Batch, EpisodeReplayBuffer, RelabelConfig
from .core.sac import SACConfig
from .core.vae import ConvVAE, images_to_tensor
from .vice import ClassifierSettings, mixup_classifier_step

REWARDS = ("likelihood", "oracle", "classifier")
MIN_STD = 1e-3  # σ_z's floor: a latent dimension on which all examples agree would otherwise give an unbounded reward


@dataclass
class DisCoLatentConfig(ClassifierSettings, OffPolicyConfig):
    # "oracle": SAC with the task's reward, −‖hand′ − place‖; "classifier": VICE's logit; both on the same latents
    reward: str = "likelihood"
    examples: str = "sawyer_hand_images"  # states of the task whose images are the examples (Fig E.2: 30)
    latent_dim: int = 64  # App. E.1.2
    # App. E.1.2 anneals the KL weight to 1; with this unit-variance decoder on pixels in [0, 1] a weight of 1 leaves
    # the hand out of the latents (fig-5.4-image's choices); 0.01 is RIG's value on the same decoder.
    beta: float = 0.01
    decoder_std: float = 1.0  # App. E.1.2: "a Gaussian with unit variance"
    pretrain_images: int = 5_000  # §5.1.4 (App. E.1.2 says 5,120)
    pretrain_epochs: int = 100  # App. E.1.2
    anneal_epochs: int = 20  # App. E.1.2: the KL weight from 0 to β over the first 20 epochs
    vae_batch_size: int = 128  # [NS]
    vae_lr: float = 1e-3  # App. E.1.2
    relabel: RelabelConfig = field(default_factory=RelabelConfig)  # unused: one fixed goal distribution
    sac: SACConfig = field(default_factory=lambda: SACConfig(batch_size=2048))  # Table E.3: batch 2048

    def __post_init__(self) -> None:
        super().__post_init__()
        self.check_classifier_settings()
        if self.reward not in REWARDS:
            raise ValueError(f"reward must be one of {list(REWARDS)}, got {self.reward!r}")
        if self.examples not in GOAL_SETS:
            raise ValueError(f"examples must name a goal set; known sets: {sorted(GOAL_SETS)}, got {self.examples!r}")
        for name in ("latent_dim", "pretrain_images", "pretrain_epochs", "vae_batch_size"):
            if (
                isinstance(getattr(self, name), bool)
                or not isinstance(getattr(self, name), int)
                or getattr(self, name) < 1
            ):
                raise ValueError(f"{name} must be a positive integer, got {getattr(self, name)!r}")
        if not 0 <= self.anneal_epochs <= self.pretrain_epochs:
            raise ValueError(
                f"anneal_epochs must be in 0 .. pretrain_epochs = {self.pretrain_epochs}, got {self.anneal_epochs}"
            )
        if not (self.beta >= 0 and self.decoder_std > 0 and self.vae_lr > 0):
            raise ValueError(
                f"need beta >= 0, decoder_std > 0 and vae_lr > 0, got {self.beta}, {self.decoder_std}, {self.vae_lr}"
            )
        if any(self.relabel.fractions().values()):
            raise ValueError(
                f"one fixed goal distribution has nothing to relabel: leave relabel empty, got {self.relabel.fractions()}"
            )


class LatentGoal:
    """ω = (μ_z, σ_z) and the reward on stored rows [e(s′); hand′] (the buffer's relabelling task)."""

    def __init__(self, latent_dim: int, kind: str, place: np.ndarray) -> None:
        self.latent_dim, self.kind, self.place = latent_dim, kind, np.asarray(place, dtype=np.float64)
        self.mean = np.zeros(latent_dim)  # N(0, I), the VAE's prior, until the examples are fitted
        self.std = np.ones(latent_dim)

    def fit(self, means: np.ndarray, log_variances: np.ndarray) -> None:
        """Eq. 5.4's moment matching to the examples' posteriors."""
        means = np.asarray(means, dtype=np.float64)
        self.mean = means.mean(axis=0)
        second_moment = (np.exp(np.asarray(log_variances, dtype=np.float64)) + means**2).mean(axis=0)
        self.std = np.sqrt(np.maximum(second_moment - self.mean**2, MIN_STD**2))

    def features(self, rows: int) -> np.ndarray:
        """ω as the networks see it, [μ_z; log σ_z] per row, float32."""
        return np.tile(np.concatenate([self.mean, np.log(self.std)]), (rows, 1)).astype(np.float32)

    def compute_reward(self, achieved_goal: np.ndarray, desired_goal: np.ndarray, info: Any) -> np.ndarray:
        achieved = np.asarray(achieved_goal, dtype=np.float64)
        if self.kind == "classifier":  # the classifier's logits replace it in every batch (training_batch)
            return np.zeros(len(achieved))
        if self.kind == "oracle":
            return -np.linalg.norm(achieved[:, self.latent_dim :] - self.place, axis=-1)
        scaled = (achieved[:, : self.latent_dim] - self.mean) / self.std
        return -0.5 * np.square(scaled).sum(axis=-1)

    def compute_terminated(self, achieved_goal: np.ndarray, desired_goal: np.ndarray, info: Any) -> np.ndarray:
        return np.zeros(len(achieved_goal), dtype=bool)


class LatentAgent(PolicyAgent):
    """Encodes every frame and acts deterministically on [e(s); ω]."""

    def __init__(self, learner: Learner, vae: ConvVAE, goal: LatentGoal) -> None:
        super().__init__(learner)
        self._encode = Encoder(copy.deepcopy(vae))  # frozen, as the learner: training goes on after evaluation
        self._features = goal.features(1)

    def act(self, observation: dict[str, np.ndarray]) -> np.ndarray:
        latent = self._encode(observation["observation"][None])[0]
        action = self._learner.act(latent[None], self._features, explore=False)
        return action[0].cpu().numpy().astype(np.float64)


class Encoder:
    """e(s): the VAE's encoder means of uint8 images (n, H, W, 3), as float32 arrays."""

    def __init__(self, vae: ConvVAE) -> None:
        self.vae = vae

    @torch.no_grad()
    def __call__(self, images: np.ndarray) -> np.ndarray:
        device = next(self.vae.parameters()).device
        return self.vae.encode(images_to_tensor(images, device))[0].cpu().numpy()

    @torch.no_grad()
    def posteriors(self, images: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        device = next(self.vae.parameters()).device
        mean, log_variance = self.vae.encode(images_to_tensor(images, device))
        return mean.cpu().numpy(), log_variance.cpu().numpy()


class DisCoLatent(OffPolicyGoalMethod):
    name = "disco-latent"
    config_class = DisCoLatentConfig
    task_kinds = frozenset({"image"})
    checkpoint_attributes: ClassVar[tuple[str, ...]] = (
        "vae",
        "started",
        "goal.mean",
        "goal.std",
        "pretraining_losses",
        "example_latents",
        "classifier",
        "classifier_optimiser",
        "classifier_generator",
    )
    config: DisCoLatentConfig

    def __init__(self, task_id: str, config: DisCoLatentConfig, *, seed: int, device: str = "cpu") -> None:
        super().__init__(task_id, config, seed=seed, device=device)
        height, width, channels = self.observation_box("observation").shape
        if height != width or channels != 3:
            raise ValueError(
                f"{task_id}'s images are {height} × {width} × {channels}; the β-VAE takes square RGB images"
            )
        self.vae = ConvVAE(height, config.latent_dim, decoder_std=config.decoder_std, generator=self.generator)
        self.vae.to(self.device)
        self.encode = Encoder(self.vae)
        self.started = False
        self.pretraining_losses = np.zeros(0)
        self.example_latents = np.zeros((0, config.latent_dim), dtype=np.float32)  # e(s_k): VICE's positives
        self.classifier: torch.nn.Module | None = None  # VICE's f, on latents (reward = "classifier" only)
        self.classifier_optimiser: torch.optim.Optimizer | None = None
        self.classifier_generator: torch.Generator | None = None
        if config.reward == "classifier":
            self.classifier = mlp([config.latent_dim, *config.classifier_hidden_sizes, 1])
            materialise(self.classifier, self.generator, torch.device(self.device))
            self.classifier_optimiser = adam(self.classifier.parameters(), config.classifier_lr)
            self.classifier_generator = torch.Generator().manual_seed(seed + 1)  # RAQ's action draws

    # --- construction hooks ---------------------------------------------------------------------------------

    def build_buffer(self) -> EpisodeReplayBuffer:
        place = getattr(self.task, "fixed_goal", None)
        image = self.observation_box("observation")
        if place is None or self.observation_box("achieved_goal").shape != np.shape(place) or image.dtype != np.uint8:
            raise ValueError(
                f"{self.name} needs an image task with one fixed goal place (Fig 5.4's image Sawyer, "
                f"goalbench/SawyerBoxHandImage-v1); {self.task_id} has none"
            )
        latent_dim = self.config.latent_dim
        self.goal = LatentGoal(latent_dim, self.config.reward, place)
        return EpisodeReplayBuffer(
            None,
            capacity=self.config.buffer_capacity,
            max_episode_steps=self.horizon,
            observation_dim=latent_dim,
            goal_dim=latent_dim + len(place),  # rows [e(s); hand]: the likelihood reads the first, the oracle the last
            action_dim=int(np.prod(self.action_space.shape)),
            relabel=RelabelConfig(),
        )

    def relabelling_task(self) -> LatentGoal:
        return self.goal

    def build_learner(self, observation_dim: int, goal_dim: int) -> Learner:
        return super().build_learner(self.config.latent_dim, 2 * self.config.latent_dim)

    # --- step 1 and 2: the VAE and ω, at the first train() call -------------------------------------------

    def train(self, units: int) -> dict[str, float]:
        if not self.started:
            self._start()
        return super().train(units)

    def _start(self) -> None:
        config = self.config
        images = self.random_images(config.pretrain_images, int(self.rng.integers(2**31)))
        batches = max(1, config.pretrain_epochs * len(images) // config.vae_batch_size)
        anneal = config.anneal_epochs * len(images) // config.vae_batch_size
        result = pretrain_vae(
            self.vae, images, beta=config.beta, batches=batches, batch_size=config.vae_batch_size, lr=config.vae_lr,
            anneal_batches=anneal, generator=self.generator, device=self.device,
        )  # fmt: skip
        self.pretraining_losses = result.losses
        means, log_variances = self.encode.posteriors(self.example_images())
        self.goal.fit(means, log_variances)
        self.example_latents = means
        self.started = True

    def random_images(self, n: int, seed: int) -> np.ndarray:
        """``n`` frames under uniformly random actions, each episode from the task's random reset."""
        env = gym.make(self.task_id)
        env.action_space.seed(seed)
        images = []
        try:
            observation, _ = env.reset(seed=seed)
            while len(images) < n:
                images.append(observation["observation"])
                observation, _, terminated, truncated, _ = env.step(env.action_space.sample())
                if terminated or truncated:
                    observation, _ = env.reset()
        finally:
            env.close()
        return np.asarray(images, dtype=np.uint8)

    def example_images(self) -> np.ndarray:
        """The example states' images by the task's own camera (``state_image``)."""
        return np.asarray([self.task.state_image(state) for state in load_goal_set(self.config.examples)])  # pyright: ignore[reportAttributeAccessIssue]

    # --- the loop's hooks -------------------------------------------------------------------------------------

    def exploration_goal(self, observation: dict[str, np.ndarray]) -> np.ndarray:
        return self.goal.features(1)[0]

    def perceive(self, observation: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        latent = self.encode(observation["observation"][None])[0]
        return {"observation": latent, "achieved_goal": np.concatenate([latent, observation["achieved_goal"]])}

    def store_episode(self, episode: Episode) -> None:
        latents = np.asarray([row["observation"] for row in episode.perceived])
        achieved = np.asarray([row["achieved_goal"] for row in episode.perceived])
        desired = np.zeros_like(achieved)  # the batch's ω comes from self.goal (training_batch): one distribution
        self.buffer.add_episode(
            {"observation": latents, "achieved_goal": achieved, "desired_goal": desired}, np.asarray(episode.actions)
        )

    def training_batch(self) -> Batch:
        batch = self.buffer.sample(self.batch_size, self.rng)
        batch = dataclasses.replace(batch, desired_goal=self.goal.features(len(batch.reward)))
        if self.classifier is None:
            return batch
        return dataclasses.replace(batch, reward=self.logits(batch.next_observation))

    # --- VICE on latents (reward = "classifier") -----------------------------------------------------------------

    def logits(self, latents: np.ndarray) -> np.ndarray:
        """f(z) of latents (B, latent_dim), float32."""
        assert self.classifier is not None  # reward = "classifier"
        with torch.no_grad():
            inputs = torch.as_tensor(latents, dtype=torch.float32, device=self.device)
            return self.classifier(inputs).squeeze(-1).cpu().numpy().astype(np.float32)

    def end_episode(self, episode: Episode) -> None:
        if self.classifier is None or self.env_steps < self.config.warmup_steps:
            return
        for _ in range(self.config.classifier_updates):
            self.last_diagnostics = {**self.last_diagnostics, **self.classifier_update()}

    def classifier_update(self) -> dict[str, float]:
        """One mixup batch of example latents (label 1) and the buffer's next latents (label 0), as VICE's."""
        assert self.classifier is not None and self.classifier_optimiser is not None
        assert self.classifier_generator is not None
        half, rng = self.config.classifier_batch_size // 2, self.rng
        negatives = self.buffer.sample(half, rng)
        positives = self.example_latents[rng.integers(len(self.example_latents), size=half)]
        learner: Any = self.learner  # SAC's, whose actor samples
        loss = mixup_classifier_step(
            self.classifier, self.classifier_optimiser, np.concatenate([positives, negatives.next_observation]),
            np.concatenate([np.ones(half), np.zeros(half)]), state_dim=self.config.latent_dim,
            goals=self.goal.features(2 * half), actor=learner.actor, settings=self.config, rng=rng,
            generator=self.classifier_generator, device=self.device,
        )  # fmt: skip
        return {"classifier_loss": loss, "example_logit": float(self.logits(self.example_latents).mean())}

    def agent(self) -> LatentAgent:
        return LatentAgent(self.learner, self.vae, self.goal)
