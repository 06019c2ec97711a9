"""Result bundles (replicate submit / verify) and the static leaderboard, on Box 2D's smoke task with the scripted
outside methods of ``tests/outside_methods.py``, imported by module name as a user's method is."""

from __future__ import annotations

import dataclasses
import json
import pickle
import re
import shutil
from pathlib import Path

import pytest
from goalbench.benchmark.fingerprint import states_hash
from goalbench.benchmark.registry import parse_outside_method, protocol_for
from goalbench.replication import cli
from goalbench.replication.bundles import MANIFEST, WORK, method_code, sha256_file
from goalbench.replication.runner import execute_run, plan_runs
from goalbench.replication.spec import load_specs
from goalbench.replication.store import Store

TESTS = Path(__file__).resolve().parent
TASK, SMOKE_TASK = "goalbench/Box2D-v1", "goalbench/Box2D-smoke-v1"
SMOKE = ("--scale", "smoke", "--task", TASK, "--jobs", "1")


def replicate(*args: str) -> int:
    return cli.main(list(args))


def submit(out: Path, method: str, *extra: str) -> int:
    with pytest.MonkeyPatch.context() as patch:
        patch.syspath_prepend(str(TESTS))
        return replicate("submit", "fig-2.4", "--method", method, "--out", str(out), *SMOKE, *extra)


@pytest.fixture(autouse=True)
def outside_methods_importable(monkeypatch):
    monkeypatch.syspath_prepend(str(TESTS))


@pytest.fixture(scope="module")
def bundle(tmp_path_factory) -> Path:
    """RandomActions at the spec's budget, two seeds: its agent draws from the method's generator, so verify matches
    only if the bundle's state is the one its final evaluation started from."""
    out = tmp_path_factory.mktemp("bundles") / "random-actions"
    assert submit(out, "outside_methods:RandomActions", "--seeds", "2") == 0
    return out


@pytest.fixture(scope="module")
def open_bundle(tmp_path_factory) -> Path:
    """GreedyToGoal at 180 steps, not the spec's 120: the open-budget track."""
    out = tmp_path_factory.mktemp("bundles") / "greedy-180"
    assert submit(out, "outside_methods:GreedyToGoal", "--seeds", "1", "--budget", "180") == 0
    return out


@pytest.fixture(scope="module")
def store(tmp_path_factory) -> tuple[Path, list[str]]:
    """A results folder holding the suite's runs of GreedyToGoal on fig-2.4's Box 2D (as `replicate fig-2.4 --method`
    stores them), without their final states."""
    root = tmp_path_factory.mktemp("store")
    with pytest.MonkeyPatch.context() as patch:
        patch.syspath_prepend(str(TESTS))
        outside = parse_outside_method("outside_methods:GreedyToGoal")
        units = [
            unit
            for unit in plan_runs(load_specs()["fig-2.4"], "smoke", 2, extra_methods=(outside,), record=False)
            if unit.variant == outside.key and unit.task == SMOKE_TASK
        ]
        assert [execute_run(unit, str(root)) for unit in units] == ["finished", "finished"]
    return root, [unit.run_id for unit in units]


def manifest_of(folder: Path) -> dict:
    return json.loads((folder / MANIFEST).read_text())


def tampered(bundle: Path, tmp_path: Path, edit) -> Path:
    copy = tmp_path / "tampered"
    shutil.copytree(bundle, copy)
    manifest = manifest_of(copy)
    edit(copy, manifest)
    (copy / MANIFEST).write_text(json.dumps(manifest))
    return copy


# -- submit and verify ----------------------------------------------------------------------------------


