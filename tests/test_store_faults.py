"""A results store fails safe and gives users their data: damaged, foreign or unwritable stores are refused with a
message saying what to do and left byte for byte as they were; a read-only store can be reported, checked and
exported; `replicate check` finds what is wrong; verdicts say when other processes are still running; exports
write CSV (and Parquet) tables."""

from __future__ import annotations

import contextlib
import csv
import dataclasses
import io
import multiprocessing
import os
import pickle
import re
import shutil
import sqlite3
import subprocess
import sys
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from goalbench.replication import cli, exports
from goalbench.replication.runner import RunUnit, execute_run, plan_runs
from goalbench.replication.spec import load_specs
from goalbench.replication.store import Store, StoreError
from helpers import ensure_run

NOBODY = 65534


def run_cli(*args: str) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = cli.main([str(arg) for arg in args])
    return code, out.getvalue(), err.getvalue()


def snapshot(folder: Path) -> dict[str, bytes | None]:
    """Every entry below ``folder``: a file's bytes, None for a folder (so a new file or folder shows too)."""
    return {
        str(path.relative_to(folder)): path.read_bytes() if path.is_file() else None
        for path in sorted(folder.rglob("*"))
    }


TASK = "goalbench/Box2DGrid-v1"


def make_store(root: Path) -> Path:
    """Two finished runs (``done`` shared by two results), one pending; curves at steps 0 and 2 (the budget). The task
    is a registered one: an exported record carries its physics fingerprint."""
    store = Store(root)
    for run_id, seed in (("done", 0), ("also", 1), ("todo", 2)):
        ensure_run(store, run_id, spec_id="fig-2.1", variant="odac", task=TASK, seed=seed, config={"lr": 0.1})
        store.record(
            run_id,
            0,
            {"eval/d": 1.0 + seed, "eval/nan": float("nan")},
            {"map": np.zeros((8, 8))},
            progress=0,
            wall_time_s=0.0,
        )
        store.record(run_id, 2, {"eval/d": 0.25 + seed}, {}, progress=2, wall_time_s=1.0)
        if run_id != "todo":
            store.mark_finished(run_id)
    ensure_run(store, "done", spec_id="table-2.1", variant="odac", task=TASK, config={"lr": 0.1})
    store.close()
    return root


@pytest.fixture
def shared_tmp() -> Iterator[Path]:
    """A folder the nobody user can reach (pytest's tmp_path is private to its user), removed afterwards."""
    folder = Path(tempfile.mkdtemp(prefix="goalbench-faults-"))
    folder.chmod(0o755)
    yield folder
    for path in (folder, *folder.rglob("*")):
        if path.is_dir() and not path.is_symlink():
            path.chmod(0o755)
    shutil.rmtree(folder)


def unprivileged(function: Callable[..., Any], *args: Any) -> Any:
    """``function(*args)`` where file permissions apply: root ignores them, so as root it runs in a forked child
    that becomes the nobody user (the result comes back pickled)."""
    if os.geteuid() != 0:
        return function(*args)
    read_end, write_end = os.pipe()
    pid = os.fork()
    if pid == 0:  # the child: never returns into pytest
        try:
            os.close(read_end)
            os.setgid(NOBODY)
            os.setuid(NOBODY)
            try:
                payload = pickle.dumps(("returned", function(*args)))
            except BaseException as error:  # noqa: BLE001 (handed to the parent)
                payload = pickle.dumps(("raised", RuntimeError(f"{type(error).__name__}: {error}")))
            with os.fdopen(write_end, "wb") as pipe:
                pipe.write(payload)
        finally:
            os._exit(0)
    os.close(write_end)
    with os.fdopen(read_end, "rb") as pipe:
        data = pipe.read()
    os.waitpid(pid, 0)
    kind, value = pickle.loads(data)
    if kind == "raised":
        raise value
    return value


def execute(database: Path, statement: str, rows: list[tuple[Any, ...]] | None = None) -> None:
    """One statement in its own connection, committed and closed (so no write-ahead log is left behind)."""
    with contextlib.closing(sqlite3.connect(database)) as connection:
        connection.executemany(statement, rows) if rows is not None else connection.execute(statement)
        connection.commit()


