"""``replicate import DIR --out STORE``: exported run records (``replicate export``, e.g. ``results/runs``) into a store.

Every record is checked before anything is written, and one bad record stops the whole import (nothing is
written, every problem is listed). A record is refused when it is not a whole record, when its ``content_hash`` is
not the hash of its content (:func:`goalbench.replication.exports.content_hash`: it was edited or damaged), when
its protocol or protocol hash is not what this installation's registry evaluates the task with (its numbers would
not mean the same thing), when the physics fingerprint it carries is not this installation's physics of the task
(:func:`goalbench.benchmark.fingerprint.compare`), and when it was made under a behaviour version newer than its
method declares here. A record of a run the store already holds is accepted only when the stored run is the same
finished run (same config, provenance and curves): then only memberships it lacks are added, so importing twice
changes nothing, and a stored run is never replaced. Records made under an older behaviour version than their
method declares now are imported and stay stale: shown as such, left out of verdicts. A record made before runs
measured their peak memory lacks ``peak_rss_mb`` and imports as unmeasured; one made before runs measured their
time per evaluated step lacks ``timings``.
"""

from __future__ import annotations

import json
import os
from collections import Counter
from importlib import resources
from pathlib import Path
from typing import Any

from ..benchmark.fingerprint import compare as compare_fingerprints
from ..benchmark.fingerprint import fingerprint
from ..benchmark.registry import MethodNotFound, protocol_for
from ..benchmark.registry import behaviour_version as declared_behaviour_version
from .exports import content_hash
from .store import SCHEMA_VERSION, Store, StoreError


def reference_records_folder() -> Path:
    """``results/runs``: goalbench's committed reference runs."""
    return Path(str(resources.files("goalbench.results").joinpath("runs")))


def reference_runs_per_result(folder: str | os.PathLike[str] | None = None) -> dict[str, tuple[Counter[str], int]]:
    """Per result id, the reference records that belong to it (how many at each scale) and how many of them are
    stale (an older behaviour version than their method declares now). Read as they are, not checked: ``replicate
    import`` checks them."""
    root = reference_records_folder() if folder is None else Path(folder)
    found: dict[str, tuple[Counter[str], int]] = {}
    for path in sorted(root.glob("*.json")) if root.is_dir() else []:
        record = json.loads(path.read_text())
        declared = installation_version(record["method"])
        stale = isinstance(declared, int) and record.get("behaviour_version", 1) < declared
        for spec_id in sorted({spec_id for spec_id, _ in record["members"]}):
            scales, stale_count = found.get(spec_id, (Counter(), 0))
            scales[record["scale"]] += 1
            found[spec_id] = (scales, stale_count + stale)
    return found


def installation_version(method: str) -> int | str:
    """The behaviour version ``method`` declares here, or why it cannot be loaded."""
    try:
        return declared_behaviour_version(method)
    except MethodNotFound as error:
        return f"its method cannot be loaded here ({error})"


# Each record field and the JSON type it must have (an int is also a float where a float is wanted).
RECORD_FIELDS: dict[str, type | tuple[type, ...]] = {
    "schema": int,
    "run_id": str,
    "method": str,
    "task": str,
    "seed": int,
    "scale": str,
    "budget": int,
    "config": dict,
    "members": list,
    "protocol": str,
    "protocol_hash": str,
    "versions": dict,
    "git_commit": (str, type(None)),
    "host": (str, type(None)),
    "wall_time_s": (int, float),
    "behaviour_version": int,
    "curves": dict,
    "arrays_left_out": int,
    "fingerprint": dict,
    "content_hash": str,
}
# Fields a record may lack (absent: not measured; records made before runs measured them lack them), and their types.
OPTIONAL_FIELDS: dict[str, type | tuple[type, ...]] = {
    "peak_rss_mb": (int, float),
    "estimated_s": (int, float),
    "estimate_source": str,
    "timings": list,
}
# What must agree between a record and the stored run of the same id (memberships may grow; arrays are not imported).
_COMPARED = [
    name
    for name in [*RECORD_FIELDS, *OPTIONAL_FIELDS]
    if name not in ("members", "arrays_left_out", "fingerprint", "content_hash")
]


