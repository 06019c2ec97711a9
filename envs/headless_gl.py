"""The OpenGL backend MuJoCo renders with, chosen once for every goalbench entry point.

MuJoCo reads ``MUJOCO_GL`` when ``mujoco`` is first imported and, without it, opens a GLFW window, which fails on a
machine without a display. ``goalbench.envs`` calls :func:`choose_mujoco_gl` before anything else, and every task
module (hence every ``import mujoco`` of the suite) sits in that package, so the choice precedes MuJoCo's import in
``replicate``, ``goalbench-bench``, worker processes and user code alike. A backend set by the user is kept;
otherwise EGL where its library loads, else OSMesa (the two that ``.ci/setup.sh`` installs), else none is set and
MuJoCo keeps its own default.

This module imports no MuJoCo, Gymnasium or package sibling: it must stay importable first.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os
from collections.abc import Callable

# MuJoCo's name of each headless backend, and the library it loads, in the order of preference.
HEADLESS_BACKENDS = (("egl", "EGL"), ("osmesa", "OSMesa"))


def library_loads(name: str) -> bool:
    """Whether the shared library ``name`` (as ``ctypes.util.find_library`` spells it, e.g. "EGL") is found and
    loads in this process."""
    path = ctypes.util.find_library(name)
    if path is None:
        return False
    try:
        ctypes.CDLL(path)
    except OSError:
        return False
    return True


def choose_mujoco_gl(loads: Callable[[str], bool] = library_loads) -> str | None:
    """Set ``MUJOCO_GL`` to the first headless backend whose library ``loads`` unless it is set already; returns the
    backend in effect (None: none set, MuJoCo's default applies)."""
    if "MUJOCO_GL" in os.environ:
        return os.environ["MUJOCO_GL"]
    for backend, library in HEADLESS_BACKENDS:
        if loads(library):
            os.environ["MUJOCO_GL"] = backend
            return backend
    return None
