"""What TDM's two arm tasks share (thesis §4.1.4, App. D.1.1.6): the 7-DoF Reacher (``reacher_7dof``) and the 3-DoF
planar Pusher (``pusher_3dof``).

* Simulated with ``mujoco`` directly; one env step is ``FRAME_SKIP`` = 5 physics steps of 0.01 s (0.05 s), as the
  authors' and Gym's arm envs. Actions are the motors' commands, checked for shape and finiteness; MuJoCo clamps them
  to the actuators' control range, which is also the action space.
* **Episodes end when the goal is reached or at the horizon** (thesis §4.1.4): ``terminated`` is true once the goal
  distance is below the task's ``success_distance`` ([NS] in the thesis; each task says what it uses), and
  ``compute_terminated`` says the same for relabelled goals. The suite's older tasks never terminate.
* Every goal dimension is a named state dimension (``observation_names``, ``goal_names``): TDM is trained on the
  goal's dimensions (all state components for the reacher, hand and puck XY for the pusher; thesis §4.1.4).
* ``rgb_array`` rendering from the model camera ``render_camera`` (headless backend: ``envs/headless_gl.py``); the
  goal is drawn by the mocap body ``goal_marker``, which has no physics.
"""

from __future__ import annotations

from typing import Any

import mujoco
import numpy as np

from .core import GoalTask
from .renderers import ModelCamera

TIMESTEP = 0.01  # seconds per physics step (the authors' and Gym's arm models)
FRAME_SKIP = 5  # physics steps per env step, as the authors' arm envs
#: What both tasks' evaluators hash beside their own numbers.
PHYSICS_PARAMETERS = {"timestep": TIMESTEP, "frame_skip": FRAME_SKIP, "ends_at_goal": True}


def checked_count(n: Any) -> int:
    """A batched sampler's count ``n`` as an int; anything but a non-negative integer (a bool too) is an error."""
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 0:
        raise ValueError(f"n must be a non-negative integer, got {n!r}")
    return int(n)


def box_text(low: np.ndarray, high: np.ndarray) -> str:
    """A box as ``[low..high, ...]`` per dimension, for error messages."""
    return f"[{', '.join(f'{a:g}..{b:g}' for a, b in zip(low, high, strict=True))}]"


class ArmTask(GoalTask):
    """A TDM arm task: a MuJoCo ``model`` and ``data``, torque steps, termination at the goal and rendering."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": int(round(1.0 / (TIMESTEP * FRAME_SKIP)))}
    model: mujoco.MjModel
    data: mujoco.MjData
    success_distance: float
    render_camera: str
    width: int
    height: int
    _goal: np.ndarray
    camera: ModelCamera  # render_camera's frames

    def _set_model(self, model: mujoco.MjModel, width: int, height: int) -> None:
        if width < 1 or height < 1:
            raise ValueError(f"width and height must be positive pixel counts, got {width}x{height}")
        self.width, self.height = int(width), int(height)
        self.model = model
        self.data = mujoco.MjData(model)
        self.camera = ModelCamera(model, self.render_camera, self.height, self.width)
        self._steps = 0
        mujoco.mj_forward(model, self.data)

    def compute_terminated(self, achieved_goal: np.ndarray, desired_goal: np.ndarray, info: Any) -> np.ndarray:
        return self.goal_distance(achieved_goal, desired_goal)["distance"] < self.success_distance

    def _info(self) -> dict[str, Any]:
        state = self.evaluation_state()
        distance = self.goal_distance(state["achieved_goal"], state["desired_goal"])["distance"]
        return {"is_success": bool(distance < self.success_distance)}

    def _place(self, qpos: np.ndarray, qvel: np.ndarray) -> None:
        """Start the episode in (qpos, qvel) with no solver state carried over, the goal marker at the goal."""
        mujoco.mj_resetData(self.model, self.data)
        self.data.qpos[:], self.data.qvel[:] = qpos, qvel
        self.data.mocap_pos[0, : len(self._marker_position())] = self._marker_position()
        mujoco.mj_forward(self.model, self.data)
        self._steps = 0

    def _marker_position(self) -> np.ndarray:
        """Where the goal marker is drawn (the goal's position part)."""
        return self._goal

    def step(self, action: Any):
        action = np.asarray(action, dtype=np.float64)
        if action.shape != self.action_space.shape or not np.all(np.isfinite(action)):
            low, high = self.model.actuator_ctrlrange[0]
            raise ValueError(
                f"action must be a finite array of shape {self.action_space.shape} (joint torque commands in "
                f"[{low:g}, {high:g}], clamped by MuJoCo), got {action!r}"
            )
        self.data.ctrl[:] = action
        mujoco.mj_step(self.model, self.data, nstep=FRAME_SKIP)
        observation, reward, _, truncated, info = self._step_result()
        return observation, reward, info["is_success"], truncated, info

    def render(self) -> np.ndarray | None:
        return self.camera.frame(self.data) if self.render_mode == "rgb_array" else None

    def close(self) -> None:
        self.camera.close()
