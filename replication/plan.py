"""``replicate plan``: what a target costs before anything trains.

A plan lists the distinct runs a target needs (results that share a run count it once), which of them a store
already holds finished, their estimated CPU-hours and the wall time at ``--jobs`` (each run uses one core), and
the peak memory of one run, so that ``--jobs`` can be lowered before the machine runs out of memory: the most
resident memory measured on runs of the same method, task and scale (each run stores its own, ``peak_rss_mb``),
else the shipped peak of its task kind; each says which.

Estimates come from measured runs only. A run's cost is what it takes one core: its CPU time (each run stores its
cumulative wall and CPU time at every evaluation, ``timings``; CPU time does not grow when other processes load the
machine), else, for runs made before runs measured it, its wall time. In this order of preference, a run's estimate
is: the mean CPU time of finished runs with the same method, task, scale, budget and config (other seeds); else a
calibration of its config (``--calibrate``: the first run of a config no CPU-time measurement covers, trained for
its first two evaluation intervals, or one interval past its random-action warm-up, and kept to resume; the
estimate is all it took so far, one-off costs included, plus its last interval's cost per unit for the rest of the
budget); else the mean wall time of such runs (measured under whatever load the machine had); else the cost per
budget unit of finished runs of its config at other budgets, times its budget; else, marked as a guess, what other
configs of the same method, task and scale cost (per unit, or calibrated), which ``--calibrate`` replaces by a
calibration of its own config (configs differ in updates per step, horizons, network sizes). Measurements
come from the store itself (this machine), the committed reference records (``results/runs/*.json``), then the
shipped table (``results/reference/unit_costs.json``, written by ``python -m goalbench.replication.plan``); each
estimate says which it used, whether CPU or wall time, and on which host the runs were measured. A run no
measurement covers is "unknown", and is counted as such.

With a budget (CPU-hours), the plan picks whole claims: the claim whose runs not yet finished cost least goes
first, then the next cheapest given the runs already picked (shared runs count once), while they fit; a claim
whose runs do not all fit, or whose cost is unknown, is not started, since part of a claim settles nothing. With
``--task``, only the runs on those tasks are planned, and only claims all of whose runs are on them are picked.
"""

from __future__ import annotations

import argparse
import contextlib
import hashlib
import heapq
import json
import os
import socket
import sqlite3
import sys
import threading
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

from rich.progress import Progress, TaskID

from ..benchmark.registry import task_kind
from .claims import check_operands
from .runner import RunUnit, execute_run, peak_memory_mb, plan_runs, reset_peak_memory
from .spec import Spec, expand_learned
from .store import Store, StoreError

UNIT_COSTS = "unit_costs.json"  # in goalbench.results' reference/ folder
# A calibration trains at least this many evaluation intervals: the first holds the one-off costs (building the
# method, pretraining), the last the cost per unit the rest of the run repeats; more where the method's random-action
# warm-up (``warmup_steps``) reaches past the first, so that the last interval is one of real training.
CALIBRATION_INTERVALS = 2
MB = 1024.0 * 1024.0


Timing = tuple[int, float, float | None]  # (step, cumulative wall s, cumulative CPU s or None), the store's timings


@dataclass(frozen=True)
class Measurement:
    """One run's cost, and where it was measured; a run not finished (``finished`` False) is a calibration: seed 0
    of its kind trained for its first evaluation intervals (``replicate plan --calibrate``), kept to resume."""

    run_id: str
    method: str
    task: str
    scale: str
    budget: int
    config: str  # digest of the run's config
    wall_time_s: float  # training and evaluation, as the run stores it
    host: str | None
    origin: str  # "store", "records" or "shipped"
    peak_rss_mb: float | None = None
    timings: tuple[Timing, ...] = ()
    finished: bool = True
    warmup_steps: int = 0  # its config's random-action warm-up: no updates, so no measure of training's cost

    @property
    def cpu_time_s(self) -> float | None:
        """The whole run's CPU time, where its timings measured it from its start to its budget."""
        if not self.finished or not self.timings or self.timings[-1][0] < self.budget:
            return None
        return self.timings[-1][2]

    @property
    def seconds(self) -> float:
        """What the run cost one core: its CPU time where measured, else its wall time (which counts what other
        processes took from it on a loaded machine)."""
        cpu = self.cpu_time_s
        return self.wall_time_s if cpu is None else cpu

    def extrapolated(self, budget: int) -> float | None:
        """A calibration's CPU time at ``budget``: all it took up to its last evaluation (building the method,
        pretraining, the random-action warm-up, the evaluations) plus its last interval's cost per unit, the steady
        state of training, for the rest of the budget; None with fewer than two training intervals measured, or
        when the last began inside the warm-up (``plan --calibrate`` then trains it on, past the warm-up)."""
        timed = [(step, cpu) for step, _, cpu in self.timings if cpu is not None and step > 0]
        if len(timed) < 2 or len(timed) < sum(step > 0 for step, _, _ in self.timings):
            return None
        (previous_step, previous_cpu), (last_step, last_cpu) = timed[-2], timed[-1]
        if previous_step < self.warmup_steps:
            return None
        return last_cpu + (last_cpu - previous_cpu) / (last_step - previous_step) * (budget - last_step)


@dataclass(frozen=True)
class Estimate:
    seconds: float | None  # None: no measurement covers this run
    origin: str  # "store", "records", "shipped", "calibration" or "unknown"
    basis: str  # "same config, N runs", "calibration: first N of B units", "unit cost of other budgets, N runs", ...
    hosts: tuple[str, ...] = ()
    spent: float = 0.0  # CPU seconds a partial run of it in the store already took (a calibration resumes)
    wall_time_only: bool = False  # measured by wall times alone (runs made before CPU time was), under any load
    other_config: bool = False  # measured on other configs of the method, task and scale only: a guess

    @property
    def label(self) -> str:
        if self.seconds is None:
            return "unknown"
        return f"{self.origin}, {self.basis}, host {', '.join(self.hosts) or 'unknown'}"

    @property
    def remaining(self) -> float | None:
        return None if self.seconds is None else max(0.0, self.seconds - self.spent)


def config_digest(config: dict[str, Any]) -> str:
    return hashlib.sha256(json.dumps(config, sort_keys=True, default=str).encode()).hexdigest()[:16]


