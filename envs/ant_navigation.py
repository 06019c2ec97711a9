"""Ant Navigation: LEAP's ant around a long wall (thesis §4.2.2, App. D.2.2; Figs 4.8, D.7).

The thesis: a narrow room of 7.5 × 18 units with a long central wall 1.5 units thick; the ant (radius about 0.75)
has its gear ratio reduced to 10; its state is position, orientation as Euler angles, joint angles and the
velocities of these; Tmax 600; the distance is the 2-D position distance plus the orientation difference to the
target orientation; success is being within 1.5 units of the goal; the hard evaluation goes from one corner to the
other side around the wall (``benchmark/ant_navigation.py``). LEAP's ant is not the suite's other ants (ODAC's
gear 120, TDM's 30): it shares only the body, Gym's Ant asset (``ant_full_state.asset_root``).

Choices where the thesis is silent ([NS]):

* **Room and wall**: the room is x ∈ [−3.75, 3.75], y ∈ [−9, 9], closed by outer wall boxes; the central wall is
  x ∈ [−0.75, 0.75], y ∈ [−6, 9]: it meets the top wall, so the only way from one side to the other is around its
  bottom end (3 units of free floor below it). Walls 2 units high (far above the torso). These are the authors'
  numbers (their released code); the thesis gives only the sizes above.
* **Physics**: RK4, timestep 0.03 s, 5 physics steps per env step (0.15 s; the authors'), gear 10 on every motor
  with control range [−1, 1]. The asset's other parameters are Gym's.
* **State** (``observation``, 28-D, float64): torso XYZ (3), Euler angles roll, pitch, yaw (3; R = Rz(yaw)
  Ry(pitch) Rx(roll), yaw in (−π, π]), the 8 joint angles, then ``qvel`` (14: torso linear velocity, angular
  velocity, joint velocities). The authors encoded each angle as its cosine and sine (31-D); the thesis says
  Euler angles, so they are given as angles.
* **Goals** (``achieved_goal`` / ``desired_goal``): the full 28-D state, as LEAP's planner (and its VAE) work on
  full ant states. Goals of ``sample_goals`` (relabelling, the default goal of a reset) are the ant's rest pose
  (upright, yaw 0, hips 0, ankles at rest; settled by the physics once, as ``ant_full_state``'s goals), at zero
  velocity, with torso XY uniform over the floor at least 0.75 (the ant's radius) from every wall: the thesis's
  VAE data, "valid positions in the maze with fixed orientation and joint angles".
* **Distance** (``goal_distance``): ``distance`` = ``position`` (torso XY distance) + ``orientation``, the angle
  of the rotation between the torso's orientation and the goal's (radians, in [0, π]). [AMBIG] "the orientation
  difference" could also be a per-angle difference of the Euler angles; the rotation angle is chosen because it does
  not depend on the Euler convention nor jump at ±π. The reward is −distance. **Success**: ``position`` below 1.5
  (the thesis's "within 1.5 units of the goal", read as the torso's XY, as the authors' ``xy-success``).
* **Training starts** (every reset without ``start_state``): the rest pose at a uniform free XY (same region as the
  goals), turned by a uniform quarter turn (the authors' yaw ∈ {0°, ±90°, 180°}), at rest.
* No termination, also not when the ant flips over.

Reset options: ``goal``, a finite 28-D state with its torso XY on the free floor (not in a wall nor outside the
room); ``start_state``, a 15-D ``qpos`` (started at rest) or 29-D ``qpos`` + ``qvel``, with a unit quaternion and the
torso centre at least its radius (0.25) from every wall. Rendering (``rgb_array``) looks straight down on the room.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import mujoco
import numpy as np

from .ant_full_state import FRAME_SKIP, AntTask, asset_root, rest_placement, settle, turn_and_place, walled_model
from .renderers import ModelCamera

GEAR = 10.0  # thesis: reduced to 10
TIMESTEP = 0.03  # the authors' (0.15 s per env step); [NS] in the thesis
ROOM_HALF_SIZE = (3.75, 9.0)  # thesis: 7.5 × 18
WALL_HALF_THICKNESS = 0.75  # thesis: the central wall is 1.5 thick
CENTRAL_WALL = ((0.0, 1.5), (WALL_HALF_THICKNESS, 7.5))  # centre, half size: y ∈ [−6, 9] (the authors')
OUTER_THICKNESS = 1.0
WALL_HEIGHT = 2.0
ANT_RADIUS = 0.75  # thesis: "about 0.75"; goals and training starts keep this far from the walls
TORSO_RADIUS = 0.25  # the asset's torso sphere: a start closer to a wall than this overlaps it
SUCCESS_DISTANCE = 1.5  # thesis: within 1.5 units (torso XY)
OBSERVATION_DIM = 28  # XYZ, 3 Euler angles, 8 joint angles, 14 velocities
GOAL_DIM = OBSERVATION_DIM
_EULER = slice(3, 6)

_ROOM_X, _ROOM_Y = ROOM_HALF_SIZE
_OUTER_HALF = OUTER_THICKNESS / 2
# Wall boxes as (centre XY, half size XY): the central wall, then the outer walls around the room.
WALLS = np.array(
    [
        CENTRAL_WALL,
        ((0.0, _ROOM_Y + _OUTER_HALF), (_ROOM_X + OUTER_THICKNESS, _OUTER_HALF)),
        ((0.0, -_ROOM_Y - _OUTER_HALF), (_ROOM_X + OUTER_THICKNESS, _OUTER_HALF)),
        ((_ROOM_X + _OUTER_HALF, 0.0), (_OUTER_HALF, _ROOM_Y)),
        ((-_ROOM_X - _OUTER_HALF, 0.0), (_OUTER_HALF, _ROOM_Y)),
    ]
)
REST_SETTLE_XY = (-2.25, 0.0)  # where the rest pose is settled once: open floor left of the wall


def wall_clearance(xy: np.ndarray) -> np.ndarray:
    """Distance from XY points (..., 2) to the nearest wall box (0 inside one, and outside the room), batched."""
    xy = np.asarray(xy, dtype=np.float64)
    offset = np.abs(xy[..., None, :] - WALLS[:, 0]) - WALLS[:, 1]
    in_room = np.all(np.abs(xy) <= ROOM_HALF_SIZE, axis=-1)
    return np.where(in_room, np.linalg.norm(np.maximum(offset, 0.0), axis=-1).min(axis=-1), 0.0)


def euler_from_quaternion(quaternion: np.ndarray) -> np.ndarray:
    """Roll, pitch, yaw (..., 3) of unit quaternions w, x, y, z (..., 4), with R = Rz(yaw) Ry(pitch) Rx(roll)."""
    w, x, y, z = np.moveaxis(np.asarray(quaternion, dtype=np.float64), -1, 0)
    roll = np.arctan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x**2 + y**2))
    pitch = np.arcsin(np.clip(2.0 * (w * y - z * x), -1.0, 1.0))
    yaw = np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y**2 + z**2))
    return np.stack([roll, pitch, yaw], axis=-1)


def quaternion_from_euler(euler: np.ndarray) -> np.ndarray:
    """The unit quaternions w, x, y, z (..., 4) of roll, pitch, yaw (..., 3); inverse of ``euler_from_quaternion``."""
    half = 0.5 * np.asarray(euler, dtype=np.float64)
    (cr, cp, cy), (sr, sp, sy) = np.moveaxis(np.cos(half), -1, 0), np.moveaxis(np.sin(half), -1, 0)
    return np.stack(
        [
            cr * cp * cy + sr * sp * sy,
            sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy,
        ],
        axis=-1,
    )


def rotation_angle(euler_a: np.ndarray, euler_b: np.ndarray) -> np.ndarray:
    """Angle (radians, [0, π]) of the rotation between two orientations given as Euler angles, batched."""
    dot = np.abs(np.sum(quaternion_from_euler(euler_a) * quaternion_from_euler(euler_b), axis=-1))
    return 2.0 * np.arccos(np.clip(dot, 0.0, 1.0))


def state_from_qpos(qpos: np.ndarray, qvel: np.ndarray) -> np.ndarray:
    """The 28-D state (module docstring) of ``qpos`` (..., 15) and ``qvel`` (..., 14)."""
    qpos = np.asarray(qpos, dtype=np.float64)
    return np.concatenate([qpos[..., :3], euler_from_quaternion(qpos[..., 3:7]), qpos[..., 7:], qvel], axis=-1)


def build_model() -> mujoco.MjModel:
    """Gym's Ant with gear 10, RK4 at 0.03 s, the room's wall boxes and an overhead camera ``room``."""
    return walled_model(asset_root(GEAR, TIMESTEP), WALLS, WALL_HEIGHT, "room", 2.6 * _ROOM_Y)


class AntNavigationEnv(AntTask):
    """LEAP's gear-10 ant in the 7.5 × 18 room with the long wall; the goal is a full 28-D state."""

    coverage_dims = (0, 1)  # the torso XY
    metadata = {"render_modes": ["rgb_array"], "render_fps": int(round(1.0 / (TIMESTEP * FRAME_SKIP)))}
    render_camera = "room"

    def __init__(
        self, max_episode_steps: int, render_mode: str | None = None, width: int = 480, height: int = 480
    ) -> None:
        self._set_episode_settings(max_episode_steps, render_mode)
        self._set_frame_size(width, height)
        self.model = build_model()
        self.data = mujoco.MjData(self.model)
        state = gym.spaces.Box(-np.inf, np.inf, shape=(OBSERVATION_DIM,), dtype=np.float64)
        self.observation_space = gym.spaces.Dict({"observation": state, "achieved_goal": state, "desired_goal": state})
        self.action_space = gym.spaces.Box(-1.0, 1.0, shape=(self.model.nu,), dtype=np.float32)
        self.rest_pose = settle(
            self.model, self.data, rest_placement(self.model, np.array(REST_SETTLE_XY), np.zeros(4))
        )
        self.nominal_start = self.rest_pose.copy()
        self.camera = ModelCamera(self.model, self.render_camera, self.height, self.width)
        self._goal = self.goal_at(np.array([REST_SETTLE_XY]))[0]
        self._steps = 0
        self.data.qpos[:] = self.nominal_start
        mujoco.mj_forward(self.model, self.data)

    # --- poses ----------------------------------------------------------------------------------------

    def poses_at(self, xy: np.ndarray, yaw: np.ndarray | None = None) -> np.ndarray:
        """The rest pose (15-D ``qpos``) with its torso at each of ``xy`` (n, 2), turned by ``yaw`` (n,; default 0)."""
        xy = np.asarray(xy, dtype=np.float64)
        turn = np.zeros(len(xy)) if yaw is None else np.asarray(yaw, dtype=np.float64)
        return turn_and_place(np.broadcast_to(self.rest_pose, (len(xy), len(self.rest_pose))), turn, xy)

    def goal_at(self, xy: np.ndarray) -> np.ndarray:
        """Goal states (n, 28): the rest pose at rest, yaw 0, its torso at each of ``xy`` (n, 2)."""
        return state_from_qpos(self.poses_at(xy), np.zeros((len(xy), self.model.nv)))

    def free_points(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """``n`` XY points uniform over the floor at least ``ANT_RADIUS`` from every wall, (n, 2)."""
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 0:
            raise ValueError(f"n must be a non-negative integer, got {n!r}")
        points = np.empty((0, 2))
        while len(points) < n:  # about 60% of the room is kept
            candidates = rng.uniform(-np.array(ROOM_HALF_SIZE), ROOM_HALF_SIZE, size=(2 * int(n) + 8, 2))
            points = np.concatenate([points, candidates[wall_clearance(candidates) >= ANT_RADIUS]])
        return points[: int(n)]

    # --- GoalTask contract ----------------------------------------------------------------------------

    def compute_reward(self, achieved_goal: np.ndarray, desired_goal: np.ndarray, info: Any) -> np.ndarray:
        return -self.goal_distance(achieved_goal, desired_goal)["distance"]

    def goal_distance(self, achieved_goal: np.ndarray, desired_goal: np.ndarray) -> dict[str, np.ndarray]:
        achieved, desired = np.asarray(achieved_goal, dtype=np.float64), np.asarray(desired_goal, dtype=np.float64)
        if achieved.shape[-1:] != (GOAL_DIM,) or desired.shape[-1:] != (GOAL_DIM,):
            raise ValueError(
                f"goals must have a last axis of size {GOAL_DIM} (torso XYZ, Euler angles, joint angles, velocities), "
                f"got shapes {achieved.shape} and {desired.shape}"
            )
        position = np.linalg.norm(achieved[..., :2] - desired[..., :2], axis=-1)
        orientation = rotation_angle(achieved[..., _EULER], desired[..., _EULER])
        return {"distance": position + orientation, "position": position, "orientation": orientation}

    def sample_goals(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """``n`` rest-pose goals at uniform free XY (module docstring), (n, 28)."""
        return self.goal_at(self.free_points(n, rng))

    def evaluation_state(self) -> dict[str, np.ndarray]:
        return {"achieved_goal": self._state(), "desired_goal": self._goal.copy()}

    # --- Gymnasium API --------------------------------------------------------------------------------

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        options = self._reset_options(options)
        self._goal = (
            self._checked_goal(options["goal"]) if "goal" in options else self.sample_goals(1, self.np_random)[0]
        )
        if "start_state" not in options:  # training: the rest pose at a free XY, a uniform quarter turn
            xy = self.free_points(1, self.np_random)
            options["start_state"] = self.poses_at(xy, 0.5 * np.pi * self.np_random.integers(0, 4, size=1))[0]
        self._start(options)
        return self._observation(), self._info()

    def _checked_goal(self, value: Any) -> np.ndarray:
        goal = np.asarray(value, dtype=np.float64)
        if goal.shape != (GOAL_DIM,) or not np.all(np.isfinite(goal)):
            raise ValueError(
                f"reset option 'goal' must be a finite {GOAL_DIM}-D state (torso XYZ, roll, pitch, yaw, 8 joint "
                f"angles, 14 velocities), got {value!r}"
            )
        if wall_clearance(goal[:2]) <= 0.0:
            raise ValueError(
                f"reset option 'goal' puts the torso at {goal[:2].tolist()}, inside a wall or outside the room; "
                f"goals must lie on the floor x ∈ [-{_ROOM_X}, {_ROOM_X}], y ∈ [-{_ROOM_Y}, {_ROOM_Y}] outside the "
                f"central wall x ∈ [-{WALL_HALF_THICKNESS}, {WALL_HALF_THICKNESS}], y ∈ [-6, 9]"
            )
        return goal.copy()

    def _checked_start(self, value: Any) -> tuple[np.ndarray, np.ndarray]:
        pose, velocity = super()._checked_start(value)
        if wall_clearance(pose[:2]) < TORSO_RADIUS:
            raise ValueError(
                f"reset option 'start_state' puts the torso at {pose[:2].tolist()}, within {TORSO_RADIUS} of a wall "
                f"or outside the room x ∈ [-{_ROOM_X}, {_ROOM_X}], y ∈ [-{_ROOM_Y}, {_ROOM_Y}]; start it on the floor"
            )
        return pose, velocity

    def _state(self) -> np.ndarray:
        return state_from_qpos(self.data.qpos, self.data.qvel)

    def _observation(self) -> dict[str, np.ndarray]:
        state = self._state()
        return {"observation": state, "achieved_goal": state.copy(), "desired_goal": self._goal.copy()}

    def _info(self) -> dict[str, Any]:
        position = self.goal_distance(self._state(), self._goal)["position"]
        return {"is_success": bool(position < SUCCESS_DISTANCE)}
