"""Ant, full-state goal: the ODAC Ant task (thesis Fig 2.4, Tables 2.1 and B.1; App. B.4.1).

The thesis builds it from Gym's Ant-v3 with three changes: gear 120 instead of 150, no contact forces in the
state, and no termination (episodes end at the time limit only). Here the model is gymnasium's own MuJoCo Ant
asset (``gymnasium/envs/mujoco/assets/ant.xml``, the Ant-v3/v5 body), read and modified at construction: every
motor's gear is set to 120, and the integrator and timestep are set to the authors' RK4 and 0.01 s (the asset
already has those); one step is 5 physics steps (frame skip 5, as the authors' and Gym's), so 0.05 s. The
model is simulated with ``mujoco`` directly instead of through gymnasium's ``AntEnv``, which only adds the
forward-running reward, contact forces and termination that this task removes.

Spaces (float64 observations):

* ``observation`` (23-D): torso XYZ (3), torso orientation quaternion (w, x, y, z; 4), the 8 joint angles,
  the 8 joint angular velocities; i.e. ``qpos`` and ``qvel[6:]``. The torso's linear and angular velocities
  are not in it: the thesis's 23 dimensions list only joint velocities.
* ``achieved_goal`` / ``desired_goal`` (15-D): the pose, ``qpos`` = torso XYZ, quaternion, joint angles.
  The thesis names "XYZ, orientation, and joint angles" and says goals are full states; velocities are left
  out of the goal ([AMBIG] in the thesis) because the authors' goals were 15-D qposes. Joint order: hip and
  ankle of legs 1 to 4 (front left, front right, back, right back), as the asset's bodies.
* Action (8-D): motor commands in [−1, 1] (torques of up to 120 after the gear), in the asset's actuator
  order (hip_4, ankle_4, hip_1, ankle_1, hip_2, ankle_2, hip_3, ankle_3); MuJoCo clamps commands to the range.

Reward: −‖achieved − desired‖ over the 15 goal dimensions (the SAC oracle's hand-crafted reward), on the raw
quaternion (q and −q are not identified; MuJoCo's integration keeps the sign continuous). Success ([NS]):
goal-space distance below 0.5 (for instance the torso 0.35 m off in XY with every joint within 0.1 rad).
``goal_distance`` also reports ``position``, the torso's XY distance, as a diagnostic. Horizon 100; no
termination, also not when the ant flips over.

Start ([NS] beyond "based on Ant-v3"): Ant-v3's reset, unchanged in distribution: the asset's nominal pose
(torso at (0, 0, 0.75), upright, all joints at 0) plus U(−0.1, 0.1) on every ``qpos`` coordinate and
0.1·N(0, 1) on every ``qvel`` coordinate, drawn from the env's seeded generator in that order. The perturbed
quaternion is renormalised so the start is a valid pose (MuJoCo would normalise it at the first step anyway).

Desired outcome: the thesis's goal "5 meters down and to the right of the initial position" (image
coordinates, exact offset [NS]) is read as +5 m in x and −5 m in y (a view from above with x to the right and
y up), 7.07 m from the start, at the corner of the authors' 5×5 goal set. The pose is not invented but reached
by the physics, as the authors' goals were: the ant is placed at (5, −5), upright, hips at 0 and ankles at
the end of their range nearest 0 (the bend a resting ant's weight pushes them to), 0.45 m high, and falls
with zero torques until it is at rest (every velocity below 1e-4 for 10 consecutive steps). Dropping the
asset's nominal pose there instead reaches the same pose (to 1e-13), only slower (~280 steps instead of ~15).
It is computed at construction (milliseconds) and is about (5, −5, 0.372), upright, hips 0, ankles ±30°. It is
fixed: every reset without a ``goal`` option has this goal, whatever the seed (only the start is random).

``sample_goals`` (relabelling, the Fig B.2 "uniform goals" variant): physically reached rest poses over the
XY square [−6, 6]² (which holds the start, the goal and, roughly, the authors' pool's XY range), uniform in
position and yaw. The authors drew from 15,000 presampled poses; a cheaper equivalent is used: 64 rest
postures are settled once at the origin (hips uniform in their range from a fixed seed, then the same drop as
the goal's), and a goal is one of them translated to a uniform XY and turned by a uniform yaw. The physics on
a flat floor under vertical gravity is unchanged by horizontal translations and turns about the vertical, so
each such goal is itself a rest pose. The postures are generated on the first call.

Reset options: ``goal`` (15-D pose, finite, unit quaternion) replaces the desired outcome; ``start_state`` is
a 15-D pose (started at rest) or a 29-D ``qpos`` + ``qvel`` (MuJoCo's full state), started without noise.
Rendering (``rgb_array``) uses MuJoCo's renderer with the asset's tracking camera (headless backend:
``envs/headless_gl.py``).
"""

