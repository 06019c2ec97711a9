"""TDM's locomotion tasks: Half-Cheetah goal velocity, Ant goal position, Ant goal position and velocity (thesis
§4.1.4, App. D.1.1.6; Fig 4.2 c-e, Fig D.1).

What the three share:

* **Episodes end when the goal is reached or at the horizon** (thesis §4.1.4): ``terminated`` is true once the goal
  distance is below the task's ``success_distance`` ([NS] in the thesis; the values chosen are below), and
  ``compute_terminated`` says the same for relabelled goals. This is unlike the suite's other tasks, which never
  terminate.
* Every goal dimension is a state dimension, named (``observation_names``, ``goal_names``; TDM is trained on the
  goal's dimensions, thesis §4.1.4: the cheetah's velocity, the ant's position or position and velocity).
* Gymnasium's MuJoCo assets, simulated with ``mujoco`` directly, one env step = 5 physics steps of 0.01 s (0.05 s),
  as Gym's; Gym's reset noise (U(−0.1, 0.1) on every ``qpos`` coordinate, 0.1·N(0, 1) on every ``qvel``
  coordinate, in that order, from the env's seeded generator).
* Reset options: ``goal`` (inside the task's goal box, else an error naming the box) and ``start_state`` (``qpos``,
  started at rest, or ``qpos`` + ``qvel``), both without noise.

**Half-Cheetah goal velocity** (``HalfCheetahGoalVelocityEnv``, Fig 4.2c). Gym's HalfCheetah (gymnasium's
``half_cheetah.xml``, the HalfCheetah-v5 body, unchanged). Observation (17-D): Gym's, ``qpos[1:]`` + ``qvel``; the
torso's forward velocity ``qvel[0]`` is its entry 8, as in the authors' code (rlkit v0.1.2 ``GoalXVelHalfCheetah``).
Goal (1-D): a desired forward velocity v* in m/s, drawn U[−6, 6] at every reset without a ``goal`` option (thesis:
"sampled uniformly in the range [−6, 6]" per rollout). Distance and reward: the ℓ1 norm |v − v*| (the reward is its
negative; Gym's forward and control rewards are not used). Success ([NS]): |v − v*| < 0.1 m/s. Horizon 99 (thesis).
Action: 6 motor commands in [−1, 1] (the asset's gears 120, 90, 60, 120, 60, 30).

**Ant goal position** (``AntGoalPositionEnv``, Fig 4.2d, Fig D.1). Gym's Ant with the gear lowered to 30 for every
motor (thesis; ``ant_full_state.build_model``, which is otherwise the Ant of the suite's other ant tasks: RK4, 0.01
s). Observation (29-D): ``qpos`` + ``qvel``. Goal (2-D): the torso's "centre of mass" XY as Gym's ``get_body_com`` gives
it, which is the torso body's frame origin (``qpos[:2]``, within 1 mm of its inertial centre), uniform in [−d, d]² with d = ``max_target_distance``. The thesis's "any position within
a 6-by-6 square", and Fig D.1's "maximum target distance was 5 instead of 6", are read as the authors' code reads
them (``GoalXYPosAnt(max_distance=6)`` samples U[−6, 6]²): d = 6, and d = 5 for Fig D.1's variant (another task id).
Distance and reward: the ℓ1 norm between torso XY and target XY (thesis; the authors' code used the Euclidean norm).
Success ([NS]; the authors' code never ended an episode on it): ℓ1 distance below 0.5 m. Horizon 50.

**Ant goal position and velocity** (``AntGoalPositionVelocityEnv``, Fig 4.2e). The same ant. Observation (31-D):
``qpos`` + ``qvel`` + the torso COM's XY displacement over the last step (zero after a reset). Goal (4-D): torso XY
uniform in [−1, 1]² and a velocity uniform in [−0.05, 0.05]² (thesis: a 1-by-1 square and a 0.05-by-0.05 box, read
as the authors' ``GoalXYPosAndVelAnt(max_distance=1, max_speed=0.05)`` samples them). The velocity is, as in the
authors' code, the torso COM's displacement over one env step (metres per 0.05 s step, so the box is ±1 m/s):
the units in which the thesis's box and weights were set. Distance and reward: 0.1·ℓ1(position) + 0.9·ℓ1(velocity)
(thesis: velocity weighted 0.9, position 0.1). Success: weighted distance below 0.005, the authors'
``done_threshold`` (the thesis gives none). Horizon 50.

Where the thesis's ants differ from these: Gym's Ant (and the authors') also ended an episode when the torso's height
left [0.2, 1.0] m; the thesis says episodes end at the goal or the horizon only, and so do these.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import gymnasium as gym
import gymnasium.envs.mujoco
import mujoco
import numpy as np

from .ant_full_state import FRAME_SKIP, RESET_NOISE_SCALE, TIMESTEP, AntTask, build_model
from .core import GoalTask
from .renderers import ModelCamera

CHEETAH_ASSET = Path(gymnasium.envs.mujoco.__file__).parent / "assets" / "half_cheetah.xml"  # HalfCheetah-v5's
CHEETAH_FRAME_SKIP = 5  # Gym's HalfCheetah: 0.05 s per step
MAX_GOAL_VELOCITY = 6.0  # v* ~ U[−6, 6] m/s (thesis)
CHEETAH_SUCCESS_DISTANCE = 0.1  # |v − v*| in m/s; [NS] in the thesis
CHEETAH_OBSERVATION_NAMES = (
    *("torso_z", "torso_angle", "bthigh", "bshin", "bfoot", "fthigh", "fshin", "ffoot"),
    *("torso_x_velocity", "torso_z_velocity", "torso_angular_velocity"),
    *(f"{joint}_velocity" for joint in ("bthigh", "bshin", "bfoot", "fthigh", "fshin", "ffoot")),
)

ANT_GEAR = 30.0  # thesis: lowered from Gym's 150 for every joint
MAX_TARGET_DISTANCE = 6.0  # goal XY in [−6, 6]² (Fig 4.2d); 5 for Fig D.1
POSITION_SUCCESS_DISTANCE = 0.5  # ℓ1 metres; [NS] in the thesis
POSITION_VELOCITY_MAX_DISTANCE = 1.0  # goal XY in [−1, 1]²
MAX_SPEED = 0.05  # goal velocity in [−0.05, 0.05]², metres per step
VELOCITY_WEIGHT, POSITION_WEIGHT = 0.9, 0.1  # thesis
POSITION_VELOCITY_SUCCESS_DISTANCE = 0.005  # weighted distance; the authors' done_threshold
_JOINTS = tuple(f"{part}_{leg}" for leg in range(1, 5) for part in ("hip", "ankle"))
ANT_OBSERVATION_NAMES = (
    *("torso_x", "torso_y", "torso_z", "torso_qw", "torso_qx", "torso_qy", "torso_qz", *_JOINTS),
    *("torso_x_velocity", "torso_y_velocity", "torso_z_velocity"),
    *("torso_x_angular_velocity", "torso_y_angular_velocity", "torso_z_angular_velocity"),
    *(f"{joint}_velocity" for joint in _JOINTS),
)


def _checked_count(n: Any) -> int:
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 0:
        raise ValueError(f"n must be a non-negative integer, got {n!r}")
    return int(n)


class EndsAtGoal(GoalTask):
    """A task whose episodes end once the goal distance is below ``success_distance`` (thesis §4.1.4)."""

    success_distance: float
    goal_low: np.ndarray
    goal_high: np.ndarray
    goal_description: str  # what the goal's entries are, for error messages

    def compute_reward(self, achieved_goal: np.ndarray, desired_goal: np.ndarray, info: Any) -> np.ndarray:
        return -self.goal_distance(achieved_goal, desired_goal)["distance"]

    def compute_terminated(self, achieved_goal: np.ndarray, desired_goal: np.ndarray, info: Any) -> np.ndarray:
        return self.goal_distance(achieved_goal, desired_goal)["distance"] < self.success_distance

    def _step_result(self) -> tuple[dict[str, np.ndarray], float, bool, bool, dict[str, Any]]:
        observation, reward, _, truncated, info = super()._step_result()
        return observation, reward, info["is_success"], truncated, info

    def _info(self) -> dict[str, Any]:
        state = self.evaluation_state()
        distance = self.goal_distance(state["achieved_goal"], state["desired_goal"])["distance"]
        return {"is_success": bool(distance < self.success_distance)}

    def sample_goals(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """``n`` goals uniform in the task's goal box, (n, goal_dim)."""
        return rng.uniform(self.goal_low, self.goal_high, size=(_checked_count(n), len(self.goal_low)))

    def _checked_goal(self, value: Any) -> np.ndarray:
        goal = np.asarray(value, dtype=np.float64)
        box = f"[{', '.join(f'{low:g}..{high:g}' for low, high in zip(self.goal_low, self.goal_high, strict=True))}]"
        if goal.shape != self.goal_low.shape or not np.all(np.isfinite(goal)):
            raise ValueError(
                f"reset option 'goal' must be a finite {len(self.goal_low)}-D {self.goal_description}, got {value!r}"
            )
        if np.any(goal < self.goal_low) or np.any(goal > self.goal_high):
            raise ValueError(f"reset option 'goal' {goal.tolist()} is outside the task's goal box {box}")
        return goal.copy()

    def _goal_difference(self, achieved_goal: np.ndarray, desired_goal: np.ndarray) -> np.ndarray:
        difference = np.asarray(achieved_goal, dtype=np.float64) - np.asarray(desired_goal, dtype=np.float64)
        if difference.shape[-1:] != self.goal_low.shape:
            raise ValueError(
                f"goals must have a last axis of size {len(self.goal_low)} ({self.goal_description}), "
                f"got shape {difference.shape}"
            )
        return difference


