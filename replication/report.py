"""Markdown and self-contained HTML reports, with SVG charts (altair + vl-convert; no matplotlib).

For each spec in a store and each scale it was run at: a summary table of its claims (the thesis's sentence, the
verdict, the deciding check's effect with its t-interval, seeds per arm) with every check folded under it, the
outside methods' comparisons with the spec's variants (``replication/outside.py``), tables of final metrics beside
the thesis's reference numbers, the spec's figures (curves with their band over seeds and the thesis's final values,
heat maps and image panels of stored arrays), the deviations from the thesis and the choices made where it is
silent, and a provenance table tracing every number to its stored run. Outside methods (``--method``) appear in
every table and figure beside the spec's variants, marked "(outside)". The store is only read.
"""

from __future__ import annotations

import ast
import base64
import contextlib
import html
import inspect
import io
import json
import re
import tempfile
from collections.abc import Iterator
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import altair as alt
import numpy as np
import vl_convert
from PIL import Image

from ..benchmark.interfaces import MethodVariant
from ..benchmark.registry import MethodNotFound, load_method
from . import stats
from .claims import CheckResult, ClaimResult, ResultTable, declared_behaviour_version, evaluate_claims
from .imports import import_records
from .outside import Comparison, outside_comparisons
from .spec import Spec, load_planned, load_specs
from .store import Store, StoreError

STRIP_SCALE = 2  # strips' cells are drawn at twice the images' size
VERDICT_WORDS = {
    "reproduced": "reproduced",
    "not reproduced": "not reproduced",
    "inconclusive": "inconclusive",
    "too few seeds": "inconclusive (too few seeds)",
    "not evaluated": "not evaluated (smoke scale)",
}
VERDICT_MARK = {
    "reproduced": "✅ reproduced",
    "not reproduced": "❌ not reproduced",
    "inconclusive": "❔ inconclusive",
    "too few seeds": "❔ inconclusive (too few seeds)",
    "not evaluated": "⏸ not evaluated (smoke scale)",
}

METHODS_NOTE = (
    f"How verdicts are decided. Each check is a one-sided t-test at level {stats.ALPHA} (the side of a 95% "
    "two-sided t-interval): Welch's test between independent variants, the one-sample test on per-seed differences "
    "when both operands are the same runs, the one-sample test against the bound for thresholds; a seed's values "
    "over several tasks are averaged first. Below "
    f"{stats.MIN_SEEDS} observed seeds in an arm a check is inconclusive (too few seeds). A claim whose checks must "
    "all hold is reproduced when each holds at that level (an intersection-union test) and not reproduced when "
    "Holm's procedure over the checks' opposite tests rejects one; a claim that one check settles (combine = any) "
    "is reproduced when Holm's procedure over its checks rejects one. Simulated with no true effect, this rule "
    "said reproduced at most at its nominal rate at 2 to 9 seeds per arm (tests/test_decision_rule.py); the "
    "percentile bootstrap it replaces said so up to 18% of the time at 2 seeds. With 3 seeds an exact permutation "
    "test has only 20 distinct splits (smallest one-sided p-value 0.05), so it could never decide at this level. "
    "Every tolerance (a tie within a margin) also needs its method to have learned, so a tie at failure passes "
    "nothing. Lost seeds (failed, diverged, or no finite value) are counted, and the test that a claim holds "
    "imputes them at the least favourable observed value. Smoke-scale runs are never judged."
)


@dataclass
class Section:
    """A report section rendered both as Markdown and as HTML."""

    markdown: str
    html: str


def reference_numbers(spec: Spec) -> dict[str, Any]:
    if spec.reference is None:
        return {}
    path = resources.files("goalbench.results").joinpath("reference", spec.reference)
    return json.loads(path.read_text())


def _svg(chart: alt.TopLevelMixin) -> str:
    return vl_convert.vegalite_to_svg(chart.to_json())


def _table(header: list[str], rows: list[list[str]]) -> Section:
    markdown = "| " + " | ".join(header) + " |\n|" + "---|" * len(header) + "\n"
    markdown += "".join("| " + " | ".join(row) + " |\n" for row in rows)
    body = "".join("<tr>" + "".join(f"<td>{html.escape(c)}</td>" for c in row) + "</tr>" for row in rows)
    head = "".join(f"<th>{html.escape(h)}</th>" for h in header)
    return Section(markdown, f"<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>")


def _format_interval(interval: stats.Interval | None) -> str:
    if interval is None:
        return "n/a"
    return f"{interval.point:+.3g} [{interval.low:+.3g}, {interval.high:+.3g}]"


def _check_detail(check: CheckResult) -> str:
    arms = " / ".join(str(n) for n in check.n)
    detail = f"{check.description}: effect {_format_interval(check.effect)} (95% t-interval)"
    if check.n:
        detail += f", n {arms}"
    if any(check.lost):
        detail += f", lost {' / '.join(str(n) for n in check.lost)}"
    if check.effect is not None:
        joint = " with its learned condition" if check.learned is not None else ""
        detail += f", p(holds{joint}) {check.p_holds:.3g}, p(fails{joint}) {check.p_fails:.3g}"
    detail += f" → {VERDICT_MARK[check.verdict]}"
    return detail + (f"; {check.note}" if check.note else "")


WAITING = "no finished runs yet on "


def _deciding_check(claim: ClaimResult) -> CheckResult | None:
    """The check a claim's verdict hinges on: the weakest of an "all" claim (largest p(holds)), the strongest of an
    "any" claim; None when no check has data yet."""
    tested = [check for check in claim.checks if check.effect is not None]
    if not tested:
        return None
    pick = max if claim.combine == "all" else min
    return pick(tested, key=lambda check: check.p_holds)


def verdict_badge(verdict: str) -> str:
    """The verdict as HTML: its words in a coloured box (the emoji alone needs an emoji font)."""
    return f"<span class='verdict {verdict.replace(' ', '-')}'>{html.escape(VERDICT_WORDS[verdict])}</span>"


def _effect_text(claim: ClaimResult) -> str:
    deciding = _deciding_check(claim)
    if deciding is None:
        return "no data yet"
    if len(claim.checks) <= 1:
        return _format_interval(deciding.effect)
    which = f"weakest of {len(claim.checks)} checks" if claim.combine == "all" else f"strongest of {len(claim.checks)}"
    return f"{_format_interval(deciding.effect)} ({which})"


def _prefixed(label: str, name: str) -> str:
    return f"{label}: {name}" if label else name


def summary_table(sets: list[tuple[str, list[ClaimResult]]]) -> Section:
    """One row per claim: its id and the thesis's sentence, then for each set of runs (labelled when there are
    several, e.g. goalbench's reference runs and yours) the verdict, the deciding check's effect and the seeds per
    arm. The sets hold the same claims in the same order (the spec's)."""
    header = ["claim", "the thesis says"]
    for label, _ in sets:
        header += [
            _prefixed(label, "verdict"),
            _prefixed(label, "effect [95% t-interval] of the deciding check"),
            _prefixed(label, "seeds per arm (lost)"),
        ]
    rows, cells_html = [], []
    for index, claim in enumerate(sets[0][1]):
        row, verdicts = [claim.id, claim.text], {}
        for _, claims in sets:
            verdicts[len(row)] = claims[index].verdict
            row += [VERDICT_MARK[claims[index].verdict], _effect_text(claims[index]), seeds_per_arm(claims[index])]
        rows.append(row)
        cells_html.append(
            "<tr>"
            + "".join(
                f"<td>{verdict_badge(verdicts[column])}</td>" if column in verdicts else f"<td>{html.escape(cell)}</td>"
                for column, cell in enumerate(row)
            )
            + "</tr>"
        )
    markdown = _table(header, rows).markdown
    head = "".join(f"<th>{html.escape(h)}</th>" for h in header)
    return Section(markdown, f"<table><thead><tr>{head}</tr></thead><tbody>{''.join(cells_html)}</tbody></table>")