def make_read_only(folder: Path) -> None:
    """chmod -R a-w"""
    for path in sorted(folder.rglob("*"), reverse=True) + [folder]:
        path.chmod(path.stat().st_mode & ~0o222)


@contextlib.contextmanager
def held_by_another_process(root: Path, run_id: str) -> Iterator[None]:
    """A child process holds the run's lock (as a replicate process training it does) until the block ends."""
    ready_read, ready_write = os.pipe()
    done_read, done_write = os.pipe()
    pid = os.fork()
    if pid == 0:
        try:
            store = Store(root)
            with store.run_lock(run_id) as held:
                os.write(ready_write, b"1" if held else b"0")
                os.read(done_read, 1)
        finally:
            os._exit(0)
    try:
        assert os.read(ready_read, 1) == b"1", "the child could not take the lock"
        yield
    finally:
        os.write(done_write, b"x")
        os.waitpid(pid, 0)
        for descriptor in (ready_read, ready_write, done_read, done_write):
            os.close(descriptor)


COMMANDS = {
    "run": lambda root: ("fig-2.1", "--scale", "smoke", "--jobs", "1", "--no-recordings", "--out", root),
    "report": lambda root: ("report", root),
    "check": lambda root: ("check", root),
    "export": lambda root: ("export", root, "--to", root.parent / "exported", "--format", "csv"),
}


def assert_refused_untouched(root: Path, *needles: str) -> None:
    """Every command and both ways of opening a store refuse ``root`` with the needles in the message, changing
    nothing (an export folder is not even created)."""
    before = snapshot(root.parent)
    for name, command in COMMANDS.items():
        code, out, err = run_cli(*command(root))
        assert code == 2, (name, out, err)
        assert err.startswith("replicate: error: ") and "Traceback" not in err, (name, err)
        for needle in needles:
            assert needle in err, (name, needle, err)
        assert snapshot(root.parent) == before, name
    for read_only in (False, True):
        with pytest.raises(StoreError, match=re.escape(needles[0])):
            Store(root, read_only=read_only)
    assert snapshot(root.parent) == before


# -- damaged, foreign and misplaced stores -------------------------------------------------------------


def test_an_empty_database_is_refused_never_started_afresh(tmp_path):
    root = make_store(tmp_path / "out")
    (root / "results.sqlite").write_bytes(b"")
    assert_refused_untouched(
        root, "results.sqlite is empty (0 bytes)", "never starts a new store", f"mv {root} {root}.damaged"
    )


def _damaged(data: bytes, kind: str) -> bytes:
    if kind == "truncated":
        return data[:8192]
    if kind == "header only":
        return data[:60]
    if kind == "garbage":
        return b"not a database, just text\n" * 400
    assert kind == "first page garbled"  # the header is intact: SQLite itself finds the damage on the first read
    return data[:100] + b"\xff" * 3996 + data[4096:]


@pytest.mark.parametrize(
    "kind, why",
    [
        ("truncated", "its header counts"),
        ("header only", "inside the SQLite header"),
        ("garbage", "does not start with the SQLite header"),
        ("first page garbled", "database disk image is malformed"),
    ],
)
def test_a_truncated_or_garbage_database_is_refused_untouched(tmp_path, kind, why):
    root = make_store(tmp_path / "out")
    database = root / "results.sqlite"
    database.write_bytes(_damaged(database.read_bytes(), kind))
    assert_refused_untouched(root, "results.sqlite is not a readable SQLite database", why, f"mv {root}")


@pytest.mark.parametrize("schema", ["CREATE TABLE other (x)", None])
def test_a_foreign_database_is_refused_untouched(tmp_path, schema):
    root = tmp_path / "foreign"
    root.mkdir()
    execute(root / "results.sqlite", schema or "PRAGMA user_version = 7")  # None: a valid database, no tables
    assert_refused_untouched(root, "is not a goalbench store", "tables ['other']" if schema else "it has no tables")


