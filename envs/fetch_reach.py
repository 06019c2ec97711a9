"""Fetch Reach: Gymnasium-Robotics' ``FetchReach-v4`` as a goalbench task (thesis App. C.1.1.4, Fig C.4).

RIG's state-based relabelling study runs "the same Fetch robotics tasks" as HER; Reach is the one whose goal is the
gripper itself. The task keeps the inner env unchanged and adds goalbench's contract, as ``fetch_push`` does
(``fetch_base.FetchGoalTask``: the inner-env plumbing, action checks, reward delegation and rendering):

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

from typing import Any

import numpy as np

from .core import deprecated_alias
from .fetch_base import FetchGoalTask, check_count

INNER_ENV_ID = "FetchReach-v4"
SUCCESS_DISTANCE = 0.05  # Gymnasium-Robotics' distance_threshold
TARGET_RANGE = 0.15  # reach.py target_range: goal offset from the gripper's start, per axis
_TOLERANCE = 1e-9


def sample_goal_offsets(n: int, rng: np.random.Generator) -> np.ndarray:
    """(n, 3) goal offsets from the gripper's start, uniform in [−0.15, 0.15]³ as the inner env draws them."""
    return rng.uniform(-TARGET_RANGE, TARGET_RANGE, size=(check_count(n), 3))


class FetchReachEnv(FetchGoalTask):
    """Gymnasium-Robotics' FetchReach-v4 with goalbench's batched goal utilities and pinned goals."""

    inner_env_id = INNER_ENV_ID
    inner_arguments = {
        "target_range": TARGET_RANGE,
        "target_offset": 0.0,
        "target_in_the_air": True,
        "has_object": False,
        "block_gripper": True,
    }
    success_distance = SUCCESS_DISTANCE
    goal_body = "gripper"
    finger_action = "unused finger command"  # the inner env blocks the gripper

    @property
    def region_centre(self) -> np.ndarray:
        """The gripper's initial position, the centre of the goal cube."""
        return self._inner.initial_gripper_xpos[:3].copy()

    # --- GoalTask contract ----------------------------------------------------------------------------

    def sample_goals(self, n: int, rng: np.random.Generator) -> np.ndarray:
        return self.goals_from_offsets(sample_goal_offsets(n, rng))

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

    def _checked_goal(self, value: Any) -> np.ndarray:
        goal = super()._checked_goal(value)
        if np.any(np.abs(goal - self.region_centre) > TARGET_RANGE + _TOLERANCE):
            raise ValueError(
                f"reset option 'goal' {goal.tolist()} is outside the goal cube: within ±{TARGET_RANGE} m "
                f"per axis of {self.region_centre.tolist()}"
            )
        return goal


def __getattr__(name: str) -> type:
    return deprecated_alias(__name__, name, {"FetchReachTask": FetchReachEnv})  # the old name, for one release
