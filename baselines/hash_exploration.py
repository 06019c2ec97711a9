"""#-Exploration (Tang et al. 2017) with a RIG-trained policy: the "#-Exploration" baseline of thesis Fig 3.14
(registry "hash-exploration") and its state version for Fig 3.12 (``HashExplorationState``,
"hash-exploration-state"); both count with ``core/hash_count.py``. A count-based novelty bonus is added to the
relabelled reward:

    image:  r(s′, z_g) = −‖e(s′) − z_g‖ + β / sqrt(n(φ(s′))),     φ(s) = sgn(A g(s)) ∈ {−1, 1}^k
    state:  r(s′, g)   = −‖xy(s′) − g‖  + β / sqrt(n(φ(s′))),     φ(s) = sgn(A (s − c) / σ)

with A a fixed k × D Gaussian matrix drawn from the method's seed and n the number of visits to the cell φ(s′).
Every visited state s_0 .. s_T of an episode is counted once when the episode is stored and its cell kept by buffer
row (``row_cells``), so a batch's bonus is a lookup of its next states' rows, never a re-hash; counts outlive the
buffer's memory. The bonus is added before SAC's reward scaling.

Image version: built on ``SkewFit`` with no density estimated and ``goal_source = "prior"``, so the policy, VAE and
schedule are Skew-Fit's (SAC, online VAE on uniform buffer samples, no pretraining) and the goals RIG's; against
Skew-Fit only the exploration mechanism differs. g(s) is the stored image's grayscale (ITU-R 601 luma) in [0, 1].
State version: ``SkewFitState``'s loop (``baselines/skewfit_state.py``) with HER's goals (uniform stored achieved
goals, no VAE); g(s) is the 29-D observation standardised by the mean c and standard deviation σ (floored at
``HASH_SCALE_FLOOR``) of the first stored episode's states, frozen after it (``HashBonusReplayBuffer``).

Diagnostics per ``train`` call: ``goal_reward_mean``, ``bonus_mean``, ``bonus_to_goal_reward_ratio`` (mean |bonus|
/ mean |goal reward|: C-3.12c's "the bonus dominates"), ``bonus_to_goal_reward_std_ratio``, ``hash_cells`` and
``hash_visits``. k, β and what is hashed are listed in fig-3.14's and fig-3.12's choice tables.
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