def _check_action(action: Any, shape: tuple[int, ...] | None) -> np.ndarray:
    action = np.asarray(action, dtype=np.float64)
    if action.shape != shape or not np.all(np.isfinite(action)):
        raise ValueError(
            f"action must be a finite array of shape {shape} (motor commands in [-1, 1], clamped by MuJoCo), "
            f"got {action!r}"
        )
    return action


class HalfCheetahGoalVelocityEnv(EndsAtGoal):
    """Gym's HalfCheetah; the goal is a forward velocity v* (m/s), the distance |v − v*| (module docstring)."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": int(round(1.0 / (TIMESTEP * CHEETAH_FRAME_SKIP)))}
    observation_names = CHEETAH_OBSERVATION_NAMES
    goal_names = ("torso_x_velocity",)
    success_distance = CHEETAH_SUCCESS_DISTANCE
    goal_description = "forward velocity in m/s"

    def __init__(
        self, max_episode_steps: int, render_mode: str | None = None, width: int = 480, height: int = 480
    ) -> None:
        self._set_episode_settings(max_episode_steps, render_mode)
        self._set_frame_size(width, height)
        self.model = mujoco.MjModel.from_xml_string(CHEETAH_ASSET.read_text())  # the asset includes no files
        self.data = mujoco.MjData(self.model)
        self.goal_low, self.goal_high = np.array([-MAX_GOAL_VELOCITY]), np.array([MAX_GOAL_VELOCITY])
        velocity = gym.spaces.Box(-np.inf, np.inf, shape=(1,), dtype=np.float64)
        self.observation_space = gym.spaces.Dict(
            {
                "observation": gym.spaces.Box(-np.inf, np.inf, shape=(len(self.observation_names),), dtype=np.float64),
                "achieved_goal": velocity,
                "desired_goal": velocity,
            }
        )
        self.action_space = gym.spaces.Box(-1.0, 1.0, shape=(self.model.nu,), dtype=np.float32)
        self._goal = np.array([MAX_GOAL_VELOCITY])
        self.camera = ModelCamera(self.model, "track", self.height, self.width)  # follows the torso
        self._steps = 0
        mujoco.mj_forward(self.model, self.data)

    def goal_distance(self, achieved_goal: np.ndarray, desired_goal: np.ndarray) -> dict[str, np.ndarray]:
        return {"distance": np.abs(self._goal_difference(achieved_goal, desired_goal)).sum(axis=-1)}

    def evaluation_state(self) -> dict[str, np.ndarray]:
        return {"achieved_goal": self.data.qvel[:1].copy(), "desired_goal": self._goal.copy()}

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        options = self._reset_options(options)
        self._goal = (
            self._checked_goal(options["goal"]) if "goal" in options else self.sample_goals(1, self.np_random)[0]
        )
        if "start_state" in options:
            qpos, qvel = self._checked_start(options["start_state"])
        else:  # Gym's reset noise, in its order: positions, then velocities
            qpos = self.model.qpos0 + self.np_random.uniform(-RESET_NOISE_SCALE, RESET_NOISE_SCALE, self.model.nq)
            qvel = RESET_NOISE_SCALE * self.np_random.standard_normal(self.model.nv)
        mujoco.mj_resetData(self.model, self.data)
        self.data.qpos[:], self.data.qvel[:] = qpos, qvel
        mujoco.mj_forward(self.model, self.data)
        self._steps = 0
        return self._observation(), self._info()

    def _checked_start(self, value: Any) -> tuple[np.ndarray, np.ndarray]:
        nq, nv = self.model.nq, self.model.nv
        state = np.asarray(value, dtype=np.float64)
        if state.shape not in ((nq,), (nq + nv,)) or not np.all(np.isfinite(state)):
            raise ValueError(
                f"reset option 'start_state' must be a finite {nq}-D qpos (started at rest) or a {nq + nv}-D "
                f"qpos + qvel, got {value!r}"
            )
        return state[:nq].copy(), state[nq:].copy() if len(state) > nq else np.zeros(nv)

    def step(self, action: Any):
        self.data.ctrl[:] = _check_action(action, self.action_space.shape)
        mujoco.mj_step(self.model, self.data, nstep=CHEETAH_FRAME_SKIP)
        return self._step_result()

    def _observation(self) -> dict[str, np.ndarray]:
        return {
            "observation": np.concatenate([self.data.qpos[1:], self.data.qvel]),
            "achieved_goal": self.data.qvel[:1].copy(),
            "desired_goal": self._goal.copy(),
        }

    def render(self) -> np.ndarray | None:
        return self.camera.frame(self.data) if self.render_mode == "rgb_array" else None

    def close(self) -> None:
        self.camera.close()


class AntGoalEnv(EndsAtGoal, AntTask):
    """Gym's Ant with gear 30 (thesis App. D.1.1.6) and a goal made of the torso's XY, and its velocity where
    ``with_velocity``; the distance is a weighted ℓ1 norm (module docstring)."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": int(round(1.0 / (TIMESTEP * FRAME_SKIP)))}
    render_camera = "track"
    coverage_dims = (0, 1)  # the torso XY
    with_velocity: bool

    def __init__(
        self,
        max_episode_steps: int,
        max_target_distance: float,
        max_speed: float = 0.0,
        render_mode: str | None = None,
        width: int = 480,
        height: int = 480,
    ) -> None:
        self._set_episode_settings(max_episode_steps, render_mode)
        if not max_target_distance > 0 or not np.isfinite(max_target_distance):
            raise ValueError(f"max_target_distance must be a positive number of metres, got {max_target_distance!r}")
        self._set_frame_size(width, height)
        self.max_target_distance = float(max_target_distance)
        self.model = build_model(ANT_GEAR)
        self.data = mujoco.MjData(self.model)
        bound = np.full(2, self.max_target_distance)
        if self.with_velocity:
            bound = np.concatenate([bound, np.full(2, max_speed)])
        self.goal_low, self.goal_high = -bound, bound
        goal = gym.spaces.Box(-np.inf, np.inf, shape=(len(self.goal_names),), dtype=np.float64)
        self.observation_space = gym.spaces.Dict(
            {
                "observation": gym.spaces.Box(-np.inf, np.inf, shape=(len(self.observation_names),), dtype=np.float64),
                "achieved_goal": goal,
                "desired_goal": goal,
            }
        )
        self.action_space = gym.spaces.Box(-1.0, 1.0, shape=(self.model.nu,), dtype=np.float32)
        self.nominal_start = self.model.qpos0.copy()  # Gym's init_qpos, before the reset noise
        self._goal = self.goal_high.copy()
        self.camera = ModelCamera(self.model, self.render_camera, self.height, self.width)
        self._steps = 0
        self._previous_xy = self.nominal_start[:2].copy()
        mujoco.mj_resetData(self.model, self.data)
        mujoco.mj_forward(self.model, self.data)

    def _achieved(self) -> np.ndarray:
        xy = self.data.qpos[:2].copy()  # the torso's frame origin, Gym's get_body_com
        return np.concatenate([xy, xy - self._previous_xy]) if self.with_velocity else xy

    def evaluation_state(self) -> dict[str, np.ndarray]:
        return {"achieved_goal": self._achieved(), "desired_goal": self._goal.copy()}

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        options = self._reset_options(options)
        self._goal = (
            self._checked_goal(options["goal"]) if "goal" in options else self.sample_goals(1, self.np_random)[0]
        )
        self._start(options)
        self._previous_xy = self.data.qpos[:2].copy()  # no displacement before the first step (the authors' too)
        return self._observation(), self._info()

    def step(self, action: Any):
        self._previous_xy = self.data.qpos[:2].copy()
        return super().step(action)

    def _observation(self) -> dict[str, np.ndarray]:
        achieved = self._achieved()
        state = [self.data.qpos, self.data.qvel, achieved[2:]]  # the displacement is empty without velocity goals
        return {"observation": np.concatenate(state), "achieved_goal": achieved, "desired_goal": self._goal.copy()}


