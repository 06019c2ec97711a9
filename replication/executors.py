"""Executors for independent run units: a local process pool (default) or Ray (local or a cluster).

Both call the same :func:`~goalbench.replication.runner.execute_run` with one torch thread per process,
so they produce the same numbers. With Ray on a cluster, ``--out`` must be a folder every node can write
(a shared filesystem), since each run writes its results into the store itself.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from multiprocessing import get_context

from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

from .runner import Outcome, RunUnit, execute_run

BACKENDS = ("local", "ray")

OnDone = Callable[[RunUnit, Outcome], object]  # its return value is ignored


def _single_thread_environment() -> None:
    for variable in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
        os.environ[variable] = "1"


def progress_display(total: int) -> Progress:
    return Progress(
        TextColumn("{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TextColumn("runs"),
        TimeElapsedColumn(),
        TextColumn("ETA"),
        TimeRemainingColumn(),
    )


def run_local(units: Sequence[RunUnit], store_root: str, jobs: int, on_done: OnDone) -> None:
    _single_thread_environment()
    if jobs == 1:
        for unit in units:
            on_done(unit, execute_run(unit, store_root))
        return
    # spawn: workers start clean (no inherited torch/OpenMP thread pools from the parent).
    with ProcessPoolExecutor(max_workers=jobs, mp_context=get_context("spawn")) as pool:
        pending = {pool.submit(execute_run, unit, store_root): unit for unit in units}
        try:
            while pending:
                done, _ = wait(pending, return_when=FIRST_COMPLETED)
                for future in done:
                    on_done(pending.pop(future), future.result())
        except BaseException:
            for future in pending:
                future.cancel()
            raise


def run_ray(units: Sequence[RunUnit], store_root: str, jobs: int, on_done: OnDone, address: str | None) -> None:
    try:
        import ray
    except ImportError as error:
        raise RuntimeError("--backend ray needs Ray: pip install 'goalbench[ray]'") from error
    _single_thread_environment()
    runtime_env = {"env_vars": {v: "1" for v in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS")}}
    if address:
        ray.init(address=address, runtime_env=runtime_env, log_to_driver=False)
    else:
        ray.init(num_cpus=jobs, include_dashboard=False, runtime_env=runtime_env, log_to_driver=False)
    try:
        remote = ray.remote(num_cpus=1, max_retries=0)(execute_run)
        pending = {remote.remote(unit, os.path.abspath(store_root)): unit for unit in units}
        while pending:
            done, _ = ray.wait(list(pending), num_returns=1)
            for reference in done:
                on_done(pending.pop(reference), ray.get(reference))
    finally:
        ray.shutdown()
