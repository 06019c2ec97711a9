"""``replicate export STORE --to DIR``: a results store's finished runs in files other tools read.

``--format json`` (the default) writes one ``<run_id>.json`` record per run (config, provenance, memberships,
the method's behaviour version, the run's peak resident memory ``peak_rss_mb`` where it was measured (records
made before runs measured it lack the field), its ``timings`` (cumulative wall and CPU seconds per evaluated step,
where measured), every scalar curve, the physics fingerprint of the task on the exporting
installation, :mod:`goalbench.benchmark.fingerprint`, and ``content_hash``, the sha256 of all the rest: see
:func:`content_hash`): the reference runs committed in ``results/runs``, which ``replicate import`` reads back. ``--format csv`` writes two tables,
plain CSV with a header row: ``curves.csv``, one row per point of every curve of every run membership, and
``final_values.csv``, one row per run membership and metric at the run's final step (its budget, the step
the claims read as "final"). ``--format parquet`` writes the same tables as ``.parquet`` where pyarrow is
installed (goalbench does not depend on it). Both tables have the columns ``TABLE_COLUMNS``; a NaN is an
empty cell (a null in Parquet). A shared run appears once per (spec, variant) that plans it. An export reads
the store read-only and never overwrites a file that differs from what it would write, except to add the
memberships a record's run has gained since (the store planned it for a further result; the old ones are kept).
"""

from __future__ import annotations

import csv
import hashlib
import io
import json
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

import gymnasium as gym

from ..benchmark.fingerprint import fingerprint
from .store import RunRecord, Store, StoreError, publish_new_file

FORMATS = ("json", "csv", "parquet")
TABLE_COLUMNS = ("run_id", "spec", "variant", "method", "task", "seed", "scale", "metric", "step", "value")
TABLES = ("curves", "final_values")


def _prepare(folder: Path) -> None:
    if folder.exists() and not folder.is_dir():
        raise StoreError(f"--to {folder} is a file, not a folder")
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise StoreError(
            f"cannot create the export folder {folder} ({(error.strerror or str(error)).lower()})"
        ) from error
    if not os.access(folder, os.W_OK | os.X_OK):
        raise StoreError(f"cannot write into the export folder {folder} (permission denied); choose another --to")


def _write_new(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path``, which must not exist: whole or not at all, never over another file."""
    temporary = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        temporary.write_bytes(data)
        if not publish_new_file(temporary, path):
            raise StoreError(f"{path} appeared while it was being exported; nothing was overwritten")
    except OSError as error:
        raise StoreError(f"cannot write {path} ({(error.strerror or str(error)).lower()})") from error
    finally:
        temporary.unlink(missing_ok=True)


def _rows(store: Store, runs: list[RunRecord]) -> dict[str, list[tuple[Any, ...]]]:
    """The two tables' rows: every point of every membership, and each membership's metrics at its final step."""
    tables: dict[str, list[tuple[Any, ...]]] = {name: [] for name in TABLES}
    points: dict[str, list[tuple[str, int, float | None]]] = {}
    for run in runs:
        if run.run_id not in points:
            points[run.run_id] = store.points(run.run_id)
        identity = (run.run_id, run.spec_id, run.variant, run.method, run.task, run.seed, run.scale)
        for metric, step, value in points[run.run_id]:
            tables["curves"].append((*identity, metric, step, value))
            if step == run.budget:
                tables["final_values"].append((*identity, metric, step, value))
    return tables


Encoded = tuple[bytes, Callable[[Path], bool]]  # a table's file contents, and whether an existing file equals it


def _csv_table(rows: list[tuple[Any, ...]]) -> Encoded:
    text = io.StringIO()
    writer = csv.writer(text, lineterminator="\n")
    writer.writerow(TABLE_COLUMNS)
    writer.writerows(rows)  # None (a NaN) is an empty cell; floats are written exactly (repr)
    data = text.getvalue().encode()
    return data, lambda existing: existing.read_bytes() == data


def _parquet_table() -> Callable[[list[tuple[Any, ...]]], Encoded]:
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError as error:
        raise StoreError(
            "--format parquet needs pyarrow, which goalbench does not install: pip install pyarrow "
            "(or export --format csv)"
        ) from error
    schema = pa.schema(
        [
            ("run_id", pa.string()),
            ("spec", pa.string()),
            ("variant", pa.string()),
            ("method", pa.string()),
            ("task", pa.string()),
            ("seed", pa.int64()),
            ("scale", pa.string()),
            ("metric", pa.string()),
            ("step", pa.int64()),
            ("value", pa.float64()),
        ]
    )

    def encode(rows: list[tuple[Any, ...]]) -> Encoded:
        table = pa.Table.from_pylist([dict(zip(TABLE_COLUMNS, row)) for row in rows], schema=schema)
        buffer = pa.BufferOutputStream()
        pq.write_table(table, buffer)
        return buffer.getvalue().to_pybytes(), lambda existing: pq.read_table(existing).equals(table)

    return encode


def _export_tables(store: Store, runs: list[RunRecord], folder: Path, fmt: str) -> tuple[int, int]:
    """Write the two tables (all or none of them new); (files written, files already there)."""
    encode = _csv_table if fmt == "csv" else _parquet_table()
    encoded = {name: encode(rows) for name, rows in _rows(store, runs).items()}
    kept = []
    for name, (_, same) in encoded.items():
        path = folder / f"{name}.{fmt}"
        if path.exists():
            if not same(path):
                raise StoreError(
                    f"{path} exists and differs from this export; an export never overwrites a file "
                    "(move it aside, or export --to another folder)"
                )
            kept.append(name)
    for name, (data, _) in encoded.items():
        if name not in kept:
            _write_new(folder / f"{name}.{fmt}", data)
    return len(encoded) - len(kept), len(kept)


def content_hash(record: dict[str, Any]) -> str:
    """The sha256 of a record's content: every field but ``content_hash`` itself, as sorted compact JSON (floats
    as Python writes them, which read back to the same numbers), so any edit of a value changes it. A field a record
    lacks is not hashed: records made before runs measured ``peak_rss_mb`` keep their hash."""
    content = {key: value for key, value in record.items() if key != "content_hash"}
    return hashlib.sha256(
        json.dumps(content, sort_keys=True, separators=(",", ":"), allow_nan=False).encode()
    ).hexdigest()


def encode_record(record: dict[str, Any]) -> bytes:
    """A record file's bytes: the record with its content hash, as indented sorted JSON."""
    return (json.dumps({**record, "content_hash": content_hash(record)}, indent=1, sort_keys=True) + "\n").encode()


