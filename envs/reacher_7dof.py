"""7-DoF Reacher: TDM's end-effector reaching task (thesis §4.1.4, Fig 4.2a, Fig 4.3a; App. D.1.1.6).

Robot: the thesis takes the arm "from the striker and pusher environments in OpenAI Gym ... with the same joint limits
and physical parameters". Here it is gymnasium's own ``pusher_v5.xml`` (the Pusher-v5 arm, which is Gym's
striker/pusher arm) read at construction with its puck (``object``) and target (``goal``) bodies removed; the arm, its
joint ranges, damping, armature, the table plane, zero gravity, the Euler integrator and the 0.01 s timestep are the
asset's, unchanged. The authors' ``reacher_7dof.xml`` (rlkit v0.1.2) is that same arm with a massless goal marker;
here the marker is a mocap sphere (no physics) and a camera is added for rendering. One step is 5 physics steps
(frame skip 5, the authors'), so 0.05 s.

Spaces (float64 observations):

* ``observation`` (17-D): the 7 joint angles, the 7 joint angular velocities and the tip's XYZ (thesis).
* ``achieved_goal`` / ``desired_goal`` (3-D): the tip's XYZ. The tip is the point between the two fingertip spheres,
  0.1 m beyond the wrist (the ``tips_arm`` body's centre of mass, what the authors' ``get_body_com`` returned under
  mujoco-py 0.5; gymnasium's ``get_body_com`` would give the body's frame origin, the wrist itself).
* Action (7-D): joint torques in [−2, 2] (the asset's control range and Pusher-v5's action space), in joint order
  shoulder pan, shoulder lift, upper-arm roll, elbow flex, forearm roll, wrist flex, wrist roll.

Reward (thesis): −‖tip − goal‖, Euclidean. Success and termination ([NS] threshold): tip within 0.05 m of the goal;
the episode then ends (thesis §4.1.4, ``tdm_arm``). Horizon 100 (thesis).

Start: the authors' reset: every joint at 0 (the arm straight out along +x, tip at (0.921, −0.6, 0)) and joint
velocities U(−0.005, 0.005) from the env's seeded generator.

Goals: the thesis samples targets "from all reachable locations of the arm"; the authors' code drew them uniformly
from the box [(−0.75, −1.25, −0.2), (0.75, 0.25, 0.6)], of which only about two thirds is reachable (measured: 68% of
box-uniform points lie within 2 cm of a tip position reachable without touching the table, 600,000 joint samples;
69% of its 5 cm cells hold one). The thesis's wording is followed, inside the authors' box: a goal is the tip
position of a joint configuration drawn uniformly within the joint limits, kept if the tip lies in the box and no
part of the arm penetrates the table (rejection, about 40% of draws kept). Every goal is thus exactly reachable;
they are uniform in joint space, not in space (denser where the arm's Jacobian is small). Where this differs from
the authors': their box goals put a third of the episodes at targets no policy reaches.

Reset options: ``goal`` (3-D, inside the authors' box; reachability is not checked, since a pinned goal may be any
point there) replaces the sampled goal; ``start_state`` (7 joint angles, started at rest, or 14-D angles and
velocities; angles within the joint limits) replaces the start, without noise.
"""

from __future__ import annotations

import xml.etree.ElementTree as ElementTree
from pathlib import Path
from typing import Any

import gymnasium as gym
import gymnasium.envs.mujoco
import mujoco
import numpy as np

from .tdm_arm import ArmTask, box_text, checked_count

