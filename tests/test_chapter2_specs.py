"""The chapter-2 specs: which runs the results share, the thesis's claim ids, the settings of Tables B.2/B.3."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
from goalbench.replication import cli
from goalbench.replication.runner import plan_runs
from goalbench.replication.spec import SpecError, _parse, load_specs

SPECS = load_specs()
README = Path(__file__).resolve().parents[1] / "README.md"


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


def claims_in_readme() -> dict[str, set[str]]:
    """Result id -> the claim ids README.md's results table promises for it ("claims C-2.4a/b/c", "C-B.4a–d")."""
    promised: dict[str, set[str]] = {}
    for row in README.read_text().splitlines():
        if not row.startswith("| `"):
            continue
        results = re.findall(r"`([a-z]+-[0-9a-z.]+)`", row.split("|")[1])
        claims = set()
        for base, letters in re.findall(r"(C-[A-Z]*[0-9]*\.[0-9]+)((?:[a-z](?:[/–-][a-z])*)?)", row):
            if "–" in letters or "-" in letters:
                first, last = re.split("[–-]", letters)
                letters = "".join(chr(code) for code in range(ord(first), ord(last) + 1))
            claims |= {base + letter for letter in letters.replace("/", "")} if letters else {base}
        for result in results:
            promised.setdefault(result, set()).update(claims)
    return promised


def test_every_chapter2_claim_readme_promises_is_a_spec_claim_with_checks():
    promised = claims_in_readme()
    chapter2 = {spec_id: spec for spec_id, spec in SPECS.items() if spec.chapter == "chapter2"}
    assert set(promised) >= set(chapter2)
    readme_ids = set().union(*(promised[spec_id] for spec_id in chapter2))
    ours = {claim["id"] for spec in chapter2.values() for claim in spec.claims if claim["checks"]}
    assert len(readme_ids) == 18 and readme_ids == ours, sorted(readme_ids ^ ours)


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
