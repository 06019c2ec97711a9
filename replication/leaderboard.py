"""A static leaderboard: outside methods' result bundles beside the suite's own runs, one page per result.

    replicate leaderboard my-bundle their-bundle goalbench-results --out leaderboard

Sources are result bundles (folders with ``manifest.json``, written by ``replicate submit``; their files are
checked against their sha256 first) and results folders (``results.sqlite``: every result and scale they hold,
the spec's own variants and any ``--method`` variants). Each result (its task suite) gets ``<result>.html`` and a
Markdown twin ``<result>.md`` with two tracks:

* **spec budget**: runs whose budget is the spec's for their task at their scale, comparable with the thesis
  replication's own runs;
* **open budget**: any other budget (``replicate submit --budget``).

In each track a table per task has one row per (method, variant or config, scale, source): the spec's table
metrics (``table_metrics``, in the thesis's units of ``table_scale``) as the mean over seeds of the final value
with its 95% t-interval (:func:`goalbench.replication.stats.mean_interval`), the seeds (and those lost), the budget,
and where the numbers come from: a bundle's row links to its provenance page (``provenance/<bundle>.html``: the
whole manifest), a store's names the folder and its run ids. A result with several tasks also gets a table over
all of them, for the rows that ran every task (each seed's mean over the tasks first, as the claims average).
Rows are ranked on the spec's first table metric that has a better side (``benchmark.protocol.metric_direction``:
normalised distance on Fig 2.4, goal entropy on Fig 3.11), best mean first; a rank is an ordering of means, not a
test (the report's comparisons test). No JavaScript, no charts.
"""

from __future__ import annotations

import hashlib
import html
import json
import shlex
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..benchmark.protocol import metric_direction
from . import stats
from .bundles import MANIFEST, BundleError, load_bundle
from .claims import ResultTable
from .spec import SCALES, Spec
from .store import DATABASE_NAME, Store

TRACKS = ("spec budget", "open budget")
TRACK_TEXT = {
    "spec budget": "each run's budget is the spec's for its task at its scale",
    "open budget": "runs at any other budget: not comparable with the spec-budget track",
}
MARKER = ".goalbench-leaderboard"  # marks a folder this command wrote, so it may write it again
STYLE = (
    "body{font-family:sans-serif;max-width:1200px;margin:2em auto;padding:0 1em}"
    "table{border-collapse:collapse;font-size:0.85em;margin:0.5em 0 1.5em}td,th{border:1px solid #ccc;"
    "padding:3px 6px;vertical-align:top}code,pre{font-size:0.85em}pre{white-space:pre-wrap}"
)

Cell = str | tuple[str, str]  # text, or (text, link to a page of the leaderboard without its extension)


@dataclass(frozen=True)
class RunValues:
    """One run as a row reads it: its final values of the spec's table metrics (None: no finite value)."""

    run_id: str
    spec_task: str
    seed: int
    budget: int
    finished: bool
    values: dict[str, float | None]


@dataclass
class Row:
    result: str
    track: str
    method: str
    variant: str
    scale: str
    source: str  # what the numbers come from, in words
    link: str | None = None  # a bundle's provenance page, relative to the leaderboard folder, without extension
    runs: list[RunValues] = field(default_factory=list)

    @property
    def key(self) -> tuple[str, ...]:
        return (self.result, self.track, self.method, self.variant, self.scale, self.source)


def _track(spec: Spec, scale: str, spec_task: str, budget: int) -> str:
    return "spec budget" if budget == spec.scales[scale].budget_for(spec_task).budget else "open budget"


def _add(rows: dict[tuple[str, ...], Row], row: Row, run: RunValues) -> None:
    rows.setdefault(row.key, row).runs.append(run)


def _number(value: Any) -> float | None:
    return float(value) if isinstance(value, (int, float)) and np.isfinite(value) else None


# -- sources --------------------------------------------------------------------------------------------


