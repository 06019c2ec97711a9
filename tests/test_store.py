"""The results store: schema guard, no silent overwrite, atomic checkpoints, locks, concurrent writers of one run."""

from __future__ import annotations

import multiprocessing
import sqlite3
from typing import Any

import numpy as np
import pytest
from goalbench.replication.store import SCHEMA_VERSION, Store, StoreError

RUN = dict(
    spec_id="fig-x",
    variant="a",
    method="m:M",
    task="goalbench/T-v1",
    seed=0,
    scale="smoke",
    config={"lr": 0.1},
    budget=4,
)


def test_run_row_is_created_once_and_never_replaced(tmp_path):
    store = Store(tmp_path / "out")
    store.ensure_run(run_id="r1", **RUN)
    store.mark_started(
        "r1", versions={"numpy": "2"}, git_commit="abc", host="h", protocol="p", protocol_hash="x", behaviour_version=1
    )
    store.mark_finished("r1")
    again = store.ensure_run(run_id="r1", **{**RUN, "config": {"lr": 99.0}})
    assert again.status == "finished"
    assert again.config == {"lr": 0.1}
    assert again.versions == {"numpy": "2"} and again.git_commit == "abc"


def test_a_run_shared_by_two_results_is_one_row_seen_by_each_under_its_own_variant(tmp_path):
    store = Store(tmp_path / "out")
    store.ensure_run(run_id="r1", **RUN)
    store.ensure_run(run_id="r1", **{**RUN, "spec_id": "table-y", "variant": "odac"})
    store.record("r1", 0, {"eval/x": 2.0}, {}, progress=0, wall_time_s=0)
    assert store.spec_ids() == ["fig-x", "table-y"]
    (in_figure,), (in_table,) = store.runs("fig-x"), store.runs("table-y")
    assert (in_figure.spec_id, in_figure.variant) == ("fig-x", "a")
    assert (in_table.spec_id, in_table.variant) == ("table-y", "odac")
    assert in_figure.run_id == in_table.run_id == "r1"
    assert len(store.runs()) == 2 and store.curve("r1", "eval/x")[1].tolist() == [2.0]


def test_curves_and_artifacts_round_trip_and_discard_after(tmp_path):
    store = Store(tmp_path / "out")
    store.ensure_run(run_id="r1", **RUN)
    for step in range(4):
        store.record(
            "r1", step, {"eval/x": step * 1.5}, {"map": np.full((2, 2), step)}, progress=step, wall_time_s=step
        )
    steps, values = store.curve("r1", "eval/x")
    assert steps.tolist() == [0, 1, 2, 3] and values.tolist() == [0.0, 1.5, 3.0, 4.5]
    for step in range(4):
        store.record_timing("r1", step, 2.0 * step, None if step == 3 else float(step))
    assert store.timings("r1")[-2:] == [(2, 4.0, 2.0), (3, 6.0, None)]
    store.discard_after("r1", 1)
    assert store.curve("r1", "eval/x")[0].tolist() == [0, 1]
    assert store.timings("r1") == [(0, 0.0, 0.0), (1, 2.0, 1.0)]  # a resumed run writes the rest again
    step, array = store.artifact("r1", "map")
    assert step == 1 and array.tolist() == [[1, 1], [1, 1]]
    assert store.artifact("r1", "map", 3) is None


def test_a_runs_peak_memory_keeps_the_most_of_its_measurements(tmp_path):
    store = Store(tmp_path / "out")
    store.ensure_run(run_id="r1", **RUN)
    assert store.run("r1").peak_rss_mb is None  # not measured yet
    store.record("r1", 0, {"eval/x": 1.0}, {}, progress=0, wall_time_s=0, peak_rss_mb=300.0)
    store.raise_peak_memory("r1", 200.0)  # a resumed segment that needed less keeps the first one's peak
    store.record("r1", 1, {"eval/x": 1.0}, {}, progress=1, wall_time_s=1)  # a record without a measurement
    assert store.run("r1").peak_rss_mb == 300.0
    store.record("r1", 2, {"eval/x": 1.0}, {}, progress=2, wall_time_s=2, peak_rss_mb=450.0)
    assert store.run("r1").peak_rss_mb == 450.0
    store.close()