def test_out_that_is_a_file_or_under_one_is_refused(tmp_path):
    notes = tmp_path / "notes.txt"
    notes.write_text("mine")
    code, _, err = run_cli(*COMMANDS["run"](notes))
    assert code == 2 and f"{notes} is a file, not a folder" in err
    code, _, err = run_cli(*COMMANDS["run"](notes / "out"))
    assert code == 2 and f"cannot create the results folder {notes / 'out'} (not a directory)" in err
    store = make_store(tmp_path / "store")
    before = snapshot(tmp_path)
    code, _, err = run_cli("report", store, "--report-dir", notes / "report")
    assert code == 2 and f"cannot write the report into {notes / 'report'} ({notes} is a file, not a folder)" in err
    assert snapshot(tmp_path) == before and notes.read_text() == "mine"


def test_out_in_a_read_only_folder_is_refused(shared_tmp):
    locked = shared_tmp / "locked"
    locked.mkdir()
    store = make_store(shared_tmp / "store")
    make_read_only(locked)
    make_read_only(store)
    before = snapshot(shared_tmp)
    for root, needle in (
        (locked / "out", f"cannot create the results folder {locked / 'out'} (permission denied)"),
        (locked, f"cannot write into {locked} (permission denied)"),
        (store, f"{store} is read-only"),
    ):
        code, _, err = unprivileged(run_cli, *COMMANDS["run"](root))
        assert code == 2 and needle in err and "Traceback" not in err, err
    assert f"replicate report {store} --report-dir DIR" in err and "copy the folder" in err
    assert snapshot(shared_tmp) == before


# -- reading a store read-only -------------------------------------------------------------------------


def test_a_read_only_store_is_reported_elsewhere_and_left_as_it_was(shared_tmp):
    original = make_store(shared_tmp / "original")
    # Without the reference runs: their import builds tasks (fingerprints), which can deadlock in a forked child.
    code, _, _ = run_cli("report", original, "--report-dir", shared_tmp / "expected", "--no-reference-runs")
    assert code == 0
    store = shared_tmp / "store"
    shutil.copytree(original, store)
    make_read_only(store)
    before = snapshot(store)
    code, out, err = unprivileged(run_cli, "report", store, "--no-reference-runs")
    assert code == 2 and "the store is read-only" in err and f"replicate report {store} --report-dir DIR" in err
    writable = shared_tmp / "reports"
    writable.mkdir(mode=0o777)
    writable.chmod(0o777)
    code, out, err = unprivileged(run_cli, "report", store, "--report-dir", writable / "ch2", "--no-reference-runs")
    assert code == 0, err
    assert (
        "C-2.1a" in out
        and (writable / "ch2" / "index.md").read_text() == (shared_tmp / "expected" / "index.md").read_text()
    )
    assert snapshot(store) == before  # no report/, -wal or -shm file appeared


def test_opening_read_only_leaves_a_writable_folder_as_it_was_and_cannot_write(tmp_path):
    root = make_store(tmp_path / "out")
    before = snapshot(root)
    store = Store(root, read_only=True)
    assert {run.run_id for run in store.runs()} == {"done", "also", "todo"}
    with pytest.raises(sqlite3.OperationalError, match="readonly"):
        store.mark_failed("todo", "no")
    store.close()
    assert snapshot(root) == before


def _store_with_unmerged_log(source: Path, copy: Path) -> None:
    """A copy of a store taken while a writer still had recent writes only in its write-ahead log."""
    make_store(source)
    writer = sqlite3.connect(source / "results.sqlite", isolation_level=None)
    writer.execute("PRAGMA wal_autocheckpoint = 0")
    writer.execute("UPDATE runs SET status='finished' WHERE run_id='todo'")
    shutil.copytree(source, copy)
    writer.close()
    assert (copy / "results.sqlite-wal").stat().st_size > 0


