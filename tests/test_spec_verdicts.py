"""Every spec's claims on synthetic stores with known answers.

* **Nothing learns**: every run of every variant sits at its untrained value plus noise: no claim of any spec may
  come out "reproduced".
* **The claimed ordering by a wide margin**: for each claim, a store whose values satisfy every one of its checks
  (and their "it learned" conditions) with room to spare, found by a linear programme over the operands: the
  claim must come out "reproduced". Together the two show each claim can pass and cannot pass on nothing.
* **The thesis's own numbers** (Tables 2.1, B.1 and C.2, and Fig B.1 which plots Table 2.1's runs), seeds drawn to
  have exactly the thesis's mean and standard error: no claim may come out "not reproduced".
"""

from __future__ import annotations

import json
import re
from importlib import resources
from typing import Any

import numpy as np
import pytest
from goalbench.replication.claims import ResultTable, evaluate_claim
from goalbench.replication.claims import check_operands as operands
from goalbench.replication.spec import Spec, expand_learned, load_specs
from goalbench.replication.store import Store
from scipy.optimize import linprog

SPECS = load_specs()
SEEDS = 5


def untrained_level(metric: str) -> float:
    """What a metric reads when nothing learns: no successes or pickups, distances at their start (normalised
    ones at 1), and a middling value for entropies, variances, ratios, slopes and likelihoods."""
    name = metric.rsplit("/", 1)[-1]
    if "success" in name or "pickup" in name:
        return 0.0
    if name.startswith("normalised") or name.endswith("_fraction") or "probability" in name:
        return 1.0 if name.startswith("normalised") else 0.5
    if name == "nll":
        return 6400.0
    return 1.0


def bounds(metric: str) -> tuple[float, float]:
    """The range a metric's synthetic value may take in the wide-margin store."""
    name = metric.rsplit("/", 1)[-1]
    if "success" in name or name.endswith("_fraction") or "probability" in name or name == "pickup_rate":
        return 0.0, 1.0
    if "distance" in name or "entropy" in name or "variance" in name or "pickups" in name or "ratio" in name:
        return 0.0, 20.0
    if name == "nll":
        return 5000.0, 8000.0
    if "return" in name:  # episode returns: Cheetah Velocity's are about −300 untrained over 200 steps
        return -400.0, 400.0
    return -20.0, 20.0


def checks_of(claim: dict[str, Any]) -> list[dict[str, Any]]:
    """The claim's checks and the checks behind their "it learned" conditions."""
    return [c for check in claim["checks"] for c in [check] + ([expand_learned(check)] if "learned" in check else [])]


def step_of(spec: Spec, task: str, at: Any, scale: str) -> int:
    if at == "final":
        return spec.scales[scale].budget_for(task).budget
    return 0 if at == "start" else int(at)


def scale_for(spec: Spec, claims: list[dict[str, Any]]) -> str:
    """Quick, unless a check reads a step the quick scale never evaluates (C-4.6c at 400k steps): then paper."""
    for claim in claims:
        for check in checks_of(claim):
            for operand in operands(check):
                at = operand.get("at", "final")
                source = SPECS[operand.get("spec", spec.id)]
                for task in [operand["task"]] if "task" in operand else source.tasks:
                    budget = source.scales["quick"].budget_for(task)
                    if at not in ("final", "start") and (int(at) > budget.budget or int(at) % budget.eval_every):
                        return "paper"
    return "quick"


class Operands:
    """LP variables: one per (spec, variant, metric, spec task, step) a claim reads."""

    def __init__(self, spec: Spec, scale: str) -> None:
        self.spec, self.scale, self.index, self.bounds = spec, scale, {}, []

    def spec_of(self, operand: dict[str, Any]) -> Spec:
        return SPECS[operand.get("spec", self.spec.id)]

    def terms(self, operand: dict[str, Any]) -> dict[int, float]:
        """The operand's value as a linear combination of variables (a mean over tasks when it names none)."""
        spec = self.spec_of(operand)
        tasks = [operand["task"]] if "task" in operand else list(spec.tasks)
        factor = float(operand.get("times", 1.0)) / len(tasks)
        terms: dict[int, float] = {}
        for task in tasks:
            key = (
                spec.id,
                operand["variant"],
                operand["metric"],
                task,
                step_of(spec, task, operand.get("at", "final"), self.scale),
            )
            if key not in self.index:
                self.index[key] = len(self.index)
                self.bounds.append(bounds(operand["metric"]))
            terms[self.index[key]] = terms.get(self.index[key], 0.0) + factor
        return terms