def store_measurements(root: str | os.PathLike[str], origin: str = "store") -> list[Measurement]:
    """The finished runs of a store, each once (a run shared by several results has several memberships), and its
    calibrations (runs stopped after their first intervals, with timings); runs it imported from records
    (``replicate import``) were measured elsewhere, so they count as records."""
    store = Store(root, read_only=True)
    try:
        runs = {
            run.run_id: run
            for run in store.runs()
            if (run.status == "finished" and run.wall_time_s > 0) or (run.status == "running" and run.progress > 0)
        }
        timings = {run_id: tuple(store.timings(run_id)) for run_id in runs}
        imported = set(store.imported_runs())
    finally:
        store.close()
    return [
        Measurement(
            run_id=run.run_id,
            method=run.method,
            task=run.task,
            scale=run.scale,
            budget=run.budget,
            config=config_digest(run.config),
            wall_time_s=run.wall_time_s,
            host=run.host,
            origin="records" if run.run_id in imported else origin,
            peak_rss_mb=getattr(run, "peak_rss_mb", None),
            timings=timings[run.run_id],
            finished=run.status == "finished",
            warmup_steps=_warmup_steps(run.config),
        )
        for run in runs.values()
        if run.status == "finished" or timings[run.run_id]
    ]


def _warmup_steps(config: Any) -> int:
    return int(config.get("warmup_steps", 0) or 0) if isinstance(config, dict) else 0


def measurement_from_record(record: dict[str, Any], origin: str = "records") -> Measurement:
    """A run record's (or a shipped table row's) measurement."""
    config = record["config"]
    return Measurement(
        run_id=record["run_id"],
        method=record["method"],
        task=record["task"],
        scale=record["scale"],
        budget=int(record["budget"]),
        config=config if isinstance(config, str) else config_digest(config),
        wall_time_s=float(record["wall_time_s"]),
        host=record.get("host"),
        origin=origin,
        peak_rss_mb=record.get("peak_rss_mb"),
        timings=tuple(
            (int(step), float(wall), None if cpu is None else float(cpu))
            for step, wall, cpu in record.get("timings", [])
        ),
    )


def record_measurements(folder: str | os.PathLike[str]) -> list[Measurement]:
    """The committed reference records (one JSON file per finished run, written by ``replicate export``)."""
    paths = sorted(Path(folder).glob("*.json")) if Path(folder).is_dir() else []
    return [measurement_from_record(json.loads(path.read_text())) for path in paths]


def shipped_table() -> dict[str, Any]:
    path = resources.files("goalbench.results").joinpath("reference", UNIT_COSTS)
    return json.loads(path.read_text()) if path.is_file() else {"runs": [], "peak_memory_mb": {}}


def shipped_measurements(table: dict[str, Any] | None = None) -> list[Measurement]:
    return [measurement_from_record(row, "shipped") for row in (shipped_table() if table is None else table)["runs"]]


def default_records_folder() -> Path:
    return Path(str(resources.files("goalbench.results").joinpath("runs")))


class CostModel:
    """Estimates from measurements, preferring the store's, then the records', then the shipped table's; a run
    measured in several of them counts once, in the first."""

    def __init__(self, measurements: Iterable[Measurement], peak_memory_mb: dict[str, Any] | None = None) -> None:
        seen: dict[str, Measurement] = {}
        for measurement in measurements:
            seen.setdefault(measurement.run_id, measurement)
        self.measurements = list(seen.values())
        self.peak_memory_mb = peak_memory_mb or {}

    def estimate(self, unit: RunUnit, exclude: frozenset[str] = frozenset()) -> Estimate:
        """``unit``'s cost on one core, from the closest measurement: finished runs of its config and budget (store,
        records, shipped table) timed in CPU; a calibration of its config; those finished runs timed by wall only;
        finished runs of its config at other budgets, per unit; then other configs of its method, task and scale,
        finished (per unit) or calibrated, marked ``other_config`` (a guess: ``--calibrate`` measures its own config,
        since configs differ in updates per step, horizons, networks). ``exclude`` leaves runs out (leave-one-out
        checks of the model)."""
        same_kind = [
            m
            for m in self.measurements
            if (m.method, m.task, m.scale) == (unit.method, unit.task, unit.scale) and m.run_id not in exclude
        ]
        digest = config_digest(unit.config)
        spent = next((_spent(m) for m in same_kind if m.run_id == unit.run_id and not m.finished), 0.0)
        own = [m for m in same_kind if m.config == digest]
        others = [m for m in same_kind if m.config != digest]
        wall_only: Estimate | None = None  # same config, but only wall times: a calibration's CPU time goes first
        for origin in ("store", "records", "shipped"):
            same = _timed_first([m for m in own if m.finished and m.origin == origin and m.budget == unit.budget])
            if same:
                seconds = sum(m.seconds for m in same) / len(same)
                basis = f"same config, {len(same)} runs{_clock(same)}"
                if same[0].cpu_time_s is not None:
                    return Estimate(seconds, origin, basis, _hosts(same), spent)
                wall_only = wall_only or Estimate(seconds, origin, basis, _hosts(same), spent, wall_time_only=True)
        estimate = _calibrated(own, unit, spent, other_config=False) or wall_only
        estimate = estimate or _per_unit(own, unit, spent, other_config=False)
        estimate = estimate or _per_unit(others, unit, spent, other_config=True)
        estimate = estimate or _calibrated(others, unit, spent, other_config=True)
        return estimate or Estimate(None, "unknown", "", (), spent)

    def peak_memory(self, unit: RunUnit) -> tuple[float | None, str]:
        """A run's peak resident memory (MB) and where it comes from: the most measured on runs of its method, task
        and scale (the scale sizes the buffers), from the store, else the records, else the shipped table's runs;
        else the shipped value of its task kind (image, state, tabular); else unknown."""
        same_kind = [
            m
            for m in self.measurements
            if m.peak_rss_mb is not None and (m.method, m.task, m.scale) == (unit.method, unit.task, unit.scale)
        ]
        for origin in ("store", "records", "shipped"):
            measured = [m.peak_rss_mb for m in same_kind if m.origin == origin and m.peak_rss_mb is not None]
            if measured:
                return max(measured), f"measured, {origin}: {len(measured)} runs of this method, task and scale"
        family = self.peak_memory_mb.get(task_kind(unit.task))
        if family is not None:
            return float(family["mb"]), f"shipped, {task_kind(unit.task)} tasks"
        return None, "unknown"


