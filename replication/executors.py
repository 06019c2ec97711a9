"""Executors for independent run units: a local process pool (default) or Ray (local or a cluster).

Both call the same :func:`~goalbench.replication.runner.execute_run` with one torch thread per process,
so they produce the same numbers. Each run writes its results into the store itself, so with Ray on a cluster
``--out`` must be the same path on every node; the store is SQLite in WAL mode, which SQLite supports only for
processes on one host, so several nodes sharing it over a network filesystem is unsafe (README, "Running on a Ray
cluster": per-machine stores merged with export and import instead).
"""

from __future__ import annotations

import os
import socket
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


class ClusterError(RuntimeError):
    """The Ray backend cannot start: Ray is missing, or the cluster at --address cannot be reached or joined."""


_ADDRESS_FORMS = (
    "HOST:PORT (the head's port, 6379 unless `ray start --head --port` chose another), ray://HOST:PORT or auto"
)


def _check_ray_address(address: str, timeout_s: float = 5.0) -> None:
    """Fail at once where nothing listens at ``address``: Ray itself retries an unreachable head for minutes,
    printing only warnings. ``auto`` (Ray finds the cluster itself) is left to Ray."""
    if address == "auto":
        return
    host, _, port = address.removeprefix("ray://").rpartition(":")
    if not host or not port.isdigit():
        raise ClusterError(f"--address {address!r}: expected {_ADDRESS_FORMS}")
    try:
        socket.create_connection((host.strip("[]"), int(port)), timeout=timeout_s).close()
    except OSError as error:
        raise ClusterError(
            f"--address {address}: no Ray cluster answers there ({error.strerror or error}); start its head with "
            f"`ray start --head --port {port}` or check the host, port and firewall (`ray status --address "
            f"{address}` asks it too). No run was started."
        ) from error


def _token_error(address: str) -> ClusterError:
    return ClusterError(
        f"the Ray cluster at {address} did not accept this machine: it has no authentication token, or not the "
        "cluster's (Ray 2.61 and later require one by default). Copy the head's token (`ray get-auth-token` on the "
        "head) to ~/.ray/auth_token here, or set RAY_AUTH_TOKEN to it, or RAY_AUTH_TOKEN_PATH to a file holding "
        "it; a cluster started with RAY_AUTH_MODE=disabled needs RAY_AUTH_MODE=disabled here too. No run was started."
    )


def run_ray(units: Sequence[RunUnit], store_root: str, jobs: int, on_done: OnDone, address: str | None) -> None:
    try:
        import ray
        import ray.exceptions
    except ImportError as error:
        raise ClusterError("--backend ray needs Ray: pip install 'goalbench[ray]'") from error
    _single_thread_environment()
    runtime_env = {"env_vars": {v: "1" for v in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS")}}
    if address:
        _check_ray_address(address)
        # Ray before 2.52 has no token authentication, so no such error.
        token_refused = getattr(ray.exceptions, "AuthenticationError", ())
        try:
            ray.init(address=address, runtime_env=runtime_env, log_to_driver=False)
        except token_refused as error:
            raise _token_error(address) from error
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
