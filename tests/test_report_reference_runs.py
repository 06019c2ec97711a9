"""The report shows goalbench's committed reference runs beside the user's runs, each with its own verdicts.

The reference runs here are real committed records (``results/runs``): Fig 2.1's five tabular ODAC runs, which
reproduce C-2.1a, and Fig 3.11's runs for a result the user has not run. The user's store is written directly,
with runs that learned nothing, so the two columns must disagree if each is computed from its own runs only.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest
from goalbench.replication import cli
from goalbench.replication.imports import reference_records_folder
from goalbench.replication.report import write_report
from goalbench.replication.spec import load_specs
from goalbench.replication.store import Store
from helpers import ensure_run

RECORDS = Path(__file__).resolve().parent.parent / "results" / "runs"


def _records_of(folder: Path, *spec_ids: str) -> Path:
    """A folder with the committed records of ``spec_ids``."""
    folder.mkdir()
    for path in RECORDS.glob("*.json"):
        if {spec for spec, _ in json.loads(path.read_text())["members"]} & set(spec_ids):
            shutil.copy(path, folder)
    return folder


def _untrained_fig_2_1(root: Path, scale: str = "quick") -> Path:
    """Fig 2.1's five seeds at ``scale``, finished, none of which solved the grid or ascends its reward."""
    spec = load_specs()["fig-2.1"]
    budget = spec.scales[scale].budget
    store = Store(root)
    for seed in range(5):
        run_id = f"untrained-{scale}-{seed}"
        ensure_run(
            store,
            run_id,
            spec_id="fig-2.1",
            variant="odac",
            method=spec.variants[0].method,
            task=spec.task_for(spec.tasks[0], scale, "odac"),
            seed=seed,
            scale=scale,
            budget=budget,
        )
        metrics = ("eval/success_any", "eval/reward_ascent_success", "eval/sparse_reward_ascent_success")
        store.record(run_id, budget, {m: 0.001 * seed for m in metrics}, {}, progress=budget, wall_time_s=1.0)
        store.mark_finished(run_id)
    store.close()
    return root


@pytest.fixture(scope="module")
def reference_records(tmp_path_factory):
    return _records_of(tmp_path_factory.mktemp("reference") / "records", "fig-2.1", "fig-3.11")


def test_reference_and_user_verdicts_come_from_their_own_runs(tmp_path, reference_records):
    user = _untrained_fig_2_1(tmp_path / "user")
    folder = write_report(user, tmp_path / "report", reference_records)
    index = (folder / "index.md").read_text()
    assert "| reference runs: verdict | reference runs: seeds per arm (lost) | your runs: verdict |" in index
    row = next(line for line in index.splitlines() if "| C-2.1a |" in line)
    assert row.endswith("| ✅ reproduced | 5 | ❌ not reproduced | 5 |"), row
    page = (folder / "fig-2.1-quick.md").read_text()
    assert "Reference runs: goalbench's own runs, committed in results/runs (not yours)" in page
    assert (
        "### Checks behind each verdict (reference runs)" in page
        and "### Checks behind each verdict (your runs)" in page
    )
    final = page.split("## Final values beside the thesis")[1].split("## Figures")[0]
    header = final.strip().splitlines()[0]
    assert header.startswith("| variant | metric | thesis | reference runs: seeds | reference runs: mean (s.e.)")
    assert "your runs: mean (s.e.)" in header
    success = next(line for line in final.splitlines() if "eval/success_any" in line)
    assert "| 5 | 1 (0) |" in success and "| 5 | 0.002 (0.00071) |" in success, success  # reference 1, yours ~0
    assert "## Provenance (reference runs)" in page and "untrained-quick-0" in page.split("(your runs)")[-1]
    # The curves draw both sets, the reference runs dotted.
    assert "eval/success_any from the runs listed under Provenance, goalbench's reference runs dotted" in page
    assert ">tabular ODAC (reference runs)<" in (folder / "fig-2.1-quick-figure-2.svg").read_text()


def test_a_result_the_user_has_not_run_shows_the_reference_runs_alone(tmp_path, reference_records):
    user = _untrained_fig_2_1(tmp_path / "user")
    folder = write_report(user, tmp_path / "report", reference_records)
    row = next(line for line in (folder / "index.md").read_text().splitlines() if "| C-3.11a |" in line)
    assert row.endswith("| no runs |  |") and "[fig-3.11](fig-3.11-quick.md)" in row, row
    page = (folder / "fig-3.11-quick.md").read_text()
    assert "You have no runs of this result at this scale: everything below is goalbench's reference runs." in page
    assert "your runs" not in page and "## Provenance (reference runs)" in page
    assert (
        "not in the reference runs (their records carry curves, not arrays)" in page
    )  # Fig 3.11's visitation heat maps


def test_reference_runs_are_shown_only_at_the_scales_the_user_ran(tmp_path, reference_records):
    user = _untrained_fig_2_1(tmp_path / "user", scale="smoke")
    folder = write_report(user, tmp_path / "report", reference_records)
    index = (folder / "index.md").read_text()
    assert "reference runs" not in index and "fig-3.11" not in index
    assert sorted(path.name for path in folder.glob("*.md")) == ["fig-2.1-smoke.md", "index.md"]


def test_a_damaged_reference_record_leaves_the_users_report_whole(tmp_path, reference_records):
    records = tmp_path / "records"
    shutil.copytree(reference_records, records)
    damaged = next(path for path in sorted(records.glob("*.json")))
    record = json.loads(damaged.read_text())
    record["seed"] += 100  # its content hash no longer matches
    damaged.write_text(json.dumps(record))
    user = _untrained_fig_2_1(tmp_path / "user")
    folder = write_report(user, tmp_path / "report", records)
    index = (folder / "index.md").read_text()
    assert f"the reference runs in {records} are not shown:" in index and damaged.name in index
    row = next(line for line in index.splitlines() if "| C-2.1a |" in line)
    assert row.endswith("| C-2.1a | ❌ not reproduced | 5 |"), row  # the user's own verdict, alone


def test_the_cli_reports_with_the_committed_reference_runs_unless_told_not_to(tmp_path, reference_records, capsys):
    parser = cli.build_parser(load_specs())
    for command in (["report", "x"], ["run", "fig-2.1"]):
        assert parser.parse_args(command).reference_runs == str(reference_records_folder())
        assert parser.parse_args([*command, "--no-reference-runs"]).reference_runs is None
    user = _untrained_fig_2_1(tmp_path / "user")
    assert cli.main(["report", str(user), "--reference-runs", str(reference_records)]) == 0
    printed = capsys.readouterr().out
    assert "  fig-2.1 quick C-2.1a ❌ not reproduced 5 (reference runs: ✅ reproduced 5)" in printed
    reference_only = sum(len(spec.claims) for spec_id, spec in load_specs().items() if spec_id == "fig-3.11")
    assert f"  {reference_only} more claims have only goalbench's reference runs" in printed
    assert cli.main(["report", str(user), "--no-reference-runs"]) == 0
    printed = capsys.readouterr().out
    assert "  fig-2.1 quick C-2.1a ❌ not reproduced 5\n" in printed and "reference runs" not in printed
