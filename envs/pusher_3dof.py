"""Pusher (TDM): a 3-joint planar arm pushes a puck to a target (thesis §4.1.4, Fig 4.2b, Fig 4.3b; App. D.1.1.6).

The thesis's pusher has 3 joints and a puck on a plane; it gives no model. The authors' (rlkit's
``3link_gripper_push_2d.xml``) is not in gymnasium, whose Pusher-v5 is the 7-DoF arm, so this task has its own MJCF
(``MODEL_XML``), written for it: three hinge links of 0.5, 0.45 and 0.3 m turning about the vertical, 0.12 m above
the floor, and a round fingertip (radius 0.025 m) reaching down from the last link's end to the puck's height; only
the fingertip touches the puck (the links pass over it, as a real arm's would over a table). The puck is a cylinder
of radius 0.05 m and about 0.19 kg sliding on two damped slide joints (damping 1: a pushed puck stops within about
0.2 s). No gravity, Euler integration, 0.01 s timestep, frame skip 5 (0.05 s per step), as the authors' pusher and
Gym's arms. Motors: torques of up to 3 N·m (gear 3; the authors' control range ±3), joint damping 1, armature 0.04,
joint ranges ±2.5 (shoulder) and ±2.6 rad.

Spaces (float64 observations), the thesis's:

* ``observation`` (10-D): the 3 joint angles, the 3 joint angular velocities, the hand's XY (the fingertip's axis),
  the puck's XY.
* ``achieved_goal`` / ``desired_goal`` (4-D): hand XY, then puck XY (TDM is trained on these, thesis §4.1.4).
* Action (3-D): motor commands in [−1, 1] (torques up to 3 N·m after the gear), shoulder, elbow, wrist.

Reward (two-stage shaped, thesis App. D.1.1.6): −‖hand − puck‖, plus 2 − ‖puck − puck goal‖ once the hand is within
0.1 of the puck (≤ 0.1, as the authors' code). The thesis's text says "the negative Euclidean distance between the puck
and the puck": read as hand to puck, since the next sentence says the reward "encourages the arm to reach the puck"
and the authors' reward is hand to puck. The hand goal does not enter the reward. When touching, hand and puck
centres are 0.075 apart, so the bonus is on while the hand pushes.

Success and termination: the puck within 0.1 of its goal (the authors' Pusher2D "success within 0.1"; [NS] in the
thesis); the episode then ends (thesis §4.1.4). Horizon 50 (thesis). ``goal_distance``'s ``distance`` is the puck's
distance to its goal (what the task asks; Fig 4.2b's "final distance to goal" is read so, [AMBIG]), ``hand`` the
hand's to the hand goal and ``goal_space`` the 4-D Euclidean distance.

Distributions ([NS] in the thesis, "a random target"), chosen so that every goal can be reached by pushing within the
horizon and the puck never starts under the arm: the puck starts uniform in [0.55, 0.95] × [−0.3, 0.3] (in front of
the base, within the fingertip's 1.25 m reach with room to get behind it); its goal is uniform in
[0.45, 1.05] × [−0.45, 0.45] (a push of 0.36 m on average, at most about 0.9 m). The hand goal is the puck goal: the
state the shaped reward favours has the hand at the puck, the puck at its goal (and the thesis's MPC sets the hand
goal to the puck). The authors' code drew the puck in [0.3, 0.8] × [−0.8, −0.3] and goals in [−1, 0] × [−1, 1] for
their own arm, partly out of its reach. The arm starts at angles (0, 1.2, 0.8) rad plus U(−0.1, 0.1) on each (the
authors' reset noise), its hand at about (0.54, 0.69), clear of the puck's box; velocities start at zero.

Reset options: ``goal`` (4-D, hand and puck goals each inside the goal box) replaces the sampled goal;
``start_state`` is a 2-D puck position inside its start box (the arm keeps its seeded noise) or a 10-D ``qpos`` +
``qvel`` (3 joint angles within the limits and the puck XY, then their velocities), started without noise.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import mujoco
import numpy as np

from .tdm_arm import ArmTask, box_text, checked_count

MODEL_XML = """
<mujoco model="pusher_3dof">
  <compiler angle="radian" inertiafromgeom="true"/>
  <option timestep="0.01" gravity="0 0 0" integrator="Euler"/>
  <default>
    <joint type="hinge" axis="0 0 1" limited="true" damping="1" armature="0.04"/>
    <geom contype="0" conaffinity="0" condim="3" friction="0.8 0.1 0.1" density="100" rgba="0.45 0.6 0.75 1"/>
    <motor ctrllimited="true" ctrlrange="-1 1" gear="3"/>
  </default>
  <worldbody>
    <light pos="0.5 0 3" dir="0 0 -1" diffuse="0.8 0.8 0.8"/>
    <camera name="top" pos="0.55 0 2.6" xyaxes="1 0 0 0 1 0"/>
    <geom name="floor" type="plane" pos="0.5 0 -0.03" size="1.6 1.6 0.1" rgba="0.9 0.9 0.88 1"/>
    <geom name="base" type="cylinder" size="0.07 0.06" pos="0 0 0.06" rgba="0.3 0.3 0.3 1"/>
    <body name="upper_link" pos="0 0 0.12">
      <joint name="shoulder" range="-2.5 2.5"/>
      <geom type="capsule" fromto="0 0 0 0.5 0 0" size="0.04"/>
      <body name="fore_link" pos="0.5 0 0">
        <joint name="elbow" range="-2.6 2.6"/>
        <geom type="capsule" fromto="0 0 0 0.45 0 0" size="0.035"/>
        <body name="hand_link" pos="0.45 0 0">
          <joint name="wrist" range="-2.6 2.6"/>
          <geom type="capsule" fromto="0 0 0 0.3 0 0" size="0.03"/>
          <geom name="fingertip" type="capsule" fromto="0.3 0 0 0.3 0 -0.12" size="0.025" contype="1"/>
          <site name="hand" pos="0.3 0 -0.12" size="0.01"/>
        </body>
      </body>
    </body>
    <body name="puck" pos="0 0 0.02">
      <joint name="puck_x" type="slide" axis="1 0 0" limited="false" damping="1" armature="0"/>
      <joint name="puck_y" type="slide" axis="0 1 0" limited="false" damping="1" armature="0"/>
      <geom name="puck" type="cylinder" size="0.05 0.04" density="300" conaffinity="1" rgba="0.85 0.2 0.2 1"/>
    </body>
    <body name="goal_marker" mocap="true" pos="0.75 0 -0.028">
      <geom type="cylinder" size="0.05 0.002" rgba="0.2 0.8 0.2 0.6"/>
    </body>
  </worldbody>
  <actuator>
    <motor joint="shoulder"/>
    <motor joint="elbow"/>
    <motor joint="wrist"/>
  </actuator>
