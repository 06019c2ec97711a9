"""#-Exploration (Tang et al. 2017) with a RIG-trained policy: the "#-Exploration" baseline of thesis Fig 3.14
(registry "hash-exploration"), and its state-based version for Fig 3.12's Ant labyrinth (``HashExplorationState``,
registry "hash-exploration-state", described at the end); both count with ``core/hash_count.py``.

RIG's goal-conditioned agent in the VAE's latent space, goals imagined from the fitted prior as RIG does, and a
count-based novelty bonus added to RIG's relabelled reward (Eq. 3.1):

    r(s′, z_g) = −‖e(s′) − z_g‖ + β / sqrt(n(φ(s′))),    φ(s) = sgn(A g(s)) ∈ {−1, 1}^k

with A a fixed k × D Gaussian matrix drawn from the method's seed and n the number of visits to φ(s′)'s cell
(``core/hash_count.py``). Every state the agent visits (s_0 .. s_T of each episode) is counted once when its
episode is stored; each stored state's cell is kept by buffer row (``row_cells``), so a batch's bonus is a lookup
of its next states' rows (``NextStates.rows``), never a re-hash, and a transition's bonus falls as its cell is
visited again (counts are of visits, kept after the buffer forgets the episode).

Built on ``SkewFit`` with ``estimates_densities = False`` and ``goal_source = "prior"`` rather than on ``RIG``: the
policy, VAE and schedule are then those of Skew-Fit (SAC, the VAE trained online on uniform buffer samples, no
pretraining) and the goal proposal is RIG's, so against Skew-Fit only the exploration mechanism differs. RIG's
pretraining set comes from a generator that resets the simulator to sampled goal states, which would show the VAE
states the agent never reached and blur what the bonus adds. With no densities, ``alpha`` has no effect and
``start_skew_steps`` only switches Skew-Fit's VAE schedule from its initial to its later number of batches.

Values the thesis leaves open ([NS]) and what is used:

* g(s), what is hashed: the stored image's grayscale (ITU-R 601 luma) in [0, 1] at its native resolution, D = H·W,
  Tang et al.'s pixel SimHash (they hash preprocessed grayscale Atari frames; 48 px is the resolution closest to
  their 52 × 52). Not the VAE latent: latents move every time the VAE is trained, so counts accumulated on them
  would count different cells as one over the run; pixels give counts that mean the same thing throughout.
* k = ``hash_bits`` = 256 and β = ``bonus_scale`` = 0.01: Tang et al.'s values for pixel SimHash on Atari, the
  setting closest to image observations (their state-based continuous control uses k = 32, β = 0.01), as recalled
  from the paper; the stored references do not give them.
* the bonus is on the next state s′, where RIG's reward is evaluated, and added before SAC's reward scaling.

Granularity, measured (3,000 random-policy 48 px images, ``collect_random_images``, seed 0): distinct cells for
k = 16 / 32 / 64 / 128 / 256 are 9 / 82 / 907 / 2,374 / 2,766 on VisualPusher-v1 and 98 / 595 / 1,759 / 2,638 /
2,901 on VisualDoor-v1. At k = 256 nearly every state opens its own cell (mean count per visit 1.5 and 1.3), so
the bonus is close to β everywhere; at k = 64 revisits are counted (mean count per visit 15 and 11). A short
VisualPusher-v1 run with k and β at their defaults (SAC [128, 128], latent 4, 4,000 steps) logged
``bonus_to_goal_reward_ratio`` falling from 0.10 to 0.007 and a standard-deviation ratio of 0.002-0.017: with
β = 0.01 the bonus does not dominate there.

Diagnostics per ``train`` call, over every relabelled batch: ``goal_reward_mean``, ``bonus_mean``,
``bonus_to_goal_reward_ratio`` (mean |bonus| / mean |goal reward|: C-3.12c's "the bonus dominates" as a number),
``bonus_to_goal_reward_std_ratio`` (their standard deviations: what the policy can tell apart), ``hash_cells``
(distinct cells visited) and ``hash_visits`` (states counted).

State version (``HashExplorationState``): SAC on the 29-D ant state as in ``baselines/skewfit_state.py``, with the
relabelled reward

    r(s′, g) = −‖xy(s′) − g‖ + β / sqrt(n(φ(s′))),    φ(s) = sgn(A (s − c) / σ) ∈ {−1, 1}^k,

the task's own reward plus the bonus, before SAC's reward scale of 10, with the same diagnostics as above. The
counting is the image version's: every state s_0 .. s_T of an episode is counted once as the episode is stored
(``add_episode``), its cell kept per buffer row (``row_cells``), and a batch's bonus is a lookup of each
transition's next-state row (``HashBonusReplayBuffer``, which adds it where the buffer computes rewards). [NS]:

* goals: #-Exploration has no goal proposal of its own, and the thesis's ant baselines are SAC with their own
  proposals, so it proposes HER's: uniform stored achieved goals (``estimates_densities`` off: no VAE, and
  ``alpha`` must be 0, having no effect); the bonus is the only exploration mechanism beyond HER's;
* g(s), what is hashed: the full 29-D observation s′ (Tang et al. hash the state for continuous control), stored
  as float32, standardised per dimension by the mean c and standard deviation σ of the first stored episode's
  states (σ floored at ``HASH_SCALE_FLOOR`` = 1e-3 state units). SimHash's hyperplanes pass through the origin, so
  the raw state would be hashed by its direction from the origin, dominated by the torso XY (about 14 m from the
  origin at the start, against joint angles of a radian); centred on the start, codes tell directions of
  displacement from where the ant begins, and scaled, every coordinate weighs alike at the start. c and σ are
  frozen after the first episode (a running mean would move the hyperplanes, so counts accumulated early would be
  of other cells), and the first episode is counted with them;
* k = ``hash_bits`` = 32 and β = ``bonus_scale`` = 0.01: Tang et al.'s SimHash settings for their state-based
  (rllab) continuous-control tasks, as recalled; not verified against the paper here.

Measured on AntLabyrinth-v1 (defaults, warm-up 1,000, seed 0, 5,100 steps, 2-core CPU, about 28 s): the
relabelled batches' ``bonus_to_goal_reward_ratio`` is 0.012 (steps 900-1,800) falling to 0.007 (4,500-5,100),
the standard-deviation ratio 0.0007-0.0011 (mean goal reward −0.86 to −1.34, mean bonus 0.0097-0.0099), with
4,768 cells for 5,117 counted states. So at β = 0.01 the bonus does not dominate; the ratio is linear in β, and
matching the goal reward's magnitude would take β ≈ 1.4. Granularity on that run's 5,100 stored states
(distinct cells, standardised g): k = 8 / 16 / 32 / 64 give 241 / 2,722 / 4,789 / 5,100 cells (mean count per
visit 83 / 7.9 / 1.2 / 1.0); at k = 32 nearly every state opens its own cell early in a run, the joint angles
and velocities weighing as much as the torso XY.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from .core.hash_count import SimHashCounter, count_bonus
from .core.latent_buffer import NextStates
from .skewfit import ProposedGoalReward, SkewFit, SkewFitConfig
from .skewfit_state import GoalProposalReplayBuffer, SkewFitState, SkewFitStateConfig

_LUMA_WEIGHTS = np.array([0.299, 0.587, 0.114])  # ITU-R 601: RGB -> grayscale
HASH_SCALE_FLOOR = 1e-3  # state version: the least per-dimension scale of g(s) (a dimension constant at the start)


@dataclass
class HashExplorationConfig(SkewFitConfig):
    goal_source: str = "prior"  # RIG's goals: imagined from the fitted prior (the skewed source is Skew-Fit's)
    hash_bits: int = 256  # [NS] k, Tang et al.'s pixel-SimHash granularity (see the module docstring)
    bonus_scale: float = 0.01  # [NS] β, Tang et al.'s bonus coefficient

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.goal_source != "prior":
            raise ValueError(
                f"#-Exploration proposes goals as RIG does: goal_source must be 'prior', got {self.goal_source!r}"
            )
        check_hash_settings(self.hash_bits, self.bonus_scale)


def check_hash_settings(hash_bits: Any, bonus_scale: Any) -> None:
    """ValueError unless ``hash_bits`` (k) is a positive integer and ``bonus_scale`` (β) a finite number >= 0."""
    if isinstance(hash_bits, bool) or int(hash_bits) != hash_bits or hash_bits < 1:
        raise ValueError(f"hash_bits must be a positive integer (Tang et al.: 32 to 512), got {hash_bits!r}")
    if not (np.isfinite(bonus_scale) and bonus_scale >= 0):
        raise ValueError(f"bonus_scale must be a finite number >= 0 (0: the goal reward alone), got {bonus_scale!r}")


class BonusStatistics:
    """Running sums of the goal reward and the bonus over the relabelled batches of one ``train`` call."""

    def __init__(self) -> None:
        self.rows = 0
        self.goal_sums = np.zeros(3)  # Σ r, Σ |r|, Σ r²
        self.bonus_sums = np.zeros(3)

    def add(self, goal_reward: np.ndarray, bonus: np.ndarray) -> None:
        self.rows += len(goal_reward)
        for sums, values in ((self.goal_sums, goal_reward), (self.bonus_sums, bonus)):
            sums += (values.sum(), np.abs(values).sum(), np.square(values).sum())

    def summary(self) -> dict[str, float]:
        """The means, the ratio of mean magnitudes and the ratio of standard deviations (none before a batch)."""
        if not self.rows:
            return {}
        goal_mean, goal_magnitude, goal_square = self.goal_sums / self.rows
        bonus_mean, bonus_magnitude, bonus_square = self.bonus_sums / self.rows
        goal_std = np.sqrt(max(goal_square - goal_mean**2, 0.0))
        bonus_std = np.sqrt(max(bonus_square - bonus_mean**2, 0.0))
        return {
            "goal_reward_mean": float(goal_mean),
            "bonus_mean": float(bonus_mean),
            "bonus_to_goal_reward_ratio": float(bonus_magnitude / goal_magnitude) if goal_magnitude else np.inf,
            "bonus_to_goal_reward_std_ratio": float(bonus_std / goal_std) if goal_std else np.inf,
        }


class BonusGoalReward(ProposedGoalReward):
    """RIG's relabelling reward plus a per-state bonus looked up by the next states' buffer rows."""

    def __init__(
        self,
        kind: str,
        latent_dim: int,
        decode_goals: Any,
        proposed_goals: Any | None,
        bonus: Callable[[np.ndarray], np.ndarray],
    ) -> None:
        super().__init__(kind, latent_dim, decode_goals, proposed_goals)
        self._bonus = bonus  # rows of the buffer's stored_images (n,) -> the bonus of each, already weighted
        self.statistics = BonusStatistics()

    def compute_reward(self, achieved_goal: np.ndarray, desired_goal: np.ndarray, info: Any) -> np.ndarray:
        if not isinstance(info, NextStates) or info.rows is None:
            raise ValueError(
                "a bonus reward needs the next states' buffer rows (a NextStates info from the latent buffer)"
            )
        goal_reward = np.asarray(super().compute_reward(achieved_goal, desired_goal, info), dtype=np.float64)
        bonus = np.asarray(self._bonus(info.rows), dtype=np.float64)
        self.statistics.add(goal_reward, bonus)
        return goal_reward + bonus


def grayscale_vectors(images: np.ndarray) -> np.ndarray:
    """g(s): uint8 images (n, H, W, 3) as their flattened luma in [0, 1], (n, H·W) float64."""
    images = np.asarray(images)
    return (images.astype(np.float64) @ _LUMA_WEIGHTS / 255.0).reshape(len(images), -1)


class HashExploration(SkewFit):
    name = "hash-exploration"
    config_class = HashExplorationConfig
    estimates_densities = False  # RIG's goals and uniform VAE batches: no density is estimated

    def __init__(self, task_id: str, config: HashExplorationConfig, *, seed: int, device: str = "cpu") -> None:
        super().__init__(task_id, config, seed=seed, device=device)
        height, width, _ = self.buffer.image_shape
        self.counter = SimHashCounter(height * width, config.hash_bits, self.rng)  # A from the method's seed
        # The hash cell of each row of buffer.stored_images; −1: no stored state there.
        self.row_cells = np.full(self.buffer.num_slots * (self.buffer.max_episode_steps + 1), -1, dtype=np.int64)
        self.counted_episodes = 0  # buffer episodes whose states have been counted

    def relabelling_task(self) -> BonusGoalReward:
        self.goal_reward = BonusGoalReward(
            self.config.reward, self.config.latent_dim, self._decode, None, self.bonus_of_rows
        )
        return self.goal_reward

    def bonus_of_rows(self, rows: np.ndarray) -> np.ndarray:
        """β / sqrt(n(φ(s))) of the stored states at ``rows`` of ``buffer.stored_images``, (n,)."""
        cells = self.row_cells[np.asarray(rows, dtype=np.int64)]
        if np.any(cells < 0):
            raise ValueError("a bonus was asked for a buffer row that holds no counted state")
        return count_bonus(self.counter.counts_of_cells(cells), self.config.bonus_scale)

    def _count_new_states(self) -> None:
        """Count the states of the episodes stored since the last call and record each one's cell by row."""
        if self.counted_episodes == self.buffer.episodes_added:
            return
        rows_per_slot = self.buffer.max_episode_steps + 1
        slots = np.arange(self.counted_episodes, self.buffer.episodes_added) % self.buffer.num_slots
        for slot in slots:  # an overwritten slot's old cells (a longer episode's tail included) are gone
            self.row_cells[slot * rows_per_slot : (slot + 1) * rows_per_slot] = -1
        rows = self.buffer.state_rows()
        rows = rows[np.isin(rows // rows_per_slot, slots)]
        self.row_cells[rows] = self.counter.observe(grayscale_vectors(self.buffer.stored_images()[rows]))
        self.counted_episodes = self.buffer.episodes_added

    def _run_episode(self) -> float:
        total = super()._run_episode()
        self._count_new_states()  # before the next episode's first batch
        return total

    def train(self, units: int) -> dict[str, float]:
        self.goal_reward.statistics = BonusStatistics()
        result = super().train(units)
        return {
            **result,
            **self.goal_reward.statistics.summary(),
            "hash_cells": float(self.counter.num_cells),
            "hash_visits": float(self.counter.total_visits),
        }

    def state_dict(self) -> dict[str, Any]:
        return {
            **super().state_dict(),
            "hash_counter": self.counter.state_dict(),
            "row_cells": self.row_cells.copy(),
            "counted_episodes": self.counted_episodes,
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        super().load_state_dict(state)
        self.counter.load_state_dict(state["hash_counter"])
        row_cells = np.asarray(state["row_cells"])
        if row_cells.shape != self.row_cells.shape:
            raise ValueError(f"row_cells has shape {row_cells.shape}, expected {self.row_cells.shape}")
        self.row_cells = row_cells.astype(np.int64)
        self.counted_episodes = int(state["counted_episodes"])


@dataclass
class HashExplorationStateConfig(SkewFitStateConfig):
    alpha: float = 0.0  # no density model (HER's uniform buffer goals): alpha would have no effect
    hash_bits: int = 32  # [NS] k, Tang et al.'s SimHash granularity for state-based control (module docstring)
    bonus_scale: float = 0.01  # [NS] β, Tang et al.'s bonus coefficient

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.alpha != 0.0:
            raise ValueError(
                f"#-Exploration proposes HER's uniform buffer goals and has no density model, so "
                f"alpha has no effect: it must be 0, got {self.alpha!r}"
            )
        check_hash_settings(self.hash_bits, self.bonus_scale)


class HashBonusReplayBuffer(GoalProposalReplayBuffer):
    """The state version's buffer: relabelled rewards are the task's plus a bonus looked up by each transition's
    next-state row (row t + 1 of its slot in the state arrays)."""

    bonus_of_states: Callable[[np.ndarray], np.ndarray] | None = None  # set by the method: flat state rows -> bonus

    def __init__(self, task: Any, **settings: Any) -> None:
        super().__init__(task, **settings)
        self.statistics = BonusStatistics()

    def _rewards_of(self, transition: np.ndarray, next_achieved_goal: np.ndarray, goal: np.ndarray) -> np.ndarray:
        goal_reward = np.asarray(self.task.compute_reward(next_achieved_goal, goal, {}), dtype=np.float64)
        steps = self.max_episode_steps
        next_state_rows = transition // steps * (steps + 1) + transition % steps + 1
        bonus = np.asarray(self.bonus_of_states(next_state_rows), dtype=np.float64)
        self.statistics.add(goal_reward, bonus)
        return (goal_reward + bonus).astype(np.float32)


class HashExplorationState(SkewFitState):
    """#-Exploration on the state-based Ant labyrinth (Fig 3.12); the module docstring's "State version"."""

    name = "hash-exploration-state"
    config_class = HashExplorationStateConfig
    estimates_densities = False  # HER's uniform buffer goals: no VAE, no density

    buffer: HashBonusReplayBuffer

    def __init__(self, task_id: str, config: HashExplorationStateConfig, *, seed: int, device: str = "cpu") -> None:
        super().__init__(task_id, config, seed=seed, device=device)
        self.counter = SimHashCounter(self.buffer.observation_dim, config.hash_bits, self.rng)  # A from the seed
        # The hash cell of each state row of the buffer (slot · (T + 1) + t); −1: no stored state there.
        self.row_cells = np.full(self.buffer.num_slots * (self.buffer.max_episode_steps + 1), -1, dtype=np.int64)
        # g(s) = (s − hash_centre) / hash_scale, fixed from the first stored episode (module docstring).
        self.hash_centre: np.ndarray | None = None
        self.hash_scale: np.ndarray | None = None

    def build_buffer(self) -> HashBonusReplayBuffer:
        buffer = HashBonusReplayBuffer.for_task(
            self.task, capacity=self.config.buffer_capacity, relabel=self.config.relabel
        )
        buffer.proposal = self.propose_goals
        buffer.bonus_of_states = self.bonus_of_rows
        return buffer

    def hash_inputs(self, states: np.ndarray) -> np.ndarray:
        """g(s) of states (n, obs_dim): standardised by the first episode's statistics, float64."""
        if self.hash_centre is None:
            raise ValueError("g(s) is defined once the first episode is stored (its states fix the centre and scale)")
        return (np.asarray(states, dtype=np.float64) - self.hash_centre) / self.hash_scale

    def bonus_of_rows(self, rows: np.ndarray) -> np.ndarray:
        """β / sqrt(n(φ(s))) of the stored states at flat state rows of the buffer, (n,)."""
        cells = self.row_cells[np.asarray(rows, dtype=np.int64)]
        if np.any(cells < 0):
            raise ValueError("a bonus was asked for a buffer row that holds no counted state")
        return count_bonus(self.counter.counts_of_cells(cells), self.config.bonus_scale)

    def add_episode(self, rows: dict[str, np.ndarray], actions: np.ndarray, infos: list[dict[str, Any]]) -> None:
        """Store the episode, then count its states s_0 .. s_T and record their cells by row (before any batch)."""
        slot = self.buffer.episodes_added % self.buffer.num_slots  # the slot the buffer writes next
        super().add_episode(rows, actions, infos)
        states = np.asarray(rows["observation"], dtype=np.float32).astype(np.float64)  # as the buffer stores them
        if self.hash_centre is None:
            self.hash_centre = states.mean(axis=0)
            self.hash_scale = np.maximum(states.std(axis=0), HASH_SCALE_FLOOR)
        first_row = slot * (self.buffer.max_episode_steps + 1)
        self.row_cells[first_row : first_row + self.buffer.max_episode_steps + 1] = -1  # a longer old episode's tail
        self.row_cells[first_row : first_row + len(states)] = self.counter.observe(self.hash_inputs(states))

    def train(self, units: int) -> dict[str, float]:
        self.buffer.statistics = BonusStatistics()
        result = super().train(units)
        return {
            **result,
            **self.buffer.statistics.summary(),
            "hash_cells": float(self.counter.num_cells),
            "hash_visits": float(self.counter.total_visits),
        }

    def state_dict(self) -> dict[str, Any]:
        return {
            **super().state_dict(),
            "hash_counter": self.counter.state_dict(),
            "row_cells": self.row_cells.copy(),
            "hash_centre": None if self.hash_centre is None else self.hash_centre.copy(),
            "hash_scale": None if self.hash_scale is None else self.hash_scale.copy(),
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        super().load_state_dict(state)
        self.counter.load_state_dict(state["hash_counter"])
        row_cells = np.asarray(state["row_cells"])
        if row_cells.shape != self.row_cells.shape:
            raise ValueError(f"row_cells has shape {row_cells.shape}, expected {self.row_cells.shape}")
        self.row_cells = row_cells.astype(np.int64)
        centre, scale = state["hash_centre"], state["hash_scale"]
        self.hash_centre = None if centre is None else np.asarray(centre, dtype=np.float64).copy()
        self.hash_scale = None if scale is None else np.asarray(scale, dtype=np.float64).copy()
