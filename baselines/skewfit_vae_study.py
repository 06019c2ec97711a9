"""The VAE-only Skew-Fit experiments on Visual Door images: Fig C.7 (gradient variance of SIR vs IS vs MLE) and
Table C.2 (NLL on a uniform door dataset), thesis App. C.2.2.2. No RL: a ``ConvVAE`` (48 px, App. C.2.3.5) is
fitted to a fixed image set and the fixed evaluator (``benchmark/door_density.py``) scores its density on held-out
door images of uniform angles.

Training sets (``training_set``, ``dataset_size`` images rendered at construction, the same for every seed):
``"unbalanced"``, a random policy's observations from the closed door ("most of the images contained the door in a
closed position", App. C.2.2.2; Ornstein-Uhlenbeck actions, ``core/images.py``); ``"uniform"``, the door's
presampled *training* goal states (``envs/goal_sets.py``; the evaluator uses the disjoint *test* set).

One iteration is one epoch: log q̂ of every training image from the current VAE (App. C.2.3.1, N = ``num_latents``),
then ``dataset_size // batch_size`` Adam steps on minibatches drawn i.i.d. with

    "mle":  x ~ uniform,          loss −ELBO_β(x)                        (the first ``mle_warmup_epochs`` of all)
    "sir":  x ~ p_skewed ∝ q̂^α,   loss −ELBO_β(x)                        (Eqs. 3.3-3.4; what Skew-Fit trains on)
    "is":   x ~ uniform,          loss −n·p_skewed(x) · ELBO_β(x)        (L(φ) = E_{x~p}[w(x)/Z · log q_φ(x)])

p_skewed is normalised in log space (softmax(α·log q̂)), so IS weights are at most n and average 1. Diagnostics
describe the stretch's last epoch (the thesis's "gradient variance averaged over parameters in the last training
epoch"): ``gradient_variance`` (per parameter, the unbiased variance across that epoch's minibatch gradients,
averaged), ``loss``, ``negative_elbo``, ``skew_weight_ess_fraction``, ``max_normalised_weight``,
``mean_log_density`` and ``nonfinite_batches`` (minibatches whose loss or gradient was not finite: their steps are
skipped; an epoch without two finite gradients raises ``FloatingPointError``). The values the thesis leaves open
are listed in fig-c.7's and table-c.2's choice tables.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass
from typing import Any, cast

import gymnasium as gym
import numpy as np
import torch

from .. import envs  # noqa: F401  (registers the task ids)
from ..benchmark.interfaces import Method
from ..envs.goal_sets import GOAL_SETS, load_goal_set
from ..envs.image_goal import ImageGoalEnv
from ..envs.sawyer_door import START_STATE, SawyerDoorEnv
from .core.images import OrnsteinUhlenbeckNoise
from .core.skew import image_log_densities, skew_log_probabilities
from .core.vae import ConvVAE, images_to_tensor

ESTIMATORS = ("mle", "sir", "is")
TRAINING_SETS = ("unbalanced", "uniform")
UNIFORM_GOAL_SET = "sawyer_door_train"  # the evaluator's images come from the disjoint sawyer_door_test
_LOG_2PI = math.log(2.0 * math.pi)


@dataclass
class SkewFitVAEStudyConfig:
    """Hyperparameters of the Fig C.7 / Table C.2 VAE experiments ([NS] values: the module docstring)."""

    estimator: str = "mle"  # "mle" (uniform minibatches), "sir" (resampled from p_skewed), "is" (weighted loss)
    training_set: str = "unbalanced"  # "unbalanced" (random policy, door mostly closed) or "uniform" (the oracle's)
    alpha: float = 0.0  # the skew exponent, <= 0; "mle" needs 0; Fig C.7 sweeps it, α < −1 included
    dataset_size: int = 1000  # images in the training set ([NS])
    dataset_seed: int = 7202  # the random policy's seed: one fixed set for every variant and seed ([NS])
    random_episode_steps: int = 100  # images per random-policy episode from the start ([NS]: the task's horizon)
    latent_dim: int = 16  # Table C.4, Door
    beta: float = 1.0  # [NS] the plain ELBO: a bound on the NLL Table C.2 reports
    decoder_std: float = 1.0  # identity variance (App. C.2.3.5)
    batch_size: int = 64  # [NS] 15 minibatch gradients per 1,000-image epoch for the variance
    learning_rate: float = 1e-3  # the authors' VAE learning rate
    num_latents: int = 10  # App. C.2.3.1: N = 10 latents per density estimate (the skew weights)
    # [NS] epochs of uniform MLE before SIR or IS skews (App. C.2.3.5 starts Skew-Fit with MLE training, because the
    # weights of an untrained VAE say nothing about the data); 0: skew from the first epoch.
    mle_warmup_epochs: int = 0
    density_batch_size: int = 128  # images per density pass (memory only)

    def __post_init__(self) -> None:
        if self.estimator not in ESTIMATORS:
            raise ValueError(f"unknown estimator {self.estimator!r}; valid estimators: {list(ESTIMATORS)}")
        if self.training_set not in TRAINING_SETS:
            raise ValueError(f"unknown training_set {self.training_set!r}; valid training sets: {list(TRAINING_SETS)}")
        if not (np.isfinite(self.alpha) and self.alpha <= 0):
            raise ValueError(f"alpha must be a finite number <= 0 (0: no skew), got {self.alpha!r}")
        if self.estimator == "mle" and self.alpha != 0:
            raise ValueError(
                f"estimator 'mle' trains on uniform minibatches, so alpha must be 0, got {self.alpha!r}; "
                "use estimator 'sir' or 'is' to skew"
            )
        for name in (
            "dataset_size",
            "random_episode_steps",
            "latent_dim",
            "batch_size",
            "num_latents",
            "density_batch_size",
        ):
            value = getattr(self, name)
            if isinstance(value, bool) or int(value) != value or value < 1:
                raise ValueError(f"{name} must be a positive integer, got {value!r}")
        if (
            isinstance(self.mle_warmup_epochs, bool)
            or int(self.mle_warmup_epochs) != self.mle_warmup_epochs
            or (self.mle_warmup_epochs < 0)
        ):
            raise ValueError(f"mle_warmup_epochs must be a non-negative integer, got {self.mle_warmup_epochs!r}")
        if self.dataset_size < 2 * self.batch_size:
            raise ValueError(
                f"dataset_size ({self.dataset_size}) must be at least 2 * batch_size ({self.batch_size}): "
                "an epoch needs two minibatch gradients for their variance"
            )
        uniform_size = GOAL_SETS[UNIFORM_GOAL_SET].size
        if self.training_set == "uniform" and self.dataset_size > uniform_size:
            raise ValueError(
                f"the uniform training set has at most {uniform_size} images (the {UNIFORM_GOAL_SET} "
                f"goal states), got dataset_size {self.dataset_size}"
            )
        if not (self.beta >= 0 and self.decoder_std > 0 and self.learning_rate > 0):
            raise ValueError(
                f"need beta >= 0, decoder_std > 0 and learning_rate > 0, got {self.beta!r}, "
                f"{self.decoder_std!r}, {self.learning_rate!r}"
            )


# --- data ---------------------------------------------------------------------------------------------------


def door_task(task_id: str) -> ImageGoalEnv:
    """The (non-reset-free) Visual Door image task ``task_id`` as an unwrapped env; other tasks are an error."""
    kwargs = gym.spec(task_id).kwargs
    if (
        gym.spec(task_id).entry_point != f"{ImageGoalEnv.__module__}:{ImageGoalEnv.__name__}"
        or kwargs.get("state_task") != f"{SawyerDoorEnv.__module__}:{SawyerDoorEnv.__name__}"
        or kwargs.get("state_kwargs", {}).get("reset_free")
    ):
        raise ValueError(
            f"{task_id!r} is not a Visual Door image task; use goalbench/VisualDoorDensity-v1 (or its -smoke-v1)"
        )
    return cast(ImageGoalEnv, gym.make(task_id).unwrapped)  # the entry point checked above


def random_policy_images(task: ImageGoalEnv, n: int, episode_steps: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """``n`` images (n, H, W, 3) uint8 and their ground-truth states (n, 4) from episodes of ``episode_steps`` images
    starting at the door task's start, under Ornstein-Uhlenbeck random actions seeded by ``seed``."""
    action_space = task.action_space
    assert isinstance(action_space, gym.spaces.Box), "the door's actions are a box"
    rng = np.random.default_rng(seed)
    noise = OrnsteinUhlenbeckNoise(action_space.shape[0])
    low, high = action_space.low, action_space.high
    images, states = [], []
    while len(images) < n:
        observation, info = task.reset(
            seed=int(rng.integers(2**31)), options={"goal": START_STATE, "start_state": START_STATE}
        )
        noise.reset()
        for step in range(min(episode_steps, n - len(images))):
            if step:
                observation, _, _, _, info = task.step(np.clip(noise.sample(rng), low, high).astype(np.float32))
            images.append(observation["observation"])
            states.append(info["state_achieved_goal"])
    return np.stack(images), np.asarray(states, dtype=np.float64)


