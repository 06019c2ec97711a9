"""Image versions of the state Sawyer tasks: the agent sees pixels only (thesis §3.1.2, App. C.2.3.5).

``ImageGoalEnv`` runs a state task (``goalbench.envs.sawyer_reach``, ``goalbench.envs.sawyer_push`` with
``state_kwargs``) and shows it through the task's own camera (``view_camera``, the authors'): ``observation`` and ``achieved_goal`` are the current image,
``desired_goal`` the image of the goal, all ``(size, size, 3)`` uint8, top row first (48 px in the thesis's
Skew-Fit experiments, 84 px in some of RIG's). The goal image is made as the thesis describes: "the
environment is set to the goal" and rendered; here a second instance of the state task is reset to the
state that shows the goal achieved (``view_start_for_goal``) and photographed, so the live simulation is never
disturbed. Goal markers are never drawn (``SawyerScene.render_view``).

What is not an image: ``evaluation_state()`` and ``goal_distance`` are the state task's, on ground-truth
states (the evaluator's channel; the agent never gets it), so the fixed evaluators score image and state
versions of a task the same way. ``sample_goals`` renders goal images of goals from the state task's
distribution. Reset options are the state task's (state goals and starts), so an evaluator pins an image episode
exactly as a state one; so are its resets' rules (a reset-free state task is reset-free here too, seeded resets
start over: ``goalbench.envs.sawyer_door``).

**Privileged information in ``info``.** By default (``privileged_info=True``) ``info`` is ground truth: the state
task's own ``info`` (``is_success``, its distances to the goal, e.g. the door's ``angle_difference``, the pickup's
``picked_up``), all computed from the simulator's state, plus ``info["state_achieved_goal"]``, the ground-truth
achieved goal itself. The suite's methods log these as diagnostics and never learn from them (RIG's and Skew-Fit's
goal-coverage entropy). A training loop written outside the suite that reads ``info`` would get the state an image
task is meant to hide: make the task with ``privileged_info=False`` (``gym.make(id, privileged_info=False)``) and
``info`` is empty. The fixed evaluators do not read ``info`` (they score ``evaluation_state()``), so their numbers
are the same either way.

**Reward and goal layouts.** ``compute_reward`` is the negative Euclidean distance between images scaled to [0, 1]
(HER on pixels; RIG and Skew-Fit compute their own latent rewards), batched over leading axes. It takes images
channel-last, ``(..., size, size, 3)`` as the task gives them, or channel-first, ``(..., 3, size, size)``, as
Stable-Baselines3 stores image observations (it transposes them and relabels with those), so SB3's HER works on
the image tasks unchanged. The layout is never ambiguous: ``size`` is at least 8 pixels.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import gymnasium as gym
import numpy as np

from .core import GoalTask, reset_for_next_episode

if TYPE_CHECKING:  # not at run time: the state task's module is imported by its entry point
    from .sawyer_scene import SawyerTask


def _state_task_class(entry_point: str) -> Callable[..., SawyerTask]:
    module, _, name = entry_point.partition(":")
    return getattr(importlib.import_module(module), name)


class ImageGoalEnv(GoalTask):
    """A state Sawyer task whose observations and goals are camera images (module docstring)."""

    metadata = {"render_modes": ["rgb_array"]}

    def __init__(
        self,
        max_episode_steps: int,
        state_task: str,
        size: int = 48,
        render_mode: str | None = None,
        state_kwargs: dict[str, Any] | None = None,
        privileged_info: bool = True,
    ) -> None:
        self._set_episode_settings(max_episode_steps, render_mode)
        if isinstance(size, bool) or not isinstance(size, int) or size < 8:
            raise ValueError(f"size must be an integer number of pixels >= 8, got {size!r}")
        if not isinstance(privileged_info, bool):
            raise ValueError(f"privileged_info must be True or False, got {privileged_info!r}")
        self.privileged_info = privileged_info
        task_class = _state_task_class(state_task)
        self.state_task = task_class(max_episode_steps, **(state_kwargs or {}))
        self._goal_view = task_class(max_episode_steps, **(state_kwargs or {}))  # photographs goal states
        self.reset_free = self.state_task.reset_free
        self.RESET_OPTIONS = self.state_task.RESET_OPTIONS
        self.coverage_dims = self.state_task.coverage_dims  # the state task's (goal, start, what is in the scene)
        self.size = size
        self.camera = self.state_task.view_camera
        image = gym.spaces.Box(0, 255, shape=(size, size, 3), dtype=np.uint8)
        self.observation_space = gym.spaces.Dict({"observation": image, "achieved_goal": image, "desired_goal": image})
        self.action_space = self.state_task.action_space
        self.metadata = {**self.metadata, "render_fps": self.state_task.metadata.get("render_fps")}
        self._goal_image = np.zeros((size, size, 3), dtype=np.uint8)
        self._steps = 0

    # --- GoalTask contract ----------------------------------------------------------------------------

    def compute_reward(self, achieved_goal: np.ndarray, desired_goal: np.ndarray, info: Any) -> np.ndarray:
        """−‖achieved − desired‖ over the images' pixels scaled to [0, 1], batched over leading axes; images
        channel-last or channel-first (SB3's), each in either layout (module docstring)."""
        achieved, desired = (
            self._channel_last(image, name)
            for image, name in ((achieved_goal, "achieved_goal"), (desired_goal, "desired_goal"))
        )
        return -np.sqrt(np.square(achieved - desired).sum(axis=(-3, -2, -1)))

    def compute_terminated(self, achieved_goal: np.ndarray, desired_goal: np.ndarray, info: Any) -> np.ndarray:
        return np.zeros(np.shape(achieved_goal)[:-3], dtype=bool)  # batched over the axes before the image's

    def compute_truncated(self, achieved_goal: np.ndarray, desired_goal: np.ndarray, info: Any) -> np.ndarray:
        return np.zeros(np.shape(achieved_goal)[:-3], dtype=bool)

    def goal_distance(self, achieved_goal: np.ndarray, desired_goal: np.ndarray) -> dict[str, np.ndarray]:
        """The state task's distances, on ground-truth states (what the evaluators report)."""
        return self.state_task.goal_distance(achieved_goal, desired_goal)

    def sample_goals(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """Images of ``n`` goals from the state task's distribution, shape (n, size, size, 3) uint8."""
        return (
            np.stack([self.goal_image(goal) for goal in self.state_task.sample_goals(n, rng)])
            if n
            else (np.zeros((0, self.size, self.size, 3), dtype=np.uint8))
        )

    def evaluation_state(self) -> dict[str, np.ndarray]:
        return self.state_task.evaluation_state()

    def goal_image(self, goal: np.ndarray, extra_options: dict[str, Any] | None = None) -> np.ndarray:
        """The image of state ``goal`` achieved: a second instance of the task reset to it (with the episode's
        other reset options that change what is in the scene, e.g. ``present_pucks``), photographed."""
        start = self.state_task.view_start_for_goal(goal)
        self._goal_view.reset(options={**(extra_options or {}), "goal": goal, "start_state": start})
        return self._goal_view.scene.render_view(self.size, self.size, self.camera)

    # --- Gymnasium API --------------------------------------------------------------------------------

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        options = self._reset_options(options)
        if "goal" not in options:
            options["goal"] = self.state_task.sample_goals(1, self.np_random)[0]
        # The state task draws whatever else a reset needs (random puck starts) from a seed of this env's generator;
        # an unseeded reset stays unseeded for it, so a reset-free state task carries its scene over.
        state_seed = int(self.np_random.integers(2**31))
        if seed is None:
            reset_for_next_episode(self.state_task, state_seed, options)
        else:
            self.state_task.reset(seed=state_seed, options=options)
        scene_options = {key: value for key, value in options.items() if key not in ("goal", "start_state")}
        self._goal_image = self.goal_image(self.state_task.evaluation_state()["desired_goal"], scene_options)
        self._steps = 0
        return self._observation(), self._info()

    def step(self, action: Any):
        self.state_task.step(action)
        return self._step_result()

    def render(self) -> np.ndarray | None:
        return None if self.render_mode is None else self._view()

    def close(self) -> None:
        self.state_task.close()
        self._goal_view.close()

    # --- internals -----------------------------------------------------------------------------------

    def _channel_last(self, images: Any, name: str) -> np.ndarray:
        """``images`` as float32 in [0, 1], channel-last: (..., size, size, 3) as they are, (..., 3, size, size)
        moved; any other shape is an error naming the two."""
        images = np.asarray(images)
        channel_last, channel_first = (self.size, self.size, 3), (3, self.size, self.size)
        if images.shape[-3:] == channel_first:
            images = np.moveaxis(images, -3, -1)
        elif images.shape[-3:] != channel_last:
            raise ValueError(
                f"{name} images must end in shape {channel_last} (channel-last, as the task gives them) "
                f"or {channel_first} (channel-first, as Stable-Baselines3 stores them), got "
                f"{images.shape}"
            )
        return images.astype(np.float32) / 255.0

    def _view(self) -> np.ndarray:
        return self.state_task.scene.render_view(self.size, self.size, self.camera)

    def _observation(self) -> dict[str, np.ndarray]:
        image = self._view()
        return {"observation": image, "achieved_goal": image.copy(), "desired_goal": self._goal_image.copy()}

    def _info(self) -> dict[str, Any]:
        # Ground truth rides along for diagnostics (Skew-Fit's goal-coverage entropy), never an input; without
        # privileged information nothing does (module docstring).
        if not self.privileged_info:
            return {}
        return {**self.state_task._info(), "state_achieved_goal": self.state_task.evaluation_state()["achieved_goal"]}