</mujoco>
"""
ARM_JOINTS = 3
NOMINAL_ARM = np.array([0.0, 1.2, 0.8])  # start angles: the hand at about (0.54, 0.69), clear of the puck's box
ARM_NOISE = 0.1  # U(−0.1, 0.1) on each start angle, the authors' reset noise
PUCK_LOW, PUCK_HIGH = np.array([0.55, -0.3]), np.array([0.95, 0.3])  # puck start box
GOAL_LOW, GOAL_HIGH = np.array([0.45, -0.45]), np.array([1.05, 0.45])  # puck (and hand) goal box
NEAR_PUCK = 0.1  # the bonus starts when the hand is this close to the puck (thesis)
BONUS = 2.0  # ... and is 2 − ‖puck − goal‖ (thesis)
SUCCESS_DISTANCE = 0.1  # puck to goal; the authors' success threshold
STATE_DIM = 10  # qpos (3 joints, puck XY) + qvel
OBSERVATION_NAMES = (
    *("shoulder", "elbow", "wrist"),
    *("shoulder_velocity", "elbow_velocity", "wrist_velocity"),
    *("hand_x", "hand_y", "puck_x", "puck_y"),
)


def build_model() -> mujoco.MjModel:
    return mujoco.MjModel.from_xml_string(MODEL_XML)


def shaped_reward(achieved_goal: np.ndarray, desired_goal: np.ndarray) -> np.ndarray:
    """The thesis's two-stage reward over (…, 4) goals (hand XY, puck XY), batched over leading axes."""
    achieved, desired = np.asarray(achieved_goal, dtype=np.float64), np.asarray(desired_goal, dtype=np.float64)
    for name, goal in (("achieved", achieved), ("desired", desired)):
        if goal.shape[-1:] != (4,):
            raise ValueError(f"{name} goals must have a last axis of size 4 (hand XY, puck XY), got {goal.shape}")
    hand_to_puck = np.linalg.norm(achieved[..., :2] - achieved[..., 2:], axis=-1)
    puck_to_goal = np.linalg.norm(achieved[..., 2:] - desired[..., 2:], axis=-1)
    return -hand_to_puck + (hand_to_puck <= NEAR_PUCK) * (BONUS - puck_to_goal)


