"""The README's claims table is the one the committed reference records give (regenerated here, never hand-written),
and a claim without reference runs says so."""

from __future__ import annotations

from pathlib import Path

import pytest
from goalbench.replication.claims_table import (
    BEGIN,
    END,
    NO_RUNS,
    generate,
    main,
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
    assert main(["--records", str(ROOT / "results" / "runs"), "--readme", str(readme), "--check"]) == 1
    assert "is not the one" in capsys.readouterr().out
    assert main(["--records", str(ROOT / "results" / "runs"), "--readme", str(readme)]) == 0
    assert readme.read_text() == text
    with pytest.raises(ValueError, match="marker lines"):
        replace_between_markers(text.replace(END, ""), "table")
    assert BEGIN in text