def test_a_read_only_folder_with_a_write_ahead_log_is_read_with_it(shared_tmp):
    store, without_index = shared_tmp / "copy", shared_tmp / "without-shm"
    _store_with_unmerged_log(shared_tmp / "source", store)
    shutil.copytree(store, without_index)
    (without_index / "results.sqlite-shm").unlink()
    make_read_only(store)
    make_read_only(without_index)
    before = snapshot(store)

    def statuses(root: Path) -> dict[str, str]:
        opened = Store(root, read_only=True)
        try:
            return {run.run_id: run.status for run in opened.runs()}
        finally:
            opened.close()

    assert unprivileged(statuses, store)["todo"] == "finished"  # only the log says so
    assert snapshot(store) == before
    with pytest.raises(RuntimeError, match="write-ahead log .*results.sqlite-wal.* copy the folder somewhere writable"):
        unprivileged(statuses, without_index)


# -- replicate check -----------------------------------------------------------------------------------


def test_check_says_clean_and_changes_nothing(tmp_path):
    root = make_store(tmp_path / "out")
    before = snapshot(root)
    code, out, _ = run_cli("check", root)
    assert code == 0, out
    assert "SQLite integrity check: ok" in out and "store schema version 2" in out
    assert "runs: 2 finished, 1 pending" in out and "todo (fig-2.1 odac" in out and out.endswith("check: clean\n")
    assert snapshot(root) == before


def test_check_reports_unfinished_failed_and_orphaned_runs_without_disturbing_a_holder(tmp_path):
    root = make_store(tmp_path / "out")
    store = Store(root)
    for run_id in ("busy", "stale", "bad", "empty"):
        ensure_run(store, run_id, spec_id="fig-2.1", variant="odac", task="goalbench/A-v1", seed=9)
    for run_id in ("busy", "stale"):
        store.mark_started(
            run_id, versions={}, git_commit=None, host="h", protocol="p", protocol_hash="x", behaviour_version=1
        )
    store.save_checkpoint("stale", {"step": 1})
    store.mark_failed("bad", "FloatingPointError: non-finite training diagnostics at step 4")
    store.mark_finished("empty")
    store.save_checkpoint("gone", {"step": 1})
    store.close()
    execute(root / "results.sqlite", "INSERT INTO members VALUES ('fig-2.1', 'odac', 'vanished')")
    with held_by_another_process(root, "busy"):
        before = snapshot(root)  # the holder has the store open, with its write-ahead log
        code, out, _ = run_cli("check", root)
        assert snapshot(root) == before
        other = Store(root)
        with other.run_lock("busy") as taken:
            assert not taken  # the holder still holds it
        other.close()
    assert code == 1, out
    assert "runs: 1 failed, 3 finished, 1 pending, 2 running" in out
    assert "busy (fig-2.1 odac, goalbench/A-v1, seed 9, quick; step 0 of 2): being trained by a live process now" in out
    assert (
        "stale (" in out
        and "interrupted: no process holds it; the next 'replicate run' resumes it from its checkpoint" in out
    )
    assert "bad (" in out and "FloatingPointError: non-finite training diagnostics at step 4" in out
    assert "checkpoints without a run: 1\n  checkpoints/gone.pkl" in out
    assert "finished runs without curves: 1\n  empty" in out
    assert "memberships without a run: 1\n  fig-2.1 odac: vanished" in out
    assert out.endswith(
        "check: 1 failed run; 1 checkpoint without a run; 1 finished run without curves; 1 membership without a run\n"
    )


def test_check_finds_damage_that_only_the_integrity_check_sees(tmp_path):
    root = make_store(tmp_path / "out")
    database = root / "results.sqlite"
    execute(database, "INSERT INTO curves VALUES ('done', ?, 'eval/many', ?)", [(s, s) for s in range(3000)])
    with contextlib.closing(sqlite3.connect(database)) as connection:
        page_size = connection.execute("PRAGMA page_size").fetchone()[0]
        curves_root = connection.execute("SELECT rootpage FROM sqlite_master WHERE name='curves'").fetchone()[0]
    data = bytearray(database.read_bytes())
    data[(curves_root - 1) * page_size : (curves_root - 1) * page_size + 8] = bytes(8)  # the curves tree's root page
    database.write_bytes(bytes(data))
    before = snapshot(root)
    code, out, _ = run_cli("check", root)
    assert code == 1 and "SQLite integrity check: FAILED" in out and "the SQLite integrity check failed" in out
    assert snapshot(root) == before


