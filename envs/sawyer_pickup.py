"""Sawyer Pickup: the state task under RIG's Visual Pick and Place and Skew-Fit's Visual Pickup, in MuJoCo.

The thesis: the arm is constrained to the y-z plane, the x of the arm and of the object fixed; the object is a
cube "with a larger intangible sphere overlaid so that it is easier to see"; the arm's and the object's state
and goal space is 10 cm (y) × 13 cm (z); evaluation is the distance of the final object position to its goal,
with test goals 75% in the air and 25% on the ground; horizon 50 (Skew-Fit, App. C.2.4). RIG's version adds
"an extra action dimension that opens and closes the gripper" (§3.1.2). The scene follows the authors'
multiworld ``SawyerPickAndPlaceEnvYZ`` on goalbench's shared Sawyer scene
(``goalbench.envs.sawyer_scene``: Meta-World's arm and claws, mocap weld, 0.002 s × 50 per step):

* **Action**, 3-D: (dy, dz) of the hand, 0.02 m per unit (the authors'), and the gripper. Skew-Fit's appendix
  writes a 2-D action, the authors' code and RIG's text have the gripper dimension: kept (a cube cannot be picked
  up without closing the claws). The gripper value g ∈ [−1, 1] squeezes the claws with about ``GRIP_FORCE`` × g
  newtons each (``SawyerScene.set_grip``, Meta-World's gripper control scaled down; g ≤ 0 opens them).
  ``GRIP_FORCE`` = 100 N closes the heavily damped claws in about three steps and holds the object.
* **Hand box**: x = 0, y ∈ [0.55, 0.65], z ∈ [0.05, 0.13] (the authors' ``hand_low``/``hand_high``; 10 cm × 8 cm;
  the thesis's 13 cm is the Skew-Fit variant's z_high 0.2 or a reading of 0 to 0.13). At z = 0.05 the claws'
  lower ends are 5 mm above the table, around an object on it.
* **Object**: a box 5 × 4 × 3 cm (the authors' 5 × 3 × 3 cm, 1 cm wider across the claws so that their pads
  grip it before they close fully), on two slide joints (y, z): its x stays 0 and it does not turn, as the
  authors force its x to 0 every step and give it a 1e5 rotational inertia. Mass 0.1 kg ([NS]; the authors' 1 kg
  slips out of Meta-World's claws). A sphere of radius 3.5 cm drawn around it touches nothing (the thesis's
  intangible sphere; the authors' 3.5 cm site). It starts on the table under the hand.
* **Start**: hand at (y, z) = (0.6, 0.13) (the authors' reset drives the mocap to (0, 0.6, 0.2), which their
  box clips to z = 0.13), claws open, object on the table at y = 0.6.
* **Goals** are presampled by driving the simulator (the authors' 1,000 "corrected" goals, and Skew-Fit's 500
  goal images): ``drive_to_goals`` draws, with probability 0.75, an object in the hand (hand y uniform, hand z
  uniform in [0.09, 0.13] so the held object is off the table), and otherwise the object on the table (its y
  uniform) with the hand anywhere in its box. An object in the hand is got there by *grasping* it: the object
  on the table under the hand, the hand down, the claws closed, the hand moved to its target; then the scene
  settles and the state reached is recorded. The test set has exactly 75% in the air (every fourth goal on the
  ground), the training set (``sample_goals``) draws each with probability 0.75. Both are stored with their
  hashes (``goalbench.envs.goal_sets``). A goal image shows a stored state, reset to: an object between the
  claws off the table is placed there with the claws gripping it (``view_start_for_goal``).
* **Reward**: −(‖hand − hand_g‖ + ‖object − object_g‖) in the y-z plane, the authors' ``hand_and_obj_distance``;
  ``goal_distance`` names its parts ``hand`` and ``object`` (the thesis's evaluation metric).
* **Success** ([NS]): the summed distance below 0.06 m (the authors' threshold for their successes).
* ``info["picked_up"]``: the object above z = 0.05 (the authors' ``total_pickups`` counts episodes with it).

Observations (float64): ``observation`` = (hand y, z, object y, z, claws' half gap); ``achieved_goal`` = the
first four; ``desired_goal`` the goal's four. Reset options ``goal`` and ``start_state``, 4-D (hand y, z,
object y, z).
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from .sawyer_scene import (
    CLAW_OFFSET,
    FINGER_SERVO_GAIN,
    FRAME_SKIP,
    TIMESTEP,
    PresampledGoalTask,
    SawyerScene,
    ViewCamera,
)

HAND_LOW = np.array([0.55, 0.05])  # (y, z); x is 0
HAND_HIGH = np.array([0.65, 0.13])
ACTION_SCALE = 0.02
GRIP_FORCE = 100.0  # newtons per claw at gripper action 1
OBJECT_HALF_SIZE = (0.025, 0.02, 0.015)
OBJECT_MASS = 0.1
OBJECT_Y_RANGE = (0.5, 0.7)  # the slide's limits: the object stays on the table
TABLE_OBJECT_Z = OBJECT_HALF_SIZE[2]  # the object's centre resting on the table
HELD_HAND_Z_LOW = 0.09  # held objects' goals: hand z from here up, so the object is off the table
IN_AIR_FRACTION = 0.75  # the thesis's test goals: 75% in the air
PICKUP_HEIGHT = 0.05  # the authors' total_pickups threshold on the object's z
SUCCESS_DISTANCE = 0.06
HAND_START = np.array([0.6, 0.13])
START_STATE = np.r_[HAND_START, 0.6, TABLE_OBJECT_Z]
GOAL_LOW = np.r_[HAND_LOW, HAND_LOW[0], TABLE_OBJECT_Z]
GOAL_HIGH = np.r_[HAND_HIGH, HAND_HIGH[0], HAND_HIGH[1]]
VIEW_CAMERA = ViewCamera((0.0, 0.67, 0.1), 0.7, 0.0, 180.0)  # the authors' sawyer_pick_and_place_camera
_PAD_INSET = 0.0056  # a pad's inner face lies this far inside its claw's distance from the centre line
_HELD_GAP = OBJECT_HALF_SIZE[1] + _PAD_INSET  # claws' half gap with the pads on the object's faces
_GRIP_STEPS, _MOVE_STEPS, _SETTLE_STEPS = 4, 10, 5
_HAND_TRIES = 20
_OBJECT_XML = f"""
<body name="object" pos="0 0.6 {TABLE_OBJECT_Z}">
  <joint name="object_y" type="slide" axis="0 1 0" limited="true" range="{OBJECT_Y_RANGE[0] - 0.6} {OBJECT_Y_RANGE[1] - 0.6}"/>
  <joint name="object_z" type="slide" axis="0 0 1"/>
  <inertial pos="0 0 0" mass="{OBJECT_MASS}" diaginertia="1e-4 1e-4 1e-4"/>
  <geom name="object" type="box" size="{" ".join(map(str, OBJECT_HALF_SIZE))}" rgba=".1 .2 .9 1"
        friction="1 0.1 0.002" condim="4" solref="0.005 1"/>
  <geom name="object_sphere" type="sphere" size="0.035" rgba=".1 .2 .9 1" contype="0" conaffinity="0"/>
