"""Meta-RL task families (thesis §5.2, SMAC): a family of tasks that differ in a hidden parameter, split once into
fixed train and test tasks, and the toy 2-D point "direction" family.

A **task family** (``TaskFamily``) holds its train and test tasks' parameters, drawn once from a fixed seed by the
family's sampler and identified by their SHA-256 (``content_hash``), so every method trains on the same train tasks and
every evaluation adapts to the same unseen test tasks (Table E.5: the target velocities and directions are pre-sampled
once and reused). ``tasks(split)`` returns one split; an unknown split is an error that names the valid ones.

The tasks are goal tasks (``envs/core.py``): a task's parameter is its ``desired_goal`` and the reward is the batched
``compute_reward(achieved_goal, desired_goal)``, so a multi-task oracle can be given the parameter and goal
relabelling can recompute rewards under another task's parameter. A meta-RL agent never sees it: the meta-evaluator
(``benchmark/meta.py``) removes ``desired_goal`` from what it shows the agent and shows the previous step's reward
instead; the agent has to infer the task from its own history.

**Point direction** (``PointDirectionEnv``; *not in the thesis*: the cheap, labelled proxy the issue asks for, for the
z-shift diagnostic of Fig 5.7): a point in the plane moved by its action, a ∈ [−1, 1]² scaled into the unit disc
(v = a / max(1, ‖a‖): no direction is faster than another), ``STEP`` per unit; the task is a direction d on the unit
circle and the reward the velocity along it, r = (Δp / STEP) · d = v · d, at most 1 (v = d).
``observation`` = the share of the episode gone, t / H: the position is not observed (as the Ant Direction's is not),
since where the point is says which way it went, and a policy cloned from data that went the task's way would then
read the task off its position instead of inferring it from rewards. ``achieved_goal`` = the last step's velocity v,
``desired_goal`` = d; ``evaluation_state`` reports the position (``xy``, from the origin). The family: 100 train and 20 test directions, uniform angles from seed ``POINT_FAMILY_SEED``.

**Cheetah Velocity** (``CheetahVelocityEnv``, Fig 5.10; App. E.2.2): Gym's HalfCheetah (the body and physics of
``envs/tdm_locomotion.py``'s goal-velocity cheetah, Gym's reset noise), the task a target forward velocity v* drawn
U[0, 3] m/s, 100 train and 30 test targets (Table E.5). Reward: r = −|v − v*|, v the torso's forward velocity
``qvel[0]``: the thesis's "absolute difference product" [AMBIG] read as PEARL and BOReL define the task. State
(20-D): the thesis lists the z-position, x- and z-velocity, joint angles and angular velocities, the y-angle and the
centre of mass's XYZ, which does not add up to its 20 [AMBIG]; here Gym's 17 (``qpos[1:]``: z, the y-angle, 6 joint
angles; ``qvel``: x-, z- and angular velocity, 6 joint velocities) and the whole body's centre of mass XYZ (3), which
is 20 and holds every listed part. Episodes never end early (the goal-velocity task of Chapter 4.1 ends at the goal;
a meta-RL episode runs its 200 steps).

**Ant Direction** (``AntDirectionEnv``, Figs 5.7, 5.10, 5.11): Gym's Ant (``envs/ant_full_state.py``'s model, RK4 at
0.01 s, 5 physics steps per action, Ant-v3's reset noise) at Gym's gear 150 (the thesis gives none for this task:
[NS]), the task a direction d on the unit circle, 100 train and 20 test directions (Table E.5). Reward: the torso's
XY velocity (its displacement over the step over 0.05 s) dotted with d, as the thesis states it (PEARL's version
also had control and contact costs and a survival bonus). State (20-D, as the thesis lists it): the torso's
orientation quaternion (4), the 8 joint angles and the 8 joint velocities; the torso's position is not in it, so
the direction is never read off where the ant is. ``achieved_goal`` = the XY velocity, ``desired_goal`` = d;
``evaluation_state`` reports the torso's XY (Fig 5.11's trajectories). No termination, also not when it flips.
"""

from __future__ import annotations

import hashlib
from collections.abc import Callable
from dataclasses import dataclass
from functools import cached_property
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np

from .ant_full_state import FRAME_SKIP, TIMESTEP, AntTask, build_model
from .core import GoalTask
from .renderers import ModelCamera
from .tdm_locomotion import HalfCheetahGoalVelocityEnv

