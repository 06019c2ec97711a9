"""The goal-relabelling episode replay buffer shared by every off-policy goalbench method.

Storage. The buffer keeps whole episodes in preallocated float32 arrays, one fixed-length *slot* per
episode: ``capacity // max_episode_steps`` slots of ``max_episode_steps`` transitions each, plus every
episode's actual length. A slot holds T + 1 rows of ``observation`` and ``achieved_goal`` (the states
s_0 .. s_T), so the next state of transition t is row t + 1 and nothing is stored twice, and T rows of
``desired_goal`` and ``action`` (the goal and action of each transition). When every slot is used the next
episode overwrites the oldest one (FIFO). Episodes shorter than ``max_episode_steps`` leave the rest of
their slot unused, so ``capacity`` is an upper bound on the stored transitions.

Infos are not stored: as in Gymnasium-Robotics' ``GoalEnv`` contract, the reward must be a function of the
achieved and desired goals alone, and it is recomputed with ``compute_reward(next_achieved_goal, goal, {})``
(goalbench tasks ignore ``info``).

Memory, with T = ``max_episode_steps`` and dims in floats, is per stored transition::

    bytes = 4·(T + 1)/T·(obs_dim + goal_dim) + 4·(goal_dim + action_dim) + 8/T

(float32 rows, plus one int64 length per slot). For FetchPush (obs 25, goal 3, action 4, T = 50) that is
114.24 + 28 + 0.16 = 142.4 bytes, so 10⁶ transitions take 142 MB.

Sampling. Transitions are drawn uniformly over all stored transitions. Each row's goal source is an
independent categorical draw with the ``RelabelConfig`` fractions as probabilities (unbiased for any
fraction and batch size, unlike rounded per-batch counts; the counts vary binomially from batch to batch).
Everything is vectorised index arithmetic on flat row indices; rewards come from one call of the task's
batched ``compute_reward``. The sources (HER's strategies, Andrychowicz et al. 2017; RIG's prior, thesis §3.1):

* ``future``: the achieved goal of a uniform later state s_t' of the same episode, t' ∈ {t+1, .., T}. The
  next state s_{t+1} counts, as in the HER paper (states "observed after" the transition) and rlkit's
  relabelling buffer;
* ``final``: the episode's last achieved goal (row T);
* ``episode``: a uniform state of the same episode, rows 0 .. T;
* ``buffer``: the next achieved goal of a uniformly drawn stored transition (any episode, this one included);
* ``env``: fresh goals from the task's ``sample_goals(n, rng)``;
* ``sampler``: goals from a callable ``(n, rng) -> goals`` passed to :meth:`EpisodeReplayBuffer.sample`
  (a VAE prior, Skew-Fit's skewed buffer distribution...);
* the remaining fraction keeps the goal the episode was collected with.

All randomness comes from the generator passed to ``sample``, so a method that owns it (and checkpoints it
together with :meth:`EpisodeReplayBuffer.state_dict`) resumes bit-identically.
"""

from __future__ import annotations

import dataclasses
import numbers
from collections.abc import Callable
from dataclasses import dataclass
from enum import IntEnum
from typing import Any, Protocol, Self

import numpy as np
import torch
from numpy.typing import ArrayLike

from ...benchmark.interfaces import replace_whole

GoalSource = Callable[[int, np.random.Generator], np.ndarray]

_OBSERVATION_KEYS = ("observation", "achieved_goal", "desired_goal")
_FRACTION_TOLERANCE = 1e-9  # fractions such as 0.2 + 0.2 + 0.2 + 0.4 sum to 1 only up to rounding


class RelabelTask(Protocol):
    """What the buffer needs from a task: goalbench's ``GoalTask`` (and any Gymnasium-Robotics GoalEnv with
    a ``sample_goals``) provides it."""

    def compute_reward(self, achieved_goal: np.ndarray, desired_goal: np.ndarray, info: Any) -> np.ndarray: ...

    def compute_terminated(self, achieved_goal: np.ndarray, desired_goal: np.ndarray, info: Any) -> np.ndarray: ...

    def sample_goals(self, n: int, rng: np.random.Generator) -> np.ndarray: ...


class Strategy(IntEnum):
    """Where a sampled row's goal came from (``Batch.strategy`` holds these codes)."""

    ORIGINAL = 0
    FUTURE = 1
    FINAL = 2
    EPISODE = 3
    BUFFER = 4
    ENV = 5
    SAMPLER = 6


