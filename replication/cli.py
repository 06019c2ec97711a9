"""``replicate``: run thesis results, list them, and write reports.

replicate list
replicate plan chapter3 --scale quick               (runs, CPU-hours, wall time, memory; nothing trains)
replicate plan all --scale quick --budget 1         (the whole claims 1 CPU-hour settles, and the command)
replicate plan fig-2.4 --task goalbench/Box2D-v1    (only that task's runs; with --budget, the claims they settle)
replicate fig-3.11 --seeds 9 --scale quick          (same as: replicate run fig-3.11 ...)
replicate chapter3 --seeds 5 --out goalbench-results/ch3 --jobs 2 --backend ray
replicate fig-3.11 --method mypkg.mod:MyMethod      (adds an outside method to the figure)
replicate report goalbench-results/ch3
replicate export goalbench-results/ch3 --to results/runs   (finished runs as JSON records, one per run)
replicate export goalbench-results/ch3 --to tables --format csv   (curves.csv and final_values.csv)
replicate import results/runs --out goalbench-results/reference  (the committed reference runs into a store)
replicate report goalbench-results/ch3 --report-dir /tmp/ch3-report   (a read-only store)
replicate check goalbench-results/ch3                      (integrity and runs; changes nothing)
"""

from __future__ import annotations

import argparse
import os
import sys
from collections import Counter
from collections.abc import Callable

from ..benchmark.registry import MethodNotFound, parse_outside_method, task_kind
from . import plan
from .executors import BACKENDS, ClusterError, progress_display, run_local, run_ray
from .exports import export_store
from .imports import reference_records_folder
from .plan import CALIBRATION_INTERVALS
from .preflight import needed_capabilities, plan_mismatches
from .report import VERDICT_MARK, write_report
from .runner import RunUnit, plan_runs
from .spec import SCALES, Spec, chapters, load_planned, load_specs
from .store import Store, StoreError, report_folder
from .store_check import command_check, in_progress_note

SUBCOMMANDS = ("run", "plan", "list", "report", "export", "import", "submit", "verify", "leaderboard", "check")
DEFAULT_OUT = "goalbench-results"


class UsageError(ValueError):
    pass


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a whole number") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1, got {value}")
    return value


def _positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not value > 0:
        raise argparse.ArgumentTypeError(f"must be above 0, got {value}")
    return value


def _targets_help(specs: dict[str, Spec]) -> str:
    planned = load_planned()
    groups = chapters(specs, planned)
    lines = ["targets: a result id, a chapter, or 'all' (implemented results only)."]
    for chapter, ids in groups.items():
        ready = [i for i in ids if i in specs]
        lines.append(f"  {chapter}: implemented {', '.join(ready) or 'none yet'}; planned {len(ids) - len(ready)}")
    lines.append("'replicate list' shows every result and its status.")
    return "\n".join(lines)


def _add_target_options(parser: argparse.ArgumentParser, *, out_help: str, budget_help: str) -> None:
    """The target and the options 'run' and 'plan' share, declared once so that their meaning and help cannot drift;
    ``out_help`` and ``budget_help`` say what the command does with its --out and --budget."""
    parser.add_argument("target", help="result id (e.g. fig-3.11), chapter (e.g. chapter3) or 'all'")
    parser.add_argument(
        "--seeds", type=_positive_int, help="seeds per variant (default: the spec's own count; 2 at scale smoke)"
    )
    parser.add_argument(
        "--scale",
        choices=SCALES,
        default="quick",
        help="smoke: CI seconds; quick: one CPU machine; paper: the thesis's budget (default quick)",
    )
    parser.add_argument("--out", default=DEFAULT_OUT, help=f"results folder (default ./{DEFAULT_OUT}); {out_help}")
    parser.add_argument(
        "--jobs",
        type=_positive_int,
        default=os.cpu_count() or 1,
        help="parallel runs, one core and torch thread each (default: this machine's number of cores; lowered "
        "where that many runs would not fit this machine's memory; with --address, give the cluster's CPU count: "
        "it is not lowered then)",
    )
    parser.add_argument(
        "--task",
        action="append",
        default=[],
        metavar="TASK_ID",
        help="only the results' runs on this task (its full id, e.g. goalbench/Box2D-v1); may repeat",
    )
    parser.add_argument("--budget", type=_positive_float, metavar="CPU_HOURS", help=budget_help)


