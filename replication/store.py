"""The results store: one SQLite database per output folder, plus checkpoint and recording files.

SQLite in WAL mode with a busy timeout is safe for several ``replicate`` processes on one folder; every
write is a transaction, so a killed process leaves either the old or the new state, never half of one.
A run's row is created once and never replaced: its id is a hash of everything that defines it
(method, task, seed, scale, full config, budget), so a different config is a different run, and a
finished run is never overwritten. Results share runs: the thesis draws Fig 2.4, Table 2.1 and Figs B.1,
B.3 and B.4 from the same ODAC runs, so a run belongs to every (spec, variant) that plans it
(``members``) and is trained once. While a process works on a run it holds an exclusive ``flock`` on
the run's lock file; the kernel releases it when the process dies, so a crashed run is simply picked up
again by the next ``replicate`` and resumes from its last checkpoint.
"""

from __future__ import annotations

import contextlib
import fcntl
import io
import json
import os
import pickle
import sqlite3
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

SCHEMA_VERSION = 2
DATABASE_NAME = "results.sqlite"

_SCHEMA = """
CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS runs (
    run_id TEXT PRIMARY KEY,
    method TEXT NOT NULL,
    task TEXT NOT NULL,
    seed INTEGER NOT NULL,
    scale TEXT NOT NULL,
    config TEXT NOT NULL,
    budget INTEGER NOT NULL,
    status TEXT NOT NULL CHECK (status IN ('pending', 'running', 'finished', 'failed')),
    protocol TEXT,
    protocol_hash TEXT,
    versions TEXT,
    git_commit TEXT,
    host TEXT,
    created_at REAL NOT NULL,
    started_at REAL,
    finished_at REAL,
    wall_time_s REAL NOT NULL DEFAULT 0,
    progress INTEGER NOT NULL DEFAULT 0,
    error TEXT
);
CREATE TABLE IF NOT EXISTS members (
    spec_id TEXT NOT NULL,
    variant TEXT NOT NULL,
    run_id TEXT NOT NULL REFERENCES runs(run_id),
    PRIMARY KEY (spec_id, variant, run_id)
);
CREATE TABLE IF NOT EXISTS curves (
    run_id TEXT NOT NULL REFERENCES runs(run_id),
    step INTEGER NOT NULL,
    name TEXT NOT NULL,
    value REAL,
    PRIMARY KEY (run_id, step, name)
);
CREATE TABLE IF NOT EXISTS artifacts (
    run_id TEXT NOT NULL REFERENCES runs(run_id),
    step INTEGER NOT NULL,
    name TEXT NOT NULL,
    array BLOB NOT NULL,
    PRIMARY KEY (run_id, step, name)
);
"""


class StoreError(RuntimeError):
    pass


@dataclass(frozen=True)
class RunRecord:
    """A stored run as one (spec, variant) sees it; a shared run has one record per member."""

    run_id: str
    spec_id: str
    variant: str
    method: str
    task: str
    seed: int
    scale: str
    config: dict[str, Any]
    budget: int
    status: str
    progress: int
    wall_time_s: float
    versions: dict[str, str]
    git_commit: str | None
    host: str | None
    protocol: str | None
    protocol_hash: str | None
    error: str | None


def _encode_array(array: np.ndarray) -> bytes:
    buffer = io.BytesIO()
    np.save(buffer, np.asarray(array), allow_pickle=False)
    return buffer.getvalue()


def _decode_array(blob: bytes) -> np.ndarray:
    return np.load(io.BytesIO(blob), allow_pickle=False)