@replace_whole  # a mixture: `relabel = { env = 1.0 }` means env goals only, `{}` no relabelling
@dataclass(frozen=True)
class RelabelConfig:
    """Fraction of sampled transitions whose goal each source replaces; the rest keep their original goal.

    Defaults are no relabelling: every method sets its own mixture (the thesis's appendix for each method
    gives its fractions).
    """

    future: float = 0.0
    final: float = 0.0
    episode: float = 0.0
    buffer: float = 0.0
    env: float = 0.0
    sampler: float = 0.0

    def __post_init__(self) -> None:
        fractions = self.fractions()
        bad = {
            name: value
            for name, value in fractions.items()
            if isinstance(value, bool) or not isinstance(value, numbers.Real) or not 0.0 <= value <= 1.0
        }
        if bad:
            raise ValueError(f"relabelling fractions must be numbers in [0, 1], got {bad}")
        total = sum(fractions.values())
        if total > 1.0 + _FRACTION_TOLERANCE:
            raise ValueError(
                f"relabelling fractions must sum to at most 1 (the rest keep the original goal), "
                f"got {fractions} summing to {total}"
            )

    @classmethod
    def her(cls, k: int) -> RelabelConfig:
        """HER's ``future`` strategy with k relabelled goals per original one: future fraction k / (k + 1)."""
        if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or k < 0:
            raise ValueError(f"HER's k must be a non-negative integer (the paper uses 4), got {k!r}")
        return cls(future=k / (k + 1))

    def fractions(self) -> dict[str, float]:
        """The relabelling fractions by source name (the original goal's share not included)."""
        return {field.name: getattr(self, field.name) for field in dataclasses.fields(self)}

    def probabilities(self) -> np.ndarray:
        """Probabilities of the ``Strategy`` codes in order, ``ORIGINAL`` first."""
        relabelled = np.array([getattr(self, strategy.name.lower()) for strategy in list(Strategy)[1:]])
        original = max(0.0, 1.0 - relabelled.sum())
        probabilities = np.concatenate([[original], relabelled])
        return probabilities / probabilities.sum()


@dataclass(frozen=True)
class Batch:
    """A relabelled batch of transitions; ``desired_goal`` is the (possibly relabelled) goal of both the
    observation and the next observation, and ``reward`` is recomputed for it."""

    observation: np.ndarray  # (B, obs_dim) float32
    achieved_goal: np.ndarray  # (B, goal_dim) float32
    desired_goal: np.ndarray  # (B, goal_dim) float32
    action: np.ndarray  # (B, action_dim) float32
    reward: np.ndarray  # (B,) float32
    next_observation: np.ndarray  # (B, obs_dim) float32
    next_achieved_goal: np.ndarray  # (B, goal_dim) float32
    terminal: np.ndarray  # (B,) float32, 1.0 where compute_terminated says the episode ends
    strategy: np.ndarray  # (B,) int64 Strategy codes

    def to_torch(self, device: torch.device | str = "cpu") -> TensorBatch:
        """The same batch as torch tensors on ``device``."""
        return TensorBatch(
            **{
                field.name: torch.as_tensor(getattr(self, field.name), device=device)
                for field in dataclasses.fields(self)
            }
        )


@dataclass(frozen=True)
class TensorBatch:
    """:class:`Batch` as torch tensors (same fields, dtypes and shapes)."""

    observation: torch.Tensor
    achieved_goal: torch.Tensor
    desired_goal: torch.Tensor
    action: torch.Tensor
    reward: torch.Tensor
    next_observation: torch.Tensor
    next_achieved_goal: torch.Tensor
    terminal: torch.Tensor
    strategy: torch.Tensor


