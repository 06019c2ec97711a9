"""The replication harness end to end: CLI, errors, resume after a crash or SIGKILL, Ray = local, reports."""

from __future__ import annotations

import dataclasses
import os
import re
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from goalbench.replication import cli
from goalbench.replication.runner import RunUnit, execute_run, plan_runs
from goalbench.replication.spec import load_specs
from goalbench.replication.store import Store

README = Path(__file__).resolve().parents[1] / "README.md"


def replicate(*args: str) -> int:
    return cli.main(list(args))


def curves(root: Path, metric: str, spec_id: str | None = None) -> dict[tuple[str, int], list[float]]:
    store = Store(root, create=False)
    try:
        return {(run.variant, run.seed): store.curve(run.run_id, metric)[1].tolist() for run in store.runs(spec_id)}
    finally:
        store.close()


def grid_unit(budget: int = 30, eval_every: int = 5, checkpoint_every: int = 5) -> RunUnit:
    return RunUnit(
        spec_id="test",
        variant="odac",
        method="goalbench.baselines.tabular_odac:TabularODAC",
        task="goalbench/Box2DGrid-smoke-v1",
        seed=3,
        scale="smoke",
        config={},
        budget=budget,
        eval_every=eval_every,
        checkpoint_every=checkpoint_every,
        record=False,
    )


def test_the_same_run_planned_by_two_results_has_one_id_and_is_registered_for_both(tmp_path):
    figure, table = grid_unit(), dataclasses.replace(grid_unit(), spec_id="other", variant="ablation-odac")
    assert figure.run_id == table.run_id
    assert dataclasses.replace(grid_unit(), seed=4).run_id != figure.run_id
    distinct = cli.register_runs(str(tmp_path / "out"), [figure, table])
    assert distinct == [figure]
    store = Store(tmp_path / "out", create=False)
    try:
        assert {(run.spec_id, run.variant) for run in store.runs()} == {("test", "odac"), ("other", "ablation-odac")}
    finally:
        store.close()


# -- listing and help ---------------------------------------------------------------------------------


def planned_target() -> str:
    """A result still planned (not implemented, reproducible in simulation), read from planned.toml: tests that named
    one by hand went on to train it, at quick scale, once it was implemented (fig-4.2, then fig-4.6)."""
    from goalbench.replication.spec import load_planned

    return next(result.id for result in load_planned().values() if not result.not_reproducible)


def test_list_shows_implemented_and_planned(capsys):
    assert replicate("list") == 0
    out = capsys.readouterr().out
    assert "fig-3.11" in out and "fig-2.1" in out
    assert "fig-3.12" in out and re.search(rf"{re.escape(planned_target())} +planned", out)


def test_every_spec_evaluates_and_checkpoints_between_whole_episodes():
    """The episodic methods train whole episodes, so at every scale a run's budget, evaluation and checkpoint steps
    must be multiples of its task's horizon (a quick or paper run would otherwise fail at its first chunk)."""
    import goalbench.envs  # noqa: F401  (registers the task ids)

    misfits = []
    for spec in load_specs().values():
        if spec.budget_unit != "env_steps":
            continue
        for scale_name, scale in spec.scales.items():
            for task in spec.tasks:
                budget = scale.budget_for(task)
                for variant in spec.variants:
                    run_task = spec.task_for(task, scale_name, variant.key)
                    horizon = gym.spec(run_task).max_episode_steps
                    misfits += [
                        (spec.id, scale_name, run_task, name, getattr(budget, name), horizon)
                        for name in ("budget", "eval_every", "checkpoint_every")
                        if getattr(budget, name) % horizon
                    ]
    assert not misfits


def test_help_lists_valid_values(capsys):
    with pytest.raises(SystemExit) as exit_info:
        replicate("run", "--help")
    assert exit_info.value.code == 0
    out = capsys.readouterr().out
    for text in ("smoke", "quick", "paper", "local", "ray", "chapter3", "fig-3.11"):
        assert text in out


# -- bad input ----------------------------------------------------------------------------------------


