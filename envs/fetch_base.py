"""What the Fetch tasks (``fetch_push``, ``fetch_reach``, ``fetch_pick_and_place``) share: a Gymnasium-Robotics
Fetch env, kept unchanged, with goalbench's contract added.

* The inner env is built from its registered id (exactly Gymnasium-Robotics' arguments) and unwrapped: this class
  does the time limit and the checks itself. At construction it checks that the inner env still has the arguments
  the task documents, so an upstream change fails loudly instead of silently changing the task.
* Observations are the inner env's dict (``observation``, ``achieved_goal``, ``desired_goal``), copied. The goal
  is one body's position (``goal_body``: the object, the gripper), 3-D. The observation space is the inner env's
  too, unbounded: every box is (−inf, inf), as Gymnasium-Robotics declares it (``gymnasium.utils.env_checker`` warns
  about it; a method that needs bounds, e.g. to normalise, must estimate them from data). Actions are its 4-D
  Box(−1, 1): gripper XYZ displacement of up to 5 cm per step and a finger command (``finger_action``: no effect in
  Push and Reach, which block the gripper; it opens and closes the fingers in Pick and Place). Actions must be
  finite and of that shape; out-of-range values are clipped by the inner env.
* Reward is the inner env's sparse reward, −1 unless the goal body is within ``success_distance`` of the goal,
  then 0 (``compute_reward`` delegates to the inner env's, which is vectorised over leading axes);
  ``info["is_success"]``: the goal body closer than ``success_distance`` to the goal. Truncation at the horizon
  only, no termination.

Rendering passes ``render_mode="rgb_array"`` through to the inner env (headless backend: ``envs/headless_gl.py``).
"""

from __future__ import annotations

from typing import Any, ClassVar

import gymnasium as gym
import gymnasium_robotics
import numpy as np

from .core import WrappedGoalTask

gym.register_envs(gymnasium_robotics)


def check_count(n: int) -> int:
    """A batched sampler's count ``n`` as an int; anything but a non-negative integer (a bool too) is an error."""
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 0:
        raise ValueError(f"n must be a non-negative integer, got {n!r}")
    return int(n)


