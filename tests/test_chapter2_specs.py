"""The chapter-2 specs: which runs the results share, the thesis's claim ids, the settings of Tables B.2/B.3."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
from goalbench.replication import cli
from goalbench.replication.runner import plan_runs
from goalbench.replication.spec import SpecError, _parse, load_specs

SPECS = load_specs()
EXPERIMENTS = Path(__file__).resolve().parents[2] / "shared" / "reference" / "experiments.md"


def run_ids(result: str, scale: str = "quick", variants: tuple[str, ...] | None = None) -> set[str]:
    spec = SPECS[result]
    return {
        unit.run_id
        for unit in plan_runs(spec, scale, spec.default_seeds(scale))
        if variants is None or unit.variant in variants
    }


@pytest.mark.parametrize("scale", ["smoke", "quick", "paper"])
def test_figures_and_tables_drawn_from_the_same_experiment_share_its_runs(scale):
    figure_odac = run_ids("fig-2.4", scale, ("odac",))
    assert run_ids("table-2.1", scale, ("odac",)) == figure_odac
    assert run_ids("fig-b.1", scale) == run_ids("table-2.1", scale)
    assert run_ids("fig-b.3", scale) | run_ids("fig-b.4", scale) <= figure_odac
    assert len(run_ids("fig-b.3", scale)) == len(run_ids("fig-b.4", scale)) == (2 if scale == "smoke" else 4)
    # Table B.1's ODAC runs at 4 updates per step are its own.
    assert not run_ids("table-b.1", scale) & figure_odac


def test_table_b2_and_b3_settings_reach_every_run():
    for unit in plan_runs(SPECS["fig-2.4"], "quick", 1) + plan_runs(SPECS["table-b.1"], "quick", 1):
        sizes = unit.config["sac"]["hidden_sizes"]
        small = unit.task in ("goalbench/Box2D-v1", "goalbench/FetchPushFixedGoal-v1")
        assert list(sizes) == ([64, 64] if small else [400, 300]), (unit.variant, unit.task)
        assert unit.config["sac"]["batch_size"] == 256 and unit.config["sac"]["tau"] == 0.001
        assert unit.config["buffer_capacity"] == 1_000_000
        if unit.variant != "uvd" and not (
            unit.variant == "sac-oracle" and "Sawyer" in unit.task and "Push" not in unit.task
        ):
            assert unit.config["relabel"]["future"] == pytest.approx(0.8)
    updates = {unit.variant: unit.config["updates_per_step"] for unit in plan_runs(SPECS["table-b.1"], "quick", 1)}
    assert updates == {"odac": 4.0, "dyna": 4.0}


def test_every_chapter2_claim_of_experiments_md_has_a_check():
    if not EXPERIMENTS.exists():
        pytest.skip("the shared reference folder is not next to this checkout")
    text = EXPERIMENTS.read_text()
    chapter2 = text[text.index("### 1.1") : text.index("### 1.2")]
    thesis_ids = set(re.findall(r"`(C-(?:2|T2|B|TB)\.[0-9A-Za-z]+)`", chapter2))
    ours = {claim["id"] for spec in SPECS.values() if spec.chapter == "chapter2" for claim in spec.claims}
    uncovered = sorted(i for i in thesis_ids if not any(ours_id == i or ours_id.startswith(i) for ours_id in ours))
    assert thesis_ids and not uncovered


def test_task_filter_runs_only_those_tasks_and_refuses_unknown_ones(tmp_path, capsys):
    assert cli.main(["fig-2.4", "--task", "goalbench/Nope-v1", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "--task goalbench/Nope-v1: not a task of the selected results" in err and "goalbench/Box2D-v1" in err
    assert not (tmp_path / "o").exists()
    units = cli._only_tasks(
        plan_runs(SPECS["fig-2.4"], "smoke", 2), ["goalbench/Box2D-v1"], [SPECS["fig-2.4"]], "smoke"
    )
    assert {unit.task for unit in units} == {"goalbench/Box2D-smoke-v1"} and len(units) == 10


def test_runs_from_refuses_redefinitions_and_unknown_variants():
    base = {"id": "fig-y", "title": "t", "chapter": "c", "source": "s", "runs_from": {"spec": "fig-2.4"}}
    with pytest.raises(SpecError, match=r"must not also define \['seeds'\]"):
        _parse({**base, "seeds": 3}, "y.toml")
    with pytest.raises(SpecError, match=r"variants \['nobody'\] are not in 'fig-2.4'"):
        _parse({**base, "runs_from": {"spec": "fig-2.4", "variants": ["nobody"]}}, "y.toml")
    with pytest.raises(SpecError, match="cannot share that spec's variants"):
        _parse({**base, "runs_from": {"spec": "fig-2.4", "variants": ["odac"]}, "scales": {"quick": {}}}, "y.toml")
