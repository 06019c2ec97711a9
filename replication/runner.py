"""One run (spec, variant, task, seed, scale) from start or checkpoint to finish.

The harness drives the loop: it trains the method in chunks of ``eval_every`` budget units, calls the
task's fixed evaluator after each chunk (and once before training), records curves, artifacts, a rerun
recording and the run's cumulative wall and CPU time (:class:`RunClock`, the store's ``timings``), and
checkpoints every ``checkpoint_every`` units. A run killed at any point resumes from
its last checkpoint; what it had written after that checkpoint is discarded and written again, and since
every RNG is in the checkpoint the resumed curve equals the uninterrupted one. Each record and checkpoint also
raises the run's stored peak resident memory (``peak_rss_mb``, measured from the run's start in its worker), so a
resumed run keeps the most of its segments.
"""

from __future__ import annotations

import hashlib
import json
import resource
import socket
import sys
import time
from dataclasses import dataclass, field, fields
from typing import Any, Literal

import numpy as np

from ..benchmark.interfaces import Method, MethodVariant, config_to_dict, make_config, merge_overrides, run_config
from ..benchmark.provenance import git_commit, package_versions
from ..benchmark.registry import OutsideMethod, load_method, method_path, protocol_for
from .recording import write_evaluation_recording
from .spec import Spec
from .store import Store

PROPOSED_GOAL_IMAGES = 16  # goals stored per evaluation from methods that propose them (Figs 3.9, C.8)
Outcome = Literal["finished", "skipped", "busy", "failed", "stopped"]  # stopped: at ``stop_at``, resumable


class RunClock:
    """A run's cumulative wall and CPU time, its whole training process (building the method, training, evaluating,
    checkpointing) over all its segments (a resumed run goes on from its checkpoint's). CPU time is None once a
    segment did not measure it, and wall time then counts that segment's training and evaluation only (a checkpoint
    written before runs measured them). With one torch thread per run, CPU time is what the run costs a core
    however loaded the machine is."""

    def __init__(self) -> None:
        self.wall_before, self.cpu_before = 0.0, 0.0
        self._wall_start, self._cpu_start = time.perf_counter(), time.process_time()

    def wall(self) -> float:
        return self.wall_before + time.perf_counter() - self._wall_start

    def cpu(self) -> float | None:
        return None if self.cpu_before is None else self.cpu_before + time.process_time() - self._cpu_start

    def resume(self, checkpoint: dict[str, Any]) -> None:
        """Go on from ``checkpoint``'s totals (this segment's time so far stays counted)."""
        before = checkpoint.get("process_cpu_s")
        self.wall_before += checkpoint.get("process_wall_s", checkpoint["wall_time_s"])
        self.cpu_before = None if before is None or self.cpu_before is None else self.cpu_before + before

    def totals(self) -> dict[str, float | None]:
        return {"process_wall_s": self.wall(), "process_cpu_s": self.cpu()}


@dataclass(frozen=True)
class RunUnit:
    """Everything that defines a run; picklable, so it travels to pool workers and Ray tasks."""

    spec_id: str
    variant: str
    method: str  # import path
    task: str
    seed: int
    scale: str
    config: dict[str, Any]
    budget: int
    eval_every: int
    checkpoint_every: int
    device: str = "cpu"
    record: bool = True
    keep_final_state: bool = False  # keep the method's state at the budget in the store's final/ (result bundles)
    behaviour_version: int = 1  # the method's (Method.behaviour_version) when planned
    run_id: str = field(init=False)

    def __post_init__(self) -> None:
        # Recording or not does not change the numbers, so it is not part of the identity; the device does.
        # Nor does keeping the final state, nor the spec and variant that plan it: results that plan one run share it.
        # A method's later behaviour version is a new run (its older runs stay stored, stale); version 1 is left out,
        # so the ids of runs made before methods declared versions stay what they were.
        left_out = ("run_id", "record", "keep_final_state", "spec_id", "variant") + ("behaviour_version",) * (
            self.behaviour_version == 1
        )
        identity = {f.name: getattr(self, f.name) for f in fields(self) if f.name not in left_out}
        digest = hashlib.sha256(json.dumps(identity, sort_keys=True, default=str).encode()).hexdigest()
        object.__setattr__(self, "run_id", digest[:16])