@pytest.mark.parametrize("seeds", ["0", "-3", "two"])
def test_bad_seed_counts_are_rejected(seeds, capsys):
    with pytest.raises(SystemExit) as exit_info:
        replicate("fig-2.1", "--seeds", seeds)
    assert exit_info.value.code == 2
    assert "--seeds" in capsys.readouterr().err


def test_unknown_scale_lists_valid_ones(capsys):
    with pytest.raises(SystemExit):
        replicate("fig-2.1", "--scale", "huge")
    assert "choose from 'smoke', 'quick', 'paper'" in capsys.readouterr().err


def test_unknown_target_lists_valid_ones(capsys, tmp_path):
    assert replicate("fig-9.9", "--out", str(tmp_path / "o")) == 2
    err = capsys.readouterr().err
    assert "unknown target 'fig-9.9'" in err and "fig-3.11" in err and "chapter3" in err
    assert not (tmp_path / "o").exists()


def test_planned_target_says_not_implemented(capsys, tmp_path):
    target = planned_target()
    assert replicate(target, "--out", str(tmp_path / "o")) == 2
    assert f"{target} is not implemented yet" in capsys.readouterr().err


def test_failing_method_import_names_path_and_error(capsys, tmp_path):
    assert (
        replicate("fig-3.11", "--scale", "smoke", "--method", "no_such_pkg.mod:Thing", "--out", str(tmp_path / "o"))
        == 2
    )
    err = capsys.readouterr().err
    assert "no_such_pkg.mod" in err and "No module named 'no_such_pkg'" in err


def test_incompatible_store_is_refused_untouched(capsys, tmp_path):
    out = tmp_path / "o"
    Store(out).close()
    with sqlite3.connect(out / "results.sqlite") as connection:
        connection.execute("UPDATE meta SET value='0' WHERE key='schema_version'")
    before = (out / "results.sqlite").read_bytes()
    assert replicate("fig-2.1", "--scale", "smoke", "--out", str(out)) == 2
    assert "schema version 0" in capsys.readouterr().err
    assert (out / "results.sqlite").read_bytes() == before


# -- running, resuming, reporting ---------------------------------------------------------------------


def test_smoke_run_writes_report_and_rerun_skips(tmp_path, capsys):
    out = tmp_path / "o"
    assert replicate("fig-2.1", "--scale", "smoke", "--seeds", "2", "--jobs", "1", "--out", str(out)) == 0
    printed = capsys.readouterr().out
    assert "2 finished" in printed and "C-2.1a" in printed
    report = (out / "report" / "fig-2.1-smoke.md").read_text()
    assert "C-2.1a" in report and "C-2.1b" in report and "Provenance" in report
    assert "<svg" in (out / "report" / "fig-2.1-smoke.html").read_text()
    recordings = sorted((out / "recordings").rglob("eval-*.rrd"))
    assert len(recordings) == 2 * 3  # 2 seeds, evaluations at 0, 5 and 10
    rerun_cli = Path(sys.executable).with_name("rerun")
    verified = subprocess.run(
        [str(rerun_cli), "rrd", "verify", str(recordings[-1])],
        capture_output=True,
        text=True,
        env={**os.environ, "HOME": str(tmp_path)},
        timeout=120,
    )
    assert verified.returncode == 0, verified.stderr
    first = curves(out, "eval/success_any")
    assert replicate("fig-2.1", "--scale", "smoke", "--seeds", "2", "--jobs", "1", "--out", str(out)) == 0
    assert "2 skipped" in capsys.readouterr().out
    assert curves(out, "eval/success_any") == first


@pytest.mark.slow
def test_chapter2_smoke_runs_every_result_and_evaluates_no_claim(tmp_path, capsys):
    """Issue #4's CI check: every chapter-2 result at smoke scale through the CLI, shared runs trained once."""
    out = tmp_path / "ch2"
    assert replicate("chapter2", "--scale", "smoke", "--jobs", "2", "--no-recordings", "--out", str(out)) == 0
    printed = capsys.readouterr().out
    specs = [spec for spec in load_specs().values() if spec.chapter == "chapter2"]
    distinct = {unit.run_id for spec in specs for unit in plan_runs(spec, "smoke", 2)}
    assert f"runs: {len(distinct)} finished" in printed
    index = (out / "report" / "index.md").read_text()
    for spec in specs:
        for claim in spec.claims:
            assert re.search(rf"\| {re.escape(claim['id'])} \| ⏸ not evaluated \(smoke scale\) \|", index), claim["id"]
    assert "fig-b.4-smoke-figure-1.svg" in (out / "report" / "fig-b.4-smoke.md").read_text()
    assert "×100" in (out / "report" / "table-2.1-smoke.md").read_text()