def _check_lines(claim: ClaimResult) -> list[list[str]]:
    """Each check's detail (with its learned condition under it); checks still waiting for runs share one line."""
    lines, waiting = [], 0
    tasks: list[str] = []
    for check in claim.checks:
        if check.effect is None and check.note.startswith(WAITING):
            waiting += 1
            tasks += [task for task in check.note.removeprefix(WAITING).split(", ") if task not in tasks]
            continue
        lines.append(
            [_check_detail(check)]
            + (["it learned: " + _check_detail(check.learned)] if check.learned is not None else [])
        )
    if waiting:
        lines.append([f"{waiting} more check{'s' * (waiting > 1)} wait for finished runs on {', '.join(tasks)}"])
    return lines


def claims_section(results: list[ClaimResult]) -> Section:
    """Per claim, its checks' predicates, effects and p-values, folded under the claim (HTML ``<details>``)."""
    lines_md, blocks_html = [], []
    for claim in results:
        mode = " (any one check settles it)" if claim.combine == "any" else ""
        title = (
            f"{claim.id} {VERDICT_MARK[claim.verdict]}{mode}: {len(claim.checks)} check{'s' * (len(claim.checks) > 1)}"
        )
        lines = _check_lines(claim)
        lines_md.append(f"<details><summary>{html.escape(title)}</summary>\n")
        for detail in lines:
            lines_md.append(f"- {detail[0]}")
            lines_md += [f"  - {more}" for more in detail[1:]]
        lines_md.append("\n</details>\n")
        items = "".join(
            f"<li>{html.escape(detail[0])}"
            + "".join(f"<ul><li>{html.escape(more)}</li></ul>" for more in detail[1:])
            + "</li>"
            for detail in lines
        )
        blocks_html.append(
            f"<details><summary><b>{html.escape(claim.id)}</b> {verdict_badge(claim.verdict)}"
            f"{html.escape(mode)}: {html.escape(claim.text)}</summary><ul>{items}</ul></details>"
        )
    return Section("\n".join(lines_md) + "\n", "".join(blocks_html))


def comparisons_section(comparisons: list[Comparison]) -> Section:
    """The outside methods against each of the spec's variants (replication/outside.py): on the first table metric
    that has a better side, one row per outside method and task, one column per variant; every metric's
    comparison, with its seeds and p-values, folded under it."""
    if not comparisons:
        return Section(
            "No comparisons: the outside methods share no task with a finished spec variant yet.\n",
            "<p>No comparisons: the outside methods share no task with a finished spec variant yet.</p>",
        )
    headline = comparisons[0].metric
    variants = list(dict.fromkeys(c.variant for c in comparisons))
    cells: dict[tuple[str, str], dict[str, str]] = {}
    for c in comparisons:
        if c.metric == headline:
            effect = "n/a" if c.effect is None else f"{c.effect.point:+.3g} [{c.effect.low:+.3g}, {c.effect.high:+.3g}]"
            cells.setdefault((c.outside, (c.task or "").removeprefix("goalbench/")), {})[c.variant] = (
                f"{effect}: {c.verdict}"
            )
    summary = _table(
        ["outside method", "task", *[f"vs {variant}" for variant in variants]],
        [[outside, task, *[row.get(variant, "—") for variant in variants]] for (outside, task), row in cells.items()],
    )
    caption = (
        f"{headline} ({comparisons[0].better} is better) at the end of training: outside minus variant, signed "
        "so that positive favours the outside method, with its 95% t-interval and the result of the test."
    )
    full = _comparison_rows(comparisons)
    title = f"All {len(comparisons)} comparisons (every table metric with a better side)"
    return Section(
        f"{caption}\n\n{summary.markdown}\n<details><summary>{title}</summary>\n\n{full.markdown}\n</details>\n",
        f"<p>{html.escape(caption)}</p>{summary.html}<details><summary>{html.escape(title)}</summary>"
        f"{full.html}</details>",
    )


def _comparison_rows(comparisons: list[Comparison]) -> Section:
    header = [
        "outside method",
        "task",
        "metric (better)",
        "vs variant",
        "n (lost)",
        "effect [95% t-interval]",
        "P(improvement) [95% CI]",
        "p better / worse (Holm)",
        "result",
    ]
    rows = []
    for c in comparisons:
        rows.append(
            [
                c.outside,
                (c.task or "").removeprefix("goalbench/"),
                f"{c.metric} ({c.better})",
                c.variant,
                f"{c.n[0]} / {c.n[1]}" + (f" ({c.lost[0]} / {c.lost[1]})" if any(c.lost) else ""),
                _format_interval(c.effect),
                "n/a"
                if c.improvement is None
                else f"{c.improvement.point:.2f} [{c.improvement.low:.2f}, {c.improvement.high:.2f}]",
                "n/a" if c.effect is None else f"{c.p_better:.3g} / {c.p_worse:.3g}",
                c.verdict,
            ]
        )
    return _table(header, rows)


def seeds_table(table: ResultTable) -> Section:
    """Per variant and task: the runs planned, finished, failed, diverged and not finished yet, and the stale runs
    (an older behaviour version of the method: left out of the verdicts), where there are any."""
    header = ["variant", "task", "planned", "finished", "failed", "diverged", "pending"]
    with_stale = any(table.stale.values())
    rows = []
    for key, label in table.columns():
        by_task: dict[str, list[Any]] = {}
        for run in table.all_runs.get(key, []):
            by_task.setdefault(run.task, []).append(run)
        stale: dict[str, int] = {}
        for run in table.stale.get(key, []):
            stale[run.task] = stale.get(run.task, 0) + 1
            by_task.setdefault(run.task, [])
        for task, runs in sorted(by_task.items()):
            failed = [run for run in runs if run.status == "failed"]
            diverged = sum(1 for run in failed if (run.error or "").startswith("FloatingPointError"))
            finished = sum(1 for run in runs if run.status == "finished")
            rows.append(
                [
                    label,
                    task.removeprefix("goalbench/"),
                    str(len(runs)),
                    str(finished),
                    str(len(failed) - diverged),
                    str(diverged),
                    str(len(runs) - finished - len(failed)),
                    *([str(stale.get(task, 0))] if with_stale else []),
                ]
            )
    return _table(header + ["stale"] * with_stale, rows)


def stale_note(table: ResultTable) -> str | None:
    """What the stale runs of a result are, in a sentence; None when it has none."""
    runs = [run for variant_runs in table.stale.values() for run in variant_runs]
    if not runs:
        return None
    versions = sorted({(run.method, run.behaviour_version) for run in runs})
    made = "; ".join(
        f"{method.rpartition(':')[2]} version {version} (it declares {declared_behaviour_version(method)} now)"
        for method, version in versions
    )
    return (
        f"{len(runs)} stale run{'s' * (len(runs) != 1)}, made under an older behaviour version of the method "
        f"({made}): left out of every verdict, curve and table below; rerun them with this goalbench."
    )


