"""Sawyer Window and Sawyer Faucet: Meta-World v3 scenes as 6-D goalbench tasks (thesis ODAC, App. B.4.1).

The thesis's state and goal are 6-D: the end-effector XYZ, then the XYZ of the window's or faucet's end
point. Meta-World's own 39-D observation is not used; the 6-D state is read from the simulator:

* hand: Meta-World's ``tcp_center``, the midpoint of the ``rightEndEffector`` and ``leftEndEffector``
  sites (the hand position Meta-World itself observes);
* end point: the midpoint of the scene's two handle sites. Window: ``handleOpenStart`` and
  ``handleCloseStart`` (on the sash's handle bar, body ``windowb_a``); faucet: ``handleStartOpen`` and
  ``handleStartClose``, whose midpoint is the tip of the handle, 0.175 m from the knob's hinge axis.

Scenes (``metaworld.env_dict.ALL_V3_ENVIRONMENTS``), chosen so that Meta-World's own task is the thesis's:

* window: ``window-close-v3``. The sash slides on joint ``window_slide`` (world +x, range [0, 0.2] m);
  it starts open (0.2, Meta-World's start) and the goal is closed (0.0).
* faucet: ``faucet-open-v3``. The knob turns on hinge ``knob_Joint_1`` (world +z, range ±1.57 rad); it
  starts at 0 (handle pointing at the robot) and the goal is +π/2, 90° counter-clockwise seen from
  above (Meta-World's open target, ``faucetBase`` + (0.175, 0, 0.125), is that angle). π/2 lies 0.8 mrad
  beyond the joint's limit 1.57, a 0.14 mm gap at the tip, far below any threshold.

The desired outcome (the thesis's fixed goal): the hand at the end point's start position (the "initial
window/faucet position") and the end point where the closed window / turned faucet puts it. It is
computed from the scene's kinematics (``end_points``), which the tests check against the simulator.

Actions are 3-D in [−1, 1] (the thesis's "change in position in each XYZ direction"; its "2 dimension"
is an inconsistency): Meta-World moves its mocap target by 0.01·a m per axis per step (clipped to the
scene's mocap box) and the hand follows it through a weld constraint, so under a constant action the
hand's speed settles within about 20 steps at 0.01·a m per step. Meta-World's fourth action, the
gripper, is held at +1 (closed: the value Meta-World's own scripted policies use on both tasks).
Out-of-range actions are clipped, as Meta-World does.

Start and randomness ([NS] in the thesis beyond "the hand starts away from the window and faucet"):

* objects sit at the centre of the region Meta-World draws their placement from: window
  (0, 0.825, 0.2), faucet (0, 0.825, 0); Meta-World's placement draw is frozen to these (``set_task``
  with a fixed ``rand_vec``), so the desired outcome is the same in every episode;
* the articulation starts at the scene's start value (window open, faucet at 0);
* the hand is held, before the episode, at a target drawn by ``reset(seed=...)`` uniformly from
  ``HAND_START_LOW``-``HAND_START_HIGH``, a 4 cm box whose corner is Meta-World's fixed hand start
  (0, 0.4, 0.2), about 0.37 m (window) and 0.24 m (faucet) from the handle. This is the only
  randomness: Meta-World's dynamics are deterministic.

Reset options (how an evaluator pins an episode):

* ``goal``: a 6-D point (hand XYZ, end point XYZ), each half inside Meta-World's bound on observed
  positions (``WORKSPACE_LOW``-``WORKSPACE_HIGH``, which is also the observation space); default: the
  desired outcome above.
* ``start_state``: 4-D, the hand's start target XYZ (inside the hand start box; Meta-World's
  ``hand_init_pos``: the hand is driven there for Meta-World's 50 reset steps and its ``tcp_center``
  settles about 5 cm below it) and the articulation (window slide in m / faucet angle in rad, inside the
  joint range), written to the joint's qpos after Meta-World's reset.

Goal distribution (``sample_goals``, for relabelling; [NS]): reachable outcomes, the hand uniform in a
box in front of the object where it moves freely (``hand_goal_low``-``hand_goal_high`` of the scene) and
the end point where a uniform draw from the joint's whole range puts it (on the slide's segment, on the
handle tip's arc). Hand poses that would intersect the handle are not excluded.

Reward: ``compute_reward`` is −‖achieved − desired‖ in the 6-D goal space, vectorised over leading axes.
Meta-World's own benchmark reward (its v2 reward of window-close / faucet-open, in [0, 10], which the
thesis's SAC-oracle uses) comes in ``info["benchmark_reward"]`` at every reset and step, with
``info["benchmark_success"]`` (Meta-World's success flag). It is Meta-World's reward for the thesis's
fixed task and does not follow a ``goal`` option; it rewards the hand staying at the handle, not its
return to the handle's start. ``info["is_success"]``: 6-D distance below
``SUCCESS_DISTANCE``.

Rendering passes ``render_mode="rgb_array"`` to Meta-World (headless backend: ``envs/headless_gl.py``).
"""

