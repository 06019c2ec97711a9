"""Outside methods as a user brings them: checked before training, configured from TOML, and shown in every table,
figure and comparison of the report beside the thesis's methods."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest
from goalbench.benchmark.interfaces import Method
from goalbench.benchmark.protocol import metric_direction
from goalbench.benchmark.registry import MethodNotFound, load_method, parse_outside_method
from goalbench.replication import cli
from goalbench.replication.claims import ResultTable
from goalbench.replication.outside import outside_comparisons
from goalbench.replication.preflight import needed_capabilities, plan_mismatches
from goalbench.replication.spec import SCALES, load_specs
from goalbench.replication.store import Store
from helpers import ensure_run

SPECS = load_specs()
HERE = Path(__file__).resolve().parent
GREEDY, RANDOM = "outside_methods:GreedyToGoal", "outside_methods:RandomActions"
BOX2D = "goalbench/Box2D-v1"


@pytest.fixture(autouse=True)
def outside_module(monkeypatch):
    monkeypatch.syspath_prepend(str(HERE))  # as PYTHONPATH=tests would


def replicate(*args: str) -> int:
    return cli.main(list(args))


def replicate_box2d_smoke(out: Path, seeds: int, *methods: str) -> int:
    """``replicate run fig-2.4`` on Box 2D at smoke scale with the outside ``methods`` beside the spec's (one job, no
    recordings)."""
    run = ["fig-2.4", "--scale", "smoke", "--seeds", str(seeds), "--task", BOX2D, "--jobs", "1", "--no-recordings"]
    return replicate(*run, *[argument for method in methods for argument in ("--method", method)], "--out", str(out))


@pytest.fixture(scope="module")
def box2d_trial(tmp_path_factory):
    """Fig 2.4 restricted to Box 2D at smoke scale, 3 seeds, with two scripted outside methods."""
    import sys

    sys.path.insert(0, str(HERE))
    out = tmp_path_factory.mktemp("trial") / "o"
    try:
        assert replicate_box2d_smoke(out, 3, GREEDY, RANDOM) == 0
    finally:
        sys.path.remove(str(HERE))
    return out


def test_outside_methods_are_in_every_table_and_figure_of_the_report(box2d_trial):
    page = (box2d_trial / "report" / "fig-2.4-smoke.md").read_text()
    for method in (GREEDY, RANDOM):
        label = f"{method} (outside)"
        assert re.search(rf"\| {re.escape(label)} \| Box2D-smoke-v1 \| 3 \| 3 \|", page), "seeds table"
        assert re.search(
            rf"\| Box2D-v1 \| {re.escape(label)} \| eval/normalised_final_distance ×100 \| — \(outside method\) "
            r"\| 3 \|",
            page,
        ), "final-values table"
        assert re.search(rf"\| {re.escape(method)} \| Box2D-v1 \| .*: not evaluated \(smoke scale\)", page), (
            "comparison"
        )
    figures = sorted((box2d_trial / "report").glob("fig-2.4-smoke-figure-*.svg"))
    assert figures, "the Box 2D panel of Fig 2.4 was not drawn"
    for figure in figures:
        assert f"{GREEDY} (outside)" in figure.read_text() and f"{RANDOM} (outside)" in figure.read_text()


def test_a_result_page_opens_with_its_claims_and_says_verdicts_in_words(box2d_trial):
    page = (box2d_trial / "report" / "fig-2.4-smoke.html").read_text()
    summary = page.index("<h2>Claims</h2>")
    assert page.index("<th>the thesis says</th>") > summary and page.index("<details>") > summary
    # Words in a coloured box: no page depends on an emoji font.
    assert "<span class='verdict not-evaluated'>not evaluated (smoke scale)</span>" in page
    assert "24 more checks wait for finished runs on AntFullState-v1" in page  # not one line per waiting check
    # Fig 2.4's Box 2D panel carries the thesis's final value of ODAC (Table 2.1's 1.7 ×100), as a diamond.
    curve = (box2d_trial / "report" / "fig-2.4-smoke-figure-1.svg").read_text()
    assert "the thesis's final value" in curve and "thesis: 0.017" in curve
    index = (box2d_trial / "report" / "index.html").read_text()
    assert "<table>" in index and ">C-2.4a</td>" in index and "<a href='fig-2.4-smoke.html'>fig-2.4</a>" in index


def test_the_greedy_method_is_compared_with_numbers_on_the_same_evaluator(box2d_trial):
    store = Store(box2d_trial, create=False)
    try:
        table = ResultTable(store, SPECS["fig-2.4"], "smoke")
        comparisons = [
            c
            for c in outside_comparisons(table)
            if c.outside == GREEDY and c.metric == "eval/normalised_final_distance"
        ]
        greedy = table.values(GREEDY, "eval/normalised_final_distance", "final", BOX2D)
        protocols = {run.protocol_hash for runs in table.runs.values() for run in runs}
    finally:
        store.close()
    assert len(protocols) == 1, "outside and spec runs were scored by different evaluators"
    # Straight at the goal, the ball stops at the box's face: about three quarters of the start distance.
    assert np.allclose(greedy, 0.744, atol=0.01)
    assert len(comparisons) == len(SPECS["fig-2.4"].variants)
    for comparison in comparisons:
        assert comparison.n == (3, 3) and comparison.effect is not None and comparison.improvement is not None
        assert comparison.verdict == "not evaluated (smoke scale)"


def test_a_method_without_an_agent_is_refused_before_anything_trains(tmp_path, capsys):
    out = tmp_path / "o"
    assert (
        replicate(
            "fig-2.4", "--scale", "smoke", "--task", BOX2D, "--method", "outside_methods:NoAgent", "--out", str(out)
        )
        == 2
    )
    err = capsys.readouterr().err
    assert "nothing was run" in err and "outside_methods:NoAgent has no agent()" in err
    assert "goalbench/Box2D-smoke-v1's evaluator asks for it" in err
    assert not out.exists(), "the store was created although nothing could run"


def test_a_method_counting_the_wrong_budget_unit_is_refused(tmp_path, capsys):
    assert (
        replicate(
            "fig-2.4",
            "--scale",
            "smoke",
            "--task",
            BOX2D,
            "--method",
            "outside_methods:CountsIterations",
            "--out",
            str(tmp_path / "o"),
        )
        == 2
    )
    assert "counts its budget in iterations, but fig-2.4's budgets are env_steps" in capsys.readouterr().err


def test_a_result_reading_an_optional_probe_needs_that_capability():
    assert needed_capabilities(SPECS["fig-b.4"], BOX2D) == {
        "agent": f"{BOX2D}'s evaluator asks for it",
        "reward_function": "fig-b.4 reads reward_far_corner, reward_map, reward_slope_far, reward_slope_near_goal "
        "from its probe",
    }
    assert set(needed_capabilities(SPECS["fig-2.4"], BOX2D)) == {"agent"}
    problems = plan_mismatches([SPECS["fig-b.4"]], "quick", (parse_outside_method(GREEDY),))
    assert problems == [
        f"fig-b.4: {GREEDY} has no reward_function() (fig-b.4 reads reward_far_corner, reward_map, "
        "reward_slope_far, reward_slope_near_goal from its probe); implement "
        "GreedyToGoal.reward_function() or leave fig-b.4 out"
    ]


@pytest.mark.parametrize("scale", SCALES)
def test_every_spec_variant_fits_its_result(scale):
    """The declarations the checks read (capabilities, budget units, task kinds) agree with what the suite runs."""
    assert plan_mismatches(list(SPECS.values()), scale) == []


def test_a_method_of_the_wrong_task_kind_is_refused():
    problems = plan_mismatches([SPECS["fig-3.11"]], "smoke", (parse_outside_method("rig"),))
    assert (
        "fig-3.11: goalbench.baselines.rig:RIG trains on image tasks, but goalbench/FourRooms-smoke-v1 is a "
        "tabular task" in problems
    )


def test_provides_tells_an_implemented_capability_from_the_inherited_refusal():
    greedy, no_agent = load_method(GREEDY), load_method("outside_methods:NoAgent")
    assert greedy.provides("agent") and not no_agent.provides("agent")
    assert not greedy.provides("density_model") and load_method("skew-fit-vae-study").provides("density_model")
    with pytest.raises(ValueError, match="unknown capability 'policy'"):
        Method.provides("policy")


def test_method_config_comes_from_a_toml_file_and_is_validated(tmp_path, capsys):
    good = tmp_path / "noisy.toml"
    good.write_text("gain = 0.5\naction_noise = 0.1\n")
    outside = parse_outside_method(f"{GREEDY}@{good}")
    assert outside.config == {"gain": 0.5, "action_noise": 0.1} and outside.key == f"{GREEDY}@noisy.toml"
    out = tmp_path / "o"
    assert replicate_box2d_smoke(out, 1, f"{GREEDY}@{good}") == 0
    store = Store(out, create=False)
    try:
        configs = [run.config for run in store.runs("fig-2.4") if run.variant == outside.key]
    finally:
        store.close()
    assert configs == [{"gain": 0.5, "action_noise": 0.1}]
    bad = tmp_path / "bad.toml"
    bad.write_text("gian = 0.5\n")
    assert replicate("fig-2.4", "--scale", "smoke", "--method", f"{GREEDY}@{bad}", "--out", str(tmp_path / "p")) == 2
    assert (
        "unknown config key(s) ['gian'] for ScriptedConfig; valid keys: ['action_noise', 'gain']"
        in capsys.readouterr().err
    )
    bad.write_text("gain = = 1\n")
    with pytest.raises(MethodNotFound, match="bad.toml is not valid TOML"):
        parse_outside_method(f"{GREEDY}@{bad}")
    with pytest.raises(MethodNotFound, match="cannot read the config file .*missing.toml"):
        parse_outside_method(f"{GREEDY}@{tmp_path / 'missing.toml'}")


def test_a_missing_module_says_to_set_pythonpath(capsys, tmp_path):
    assert replicate("fig-3.11", "--scale", "smoke", "--method", "my_own_methods:Thing", "--out", str(tmp_path)) == 2
    assert "PYTHONPATH" in capsys.readouterr().err
    # A module that is found but fails on its own import is not a PYTHONPATH problem: no such hint.
    (tmp_path / "broken_methods.py").write_text("import no_such_dependency\n")
    import sys

    sys.path.insert(0, str(tmp_path))
    try:
        with pytest.raises(MethodNotFound) as error:
            parse_outside_method("broken_methods:Thing")
    finally:
        sys.path.remove(str(tmp_path))
    assert "No module named 'no_such_dependency'" in str(error.value) and "PYTHONPATH" not in str(error.value)


def test_a_crashing_run_is_a_lost_seed_and_the_command_goes_on(tmp_path, capsys):
    out = tmp_path / "o"
    assert replicate_box2d_smoke(out, 2, "outside_methods:Explodes") == 0
    captured = capsys.readouterr()
    assert "simulated crash in the user's training loop" in captured.err
    assert "runs: 1 failed, 11 finished" in captured.out
    index = (out / "report" / "index.md").read_text()
    assert "| fig-2.4 | smoke | outside_methods:Explodes | Box2D-smoke-v1 | seed 1 failed |" in index


def _synthetic_store(root: Path, outside_level: float) -> Store:
    """Fig 2.4's Box 2D runs at quick scale: every spec variant ends near 0.5, the outside method near
    ``outside_level`` (4 seeds each, fixed noise)."""
    spec, rng = SPECS["fig-2.4"], np.random.default_rng(7)
    store = Store(root)
    budget = spec.scales["quick"].budget_for(BOX2D).budget
    for key, level in [(v.key, 0.5) for v in spec.variants] + [("mine:Method", outside_level)]:
        for seed in range(4):
            run_id = f"{key}-{seed}".replace(":", "-")
            ensure_run(store, run_id, spec_id=spec.id, variant=key, method=key, task=BOX2D, seed=seed, budget=budget)
            for step, value in ((0, 1.0), (budget, level + 0.03 * rng.standard_normal())):
                store.record(
                    run_id, step, {"eval/normalised_final_distance": value}, {}, progress=step, wall_time_s=0.0
                )
            store.mark_finished(run_id)
    return store


@pytest.mark.parametrize("level, verdict", [(0.2, "better"), (0.8, "worse"), (0.5, "no difference shown")])
def test_comparisons_say_better_only_when_the_outside_method_is(tmp_path, level, verdict):
    store = _synthetic_store(tmp_path / "s", level)
    try:
        comparisons = outside_comparisons(ResultTable(store, SPECS["fig-2.4"], "quick"))
    finally:
        store.close()
    headline = [c for c in comparisons if c.metric == "eval/normalised_final_distance"]
    assert len(headline) == len(SPECS["fig-2.4"].variants)
    assert {c.verdict for c in headline} == {verdict}
    for c in headline:  # positive effect means better for the outside method (here: a lower distance)
        assert (
            np.sign(c.effect.point)
            == {"better": 1, "worse": -1, "no difference shown": np.sign(c.effect.point)}[verdict]
        )


def test_metric_directions():
    assert metric_direction("eval/normalised_final_distance") == "lower"
    assert metric_direction("eval/variable_objects/final_distance") == "lower"
    assert metric_direction("eval/nll_angle_bin_2") == metric_direction("train/gradient_variance") == "lower"
    assert metric_direction("eval/success_final") == metric_direction("train/goal_coverage_entropy") == "higher"
    assert metric_direction("train/cumulative_pickups") == metric_direction("eval/valid_cell_coverage") == "higher"
    assert metric_direction("eval/reward_far_corner") is None and metric_direction("eval/flipped_any") is None