def test_a_bundle_holds_the_outside_methods_runs_with_their_provenance(bundle):
    import outside_methods

    manifest = manifest_of(bundle)
    assert not (bundle / WORK).exists()
    assert manifest["result"]["id"] == "fig-2.4" and manifest["scale"] == "smoke"
    assert manifest["budget_unit"] == "env_steps"
    assert manifest["budgets"][TASK]["budget"] == 120 and manifest["budgets"][TASK]["track"] == "spec budget"
    assert manifest["method"]["path"] == "outside_methods:RandomActions"
    assert manifest["method"]["config_resolved"][SMOKE_TASK] == {"gain": 1.0, "action_noise": 0.0}
    assert manifest["code"] == method_code(outside_methods.RandomActions)
    assert list(manifest["code"]["files"]) == ["outside_methods.py"]
    assert manifest["protocols"][SMOKE_TASK]["content_hash"] == protocol_for(SMOKE_TASK).content_hash()
    assert manifest["fingerprints"][SMOKE_TASK]["sha256"] == states_hash(manifest["fingerprints"][SMOKE_TASK]["states"])
    assert manifest["packages"]["torch"] and manifest["goalbench"]["version"]
    assert manifest["seeds"] == [0, 1]
    # Only the outside method's runs: none of the spec's own five variants trained.
    assert sorted((run["task"], run["seed"], run["status"]) for run in manifest["runs"]) == [
        (SMOKE_TASK, 0, "finished"),
        (SMOKE_TASK, 1, "finished"),
    ]
    for name, digest in manifest["files"].items():
        assert sha256_file(bundle / name) == digest
    for run in manifest["runs"]:
        record = json.loads((bundle / run["files"]["record"]).read_text())
        assert record["run_id"] == run["run_id"] and record["method"] == "outside_methods:RandomActions"
        assert [step for step, _ in record["curves"]["eval/final_distance"]] == [0, 60, 120]
        assert run["final_metrics"]["eval/final_distance"] == record["curves"]["eval/final_distance"][-1][1]
        evaluations = json.loads((bundle / run["files"]["evaluations"]).read_text())["evaluations"]
        assert [evaluation["step"] for evaluation in evaluations] == [0, 60, 120]
        assert len(evaluations[-1]["per_episode"]["final_distance"]) == 5  # the smoke protocol's episodes
        with open(bundle / run["files"]["final_state"], "rb") as handle:
            assert pickle.load(handle)["steps"] == 120


def test_verify_reevaluates_every_run_to_the_bundles_metrics(bundle, capsys):
    assert replicate("verify", str(bundle), "--runs", "all") == 0
    out = capsys.readouterr().out
    assert len(re.findall(r"\bmatch\b", out)) == 2 and "MISMATCH" not in out
    assert replicate("verify", str(bundle)) == 0  # default: the first seed of each task
    assert len(re.findall(r"\bmatch\b", capsys.readouterr().out)) == 1


def test_verify_reports_metrics_the_bundled_state_does_not_reproduce(bundle, tmp_path, capsys):
    def claim_better(folder, manifest):
        manifest["runs"][0]["final_metrics"]["eval/final_distance"] -= 0.5

    assert replicate("verify", str(tampered(bundle, tmp_path, claim_better)), "--runs", "all") == 1
    captured = capsys.readouterr()
    assert "MISMATCH" in captured.out and "eval/final_distance" in captured.err


def _edit_state(folder, manifest):
    with open(folder / manifest["runs"][0]["files"]["final_state"], "ab") as handle:
        handle.write(b"\0")


def _edit_protocol_hash(folder, manifest):
    manifest["protocols"][SMOKE_TASK]["content_hash"] = "0" * 64


def _edit_fingerprint_hash(folder, manifest):
    manifest["fingerprints"][SMOKE_TASK]["sha256"] = "f" * 64


def _other_physics(folder, manifest):
    """A fingerprint that is consistent in itself but of other physics, as a bundle from a changed scene has."""
    fingerprint = manifest["fingerprints"][SMOKE_TASK]
    fingerprint["states"][5][0] += 1e-3
    fingerprint["sha256"] = states_hash(fingerprint["states"])


@pytest.mark.parametrize(
    "edit, expected",
    [
        (_edit_state, r"file runs/\w+/final_state\.pkl has sha256 \w+, the manifest expects"),
        (_edit_protocol_hash, r"Box2D-smoke-v1: the bundle's protocol content hash is '0+', this installation expects"),
        (
            _edit_fingerprint_hash,
            r"Box2D-smoke-v1: the stored fingerprint's sha256 f+ is not the hash of its own states",
        ),
        (_other_physics, r"Box2D-smoke-v1: the physics differs: the states reached deviate by up to 0\.001"),
    ],
    ids=["state file", "protocol hash", "fingerprint hash", "physics"],
)
def test_a_tampered_bundle_is_refused_naming_what_differs(bundle, tmp_path, capsys, edit, expected):
    copy = tampered(bundle, tmp_path, edit)
    assert replicate("verify", str(copy)) == 2
    captured = capsys.readouterr()
    assert "match" not in captured.out  # refused before any re-evaluation
    error = captured.err.strip()
    assert error.startswith("replicate: error: ") and "\n" not in error
    assert re.search(expected, error), error