from __future__ import annotations

import pickle
from dataclasses import dataclass
from typing import Any, cast

import mujoco
import numpy as np
from gymnasium import spaces
from metaworld.env_dict import ALL_V3_ENVIRONMENTS
from metaworld.sawyer_xyz_env import RenderMode, SawyerXYZEnv
from metaworld.types import Task

from .core import WrappedGoalTask, deprecated_alias

SUCCESS_DISTANCE = 0.05  # 6-D distance; Meta-World's window TARGET_RADIUS. The thesis gives none ([NS])
ACTION_SCALE = 0.01  # Meta-World's action_scale: mocap displacement (m) per unit action per step
GRIPPER_COMMAND = 1.0  # Meta-World's fourth action, held closed
# Meta-World's bound on every position it observes (SawyerXYZEnv._HAND_SPACE): the box of each XYZ half of
# observations and goals.
WORKSPACE_LOW = np.array([-0.525, 0.348, -0.0525])
WORKSPACE_HIGH = np.array([0.525, 1.025, 0.7])
HAND_START_LOW = np.array([-0.02, 0.40, 0.18])  # hand start targets (mocap); y ≥ 0.40 is the mocap box edge
HAND_START_HIGH = np.array([0.02, 0.44, 0.22])
_HAND_SITES = ("rightEndEffector", "leftEndEffector")  # Meta-World's tcp_center is their midpoint


@dataclass(frozen=True)
class ArticulatedScene:
    """What distinguishes the two tasks: the Meta-World scene, its articulated joint and handle sites."""

    name: str  # the object, as metrics and messages call it
    inner_env: str  # Meta-World v3 env name
    object_position: tuple[float, float, float]  # fixed placement (Meta-World's frozen rand_vec)
    joint: str  # the articulation's joint
    unit: str  # the articulation's unit, for messages
    start_articulation: float
    goal_articulation: float
    end_point_sites: tuple[str, str]  # the end point is their midpoint
    hand_goal_low: tuple[float, float, float]  # box of hand goals sample_goals draws ([NS]): in front of
    hand_goal_high: tuple[float, float, float]  # the object, where the hand moves freely


WINDOW = ArticulatedScene(
    name="window",
    inner_env="window-close-v3",
    object_position=(0.0, 0.825, 0.2),
    joint="window_slide",
    unit="m",
    start_articulation=0.2,
    goal_articulation=0.0,
    end_point_sites=("handleOpenStart", "handleCloseStart"),
    hand_goal_low=(-0.1, 0.42, 0.05),
    hand_goal_high=(0.3, 0.75, 0.35),
)
FAUCET = ArticulatedScene(
    name="faucet",
    inner_env="faucet-open-v3",
    object_position=(0.0, 0.825, 0.0),
    joint="knob_Joint_1",
    unit="rad",
    start_articulation=0.0,
    goal_articulation=np.pi / 2,
    end_point_sites=("handleStartOpen", "handleStartClose"),
    hand_goal_low=(-0.25, 0.42, 0.05),
    hand_goal_high=(0.25, 0.85, 0.3),
)


