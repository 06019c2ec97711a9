"""One torch thread per process, as the harness runs methods: on a 2-core machine more threads only contend.
Headless rendering defaults to EGL, as the task modules set it, before any test module can import MuJoCo first
(a test file run alone would otherwise leave MuJoCo on GLFW, which needs a display)."""

import os

os.environ.setdefault("MUJOCO_GL", "egl")

for variable in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
    os.environ.setdefault(variable, "1")

import torch  # noqa: E402  (after the thread variables, which torch reads at import)

torch.set_num_threads(1)