def constraint(variables: Operands, check: dict[str, Any]) -> tuple[dict[int, float], float]:
    """(coefficients, constant) with sum(coefficients * x) - constant >= gap meaning the check holds."""

    def combo(pairs):
        out: dict[int, float] = {}
        for weight, operand in pairs:
            for index, value in variables.terms(operand).items():
                out[index] = out.get(index, 0.0) + weight * value
        return out

    if check["kind"] == "threshold":
        sign = 1.0 if check["op"] == ">=" else -1.0
        return combo([(sign, check)]), sign * float(check["value"])
    margin = float(check.get("margin", 0.0))
    if check["kind"] == "increase":
        to, start = operands(check)
        return combo([(1.0, to), (-1.0, start)]), margin
    sign = 1.0 if check.get("better", "higher") == "higher" else -1.0
    return combo([(sign, check["a"]), (-sign, check["b"])]), margin


def wide_margin_values(spec: Spec, claim: dict[str, Any], scale: str) -> tuple[dict[tuple, float], float]:
    """Operand values satisfying every check of the claim by the largest common gap (at most 1)."""
    variables = Operands(spec, scale)
    rows = [constraint(variables, check) for check in checks_of(claim)]
    n = len(variables.index)
    # maximise gap: minimise -gap subject to -(a·x) + gap <= -constant
    a_ub = np.zeros((len(rows), n + 1))
    b_ub = np.zeros(len(rows))
    for row, (coefficients, constant) in enumerate(rows):
        for index, value in coefficients.items():
            a_ub[row, index] = -value
        a_ub[row, n] = 1.0
        b_ub[row] = -constant
    cost = np.zeros(n + 1)
    cost[n] = -1.0
    solution = linprog(cost, A_ub=a_ub, b_ub=b_ub, bounds=variables.bounds + [(0.0, 1.0)], method="highs")
    assert solution.status == 0, f"{claim['id']}: no store satisfies its checks ({solution.message})"
    return {key: float(solution.x[i]) for key, i in variables.index.items()}, float(solution.x[n])


def metrics_read(spec: Spec) -> dict[str, set[tuple[str, str]]]:
    """spec id -> the (metric, at) pairs the spec's claims read from it (its own runs and other specs')."""
    read: dict[str, set[tuple[str, str]]] = {}
    for claim in spec.claims:
        for check in checks_of(claim):
            for operand in operands(check):
                read.setdefault(operand.get("spec", spec.id), set()).add(
                    (operand["metric"], operand.get("at", "final"))
                )
    return read


def build_store(root, spec: Spec, value_of, seeds: int = SEEDS, scale: str = "quick") -> Store:
    """Every variant x task x seed of the spec (and of the specs its claims read) at ``scale``, finished, with
    ``value_of(spec_id, variant, metric, task, step, seed)`` at every step a claim reads."""
    store = Store(root)
    for spec_id, reads in metrics_read(spec).items():
        source = SPECS[spec_id]
        for variant in source.variants:
            for task in source.tasks:
                budget = source.scales[scale].budget_for(task).budget
                registered = source.task_for(task, scale, variant.key)
                for seed in range(seeds):
                    run_id = f"{spec_id}-{variant.key}-{task}-{seed}"
                    store.ensure_run(
                        run_id=run_id,
                        spec_id=spec_id,
                        variant=variant.key,
                        method=variant.method,
                        task=registered,
                        seed=seed,
                        scale=scale,
                        config={},
                        budget=budget,
                    )
                    by_step: dict[int, dict[str, float]] = {}
                    for metric, at in reads:
                        step = step_of(source, task, at, scale)
                        by_step.setdefault(step, {})[metric] = value_of(spec_id, variant.key, metric, task, step, seed)
                    for step, scalars in sorted(by_step.items()):
                        store.record(run_id, step, scalars, {}, progress=step, wall_time_s=0.0)
                    store.mark_finished(run_id)
    return store


