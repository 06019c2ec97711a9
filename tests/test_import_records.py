"""``replicate import``: the committed reference records (``results/runs``) into a store, and every refusal.

The records used are fig-2.1's five committed runs (tabular ODAC on the Box 2D grid): real records of the committed
code. Each refusal edits one thing in a copy, re-hashing the content where the test is about another check, and
sees the whole import refused with the run named and nothing written.
"""

from __future__ import annotations

import json
import shutil
import sqlite3
from pathlib import Path

import pytest
from goalbench.benchmark.fingerprint import states_hash
from goalbench.replication.cli import main
from goalbench.replication.exports import content_hash, encode_record, export_store
from goalbench.replication.imports import import_records
from goalbench.replication.store import Store, StoreError
from helpers import ensure_run

RECORDS = Path(__file__).resolve().parent.parent / "results" / "runs"
FIG_2_1 = sorted(
    path for path in RECORDS.glob("*.json") if ["fig-2.1", "odac"] in json.loads(path.read_text())["members"]
)


@pytest.fixture
def records(tmp_path):
    folder = tmp_path / "records"
    folder.mkdir()
    for path in FIG_2_1:
        shutil.copy(path, folder)
    return folder


def _read(path: Path) -> dict:
    return json.loads(path.read_text())


def _rewrite(path: Path, record: dict, *, rehash: bool = True) -> None:
    """Write ``record`` to ``path``; with ``rehash`` its content hash is made to match the edited content."""
    if rehash:
        path.write_bytes(encode_record({key: value for key, value in record.items() if key != "content_hash"}))
    else:
        path.write_text(json.dumps(record, indent=1, sort_keys=True) + "\n")


def _dump(root: Path) -> list:
    connection = sqlite3.connect(root / "results.sqlite")
    try:
        return [
            connection.execute(f"SELECT * FROM {table} ORDER BY 1, 2, 3").fetchall()
            for table in ("runs", "members", "curves")
        ]
    finally:
        connection.close()


def test_the_committed_records_carry_their_content_hash_and_fingerprint():
    assert len(FIG_2_1) == 5
    for path in RECORDS.glob("*.json"):
        record = _read(path)
        assert record["content_hash"] == content_hash(record), path.name
        assert record["fingerprint"]["task"] == record["task"] and record["behaviour_version"] == 1, path.name


def test_import_stores_the_runs_and_importing_twice_changes_nothing(records, tmp_path):
    store_root = tmp_path / "store"
    assert import_records(records, store_root).startswith("import: 5 new runs")
    before = _dump(store_root)
    assert import_records(records, store_root).startswith("import: 0 new runs")
    assert _dump(store_root) == before
    store = Store(store_root, read_only=True)
    try:
        runs = store.runs("fig-2.1")
        assert [run.status for run in runs] == ["finished"] * 5 and sorted(run.seed for run in runs) == list(range(5))
    finally:
        store.close()
    # exported again, each record is the committed one, byte for byte (the arrays it left out are still counted)
    export_store(store_root, tmp_path / "again")
    assert sorted(path.name for path in (tmp_path / "again").iterdir()) == [path.name for path in FIG_2_1]
    for path in FIG_2_1:
        assert (tmp_path / "again" / path.name).read_bytes() == path.read_bytes(), path.name
    store = Store(store_root, read_only=True)
    try:
        assert store.imported_runs() == {
            path.stem: (_read(path)["content_hash"], _read(path)["arrays_left_out"]) for path in FIG_2_1
        }
    finally:
        store.close()


def test_a_record_made_before_runs_measured_their_peak_memory_imports_as_unmeasured(records, tmp_path):
    assert all("peak_rss_mb" not in _read(path) for path in FIG_2_1)  # as committed, and still verified by hash
    import_records(records, tmp_path / "store")
    store = Store(tmp_path / "store", read_only=True)
    try:
        assert {run.peak_rss_mb for run in store.runs()} == {None}
    finally:
        store.close()


def test_a_trained_runs_peak_memory_and_timings_go_through_export_and_import(tmp_path, capsys):
    made, imported = tmp_path / "made", tmp_path / "imported"
    arguments = ["run", "fig-2.1", "--scale", "smoke", "--seeds", "1", "--jobs", "1", "--no-recordings"]
    assert main([*arguments, "--out", str(made)]) == 0
    store = Store(made, read_only=True)
    try:
        [run] = store.runs()
        assert run.peak_rss_mb is not None and 50 < run.peak_rss_mb < 100_000  # Python, torch and the run, in MB
    finally:
        store.close()
    export_store(made, tmp_path / "records")
    [path] = (tmp_path / "records").glob("*.json")
    assert _read(path)["peak_rss_mb"] == run.peak_rss_mb
    timings = _read(path)["timings"]  # [step, wall s, CPU s] at each evaluation, from step 0 to the budget
    assert [row[0] for row in timings] == [0, 5, 10] and all(0 < row[2] for row in timings)
    import_records(tmp_path / "records", imported)
    capsys.readouterr()
    store = Store(imported, read_only=True)
    try:
        assert store.run(run.run_id).peak_rss_mb == run.peak_rss_mb
        assert [list(row) for row in store.timings(run.run_id)] == timings
    finally:
        store.close()
    export_store(imported, tmp_path / "again")
    assert (tmp_path / "again" / path.name).read_bytes() == path.read_bytes()
    record = _read(path)
    record["peak_rss_mb"] = "a lot"
    _rewrite(path, record)
    with pytest.raises(StoreError, match=r"its peak_rss_mb is a str, it must be a int or float \(or the field left"):
        import_records(tmp_path / "records", tmp_path / "refused")
    record = {**_read(path), "peak_rss_mb": 1.0, "timings": [[0, 1.0]]}
    _rewrite(path, record)
    with pytest.raises(StoreError, match=r"its timings must be \[step, wall seconds, CPU seconds or null\] triples"):
        import_records(tmp_path / "records", tmp_path / "refused")


