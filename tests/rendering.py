"""The skip condition of the headless-rendering tests (the task modules default ``MUJOCO_GL`` to ``egl``)."""

import ctypes.util
import os

import pytest

requires_gl = pytest.mark.skipif(
    os.environ.get("MUJOCO_GL", "egl") == "egl" and ctypes.util.find_library("EGL") is None,
    reason="MUJOCO_GL=egl but libEGL is not installed (set MUJOCO_GL=osmesa)",
)