@pytest.mark.slow
def test_chapter4_smoke_runs_every_result_and_evaluates_no_claim(tmp_path, capsys):
    """Issue #18's CI check: every chapter-4 result at smoke scale through the CLI (TDM, DDPG, DDPG-Sparse, HER and
    the model-based baseline on TDM's five tasks), Fig 4.3's and Fig D.1's runs shared with Fig 4.2's where their
    configs are the same, no run lost; the real-robot panel is listed, not run."""
    out = tmp_path / "ch4"
    assert replicate("chapter4", "--scale", "smoke", "--jobs", "2", "--no-recordings", "--out", str(out)) == 0
    printed = capsys.readouterr().out
    specs = [spec for spec in load_specs().values() if spec.chapter == "chapter4"]
    units = [unit for spec in specs for unit in plan_runs(spec, "smoke", 2)]
    distinct = {unit.run_id for unit in units}
    assert len(distinct) < len(units)  # fig-4.3a's vectorised TDM is fig-4.2's
    assert f"runs: {len(distinct)} finished" in printed and "failed" not in printed
    index = (out / "report" / "index.md").read_text()
    for spec in specs:
        for claim in spec.claims:
            assert re.search(rf"\| {re.escape(claim['id'])} \| ⏸ not evaluated \(smoke scale\) \|", index), claim["id"]
    assert "fig-4.2f" in index  # the real-Sawyer panel, listed with its simulated counterpart
    store = Store(out, create=False)
    planning = {unit.variant: unit.run_id for unit in units if unit.spec_id == "fig-4.6"}
    # LEAP's planning agent reports its plans' metrics beside the evaluator's (Figs D.3, D.4); TDM-x makes no plans
    assert {"agent/plan_loss", "agent/plan_log_likelihood", "agent/plan_value"} <= set(
        store.curve_names(planning["leap"])
    )
    assert not any(name.startswith("agent/") for name in store.curve_names(planning["tdm-25"]))
    store.close()


@pytest.mark.slow
def test_chapter3_smoke_runs_every_result_and_evaluates_no_claim(smoke_results):
    """Issue #5's CI check: every chapter-3 result at smoke scale (RIG's and Fig 3.11), every visual task and method,
    the oracle on each task's state version, shared runs trained once. The session's one chapter-3 smoke store, which
    the Fig 3.2 and Fig C.6 tests read too."""
    chapter3 = smoke_results("chapter3")
    out, printed = chapter3.root, chapter3.printed
    specs = [spec for spec in load_specs().values() if spec.chapter == "chapter3"]
    units = [unit for spec in specs for unit in plan_runs(spec, "smoke", 2)]
    assert f"runs: {len({unit.run_id for unit in units})} finished" in printed
    oracle_tasks = {unit.task for unit in units if unit.spec_id == "fig-3.3" and unit.variant == "oracle"}
    assert oracle_tasks == {
        "goalbench/SawyerReachXY-smoke-v1",
        "goalbench/SawyerPushRIG-smoke-v1",
        "goalbench/SawyerPushTwoPucks-smoke-v1",
        "goalbench/SawyerDoor-smoke-v1",
        "goalbench/SawyerPickup-smoke-v1",
    }
    index = (out / "report" / "index.md").read_text()
    for spec in specs:
        for claim in spec.claims:
            assert re.search(rf"\| {re.escape(claim['id'])} \| ⏸ not evaluated \(smoke scale\) \|", index), claim["id"]
    report = (out / "report" / "fig-3.3-smoke.md").read_text()
    # Reported under the image task: task, variant, metric, the thesis's number, then 2 seeds.
    assert re.search(r"\| VisualPusher-v1 \| Oracle \(state\) \| eval/final_distance \| [^|]+ \| 2 \|", report)


