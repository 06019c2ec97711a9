"""``replicate plan``: estimates from measured runs only, whole claims within a budget, memory-bound --jobs, and
``replicate run``'s estimate, --claim and --budget."""

from __future__ import annotations

import argparse
import json
import re
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path

import pytest
from goalbench.replication import cli, plan
from goalbench.replication.plan import ClaimCost, CostModel, Measurement, config_digest
from goalbench.replication.runner import RunUnit, plan_runs
from goalbench.replication.spec import load_specs
from goalbench.replication.store import Store
from rich.progress import Progress

SPECS = load_specs()


def unit(seed: int = 0, *, budget: int = 100, config: dict | None = None, task: str = "goalbench/Box2D-v1") -> RunUnit:
    return RunUnit(
        spec_id="fig-x",
        variant="a",
        method="goalbench.baselines.odac:ODAC",
        task=task,
        seed=seed,
        scale="quick",
        config=config or {"lr": 1},
        budget=budget,
        eval_every=10,
        checkpoint_every=10,
    )


def measured(of: RunUnit, seconds: float, origin: str, host: str = "vm", peak: float | None = None) -> Measurement:
    return Measurement(
        of.run_id, of.method, of.task, of.scale, of.budget, config_digest(of.config), seconds, host, origin, peak
    )


def test_same_config_beats_unit_cost_and_the_store_beats_records_and_the_table():
    seed0, seed1, other = unit(0), unit(1), unit(0, budget=50, config={"lr": 2})
    model = CostModel([measured(seed1, 30.0, "shipped"), measured(other, 10.0, "store")])
    same = model.estimate(seed0)  # another seed of the same config, though only in the shipped table
    assert (same.seconds, same.origin, same.basis) == (30.0, "shipped", "same config, 1 runs, wall time")
    model = CostModel(
        [measured(seed1, 30.0, "records"), measured(seed1, 99.0, "shipped"), measured(other, 10.0, "store")]
    )
    assert model.estimate(seed0).seconds == 30.0  # a run in two sources counts once, from the first
    model = CostModel([measured(other, 10.0, "store"), measured(unit(5, budget=25, config={"x": 3}), 100.0, "records")])
    per_unit = model.estimate(seed0)  # no same config: the store's unit cost, 10 s / 50 units, times 100 units
    assert (per_unit.seconds, per_unit.origin, per_unit.basis, per_unit.other_config) == (
        20.0,
        "store",
        "unit cost of other configs, 1 runs, wall time",
        True,
    )
    assert per_unit.label == "store, unit cost of other configs, 1 runs, wall time, host vm"
    # Its own config at another budget comes first, per unit (25 s / 50 units), and is no guess.
    shorter = measured(unit(3, budget=50), 25.0, "records")
    budget_only = CostModel([measured(other, 10.0, "store"), shorter]).estimate(seed0)
    assert (budget_only.seconds, budget_only.basis, budget_only.other_config) == (
        50.0,
        "unit cost of other budgets, 1 runs, wall time",
        False,
    )


def test_no_measurement_of_the_method_task_and_scale_is_unknown_never_a_number():
    model = CostModel([measured(unit(1), 30.0, "store")])
    elsewhere = model.estimate(unit(0, task="goalbench/SawyerPush-v1"))
    assert (elsewhere.seconds, elsewhere.label) == (None, "unknown")
    smoke = model.estimate(replace(unit(0), scale="smoke"))
    assert smoke.seconds is None
    # Leaving the only measurement out leaves nothing.
    assert model.estimate(unit(1), exclude=frozenset({unit(1).run_id})).seconds is None


def timed(of: RunUnit, origin: str, rows: tuple[plan.Timing, ...], *, finished: bool = True) -> Measurement:
    wall = rows[-1][1] if finished else 0.0
    return replace(measured(of, wall, origin), timings=rows, finished=finished)


def test_cpu_time_measured_to_the_budget_beats_wall_time_and_says_so():
    seed0, seed1, seed2 = unit(0), unit(1), unit(2)
    # seed 1 ran on a loaded machine: 90 s of wall time, 30 s of CPU time; seed 2 has wall time only.
    cpu = timed(seed1, "store", ((0, 1.0, 1.0), (50, 40.0, 12.0), (100, 90.0, 30.0)))
    model = CostModel([cpu, measured(seed2, 60.0, "store")])
    estimate = model.estimate(seed0)
    assert (estimate.seconds, estimate.basis) == (30.0, "same config, 1 runs, CPU time")
    # CPU time of a segment that did not measure it (None), or timings short of the budget: the wall time counts.
    resumed = timed(seed1, "store", ((0, 1.0, 1.0), (50, 40.0, None), (100, 90.0, None)))
    assert resumed.cpu_time_s is None and resumed.seconds == 90.0
    short = timed(seed1, "store", ((0, 1.0, 1.0), (50, 40.0, 12.0)))
    assert short.cpu_time_s is None


