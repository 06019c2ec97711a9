"""The thesis's claims as predicates over stored results, with a verdict and an effect size per claim.

A claim (``[[claims]]`` in a spec) has one or more checks, each an effect whose bootstrap confidence
interval over seeds decides it: ``reproduced`` when the whole interval lies on the claimed side,
``not reproduced`` when it lies entirely on the other side, ``inconclusive`` when it straddles (too few
seeds, or too much spread). A claim is reproduced when all its checks are, not reproduced when any is.

Check kinds (operands name a variant, a metric, a step ``at``: ``"final"``, ``"start"`` or a number, and
optionally a ``task`` (without one, the values of all the spec's tasks are bootstrapped stratified by task)
and a ``spec`` (another result's runs at the same scale, for claims that compare two results):

* ``threshold``: the mean of an operand ``>=`` or ``<=`` a value;
* ``comparison``: operand ``a`` better than operand ``b`` (``better = "higher"|"lower"``) by ``margin``;
  paired per seed when both come from the same variant; a negative margin is a tolerance, "a not worse than
  b by more than |margin|" (the thesis's "tied-lowest", "performs relatively well");
* ``increase``: an operand's value at ``to`` above its value at ``from``, paired per seed.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from goalbench.replication import stats
from goalbench.replication.spec import Spec, load_specs
from goalbench.replication.store import RunRecord, Store

BOOTSTRAP_SEED = 20_240_101  # fixed, so a report is reproducible from the same store
BOOTSTRAP_REPS = 50_000


@dataclass(frozen=True)
class CheckResult:
    description: str
    effect: stats.Interval | None
    verdict: stats.Verdict
    note: str = ""


@dataclass(frozen=True)
class ClaimResult:
    id: str
    text: str
    verdict: stats.Verdict
    checks: tuple[CheckResult, ...] = field(default_factory=tuple)


class ResultTable:
    """Per-seed metric values of one spec at one scale, read from the store."""

    def __init__(self, store: Store, spec: Spec, scale: str) -> None:
        self.store, self.spec, self.scale = store, spec, scale
        self._others: dict[str, ResultTable] = {}
        self.runs: dict[str, list[RunRecord]] = {}
        for run in store.runs(spec.id):
            if run.scale == scale and run.status == "finished":
                self.runs.setdefault(run.variant, []).append(run)

    def of_spec(self, spec_id: str) -> ResultTable:
        """The table of another spec at the same scale (a claim that compares two results, e.g. C-B.2b)."""
        if spec_id == self.spec.id:
            return self
        if spec_id not in self._others:
            specs = load_specs()
            if spec_id not in specs:
                raise ValueError(f"{self.spec.id}: a claim operand names spec {spec_id!r}, which does not exist; "
                                 f"specs: {sorted(specs)}")
            self._others[spec_id] = ResultTable(self.store, specs[spec_id], self.scale)
        return self._others[spec_id]

    def missing_tasks(self, variant: str, task: str | None = None) -> list[str]:
        """The tasks (the spec's ids) an operand needs that have no finished run of ``variant`` yet: a claim over
        all of a result's tasks is not decided on the few that have finished."""
        have = {run.task for run in self.runs.get(variant, [])}
        needed = [task] if task is not None else list(self.spec.tasks)
        return [name for name in needed if self.spec.task_for(name, self.scale, variant) not in have]

    def resolve_step(self, at: Any, run: RunRecord | None = None) -> int:
        """``"final"`` is the run's own budget (tasks of one result may have different budgets), else the scale's."""
        if at == "final":
            return run.budget if run is not None else self.spec.scales[self.scale].budget
        if at == "start":
            return 0
        return int(at)

    def values(self, variant: str, metric: str, at: Any, task: str | None = None) -> np.ndarray:
        """Shape (seeds, tasks): the metric at step ``at`` for each finished run of the variant (of ``task``
        alone when given: the spec's id of it, whatever variant of the task the scale runs). A seed whose value
        is missing or NaN (a probe that had nothing to measure) is left out."""
        return self.seed_values(variant, metric, at, task)[1]

    def seed_values(self, variant: str, metric: str, at: Any, task: str | None = None) -> tuple[list[int], np.ndarray]:
        """(seeds, values of shape (seeds, tasks)) as :meth:`values`, with the seed of each row."""
        # Keyed by the spec's task, so variants that run elsewhere (``runs_on``) line up with the others.
        spec_task = {self.spec.task_for(name, self.scale, variant): name for name in self.spec.tasks}
        wanted = None if task is None else self.spec.task_for(task, self.scale, variant)
        by_task: dict[str, dict[int, float]] = {}
        for run in self.runs.get(variant, []):
            if wanted is not None and run.task != wanted or run.task not in spec_task:
                continue
            step = self.resolve_step(at, run)
            steps, values = self.store.curve(run.run_id, metric)
            hit = np.flatnonzero(steps == step)
            if hit.size and np.isfinite(values[hit[0]]):
                by_task.setdefault(spec_task[run.task], {})[run.seed] = float(values[hit[0]])
        if not by_task:
            return [], np.empty((0, 0))
        seeds = sorted(set.intersection(*(set(v) for v in by_task.values())))
        return seeds, np.array([[by_task[task][seed] for task in sorted(by_task)] for seed in seeds]).reshape(
            len(seeds), len(by_task))


def _decide(effect: stats.Interval) -> stats.Verdict:
    return stats.verdict_from_interval(effect, margin=0.0)


def _shift(interval: stats.Interval, offset: float, sign: float) -> stats.Interval:
    low, high = sorted((sign * (interval.low - offset), sign * (interval.high - offset)))
    return stats.Interval(point=sign * (interval.point - offset), low=low, high=high, confidence=interval.confidence)


def _operand_text(operand: dict[str, Any]) -> str:
    where = f" on {operand['task'].removeprefix('goalbench/')}" if "task" in operand else ""
    where += f" of {operand['spec']}" if "spec" in operand else ""
    return f"{operand['metric']}[{operand['variant']}{where} @ {operand.get('at', 'final')}]"


def _operand_values(table: ResultTable, operand: dict[str, Any]) -> np.ndarray:
    table = table.of_spec(operand.get("spec", table.spec.id))
    return table.values(operand["variant"], operand["metric"], operand.get("at", "final"), operand.get("task"))


def _paired_values(table: ResultTable, a: dict[str, Any], b: dict[str, Any]) -> tuple[np.ndarray, np.ndarray]:
    """The two operands' values on the seeds both have, row for row."""
    table_a, table_b = table.of_spec(a.get("spec", table.spec.id)), table.of_spec(b.get("spec", table.spec.id))
    seeds_a, values_a = table_a.seed_values(a["variant"], a["metric"], a.get("at", "final"), a.get("task"))
    seeds_b, values_b = table_b.seed_values(b["variant"], b["metric"], b.get("at", "final"), b.get("task"))
    common = sorted(set(seeds_a) & set(seeds_b))
    return (values_a[[seeds_a.index(seed) for seed in common]], values_b[[seeds_b.index(seed) for seed in common]])


def _missing(table: ResultTable, operands: list[dict[str, Any]]) -> list[str]:
    missing: list[str] = []
    for operand in operands:
        source = table.of_spec(operand.get("spec", table.spec.id))
        missing += [task for task in source.missing_tasks(operand["variant"], operand.get("task")) if task not in missing]
    return missing


def evaluate_check(table: ResultTable, check: dict[str, Any], rng: np.random.Generator) -> CheckResult:
    kind = check["kind"]
    operands = [check[key] for key in ("a", "b") if key in check] or [check]
    missing = _missing(table, operands)
    if missing and kind in ("threshold", "comparison", "increase"):
        description = " vs ".join(_operand_text({"at": "final", **operand}) for operand in operands)
        return CheckResult(description, None, "inconclusive",
                           f"no finished runs yet on {', '.join(task.removeprefix('goalbench/') for task in missing)}")
    if kind == "threshold":
        operand = check
        description = f"mean {_operand_text(operand)} {check['op']} {check['value']}"
        values = _operand_values(table, operand)
        if values.shape[0] < 2:
            return CheckResult(description, None, "inconclusive", f"{values.shape[0]} finished seed(s); need at least 2")
        interval = stats.stratified_bootstrap_ci(values, "mean", rng=rng, reps=BOOTSTRAP_REPS)
        sign = 1.0 if check["op"] == ">=" else -1.0
        effect = _shift(interval, float(check["value"]), sign)
        return CheckResult(description, effect, _decide(effect), f"mean {interval.point:.4g}")
    if kind == "comparison":
        a, b = check["a"], check["b"]
        sign = 1.0 if check.get("better", "higher") == "higher" else -1.0
        margin = float(check.get("margin", 0.0))
        relation = ">" if sign > 0 else "<"
        if margin < 0:  # a tolerance: a is not worse than b by more than |margin|
            slack = "+" if sign < 0 else "−"
            description = f"mean {_operand_text(a)} {relation} mean {_operand_text(b)} {slack} {-margin:g} (tolerance)"
        else:
            description = f"mean {_operand_text(a)} {relation} mean {_operand_text(b)}" + (f" by {margin:g}" if margin else "")
        paired = (a["variant"], a.get("spec")) == (b["variant"], b.get("spec"))  # the same runs: seed by seed
        values_a, values_b = _paired_values(table, a, b) if paired else (_operand_values(table, a),
                                                                         _operand_values(table, b))
        if min(values_a.shape[0], values_b.shape[0]) < 2 or values_a.shape[1:] != values_b.shape[1:]:
            return CheckResult(description, None, "inconclusive", "fewer than 2 finished seeds on a side")
        if paired:
            interval = stats.stratified_bootstrap_ci(values_a - values_b, "mean", rng=rng, reps=BOOTSTRAP_REPS)
        else:
            interval = stats.difference_ci(values_a, values_b, statistic="mean", rng=rng, reps=BOOTSTRAP_REPS)
        effect = _shift(stats.Interval(sign * interval.point, *sorted((sign * interval.low, sign * interval.high)),
                                       interval.confidence), margin, 1.0)
        improvement = stats.probability_of_improvement(values_a, values_b, rng=rng, higher_is_better=sign > 0)
        note = f"P(a better than b) {improvement.point:.2f} [{improvement.low:.2f}, {improvement.high:.2f}]"
        return CheckResult(description, effect, _decide(effect), note)
    if kind == "increase":
        start, end = check.get("from", "start"), check.get("to", "final")
        description = f"{check['metric']}[{check['variant']}] rises from {start} to {end}"
        operand = {"variant": check["variant"], "metric": check["metric"], **({"task": check["task"]} if "task" in check else {})}
        values_start, values_end = _paired_values(table, {**operand, "at": start}, {**operand, "at": end})
        if values_start.shape[0] < 2 or values_start.shape != values_end.shape:
            return CheckResult(description, None, "inconclusive", "fewer than 2 finished seeds")
        effect = _shift(stats.stratified_bootstrap_ci(values_end - values_start, "mean", rng=rng,
                                                      reps=BOOTSTRAP_REPS), float(check.get("margin", 0.0)), 1.0)
        return CheckResult(description, effect, _decide(effect))
    raise ValueError(f"unknown check kind {kind!r}; valid kinds: threshold, comparison, increase")


def combine(verdicts: list[stats.Verdict]) -> stats.Verdict:
    if verdicts and all(v == "reproduced" for v in verdicts):
        return "reproduced"
    if any(v == "not reproduced" for v in verdicts):
        return "not reproduced"
    return "inconclusive"


def evaluate_claims(store: Store, spec: Spec, scale: str) -> list[ClaimResult]:
    table = ResultTable(store, spec, scale)
    rng = np.random.default_rng(BOOTSTRAP_SEED)
    results = []
    for claim in spec.claims:
        checks = tuple(evaluate_check(table, check, rng) for check in claim["checks"])
        results.append(ClaimResult(id=claim["id"], text=claim["text"],
                                   verdict=combine([c.verdict for c in checks]), checks=checks))
    return results