def test_run_records_provenance(tmp_path):
    store_root = tmp_path / "o"
    unit = grid_unit(budget=10)
    assert execute_run(unit, str(store_root)) == "finished"
    store = Store(store_root, create=False)
    run = store.run(unit.run_id)
    assert run.status == "finished" and run.progress == 10 and run.seed == 3
    assert run.versions["numpy"] == np.__version__ and "torch" in run.versions
    assert run.protocol == "goalbench/Box2DGrid-smoke-v1/eval-v1" and len(run.protocol_hash) == 64
    assert run.host and run.config == unit.config
    assert store.curve(run.run_id, "eval/success_any")[0].tolist() == [0, 5, 10]
    assert store.load_checkpoint(run.run_id) is None  # a finished run keeps its results, not its resumption state


def test_crash_then_resume_equals_uninterrupted(tmp_path, monkeypatch):
    reference_root, crashed_root = tmp_path / "ref", tmp_path / "crash"
    unit = grid_unit()
    assert execute_run(unit, str(reference_root)) == "finished"

    from goalbench.baselines import tabular_odac

    original_train = tabular_odac.TabularODAC.train
    calls = {"n": 0}

    def crashing_train(self, units):
        calls["n"] += 1
        if calls["n"] == 4:
            raise KeyboardInterrupt
        return original_train(self, units)

    monkeypatch.setattr(tabular_odac.TabularODAC, "train", crashing_train)
    with pytest.raises(KeyboardInterrupt):
        execute_run(unit, str(crashed_root))
    monkeypatch.setattr(tabular_odac.TabularODAC, "train", original_train)
    store = Store(crashed_root, create=False)
    assert store.run(unit.run_id).status == "running" and store.run(unit.run_id).progress == 15
    store.close()
    assert execute_run(unit, str(crashed_root)) == "finished"
    for metric in ("eval/success_any", "eval/reward_ascent_success", "train/q0_mean"):
        assert curves(crashed_root, metric) == curves(reference_root, metric)


def torch_replay_unit() -> RunUnit:
    """Fig 2.4's ODAC run on Box 2D's smoke task (torch networks, a replay buffer with relabelling), long enough to be
    killed between checkpoints."""
    unit = next(
        unit
        for unit in plan_runs(load_specs()["fig-2.4"], "smoke", 1)
        if unit.variant == "odac" and unit.task == "goalbench/Box2D-smoke-v1"
    )
    return dataclasses.replace(unit, budget=360, eval_every=90, checkpoint_every=90)


def points(root: Path, run_id: str) -> list[tuple[str, int, float | None]]:
    store = Store(root, create=False)
    try:
        return store.points(run_id)
    finally:
        store.close()


@pytest.mark.parametrize(
    "unit",
    [grid_unit(budget=400, eval_every=5, checkpoint_every=10), torch_replay_unit()],
    ids=["numpy-tabular-odac", "torch-odac-replay-buffer"],
)
def test_sigkill_mid_run_then_resume_gives_the_same_numbers(tmp_path, unit):
    """Killed once its first checkpoint is written, a run resumes from it to every curve point (training diagnostics
    and evaluations) of the same run trained without interruption, bit for bit."""
    reference_root, killed_root = tmp_path / "ref", tmp_path / "killed"
    code = (
        "import sys, pickle; from goalbench.replication.runner import execute_run; "
        "execute_run(pickle.loads(bytes.fromhex(sys.argv[1])), sys.argv[2])"
    )
    import pickle

    process = subprocess.Popen([sys.executable, "-c", code, pickle.dumps(unit).hex(), str(killed_root)])
    checkpoint = killed_root / "checkpoints" / f"{unit.run_id}.pkl"
    deadline = time.monotonic() + 300
    while not checkpoint.exists() and time.monotonic() < deadline and process.poll() is None:
        time.sleep(0.05)
    os.kill(process.pid, signal.SIGKILL)
    process.wait()
    store = Store(killed_root, create=False)
    killed = store.run(unit.run_id)
    assert killed.status == "running", "the run finished before it could be killed"
    assert 0 < killed.progress < unit.budget and store.load_checkpoint(unit.run_id) is not None
    store.close()
    assert execute_run(unit, str(killed_root)) == "finished"
    assert execute_run(unit, str(reference_root)) == "finished"
    resumed = points(killed_root, unit.run_id)
    assert {step for _, step, _ in resumed} == set(range(0, unit.budget + 1, unit.eval_every))
    assert resumed == points(reference_root, unit.run_id)