def test_a_calibration_extrapolates_its_first_interval_plus_the_later_rate_and_counts_what_it_spent():
    seed0, seed1 = unit(0), unit(1)
    # 4 s to build, pretrain and evaluate before the first interval ends at 10, then 2 s per 10 units.
    rows = ((0, 1.5, 1.0), (10, 6.0, 4.0), (20, 9.0, 6.0))
    calibration = timed(seed0, "store", rows, finished=False)
    model = CostModel([calibration])
    mine, other = model.estimate(seed0), model.estimate(seed1)
    assert other.seconds == pytest.approx(4.0 + 0.2 * 90) and other.origin == "calibration"
    assert other.basis == "calibration: first 20 of 100 units, CPU time" and other.spent == 0.0
    # The calibrated run itself resumes: what it already took is not counted again.
    assert mine.seconds == other.seconds and mine.remaining == pytest.approx(22.0 - 6.0)
    # One training interval tells no rate. A finished run of the config comes before a calibration, which comes
    # before other configs' cost per unit.
    assert CostModel([timed(seed0, "store", rows[:2], finished=False)]).estimate(seed1).seconds is None
    # With a random-action warm-up over the first two intervals (cheap: no updates), the rate is the last
    # interval's: 9 s to step 30, then 3 s per 10 units, not the average since the first interval.
    warm = ((0, 1.5, 1.0), (10, 2.0, 2.0), (20, 3.0, 3.0), (30, 9.0, 6.0))
    assert CostModel([timed(seed0, "store", warm, finished=False)]).estimate(seed1).seconds == pytest.approx(27.0)
    # A calibration whose last interval began inside the warm-up timed no training: no estimate, so --calibrate
    # picks its kind again and trains it on (its first calibrations stopped at two intervals whatever the warm-up).
    inside = replace(timed(seed0, "store", warm, finished=False), warmup_steps=25)
    assert CostModel([inside]).estimate(seed1).seconds is None
    assert CostModel([replace(inside, warmup_steps=20)]).estimate(seed1).seconds == pytest.approx(27.0)
    assert plan.calibration_steps(replace(seed0, config={"warmup_steps": 25})) == 40  # one interval past it
    assert plan.calibration_steps(replace(seed0, config={"warmup_steps": 5})) == 20  # two intervals at least
    assert plan.calibration_steps(replace(seed0, budget=15, config={"warmup_steps": 25})) == 15  # the budget caps it
    other_config = measured(unit(3, budget=50, config={"x": 1}), 5.0, "store")
    assert CostModel([calibration, other_config]).estimate(seed1).origin == "calibration"
    # A calibration speaks for its own config only: for another (say twice the updates per step) it is a guess,
    # after other configs' finished runs, and --calibrate measures that config too.
    doubled = replace(unit(6), config={"lr": 1, "updates_per_step": 2})
    guessed = CostModel([calibration]).estimate(doubled)
    assert guessed.other_config and guessed.basis.startswith("calibration of another config: first 20")
    assert CostModel([calibration, other_config]).estimate(doubled).basis.startswith("unit cost of other configs")
    both = plan.make_plan({"fig-x": [seed1, doubled]}, 1, CostModel([calibration]), set())
    assert plan.calibration_units(both) == [doubled]
    cpu_timed = timed(unit(4), "shipped", ((0, 1.0, 1.0), (100, 12.0, 9.0)))
    assert CostModel([calibration, cpu_timed]).estimate(seed1).seconds == 9.0
    # A finished run with wall time only (made before CPU time was measured, under whatever load) comes after the
    # calibration, and, with nothing better, is marked wall-time-only so that --calibrate measures its kind.
    wall_only = measured(unit(4), 40.0, "records")
    assert CostModel([calibration, wall_only]).estimate(seed1).origin == "calibration"
    alone = CostModel([wall_only]).estimate(seed1)
    assert (alone.seconds, alone.wall_time_only) == (40.0, True)
    assert not CostModel([cpu_timed]).estimate(seed1).wall_time_only
    by_wall = plan.make_plan({"fig-x": [seed1, unit(5)]}, 1, CostModel([wall_only]), set())
    assert plan.calibration_units(by_wall) == [seed1]
    assert plan.calibration_units(plan.make_plan({"fig-x": [seed1]}, 1, CostModel([cpu_timed]), set())) == []