def test_a_store_made_before_runs_measured_their_peak_memory_opens_with_all_its_data(tmp_path):
    root = tmp_path / "old"
    store = Store(root)
    store.ensure_run(run_id="r1", **RUN)
    store.record("r1", 0, {"eval/x": 2.0}, {"map": np.ones((2, 2))}, progress=0, wall_time_s=5.0)
    store.mark_finished("r1")
    store.close()
    with sqlite3.connect(root / "results.sqlite") as connection:
        connection.execute("ALTER TABLE runs DROP COLUMN peak_rss_mb")
        connection.execute("DROP TABLE timings")
    connection.close()
    read_only = Store(root, read_only=True)  # read as it is, changing nothing
    try:
        run = read_only.run("r1")
        assert (run.status, run.wall_time_s, run.peak_rss_mb) == ("finished", 5.0, None)
        assert read_only.curve("r1", "eval/x")[1].tolist() == [2.0] and "peak_rss_mb" not in read_only.export_run("r1")
        assert read_only.timings("r1") == [] and "timings" not in read_only.export_run("r1")
    finally:
        read_only.close()
    with sqlite3.connect(root / "results.sqlite") as connection:
        assert "peak_rss_mb" not in {row[1] for row in connection.execute("PRAGMA table_info(runs)")}
    connection.close()
    store = Store(root)  # a writable open adds the column; the run keeps its data and reads as unmeasured
    try:
        assert store.run("r1").peak_rss_mb is None and store.artifact("r1", "map")[1].tolist() == [[1, 1], [1, 1]]
        store.raise_peak_memory("r1", 120.0)
        assert store.run("r1").peak_rss_mb == 120.0
        store.record_timing("r1", 0, 1.0, 0.5)  # and the timings table
        assert store.timings("r1") == [(0, 1.0, 0.5)]
    finally:
        store.close()


def test_incompatible_store_is_refused_and_left_untouched(tmp_path):
    folder = tmp_path / "out"
    Store(folder).close()
    database = folder / "results.sqlite"
    with sqlite3.connect(database) as connection:
        connection.execute("UPDATE meta SET value='999' WHERE key='schema_version'")
    before = database.read_bytes()
    with pytest.raises(StoreError, match=f"schema version 999.*reads version {SCHEMA_VERSION}.*untouched"):
        Store(folder)
    assert database.read_bytes() == before


def test_foreign_database_and_non_empty_folder_are_refused(tmp_path):
    folder = tmp_path / "foreign"
    folder.mkdir()
    with sqlite3.connect(folder / "results.sqlite") as connection:
        connection.execute("CREATE TABLE other (x)")
    with pytest.raises(StoreError, match="not a goalbench store"):
        Store(folder)
    busy = tmp_path / "busy"
    busy.mkdir()
    (busy / "notes.txt").write_text("mine")
    with pytest.raises(StoreError, match="not empty"):
        Store(busy)
    assert (busy / "notes.txt").read_text() == "mine"


def test_report_on_missing_store_is_an_error(tmp_path):
    with pytest.raises(StoreError, match="holds no goalbench results"):
        Store(tmp_path / "nothing", create=False)


def test_checkpoint_is_atomic_and_round_trips(tmp_path):
    store = Store(tmp_path / "out")
    store.save_checkpoint("r1", {"a": np.arange(3)})
    store.save_checkpoint("r1", {"a": np.arange(5)})
    assert store.load_checkpoint("r1")["a"].tolist() == [0, 1, 2, 3, 4]
    assert not list((tmp_path / "out" / "checkpoints").glob("*.tmp"))
    assert store.load_checkpoint("other") is None


def test_run_lock_is_exclusive_between_holders(tmp_path):
    first, second = Store(tmp_path / "out"), Store(tmp_path / "out")
    with first.run_lock("r1") as held_first:
        with second.run_lock("r1") as held_second:
            assert held_first and not held_second
    with second.run_lock("r1") as held_again:
        assert held_again


STEPS = 40
CURVES = [f"eval/c{index:02d}" for index in range(24)]  # a torn step would mix the two writers' values


def _same_run_writer(root: str, worker: int, barrier: Any) -> None:
    """One writer of the run ``shared``, as a ``replicate`` process writes it: created and started as a member of its
    own result, then every step's curves, an array and the progress; each step begins with both writers released
    together."""
    store = Store(root)
    barrier.wait()
    store.ensure_run(run_id="shared", **{**RUN, "spec_id": f"fig-{worker}", "config": {"lr": float(worker)}})
    store.mark_started(
        "shared",
        versions={"writer": str(worker)},
        git_commit=None,
        host="h",
        protocol="p",
        protocol_hash="x",
        behaviour_version=1,
    )
    for step in range(STEPS):
        barrier.wait()
        value = float(worker * 1000 + step)
        scalars = {"eval/writer": float(worker), **{name: value for name in CURVES}}
        store.record("shared", step, scalars, {"map": np.full((2, 2), value)}, progress=step, wall_time_s=value)
    store.close()