# -- runs in progress and partial verdicts ------------------------------------------------------------


def test_runs_in_progress_are_the_unfinished_runs_a_live_process_holds(tmp_path):
    root = make_store(tmp_path / "out")
    store = Store(root, read_only=True)
    assert store.runs_in_progress() == []
    with held_by_another_process(root, "todo"):
        assert store.runs_in_progress() == ["todo"] and store.lock_held("todo") and not store.lock_held("done")
    with held_by_another_process(root, "done"):
        assert store.runs_in_progress() == []  # a finished run is final, whoever holds it
    assert store.runs_in_progress() == []
    store.close()


def test_verdicts_say_they_are_partial_while_another_process_runs(tmp_path):
    root = tmp_path / "out"
    Store(root).close()
    held = plan_runs(load_specs()["fig-2.1"], "smoke", 2)[0].run_id
    command = ("fig-2.1", "--scale", "smoke", "--seeds", "2", "--jobs", "1", "--no-recordings", "--out", root)
    with held_by_another_process(root, held):
        code, out, _ = run_cli(*command)
    assert code == 0 and "1 busy, 1 finished" in out
    lines = out.splitlines()
    partial = lines.index("PARTIAL: 1 run is still running in another process; these verdicts will change")
    assert partial < min(number for number, line in enumerate(lines) if "C-2.1a" in line)
    assert "PARTIAL: 1 run is still running in another process" in (Path(root) / "report" / "index.md").read_text()
    code, out, _ = run_cli(*command)
    assert code == 0 and "1 finished, 1 skipped" in out and "PARTIAL" not in out
    assert "PARTIAL" not in (Path(root) / "report" / "index.md").read_text()


def grid_run(budget: int) -> RunUnit:
    """Fig 2.1's tabular ODAC run on the grid for ``budget`` iterations, evaluated and checkpointed every 100."""
    unit = plan_runs(load_specs()["fig-2.1"], "smoke", 1)[0]
    return dataclasses.replace(unit, budget=budget, eval_every=min(budget, 100), checkpoint_every=min(budget, 100))


def test_a_run_another_process_holds_is_busy_and_left_as_it_was(tmp_path):
    root = tmp_path / "out"
    unit = grid_run(10)
    Store(root).close()
    with held_by_another_process(root, unit.run_id):
        assert execute_run(unit, str(root)) == "busy"
        store = Store(root, read_only=True)
        run = store.run(unit.run_id)
        assert (run.status, run.progress, store.curve_names(unit.run_id)) == ("pending", 0, [])
        assert store.load_checkpoint(unit.run_id) is None and store.runs_in_progress() == [unit.run_id]
        store.close()
    assert execute_run(unit, str(root)) == "finished"  # released: the next process trains it


def _execute_when_released(unit: RunUnit, root: str, barrier: Any, outcomes: Any) -> None:
    barrier.wait()
    outcomes.put(execute_run(unit, root))


def test_two_processes_released_together_on_one_run_train_it_once(tmp_path):
    """The first to take the run's lock trains it; the other finds it busy and leaves it alone, so the curves are
    those of one uninterrupted run."""
    root, reference = tmp_path / "out", tmp_path / "reference"
    unit = grid_run(400)  # long enough for the second process to find it held
    Store(root).close()
    context = multiprocessing.get_context("fork")  # as held_by_another_process: no second import of torch
    barrier, outcomes = context.Barrier(2, timeout=60), context.Queue()
    workers = [
        context.Process(target=_execute_when_released, args=(unit, str(root), barrier, outcomes)) for _ in range(2)
    ]
    for process in workers:
        process.start()
    results = sorted(outcomes.get(timeout=300) for _ in workers)
    for process in workers:
        process.join(60)
    assert results == ["busy", "finished"]
    assert execute_run(unit, str(reference)) == "finished"
    trained, alone = Store(root, read_only=True), Store(reference, read_only=True)
    try:
        assert trained.integrity_problems() == [] and trained.status_counts() == {"finished": 1}
        assert trained.run(unit.run_id).progress == unit.budget and trained.load_checkpoint(unit.run_id) is None
        assert trained.points(unit.run_id) == alone.points(unit.run_id)
    finally:
        trained.close()
        alone.close()


