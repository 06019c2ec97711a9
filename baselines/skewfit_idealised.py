"""Idealised Skew-Fit in Four Rooms: the goal-distribution experiment of thesis Fig 3.11 (§3.2.4, App. C.2.3.2).

No RL: a near-perfect goal-reaching "policy" stands in for the agent, so only the goal distribution q_G (a β-VAE
on 2-D positions normalised to [−1, 1]²) is learned. One iteration (Eqs. 3.3-3.4):

1. ``rollouts_per_iteration`` rollouts: a goal from q_G (the decoder mean of a prior sample) plus Gaussian noise
   (std 0.0605 units in the 11-unit arena), reached by the oracle as "the state that is closest to this noisy goal
   and inside the rooms" (``project_to_valid``); the reached states join the buffer of all states so far;
2. skew step on the buffer:

       w(s) = q̂(s)^α / Σ_s' q̂(s')^α = softmax(α · log q̂)(s),    q̂ the importance-sampled density (App. C.2.3.1),

   α = 0 being plain maximum likelihood;
3. ``vae_batches_per_iteration`` VAE batches resampled from w (SIR, with replacement, as the thesis trains).

The noise is applied once, to the goal: a footnote of the main text says the env's 0.0605 displacement and the main
text's 0.06 are the same noise. Initialisation reads App. C.2.3.2's [AMBIG] "We initialize the VAE to the bottom
left corner" as the start room: the buffer starts with ``rollouts_per_iteration`` states uniform over it
(``initial_states="start_room"``; ``"start_state"`` for the start alone) and the VAE is fitted on them by maximum
likelihood (fig-3.11's deviations say why). All randomness comes from one numpy and one torch Generator seeded by
``seed`` and kept in the state dict.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass, field
from typing import Any, cast

import gymnasium as gym
import numpy as np
import torch

from .. import envs  # noqa: F401  (registers the task ids)
from ..benchmark.interfaces import Method
from ..envs.four_rooms import MAIN_TEXT_SIZE, FourRoomsEnv
from .core.vae import VAE

_DENSITY_CHUNK = 4096  # points per log-density forward pass (memory bound only)
_MAX_RECORDED = 5000  # recording(): at most this many visited states
_MAX_SKEWED_RECORDED = 2000  # recording(): at most this many p_skewed samples


@dataclass
class IdealisedSkewFitConfig:
    """Hyperparameters of the Fig 3.11 experiment; defaults are the thesis's values where it gives them."""

    alpha: float = -1.0  # Fig 3.11 shows α = −1 (Skew-Fit) and α = 0 (no skew)
    latent_dim: int = 8  # App. C.2.3.2: "latent dimension of 8"
    hidden_sizes: list[int] = field(default_factory=lambda: [400, 300])  # App. C.2.3.2, encoder and decoder
    batch_size: int = 256  # App. C.2.3.2
    vae_batches_per_iteration: int = 1000  # App. C.2.3.2: "1000 batches at each iteration"
    rollouts_per_iteration: int = 1000  # App. C.2.3.2: "trained on the exploration data buffer every 1000 rollouts"
    goal_noise_std: float = (
        0.0605  # App. C.2.4 (main text: 0.06), units of the 11-unit arena; scaled with the task's size
    )
    # [NS] β = 1: the plain ELBO, so log_density estimates the VAE's actual marginal likelihood, which is what
    # the skew weights need; the thesis's β values (10-60) are for image VAEs whose reconstruction term sums
    # over thousands of pixels, a scale a 2-D input does not have.
    beta: float = 1.0
    # [NS] fixed decoder std in normalised units ([−1, 1]² spans the arena; a cell is 0.18 wide): 0.05 ≈ a
    # quarter of a cell, so the density model resolves the 11×11 entropy grid while the 10-latent importance
    # estimate stays smooth enough for usable skew weights. Measured alternatives: the noise-matched 0.011
    # (and 0.003, 0.02) put nearly all skew weight on one to three states when starting from the start state;
    # 0.1 from the start room spreads far more slowly; identity variance (App. C.2.3.5's image choice) is 5.5
    # cells wide on a 2-D input, so the KL term wins and q_G collapses to a point.
    decoder_std: float = 0.05
    learning_rate: float = 1e-3  # [NS] Adam's usual default, as in rlkit's online VAE trainer (lr 1e-3)
    num_latents_density: int = 10  # App. C.2.3.1: "N = 10 latents for estimating the density"
    # [NS] the thesis is silent on cost: the weights are computed on a uniform random subset of at most this
    # many buffer states each iteration (the whole buffer while it is smaller), and p_skewed lives on that
    # subset. 5000 keeps the density pass below the cost of 100 VAE batches.
    density_subset: int = 5000
    # [AMBIG] App. C.2.3.2 "initialize the VAE to the bottom left corner": "start_room" (uniform over the start
    # room) or "start_state" (the start state only); see the module docstring.
    initial_states: str = "start_room"

    def __post_init__(self) -> None:
        positive = {
            "latent_dim": self.latent_dim,
            "batch_size": self.batch_size,
            "vae_batches_per_iteration": self.vae_batches_per_iteration,
            "rollouts_per_iteration": self.rollouts_per_iteration,
            "num_latents_density": self.num_latents_density,
            "density_subset": self.density_subset,
        }
        for name, value in positive.items():
            if int(value) != value or value < 1:
                raise ValueError(f"{name} must be a positive integer, got {value!r}")
        for name in ("goal_noise_std", "decoder_std", "learning_rate"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be positive, got {getattr(self, name)!r}")
        if self.beta < 0:
            raise ValueError(f"beta must be non-negative, got {self.beta!r}")
        if not np.isfinite(self.alpha) or self.alpha > 0:
            raise ValueError(
                f"alpha must be a finite number <= 0 (0 = no skew, Skew-Fit uses [-1, 0)), got {self.alpha!r}"
            )
        if self.initial_states not in ("start_room", "start_state"):
            raise ValueError(f"initial_states must be 'start_room' or 'start_state', got {self.initial_states!r}")
        if not self.hidden_sizes or any(int(size) != size or size < 1 for size in self.hidden_sizes):
            raise ValueError(f"hidden_sizes must be a non-empty list of positive integers, got {self.hidden_sizes!r}")


class _VAEGoalSampler:
    """q_G frozen at the time it was requested: decoder means of prior samples, in arena units."""

    def __init__(self, vae: VAE, size: float) -> None:
        self._vae = vae
        self._size = size

    def sample(self, n: int, rng: np.random.Generator) -> np.ndarray:
        generator = torch.Generator().manual_seed(int(rng.integers(2**63 - 1)))
        return _to_arena(self._vae.sample(n, generator).double().cpu().numpy(), self._size)


def _to_unit(points: np.ndarray, size: float) -> np.ndarray:
    return 2.0 * points / size - 1.0


def _to_arena(points: np.ndarray, size: float) -> np.ndarray:
    return (points + 1.0) * size / 2.0


class IdealisedSkewFit(Method):
    """Skew-Fit's goal-distribution loop with an oracle policy (thesis Fig 3.11)."""

    name = "skew-fit-idealised"
    config_class = IdealisedSkewFitConfig
    budget_unit = "iterations"
    task_kinds = frozenset({"tabular"})

    def __init__(self, task_id: str, config: IdealisedSkewFitConfig, *, seed: int, device: str = "cpu") -> None:
        super().__init__(task_id, config, seed=seed, device=device)
        if gym.spec(task_id).entry_point != f"{FourRoomsEnv.__module__}:{FourRoomsEnv.__name__}":
            raise ValueError(f"{self.name} needs a FourRooms task (goalbench/FourRooms-v1, -smoke-v1), got {task_id!r}")
        # The arena size comes from the task, so the method and the task's evaluator always agree on it.
        self.env: FourRoomsEnv = cast(FourRoomsEnv, gym.make(task_id).unwrapped)  # the entry point checked above
        env = self.env
        self.noise_std = config.goal_noise_std * env.size / MAIN_TEXT_SIZE

        self.rng = np.random.default_rng(seed)
        self.generator = torch.Generator().manual_seed(seed)
        # Noise is drawn from a CPU generator and moved to the device, so every device sees the same draws.
        self.vae = VAE(
            2,
            config.latent_dim,
            hidden_sizes=config.hidden_sizes,
            decoder_std=config.decoder_std,
            generator=self.generator,
        ).to(device)
        self.optimizer = torch.optim.Adam(self.vae.parameters(), lr=config.learning_rate)
        self.iteration = 0
        if config.initial_states == "start_room":
            room = env.room_mask(env.start_position)
            self.buffer = env.sample_in_cells(room, config.rollouts_per_iteration, self.rng)  # (n, 2), arena units
        else:
            self.buffer = env.start_position[None].copy()
        self.proposed_goals = np.empty((0, 2))
        self.skewed_samples = np.empty((0, 2))
        self._skew_and_train(alpha=0.0)  # the initial fit is plain MLE, see the module docstring

    @property
    def progress(self) -> int:
        return self.iteration

    def train(self, units: int) -> dict[str, float]:
        if int(units) != units or units < 1:
            raise ValueError(f"units must be a positive integer number of iterations, got {units!r}")
        stretch: list[dict[str, float]] = []
        for _ in range(int(units)):
            self._collect_rollouts()
            stretch.append(self._skew_and_train(self.config.alpha))
            self.iteration += 1
        diagnostics = {name: float(np.mean([d[name] for d in stretch])) for name in stretch[0]}
        diagnostics["buffer_size"] = float(len(self.buffer))
        return diagnostics

    def _collect_rollouts(self) -> None:
        """Goals from q_G, plus noise, reached by the oracle: the nearest valid state to each noisy goal."""
        config = self.config
        unit_goals = self.vae.sample(config.rollouts_per_iteration, self.generator).double().cpu().numpy()
        goals = _to_arena(unit_goals, self.env.size)
        noisy = goals + self.rng.normal(0.0, self.noise_std, size=goals.shape)
        self.proposed_goals = goals
        self.buffer = np.concatenate([self.buffer, self.env.project_to_valid(noisy)])

    def _skew_and_train(self, alpha: float) -> dict[str, float]:
        """p_skewed ∝ q̂(s)^α on (a subset of) the buffer, then VAE training batches resampled from it."""
        config = self.config
        subset = self.buffer
        if len(subset) > config.density_subset:
            subset = subset[self.rng.choice(len(subset), size=config.density_subset, replace=False)]
        states = torch.as_tensor(_to_unit(subset, self.env.size), dtype=torch.float32, device=self.device)
        log_density = (
            torch.cat(
                [
                    self.vae.log_density(chunk, self.generator, config.num_latents_density)
                    for chunk in states.split(_DENSITY_CHUNK)
                ]
            )
            .double()
            .cpu()
            .numpy()
        )
        logits = alpha * log_density
        weights = np.exp(logits - logits.max())
        probabilities = weights / weights.sum()
        effective_sample_size = 1.0 / np.sum(probabilities**2)

        indices = self.rng.choice(
            len(subset), size=(config.vae_batches_per_iteration, config.batch_size), p=probabilities
        )
        self.skewed_samples = subset[indices.ravel()[:_MAX_SKEWED_RECORDED]]
        losses = []
        for batch in indices:
            loss = self.vae.loss(states[torch.as_tensor(batch, device=self.device)], config.beta, self.generator)
            self.optimizer.zero_grad()
            loss.backward()
            self.optimizer.step()
            losses.append(loss.item())
        return {
            "vae_loss": float(np.mean(losses)),
            "mean_log_density": float(np.mean(log_density)),
            "skew_weight_ess": float(effective_sample_size),
            "skew_weight_ess_fraction": float(effective_sample_size / len(subset)),
        }

    # --- capabilities ---------------------------------------------------------------------------------------

    def goal_distribution(self) -> _VAEGoalSampler:
        return _VAEGoalSampler(copy.deepcopy(self.vae), self.env.size)

    def recording(self) -> dict[str, np.ndarray]:
        return {
            "visited_states": self.buffer[-_MAX_RECORDED:].copy(),
            "proposed_goals": self.proposed_goals.copy(),
            "skewed_samples": self.skewed_samples.copy(),
        }

    # --- checkpointing --------------------------------------------------------------------------------------

    def state_dict(self) -> dict[str, Any]:
        return {
            "iteration": self.iteration,
            "vae": copy.deepcopy(self.vae.state_dict()),
            "optimizer": copy.deepcopy(self.optimizer.state_dict()),
            "buffer": self.buffer.copy(),
            "proposed_goals": self.proposed_goals.copy(),
            "skewed_samples": self.skewed_samples.copy(),
            "numpy_rng": copy.deepcopy(self.rng.bit_generator.state),
            "torch_generator": self.generator.get_state(),
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.iteration = int(state["iteration"])
        self.vae.load_state_dict(state["vae"])
        self.optimizer.load_state_dict(state["optimizer"])
        self.buffer = np.array(state["buffer"], dtype=np.float64)
        self.proposed_goals = np.array(state["proposed_goals"], dtype=np.float64)
        self.skewed_samples = np.array(state["skewed_samples"], dtype=np.float64)
        self.rng.bit_generator.state = copy.deepcopy(state["numpy_rng"])
        self.generator.set_state(state["torch_generator"])