def test_plan_calibrate_stops_a_run_resumably_and_the_resumed_run_is_the_uninterrupted_one(tmp_path):
    from goalbench.replication.runner import execute_run

    first = plan_runs(SPECS["fig-2.1"], "smoke", 1, record=False)[0]
    longer = replace(first, budget=4 * first.eval_every)  # two intervals to calibrate, two left
    built = plan.make_plan({"fig-2.1": [longer]}, 1, CostModel([]), set())
    assert plan.calibration_units(built) == [longer]
    calibrated = tmp_path / "calibrated"
    plan.calibrate(built, str(calibrated))
    store = Store(calibrated, read_only=True)
    try:
        run, rows = store.run(longer.run_id), store.timings(longer.run_id)
    finally:
        store.close()
    assert (run.status, run.progress) == ("running", 2 * first.eval_every)
    assert [step for step, _, _ in rows] == [0, first.eval_every, 2 * first.eval_every]
    assert all(cpu is not None and cpu > 0 for _, _, cpu in rows)
    estimate = plan.cost_model(calibrated, records=tmp_path / "none").estimate(longer)
    assert estimate.origin == "calibration" and estimate.spent == rows[-1][2]
    assert estimate.seconds is not None and estimate.seconds > rows[-1][2]
    assert execute_run(longer, str(calibrated)) == "finished"
    assert execute_run(longer, str(tmp_path / "whole")) == "finished"
    stores = [Store(calibrated, read_only=True), Store(tmp_path / "whole", read_only=True)]
    try:
        resumed, whole = ({k: v for k, v in s.export_run(longer.run_id).items() if k != "timings"} for s in stores)
        timings = [s.timings(longer.run_id) for s in stores]
    finally:
        for s in stores:
            s.close()
    assert resumed["curves"] == whole["curves"]
    assert [step for step, _, _ in timings[0]] == [step for step, _, _ in timings[1]] == [0, 5, 10, 15, 20]
    cpu = [row[2] for row in timings[0]]
    assert all(later is not None and earlier is not None and later > earlier for earlier, later in zip(cpu, cpu[1:]))


def test_wall_time_hands_runs_out_in_order_to_the_free_worker():
    assert plan.wall_time([3.0, 1.0, 1.0, 1.0], 2) == 3.0
    assert plan.wall_time([1.0, 1.0, 1.0, 3.0], 2) == 4.0
    assert plan.wall_time([2.0, 2.0], 1) == 4.0
    assert plan.wall_time([], 4) == 0.0


def claim(name: str, *units: RunUnit) -> ClaimCost:
    return ClaimCost("fig-x", name, units)


def test_budget_takes_the_cheapest_whole_claims_with_shared_runs_counted_once():
    a, b, c, d = (unit(seed) for seed in range(4))
    cost = {a.run_id: 100.0, b.run_id: 100.0, c.run_id: 150.0, d.run_id: None}
    claims = [claim("big", a, c), claim("small", a), claim("pair", a, b), claim("unknown", d)]
    chosen, left = plan.choose_claims(claims, cost, set(), budget_s=200.0)
    # small (100), then pair costs only b (100 more; a is picked); big would need c: 150 > 0 left.
    assert [x.claim_id for x in chosen] == ["small", "pair"]
    reasons = dict((x.claim_id, why) for x, why in left)
    assert "0.04 more CPU-hours" in reasons["big"] and "no cost estimate" in reasons["unknown"]
    # A finished run costs nothing: with c finished, big costs what small does (a; ties go by claim id), then
    # small and pair ride on a and b.
    chosen, _ = plan.choose_claims(claims, cost, {c.run_id}, budget_s=200.0)
    assert [x.claim_id for x in chosen] == ["big", "small", "pair"]
    # A claim that does not fit whole is not started at all.
    chosen, left = plan.choose_claims([claim("big", a, c)], cost, set(), budget_s=200.0)
    assert chosen == [] and len(left) == 1


def test_jobs_are_lowered_where_the_runs_would_not_fit_in_memory():
    assert plan.fitting_jobs(4, 5000.0, 12000.0)[0] == 2
    jobs, why = plan.fitting_jobs(4, 5000.0, 12000.0)
    assert why is not None and "--jobs 4 lowered to 2" in why and "4.9 GB" in why and "11.7 GB" in why
    assert plan.fitting_jobs(2, 5000.0, 12000.0) == (2, None)
    assert plan.fitting_jobs(3, 5000.0, 1000.0)[0] == 1  # one run is always allowed
    assert plan.fitting_jobs(3, None, 1000.0) == (3, None)  # unknown memory: left as asked
    assert plan.available_memory_mb() > 0