# -- exports -------------------------------------------------------------------------------------------


def _table(path: Path) -> list[dict[str, str]]:
    with open(path, newline="") as handle:
        return list(csv.DictReader(handle))


def test_export_csv_writes_every_point_of_every_membership_and_the_final_values(tmp_path):
    root = make_store(tmp_path / "out")
    before = snapshot(root)
    to = tmp_path / "tables"
    code, out, _ = run_cli("export", root, "--to", to, "--format", "csv")
    assert code == 0 and "2 finished runs (3 memberships)" in out and "1 unfinished run left out" in out
    curves = _table(to / "curves.csv")
    assert (
        tuple(curves[0])
        == exports.TABLE_COLUMNS
        == ("run_id", "spec", "variant", "method", "task", "seed", "scale", "metric", "step", "value")
    )
    assert len(curves) == 3 * 3  # (done in fig-2.1 and table-2.1, also) x (eval/d at 0 and 2, eval/nan at 0)
    assert {
        "run_id": "done",
        "spec": "table-2.1",
        "variant": "odac",
        "method": "m:M",
        "task": TASK,
        "seed": "0",
        "scale": "quick",
        "metric": "eval/d",
        "step": "2",
        "value": "0.25",
    } in curves
    assert [row["value"] for row in curves if row["metric"] == "eval/nan"] == ["", "", ""]
    final = _table(to / "final_values.csv")
    assert [(row["run_id"], row["spec"], row["metric"], row["step"], float(row["value"])) for row in final] == [
        ("done", "fig-2.1", "eval/d", "2", 0.25),
        ("also", "fig-2.1", "eval/d", "2", 1.25),
        ("done", "table-2.1", "eval/d", "2", 0.25),
    ]
    assert snapshot(root) == before
    exported = snapshot(to)
    code, out, _ = run_cli("export", root, "--to", to, "--format", "csv")
    assert code == 0 and "0 written, 2 already there" in out and snapshot(to) == exported


def test_export_never_overwrites_a_table_that_differs(tmp_path):
    root = make_store(tmp_path / "out")
    to = tmp_path / "tables"
    to.mkdir()
    (to / "curves.csv").write_text("mine\n")
    code, _, err = run_cli("export", root, "--to", to, "--format", "csv")
    assert code == 2 and f"{to / 'curves.csv'} exists and differs from this export" in err
    assert snapshot(to) == {"curves.csv": b"mine\n"}  # and final_values.csv was not written either
    (to / "curves.csv").write_text("")
    code, _, err = run_cli("export", root, "--to", to / "curves.csv", "--format", "csv")
    assert code == 2 and "is a file, not a folder" in err


def test_export_parquet_names_pyarrow_when_it_is_missing(tmp_path, monkeypatch):
    root = make_store(tmp_path / "out")
    monkeypatch.setitem(sys.modules, "pyarrow", None)  # import pyarrow raises ImportError
    code, _, err = run_cli("export", root, "--to", tmp_path / "tables", "--format", "parquet")
    assert code == 2 and "pip install pyarrow" in err and not (tmp_path / "tables").exists()