class Store:
    """A results folder: ``results.sqlite``, ``checkpoints/``, ``locks/``, ``recordings/``, ``report/``."""

    def __init__(self, root: str | os.PathLike[str], *, create: bool = True) -> None:
        self.root = Path(root)
        database = self.root / DATABASE_NAME
        if not database.exists():
            if not create:
                raise StoreError(f"{self.root} holds no goalbench results ({DATABASE_NAME} missing)")
            if self.root.exists() and any(self.root.iterdir()):
                raise StoreError(
                    f"{self.root} is not empty and holds no {DATABASE_NAME}; refusing to write results into it "
                    "(choose an empty or new --out folder)"
                )
        self.root.mkdir(parents=True, exist_ok=True)
        for sub in ("checkpoints", "locks", "recordings"):
            (self.root / sub).mkdir(exist_ok=True)
        self._connection = sqlite3.connect(database, timeout=60.0, isolation_level=None)
        self._connection.execute("PRAGMA busy_timeout = 60000")
        self._check_schema()

    def _check_schema(self) -> None:
        tables = {row[0] for row in self._connection.execute("SELECT name FROM sqlite_master WHERE type='table'")}
        if "meta" in tables:
            row = self._connection.execute("SELECT value FROM meta WHERE key='schema_version'").fetchone()
            found = int(row[0]) if row else None
            if found != SCHEMA_VERSION:
                raise StoreError(
                    f"{self.root / DATABASE_NAME} was written with store schema version {found}, this goalbench "
                    f"reads version {SCHEMA_VERSION}; the store was left untouched. Use another --out folder, or "
                    "the goalbench version that wrote it."
                )
            return
        if tables:
            raise StoreError(f"{self.root / DATABASE_NAME} is not a goalbench store (tables {sorted(tables)}); left untouched")
        self._connection.execute("PRAGMA journal_mode = WAL")
        # One script, one transaction: a second process creating the same store at once is harmless.
        self._connection.executescript(
            f"BEGIN IMMEDIATE; {_SCHEMA} INSERT OR IGNORE INTO meta VALUES ('schema_version', '{SCHEMA_VERSION}'); COMMIT;"
        )

    @contextlib.contextmanager
    def transaction(self) -> Iterator[sqlite3.Connection]:
        self._connection.execute("BEGIN IMMEDIATE")
        try:
            yield self._connection
        except BaseException:
            self._connection.execute("ROLLBACK")
            raise
        self._connection.execute("COMMIT")

    def close(self) -> None:
        self._connection.close()

    # -- runs ------------------------------------------------------------------------------------

    def ensure_run(self, *, run_id: str, spec_id: str, variant: str, method: str, task: str, seed: int,
                   scale: str, config: dict[str, Any], budget: int) -> RunRecord:
        """Create the run's row if it does not exist yet and make it a member of (spec, variant); an
        existing row is returned untouched."""
        with self.transaction() as connection:
            connection.execute(
                "INSERT OR IGNORE INTO runs (run_id, method, task, seed, scale, config, budget, status, created_at)"
                " VALUES (?, ?, ?, ?, ?, ?, ?, 'pending', ?)",
                (run_id, method, task, seed, scale, json.dumps(config, sort_keys=True), budget, time.time()),
            )
            connection.execute("INSERT OR IGNORE INTO members VALUES (?, ?, ?)", (spec_id, variant, run_id))
        return self.run(run_id, spec_id=spec_id, variant=variant)

    def run(self, run_id: str, *, spec_id: str | None = None, variant: str | None = None) -> RunRecord:
        """The run as member (spec_id, variant); without them, as its first member."""
        row = self._connection.execute(
            "SELECT run_id, method, task, seed, scale, config, budget, status, progress,"
            " wall_time_s, versions, git_commit, host, protocol, protocol_hash, error FROM runs WHERE run_id = ?",
            (run_id,),
        ).fetchone()
        if row is None:
            raise StoreError(f"no run {run_id} in {self.root}")
        if spec_id is None or variant is None:
            member = self._connection.execute(
                "SELECT spec_id, variant FROM members WHERE run_id = ? ORDER BY spec_id, variant LIMIT 1", (run_id,)
            ).fetchone()
            spec_id, variant = member if member else ("", "")
        return RunRecord(
            run_id=row[0], spec_id=spec_id, variant=variant, method=row[1], task=row[2], seed=row[3], scale=row[4],
            config=json.loads(row[5]), budget=row[6], status=row[7], progress=row[8], wall_time_s=row[9],
            versions=json.loads(row[10]) if row[10] else {}, git_commit=row[11], host=row[12], protocol=row[13],
            protocol_hash=row[14], error=row[15],
        )

    def runs(self, spec_id: str | None = None) -> list[RunRecord]:
        """One record per (spec, variant, run) membership, of one spec or of all."""
        query = "SELECT m.spec_id, m.variant, m.run_id FROM members m JOIN runs r USING (run_id)"
        arguments: tuple[str, ...] = ()
        if spec_id is not None:
            query, arguments = query + " WHERE m.spec_id = ?", (spec_id,)
        rows = self._connection.execute(query + " ORDER BY m.spec_id, m.variant, r.task, r.seed", arguments).fetchall()
        return [self.run(run_id, spec_id=spec, variant=variant) for spec, variant, run_id in rows]

    def spec_ids(self) -> list[str]:
        return [row[0] for row in self._connection.execute("SELECT DISTINCT spec_id FROM members ORDER BY spec_id")]

    def mark_started(self, run_id: str, *, versions: dict[str, str], git_commit: str | None, host: str,
                     protocol: str, protocol_hash: str) -> None:
        with self.transaction() as connection:
            connection.execute(
                "UPDATE runs SET status='running', versions=?, git_commit=?, host=?, protocol=?, protocol_hash=?,"
                " started_at=COALESCE(started_at, ?), error=NULL WHERE run_id=? AND status != 'finished'",
                (json.dumps(versions, sort_keys=True), git_commit, host, protocol, protocol_hash, time.time(), run_id),
            )

    def mark_finished(self, run_id: str) -> None:
        with self.transaction() as connection:
            connection.execute("UPDATE runs SET status='finished', finished_at=? WHERE run_id=?", (time.time(), run_id))

    def mark_failed(self, run_id: str, error: str) -> None:
        with self.transaction() as connection:
            connection.execute("UPDATE runs SET status='failed', error=? WHERE run_id=?", (error, run_id))

    # -- curves and artifacts ----------------------------------------------------------------------

    def record(self, run_id: str, step: int, scalars: dict[str, float], arrays: dict[str, np.ndarray],
               *, progress: int, wall_time_s: float) -> None:
        """Write one step's scalars and arrays and the run's progress in a single transaction."""
        with self.transaction() as connection:
            connection.executemany(
                "INSERT OR REPLACE INTO curves VALUES (?, ?, ?, ?)",
                [(run_id, step, name, float(value)) for name, value in scalars.items()],
            )
            connection.executemany(
                "INSERT OR REPLACE INTO artifacts VALUES (?, ?, ?, ?)",
                [(run_id, step, name, _encode_array(array)) for name, array in arrays.items()],
            )
            connection.execute("UPDATE runs SET progress=?, wall_time_s=? WHERE run_id=?", (progress, wall_time_s, run_id))

    def discard_after(self, run_id: str, step: int) -> None:
        """Drop what a killed run wrote after its last checkpoint; the resumed run writes it again."""
        with self.transaction() as connection:
            connection.execute("DELETE FROM curves WHERE run_id=? AND step>?", (run_id, step))
            connection.execute("DELETE FROM artifacts WHERE run_id=? AND step>?", (run_id, step))

    def curve(self, run_id: str, name: str) -> tuple[np.ndarray, np.ndarray]:
        rows = self._connection.execute(
            "SELECT step, value FROM curves WHERE run_id=? AND name=? ORDER BY step", (run_id, name)
        ).fetchall()
        steps = np.array([row[0] for row in rows], dtype=np.int64)
        values = np.array([np.nan if row[1] is None else row[1] for row in rows], dtype=np.float64)
        return steps, values

    def curve_names(self, run_id: str) -> list[str]:
        return [row[0] for row in self._connection.execute(
            "SELECT DISTINCT name FROM curves WHERE run_id=? ORDER BY name", (run_id,))]

    def artifact(self, run_id: str, name: str, step: int | None = None) -> tuple[int, np.ndarray] | None:
        """The artifact at ``step`` (default: the last step that has it)."""
        if step is None:
            row = self._connection.execute(
                "SELECT step, array FROM artifacts WHERE run_id=? AND name=? ORDER BY step DESC LIMIT 1", (run_id, name)
            ).fetchone()
        else:
            row = self._connection.execute(
                "SELECT step, array FROM artifacts WHERE run_id=? AND name=? AND step=?", (run_id, name, step)
            ).fetchone()
        return None if row is None else (row[0], _decode_array(row[1]))

    def export_run(self, run_id: str) -> dict[str, Any]:
        """A finished run as a text record: its identity, config, provenance, memberships and every scalar curve
        (arrays are left out and counted), so reference runs can live in the repository as JSON."""
        run = self.run(run_id)
        if run.status != "finished":
            raise StoreError(f"run {run_id} is {run.status}: only finished runs are exported")
        members = self._connection.execute(
            "SELECT spec_id, variant FROM members WHERE run_id=? ORDER BY spec_id, variant", (run_id,)).fetchall()
        curves = {}
        for name in self.curve_names(run_id):
            steps, values = self.curve(run_id, name)
            curves[name] = [[int(step), None if np.isnan(value) else float(value)] for step, value in zip(steps, values)]
        arrays = self._connection.execute("SELECT COUNT(*) FROM artifacts WHERE run_id=?", (run_id,)).fetchone()[0]
        return {"schema": SCHEMA_VERSION, "run_id": run.run_id, "method": run.method, "task": run.task,
                "seed": run.seed, "scale": run.scale, "budget": run.budget, "config": run.config,
                "members": [list(member) for member in members], "protocol": run.protocol,
                "protocol_hash": run.protocol_hash, "versions": run.versions, "git_commit": run.git_commit,
                "host": run.host, "wall_time_s": run.wall_time_s, "curves": curves, "arrays_left_out": arrays}

    # -- checkpoints and locks ---------------------------------------------------------------------

    def checkpoint_path(self, run_id: str) -> Path:
        return self.root / "checkpoints" / f"{run_id}.pkl"

    def save_checkpoint(self, run_id: str, payload: dict[str, Any]) -> None:
        """Write atomically: a reader (or a crash) sees the previous checkpoint or the new one, whole."""
        path = self.checkpoint_path(run_id)
        temporary = path.with_suffix(".tmp")
        with open(temporary, "wb") as handle:
            pickle.dump(payload, handle, protocol=pickle.HIGHEST_PROTOCOL)
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(temporary, path)

    def load_checkpoint(self, run_id: str) -> dict[str, Any] | None:
        path = self.checkpoint_path(run_id)
        if not path.exists():
            return None
        with open(path, "rb") as handle:
            return pickle.load(handle)

    def remove_checkpoint(self, run_id: str) -> None:
        self.checkpoint_path(run_id).unlink(missing_ok=True)

    @contextlib.contextmanager
    def run_lock(self, run_id: str) -> Iterator[bool]:
        """Yield True while this process holds the run; False if another live process has it."""
        with open(self.root / "locks" / f"{run_id}.lock", "a+") as handle:
            try:
                fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                yield False
                return
            try:
                yield True
            finally:
                fcntl.flock(handle, fcntl.LOCK_UN)

    def recording_dir(self, run_id: str) -> Path:
        path = self.root / "recordings" / run_id
        path.mkdir(parents=True, exist_ok=True)
        return path
