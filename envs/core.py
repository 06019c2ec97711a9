"""The goal-conditioned task contract every goalbench environment follows.

It is Gymnasium-Robotics' ``GoalEnv`` contract (dict observations with ``observation``,
``achieved_goal`` and ``desired_goal``; ``compute_reward``/``compute_terminated``/``compute_truncated``
vectorised over a leading batch axis), so SB3's HER and other Gymnasium tools work unchanged, plus:

* ``sample_goals(n, rng)``: batched goals from the task's goal distribution (relabelling, evaluators);
* ``evaluation_state()``: ground-truth quantities (object positions, angles, the grid cell...) for the
  fixed evaluator. The agent only ever receives observations, so this is a channel it does not get;
* ``reset(options={"goal": ..., "start_state": ...})``: how an evaluator pins its test goals and
  start states.

Seeded resets are reproducible on every task (Gymnasium's contract): ``reset(seed=s)`` gives the same episode
whatever ran before it. Reset-free tasks (``reset_free``: Skew-Fit's door) carry their scene over only through
unseeded resets; ``reset_for_next_episode`` is the reset of a training loop that draws a seed per episode and
keeps that protocol.
"""

from __future__ import annotations

import warnings
from abc import abstractmethod
from collections.abc import Mapping, Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.utils import seeding

from .renderers import close_at_exit

OBSERVATION_KEYS = ("observation", "achieved_goal", "desired_goal")