def lost_rows(table: ResultTable) -> list[list[str]]:
    """One row per variant and task that lost or is still waiting for seeds: which seeds, and why."""
    rows = []
    for key, _ in table.columns():
        by_task: dict[str, list[Any]] = {}
        for run in table.all_runs.get(key, []):
            if run.status != "finished":
                by_task.setdefault(run.task, []).append(run)
        for task, runs in sorted(by_task.items()):
            what = ", ".join(
                f"seed {run.seed} " + ("diverged" if (run.error or "").startswith("FloatingPointError") else run.status)
                for run in sorted(runs, key=lambda r: r.seed)
            )
            rows.append([table.spec.id, table.scale, key, task.removeprefix("goalbench/"), what])
    return rows


def _runs_of(table: ResultTable, variant: str, task: str | None) -> list[Any]:
    """The variant's finished runs, of one task (the spec's id of it) when given."""
    runs = table.runs.get(variant, [])
    if task is None:
        return runs
    wanted = table.spec.task_for(task, table.scale, variant)
    return [run for run in runs if run.task == wanted]


def _band(values: np.ndarray, band: str) -> tuple[float, float]:
    """The curve's band at one step: mean ± one std (ddof 1) or the 95% t-interval of the mean."""
    if values.size < 2:
        return float(values.mean()), float(values.mean())
    if band == "ci95":
        interval = stats.mean_interval(values)
        return interval.low, interval.high
    spread = float(values.std(ddof=1))
    return float(values.mean()) - spread, float(values.mean()) + spread


BAND_TEXT = {
    "std": "mean ± one standard deviation (ddof 1) over seeds",
    "ci95": "mean and its 95% t-interval over seeds",
}


def _curve_rows(table: ResultTable, metric: str, task: str | None = None, band: str = "std") -> list[dict[str, Any]]:
    rows = []
    for key, label in table.columns():
        runs = _runs_of(table, key, task)
        curves = [table.store.curve(run.run_id, metric) for run in runs]
        curves = [c for c in curves if c[0].size]
        if not curves:
            continue
        steps = sorted(set.intersection(*(set(c[0].tolist()) for c in curves)))
        for step in steps:
            values = np.array([c[1][np.flatnonzero(c[0] == step)[0]] for c in curves])
            low, high = _band(values, band)
            rows.append(
                {
                    "variant": label,
                    "step": step,
                    "mean": float(values.mean()),
                    "low": low,
                    "high": high,
                    "source": "outside" if key in table.outside else "spec",
                }
            )
    return rows


def _leading_number(text: Any) -> float | None:
    """The thesis's verbatim cell as a number: "1.7 (1.2)" -> 1.7, ".14" -> 0.14; None when it states none."""
    found = re.match(r"\s*([-+−]?(?:\d+\.?\d*|\.\d+))", str(text))
    return None if found is None else float(found.group(1).replace("−", "-"))


def _thesis_points(
    table: ResultTable, figure: dict[str, Any], reference: dict[str, Any], rows: list[dict[str, Any]]
) -> list[dict[str, Any]]:
    """The thesis's final values of the curve's metric, one point per variant at that variant's last step, in the
    stored units (the reference is in the table's units: Table 2.1's ×100)."""
    multi_task = len(table.spec.tasks) > 1
    task = figure.get("task") or (None if multi_task else table.spec.tasks[0])
    if multi_task and task is None:
        return []
    assert task is not None  # a single-task table's task is its only one
    scale = table.spec.table_scale.get(figure["metric"], 1.0)
    points = []
    for variant in table.spec.variants:
        steps = [row["step"] for row in rows if row["variant"] == variant.label]
        value = _leading_number(_thesis_value(reference, task, variant.key, figure["metric"], multi_task))
        if steps and value is not None:
            points.append({"variant": variant.label, "step": max(steps), "thesis": value / scale})
    return points


def curve_figure(
    table: ResultTable,
    figure: dict[str, Any],
    reference: dict[str, Any] | None = None,
    reference_runs: ResultTable | None = None,
) -> str | None:
    """Mean curves with their band over seeds, one colour per variant (outside methods dashed, goalbench's reference
    runs dotted, labelled "(reference runs)"), the thesis's final values as diamonds where it states numbers, and
    the spec's reference lines."""
    rows = _curve_rows(table, figure["metric"], figure.get("task"), figure.get("band", "std"))
    if reference_runs is not None:
        rows += [
            {**row, "variant": f"{row['variant']} (reference runs)", "source": "reference"}
            for row in _curve_rows(reference_runs, figure["metric"], figure.get("task"), figure.get("band", "std"))
        ]
    if not rows:
        return None
    integer_steps = table.spec.budget_unit == "iterations"
    x = alt.X(
        "step:Q",
        title=figure.get("x_label", table.spec.budget_unit),
        axis=alt.Axis(format="d", tickMinStep=1) if integer_steps else alt.Axis(format="~s"),
    )
    labels = list(dict.fromkeys(row["variant"] for row in rows))
    # One colour legend for every layer, its swatches drawn as opaque lines (not in the band's pale fill).
    color = alt.Color(
        "variant:N",
        title="variant",
        scale=alt.Scale(domain=labels),
        legend=alt.Legend(symbolType="stroke", symbolOpacity=1, symbolStrokeWidth=3, labelLimit=320),
    )
    y_scale = alt.Scale(type=figure.get("y_scale", "linear"))
    if figure.get("y_scale") == "log":  # a std band can dip below zero; clip it to the smallest mean shown
        floor = min(row["mean"] for row in rows if row["mean"] > 0)
        rows = [{**row, "low": max(row["low"], floor)} for row in rows]
    data = alt.Data(values=rows)
    band = (
        alt.Chart(data).mark_area(opacity=0.15).encode(x=x, y=alt.Y("low:Q", scale=y_scale), y2="high:Q", color=color)
    )
    line = (
        alt.Chart(data)
        .mark_line(point=True, strokeWidth=2)
        .encode(
            x=x,
            y=alt.Y("mean:Q", title=figure.get("y_label", figure["metric"]), scale=y_scale),
            color=color,
            strokeDash=alt.StrokeDash(
                "source:N",
                title="method",
                scale=alt.Scale(domain=["spec", "outside", "reference"], range=[[1, 0], [6, 3], [2, 2]]),
                legend=None,
            ),
        )
    )  # the labels already say "(outside)" or "(reference runs)"
    layers = [band, line]
    points = _thesis_points(table, figure, reference or {}, rows)
    if points:
        layers.append(
            alt.Chart(alt.Data(values=points))
            .mark_point(shape="diamond", size=140, filled=True, opacity=0.9)
            .encode(x="step:Q", y=alt.Y("thesis:Q", scale=y_scale), color=color, tooltip=["variant:N", "thesis:Q"])
        )
    for reference_line in figure.get("reference_lines", []):
        rule_data = alt.Data(values=[{"y": reference_line["value"], "label": reference_line["label"]}])
        layers.append(alt.Chart(rule_data).mark_rule(strokeDash=[4, 4], color="gray").encode(y="y:Q"))
        layers.append(
            alt.Chart(rule_data)
            .mark_text(align="left", dx=4, dy=-6, color="gray")
            .encode(y="y:Q", text="label:N", x=alt.value(0))
        )
    title = figure["title"] + (" (◆ the thesis's final value)" if points else "")
    chart = alt.layer(*layers).properties(title=title, width=640, height=360)
    return _svg(chart)


