"""MuJoCo's OpenGL backend is chosen once, by ``goalbench.envs`` (``envs/headless_gl.py``), for every entry point:
the console scripts render on a machine without a display and without ``MUJOCO_GL`` in their environment."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
from goalbench.envs import headless_gl

BIN = Path(sys.executable).parent
# The real commands run as a user on a headless machine would: no MUJOCO_GL, no DISPLAY, no PYOPENGL_PLATFORM.
HEADLESS = {key: value for key, value in os.environ.items() if key not in ("MUJOCO_GL", "DISPLAY", "PYOPENGL_PLATFORM")}
HEADLESS["OMP_NUM_THREADS"] = "1"


@pytest.mark.parametrize(("libraries", "chosen"), [({"EGL", "OSMesa"}, "egl"), ({"OSMesa"}, "osmesa"), (set(), None)])
def test_egl_is_chosen_where_it_loads_else_osmesa(monkeypatch, libraries, chosen):
    monkeypatch.delenv("MUJOCO_GL", raising=False)
    assert headless_gl.choose_mujoco_gl(loads=lambda name: name in libraries) == chosen
    assert os.environ.get("MUJOCO_GL") == chosen


def test_a_backend_the_user_set_is_kept(monkeypatch):
    monkeypatch.setenv("MUJOCO_GL", "osmesa")
    assert headless_gl.choose_mujoco_gl(loads=lambda name: True) == "osmesa"
    assert os.environ["MUJOCO_GL"] == "osmesa"


def test_a_missing_library_does_not_load():
    assert not headless_gl.library_loads("goalbench-no-such-library")


def _run(command: list[str], cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run(command, capture_output=True, text=True, env=HEADLESS, cwd=cwd, timeout=600, check=False)


def test_render_benchmark_runs_headless_without_mujoco_gl(tmp_path):
    # Visual Door: its task module imports MuJoCo before any other goalbench module that renders.
    result = _run(
        [str(BIN / "goalbench-bench"), "render", "--size", "16", "--frames", "1", "--task", "goalbench/VisualDoor-v1"],
        tmp_path,
    )
    assert result.returncode == 0, result.stderr
    assert "goalbench/VisualDoor-v1:" in result.stdout and "frames/s at 16 px" in result.stdout


ZERO_ACTIONS = """
from dataclasses import dataclass

import gymnasium as gym
import numpy as np
from goalbench.benchmark.interfaces import Method


@dataclass
class ZeroConfig:
    pass


class _Still:
    def __init__(self, action_shape):
        self.action_shape = action_shape

    def reset(self, observation, horizon):
        pass

    def act(self, observation):
        return np.zeros(self.action_shape, dtype=np.float32)


class ZeroActions(Method):
    name = "zero-actions"
    config_class = ZeroConfig
    budget_unit = "env_steps"

    def __init__(self, task_id, config, *, seed, device="cpu"):
        super().__init__(task_id, config, seed=seed, device=device)
        self.steps = 0
        env = gym.make(task_id)
        self.action_shape = env.action_space.shape
        env.close()

    @property
    def progress(self):
        return self.steps

    def train(self, units):
        self.steps += units
        return {}

    def agent(self):
        return _Still(self.action_shape)

    def state_dict(self):
        return {"steps": self.steps}

    def load_state_dict(self, state):
        self.steps = state["steps"]
"""


def test_replicate_renders_headless_without_mujoco_gl(tmp_path):
    """An outside method on Visual Door through ``replicate submit``: the harness renders goal images and
    observations for training and for the evaluator."""
    (tmp_path / "zero_actions.py").write_text(textwrap.dedent(ZERO_ACTIONS))
    with_method = {
        **HEADLESS,
        "PYTHONPATH": os.pathsep.join(filter(None, [str(tmp_path), os.environ.get("PYTHONPATH")])),
    }
    result = subprocess.run(
        [
            str(BIN / "replicate"),
            "submit",
            "fig-3.3",
            "--method",
            "zero_actions:ZeroActions",
            "--scale",
            "smoke",
            "--seeds",
            "1",
            "--task",
            "goalbench/VisualDoor-v1",
            "--jobs",
            "1",
            "--out",
            str(tmp_path / "bundle"),
        ],
        capture_output=True,
        text=True,
        env=with_method,
        cwd=tmp_path,
        timeout=600,
        check=False,
    )
    printed = result.stdout + result.stderr
    assert result.returncode == 0, printed
    assert "1 runs finished, 0 failed" in printed, printed  # submit reports a run lost to GL errors, exit status 0