def bundle_rows(folder: Path, specs: dict[str, Spec], page: str) -> tuple[list[Row], dict[str, Any]]:
    """The rows of one bundle (its files checked), linking to its provenance page ``page``."""
    manifest = load_bundle(folder)
    result, scale = manifest["result"]["id"], manifest["scale"]
    if result not in specs:
        raise BundleError(
            f"bundle {folder} is of result {result!r}, which this goalbench does not have; its results: {sorted(specs)}"
        )
    spec = specs[result]
    if scale not in spec.scales:
        raise BundleError(f"bundle {folder} is at scale {scale!r}, which {result} does not have")
    method = manifest["method"]
    rows: dict[tuple[str, ...], Row] = {}
    for run in manifest["runs"]:
        if run.get("spec_task") not in spec.tasks:
            raise BundleError(
                f"bundle {folder}: run {run.get('run_id')} is on {run.get('spec_task')!r}, not a task of {result}"
            )
        finals = run.get("final_metrics", {})
        values = RunValues(
            run["run_id"],
            run["spec_task"],
            int(run["seed"]),
            int(run["budget"]),
            run["status"] == "finished",
            {m: _number(finals.get(m)) for m in spec.table_metrics},
        )
        _add(
            rows,
            Row(
                result,
                _track(spec, scale, run["spec_task"], values.budget),
                method["path"],
                f"{method['key']} (outside)",
                scale,
                f"bundle {folder}",
                page,
            ),
            values,
        )
    return list(rows.values()), manifest


def store_rows(folder: Path, specs: dict[str, Spec]) -> tuple[list[Row], list[str]]:
    """The rows of a results folder (every result and scale it holds), and notes on what it holds but cannot show."""
    rows: dict[tuple[str, ...], Row] = {}
    notes = []
    store = Store(folder, read_only=True)
    try:
        for spec_id in store.spec_ids():
            if spec_id not in specs:
                notes.append(f"{folder}: result {spec_id} was stored by another goalbench version; not shown")
                continue
            spec = specs[spec_id]
            for scale in sorted({run.scale for run in store.runs(spec_id)}, key=SCALES.index):
                table = ResultTable(store, spec, scale)
                labels = {variant.key: variant.label for variant in spec.variants}
                for variant, runs in table.all_runs.items():
                    spec_task = {spec.task_for(task, scale, variant): task for task in spec.tasks}
                    for run in runs:
                        if run.task not in spec_task:
                            continue
                        finished = run.status == "finished"
                        values = {
                            metric: table._value_at(run, metric, "final") if finished else None
                            for metric in spec.table_metrics
                        }
                        label = labels.get(variant, f"{variant} (outside)")
                        _add(
                            rows,
                            Row(
                                spec_id,
                                _track(spec, scale, spec_task[run.task], run.budget),
                                run.method,
                                label,
                                scale,
                                f"results folder {folder}",
                            ),
                            RunValues(run.run_id, spec_task[run.task], run.seed, run.budget, finished, values),
                        )
    finally:
        store.close()
    return list(rows.values()), notes


# -- rendering ------------------------------------------------------------------------------------------


def _table(header: list[str], rows: list[list[Cell]]) -> tuple[str, str]:
    """(Markdown, HTML) of a table whose cells are text or (text, link): the Markdown links to the pages' Markdown
    twins, the HTML to the HTML pages."""

    def markdown(cell: Cell) -> str:
        text, link = (cell, None) if isinstance(cell, str) else cell
        text = text.replace("|", "\\|").replace("\n", " ")
        return f"[{text}]({link}.md)" if link else text

    def hypertext(cell: Cell) -> str:
        text, link = (cell, None) if isinstance(cell, str) else cell
        return f'<a href="{html.escape(link)}.html">{html.escape(text)}</a>' if link else html.escape(text)

    md = "| " + " | ".join(header) + " |\n|" + "---|" * len(header) + "\n"
    md += "".join("| " + " | ".join(markdown(c) for c in row) + " |\n" for row in rows)
    head = "".join(f"<th>{html.escape(h)}</th>" for h in header)
    body = "".join("<tr>" + "".join(f"<td>{hypertext(c)}</td>" for c in row) + "</tr>" for row in rows)
    return md, f"<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"