class _Installation:
    """What this installation evaluates and simulates, looked up once per task and method."""

    def __init__(self) -> None:
        self._protocols: dict[str, tuple[str, str | None] | str] = {}
        self._fingerprints: dict[str, dict[str, Any]] = {}
        self._behaviours: dict[str, int | str] = {}

    def protocol(self, task: str) -> tuple[str, str | None] | str:
        """(protocol id, its registered hash), or why the task has none."""
        if task not in self._protocols:
            try:
                protocol = protocol_for(task)
                self._protocols[task] = (protocol.protocol_id, protocol.stored_hash())
            except ValueError as error:  # the registry's message names the tasks that have one
                self._protocols[task] = str(error)
        return self._protocols[task]

    def fingerprint(self, task: str) -> dict[str, Any]:
        if task not in self._fingerprints:
            self._fingerprints[task] = fingerprint(task)
        return self._fingerprints[task]

    def behaviour_version(self, method: str) -> int | str:
        """The version the method declares now, or why it cannot be loaded."""
        if method not in self._behaviours:
            self._behaviours[method] = installation_version(method)
        return self._behaviours[method]


def _shape_problems(record: Any) -> list[str]:
    if not isinstance(record, dict):
        return [f"it holds a JSON {type(record).__name__}, not a run record (an object with {list(RECORD_FIELDS)})"]
    missing = [name for name in RECORD_FIELDS if name not in record]
    if missing:
        hint = (
            " (exported before records carried a content hash: export it again)" if missing == ["content_hash"] else ""
        )
        return [f"it lacks the fields {missing}{hint}; a run record has {list(RECORD_FIELDS)}"]
    typed = {**RECORD_FIELDS, **{name: kind for name, kind in OPTIONAL_FIELDS.items() if name in record}}
    problems = [
        f"its {name} is a {type(record[name]).__name__}, it must be a "
        + " or ".join(t.__name__ for t in (kind if isinstance(kind, tuple) else (kind,)))
        + (" (or the field left out)" if name in OPTIONAL_FIELDS else "")
        for name, kind in typed.items()
        if not isinstance(record[name], kind) or (isinstance(record[name], bool) and kind is int)
    ]
    if not problems and not all(
        isinstance(member, list) and len(member) == 2 and all(isinstance(part, str) for part in member)
        for member in record["members"]
    ):
        problems.append("its members must be [spec id, variant] pairs of strings")
    if not problems and not all(
        isinstance(points, list)
        and all(
            isinstance(point, list)
            and len(point) == 2
            and isinstance(point[0], int)
            and (point[1] is None or isinstance(point[1], (int, float)))
            for point in points
        )
        for points in record["curves"].values()
    ):
        problems.append("its curves must map each metric to [step, value or null] pairs")
    if not problems and not all(_is_timing(row) for row in record.get("timings", [])):
        problems.append("its timings must be [step, wall seconds, CPU seconds or null] triples")
    return problems


def _is_timing(row: Any) -> bool:
    def number(value: Any) -> bool:
        return isinstance(value, (int, float)) and not isinstance(value, bool)

    return (
        isinstance(row, list)
        and len(row) == 3
        and isinstance(row[0], int)
        and number(row[1])
        and (row[2] is None or number(row[2]))
    )


def _record_problems(record: dict[str, Any], installation: _Installation) -> list[str]:
    """Why this installation cannot take the (well-formed) record as it is; nothing when it can."""
    if record["schema"] != SCHEMA_VERSION:
        return [f"it was written with record schema {record['schema']}; this goalbench reads schema {SCHEMA_VERSION}"]
    computed = content_hash(record)
    if computed != record["content_hash"]:
        return [
            f"its content_hash {record['content_hash'][:16]} does not match its content (which hashes to "
            f"{computed[:16]}): the record was edited or damaged after export; export it again from its store"
        ]
    problems = []
    protocol = installation.protocol(record["task"])
    if isinstance(protocol, str):
        problems.append(protocol)
    elif (record["protocol"], record["protocol_hash"]) != protocol:
        problems.append(
            f"it was evaluated with protocol {record['protocol']} (hash {record['protocol_hash'][:16]}); this "
            f"installation evaluates {record['task']} with {protocol[0]} (hash {(protocol[1] or 'none')[:16]}), "
            "so its numbers do not mean the same"
        )
    if not problems:
        difference = compare_fingerprints(record["fingerprint"], installation.fingerprint(record["task"]))
        if difference:
            problems.append(f"its task fingerprint is not this installation's physics: {difference}")
    declared = installation.behaviour_version(record["method"])
    if isinstance(declared, str):
        problems.append(declared)
    elif record["behaviour_version"] > declared:
        problems.append(
            f"it was made under behaviour version {record['behaviour_version']} of {record['method']}, which "
            f"declares version {declared} here (a newer goalbench made it); valid: version {declared} or older"
        )
    return problems


