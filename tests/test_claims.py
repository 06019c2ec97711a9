"""Claim checks on a synthetic store: per-task operands, tolerances, pairing, missing values, other specs."""

from __future__ import annotations

import numpy as np
import pytest

from goalbench.replication.claims import ResultTable, evaluate_check
from goalbench.replication.spec import SpecError, _parse
from goalbench.replication.store import Store

TASKS = ["goalbench/A-v1", "goalbench/B-v1"]
METRIC = "eval/d"


def spec_data(claims=(), spec_id="fig-x"):
    scale = {"budget": 2, "eval_every": 1}
    return {"id": spec_id, "title": "t", "chapter": "c", "source": "s", "tasks": TASKS, "seeds": 4,
            "budget_unit": "env_steps", "scales": {"smoke": scale, "quick": scale, "paper": scale},
            "variants": [{"key": "ours", "method": "m"}, {"key": "theirs", "method": "m"}], "claims": list(claims)}


def store_with(tmp_path, values):
    """values[(variant, task)] = list over seeds of the metric at the final step 2 (None: not recorded)."""
    store = Store(tmp_path / "out")
    for (variant, task), per_seed in values.items():
        for seed, value in enumerate(per_seed):
            run_id = f"{variant}-{task}-{seed}"
            store.ensure_run(run_id=run_id, spec_id="fig-x", variant=variant, method="m", task=task, seed=seed,
                             scale="quick", config={}, budget=2)
            store.record(run_id, 0, {METRIC: 1.0, "eval/other": 0.5}, {}, progress=0, wall_time_s=0)
            if value is not None:
                store.record(run_id, 2, {METRIC: value}, {}, progress=2, wall_time_s=1)
            store.mark_finished(run_id)
    return store


def check(table, **fields):
    return evaluate_check(table, {"kind": "comparison", "better": "lower", **fields}, np.random.default_rng(0))


def operand(variant, task=None, at="final", metric=METRIC):
    return {"variant": variant, "metric": metric, "at": at, **({"task": task} if task else {})}


def test_per_task_operands_decide_on_that_task_alone(tmp_path):
    store = store_with(tmp_path, {("ours", TASKS[0]): [0.1, 0.12, 0.11, 0.1], ("theirs", TASKS[0]): [0.5, 0.52, 0.5, 0.51],
                                  ("ours", TASKS[1]): [0.9, 0.92, 0.9, 0.91], ("theirs", TASKS[1]): [0.3, 0.31, 0.3, 0.3]})
    table = ResultTable(store, _parse(spec_data(), "x.toml"), "quick")
    assert check(table, a=operand("ours", TASKS[0]), b=operand("theirs", TASKS[0])).verdict == "reproduced"
    assert check(table, a=operand("ours", TASKS[1]), b=operand("theirs", TASKS[1])).verdict == "not reproduced"
    assert table.values("ours", METRIC, "final").shape == (4, 2)
    assert table.values("ours", METRIC, "final", TASKS[1]).shape == (4, 1)


def test_a_tolerance_accepts_a_tie_and_rejects_a_clear_loss(tmp_path):
    store = store_with(tmp_path, {("ours", TASKS[0]): [0.32, 0.30, 0.31, 0.33], ("theirs", TASKS[0]): [0.30, 0.31, 0.30, 0.32],
                                  ("ours", TASKS[1]): [0.6, 0.62, 0.61, 0.6], ("theirs", TASKS[1]): [0.3, 0.31, 0.3, 0.3]})
    table = ResultTable(store, _parse(spec_data(), "x.toml"), "quick")
    tie = check(table, a=operand("ours", TASKS[0]), b=operand("theirs", TASKS[0]), margin=-0.05)
    assert tie.verdict == "reproduced" and "+ 0.05 (tolerance)" in tie.description
    # Without the tolerance the same tie is undecided; a loss of 0.3 is beyond it.
    assert check(table, a=operand("ours", TASKS[0]), b=operand("theirs", TASKS[0])).verdict != "reproduced"
    assert check(table, a=operand("ours", TASKS[1]), b=operand("theirs", TASKS[1]), margin=-0.05).verdict == "not reproduced"


def test_missing_or_nan_values_leave_their_seed_out_and_pairing_follows_seeds(tmp_path):
    store = store_with(tmp_path, {("ours", TASKS[0]): [0.1, None, 0.2, float("nan")]})
    table = ResultTable(store, _parse(spec_data(), "x.toml"), "quick")
    seeds, values = table.seed_values("ours", METRIC, "final", TASKS[0])
    assert seeds == [0, 2] and values.ravel().tolist() == [0.1, 0.2]
    # Paired within a variant: final vs start on the seeds that have both (0 and 2), so the effect is exact.
    result = check(table, a=operand("ours", TASKS[0]), b=operand("ours", TASKS[0], at="start"))
    assert result.verdict == "reproduced" and result.effect.point == pytest.approx(1.0 - 0.15)


def test_an_operand_may_read_another_specs_runs(tmp_path, monkeypatch):
    store = store_with(tmp_path, {("ours", TASKS[0]): [0.1, 0.1, 0.12, 0.11]})
    other = _parse({**spec_data(spec_id="fig-y"), "variants": [{"key": "v", "method": "m"}]}, "y.toml")
    monkeypatch.setattr("goalbench.replication.claims.load_specs", lambda: {"fig-y": other})
    for seed in range(4):
        run_id = f"y-{seed}"
        store.ensure_run(run_id=run_id, spec_id="fig-y", variant="v", method="m", task=TASKS[0], seed=seed,
                         scale="quick", config={}, budget=2)
        store.record(run_id, 2, {METRIC: 0.6 + 0.01 * seed}, {}, progress=2, wall_time_s=1)
        store.mark_finished(run_id)
    table = ResultTable(store, _parse(spec_data(), "x.toml"), "quick")
    result = check(table, a=operand("ours", TASKS[0]), b={**operand("v", TASKS[0]), "spec": "fig-y"})
    assert result.verdict == "reproduced" and "of fig-y" in result.description
    with pytest.raises(ValueError, match="names spec 'fig-z'"):
        check(table, a=operand("ours"), b={**operand("v"), "spec": "fig-z"})


def test_claims_naming_unknown_variants_or_tasks_are_refused_when_the_spec_loads():
    bad_variant = {"id": "C-1", "text": "t", "checks": [{"kind": "threshold", "variant": "nobody", "metric": METRIC,
                                                         "op": ">=", "value": 0}]}
    with pytest.raises(SpecError, match="claim C-1 names variant 'nobody'"):
        _parse(spec_data([bad_variant]), "x.toml")
    bad_task = {"id": "C-2", "text": "t", "checks": [{"kind": "comparison", "a": operand("ours", "goalbench/Z-v1"),
                                                      "b": operand("theirs")}]}
    with pytest.raises(SpecError, match="claim C-2 names task 'goalbench/Z-v1'"):
        _parse(spec_data([bad_task]), "x.toml")


def test_a_claim_over_all_tasks_waits_for_every_task(tmp_path):
    store = store_with(tmp_path, {("ours", TASKS[0]): [0.1, 0.12, 0.11, 0.1], ("theirs", TASKS[0]): [0.5, 0.52, 0.5, 0.51]})
    table = ResultTable(store, _parse(spec_data(), "x.toml"), "quick")
    pooled = check(table, a=operand("ours"), b=operand("theirs"))
    assert pooled.verdict == "inconclusive" and pooled.note == "no finished runs yet on B-v1"
    assert check(table, a=operand("ours", TASKS[0]), b=operand("theirs", TASKS[0])).verdict == "reproduced"