def goal_state_images(task: ImageGoalEnv, states: np.ndarray) -> np.ndarray:
    """Images (n, H, W, 3) uint8 of door states, each shown as its goal image (the scene reset to the state)."""
    return np.stack([task.goal_image(state) for state in states])


def uniform_images(task: ImageGoalEnv, n: int) -> tuple[np.ndarray, np.ndarray]:
    """The first ``n`` presampled training goal states of the door (angles uniform in [0, 0.83]) and their images."""
    states = load_goal_set(UNIFORM_GOAL_SET)[:n]
    return goal_state_images(task, states), states


# --- losses and gradient statistics ----------------------------------------------------------------------------


def per_image_negative_elbo(vae: ConvVAE, x: torch.Tensor, beta: float, generator: torch.Generator) -> torch.Tensor:
    """The negative β-ELBO of each image of x (batch, 3, H, W), (batch,): ``ConvVAE.loss`` before its batch mean
    (one posterior sample per image, drawn from ``generator`` as ``ConvVAE.loss`` draws it)."""
    mean, log_var = vae.encode(x)
    noise = torch.randn(mean.shape, generator=generator, dtype=mean.dtype).to(mean.device)
    z = mean + torch.exp(0.5 * log_var) * noise
    squared_error = ((x - vae.decode(z)) ** 2).flatten(start_dim=1).sum(dim=1)
    pixels = x[0].numel()
    log_likelihood = -0.5 * (pixels * (_LOG_2PI + 2.0 * math.log(vae.decoder_std)) + squared_error / vae.decoder_std**2)
    kl = 0.5 * torch.sum(torch.exp(log_var) + mean**2 - 1.0 - log_var, dim=-1)
    return -log_likelihood + beta * kl