</body>
<site name="hand_goal" pos="0 0.6 0.1" size="0.01" rgba=".9 .2 .2 .6"/>
<site name="object_goal" pos="0 0.6 0.02" size="0.01" rgba=".2 .2 .9 .6"/>
"""


def held(state: np.ndarray) -> bool:
    """Whether a state (hand y, z, object y, z) has the object between the claws and off the table."""
    hand_y, hand_z, object_y, object_z = state
    return bool(abs(object_y - hand_y) < 0.015 and 0.02 < hand_z - object_z < 0.06 and object_z > TABLE_OBJECT_Z + 0.01)


class SawyerPickupEnv(PresampledGoalTask):
    """Pick the object up and bring it and the hand to their goals in the y-z plane (module docstring)."""

    coverage_dims = (2, 3)  # the object's y, z
    metadata = {"render_modes": ["rgb_array"], "render_fps": round(1 / (FRAME_SKIP * TIMESTEP))}
    view_camera = VIEW_CAMERA
    training_goal_set = "sawyer_pickup_train"
    start_state = START_STATE

    def __init__(
        self, max_episode_steps: int, render_mode: str | None = None, width: int = 128, height: int = 128
    ) -> None:
        self._set_view_settings(max_episode_steps, render_mode, width, height)
        self.scene = SawyerScene(
            _OBJECT_XML,
            mocap_low=np.r_[0.0, HAND_LOW],
            mocap_high=np.r_[0.0, HAND_HIGH],
            rest_hand_position=np.r_[0.0, HAND_START],
            action_scale=ACTION_SCALE,
            finger_half_gap=CLAW_OFFSET,
            table_centre=(0.0, 0.6),
            table_half_size=(0.3, 0.3),
        )
        # The hand may sit a few millimetres outside its box under the soft weld; the object stays on the table.
        goal = gym.spaces.Box(
            np.r_[HAND_LOW - 0.02, OBJECT_Y_RANGE[0], 0.0],
            np.r_[HAND_HIGH + 0.02, OBJECT_Y_RANGE[1], 0.3],
            dtype=np.float64,
        )
        # The claws' half gap, with 5 mm of slack either way: opening presses them a little past their limit.
        observation = gym.spaces.Box(
            np.r_[goal.low, CLAW_OFFSET - 0.035], np.r_[goal.high, CLAW_OFFSET + 0.005], dtype=np.float64
        )
        self.observation_space = gym.spaces.Dict(
            {"observation": observation, "achieved_goal": goal, "desired_goal": goal}
        )
        self.action_space = gym.spaces.Box(-1.0, 1.0, shape=(3,), dtype=np.float32)
        self._steps = 0
        self.reset(options={"goal": START_STATE})

    # --- GoalTask contract ----------------------------------------------------------------------------

    def goal_distance(self, achieved_goal: np.ndarray, desired_goal: np.ndarray) -> dict[str, np.ndarray]:
        """‖hand − hand_g‖ + ‖object − object_g‖ (the authors' hand_and_obj_distance) and its two parts."""
        achieved, desired = np.broadcast_arrays(
            np.asarray(achieved_goal, dtype=np.float64), np.asarray(desired_goal, dtype=np.float64)
        )
        if achieved.shape[-1:] != (4,):
            raise ValueError(f"goals must have a last axis of size 4 (hand y, z, object y, z), got {achieved.shape}")
        hand = np.linalg.norm(achieved[..., :2] - desired[..., :2], axis=-1)
        obj = np.linalg.norm(achieved[..., 2:] - desired[..., 2:], axis=-1)
        return {"distance": hand + obj, "hand": hand, "object": obj}

    def evaluation_state(self) -> dict[str, np.ndarray]:
        return {
            "achieved_goal": self._state(),
            "desired_goal": self._goal.copy(),
            "hand_position": self.scene.hand_position(),
            "object_position": self.scene.body_position("object"),
        }

    # --- Gymnasium API --------------------------------------------------------------------------------

    def step(self, action: Any):
        action = np.asarray(action, dtype=np.float64)
        if action.shape != (3,) or not np.all(np.isfinite(action)):
            raise ValueError(
                f"action must be a finite (dy, dz, gripper) of shape (3,) in [-1, 1] (hand in units of "
                f"{ACTION_SCALE} m; gripper > 0 squeezes), got {action!r}"
            )
        action = np.clip(action, -1.0, 1.0)
        self.scene.set_grip(action[2] * GRIP_FORCE / FINGER_SERVO_GAIN)
        self.scene.step(np.r_[0.0, action[:2]])
        return self._step_result()

    # --- internals -----------------------------------------------------------------------------------

    def _checked_state(self, value: Any, name: str) -> np.ndarray:
        state = np.asarray(value, dtype=np.float64)
        if state.shape != (4,) or not np.all(np.isfinite(state)):
            raise ValueError(
                f"reset option {name!r} must be a finite (hand y, z, object y, z) of shape (4,), got {value!r}"
            )
        if np.any(state[:2] < HAND_LOW - 0.02) or np.any(state[:2] > HAND_HIGH + 0.02):
            raise ValueError(
                f"reset option {name!r}: hand {state[:2].tolist()} is outside the hand box (y, z) "
                f"[{HAND_LOW.tolist()}, {HAND_HIGH.tolist()}] (2 cm of slack)"
            )
        if not OBJECT_Y_RANGE[0] <= state[2] <= OBJECT_Y_RANGE[1] or not TABLE_OBJECT_Z - 0.005 <= state[3] <= 0.3:
            raise ValueError(
                f"reset option {name!r}: object (y, z) {state[2:].tolist()} must have y in "
                f"{OBJECT_Y_RANGE} and z in [{TABLE_OBJECT_Z - 0.005}, 0.3] (on or above the table)"
            )
        return state

    def _place(self, start: np.ndarray) -> None:
        self.scene.set_site_position("hand_goal", np.r_[0.0, self._goal[:2]])
        self.scene.set_site_position("object_goal", np.r_[0.0, self._goal[2:]])
        hand = np.r_[0.0, np.clip(start[:2], HAND_LOW, HAND_HIGH)]
        objects = {"object_y": start[2:3] - 0.6, "object_z": start[3:4] - TABLE_OBJECT_Z}
        if held(start):  # between the claws in the air: the claws grip it from the moment it is placed
            self.scene.reset(hand, objects, finger_half_gap=_HELD_GAP, grip=GRIP_FORCE / FINGER_SERVO_GAIN)
        else:
            self.scene.reset(hand, objects)

    def _state(self) -> np.ndarray:
        return np.r_[self.scene.hand_position()[1:], self.scene.body_position("object")[1:]]

    def _observation(self) -> dict[str, np.ndarray]:
        return {**super()._observation(), "observation": np.r_[self._state(), self.scene.finger_half_gap()]}

    def _info(self) -> dict[str, Any]:
        parts = self.goal_distance(self._state(), self._goal)
        return {
            "is_success": bool(parts["distance"] < SUCCESS_DISTANCE),
            "hand_distance": float(parts["hand"]),
            "object_distance": float(parts["object"]),
            "hand_and_object_distance": float(parts["distance"]),
            "picked_up": bool(self.scene.body_position("object")[2] > PICKUP_HEIGHT),
        }


def drive_to_goals(n: int, seed: int, *, every_fourth_on_ground: bool = False) -> np.ndarray:
    """``n`` goal states (n, 4) reached by driving the simulator (module docstring). With
    ``every_fourth_on_ground`` goals 4, 8, ... have the object on the ground and the others in the hand (the
    test set: exactly 75% in the air); otherwise each is in the hand with probability 0.75."""
    rng = np.random.default_rng(seed)
    env = SawyerPickupEnv(max_episode_steps=_GRIP_STEPS + 2 * _MOVE_STEPS + _SETTLE_STEPS)
    states = []
    try:
        for index in range(n):
            in_air = (index % 4 != 3) if every_fourth_on_ground else bool(rng.uniform() < IN_AIR_FRACTION)
            if in_air:
                target = np.array([rng.uniform(HAND_LOW[0], HAND_HIGH[0]), rng.uniform(HELD_HAND_Z_LOW, HAND_HIGH[1])])
                _grasp_and_carry(env, target)
                state = _settled(env, grip=1.0)
            else:
                for _ in range(_HAND_TRIES):  # a claw pressing the object into the table is no goal: redraw
                    object_y = rng.uniform(HAND_LOW[0], HAND_HIGH[0])
                    env.reset(options={"goal": START_STATE, "start_state": np.r_[HAND_START, object_y, TABLE_OBJECT_Z]})
                    _move_hand(env, rng.uniform(HAND_LOW, HAND_HIGH), grip=-1.0)
                    state = _settled(env, grip=-1.0)
                    if state[3] >= TABLE_OBJECT_Z - 0.002:
                        break
            states.append(state)
    finally:
        env.close()
    return np.asarray(states)


def drive_to_test_goals(n: int, seed: int) -> np.ndarray:
    """The test set's goals: ``drive_to_goals`` with exactly three in four in the air."""
    return drive_to_goals(n, seed, every_fourth_on_ground=True)


def _grasp_and_carry(env: SawyerPickupEnv, target_hand: np.ndarray) -> None:
    """Put the object on the table under the target's y, bring the open hand down over it, close the claws,
    and carry the object to ``target_hand``."""
    env.reset(
        options={
            "goal": START_STATE,
            "start_state": np.r_[target_hand[0], HAND_HIGH[1], target_hand[0], TABLE_OBJECT_Z],
        }
    )
    _move_hand(env, np.array([target_hand[0], HAND_LOW[1]]), grip=-1.0)
    for _ in range(_GRIP_STEPS):
        env.step(np.array([0.0, 0.0, 1.0]))
    _move_hand(env, target_hand, grip=1.0)


def _settled(env: SawyerPickupEnv, grip: float) -> np.ndarray:
    for _ in range(_SETTLE_STEPS):
        env.step(np.array([0.0, 0.0, grip]))
    return env._state()


def _move_hand(env: SawyerPickupEnv, target_hand: np.ndarray, grip: float) -> None:
    for _ in range(_MOVE_STEPS):
        hand = env.scene.mocap_position()[1:]
        env.step(np.r_[np.clip((target_hand - hand) / ACTION_SCALE, -1.0, 1.0), grip])