SPLITS = ("train", "test")
STEP = 0.1  # the point's displacement per unit of action
POINT_FAMILY_SEED = 5201  # any constant ("52" for §5.2)
POINT_TRAIN_TASKS, POINT_TEST_TASKS = 100, 20
CHEETAH_FAMILY_SEED = 5203
ANT_FAMILY_SEED = 5205
ANT_DIRECTION_GEAR = 150.0  # Gym's Ant ([NS] for this task)
MAX_TARGET_VELOCITY = 3.0  # v* ~ U[0, 3] m/s (App. E.2.2)


@dataclass(frozen=True)
class TaskFamily:
    """A meta-RL task family: ``train`` and ``test`` tasks' parameters (n, d), drawn once by ``sampler(n, rng)`` from
    ``seed``, train first."""

    name: str
    sampler: Callable[[int, np.random.Generator], np.ndarray]
    train_count: int
    test_count: int
    seed: int

    @cached_property
    def _splits(self) -> dict[str, np.ndarray]:
        rng = np.random.default_rng(self.seed)
        parameters = np.asarray(self.sampler(self.train_count + self.test_count, rng), dtype=np.float64)
        train, test = parameters[: self.train_count], parameters[self.train_count :]
        for j, task in enumerate(test):
            same = np.flatnonzero(np.all(train == task, axis=-1))
            if same.size:
                raise ValueError(
                    f"task family {self.name}: test task {j} {task.tolist()} is train task {int(same[0])}: the splits "
                    "overlap, so an evaluation on them would not be on unseen tasks"
                )
        return {"train": train, "test": test}

    def tasks(self, split: str) -> np.ndarray:
        """The split's task parameters (a copy: nothing a caller does changes the family)."""
        if split not in SPLITS:
            raise ValueError(f"unknown task split {split!r} of {self.name}; valid splits: {list(SPLITS)}")
        return self._splits[split].copy()

    def sample_train(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """``n`` train tasks drawn uniformly (what a training loop and relabelling draw: test tasks stay unseen)."""
        train = self._splits["train"]
        return train[rng.integers(len(train), size=n)].copy()

    def content_hash(self) -> str:
        """SHA-256 of both splits (float64, shapes included): what evaluations and datasets are tied to."""
        digest = hashlib.sha256(self.name.encode())
        for split in SPLITS:
            parameters = np.ascontiguousarray(self._splits[split])
            digest.update(f"{split}:{parameters.shape}".encode())
            digest.update(parameters.tobytes())
        return digest.hexdigest()


def unit_directions(n: int, rng: np.random.Generator) -> np.ndarray:
    """``n`` directions on the unit circle, uniform angles, (n, 2)."""
    angles = rng.uniform(0.0, 2.0 * np.pi, size=n)
    return np.stack([np.cos(angles), np.sin(angles)], axis=1)


def target_velocities(n: int, rng: np.random.Generator) -> np.ndarray:
    """``n`` target forward velocities U[0, 3] m/s, (n, 1)."""
    return rng.uniform(0.0, MAX_TARGET_VELOCITY, size=(n, 1))


POINT_DIRECTIONS = TaskFamily(
    "point_direction", unit_directions, POINT_TRAIN_TASKS, POINT_TEST_TASKS, POINT_FAMILY_SEED
)
CHEETAH_VELOCITIES = TaskFamily("cheetah_velocity", target_velocities, 100, 30, CHEETAH_FAMILY_SEED)  # Table E.5
ANT_DIRECTIONS = TaskFamily("ant_direction", unit_directions, 100, 20, ANT_FAMILY_SEED)  # Table E.5


def velocity_along(velocities: np.ndarray, directions: np.ndarray) -> np.ndarray:
    """The direction tasks' reward, batched over leading axes: r = v · d."""
    return np.sum(np.asarray(velocities, np.float64) * np.asarray(directions, np.float64), axis=-1)


def checked_direction(value: Any) -> np.ndarray:
    """A direction task's parameter: a unit 2-D vector, else an error saying what was wrong."""
    direction = np.asarray(value, dtype=np.float64)
    if direction.shape != (2,) or not np.all(np.isfinite(direction)) or not np.isclose(np.linalg.norm(direction), 1.0):
        raise ValueError(f"a direction task is a unit 2-D direction, got {np.asarray(value).tolist()}")
    return direction.copy()


class PointDirectionEnv(GoalTask):
    """The toy point-direction task (module docstring)."""

    family = POINT_DIRECTIONS

    def __init__(self, max_episode_steps: int = 50, render_mode: str | None = None) -> None:
        self._set_episode_settings(max_episode_steps, render_mode)
        clock = gym.spaces.Box(0.0, 1.0, shape=(1,), dtype=np.float64)
        unit = gym.spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float64)
        self.observation_space = gym.spaces.Dict({"observation": clock, "achieved_goal": unit, "desired_goal": unit})
        self.action_space = gym.spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        self._position = np.zeros(2)
        self._velocity = np.zeros(2)
        self._goal = self.family.tasks("train")[0]
        self._steps = 0

    def sample_goals(self, n: int, rng: np.random.Generator) -> np.ndarray:
        return self.family.sample_train(n, rng)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        options = self._reset_options(options)
        if "start_state" in options:
            start = np.asarray(options["start_state"], dtype=np.float64)
            if start.shape != (2,) or not np.all(np.isfinite(start)):
                raise ValueError(f"a point-direction start state is a finite 2-D position, got {start.tolist()}")
            self._position = start.copy()
        else:
            self._position = np.zeros(2)
        if "goal" in options:
            self._goal = checked_direction(options["goal"])
        else:
            self._goal = self.sample_goals(1, self.np_random)[0]
        self._velocity = np.zeros(2)
        self._steps = 0
        return self._observation(), self._info()

    def step(self, action: Any):
        action = np.asarray(action, dtype=np.float64)
        if action.shape != (2,) or not np.all(np.isfinite(action)):
            raise ValueError(f"a point-direction action is 2 finite numbers, got {action.tolist()}")
        action = np.clip(action, -1.0, 1.0)
        self._velocity = action / max(1.0, float(np.linalg.norm(action)))
        self._position = self._position + STEP * self._velocity
        return self._step_result()

    def compute_reward(self, achieved_goal: np.ndarray, desired_goal: np.ndarray, info: Any) -> np.ndarray:
        return velocity_along(achieved_goal, desired_goal)

    def goal_distance(self, achieved_goal: np.ndarray, desired_goal: np.ndarray) -> dict[str, np.ndarray]:
        """How far the velocity is from the best one, d itself (the reward's maximum)."""
        difference = np.asarray(achieved_goal, np.float64) - np.asarray(desired_goal, np.float64)
        return {"distance": np.linalg.norm(difference, axis=-1)}

    def evaluation_state(self) -> dict[str, np.ndarray]:
        return {"achieved_goal": self._velocity.copy(), "desired_goal": self._goal.copy(), "xy": self._position.copy()}

    def _observation(self) -> dict[str, np.ndarray]:
        return {
            "observation": np.array([self._steps / self.max_episode_steps]),
            "achieved_goal": self._velocity.copy(),
            "desired_goal": self._goal.copy(),
        }

    def _info(self) -> dict[str, Any]:
        return {}