@pytest.mark.slow
def test_ray_backend_gives_the_same_numbers_as_local(tmp_path, smoke_results):
    """Fig 3.11's first seed on Ray against the same runs of the session's local chapter-3 smoke store."""
    pytest.importorskip("ray")
    ray_root = tmp_path / "ray"
    common = ("fig-3.11", "--scale", "smoke", "--seeds", "1", "--no-recordings")
    assert replicate(*common, "--jobs", "2", "--backend", "ray", "--out", str(ray_root)) == 0
    local = curves(smoke_results("chapter3").root, "eval/goal_entropy", "fig-3.11")
    ray = curves(ray_root, "eval/goal_entropy")
    assert len(ray) == 5 and ray == {(variant, seed): curve for (variant, seed), curve in local.items() if seed == 0}


def test_readme_example_method_runs_through_the_public_interface(tmp_path, monkeypatch, capsys):
    text = README.read_text()
    start = text.index("# mymethods.py")
    source = text[start : text.index("```", start)]
    (tmp_path / "mymethods.py").write_text(source)
    monkeypatch.syspath_prepend(str(tmp_path))
    out = tmp_path / "o"
    assert (
        replicate(
            "fig-3.11",
            "--scale",
            "smoke",
            "--seeds",
            "1",
            "--jobs",
            "1",
            "--no-recordings",
            "--method",
            "mymethods:UniformGoals",
            "--out",
            str(out),
        )
        == 0
    )
    entropy = curves(out, "eval/goal_entropy_fraction")
    assert entropy[("mymethods:UniformGoals", 0)][-1] > 0.99  # uniform over valid cells is the maximum
    # Beside the thesis's variants in every table and figure of the page, and compared with each of them.
    page = (out / "report" / "fig-3.11-smoke.md").read_text()
    label = "mymethods:UniformGoals (outside)"
    assert f"| {label} | FourRooms-smoke-v1 | 1 | 1 |" in page
    assert f"| {label} | eval/goal_entropy | — (outside method) | 1 |" in page
    assert "## Outside methods against the thesis's" in page and "| mymethods:UniformGoals |  | n/a:" in page
    figures = load_specs()["fig-3.11"].figures
    assert len(list((out / "report").glob("fig-3.11-smoke-figure-*.svg"))) == len(figures)
    for number, figure in enumerate(figures, start=1):
        # Every figure of the evaluator's outputs; a method's own training diagnostics (train/...) are its own.
        if not figure.get("metric", "").startswith("train/"):
            assert label in (out / "report" / f"fig-3.11-smoke-figure-{number}.svg").read_text(), figure["title"]


def test_plan_ids_are_stable_and_distinct():
    spec = load_specs()["fig-3.11"]
    first, second = plan_runs(spec, "quick", 9), plan_runs(spec, "quick", 9)
    assert [u.run_id for u in first] == [u.run_id for u in second]
    assert len({u.run_id for u in first}) == 45
    smoke = plan_runs(spec, "smoke", 9)
    assert not {u.run_id for u in smoke} & {u.run_id for u in first}


PER_TASK_SPEC = """
id = "test-per-task"
title = "per-task settings"
chapter = "test"
source = "test"
tasks = ["goalbench/Box2D-v1", "goalbench/FetchPush-v1"]
seeds = 1
budget_unit = "env_steps"

[task_config."goalbench/Box2D-v1"]
random_action_probability = 0.3
sac = { hidden_sizes = [64, 64] }

[[variants]]
key = "odac"
method = "odac"

[[variants]]
key = "fix-qt"
method = "odac"
config = { posterior = "prior", sac = { tau = 0.01 } }

[scales.smoke]
budget = 60
eval_every = 30
task_variant = "smoke"

[scales.quick]
budget = 1000
eval_every = 500
config = { warmup_steps = 100, sac = { batch_size = 128 } }
[scales.quick.tasks."goalbench/Box2D-v1"]
budget = 3000
eval_every = 1000

[scales.paper]
budget = 1000
eval_every = 500
"""


