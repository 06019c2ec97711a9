"""Sawyer Reach XY: the state task under RIG's Visual Reacher (thesis §3.1.2, App. C.1.3), rebuilt in MuJoCo.

The thesis: "the end effector is constrained to a 2-D rectangle parallel to the table"; the action is the
end effector's velocity, clipped at a maximum ([NS]); the state is the end-effector position e, the goal g_e.
The authors' env is multiworld's ``SawyerReachXYEnv`` on their Sawyer base env,
rebuilt on goalbench's shared Sawyer scene (``goalbench.envs.sawyer_scene``).

* **Hand box** (the rectangle): x ∈ [−0.2, 0.2], y ∈ [0.55, 0.75] at height ``HAND_HEIGHT`` = 0.055 m, the
  authors' ``hand_low``/``hand_high`` and the z their XY variant holds. Goals are uniform in the same box
  (their goal space).
* **Action**: a hand displacement of ``ACTION_SCALE`` = 0.02 m per unit per axis per step (their
  ``action_scale``; the "maximum velocity" is then 0.2 m/s per axis at 0.1 s per step), clipped to [−1, 1].
* **Start** (0, 0.55): the authors' reset drives the mocap to (0, 0.5, 0.02), outside the box, and their first
  step clips it in, to (0, 0.55); here the hand starts there directly. Their reset sets fixed joint angles
  first; ours settles from the scene's rest configuration (sawyer_scene), the same idea.
* **Horizon** 50 ([NS] for RIG; Skew-Fit's visual tasks use 50): the farthest goal is 0.28 m away, 14 steps.
* **Success** ([NS]): hand distance below 0.06 m, the authors' ``hand_success``.
* **Randomness**: none in the dynamics; the seed only seeds ``np_random``, which draws each reset's goal
  uniformly from the box when the evaluator does not pin one.

Observations (float64): ``observation`` = ``achieved_goal`` = hand XY; ``desired_goal`` = goal XY. Reward
−‖achieved − desired‖ (the authors' ``hand_distance``). Reset options: ``goal`` and ``start_state``, each an XY
point in the hand box. The goal marker (a red sphere) is drawn in ``render()`` images only, never in an agent's
view (``goalbench.envs.image_goal`` hides it, as multiworld's ImageEnv does).
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from .core import euclidean_goal_distance
from .sawyer_scene import CAMERAS, PlanarHandTask, SawyerScene

HAND_LOW = np.array([-0.2, 0.55])
HAND_HIGH = np.array([0.2, 0.75])
HAND_HEIGHT = 0.055
ACTION_SCALE = 0.02
FINGER_HALF_GAP = 0.025  # fingers held closed, as in Sawyer Push (the authors hold the gripper at +1)
START = np.array([0.0, 0.55])
SUCCESS_DISTANCE = 0.06
TABLE_CENTRE = (0.0, 0.65)
TABLE_HALF_SIZE = (0.45, 0.35)  # the physical table top, well beyond the hand box
VIEW_CAMERA = CAMERAS["sawyer_xyz_reacher_camera_v0"]  # the authors' camera for this task's images

_GOAL_MARKER_XML = f'<site name="hand_goal" pos="0 0.65 {HAND_HEIGHT}" size="0.015" rgba=".9 .2 .2 1"/>'


class SawyerReachXYEnv(PlanarHandTask):
    """Move the hand to a goal position in a rectangle above the table (module docstring)."""

    view_camera = VIEW_CAMERA

    def __init__(
        self, max_episode_steps: int, render_mode: str | None = None, width: int = 128, height: int = 128
    ) -> None:
        self._set_view_settings(max_episode_steps, render_mode, width, height)
        self.scene = SawyerScene(
            _GOAL_MARKER_XML,
            mocap_low=np.r_[HAND_LOW, HAND_HEIGHT],
            mocap_high=np.r_[HAND_HIGH, HAND_HEIGHT],
            rest_hand_position=np.r_[START, HAND_HEIGHT],
            action_scale=ACTION_SCALE,
            finger_half_gap=FINGER_HALF_GAP,
            table_centre=TABLE_CENTRE,
            table_half_size=TABLE_HALF_SIZE,
        )
        # The hand may sit a few millimetres outside its box under the soft weld: the space has 2 cm of slack.
        box = gym.spaces.Box(HAND_LOW - 0.02, HAND_HIGH + 0.02, dtype=np.float64)
        self.observation_space = gym.spaces.Dict({"observation": box, "achieved_goal": box, "desired_goal": box})
        self.action_space = gym.spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        self._steps = 0
        self.reset()

    # --- GoalTask contract ----------------------------------------------------------------------------

    def goal_distance(self, achieved_goal: np.ndarray, desired_goal: np.ndarray) -> dict[str, np.ndarray]:
        """The hand's XY distance to its goal (the authors' ``hand_distance``)."""
        if np.shape(achieved_goal)[-1:] != (2,):
            raise ValueError(f"goals must have a last axis of size 2 (hand XY), got shape {np.shape(achieved_goal)}")
        return euclidean_goal_distance(achieved_goal, desired_goal)

    def sample_goals(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """``n`` goals uniform in the hand box, shape (n, 2)."""
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 0:
            raise ValueError(f"n must be a non-negative integer, got {n!r}")
        return rng.uniform(HAND_LOW, HAND_HIGH, size=(int(n), 2))

    def evaluation_state(self) -> dict[str, np.ndarray]:
        return {
            "achieved_goal": self._state(),
            "desired_goal": self._goal.copy(),
            "hand_position": self.scene.hand_position(),
        }

    def view_start_for_goal(self, goal: np.ndarray) -> np.ndarray:
        """The start state that shows ``goal`` achieved: the hand at the goal (how goal images are made)."""
        return self._checked_point(goal, "goal")

    # --- Gymnasium API --------------------------------------------------------------------------------

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        options = self._reset_options(options)
        if "goal" in options:
            self._goal = self._checked_point(options["goal"], "goal")
        else:
            self._goal = self.sample_goals(1, self.np_random)[0]
        start = self._checked_point(options["start_state"], "start_state") if "start_state" in options else START
        self.scene.set_site_position("hand_goal", np.r_[self._goal, HAND_HEIGHT])
        self.scene.reset(np.r_[start, HAND_HEIGHT], {})
        self._steps = 0
        return self._observation(), self._info()

    def render(self) -> np.ndarray | None:
        if self.render_mode is None:
            return None
        return self.scene.render_view(self.width, self.height, VIEW_CAMERA)

    # --- internals -----------------------------------------------------------------------------------

    def _state(self) -> np.ndarray:
        return self.scene.hand_position()[:2]

    def _observation(self) -> dict[str, np.ndarray]:
        state = self._state()
        return {"observation": state, "achieved_goal": state.copy(), "desired_goal": self._goal.copy()}

    def _info(self) -> dict[str, Any]:
        distance = float(self.goal_distance(self._state(), self._goal)["distance"])
        return {"is_success": distance < SUCCESS_DISTANCE, "hand_distance": distance}

    def _checked_point(self, value: Any, name: str) -> np.ndarray:
        point = np.asarray(value, dtype=np.float64)
        if point.shape != (2,) or not np.all(np.isfinite(point)):
            raise ValueError(f"reset option {name!r} must be a finite hand XY point of shape (2,), got {value!r}")
        if np.any(point < HAND_LOW - 1e-9) or np.any(point > HAND_HIGH + 1e-9):
            raise ValueError(
                f"reset option {name!r} {point.tolist()} is outside the hand box x ∈ [{HAND_LOW[0]}, "
                f"{HAND_HIGH[0]}], y ∈ [{HAND_LOW[1]}, {HAND_HIGH[1]}]"
            )
        return point.copy()