def _calibrated(
    measurements: Sequence[Measurement], unit: RunUnit, spent: float, *, other_config: bool
) -> Estimate | None:
    """The first calibration among ``measurements`` that extrapolates to ``unit``'s budget."""
    for m in measurements:
        seconds = None if m.finished else m.extrapolated(unit.budget)
        if seconds is not None:
            of = "calibration of another config" if other_config else "calibration"
            basis = f"{of}: first {m.timings[-1][0]} of {m.budget} units, CPU time"
            return Estimate(seconds, "calibration", basis, _hosts([m]), spent, other_config=other_config)
    return None


def _per_unit(
    measurements: Sequence[Measurement], unit: RunUnit, spent: float, *, other_config: bool
) -> Estimate | None:
    """``unit``'s budget times the cost per unit of the finished runs among ``measurements`` (store, else records,
    else shipped table; CPU-timed ones where there are any)."""
    for origin in ("store", "records", "shipped"):
        kind = _timed_first([m for m in measurements if m.finished and m.origin == origin])
        if kind:
            per_unit = sum(m.seconds for m in kind) / sum(m.budget for m in kind)
            of = "other configs" if other_config else "other budgets"
            basis = f"unit cost of {of}, {len(kind)} runs{_clock(kind)}"
            wall = kind[0].cpu_time_s is None
            return Estimate(
                per_unit * unit.budget,
                origin,
                basis,
                _hosts(kind),
                spent,
                wall_time_only=wall,
                other_config=other_config,
            )
    return None


def _timed_first(measurements: list[Measurement]) -> list[Measurement]:
    """The runs whose CPU time was measured where there are any (wall times under load overstate), else all."""
    timed = [m for m in measurements if m.cpu_time_s is not None]
    return timed or measurements


def _clock(measurements: Sequence[Measurement]) -> str:
    return ", CPU time" if measurements[0].cpu_time_s is not None else ", wall time"


def _spent(measurement: Measurement) -> float:
    """The CPU (else wall) seconds a partial run already took: what resuming it saves."""
    if not measurement.timings:
        return 0.0
    _, wall, cpu = measurement.timings[-1]
    return wall if cpu is None else cpu


def _hosts(measurements: Sequence[Measurement]) -> tuple[str, ...]:
    return tuple(sorted({m.host or "unknown" for m in measurements}))


def cost_model(store_root: str | os.PathLike[str] | None, records: str | os.PathLike[str] | None = None) -> CostModel:
    """The store's measurements (when it exists), the committed records', the shipped table's."""
    measurements: list[Measurement] = []
    if store_root is not None and (Path(store_root) / "results.sqlite").exists():
        measurements += store_measurements(store_root)
    measurements += record_measurements(default_records_folder() if records is None else records)
    table = shipped_table()
    return CostModel(measurements + shipped_measurements(table), table.get("peak_memory_mb", {}))


def wall_time(seconds: Sequence[float], jobs: int) -> float:
    """The wall time of runs taken in this order by ``jobs`` workers, each starting the next run when it is free
    (how the local pool and Ray hand them out)."""
    free_at = [0.0] * max(1, min(jobs, len(seconds)))
    for duration in seconds:
        heapq.heappush(free_at, heapq.heappop(free_at) + duration)
    return max(free_at) if seconds else 0.0


def finished_run_ids(store_root: str | os.PathLike[str] | None) -> set[str]:
    if store_root is None or not (Path(store_root) / "results.sqlite").exists():
        return set()
    store = Store(store_root, read_only=True)
    try:
        return {run_id for run_id in store.run_ids("finished")}
    finally:
        store.close()


# -- claims ------------------------------------------------------------------------------------------------


def claim_operands(claim: dict[str, Any]) -> list[dict[str, Any]]:
    """Every operand a claim reads, its ``learned`` conditions' included."""
    operands = []
    for check in claim.get("checks", []):
        operands += check_operands(check)
        if "learned" in check:
            operands += check_operands(expand_learned(check))
    return operands


def claim_units(
    spec: Spec, claim: dict[str, Any], units_of: dict[str, list[RunUnit]], specs: dict[str, Spec], scale: str
) -> list[RunUnit]:
    """The runs a claim needs: for each operand, its variant's runs on its task (default: all the spec's tasks) in
    its spec (default: the claim's own). ``units_of`` maps a spec id to its planned units."""
    wanted: dict[str, RunUnit] = {}
    for operand in claim_operands(claim):
        source = specs[operand.get("spec", spec.id)]
        tasks = [operand["task"]] if "task" in operand else list(source.tasks)
        names = {source.task_for(task, scale, operand["variant"]) for task in tasks}
        for unit in units_of[source.id]:
            if unit.variant == operand["variant"] and unit.task in names:
                wanted.setdefault(unit.run_id, unit)
    return list(wanted.values())


@dataclass(frozen=True)
class ClaimCost:
    spec_id: str
    claim_id: str
    units: tuple[RunUnit, ...]


def _claim_price(claim: ClaimCost, cost: dict[str, float | None], picked: set[str]) -> tuple[list[str], float | None]:
    """The claim's runs not in ``picked``, and what they cost together (None when one of them has no estimate)."""
    missing = [u.run_id for u in claim.units if u.run_id not in picked]
    if any(cost[run_id] is None for run_id in missing):
        return missing, None
    return missing, sum(cost[run_id] or 0.0 for run_id in missing)


def choose_claims(
    claims: Sequence[ClaimCost], cost: dict[str, float | None], done: set[str], budget_s: float
) -> tuple[list[ClaimCost], list[tuple[ClaimCost, str]]]:
    """Whole claims within ``budget_s``: repeatedly the claim whose runs not yet done or chosen cost least, while
    it fits. Returns the chosen claims (in order) and each claim left out with why."""
    chosen: list[ClaimCost] = []
    picked: set[str] = set(done)
    spent = 0.0
    left = list(claims)
    while left:
        priced = []
        for claim in left:
            missing, extra = _claim_price(claim, cost, picked)
            if extra is not None and spent + extra <= budget_s:
                priced.append((extra, claim.claim_id, claim, missing))
        if not priced:
            break
        extra, _, claim, missing = min(priced, key=lambda entry: (entry[0], entry[1]))
        chosen.append(claim)
        picked.update(missing)
        spent += extra
        left.remove(claim)
    reasons = []
    for claim in left:
        missing, extra = _claim_price(claim, cost, picked)
        if extra is None:
            reasons.append(
                (claim, f"{sum(cost[run_id] is None for run_id in missing)} of its runs have no cost estimate")
            )
        else:
            reasons.append((claim, f"needs {extra / 3600:.2f} more CPU-hours; {(budget_s - spent) / 3600:.2f} left"))
    return chosen, reasons


