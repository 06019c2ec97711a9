"""Fetch Push: Gymnasium-Robotics' ``FetchPush-v4`` as a goalbench task (thesis App. B.4.1, Table B.2).

The thesis's ODAC Fetch Push uses "the same goal representation as in prior work": the goal is the
object's position. This task keeps Gymnasium-Robotics' env unchanged and only adds goalbench's contract
(``fetch_base.FetchGoalTask``: the inner-env plumbing, action checks, reward delegation and rendering):

* Observations are the inner env's dict: ``observation`` (25-D: gripper and object positions, relative
  position, finger joints, object rotation, velocities), ``achieved_goal`` (object position, 3-D) and
  ``desired_goal`` (3-D). Their spaces are Gymnasium-Robotics' unchanged, so unbounded: Box(−inf, inf) for all
  three keys, although positions stay on and above the table in practice. Actions are its 4-D Box(−1, 1)
  (gripper XYZ displacement of up to 5 cm per step; the fourth, finger, action has no effect because Push
  blocks the gripper).
* Reward is the inner env's sparse reward, −1 unless the object is within 5 cm of the goal, then 0.
* Horizon 50 (Table B.2, and Gymnasium-Robotics' own limit); truncation only, no termination.

Distributions, read from gymnasium_robotics/envs/fetch/fetch_env.py (``MujocoFetchEnv._reset_sim`` and
``BaseFetchEnv._sample_goal``) with Push's arguments from push.py. Both are centred on the gripper's
initial XY position c (after the inner env's setup, about (1.3455, 0.7490)):

* Goal: c + U([−0.15, 0.15]²) (``target_range``) on the table plane: z is the height at which the object
  rests on the table (``height_offset``, about 0.4247), because Push has ``target_in_the_air=False``
  and ``target_offset=0``.
* Object start: c + U([−0.15, 0.15]²) (``obj_range``), redrawn while it lies closer than 0.1 m to c (so
  the object does not start under the gripper); height and orientation fixed by the inner env.

Randomness is all the inner env's: ``reset(seed=...)`` seeds it; it draws the object start and the goal.
Fixed desired outcome (``goalbench/FetchPushFixedGoal-v1``, thesis Fig 2.4 / Table 2.1 / Table B.1: "a fixed
desired goal far from the start"; uniform goals are the Fig B.2 variant, ``goalbench/FetchPush-v1``):
``fixed_goal_offset`` replaces every episode's drawn goal by the point at that XY offset from the gripper's start
(after the inner env's own draw, so its random stream is unchanged). The thesis gives no position ([NS]); the
registered variant uses the corner (+0.15, +0.15) of the inner env's goal square, the goal farthest from the
gripper's start (0.21 m), while the object start stays the inner env's random draw.

Reset options (how an evaluator pins an episode):

* ``goal``: any finite 3-D point; it replaces the inner env's drawn goal (``inner.goal``) after the
  inner reset, so observations, rewards and the rendered target all use it.
* ``start_state``: the object's start XY (2-D). It must lie in the inner env's start region above (the
  square and the 0.1 m exclusion disc), so it pins a start the inner env itself could draw. It is set in
  the object's free joint after the inner reset, followed by ``mj_forward``, and the inner env's state
  is then the same as if its own sampler had drawn that XY (the goal draw does not depend on it).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .core import deprecated_alias
from .fetch_base import FetchGoalTask, check_count

INNER_ENV_ID = "FetchPush-v4"  # gymnasium-robotics 1.4 MuJoCo Fetch Push
SUCCESS_DISTANCE = 0.05  # Gymnasium-Robotics' distance_threshold for Push; the thesis gives none ([NS])
TARGET_RANGE = 0.15  # push.py target_range: goal offset from the gripper's start, per axis
OBJECT_RANGE = 0.15  # push.py obj_range: object start offset from the gripper's start, per axis
MIN_START_DISTANCE = 0.1  # fetch_env.py _reset_sim: object starts at least 0.1 m (XY) from the gripper
_TOLERANCE = 1e-9  # slack for region checks on points rebuilt from offsets in floating point
_OBJECT_JOINT = "object0:joint"  # the object's free joint in push.xml (qpos: XYZ, then a quaternion)


def sample_goal_offsets(n: int, rng: np.random.Generator) -> np.ndarray:
    """(n, 2) goal XY offsets from the gripper's start XY, uniform in [−0.15, 0.15]² as the inner env."""
    return rng.uniform(-TARGET_RANGE, TARGET_RANGE, size=(check_count(n), 2))


def sample_start_offsets(n: int, rng: np.random.Generator) -> np.ndarray:
    """(n, 2) object start XY offsets, uniform in [−0.15, 0.15]² outside the 0.1 m disc, as the inner env."""
    offsets = rng.uniform(-OBJECT_RANGE, OBJECT_RANGE, size=(check_count(n), 2))
    rejected = np.linalg.norm(offsets, axis=-1) < MIN_START_DISTANCE
    while rejected.any():  # rejection sampling, like the inner env's while loop
        offsets[rejected] = rng.uniform(-OBJECT_RANGE, OBJECT_RANGE, size=(int(rejected.sum()), 2))
        rejected = np.linalg.norm(offsets, axis=-1) < MIN_START_DISTANCE
    return offsets


