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

A store fails safe: an empty, truncated or garbage ``results.sqlite`` (SQLite would take an empty file for a
new database), a foreign database, another schema version, a file where the folder should be and a folder
that cannot be written are refused with a :class:`StoreError` saying what to do, and nothing is changed. A
store opened ``read_only`` (reports, ``replicate check``, exports) writes nothing, and reads a read-only folder.
"""

from __future__ import annotations

import contextlib
import fcntl
import io
import json
import os
import pickle
import shlex
import shutil
import sqlite3
import threading
import time
import urllib.parse
from collections import Counter
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, cast

import numpy as np

if TYPE_CHECKING:
    from .runner import RunUnit  # the runner imports the store

SCHEMA_VERSION = 2
DATABASE_NAME = "results.sqlite"
_SUBFOLDERS = ("checkpoints", "locks", "recordings")
# A new database is built under this prefix and linked into place whole (see Store._create).
_NEW_DATABASE_PREFIX = f".{DATABASE_NAME}.new-"
_SQLITE_HEADER = b"SQLite format 3\x00"
_SQLITE_DAMAGED = (11, 26)  # SQLITE_CORRUPT, SQLITE_NOTADB
_SQLITE_CANNOT_OPEN = (8, 14)  # SQLITE_READONLY (a read-only folder), SQLITE_CANTOPEN

# The databases this process has open, by (device, inode), and how many times. Closing any descriptor of a file drops
# every POSIX lock the process holds on it, SQLite's included: the raw header check (_check_database_file) must not
# open a database this process already holds, or another process closing it next believes it is the last, checkpoints
# and deletes the write-ahead log that this process goes on writing, and those writes are lost (seen with --jobs 1,
# where the progress display opens the store in the process that trains). The lock makes check, connect and count one
# step between this process's threads.
_OPEN_DATABASES: Counter[tuple[int, int]] = Counter()
_OPEN_DATABASES_LOCK = threading.Lock()


def _file_key(path: Path) -> tuple[int, int]:
    status = path.stat()
    return status.st_dev, status.st_ino


# Runs that came from exported records (``replicate import``): their record's hash and the arrays it left out.
_IMPORTS_TABLE = """
CREATE TABLE IF NOT EXISTS imports (
    run_id TEXT PRIMARY KEY REFERENCES runs(run_id),
    content_hash TEXT NOT NULL,
    arrays_left_out INTEGER NOT NULL
);
"""
# Each run's cumulative wall and CPU time (seconds, the whole training process: building the method, training,
# evaluating, checkpointing) at each evaluated step, for ``replicate plan``'s estimates. CPU time is NULL where a
# segment of the run did not measure it (resumed from a checkpoint written before runs measured it).
_TIMINGS_TABLE = """
CREATE TABLE IF NOT EXISTS timings (
    run_id TEXT NOT NULL REFERENCES runs(run_id),
    step INTEGER NOT NULL,
    wall_time_s REAL NOT NULL,
    cpu_time_s REAL,
    PRIMARY KEY (run_id, step)
);
"""
# Tables added after the schema version (see Store._additions).
_ADDED_TABLES = {"imports": _IMPORTS_TABLE, "timings": _TIMINGS_TABLE}
# Columns of ``runs`` added after its schema version (see Store._additions), with their SQL types.
_ADDED_COLUMNS = {
    "behaviour_version": "INTEGER",
    "peak_rss_mb": "REAL",
    "estimated_s": "REAL",  # the cost ``replicate run`` estimated before it first started the run (plan --check)
    "estimate_source": "TEXT",  # where that estimate came from (the plan's label)
}
# The run's peak resident memory raised to a new measurement: a resumed run keeps the most of its segments.
_RAISE_PEAK = "peak_rss_mb = MAX(COALESCE(peak_rss_mb, 0), ?)"
_SCHEMA = (
    """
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
    error TEXT,
    behaviour_version INTEGER,
    peak_rss_mb REAL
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
    + _IMPORTS_TABLE
    + _TIMINGS_TABLE
)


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
    behaviour_version: int = 1  # the method's behaviour version it was made under; NULL (older stores) is 1
    peak_rss_mb: float | None = None  # the most resident memory its process held while training it; None: unmeasured
    estimated_s: float | None = None  # what ``replicate run`` estimated it would cost before first starting it
    estimate_source: str | None = None


def _encode_array(array: np.ndarray) -> bytes:
    buffer = io.BytesIO()
    np.save(buffer, np.asarray(array), allow_pickle=False)
    return buffer.getvalue()


def _decode_array(blob: bytes) -> np.ndarray:
    return np.load(io.BytesIO(blob), allow_pickle=False)