def _heatmap(array: np.ndarray, title: str, markers: list[tuple[str, np.ndarray]]) -> alt.LayerChart:
    """Cells indexed [row, column] with row 0 at the bottom; NaN (walls) left blank; markers as text."""
    rows = [
        {"column": c, "row": r, "value": None if not np.isfinite(array[r, c]) else float(array[r, c])}
        for r in range(array.shape[0])
        for c in range(array.shape[1])
    ]
    x = alt.X("column:O", title=None)
    y = alt.Y("row:O", sort="descending", title=None)
    cells = (
        alt.Chart(alt.Data(values=rows))
        .mark_rect()
        .encode(
            x=x,
            y=y,
            color=alt.Color("value:Q", scale=alt.Scale(scheme="viridis"), legend=alt.Legend(title=None)),
            tooltip=["row:O", "column:O", "value:Q"],
        )
    )
    layers = [cells]
    if markers:
        marks = [{"column": int(cell[0]), "row": int(cell[1]), "text": text} for text, cell in markers]
        layers.append(
            alt.Chart(alt.Data(values=marks)).mark_text(fontSize=16, color="white").encode(x=x, y=y, text="text:N")
        )
    # altair types layer() as LayerChart | FacetChart: a FacetChart only when given facet arguments, none here
    return alt.layer(*layers).properties(title=title, width=240, height=240)  # pyright: ignore[reportReturnType]


def _panels(table: ResultTable, figure: dict[str, Any]) -> list[dict[str, Any]]:
    """The figure's panels, then the same panels for each outside method: one per distinct (task, artifact, step,
    seed) of the spec's panels, labelled with the method and what sets the panel apart (the step is in its title)."""
    panels = list(figure["panels"])
    for outside in table.outside:
        seen = set()
        for panel in figure["panels"]:
            where = tuple(panel.get(key) for key in ("task", "artifact", "at", "seed"))
            if where not in seen:
                seen.add(where)
                varying = [
                    key
                    for key in ("task", "artifact", "seed")
                    if len({other.get(key) for other in figure["panels"]}) > 1
                ]
                apart = "".join(f", {key} {str(panel.get(key)).removeprefix('goalbench/')}" for key in varying)
                panels.append({**panel, "variant": outside, "label": f"{outside} (outside){apart}"})
    return panels


def _panel_artifact(table: ResultTable, panel: dict[str, Any]) -> tuple[Any, int, np.ndarray] | None:
    """(run, step, array) of a figure panel: its variant's run of ``seed`` (on ``task``), the artifact at ``at``."""
    runs = [run for run in _runs_of(table, panel["variant"], panel.get("task")) if run.seed == panel.get("seed", 0)]
    if not runs:
        return None
    found = table.store.artifact(
        runs[0].run_id, panel["artifact"], table.resolve_step(panel.get("at", "final"), runs[0])
    )
    return None if found is None else (runs[0], *found)


def heatmap_figure(table: ResultTable, figure: dict[str, Any]) -> tuple[str | None, list[str]]:
    charts, sources = [], []
    for panel in _panels(table, figure):
        found = _panel_artifact(table, panel)
        if found is None:
            continue
        run, step, array = found
        markers = []
        for text, name in panel.get("markers", {}).items():
            marker = table.store.artifact(run.run_id, name, step)
            if marker is not None:
                markers.append((text, marker[1]))
        charts.append(_heatmap(np.asarray(array, dtype=float), f"{panel['label']} (step {step})", markers))
        sources.append(f"{panel['label']}: run {run.run_id}, artifact {panel['artifact']} at step {step}")
    if not charts:
        return None, []
    combined = alt.hconcat(*charts).resolve_scale(color="independent").properties(title=figure["title"])
    return _svg(combined), sources


def _strip_image(strips: np.ndarray, reconstructions: np.ndarray | None) -> Image.Image:
    """One row per episode: the goal image, its reconstruction (when the method has one; resized to the goal's
    size, gray shown as gray), then the rollout's frames, each cell enlarged ``STRIP_SCALE`` times."""
    episodes, cells, height, width, _ = strips.shape
    columns = cells + (reconstructions is not None)
    gap = 4
    sheet = Image.new("RGB", (columns * (width * STRIP_SCALE + gap), episodes * (height * STRIP_SCALE + gap)), "white")
    for row in range(episodes):
        images = [Image.fromarray(strips[row, 0])]
        if reconstructions is not None:
            images.append(Image.fromarray(np.squeeze(reconstructions[row])).convert("RGB").resize((width, height)))
        images += [Image.fromarray(frame) for frame in strips[row, 1:]]
        for column, image in enumerate(images):
            cell = image.resize((width * STRIP_SCALE, height * STRIP_SCALE), Image.Resampling.NEAREST)
            sheet.paste(cell, (column * (width * STRIP_SCALE + gap), row * (height * STRIP_SCALE + gap)))
    return sheet


def strips_figure(table: ResultTable, figure: dict[str, Any]) -> tuple[list[tuple[str, bytes]], list[str]]:
    """PNG sheets of a run's evaluation episodes (Fig 3.2): per panel, its variant's seed-``seed`` run on its task,
    the stored ``rollout_strips`` and ``goal_reconstructions`` of the evaluation at ``at`` (default: the last)."""
    sheets, sources = [], []
    for panel in _panels(table, figure):
        found = _panel_artifact(table, {**panel, "artifact": "rollout_strips"})
        if found is None:
            continue
        run, step, strips = found
        reconstructions = table.store.artifact(run.run_id, "goal_reconstructions", step)
        sheet = _strip_image(
            np.asarray(strips, dtype=np.uint8),
            None if reconstructions is None else np.asarray(reconstructions[1], dtype=np.uint8),
        )
        buffer = io.BytesIO()
        sheet.save(buffer, format="PNG")
        sheets.append((f"{panel['label']} (step {step})", buffer.getvalue()))
        columns = "goal image, its reconstruction, " if reconstructions is not None else "goal image, "
        sources.append(
            f"{panel['label']}: run {run.run_id}, evaluation at step {step}; each row one test episode: "
            f"{columns}then {strips.shape[1] - 1} frames from the first to the last step"
        )
    return sheets, sources