def _add_reference_options(parser: argparse.ArgumentParser) -> None:
    """Where the report finds goalbench's reference runs, shown beside the user's with their own verdicts."""
    choice = parser.add_mutually_exclusive_group()
    choice.add_argument(
        "--reference-runs",
        metavar="DIR",
        default=str(reference_records_folder()),
        help="run records to show beside your runs in the report, at the scales you ran (default: goalbench's "
        "committed reference runs, results/runs)",
    )
    choice.add_argument(
        "--no-reference-runs",
        dest="reference_runs",
        action="store_const",
        const=None,
        help="report your runs alone",
    )


def build_parser(specs: dict[str, Spec]) -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="replicate",
        description="Replicate the thesis's tables and figures on goalbench's tasks and evaluators.",
        epilog=_targets_help(specs),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    sub = parser.add_subparsers(
        dest="command", metavar="{run,plan,list,report,export,import,submit,verify,leaderboard,check}"
    )
    run = sub.add_parser(
        "run",
        help="run a result, a chapter or all (the default subcommand)",
        epilog=_targets_help(specs),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    _add_target_options(
        run,
        out_help="reused to resume; the report covers whatever it holds",
        budget_help="start only the whole claims whose runs' estimated cost fits this many CPU-hours, cheapest "
        "first, as 'replicate plan --budget' picks them (with --claim: only the named claims' runs that fit); "
        "checked before the start",
    )
    _add_reference_options(run)
    run.add_argument("--backend", choices=BACKENDS, default="local", help="local process pool or Ray (default local)")
    run.add_argument("--address", help="with --backend ray: the address of a running Ray cluster")
    run.add_argument(
        "--method",
        action="append",
        default=[],
        metavar="MODULE:CLASS[@CONFIG.toml]",
        help="add an outside Method (import path; a TOML file of its config's fields after @) as an "
        "extra variant; may repeat. Checked against every result before anything trains",
    )
    run.add_argument("--device", default="cpu", help="torch device for the methods: cpu (default) or cuda")
    run.add_argument("--no-recordings", action="store_true", help="skip the rerun .rrd recordings")
    run.add_argument(
        "--claim",
        action="append",
        default=[],
        metavar="CLAIM_ID",
        help="run only the runs this claim of the results needs (e.g. C-3.11a; 'replicate plan --budget' "
        "prints them); may repeat",
    )
    plan = sub.add_parser(
        "plan",
        help="the runs a target needs, which are finished, their estimated CPU-hours, wall time and memory",
    )
    _add_target_options(
        plan,
        out_help="only read",
        budget_help="pick the whole claims these CPU-hours settle, cheapest first, and print the command that runs "
        "them (with --task: only claims all of whose runs are on those tasks)",
    )
    plan.add_argument(
        "--check",
        action="store_true",
        help="compare the estimates with the cost (CPU time where measured) of the runs already finished in --out: "
        "the estimate each was given before it first started, and each run left out of its own estimate",
    )
    plan.add_argument(
        "--calibrate",
        action="store_true",
        help="first measure the kinds of run (method, task, scale) no measurement covers: train the first run of "
        f"each in --out for its first {CALIBRATION_INTERVALS} evaluation intervals (or one past its random-action "
        "warm-up), one after another, and keep it there to resume; then plan",
    )
    listing = sub.add_parser("list", help="list every thesis result with its status")
    listing.add_argument(
        "--capabilities",
        action="store_true",
        help="per implemented result: what a method must provide, the budget unit and the task kinds",
    )
    report = sub.add_parser("report", help="(re)write the report of a results folder")
    report.add_argument("out", help="results folder written by 'replicate run'")
    report.add_argument(
        "--report-dir",
        metavar="DIR",
        help="write the report here instead of OUT/report (the store is only read, so it may be read-only)",
    )
    _add_reference_options(report)
    export = sub.add_parser("export", help="write a results folder's finished runs as JSON records or CSV tables")
    export.add_argument("out", help="results folder written by 'replicate run'")
    export.add_argument("--to", required=True, help="folder for the records (e.g. results/runs); created if missing")
    export.add_argument(
        "--format",
        choices=("json", "csv", "parquet"),
        default="json",
        help="json: one record per run (default); csv: curves.csv (every point) and final_values.csv "
        "(each metric at the run's final step); parquet: the same tables (needs pyarrow)",
    )
    importing = sub.add_parser(
        "import",
        help="merge exported run records (e.g. results/runs) into a results folder, checking each record's "
        "content hash, protocol hash and task fingerprint against this installation",
    )
    importing.add_argument(
        "records", metavar="DIR", help="folder of <run_id>.json records written by 'replicate export'"
    )
    importing.add_argument("--out", default=DEFAULT_OUT, help=f"results folder to merge into (default ./{DEFAULT_OUT})")
    check = sub.add_parser(
        "check",
        help="check a results folder's integrity and runs without changing it "
        "(exit 0 when clean, 1 when it found problems)",
    )
    check.add_argument("out", help="results folder written by 'replicate run'")
    submit = sub.add_parser("submit", help="train one outside method on a result's runs into a result bundle")
    submit.add_argument("result", help="result id (e.g. fig-2.4)")
    submit.add_argument(
        "--method",
        required=True,
        metavar="MODULE:CLASS[@CONFIG.toml]",
        help="the outside Method (import path; a TOML file of its config's fields after @)",
    )
    submit.add_argument("--out", required=True, help="new or empty folder for the bundle (never overwritten)")
    submit.add_argument("--scale", choices=SCALES, default="quick", help="smoke, quick or paper (default quick)")
    submit.add_argument("--seeds", type=_positive_int, help="seeds per task (default: the spec's own count)")
    submit.add_argument(
        "--task",
        action="append",
        default=[],
        metavar="TASK_ID",
        help="only this task of the result (its full id); may repeat",
    )
    submit.add_argument(
        "--budget",
        type=_positive_int,
        help="train every task this long instead of the spec's budget (the open-budget track); a "
        "multiple of the tasks' evaluation interval",
    )
    submit.add_argument(
        "--jobs",
        type=_positive_int,
        default=os.cpu_count() or 1,
        help="parallel runs, one torch thread each (default: the number of cores)",
    )
    submit.add_argument("--device", default="cpu", help="torch device for the method: cpu (default) or cuda")
    verify = sub.add_parser("verify", help="check a result bundle against this installation and re-evaluate it")
    verify.add_argument("bundle", help="bundle folder written by 'replicate submit'")
    verify.add_argument(
        "--runs",
        choices=("first", "all"),
        default="first",
        help="first: the first seed of each task (default); all: every run",
    )
    leaderboard = sub.add_parser("leaderboard", help="static HTML (and Markdown) leaderboard of bundles and stores")
    leaderboard.add_argument("sources", nargs="+", help="result bundles and results folders")
    leaderboard.add_argument(
        "--out", required=True, help="folder for the pages (new, empty, or an earlier leaderboard)"
    )
    return parser


def resolve_target(target: str, specs: dict[str, Spec]) -> tuple[list[Spec], list[str]]:
    """The specs to run, and the planned (not implemented) results the target also covers."""
    planned = load_planned()
    groups = chapters(specs, planned)
    if target == "all":
        return list(specs.values()), sorted(planned)
    if target in groups:
        ids = groups[target]
        return [specs[i] for i in ids if i in specs], [i for i in ids if i not in specs]
    if target in specs:
        return [specs[target]], []
    if target in planned and planned[target].not_reproducible:
        raise UsageError(
            f"{target} is not reproducible in simulation ({planned[target].not_reproducible}); its simulated "
            f"counterpart is {planned[target].counterpart}"
        )
    if target in planned:
        where = f" (planned in issue {planned[target].issue})" if planned[target].issue else ""
        raise UsageError(f"{target} is not implemented yet{where}; implemented results: {sorted(specs)}")
    raise UsageError(
        f"unknown target {target!r}; valid: 'all', chapters {sorted(groups)}, results {sorted(specs)} "
        f"(planned, not yet runnable: {len(planned)}; see 'replicate list')"
    )


def _implemented(target: str, specs: dict[str, Spec]) -> list[Spec]:
    selected, not_implemented = resolve_target(target, specs)
    if not_implemented:
        print(f"Not implemented yet, so not planned: {', '.join(not_implemented)}")
    return selected


def _reference_text(reference: tuple[Counter[str], int] | None) -> str:
    """The committed reference runs of a result, e.g. "; reference runs: 20 quick (4 stale)"."""
    if reference is None:
        return "; no reference runs"
    scales, stale = reference
    counts = ", ".join(f"{count} {scale}" for scale, count in sorted(scales.items()))
    return f"; reference runs: {counts}" + (f" ({stale} stale: left out of verdicts)" if stale else "")


def command_list(specs: dict[str, Spec]) -> int:
    from .imports import reference_runs_per_result

    planned = load_planned()
    references = reference_runs_per_result()
    for chapter, ids in chapters(specs, planned).items():
        print(chapter)
        for result_id in ids:
            if result_id in specs:
                spec = specs[result_id]
                print(
                    f"  {result_id:<18} implemented  {spec.title} ({len(spec.variants)} variants, {spec.seeds} seeds"
                    f"{_reference_text(references.get(result_id))})"
                )
            elif planned[result_id].not_reproducible:
                result = planned[result_id]
                print(
                    f"  {result_id:<18} real robot   {result.title}: {result.not_reproducible}; simulated "
                    f"counterpart {result.counterpart}"
                )
            else:
                issue = f" [issue {planned[result_id].issue}]" if planned[result_id].issue else ""
                print(f"  {result_id:<18} planned      {planned[result_id].title}{issue}")
    return 0


def command_capabilities(specs: dict[str, Spec]) -> int:
    """What a method needs to run each implemented result (replication/preflight.py checks exactly these)."""
    print("result        budget unit  a method must provide               tasks (kind)")
    for spec in (specs[result_id] for ids in chapters(specs, {}).values() for result_id in ids):
        needed = list(dict.fromkeys(c for task in spec.tasks for c in needed_capabilities(spec, task)))
        tasks = ", ".join(f"{task.removeprefix('goalbench/')} ({task_kind(task)})" for task in spec.tasks)
        print(f"{spec.id:<13} {spec.budget_unit:<12} {', '.join(f'{c}()' for c in needed):<35} {tasks}")
    return 0


def _check_device(device: str) -> None:
    if device == "cpu":
        return
    import torch

    if device.startswith("cuda") and not torch.cuda.is_available():
        raise UsageError(f"--device {device}: no CUDA device is available here; use --device cpu")
    if not device.startswith("cuda"):
        raise UsageError(f"--device {device!r}: valid devices are cpu, cuda, cuda:N")


def _only_tasks(units: list[RunUnit], tasks: list[str], specs: list[Spec], scale: str) -> list[RunUnit]:
    """The units on ``tasks`` (full ids; the scale's variant of each is what runs)."""
    known = sorted({task for spec in specs for task in spec.tasks})
    unknown = [task for task in tasks if task not in known]
    if unknown:
        raise UsageError(f"--task {', '.join(unknown)}: not a task of the selected results; their tasks: {known}")
    wanted = {
        spec.task_for(task, scale, variant.key)
        for spec in specs
        for task in tasks
        if task in spec.tasks
        for variant in spec.variants
    }
    return [unit for unit in units if unit.task in wanted]


def _task_filter(tasks: list[str], specs: list[Spec], scale: str) -> plan.TaskFilter | None:
    """What ``--task`` keeps (see :func:`_only_tasks`, which refuses an unknown task); None without it."""
    if not tasks:
        return None
    return lambda units: _only_tasks(units, tasks, specs, scale)


def register_runs(store_root: str, units: list[RunUnit], planned: plan.Plan | None = None) -> list[RunUnit]:
    """Record every (spec, variant) membership, then return each distinct run once: results that plan the
    same run (Fig 2.4's and Table 2.1's ODAC) share it instead of training it twice. Creating the store
    first also stops on an incompatible one before any work starts. With ``planned``, each run keeps the estimate
    it was given before it first started (``replicate plan --check`` compares it with what the run took)."""
    store = Store(store_root)
    try:
        distinct: dict[str, RunUnit] = {}
        for unit in units:
            store.ensure_unit(unit)
            distinct.setdefault(unit.run_id, unit)
        if planned is not None:
            estimates = [(run_id, planned.estimates.get(run_id)) for run_id in distinct]
            store.note_estimates(
                {run_id: (e.seconds, e.label) for run_id, e in estimates if e is not None and e.seconds is not None}
            )
    finally:
        store.close()
    return list(distinct.values())


def command_run(args: argparse.Namespace, specs: dict[str, Spec]) -> int:
    selected, not_implemented = resolve_target(args.target, specs)
    _check_device(args.device)
    if args.address and args.backend != "ray":
        raise UsageError("--address is for --backend ray")
    if not_implemented:
        print(f"Not implemented yet, so not run: {', '.join(not_implemented)}")
    if not selected:
        print(f"{args.target}: no implemented results to run.")
        return 0
    outside = tuple(parse_outside_method(argument) for argument in args.method)
    problems = plan_mismatches(selected, args.scale, outside)
    if problems:
        raise UsageError("nothing was run: these methods do not fit these results\n  " + "\n  ".join(problems))

    def make_units(spec: Spec) -> list[RunUnit]:
        return plan_runs(
            spec,
            args.scale,
            args.seeds or spec.default_seeds(args.scale),
            extra_methods=outside,
            device=args.device,
            record=not args.no_recordings,
        )

    on_tasks = _task_filter(args.task, selected, args.scale)
    claim_ids = list(args.claim)
    if args.budget is not None and not claim_ids:
        claim_ids = _claims_within_budget(args, specs, selected, make_units, on_tasks)
        if not claim_ids:
            return 0
    if claim_ids:
        units = plan.units_for_claims(claim_ids, selected, specs, args.scale, make_units)
    else:
        units = [unit for spec in selected for unit in make_units(spec)]
    if on_tasks is not None:
        units = on_tasks(units)
    estimate = plan.run_estimate(args.target, units, args.scale, args.jobs, args.out, on_this_machine=not args.address)
    print("\n".join(estimate.lines))
    jobs = estimate.plan.jobs  # lowered where the runs would not fit in memory
    if args.budget is not None:  # checked once, before the start: a run that overruns its estimate is not stopped
        planned = units
        units, left_out = plan.within_budget(units, estimate.plan.estimates, estimate.plan.finished, args.budget)
        for line in left_out:
            print(f"not started (--budget {args.budget:g}): {line}")
        if left_out and all(unit.run_id in estimate.plan.finished for unit in units):
            claims, _ = plan.selected_claims(args.claim, selected, specs, args.scale, make_units, on_tasks)
            _say_nothing_fits(args, estimate.plan, planned, claims)
            return 0
    units = register_runs(args.out, units, estimate.plan)
    outcomes: Counter[str] = Counter()
    with progress_display(len(units)) as progress, plan.following(progress, units, specs, args.out):
        title = f"{args.target} ({args.scale})"
        bar = progress.add_task(f"{title}, {estimate.remaining(units, set())}", total=len(units))
        done: set[str] = set()

        def on_done(unit: RunUnit, outcome: str) -> None:
            outcomes[outcome] += 1
            done.add(unit.run_id)
            progress.update(bar, advance=1, description=f"{title}, {estimate.remaining(units, done)}")

        try:
            if args.backend == "ray":
                run_ray(units, args.out, jobs, on_done, args.address)
            else:
                run_local(units, args.out, jobs, on_done)
        except KeyboardInterrupt:
            print(
                "\nInterrupted: finished runs and checkpoints are kept; rerun the same command to resume.",
                file=sys.stderr,
            )
            return 130
    print("runs: " + ", ".join(f"{count} {outcome}" for outcome, count in sorted(outcomes.items())))
    if outcomes["busy"]:
        print("Some runs are being run by another replicate process on this folder; rerun to pick up what is left.")
    partial = in_progress_note(args.out)  # before the report: a run finishing meanwhile only makes it more complete
    folder = write_report(args.out, reference_records=args.reference_runs)
    if partial:
        print(partial)
    _print_verdicts(folder)
    return 0


def _claims_within_budget(
    args: argparse.Namespace,
    specs: dict[str, Spec],
    selected: list[Spec],
    make_units: Callable[[Spec], list[RunUnit]],
    on_tasks: plan.TaskFilter | None,
) -> list[str]:
    """The whole claims of the target that ``--budget`` settles, as 'replicate plan --budget' picks them, each claim
    left out printed with why; none: says so (and nothing starts)."""
    units = [unit for spec in selected for unit in make_units(spec)]
    units = on_tasks(units) if on_tasks else units
    estimate = plan.run_estimate(args.target, units, args.scale, args.jobs, args.out, on_this_machine=not args.address)
    whole = estimate.plan
    claims, outside = plan.selected_claims([], selected, specs, args.scale, make_units, on_tasks)
    chosen, left_out = plan.choose_claims(claims, plan.claims_cost(whole, claims), whole.finished, args.budget * 3600)
    for claim, why in [*left_out, *outside]:
        print(f"not started (--budget {args.budget:g}): {claim.claim_id} ({claim.spec_id}): {why}")
    if not chosen:
        print("\n".join(estimate.lines))
        _say_nothing_fits(args, whole, units, claims)
        return []
    print(f"--budget {args.budget:g} CPU-hours settles these whole claims: {', '.join(c.claim_id for c in chosen)}")
    return [claim.claim_id for claim in chosen]


def _say_nothing_fits(
    args: argparse.Namespace, planned: plan.Plan, units: list[RunUnit], claims: list[plan.ClaimCost]
) -> None:
    print(plan.nothing_fits(planned, units, claims, args.budget))
    print(
        f"'replicate plan {args.target} --scale {args.scale} --budget CPU_HOURS' shows the whole claims a budget settles."
    )


def _print_verdicts(folder: os.PathLike[str]) -> None:
    """The index's verdicts: per claim the user's (with the reference runs' beside them where the report has
    them), then how many claims only the reference runs judge, and the lost and pending seeds."""
    print(f"report: {os.path.join(folder, 'index.html')} (and index.md)")
    with open(os.path.join(folder, "index.md")) as handle:
        lines = handle.read().splitlines()
    header = next((line for line in lines if line.startswith("| result | scale | claim |")), "")
    names = [cell.strip() for cell in header.strip().strip("|").split("|")]
    reference_only = 0
    for line in lines:
        if not any(mark in line for mark in VERDICT_MARK.values()):
            continue
        cells = dict(zip(names, (cell.strip() for cell in line.strip().strip("|").split("|"))))
        result = cells["result"].partition("](")[0].removeprefix("[")  # the page's link: its text
        where = f"{result} {cells['scale']} {cells['claim']}"
        if "your runs: verdict" not in cells:  # no reference runs in this report
            print(f"  {where} {cells['verdict']} {cells['seeds per arm (lost)']}")
        elif cells["your runs: verdict"] == "no runs":
            reference_only += 1
        else:
            beside = cells["reference runs: verdict"]
            if beside != "no runs":
                beside += f" {cells['reference runs: seeds per arm (lost)']}"
            print(
                f"  {where} {cells['your runs: verdict']} {cells['your runs: seeds per arm (lost)']} "
                f"(reference runs: {beside})"
            )
    if reference_only:
        print(f"  {reference_only} more claims have only goalbench's reference runs: their verdicts are in the report")
    if "## Lost and pending seeds" in lines:
        print("lost and pending seeds (counted in every verdict above):")
        for line in lines[lines.index("## Lost and pending seeds") + 4 :]:
            if not line.startswith("|"):
                break
            print("  " + " ".join(cell.strip() for cell in line.strip().strip("|").split("|")))


def command_export(store_root: str, folder: str, fmt: str = "json") -> int:
    """JSON records (one ``<run_id>.json`` per finished run) or CSV/Parquet tables; a file already there is kept,
    and one that differs is refused (:mod:`goalbench.replication.exports`)."""
    print(export_store(store_root, folder, fmt))
    return 0


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    specs = load_specs()
    if argv and argv[0] not in SUBCOMMANDS and not argv[0].startswith("-"):
        argv.insert(0, "run")
    parser = build_parser(specs)
    args = parser.parse_args(argv)
    try:
        if args.command == "list":
            return command_capabilities(specs) if args.capabilities else command_list(specs)
        if args.command == "report":
            folder = write_report(args.out, report_folder(args.out, args.report_dir), args.reference_runs)
            _print_verdicts(folder)
            return 0
        if args.command == "run":
            return command_run(args, specs)
        if args.command == "plan":
            selected = _implemented(args.target, specs)
            return plan.command_plan(args, specs, selected, _task_filter(args.task, selected, args.scale))
        if args.command == "export":
            return command_export(args.out, args.to, args.format)
        if args.command == "import":
            from .imports import import_records

            print(import_records(args.records, args.out))
            return 0
        if args.command == "check":
            return command_check(args.out)
        if args.command == "submit":
            from .bundles import command_submit

            _check_device(args.device)
            return command_submit(args, specs)
        if args.command == "verify":
            from .bundles import command_verify

            return command_verify(args.bundle, args.runs)
        if args.command == "leaderboard":
            from .leaderboard import command_leaderboard

            return command_leaderboard(args.sources, args.out, specs)
    except (UsageError, MethodNotFound, StoreError, ClusterError) as error:
        print(f"replicate: error: {error}", file=sys.stderr)
        return 2
    parser.print_help()
    return 2


if __name__ == "__main__":
    sys.exit(main())