class GradientMoments:
    """Running per-parameter mean and sum of squared deviations of flat gradients (Welford, float64), for the variance
    across minibatch gradients without keeping them."""

    def __init__(self) -> None:
        self.count = 0
        self._mean: torch.Tensor | None = None
        self._squared_deviations: torch.Tensor | None = None

    def add(self, gradient: torch.Tensor) -> None:
        gradient = gradient.detach().to(device="cpu", dtype=torch.float64).reshape(-1)
        if self._mean is None:
            self._mean, self._squared_deviations = torch.zeros_like(gradient), torch.zeros_like(gradient)
        if gradient.shape != self._mean.shape:
            raise ValueError(f"gradients must all have {self._mean.numel()} entries, got {gradient.numel()}")
        assert self._squared_deviations is not None  # set with _mean
        self.count += 1
        delta = gradient - self._mean
        self._mean += delta / self.count
        self._squared_deviations += delta * (gradient - self._mean)

    def mean_variance(self) -> float:
        """The unbiased variance of each entry across the gradients added, averaged over entries."""
        if self.count < 2 or self._squared_deviations is None:
            raise ValueError(f"the variance needs at least two gradients, got {self.count}")
        return float(torch.mean(self._squared_deviations / (self.count - 1)))


def draw_minibatches(
    estimator: str, probabilities: np.ndarray, batches: int, batch_size: int, rng: np.random.Generator
) -> np.ndarray:
    """Training-set indices (batches, batch_size), drawn with replacement: from p_skewed ``probabilities`` for SIR,
    uniformly for MLE and IS."""
    if estimator not in ESTIMATORS:
        raise ValueError(f"unknown estimator {estimator!r}; valid estimators: {list(ESTIMATORS)}")
    if estimator == "sir":
        return rng.choice(len(probabilities), size=(batches, batch_size), replace=True, p=probabilities)
    return rng.integers(len(probabilities), size=(batches, batch_size))