def _with_merged_members(existing: dict[str, Any], record: dict[str, Any]) -> dict[str, Any] | None:
    """``record`` with the memberships of both, when ``existing`` is the same run and differs from it in its
    memberships only (the store planned the run for another result since); else None."""
    same_run = {k: v for k, v in existing.items() if k not in ("members", "content_hash")} == {
        k: v for k, v in record.items() if k != "members"
    }
    if not same_run:
        return None
    members = sorted({tuple(member) for member in existing.get("members", []) + record["members"]})
    return {**record, "members": [list(member) for member in members]}


def _replace(path: Path, data: bytes) -> None:
    """Write ``data`` over ``path`` whole or not at all (a reader sees the old record or the new one)."""
    temporary = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        temporary.write_bytes(data)
        os.replace(temporary, path)
    except OSError as error:
        raise StoreError(f"cannot write {path} ({(error.strerror or str(error)).lower()})") from error
    finally:
        temporary.unlink(missing_ok=True)


def _export_records(store: Store, run_ids: list[str], folder: Path) -> tuple[int, int, int]:
    """One ``<run_id>.json`` per run; (records written, records that gained memberships, records already there)."""
    written = merged = kept = 0
    fingerprints: dict[str, dict[str, Any]] = {}
    for run_id in run_ids:
        record = store.export_run(run_id)
        if record["task"] not in fingerprints:
            try:
                fingerprints[record["task"]] = fingerprint(record["task"])
            except gym.error.Error as error:
                raise StoreError(
                    f"run {run_id}: cannot take the physics fingerprint of its task {record['task']} on this "
                    f"installation ({error}); a record carries it, so the run cannot be exported here"
                ) from error
        record = {**record, "fingerprint": fingerprints[record["task"]]}
        data = encode_record(record)
        path = folder / f"{run_id}.json"
        if path.exists():
            stored = path.read_bytes()
            if stored == data:
                kept += 1
                continue
            union = _with_merged_members(json.loads(stored), record)
            if union is None:
                raise StoreError(
                    f"{path} exists with a different record; a stored run is never overwritten (only its "
                    f"memberships of further results are added)"
                )
            if encode_record(union) != stored:
                _replace(path, encode_record(union))
                merged += 1
            else:
                kept += 1
            continue
        _write_new(path, data)
        written += 1
    return written, merged, kept


def export_store(store_root: str | os.PathLike[str], to: str | os.PathLike[str], fmt: str = "json") -> str:
    """Export the finished runs of ``store_root`` into the folder ``to``; the line that says what was written."""
    if fmt not in FORMATS:
        raise StoreError(f"--format {fmt!r}: valid formats are {', '.join(FORMATS)}")
    folder = Path(to)
    store = Store(store_root, read_only=True)
    try:
        if fmt == "parquet":
            _parquet_table()  # no pyarrow: say so before creating anything
        _prepare(folder)
        runs = store.runs()
        finished = [run for run in runs if run.status == "finished"]
        finished_ids = sorted({run.run_id for run in finished})
        left_out = len({run.run_id for run in runs}) - len(finished_ids)
        unfinished = f"; {left_out} unfinished run{'s' * (left_out != 1)} left out" if left_out else ""
        if fmt == "json":
            written, merged, kept = _export_records(store, finished_ids, folder)
            gained = f", {merged} gained memberships of further results" if merged else ""
            return f"export: {written} run records written to {folder}{gained}, {kept} already there{unfinished}"
        written, kept = _export_tables(store, finished, folder, fmt)
        names = " and ".join(f"{name}.{fmt}" for name in TABLES)
        return (
            f"export: {names} of {len(finished_ids)} finished runs ({len(finished)} memberships) in {folder}: "
            f"{written} written, {kept} already there{unfinished}"
        )
    finally:
        store.close()
