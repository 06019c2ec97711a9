"""What a Gymnasium user may rely on with every registered goalbench id, as made (no workaround per task):

* Gymnasium's own env checker passes (``gymnasium.utils.env_checker.check_env``), reset-free tasks included: a
  seeded reset is reproducible. The ids are read from Gymnasium's registry, so a new task is checked too.
* Image tasks made with ``privileged_info=False`` put no ground truth in ``info``, and the fixed evaluators score
  them exactly as with it.
* The process stays quiet: importing the suite and making a Fetch task prints no Gymnasium-Robotics Adroit notice,
  and a visual task that is never closed leaves no EGL traceback at exit.
"""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
import warnings

import goalbench.envs  # noqa: F401  (registers the goalbench ids)
import gymnasium as gym
import numpy as np
import pytest
from goalbench.benchmark.sawyer_presampled import SawyerDoorProtocol
from goalbench.envs.core import OBSERVATION_KEYS, GoalTask
from goalbench.envs.image_goal import ImageGoalEnv
from gymnasium.utils.env_checker import check_env
from policies import PolicyMethod, random_actions

TASK_IDS = sorted(task_id for task_id in gym.registry if task_id.startswith("goalbench/"))
IMAGE_ENTRY_POINT = f"{ImageGoalEnv.__module__}:{ImageGoalEnv.__name__}"
IMAGE_SMOKE_IDS = [
    task_id for task_id in TASK_IDS if "-smoke-" in task_id and gym.spec(task_id).entry_point == IMAGE_ENTRY_POINT
]


def test_the_registry_holds_the_suites_tasks():
    assert len(TASK_IDS) >= 2 * len(goalbench.envs.TASKS)
    assert "goalbench/VisualDoorResetFree-v1" in TASK_IDS and IMAGE_SMOKE_IDS


def _checked(task_id: str, **kwargs) -> gym.Env:
    env = gym.make(task_id, **kwargs)
    with warnings.catch_warnings():
        # The checker's advice (unbounded Fetch and Ant observation boxes, Four Rooms' position-valued actions) is
        # documented in the task modules; only its failures fail here.
        warnings.simplefilter("ignore")
        check_env(env.unwrapped, skip_render_check=True)
    return env


@pytest.mark.parametrize("task_id", TASK_IDS)
def test_every_registered_task_passes_gymnasiums_env_checker(task_id):
    env = _checked(task_id)
    try:
        assert isinstance(env.unwrapped, GoalTask)
        assert set(OBSERVATION_KEYS) <= set(env.observation_space.spaces)
    finally:
        env.close()


def _ground_truth_free(task_id: str) -> tuple[dict, list[dict]]:
    """The infos of a reset and two steps of ``task_id`` made without privileged information (env-checked)."""
    env = _checked(task_id, privileged_info=False)
    try:
        env.action_space.seed(0)
        _, info = env.reset(seed=0)
        return info, [env.step(env.action_space.sample())[-1] for _ in range(2)]
    finally:
        env.close()


@pytest.mark.parametrize("task_id", IMAGE_SMOKE_IDS)
def test_image_tasks_without_privileged_information_put_no_ground_truth_in_info(task_id):
    reset_info, step_infos = _ground_truth_free(task_id)
    # Every key an image task's info has is ground truth (the state task's distances and success flags, the achieved
    # state itself): none is left.
    assert reset_info == {} and step_infos == [{}, {}]


def test_image_tasks_keep_their_ground_truth_diagnostics_by_default():
    env = gym.make(IMAGE_SMOKE_IDS[0])  # the suite's methods log them as diagnostics (never inputs)
    try:
        _, info = env.reset(seed=0)
        assert "state_achieved_goal" in info and "is_success" in info
    finally:
        env.close()


def test_the_fixed_evaluator_scores_a_task_without_privileged_information_as_with_it(monkeypatch):
    task_id = "goalbench/VisualDoor-smoke-v1"
    protocol = SawyerDoorProtocol(task_id)
    action_dim = 3  # the door's hand displacement
    default = protocol.evaluate(PolicyMethod(random_actions(action_dim, seed=5)))
    make = gym.make
    monkeypatch.setattr(gym, "make", lambda env_id, **kwargs: make(env_id, privileged_info=False, **kwargs))
    hidden = protocol.evaluate(PolicyMethod(random_actions(action_dim, seed=5)))
    assert hidden.metrics == default.metrics
    assert set(hidden.artifacts) == set(default.artifacts)
    for name, values in default.artifacts.items():
        np.testing.assert_array_equal(hidden.artifacts[name], values)


def _run_quietly(code: str) -> subprocess.CompletedProcess:
    """Run ``code`` in a fresh interpreter (headless, one thread) and return what it printed."""
    environment = {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl"), "OMP_NUM_THREADS": "1"}
    return subprocess.run(
        [sys.executable, "-c", textwrap.dedent(code)],
        capture_output=True,
        text=True,
        env=environment,
        timeout=300,
        check=False,
    )


def test_importing_the_suite_and_making_fetch_and_maze_tasks_prints_no_adroit_notice():
    result = _run_quietly("""
        import gymnasium as gym
        import goalbench.envs
        for task_id in ("goalbench/FetchPush-smoke-v1", "goalbench/AntLabyrinth-smoke-v1"):
            gym.make(task_id).reset(seed=0)
        print("made")
    """)
    assert result.returncode == 0, result.stderr
    assert result.stdout == "made\n"
    assert "Adroit" not in result.stderr and "Adroit" not in result.stdout


def test_visual_tasks_never_closed_leave_no_egl_traceback_at_exit():
    result = _run_quietly("""
        import gymnasium as gym
        import goalbench.envs
        envs = [gym.make("goalbench/VisualReacher-smoke-v1", render_mode="rgb_array"),
                gym.make("goalbench/FetchReach-smoke-v1", render_mode="rgb_array", width=32, height=32)]
        for env in envs:
            env.reset(seed=0)
            env.step(env.action_space.sample())
            assert env.render().ndim == 3
        print("rendered")  # and exit without env.close()
    """)
    assert result.returncode == 0, result.stderr
    assert result.stdout == "rendered\n"
    assert "Traceback" not in result.stderr and "eglGetCurrentContext" not in result.stderr, result.stderr