def _page(title: str, markdown: list[str], body: list[str]) -> tuple[str, str]:
    document = (
        f"<!doctype html><html><head><meta charset='utf-8'><title>{html.escape(title)}</title>"
        f"<style>{STYLE}</style></head><body>{''.join(body)}</body></html>\n"
    )
    return "\n".join(markdown) + "\n", document


def _summary(values: list[float]) -> str:
    if not values:
        return "n/a"
    if len(values) < 2:
        return f"{values[0]:.4g} (1 seed: no interval)"
    interval = stats.mean_interval(np.asarray(values))
    return f"{interval.point:.4g} [{interval.low:.4g}, {interval.high:.4g}]"


def _source_cell(row: Row, runs: list[RunValues]) -> Cell:
    if row.link:
        return (f"{row.source} (provenance)", row.link)
    return f"{row.source}, runs {', '.join(run.run_id for run in runs)}"


def _seeds_text(runs: list[RunValues], observed: int) -> str:
    lost = sum(not run.finished for run in runs)
    return f"{observed}" + (f" ({lost} lost)" if lost else "")


def _metric_header(spec: Spec) -> list[str]:
    return [
        metric + (f" ×{spec.table_scale[metric]:g}" if spec.table_scale.get(metric, 1.0) != 1.0 else "")
        for metric in spec.table_metrics
    ]


def _headline(spec: Spec) -> tuple[str, str] | None:
    """(metric, better side) that orders a table: the spec's first table metric with a better side."""
    return next(((metric, side) for metric in spec.table_metrics for side in [metric_direction(metric)] if side), None)


def _ranked(spec: Spec, lines: list[list[Cell]], means: list[float | None]) -> list[list[Cell]]:
    """The lines best first on the headline metric's mean (lines without one last), each with its rank."""
    headline = _headline(spec)
    if headline is None:
        return [["–", *line] for line in lines]
    sign = 1.0 if headline[1] == "lower" else -1.0
    order = sorted(range(len(lines)), key=lambda i: (means[i] is None, sign * (means[i] or 0.0)))
    return [[str(rank) if means[i] is not None else "–", *lines[i]] for rank, i in enumerate(order, start=1)]


def _rank_header(spec: Spec) -> str:
    headline = _headline(spec)
    return "rank" if headline is None else f"rank ({headline[0]}, {headline[1]} is better)"


def _mean(values: list[float]) -> float | None:
    return float(np.mean(values)) if values else None


def task_table(spec: Spec, rows: list[Row], task: str) -> tuple[str, str] | None:
    """One row per (method, variant, scale, source) that ran ``task``: each table metric's mean and interval, ranked
    on the headline metric (:func:`_headline`)."""
    lines, means = [], []
    headline = _headline(spec)
    for row in rows:
        runs = [run for run in row.runs if run.spec_task == task]
        if not runs:
            continue
        observed = [run for run in runs if run.finished]
        metrics = [
            _summary(
                [
                    value * spec.table_scale.get(metric, 1.0)
                    for run in observed
                    if (value := run.values[metric]) is not None
                ]
            )
            for metric in spec.table_metrics
        ]
        budgets = ", ".join(str(budget) for budget in sorted({run.budget for run in runs}))
        lines.append(
            [
                row.method,
                row.variant,
                row.scale,
                _seeds_text(runs, len(observed)),
                *metrics,
                budgets,
                _source_cell(row, runs),
            ]
        )
        means.append(
            None
            if headline is None
            else _mean([value for run in observed if (value := run.values[headline[0]]) is not None])
        )
    if not lines:
        return None
    return _table(
        [_rank_header(spec), "method", "variant / config", "scale", "seeds", *_metric_header(spec), "budget", "source"],
        _ranked(spec, lines, means),
    )