from __future__ import annotations

import xml.etree.ElementTree as ElementTree
from pathlib import Path
from typing import Any

import gymnasium as gym
import gymnasium.envs.mujoco
import mujoco
import numpy as np

from .core import GoalTask
from .renderers import ModelCamera

ASSET = Path(gymnasium.envs.mujoco.__file__).parent / "assets" / "ant.xml"  # Gym's Ant-v3/v5 model
GEAR = 120.0  # thesis: reduced from Ant-v3's 150
TIMESTEP = 0.01  # the authors' model (and the asset's)
FRAME_SKIP = 5  # physics steps per env step, as the authors' and Gym's Ant
RESET_NOISE_SCALE = 0.1  # Ant-v3's reset_noise_scale
GOAL_OFFSET = (5.0, -5.0)  # "5 meters down and to the right" of the start; exact vector [NS]
SUCCESS_DISTANCE = 0.5  # goal-space distance; [NS] in the thesis
GOAL_REGION_HALF_EXTENT = 6.0  # sample_goals: torso XY uniform in [−6, 6]²
REST_POSTURES = 64  # postures behind sample_goals
REST_POSTURE_SEED = 2024  # fixed seed of their hip angles
DROP_HEIGHT = 0.45  # torso height a pose is dropped from; the ant rests at about 0.372
REST_SPEED = 1e-4  # at rest: every |qvel| below this ...
REST_STEPS = 10  # ... for this many consecutive env steps
MAX_SETTLE_STEPS = 1000  # 50 s of simulated time; a drop that does not come to rest is an error
POSE_DIM = 15  # qpos: torso XYZ, quaternion, 8 joint angles
STATE_DIM = 29  # qpos + qvel
OBSERVATION_DIM = 23  # qpos + the 8 joint velocities
_QUATERNION = slice(3, 7)
_HIPS = slice(7, 15, 2)  # qpos indices of hip_1..hip_4
_ANKLES = slice(8, 15, 2)  # qpos indices of ankle_1..ankle_4
_UNIT_TOLERANCE = 1e-6


def asset_root(gear: float = GEAR, timestep: float = TIMESTEP) -> ElementTree.Element:
    """Gym's Ant asset as XML with ``gear`` on every motor, RK4 and ``timestep``, for tasks that add to the scene
    (LEAP's ant adds its walls)."""
    root = ElementTree.fromstring(ASSET.read_text())
    option = root.find("option")
    assert option is not None, "the Ant asset sets its physics in an <option> element"
    option.attrib.update(integrator="RK4", timestep=str(timestep))
    for motor in root.iter("motor"):
        motor.set("gear", str(gear))
    return root


def walled_model(
    root: ElementTree.Element, walls: np.ndarray, height: float, camera: str, camera_height: float
) -> mujoco.MjModel:
    """The Ant asset ``root`` with one box geom per wall (``walls``: (n, 2, 2) rows of centre XY and half size XY,
    ``height`` high, standing on the floor) and a fixed camera ``camera`` looking straight down from
    ``camera_height`` (+y up in the image), compiled."""
    world = root.find("worldbody")
    assert world is not None, "the Ant asset has a <worldbody>"
    for index, ((x, y), (half_x, half_y)) in enumerate(walls):
        # conaffinity 1: the ant's geoms (contype 1, conaffinity 0) collide with it, as with the floor.
        ElementTree.SubElement(
            world,
            "geom",
            name=f"wall_{index}",
            type="box",
            conaffinity="1",
            contype="1",
            pos=f"{x} {y} {height / 2}",
            size=f"{half_x} {half_y} {height / 2}",
            rgba="0.7 0.5 0.3 1",
        )
    ElementTree.SubElement(world, "camera", name=camera, mode="fixed", pos=f"0 0 {camera_height}", xyaxes="1 0 0 0 1 0")
    return mujoco.MjModel.from_xml_string(ElementTree.tostring(root, encoding="unicode"))


