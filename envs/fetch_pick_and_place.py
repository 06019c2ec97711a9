"""Fetch Pick and Place: Gymnasium-Robotics' ``FetchPickAndPlace-v4`` as a goalbench task (thesis App. C.1.1.4,
Fig C.4).

RIG's state-based relabelling study runs "the same Fetch robotics tasks" as HER, three of them ([NS] which);
Pick and Place is the HER paper's third task beside Push and Reach (Slide is the fourth). The task keeps the inner
env unchanged and adds goalbench's contract, as ``fetch_push`` and ``fetch_reach`` do
(``fetch_base.FetchGoalTask``: the inner-env plumbing, action checks, reward delegation and rendering):

* Observations are the inner env's dict: ``observation`` (25-D, as Push's: gripper and object positions, relative
  position, finger joints, object rotation, velocities), ``achieved_goal`` (object position, 3-D), ``desired_goal``
  (3-D). Actions are its 4-D Box(−1, 1): gripper XYZ displacement of up to 5 cm per step and a finger command. The
  gripper is not blocked: the fourth component moves each finger's position target by up to 5 cm per step from
  where it is (+1 opens, −1 closes; each finger travels between 0 and about 0.05 m).
* Reward is the inner env's sparse reward, −1 unless the object is within 5 cm of the goal, then 0.
* Horizon 50, Gymnasium-Robotics' own limit; truncation only.

Distributions, read from gymnasium_robotics/envs/fetch/fetch_env.py (``MujocoFetchEnv._reset_sim`` and
``BaseFetchEnv._sample_goal``) with Pick and Place's arguments from pick_and_place.py. Both are centred on the
gripper's initial XY position c (after the inner env's setup, about (1.342, 0.749)); h is the height at which the
object rests on the table (``height_offset``, about 0.4247):

* Goal: c + U([−0.15, 0.15]²) (``target_range``) in XY; its height is h, and for half of the episodes
  (``target_in_the_air``) h + U([0, 0.45]), the inner env's fixed air range.
* Object start: c + U([−0.15, 0.15]²) (``obj_range``), redrawn while it lies closer than 0.1 m to c, at height h:
  the inner env's own draw, seeded by ``reset(seed=...)``. There is no ``start_state`` option ([NS] for Fig C.4;
  its evaluator pins goals only, as Fetch Reach's).

Goals are handled as offsets from the region's centre (c, h) (``region_centre``), so an evaluator's goals come from
numpy's generator alone.

Reset option ``goal``: a 3-D point the inner env itself could draw, within ±0.15 m of c in XY and between h and
h + 0.45 in height; it replaces the inner env's drawn goal after the inner reset.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .core import deprecated_alias
from .fetch_base import FetchGoalTask, check_count

INNER_ENV_ID = "FetchPickAndPlace-v4"  # gymnasium-robotics 1.4 MuJoCo Fetch Pick and Place
SUCCESS_DISTANCE = 0.05  # Gymnasium-Robotics' distance_threshold; the thesis gives none ([NS])
TARGET_RANGE = 0.15  # pick_and_place.py target_range: goal XY offset from the gripper's start, per axis
OBJECT_RANGE = 0.15  # pick_and_place.py obj_range: object start XY offset from the gripper's start, per axis
AIR_HEIGHT = 0.45  # fetch_env.py _sample_goal: an air goal is up to 0.45 m above the object's resting height
AIR_PROBABILITY = 0.5  # fetch_env.py _sample_goal: the share of goals in the air (target_in_the_air)
_TOLERANCE = 1e-9  # slack for region checks on points rebuilt from offsets in floating point


def sample_goal_offsets(n: int, rng: np.random.Generator) -> np.ndarray:
    """(n, 3) goal offsets from ``region_centre``, as the inner env draws goals: XY uniform in [−0.15, 0.15]², height
    0 (on the table) or, with probability 0.5, uniform in [0, 0.45]."""
    n = check_count(n)
    xy = rng.uniform(-TARGET_RANGE, TARGET_RANGE, size=(n, 2))
    in_the_air = rng.random(n) < AIR_PROBABILITY
    height = np.where(in_the_air, rng.uniform(0.0, AIR_HEIGHT, size=n), 0.0)
    return np.concatenate([xy, height[:, None]], axis=-1)


class FetchPickAndPlaceEnv(FetchGoalTask):
    """Gymnasium-Robotics' FetchPickAndPlace-v4 with goalbench's batched goal utilities and pinned goals."""

    inner_env_id = INNER_ENV_ID
    inner_arguments = {
        "target_range": TARGET_RANGE,
        "obj_range": OBJECT_RANGE,
        "target_in_the_air": True,
        "target_offset": 0.0,
        "has_object": True,
        "block_gripper": False,
    }
    success_distance = SUCCESS_DISTANCE
    goal_body = "object"
    finger_action = "finger command (+1 opens, -1 closes)"

    # --- the goal region -------------------------------------------------------------------------------

    @property
    def region_centre(self) -> np.ndarray:
        """(c_x, c_y, h): the gripper's initial XY and the object's resting height, the base of the goal region."""
        return np.r_[self._inner.initial_gripper_xpos[:2], self._inner.height_offset]

    # --- GoalTask contract ----------------------------------------------------------------------------

    def sample_goals(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """``n`` goals from the inner env's goal distribution (see the module docstring), shape (n, 3)."""
        return self.goals_from_offsets(sample_goal_offsets(n, rng))

    def evaluation_state(self) -> dict[str, np.ndarray]:
        gripper_position = self._current()["observation"][:3].copy()  # the robot0:grip site
        return {**super().evaluation_state(), "gripper_position": gripper_position}

    # --- Gymnasium API --------------------------------------------------------------------------------

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        options = self._reset_options(options)
        if "start_state" in options:
            raise ValueError(
                "FetchPickAndPlace's object start is the inner env's own draw (seeded by reset's seed): "
                "no 'start_state' option"
            )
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
        offset = goal - self.region_centre
        if (
            np.any(np.abs(offset[:2]) > TARGET_RANGE + _TOLERANCE)
            or offset[2] < -_TOLERANCE
            or offset[2] > AIR_HEIGHT + _TOLERANCE
        ):
            raise ValueError(
                f"reset option 'goal' {goal.tolist()} is outside the goal region: within ±{TARGET_RANGE} m in XY of "
                f"{self.region_centre[:2].tolist()} and between the table height {self.region_centre[2]} and "
                f"{AIR_HEIGHT} m above it"
            )
        return goal


def __getattr__(name: str) -> type:
    return deprecated_alias(
        __name__, name, {"FetchPickAndPlaceTask": FetchPickAndPlaceEnv}
    )  # the old name, for one release
