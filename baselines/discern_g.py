"""DISCERN-g: DISCERN's non-parametric goal proposal with a RIG-trained policy (thesis §3.2.4, Figs 3.12 and 3.14;
Warde-Farley et al. 2018, "Unsupervised Control Through Non-Parametric Discriminative Rewards").

DISCERN proposes goals from a fixed-size buffer of past observations instead of a learned goal model; the thesis's
"DISCERN-g" keeps that proposal and nothing else of DISCERN (its learned reward is the "DISCERN" baseline). The
policy, reward and VAE are RIG's as run inside Skew-Fit (``baselines/skewfit.py``: SAC, no pretraining, VAE trained
by maximum likelihood on uniform buffer samples; no density is estimated).

The goal buffer (``GoalBuffer``, shared by both versions) holds ``goal_buffer_size`` entries. After each episode
every stored state is a candidate and enters with probability ``goal_submit_probability``: appended while there is
room, then replacing an entry drawn uniformly, so the buffer holds a spread of old and recent observations. Goals
(exploration, and the relabelling's "env" goals) are entries drawn uniformly; before the first episode, the prior's.
In the image version the entries are images, proposed as their current VAE latents (re-encoded after every VAE
round, so goals never go stale).

``DISCERNGoalsState`` (registry "discern-g-state", Fig 3.12's Ant labyrinth) is the same buffer on
``SkewFitState`` (``baselines/skewfit_state.py``) with no VAE: the entries are achieved XY goals, an episode's
candidates its T + 1 achieved goals, and until the first entry goals are uniform stored achieved goals (HER's;
the first episode's goal is its start XY).
The sizes and probabilities are listed in fig-3.14's and fig-3.12's choice tables.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ..benchmark.interfaces import MethodVariant
from .core.goal_proposers import GoalProposer
from .skewfit import SkewFit, SkewFitConfig, UnskewedTraining
from .skewfit_state import SkewFitState, SkewFitStateConfig


def check_goal_buffer_settings(size: Any, submit_probability: Any) -> None:
    """ValueError unless ``size`` is a positive integer and ``submit_probability`` is in (0, 1]."""
    if isinstance(size, bool) or not isinstance(size, int) or size < 1:
        raise ValueError(f"goal_buffer_size must be a positive integer, got {size!r}")
    if not 0.0 < submit_probability <= 1.0:
        raise ValueError(f"goal_submit_probability must be in (0, 1], got {submit_probability!r}")


class GoalBuffer:
    """DISCERN's non-parametric goal buffer: named arrays of equal length (e.g. images and their latents) holding at
    most ``size`` entries, filled by ``submit`` (module docstring)."""

    def __init__(self, size: int, submit_probability: float, entries: dict[str, np.ndarray]) -> None:
        check_goal_buffer_settings(size, submit_probability)
        self.size, self.submit_probability = size, submit_probability
        self.entries = {name: np.asarray(array)[:0].copy() for name, array in entries.items()}  # empty, typed

    def __len__(self) -> int:
        return len(next(iter(self.entries.values())))

    def submit(self, rng: np.random.Generator, **candidates: np.ndarray) -> None:
        """Offer candidates (one array per entry name, rows aligned): each enters with ``submit_probability``,
        appended while there is room, else over an entry drawn uniformly."""
        if set(candidates) != set(self.entries):
            raise ValueError(
                f"candidates must have exactly the entries {sorted(self.entries)}, got {sorted(candidates)}"
            )
        count = len(next(iter(candidates.values())))
        admitted = rng.random(count) < self.submit_probability
        room = self.size - len(self)
        chosen = {name: np.asarray(values)[admitted] for name, values in candidates.items()}
        for name, values in chosen.items():
            self.entries[name] = np.concatenate([self.entries[name], values[:room].astype(self.entries[name].dtype)])
        overflow = int(admitted.sum()) - room
        if overflow > 0:
            replaced = rng.integers(self.size, size=overflow)
            for name, values in chosen.items():
                self.entries[name][replaced] = values[room:]

    def sample(self, name: str, n: int, rng: np.random.Generator) -> np.ndarray:
        """``n`` entries of array ``name`` drawn uniformly with replacement."""
        return self.entries[name][rng.integers(len(self), size=n)]

    def state_dict(self) -> dict[str, np.ndarray]:
        return {name: array.copy() for name, array in self.entries.items()}

    def load_state_dict(self, state: dict[str, np.ndarray]) -> None:
        if set(state) != set(self.entries):
            raise ValueError(f"goal-buffer state must have the entries {sorted(self.entries)}, got {sorted(state)}")
        lengths = {len(np.asarray(array)) for array in state.values()}
        if len(lengths) != 1 or lengths.pop() > self.size:
            raise ValueError(f"goal-buffer state must hold at most {self.size} entries of equal length in each array")
        self.entries = {name: np.asarray(state[name], dtype=array.dtype).copy() for name, array in self.entries.items()}


@dataclass
class DISCERNGoalsConfig(SkewFitConfig):
    alpha: float = 0.0  # no skew: the VAE is RIG's, trained on uniform buffer samples
    goal_buffer_size: int = 1_024  # [NS] entries of the non-parametric goal buffer
    goal_submit_probability: float = 0.1  # [NS] chance that a stored state becomes a candidate goal

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.alpha != 0.0:
            raise ValueError(f"DISCERN-g trains its VAE without skewing: alpha must be 0, got {self.alpha!r}")
        check_goal_buffer_settings(self.goal_buffer_size, self.goal_submit_probability)


class GoalBufferGoals(GoalProposer):
    """DISCERN's proposal on images: entries of the goal buffer drawn uniformly, kept as images and proposed as
    their current VAE latents (re-encoded after every VAE round)."""

    def __init__(self, method: Any) -> None:
        super().__init__(method)
        config = method.config
        image_shape = method.env.observation_space["observation"].shape
        self.goal_buffer = GoalBuffer(
            config.goal_buffer_size,
            config.goal_submit_probability,
            {
                "images": np.zeros((0, *image_shape), dtype=np.uint8),
                "latents": np.zeros((0, config.latent_dim), dtype=np.float32),
            },
        )

    @property
    def goal_images(self) -> np.ndarray:
        return self.goal_buffer.entries["images"]

    @property
    def goal_latents(self) -> np.ndarray:
        return self.goal_buffer.entries["latents"]

    def propose(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """Latents of goal-buffer entries drawn uniformly (the newest episode's candidates are always in by now)."""
        if not len(self.goal_buffer):  # no candidate submitted yet: the stored states, uniformly
            buffer = self.method.buffer
            rows = buffer.state_rows()
            return buffer.latents_at(rows[rng.integers(len(rows), size=n)]).astype(np.float32)
        return self.goal_buffer.sample("latents", n, rng)

    def after_episode(self) -> None:
        """Offer every state of the episode just stored to the goal buffer (module docstring)."""
        method = self.method
        rows = method.latest_episode_rows()
        self.goal_buffer.submit(
            method.rng,
            images=method.buffer.stored_images()[rows],
            latents=method.buffer.latents_at(rows).astype(np.float32),
        )

    def after_vae_round(self) -> None:
        if len(self.goal_buffer):  # the entries' latents under the new encoder
            self.goal_buffer.entries["latents"] = self.method.encode(self.goal_images)[0].astype(np.float32)

    def state_dict(self) -> dict[str, Any]:
        return self.goal_buffer.state_dict()

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.goal_buffer.load_state_dict(state)


# Skew-Fit's loop with DISCERN's goal buffer as the goal proposer, no density estimated.
DISCERNGoals = SkewFit.variant(
    "discern-g",
    DISCERNGoalsConfig,
    __name__,
    parts={"goal_proposer": GoalBufferGoals, "vae_training": UnskewedTraining},
)


@dataclass
class DISCERNGoalsStateConfig(SkewFitStateConfig):
    alpha: float = 0.0  # no density model: alpha would have no effect
    goal_buffer_size: int = 1_024  # [NS] entries of the non-parametric goal buffer (as the image version)
    goal_submit_probability: float = 0.1  # [NS] chance that an achieved goal becomes a candidate goal

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.alpha != 0.0:
            raise ValueError(
                f"DISCERN-g has no density model, so alpha has no effect: it must be 0, got {self.alpha!r}"
            )
        check_goal_buffer_settings(self.goal_buffer_size, self.goal_submit_probability)


class GoalBufferStateGoals(GoalProposer):
    """DISCERN's proposal on states: achieved goals kept in the goal buffer, drawn uniformly; stored achieved goals,
    uniformly, until one is admitted."""

    def __init__(self, method: Any) -> None:
        super().__init__(method)
        config = method.config
        self.goal_buffer = GoalBuffer(
            config.goal_buffer_size,
            config.goal_submit_probability,
            {"goals": np.zeros((0, len(method.goal_low)), dtype=np.float32)},
        )

    def propose(self, n: int, rng: np.random.Generator) -> np.ndarray:
        if not len(self.goal_buffer):
            return self.method.buffer.sample_achieved_goals(n, rng)
        return self.goal_buffer.sample("goals", n, rng)

    def after_episode(self, achieved_goals: np.ndarray) -> None:
        """The episode's achieved goals s_0 .. s_T are the goal buffer's candidates."""
        self.goal_buffer.submit(self.method.rng, goals=np.asarray(achieved_goals, dtype=np.float32))

    def state_dict(self) -> dict[str, Any]:
        return self.goal_buffer.state_dict()

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.goal_buffer.load_state_dict(state)


# DISCERN-g on the state-based Ant labyrinth (Fig 3.12); the module docstring's "State version".
DISCERNGoalsState = MethodVariant(
    SkewFitState,
    "discern-g-state",
    DISCERNGoalsStateConfig,
    __name__,
    parts={"goal_proposer": GoalBufferStateGoals, "estimates_densities": False},
)