class CheetahVelocityEnv(HalfCheetahGoalVelocityEnv):
    """Cheetah Velocity (module docstring): the goal-velocity cheetah as a meta-RL task, its target hidden."""

    family = CHEETAH_VELOCITIES
    observation_names = (*HalfCheetahGoalVelocityEnv.observation_names, "com_x", "com_y", "com_z")
    goal_description = "target forward velocity in m/s"

    def __init__(
        self, max_episode_steps: int = 200, render_mode: str | None = None, width: int = 480, height: int = 480
    ) -> None:
        super().__init__(max_episode_steps, render_mode, width, height)
        self.goal_low, self.goal_high = np.array([0.0]), np.array([MAX_TARGET_VELOCITY])
        self._goal = self.family.tasks("train")[0]
        spaces = self.observation_space
        assert isinstance(spaces, gym.spaces.Dict)
        state = gym.spaces.Box(-np.inf, np.inf, shape=(len(self.observation_names),), dtype=np.float64)
        self.observation_space = gym.spaces.Dict({**spaces.spaces, "observation": state})

    def sample_goals(self, n: int, rng: np.random.Generator) -> np.ndarray:
        return self.family.sample_train(n, rng)

    def compute_terminated(self, achieved_goal: np.ndarray, desired_goal: np.ndarray, info: Any) -> np.ndarray:
        return np.zeros(np.shape(achieved_goal)[:-1], dtype=bool)

    def _step_result(self) -> tuple[dict[str, np.ndarray], float, bool, bool, dict[str, Any]]:
        return GoalTask._step_result(self)  # runs its whole horizon: no end at the goal

    def _observation(self) -> dict[str, np.ndarray]:
        observation = super()._observation()
        centre_of_mass = self.data.subtree_com[0]  # the world body's subtree: the whole cheetah
        observation["observation"] = np.concatenate([observation["observation"], centre_of_mass])
        return observation


