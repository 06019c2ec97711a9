"""Sawyer Door: the state task under RIG's and Skew-Fit's Visual Door (thesis §3.1.2, App. C.2.4), in MuJoCo.

The thesis: the arm opens a door "by latching onto the handle" (RIG); the action is a 3-D hand displacement in
[−1, 1]³, the arm's space a 5 × 20 × 15 cm box and goal angles in [0, 0.83] rad; evaluation is the final
|goal angle − angle| in radians; horizon 100 (Skew-Fit). The scene follows the authors' multiworld
``SawyerDoorHookEnv`` (their released code) on goalbench's shared Sawyer scene (``goalbench.envs.sawyer_scene``):

* **Physics**: 0.003 s × 50 physics steps = 0.15 s per step and a stiffer mocap weld (``solref 0.005 1``), the
  authors' door settings; the action moves the hand by 0.02 m per unit per axis inside the hand box
  x ∈ [−0.1, 0.05], y ∈ [0.45, 0.65], z ∈ [0.1, 0.25] (their ``hand_low``/``hand_high``).
* **Door**: a 40 × 2 × 40 cm panel centred at (0, 0.725, 0.1) on a hinge about z at its +x edge (x = 0.21),
  range 0 to 60°, damping 0.1, in front of a cabinet; the table top is at z = −0.1, where the panel's lower
  edge is. The handle is a bar 6 cm in front of the panel (toward the robot) at z = 0.15, from x = −0.16 to
  0.06, on two posts. Opening swings the panel's free edge toward the robot. The panel's mass (3.2 kg) is
  that of the authors' panel at MuJoCo's default density (their model took inertia from the geoms).
* **Hook**: the authors' door arm has no gripper; its hand carries a hook. Here the claws are removed
  (``SawyerScene(claws=False)``) and the hand carries a bar 7 cm forward (+y) with a 6 cm tip hanging down at its
  end (``HOOK``). At the start the tip hangs just above the gap between handle and panel; two steps down and a
  pull toward the robot open the door (measured: 0.82 rad after 20 steps of (0.3, −1, 0)).
* **Start** (non-reset-free, the authors' ``SawyerDoorOpen-v0``): hand at (−0.05, 0.635, 0.225), door closed.
  ``reset_free=True`` is Skew-Fit's door (``SawyerDoorHookResetFreeEnv-v1``; registered as
  ``goalbench/SawyerDoorResetFree-v1`` and ``goalbench/VisualDoorResetFree-v1``): "the hand and door are not
  reset at the end of each trajectory", a reset only draws a new goal. Which resets carry the scene over:

  - ``reset()`` (``seed=None``) without a ``start_state``: the hand and the door stay where the last episode left
    them; only the goal is drawn anew, from the env's generator as it stands. This is the reset-free protocol.
  - ``reset(seed=...)``: a hard reset. The scene goes back to its start (or the ``start_state`` given), exactly as
    a freshly made env's first reset, so a seeded reset is reproducible whatever ran before it (Gymnasium's
    contract, which ``gymnasium.utils.env_checker.check_env`` checks).
  - any reset given a ``start_state`` (the evaluator's, seeded or not) puts the scene at that start, so both
    versions are evaluated alike.

  A training loop that keeps drawing a seed per episode and wants the reset-free protocol seeds the generator
  and resets unseeded: ``goalbench.envs.core.reset_for_next_episode`` does that (and is ``env.reset(seed=...)`` on
  every other task).
* **Goals** are presampled (the authors' ``door_goals.npy``; their ``set_to_goal`` is unimplemented because "the
  hand may be in the door"): ``drive_to_goals`` draws a target angle in [0, 0.83] and a target hand position in
  the hand box, *drives* the hooked hand until the door reaches the angle, lifts the hook off the handle, moves
  the hand to the target and records the state actually reached (the hand may push the door on its way). The
  training set (1,000 goals, ``sample_goals``) and the test set (100) are stored with their hashes
  (``goalbench.envs.goal_sets``). A goal image shows a stored state, reset to exactly (``view_start_for_goal``).
* **Reward**: −(|θ − θ_g| + ‖hand − hand_g‖), the authors' ``angle_diff_and_hand_distance``; ``goal_distance``
  names its parts ``angle`` (their ``angle_difference``) and ``hand`` (3-D).
* **Success** ([NS]): the total distance below 0.06 (the threshold of the authors' other Sawyer tasks; the
  evaluators' success). ``info`` also has ``angle_success``, the angle difference below 0.02 rad (theirs).
* **Randomness**: none in the dynamics; the seed draws each reset's goal from the training set when the
  evaluator does not pin one.

Observations (float64): ``observation`` = ``achieved_goal`` = (hand x, y, z, door angle); ``desired_goal`` the
goal's. Reset options ``goal`` and ``start_state``, both 4-D (hand inside its box, angle in the door's range):
the arm is driven to the start hand position with contacts off, then the door is set to the start angle and the
scene settles (``SawyerScene.reset``).
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import mujoco
import numpy as np

from .sawyer_scene import FRAME_SKIP, HandBox, PresampledGoalTask, SawyerScene, ViewCamera

TIMESTEP = 0.003  # the authors' door model: 0.15 s per control step
WELD_SOLREF = "0.005 1"
HAND_LOW = np.array([-0.1, 0.45, 0.1])
HAND_HIGH = np.array([0.05, 0.65, 0.25])
ACTION_SCALE = 0.02
MAX_GOAL_ANGLE = 0.83  # the thesis's goal angles, [0, 0.83] rad
DOOR_RANGE = (0.0, 1.0472)  # the hinge's range, 60 degrees
HAND_START = np.array([-0.05, 0.635, 0.225])
START_STATE = np.r_[HAND_START, 0.0]
GOAL_LOW = np.r_[HAND_LOW, 0.0]
GOAL_HIGH = np.r_[HAND_HIGH, MAX_GOAL_ANGLE]
ANGLE_SUCCESS = 0.02  # the authors' angle_success threshold, radians
SUCCESS_DISTANCE = 0.06  # on the total distance ([NS])
TABLE_TOP = -0.1
VIEW_CAMERA = ViewCamera((-0.2, 0.55, 0.6), 0.25, -60.0, 360.0)  # the authors' sawyer_door_env_camera_v0
HOOK = (
    HandBox("hook_bar", (0.0, 0.035, 0.0), (0.01, 0.035, 0.01)),
    HandBox("hook_tip", (0.0, 0.065, -0.03), (0.01, 0.01, 0.03)),
)
_DOOR_JOINT = "door_hinge"
_ANGLE_SLACK = 0.01  # the hinge's limit is soft: a door pushed shut rests a milliradian or so past it
_PANEL_MASS = 3.2  # 0.4 × 0.02 × 0.4 m at 1,000 kg/m³
_DOOR_XML = f"""
<body name="cabinet" pos="0 0.725 0.1">
  <geom name="cabinet" type="box" pos="0 0.21 0" size="0.22 0.2 0.22" rgba=".33 .2 .1 1"/>