def _check_count(n: int) -> int:
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 0:
        raise ValueError(f"n must be a non-negative integer, got {n!r}")
    return int(n)


def sample_hand_starts(n: int, rng: np.random.Generator) -> np.ndarray:
    """(n, 3) hand start targets, uniform in the hand start box (what a plain ``reset(seed=...)`` draws)."""
    return rng.uniform(HAND_START_LOW, HAND_START_HIGH, size=(_check_count(n), 3))


def _rotate_about_axis(vectors: np.ndarray, axis: np.ndarray, angles: np.ndarray) -> np.ndarray:
    """Rodrigues' rotation of ``vectors`` (3,) by ``angles`` (...,) about the unit ``axis``: (..., 3)."""
    angles = np.asarray(angles, dtype=np.float64)[..., None]
    return (
        vectors * np.cos(angles)
        + np.cross(axis, vectors) * np.sin(angles)
        + axis * (axis @ vectors) * (1.0 - np.cos(angles))
    )


class MetaWorldArticulatedEnv(WrappedGoalTask):
    """A Meta-World v3 scene with one articulated object as a 6-D goal-reaching task (see the module doc)."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 80}  # Meta-World: 5 frames of 2.5 ms per step
    scene: ArticulatedScene
    observation_space: spaces.Dict
    _inner: SawyerXYZEnv
    provides_benchmark_reward = True

    def __init__(
        self, max_episode_steps: int, render_mode: str | None = None, width: int = 480, height: int = 480
    ) -> None:
        self._set_episode_settings(max_episode_steps, render_mode)
        scene = self.scene
        inner_class = ALL_V3_ENVIRONMENTS[scene.inner_env]
        # _set_episode_settings has checked render_mode: None or "rgb_array", one of Meta-World's RenderMode
        self._inner = inner_class(render_mode=cast("RenderMode | None", render_mode), width=width, height=height)
        # Meta-World's public way to fix a task: freezing its placement draw makes the objects' positions fixed.
        self._inner.set_task(
            Task(
                env_name=scene.inner_env,
                data=pickle.dumps(
                    {"env_cls": inner_class, "rand_vec": np.array(scene.object_position), "partially_observable": True}
                ),
            )
        )
        self._inner.max_path_length = self.max_episode_steps  # one horizon; Meta-World's default is 500
        self._model, self._data = self._inner.model, self._inner.data
        self._joint = self._model.joint(scene.joint)
        self.articulation_range = self._model.jnt_range[self._joint.id].copy()
        self._qpos_address = int(self._joint.qposadr[0])
        self._qvel_address = int(self._joint.dofadr[0])

        self._inner.reset()  # place the object, then read the joint's frame and the end point at zero
        self._set_articulation(0.0)
        self._joint_axis = self._data.xaxis[self._joint.id].copy()
        self._joint_anchor = self._data.xanchor[self._joint.id].copy()
        self._end_point_at_zero = self._end_point()
        self._is_hinge = int(self._model.jnt_type[self._joint.id]) == mujoco.mjtJoint.mjJNT_HINGE

        self.desired_outcome = np.concatenate(
            [self.end_points(scene.start_articulation), self.end_points(scene.goal_articulation)]
        )
        low, high = np.tile(WORKSPACE_LOW, 2), np.tile(WORKSPACE_HIGH, 2)
        self.observation_space = spaces.Dict(
            {key: spaces.Box(low, high, dtype=np.float64) for key in ("observation", "achieved_goal", "desired_goal")}
        )
        self.action_space = spaces.Box(-1.0, 1.0, shape=(3,), dtype=np.float32)
        self._goal = self.desired_outcome.copy()
        self._benchmark: tuple[float, bool] | None = None  # Meta-World's (reward, success); None before reset
        self._steps = 0

    # --- geometry ------------------------------------------------------------------------------------

    def end_points(self, articulation: np.ndarray | float) -> np.ndarray:
        """End point XYZ for articulation values (...,) -> (..., 3): a shift along the slide axis (window)
        or a rotation about the hinge axis (faucet) of the end point at articulation zero."""
        articulation = np.asarray(articulation, dtype=np.float64)
        if self._is_hinge:
            arm = self._end_point_at_zero - self._joint_anchor
            return self._joint_anchor + _rotate_about_axis(arm, self._joint_axis, articulation)
        return self._end_point_at_zero + articulation[..., None] * self._joint_axis

    def articulation(self) -> float:
        """The joint's current position (window slide in m, faucet angle in rad)."""
        return float(self._data.qpos[self._qpos_address])

    # --- GoalTask contract ---------------------------------------------------------------------------

    def compute_reward(self, achieved_goal: np.ndarray, desired_goal: np.ndarray, info: Any) -> np.ndarray:
        return -self.goal_distance(achieved_goal, desired_goal)["distance"]

    def goal_distance(self, achieved_goal: np.ndarray, desired_goal: np.ndarray) -> dict[str, np.ndarray]:
        achieved, desired = np.broadcast_arrays(
            np.asarray(achieved_goal, dtype=np.float64), np.asarray(desired_goal, dtype=np.float64)
        )
        if achieved.shape[-1:] != (6,):
            raise ValueError(
                f"goals must have a last axis of size 6 (hand XYZ, {self.scene.name} end point XYZ), "
                f"got shape {achieved.shape}"
            )
        difference = achieved - desired
        return {
            "distance": np.linalg.norm(difference, axis=-1),
            "hand": np.linalg.norm(difference[..., :3], axis=-1),
            "object": np.linalg.norm(difference[..., 3:], axis=-1),
        }

    def sample_goals(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """``n`` reachable outcomes, shape (n, 6): the hand uniform in the scene's hand goal box and the end
        point where an articulation drawn uniformly from the joint's range puts it."""
        n = _check_count(n)
        hands = rng.uniform(self.scene.hand_goal_low, self.scene.hand_goal_high, size=(n, 3))
        articulations = rng.uniform(*self.articulation_range, size=n)
        return np.concatenate([hands, self.end_points(articulations)], axis=-1)

    def evaluation_state(self) -> dict[str, np.ndarray]:
        self._require_reset()
        return {
            "achieved_goal": self._state(),
            "desired_goal": self._goal.copy(),
            "articulation": np.array(self.articulation()),
            "hand_target": self._data.mocap_pos[0].copy(),
        }

    # --- Gymnasium API -------------------------------------------------------------------------------

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        options = self._reset_options(options)
        goal = self._checked_goal(options["goal"]) if "goal" in options else self.desired_outcome.copy()
        if "start_state" in options:
            hand_start, articulation = self._checked_start(options["start_state"])
        else:
            hand_start, articulation = sample_hand_starts(1, self.np_random)[0], self.scene.start_articulation
        self._inner.hand_init_pos = hand_start  # Meta-World drives the hand here during its reset
        self._inner.reset()
        self._set_articulation(articulation)
        self._goal = goal
        reward, info = self._inner.evaluate_state(self._inner._get_obs(), np.zeros(4, dtype=np.float32))
        self._benchmark = (float(reward), bool(info["success"]))
        self._steps = 0
        return self._observation(), self._info()

    def step(self, action: Any):
        self._require_reset()
        action = np.asarray(action, dtype=np.float32)
        if action.shape != (3,) or not np.all(np.isfinite(action)):
            raise ValueError(
                f"action must be a finite array of shape (3,) (hand dx, dy, dz, each in [-1, 1]; "
                f"larger values are clipped), got {action!r}"
            )
        _, reward, _, _, info = self._inner.step(np.append(np.clip(action, -1.0, 1.0), np.float32(GRIPPER_COMMAND)))
        self._benchmark = (float(reward), bool(info["success"]))
        return self._step_result()

    # --- helpers -------------------------------------------------------------------------------------

    def _set_articulation(self, value: float) -> None:
        self._data.qpos[self._qpos_address] = value
        self._data.qvel[self._qvel_address] = 0.0
        mujoco.mj_forward(self._model, self._data)  # Meta-World leaves site positions stale after its reset

    def _end_point(self) -> np.ndarray:
        first, second = (self._data.site(name).xpos for name in self.scene.end_point_sites)
        return (first + second) / 2.0

    def _state(self) -> np.ndarray:
        hand = np.mean([self._data.site(name).xpos for name in _HAND_SITES], axis=0)
        return np.concatenate([hand, self._end_point()])

    def _checked_goal(self, value: Any) -> np.ndarray:
        goal = np.asarray(value, dtype=np.float64)
        if goal.shape != (6,) or not np.all(np.isfinite(goal)):
            raise ValueError(
                f"reset option 'goal' must be a finite 6-D point (hand XYZ, {self.scene.name} end "
                f"point XYZ), got {value!r}"
            )
        if not self.observation_space["desired_goal"].contains(goal):
            raise ValueError(
                f"reset option 'goal' {goal.tolist()} is outside the workspace: each XYZ half must lie "
                f"in {WORKSPACE_LOW.tolist()} to {WORKSPACE_HIGH.tolist()}"
            )
        return goal.copy()

    def _checked_start(self, value: Any) -> tuple[np.ndarray, float]:
        start = np.asarray(value, dtype=np.float64)
        if start.shape != (4,) or not np.all(np.isfinite(start)):
            raise ValueError(
                f"reset option 'start_state' must be finite and 4-D (hand start XYZ, {self.scene.name} "
                f"articulation in {self.scene.unit}), got {value!r}"
            )
        hand, articulation = start[:3], float(start[3])
        if np.any(hand < HAND_START_LOW) or np.any(hand > HAND_START_HIGH):
            raise ValueError(
                f"reset option 'start_state': hand start {hand.tolist()} is outside the hand start box "
                f"{HAND_START_LOW.tolist()} to {HAND_START_HIGH.tolist()}"
            )
        low, high = self.articulation_range
        if not low <= articulation <= high:
            raise ValueError(
                f"reset option 'start_state': {self.scene.name} articulation {articulation} "
                f"{self.scene.unit} is outside the joint range [{low}, {high}]"
            )
        return hand, articulation

    def _require_reset(self) -> None:
        if self._benchmark is None:
            raise RuntimeError(f"{type(self).__name__} has no state before the first reset(); call reset() first")

    def _observation(self) -> dict[str, np.ndarray]:
        state = self._state()
        return {"observation": state, "achieved_goal": state.copy(), "desired_goal": self._goal.copy()}

    def _info(self) -> dict[str, Any]:
        distance = self.goal_distance(self._state(), self._goal)["distance"]
        assert self._benchmark is not None, "info is asked for after a reset"
        reward, success = self._benchmark
        return {
            "is_success": bool(distance < SUCCESS_DISTANCE),
            "benchmark_reward": reward,
            "benchmark_success": success,
        }


class SawyerWindowEnv(MetaWorldArticulatedEnv):
    """Sawyer Window: close Meta-World's sliding window, then bring the hand to where its handle started."""

    scene = WINDOW


class SawyerFaucetEnv(MetaWorldArticulatedEnv):
    """Sawyer Faucet: turn Meta-World's faucet 90° counter-clockwise, then bring the hand to where its
    handle started."""

    scene = FAUCET


def __getattr__(name: str) -> type:
    return deprecated_alias(
        __name__, name, {"MetaWorldArticulatedTask": MetaWorldArticulatedEnv}
    )  # the old name, for one release