def _image_grid(images: np.ndarray, columns: int = 8) -> Image.Image:
    """Images (n, H, W, 3) in rows of ``columns``, each enlarged ``STRIP_SCALE`` times."""
    count, height, width, _ = images.shape
    gap, rows = 4, -(-count // columns)
    cell_width, cell_height = width * STRIP_SCALE + gap, height * STRIP_SCALE + gap
    sheet = Image.new("RGB", (min(count, columns) * cell_width, rows * cell_height), "white")
    for index, image in enumerate(images):
        cell = Image.fromarray(image).resize((width * STRIP_SCALE, height * STRIP_SCALE), Image.Resampling.NEAREST)
        sheet.paste(cell, ((index % columns) * cell_width, (index // columns) * cell_height))
    return sheet


def goal_grid_figure(table: ResultTable, figure: dict[str, Any]) -> tuple[list[tuple[str, bytes]], list[str]]:
    """PNG grids of the goals a method proposed (Figs 3.9, C.8): per panel, its variant's seed-``seed`` run on its
    task, the ``proposed_goal_images`` stored with the evaluation at ``at`` (default: the last)."""
    sheets, sources = [], []
    for panel in _panels(table, figure):
        found = _panel_artifact(table, {**panel, "artifact": "proposed_goal_images"})
        if found is None:
            continue
        run, step, images = found
        buffer = io.BytesIO()
        _image_grid(np.asarray(images, dtype=np.uint8)).save(buffer, format="PNG")
        sheets.append((f"{panel['label']} (step {step})", buffer.getvalue()))
        sources.append(
            f"{panel['label']}: run {run.run_id}, {len(images)} exploration goals proposed at step {step} "
            "(decoded goal latents)"
        )
    return sheets, sources


IMAGE_FIGURES = {"strips": strips_figure, "goal_grid": goal_grid_figure}


def _ns_blocks(docstring: str) -> list[str]:
    """The paragraphs and bullets of a docstring that mark a choice where the thesis is silent ([NS])."""
    blocks, current = [], []
    for line in docstring.splitlines() + [""]:
        if not line.strip() or line.lstrip().startswith("* "):
            if current:
                blocks.append(" ".join(current))
            current = [line.strip().removeprefix("* ")] if line.strip() else []
        else:
            current.append(line.strip())
    return [block for block in blocks if "[NS]" in block]


def _ns_comments(source: str) -> list[str]:
    """Comments that mark a [NS] choice, each with the code line it annotates (its own line or the next)."""
    lines = source.splitlines()
    found = []
    for index, line in enumerate(lines):
        code, hash_, comment = line.partition("#")
        if not hash_ or "[NS]" not in comment:
            continue
        target = code.strip() or next(
            (line.strip() for line in lines[index + 1 :] if line.strip() and not line.strip().startswith("#")), ""
        )
        found.append(f"{comment.strip()} (`{target}`)" if target else comment.strip())
    return found


def method_choices(spec: Spec) -> list[list[str]]:
    """Rows (methods, module, choice) of every [NS] choice the spec's methods make in their code: their modules'
    docstrings and config comments, along each method's and config's class hierarchy (a module shared by several
    methods is listed once, with all of them), so the report shows every choice where the thesis is silent even
    where the spec's own table does not repeat it."""
    users: dict[Any, list[str]] = {}
    for method in sorted({variant.method for variant in spec.variants}):
        try:
            cls = load_method(method)
        except MethodNotFound:
            continue  # an outside method: its choices are its author's to state
        # A variant is its declaring module, then the classes of the method it builds.
        declared = (cls, *cls.method.__mro__) if isinstance(cls, MethodVariant) else cls.__mro__
        for klass in (*declared, *cls.config_class.__mro__):
            module = inspect.getmodule(klass)
            if module and module.__name__.startswith("goalbench.baselines") and method not in users.get(module, []):
                users.setdefault(module, []).append(method)
    rows = []
    for module in sorted(users, key=lambda m: m.__name__):
        source = inspect.getsource(module)
        for choice in _ns_blocks(ast.get_docstring(ast.parse(source)) or "") + _ns_comments(source):
            rows.append(
                [", ".join(users[module]), module.__name__.removeprefix("goalbench."), re.sub(r"\s+", " ", choice)]
            )
    return rows


def _thesis_value(reference: dict[str, Any], task: str, variant: str, metric: str, multi_task: bool) -> str:
    """The thesis's number for the cell: ``values[task][variant][metric]`` in a multi-task reference file,
    ``values[variant][metric]`` in a single-task one."""
    values = reference.get("values", {})
    if multi_task:
        values = values.get(task, {})
    return str(values.get(variant, {}).get(metric, reference.get("not_stated", "not stated")))


def _final_cells(table: ResultTable, key: str, metric: str, task: str | None) -> dict[str, str] | None:
    """The final values of one variant and metric (on one task): seeds, mean (s.e.), mean ± std, IQM and the 95%
    t-interval of the mean, in the thesis's units; None when no finished run has them."""
    scale = table.spec.table_scale.get(metric, 1.0)
    values = table.values(key, metric, "final", task) * scale
    if values.size == 0:
        return None
    seeds = values.shape[0]
    ci = stats.mean_interval(values.mean(axis=1)) if seeds >= 2 else None
    error = values.std(ddof=1) / np.sqrt(seeds) if seeds >= 2 else float("nan")
    return {
        "seeds": str(seeds),
        "mean (s.e.)": f"{values.mean():.3g} ({error:.2g})",
        "mean ± std": f"{values.mean():.4g} ± {values.std(ddof=1) if seeds >= 2 else float('nan'):.3g}",
        "IQM": f"{stats.iqm(values):.4g}",
        "95% t-interval of mean": "n/a" if ci is None else f"[{ci.low:.4g}, {ci.high:.4g}]",
    }


def final_table(tables: list[tuple[str, ResultTable]], reference: dict[str, Any]) -> Section:
    """Final values per task, variant and metric: the thesis's verbatim number, then for each set of runs (labelled
    when there are several: goalbench's reference runs and yours) mean (standard error) in the thesis's units (the
    spec's ``table_scale``, e.g. Table 2.1's ×100), the spread and the 95% t-interval of the mean (the interval the
    verdicts use). Standard deviations and errors use ddof 1."""
    spec, metrics = tables[0][1].spec, tables[0][1].spec.table_metrics
    multi_task = len(spec.tasks) > 1
    shown = ["seeds", "mean (s.e.)", "mean ± std", "IQM", "95% t-interval of mean"]
    if len(tables) > 1:  # side by side, the spread columns would crowd out the comparison
        shown = ["seeds", "mean (s.e.)", "95% t-interval of mean"]
    header = ["task"] * multi_task + ["variant", "metric", "thesis"]
    header += [_prefixed(label, name) for label, _ in tables for name in shown]
    columns = list(dict.fromkeys(column for _, table in tables for column in table.columns()))
    own = {variant.key for variant in spec.variants}
    rows = []
    for task in spec.tasks if multi_task else [None]:
        for key, label in columns:
            for metric in metrics:
                found = [_final_cells(table, key, metric, task) for _, table in tables]
                if all(cells is None for cells in found):
                    continue
                scale = spec.table_scale.get(metric, 1.0)
                rows.append(
                    ([task.removeprefix("goalbench/")] if task is not None else [])  # None: single-task
                    + [
                        label,
                        metric + (f" ×{scale:g}" if scale != 1 else ""),
                        _thesis_value(reference, task or "", key, metric, multi_task)
                        if key in own
                        else "— (outside method)",
                    ]
                    + [cells[name] if cells else "—" for cells in found for name in shown]
                )
    return _table(header, rows)


def trace_figure(table: ResultTable, figure: dict[str, Any]) -> tuple[str | None, list[str]]:
    """1-D artifacts of one run (a quantity along one evaluation trajectory) as lines over the time step."""
    rows, sources = [], []
    for panel in _panels(table, figure):
        found = _panel_artifact(table, panel)
        if found is None:
            continue
        run, step, array = found
        rows += [{"t": t, "value": float(value), "series": panel["label"]} for t, value in enumerate(np.ravel(array))]
        sources.append(f"{panel['label']}: run {run.run_id} ({run.task}), artifact {panel['artifact']} at step {step}")
    if not rows:
        return None, []
    chart = (
        alt.Chart(alt.Data(values=rows))
        .mark_line(point=True)
        .encode(
            x=alt.X("t:Q", title=figure.get("x_label", "time step")),
            y=alt.Y("value:Q", title=figure.get("y_label")),
            color=alt.Color("series:N", title=None),
        )
        .properties(title=figure["title"], width=460, height=280)
    )
    return _svg(chart), sources


def paths_figure(table: ResultTable, figure: dict[str, Any]) -> tuple[str | None, list[str]]:
    """XY paths of one run's evaluation (Figs 5.11, E.3): per panel the artifact (default ``xy_trajectories``, tasks ×
    episodes × steps + 1 × 2, the meta-evaluator's) as one line per task and episode, coloured by the episode's
    number within its task (the last is the post-adaptation one), a panel per chart."""
    charts, sources = [], []
    for panel in _panels(table, figure):
        found = _panel_artifact(table, {"artifact": "xy_trajectories", **panel})
        if found is None:
            continue
        run, step, array = found
        paths = np.asarray(array, dtype=float)
        rows = [
            {"x": float(x), "y": float(y), "t": t, "path": f"{task}-{episode}", "episode": f"episode {episode + 1}"}
            for task, episodes in enumerate(paths)
            for episode, path in enumerate(episodes)
            for t, (x, y) in enumerate(path)
        ]
        chart = (
            alt.Chart(alt.Data(values=rows))
            .mark_line(opacity=0.7)
            .encode(
                x=alt.X("x:Q", title=figure.get("x_label", "x")),
                y=alt.Y("y:Q", title=figure.get("y_label", "y")),
                order="t:Q",
                detail="path:N",
                color=alt.Color("episode:N", title=None),
            )
            .properties(title=f"{panel['label']} (step {step})", width=300, height=300)
        )
        charts.append(chart)
        sources.append(
            f"{panel['label']}: run {run.run_id} ({run.task}), artifact {panel.get('artifact', 'xy_trajectories')} at step {step}"
        )
    if not charts:
        return None, []
    return _svg(alt.hconcat(*charts).properties(title=figure["title"])), sources


def _versions_text(versions: dict[str, str]) -> str:
    return ", ".join(f"{k} {v}" for k, v in sorted(versions.items()) if v != "not installed")


def provenance_table(table: ResultTable) -> Section:
    """One row per run; package versions once when every run had the same ones."""
    runs = [run for variant_runs in table.runs.values() for run in variant_runs]
    distinct = {_versions_text(run.versions) for run in runs}
    header = ["run", "variant", "task", "seed", "status", "wall time (s)", "protocol", "git commit", "host"]
    if len(distinct) > 1:
        header.append("versions")
    rows = []
    for run in runs:
        row = [
            run.run_id,
            run.variant,
            run.task,
            str(run.seed),
            run.status,
            f"{run.wall_time_s:.1f}",
            f"{run.protocol} ({(run.protocol_hash or '')[:12]})",
            run.git_commit or "unknown",
            run.host or "",
        ]
        rows.append(row + ([_versions_text(run.versions)] if len(distinct) > 1 else []))
    section = _table(header, rows)
    if len(distinct) == 1:
        line = f"Package versions (every run): {distinct.pop()}. Configs are stored per run in results.sqlite."
        section = Section(f"{line}\n\n{section.markdown}", f"<p>{html.escape(line)}</p>{section.html}")
    return section


def _svg_figure(folder: Path, name: str, title: str, svg: str, sources: list[str]) -> tuple[list[str], list[str]]:
    """The chart written to ``name``.svg, as Markdown and HTML lines."""
    (folder / f"{name}.svg").write_text(svg)
    md = [f"![{title}]({name}.svg)", "", *[f"- {source}" for source in sources], ""]
    return md, [f"<figure>{svg}<figcaption>{html.escape('; '.join(sources))}</figcaption></figure>"]


def _image_figure(
    folder: Path, name: str, title: str, sheets: list[tuple[str, bytes]], sources: list[str]
) -> tuple[list[str], list[str]]:
    """PNG sheets written to ``name``-N.png, as Markdown and HTML (the HTML embeds them)."""
    md, body = [f"**{title}**", ""], [f"<h3>{html.escape(title)}</h3>"]
    for number, ((label, png), source) in enumerate(zip(sheets, sources)):
        (folder / f"{name}-{number + 1}.png").write_bytes(png)
        md += [f"![{label}]({name}-{number + 1}.png)", "", f"- {source}", ""]
        body.append(
            f'<figure><img alt="{html.escape(label)}" src="data:image/png;base64,'
            f'{base64.b64encode(png).decode()}"><figcaption>{html.escape(source)}</figcaption></figure>'
        )
    return md, body


REFERENCE_LABEL = "reference runs"
YOUR_LABEL = "your runs"
REFERENCE_NOTE = " (goalbench's reference runs)"


@dataclass
class RunSet:
    """The runs of a spec at one scale from one origin, with their verdicts: the user's own store, or goalbench's
    committed reference runs (``results/runs``). Verdicts are computed per set, never over both."""

    label: str  # "" when the user's runs are the only set, so the page reads as before
    table: ResultTable
    claims: list[ClaimResult]
    reference: bool


def holds(store: Store, spec_id: str, scale: str) -> bool:
    return any(run.scale == scale for run in store.runs(spec_id))


def run_sets(store: Store, spec: Spec, scale: str, reference_runs: Store | None = None) -> list[RunSet]:
    """Goalbench's reference runs of the spec at ``scale`` (when given and it holds some), then the user's runs
    (when they hold some, or when there is nothing else)."""
    sets = []
    if reference_runs is not None and holds(reference_runs, spec.id, scale):
        table = ResultTable(reference_runs, spec, scale)
        sets.append(RunSet(REFERENCE_LABEL, table, evaluate_claims(reference_runs, spec, scale), True))
    if not sets or holds(store, spec.id, scale):
        label = YOUR_LABEL if sets else ""
        sets.append(RunSet(label, ResultTable(store, spec, scale), evaluate_claims(store, spec, scale), False))
    return sets


def _commits(table: ResultTable) -> str:
    commits = sorted({(run.git_commit or "unknown")[:7] for runs in table.runs.values() for run in runs})
    return ", ".join(commits) or "none finished"


def _set_line(run_set: RunSet) -> str:
    seeds = len({run.seed for runs in run_set.table.runs.values() for run in runs})
    if run_set.reference:
        return (
            f"Reference runs: goalbench's own runs, committed in results/runs (not yours): {seeds} seeds per variant "
            f"at most, trained at commit {_commits(run_set.table)}; their verdicts are computed apart from yours."
        )
    return f"{'Your runs: ' if run_set.label else 'Seeds: '}{seeds} finished per variant at most."


def _titled(run_set: RunSet, title: str) -> str:
    return f"{title} ({run_set.label})" if run_set.label else title


def spec_report(
    store: Store, spec: Spec, scale: str, folder: Path, reference_runs: Store | None = None
) -> tuple[str, str, list[RunSet]]:
    """The page of one spec at one scale, as Markdown and HTML, and the run sets its verdicts came from: goalbench's
    reference runs beside the user's runs when ``reference_runs`` holds some of this spec at this scale."""
    sets = run_sets(store, spec, scale, reference_runs)
    yours = next((run_set for run_set in sets if not run_set.reference), None)
    reference = reference_numbers(spec)
    settings = spec.scales[scale]
    budgets = ", ".join(f"{task} {settings.budget_for(task).budget}" for task in spec.tasks)
    budget_text = f"{budgets} {spec.budget_unit}" if settings.task_budgets else f"{settings.budget} {spec.budget_unit}"
    lines = [_set_line(run_set) for run_set in sets]
    if yours is None:
        lines.append("You have no runs of this result at this scale: everything below is goalbench's reference runs.")
    md = [
        f"# {spec.id}: {spec.title}",
        "",
        f"Source: {spec.source}. Scale **{scale}** ({budget_text}; {settings.note}).",
        "",
    ]
    md += [*lines, ""]
    body = [
        f"<h1>{html.escape(spec.id)}: {html.escape(spec.title)}</h1>",
        f"<p>Source: {html.escape(spec.source)}. Scale <b>{scale}</b> ({html.escape(budget_text)}; "
        f"{html.escape(settings.note)}).</p>",
        *[f"<p>{html.escape(line)}</p>" for line in lines],
    ]
    for run_set in sets:
        stale = stale_note(run_set.table)
        if stale:
            md += [f"> **Stale{f' ({run_set.label})' if run_set.label else ''}:** {stale}", ""]
            body.append(f"<p class='note'><b>Stale:</b> {html.escape(stale)}</p>")
    if scale == "smoke":
        warning = "Smoke scale checks the plumbing only: no claim is evaluated; the effects are shown for debugging."
        md += [f"> {warning}", ""]
        body.append(f"<p><i>{html.escape(warning)}</i></p>")
    section = summary_table([(run_set.label, run_set.claims) for run_set in sets])
    md += ["## Claims", "", section.markdown]
    body += ["<h2>Claims</h2>", section.html]
    for run_set in sets:
        title = _titled(run_set, "Checks behind each verdict")
        section = claims_section(run_set.claims)
        md += [f"### {title}", "", section.markdown]
        body += [f"<h3>{html.escape(title)}</h3>", section.html]
    md += [f"> {METHODS_NOTE}", ""]
    body.append(f"<p class='note'>{html.escape(METHODS_NOTE)}</p>")
    if yours is not None and yours.table.outside:
        table = yours.table
        intro = (
            f"Outside methods ({', '.join(table.outside)}) trained on the same tasks, budgets and fixed evaluators; "
            "each is compared with each of the spec's variants on the final value of every table metric that has "
            "a better side: Welch's one-sided t-tests, Holm's procedure over the method's comparisons at level "
            f"{stats.ALPHA}, effect = outside minus variant signed so that positive is better for the outside "
            "method, P(improvement) = the probability that one of its runs beats one of the variant's. The "
            "thesis's claims above are about the thesis's methods only."
        )
        section = comparisons_section(outside_comparisons(table))
        md += ["## Outside methods against the thesis's", "", intro, "", section.markdown]
        body += ["<h2>Outside methods against the thesis's</h2>", f"<p>{html.escape(intro)}</p>", section.html]
    for run_set in sets:
        title = _titled(run_set, "Seeds: planned, finished, lost")
        section = seeds_table(run_set.table)
        md += [f"## {title}", "", section.markdown]
        body += [f"<h2>{html.escape(title)}</h2>", section.html]
    if reference.get("note"):
        md += [f"Thesis reference: {reference['note']}", ""]
        body.append(f"<p>Thesis reference: {html.escape(reference['note'])}</p>")
    section = final_table([(run_set.label, run_set.table) for run_set in sets], reference)
    md += ["## Final values beside the thesis", "", section.markdown]
    body += ["<h2>Final values beside the thesis</h2>", section.html]
    md += ["## Figures", ""]
    body.append("<h2>Figures</h2>")
    # A curve draws the user's runs with the reference runs' curves beside them; images, heat maps and traces need
    # stored arrays, which only the user's own runs have (a run record carries curves only).
    drawn = yours if yours is not None and any(yours.table.runs.values()) else sets[0]
    beside = next((s.table for s in sets if s.reference), None) if not drawn.reference else None
    missing = "not in the reference runs (their records carry curves, not arrays)" if drawn.reference else "no data yet"
    for index, figure in enumerate(spec.figures):
        name = f"{spec.id}-{scale}-figure-{index + 1}"
        md_part, html_part = [f"*{figure['title']}: {missing}.*", ""], []
        if figure["kind"] == "curve":
            svg = curve_figure(drawn.table, figure, reference, beside)
            whose = REFERENCE_NOTE if drawn.reference else ", goalbench's reference runs dotted" * (beside is not None)
            band = BAND_TEXT[figure.get("band", "std")]
            sources = [f"{band} of {figure['metric']} from the runs listed under Provenance{whose}"]
            if svg is not None:
                md_part, html_part = _svg_figure(folder, name, figure["title"], svg, sources)
        elif figure["kind"] in IMAGE_FIGURES:
            sheets, sources = IMAGE_FIGURES[figure["kind"]](drawn.table, figure)
            if sheets:
                md_part, html_part = _image_figure(folder, name, figure["title"], sheets, sources)
        else:
            makers = {"trace": trace_figure, "heatmaps": heatmap_figure, "paths": paths_figure}  # spec.FIGURE_KINDS
            maker = makers[figure["kind"]]
            svg, sources = maker(drawn.table, figure)
            if svg is not None:
                md_part, html_part = _svg_figure(folder, name, figure["title"], svg, sources)
        md += md_part
        body += html_part
    for title, entries in (
        ("Deviations from the thesis", spec.deviations),
        ("Choices where the thesis is silent", spec.choices),
    ):
        rows = [[e["what"], e["thesis"], e["ours"], e.get("why", "")] for e in entries]
        section = _table(["what", "thesis", "goalbench", "why"], rows) if rows else Section("None.\n", "<p>None.</p>")
        md += [f"## {title}", "", section.markdown]
        body += [f"<h2>{title}</h2>", section.html]
    rows = method_choices(spec)
    if rows:
        title = "Choices in the methods' code where the thesis is silent ([NS] in their modules)"
        section = _table(["method", "module", "choice"], rows)
        md += [f"## {title}", "", section.markdown]
        body += [f"<h2>{html.escape(title)}</h2>", section.html]
    if settings.note:
        md += [f"Scale note: {settings.note}", ""]
    for run_set in sets:
        title = _titled(run_set, "Provenance")
        section = provenance_table(run_set.table)
        md += [f"## {title}", "", section.markdown]
        body += [f"<h2>{html.escape(title)}</h2>", section.html]
    return "\n".join(md), "\n".join(body), sets


_STYLE = (
    "body{font-family:sans-serif;max-width:1250px;margin:2em auto;padding:0 1em;line-height:1.4}"
    "table{border-collapse:collapse;font-size:0.85em;margin:0.5em 0}td,th{border:1px solid #ccc;padding:3px 6px;"
    "vertical-align:top}th{background:#f3f3f3}figure{margin:1em 0}figure svg{max-width:100%;height:auto}"
    "figcaption{font-size:0.8em;color:#555}details{margin:0.3em 0}summary{cursor:pointer}"
    ".note{font-size:0.85em;color:#444}.verdict{padding:1px 6px;border-radius:3px;white-space:nowrap}"
    ".reproduced{background:#d7f5dd}.not-reproduced{background:#f9d6d5}.inconclusive,.too-few-seeds"
    "{background:#fdf1c7}.not-evaluated{background:#e4e4e4}.partial{background:#fdf1c7;padding:0.5em}"
)


def _page(title: str, body: str) -> str:
    return (
        f"<!doctype html><html><head><meta charset='utf-8'><title>{html.escape(title)}</title>"
        f"<style>{_STYLE}</style></head><body>{body}</body></html>"
    )


def seeds_per_arm(claim: ClaimResult) -> str:
    """The fewest and most observed seeds per arm over the claim's checks, and the seeds they lost."""
    counts = [n for check in claim.checks for n in check.n]
    lost = sum(n for check in claim.checks for n in check.lost)
    if not counts:
        return "none yet"
    spread = str(min(counts)) if min(counts) == max(counts) else f"{min(counts)}-{max(counts)}"
    return spread + (f" ({lost} lost over the checks)" if lost else "")


@contextlib.contextmanager
def reference_store(records: str | Path | None, scales: set[str]) -> Iterator[tuple[Store | None, str | None]]:
    """goalbench's committed reference runs (the run records in ``records``, e.g. ``results/runs``) at ``scales``,
    imported into a temporary store; with a note when there are none or they cannot be read (then no store: a
    damaged record leaves the user's report as it was). ``replicate import`` checks each record."""
    if records is None:
        yield None, None
        return
    folder = Path(records)
    picked = []
    for path in sorted(folder.glob("*.json")) if folder.is_dir() else []:
        try:
            if json.loads(path.read_text()).get("scale") in scales:
                picked.append(path)
        except (OSError, UnicodeDecodeError, json.JSONDecodeError):
            picked.append(path)  # the import names what is wrong with it
    if not picked:
        yield None, None
        return
    with tempfile.TemporaryDirectory(prefix="goalbench-reference-runs-") as scratch:
        chosen = Path(scratch) / "records"
        chosen.mkdir()
        for path in picked:
            (chosen / path.name).symlink_to(path.resolve())
        try:
            import_records(chosen, Path(scratch) / "store")
        except StoreError as error:
            yield None, f"the reference runs in {folder} are not shown: {error}"
            return
        store = Store(Path(scratch) / "store", read_only=True)
        try:
            yield store, None
        finally:
            store.close()


def _index_cells(claims: dict[str, ClaimResult], labels: list[str]) -> tuple[list[str], dict[int, str]]:
    """Per run set (in ``labels``' order): the claim's verdict and seeds, or "no runs"; and which cells are verdicts
    (their column offset: the HTML draws them as badges)."""
    cells, verdicts = [], {}
    for label in labels:
        claim = claims.get(label)
        if claim is None:
            cells += ["no runs", ""]
        else:
            verdicts[len(cells)] = claim.verdict
            cells += [VERDICT_MARK[claim.verdict], seeds_per_arm(claim)]
    return cells, verdicts


def write_report(
    store_root: str | Path, report_dir: str | Path | None = None, reference_records: str | Path | None = None
) -> Path:
    """Write ``index.md``, ``index.html`` and one pair per spec and scale into ``report_dir`` (default: the store's
    ``report/``); return the folder. With ``reference_records`` (a folder of run records, e.g. ``results/runs``), the
    report also shows goalbench's reference runs at the scales the store holds, beside the store's runs with their
    own verdicts, and alone for the results the store has none of."""
    store = Store(store_root, read_only=True)
    try:
        specs = load_specs()
        folder = Path(report_dir) if report_dir is not None else Path(store_root) / "report"
        folder.mkdir(parents=True, exist_ok=True)
        scales = {run.scale for run in store.runs()}
        with reference_store(reference_records, scales) as (reference_runs, reference_problem):
            _write_pages(store, reference_runs, reference_problem, specs, folder)
        return folder
    finally:
        store.close()


def _write_pages(
    store: Store, reference_runs: Store | None, reference_problem: str | None, specs: dict[str, Spec], folder: Path
) -> None:
    labels = [REFERENCE_LABEL, YOUR_LABEL] if reference_runs is not None else [""]
    header = ["result", "scale", "claim"]
    header += [_prefixed(label, name) for label in labels for name in ("verdict", "seeds per arm (lost)")]
    rows: list[tuple[str, list[str], dict[int, str], str]] = []  # (page stem, cells, verdict columns, claim text)
    lost = []
    spec_ids = store.spec_ids()
    if reference_runs is not None:
        spec_ids += [spec_id for spec_id in reference_runs.spec_ids() if spec_id not in spec_ids]
    for spec_id in spec_ids:
        if spec_id not in specs:
            note = "stored by another goalbench version; not reported"
            rows.append(("", [spec_id, "", "", note] + [""] * (len(header) - 4), {}, ""))
            continue
        scales = {run.scale for run in store.runs(spec_id)}
        scales |= {run.scale for run in reference_runs.runs(spec_id)} if reference_runs else set()
        for scale in sorted(scales):
            markdown, body, sets = spec_report(store, specs[spec_id], scale, folder, reference_runs)
            lost += [row for run_set in sets if not run_set.reference for row in lost_rows(run_set.table)]
            stem = f"{spec_id}-{scale}"
            (folder / f"{stem}.md").write_text(markdown)
            (folder / f"{stem}.html").write_text(_page(stem, body))
            by_label = {
                (REFERENCE_LABEL if run_set.reference else YOUR_LABEL) if reference_runs else "": run_set
                for run_set in sets
            }
            for index, claim in enumerate(sets[0].claims):
                found = {label: run_set.claims[index] for label, run_set in by_label.items()}
                cells, verdicts = _index_cells(found, labels)
                rows.append(
                    (stem, [spec_id, scale, claim.id, *cells], {3 + k: v for k, v in verdicts.items()}, claim.text)
                )
    index_md = ["# goalbench replication report", ""]
    index_html = []
    notes = []
    running = store.runs_in_progress()
    if running:  # another replicate process is training runs of this folder right now
        notes.append(
            f"PARTIAL: {len(running)} run{'s are' if len(running) > 1 else ' is'} still running in another "
            "process; these verdicts will change."
        )
    for note in notes:
        index_md += [f"> **{note}**", ""]
        index_html.append(f"<p class='partial'><b>{html.escape(note)}</b></p>")
    if reference_runs is not None:
        count = len({run.run_id for run in reference_runs.runs()})
        line = (
            f"Beside your runs: goalbench's reference runs ({count} runs committed in results/runs, at the scales "
            "your runs use). They are goalbench's own runs of the same specs, not yours; each column's verdicts come "
            "from its own runs only, and a result you have not run shows the reference runs alone."
        )
        index_md += [line, ""]
        index_html.append(f"<p class='note'>{html.escape(line)}</p>")
    if reference_problem is not None:
        index_md += [f"> {reference_problem}", ""]
        index_html.append(f"<p class='note'>{html.escape(reference_problem)}</p>")
    index_md += ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    index_md += [
        "| " + " | ".join([f"[{cells[0]}]({stem}.md)" if stem else cells[0], *cells[1:]]) + " |"
        for stem, cells, _, _ in rows
    ]
    table_rows = "".join(
        "<tr>"
        + (
            f"<td><a href='{stem}.html'>{html.escape(cells[0])}</a></td>"
            if stem
            else f"<td>{html.escape(cells[0])}</td>"
        )
        + f"<td>{html.escape(cells[1])}</td><td title='{html.escape(text)}'>{html.escape(cells[2])}</td>"
        + "".join(
            f"<td>{verdict_badge(verdicts[column])}</td>"
            if column in verdicts
            else f"<td>{html.escape(cells[column])}</td>"
            for column in range(3, len(cells))
        )
        + "</tr>"
        for stem, cells, verdicts, text in rows
    )
    index_html.append(
        f"<table><thead><tr>{''.join(f'<th>{html.escape(h)}</th>' for h in header)}</tr></thead>"
        f"<tbody>{table_rows}</tbody></table>"
    )
    if lost:
        section = _table(["result", "scale", "variant", "task", "seeds"], lost)
        index_md += ["", "## Lost and pending seeds", "", section.markdown.rstrip("\n")]
        index_html += ["<h2>Lost and pending seeds</h2>", section.html]
    robot = [result for result in load_planned().values() if result.not_reproducible]
    if robot:
        section = _table(
            ["result", "why", "simulated counterpart"],
            [[f"{r.id}: {r.title}", r.not_reproducible, r.counterpart] for r in robot],
        )
        index_md += ["", "## Not reproducible in simulation", "", section.markdown.rstrip("\n")]
        index_html += ["<h2>Not reproducible in simulation</h2>", section.html]
    (folder / "index.md").write_text("\n".join(index_md) + "\n")
    (folder / "index.html").write_text(
        _page("goalbench report", "<h1>goalbench replication report</h1>" + "".join(index_html))
    )