def test_peak_memory_comes_from_measured_runs_of_the_scale_else_the_shipped_task_kind():
    seed0 = unit(0)
    shipped = {"state": {"mb": 374}}
    model = CostModel([measured(unit(1), 30.0, "store", peak=900.0)], shipped)
    assert model.peak_memory(seed0) == (900.0, "measured, store: 1 runs of this method, task and scale")
    model = CostModel(
        [
            measured(unit(1), 30.0, "records", peak=700.0),
            measured(unit(2), 30.0, "records", peak=800.0),
            measured(unit(3), 30.0, "shipped", peak=5000.0),
            measured(unit(4), 30.0, "store"),  # measured before runs measured their peak
            measured(replace(unit(5), scale="paper"), 30.0, "store", peak=9000.0),  # another scale: other buffers
        ],
        shipped,
    )
    assert model.peak_memory(seed0) == (800.0, "measured, records: 2 runs of this method, task and scale")
    assert CostModel([measured(unit(1), 30.0, "store")], shipped).peak_memory(seed0) == (374.0, "shipped, state tasks")
    assert CostModel([], {"state": {"mb": 374}}).peak_memory(seed0) == (374.0, "shipped, state tasks")
    assert CostModel([], {}).peak_memory(seed0) == (None, "unknown")


def test_the_shipped_table_has_measured_quick_and_smoke_runs_and_a_peak_per_task_kind():
    table = plan.shipped_table()
    scales = {row["scale"] for row in table["runs"]}
    assert {"quick", "smoke"} <= scales
    assert all(row["wall_time_s"] > 0 and row["host"] for row in table["runs"])
    assert set(table["peak_memory_mb"]) == {"image", "state", "tabular"}
    assert table["machine"]["cpus"] >= 1


def test_a_claim_needs_the_runs_of_its_operands_only():
    spec = SPECS["fig-3.11"]
    units_of = {spec.id: plan_runs(spec, "smoke", 2, record=False)}
    claim_a = next(c for c in spec.claims if c["id"] == "C-3.11a")  # alpha=0, with alpha=-1's rise as learned
    units = plan.claim_units(spec, claim_a, units_of, SPECS, "smoke")
    assert {u.variant for u in units} == {"alpha=0", "alpha=-1"}
    assert len(units) == 2 * len(spec.tasks) * 2
    assert {u.variant for u in units_of[spec.id]} > {"alpha=0", "alpha=-1"}


def finished_store(root: Path, units: list[RunUnit], seconds: float) -> None:
    store = Store(root)
    try:
        for one in units:
            store.ensure_unit(one)
            store.record(one.run_id, one.budget, {"eval/x": 1.0}, {}, progress=one.budget, wall_time_s=seconds)
            store.mark_finished(one.run_id)
    finally:
        store.close()


def test_within_budget_starts_only_the_runs_that_fit_in_order():
    a, b, c, d, done = (unit(seed) for seed in range(5))
    estimates = {
        a.run_id: plan.Estimate(100.0, "store", ""),
        b.run_id: plan.Estimate(300.0, "store", ""),
        c.run_id: plan.Estimate(None, "unknown", ""),
        d.run_id: plan.Estimate(50.0, "store", ""),
        done.run_id: plan.Estimate(10_000.0, "store", ""),
    }
    kept, left = plan.within_budget([done, a, b, c, d], estimates, {done.run_id}, budget_hours=200 / 3600)
    assert kept == [done, a, d]  # b would overrun, c's cost is unknown; d still fits after them
    assert len(left) == 2 and "no cost estimate" in left[1] and "needs 0.08 CPU-h" in left[0]


