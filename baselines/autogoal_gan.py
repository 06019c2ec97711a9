"""AutoGoal GAN: Held, Geng, Florensa and Abbeel's goal GAN (2018) with a RIG-trained policy (thesis §3.2.4, Figs 3.12
and 3.14: "AutoGoal GAN", q_G replaced by a GAN).

Skew-Fit's RIG loop (``baselines/skewfit.py``) with no density estimated (the VAE trained on uniform buffer samples)
and goals from a GAN over goal latents (``baselines/core/goal_gan.py``). Held et al.'s Alg. 1, per iteration:

1. ``goals_per_iteration`` goals, ``old_goal_fraction`` of them from the replay of earlier good goals, the rest
   G's samples perturbed by Gaussian noise of std ``proposal_noise`` of the goal box's half-width;
2. each goal is the exploration goal of ``episodes_per_goal`` consecutive episodes (learning off-policy as it goes);
3. a goal's success rate is the fraction of its episodes that succeeded (final latent within
   ε = ``success_radius`` · ‖σ_prior‖ of the goal), and it is good, y_g = 1, when the rate is in [0.1, 0.9];
4. the GAN trains on the window of the last ``gan_training_goals`` labelled goals; good goals enter the replay.

The relabelling's "env" goals (λ = 0.5) are G's samples without noise. The GAN is initialised after the first
episode ending at or past ``warmup_steps``: ``gan_training_goals`` stored states, encoded and all labelled good
(G starts by proposing states the agent can reach); before that goals come from RIG's fitted prior. G's box is the
prior's mean ± ``goal_box_stds`` standard deviations. The VAE's retraining moves every latent, so goals are kept as
images and, after each VAE round, re-encoded, the box moved to the refitted prior and the GAN refitted
``gan_refit_iterations``.

``AutoGoalGANState`` (registry "autogoal-gan-state", Fig 3.12's Ant labyrinth) is the same iteration loop on
``SkewFitState`` (``baselines/skewfit_state.py``) with no VAE: G's tanh output is scaled to the task's XY goal box
(the paper's construction), so nothing drifts; success is the final XY within ``success_radius`` metres, proposals
are clipped onto the box, and before the GAN goals are ``SkewFitState``'s. The values the paper and the thesis
leave open are listed in fig-3.14's and fig-3.12's choice tables.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch

from ..benchmark.interfaces import MethodVariant, make_config
from ..envs.ant_maze import SUCCESS_DISTANCE
from .core.goal_gan import GoalGAN, GoalGANConfig, GoalReplay, label_intermediate_difficulty
from .core.goal_proposers import GoalProposer
from .rig import _as_uint8
from .skewfit import SkewFit, SkewFitConfig, UnskewedTraining
from .skewfit_state import SkewFitState, SkewFitStateConfig

SUCCESS_CRITERIA: tuple[str, ...] = ("final", "any")


class _GoalGANSettings:
    """Checks shared by both configs of Held et al.'s loop (their fields: goals_per_iteration, old_goal_fraction,
    episodes_per_goal, success_min/max, success_at, proposal_noise, the window and replay sizes, GAN iterations)."""

    gan: GoalGANConfig
    goals_per_iteration: int
    old_goal_fraction: float
    episodes_per_goal: int
    success_min: float
    success_max: float
    success_at: str
    gan_training_goals: int
    goal_replay_capacity: int

    def _coerce_gan(self) -> None:
        if isinstance(self.gan, dict):  # configs arrive from TOML/JSON as plain dicts
            self.gan = make_config(GoalGANConfig, self.gan)

    def _check_goal_gan_loop(self, positive: tuple[str, ...]) -> None:
        for name in (
            "goals_per_iteration",
            "episodes_per_goal",
            "gan_training_goals",
            "goal_replay_capacity",
            "gan_init_iterations",
            "gan_iterations",
            *positive,
        ):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be a positive integer, got {getattr(self, name)}")
        if min(self.gan_training_goals, self.goal_replay_capacity) < self.goals_per_iteration:
            raise ValueError(
                f"gan_training_goals and goal_replay_capacity must hold one iteration's "
                f"{self.goals_per_iteration} goals, got {self.gan_training_goals} and "
                f"{self.goal_replay_capacity}"
            )
        if not 0.0 <= self.old_goal_fraction < 1.0 or self.old_goals >= self.goals_per_iteration:
            raise ValueError(
                f"old_goal_fraction must be in [0, 1) and leave at least one new goal of the "
                f"{self.goals_per_iteration} per iteration, got {self.old_goal_fraction}"
            )
        if not 0.0 <= self.success_min <= self.success_max <= 1.0:
            raise ValueError(
                f"need 0 <= success_min <= success_max <= 1, got {self.success_min} and {self.success_max}"
            )
        if self.success_at not in SUCCESS_CRITERIA:
            raise ValueError(f"unknown success_at {self.success_at!r}; valid: {list(SUCCESS_CRITERIA)}")

    @property
    def old_goals(self) -> int:
        """Replayed goals per iteration (once the replay holds any)."""
        return int(round(self.old_goal_fraction * self.goals_per_iteration))


@dataclass
class AutoGoalGANConfig(SkewFitConfig, _GoalGANSettings):
    goal_source: str = "skewed"  # must stay "skewed": the relabelling's env goals then come from the GAN
    gan: GoalGANConfig = field(default_factory=GoalGANConfig)
    goals_per_iteration: int = 9  # [NS] see the module docstring
    old_goal_fraction: float = 1 / 3  # the authors' 100 old goals beside 200 new ones
    episodes_per_goal: int = 3  # the authors' 3 rollouts per goal; here consecutive exploration episodes
    success_min: float = 0.1  # Held et al.'s R_min
    success_max: float = 0.9  # Held et al.'s R_max
    success_radius: float = 0.25  # [NS] ε in units of ‖σ_prior‖
    success_at: str = "final"  # [NS] "final": the final latent within ε; "any": any latent of the episode
    goal_box_stds: float = 3.0  # [NS] G's outputs lie within the prior's mean ± this many standard deviations
    proposal_noise: float = 0.1  # [NS] std of the noise on each iteration's new goals, in box half-widths
    gan_training_goals: int = 100  # [NS] window of recent labelled goals the GAN trains on (and initial goals)
    goal_replay_capacity: int = 500  # [NS]
    gan_init_iterations: int = 2_000  # [NS]
    gan_iterations: int = 200  # [NS] after each GAN iteration
    gan_refit_iterations: int = 200  # [NS] after each VAE round, on the re-encoded goals

    def __post_init__(self) -> None:
        self._coerce_gan()
        super().__post_init__()
        if self.goal_source != "skewed":
            raise ValueError(
                f"AutoGoal GAN replaces q_G by its GAN through goal_source 'skewed' (the relabelling's "
                f"env goals come from the GAN); got goal_source {self.goal_source!r}"
            )
        self._check_goal_gan_loop(positive=("gan_refit_iterations",))
        if not (self.success_radius > 0 and self.goal_box_stds > 0 and self.proposal_noise >= 0):
            raise ValueError(
                f"success_radius and goal_box_stds must be positive and proposal_noise >= 0, got "
                f"{self.success_radius}, {self.goal_box_stds} and {self.proposal_noise}"
            )


@dataclass
class AutoGoalGANStateConfig(SkewFitStateConfig, _GoalGANSettings):
    alpha: float = 0.0  # no density model: alpha would have no effect
    gan: GoalGANConfig = field(default_factory=GoalGANConfig)
    goals_per_iteration: int = 9  # [NS] the image version's (module docstring)
    old_goal_fraction: float = 1 / 3  # the authors' 100 old goals beside 200 new ones
    episodes_per_goal: int = 3  # the authors' 3 rollouts per goal; here consecutive exploration episodes
    success_min: float = 0.1  # Held et al.'s R_min
    success_max: float = 0.9  # Held et al.'s R_max
    success_radius: float = SUCCESS_DISTANCE  # [NS] ε in goal units (metres): the evaluator's 1.5 m
    success_at: str = "final"  # [NS] "final": the final achieved XY within ε; "any": any of the episode's
    proposal_noise: float = 0.1  # [NS] std of the noise on each iteration's new goals, in box half-widths
    gan_training_goals: int = 100  # [NS] window of recent labelled goals the GAN trains on (and initial goals)
    goal_replay_capacity: int = 500  # [NS]
    gan_init_iterations: int = 2_000  # [NS]
    gan_iterations: int = 200  # [NS] after each GAN iteration

    def __post_init__(self) -> None:
        self._coerce_gan()
        super().__post_init__()
        if self.alpha != 0.0:
            raise ValueError(
                f"AutoGoal GAN (state) has no density model, so alpha has no effect: it must be 0, got {self.alpha!r}"
            )
        self._check_goal_gan_loop(positive=())
        if not (np.isfinite(self.success_radius) and self.success_radius > 0):
            raise ValueError(
                f"success_radius (ε, in goal units) must be a finite positive number, got {self.success_radius!r}"
            )
        if not (np.isfinite(self.proposal_noise) and self.proposal_noise >= 0):
            raise ValueError(f"proposal_noise must be a finite number >= 0, got {self.proposal_noise!r}")


class GANGoals(GoalProposer):
    """Held et al.'s goal proposer on a fixed goal box (the state version: G's tanh output scaled to the task's
    goal-space box): the GAN, the labelled window it trains on and the replay of good goals, the current iteration's
    goals and successes. Before the GAN exists, goals are the method's own (``fallback``)."""

    def __init__(self, method: Any) -> None:
        super().__init__(method)
        config = method.config
        goal_dim, centre, scale = self.goal_space()
        gan_generator = torch.Generator().manual_seed(int(method.rng.integers(2**31)))
        self.gan = GoalGAN(
            goal_dim, config.gan, generator=gan_generator, centre=centre, scale=scale, device=method.device
        )
        self.gan_ready = False
        # The labelled window the GAN trains on (with its labels by slot), and the replay of good goals.
        self.labelled = GoalReplay(config.gan_training_goals, goal_dim)
        self.labelled_good = np.zeros(config.gan_training_goals, dtype=bool)
        self.goal_replay = GoalReplay(config.goal_replay_capacity, goal_dim)
        # The current GAN iteration: its goals and their successes so far.
        self.iteration_goals = np.zeros((0, goal_dim), dtype=np.float32)
        self.iteration_successes = np.zeros(0, dtype=np.int64)
        self.iteration_episodes = 0  # episodes of the current iteration scored so far
        self.episode_goal = -1  # the running episode's goal in iteration_goals; −1: not a GAN-iteration episode
        self.gan_iterations_done = 0
        self.gan_diagnostics: dict[str, float] = {}

    def goal_space(self) -> tuple[int, np.ndarray | None, np.ndarray | None]:
        """The goals' dimension and G's box, centre ± scale: the task's goal-space box (the paper's scaling)."""
        low, high = self.method.goal_low, self.method.goal_high
        return len(low), (high + low) / 2, (high - low) / 2

    # --- goals ---------------------------------------------------------------------------------------------

    def fallback(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """Goals before the GAN: ``SkewFitState``'s (uniform stored achieved goals, with no density)."""
        return self.method.sample_skewed_goals(n, rng)

    def propose(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """The relabelling's goals: G's samples (noise from ``rng``), the fallback before the GAN."""
        if not self.gan_ready:
            return self.fallback(n, rng)
        return self.gan.sample(n, rng)

    def exploration_goal(self) -> np.ndarray:
        """The current GAN iteration's goal (each for ``episodes_per_goal`` episodes); the fallback before."""
        if not self.gan_ready:
            self.episode_goal = -1
            return self.fallback(1, self.method.rng)[0]
        if not len(self.iteration_goals):
            self.start_iteration()
        self.episode_goal = self.iteration_episodes // self.method.config.episodes_per_goal
        return self.iteration_goals[self.episode_goal].copy()

    def success_radius(self) -> float:
        """ε in goal units (metres for the labyrinth)."""
        return float(self.method.config.success_radius)

    def draw_iteration_goals(self) -> tuple[np.ndarray, np.ndarray]:
        """Held et al.'s goals of one iteration: G's perturbed samples and the slots of old goals from the replay
        (once it has any), together ``goals_per_iteration``."""
        config = self.method.config
        n_old = config.old_goals if len(self.goal_replay) else 0
        new_goals = self.gan.sample(config.goals_per_iteration - n_old, noise=config.proposal_noise)
        old_slots = self.goal_replay.sample_slots(n_old, self.method.rng) if n_old else np.zeros(0, dtype=np.int64)
        return new_goals, old_slots

    def start_iteration(self) -> None:
        new_goals, old_slots = self.draw_iteration_goals()
        new_goals = np.clip(new_goals, self.method.goal_low, self.method.goal_high)  # the noise can leave the box
        self.set_iteration_goals(np.concatenate([new_goals, self.goal_replay.goals[old_slots]]))

    def set_iteration_goals(self, goals: np.ndarray) -> None:
        self.iteration_goals = np.asarray(goals, dtype=np.float32)
        self.iteration_successes = np.zeros(len(self.iteration_goals), dtype=np.int64)
        self.iteration_episodes = 0

    # --- labels and training -------------------------------------------------------------------------------

    def after_episode(self, achieved_goals: np.ndarray) -> None:
        """Score the episode for its iteration goal from its achieved goals; initialise the GAN after the warm-up."""
        if self.episode_goal >= 0:
            goal = self.iteration_goals[self.episode_goal]
            self.record_episode(np.linalg.norm(np.asarray(achieved_goals, dtype=np.float64) - goal, axis=1))
        self.initialise_after_warmup()

    def initialise_after_warmup(self) -> None:
        if not self.gan_ready and self.method.env_steps >= self.method.config.warmup_steps:
            self.initialise()

    def initialise(self) -> None:
        """The paper's initialisation: achieved goals of the warm-up, drawn uniformly from the buffer, all good."""
        method = self.method
        slots = self.labelled.add(method.buffer.sample_achieved_goals(method.config.gan_training_goals, method.rng))
        self.labelled_good[slots] = True
        self.train_gan(method.config.gan_init_iterations)
        self.gan_ready = True

    def train_gan(self, iterations: int) -> None:
        """Train the GAN ``iterations`` steps on the labelled window, its losses into ``gan_diagnostics``."""
        losses = self.gan.train(self.labelled.goals, self.labelled_good[: len(self.labelled)], iterations)
        self.gan_diagnostics.update(losses)

    def record_episode(self, distances: np.ndarray) -> None:
        """Score an episode of the running goal from its states' distances to the goal (success: the final one, or
        any, within ε); finish the iteration after its last episode."""
        config = self.method.config
        reached = distances[-1] if config.success_at == "final" else distances.min()
        self.iteration_successes[self.episode_goal] += int(reached <= self.success_radius())
        self.iteration_episodes += 1
        self.episode_goal = -1
        if self.iteration_episodes == len(self.iteration_goals) * config.episodes_per_goal:
            self.finish_iteration()

    def finish_iteration(self) -> None:
        """GOID labels from the success rates, the labelled window and the replay updated, then the GAN trained."""
        config = self.method.config
        rates = self.iteration_successes / config.episodes_per_goal
        good = label_intermediate_difficulty(rates, config.success_min, config.success_max)
        slots = self.labelled.add(self.iteration_goals)
        self.labelled_good[slots] = good
        replay_slots = self.goal_replay.add(self.iteration_goals[good], min_distance=self.success_radius())
        self.store_labelled(slots, good, replay_slots)
        self.train_gan(config.gan_iterations)
        self.gan_iterations_done += 1
        self.gan_diagnostics.update(gan_good_fraction=float(good.mean()), gan_success_rate=float(rates.mean()))
        self.clear_iteration()

    def store_labelled(self, slots: np.ndarray, good: np.ndarray, replay_slots: np.ndarray) -> None:
        """Attach per-goal data to the labelled window's ``slots`` and the replay's ``replay_slots`` (−1: not
        kept): none for goals that are their own description."""

    def clear_iteration(self) -> None:
        self.iteration_goals = self.iteration_goals[:0]
        self.iteration_successes = self.iteration_successes[:0]
        self.iteration_episodes = 0

    # --- diagnostics and state -----------------------------------------------------------------------------

    def diagnostics(self) -> dict[str, float]:
        return {
            **self.gan_diagnostics,
            "gan_iterations": float(self.gan_iterations_done),
            "goal_replay_size": float(len(self.goal_replay)),
            "gan_success_radius": self.success_radius(),
        }

    def recording(self) -> dict[str, np.ndarray]:
        """The replayed good goals."""
        return {"goal_replay_goals": self.goal_replay.goals} if len(self.goal_replay) else {}

    def state_dict(self) -> dict[str, Any]:
        return {
            "gan": self.gan.state_dict(),
            "gan_ready": self.gan_ready,
            "labelled": self.labelled.state_dict(),
            "labelled_good": self.labelled_good.copy(),
            "goal_replay": self.goal_replay.state_dict(),
            "iteration_goals": self.iteration_goals.copy(),
            "iteration_successes": self.iteration_successes.copy(),
            "iteration_episodes": self.iteration_episodes,
            "episode_goal": self.episode_goal,
            "gan_iterations_done": self.gan_iterations_done,
            "gan_diagnostics": dict(self.gan_diagnostics),
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.gan.load_state_dict(state["gan"])
        self.gan_ready = bool(state["gan_ready"])
        self.labelled.load_state_dict(state["labelled"])
        self.labelled_good[:] = state["labelled_good"]
        self.goal_replay.load_state_dict(state["goal_replay"])
        self.iteration_goals = np.array(state["iteration_goals"], dtype=np.float32)
        self.iteration_successes = np.array(state["iteration_successes"], dtype=np.int64)
        self.iteration_episodes = int(state["iteration_episodes"])
        self.episode_goal = int(state["episode_goal"])
        self.gan_iterations_done = int(state["gan_iterations_done"])
        self.gan_diagnostics = dict(state["gan_diagnostics"])


class LatentGANGoals(GANGoals):
    """The goal GAN in a drifting VAE latent space (the image version, module docstring): goals kept as images by
    slot of the labelled window, the replay and the iteration, re-encoded after each VAE round; G's box follows the
    fitted prior; before the GAN, goals from the prior q_G."""

    def __init__(self, method: Any) -> None:
        super().__init__(method)
        config = method.config
        image_shape = method.env.observation_space["observation"].shape
        self.labelled_images = np.zeros((config.gan_training_goals, *image_shape), dtype=np.uint8)
        self.replay_images = np.zeros((config.goal_replay_capacity, *image_shape), dtype=np.uint8)
        self.iteration_images = np.zeros((0, *image_shape), dtype=np.uint8)

    def goal_space(self) -> tuple[int, None, None]:
        """Latent goals; G's box is moved to the fitted prior before each training (``train_gan``)."""
        return self.method.config.latent_dim, None, None

    def fallback(self, n: int, rng: np.random.Generator) -> np.ndarray:
        return self.method.goal_reward.sample_prior(n, rng).astype(np.float32)

    def success_radius(self) -> float:
        """ε: ``success_radius`` · ‖σ_prior‖ of the current fitted prior."""
        return float(self.method.config.success_radius * np.linalg.norm(self.method.goal_reward.prior_std))

    def start_iteration(self) -> None:
        new_goals, old_slots = self.draw_iteration_goals()
        self.set_iteration_goals(np.concatenate([new_goals, self.goal_replay.goals[old_slots]]))
        decoded = _as_uint8(self.method._decode(new_goals))
        self.iteration_images = np.concatenate([decoded, self.replay_images[old_slots]])

    def score_episode(self) -> None:
        """Count the episode just stored as a success or not for its goal, before the latents can move."""
        if self.episode_goal < 0:
            return
        latents = self.method.buffer.latents_at(self.method.latest_episode_rows())
        self.record_episode(np.linalg.norm(latents - self.iteration_goals[self.episode_goal], axis=1))

    def after_episode(self) -> None:
        self.score_episode()  # a no-op when the VAE round already scored it
        self.initialise_after_warmup()

    def before_vae_round(self) -> None:
        self.score_episode()

    def after_vae_round(self) -> None:
        """Bring every goal into the new latent space (re-encoding its image) and refit the GAN there."""
        if not self.gan_ready:
            return
        self.labelled.replace_goals(self._reencode(self.labelled_images[: len(self.labelled)]))
        self.goal_replay.replace_goals(self._reencode(self.replay_images[: len(self.goal_replay)]))
        self.iteration_goals = self._reencode(self.iteration_images)
        self.train_gan(self.method.config.gan_refit_iterations)

    def _reencode(self, images: np.ndarray) -> np.ndarray:
        if not len(images):
            return np.zeros((0, self.method.config.latent_dim), np.float32)
        return self.method.encode(images)[0].astype(np.float32)

    def initialise(self) -> None:
        """The paper's initialisation: stored states of the warm-up, all labelled good."""
        method = self.method
        images = method.buffer.sample_images(method.config.gan_training_goals, method.rng)
        slots = self.labelled.add(method.encode(images)[0])
        self.labelled_images[slots], self.labelled_good[slots] = images, True
        self.train_gan(method.config.gan_init_iterations)
        self.gan_ready = True

    def train_gan(self, iterations: int) -> None:
        """Move G's box to the current prior, then train on the labelled window."""
        prior = self.method.goal_reward
        self.gan.set_goal_box(prior.prior_mean, self.method.config.goal_box_stds * prior.prior_std)
        super().train_gan(iterations)

    def store_labelled(self, slots: np.ndarray, good: np.ndarray, replay_slots: np.ndarray) -> None:
        self.labelled_images[slots] = self.iteration_images
        kept = replay_slots >= 0
        self.replay_images[replay_slots[kept]] = self.iteration_images[good][kept]

    def clear_iteration(self) -> None:
        super().clear_iteration()
        self.iteration_images = self.iteration_images[:0]

    def recording(self) -> dict[str, np.ndarray]:
        """Images of replayed good goals (Skew-Fit's ``vae_imagined_goals`` are decoded GAN samples by now)."""
        if not len(self.goal_replay):
            return {}
        return {"goal_replay_images": self.replay_images[: min(8, len(self.goal_replay))].copy()}

    def state_dict(self) -> dict[str, Any]:
        return {
            **super().state_dict(),
            "labelled_images": self.labelled_images.copy(),
            "replay_images": self.replay_images.copy(),
            "iteration_images": self.iteration_images.copy(),
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        super().load_state_dict(state)
        self.labelled_images[:] = state["labelled_images"]
        self.replay_images[:] = state["replay_images"]
        self.iteration_images = np.array(state["iteration_images"], dtype=np.uint8)


# Skew-Fit's loop with the goal GAN in latent space as the goal proposer, no density estimated (the VAE trains on
# uniform buffer samples).
AutoGoalGAN = SkewFit.variant(
    "autogoal-gan",
    AutoGoalGANConfig,
    __name__,
    parts={"goal_proposer": LatentGANGoals, "vae_training": UnskewedTraining},
)


# AutoGoal GAN on the state-based Ant labyrinth (Fig 3.12): a GAN over XY goals in the goal-space box, no VAE; the
# module docstring's "State version".
AutoGoalGANState = MethodVariant(
    SkewFitState,
    "autogoal-gan-state",
    AutoGoalGANStateConfig,
    __name__,
    parts={"goal_proposer": GANGoals, "estimates_densities": False},
)