CLAIMS = [(spec_id, claim["id"]) for spec_id, spec in sorted(SPECS.items()) for claim in spec.claims]


@pytest.mark.parametrize("spec_id", sorted(spec_id for spec_id, spec in SPECS.items() if spec.claims))
def test_no_claim_is_reproduced_when_nothing_learns(tmp_path, spec_id):
    spec = SPECS[spec_id]
    rng = np.random.default_rng(0)

    def untrained(spec_id, variant, metric, task, step, seed):
        level = untrained_level(metric)
        return level + rng.normal(0.0, 0.01 * max(abs(level), 0.1))

    verdicts = {}
    for scale in ("quick", "paper"):
        claims = [claim for claim in spec.claims if scale_for(spec, [claim]) == scale]
        if claims:
            table = ResultTable(build_store(tmp_path / f"null-{scale}", spec, untrained, scale=scale), spec, scale)
            verdicts |= {claim["id"]: evaluate_claim(table, claim).verdict for claim in claims}
    assert "reproduced" not in verdicts.values(), verdicts


@pytest.mark.parametrize(("spec_id", "claim_id"), CLAIMS)
def test_a_claim_holding_by_a_wide_margin_is_reproduced(tmp_path, spec_id, claim_id):
    spec = SPECS[spec_id]
    claim = next(c for c in spec.claims if c["id"] == claim_id)
    scale = scale_for(spec, [claim])
    values, gap = wide_margin_values(spec, claim, scale)
    assert gap > 0.01, f"{claim_id}: its checks leave a gap of only {gap}"
    rng = np.random.default_rng(1)

    def satisfying(spec_id, variant, metric, task, step, seed):
        key = (spec_id, variant, metric, task, step)
        base = values.get(key, untrained_level(metric))
        return base + rng.normal(0.0, gap / 50)

    store = build_store(tmp_path / "wide", spec, satisfying, scale=scale)
    result = evaluate_claim(ResultTable(store, spec, scale), claim)
    assert result.verdict == "reproduced", [(c.description, c.verdict, c.p_holds) for c in result.checks]


def thesis_values(spec: Spec) -> dict[tuple[str, str], tuple[float, float, int]]:
    """(variant, task) -> (mean, standard error, seeds) of the normalised final distance, from the thesis's table."""
    reference = json.loads(resources.files("goalbench.results").joinpath("reference", spec.reference).read_text())
    seeds = int(re.search(r"(\d+) seeds", reference["source"] + reference.get("note", "")).group(1))
    out = {}
    for task, by_variant in reference["values"].items():
        for variant, metrics in by_variant.items():
            # A cell may carry an extraction note after the number ("15 (3.3) [extraction reads ...]").
            mean, error = re.match(r"([\d.]+) \(([\d.]+)\)", metrics["eval/normalised_final_distance"]).groups()
            out[(variant, task)] = (float(mean) / 100, float(error) / 100, seeds)
    return out


def exact_seeds(mean: float, error: float, seeds: int) -> np.ndarray:
    """Seeds whose mean and standard error (ddof 1) are exactly the given ones."""
    z = np.linspace(-1.0, 1.0, seeds)
    return mean + error * np.sqrt(seeds) * (z - z.mean()) / z.std(ddof=1)


@pytest.mark.parametrize("spec_id", ["table-2.1", "table-b.1", "fig-b.1"])
def test_the_thesis_own_table_numbers_are_not_refuted(tmp_path, spec_id):
    spec = SPECS[spec_id]
    numbers = thesis_values(SPECS["table-2.1" if spec_id == "fig-b.1" else spec_id])
    seeds = next(iter(numbers.values()))[2]
    per_seed = {key: exact_seeds(*value) for key, value in numbers.items()}

    def thesis(spec_id, variant, metric, task, step, seed):
        assert metric == "eval/normalised_final_distance"
        return 1.0 if step == 0 else float(per_seed[(variant, task)][seed])  # normalised to 1 at the start

    store = build_store(tmp_path / "thesis", spec, thesis, seeds=seeds)
    table = ResultTable(store, spec, "quick")
    verdicts = {claim["id"]: evaluate_claim(table, claim).verdict for claim in spec.claims}
    print(spec_id, verdicts)
    assert "not reproduced" not in verdicts.values(), verdicts