def build_model(gear: float = GEAR) -> mujoco.MjModel:
    """Gym's Ant asset with the authors' physics: ``gear`` on every motor (120 here, 30 for TDM's ant), RK4,
    timestep 0.01."""
    return mujoco.MjModel.from_xml_string(ElementTree.tostring(asset_root(gear), encoding="unicode"))


def rest_placement(model: mujoco.MjModel, xy: np.ndarray, hips: np.ndarray) -> np.ndarray:
    """A pose to drop: torso at ``xy`` and ``DROP_HEIGHT``, upright, yaw 0, the given hip angles, and each
    ankle at the end of its range nearest 0, where a resting ant's weight holds it."""
    qpos = model.qpos0.copy()
    qpos[:2], qpos[2], qpos[_QUATERNION], qpos[_HIPS] = xy, DROP_HEIGHT, (1.0, 0.0, 0.0, 0.0), hips
    ankle_ranges = model.jnt_range[[model.joint(f"ankle_{leg}").id for leg in range(1, 5)]]
    qpos[_ANKLES] = np.where(
        np.abs(ankle_ranges[:, 0]) < np.abs(ankle_ranges[:, 1]), ankle_ranges[:, 0], ankle_ranges[:, 1]
    )
    return qpos


def settle(model: mujoco.MjModel, data: mujoco.MjData, qpos: np.ndarray) -> np.ndarray:
    """Release the ant at ``qpos`` with zero velocity and torques, simulate until it rests; the resting qpos."""
    mujoco.mj_resetData(model, data)  # also clears the solver's warm start: the result depends on qpos only
    data.qpos[:] = qpos
    mujoco.mj_forward(model, data)
    calm = 0
    for _ in range(MAX_SETTLE_STEPS):
        mujoco.mj_step(model, data, nstep=FRAME_SKIP)
        calm = calm + 1 if np.abs(data.qvel).max() < REST_SPEED else 0
        if calm >= REST_STEPS:
            return data.qpos.copy()
    raise RuntimeError(
        f"the ant dropped at {np.round(qpos, 3).tolist()} did not come to rest in {MAX_SETTLE_STEPS} steps"
    )


def turn_and_place(poses: np.ndarray, yaw: np.ndarray, xy: np.ndarray) -> np.ndarray:
    """Rest poses (n, 15) turned by ``yaw`` (n,) about the vertical and moved to torso XY ``xy`` (n, 2)."""
    poses = np.array(poses, dtype=np.float64)
    half = 0.5 * np.asarray(yaw, dtype=np.float64)
    w, x, y, z = np.moveaxis(poses[..., _QUATERNION], -1, 0)
    c, s = np.cos(half), np.sin(half)
    # (c, 0, 0, s) ⊗ (w, x, y, z): the world-frame yaw applied after the pose's own orientation.
    poses[..., _QUATERNION] = np.stack([c * w - s * z, c * x - s * y, c * y + s * x, c * z + s * w], axis=-1)
    poses[..., :2] = xy
    return poses


def torso_up(poses: np.ndarray) -> np.ndarray:
    """World z of the torso's up axis (1 upright, below 0 flipped over), from poses (..., 15)."""
    x, y = np.asarray(poses)[..., 4], np.asarray(poses)[..., 5]
    return 1.0 - 2.0 * (x**2 + y**2)