def test_per_task_config_and_budget_merge_under_the_variant():
    import tomllib

    from goalbench.replication.spec import _parse

    spec = _parse(tomllib.loads(PER_TASK_SPEC), "test.toml")
    units = {(u.variant, u.task): u for u in plan_runs(spec, "quick", 1)}
    box, fetch = units[("fix-qt", "goalbench/Box2D-v1")], units[("fix-qt", "goalbench/FetchPush-v1")]
    assert (box.budget, box.eval_every, fetch.budget, fetch.eval_every) == (3000, 1000, 1000, 500)
    # scale < task < variant, nested learner tables merged key by key
    assert list(box.config["sac"]["hidden_sizes"]) == [64, 64] and box.config["sac"]["batch_size"] == 128
    assert box.config["sac"]["tau"] == 0.01 and box.config["posterior"] == "prior"
    assert box.config["random_action_probability"] == 0.3 and fetch.config["random_action_probability"] == 0.0
    assert list(fetch.config["sac"]["hidden_sizes"]) == [400, 300] and fetch.config["warmup_steps"] == 100
    assert units[("odac", "goalbench/Box2D-v1")].config["sac"]["tau"] == 0.001
    assert {u.task for u in plan_runs(spec, "smoke", 1)} == {"goalbench/Box2D-smoke-v1", "goalbench/FetchPush-smoke-v1"}


def test_a_variants_own_per_task_settings_come_last_and_only_on_that_task():
    import tomllib

    from goalbench.replication.spec import SpecError, _parse

    own = PER_TASK_SPEC.replace(
        'config = { posterior = "prior", sac = { tau = 0.01 } }\n',
        'config = { posterior = "prior", sac = { tau = 0.01 } }\n'
        '[variants.task_config."goalbench/Box2D-v1"]\nrandom_action_probability = 0.5\nsac = { batch_size = 32 }\n',
    )
    units = {(u.variant, u.task): u for u in plan_runs(_parse(tomllib.loads(own), "test.toml"), "quick", 1)}
    box, fetch = units[("fix-qt", "goalbench/Box2D-v1")].config, units[("fix-qt", "goalbench/FetchPush-v1")].config
    assert box["random_action_probability"] == 0.5 and box["sac"]["batch_size"] == 32  # over the task's and scale's
    assert box["sac"]["tau"] == 0.01 and list(box["sac"]["hidden_sizes"]) == [64, 64]  # merged key by key
    assert fetch["random_action_probability"] == 0.0 and fetch["sac"]["batch_size"] == 128
    assert units[("odac", "goalbench/Box2D-v1")].config["random_action_probability"] == 0.3
    stray = own.replace('[variants.task_config."goalbench/Box2D-v1"]', '[variants.task_config."goalbench/Box2D-v9"]')
    with pytest.raises(SpecError, match=r"variant 'fix-qt' task_config names tasks \['goalbench/Box2D-v9'\]"):
        _parse(tomllib.loads(stray), "test.toml")