def publish_new_file(temporary: Path, target: Path) -> bool:
    """Give the finished file ``temporary`` the name ``target`` unless that exists (True if it took the name):
    readers never see ``target`` part-written, and an existing ``target`` is never replaced. The caller removes
    ``temporary``."""
    try:
        os.link(temporary, target)
        return True
    except FileExistsError:
        return False
    except OSError:
        pass  # a filesystem without hard links: copy it into a file only this call can have created
    try:
        with open(temporary, "rb") as source, open(target, "xb") as copy:
            shutil.copyfileobj(source, copy)
    except FileExistsError:
        return False
    return True


def _reason(error: BaseException) -> str:
    return (error.strerror or str(error)).lower() if isinstance(error, OSError) else str(error)


def _start_afresh(root: Path) -> str:
    where = shlex.quote(str(root))
    return (
        f"Restore it from a backup, or move the folder aside and rerun to start afresh: mv {where} "
        f"{shlex.quote(str(root) + '.damaged')}"
    )


def _unreadable(database: Path, why: str) -> StoreError:
    return StoreError(
        f"{database} is not a readable SQLite database ({why}): it is truncated, overwritten or "
        f"damaged. It was left as it is. {_start_afresh(database.parent)}"
    )


def _database_error(database: Path, error: sqlite3.DatabaseError) -> StoreError:
    code = getattr(error, "sqlite_errorcode", None)
    damaged = type(error) is sqlite3.DatabaseError if code is None else (code & 0xFF) in _SQLITE_DAMAGED
    if damaged:
        return _unreadable(database, str(error))
    return StoreError(f"cannot read {database}: {error}")


def _check_database_file(database: Path) -> None:
    """Refuse, before SQLite opens it, a ``results.sqlite`` that cannot be a store. SQLite takes an empty file for
    a new empty database, so an emptied store would otherwise be silently started afresh over its lost runs."""
    if not database.is_file():
        raise StoreError(f"{database} is not a file; it was left as it is. {_start_afresh(database.parent)}")
    try:
        with open(database, "rb") as handle:
            header = handle.read(100)
    except OSError as error:
        raise StoreError(f"cannot read {database} ({_reason(error)})") from error
    if not header:
        raise StoreError(
            f"{database} is empty (0 bytes): the store's runs are not in it (a copy or a write cut "
            "short?), and goalbench never starts a new store over one; it was left as it is. "
            + _start_afresh(database.parent)
        )
    if not header.startswith(_SQLITE_HEADER):
        raise _unreadable(database, "it does not start with the SQLite header")
    if len(header) < 100:
        raise _unreadable(database, f"it ends at byte {len(header)}, inside the SQLite header")
    # SQLite's own rule (the header's page count is valid when its change counter matches): without a
    # write-ahead log nothing can be mid-checkpoint, so a file shorter than that count was cut short.
    page_size = int.from_bytes(header[16:18], "big") or 1
    page_size = 65536 if page_size == 1 else page_size
    pages = int.from_bytes(header[28:32], "big")
    wal = Path(f"{database}-wal")
    size = database.stat().st_size
    if header[24:28] == header[92:96] and pages * page_size > size and not (wal.exists() and wal.stat().st_size):
        raise _unreadable(database, f"its header counts {pages * page_size} bytes, the file has {size}")


def _connect_read_only(database: Path) -> sqlite3.Connection:
    """A connection that cannot write ``database`` and leaves no file behind. A read-only (``mode=ro``) handle in
    a writable folder creates the ``-wal`` and ``-shm`` files of a WAL database and cannot remove them; so where
    no process has the store open (no ``-wal``) and the folder is writable, a read-write handle with
    ``query_only`` reads it (the last handle to close removes what it made). In a read-only folder SQLite cannot
    make the ``-shm`` file: then, with no write-ahead log to read, nothing can be changing the database, and it
    is opened ``immutable``."""
    wal, journal = Path(f"{database}-wal"), Path(f"{database}-journal")
    if not wal.exists() and not journal.exists() and all(os.access(p, os.W_OK) for p in (database.parent, database)):
        connection = sqlite3.connect(database, timeout=60.0, isolation_level=None)
        connection.execute("PRAGMA query_only = ON")
        connection.execute("PRAGMA busy_timeout = 60000")
        return connection
    uri = f"file:{urllib.parse.quote(str(database.absolute()))}?mode=ro"
    connection = sqlite3.connect(uri, uri=True, timeout=60.0, isolation_level=None)
    try:
        connection.execute("SELECT COUNT(*) FROM sqlite_master").fetchone()
        return connection
    except sqlite3.OperationalError as error:
        connection.close()
        if (getattr(error, "sqlite_errorcode", 0) & 0xFF) not in _SQLITE_CANNOT_OPEN:
            raise
        if wal.exists() and wal.stat().st_size:
            raise StoreError(
                f"{database} has a write-ahead log ({wal.name}) that SQLite cannot read in this read-only folder "
                f"without its {database.name}-shm file; copy the folder somewhere writable and read the copy"
            ) from error
    return sqlite3.connect(uri + "&immutable=1", uri=True, isolation_level=None)