def test_import_adds_a_membership_to_a_run_already_there(records, tmp_path):
    store_root = tmp_path / "store"
    import_records(records, store_root)
    path = records / FIG_2_1[0].name
    record = _read(path)
    record["members"].append(["fig-b.4", "odac"])
    _rewrite(path, record)
    expected = f"import: 0 new runs into {store_root}, 5 already there (1 memberships added to them)"
    assert import_records(records, store_root) == expected
    store = Store(store_root, read_only=True)
    try:
        assert [run.run_id for run in store.runs("fig-b.4")] == [record["run_id"]]
    finally:
        store.close()


def test_an_edited_record_is_refused_and_nothing_is_imported(records, tmp_path):
    path = records / FIG_2_1[2].name
    record = _read(path)
    record["curves"]["eval/final_distance"][-1][1] += 0.5
    _rewrite(path, record, rehash=False)
    with pytest.raises(StoreError) as refused:
        import_records(records, tmp_path / "store")
    message = str(refused.value)
    assert f"run {record['run_id']}" in message and "content_hash" in message and "edited" in message
    assert "nothing was imported" in message and not (tmp_path / "store").exists()


def test_a_record_without_a_content_hash_is_refused(records, tmp_path):
    path = records / FIG_2_1[0].name
    record = _read(path)
    del record["content_hash"]
    _rewrite(path, record, rehash=False)
    with pytest.raises(StoreError, match=r"lacks the fields \['content_hash'\].*export it again"):
        import_records(records, tmp_path / "store")


def test_a_record_of_another_protocol_is_refused(records, tmp_path):
    path = records / FIG_2_1[1].name
    record = _read(path)
    record["protocol_hash"] = "0" * 64
    _rewrite(path, record)
    with pytest.raises(StoreError) as refused:
        import_records(records, tmp_path / "store")
    message = str(refused.value)
    assert f"run {record['run_id']}" in message and "evaluated with protocol" in message
    assert f"evaluates {record['task']} with {record['protocol']}" in message


def test_a_record_of_other_physics_is_refused(records, tmp_path):
    path = records / FIG_2_1[3].name
    record = _read(path)
    states = record["fingerprint"]["states"]
    states[5][0] += 1e-3  # another simulation, its fingerprint consistent with itself
    record["fingerprint"]["sha256"] = states_hash(states)
    _rewrite(path, record)
    with pytest.raises(StoreError) as refused:
        import_records(records, tmp_path / "store")
    message = str(refused.value)
    assert f"run {record['run_id']}" in message and "task fingerprint" in message and "physics differs" in message


def test_a_record_of_a_newer_behaviour_version_is_refused(records, tmp_path):
    path = records / FIG_2_1[4].name
    record = _read(path)
    record["behaviour_version"] = 2
    _rewrite(path, record)
    with pytest.raises(StoreError, match=r"behaviour version 2 of .*TabularODAC, which declares version 1"):
        import_records(records, tmp_path / "store")


def test_a_different_stored_run_of_the_same_id_is_never_overwritten(records, tmp_path):
    store_root = tmp_path / "store"
    import_records(records, store_root)
    before = _dump(store_root)
    path = records / FIG_2_1[0].name
    record = _read(path)
    record["wall_time_s"] += 1.0
    _rewrite(path, record)
    with pytest.raises(StoreError) as refused:
        import_records(records, store_root)
    message = str(refused.value)
    assert f"different run {record['run_id']}" in message and "differs in wall_time_s" in message
    assert _dump(store_root) == before


def test_an_unfinished_stored_run_of_the_same_id_is_not_replaced(records, tmp_path):
    store_root = tmp_path / "store"
    record = _read(FIG_2_1[0])
    store = Store(store_root)
    ensure_run(store, record["run_id"], spec_id="fig-2.1", variant="odac")
    store.close()
    with pytest.raises(StoreError, match=rf"run {record['run_id']} is pending in .*never replaces a stored run"):
        import_records(records, store_root)


def test_replicate_import_says_what_was_wrong(records, tmp_path, capsys):
    assert main(["import", str(records), "--out", str(tmp_path / "store")]) == 0
    assert "5 new runs" in capsys.readouterr().out
    path = records / FIG_2_1[0].name
    path.write_text("{")
    assert main(["import", str(records), "--out", str(tmp_path / "store")]) == 2
    assert f"{path.name}: not a readable JSON record" in capsys.readouterr().err


def test_every_committed_record_is_a_run_the_current_specs_plan():
    # A config field added to a method changes the planned config, and with it every run id, unless it is marked
    # added_later (benchmark/interfaces.py): the committed records would then belong to no result.
    from goalbench.replication.runner import plan_runs
    from goalbench.replication.spec import load_specs

    specs = load_specs()
    records = [_read(path) for path in sorted(RECORDS.glob("*.json"))]
    seeds = 1 + max(record["seed"] for record in records)
    planned: dict[str, dict] = {}
    for spec_id, scale in {(spec_id, record["scale"]) for record in records for spec_id, _ in record["members"]}:
        for unit in plan_runs(specs[spec_id], scale, seeds, record=False):
            planned[unit.run_id] = unit.config
    unplanned = [f"{record['run_id']} ({record['members']})" for record in records if record["run_id"] not in planned]
    assert not unplanned, f"committed records no spec plans any more: {unplanned}"
    as_stored = {run_id: json.loads(json.dumps(config)) for run_id, config in planned.items()}  # tuples as lists
    assert [r["run_id"] for r in records if as_stored[r["run_id"]] != r["config"]] == []
