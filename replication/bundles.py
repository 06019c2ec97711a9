"""Result bundles: one outside method's runs of one thesis result, in a folder that travels and can be checked.

    replicate submit fig-2.4 --method mymethods:MyMethod --out my-bundle --scale quick
    replicate verify my-bundle                 (the first run of each task; --runs all for every run)

``submit`` trains the result's runs for that one method only (not the spec's own variants), at the spec's budget
or an open one (``--budget``), and writes the folder::

    manifest.json                    what, how, where: below
    config.toml                      the method's config file, when --method named one
    runs/<run_id>/run.json           the run's record as ``replicate export`` writes it: identity, resolved config,
                                     provenance and every scalar curve (training diagnostics and evaluations)
    runs/<run_id>/evaluations.json   every evaluation's per-episode values of every metric (``per_episode/*``)
    runs/<run_id>/final_state.pkl    the method's ``state_dict()`` at the budget, the state the final metrics are of

The manifest holds the result, scale, budget per task and its unit, the method's import path, its config (the
overrides and the resolved config per task), a sha256 of its code (``code.what`` says which files), goalbench's
version and git commit, the package versions, a physics fingerprint of every task run
(:mod:`goalbench.benchmark.fingerprint`), every protocol's id, version and content hash, the seeds, every run's
final evaluation metrics, and the sha256 of every other file of the bundle.

``verify`` refuses a bundle whose files, protocols or physics differ from this installation, then rebuilds the
method from the bundled config and seed, loads its final state and runs the task's fixed evaluator once: the
evaluators are deterministic given the state, so the metrics must equal the bundle's within
``RELATIVE_TOLERANCE``.

A final state is a pickle, and unpickling runs code: verify bundles from people you trust.
"""

from __future__ import annotations

import argparse
import hashlib
import inspect
import json
import math
import pickle
import shlex
import shutil
import sys
from dataclasses import replace
from datetime import UTC, datetime
from importlib import metadata
from pathlib import Path
from typing import Any

from ..benchmark.fingerprint import compare as compare_fingerprints
from ..benchmark.fingerprint import fingerprint
from ..benchmark.interfaces import Method, MethodVariant, make_config
from ..benchmark.protocol import ProtocolHashMismatch
from ..benchmark.registry import PROTOCOLS, OutsideMethod, load_method, parse_outside_method, protocol_for
from .executors import progress_display, run_local
from .preflight import plan_mismatches
from .runner import RunUnit, git_commit, package_versions, plan_runs
from .spec import Spec
from .store import Store, StoreError

BUNDLE_FORMAT = 1
MANIFEST = "manifest.json"
WORK = ".submit-work"  # the store submit trains into, inside the bundle folder until the bundle is written
RELATIVE_TOLERANCE = 1e-6  # re-evaluated metrics against the bundle's (the evaluators are deterministic)
ABSOLUTE_TOLERANCE = 1e-12  # for metrics that are 0
MANIFEST_KEYS = (
    "bundle_format",
    "result",
    "scale",
    "budget_unit",
    "budgets",
    "method",
    "code",
    "goalbench",
    "packages",
    "fingerprints",
    "protocols",
    "seeds",
    "runs",
    "files",
)


class BundleError(StoreError):
    """A bundle (or a submit) that cannot be used as asked: said in one line, no traceback."""