def test_export_parquet_holds_the_csv_tables(tmp_path):
    parquet = pytest.importorskip("pyarrow.parquet")
    root = make_store(tmp_path / "out")
    assert run_cli("export", root, "--to", tmp_path / "csv", "--format", "csv")[0] == 0
    assert run_cli("export", root, "--to", tmp_path / "pq", "--format", "parquet")[0] == 0
    for name in ("curves", "final_values"):
        rows = parquet.read_table(tmp_path / "pq" / f"{name}.parquet").to_pylist()
        expected = _table(tmp_path / "csv" / f"{name}.csv")
        assert [{key: "" if value is None else str(value) for key, value in row.items()} for row in rows] == expected
    code, out, _ = run_cli("export", root, "--to", tmp_path / "pq", "--format", "parquet")
    assert code == 0 and "2 already there" in out


def test_a_read_only_store_exports(shared_tmp):
    store = make_store(shared_tmp / "store")
    make_read_only(store)
    before = snapshot(store)
    to = shared_tmp / "exports"
    to.mkdir()
    to.chmod(0o777)
    for fmt in ("json", "csv"):
        code, out, err = unprivileged(run_cli, "export", store, "--to", to / fmt, "--format", fmt)
        assert code == 0, err
    assert sorted(path.name for path in to.rglob("*.*")) == ["also.json", "curves.csv", "done.json", "final_values.csv"]
    assert snapshot(store) == before


# -- creating a store ----------------------------------------------------------------------------------


def test_a_new_store_is_created_whole_and_a_half_made_one_does_not_block(tmp_path):
    root = tmp_path / "out"
    root.mkdir()
    (root / ".results.sqlite.new-123-456").write_bytes(b"")  # left by a process killed while creating the store
    Store(root).close()
    assert sorted(path.name for path in root.iterdir()) == [
        ".results.sqlite.new-123-456",
        "checkpoints",
        "locks",
        "recordings",
        "results.sqlite",
    ]
    second = Store(root)  # as a second process that lost the race opens the first one's store
    assert second.runs() == []
    second.close()


WRITE_AFTER_ANOTHER_PROCESS = """
import subprocess, sys
from goalbench.replication.store import Store
root = sys.argv[1]
run = dict(spec_id="s", variant="v", method="m", task="t", seed=0, scale="smoke", config={}, budget=10)
writer = Store(root)
writer.ensure_run(run_id="r1", **run)
writer.record("r1", 0, {"eval/x": 0.0}, {}, progress=0, wall_time_s=0.0)
Store(root, read_only=True).close()  # the progress display, in the process that trains (--jobs 1)
opened_elsewhere = f"from goalbench.replication.store import Store; Store({root!r}).close()"
subprocess.run([sys.executable, "-c", opened_elsewhere], check=True)  # e.g. a plan, or a second run, on the store
writer.record("r1", 1, {"eval/x": 1.0}, {}, progress=1, wall_time_s=1.0)
seen = (
    f"from goalbench.replication.store import Store; s = Store({root!r}, read_only=True); "
    "print(s.run('r1').progress, s.curve('r1', 'eval/x')[0].tolist())"
)
print(subprocess.run([sys.executable, "-c", seen], capture_output=True, text=True, check=True).stdout.strip())
writer.close()
"""


def test_a_store_opened_twice_in_one_process_keeps_its_writes_when_another_process_closes_it(tmp_path):
    """Closing any descriptor of a file drops the process's POSIX locks on it, SQLite's too: the header check of a
    second store object in a process that already has the database open made the next process to close it think it
    was the last one, delete the write-ahead log, and the first object's later writes were lost (RIG runs of the
    reference store stopped being recorded while their process trained on)."""
    root = tmp_path / "out"
    seen = subprocess.run(
        [sys.executable, "-c", WRITE_AFTER_ANOTHER_PROCESS, str(root)], capture_output=True, text=True, timeout=120
    )
    assert seen.returncode == 0, seen.stderr
    assert seen.stdout.split("\n")[-2:] == ["1 [0, 1]", ""]  # another process sees the write while the writer is open
    store = Store(root, read_only=True)
    try:
        assert (store.run("r1").progress, store.curve("r1", "eval/x")[0].tolist()) == (1, [0, 1])
    finally:
        store.close()
    twice = Store(root)
    twice.close()
    twice.close()  # closing twice counts once, so a later open of this process still checks the file
    Store(root).close()