class FetchGoalTask(WrappedGoalTask):
    """A Gymnasium-Robotics Fetch env as a goalbench task (module docstring). Subclasses set the class attributes
    below and implement ``reset`` and ``sample_goals``."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 25}  # 25 Hz control, as the inner env

    #: Gymnasium-Robotics id of the inner env.
    inner_env_id: ClassVar[str]
    #: The inner env's arguments the task documents beyond the sparse reward and its threshold.
    inner_arguments: ClassVar[dict[str, Any]]
    #: The inner env's ``distance_threshold``: success is the goal body within this distance (m) of the goal.
    success_distance: ClassVar[float]
    #: The body whose position is the goal ("object", "gripper"): ``goal_distance`` reports it by this name.
    goal_body: ClassVar[str]
    #: The text the action check names the fourth action entry by (what the finger command does in this task).
    finger_action: ClassVar[str]
    # Gymnasium-Robotics builds its Fetch env class inside a factory (get_base_fetch_env), so no class names the
    # inner env's attributes (initial_gripper_xpos, height_offset, goal, _get_obs, ...): typed Any.
    _inner: Any

    def __init__(
        self, max_episode_steps: int, render_mode: str | None = None, width: int = 480, height: int = 480
    ) -> None:
        self._set_episode_settings(max_episode_steps, render_mode)
        # Unwrapped: this class does the time limit and the checks itself.
        self._inner = gym.make(self.inner_env_id, render_mode=render_mode, width=width, height=height).unwrapped
        expected = {"reward_type": "sparse", "distance_threshold": self.success_distance, **self.inner_arguments}
        found = {name: getattr(self._inner, name) for name in expected}
        if found != expected:
            raise RuntimeError(
                f"{self.inner_env_id} no longer has the arguments this task documents: {found} != {expected}"
            )
        self.observation_space = self._inner.observation_space
        self.action_space = self._inner.action_space
        self._last_observation: dict[str, np.ndarray] | None = None  # the inner env has no goal before reset
        self._steps = 0

    # --- GoalTask contract ----------------------------------------------------------------------------

    def compute_reward(self, achieved_goal: np.ndarray, desired_goal: np.ndarray, info: Any) -> np.ndarray:
        achieved, desired = np.broadcast_arrays(
            np.asarray(achieved_goal, dtype=np.float64), np.asarray(desired_goal, dtype=np.float64)
        )
        if achieved.shape[-1:] != (3,):
            raise ValueError(
                f"goals must have a last axis of size 3 ({self.goal_body} XYZ), got shape {achieved.shape}"
            )
        # The inner env's reward (float32, as it returns), vectorised over leading axes; it needs equal shapes.
        return self._inner.compute_reward(achieved, desired, info)

    def goal_distance(self, achieved_goal: np.ndarray, desired_goal: np.ndarray) -> dict[str, np.ndarray]:
        difference = np.asarray(achieved_goal, dtype=np.float64) - np.asarray(desired_goal, dtype=np.float64)
        distance = np.linalg.norm(difference, axis=-1)
        # The goal is the goal body's position, so the distance to the goal is that body's distance to it.
        return {"distance": distance, self.goal_body: distance}

    def evaluation_state(self) -> dict[str, np.ndarray]:
        observation = self._current()
        return {
            "achieved_goal": observation["achieved_goal"].copy(),
            "desired_goal": observation["desired_goal"].copy(),
        }

    # --- Gymnasium API --------------------------------------------------------------------------------

    def step(self, action: Any):
        self._current()
        action = np.asarray(action, dtype=np.float32)
        if action.shape != self.action_space.shape or not np.all(np.isfinite(action)):
            raise ValueError(
                f"action must be a finite array of shape {self.action_space.shape} (gripper dx, dy, dz, "
                f"{self.finger_action}, each in [-1, 1]), got {action!r}"
            )
        self._last_observation, _, _, _, _ = self._inner.step(action)
        return self._step_result()

    @property
    def region_centre(self) -> np.ndarray:
        """The point the task's goal offsets are measured from (its evaluator stores goals as offsets from it, so
        the cases do not depend on MuJoCo's setup)."""
        raise NotImplementedError(f"{type(self).__name__} measures no goal offsets")

    def goals_from_offsets(self, offsets: np.ndarray) -> np.ndarray:
        """3-D offsets from ``region_centre``, shape (..., 3) -> goals, shape (..., 3)."""
        offsets = np.asarray(offsets, dtype=np.float64)
        if offsets.shape[-1:] != (3,):
            raise ValueError(f"goal offsets must have a last axis of size 3 (XYZ), got shape {offsets.shape}")
        return self.region_centre + offsets

    def _checked_goal(self, value: Any) -> np.ndarray:
        """The ``goal`` reset option as a finite 3-D point; subclasses add their region check."""
        goal = np.asarray(value, dtype=np.float64)
        if goal.shape != (3,) or not np.all(np.isfinite(goal)):
            raise ValueError(f"reset option 'goal' must be a finite 3-D {self.goal_body} position, got {value!r}")
        return goal.copy()

    def _current(self) -> dict[str, np.ndarray]:
        if self._last_observation is None:
            raise RuntimeError(f"{type(self).__name__} has no state before the first reset(); call reset() first")
        return self._last_observation

    def _observation(self) -> dict[str, np.ndarray]:
        return {key: value.copy() for key, value in self._current().items()}

    def _info(self) -> dict[str, Any]:
        observation = self._current()
        distance = self.goal_distance(observation["achieved_goal"], observation["desired_goal"])["distance"]
        return {"is_success": bool(distance < self.success_distance)}