class GoalTask(gym.Env):
    """Base class of goalbench tasks: a goal-conditioned Gymnasium env with batched goal utilities."""

    metadata: dict[str, Any] = {"render_modes": ["rgb_array"]}

    #: Horizon after which an episode is truncated; smoke variants use a shorter one.
    max_episode_steps: int
    #: Steps taken in the current episode (reset sets it to 0).
    _steps: int
    #: True where ``info["benchmark_reward"]`` carries the source benchmark's own reward for the task's fixed
    #: goal (Meta-World), which the thesis's SAC oracle trains on; it is not a function of the goals.
    provides_benchmark_reward: bool = False
    #: Dimensions of the ground-truth achieved goal (``evaluation_state``) on which the coverage of proposed goals is
    #: measured (Skew-Fit's goal-entropy proxy): the objects a task is about (door angle, puck XY, object YZ), or the
    #: agent's own position where that is the goal (ant XY). Empty where no such measure is defined.
    coverage_dims: tuple[int, ...] = ()
    #: Names of the ``observation`` vector's dimensions and of the goal's, one per dimension, on the tasks that define
    #: them (TDM's, thesis §4.1.4): every goal name is an observation name, so a method that learns per goal
    #: dimension (TDM's vectorised model) finds the state dimensions a goal is made of (``observation_indices``).
    observation_names: tuple[str, ...] = ()
    goal_names: tuple[str, ...] = ()
    #: True where an unseeded reset keeps the scene as the last episode left it and only draws a new goal (Skew-Fit's
    #: reset-free door); a seeded reset, or one given a ``start_state``, starts over on every task.
    reset_free: bool = False

    @abstractmethod
    def compute_reward(self, achieved_goal: np.ndarray, desired_goal: np.ndarray, info: Any) -> np.ndarray:
        """Reward for a batch (leading axes) of achieved/desired goal pairs; must not loop in Python."""

    def compute_terminated(self, achieved_goal: np.ndarray, desired_goal: np.ndarray, info: Any) -> np.ndarray:
        """goalbench tasks do not terminate on success: the thesis evaluates the final distance."""
        return np.zeros(np.shape(achieved_goal)[:-1], dtype=bool)

    def compute_truncated(self, achieved_goal: np.ndarray, desired_goal: np.ndarray, info: Any) -> np.ndarray:
        """Truncation is by the time limit only, which the step counter handles."""
        return np.zeros(np.shape(achieved_goal)[:-1], dtype=bool)

    @abstractmethod
    def sample_goals(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """``n`` goals from the task's goal distribution, shape ``(n, goal_dim)``."""

    @abstractmethod
    def evaluation_state(self) -> dict[str, np.ndarray]:
        """Ground-truth state for evaluation metrics; never part of the agent's observation."""

    @abstractmethod
    def _observation(self) -> dict[str, np.ndarray]:
        """The current dict observation."""

    @abstractmethod
    def _info(self) -> dict[str, Any]:
        """The current info dict."""

    def observation_indices(self, names: Sequence[str]) -> np.ndarray:
        """Indices in ``observation`` of the named dimensions (``goal_names``, say), in the order given."""
        unknown = [name for name in names if name not in self.observation_names]
        if unknown:
            valid = list(self.observation_names) or "none: this task names no observation dimensions"
            raise ValueError(f"unknown observation dimension name(s) {unknown}; valid names: {valid}")
        return np.array([self.observation_names.index(name) for name in names], dtype=np.int64)

    RESET_OPTIONS = ("goal", "start_state")

    def _set_episode_settings(self, max_episode_steps: int, render_mode: str | None) -> None:
        """Check and keep the constructor arguments every task shares."""
        if max_episode_steps < 1:
            raise ValueError(f"max_episode_steps must be a positive integer, got {max_episode_steps}")
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        self.max_episode_steps = int(max_episode_steps)
        self.render_mode = render_mode

    def _set_frame_size(self, width: int, height: int) -> None:
        """Check and keep the size of the ``rgb_array`` frames a task renders."""
        if width < 1 or height < 1:
            raise ValueError(f"width and height must be positive pixel counts, got {width}x{height}")
        self.width, self.height = int(width), int(height)

    def _reset_options(self, options: dict[str, Any] | None) -> dict[str, Any]:
        """The evaluator's reset options, checked: only ``goal`` and ``start_state`` exist."""
        options = dict(options or {})
        unknown = sorted(set(options) - set(self.RESET_OPTIONS))
        if unknown:
            raise ValueError(f"unknown reset option(s) {unknown}; valid options: {list(self.RESET_OPTIONS)}")
        return options

    def _step_result(self) -> tuple[dict[str, np.ndarray], float, bool, bool, dict[str, Any]]:
        """Count the step and return Gymnasium's 5-tuple; the reward is the task's own ``compute_reward``."""
        self._steps += 1
        observation = self._observation()
        reward = float(self.compute_reward(observation["achieved_goal"], observation["desired_goal"], None))
        return observation, reward, False, self._steps >= self.max_episode_steps, self._info()

    @abstractmethod
    def goal_distance(self, achieved_goal: np.ndarray, desired_goal: np.ndarray) -> dict[str, np.ndarray]:
        """Named distance components the thesis reports (batched), e.g. ``{"distance": ...}``."""


class StateRuleTask(GoalTask):
    """A task whose state is a plain vector that a batched numpy rule steps (Flat World, IKEA shelves): the goal is a
    state of the same kind; a reset takes the evaluator's start state and goal or draws them, a step applies the rule,
    the reward is minus the task's ``distance``."""

    _state: np.ndarray
    _goal: np.ndarray
    #: What a bad action's error says a valid one is, e.g. "a Flat World action is 3 finite numbers (dx, dy, grab)".
    action_description: str

    @abstractmethod
    def _checked_state(self, state: Any, what: str) -> np.ndarray:
        """``state`` as a float copy, or a ValueError naming ``what`` and the valid states."""

    @abstractmethod
    def random_starts(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """``n`` start states of the task's start distribution."""

    @abstractmethod
    def rule(self, states: np.ndarray, actions: np.ndarray) -> np.ndarray:
        """The task's batched step: next states (n, d) of states (n, d) and actions (n, a)."""

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        options = self._reset_options(options)
        if "goal" in options:
            self._goal = self._checked_state(options["goal"], "goal")
        else:
            self._goal = self.sample_goals(1, self.np_random)[0]
        if "start_state" in options:
            self._state = self._checked_state(options["start_state"], "start state")
        else:
            self._state = self.random_starts(1, self.np_random)[0]
        self._steps = 0
        return self._observation(), self._info()

    def step(self, action: Any):
        action = np.asarray(action, dtype=np.float64)
        if action.shape != self.action_space.shape or not np.all(np.isfinite(action)):
            raise ValueError(f"{self.action_description}, got {action.tolist()}")
        self._state = self.rule(self._state[None], action[None])[0]
        return self._step_result()

    def compute_reward(self, achieved_goal: np.ndarray, desired_goal: np.ndarray, info: Any) -> np.ndarray:
        return -self.goal_distance(achieved_goal, desired_goal)["distance"]

    def evaluation_state(self) -> dict[str, np.ndarray]:
        return {"achieved_goal": self._state.copy(), "desired_goal": self._goal.copy()}


def reset_for_next_episode(env: gym.Env, seed: int, options: dict[str, Any] | None = None):
    """``env.reset(seed=seed, options=options)``, the reset of a training loop that draws a seed per episode, except
    on a reset-free task (``GoalTask.reset_free``), where a seeded reset starts over: there ``seed`` reseeds the
    task's generator and the reset is unseeded, so the scene carries over and the episode draws (its goal) are
    those a seeded reset draws. ``env`` may be wrapped (``gym.make``'s wrappers); the task is ``env.unwrapped``."""
    task = env.unwrapped
    if not getattr(task, "reset_free", False):
        return env.reset(seed=seed, options=options)
    task.np_random, _ = seeding.np_random(seed)  # the generator reset(seed=seed) would make
    return env.reset(options=options)


def euclidean_goal_distance(achieved_goal: np.ndarray, desired_goal: np.ndarray) -> dict[str, np.ndarray]:
    """``{"distance": ‖achieved − desired‖}`` over the last axis, batched over leading axes."""
    difference = np.asarray(achieved_goal, dtype=np.float64) - np.asarray(desired_goal, dtype=np.float64)
    return {"distance": np.linalg.norm(difference, axis=-1)}


class PointGoalTask(GoalTask):
    """A task whose state is a point ``_position`` and whose goal is a point ``_goal`` of the same space, with
    the dense reward −‖achieved − desired‖ (the point-mass tasks: four rooms, Box 2D)."""

    _position: np.ndarray
    _goal: np.ndarray

    def compute_reward(self, achieved_goal: np.ndarray, desired_goal: np.ndarray, info: Any) -> np.ndarray:
        return -self.goal_distance(achieved_goal, desired_goal)["distance"]

    def goal_distance(self, achieved_goal: np.ndarray, desired_goal: np.ndarray) -> dict[str, np.ndarray]:
        return euclidean_goal_distance(achieved_goal, desired_goal)

    def evaluation_state(self) -> dict[str, np.ndarray]:
        return {"achieved_goal": self._position.copy(), "desired_goal": self._goal.copy()}

    def _observation(self) -> dict[str, np.ndarray]:
        """The point is both the observation and the achieved goal."""
        return {
            "observation": self._position.copy(),
            "achieved_goal": self._position.copy(),
            "desired_goal": self._goal.copy(),
        }


class WrappedGoalTask(GoalTask):
    """A task built around another library's env, kept in ``_inner``: rendering and closing go to it."""

    _inner: gym.Env

    def render(self) -> np.ndarray | None:
        if self.render_mode is None:
            return None
        image = self._inner.render()
        assert image is None or isinstance(image, np.ndarray), "an rgb_array render is one frame"
        close_at_exit(self._inner)  # its viewer, now open, is closed at exit even if this task never is
        return image

    def close(self) -> None:
        self._inner.close()


def deprecated_alias(module: str, name: str, aliases: Mapping[str, type]) -> type:
    """A module ``__getattr__``'s answer for a class's old name, kept for one release with a deprecation warning."""
    if name not in aliases:
        raise AttributeError(f"module {module!r} has no attribute {name!r}")
    new = aliases[name]
    warnings.warn(
        f"{module}.{name} is deprecated and will be removed in the next release; use {new.__name__}",
        DeprecationWarning,
        stacklevel=3,
    )
    return new