class AntTask(GoalTask):
    """What the thesis's ant tasks share (this one, the Skew-Fit labyrinth): an Ant ``model`` and ``data``, Ant-v3's
    noisy start around ``nominal_start`` or a checked ``start_state`` (``_checked_start``), motor-command steps of
    ``FRAME_SKIP`` physics steps, and ``rgb_array`` rendering from the model camera ``render_camera``."""

    model: mujoco.MjModel
    data: mujoco.MjData
    nominal_start: np.ndarray
    render_camera: str
    width: int
    height: int
    camera: ModelCamera  # render_camera's frames

    def _start(self, options: dict[str, Any]) -> None:
        """Put the ant at the episode's start: ``options["start_state"]`` if given, else Ant-v3's reset noise."""
        if "start_state" in options:
            qpos, qvel = self._checked_start(options["start_state"])
        else:  # Ant-v3's reset noise, in its order: positions, then velocities
            qpos = self.nominal_start + self.np_random.uniform(-RESET_NOISE_SCALE, RESET_NOISE_SCALE, self.model.nq)
            qvel = RESET_NOISE_SCALE * self.np_random.standard_normal(self.model.nv)
            qpos[_QUATERNION] /= np.linalg.norm(qpos[_QUATERNION])
        mujoco.mj_resetData(self.model, self.data)  # no solver warm start carried over from the last episode
        self.data.qpos[:], self.data.qvel[:] = qpos, qvel
        mujoco.mj_forward(self.model, self.data)
        self._steps = 0

    def _checked_start(self, value: Any) -> tuple[np.ndarray, np.ndarray]:
        """A ``start_state`` option as (qpos, qvel), checked: a finite pose (started at rest) or pose + velocity,
        with a unit quaternion."""
        state = np.asarray(value, dtype=np.float64)
        if state.shape not in ((POSE_DIM,), (STATE_DIM,)) or not np.all(np.isfinite(state)):
            raise ValueError(
                f"reset option 'start_state' must be a finite {POSE_DIM}-D pose (qpos, started at rest) "
                f"or a {STATE_DIM}-D qpos + qvel, got {value!r}"
            )
        pose = state[:POSE_DIM]
        if abs(np.linalg.norm(pose[_QUATERNION]) - 1.0) > _UNIT_TOLERANCE:
            raise ValueError(
                f"reset option 'start_state' must hold a unit quaternion at indices 3-6, got "
                f"{pose[_QUATERNION].tolist()}"
            )
        velocity = state[POSE_DIM:] if len(state) == STATE_DIM else np.zeros(self.model.nv)
        return pose.copy(), velocity.copy()

    def step(self, action: Any):
        action = np.asarray(action, dtype=np.float64)
        if action.shape != self.action_space.shape or not np.all(np.isfinite(action)):
            raise ValueError(
                f"action must be a finite array of shape {self.action_space.shape} (motor commands "
                f"in [-1, 1], clamped by MuJoCo), got {action!r}"
            )
        self.data.ctrl[:] = action
        mujoco.mj_step(self.model, self.data, nstep=FRAME_SKIP)
        return self._step_result()

    def render(self) -> np.ndarray | None:
        return self.camera.frame(self.data) if self.render_mode == "rgb_array" else None

    def close(self) -> None:
        self.camera.close()