def loss_weights(estimator: str, probabilities: np.ndarray) -> np.ndarray:
    """Each training image's weight on its negative ELBO: n·p_skewed = w/Z·n for IS (mean 1 over the set), 1 for MLE
    and SIR (whose skew is in the sampling)."""
    if estimator not in ESTIMATORS:
        raise ValueError(f"unknown estimator {estimator!r}; valid estimators: {list(ESTIMATORS)}")
    if estimator == "is":
        return len(probabilities) * np.asarray(probabilities, dtype=np.float64)
    return np.ones(len(probabilities))


def _flat_gradient(parameters: list[torch.nn.Parameter]) -> torch.Tensor:
    return torch.cat([torch.zeros_like(p).reshape(-1) if p.grad is None else p.grad.reshape(-1) for p in parameters])


# --- the method -------------------------------------------------------------------------------------------------


class SkewFitVAEStudy(Method):
    """A ConvVAE fitted to Visual Door images by MLE, Skew-Fit's SIR or its IS form (Fig C.7, Table C.2)."""

    name = "skew-fit-vae-study"
    config_class = SkewFitVAEStudyConfig
    budget_unit = "iterations"  # one iteration = one epoch (module docstring)
    task_kinds = frozenset({"image"})

    def __init__(self, task_id: str, config: SkewFitVAEStudyConfig, *, seed: int, device: str = "cpu") -> None:
        super().__init__(task_id, config, seed=seed, device=device)
        task = door_task(task_id)
        try:
            if config.training_set == "unbalanced":
                images, states = random_policy_images(
                    task, config.dataset_size, config.random_episode_steps, config.dataset_seed
                )
            else:
                images, states = uniform_images(task, config.dataset_size)
        finally:
            task.close()
        self.training_images, self.training_states = images, states
        self._data = images_to_tensor(images, device)
        self.rng = np.random.default_rng(seed)
        self.generator = torch.Generator().manual_seed(seed)
        # Latent and ELBO noise is drawn on this CPU generator and moved, so every device sees the same draws.
        self.vae = ConvVAE(
            images.shape[1], config.latent_dim, decoder_std=config.decoder_std, generator=self.generator
        ).to(device)
        self.optimizer = torch.optim.Adam(self.vae.parameters(), lr=config.learning_rate)
        self.epoch = 0
        self.skew_log_probabilities = np.full(len(images), -math.log(len(images)))  # of the last epoch

    @property
    def progress(self) -> int:
        return self.epoch

    @property
    def skewing(self) -> bool:
        """Whether this epoch skews (SIR or IS after the MLE warm-up)."""
        return self.config.estimator != "mle" and self.epoch >= self.config.mle_warmup_epochs

    @property
    def batches_per_epoch(self) -> int:
        return self.config.dataset_size // self.config.batch_size

    def train(self, units: int) -> dict[str, float]:
        if isinstance(units, bool) or int(units) != units or units < 1:
            raise ValueError(f"units must be a positive integer number of epochs, got {units!r}")
        nonfinite = 0
        for _ in range(int(units)):
            diagnostics = self._epoch()
            nonfinite += int(diagnostics.pop("nonfinite_batches"))
            self.epoch += 1
        return {**diagnostics, "nonfinite_batches": float(nonfinite)}

    def _skew_weights(self) -> dict[str, float]:
        """p_skewed over the training set from the current VAE (uniform for MLE and during the MLE warm-up, which
        compute no density)."""
        n = len(self.training_images)
        if not self.skewing:
            self.skew_log_probabilities = np.full(n, -math.log(n))
            return {"mean_log_density": 0.0}
        self.vae.eval()
        log_densities = image_log_densities(
            self.vae,
            self.training_images,
            self.generator,
            num_latents=self.config.num_latents,
            batch_size=self.config.density_batch_size,
            device=self.device,
        )
        self.skew_log_probabilities = skew_log_probabilities(log_densities, self.config.alpha)
        return {"mean_log_density": float(np.mean(log_densities))}

    def _epoch(self) -> dict[str, float]:
        config = self.config
        n = len(self.training_images)
        diagnostics = self._skew_weights()
        probabilities = np.exp(self.skew_log_probabilities)
        estimator = config.estimator if self.skewing else "mle"
        indices = draw_minibatches(estimator, probabilities, self.batches_per_epoch, config.batch_size, self.rng)
        importance = loss_weights(estimator, probabilities)
        parameters = list(self.vae.parameters())
        moments = GradientMoments()
        losses, elbos, nonfinite = [], [], 0
        self.vae.train()
        for batch in indices:
            per_image = per_image_negative_elbo(
                self.vae, self._data[torch.as_tensor(batch, device=self.device)], config.beta, self.generator
            )
            weights = torch.as_tensor(importance[batch], dtype=per_image.dtype, device=per_image.device)
            loss = torch.mean(weights * per_image)
            self.optimizer.zero_grad(set_to_none=True)
            loss.backward()
            gradient = _flat_gradient(parameters)
            if not (torch.isfinite(loss) and torch.all(torch.isfinite(gradient))):
                nonfinite += 1  # skipped: one non-finite step would leave every parameter NaN
                continue
            self.optimizer.step()
            moments.add(gradient)
            losses.append(float(loss.detach()))
            elbos.append(float(per_image.detach().mean()))
        if moments.count < 2:
            raise FloatingPointError(
                f"epoch {self.epoch + 1}: {nonfinite} of {len(indices)} minibatches had a "
                "non-finite loss or gradient, too few finite gradients for their variance"
            )
        return {
            **diagnostics,
            "gradient_variance": moments.mean_variance(),
            "loss": float(np.mean(losses)),
            "negative_elbo": float(np.mean(elbos)),
            "skew_weight_ess_fraction": float(1.0 / np.sum(probabilities**2) / n),
            "max_normalised_weight": float(n * np.max(probabilities)),
            "nonfinite_batches": float(nonfinite),
        }

    # --- capabilities ---------------------------------------------------------------------------------------

    def density_model(self) -> ConvVAE:
        """A copy of the fitted VAE (core/skew.py's ``GaussianLatentModel``) for the density evaluator."""
        return copy.deepcopy(self.vae).eval()

    def recording(self) -> dict[str, np.ndarray]:
        return {
            "training_door_angles": self.training_states[:, 3].copy(),
            "skew_probabilities": np.exp(self.skew_log_probabilities),
        }

    # --- checkpointing --------------------------------------------------------------------------------------

    def state_dict(self) -> dict[str, Any]:
        return {
            "epoch": self.epoch,
            "vae": copy.deepcopy(self.vae.state_dict()),
            "optimizer": copy.deepcopy(self.optimizer.state_dict()),
            "skew_log_probabilities": self.skew_log_probabilities.copy(),
            "numpy_rng": copy.deepcopy(self.rng.bit_generator.state),
            "torch_generator": self.generator.get_state(),
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.epoch = int(state["epoch"])
        self.vae.load_state_dict(state["vae"])
        self.optimizer.load_state_dict(state["optimizer"])
        self.skew_log_probabilities = np.array(state["skew_log_probabilities"], dtype=np.float64)
        self.rng.bit_generator.state = copy.deepcopy(state["numpy_rng"])
        self.generator.set_state(state["torch_generator"])