class AntGoalPositionEnv(AntGoalEnv):
    """TDM's Ant target-position task: torso XY to a target in [−d, d]², ℓ1 distance (module docstring)."""

    with_velocity = False
    observation_names = ANT_OBSERVATION_NAMES
    goal_names = ("torso_x", "torso_y")
    success_distance = POSITION_SUCCESS_DISTANCE
    goal_description = "torso XY target in metres"

    def __init__(
        self,
        max_episode_steps: int,
        max_target_distance: float = MAX_TARGET_DISTANCE,
        render_mode: str | None = None,
        width: int = 480,
        height: int = 480,
    ) -> None:
        super().__init__(max_episode_steps, max_target_distance, 0.0, render_mode, width, height)

    def goal_distance(self, achieved_goal: np.ndarray, desired_goal: np.ndarray) -> dict[str, np.ndarray]:
        return {"distance": np.abs(self._goal_difference(achieved_goal, desired_goal)).sum(axis=-1)}


class AntGoalPositionVelocityEnv(AntGoalEnv):
    """TDM's Ant target position-and-velocity task: 0.1·ℓ1(position) + 0.9·ℓ1(velocity) (module docstring)."""

    with_velocity = True
    observation_names = (*ANT_OBSERVATION_NAMES, "torso_x_step", "torso_y_step")
    goal_names = ("torso_x", "torso_y", "torso_x_step", "torso_y_step")
    success_distance = POSITION_VELOCITY_SUCCESS_DISTANCE
    goal_description = "torso XY target in metres and XY velocity in metres per step"

    def __init__(
        self, max_episode_steps: int, render_mode: str | None = None, width: int = 480, height: int = 480
    ) -> None:
        super().__init__(max_episode_steps, POSITION_VELOCITY_MAX_DISTANCE, MAX_SPEED, render_mode, width, height)

    def goal_distance(self, achieved_goal: np.ndarray, desired_goal: np.ndarray) -> dict[str, np.ndarray]:
        difference = np.abs(self._goal_difference(achieved_goal, desired_goal))
        position, velocity = difference[..., :2].sum(axis=-1), difference[..., 2:].sum(axis=-1)
        return {
            "distance": POSITION_WEIGHT * position + VELOCITY_WEIGHT * velocity,
            "position": position,
            "velocity": velocity,
        }