class AntFullStateEnv(AntTask):
    """Gym's Ant with gear 120, no contact forces and no termination; the goal is a full 15-D rest pose."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": int(round(1.0 / (TIMESTEP * FRAME_SKIP)))}
    render_camera = "track"  # the asset's camera that follows the torso

    def __init__(
        self, max_episode_steps: int, render_mode: str | None = None, width: int = 480, height: int = 480
    ) -> None:
        self._set_episode_settings(max_episode_steps, render_mode)
        self._set_frame_size(width, height)
        self.model = build_model()
        self.data = mujoco.MjData(self.model)
        pose = gym.spaces.Box(-np.inf, np.inf, shape=(POSE_DIM,), dtype=np.float64)
        self.observation_space = gym.spaces.Dict(
            {
                "observation": gym.spaces.Box(-np.inf, np.inf, shape=(OBSERVATION_DIM,), dtype=np.float64),
                "achieved_goal": pose,
                "desired_goal": pose,
            }
        )
        self.action_space = gym.spaces.Box(-1.0, 1.0, shape=(self.model.nu,), dtype=np.float32)
        self.nominal_start = self.model.qpos0.copy()  # Ant-v3's init_qpos, before the reset noise
        goal_drop = rest_placement(self.model, np.array(GOAL_OFFSET), np.zeros(4))
        self.desired_goal = settle(self.model, self.data, goal_drop)
        self._rest_postures: np.ndarray | None = None  # sample_goals' pool, settled on first use
        self.camera = ModelCamera(self.model, self.render_camera, self.height, self.width)
        self._goal = self.desired_goal.copy()
        self._steps = 0
        mujoco.mj_resetData(self.model, self.data)  # the nominal pose until the first reset
        mujoco.mj_forward(self.model, self.data)

    # --- the goal distribution ------------------------------------------------------------------------

    @property
    def rest_postures(self) -> np.ndarray:
        """(64, 15) rest poses at the origin with random hip angles (fixed seed), behind ``sample_goals``."""
        if self._rest_postures is None:
            rng = np.random.default_rng(REST_POSTURE_SEED)
            hip_ranges = self.model.jnt_range[[self.model.joint(f"hip_{leg}").id for leg in range(1, 5)]]
            data = mujoco.MjData(self.model)  # not the episode's data: sampling must not disturb an episode
            self._rest_postures = np.array(
                [
                    settle(self.model, data, rest_placement(self.model, np.zeros(2), rng.uniform(*hip_ranges.T)))
                    for _ in range(REST_POSTURES)
                ]
            )
        return self._rest_postures.copy()

    # --- GoalTask contract ----------------------------------------------------------------------------

    def compute_reward(self, achieved_goal: np.ndarray, desired_goal: np.ndarray, info: Any) -> np.ndarray:
        return -self.goal_distance(achieved_goal, desired_goal)["distance"]

    def goal_distance(self, achieved_goal: np.ndarray, desired_goal: np.ndarray) -> dict[str, np.ndarray]:
        difference = np.asarray(achieved_goal, dtype=np.float64) - np.asarray(desired_goal, dtype=np.float64)
        if difference.shape[-1:] != (POSE_DIM,):
            raise ValueError(
                f"goals must have a last axis of size {POSE_DIM} (the ant's qpos: torso XYZ, "
                f"quaternion, 8 joint angles), got shape {difference.shape}"
            )
        return {
            "distance": np.linalg.norm(difference, axis=-1),
            "position": np.linalg.norm(difference[..., :2], axis=-1),
        }  # torso XY, a diagnostic

    def sample_goals(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """``n`` rest poses uniform in torso XY over [−6, 6]² and in yaw (see the module docstring), (n, 15)."""
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 0:
            raise ValueError(f"n must be a non-negative integer, got {n!r}")
        postures = self.rest_postures[rng.integers(0, REST_POSTURES, size=int(n))]
        yaw = rng.uniform(-np.pi, np.pi, size=int(n))
        xy = rng.uniform(-GOAL_REGION_HALF_EXTENT, GOAL_REGION_HALF_EXTENT, size=(int(n), 2))
        return turn_and_place(postures, yaw, xy)

    def evaluation_state(self) -> dict[str, np.ndarray]:
        return {"achieved_goal": self.data.qpos.copy(), "desired_goal": self._goal.copy()}

    # --- Gymnasium API --------------------------------------------------------------------------------

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        options = self._reset_options(options)
        self._goal = self._checked_pose(options["goal"], "goal") if "goal" in options else self.desired_goal.copy()
        self._start(options)
        return self._observation(), self._info()

    def _checked_pose(self, value: Any, name: str) -> np.ndarray:
        pose = np.asarray(value, dtype=np.float64)
        if pose.shape != (POSE_DIM,) or not np.all(np.isfinite(pose)):
            raise ValueError(
                f"reset option {name!r} must be a finite {POSE_DIM}-D pose (torso XYZ, quaternion "
                f"w, x, y, z, 8 joint angles), got {value!r}"
            )
        if abs(np.linalg.norm(pose[_QUATERNION]) - 1.0) > _UNIT_TOLERANCE:
            raise ValueError(
                f"reset option {name!r} must hold a unit quaternion at indices 3-6, got "
                f"{pose[_QUATERNION].tolist()} (norm {np.linalg.norm(pose[_QUATERNION]):.6g})"
            )
        return pose.copy()

    def _checked_start(self, value: Any) -> tuple[np.ndarray, np.ndarray]:
        state = np.asarray(value, dtype=np.float64)
        if state.shape not in ((POSE_DIM,), (STATE_DIM,)):
            raise ValueError(
                f"reset option 'start_state' must be a {POSE_DIM}-D pose (qpos, started at rest) or a "
                f"{STATE_DIM}-D qpos + qvel, got shape {state.shape}"
            )
        pose = self._checked_pose(state[:POSE_DIM], "start_state")
        velocity = state[POSE_DIM:] if state.shape == (STATE_DIM,) else np.zeros(self.model.nv)
        if not np.all(np.isfinite(velocity)):
            raise ValueError(f"reset option 'start_state' must have finite velocities, got {velocity.tolist()}")
        return pose, velocity

    def _observation(self) -> dict[str, np.ndarray]:
        qpos = self.data.qpos.copy()
        return {
            "observation": np.concatenate([qpos, self.data.qvel[6:]]),
            "achieved_goal": qpos,
            "desired_goal": self._goal.copy(),
        }

    def _info(self) -> dict[str, Any]:
        distance = self.goal_distance(self.data.qpos, self._goal)["distance"]
        return {"is_success": bool(distance < SUCCESS_DISTANCE)}
