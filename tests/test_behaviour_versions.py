"""Behaviour versions: a method that declares a newer one than its runs were made under makes them stale, shown as
stale (report, ``replicate check``, the claims table) and left out of verdicts; a newer version plans new run ids.

The runs are fig-2.1's five committed reference records (tabular ODAC), imported into a store; the method's version
is raised with monkeypatch, as a change to the method would raise it.
"""

from __future__ import annotations

import json
import shutil
import sqlite3
from pathlib import Path

import pytest
from goalbench.baselines.tabular_odac import TabularODAC
from goalbench.benchmark.interfaces import MethodVariant
from goalbench.replication.claims import ResultTable, evaluate_claims, is_stale
from goalbench.replication.claims_table import table_rows
from goalbench.replication.cli import main
from goalbench.replication.imports import import_records, reference_runs_per_result
from goalbench.replication.report import spec_report
from goalbench.replication.runner import execute_run, plan_runs
from goalbench.replication.spec import load_specs
from goalbench.replication.store import Store
from goalbench.replication.store_check import check_store

RECORDS = Path(__file__).resolve().parent.parent / "results" / "runs"


@pytest.fixture(scope="module")
def fig_2_1_store(tmp_path_factory):
    folder = tmp_path_factory.mktemp("records")
    for path in RECORDS.glob("*.json"):
        if ["fig-2.1", "odac"] in json.loads(path.read_text())["members"]:
            shutil.copy(path, folder)
    root = tmp_path_factory.mktemp("store") / "store"
    import_records(folder, root)
    return root


def _verdicts(store: Store) -> dict[str, str]:
    return {claim.id: claim.verdict for claim in evaluate_claims(store, load_specs()["fig-2.1"], "quick")}


def test_runs_of_an_older_behaviour_version_are_stale_and_left_out_of_verdicts(fig_2_1_store, tmp_path, monkeypatch):
    spec = load_specs()["fig-2.1"]
    store = Store(fig_2_1_store, read_only=True)
    try:
        assert _verdicts(store)["C-2.1a"] == "reproduced"
        assert not any(is_stale(run) for run in store.runs())
        monkeypatch.setattr(TabularODAC, "behaviour_version", 2)
        assert all(is_stale(run) for run in store.runs())
        table = ResultTable(store, spec, "quick")
        assert len(table.stale["odac"]) == 5 and not table.runs and not table.all_runs
        assert set(_verdicts(store).values()) == {"inconclusive"}  # no current run: no data, no verdict
        markdown, _, _ = spec_report(store, spec, "quick", tmp_path)
        assert "**Stale:** 5 stale runs" in markdown and "TabularODAC version 1 (it declares 2 now)" in markdown
        assert "| pending | stale |" in markdown  # the seeds table's stale column
        lines, problems = check_store(store)
        assert "stale (an older behaviour version of the method: left out of verdicts): 5" in lines and not problems
        assert any(
            "made under behaviour version 1, goalbench.baselines.tabular_odac:TabularODAC declares 2" in line
            for line in lines
        )
        rows = [row for row in table_rows(store) if row[1] == "fig-2.1"]
        assert rows and all(row[5] == "5" and row[4] == "none yet" for row in rows)
    finally:
        store.close()


def test_a_newer_behaviour_version_plans_new_run_ids_and_version_one_keeps_the_old(monkeypatch):
    spec = load_specs()["fig-2.1"]
    committed = {path.stem for path in RECORDS.glob("*.json")}
    before = plan_runs(spec, "quick", 5)
    assert {unit.run_id for unit in before} <= committed and {unit.behaviour_version for unit in before} == {1}
    monkeypatch.setattr(TabularODAC, "behaviour_version", 2)
    after = plan_runs(spec, "quick", 5)
    assert {unit.behaviour_version for unit in after} == {2}
    assert not {unit.run_id for unit in after} & {unit.run_id for unit in before}


def test_a_run_records_the_behaviour_version_it_was_planned_and_trained_under(tmp_path, monkeypatch):
    monkeypatch.setattr(TabularODAC, "behaviour_version", 2)
    unit = plan_runs(load_specs()["fig-2.1"], "smoke", 1, record=False)[0]
    store = Store(tmp_path / "store")
    store.ensure_unit(unit)
    store.close()
    assert execute_run(unit, str(tmp_path / "store")) == "finished"
    store = Store(tmp_path / "store", read_only=True)
    try:
        assert store.run(unit.run_id).behaviour_version == 2 and store.export_run(unit.run_id)["behaviour_version"] == 2
        assert not is_stale(store.run(unit.run_id))
    finally:
        store.close()


def test_a_variant_is_stale_when_its_method_or_its_own_parts_change(monkeypatch):
    variant = MethodVariant(TabularODAC, "odac-again", TabularODAC.config_class, __name__)
    assert variant.behaviour_version == 1
    assert variant.variant("odac-thrice", TabularODAC.config_class, __name__, {}).behaviour_version == 1
    changed = MethodVariant(TabularODAC, "odac-changed", TabularODAC.config_class, __name__, behaviour_changes=1)
    assert changed.behaviour_version == 2
    assert changed.variant("odac-changed-again", TabularODAC.config_class, __name__, {}).behaviour_version == 2
    monkeypatch.setattr(TabularODAC, "behaviour_version", 3)
    assert variant.behaviour_version == 3 and changed.behaviour_version == 4


def test_a_store_made_before_behaviour_versions_reads_them_as_version_one(fig_2_1_store, tmp_path):
    root = tmp_path / "old"
    shutil.copytree(fig_2_1_store, root)
    connection = sqlite3.connect(root / "results.sqlite")
    connection.execute("ALTER TABLE runs DROP COLUMN behaviour_version")
    connection.execute("DROP TABLE imports")
    connection.commit()
    connection.close()
    read_only = Store(root, read_only=True)  # reads it as it is
    try:
        assert {run.behaviour_version for run in read_only.runs()} == {1} and read_only.imported_runs() == {}
    finally:
        read_only.close()
    Store(root).close()  # a writable open adds the column and the table; its rows stay version 1
    connection = sqlite3.connect(root / "results.sqlite")
    assert connection.execute("SELECT DISTINCT behaviour_version FROM runs").fetchall() == [(None,)]
    assert connection.execute("SELECT COUNT(*) FROM imports").fetchone() == (0,)
    connection.close()


def test_replicate_list_counts_each_results_reference_runs_and_the_stale_ones(monkeypatch, capsys):
    assert main(["list"]) == 0
    lines = {line.split()[0]: line for line in capsys.readouterr().out.splitlines() if line.startswith("  ")}
    assert lines["fig-2.1"].endswith("5 seeds; reference runs: 5 quick)")
    without = sorted(set(load_specs()) - set(reference_runs_per_result()))  # results the records do not cover yet
    assert without and all("no reference runs" in lines[spec_id] for spec_id in without)
    monkeypatch.setattr(TabularODAC, "behaviour_version", 2)
    assert main(["list"]) == 0
    lines = {line.split()[0]: line for line in capsys.readouterr().out.splitlines() if line.startswith("  ")}
    assert lines["fig-2.1"].endswith("reference runs: 5 quick (5 stale: left out of verdicts))")
    assert "stale" not in lines["fig-2.4"]