def suite_table(spec: Spec, rows: list[Row]) -> tuple[str, str] | None:
    """The rows that ran every task of the spec: per seed the mean over the tasks, then the mean over seeds."""
    lines, means = [], []
    headline = _headline(spec)
    for row in rows:
        by_seed: dict[int, dict[str, RunValues]] = {}
        for run in row.runs:
            by_seed.setdefault(run.seed, {})[run.spec_task] = run
        complete = {seed: runs for seed, runs in by_seed.items() if set(runs) == set(spec.tasks)}
        if not complete:
            continue
        cells: list[Cell] = []
        for metric in spec.table_metrics:
            scale = spec.table_scale.get(metric, 1.0)
            seed_means = [
                float(np.mean([value for run in runs.values() if (value := run.values[metric]) is not None])) * scale
                for runs in complete.values()
                if all(run.finished and run.values[metric] is not None for run in runs.values())
            ]
            cells.append(_summary(seed_means))
            if headline is not None and metric == headline[0]:
                means.append(_mean(seed_means))
        runs = [run for runs in complete.values() for run in runs.values()]
        observed = sum(all(run.finished for run in runs.values()) for runs in complete.values())
        lines.append([row.method, row.variant, row.scale, _seeds_text(runs, observed), *cells, _source_cell(row, runs)])
        if headline is None:
            means.append(None)
    if not lines:
        return None
    return _table(
        [
            _rank_header(spec),
            "method",
            "variant / config",
            "scale",
            "seeds (all tasks)",
            *_metric_header(spec),
            "source",
        ],
        _ranked(spec, lines, means),
    )


def result_page(spec: Spec, rows: list[Row]) -> tuple[str, str]:
    title = f"{spec.id}: {spec.title}"
    md = [
        f"# Leaderboard {title}",
        "",
        f"Source: {spec.source}. Budgets in {spec.budget_unit}. Each metric: the mean "
        "over seeds of the final value with its 95% t-interval (the interval the claims use); rows ranked by the mean "
        "of the first table metric with a better side (an ordering, not a test).",
        "",
        "[All results](index.md)",
        "",
    ]
    body = [
        f"<h1>Leaderboard {html.escape(title)}</h1>",
        f"<p>Source: {html.escape(spec.source)}. Budgets in "
        f"{html.escape(spec.budget_unit)}. Each metric: the mean over seeds of the final value with its 95% "
        "t-interval (the interval the claims use); rows ranked by the mean of the first table metric with a better "
        "side (an ordering, not a test).</p>",
        '<p><a href="index.html">All results</a></p>',
    ]
    order = sorted(rows, key=lambda row: (SCALES.index(row.scale), row.method, row.variant, row.source))
    for track in TRACKS:
        members = [row for row in order if row.track == track]
        md += [f"## Track: {track}", "", f"{TRACK_TEXT[track]}.", ""]
        body += [f"<h2>Track: {html.escape(track)}</h2>", f"<p>{html.escape(TRACK_TEXT[track])}.</p>"]
        tables = [(task, task_table(spec, members, task)) for task in spec.tasks]
        if len(spec.tasks) > 1:
            tables.append((f"all {len(spec.tasks)} tasks (rows that ran every task)", suite_table(spec, members)))
        shown = [(name, table) for name, table in tables if table is not None]
        if not shown:
            md += ["No runs in this track.", ""]
            body.append("<p>No runs in this track.</p>")
        for name, (table_md, table_html) in shown:
            md += [f"### {name}", "", table_md]
            body += [f"<h3>{html.escape(name)}</h3>", table_html]
    return _page(title, md, body)


def _json_block(value: Any) -> tuple[str, str]:
    text = json.dumps(value, indent=1, sort_keys=True)
    return f"```json\n{text}\n```\n", f"<pre>{html.escape(text)}</pre>"


