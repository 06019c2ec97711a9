"""Renderers that are closed before the interpreter exits, whether or not their env was closed.

A ``mujoco.Renderer`` (or another library's MuJoCo viewer) frees its OpenGL context when it is closed or garbage
collected. One still open when the interpreter exits is collected after MuJoCo's EGL module has been torn down,
and its ``__del__`` then prints an ``AttributeError: 'NoneType' object has no attribute 'eglGetCurrentContext'``
traceback per context: what a user who never calls ``env.close()`` on a visual task saw. goalbench's tasks open
their MuJoCo renderers through ``open_renderer``, and a task that renders through another library's env hands that
env to ``close_at_exit`` once it has rendered. Both keep a weak reference only (what nobody holds any more is freed
as usual) and close what is still open at exit. The exit hook is registered once the first context exists, so after
MuJoCo's EGL module registered its own hook that terminates the display: hooks run last-registered first, so the
contexts are destroyed while the display and the EGL library are still there.
"""

from __future__ import annotations

import atexit
import weakref
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    import mujoco
    import numpy as np

_open: weakref.WeakSet[Any] = weakref.WeakSet()
_exit_hook_registered = False


def close_at_exit(closable: Any) -> None:
    """Have ``closable.close()`` called at exit if ``closable`` is still alive then (closing twice is harmless for
    renderers and envs). Call it after ``closable`` has opened its rendering context (module docstring)."""
    global _exit_hook_registered
    _open.add(closable)
    if not _exit_hook_registered:
        atexit.register(close_open_renderers)
        _exit_hook_registered = True


def open_renderer(model: mujoco.MjModel, height: int, width: int) -> mujoco.Renderer:
    """A ``mujoco.Renderer`` of ``model`` (``height`` × ``width`` pixels), closed at exit if still open then."""
    import mujoco  # here: the module itself stays light enough for goalbench.envs.core to import

    renderer = mujoco.Renderer(model, height=height, width=width)
    close_at_exit(renderer)
    return renderer


class ModelCamera:
    """Frames of one MuJoCo model from one of its cameras, ``height`` × ``width`` pixels; the renderer opens at the
    first frame (training never renders, and an OpenGL context costs memory) and :meth:`close` frees it."""

    def __init__(self, model: mujoco.MjModel, camera: str, height: int, width: int) -> None:
        self.model, self.camera, self.height, self.width = model, camera, height, width
        self._renderer: mujoco.Renderer | None = None

    def frame(self, data: mujoco.MjData) -> np.ndarray:
        if self._renderer is None:
            self._renderer = open_renderer(self.model, self.height, self.width)
        self._renderer.update_scene(data, camera=self.camera)
        return self._renderer.render()

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None


def close_open_renderers() -> None:
    """Close every renderer and env handed to ``close_at_exit`` that is still alive."""
    for closable in list(_open):
        closable.close()