def test_missing_or_damaged_bundles_are_one_line_errors(bundle, tmp_path, capsys):
    assert replicate("verify", str(tmp_path / "nothing")) == 2
    assert "no such bundle folder" in capsys.readouterr().err
    damaged = tmp_path / "damaged"
    shutil.copytree(bundle, damaged)
    (damaged / MANIFEST).write_text("{not json")
    assert replicate("verify", str(damaged)) == 2
    assert "damaged manifest, not readable JSON" in capsys.readouterr().err
    (damaged / MANIFEST).write_text(
        json.dumps({key: value for key, value in manifest_of(bundle).items() if key != "runs"})
    )
    assert replicate("verify", str(damaged)) == 2
    assert "damaged manifest, missing runs" in capsys.readouterr().err


def test_submit_never_overwrites_a_bundle_or_writes_into_another_folder(bundle, tmp_path, capsys):
    before = {path: path.stat().st_mtime_ns for path in bundle.rglob("*")}
    assert submit(bundle, "outside_methods:GreedyToGoal") == 2
    assert "already holds a bundle" in capsys.readouterr().err
    assert {path: path.stat().st_mtime_ns for path in bundle.rglob("*")} == before
    occupied = tmp_path / "occupied"
    occupied.mkdir()
    (occupied / "notes.txt").write_text("mine")
    assert submit(occupied, "outside_methods:GreedyToGoal") == 2
    assert "is not empty" in capsys.readouterr().err
    assert [path.name for path in occupied.iterdir()] == ["notes.txt"]


def test_an_interrupted_submit_resumes_into_the_same_folder(tmp_path, monkeypatch, capsys):
    from goalbench.replication import bundles

    trained = []

    def first_then_interrupt(units, root, jobs, on_done):
        trained.append(execute_run(units[0], root))
        raise KeyboardInterrupt

    out = tmp_path / "bundle"
    monkeypatch.setattr(bundles, "run_local", first_then_interrupt)
    assert submit(out, "outside_methods:GreedyToGoal", "--seeds", "2") == 130
    assert [path.name for path in out.iterdir()] == [WORK] and trained == ["finished"]
    monkeypatch.undo()
    monkeypatch.syspath_prepend(str(TESTS))
    real_run_local = bundles.run_local

    def counting(units, root, jobs, on_done):
        real_run_local(units, root, jobs, lambda unit, outcome: (trained.append(outcome), on_done(unit, outcome)))

    monkeypatch.setattr(bundles, "run_local", counting)
    assert submit(out, "outside_methods:GreedyToGoal", "--seeds", "2") == 0
    assert trained == ["finished", "skipped", "finished"]  # the first run was not trained again
    assert sorted(path.name for path in out.iterdir()) == [MANIFEST, "runs"]
    assert [run["status"] for run in manifest_of(out)["runs"]] == ["finished", "finished"]


def test_submit_refuses_a_method_that_does_not_fit_and_unknown_results(tmp_path, capsys):
    assert submit(tmp_path / "b", "outside_methods:CountsIterations") == 2
    assert "counts its budget in iterations" in capsys.readouterr().err
    assert submit(tmp_path / "b", "outside_methods:RandomActions", "--budget", "100") == 2
    assert "multiple of every task's evaluation interval" in capsys.readouterr().err
    assert (
        replicate("submit", "fig-9.9", "--method", "outside_methods:RandomActions", "--out", str(tmp_path / "b")) == 2
    )
    assert "unknown result 'fig-9.9'" in capsys.readouterr().err
    assert not (tmp_path / "b").exists()