def sha256_file(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def method_code(cls: type[Method] | MethodVariant) -> dict[str, Any]:
    """sha256 over the method's source: its module's file and, when the module is in a package, every .py file of
    that package (subpackages included), each hashed and listed by its path within the package."""
    module = sys.modules[cls.__module__]
    source = inspect.getsourcefile(module) or module.__file__
    assert source is not None, f"{cls.__module__} is loaded from a file"
    path = Path(source).resolve()
    package = module.__package__ or ""
    if package:
        package_file = getattr(sys.modules.get(package), "__file__", None)
        root = Path(package_file).resolve().parent if package_file else path.parent
        files = sorted(p for p in root.rglob("*.py") if "__pycache__" not in p.parts)
        what = (
            f"every .py file of package {package} (its folder {root.name}/ and subfolders), which holds "
            f"{cls.__module__}"
        )
    else:
        root, files = path.parent, [path]
        what = f"the file of the top-level module {cls.__module__} ({path.name})"
    entries = {p.relative_to(root).as_posix(): sha256_file(p) for p in files}
    listing = "".join(f"{digest}  {name}\n" for name, digest in sorted(entries.items()))
    return {
        "sha256": hashlib.sha256(listing.encode()).hexdigest(),
        "what": what,
        "module": cls.__module__,
        "files": entries,
    }


def protocol_record(task_id: str) -> dict[str, Any]:
    protocol = protocol_for(task_id)
    return {
        "id": protocol.protocol_id,
        "version": protocol.version,
        "class": PROTOCOLS[task_id],
        "content_hash": protocol.content_hash(),
    }


def _json_number(value: float) -> float | None:
    return None if value is None or not math.isfinite(value) else float(value)


def _write_json(path: Path, payload: Any) -> None:
    path.write_text(json.dumps(payload, indent=1, sort_keys=True, allow_nan=False) + "\n")


# -- submit ---------------------------------------------------------------------------------------------


def _result(result_id: str, specs: dict[str, Spec]) -> Spec:
    if result_id not in specs:
        raise BundleError(
            f"unknown result {result_id!r}: a bundle is of one implemented result; implemented results: {sorted(specs)}"
        )
    return specs[result_id]


def _check_out(out: Path) -> None:
    """An empty or new folder, or one an interrupted submit left (its work store, nothing else but runs/)."""
    if out.exists() and not out.is_dir():
        raise BundleError(f"--out {out} is a file; give a new or empty folder for the bundle")
    if (out / MANIFEST).exists():
        raise BundleError(
            f"--out {out} already holds a bundle ({MANIFEST}); a bundle is never overwritten: choose another --out"
        )
    entries = {entry.name for entry in out.iterdir()} if out.exists() else set()
    if entries and not (WORK in entries and entries <= {WORK, "runs"}):
        raise BundleError(
            f"--out {out} is not empty ({len(entries)} entries); refusing to write a bundle into it "
            "(choose a new or empty folder)"
        )


def _only_tasks(units: list[RunUnit], spec: Spec, scale: str, key: str, tasks: list[str]) -> list[RunUnit]:
    unknown = [task for task in tasks if task not in spec.tasks]
    if unknown:
        raise BundleError(f"--task {', '.join(unknown)}: not a task of {spec.id}; its tasks: {list(spec.tasks)}")
    wanted = {spec.task_for(task, scale, key) for task in tasks}
    return [unit for unit in units if unit.task in wanted] if tasks else units


def _with_budget(units: list[RunUnit], budget: int | None) -> list[RunUnit]:
    """The units at an open budget: evaluations stay on the spec's grid, so it must be a multiple of it."""
    if budget is None:
        return units
    misfits = sorted({f"{unit.task} evaluates every {unit.eval_every}" for unit in units if budget % unit.eval_every})
    if misfits:
        raise BundleError(
            f"--budget {budget} must be a multiple of every task's evaluation interval at this scale "
            f"({'; '.join(misfits)})"
        )
    return [replace(unit, budget=budget) for unit in units]


def command_submit(args: argparse.Namespace, specs: dict[str, Spec]) -> int:
    spec = _result(args.result, specs)
    out = Path(args.out)
    _check_out(out)
    outside = parse_outside_method(args.method)
    problems = plan_mismatches([spec], args.scale, (outside,))
    if problems:
        raise BundleError("nothing was run: the method does not fit this result: " + "; ".join(problems))
    seeds = args.seeds or spec.default_seeds(args.scale)
    units = [
        unit
        for unit in plan_runs(spec, args.scale, seeds, extra_methods=(outside,), device=args.device, record=False)
        if unit.variant == outside.key
    ]
    units = _with_budget(_only_tasks(units, spec, args.scale, outside.key, args.task), args.budget)
    units = [replace(unit, keep_final_state=True) for unit in units]
    work = out / WORK
    outcomes: list[str] = []
    with progress_display(len(units)) as progress:
        bar = progress.add_task(f"submit {spec.id} ({args.scale}, {outside.key})", total=len(units))
        try:
            run_local(
                units, str(work), args.jobs, lambda unit, outcome: (outcomes.append(outcome), progress.advance(bar))
            )
        except KeyboardInterrupt:
            print(
                f"\nInterrupted: finished runs and checkpoints are kept in {work}; rerun the same command to resume.",
                file=sys.stderr,
            )
            return 130
    if "busy" in outcomes:
        raise BundleError(f"another process is training runs of {work}; rerun when it is done")
    manifest = write_bundle(
        out, work, spec, args.scale, outside, units, command=_command_line(args), device=args.device
    )
    shutil.rmtree(work)
    failed = [run for run in manifest["runs"] if run["status"] != "finished"]
    print(
        f"submit: {len(manifest['runs']) - len(failed)} runs finished, {len(failed)} failed; bundle {out} "
        f"({len(manifest['files'])} files, manifest {MANIFEST})"
    )
    for run in failed:
        print(f"  lost: run {run['run_id']} ({run['task']}, seed {run['seed']}): {run['error']}")
    print(f"check it with: replicate verify {shlex.quote(str(out))}")
    return 0


def _command_line(args: argparse.Namespace) -> str:
    words = ["replicate", "submit", args.result, "--method", args.method, "--scale", args.scale]
    words += ["--seeds", str(args.seeds)] if args.seeds else []
    words += [word for task in args.task for word in ("--task", task)]
    words += ["--budget", str(args.budget)] if args.budget else []
    return shlex.join(words)


def _final_metrics(store: Store, run_id: str, budget: int) -> dict[str, float | None]:
    """Every ``eval/`` metric at the run's budget (its last evaluation)."""
    metrics = {}
    for name in store.curve_names(run_id):
        if name.startswith("eval/"):
            steps, values = store.curve(run_id, name)
            at = [value for step, value in zip(steps, values) if step == budget]
            if at:
                metrics[name] = _json_number(at[0])
    return metrics


def _per_episode(store: Store, run_id: str) -> dict[str, Any]:
    names = [name for name in store.artifact_names(run_id) if name.startswith("per_episode/")]
    evaluations: dict[int, dict[str, list[float | None]]] = {}
    for name in names:
        for step in store.artifact_steps(run_id, name):
            found = store.artifact(run_id, name, step)
            assert found is not None, "a step that artifact_steps lists"
            _, array = found
            evaluations.setdefault(step, {})[name.removeprefix("per_episode/")] = [
                _json_number(value) for value in array.astype(float).ravel()
            ]
    return {
        "run_id": run_id,
        "what": "per evaluation step, each metric's value in every test episode (None: NaN)",
        "evaluations": [{"step": step, "per_episode": evaluations[step]} for step in sorted(evaluations)],
    }


def write_bundle(
    out: Path,
    work: str | Path,
    spec: Spec,
    scale: str,
    outside: OutsideMethod,
    units: list[RunUnit],
    *,
    command: str,
    device: str,
) -> dict[str, Any]:
    """Write the bundle of ``units`` (trained in the store ``work``) into ``out``; the manifest last, so a folder
    without one is an unfinished bundle."""
    cls = load_method(outside.path)
    spec_task = {spec.task_for(task, scale, outside.key): task for task in spec.tasks}
    if (out / "runs").exists():  # left by an interrupted submit: written again
        shutil.rmtree(out / "runs")
    files: dict[str, str] = {}
    if outside.config_file:
        shutil.copyfile(outside.config_file, out / "config.toml")
        files["config.toml"] = sha256_file(out / "config.toml")
    runs, budgets, configs, left_out = [], {}, {}, set()
    store = Store(work, create=False)
    try:
        for unit in units:
            record = store.run(unit.run_id)
            settings = spec.scales[scale].budget_for(spec_task[unit.task])
            track = "spec budget" if unit.budget == settings.budget else "open budget"
            budgets[spec_task[unit.task]] = {
                "task": unit.task,
                "budget": unit.budget,
                "eval_every": unit.eval_every,
                "checkpoint_every": unit.checkpoint_every,
                "spec_budget": settings.budget,
                "track": track,
            }
            configs[unit.task] = unit.config
            entry = {
                "run_id": unit.run_id,
                "task": unit.task,
                "spec_task": spec_task[unit.task],
                "seed": unit.seed,
                "budget": unit.budget,
                "config": unit.config,
                "status": record.status,
                "error": record.error,
                "wall_time_s": record.wall_time_s,
                "protocol": record.protocol,
            }
            if record.status == "finished":
                final = store.final_state_path(unit.run_id)
                if not final.exists():
                    raise BundleError(f"run {unit.run_id} finished without its final state ({final} is missing)")
                folder = out / "runs" / unit.run_id
                folder.mkdir(parents=True)
                _write_json(folder / "run.json", store.export_run(unit.run_id))
                _write_json(folder / "evaluations.json", _per_episode(store, unit.run_id))
                shutil.copyfile(final, folder / "final_state.pkl")
                entry["files"] = {
                    kind: f"runs/{unit.run_id}/{name}"
                    for kind, name in (
                        ("record", "run.json"),
                        ("evaluations", "evaluations.json"),
                        ("final_state", "final_state.pkl"),
                    )
                }
                files.update({name: sha256_file(out / name) for name in entry["files"].values()})
                entry["final_metrics"] = _final_metrics(store, unit.run_id, unit.budget)
                left_out.update(
                    name for name in store.artifact_names(unit.run_id) if not name.startswith("per_episode/")
                )
            runs.append(entry)
    finally:
        store.close()
    tasks = sorted(configs)
    manifest = {
        "bundle_format": BUNDLE_FORMAT,
        "created_at": datetime.now(UTC).isoformat(timespec="seconds"),
        "command": command,
        "result": {"id": spec.id, "title": spec.title, "source": spec.source},
        "scale": scale,
        "budget_unit": spec.budget_unit,
        "budgets": budgets,
        "method": {
            "path": outside.path,
            "key": outside.key,
            # A MethodVariant is data: the name it is declared under.
            "class": cls.__qualname__ if isinstance(cls, type) else outside.path.rpartition(":")[2],
            "name": cls.name,
            "config_file": Path(outside.config_file).name if outside.config_file else None,
            "config_overrides": outside.config,
            "config_resolved": configs,
        },
        "code": method_code(cls),
        "goalbench": {"version": metadata.version("goalbench"), "git_commit": git_commit()},
        "packages": package_versions(),
        "device": device,
        "fingerprints": {task: fingerprint(task) for task in tasks},
        "protocols": {task: protocol_record(task) for task in tasks},
        "seeds": sorted({unit.seed for unit in units}),
        "artifacts_left_out": sorted(left_out),
        "runs": runs,
        "files": files,
    }
    temporary = out / (MANIFEST + ".tmp")
    _write_json(temporary, manifest)
    temporary.replace(out / MANIFEST)
    return manifest


# -- reading and checking a bundle ---------------------------------------------------------------------


def read_manifest(folder: str | Path) -> dict[str, Any]:
    """The bundle's manifest, checked for shape (not yet against this installation)."""
    folder = Path(folder)
    path = folder / MANIFEST
    if not folder.is_dir():
        raise BundleError(f"{folder}: no such bundle folder")
    if not path.is_file():
        raise BundleError(f"{folder} holds no {MANIFEST}: not a result bundle (or an unfinished one)")
    try:
        manifest = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as error:
        raise BundleError(f"{path}: damaged manifest, not readable JSON ({error})") from None
    if not isinstance(manifest, dict):
        raise BundleError(f"{path}: damaged manifest, not a JSON object")
    missing = [key for key in MANIFEST_KEYS if key not in manifest]
    if missing:
        raise BundleError(f"{path}: damaged manifest, missing {', '.join(missing)}")
    shapes = {
        "result": dict,
        "budgets": dict,
        "method": dict,
        "code": dict,
        "goalbench": dict,
        "packages": dict,
        "fingerprints": dict,
        "protocols": dict,
        "seeds": list,
        "runs": list,
        "files": dict,
    }
    malformed = [key for key, kind in shapes.items() if not isinstance(manifest[key], kind)]
    if malformed or not all(isinstance(record, dict) for record in manifest["protocols"].values()):
        raise BundleError(f"{path}: damaged manifest, malformed {', '.join(malformed) or 'protocols'}")
    absent = [
        f"{outer}.{inner}"
        for outer, inner in (("result", "id"), ("method", "path"), ("method", "key"), ("code", "sha256"))
        if inner not in manifest[outer]
    ]
    if absent:
        raise BundleError(f"{path}: damaged manifest, missing {', '.join(absent)}")
    if manifest["bundle_format"] != BUNDLE_FORMAT:
        raise BundleError(
            f"{path}: bundle format {manifest['bundle_format']!r}; this goalbench reads format {BUNDLE_FORMAT}"
        )
    try:
        for run in manifest["runs"]:
            for name in run.get("files", {}).values():
                if name not in manifest["files"]:
                    raise BundleError(f"{path}: damaged manifest, run {run['run_id']}'s file {name} has no sha256")
    except (TypeError, KeyError, AttributeError) as error:
        raise BundleError(f"{path}: damaged manifest, malformed runs ({type(error).__name__}: {error})") from None
    return manifest


def check_files(folder: str | Path, manifest: dict[str, Any]) -> None:
    """Every file the manifest lists is there with its sha256."""
    folder = Path(folder)
    problems = []
    for name, expected in sorted(manifest["files"].items()):
        relative = Path(name)
        if relative.is_absolute() or ".." in relative.parts:
            raise BundleError(f"{folder / MANIFEST}: damaged manifest, file {name!r} lies outside the bundle")
        if not (folder / relative).is_file():
            problems.append(f"file {name} is missing")
            continue
        found = sha256_file(folder / relative)
        if found != expected:
            problems.append(
                f"file {name} has sha256 {found[:16]}, the manifest expects {str(expected)[:16]} (it "
                "changed after the bundle was written)"
            )
    if problems:
        raise BundleError(f"bundle {folder} is damaged: " + "; ".join(problems))


def installation_problems(manifest: dict[str, Any]) -> list[str]:
    """What of the bundle's evaluators and physics differs from this installation's, in words."""
    problems = []
    for task, recorded in sorted(manifest["protocols"].items()):
        if task not in PROTOCOLS:
            problems.append(f"{task}: this installation has no evaluator for the task")
            continue
        current = protocol_record(task)
        for field, label in (
            ("id", "protocol id"),
            ("version", "protocol version"),
            ("class", "evaluator class"),
            ("content_hash", "protocol content hash"),
        ):
            if recorded.get(field) != current[field]:
                problems.append(
                    f"{task}: the bundle's {label} is {recorded.get(field)!r}, this installation expects "
                    f"{current[field]!r}"
                )
        try:
            protocol_for(task).verify()
        except ProtocolHashMismatch as error:
            problems.append(f"{task}: this installation's own evaluator refuses to run: {error}")
    for task in sorted({run["task"] for run in manifest["runs"]} - set(manifest["fingerprints"])):
        problems.append(f"{task}: the bundle has no physics fingerprint of the task")
    for task, recorded in sorted(manifest["fingerprints"].items()):
        if task not in PROTOCOLS:
            continue
        difference = compare_fingerprints(recorded if isinstance(recorded, dict) else {}, fingerprint(task))
        if difference:
            problems.append(f"physics fingerprint of {difference}")
    return problems


def load_bundle(folder: str | Path) -> dict[str, Any]:
    """The manifest of a bundle whose files are intact (its installation checks are :func:`installation_problems`)."""
    manifest = read_manifest(folder)
    check_files(folder, manifest)
    return manifest


# -- verify ---------------------------------------------------------------------------------------------


def _notes(manifest: dict[str, Any], cls: type[Method] | MethodVariant) -> list[str]:
    """Differences that do not stop a re-evaluation but are worth knowing."""
    notes = []
    code = method_code(cls)
    if code["sha256"] != manifest["code"].get("sha256"):
        notes.append(
            f"the method's code here ({code['what']}) has sha256 {code['sha256'][:16]}, the bundle's "
            f"{str(manifest['code'].get('sha256'))[:16]}: the re-evaluation uses the code installed here"
        )
    here = package_versions()
    changed = [
        f"{name} {version} (bundle {manifest['packages'].get(name)})"
        for name, version in sorted(here.items())
        if manifest["packages"].get(name) != version
    ]
    if changed:
        notes.append("package versions differ from the bundle's: " + ", ".join(changed))
    return notes


def _same(recorded: float | None, value: float) -> bool:
    if recorded is None or not math.isfinite(value):
        return recorded is None and not math.isfinite(value)
    return math.isclose(recorded, value, rel_tol=RELATIVE_TOLERANCE, abs_tol=ABSOLUTE_TOLERANCE)


def reevaluate(
    folder: Path, manifest: dict[str, Any], run: dict[str, Any], cls: type[Method] | MethodVariant
) -> dict[str, float]:
    """The run's final state evaluated by this installation's fixed evaluator of its task: ``eval/`` metrics."""
    path = folder / run["files"]["final_state"]
    try:
        with open(path, "rb") as handle:
            state = pickle.load(handle)
    except Exception as error:  # any unpickling failure: a class that moved, a truncated file
        raise BundleError(f"{path}: cannot load the final state ({type(error).__name__}: {error})") from None
    method = cls(run["task"], make_config(cls.config_class, run["config"]), seed=run["seed"], device="cpu")
    try:
        method.load_state_dict(state)
        result = protocol_for(run["task"]).evaluate(method)
    finally:
        method.close()
    return {f"eval/{name}": float(value) for name, value in result.metrics.items()}


def select_runs(manifest: dict[str, Any], which: str) -> list[dict[str, Any]]:
    finished = [run for run in manifest["runs"] if run["status"] == "finished"]
    if which == "all":
        return finished
    first: dict[str, dict[str, Any]] = {}
    for run in sorted(finished, key=lambda run: run["seed"]):
        first.setdefault(run["task"], run)
    return [first[task] for task in sorted(first)]


def command_verify(bundle: str, which: str = "first") -> int:
    folder = Path(bundle)
    manifest = load_bundle(folder)
    problems = installation_problems(manifest)
    if problems:
        raise BundleError(
            f"bundle {folder} does not match this installation, so it was not re-evaluated: " + "; ".join(problems)
        )
    cls = load_method(manifest["method"]["path"])
    for note in _notes(manifest, cls):
        print(f"note: {note}")
    runs = select_runs(manifest, which)
    lost = [run for run in manifest["runs"] if run["status"] != "finished"]
    print(
        f"verify: {manifest['result']['id']} ({manifest['scale']}), {manifest['method']['key']}: re-evaluating "
        f"{len(runs)} of {len(manifest['runs'])} runs" + (f" ({len(lost)} lost in training)" if lost else "")
    )
    header = ("run", "task", "seed", "metrics", "largest rel. diff", "verdict")
    rows, mismatches = [], []
    for run in runs:
        metrics = reevaluate(folder, manifest, run, cls)
        recorded = run.get("final_metrics", {})
        names = sorted(set(recorded) | set(metrics))
        differing = [
            name
            for name in names
            if name not in recorded or name not in metrics or not _same(recorded[name], metrics[name])
        ]
        largest = max(
            (
                abs(metrics[name] - recorded[name]) / max(abs(recorded[name]), ABSOLUTE_TOLERANCE)
                for name in names
                if name in metrics and recorded.get(name) is not None and math.isfinite(metrics[name])
            ),
            default=0.0,
        )
        rows.append(
            (
                run["run_id"],
                run["task"],
                str(run["seed"]),
                str(len(names)),
                f"{largest:.2g}",
                "MISMATCH" if differing else "match",
            )
        )
        mismatches += [
            f"run {run['run_id']} {name}: bundle {recorded.get(name, 'absent')}, re-evaluated "
            f"{metrics.get(name, 'absent')}"
            for name in differing
        ]
    widths = [max(len(row[i]) for row in [header, *rows]) for i in range(len(header))]
    for row in [header, *rows]:
        print("  " + "  ".join(cell.ljust(width) for cell, width in zip(row, widths)))
    if mismatches:
        print(
            f"verify: {len(mismatches)} metric(s) differ from the bundle's beyond relative {RELATIVE_TOLERANCE:g}:",
            file=sys.stderr,
        )
        for line in mismatches:
            print(f"  {line}", file=sys.stderr)
        return 1
    print(
        f"verify: every re-evaluated metric equals the bundle's within relative {RELATIVE_TOLERANCE:g} (the "
        "evaluators are deterministic given the state)"
    )
    return 0
