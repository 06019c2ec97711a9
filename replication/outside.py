"""Outside methods beside the spec's own: each one compared with each of the spec's variants by the claims' rule.

For every outside method (``--method``), every variant of the spec, every task both ran and every table metric
with a better side (``benchmark.protocol.metric_direction``), the comparison is Welch's one-sided t-test of "the
outside method is better" and of "it is worse" on the final values per seed, lost seeds imputed against each side
(as a claim's check does), with the 95% t-interval of the difference and P(improvement) (the probability that a
run of the outside method beats a run of the variant). Holm's procedure runs over all of one outside method's
comparisons in the result, so "better" or "worse" is at family-wise level ``stats.ALPHA``. These comparisons are
reported, never folded into the thesis's claims, which stay about the thesis's methods.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from ..benchmark.protocol import metric_direction
from . import stats
from .claims import IMPROVEMENT_SEED, ResultTable, two_sample_tests


@dataclass(frozen=True)
class Comparison:
    outside: str  # the outside variant's key
    variant: str  # the spec variant's label
    task: str | None  # the spec's task id (None when the spec has one task)
    metric: str
    better: str  # "lower" or "higher"
    n: tuple[int, int]  # observed seeds: outside, variant
    lost: tuple[int, int]
    effect: stats.Interval | None = None  # outside minus variant, signed so that positive is better for the outside
    improvement: stats.Interval | None = None
    p_better: float = 1.0  # Holm-adjusted over the outside method's comparisons
    p_worse: float = 1.0
    verdict: str = "too few seeds"  # better, worse, no difference shown, too few seeds, not evaluated (smoke scale)


def _compare(
    table: ResultTable, outside: str, variant: str, label: str, task: str | None, metric: str, better: str
) -> Comparison | None:
    operand = {"metric": metric, "at": "final", **({"task": task} if task else {})}
    mine, theirs = table.arm({**operand, "variant": outside}), table.arm({**operand, "variant": variant})
    if not (mine.seeds or mine.lost) or not (theirs.seeds or theirs.lost):
        return None  # one of them has no runs on this task
    n, lost = (len(mine.seeds), len(theirs.seeds)), (len(mine.lost), len(theirs.lost))
    result = Comparison(outside, label, task, metric, better, n, lost)
    if min(n) < stats.MIN_SEEDS:
        return result
    sign = 1.0 if better == "higher" else -1.0
    holds, fails = two_sample_tests(sign * mine.values, lost[0], sign * theirs.values, lost[1], 0.0)
    improvement = stats.probability_of_improvement(
        sign * mine.values, sign * theirs.values, rng=np.random.default_rng(IMPROVEMENT_SEED)
    )
    return replace(
        result,
        effect=holds.effect,
        improvement=improvement,
        p_better=holds.p_holds,
        p_worse=fails.p_fails,
        verdict="no difference shown",
    )


def outside_comparisons(table: ResultTable) -> list[Comparison]:
    """Every comparison of every outside method of ``table`` with every spec variant (module docstring)."""
    metrics = [(metric, metric_direction(metric)) for metric in table.spec.table_metrics]
    tasks: list[str | None] = list(table.spec.tasks) if len(table.spec.tasks) > 1 else [None]
    found = []
    for outside in table.outside:
        family = [
            comparison
            for variant in table.spec.variants
            for task in tasks
            for metric, better in metrics
            if better is not None
            for comparison in [_compare(table, outside, variant.key, variant.label, task, metric, better)]
            if comparison is not None
        ]
        tested = [index for index, comparison in enumerate(family) if comparison.effect is not None]
        if tested:
            better_p = stats.holm_adjust([family[i].p_better for i in tested])
            worse_p = stats.holm_adjust([family[i].p_worse for i in tested])
            for index, p_better, p_worse in zip(tested, better_p, worse_p):
                verdict = (
                    "better"
                    if p_better <= stats.ALPHA
                    else "worse"
                    if p_worse <= stats.ALPHA
                    else "no difference shown"
                )
                family[index] = replace(
                    family[index], p_better=float(p_better), p_worse=float(p_worse), verdict=verdict
                )
        if table.scale == "smoke":  # as the claims: shown for the effects, never judged
            family = [replace(comparison, verdict="not evaluated (smoke scale)") for comparison in family]
        found += family
    return found