def provenance_page(folder: Path, manifest: dict[str, Any]) -> tuple[str, str]:
    """The manifest of one bundle, readable: what ran, with which code, on which physics and evaluators."""
    method, result = manifest["method"], manifest["result"]
    title = f"Provenance: {method['key']} on {result['id']} ({manifest['scale']})"
    goalbench = manifest["goalbench"]
    facts = [
        ["bundle", str(folder)],
        ["result", f"{result['id']}: {result.get('title', '')}"],
        ["scale", manifest["scale"]],
        ["budget unit", manifest["budget_unit"]],
        ["created", str(manifest.get("created_at"))],
        ["command", str(manifest.get("command"))],
        ["method", f"{method['path']} (class {method.get('class')}, name {method.get('name')})"],
        ["config file", str(method.get("config_file"))],
        ["code sha256", manifest["code"]["sha256"]],
        ["code hashed", str(manifest["code"].get("what"))],
        ["goalbench", f"{goalbench.get('version')} at commit {goalbench.get('git_commit')}"],
        ["device", str(manifest.get("device"))],
        ["seeds", ", ".join(map(str, manifest["seeds"]))],
        ["check it", f"replicate verify {shlex.quote(str(folder))}"],
    ]
    sections: list[tuple[str, tuple[str, str]]] = [("Bundle", _table(["what", "value"], facts))]
    sections.append(
        (
            "Budgets",
            _table(
                ["task", "task run", "budget", "spec budget", "eval every", "track"],
                [
                    [
                        task,
                        b.get("task", ""),
                        str(b.get("budget")),
                        str(b.get("spec_budget")),
                        str(b.get("eval_every")),
                        str(b.get("track")),
                    ]
                    for task, b in sorted(manifest["budgets"].items())
                ],
            ),
        )
    )
    sections.append(("Config overrides", _json_block(method.get("config_overrides", {}))))
    sections.append(("Resolved config per task", _json_block(method.get("config_resolved", {}))))
    sections.append(
        (
            "Package versions",
            _table(["package", "version"], [[k, str(v)] for k, v in sorted(manifest["packages"].items())]),
        )
    )
    sections.append(
        (
            "Physics fingerprints",
            _table(
                ["task", "sha256", "steps", "tolerance"],
                [
                    [task, str(f.get("sha256")), str(f.get("steps")), str(f.get("tolerance"))]
                    for task, f in sorted(manifest["fingerprints"].items())
                ],
            ),
        )
    )
    procedures = sorted({str(f.get("procedure")) for f in manifest["fingerprints"].values()})
    sections.append(
        (
            "Fingerprint procedure",
            ("\n".join(procedures) + "\n", "".join(f"<p>{html.escape(p)}</p>" for p in procedures)),
        )
    )
    sections.append(
        (
            "Evaluation protocols",
            _table(
                ["task", "protocol", "version", "evaluator", "content hash"],
                [
                    [task, str(p.get("id")), str(p.get("version")), str(p.get("class")), str(p.get("content_hash"))]
                    for task, p in sorted(manifest["protocols"].items())
                ],
            ),
        )
    )
    sections.append(
        (
            "Runs",
            _table(
                ["run", "task", "seed", "budget", "status", "wall time (s)", "final metrics"],
                [
                    [
                        run["run_id"],
                        run["task"],
                        str(run["seed"]),
                        str(run["budget"]),
                        run["status"] + (f": {run.get('error')}" if run.get("error") else ""),
                        f"{run.get('wall_time_s', 0):.1f}",
                        ", ".join(
                            f"{k} {v:.4g}" if v is not None else f"{k} NaN"
                            for k, v in sorted(run.get("final_metrics", {}).items())
                        ),
                    ]
                    for run in manifest["runs"]
                ],
            ),
        )
    )
    sections.append(
        (
            "Method code files",
            _table(
                ["file", "sha256"],
                [[name, digest] for name, digest in sorted(manifest["code"].get("files", {}).items())],
            ),
        )
    )
    sections.append(
        (
            "Bundle files",
            _table(["file", "sha256"], [[name, digest] for name, digest in sorted(manifest["files"].items())]),
        )
    )
    md, body = (
        [f"# {title}", "", "[Back to the leaderboard](../index.md)", ""],
        [f"<h1>{html.escape(title)}</h1>", '<p><a href="../index.html">Back to the leaderboard</a></p>'],
    )
    for name, (section_md, section_html) in sections:
        md += [f"## {name}", "", section_md]
        body += [f"<h2>{html.escape(name)}</h2>", section_html]
    return _page(title, md, body)