def _read_records(folder: Path) -> tuple[list[tuple[Path, dict[str, Any]]], list[str]]:
    if not folder.is_dir():
        raise StoreError(f"{folder} is not a folder of run records (replicate export STORE --to DIR writes one)")
    records, problems = [], []
    for path in sorted(folder.glob("*.json")):
        try:
            record = json.loads(path.read_text())
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as error:
            problems.append(f"{path.name}: not a readable JSON record ({error})")
            continue
        shape = _shape_problems(record)
        if not shape and path.name != f"{record['run_id']}.json":
            shape = [f"it holds run {record['run_id']}; a record's file is named <run id>.json"]
        problems += [f"{path.name}: {problem}" for problem in shape]
        if not shape:
            records.append((path, record))
    if not records and not problems:
        raise StoreError(f"{folder} holds no run records (*.json written by replicate export)")
    return records, problems


def _stored(store: Store, run_id: str) -> dict[str, Any] | str | None:
    """The stored run as a record, its status when it is not finished, or None when the store has no such run."""
    try:
        run = store.run(run_id)
    except StoreError:
        return None
    return store.export_run(run_id) if run.status == "finished" else run.status


def _conflicts(store: Store, records: list[tuple[Path, dict[str, Any]]]) -> tuple[dict[str, dict[str, Any]], list[str]]:
    """The records of runs the store lacks (by run id), and why others cannot be taken."""
    new: dict[str, dict[str, Any]] = {}
    seen: dict[str, dict[str, Any]] = {}
    problems = []
    for path, record in records:
        run_id = record["run_id"]
        if run_id in seen:
            if seen[run_id] != record:
                problems.append(f"{path.name}: another file holds a different record of run {run_id}")
            continue
        seen[run_id] = record
        stored = _stored(store, run_id)
        if stored is None:
            new[run_id] = record
        elif isinstance(stored, str):
            problems.append(
                f"{path.name}: run {run_id} is {stored} in {store.root}; an import never replaces a stored run "
                "(import into another --out store)"
            )
        else:
            differing = [name for name in _COMPARED if stored.get(name) != record.get(name)]
            if differing:
                problems.append(
                    f"{path.name}: {store.root} holds a different run {run_id} (it differs in "
                    f"{', '.join(differing)}); a stored run is never overwritten (import into another --out store)"
                )
    return new, problems


def import_records(folder: str | os.PathLike[str], store_root: str | os.PathLike[str]) -> str:
    """Merge the run records of ``folder`` into the store ``store_root`` (created if new); the line that says what was
    imported. Raises :class:`StoreError` listing every problem, having written nothing, when any record is refused."""
    records, problems = _read_records(Path(folder))
    installation = _Installation()
    for path, record in records:
        problems += [
            f"{path.name} (run {record['run_id']}): {problem}" for problem in _record_problems(record, installation)
        ]
    if problems:
        raise StoreError(_problems_text(problems, f"in {folder}"))
    store = Store(store_root)
    try:
        new, problems = _conflicts(store, records)
        if problems:
            raise StoreError(_problems_text(problems, f"between {folder} and the store {store.root}"))
        wanted = {(spec, variant, record["run_id"]) for _, record in records for spec, variant in record["members"]}
        added = sorted(wanted - set(store.memberships()))
        store.add_records(list(new.values()), added)
    finally:
        store.close()
    grown = sum(1 for _, _, run_id in added if run_id not in new)
    stale = sum(1 for r in new.values() if r["behaviour_version"] < installation.behaviour_version(r["method"]))
    stale_note = (
        f"; {stale} of the new runs are stale (made under an older behaviour version of their method: shown as "
        "stale, left out of verdicts)"
        if stale
        else ""
    )
    return (
        f"import: {len(new)} new runs into {store_root}, {len(records) - len(new)} already there "
        f"({grown} memberships added to them){stale_note}"
    )


def _problems_text(problems: list[str], where: str) -> str:
    count = f"{len(problems)} problem{'s' * (len(problems) != 1)}"
    return f"{count} {where}; nothing was imported:\n  " + "\n  ".join(problems)