ASSET = Path(gymnasium.envs.mujoco.__file__).parent / "assets" / "pusher_v5.xml"  # Gym's striker/pusher arm
JOINTS = (
    "r_shoulder_pan_joint",
    "r_shoulder_lift_joint",
    "r_upper_arm_roll_joint",
    "r_elbow_flex_joint",
    "r_forearm_roll_joint",
    "r_wrist_flex_joint",
    "r_wrist_roll_joint",
)
TIP_BODY = "tips_arm"
GOAL_LOW = np.array([-0.75, -1.25, -0.2])  # the authors' goal box (rlkit v0.1.2 Reacher7DofMultitaskEnv)
GOAL_HIGH = np.array([0.75, 0.25, 0.6])
START_VELOCITY_NOISE = 0.005  # the authors' reset: joint velocities U(−0.005, 0.005)
SUCCESS_DISTANCE = 0.05  # metres; [NS] in the thesis
GOAL_DRAW_BATCH = 64  # joint configurations tried per round of the goal sampler
_SHORT = ("shoulder_pan", "shoulder_lift", "upper_arm_roll", "elbow_flex", "forearm_roll", "wrist_flex", "wrist_roll")
OBSERVATION_NAMES = (*_SHORT, *(f"{joint}_velocity" for joint in _SHORT), "tip_x", "tip_y", "tip_z")


def build_model() -> mujoco.MjModel:
    """Gym's striker/pusher arm without its puck and target, with a mocap goal marker and a camera."""
    root = ElementTree.fromstring(ASSET.read_text())
    world = root.find("worldbody")
    assert world is not None, "the Pusher asset has a <worldbody>"
    for body in [body for body in world.findall("body") if body.get("name") in ("object", "goal")]:
        world.remove(body)
    marker = ElementTree.SubElement(world, "body", name="goal_marker", mocap="true", pos="0.45 -0.05 0")
    ElementTree.SubElement(
        marker, "geom", type="sphere", size="0.04", rgba="0.1 0.8 0.2 0.6", contype="0", conaffinity="0"
    )
    ElementTree.SubElement(world, "camera", name="side", pos="0.1 -2.6 1.3", xyaxes="1 0 0 0 0.45 0.9")
    return mujoco.MjModel.from_xml_string(ElementTree.tostring(root, encoding="unicode"))


def tip_position(model: mujoco.MjModel, data: mujoco.MjData) -> np.ndarray:
    """The tip's world XYZ in ``data`` (kinematics computed): the ``tips_arm`` body's centre of mass."""
    return data.xipos[model.body(TIP_BODY).id].copy()


def sample_reachable_goals(model: mujoco.MjModel, n: int, rng: np.random.Generator) -> np.ndarray:
    """``n`` tip positions of joint configurations uniform within the limits, inside the goal box and clear of the
    table (module docstring), (n, 3). Uses a scratch ``MjData``: an episode in progress is not disturbed."""
    n = checked_count(n)
    data = mujoco.MjData(model)
    low, high = model.jnt_range[:, 0], model.jnt_range[:, 1]
    goals: list[np.ndarray] = []
    while len(goals) < n:
        for angles in rng.uniform(low, high, size=(GOAL_DRAW_BATCH, model.nq)):
            data.qpos[:] = angles
            mujoco.mj_forward(model, data)  # kinematics and collisions (the arm is at rest)
            tip = tip_position(model, data)
            clear = all(data.contact[index].dist >= 0.0 for index in range(data.ncon))
            if clear and np.all(tip >= GOAL_LOW) and np.all(tip <= GOAL_HIGH):
                goals.append(tip)
    return np.array(goals[:n]).reshape(n, 3)


