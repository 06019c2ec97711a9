"""The README's claims table is the one the committed reference records give (regenerated here, never hand-written),
and a claim without reference runs says so; so is the records' cost table in results/runs/README.md."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest
from goalbench.replication.claims_table import (
    BEGIN,
    COST_BEGIN,
    COST_END,
    COST_HEADER,
    END,
    NO_RUNS,
    cost_rows,
    generate,
    main,
    render,
    replace_between_markers,
    table_rows,
)
from goalbench.replication.spec import load_specs
from goalbench.replication.store import Store

ROOT = Path(__file__).resolve().parent.parent


def test_the_readme_table_is_the_one_the_committed_records_give():
    readme = (ROOT / "README.md").read_text()
    table = generate(ROOT / "results" / "runs")
    assert replace_between_markers(readme, table) == readme, (
        "README.md's claims table is out of date: python -m goalbench.replication.claims_table"
    )
    every_claim = sorted(claim["id"] for spec in load_specs().values() for claim in spec.claims)
    assert sorted(line.split(" | ")[0].removeprefix("| ") for line in table.splitlines()[2:]) == every_claim


def test_claims_without_reference_runs_say_so(tmp_path):
    store = Store(tmp_path / "empty")
    try:
        rows = table_rows(store)
    finally:
        store.close()
    assert {row[2] for row in rows} == {NO_RUNS}
    assert len(rows) == sum(len(spec.claims) for spec in load_specs().values())


def test_check_fails_on_an_edited_table_and_the_markers_are_required(tmp_path, capsys):
    readme = tmp_path / "README.md"
    text = (ROOT / "README.md").read_text()
    readme.write_text(text.replace("| C-2.1a | fig-2.1 | ✅ reproduced |", "| C-2.1a | fig-2.1 | ❌ not reproduced |"))
    records_readme = tmp_path / "records-README.md"  # so that the repository's own file is never written
    shutil.copy(ROOT / "results" / "runs" / "README.md", records_readme)
    options = [
        "--records",
        str(ROOT / "results" / "runs"),
        "--readme",
        str(readme),
        "--records-readme",
        str(records_readme),
    ]
    assert main([*options, "--check"]) == 1
    assert "is not the one" in capsys.readouterr().out
    assert main(options) == 0
    assert readme.read_text() == text
    with pytest.raises(ValueError, match="marker lines"):
        replace_between_markers(text.replace(END, ""), "table")
    assert BEGIN in text


def test_the_records_cost_table_is_the_one_they_give_and_counts_a_shared_run_in_each_result(tmp_path):
    records = ROOT / "results" / "runs"
    text = (records / "README.md").read_text()
    table = render(cost_rows(records), COST_HEADER)
    assert replace_between_markers(text, table, COST_BEGIN, COST_END) == text, (
        "results/runs/README.md's cost table is out of date: python -m goalbench.replication.claims_table"
    )
    shared = next(p for p in sorted(records.glob("*.json")) if len(json.loads(p.read_text())["members"]) > 1)
    record = json.loads(shared.read_text())
    folder = tmp_path / "records"
    folder.mkdir()
    shutil.copy(shared, folder)
    rows = cost_rows(folder)
    assert [row[0] for row in rows] == sorted({spec_id for spec_id, _ in record["members"]})
    assert {tuple(row[1:]) for row in rows} == {
        (record["scale"], "1", f"{record['wall_time_s'] / 3600:.2f}", record["git_commit"][:7], record["host"])
    }


def test_check_fails_on_an_edited_cost_table(tmp_path, capsys):
    records = tmp_path / "records"
    shutil.copytree(ROOT / "results" / "runs", records)
    readme = tmp_path / "README.md"
    readme.write_text((ROOT / "README.md").read_text())
    edited = (records / "README.md").read_text().replace("| fig-2.1 | quick | 5 |", "| fig-2.1 | quick | 6 |")
    (records / "README.md").write_text(edited)
    assert main(["--records", str(records), "--readme", str(readme), "--check"]) == 1
    assert "the cost table is not the one" in capsys.readouterr().out
    assert main(["--records", str(records), "--readme", str(readme)]) == 0
    assert (records / "README.md").read_text() == (ROOT / "results" / "runs" / "README.md").read_text()