def test_a_scales_per_task_settings_sit_between_the_tasks_and_the_variants():
    import tomllib

    from goalbench.replication.spec import _parse

    scaled = PER_TASK_SPEC.replace(
        "[scales.paper]",
        '[scales.quick.tasks."goalbench/FetchPush-v1"]\nconfig = { random_action_probability = 0.2, '
        "sac = { hidden_sizes = [8, 8] } }\n\n[scales.paper]",
    ).replace("eval_every = 1000\n", "eval_every = 1000\nconfig = { random_action_probability = 0.4 }\n")
    spec = _parse(tomllib.loads(scaled), "test.toml")
    units = {(u.variant, u.task): u for u in plan_runs(spec, "quick", 1)}
    box, fetch = units[("fix-qt", "goalbench/Box2D-v1")], units[("fix-qt", "goalbench/FetchPush-v1")]
    assert box.config["random_action_probability"] == 0.4  # over the spec's 0.3 for that task
    assert fetch.config["random_action_probability"] == 0.2 and list(fetch.config["sac"]["hidden_sizes"]) == [8, 8]
    assert fetch.config["sac"]["tau"] == 0.01 and fetch.config["sac"]["batch_size"] == 128  # the variant's, the scale's
    assert (fetch.budget, fetch.eval_every) == (1000, 500)  # a settings-only table keeps the scale's budget
    assert units[("odac", "goalbench/Box2D-v1")].config["random_action_probability"] == 0.4
    paper = {(u.variant, u.task): u for u in plan_runs(spec, "paper", 1)}
    assert paper[("fix-qt", "goalbench/FetchPush-v1")].config["random_action_probability"] == 0.0  # quick's only


def test_per_task_settings_for_a_task_not_in_the_spec_are_refused():
    import tomllib

    from goalbench.replication.spec import SpecError, _parse

    bad = PER_TASK_SPEC.replace('[task_config."goalbench/Box2D-v1"]', '[task_config."goalbench/Box2D-v9"]')
    with pytest.raises(SpecError, match=r"settings for tasks \['goalbench/Box2D-v9'\].*its tasks"):
        _parse(tomllib.loads(bad), "test.toml")
    uneven = PER_TASK_SPEC.replace("budget = 3000", "budget = 3500")
    with pytest.raises(SpecError, match="task goalbench/Box2D-v1: budget must be a positive multiple"):
        _parse(tomllib.loads(uneven), "test.toml")


@pytest.mark.slow
def test_chapter5_smoke_runs_every_result_and_evaluates_no_claim(tmp_path, capsys):
    """Issues #20 and #21's CI check: every chapter-5 result at smoke scale through the CLI (DisCo RL and its
    baselines, SMAC and meta-BC on datasets made on first use), no claim evaluated, the meta-evaluator's XY paths
    drawn in the report and kept in the recordings."""
    out = tmp_path / "ch5"
    assert replicate("chapter5", "--scale", "smoke", "--jobs", "2", "--out", str(out)) == 0
    printed = capsys.readouterr().out
    specs = [spec for spec in load_specs().values() if spec.chapter == "chapter5"]
    distinct = {unit.run_id for spec in specs for unit in plan_runs(spec, "smoke", 2)}
    assert f"runs: {len(distinct)} finished" in printed
    index = (out / "report" / "index.md").read_text()
    for spec in specs:
        for claim in spec.claims:
            assert re.search(rf"\| {re.escape(claim['id'])} \| ⏸ not evaluated \(smoke scale\) \|", index), claim["id"]
    paths = next(i for i, f in enumerate(load_specs()["fig-5.10-offline"].figures, 1) if f["kind"] == "paths")
    svg = (out / "report" / f"fig-5.10-offline-smoke-figure-{paths}.svg").read_text()
    assert "SMAC" in svg and "meta behaviour cloning" in svg and "episode 3" in svg
    svg = (out / "report" / f"fig-5.10-offline-smoke-figure-{paths + 1}.svg").read_text()  # the method's own paths
    assert "SMAC, h_offline" in svg and "SMAC, h_online" in svg
    with sqlite3.connect(out / "results.sqlite") as connection:
        (ant_run,) = connection.execute(
            "SELECT run_id FROM runs WHERE task = 'goalbench/AntDirection-smoke-v1' AND seed = 0 AND method LIKE '%SMAC'"
        ).fetchone()
    recording = sorted((out / "recordings" / ant_run).glob("*.rrd"))[-1]
    rerun_cli = Path(sys.executable).with_name("rerun")
    printed = subprocess.run(
        [str(rerun_cli), "rrd", "print", "--verbose", str(recording)],
        capture_output=True,
        text=True,
        env={**os.environ, "HOME": str(tmp_path)},
        timeout=120,
    )
    assert printed.returncode == 0, printed.stderr
    assert "/artifacts/xy_trajectories" in printed.stdout