def test_the_thesis_table_c2_numbers_are_not_refuted(tmp_path):
    """Table C.2 gives no spread: its values are stated to 0.1 nats, so seeds spread by that much around them.
    The variant the thesis does not have (α = −0.05, shown beside it) sits at the MLE's value."""
    spec = SPECS["table-c.2"]
    reference = json.loads(resources.files("goalbench.results").joinpath("reference", spec.reference).read_text())
    means = {variant: float(metrics["eval/nll"]) for variant, metrics in reference["values"].items()}

    def thesis(spec_id, variant, metric, task, step, seed):
        return means.get(variant, means["mle-unbalanced"]) + 0.1 * (seed - (spec.seeds - 1) / 2) / spec.seeds

    store = build_store(tmp_path / "thesis", spec, thesis, seeds=spec.seeds)
    table = ResultTable(store, spec, "quick")
    verdicts = {claim["id"]: evaluate_claim(table, claim).verdict for claim in spec.claims}
    assert verdicts == {"C-TC.2": "reproduced"}, verdicts


@pytest.mark.parametrize("spec_id", sorted(SPECS))
def test_every_ns_choice_in_a_methods_code_reaches_the_report(spec_id):
    import inspect

    from goalbench.benchmark.registry import load_method
    from goalbench.replication.report import method_choices

    rows = method_choices(SPECS[spec_id])
    for method in {variant.method for variant in SPECS[spec_id].variants}:
        module = inspect.getmodule(load_method(method))
        if "[NS]" in inspect.getsource(module):
            assert any(
                method in row[0].split(", ") and row[1] == module.__name__.removeprefix("goalbench.") for row in rows
            ), method


def test_the_cli_prints_the_verdicts_a_store_must_give_and_its_lost_seeds(tmp_path, capsys):
    from goalbench.replication import cli

    spec = SPECS["fig-2.1"]
    claim = next(c for c in spec.claims if c["id"] == "C-2.1a")
    values, gap = wide_margin_values(spec, claim, "quick")
    solved = tmp_path / "solved"
    build_store(solved, spec, lambda *key: values.get(key[:5], untrained_level(key[2])) + 0.001 * key[5]).close()
    assert cli.main(["report", str(solved), "--no-reference-runs"]) == 0
    printed = capsys.readouterr().out
    assert "quick C-2.1a ✅ reproduced 5" in printed and "lost" not in printed

    untrained = tmp_path / "untrained"
    store = build_store(untrained, spec, lambda *key: untrained_level(key[2]) + 0.001 * key[5])
    run = next(r for r in store.runs("fig-2.1") if r.seed == 4)
    store.mark_failed(run.run_id, "FloatingPointError: non-finite training diagnostics")
    store.close()
    assert cli.main(["report", str(untrained), "--no-reference-runs"]) == 0
    printed = capsys.readouterr().out
    assert "quick C-2.1a ❌ not reproduced 4 (1 lost over the checks)" in printed
    assert "lost and pending seeds" in printed and "fig-2.1 quick odac Box2DGrid-v1 seed 4 diverged" in printed
    report = (untrained / "report" / "fig-2.1-quick.md").read_text()
    assert "| tabular ODAC | Box2DGrid-v1 | 5 | 4 | 0 | 1 | 0 |" in report


def test_curves_draw_the_band_the_thesis_draws():
    from goalbench.replication.report import _band

    rig_curves = [
        figure
        for spec_id in ("fig-3.3", "fig-c.1", "fig-c.4")
        for figure in SPECS[spec_id].figures
        if figure["kind"] == "curve"
    ]
    assert rig_curves and all(figure["band"] == "ci95" for figure in rig_curves)  # RIG: 95% CI of the mean
    assert all(figure.get("band", "std") == "std" for figure in SPECS["fig-2.4"].figures if figure["kind"] == "curve")
    values = np.array([1.0, 2.0, 3.0, 4.0])
    low, high = _band(values, "std")
    assert (low, high) == pytest.approx((2.5 - values.std(ddof=1), 2.5 + values.std(ddof=1)))
    low, high = _band(values, "ci95")
    half = 3.1824463 * values.std(ddof=1) / 2  # t_{0.975, 3} times the standard error
    assert (low, high) == pytest.approx((2.5 - half, 2.5 + half))