class Reacher7DofEnv(ArmTask):
    """Gym's 7-DoF striker/pusher arm; the goal is a reachable tip XYZ (module docstring)."""

    observation_names = OBSERVATION_NAMES
    goal_names = ("tip_x", "tip_y", "tip_z")
    success_distance = SUCCESS_DISTANCE
    render_camera = "side"

    def __init__(
        self, max_episode_steps: int, render_mode: str | None = None, width: int = 480, height: int = 480
    ) -> None:
        self._set_episode_settings(max_episode_steps, render_mode)
        self._set_model(build_model(), width, height)
        point = gym.spaces.Box(-np.inf, np.inf, shape=(3,), dtype=np.float64)
        self.observation_space = gym.spaces.Dict(
            {
                "observation": gym.spaces.Box(-np.inf, np.inf, shape=(len(OBSERVATION_NAMES),), dtype=np.float64),
                "achieved_goal": point,
                "desired_goal": point,
            }
        )
        low, high = self.model.actuator_ctrlrange.T
        self.action_space = gym.spaces.Box(low.astype(np.float32), high.astype(np.float32), dtype=np.float32)
        self._goal = 0.5 * (GOAL_LOW + GOAL_HIGH)

    # --- GoalTask contract ----------------------------------------------------------------------------

    def compute_reward(self, achieved_goal: np.ndarray, desired_goal: np.ndarray, info: Any) -> np.ndarray:
        return -self.goal_distance(achieved_goal, desired_goal)["distance"]

    def goal_distance(self, achieved_goal: np.ndarray, desired_goal: np.ndarray) -> dict[str, np.ndarray]:
        difference = np.asarray(achieved_goal, dtype=np.float64) - np.asarray(desired_goal, dtype=np.float64)
        if difference.shape[-1:] != (3,):
            raise ValueError(f"goals must have a last axis of size 3 (tip XYZ), got shape {difference.shape}")
        return {"distance": np.linalg.norm(difference, axis=-1)}

    def sample_goals(self, n: int, rng: np.random.Generator) -> np.ndarray:
        return sample_reachable_goals(self.model, n, rng)

    def evaluation_state(self) -> dict[str, np.ndarray]:
        return {"achieved_goal": tip_position(self.model, self.data), "desired_goal": self._goal.copy()}

    # --- Gymnasium API --------------------------------------------------------------------------------

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        options = self._reset_options(options)
        if "start_state" in options:
            qpos, qvel = self._checked_start(options["start_state"])
        else:  # the authors' reset: joints at 0, small velocity noise
            qpos = np.zeros(self.model.nq)
            qvel = self.np_random.uniform(-START_VELOCITY_NOISE, START_VELOCITY_NOISE, self.model.nv)
        self._goal = (
            self._checked_goal(options["goal"]) if "goal" in options else self.sample_goals(1, self.np_random)[0]
        )
        self._place(qpos, qvel)
        return self._observation(), self._info()

    def _checked_goal(self, value: Any) -> np.ndarray:
        goal = np.asarray(value, dtype=np.float64)
        if goal.shape != (3,) or not np.all(np.isfinite(goal)):
            raise ValueError(f"reset option 'goal' must be a finite 3-D tip position (XYZ), got {value!r}")
        if np.any(goal < GOAL_LOW) or np.any(goal > GOAL_HIGH):
            raise ValueError(
                f"reset option 'goal' {goal.tolist()} is outside the goal box {box_text(GOAL_LOW, GOAL_HIGH)}"
            )
        return goal.copy()

    def _checked_start(self, value: Any) -> tuple[np.ndarray, np.ndarray]:
        state = np.asarray(value, dtype=np.float64)
        nq = self.model.nq
        if state.shape not in ((nq,), (2 * nq,)) or not np.all(np.isfinite(state)):
            raise ValueError(
                f"reset option 'start_state' must be {nq} finite joint angles (started at rest) or {2 * nq} angles "
                f"and velocities, got {value!r}"
            )
        low, high = self.model.jnt_range.T
        if np.any(state[:nq] < low) or np.any(state[:nq] > high):
            raise ValueError(
                f"reset option 'start_state' joint angles {state[:nq].tolist()} leave the joint limits "
                f"{box_text(low, high)}"
            )
        velocity = state[nq:] if len(state) == 2 * nq else np.zeros(nq)
        return state[:nq].copy(), velocity

    def _observation(self) -> dict[str, np.ndarray]:
        tip = tip_position(self.model, self.data)
        return {
            "observation": np.concatenate([self.data.qpos, self.data.qvel, tip]),
            "achieved_goal": tip,
            "desired_goal": self._goal.copy(),
        }