class FetchPushEnv(FetchGoalTask):
    """Gymnasium-Robotics' FetchPush-v4 with goalbench's batched goal utilities and pinned resets."""

    inner_env_id = INNER_ENV_ID
    inner_arguments = {
        "target_range": TARGET_RANGE,
        "obj_range": OBJECT_RANGE,
        "target_in_the_air": False,
        "target_offset": 0.0,
        "block_gripper": True,
    }
    success_distance = SUCCESS_DISTANCE
    goal_body = "object"  # the thesis reports the "final distance of the object to the goal"
    finger_action = "unused finger command"  # the inner env blocks the gripper

    def __init__(
        self,
        max_episode_steps: int,
        render_mode: str | None = None,
        width: int = 480,
        height: int = 480,
        fixed_goal_offset: tuple[float, float] | None = None,
    ) -> None:
        if fixed_goal_offset is not None:
            offset = np.asarray(fixed_goal_offset, dtype=np.float64)
            if offset.shape != (2,) or np.any(np.abs(offset) > TARGET_RANGE + _TOLERANCE):
                raise ValueError(
                    f"fixed_goal_offset must be an XY offset within ±{TARGET_RANGE} m of the gripper's "
                    f"start (the inner env's goal square), got {fixed_goal_offset!r}"
                )
        self.fixed_goal_offset = None if fixed_goal_offset is None else tuple(float(v) for v in fixed_goal_offset)
        super().__init__(max_episode_steps, render_mode, width, height)

    # --- the goal and start regions -------------------------------------------------------------------

    @property
    def region_centre(self) -> np.ndarray:
        """The gripper's initial XY position, the centre of both the goal and the object-start squares."""
        return self._inner.initial_gripper_xpos[:2].copy()

    @property
    def table_height(self) -> float:
        """Height of the object's centre resting on the table; every goal has this z."""
        return float(self._inner.height_offset)

    def goals_from_offsets(self, offsets: np.ndarray) -> np.ndarray:
        """XY offsets from ``region_centre``, shape (..., 2) -> goals on the table plane, shape (..., 3)."""
        offsets = np.asarray(offsets, dtype=np.float64)
        if offsets.shape[-1:] != (2,):
            raise ValueError(f"goal offsets must have a last axis of size 2 (XY), got shape {offsets.shape}")
        height = np.full(offsets.shape[:-1] + (1,), self.table_height)
        return np.concatenate([self.region_centre + offsets, height], axis=-1)

    def starts_from_offsets(self, offsets: np.ndarray) -> np.ndarray:
        """XY offsets from ``region_centre``, shape (..., 2) -> object start XY (``start_state``), (..., 2)."""
        offsets = np.asarray(offsets, dtype=np.float64)
        if offsets.shape[-1:] != (2,):
            raise ValueError(f"start offsets must have a last axis of size 2 (XY), got shape {offsets.shape}")
        return self.region_centre + offsets

    def sample_start_states(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """``n`` object start XY positions from the inner env's start distribution, shape (n, 2)."""
        return self.starts_from_offsets(sample_start_offsets(n, rng))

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
        goal = self._checked_goal(options["goal"]) if "goal" in options else None
        start = self._checked_start(options["start_state"]) if "start_state" in options else None
        observation, _ = self._inner.reset(seed=seed)
        if start is not None:
            model, data = self._inner.model, self._inner.data
            qpos = self._inner._utils.get_joint_qpos(model, data, _OBJECT_JOINT).copy()
            qpos[:2] = start
            self._inner._utils.set_joint_qpos(model, data, _OBJECT_JOINT, qpos)
            self._inner._mujoco.mj_forward(model, data)
        if goal is None and self.fixed_goal_offset is not None:
            goal = self.goals_from_offsets(np.array(self.fixed_goal_offset))
        if goal is not None:
            self._inner.goal = goal
        if start is not None or goal is not None:
            observation = self._inner._get_obs()
        self._last_observation = observation
        self._steps = 0
        return self._observation(), self._info()

    def _checked_start(self, value: Any) -> np.ndarray:
        start = np.asarray(value, dtype=np.float64)
        if start.shape != (2,) or not np.all(np.isfinite(start)):
            raise ValueError(f"reset option 'start_state' must be a finite object XY position (2-D), got {value!r}")
        offset = start - self.region_centre
        if (
            np.any(np.abs(offset) > OBJECT_RANGE + _TOLERANCE)
            or np.linalg.norm(offset) < MIN_START_DISTANCE - _TOLERANCE
        ):
            raise ValueError(
                f"reset option 'start_state' {start.tolist()} is outside the object start region: within "
                f"±{OBJECT_RANGE} m per axis of {self.region_centre.tolist()} and at least {MIN_START_DISTANCE} m from it"
            )
        return start


def __getattr__(name: str) -> type:
    return deprecated_alias(__name__, name, {"FetchPushTask": FetchPushEnv})  # the old name, for one release