def sample_puck_goals(n: int, rng: np.random.Generator) -> np.ndarray:
    """(n, 4) goals: a puck goal uniform in the goal box, the hand goal equal to it (module docstring)."""
    puck = rng.uniform(GOAL_LOW, GOAL_HIGH, size=(checked_count(n), 2))
    return np.concatenate([puck, puck], axis=1)


def sample_puck_starts(n: int, rng: np.random.Generator) -> np.ndarray:
    """(n, 2) puck starts uniform in the start box."""
    return rng.uniform(PUCK_LOW, PUCK_HIGH, size=(checked_count(n), 2))


class Pusher3DofEnv(ArmTask):
    """A 3-joint planar arm and a puck; the goal is hand XY + puck XY, the reward the thesis's two-stage one."""

    observation_names = OBSERVATION_NAMES
    goal_names = ("hand_x", "hand_y", "puck_x", "puck_y")
    success_distance = SUCCESS_DISTANCE
    render_camera = "top"
    coverage_dims = (2, 3)  # the puck

    def __init__(
        self, max_episode_steps: int, render_mode: str | None = None, width: int = 480, height: int = 480
    ) -> None:
        self._set_episode_settings(max_episode_steps, render_mode)
        self._set_model(build_model(), width, height)
        self._hand_site = self.model.site("hand").id
        goal = gym.spaces.Box(-np.inf, np.inf, shape=(4,), dtype=np.float64)
        self.observation_space = gym.spaces.Dict(
            {
                "observation": gym.spaces.Box(-np.inf, np.inf, shape=(len(OBSERVATION_NAMES),), dtype=np.float64),
                "achieved_goal": goal,
                "desired_goal": goal,
            }
        )
        self.action_space = gym.spaces.Box(-1.0, 1.0, shape=(self.model.nu,), dtype=np.float32)
        self._goal = np.tile(0.5 * (GOAL_LOW + GOAL_HIGH), 2)

    # --- GoalTask contract ----------------------------------------------------------------------------

    def compute_reward(self, achieved_goal: np.ndarray, desired_goal: np.ndarray, info: Any) -> np.ndarray:
        return shaped_reward(achieved_goal, desired_goal)

    def goal_distance(self, achieved_goal: np.ndarray, desired_goal: np.ndarray) -> dict[str, np.ndarray]:
        difference = np.asarray(achieved_goal, dtype=np.float64) - np.asarray(desired_goal, dtype=np.float64)
        if difference.shape[-1:] != (4,):
            raise ValueError(f"goals must have a last axis of size 4 (hand XY, puck XY), got shape {difference.shape}")
        return {
            "distance": np.linalg.norm(difference[..., 2:], axis=-1),  # the puck's
            "hand": np.linalg.norm(difference[..., :2], axis=-1),
            "goal_space": np.linalg.norm(difference, axis=-1),
        }

    def sample_goals(self, n: int, rng: np.random.Generator) -> np.ndarray:
        return sample_puck_goals(n, rng)

    def evaluation_state(self) -> dict[str, np.ndarray]:
        return {"achieved_goal": self._achieved(), "desired_goal": self._goal.copy()}

    # --- Gymnasium API --------------------------------------------------------------------------------

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        options = self._reset_options(options)
        arm = NOMINAL_ARM + self.np_random.uniform(-ARM_NOISE, ARM_NOISE, ARM_JOINTS)
        qpos, qvel = np.concatenate([arm, np.zeros(2)]), np.zeros(self.model.nv)
        if "start_state" in options:
            qpos, qvel = self._checked_start(options["start_state"], arm)
        else:
            qpos[ARM_JOINTS:] = sample_puck_starts(1, self.np_random)[0]
        self._goal = (
            self._checked_goal(options["goal"]) if "goal" in options else self.sample_goals(1, self.np_random)[0]
        )
        self._place(qpos, qvel)
        return self._observation(), self._info()

    def _marker_position(self) -> np.ndarray:
        return self._goal[2:]  # the puck goal, drawn on the floor

    def _checked_goal(self, value: Any) -> np.ndarray:
        goal = np.asarray(value, dtype=np.float64)
        if goal.shape != (4,) or not np.all(np.isfinite(goal)):
            raise ValueError(f"reset option 'goal' must be a finite 4-D goal (hand XY, puck XY), got {value!r}")
        for name, part in (("hand", goal[:2]), ("puck", goal[2:])):
            if np.any(part < GOAL_LOW) or np.any(part > GOAL_HIGH):
                raise ValueError(
                    f"reset option 'goal': the {name} goal {part.tolist()} is outside the goal box "
                    f"{box_text(GOAL_LOW, GOAL_HIGH)}"
                )
        return goal.copy()

    def _checked_start(self, value: Any, arm: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        state = np.asarray(value, dtype=np.float64)
        if state.shape not in ((2,), (STATE_DIM,)) or not np.all(np.isfinite(state)):
            raise ValueError(
                f"reset option 'start_state' must be a finite 2-D puck position or a {STATE_DIM}-D qpos + qvel "
                f"(3 joint angles, puck XY, then their velocities), got {value!r}"
            )
        if state.shape == (2,):
            if np.any(state < PUCK_LOW) or np.any(state > PUCK_HIGH):
                raise ValueError(
                    f"reset option 'start_state': the puck {state.tolist()} is outside its start box "
                    f"{box_text(PUCK_LOW, PUCK_HIGH)}"
                )
            return np.concatenate([arm, state]), np.zeros(self.model.nv)
        low, high = self.model.jnt_range[:ARM_JOINTS].T
        if np.any(state[:ARM_JOINTS] < low) or np.any(state[:ARM_JOINTS] > high):
            raise ValueError(
                f"reset option 'start_state' joint angles {state[:ARM_JOINTS].tolist()} leave the joint limits "
                f"{box_text(low, high)}"
            )
        return state[: self.model.nq].copy(), state[self.model.nq :].copy()

    def _achieved(self) -> np.ndarray:
        return np.concatenate([self.data.site_xpos[self._hand_site][:2], self.data.qpos[ARM_JOINTS:]])

    def _observation(self) -> dict[str, np.ndarray]:
        achieved = self._achieved()
        return {
            "observation": np.concatenate([self.data.qpos[:ARM_JOINTS], self.data.qvel[:ARM_JOINTS], achieved]),
            "achieved_goal": achieved,
            "desired_goal": self._goal.copy(),
        }