def plan_runs(
    spec: Spec,
    scale: str,
    seeds: int,
    *,
    extra_methods: tuple[OutsideMethod, ...] = (),
    device: str = "cpu",
    record: bool = True,
) -> list[RunUnit]:
    """Expand a spec into run units; ``extra_methods`` add outside methods (with their configs) as variants of their
    own, keyed by :attr:`OutsideMethod.key`."""
    settings = spec.scales[scale]
    variants = [(v.key, v.method, v.config, v.task_config) for v in spec.variants]
    variants += [(outside.key, outside.path, outside.config, {}) for outside in extra_methods]
    units = []
    for key, method, overrides, per_task in variants:
        cls = load_method(method)
        for task in spec.tasks:
            # Scale, then task, then the scale's on this task, then the variant's own overrides, then the variant's
            # on this task, merged by make_config's one rule.
            shared = _applicable(cls, settings.config)
            for layer in (spec.task_config.get(task, {}), settings.task_config.get(task, {})):
                shared = merge_overrides(cls.config_class, shared, _applicable(cls, layer))
            own = merge_overrides(cls.config_class, overrides, per_task.get(task, {}))
            config = run_config(make_config(cls.config_class, merge_overrides(cls.config_class, shared, own)))
            budget = settings.budget_for(task)
            for seed in range(seeds):
                units.append(
                    RunUnit(
                        spec_id=spec.id,
                        variant=key,
                        method=method_path(method),
                        task=spec.task_for(task, scale, key),
                        seed=seed,
                        scale=scale,
                        config=config,
                        budget=budget.budget,
                        eval_every=budget.eval_every,
                        checkpoint_every=budget.checkpoint_every,
                        device=device,
                        record=record,
                        behaviour_version=cls.behaviour_version,
                    )
                )
    return units


def _applicable(cls: type[Method] | MethodVariant, overrides: dict[str, Any]) -> dict[str, Any]:
    """Scale- and task-wide overrides apply to the methods that have those keys (an outside method may not)."""
    fields = set(config_to_dict(make_config(cls.config_class, {})))
    return {key: value for key, value in overrides.items() if key in fields}


def _evaluate_and_record(
    store: Store,
    unit: RunUnit,
    method: Any,
    protocol: Any,
    diagnostics: dict[str, float],
    started: float,
    elapsed_before: float,
    peak_reset: bool,
) -> float:
    """Evaluate, record (with the process's peak memory, see :func:`peak_memory_mb`) and return the run's wall time
    so far (training and evaluation since ``started``)."""
    result = protocol.evaluate(method)
    if "rollout_strips" in result.artifacts:  # Fig 3.2: each strip's goal image beside the method's reconstruction
        reconstructions = method.reconstruct(result.artifacts["rollout_strips"][:, 0])
        if reconstructions is not None:
            result.artifacts["goal_reconstructions"] = np.asarray(reconstructions, dtype=np.uint8)
    proposed = method.proposed_goal_images(PROPOSED_GOAL_IMAGES)  # Figs 3.9 and C.8
    if proposed is not None:
        result.artifacts["proposed_goal_images"] = np.asarray(proposed, dtype=np.uint8)
    elapsed = elapsed_before + time.perf_counter() - started
    scalars = {f"train/{name}": value for name, value in diagnostics.items()}
    scalars.update({f"eval/{name}": value for name, value in result.metrics.items()})
    scalars.update({f"agent/{name}": value for name, value in method.evaluation_diagnostics().items()})
    result.artifacts.update({f"agent/{name}": np.asarray(a) for name, a in method.evaluation_artifacts().items()})
    step = method.progress
    store.record(
        unit.run_id,
        step,
        scalars,
        result.artifacts,
        progress=step,
        wall_time_s=elapsed,
        peak_rss_mb=peak_memory_mb(peak_reset),
    )
    if unit.record:
        path = store.recording_dir(unit.run_id) / f"eval-{step:06d}.rrd"
        write_evaluation_recording(path, run_id=unit.run_id, step=step, result=result, method_arrays=method.recording())
    return elapsed


def reset_peak_memory() -> bool:
    """Start this process's peak resident memory afresh, so a pool worker that ran other runs before measures
    this run alone (Linux: writing 5 to clear_refs resets VmHWM); False where that is not possible."""
    try:
        with open("/proc/self/clear_refs", "w") as handle:
            handle.write("5")
    except OSError:
        return False
    return True


