"""One torch thread per process, as the harness runs methods: on a 2-core machine more threads only contend.
Headless rendering defaults to EGL, as the task modules set it, before any test module can import MuJoCo first
(a test file run alone would otherwise leave MuJoCo on GLFW, which needs a display).

Offline datasets live in a Minari root of each test process's own (``helpers.offline_dataset`` makes one there on
first use). Smoke runs through the CLI are trained once per session (``smoke_results``) and read by every test that checks
them. Tests that train for minutes are marked ``slow``; CI runs them all, and ``pytest -m "not slow"`` leaves them
out for a quick local run."""

import contextlib
import io
import os
import tempfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import pytest

os.environ.setdefault("MUJOCO_GL", "egl")
# Offline datasets (benchmark/offline_data.py) in a Minari root of each test process's own, never the user's.
os.environ["MINARI_DATASETS_PATH"] = tempfile.mkdtemp(prefix="goalbench-minari-")

for variable in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
    os.environ.setdefault(variable, "1")

import torch  # noqa: E402  (after the thread variables, which torch reads at import)

torch.set_num_threads(1)


def pytest_configure(config: pytest.Config) -> None:
    config.addinivalue_line("markers", "slow: trains for minutes; CI runs it, -m 'not slow' skips it locally")


@pytest.hookimpl(tryfirst=True)
def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """Under pytest-xdist (``-n 2 --dist loadgroup``, the README's test command) a test file runs on one worker,
    so a module-scoped fixture is built once; every test reading ``smoke_results`` shares one group, so each
    chapter's smoke runs are trained once per suite, not once per worker. That group, the longest, goes first:
    groups are handed to workers in collection order (with --no-loadscope-reorder)."""
    reads_smoke = {item: "smoke_results" in getattr(item, "fixturenames", ()) for item in items}
    for item in items:
        item.add_marker(pytest.mark.xdist_group("smoke-results" if reads_smoke[item] else item.path.name))
    items.sort(key=lambda item: not reads_smoke[item])  # stable: every other test keeps its order


@dataclass(frozen=True)
class SmokeResult:
    """A store holding every run of one ``replicate`` target at smoke scale, its report, and what the command
    printed."""

    root: Path
    printed: str


@pytest.fixture(scope="session")
def smoke_results(tmp_path_factory: pytest.TempPathFactory) -> Callable[[str], SmokeResult]:
    """``smoke_results(target)``: ``replicate <target> --scale smoke --jobs 2 --no-recordings`` (default seeds),
    trained on the first call of the session; later calls return the same store (read it, do not write it)."""
    from goalbench.replication import cli

    trained: dict[str, SmokeResult] = {}

    def results(target: str) -> SmokeResult:
        if target not in trained:
            root = tmp_path_factory.mktemp(f"smoke-{target}") / "out"
            printed = io.StringIO()
            with contextlib.redirect_stdout(printed):
                code = cli.main([target, "--scale", "smoke", "--jobs", "2", "--no-recordings", "--out", str(root)])
            assert code == 0, printed.getvalue()
            trained[target] = SmokeResult(root, printed.getvalue())
        return trained[target]

    return results