</body>
<body name="door" pos="0 0.725 0.1">
  <joint name="{_DOOR_JOINT}" type="hinge" pos="0.21 0 0" axis="0 0 1" limited="true" range="{DOOR_RANGE[0]} {DOOR_RANGE[1]}"
         damping="0.1"/>
  <inertial pos="0 0 0" mass="{_PANEL_MASS}" diaginertia="{_PANEL_MASS / 12 * (0.02**2 + 0.4**2)} {_PANEL_MASS / 12 * 0.32} {_PANEL_MASS / 12 * (0.02**2 + 0.4**2)}"/>
  <geom name="door_panel" type="box" size="0.2 0.01 0.2" rgba=".75 .55 .32 1"/>
  <geom name="handle_bar" type="box" pos="-0.05 -0.06 0.05" size="0.1085 0.01 0.01" rgba=".15 .15 .15 1"/>
  <geom name="handle_post_right" type="box" pos="0.05 -0.03 0.05" size="0.01 0.03 0.01" rgba=".15 .15 .15 1"/>
  <geom name="handle_post_left" type="box" pos="-0.15 -0.03 0.05" size="0.01 0.03 0.01" rgba=".15 .15 .15 1"/>
</body>
<site name="hand_goal" pos="0 0.6 0.2" size="0.015" rgba=".9 .2 .2 .6"/>
"""

# The scripted drive of ``drive_to_goals`` (hook the handle, pull, lift off, go to the hand target).
_HOOK_HEIGHT = 0.185  # hand z with the tip beside the handle (tip 0.125-0.185, handle 0.14-0.16)
_PULL_ACTION = np.array([0.3, -1.0, 0.0])  # toward the robot, drifting +x with the handle's arc
_PULL_SLOWDOWN = 0.1  # radians before the target angle from which the pull slows (down to a quarter)
_PULL_STEPS, _MOVE_STEPS, _SETTLE_STEPS = 60, 30, 5
_ANGLE_KEPT = 0.05  # radians a kept drive's final angle may be from its target
_HAND_TRIES = 50
_REPRODUCED = 0.005  # metres and radians a reset to a kept goal may miss it by


class SawyerDoorEnv(PresampledGoalTask):
    """Hook the handle and pull the door to a goal angle, then bring the hand to its goal (module docstring)."""

    coverage_dims = (3,)  # the door angle
    metadata = {"render_modes": ["rgb_array"], "render_fps": round(1 / (FRAME_SKIP * TIMESTEP))}
    view_camera = VIEW_CAMERA
    training_goal_set = "sawyer_door_train"
    start_state = START_STATE

    def __init__(
        self,
        max_episode_steps: int,
        render_mode: str | None = None,
        width: int = 128,
        height: int = 128,
        reset_free: bool = False,
    ) -> None:
        self._set_view_settings(max_episode_steps, render_mode, width, height)
        self.reset_free = bool(reset_free)
        self._placed = False  # reset-free: whether the scene has been put at a start yet
        self._keep_scene = False
        self.scene = SawyerScene(
            _DOOR_XML,
            mocap_low=HAND_LOW,
            mocap_high=HAND_HIGH,
            rest_hand_position=HAND_START,
            action_scale=ACTION_SCALE,
            finger_half_gap=0.05,
            table_centre=(0.0, 0.6),
            table_half_size=(0.45, 0.5),
            table_top=TABLE_TOP,
            timestep=TIMESTEP,
            weld_solref=WELD_SOLREF,
            hand_boxes=HOOK,
            claws=False,
        )
        self._door_qpos = self.scene.model.joint(_DOOR_JOINT).qposadr[0]
        # The hand may sit a few millimetres outside its box under the soft weld (and be pushed by the door).
        space = gym.spaces.Box(
            np.r_[HAND_LOW - 0.02, DOOR_RANGE[0] - _ANGLE_SLACK],
            np.r_[HAND_HIGH + 0.02, DOOR_RANGE[1] + _ANGLE_SLACK],
            dtype=np.float64,
        )
        self.observation_space = gym.spaces.Dict({"observation": space, "achieved_goal": space, "desired_goal": space})
        self.action_space = gym.spaces.Box(-1.0, 1.0, shape=(3,), dtype=np.float32)
        self._steps = 0
        self.reset(options={"goal": START_STATE})

    # --- GoalTask contract ----------------------------------------------------------------------------

    def goal_distance(self, achieved_goal: np.ndarray, desired_goal: np.ndarray) -> dict[str, np.ndarray]:
        """|θ − θ_g| + ‖hand − hand_g‖ (the authors' total distance) and its two parts."""
        achieved, desired = np.broadcast_arrays(
            np.asarray(achieved_goal, dtype=np.float64), np.asarray(desired_goal, dtype=np.float64)
        )
        if achieved.shape[-1:] != (4,):
            raise ValueError(f"goals must have a last axis of size 4 (hand x, y, z, door angle), got {achieved.shape}")
        hand = np.linalg.norm(achieved[..., :3] - desired[..., :3], axis=-1)
        angle = np.abs(achieved[..., 3] - desired[..., 3])
        return {"distance": hand + angle, "angle": angle, "hand": hand}

    def evaluation_state(self) -> dict[str, np.ndarray]:
        return {
            "achieved_goal": self._state(),
            "desired_goal": self._goal.copy(),
            "hand_position": self.scene.hand_position(),
            "door_angle": np.array([self._angle()]),
        }

    # --- Gymnasium API --------------------------------------------------------------------------------

    def step(self, action: Any):
        action = np.asarray(action, dtype=np.float64)
        if action.shape != (3,) or not np.all(np.isfinite(action)):
            raise ValueError(
                f"action must be a finite hand XYZ displacement of shape (3,) in [-1, 1] "
                f"(units of {ACTION_SCALE} m), got {action!r}"
            )
        self.scene.step(action)
        return self._step_result()

    # --- internals -----------------------------------------------------------------------------------

    def _checked_state(self, value: Any, name: str) -> np.ndarray:
        state = np.asarray(value, dtype=np.float64)
        if state.shape != (4,) or not np.all(np.isfinite(state)):
            raise ValueError(
                f"reset option {name!r} must be a finite (hand x, y, z, door angle) of shape (4,), got {value!r}"
            )
        if np.any(state[:3] < HAND_LOW - 0.02) or np.any(state[:3] > HAND_HIGH + 0.02):
            raise ValueError(
                f"reset option {name!r}: hand {state[:3].tolist()} is outside the hand box "
                f"[{HAND_LOW.tolist()}, {HAND_HIGH.tolist()}] (2 cm of slack)"
            )
        if not DOOR_RANGE[0] - _ANGLE_SLACK <= state[3] <= DOOR_RANGE[1] + _ANGLE_SLACK:
            raise ValueError(
                f"reset option {name!r}: door angle {state[3]} is outside the hinge's range {DOOR_RANGE} "
                f"({_ANGLE_SLACK} rad of slack)"
            )
        return state

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        # Reset-free: an unseeded reset without an explicit start keeps the scene as the last episode left it (only
        # the goal changes); a seeded one starts over, as a fresh env (module docstring).
        self._keep_scene = self.reset_free and self._placed and seed is None and "start_state" not in (options or {})
        return super().reset(seed=seed, options=options)

    def _place(self, start: np.ndarray) -> None:
        self.scene.set_site_position("hand_goal", self._goal[:3])
        if not self._keep_scene:
            self.scene.reset(np.clip(start[:3], HAND_LOW, HAND_HIGH), {_DOOR_JOINT: start[3:]})
            self._placed = True

    def _angle(self) -> float:
        return float(self.scene.data.qpos[self._door_qpos])

    def _state(self) -> np.ndarray:
        return np.r_[self.scene.hand_position(), self._angle()]

    def _info(self) -> dict[str, Any]:
        parts = self.goal_distance(self._state(), self._goal)
        return {
            "is_success": bool(parts["distance"] < SUCCESS_DISTANCE),
            "angle_success": bool(parts["angle"] < ANGLE_SUCCESS),
            "angle_difference": float(parts["angle"]),
            "hand_distance": float(parts["hand"]),
            "total_distance": float(parts["distance"]),
        }


def drive_to_goals(n: int, seed: int) -> np.ndarray:
    """``n`` goal states (n, 4) reached by driving the simulator (module docstring): from the start, hook the
    handle and pull until the door reaches a target angle uniform in [0, 0.83], lift the hook off, move the hand
    toward a target uniform in the hand box, settle, and record the state reached. With the door wide open most
    of the hand box lies behind the panel, and a hand moving there pushes the door shut: a move that leaves the
    door more than ``_ANGLE_KEPT`` from its target angle is redone from the opened door with another hand target
    (up to ``_HAND_TRIES``; then a new target angle is drawn). Goal angles so stay spread over [0, 0.83], the
    thesis's goal space, and hand goals are uniform over where the hand can be with the door at that angle. A move
    is redone too when a reset to the state reached (how its goal image is made) does not reproduce it to 5 mm and
    5 mrad: the hand then holds the door by pressing on it, and the image would show another angle."""
    rng = np.random.default_rng(seed)
    env = SawyerDoorEnv(max_episode_steps=_PULL_STEPS + _MOVE_STEPS + 10)
    states = []
    try:
        while len(states) < n:
            opened = _open_door(env, rng.uniform(0.0, MAX_GOAL_ANGLE))
            for _ in range(_HAND_TRIES):
                state = _move_hand(env, opened, rng.uniform(HAND_LOW, HAND_HIGH))
                if abs(state[3] - opened.qpos[env._door_qpos]) <= _ANGLE_KEPT and _reproducible(env, state):
                    states.append(state)
                    break
    finally:
        env.close()
    return np.asarray(states)


def _reproducible(env: SawyerDoorEnv, state: np.ndarray) -> bool:
    """Whether a reset to ``state`` (how its goal image is made) reproduces it to ``_REPRODUCED``: not so where
    the hand holds the door where it is by pressing on it."""
    observation, _ = env.reset(options={"goal": state, "start_state": state})
    return bool(np.max(np.abs(observation["achieved_goal"] - state)) <= _REPRODUCED)


def _open_door(env: SawyerDoorEnv, target_angle: float) -> mujoco.MjData:
    """From the start, hook the handle, pull until the door reaches ``target_angle`` (or the pull's reach), lift
    the hook clear of the handle, and return a copy of the simulator state there."""
    env.reset(options={"goal": START_STATE, "start_state": START_STATE})
    scene = env.scene
    while scene.hand_position()[2] > _HOOK_HEIGHT + 0.005:
        scene.step(np.array([0.0, 0.0, -1.0]))
    for _ in range(_PULL_STEPS):
        remaining = target_angle - env._angle()
        if remaining <= 0.0:
            break
        scene.step(_PULL_ACTION * np.clip(remaining / _PULL_SLOWDOWN, 0.25, 1.0))  # slower near the target
    for _ in range(4):  # lift the tip (6 cm long) clear of the handle before moving away
        scene.step(np.array([0.0, 0.0, 1.0]))
    return scene.snapshot()


def _move_hand(env: SawyerDoorEnv, opened: mujoco.MjData, target_hand: np.ndarray) -> np.ndarray:
    """From the simulator state ``opened``, move the hand toward ``target_hand`` and settle; the state reached."""
    scene = env.scene
    scene.restore(opened)
    for _ in range(_MOVE_STEPS):
        scene.step(np.clip((target_hand - scene.mocap_position()) / ACTION_SCALE, -1.0, 1.0))
    for _ in range(_SETTLE_STEPS):
        scene.step(np.zeros(3))
    return env._state()