def peak_memory_mb(reset: bool) -> float:
    """The peak resident memory since :func:`reset_peak_memory` (VmHWM), else since the process started
    (ru_maxrss, kilobytes on Linux): an upper bound for a process that ran other runs before."""
    if reset:
        with open("/proc/self/status") as handle:
            for line in handle:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) / 1024.0
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def execute_run(unit: RunUnit, store_root: str, stop_at: int | None = None) -> Outcome:
    """Run ``unit`` to its budget, resuming from its checkpoint; safe to call from several processes. With
    ``stop_at``, stop ("stopped") once the run has trained that many budget units (rounded up to its evaluation
    interval), checkpointed there, so a later call goes on from it (``replicate plan --calibrate``)."""
    import torch

    torch.set_num_threads(1)
    store = Store(store_root)
    try:
        store.ensure_unit(unit)
        with store.run_lock(unit.run_id) as held:
            if not held:
                return "busy"
            if store.run(unit.run_id).status == "finished":
                return "skipped"
            return _train(store, unit, unit.budget if stop_at is None else min(stop_at, unit.budget))
    finally:
        store.close()


def _train(store: Store, unit: RunUnit, stop_at: int) -> Outcome:
    # Before the method is built: its buffers (an image method's are sized for their full capacity) are the run's,
    # and so is the time to build it.
    peak_reset = reset_peak_memory()
    clock = RunClock()
    cls = load_method(unit.method)
    method = cls(unit.task, make_config(cls.config_class, unit.config), seed=unit.seed, device=unit.device)
    protocol = protocol_for(unit.task)
    protocol.verify()
    store.mark_started(
        unit.run_id,
        versions=package_versions(),
        git_commit=git_commit(),
        host=socket.gethostname(),
        protocol=protocol.protocol_id,
        protocol_hash=protocol.content_hash(),
        behaviour_version=unit.behaviour_version,
    )
    checkpoint = store.load_checkpoint(unit.run_id)
    last_checkpoint = None
    try:
        if checkpoint is None:
            store.discard_after(unit.run_id, -1)
            elapsed = _evaluate_and_record(store, unit, method, protocol, {}, time.perf_counter(), 0.0, peak_reset)
            store.record_timing(unit.run_id, method.progress, clock.wall(), clock.cpu())
        else:
            method.load_state_dict(checkpoint["method"])
            elapsed = checkpoint["wall_time_s"]
            clock.resume(checkpoint)
            last_checkpoint = method.progress
            store.discard_after(unit.run_id, method.progress)
        while method.progress < stop_at:
            started = time.perf_counter()
            diagnostics = method.train(min(unit.eval_every, unit.budget - method.progress))
            _check_finite(diagnostics, method.progress)
            if unit.keep_final_state and method.progress >= unit.budget:  # the state the last evaluation sees
                store.save_final_state(unit.run_id, method.state_dict())
            elapsed = _evaluate_and_record(store, unit, method, protocol, diagnostics, started, elapsed, peak_reset)
            if method.progress % unit.checkpoint_every == 0 or method.progress >= stop_at:
                state = {"method": method.state_dict(), "wall_time_s": elapsed, **clock.totals()}
                store.save_checkpoint(unit.run_id, state)
                store.raise_peak_memory(unit.run_id, peak_memory_mb(peak_reset))  # pickling the state takes memory
                last_checkpoint = method.progress
            store.record_timing(unit.run_id, method.progress, clock.wall(), clock.cpu())
        at_budget = method.progress >= unit.budget
        if unit.keep_final_state and at_budget and not store.final_state_path(unit.run_id).exists():  # resumed there
            store.save_final_state(unit.run_id, method.state_dict())
        store.raise_peak_memory(unit.run_id, peak_memory_mb(peak_reset))
    except Exception as error:
        kept = "no checkpoint yet" if last_checkpoint is None else f"last good checkpoint at step {last_checkpoint}"
        message = f"{type(error).__name__}: {error} ({kept}; results up to it are kept)"
        store.mark_failed(unit.run_id, message)
        # A lost seed is a result (the report counts it); the other runs go on.
        print(f"run {unit.run_id} ({unit.variant}, {unit.task}, seed {unit.seed}) failed: {message}", file=sys.stderr)
        return "failed"
    finally:
        method.close()
    if not at_budget:
        return "stopped"
    store.mark_finished(unit.run_id)
    # A finished run is never resumed, and its results are in the store; the checkpoint would only hold disk (an
    # image method's holds its replay images: about 1 GB per run at 84 px).
    store.remove_checkpoint(unit.run_id)
    return "finished"


def _check_finite(diagnostics: dict[str, float], step: int) -> None:
    bad = {name: value for name, value in diagnostics.items() if not np.isfinite(value)}
    if bad:
        raise FloatingPointError(f"non-finite training diagnostics at step {step}: {bad}; the last checkpoint is kept")