class EpisodeReplayBuffer:
    """Whole episodes in fixed-length slots, FIFO, sampled uniformly over transitions with goal relabelling."""

    def __init__(
        self,
        task: RelabelTask | None,
        *,
        capacity: int,
        max_episode_steps: int,
        observation_dim: int,
        goal_dim: int,
        action_dim: int,
        relabel: RelabelConfig,
    ) -> None:
        for name, value in (
            ("max_episode_steps", max_episode_steps),
            ("observation_dim", observation_dim),
            ("goal_dim", goal_dim),
            ("action_dim", action_dim),
        ):
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
                raise ValueError(f"{name} must be a positive integer, got {value!r}")
        if isinstance(capacity, bool) or not isinstance(capacity, (int, np.integer)) or capacity < max_episode_steps:
            raise ValueError(
                f"capacity (in transitions) must be an integer of at least max_episode_steps = "
                f"{max_episode_steps}, so that one episode fits; got {capacity!r}"
            )
        if not isinstance(relabel, RelabelConfig):
            raise TypeError(f"relabel must be a RelabelConfig, got {type(relabel).__name__}")
        self._task = task
        self.relabel = relabel
        self.max_episode_steps = int(max_episode_steps)
        self.observation_dim, self.goal_dim, self.action_dim = int(observation_dim), int(goal_dim), int(action_dim)
        self.num_slots = int(capacity) // self.max_episode_steps
        # Inverse CDF of the strategy codes: one uniform per row picks its code. A zero fraction has an empty
        # interval; clipping to the last positive code keeps rounding in the cumulative sum from ever picking
        # a zero-fraction code after it.
        probabilities = relabel.probabilities()
        self._strategy_cdf = np.cumsum(probabilities)
        self._last_strategy = int(np.flatnonzero(probabilities)[-1])

        slots, rows = self.num_slots, self.max_episode_steps
        self._observations = np.zeros((slots, rows + 1, self.observation_dim), dtype=np.float32)
        self._achieved_goals = np.zeros((slots, rows + 1, self.goal_dim), dtype=np.float32)
        self._desired_goals = np.zeros((slots, rows, self.goal_dim), dtype=np.float32)
        self._actions = np.zeros((slots, rows, self.action_dim), dtype=np.float32)
        self._lengths = np.zeros(slots, dtype=np.int64)
        # Flat (row, dim) views for sampling: ``take`` of flat row indices is several times faster than
        # fancy indexing with (slot, step) pairs.
        self._observation_rows = self._observations.reshape(-1, self.observation_dim)
        self._achieved_goal_rows = self._achieved_goals.reshape(-1, self.goal_dim)
        self._desired_goal_rows = self._desired_goals.reshape(-1, self.goal_dim)
        self._action_rows = self._actions.reshape(-1, self.action_dim)
        # Cumulative lengths over slots: a uniform transition index maps to its slot by binary search.
        self._cumulative = np.zeros(slots, dtype=np.int64)
        self._next_slot = 0
        self._episodes_added = 0

    @classmethod
    def for_task(cls, task: Any, *, capacity: int, relabel: RelabelConfig, **extra: Any) -> Self:
        """A buffer sized from a GoalTask's spaces and horizon (pass ``env.unwrapped``); ``extra`` goes to a
        subclass's constructor."""
        spaces = task.observation_space.spaces
        return cls(
            task,
            capacity=capacity,
            max_episode_steps=task.max_episode_steps,
            observation_dim=int(np.prod(spaces["observation"].shape)),
            goal_dim=int(np.prod(spaces["desired_goal"].shape)),
            action_dim=int(np.prod(task.action_space.shape)),
            relabel=relabel,
            **extra,
        )

    # --- size ------------------------------------------------------------------------------------------------

    def __len__(self) -> int:
        """Stored transitions."""
        return int(self._cumulative[-1])

    @property
    def task(self) -> RelabelTask:
        """What recomputes rewards, terminals and goals for relabelled rows. A method whose task needs the buffer
        itself (HER on pixels' stored images, RIG's latents) builds the buffer with None and sets it before use."""
        if self._task is None:
            raise RuntimeError("the replay buffer's relabelling task is not set yet (set buffer.task)")
        return self._task

    @task.setter
    def task(self, task: RelabelTask) -> None:
        self._task = task

    @property
    def num_episodes(self) -> int:
        """Stored episodes."""
        return min(self._episodes_added, self.num_slots)

    @property
    def episodes_added(self) -> int:
        """Episodes added since construction, overwritten ones included."""
        return self._episodes_added

    @property
    def nbytes(self) -> int:
        """Bytes held by the stored data (preallocated: independent of how full the buffer is)."""
        return sum(
            array.nbytes
            for array in (self._observations, self._achieved_goals, self._desired_goals, self._actions, self._lengths)
        )

    # --- writing ---------------------------------------------------------------------------------------------

    def add_episode(self, observations: dict[str, np.ndarray], actions: np.ndarray) -> None:
        """Store one episode: ``observations`` maps the GoalTask keys to (T + 1, dim) arrays of s_0 .. s_T,
        ``actions`` is (T, action_dim), 1 <= T <= max_episode_steps."""
        if not isinstance(observations, dict) or set(observations) != set(_OBSERVATION_KEYS):
            keys = sorted(observations) if isinstance(observations, dict) else type(observations).__name__
            raise ValueError(f"observations must be a dict with exactly the keys {list(_OBSERVATION_KEYS)}, got {keys}")
        actions = np.asarray(actions, dtype=np.float32)
        if actions.ndim != 2 or actions.shape[1] != self.action_dim or not 1 <= len(actions) <= self.max_episode_steps:
            raise ValueError(
                f"actions must have shape (T, {self.action_dim}) with 1 <= T <= "
                f"{self.max_episode_steps}, got {actions.shape}"
            )
        steps = len(actions)
        dims = {"observation": self.observation_dim, "achieved_goal": self.goal_dim, "desired_goal": self.goal_dim}
        arrays = {key: np.asarray(observations[key], dtype=np.float32) for key in _OBSERVATION_KEYS}
        for key, array in arrays.items():
            if array.shape != (steps + 1, dims[key]):
                raise ValueError(
                    f"observations[{key!r}] must have shape (T + 1, {dims[key]}) = "
                    f"({steps + 1}, {dims[key]}) for {steps} actions, got {array.shape}"
                )
        for key, array in (*arrays.items(), ("actions", actions)):
            if not np.all(np.isfinite(array)):
                raise ValueError(f"{key} contains non-finite values")

        slot = self._next_slot
        # Rows past the episode's end are zeroed, so the arrays are a function of the stored episodes alone.
        self._observations[slot] = 0.0
        self._achieved_goals[slot] = 0.0
        self._desired_goals[slot] = 0.0
        self._actions[slot] = 0.0
        self._observations[slot, : steps + 1] = arrays["observation"]
        self._achieved_goals[slot, : steps + 1] = arrays["achieved_goal"]
        self._desired_goals[slot, :steps] = arrays["desired_goal"][:steps]  # the goal each action was taken for
        self._actions[slot, :steps] = actions
        self._lengths[slot] = steps
        np.cumsum(self._lengths, out=self._cumulative)
        self._next_slot = (slot + 1) % self.num_slots
        self._episodes_added += 1

    # --- sampling --------------------------------------------------------------------------------------------

    def sample(
        self,
        batch_size: int,
        rng: np.random.Generator,
        goal_sampler: GoalSource | None = None,
        *,
        latest_episode: bool = False,
    ) -> Batch:
        """``batch_size`` uniform transitions, goals relabelled by ``self.relabel``, rewards recomputed.

        ``goal_sampler`` is the ``sampler`` source, required when its fraction is positive. ``latest_episode`` draws
        the transitions from the episode added last only (uniform over its steps; goals relabelled all the same):
        what OpenAI baselines HER updates its input normalisers with after storing an episode.
        """
        if isinstance(batch_size, bool) or not isinstance(batch_size, (int, np.integer)) or batch_size < 1:
            raise ValueError(f"batch_size must be a positive integer, got {batch_size!r}")
        if len(self) == 0:
            raise ValueError("cannot sample from an empty replay buffer: add an episode first")
        if self.relabel.sampler > 0 and goal_sampler is None:
            raise ValueError(f"relabel.sampler = {self.relabel.sampler} > 0 needs a goal_sampler (n, rng) -> goals")

        uniform = rng.random(batch_size)
        strategy = np.minimum(np.searchsorted(self._strategy_cdf, uniform, side="right"), self._last_strategy)
        if latest_episode:
            slot = np.full(batch_size, (self._next_slot - 1) % self.num_slots)
            step = rng.integers(self._lengths[slot[0]], size=batch_size)
        else:
            slot, step = self._sample_transitions(batch_size, rng)
        length = self._lengths[slot]
        first_state = slot * (self.max_episode_steps + 1)  # flat row of s_0 in the state arrays
        state = first_state + step  # flat row of s_t
        transition = slot * self.max_episode_steps + step  # flat row of (g, a)_t
        goal = self._desired_goal_rows.take(transition, axis=0)  # a copy, overwritten row-wise below

        rows = np.flatnonzero(strategy == Strategy.FUTURE)
        if len(rows):
            later = rng.integers(step[rows] + 1, length[rows] + 1)  # t' in {t+1, .., T}
            goal[rows] = self._achieved_goal_rows.take(first_state[rows] + later, axis=0)
        rows = np.flatnonzero(strategy == Strategy.FINAL)
        if len(rows):
            goal[rows] = self._achieved_goal_rows.take(first_state[rows] + length[rows], axis=0)
        rows = np.flatnonzero(strategy == Strategy.EPISODE)
        if len(rows):
            anywhere = rng.integers(length[rows] + 1)  # t' in {0, .., T}
            goal[rows] = self._achieved_goal_rows.take(first_state[rows] + anywhere, axis=0)
        rows = np.flatnonzero(strategy == Strategy.BUFFER)
        if len(rows):
            goal[rows] = self.sample_achieved_goals(len(rows), rng)
        rows = np.flatnonzero(strategy == Strategy.ENV)
        if len(rows):
            goal[rows] = self._checked_goals(self.task.sample_goals(len(rows), rng), len(rows), "task.sample_goals")
        rows = np.flatnonzero(strategy == Strategy.SAMPLER)
        if len(rows):
            assert goal_sampler is not None  # checked above: a positive sampler fraction needs one
            goal[rows] = self._checked_goals(goal_sampler(len(rows), rng), len(rows), "goal_sampler")

        next_achieved_goal = self._achieved_goal_rows.take(state + 1, axis=0)
        reward = self._rewards_of(transition, next_achieved_goal, goal)
        terminal = np.asarray(self.task.compute_terminated(next_achieved_goal, goal, {}), dtype=np.float32)
        if reward.shape != (batch_size,) or terminal.shape != (batch_size,):
            raise ValueError(
                f"the task's compute_reward/compute_terminated must return one value per row, shape "
                f"({batch_size},); got {reward.shape} and {terminal.shape}"
            )
        return Batch(
            observation=self._observation_rows.take(state, axis=0),
            achieved_goal=self._achieved_goal_rows.take(state, axis=0),
            desired_goal=goal,
            action=self._action_rows.take(transition, axis=0),
            reward=reward,
            next_observation=self._observation_rows.take(state + 1, axis=0),
            next_achieved_goal=next_achieved_goal,
            terminal=terminal,
            strategy=strategy.astype(np.int64),
        )

    def _rewards_of(self, transition: np.ndarray, next_achieved_goal: np.ndarray, goal: np.ndarray) -> np.ndarray:
        """Rewards of the sampled rows (flat transition indices), recomputed for their possibly relabelled goals."""
        return np.asarray(self.task.compute_reward(next_achieved_goal, goal, {}), dtype=np.float32)

    def transitions(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Every stored transition as (observations, actions, next observations), (n, ·) float32 copies, slot by slot
        (PETS trains on all of them, ``pets.py``)."""
        filled = self.num_episodes
        stored = np.arange(self.max_episode_steps) < self._lengths[:filled, None]
        observations = self._observations[:filled]
        return observations[:, :-1][stored], self._actions[:filled][stored], observations[:, 1:][stored]

    def sample_achieved_goals(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """Next achieved goals of ``n`` uniformly drawn stored transitions, (n, goal_dim) float32."""
        slot, step = self._sample_transitions(n, rng)
        return self._achieved_goal_rows.take(slot * (self.max_episode_steps + 1) + step + 1, axis=0)

    def _sample_transitions(self, n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        """(slot, step) of ``n`` transitions uniform over all stored ones."""
        flat = rng.integers(len(self), size=n)
        slot = np.searchsorted(self._cumulative, flat, side="right")  # empty slots are never hit
        return slot, flat - (self._cumulative[slot] - self._lengths[slot])

    def _checked_goals(self, goals: np.ndarray, n: int, source: str) -> np.ndarray:
        goals = np.asarray(goals)
        if goals.shape != (n, self.goal_dim):
            raise ValueError(
                f"{source} must return goals of shape (n, goal_dim) = ({n}, {self.goal_dim}), got {goals.shape}"
            )
        return goals

    # --- checkpoints -----------------------------------------------------------------------------------------

    def state_dict(self) -> dict[str, Any]:
        """Copies of the filled slots and the write pointers; the layout is included to check on load."""
        filled = self.num_episodes
        return {
            "layout": self._layout(),
            "observations": self._observations[:filled].copy(),
            "achieved_goals": self._achieved_goals[:filled].copy(),
            "desired_goals": self._desired_goals[:filled].copy(),
            "actions": self._actions[:filled].copy(),
            "lengths": self._lengths[:filled].copy(),
            "next_slot": self._next_slot,
            "episodes_added": self._episodes_added,
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore :meth:`state_dict`'s output into a buffer built with the same layout."""
        if state.get("layout") != self._layout():
            raise ValueError(f"replay state has layout {state.get('layout')}, but this buffer has {self._layout()}")
        filled = min(int(state["episodes_added"]), self.num_slots)
        if not 0 <= int(state["next_slot"]) < self.num_slots:
            raise ValueError(
                f"replay state next_slot = {state['next_slot']} is not a slot index in [0, {self.num_slots})"
            )
        arrays = {
            "observations": self._observations,
            "achieved_goals": self._achieved_goals,
            "desired_goals": self._desired_goals,
            "actions": self._actions,
            "lengths": self._lengths,
        }
        for key, array in arrays.items():
            value = np.asarray(state[key])
            if value.shape != (filled, *array.shape[1:]):
                raise ValueError(f"replay state {key!r} has shape {value.shape}, expected {(filled, *array.shape[1:])}")
        for key, array in arrays.items():
            array[:filled] = state[key]
            array[filled:] = 0
        self._next_slot = int(state["next_slot"])
        self._episodes_added = int(state["episodes_added"])
        np.cumsum(self._lengths, out=self._cumulative)

    def _layout(self) -> dict[str, int]:
        return {
            "num_slots": self.num_slots,
            "max_episode_steps": self.max_episode_steps,
            "observation_dim": self.observation_dim,
            "goal_dim": self.goal_dim,
            "action_dim": self.action_dim,
        }


class StoredRewardReplayBuffer(EpisodeReplayBuffer):
    """Episodes together with the reward each transition received, for a reward that is not a function of the
    achieved and desired goals (Meta-World's benchmark reward, which the thesis's SAC oracle uses on Sawyer
    Window and Faucet). Relabelling would pair those rewards with goals they were not computed for, so every
    relabelling fraction must be 0."""

    def __init__(self, task: RelabelTask, *, relabel: RelabelConfig, **sizes: Any) -> None:
        if not isinstance(relabel, RelabelConfig):
            raise TypeError(f"relabel must be a RelabelConfig, got {type(relabel).__name__}")
        relabelled = {name: value for name, value in relabel.fractions().items() if value}
        if relabelled:
            raise ValueError(
                f"stored rewards belong to the goal each episode was collected with, so relabelling "
                f"must be off (every fraction 0); got {relabelled}"
            )
        super().__init__(task, relabel=relabel, **sizes)
        self._rewards = np.zeros((self.num_slots, self.max_episode_steps), dtype=np.float32)
        self._reward_rows = self._rewards.reshape(-1)

    @property
    def nbytes(self) -> int:
        return super().nbytes + self._rewards.nbytes

    def add_episode(
        self, observations: dict[str, np.ndarray], actions: np.ndarray, rewards: ArrayLike | None = None
    ) -> None:
        """As :meth:`EpisodeReplayBuffer.add_episode`, with ``rewards`` (T,): the reward of each transition."""
        if rewards is None:
            raise ValueError("this buffer stores each transition's reward: pass rewards of shape (T,)")
        rewards = np.asarray(rewards, dtype=np.float32)
        steps = len(np.asarray(actions))
        if rewards.shape != (steps,) or not np.all(np.isfinite(rewards)):
            raise ValueError(f"rewards must be {steps} finite values, one per action; got shape {rewards.shape}")
        slot = self._next_slot
        super().add_episode(observations, actions)
        self._rewards[slot] = 0.0
        self._rewards[slot, :steps] = rewards

    def _rewards_of(self, transition: np.ndarray, next_achieved_goal: np.ndarray, goal: np.ndarray) -> np.ndarray:
        return self._reward_rows.take(transition)

    def state_dict(self) -> dict[str, Any]:
        return {**super().state_dict(), "rewards": self._rewards[: self.num_episodes].copy()}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        filled = min(int(state["episodes_added"]), self.num_slots)
        rewards = np.asarray(state["rewards"])
        if rewards.shape != (filled, self.max_episode_steps):
            raise ValueError(
                f"replay state 'rewards' has shape {rewards.shape}, expected {(filled, self.max_episode_steps)}"
            )
        super().load_state_dict(state)
        self._rewards[:filled] = rewards
        self._rewards[filled:] = 0.0