class AntDirectionEnv(AntTask):
    """Ant Direction (module docstring): run along a hidden direction."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": int(round(1.0 / (TIMESTEP * FRAME_SKIP)))}
    render_camera = "track"
    family = ANT_DIRECTIONS
    coverage_dims = (0, 1)

    def __init__(
        self, max_episode_steps: int = 200, render_mode: str | None = None, width: int = 480, height: int = 480
    ) -> None:
        self._set_episode_settings(max_episode_steps, render_mode)
        self._set_frame_size(width, height)
        self.model = build_model(ANT_DIRECTION_GEAR)
        self.data = mujoco.MjData(self.model)
        plane = gym.spaces.Box(-np.inf, np.inf, shape=(2,), dtype=np.float64)
        self.observation_space = gym.spaces.Dict(
            {
                "observation": gym.spaces.Box(-np.inf, np.inf, shape=(20,), dtype=np.float64),
                "achieved_goal": plane,
                "desired_goal": plane,
            }
        )
        self.action_space = gym.spaces.Box(-1.0, 1.0, shape=(self.model.nu,), dtype=np.float32)
        self.nominal_start = self.model.qpos0.copy()
        self.camera = ModelCamera(self.model, self.render_camera, self.height, self.width)
        self._goal = self.family.tasks("train")[0]
        self._velocity = np.zeros(2)
        self._xy_before = np.zeros(2)
        self._steps = 0
        mujoco.mj_resetData(self.model, self.data)
        mujoco.mj_forward(self.model, self.data)

    def sample_goals(self, n: int, rng: np.random.Generator) -> np.ndarray:
        return self.family.sample_train(n, rng)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        options = self._reset_options(options)
        self._goal = (
            checked_direction(options["goal"]) if "goal" in options else self.sample_goals(1, self.np_random)[0]
        )
        self._start(options)
        self._velocity = np.zeros(2)
        return self._observation(), self._info()

    def step(self, action: Any):
        self._xy_before = self.data.qpos[:2].copy()  # the step's velocity is its displacement over 0.05 s
        return super().step(action)

    def _step_result(self) -> tuple[dict[str, np.ndarray], float, bool, bool, dict[str, Any]]:
        self._velocity = (self.data.qpos[:2] - self._xy_before) / (TIMESTEP * FRAME_SKIP)
        return super()._step_result()

    def compute_reward(self, achieved_goal: np.ndarray, desired_goal: np.ndarray, info: Any) -> np.ndarray:
        return velocity_along(achieved_goal, desired_goal)

    def goal_distance(self, achieved_goal: np.ndarray, desired_goal: np.ndarray) -> dict[str, np.ndarray]:
        """The angle between the velocity and the direction, in radians (π where the ant stands still)."""
        achieved = np.asarray(achieved_goal, np.float64)
        speed = np.linalg.norm(achieved, axis=-1)
        cosine = np.sum(achieved * np.asarray(desired_goal, np.float64), axis=-1) / np.maximum(speed, 1e-12)
        return {"distance": np.where(speed > 0, np.arccos(np.clip(cosine, -1.0, 1.0)), np.pi)}

    def evaluation_state(self) -> dict[str, np.ndarray]:
        return {
            "achieved_goal": self._velocity.copy(),
            "desired_goal": self._goal.copy(),
            "xy": self.data.qpos[:2].copy(),
        }

    def _observation(self) -> dict[str, np.ndarray]:
        state = np.concatenate([self.data.qpos[3:], self.data.qvel[6:]])  # quaternion, joint angles, joint velocities
        return {"observation": state, "achieved_goal": self._velocity.copy(), "desired_goal": self._goal.copy()}

    def _info(self) -> dict[str, Any]:
        return {}