def cheapest_claim(
    claims: Sequence[ClaimCost], cost: dict[str, float | None], done: set[str]
) -> tuple[ClaimCost, float] | None:
    """The claim with runs not yet done whose runs cost least (ties by claim id), and that cost; None when no such
    claim has an estimate for all its runs."""
    priced = []
    for claim in claims:
        missing, extra = _claim_price(claim, cost, done)
        if missing and extra is not None:
            priced.append((extra, claim.claim_id, claim))
    if not priced:
        return None
    extra, _, claim = min(priced, key=lambda entry: (entry[0], entry[1]))
    return claim, extra


# -- memory ------------------------------------------------------------------------------------------------


def available_memory_mb() -> float | None:
    """Memory the runs can use: MemAvailable from /proc/meminfo, else the physical memory (os.sysconf)."""
    try:
        with open("/proc/meminfo") as handle:
            for line in handle:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    try:
        return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES") / MB
    except (ValueError, OSError, AttributeError):
        return None


def fitting_jobs(jobs: int, peak_mb: float | None, available_mb: float | None) -> tuple[int, str | None]:
    """``jobs`` lowered so that that many runs of ``peak_mb`` each fit in ``available_mb``, with the reason."""
    if peak_mb is None or available_mb is None or peak_mb <= 0:
        return jobs, None
    fits = max(1, int(available_mb // peak_mb))
    if fits >= jobs:
        return jobs, None
    return fits, (
        f"--jobs {jobs} lowered to {fits}: a run needs up to {peak_mb / 1024:.1f} GB resident and "
        f"{available_mb / 1024:.1f} GB are available, so {jobs} at once would not fit"
    )


# -- the plan ----------------------------------------------------------------------------------------------


@dataclass
class Plan:
    units_of: dict[str, list[RunUnit]]  # spec id -> its planned units (shared runs appear under each result)
    distinct: list[RunUnit]  # each run once, in the order they would run
    finished: set[str]
    estimates: dict[str, Estimate]
    jobs: int
    jobs_note: str | None
    peak_mb: dict[str, tuple[float | None, str]]
    model: CostModel
    in_records: set[str]  # runs not finished in the store but in the committed reference records

    def seconds(self, units: Iterable[RunUnit]) -> tuple[float, int]:
        """Estimated CPU seconds of the units not finished, and how many of them have no estimate."""
        total, unknown = 0.0, 0
        for unit in units:
            if unit.run_id in self.finished:
                continue
            estimate = self.estimates[unit.run_id].remaining
            if estimate is None:
                unknown += 1
            else:
                total += estimate
        return total, unknown

    def wall(self, units: Iterable[RunUnit]) -> float:
        pending = [self.estimates[u.run_id].remaining for u in units if u.run_id not in self.finished]
        return wall_time([s for s in pending if s is not None], self.jobs)

    def cost(self) -> dict[str, float | None]:
        return {unit.run_id: self.estimates[unit.run_id].remaining for unit in self.distinct}


def make_plan(
    units_of: dict[str, list[RunUnit]],
    jobs: int,
    model: CostModel,
    finished: set[str],
    available_mb: float | None = None,
) -> Plan:
    """The plan of the runs ``units_of`` lists per result; ``--jobs`` lowered where the runs would not fit in
    ``available_mb``."""
    distinct: dict[str, RunUnit] = {}
    for planned in units_of.values():
        for unit in planned:
            distinct.setdefault(unit.run_id, unit)
    estimates = {run_id: model.estimate(unit) for run_id, unit in distinct.items()}
    peaks = {run_id: model.peak_memory(unit) for run_id, unit in distinct.items()}
    pending = [peaks[run_id][0] for run_id in distinct if run_id not in finished]
    known = [mb for mb in pending if mb is not None]
    lowered, note = fitting_jobs(jobs, max(known) if known else None, available_mb)
    in_records = {m.run_id for m in model.measurements if m.origin == "records"} & set(distinct) - finished
    return Plan(units_of, list(distinct.values()), finished, estimates, lowered, note, peaks, model, in_records)


def spec_units(specs: Sequence[Spec], scale: str, seeds: int | None) -> dict[str, list[RunUnit]]:
    return {spec.id: plan_runs(spec, scale, seeds or spec.default_seeds(scale), record=False) for spec in specs}


@dataclass
class RunEstimate:
    """What ``replicate run`` prints before it starts, and its estimate of the time left while it works."""

    plan: Plan
    lines: list[str]

    def remaining(self, units: Sequence[RunUnit], done: set[str]) -> str:
        left = [u for u in units if u.run_id not in done and u.run_id not in self.plan.finished]
        seconds = [self.plan.estimates[u.run_id].remaining for u in left]
        known = [s for s in seconds if s is not None]
        unknown = len(seconds) - len(known)
        text = f"planned {_duration(wall_time(known, self.plan.jobs))} left"
        return text + (f" (+{unknown} runs of unknown cost)" if unknown else "")


def run_estimate(
    target: str,
    units: Sequence[RunUnit],
    scale: str,
    jobs: int,
    store_root: str | os.PathLike[str],
    *,
    on_this_machine: bool = True,
) -> RunEstimate:
    """The plan of the runs ``replicate run`` is about to start (grouped by the result that planned them); runs on
    a cluster (``on_this_machine`` False) keep their --jobs, since this machine's memory does not bound them."""
    units_of: dict[str, list[RunUnit]] = {}
    for unit in units:
        units_of.setdefault(unit.spec_id, []).append(unit)
    available = available_memory_mb() if on_this_machine else None
    plan = make_plan(units_of, jobs, cost_model(store_root), finished_run_ids(store_root), available)
    return RunEstimate(plan, describe(plan, f"estimate: {target} at scale {scale}, store {store_root}"))


def headline_metric(spec: Spec) -> str | None:
    """The metric a result's table or first figure shows, to follow a run by."""
    metrics = [*spec.table_metrics, *(figure["metric"] for figure in spec.figures if "metric" in figure)]
    return metrics[0] if metrics else None


@dataclass(frozen=True)
class RunProgress:
    run_id: str
    progress: int
    budget: int
    text: str


def runs_in_progress(
    store_root: str | os.PathLike[str], units: Sequence[RunUnit], specs: dict[str, Spec]
) -> list[RunProgress]:
    """The runs of ``units`` a process is training now, each with its budget units done and its result's headline
    metric at the last evaluation (the workers write both to the store after each evaluation)."""
    if not (Path(store_root) / "results.sqlite").exists():
        return []
    wanted = {unit.run_id: unit for unit in units}
    store = Store(store_root, read_only=True)
    try:
        found = []
        for run_id in store.runs_in_progress():
            if run_id not in wanted:
                continue
            unit, run = wanted[run_id], store.run(run_id)
            spec = specs[unit.spec_id]
            text = f"{unit.variant} on {_short(unit.task)}, seed {unit.seed}: {run.progress}/{run.budget} {spec.budget_unit}"
            metric = headline_metric(spec)
            values = store.curve(run_id, metric)[1] if metric else []
            if len(values):
                text += f", {metric} {values[-1]:.4g}"
            found.append(RunProgress(run_id, run.progress, run.budget, text))
        return found
    finally:
        store.close()


@contextlib.contextmanager
def following(
    progress: Progress,
    units: Sequence[RunUnit],
    specs: dict[str, Spec],
    store_root: str | os.PathLike[str],
    every_s: float = 5.0,
) -> Iterator[None]:
    """A row in ``progress`` per run being trained (units done of its budget and its current metric), refreshed every
    ``every_s`` seconds from the store by a thread, and removed when the run is no longer in progress."""
    stop = threading.Event()
    rows: dict[str, TaskID] = {}

    def refresh() -> None:
        current = {run.run_id: run for run in runs_in_progress(store_root, units, specs)}
        for run_id in [r for r in rows if r not in current]:
            progress.remove_task(rows.pop(run_id))
        for run_id, run in current.items():
            if run_id not in rows:
                rows[run_id] = progress.add_task(f"  {run.text}", total=run.budget)
            progress.update(rows[run_id], completed=run.progress, description=f"  {run.text}")

    def loop() -> None:
        while not stop.wait(every_s):
            try:
                refresh()
            except (StoreError, sqlite3.Error):  # a store being created or busy: try again next time
                continue

    thread = threading.Thread(target=loop, name="replicate-follow", daemon=True)
    thread.start()
    try:
        yield
    finally:
        stop.set()
        thread.join()
        for task in rows.values():
            progress.remove_task(task)


def _hours(seconds: float) -> str:
    hours = seconds / 3600
    return "0" if hours == 0 else "<0.01" if hours < 0.01 else f"{hours:.2f}"


def _duration(seconds: float) -> str:
    if seconds < 60:
        return f"{seconds:.0f}s"
    minutes = int(round(seconds / 60))
    return f"{minutes // 60}h{minutes % 60:02d}m"


def _short(name: str) -> str:
    return name.rsplit(":", 1)[-1].removeprefix("goalbench/")


def describe(plan: Plan, title: str) -> list[str]:
    """The plan as text: per result and in total, then the estimates' sources, memory and the unknowns."""
    lines = [title, f"{'result':<12} {'runs':>5} {'finished':>8} {'to run':>6} {'CPU-h':>7} {'wall':>8} {'unknown':>7}"]
    for spec_id, units in plan.units_of.items():
        seconds, unknown = plan.seconds(units)
        done = sum(u.run_id in plan.finished for u in units)
        lines.append(
            f"{spec_id:<12} {len(units):>5} {done:>8} {len(units) - done:>6} {_hours(seconds):>7} "
            f"{_duration(plan.wall(units)):>8} {unknown:>7}"
        )
    seconds, unknown = plan.seconds(plan.distinct)
    done = sum(u.run_id in plan.finished for u in plan.distinct)
    lines.append(
        f"{'total':<12} {len(plan.distinct):>5} {done:>8} {len(plan.distinct) - done:>6} {_hours(seconds):>7} "
        f"{_duration(plan.wall(plan.distinct)):>8} {unknown:>7}   (distinct runs: a shared run counts once)"
    )
    if unknown:
        lines.append(f"CPU-hours and wall time cover the runs with an estimate; {unknown} runs have none (unknown).")
    lines.append(f"wall time at --jobs {plan.jobs} (one core per run)")
    if plan.in_records:
        lines.append(
            f"{len(plan.in_records)} of the runs to run are also in the committed reference records (the report "
            f"shows those beside yours; 'replicate import {default_records_folder()} --out STORE' would take them "
            "instead of training them here)"
        )
    if plan.jobs_note:
        lines.append(plan.jobs_note)
    pending = [u for u in plan.distinct if u.run_id not in plan.finished]
    sources: dict[str, int] = {}
    for unit in pending:
        estimate = plan.estimates[unit.run_id]
        key = "unknown" if estimate.seconds is None else f"{estimate.origin} ({estimate.basis.split(',')[0]})"
        sources[key] = sources.get(key, 0) + 1
    if sources:
        lines.append(
            "estimate sources of the runs to run: " + ", ".join(f"{n} {k}" for k, n in sorted(sources.items()))
        )
    groups: dict[tuple[str, str, int], list[RunUnit]] = {}
    for unit in pending:
        groups.setdefault((unit.method, unit.task, unit.budget), []).append(unit)
    if groups:
        lines.append("per method × task (to run): runs, CPU-h, peak memory per run, estimate source")
    for (method, task, budget), members in groups.items():
        seconds, unknown = plan.seconds(members)
        peak, peak_source = plan.peak_mb[members[0].run_id]
        memory = "unknown" if peak is None else f"{peak / 1024:.1f} GB ({peak_source})"
        cost = "unknown" if unknown == len(members) else _hours(seconds)
        lines.append(
            f"  {_short(method)} on {_short(task)} (budget {budget}): {len(members)} runs, {cost} CPU-h, "
            f"{memory}, {plan.estimates[members[0].run_id].label}"
        )
    return lines


def find_claim(specs: dict[str, Spec], claim_id: str) -> tuple[Spec, dict[str, Any]]:
    for spec in specs.values():
        for claim in spec.claims:
            if claim["id"] == claim_id:
                return spec, claim
    raise StoreError(f"no claim {claim_id!r}; claims: {sorted(c['id'] for s in specs.values() for c in s.claims)}")


def units_for_claims(
    claim_ids: Sequence[str],
    selected: Sequence[Spec],
    specs: dict[str, Spec],
    scale: str,
    make_units: Callable[[Spec], list[RunUnit]],
) -> list[RunUnit]:
    """The runs the named claims of the selected results need (a claim may read another result's runs too), in the
    order of the results' own plans, once per result that plans them; ``make_units`` plans one spec."""
    units_of = {spec.id: make_units(spec) for spec in selected}
    wanted: dict[str, RunUnit] = {}
    for claim_id in claim_ids:
        spec, claim = find_claim(specs, claim_id)
        if spec.id not in units_of:
            raise StoreError(f"--claim {claim_id} is a claim of {spec.id}, which the target does not include")
        for operand in claim_operands(claim):
            other = operand.get("spec", spec.id)
            if other not in units_of:
                units_of[other] = make_units(specs[other])
        for unit in claim_units(spec, claim, units_of, specs, scale):
            wanted.setdefault(unit.run_id, unit)
    # Every result's unit of a wanted run, so that the run is registered in each result that plans it (Fig B.4 reads
    # Fig 2.4's ODAC runs); register_runs trains each run once.
    return [unit for units in units_of.values() for unit in units if unit.run_id in wanted]


def within_budget(
    units: Sequence[RunUnit], estimates: dict[str, Estimate], finished: set[str], budget_hours: float
) -> tuple[list[RunUnit], list[str]]:
    """The runs that fit ``budget_hours`` of estimated CPU time, taken in order; a run that would not fit, or whose
    cost is unknown, is not started (a finished one costs nothing and is kept). Returns them and why each other was
    left out."""
    kept, left_out, spent = [], [], 0.0
    counted: set[str] = set()
    for unit in units:
        if unit.run_id in finished or unit.run_id in counted:  # a run two results share costs once
            kept.append(unit)
            continue
        seconds = estimates[unit.run_id].remaining
        name = f"{unit.run_id} ({unit.variant}, {_short(unit.task)}, seed {unit.seed})"
        if seconds is None:
            left_out.append(f"{name}: no cost estimate, so it may not fit --budget")
        elif spent + seconds > budget_hours * 3600:
            left_out.append(f"{name}: needs {_hours(seconds)} CPU-h, {_hours(budget_hours * 3600 - spent)} left")
        else:
            kept.append(unit)
            counted.add(unit.run_id)
            spent += seconds
    return kept, left_out


TaskFilter = Callable[[list[RunUnit]], list[RunUnit]]  # the runs ``--task`` keeps


def selected_claims(
    claim_ids: Sequence[str],
    selected: Sequence[Spec],
    specs: dict[str, Spec],
    scale: str,
    make_units: Callable[[Spec], list[RunUnit]],
    on_tasks: TaskFilter | None = None,
) -> tuple[list[ClaimCost], list[tuple[ClaimCost, str]]]:
    """The named claims (none named: every claim of the selected results), each with every run it needs
    (``make_units`` plans one spec, as for :func:`units_for_claims`); with ``on_tasks``, a claim that needs a run it
    leaves out settles nothing within ``--task``, so it is set apart, with why."""
    planned: dict[str, list[RunUnit]] = {}

    def planned_once(spec: Spec) -> list[RunUnit]:
        if spec.id not in planned:
            planned[spec.id] = make_units(spec)
        return planned[spec.id]

    ids = list(claim_ids) or [claim["id"] for spec in selected for claim in spec.claims]
    claims = [
        ClaimCost(
            find_claim(specs, claim_id)[0].id,
            claim_id,
            tuple(units_for_claims([claim_id], selected, specs, scale, planned_once)),
        )
        for claim_id in ids
    ]
    if on_tasks is None:
        return claims, []
    inside = [claim for claim in claims if len(on_tasks(list(claim.units))) == len(claim.units)]
    outside = [(claim, "it needs runs on tasks that --task leaves out") for claim in claims if claim not in inside]
    return inside, outside


def claims_cost(plan: Plan, claims: Sequence[ClaimCost]) -> dict[str, float | None]:
    """The estimated seconds of every run of the plan and of the claims (a claim may read a result outside it)."""
    cost = plan.cost()
    for claim in claims:
        for unit in claim.units:
            if unit.run_id not in cost:
                cost[unit.run_id] = plan.model.estimate(unit).remaining
    return cost


def nothing_fits(plan: Plan, units: Sequence[RunUnit], claims: Sequence[ClaimCost], budget_hours: float) -> str:
    """Why ``replicate run --budget`` starts none of ``units``: what the cheapest of them and the cheapest whole claim
    would cost."""
    pending = [u for u in units if u.run_id not in plan.finished]
    known = [s for s in (plan.estimates[u.run_id].remaining for u in pending) if s is not None]
    cheapest_run = f"the cheapest of them needs {min(known) / 3600:.2g} CPU-hours" if known else "none has an estimate"
    found = cheapest_claim(claims, claims_cost(plan, claims), plan.finished)
    claim = (
        "no claim has a cost estimate for all its runs"
        if found is None
        else f"the cheapest whole claim, {found[0].claim_id} ({found[0].spec_id}), needs {found[1] / 3600:.2g} CPU-hours"
    )
    return (
        f"Nothing was started: --budget {budget_hours:g} CPU-hours fits none of the {len(pending)} runs to run "
        f"({cheapest_run}; {claim})."
    )


def _relatives(plan: Plan, unit: RunUnit, *, same_config: bool) -> frozenset[str]:
    """The run itself, or with ``same_config`` every measured run of its method, task, scale, budget and config."""
    if not same_config:
        return frozenset({unit.run_id})
    digest = config_digest(unit.config)
    return frozenset(
        m.run_id
        for m in plan.model.measurements
        if (m.method, m.task, m.scale, m.budget, m.config) == (unit.method, unit.task, unit.scale, unit.budget, digest)
    ) | {unit.run_id}


def leave_out_check(plan: Plan, measured: dict[str, float], first: dict[str, float] | None = None) -> list[str]:
    """Each finished run's estimate against its measured cost (CPU time where measured): the estimate ``replicate
    run`` made before it first started the run (``first``, run id -> seconds: what the plan printed, made from what
    was measured then); leaving out the run alone (its other seeds estimate it; summed over all seeds of a config
    this reproduces the measured total, so the per-run spread is what it tells); and leaving out every seed of its
    config (the estimate a config never run before gets: the method × task unit cost of other configs or budgets or
    sources, or unknown)."""
    lines = ["estimate vs measured, finished runs of the plan (ratio = estimated / measured CPU or wall time):"]
    finished = [unit for unit in plan.distinct if unit.run_id in measured]
    if first is not None:
        before = {unit.run_id: first.get(unit.run_id) for unit in finished}
        lines += _ratio_lines(
            plan, before, measured, "estimated before the run started (replicate run's plan)", "without an estimate"
        )
    for same_config, title in ((False, "leaving out the run"), (True, "leaving out every seed of its config")):
        estimated = {
            unit.run_id: plan.model.estimate(unit, exclude=_relatives(plan, unit, same_config=same_config)).seconds
            for unit in finished
        }
        lines += _ratio_lines(plan, estimated, measured, title)
    return lines


def _ratio_lines(
    plan: Plan, estimated: dict[str, float | None], measured: dict[str, float], title: str, missing: str = "unknown"
) -> list[str]:
    lines = [f" {title}:"]
    for name, units in [*plan.units_of.items(), ("total", plan.distinct)]:
        ids = sorted({u.run_id for u in units if u.run_id in estimated})
        known = [run_id for run_id in ids if estimated[run_id] is not None]
        if not ids:
            continue
        guess = sum(estimated[run_id] or 0.0 for run_id in known)
        truth = sum(measured[run_id] for run_id in known)
        ratios = sorted((estimated[run_id] or 0.0) / measured[run_id] for run_id in known if measured[run_id] > 0)
        spread = (
            f", per run {ratios[len(ratios) // 10]:.2f}..{ratios[(len(ratios) * 9) // 10]:.2f} (10-90%)"
            if ratios
            else ""
        )
        total = f"ratio {guess / truth:.2f}" if truth > 0 else "ratio n/a"
        lines.append(
            f"  {name:<12} {len(known)} runs: estimated {_hours(guess)} CPU-h, measured {_hours(truth)}, {total}"
            + spread
            + (f"; {len(ids) - len(known)} runs {missing}" if len(known) < len(ids) else "")
        )
    return lines


def first_estimates(store_root: str | os.PathLike[str]) -> dict[str, float]:
    """The estimate each run of the store was given before it first started (``replicate run`` keeps it)."""
    store = Store(store_root, read_only=True)
    try:
        return {run.run_id: run.estimated_s for run in store.runs() if run.estimated_s is not None}
    finally:
        store.close()


def measured_costs(store_root: str | os.PathLike[str]) -> dict[str, float]:
    """Each finished run's cost on one core: CPU time where measured, else wall time."""
    return {m.run_id: m.seconds for m in store_measurements(store_root) if m.finished}


def calibration_steps(unit: RunUnit) -> int:
    """How far a calibration trains ``unit``: :data:`CALIBRATION_INTERVALS` evaluation intervals, or up to one whole
    interval after its warm-up (``warmup_steps`` in its config: random actions, no updates, so no training cost yet),
    capped at its budget."""
    intervals = max(CALIBRATION_INTERVALS, -(-_warmup_steps(unit.config) // unit.eval_every) + 1)
    return min(intervals * unit.eval_every, unit.budget)


def calibration_units(plan: Plan) -> list[RunUnit]:
    """One run per config (method, task, scale, config) of the plan's runs to run that no CPU-time measurement of
    its config covers (none at all, wall times only, which overstate under load, or other configs only): its
    first."""
    chosen: dict[tuple[str, str, str, str], RunUnit] = {}
    for unit in plan.distinct:
        estimate = plan.estimates[unit.run_id]
        guessed = estimate.seconds is None or estimate.wall_time_only or estimate.other_config
        if unit.run_id not in plan.finished and guessed:
            chosen.setdefault((unit.method, unit.task, unit.scale, config_digest(unit.config)), unit)
    return list(chosen.values())


def calibrate(plan: Plan, store_root: str) -> None:
    """Train each of :func:`calibration_units` in ``store_root`` for its first :data:`CALIBRATION_INTERVALS`
    evaluation intervals (in this process, one after another), leaving it checkpointed there: ``replicate run``
    goes on from it, so nothing is trained twice."""
    units = calibration_units(plan)
    if not units:
        print("calibrate: every kind of run to run has a measurement; nothing to calibrate")
        return
    print(
        f"calibrate: {len(units)} configs of run have no measurement of CPU time; training the first run of each for its first "
        f"{CALIBRATION_INTERVALS} evaluation intervals, or one past its random-action warm-up, in {store_root} (they "
        "stay there and resume later)"
    )
    for index, unit in enumerate(units, 1):
        steps = calibration_steps(unit)
        outcome = execute_run(unit, store_root, stop_at=steps)
        print(
            f"  {index}/{len(units)} {_short(unit.method)} on {_short(unit.task)} (seed {unit.seed}, first "
            f"{steps} of {unit.budget} units): {outcome}"
        )


def command_plan(
    args: argparse.Namespace, specs: dict[str, Spec], selected: list[Spec], on_tasks: TaskFilter | None = None
) -> int:
    """``replicate plan``; ``on_tasks`` keeps the runs on ``--task``'s tasks; ``--calibrate`` first measures the
    kinds of run nothing covers (:func:`calibrate`)."""
    full = spec_units(selected, args.scale, args.seeds)
    units_of = (
        full if on_tasks is None else {spec_id: kept for spec_id, units in full.items() if (kept := on_tasks(units))}
    )
    plan = make_plan(units_of, args.jobs, cost_model(args.out), finished_run_ids(args.out), available_memory_mb())
    if args.calibrate:
        calibrate(plan, args.out)
        plan = make_plan(units_of, args.jobs, cost_model(args.out), finished_run_ids(args.out), available_memory_mb())
    seeds = f"{args.seeds} seeds" if args.seeds else "the specs' seeds"
    for line in describe(plan, f"plan: {args.target} at scale {args.scale}, {seeds}, store {args.out}"):
        print(line)
    if args.check:
        measured = measured_costs(args.out) if plan.finished else {}
        for line in leave_out_check(plan, measured, first_estimates(args.out) if plan.finished else None):
            print(line)
    if args.budget is None:
        return 0
    claims, outside = selected_claims(
        [],
        selected,
        specs,
        args.scale,
        lambda spec: full.get(spec.id) or spec_units([spec], args.scale, args.seeds)[spec.id],
        on_tasks,
    )
    cost = claims_cost(plan, claims)
    chosen, left_out = choose_claims(claims, cost, plan.finished, args.budget * 3600)
    runs = [*dict.fromkeys(u.run_id for claim in chosen for u in claim.units if u.run_id not in plan.finished)]
    seconds = [cost[run_id] or 0.0 for run_id in runs]
    print(
        f"budget {args.budget:g} CPU-hours: {len(chosen)} whole claims, {len(runs)} runs to run, "
        f"{_hours(sum(seconds))} CPU-hours, {_duration(wall_time(seconds, plan.jobs))} at --jobs {plan.jobs}"
    )
    for claim in chosen:
        print(f"  {claim.claim_id} ({claim.spec_id})")
    for claim, why in [*left_out, *outside]:
        print(f"  not started: {claim.claim_id} ({claim.spec_id}): {why}")
    if chosen:
        claim_options = " ".join(f"--claim {claim.claim_id}" for claim in chosen)
        seeds_option = f" --seeds {args.seeds}" if args.seeds else ""
        tasks = "".join(f" --task {task}" for task in args.task)
        print(
            f"command: replicate run {args.target} --scale {args.scale}{seeds_option} {claim_options}{tasks} "
            f"--jobs {plan.jobs} --budget {args.budget:g} --out {args.out}"
        )
    return 0


# -- the shipped table -------------------------------------------------------------------------------------


def measure_peak(spec: Spec, variant: str, task: str, scale: str, store_root: str) -> dict[str, Any]:
    """Train seed 0 of ``variant`` on ``task`` (the spec's id) in this process and return its peak resident memory
    (a fresh process per measurement: ru_maxrss where the peak cannot be reset)."""
    wanted = spec.task_for(task, scale, variant)
    unit = next(u for u in plan_runs(spec, scale, 1, record=False) if (u.variant, u.task) == (variant, wanted))
    reset = reset_peak_memory()
    outcome = execute_run(unit, store_root)
    if outcome != "finished":
        raise StoreError(f"{unit.run_id} in {store_root}: {outcome}; measure in a new folder")
    return {
        "method": unit.method,
        "task": unit.task,
        "scale": scale,
        "kind": task_kind(unit.task),
        "peak_mb": round(peak_memory_mb(reset), 1),
        "how": "VmHWM" if reset else "ru_maxrss",
    }


def peak_memory_by_kind(peaks: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """Per task kind, the largest measured peak and the runs it was measured on."""
    by_kind: dict[str, list[dict[str, Any]]] = {}
    for peak in peaks:
        by_kind.setdefault(peak["kind"], []).append(peak)
    return {
        kind: {
            "mb": max(p["peak_mb"] for p in measured),
            "measured": "; ".join(
                f"{_short(p['method'])} on {_short(p['task'])} ({p['scale']}): {p['peak_mb']:g} MB {p['how']}"
                for p in measured
            ),
        }
        for kind, measured in sorted(by_kind.items())
    }


def write_table(stores: Sequence[str], peaks: Sequence[dict[str, Any]], target: str) -> int:
    """The shipped table from measured runs: one row per finished run of the stores (method, task, scale, budget,
    config digest, wall time, host, peak memory where stored), and the peak memory per task kind."""
    measured: dict[str, Measurement] = {}
    for root in stores:
        for measurement in store_measurements(root):
            if measurement.finished:  # a calibration is this machine's, not a measured run to ship
                measured.setdefault(measurement.run_id, measurement)
    table = {
        "about": "Wall time (and, for runs that measured them, cumulative wall and CPU time per evaluated step) of "
        "finished goalbench runs, one core each (torch.set_num_threads(1)), for "
        "'replicate plan' when neither the store nor the committed records measured a run's kind, and the "
        "peak resident memory of one run per task kind. Written by 'python -m goalbench.replication.plan "
        "table'; never edited by hand.",
        "machine": {"host": socket.gethostname(), "cpus": os.cpu_count()},
        "peak_memory_mb": peak_memory_by_kind(peaks),
        "runs": [
            {
                "run_id": m.run_id,
                "method": m.method,
                "task": m.task,
                "scale": m.scale,
                "budget": m.budget,
                "config": m.config,
                "wall_time_s": round(m.wall_time_s, 3),
                "host": m.host,
                "peak_rss_mb": m.peak_rss_mb,
            }
            | (
                {
                    "timings": [
                        [step, round(wall, 3), cpu if cpu is None else round(cpu, 3)] for step, wall, cpu in m.timings
                    ]
                }
                if m.timings
                else {}
            )
            for m in sorted(measured.values(), key=lambda m: (m.scale, m.method, m.task, m.run_id))
        ],
    }
    rows = ",\n  ".join(json.dumps(row, sort_keys=True) for row in table.pop("runs"))
    head = json.dumps(table, indent=1, sort_keys=True)[:-2]  # one run a line keeps the table readable and diffable
    Path(target).write_text(f'{head},\n "runs": [\n  {rows}\n ]\n}}\n')
    print(f"{target}: {len(measured)} runs from {len(stores)} stores, peaks of {len(peaks)} runs")
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m goalbench.replication.plan", description="Measure runs for replicate plan's shipped table."
    )
    sub = parser.add_subparsers(dest="command", required=True)
    peak = sub.add_parser("peak", help=measure_peak.__doc__)
    peak.add_argument("result", help="result id, e.g. fig-3.3")
    peak.add_argument("variant", help="variant key, e.g. rig")
    peak.add_argument("task", help="the result's task id, e.g. goalbench/VisualReacher-v1")
    peak.add_argument("--scale", choices=("smoke", "quick", "paper"), default="smoke")
    peak.add_argument("--store", required=True, help="a new folder for the run")
    peak.add_argument("--to", required=True, metavar="FILE", help="JSON lines file the measurement is appended to")
    table = sub.add_parser("table", help=write_table.__doc__)
    table.add_argument("stores", nargs="+", help="results folders with finished runs (opened read-only)")
    table.add_argument("--peaks", required=True, metavar="FILE", help="JSON lines written by the peak command")
    table.add_argument("--to", required=True, metavar="FILE", help="e.g. results/reference/unit_costs.json")
    args = parser.parse_args(argv)
    if args.command == "peak":
        from .spec import load_specs

        measurement = measure_peak(load_specs()[args.result], args.variant, args.task, args.scale, args.store)
        with open(args.to, "a") as handle:
            handle.write(json.dumps(measurement, sort_keys=True) + "\n")
        print(json.dumps(measurement))
        return 0
    peaks = [json.loads(line) for line in Path(args.peaks).read_text().splitlines() if line.strip()]
    return write_table(args.stores, peaks, args.to)


if __name__ == "__main__":
    sys.exit(main())