# -- the command ----------------------------------------------------------------------------------------


def _prepare_out(out: Path) -> None:
    """A new or empty folder, or one this command wrote before (its pages are written again)."""
    if out.exists() and not out.is_dir():
        raise BundleError(f"--out {out} is a file; give a folder for the leaderboard")
    if out.exists() and any(out.iterdir()) and not (out / MARKER).exists():
        raise BundleError(
            f"--out {out} is not empty and was not written by 'replicate leaderboard'; refusing to write "
            "into it (choose a new or empty folder)"
        )
    (out / "provenance").mkdir(parents=True, exist_ok=True)
    for stale in [*out.glob("*.html"), *out.glob("*.md"), *(out / "provenance").iterdir()]:
        stale.unlink()
    (out / MARKER).write_text("written by replicate leaderboard; the pages here are rewritten by it\n")


def _write(out: Path, stem: str, page: tuple[str, str]) -> None:
    (out / f"{stem}.md").write_text(page[0])
    (out / f"{stem}.html").write_text(page[1])


def command_leaderboard(sources: list[str], out_folder: str, specs: dict[str, Spec]) -> int:
    out = Path(out_folder)
    rows: list[Row] = []
    notes: list[str] = []
    bundles: dict[str, tuple[Path, dict[str, Any]]] = {}  # provenance page stem -> (folder, manifest)
    seen: set[str] = set()
    for source in sources:
        folder = Path(source)
        if (folder / MANIFEST).is_file():
            digest = hashlib.sha256((folder / MANIFEST).read_bytes()).hexdigest()[:12]
            if digest in seen:
                notes.append(f"{source}: the same bundle as an earlier source; shown once")
                continue
            seen.add(digest)
            stem = f"{folder.resolve().name}-{digest}"
            found, manifest = bundle_rows(folder, specs, f"provenance/{stem}")
            rows += found
            bundles[stem] = (folder, manifest)
        elif (folder / DATABASE_NAME).is_file():
            found, skipped = store_rows(folder, specs)
            rows += found
            notes += skipped
        else:
            raise BundleError(
                f"{source} is neither a result bundle ({MANIFEST}) nor a results folder ({DATABASE_NAME})"
            )
    _prepare_out(out)
    for stem, (folder, manifest) in bundles.items():
        _write(out / "provenance", stem, provenance_page(folder, manifest))
    results = sorted({row.result for row in rows})
    index_rows = []
    for result in results:
        members = [row for row in rows if row.result == result]
        _write(out, result, result_page(specs[result], members))
        counts = [sum(row.track == track for row in members) for track in TRACKS]
        index_rows.append([(result, result), specs[result].title, *map(str, counts)])
    md_table, html_table = _table(["result", "title", *[f"rows: {track}" for track in TRACKS]], index_rows)
    source_lines = [f"{'bundle' if (Path(s) / MANIFEST).is_file() else 'results folder'} {s}" for s in sources]
    md = ["# goalbench leaderboard", "", md_table, "## Sources", "", *[f"- {line}" for line in source_lines], ""]
    body = [
        "<h1>goalbench leaderboard</h1>",
        html_table,
        "<h2>Sources</h2>",
        "<ul>" + "".join(f"<li>{html.escape(line)}</li>" for line in source_lines) + "</ul>",
    ]
    if notes:
        md += ["## Notes", "", *[f"- {note}" for note in notes], ""]
        body += ["<h2>Notes</h2>", "<ul>" + "".join(f"<li>{html.escape(note)}</li>" for note in notes) + "</ul>"]
    _write(out, "index", _page("goalbench leaderboard", md, body))
    print(
        f"leaderboard: {len(results)} results, {len(rows)} rows ({len(bundles)} bundles) in "
        f"{out / 'index.html'} (and index.md)"
    )
    for note in notes:
        print(f"  note: {note}")
    return 0