def test_keeping_the_final_state_is_not_part_of_a_runs_identity(store):
    outside = parse_outside_method("outside_methods:GreedyToGoal")
    unit = plan_runs(load_specs()["fig-2.4"], "smoke", 1, extra_methods=(outside,), record=False)[-1]
    assert dataclasses.replace(unit, keep_final_state=True).run_id == unit.run_id
    root, run_ids = store
    reader = Store(root, create=False)
    try:  # the suite's own runs keep no final state (nor checkpoint)
        assert not any(reader.final_state_path(run_id).exists() for run_id in run_ids)
    finally:
        reader.close()


# -- leaderboard ----------------------------------------------------------------------------------------


def _tracks(page: str) -> dict[str, str]:
    spec_part, open_part = page.split("<h2>Track: open budget</h2>")
    return {"spec budget": spec_part.split("<h2>Track: spec budget</h2>")[1], "open budget": open_part}


def _rows(section: str) -> list[str]:
    return re.findall(r"<tr><td>.*?</tr>", section)


def test_the_leaderboard_puts_each_row_in_its_budgets_track_with_its_provenance(
    bundle, open_bundle, store, tmp_path, capsys
):
    root, run_ids = store
    out = tmp_path / "board"
    assert replicate("leaderboard", str(bundle), str(open_bundle), str(root), "--out", str(out)) == 0
    tracks = _tracks((out / "fig-2.4.html").read_text())
    spec_rows, open_rows = _rows(tracks["spec budget"]), _rows(tracks["open budget"])
    (random_row,) = [row for row in spec_rows if "RandomActions" in row]
    link = re.search(r'href="(provenance/[^"]+\.html)"', random_row).group(1)
    (store_row,) = [row for row in spec_rows if "GreedyToGoal" in row]
    assert all(run_id in store_row for run_id in run_ids) and str(root) in store_row and "href" not in store_row
    (greedy_row,) = open_rows
    assert "GreedyToGoal" in greedy_row and "<td>180</td>" in greedy_row and "<td>1</td>" in greedy_row
    assert not any("RandomActions" in row for row in open_rows)
    # Ranked on the normalised distance, lower first: straight at the goal (0.74) beats random actions (about 1).
    assert [re.match(r"<tr><td>(\d+)</td>", row).group(1) for row in (store_row, random_row)] == ["1", "2"]
    assert spec_rows.index(store_row) < spec_rows.index(random_row)
    # The row's numbers: the mean and 95% t-interval over the two seeds' final values (×100 for the normalised one).
    finals = [run["final_metrics"]["eval/normalised_final_distance"] * 100 for run in manifest_of(bundle)["runs"]]
    assert f"<td>{sum(finals) / 2:.4g} [" in random_row
    provenance = (out / link).read_text()
    manifest = manifest_of(bundle)
    for fact in (
        manifest["code"]["sha256"],
        manifest["fingerprints"][SMOKE_TASK]["sha256"],
        manifest["protocols"][SMOKE_TASK]["content_hash"],
        str(manifest["goalbench"]["git_commit"]),
        manifest["packages"]["torch"],
        "outside_methods.py",
    ):
        assert fact in provenance
    markdown = (out / "fig-2.4.md").read_text()
    assert link.removesuffix(".html") + ".md" in markdown and (out / link.replace(".html", ".md")).is_file()
    assert "[fig-2.4](fig-2.4.md)" in (out / "index.md").read_text()


def test_the_leaderboard_refuses_a_tampered_bundle_and_folders_it_did_not_write(bundle, tmp_path, capsys):
    copy = tampered(bundle, tmp_path, _edit_state)
    assert replicate("leaderboard", str(copy), "--out", str(tmp_path / "board")) == 2
    assert "final_state.pkl has sha256" in capsys.readouterr().err
    occupied = tmp_path / "occupied"
    occupied.mkdir()
    (occupied / "notes.txt").write_text("mine")
    assert replicate("leaderboard", str(bundle), "--out", str(occupied)) == 2
    assert "not written by 'replicate leaderboard'" in capsys.readouterr().err
    assert replicate("leaderboard", str(tmp_path / "nothing"), "--out", str(tmp_path / "board")) == 2
    assert "neither a result bundle" in capsys.readouterr().err