def report_folder(store_root: str | os.PathLike[str], report_dir: str | os.PathLike[str] | None = None) -> Path:
    """Where ``replicate report`` writes: ``report_dir``, else the store's ``report/``. Refused, saying what to do,
    when it cannot be written (a read-only store needs ``--report-dir``)."""
    root = Path(store_root)
    folder = Path(report_dir) if report_dir is not None else root / "report"
    if report_dir is None and not root.is_dir():
        return folder  # no store here: opening it says so
    existing = folder
    while not existing.exists() and existing != existing.parent:
        existing = existing.parent
    if existing.is_dir() and os.access(existing, os.W_OK | os.X_OK):
        return folder
    problem = f"{existing} is not writable" if existing.is_dir() else f"{existing} is a file, not a folder"
    if report_dir is None:
        raise StoreError(
            f"cannot write the report into {folder} ({problem}: the store is read-only); write it "
            f"elsewhere: replicate report {shlex.quote(str(root))} --report-dir DIR"
        )
    raise StoreError(f"cannot write the report into {folder} ({problem}); choose another --report-dir")


class Store:
    """A results folder: ``results.sqlite``, ``checkpoints/``, ``locks/``, ``recordings/``, ``report/`` and, for
    runs that keep it, ``final/``."""

    def __init__(self, root: str | os.PathLike[str], *, create: bool = True, read_only: bool = False) -> None:
        """Open the results folder ``root``; with ``create`` (and not ``read_only``) start a store there if the
        folder is new or empty. ``read_only`` writes nothing at all (no folders, database, WAL or lock files), so
        a read-only folder can be read. A store that is damaged, foreign, of another schema version or (unless
        ``read_only``) not writable is refused with a :class:`StoreError` that says what to do, and left as it was."""
        self.root = Path(root)
        self.read_only = read_only
        database = self.root / DATABASE_NAME
        if self.root.exists() and not self.root.is_dir():
            raise StoreError(
                f"{self.root} is a file, not a folder: a results store is a folder (pass --out a new or "
                "empty folder, or one written by 'replicate run')"
            )
        if not os.path.lexists(database):
            if read_only or not create:
                raise StoreError(f"{self.root} holds no goalbench results ({DATABASE_NAME} missing)")
            self._create(database)
        with _OPEN_DATABASES_LOCK:
            self._open(database, read_only)

    def _open(self, database: Path, read_only: bool) -> None:
        """Check (unless this process has it open already: see ``_OPEN_DATABASES``), connect and count the database."""
        if not database.is_file() or not _OPEN_DATABASES[_file_key(database)]:
            _check_database_file(database)
        connection = None
        try:
            connection = _connect_read_only(database) if read_only else self._connect(database)
            self._connection = connection
            self._check_schema()
            self._added_columns, self._added_tables = self._additions(add=not read_only)
            if not read_only:  # only in a store known to be goalbench's
                for folder in _SUBFOLDERS:
                    (self.root / folder).mkdir(exist_ok=True)
            self._database_key = _file_key(database)
            _OPEN_DATABASES[self._database_key] += 1
            self._open_count_held = True
        except BaseException as error:
            if connection is not None:
                connection.close()
            if isinstance(error, sqlite3.DatabaseError):
                raise _database_error(database, error) from error
            if isinstance(error, OSError):
                raise StoreError(f"cannot create {error.filename} ({_reason(error)})") from error
            raise

    def _create(self, database: Path) -> None:
        """Start a store in a new or empty folder. The database is built under a temporary name and linked into
        place whole, so no process ever opens a half-made (or empty) one, and of two processes creating the
        same store at once the second simply opens the first's."""
        if self.root.exists():
            entries = [entry for entry in self.root.iterdir() if not entry.name.startswith(_NEW_DATABASE_PREFIX)]
            if os.path.lexists(database):
                return
            if entries:
                raise StoreError(
                    f"{self.root} is not empty and holds no {DATABASE_NAME}; refusing to write results into it "
                    "(choose an empty or new --out folder)"
                )
        try:
            self.root.mkdir(parents=True, exist_ok=True)
        except OSError as error:
            raise StoreError(
                f"cannot create the results folder {self.root} ({_reason(error)}); choose a folder "
                "you can write (--out DIR)"
            ) from error
        if not os.access(self.root, os.W_OK | os.X_OK):
            raise StoreError(
                f"cannot write into {self.root} (permission denied); choose a folder you can write (--out DIR)"
            )
        temporary = self.root / f"{_NEW_DATABASE_PREFIX}{os.getpid()}-{time.monotonic_ns()}"
        try:
            connection = sqlite3.connect(temporary, isolation_level=None)
            try:
                connection.execute("PRAGMA journal_mode = WAL")
                connection.executescript(
                    f"BEGIN IMMEDIATE; {_SCHEMA} INSERT INTO meta VALUES ('schema_version', "
                    f"'{SCHEMA_VERSION}'); COMMIT;"
                )
            finally:
                connection.close()
            publish_new_file(temporary, database)  # False: another process was first, and its store is used
        except (OSError, sqlite3.Error) as error:
            raise StoreError(f"cannot create {database} ({_reason(error)})") from error
        finally:
            for suffix in ("", "-wal", "-shm", "-journal"):
                Path(f"{temporary}{suffix}").unlink(missing_ok=True)

    def _connect(self, database: Path) -> sqlite3.Connection:
        folders = [self.root / sub for sub in _SUBFOLDERS]
        blocked = [path for path in (self.root, database, *folders) if path.exists() and not os.access(path, os.W_OK)]
        if blocked:
            where = shlex.quote(str(self.root))
            raise StoreError(
                f"{self.root} is read-only ({blocked[0]} cannot be written), so no runs can be recorded in it. It can "
                f"still be read: replicate report {where} --report-dir DIR, replicate check {where}, replicate export "
                f"{where} --to DIR. To go on running it, copy the folder somewhere writable and pass the copy as --out."
            )
        connection = sqlite3.connect(database, timeout=60.0, isolation_level=None)
        connection.execute("PRAGMA busy_timeout = 60000")
        return connection

    def _check_schema(self) -> None:
        database = self.root / DATABASE_NAME
        tables = {row[0] for row in self._connection.execute("SELECT name FROM sqlite_master WHERE type='table'")}
        if "meta" in tables:
            row = self._connection.execute("SELECT value FROM meta WHERE key='schema_version'").fetchone()
            found = int(row[0]) if row else None
            if found != SCHEMA_VERSION:
                raise StoreError(
                    f"{database} was written with store schema version {found}, this goalbench "
                    f"reads version {SCHEMA_VERSION}; the store was left untouched. Use another --out folder, or "
                    "the goalbench version that wrote it."
                )
            return
        # goalbench creates a store whole (Store._create), so a database without its tables is someone else's.
        found_tables = f"tables {sorted(tables)}" if tables else "it has no tables"
        raise StoreError(f"{database} is not a goalbench store ({found_tables}); left untouched")

    def _additions(self, *, add: bool) -> tuple[frozenset[str], frozenset[str]]:
        """Which of what goalbench added after its schema version the store has: the columns ``_ADDED_COLUMNS`` of
        ``runs`` (``behaviour_version``, ``peak_rss_mb``, ``estimated_s``, ``estimate_source``) and the tables ``_ADDED_TABLES`` (``imports``: runs that came
        from records, ``replicate import``; ``timings``: each run's time per evaluated step). With ``add``, a store
        made before them gets them (nullable columns: rows made before them read as version 1 and an unmeasured
        peak; older code still reads the store)."""

        def present() -> tuple[frozenset[str], frozenset[str]]:
            columns = {row[1] for row in self._connection.execute("PRAGMA table_info(runs)")}
            tables = {row[0] for row in self._connection.execute("SELECT name FROM sqlite_master WHERE type='table'")}
            return frozenset(_ADDED_COLUMNS) & columns, frozenset(_ADDED_TABLES) & tables

        columns, tables = present()
        if (len(columns) == len(_ADDED_COLUMNS) and len(tables) == len(_ADDED_TABLES)) or not add:
            return columns, tables
        with self.transaction() as connection:
            columns, tables = present()  # another process may have added them meanwhile
            for column, kind in _ADDED_COLUMNS.items():
                if column not in columns:
                    connection.execute(f"ALTER TABLE runs ADD COLUMN {column} {kind}")
            for table, sql in _ADDED_TABLES.items():
                if table not in tables:
                    connection.execute(sql)
        return frozenset(_ADDED_COLUMNS), frozenset(_ADDED_TABLES)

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
        with _OPEN_DATABASES_LOCK:
            if self._open_count_held:  # closing twice counts once
                self._connection.close()
                _OPEN_DATABASES[self._database_key] -= 1
                self._open_count_held = False

    # -- runs ------------------------------------------------------------------------------------

    def ensure_run(
        self,
        *,
        run_id: str,
        spec_id: str,
        variant: str,
        method: str,
        task: str,
        seed: int,
        scale: str,
        config: dict[str, Any],
        budget: int,
    ) -> RunRecord:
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

    def ensure_unit(self, unit: RunUnit) -> RunRecord:
        """:meth:`ensure_run` for a planned run unit: its row, a member of the unit's (spec, variant)."""
        return self.ensure_run(
            run_id=unit.run_id,
            spec_id=unit.spec_id,
            variant=unit.variant,
            method=unit.method,
            task=unit.task,
            seed=unit.seed,
            scale=unit.scale,
            config=unit.config,
            budget=unit.budget,
        )

    def run(self, run_id: str, *, spec_id: str | None = None, variant: str | None = None) -> RunRecord:
        """The run as member (spec_id, variant); without them, as its first member."""
        added = ", ".join(column if column in self._added_columns else "NULL" for column in _ADDED_COLUMNS)
        row = self._connection.execute(
            "SELECT run_id, method, task, seed, scale, config, budget, status, progress, wall_time_s, versions,"
            f" git_commit, host, protocol, protocol_hash, error, {added} FROM runs WHERE run_id = ?",
            (run_id,),
        ).fetchone()
        if row is None:
            raise StoreError(f"no run {run_id} in {self.root}")
        if spec_id is None or variant is None:
            member = self._connection.execute(
                "SELECT spec_id, variant FROM members WHERE run_id = ? ORDER BY spec_id, variant LIMIT 1", (run_id,)
            ).fetchone()
            spec_id, variant = cast(tuple[str, str], member) if member else ("", "")
        return RunRecord(
            run_id=row[0],
            spec_id=spec_id,
            variant=variant,
            method=row[1],
            task=row[2],
            seed=row[3],
            scale=row[4],
            config=json.loads(row[5]),
            budget=row[6],
            status=row[7],
            progress=row[8],
            wall_time_s=row[9],
            versions=json.loads(row[10]) if row[10] else {},
            git_commit=row[11],
            host=row[12],
            protocol=row[13],
            protocol_hash=row[14],
            error=row[15],
            behaviour_version=1 if row[16] is None else row[16],
            peak_rss_mb=row[17],
            estimated_s=row[18],
            estimate_source=row[19],
        )

    def runs(self, spec_id: str | None = None) -> list[RunRecord]:
        """One record per (spec, variant, run) membership, of one spec or of all."""
        query = "SELECT m.spec_id, m.variant, m.run_id FROM members m JOIN runs r USING (run_id)"
        arguments: tuple[str, ...] = ()
        if spec_id is not None:
            query, arguments = query + " WHERE m.spec_id = ?", (spec_id,)
        rows = self._connection.execute(query + " ORDER BY m.spec_id, m.variant, r.task, r.seed", arguments).fetchall()
        return [self.run(run_id, spec_id=spec, variant=variant) for spec, variant, run_id in rows]

    def memberships(self) -> list[tuple[str, str, str]]:
        """Every (spec, variant, run) membership."""
        return [tuple(row) for row in self._connection.execute("SELECT spec_id, variant, run_id FROM members")]

    def spec_ids(self) -> list[str]:
        return [row[0] for row in self._connection.execute("SELECT DISTINCT spec_id FROM members ORDER BY spec_id")]

    # -- integrity (``replicate check``) -----------------------------------------------------------

    def integrity_problems(self) -> list[str]:
        """SQLite's ``PRAGMA integrity_check``: nothing when the database is sound, else what it found."""
        try:
            found = [row[0] for row in self._connection.execute("PRAGMA integrity_check").fetchall()]
        except sqlite3.DatabaseError as error:
            return [str(error)]
        return [] if found == ["ok"] else found

    def status_counts(self) -> dict[str, int]:
        """How many run rows have each status (a shared run counts once)."""
        return dict(self._connection.execute("SELECT status, COUNT(*) FROM runs GROUP BY status ORDER BY status"))

    def run_ids(self, status: str) -> list[str]:
        return [
            row[0]
            for row in self._connection.execute("SELECT run_id FROM runs WHERE status=? ORDER BY run_id", (status,))
        ]

    def finished_runs_without_curves(self) -> list[str]:
        return [
            row[0]
            for row in self._connection.execute(
                "SELECT run_id FROM runs WHERE status='finished' AND run_id NOT IN (SELECT run_id FROM curves)"
                " ORDER BY run_id"
            )
        ]

    def members_without_run(self) -> list[tuple[str, str, str]]:
        """(spec, variant, run) memberships whose run has no row."""
        return [
            tuple(row)
            for row in self._connection.execute(
                "SELECT spec_id, variant, run_id FROM members WHERE run_id NOT IN (SELECT run_id FROM runs)"
                " ORDER BY spec_id, variant, run_id"
            )
        ]

    def mark_started(
        self,
        run_id: str,
        *,
        versions: dict[str, str],
        git_commit: str | None,
        host: str,
        protocol: str,
        protocol_hash: str,
        behaviour_version: int,
    ) -> None:
        with self.transaction() as connection:
            connection.execute(
                "UPDATE runs SET status='running', versions=?, git_commit=?, host=?, protocol=?, protocol_hash=?,"
                " behaviour_version=?, started_at=COALESCE(started_at, ?), error=NULL"
                " WHERE run_id=? AND status != 'finished'",
                (
                    json.dumps(versions, sort_keys=True),
                    git_commit,
                    host,
                    protocol,
                    protocol_hash,
                    behaviour_version,
                    time.time(),
                    run_id,
                ),
            )

    def mark_finished(self, run_id: str) -> None:
        with self.transaction() as connection:
            connection.execute("UPDATE runs SET status='finished', finished_at=? WHERE run_id=?", (time.time(), run_id))

    def mark_failed(self, run_id: str, error: str) -> None:
        with self.transaction() as connection:
            connection.execute("UPDATE runs SET status='failed', error=? WHERE run_id=?", (error, run_id))

    # -- curves and artifacts ----------------------------------------------------------------------

    def record(
        self,
        run_id: str,
        step: int,
        scalars: dict[str, float],
        arrays: dict[str, np.ndarray],
        *,
        progress: int,
        wall_time_s: float,
        peak_rss_mb: float | None = None,
    ) -> None:
        """Write one step's scalars and arrays and the run's progress in a single transaction; ``peak_rss_mb`` (the
        training process's peak resident memory so far) raises the run's stored peak."""
        with self.transaction() as connection:
            connection.executemany(
                "INSERT OR REPLACE INTO curves VALUES (?, ?, ?, ?)",
                [(run_id, step, name, float(value)) for name, value in scalars.items()],
            )
            connection.executemany(
                "INSERT OR REPLACE INTO artifacts VALUES (?, ?, ?, ?)",
                [(run_id, step, name, _encode_array(array)) for name, array in arrays.items()],
            )
            if peak_rss_mb is None:
                connection.execute(
                    "UPDATE runs SET progress=?, wall_time_s=? WHERE run_id=?", (progress, wall_time_s, run_id)
                )
            else:
                connection.execute(
                    f"UPDATE runs SET progress=?, wall_time_s=?, {_RAISE_PEAK} WHERE run_id=?",
                    (progress, wall_time_s, peak_rss_mb, run_id),
                )

    def note_estimates(self, estimates: dict[str, tuple[float, str]]) -> None:
        """Keep each run's first cost estimate (seconds, source), made before it first started; a run that has one,
        or is finished, keeps what it has, so the estimate stays the one made before any of it ran."""
        with self.transaction() as connection:
            connection.executemany(
                "UPDATE runs SET estimated_s=?, estimate_source=? WHERE run_id=? AND estimated_s IS NULL"
                " AND status != 'finished'",
                [(seconds, source, run_id) for run_id, (seconds, source) in estimates.items()],
            )

    def raise_peak_memory(self, run_id: str, peak_rss_mb: float) -> None:
        """Raise the run's stored peak resident memory to ``peak_rss_mb`` if that is more (after a checkpoint, and at
        the end of a run's segment)."""
        with self.transaction() as connection:
            connection.execute(f"UPDATE runs SET {_RAISE_PEAK} WHERE run_id=?", (peak_rss_mb, run_id))

    def discard_after(self, run_id: str, step: int) -> None:
        """Drop what a killed run wrote after its last checkpoint; the resumed run writes it again."""
        with self.transaction() as connection:
            connection.execute("DELETE FROM curves WHERE run_id=? AND step>?", (run_id, step))
            connection.execute("DELETE FROM artifacts WHERE run_id=? AND step>?", (run_id, step))
            if "timings" in self._added_tables:
                connection.execute("DELETE FROM timings WHERE run_id=? AND step>?", (run_id, step))

    def record_timing(self, run_id: str, step: int, wall_time_s: float, cpu_time_s: float | None) -> None:
        """The run's cumulative wall and CPU time once everything of ``step`` is done (its checkpoint included)."""
        with self.transaction() as connection:
            connection.execute(
                "INSERT OR REPLACE INTO timings VALUES (?, ?, ?, ?)", (run_id, step, wall_time_s, cpu_time_s)
            )

    def timings(self, run_id: str) -> list[tuple[int, float, float | None]]:
        """(step, cumulative wall seconds, cumulative CPU seconds or None) per evaluated step, in step order; empty
        for runs made before runs measured them."""
        if "timings" not in self._added_tables:
            return []
        rows = self._connection.execute(
            "SELECT step, wall_time_s, cpu_time_s FROM timings WHERE run_id=? ORDER BY step", (run_id,)
        )
        return [(int(row[0]), float(row[1]), None if row[2] is None else float(row[2])) for row in rows]

    def curve(self, run_id: str, name: str) -> tuple[np.ndarray, np.ndarray]:
        rows = self._connection.execute(
            "SELECT step, value FROM curves WHERE run_id=? AND name=? ORDER BY step", (run_id, name)
        ).fetchall()
        steps = np.array([row[0] for row in rows], dtype=np.int64)
        values = np.array([np.nan if row[1] is None else row[1] for row in rows], dtype=np.float64)
        return steps, values

    def curve_names(self, run_id: str) -> list[str]:
        return [
            row[0]
            for row in self._connection.execute(
                "SELECT DISTINCT name FROM curves WHERE run_id=? ORDER BY name", (run_id,)
            )
        ]

    def points(self, run_id: str) -> list[tuple[str, int, float | None]]:
        """Every scalar point of the run as (metric, step, value), by metric then step; a NaN is None."""
        return [
            tuple(row)
            for row in self._connection.execute(
                "SELECT name, step, value FROM curves WHERE run_id=? ORDER BY name, step", (run_id,)
            )
        ]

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

    def artifact_steps(self, run_id: str, name: str) -> list[int]:
        """The steps at which the run stored artifact ``name``."""
        return [
            row[0]
            for row in self._connection.execute(
                "SELECT step FROM artifacts WHERE run_id=? AND name=? ORDER BY step", (run_id, name)
            )
        ]

    def artifact_names(self, run_id: str) -> list[str]:
        return [
            row[0]
            for row in self._connection.execute(
                "SELECT DISTINCT name FROM artifacts WHERE run_id=? ORDER BY name", (run_id,)
            )
        ]

    def export_run(self, run_id: str) -> dict[str, Any]:
        """A finished run as a text record: its identity, config, provenance, memberships, its peak resident memory
        where it was measured (``peak_rss_mb``; records made before runs measured it lack the field, and an imported
        run exports as its record, byte for byte), its ``timings`` where measured, and every scalar curve (arrays are left out and counted), so
        reference runs can live in the repository as JSON."""
        run = self.run(run_id)
        if run.status != "finished":
            raise StoreError(f"run {run_id} is {run.status}: only finished runs are exported")
        members = self._connection.execute(
            "SELECT spec_id, variant FROM members WHERE run_id=? ORDER BY spec_id, variant", (run_id,)
        ).fetchall()
        curves = {}
        for name in self.curve_names(run_id):
            steps, values = self.curve(run_id, name)
            curves[name] = [
                [int(step), None if np.isnan(value) else float(value)] for step, value in zip(steps, values)
            ]
        arrays = self._connection.execute("SELECT COUNT(*) FROM artifacts WHERE run_id=?", (run_id,)).fetchone()[0]
        arrays += self.imported_runs().get(run_id, ("", 0))[1]  # an imported run's arrays stayed in its record's store
        return {
            "schema": SCHEMA_VERSION,
            "run_id": run.run_id,
            "method": run.method,
            "task": run.task,
            "seed": run.seed,
            "scale": run.scale,
            "budget": run.budget,
            "config": run.config,
            "members": [list(member) for member in members],
            "protocol": run.protocol,
            "protocol_hash": run.protocol_hash,
            "versions": run.versions,
            "git_commit": run.git_commit,
            "host": run.host,
            "wall_time_s": run.wall_time_s,
            "behaviour_version": run.behaviour_version,
            "curves": curves,
            "arrays_left_out": arrays,
        } | self._measured_fields(run)

    def _measured_fields(self, run: RunRecord) -> dict[str, Any]:
        """A record's optional fields, each absent where the run lacks it (made before runs measured it: those
        records keep their content hash): its peak memory, its first cost estimate and its timings."""
        fields: dict[str, Any] = {"peak_rss_mb": run.peak_rss_mb}
        fields |= {"estimated_s": run.estimated_s, "estimate_source": run.estimate_source}
        return {name: value for name, value in fields.items() if value is not None} | self._timings_field(run.run_id)

    def _timings_field(self, run_id: str) -> dict[str, Any]:
        """A record's ``timings`` ([step, wall s, CPU s or null] per evaluated step), absent where the run has none
        (made before runs measured them: those records keep their content hash)."""
        timings = self.timings(run_id)
        return {"timings": [list(row) for row in timings]} if timings else {}

    def add_records(self, new: list[dict[str, Any]], memberships: list[tuple[str, str, str]]) -> None:
        """Store exported run records (``replicate import``) in one transaction: each new record's finished row and
        curves, the record each came from (``imports``), and the (spec, variant, run) ``memberships``. A run id already
        stored is refused, whole: the caller decides what is new."""
        now = time.time()
        with self.transaction() as connection:
            for record in new:
                try:
                    connection.execute(
                        "INSERT INTO runs (run_id, method, task, seed, scale, config, budget, status, protocol,"
                        " protocol_hash, versions, git_commit, host, created_at, started_at, finished_at, wall_time_s,"
                        " progress, behaviour_version, peak_rss_mb, estimated_s, estimate_source) VALUES (?, ?, ?, ?,"
                        " ?, ?, ?, 'finished', ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
                        (
                            record["run_id"],
                            record["method"],
                            record["task"],
                            record["seed"],
                            record["scale"],
                            json.dumps(record["config"], sort_keys=True),
                            record["budget"],
                            record["protocol"],
                            record["protocol_hash"],
                            json.dumps(record["versions"], sort_keys=True),
                            record["git_commit"],
                            record["host"],
                            now,
                            now,
                            now,
                            record["wall_time_s"],
                            record["budget"],
                            record["behaviour_version"],
                            record.get("peak_rss_mb"),  # records made before runs measured it lack it
                            record.get("estimated_s"),
                            record.get("estimate_source"),
                        ),
                    )
                except sqlite3.IntegrityError as error:
                    raise StoreError(
                        f"run {record['run_id']} is already in {self.root}; nothing was imported"
                    ) from error
                connection.executemany(
                    "INSERT INTO curves VALUES (?, ?, ?, ?)",
                    [
                        (record["run_id"], step, name, value)
                        for name, points in record["curves"].items()
                        for step, value in points
                    ],
                )
                connection.executemany(
                    "INSERT INTO timings VALUES (?, ?, ?, ?)",
                    [(record["run_id"], step, wall, cpu) for step, wall, cpu in record.get("timings", [])],
                )
                connection.execute(
                    "INSERT INTO imports VALUES (?, ?, ?)",
                    (record["run_id"], record["content_hash"], record["arrays_left_out"]),
                )
            connection.executemany("INSERT OR IGNORE INTO members VALUES (?, ?, ?)", memberships)

    def imported_runs(self) -> dict[str, tuple[str, int]]:
        """The runs that came from records (``replicate import``): run id -> (the record's content hash, the arrays
        its record left out)."""
        if "imports" not in self._added_tables:
            return {}
        rows = self._connection.execute("SELECT run_id, content_hash, arrays_left_out FROM imports")
        return {row[0]: (row[1], row[2]) for row in rows}

    # -- checkpoints and locks ---------------------------------------------------------------------

    def checkpoint_path(self, run_id: str) -> Path:
        return self.root / "checkpoints" / f"{run_id}.pkl"

    def save_checkpoint(self, run_id: str, payload: dict[str, Any]) -> None:
        """Write atomically: a reader (or a crash) sees the previous checkpoint or the new one, whole."""
        _write_pickle(self.checkpoint_path(run_id), payload)

    def load_checkpoint(self, run_id: str) -> dict[str, Any] | None:
        path = self.checkpoint_path(run_id)
        if not path.exists():
            return None
        with open(path, "rb") as handle:
            return pickle.load(handle)

    def remove_checkpoint(self, run_id: str) -> None:
        self.checkpoint_path(run_id).unlink(missing_ok=True)

    def final_state_path(self, run_id: str) -> Path:
        """Where a run planned with ``keep_final_state`` keeps its method's state at the end of training (the state
        its last evaluation was made from), for result bundles; other runs keep none."""
        return self.root / "final" / f"{run_id}.pkl"

    def save_final_state(self, run_id: str, state: dict[str, Any]) -> None:
        path = self.final_state_path(run_id)
        path.parent.mkdir(exist_ok=True)
        _write_pickle(path, state)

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

    def lock_held(self, run_id: str) -> bool:
        """Whether a live process (this one included) holds the run's lock now. Probed with a non-blocking shared
        lock on a read-only handle, released at once: the holder is not disturbed and nothing is written."""
        try:
            handle = open(self.root / "locks" / f"{run_id}.lock", "rb")
        except FileNotFoundError:
            return False
        with handle:
            try:
                fcntl.flock(handle, fcntl.LOCK_SH | fcntl.LOCK_NB)
            except BlockingIOError:
                return True
            fcntl.flock(handle, fcntl.LOCK_UN)
            return False

    def runs_in_progress(self) -> list[str]:
        """The unfinished runs a live process holds now (being trained, or about to be), sorted by id."""
        unfinished = self._connection.execute("SELECT run_id FROM runs WHERE status != 'finished' ORDER BY run_id")
        return [row[0] for row in unfinished.fetchall() if self.lock_held(row[0])]

    def recording_dir(self, run_id: str) -> Path:
        path = self.root / "recordings" / run_id
        path.mkdir(parents=True, exist_ok=True)
        return path


def _write_pickle(path: Path, payload: Any) -> None:
    """Write atomically: a reader (or a crash) sees the previous file or the new one, whole."""
    temporary = path.with_suffix(".tmp")
    with open(temporary, "wb") as handle:
        pickle.dump(payload, handle, protocol=pickle.HIGHEST_PROTOCOL)
        handle.flush()
        os.fsync(handle.fileno())
    os.replace(temporary, path)