def test_two_processes_released_together_write_the_same_run_whole(tmp_path):
    """SQLite's busy timeout makes the second writer wait, never fail; each write is one transaction, so the row is
    created once (the first config kept, both results members), and every step holds one writer's values whole."""
    root = str(tmp_path / "out")
    Store(root).close()
    context = multiprocessing.get_context("spawn")
    barrier = context.Barrier(2, timeout=60)
    workers = [context.Process(target=_same_run_writer, args=(root, w, barrier)) for w in (1, 2)]
    for process in workers:
        process.start()
    for process in workers:
        process.join(120)
    assert [process.exitcode for process in workers] == [0, 0]
    store = Store(root)
    try:
        assert store.integrity_problems() == []
        assert store.status_counts() == {"running": 1}
        assert {(run.spec_id, run.run_id) for run in store.runs()} == {("fig-1", "shared"), ("fig-2", "shared")}
        run = store.run("shared")
        first_config = run.config["lr"]
        assert first_config in (1.0, 2.0) and run.progress == STEPS - 1
        writers = store.curve("shared", "eval/writer")[1]
        for name in CURVES:
            steps, values = store.curve("shared", name)
            assert steps.tolist() == list(range(STEPS))
            assert values.tolist() == [writer * 1000 + step for step, writer in enumerate(writers)]
        for step, writer in enumerate(writers):
            assert store.artifact("shared", "map", step)[1].tolist() == [[writer * 1000 + step] * 2] * 2
        assert run.wall_time_s == writers[-1] * 1000 + STEPS - 1  # the progress came with the last step's curves
    finally:
        store.close()


def test_export_writes_finished_runs_as_json_records_and_never_overwrites(tmp_path, capsys):
    import json

    from goalbench.replication import cli

    store = Store(tmp_path / "out")
    for run_id, finish in (("done", True), ("half", False)):
        store.ensure_run(
            run_id=run_id,
            spec_id="fig-x",
            variant="v",
            method="m",
            task="goalbench/Box2DGrid-v1",  # a registered task: a record carries its physics fingerprint
            seed=1,
            scale="quick",
            config={"lr": 0.1},
            budget=2,
        )
        store.record(
            run_id, 0, {"eval/d": 1.0, "eval/nan": float("nan")}, {"map": np.zeros((2, 2))}, progress=0, wall_time_s=0.0
        )
        store.record(run_id, 2, {"eval/d": 0.25}, {}, progress=2, wall_time_s=3.0)
        if finish:
            store.mark_finished(run_id)
    store.close()
    records = tmp_path / "runs"
    assert cli.main(["export", str(tmp_path / "out"), "--to", str(records)]) == 0
    assert "1 run records written" in capsys.readouterr().out
    record = json.loads((records / "done.json").read_text())
    assert record["config"] == {"lr": 0.1} and record["members"] == [["fig-x", "v"]] and record["seed"] == 1
    assert record["curves"]["eval/d"] == [[0, 1.0], [2, 0.25]] and record["curves"]["eval/nan"] == [[0, None]]
    assert record["arrays_left_out"] == 1 and not (records / "half.json").exists()
    assert cli.main(["export", str(tmp_path / "out"), "--to", str(records)]) == 0
    assert "0 run records written to" in capsys.readouterr().out
    (records / "done.json").write_text("{}")
    assert cli.main(["export", str(tmp_path / "out"), "--to", str(records)]) == 2
    assert "never overwritten" in capsys.readouterr().err and (records / "done.json").read_text() == "{}"


def test_export_adds_the_memberships_a_run_gained_and_keeps_the_records_own(tmp_path, capsys):
    """A run the store later plans for a further result (a shared run) gains that membership in its record, and a
    membership only the record has is kept; any other difference still refuses the export."""
    import json

    from goalbench.replication import cli
    from goalbench.replication.exports import content_hash, encode_record

    store = Store(tmp_path / "out")
    membership = dict(method="m", task="goalbench/Box2DGrid-v1", seed=1, scale="quick", config={"lr": 0.1}, budget=2)
    store.ensure_run(run_id="done", spec_id="fig-x", variant="v", **membership)
    store.record("done", 2, {"eval/d": 0.25}, {}, progress=2, wall_time_s=3.0)
    store.mark_finished("done")
    store.close()
    records = tmp_path / "runs"
    assert cli.main(["export", str(tmp_path / "out"), "--to", str(records)]) == 0
    first = json.loads((records / "done.json").read_text())
    first["members"].append(["fig-only-in-record", "w"])
    (records / "done.json").write_bytes(encode_record({k: v for k, v in first.items() if k != "content_hash"}))
    store = Store(tmp_path / "out")
    store.ensure_run(run_id="done", spec_id="fig-y", variant="shared", **membership)
    store.close()
    capsys.readouterr()
    assert cli.main(["export", str(tmp_path / "out"), "--to", str(records)]) == 0
    assert "1 gained memberships of further results" in capsys.readouterr().out
    merged = json.loads((records / "done.json").read_text())
    assert merged["members"] == [["fig-only-in-record", "w"], ["fig-x", "v"], ["fig-y", "shared"]]
    assert merged["content_hash"] == content_hash({k: v for k, v in merged.items() if k != "content_hash"})
    assert cli.main(["export", str(tmp_path / "out"), "--to", str(records)]) == 0
    again = capsys.readouterr().out
    assert "0 run records written to" in again and "gained" not in again
    changed = {**merged, "seed": 2}
    (records / "done.json").write_bytes(encode_record({k: v for k, v in changed.items() if k != "content_hash"}))
    assert cli.main(["export", str(tmp_path / "out"), "--to", str(records)]) == 2
    assert "never overwritten" in capsys.readouterr().err
