"""Fetch Reach: Gymnasium-Robotics' ``FetchReach-v4`` as a goalbench task (thesis App. C.1.1.4, Fig C.4).

RIG's state-based relabelling study runs "the same Fetch robotics tasks" as HER; Reach is the one whose goal is the
gripper itself. The task keeps the inner env unchanged and adds goalbench's contract, as ``fetch_push`` does:

* Observations are the inner env's dict: ``observation`` (10-D: gripper position, finger joints, velocities),
  ``achieved_goal`` (gripper position, 3-D), ``desired_goal`` (3-D). Actions are its 4-D Box(−1, 1) (gripper XYZ
  displacement of up to 5 cm per step, and a finger command that does not matter here).
* Reward is the inner env's sparse reward, −1 unless the gripper is within 5 cm of the goal, then 0.
* Horizon 50, Gymnasium-Robotics' own limit; truncation only.
* Goals (read from ``BaseFetchEnv._sample_goal`` with Reach's arguments): the gripper's initial position c (after
  the inner env's setup, about (1.342, 0.749, 0.535)) plus U([−0.15, 0.15]³) (``target_range``, in the air).
  The gripper always starts at c.

Reset option ``goal``: a 3-D point within ±0.15 m per axis of c (a goal the inner env itself could draw); it
replaces the inner env's drawn goal after the inner reset.
"""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")  # headless rendering; must precede the MuJoCo import below

from typing import Any  # noqa: E402

import gymnasium as gym  # noqa: E402
import gymnasium_robotics  # noqa: E402
import numpy as np  # noqa: E402

from goalbench.envs.core import WrappedGoalTask  # noqa: E402

gym.register_envs(gymnasium_robotics)

INNER_ENV_ID = "FetchReach-v4"
SUCCESS_DISTANCE = 0.05  # Gymnasium-Robotics' distance_threshold
TARGET_RANGE = 0.15  # reach.py target_range: goal offset from the gripper's start, per axis
_TOLERANCE = 1e-9


def sample_goal_offsets(n: int, rng: np.random.Generator) -> np.ndarray:
    """(n, 3) goal offsets from the gripper's start, uniform in [−0.15, 0.15]³ as the inner env draws them."""
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 0:
        raise ValueError(f"n must be a non-negative integer, got {n!r}")
    return rng.uniform(-TARGET_RANGE, TARGET_RANGE, size=(int(n), 3))


class FetchReachTask(WrappedGoalTask):
    """Gymnasium-Robotics' FetchReach-v4 with goalbench's batched goal utilities and pinned goals."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 25}

    def __init__(self, max_episode_steps: int, render_mode: str | None = None, width: int = 480,
                 height: int = 480) -> None:
        self._set_episode_settings(max_episode_steps, render_mode)
        self._inner = gym.make(INNER_ENV_ID, render_mode=render_mode, width=width, height=height).unwrapped
        expected = {"target_range": TARGET_RANGE, "target_offset": 0.0, "target_in_the_air": True,
                    "distance_threshold": SUCCESS_DISTANCE, "reward_type": "sparse", "has_object": False}
        found = {name: getattr(self._inner, name) for name in expected}
        if found != expected:
            raise RuntimeError(f"{INNER_ENV_ID} no longer has the arguments this task documents: {found} != {expected}")
        self.observation_space = self._inner.observation_space
        self.action_space = self._inner.action_space
        self._last_observation: dict[str, np.ndarray] | None = None
        self._steps = 0

    @property
    def region_centre(self) -> np.ndarray:
        """The gripper's initial position, the centre of the goal cube."""
        return self._inner.initial_gripper_xpos[:3].copy()

    def goals_from_offsets(self, offsets: np.ndarray) -> np.ndarray:
        offsets = np.asarray(offsets, dtype=np.float64)
        if offsets.shape[-1:] != (3,):
            raise ValueError(f"goal offsets must have a last axis of size 3 (XYZ), got shape {offsets.shape}")
        return self.region_centre + offsets

    # --- GoalTask contract ----------------------------------------------------------------------------

    def compute_reward(self, achieved_goal: np.ndarray, desired_goal: np.ndarray, info: Any) -> np.ndarray:
        achieved, desired = np.broadcast_arrays(np.asarray(achieved_goal, dtype=np.float64),
                                                np.asarray(desired_goal, dtype=np.float64))
        if achieved.shape[-1:] != (3,):
            raise ValueError(f"goals must have a last axis of size 3 (gripper XYZ), got shape {achieved.shape}")
        return self._inner.compute_reward(achieved, desired, info)

    def goal_distance(self, achieved_goal: np.ndarray, desired_goal: np.ndarray) -> dict[str, np.ndarray]:
        distance = np.linalg.norm(np.asarray(achieved_goal, np.float64) - np.asarray(desired_goal, np.float64), axis=-1)
        return {"distance": distance, "gripper": distance}

    def sample_goals(self, n: int, rng: np.random.Generator) -> np.ndarray:
        return self.goals_from_offsets(sample_goal_offsets(n, rng))

    def evaluation_state(self) -> dict[str, np.ndarray]:
        observation = self._current()
        return {"achieved_goal": observation["achieved_goal"].copy(), "desired_goal": observation["desired_goal"].copy()}

    # --- Gymnasium API --------------------------------------------------------------------------------

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        options = self._reset_options(options)
        if "start_state" in options:
            raise ValueError("FetchReach always starts from the gripper's initial position: no 'start_state' option")
        goal = self._checked_goal(options["goal"]) if "goal" in options else None
        observation, _ = self._inner.reset(seed=seed)
        if goal is not None:
            self._inner.goal = goal
            observation = self._inner._get_obs()
        self._last_observation = observation
        self._steps = 0
        return self._observation(), self._info()

    def step(self, action: Any):
        self._current()
        action = np.asarray(action, dtype=np.float32)
        if action.shape != self.action_space.shape or not np.all(np.isfinite(action)):
            raise ValueError(f"action must be a finite array of shape {self.action_space.shape} (gripper dx, dy, dz, "
                             f"finger command, each in [-1, 1]), got {action!r}")
        self._last_observation, _, _, _, _ = self._inner.step(action)
        return self._step_result()

    def _checked_goal(self, value: Any) -> np.ndarray:
        goal = np.asarray(value, dtype=np.float64)
        if goal.shape != (3,) or not np.all(np.isfinite(goal)):
            raise ValueError(f"reset option 'goal' must be a finite 3-D gripper position, got {value!r}")
        if np.any(np.abs(goal - self.region_centre) > TARGET_RANGE + _TOLERANCE):
            raise ValueError(f"reset option 'goal' {goal.tolist()} is outside the goal cube: within ±{TARGET_RANGE} m "
                             f"per axis of {self.region_centre.tolist()}")
        return goal

    def _current(self) -> dict[str, np.ndarray]:
        if self._last_observation is None:
            raise RuntimeError("FetchReachTask has no state before the first reset(); call reset() first")
        return self._last_observation

    def _observation(self) -> dict[str, np.ndarray]:
        return {key: value.copy() for key, value in self._current().items()}

    def _info(self) -> dict[str, Any]:
        observation = self._current()
        distance = self.goal_distance(observation["achieved_goal"], observation["desired_goal"])["distance"]
        return {"is_success": bool(distance < SUCCESS_DISTANCE)}
