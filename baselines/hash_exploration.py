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

from dataclasses import dataclass
from typing import Any

import numpy as np

from ..benchmark.interfaces import MethodVariant
from .core.goal_proposers import RewardBonus
from .core.hash_count import SimHashCounter, count_bonus
from .skewfit import SkewFit, SkewFitConfig, UnskewedTraining
from .skewfit_state import SkewFitState, SkewFitStateConfig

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


def grayscale_vectors(images: np.ndarray) -> np.ndarray:
    """g(s): uint8 images (n, H, W, 3) as their flattened luma in [0, 1], (n, H·W) float64."""
    images = np.asarray(images)
    return (images.astype(np.float64) @ _LUMA_WEIGHTS / 255.0).reshape(len(images), -1)


class HashCountBonus(RewardBonus):
    """β / sqrt(n(φ(s′))) of SimHash cells of the stored images' grayscale (module docstring), each stored state
    counted once after its episode, its cell kept by row of ``buffer.stored_images``."""

    def __init__(self, method: Any) -> None:
        super().__init__(method)
        buffer = method.buffer
        height, width, _ = buffer.image_shape
        self.counter = SimHashCounter(height * width, method.config.hash_bits, method.rng)  # A from the seed
        # The hash cell of each row of buffer.stored_images; −1: no stored state there.
        self.row_cells = np.full(buffer.num_slots * (buffer.max_episode_steps + 1), -1, dtype=np.int64)
        self.counted_episodes = 0  # buffer episodes whose states have been counted

    def of_rows(self, rows: np.ndarray) -> np.ndarray:
        cells = self.row_cells[np.asarray(rows, dtype=np.int64)]
        if np.any(cells < 0):
            raise ValueError("a bonus was asked for a buffer row that holds no counted state")
        return count_bonus(self.counter.counts_of_cells(cells), self.method.config.bonus_scale)

    def after_episode(self) -> None:
        """Count the states of the episodes stored since the last call (before the next episode's first batch)."""
        buffer = self.method.buffer
        if self.counted_episodes == buffer.episodes_added:
            return
        rows_per_slot = buffer.max_episode_steps + 1
        slots = np.arange(self.counted_episodes, buffer.episodes_added) % buffer.num_slots
        for slot in slots:  # an overwritten slot's old cells (a longer episode's tail included) are gone
            self.row_cells[slot * rows_per_slot : (slot + 1) * rows_per_slot] = -1
        rows = buffer.state_rows()
        rows = rows[np.isin(rows // rows_per_slot, slots)]
        self.row_cells[rows] = self.counter.observe(grayscale_vectors(buffer.stored_images()[rows]))
        self.counted_episodes = buffer.episodes_added

    def diagnostics(self) -> dict[str, float]:
        return {
            **super().diagnostics(),
            "hash_cells": float(self.counter.num_cells),
            "hash_visits": float(self.counter.total_visits),
        }

    def state_dict(self) -> dict[str, Any]:
        return {
            "hash_counter": self.counter.state_dict(),
            "row_cells": self.row_cells.copy(),
            "counted_episodes": self.counted_episodes,
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.counter.load_state_dict(state["hash_counter"])
        row_cells = np.asarray(state["row_cells"])
        if row_cells.shape != self.row_cells.shape:
            raise ValueError(f"row_cells has shape {row_cells.shape}, expected {self.row_cells.shape}")
        self.row_cells = row_cells.astype(np.int64)
        self.counted_episodes = int(state["counted_episodes"])


# Skew-Fit's loop with RIG's prior goals and the SimHash count bonus; uniform VAE batches, no density estimated.
HashExploration = SkewFit.variant(
    "hash-exploration",
    HashExplorationConfig,
    __name__,
    parts={"reward_bonus": HashCountBonus, "vae_training": UnskewedTraining},
)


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


class HashStateBonus(RewardBonus):
    """β / sqrt(n(φ(s′))) of SimHash cells of the standardised state (module docstring's "State version"), each
    stored state counted once after its episode, its cell kept by flat state row of the buffer."""

    def __init__(self, method: Any) -> None:
        super().__init__(method)
        buffer = method.buffer
        self.counter = SimHashCounter(buffer.observation_dim, method.config.hash_bits, method.rng)  # A from the seed
        # The hash cell of each state row of the buffer (slot · (T + 1) + t); −1: no stored state there.
        self.row_cells = np.full(buffer.num_slots * (buffer.max_episode_steps + 1), -1, dtype=np.int64)
        # g(s) = (s − hash_centre) / hash_scale, fixed from the first stored episode (module docstring).
        self.hash_centre: np.ndarray | None = None
        self.hash_scale: np.ndarray | None = None

    def hash_inputs(self, states: np.ndarray) -> np.ndarray:
        """g(s) of states (n, obs_dim): standardised by the first episode's statistics, float64."""
        if self.hash_centre is None or self.hash_scale is None:  # fixed together, from the first episode
            raise ValueError("g(s) is defined once the first episode is stored (its states fix the centre and scale)")
        return (np.asarray(states, dtype=np.float64) - self.hash_centre) / self.hash_scale

    def of_rows(self, rows: np.ndarray) -> np.ndarray:
        cells = self.row_cells[np.asarray(rows, dtype=np.int64)]
        if np.any(cells < 0):
            raise ValueError("a bonus was asked for a buffer row that holds no counted state")
        return count_bonus(self.counter.counts_of_cells(cells), self.method.config.bonus_scale)

    def episode_stored(self) -> None:
        """Count the stored episode's states s_0 .. s_T and record their cells by row (before any batch)."""
        buffer = self.method.buffer
        rows, states = buffer.latest_episode_states()
        states = states.astype(np.float64)
        if self.hash_centre is None:
            self.hash_centre = states.mean(axis=0)
            self.hash_scale = np.maximum(states.std(axis=0), HASH_SCALE_FLOOR)
        first_row = rows[0]
        self.row_cells[first_row : first_row + buffer.max_episode_steps + 1] = -1  # a longer old episode's tail
        self.row_cells[rows] = self.counter.observe(self.hash_inputs(states))

    def diagnostics(self) -> dict[str, float]:
        return {
            **super().diagnostics(),
            "hash_cells": float(self.counter.num_cells),
            "hash_visits": float(self.counter.total_visits),
        }

    def state_dict(self) -> dict[str, Any]:
        return {
            "hash_counter": self.counter.state_dict(),
            "row_cells": self.row_cells.copy(),
            "hash_centre": None if self.hash_centre is None else self.hash_centre.copy(),
            "hash_scale": None if self.hash_scale is None else self.hash_scale.copy(),
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.counter.load_state_dict(state["hash_counter"])
        row_cells = np.asarray(state["row_cells"])
        if row_cells.shape != self.row_cells.shape:
            raise ValueError(f"row_cells has shape {row_cells.shape}, expected {self.row_cells.shape}")
        self.row_cells = row_cells.astype(np.int64)
        centre, scale = state["hash_centre"], state["hash_scale"]
        self.hash_centre = None if centre is None else np.asarray(centre, dtype=np.float64).copy()
        self.hash_scale = None if scale is None else np.asarray(scale, dtype=np.float64).copy()


# #-Exploration on the state-based Ant labyrinth (Fig 3.12), HER's uniform buffer goals, no VAE, no density; the
# module docstring's "State version".
HashExplorationState = MethodVariant(
    SkewFitState,
    "hash-exploration-state",
    HashExplorationStateConfig,
    __name__,
    parts={"reward_bonus": HashStateBonus, "estimates_densities": False},
)