def test_run_with_a_budget_below_every_run_starts_nothing_then_a_fitting_one_runs_all(tmp_path, capsys):
    out = tmp_path / "store"
    arguments = ["run", "fig-2.1", "--scale", "smoke", "--seeds", "2", "--jobs", "1", "--no-recordings"]
    assert cli.main([*arguments, "--budget", "0.00001", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    # Measured smoke runs ship with the package, so both runs have an estimate, and 0.036 s fits neither.
    assert "estimate: fig-2.1 at scale smoke" in printed and "2 shipped (" in printed
    assert printed.count("not started (--budget 1e-05)") == 2
    assert plan.finished_run_ids(out) == set()
    # Said in a sentence, with what the cheapest run and claim would cost (C-2.1a needs both seeds), not an empty
    # "runs:" line.
    found = re.search(
        r"Nothing was started: --budget 1e-05 CPU-hours fits none of the 2 runs to run \(the cheapest of them needs "
        r"(\S+) CPU-hours; the cheapest whole claim, C-2\.1a \(fig-2\.1\), needs (\S+) CPU-hours\)\.",
        printed,
    )
    assert found is not None, printed
    assert 0 < float(found[1]) < float(found[2]) <= 2 * float(found[1]) * 1.01
    assert not any(line.startswith("runs:") for line in printed.splitlines())
    assert "replicate plan fig-2.1 --scale smoke --budget CPU_HOURS" in printed
    assert cli.main([*arguments, "--budget", "1", "--out", str(out)]) == 0
    assert "not started" not in capsys.readouterr().out
    assert len(plan.finished_run_ids(out)) == 2


def test_plan_reads_the_store_and_its_budget_command_runs_the_chosen_claims(tmp_path, capsys):
    out = str(tmp_path / "store")
    base = ["--scale", "smoke", "--jobs", "1", "--out", out]
    assert cli.main(["run", "fig-3.11", "--seeds", "1", "--no-recordings", *base]) == 0
    capsys.readouterr()
    assert cli.main(["plan", "fig-3.11", "--seeds", "2", *base, "--budget", "1"]) == 0
    printed = capsys.readouterr().out
    row = next(line.split() for line in printed.splitlines() if line.startswith("fig-3.11"))
    assert row[:4] == ["fig-3.11", "10", "5", "5"]  # runs, finished (seed 0), to run (seed 1)
    assert "5 store (same config)" in printed  # seed 1 from seed 0 of the same config, measured here
    command = next(line for line in printed.splitlines() if line.startswith("command: replicate run"))
    claims = [c["id"] for c in SPECS["fig-3.11"].claims]
    assert all(f"--claim {claim_id}" in command for claim_id in claims)
    assert cli.main([*command.removeprefix("command: replicate ").split(), "--no-recordings"]) == 0
    capsys.readouterr()
    needed = plan.units_for_claims(
        claims, [SPECS["fig-3.11"]], SPECS, "smoke", lambda spec: plan_runs(spec, "smoke", 2, record=False)
    )
    assert {u.run_id for u in needed} <= plan.finished_run_ids(out)


def test_plan_with_a_task_plans_only_its_runs_and_the_claims_they_settle(tmp_path, capsys):
    spec = SPECS["fig-2.4"]
    base = ["plan", "fig-2.4", "--scale", "smoke", "--jobs", "1", "--out", str(tmp_path / "none")]
    units = plan_runs(spec, "smoke", spec.default_seeds("smoke"), record=False)
    box2d = {u.run_id for u in units if u.task == "goalbench/Box2D-smoke-v1"}
    units_of = {spec.id: units}
    claims = {c["id"]: {u.run_id for u in plan.claim_units(spec, c, units_of, SPECS, "smoke")} for c in spec.claims}
    inside = sorted(claim_id for claim_id, runs in claims.items() if runs <= box2d)
    outside = sorted(set(claims) - set(inside))
    assert inside and outside and len(box2d) < len(units)
    assert cli.main([*base, "--task", "goalbench/Box2D-v1", "--budget", "1"]) == 0
    printed = capsys.readouterr().out
    row = next(line.split() for line in printed.splitlines() if line.startswith("fig-2.4"))
    assert row[:4] == ["fig-2.4", str(len(box2d)), "0", str(len(box2d))]
    groups = [line for line in printed.splitlines() if line.startswith("  ") and " on " in line and "budget" in line]
    assert groups and all(" on Box2D-smoke-v1 " in line for line in groups)
    for claim_id in outside:
        assert f"not started: {claim_id} (fig-2.4): it needs runs on tasks that --task leaves out" in printed
    command = next(line for line in printed.splitlines() if line.startswith("command: replicate run"))
    assert [c for c in inside if f"--claim {c} " in command] == inside and "--task goalbench/Box2D-v1" in command
    assert not any(f"--claim {c} " in command for c in outside)
    assert cli.main([*base, "--task", "goalbench/Nope-v1"]) == 2
    assert "--task goalbench/Nope-v1: not a task of the selected results" in capsys.readouterr().err


def test_run_and_plan_declare_their_shared_options_once():
    subparsers = next(a for a in cli.build_parser(SPECS)._actions if isinstance(a, argparse._SubParsersAction))
    run, plan_ = (
        {a.dest: (a.help, a.default, a.type, a.choices, a.metavar) for a in subparsers.choices[name]._actions}
        for name in ("run", "plan")
    )
    for dest in ("target", "seeds", "scale", "jobs", "task"):
        assert run[dest] == plan_[dest], dest
    assert run["out"][1:] == plan_["out"][1:] and run["budget"][1:] == plan_["budget"][1:]


def test_run_with_a_claim_runs_only_that_claims_runs(tmp_path, capsys):
    out = tmp_path / "store"
    assert (
        cli.main(
            [
                "run",
                "fig-3.11",
                "--scale",
                "smoke",
                "--seeds",
                "1",
                "--jobs",
                "1",
                "--no-recordings",
                "--claim",
                "C-3.11a",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    capsys.readouterr()
    store = Store(out, read_only=True)
    try:
        assert {run.variant for run in store.runs()} == {"alpha=0", "alpha=-1"}
    finally:
        store.close()
    assert cli.main(["run", "fig-3.11", "--scale", "smoke", "--claim", "C-9.9z", "--out", str(out)]) == 2
    assert "no claim 'C-9.9z'" in capsys.readouterr().err


def test_plan_check_compares_estimates_with_the_measured_runs(tmp_path, capsys):
    out = tmp_path / "store"
    twice = [replace(unit(seed), scale="paper") for seed in (0, 1)]  # no paper-scale run is measured anywhere else
    finished_store(out, twice, 40.0)
    model = plan.cost_model(out, records=tmp_path / "no-records")
    built = plan.make_plan({"fig-x": twice}, 1, model, plan.finished_run_ids(out))
    lines = plan.leave_out_check(built, plan.measured_costs(out))
    # Each run estimated from the other seed alone: 40 s each; leaving out the config leaves nothing known here.
    assert any(line.split()[:2] == ["total", "2"] and "ratio 1.00" in line for line in lines)
    assert any(line.strip().startswith("total") and "2 runs unknown" in line for line in lines)
    assert model.estimate(twice[0]).seconds == 40.0


def test_a_run_keeps_the_estimate_it_was_given_before_it_started_and_plan_check_compares_it(tmp_path, capsys):
    out = tmp_path / "store"
    arguments = ["fig-2.1", "--scale", "smoke", "--seeds", "1", "--out", str(out)]
    assert cli.main(["run", *arguments, "--jobs", "1", "--no-recordings"]) == 0
    store = Store(out, read_only=True)
    try:
        [run] = store.runs()
        record = store.export_run(run.run_id)
    finally:
        store.close()
    # fig-2.1's smoke runs are in the shipped table: the estimate printed before the start is kept, with its source
    assert run.estimated_s is not None and run.estimated_s > 0
    assert run.estimate_source is not None and run.estimate_source.startswith("shipped, same config")
    assert (record["estimated_s"], record["estimate_source"]) == (run.estimated_s, run.estimate_source)
    capsys.readouterr()
    assert cli.main(["plan", *arguments, "--check"]) == 0
    printed = capsys.readouterr().out
    section = printed.split(" estimated before the run started (replicate run's plan):")[1].split(" leaving out")[0]
    cost = record["timings"][-1][2]
    expected = f"ratio {run.estimated_s / cost:.2f}"
    assert re.search(r"total\s+1 runs: estimated \S+ CPU-h, measured \S+, " + re.escape(expected), section), section


def test_a_run_in_the_committed_records_is_shown_as_importable_and_a_store_run_as_finished(tmp_path):
    in_records, in_store, neither = unit(0), unit(1), unit(2)
    model = CostModel([measured(in_store, 40.0, "store"), measured(in_records, 50.0, "records")])
    built = plan.make_plan({"fig-x": [in_records, in_store, neither]}, 2, model, {in_store.run_id})
    assert built.in_records == {in_records.run_id}
    lines = plan.describe(built, "title")
    # 2 left, each 40 s (the store's run of the same config comes first), side by side at --jobs 2
    assert lines[2].split() == ["fig-x", "3", "1", "2", "0.02", "40s", "0"]
    assert any(line.startswith("1 of the runs to run are also in the committed reference records") for line in lines)
    imported = plan.make_plan({"fig-x": [in_records, neither]}, 2, model, {in_records.run_id})  # once imported
    assert imported.in_records == set()


PEAK_PROBE = """
import numpy as np
from goalbench.replication.runner import peak_memory_mb, reset_peak_memory
if not reset_peak_memory():
    raise SystemExit(3)
before = peak_memory_mb(True)
block = np.ones(64 * 1024 * 1024 // 8)  # 64 MB, touched
grown = peak_memory_mb(True)
del block
assert grown - before > 50, (before, grown)
assert reset_peak_memory()
assert peak_memory_mb(True) < grown - 50, grown  # the next run does not inherit this one's peak
"""


def test_peak_memory_is_reset_per_run():
    # In a fresh process: a long-lived one (a test worker) may serve the block from memory it freed earlier and
    # still holds, so its resident size would not grow.
    probe = subprocess.run([sys.executable, "-c", PEAK_PROBE], capture_output=True, text=True, timeout=300)
    if probe.returncode == 3:
        pytest.skip("this kernel cannot reset the peak resident memory (/proc/self/clear_refs)")
    assert probe.returncode == 0, probe.stderr


RUN_PEAK_PROBE = """
import sys
import numpy as np
from goalbench.replication.runner import execute_run, plan_runs, reset_peak_memory
from goalbench.replication.spec import load_specs
from goalbench.replication.store import Store
if not reset_peak_memory():
    raise SystemExit(3)
block = np.ones(1024 * 1024 * 1024 // 8)  # 1 GB, touched, then handed back: an earlier run of this worker
del block
unit = plan_runs(load_specs()["fig-2.1"], "smoke", 1, record=False)[0]
assert execute_run(unit, sys.argv[1]) == "finished"
store = Store(sys.argv[1], read_only=True)
print(store.run(unit.run_id).peak_rss_mb)
"""


def test_a_run_stores_its_own_peak_memory_not_its_workers_earlier_one(tmp_path):
    probe = subprocess.run(
        [sys.executable, "-c", RUN_PEAK_PROBE, str(tmp_path / "store")], capture_output=True, text=True, timeout=300
    )
    if probe.returncode == 3:
        pytest.skip("this kernel cannot reset the peak resident memory (/proc/self/clear_refs)")
    assert probe.returncode == 0, probe.stderr
    peak = float(probe.stdout.split()[-1])
    assert 50 < peak < 1000, peak  # Python, torch and a tabular run: far below the 1 GB before it


def test_a_measured_peak_lands_in_the_table_under_its_task_kind(tmp_path):
    peak = plan.measure_peak(SPECS["fig-2.1"], "odac", "goalbench/Box2DGrid-v1", "smoke", str(tmp_path / "store"))
    assert (peak["kind"], peak["task"], peak["scale"]) == ("tabular", "goalbench/Box2DGrid-smoke-v1", "smoke")
    assert 50 < peak["peak_mb"] < 100_000  # this process: Python, torch and the run
    image = {**peak, "kind": "image", "peak_mb": 900.0}
    by_kind = plan.peak_memory_by_kind([peak, image, {**image, "peak_mb": 1200.0}])
    assert by_kind["image"]["mb"] == 1200.0 and by_kind["tabular"]["mb"] == peak["peak_mb"]
    assert by_kind["image"]["measured"].count("TabularODAC on Box2DGrid-smoke-v1 (smoke)") == 2
    table = tmp_path / "unit_costs.json"
    plan.write_table([str(tmp_path / "store")], [peak], str(table))
    written = json.loads(table.read_text())
    assert [row["task"] for row in written["runs"]] == ["goalbench/Box2DGrid-smoke-v1"]
    assert written["peak_memory_mb"]["tabular"]["mb"] == peak["peak_mb"]


def test_run_lowers_jobs_to_this_machines_memory_but_not_for_a_cluster(tmp_path):
    units = plan_runs(SPECS["fig-2.1"], "smoke", 2, record=False)
    here = plan.run_estimate("fig-2.1", units, "smoke", 100_000, tmp_path / "store")
    assert here.plan.jobs < 100_000 and "--jobs 100000 lowered to" in "\n".join(here.lines)
    cluster = plan.run_estimate("fig-2.1", units, "smoke", 100_000, tmp_path / "store", on_this_machine=False)
    assert cluster.plan.jobs == 100_000 and not any("lowered" in line for line in cluster.lines)


def test_a_run_being_trained_shows_its_units_done_and_its_current_metric(tmp_path):
    root = tmp_path / "store"
    one = plan_runs(SPECS["fig-3.11"], "smoke", 1, record=False)[0]
    store = Store(root)
    try:
        store.ensure_unit(one)
        store.record(one.run_id, 1, {"eval/goal_entropy": 1.25}, {}, progress=1, wall_time_s=1.0)
        assert plan.runs_in_progress(root, [one], SPECS) == []  # nobody holds it
        with store.run_lock(one.run_id):
            [row] = plan.runs_in_progress(root, [one], SPECS)
            assert row.text == f"{one.variant} on FourRooms-smoke-v1, seed 0: 1/2 iterations, eval/goal_entropy 1.25"
            progress = Progress(disable=True)
            with plan.following(progress, [one], SPECS, root, every_s=0.01):
                deadline = time.monotonic() + 10
                while not progress.tasks and time.monotonic() < deadline:
                    time.sleep(0.01)
                [task] = progress.tasks
                assert (task.completed, task.total, task.description) == (1, 2, f"  {row.text}")
            assert progress.tasks == []
    finally:
        store.close()


def test_runs_imported_from_records_count_as_records_not_as_measured_here(tmp_path, capsys):
    from goalbench.replication.imports import import_records

    made, imported = tmp_path / "made", tmp_path / "imported"
    arguments = ["run", "fig-2.1", "--scale", "smoke", "--seeds", "1", "--jobs", "1", "--no-recordings"]
    assert cli.main([*arguments, "--out", str(made)]) == 0
    assert cli.main(["export", str(made), "--to", str(tmp_path / "records")]) == 0
    import_records(tmp_path / "records", imported)
    capsys.readouterr()
    assert [m.origin for m in plan.store_measurements(made)] == ["store"]
    [measurement] = plan.store_measurements(imported)
    assert measurement.origin == "records"
    assert plan.finished_run_ids(imported) == {measurement.run_id}  # finished all the same: nothing to run


def test_run_with_a_budget_and_no_claim_starts_the_whole_claims_plan_picks(tmp_path, capsys, monkeypatch):
    base = ["fig-2.4", "--scale", "smoke", "--task", "goalbench/Box2D-v1", "--jobs", "1", "--out", str(tmp_path / "o")]
    assert cli.main(["plan", *base, "--budget", "1"]) == 0
    command = next(line for line in capsys.readouterr().out.splitlines() if line.startswith("command: replicate run"))
    picked = re.findall(r"--claim (\S+)", command)
    started: list[list[str]] = []
    monkeypatch.setattr(cli, "run_local", lambda units, *_: started.append(sorted(u.run_id for u in units)))
    assert cli.main(["run", *base, "--budget", "1", "--no-reference-runs"]) == 0
    printed = capsys.readouterr().out
    assert f"--budget 1 CPU-hours settles these whole claims: {', '.join(picked)}" in printed
    left = {c["id"] for c in SPECS["fig-2.4"].claims} - set(picked)
    assert left and all(f"not started (--budget 1): {claim_id} (fig-2.4): " in printed for claim_id in left)
    assert cli.main(["run", *base, *[f"--claim={claim_id}" for claim_id in picked], "--no-reference-runs"]) == 0
    assert len(started) == 2 and started[0] == started[1]  # the same runs as running plan's command


def test_a_claims_run_is_registered_in_every_result_that_plans_it(tmp_path, monkeypatch):
    # C-B.4a reads Fig B.4's ODAC Box 2D runs, which Fig 2.4, Table 2.1 and Fig B.1 plan too: the report of each of
    # them must see the runs trained for the claim.
    monkeypatch.setattr(cli, "run_local", lambda *_: None)
    out = tmp_path / "o"
    base = ["run", "chapter2", "--scale", "smoke", "--task", "goalbench/Box2D-v1", "--out", str(out)]
    assert cli.main([*base, "--claim", "C-B.4a", "--no-reference-runs"]) == 0
    store = Store(out, read_only=True)
    try:
        runs = {spec_id: {run.run_id for run in store.runs(spec_id)} for spec_id in store.spec_ids()}
    finally:
        store.close()
    assert runs["fig-b.4"] and all(runs["fig-b.4"] <= runs[spec_id] for spec_id in ("fig-2.4", "table-2.1", "fig-b.1"))
    estimates = {run_id: plan.Estimate(60.0, "store", "") for run_id in runs["fig-b.4"]}
    units = [u for spec_id in ("fig-2.4", "fig-b.4") for u in plan_runs(SPECS[spec_id], "smoke", 2, record=False)]
    shared = [u for u in units if u.run_id in estimates]
    kept, left = plan.within_budget(shared, estimates, set(), budget_hours=60 * len(estimates) / 3600)
    assert len(kept) == len(shared) == 2 * len(estimates) and not left  # a shared run costs once
