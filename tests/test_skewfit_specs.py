"""The Skew-Fit sensitivity specs (Figs C.5, C.6): run counts, Table C.4's per-task settings, each variant's learner
or α, the tuned-α runs shared with Fig C.5's SAC curve, and Fig C.6's pickup panel in the chapter-3 smoke run."""

from __future__ import annotations

import re

import pytest
from goalbench.replication.runner import plan_runs
from goalbench.replication.spec import load_specs
from goalbench.replication.store import Store

SPECS = load_specs()
DOOR, PUSHER, PICKUP = (
    "goalbench/VisualDoorResetFree-v1",
    "goalbench/VisualPusherSkewFit-v1",
    "goalbench/VisualPickup-v1",
)
ALPHAS = {"alpha-1": -1.0, "alpha-0.75": -0.75, "alpha-0.5": -0.5, "alpha-0.25": -0.25, "alpha0": 0.0}
TABLE_C4 = {
    DOOR: {"alpha": -0.5, "goal_source": "skewed", "latent_dim": 16},
    PUSHER: {"alpha": -1.0, "goal_source": "prior", "latent_dim": 4},
    PICKUP: {"alpha": -1.0, "goal_source": "skewed", "latent_dim": 16},
}


def units(result: str, scale: str):
    spec = SPECS[result]
    return plan_runs(spec, scale, spec.default_seeds(scale))


def full_task(task: str) -> str:
    return task.replace("-smoke-", "-")


@pytest.mark.parametrize("scale,seeds", [("smoke", 2), ("quick", 3), ("paper", 6)])
def test_the_specs_plan_every_variant_on_every_task_and_share_the_tuned_alpha_runs(scale, seeds):
    assert "fig-c.5" in SPECS and "fig-c.6" in SPECS
    assert SPECS["fig-c.5"].tasks == SPECS["fig-c.6"].tasks == (DOOR, PUSHER, PICKUP)
    c5, c6 = units("fig-c.5", scale), units("fig-c.6", scale)
    assert len(c5) == 2 * 3 * seeds and len(c6) == 5 * 3 * seeds
    assert {unit.method for unit in c5 + c6} == {"goalbench.baselines.skewfit:SkewFit"}
    assert len({unit.run_id for unit in c5}) == len(c5) and len({unit.run_id for unit in c6}) == len(c6)
    # Fig C.5's SAC runs are Fig C.6's runs at each task's Table C.4 α: trained once.
    sac = {unit.run_id for unit in c5 if unit.variant == "sac"}
    tuned = {unit.run_id for unit in c6 if unit.config["alpha"] == TABLE_C4[full_task(unit.task)]["alpha"]}
    assert sac == tuned and len(sac) == 3 * seeds
    assert len({unit.run_id for unit in c5 + c6}) == (2 + 5 - 1) * 3 * seeds


@pytest.mark.parametrize("scale", ["smoke", "quick", "paper"])
def test_variants_get_their_learner_or_alpha_over_table_c4s_per_task_settings(scale):
    for unit in units("fig-c.5", scale):
        settings = TABLE_C4[full_task(unit.task)]
        assert unit.config["learner"] == unit.variant
        assert {key: unit.config[key] for key in settings} == settings
        assert unit.config["pretrain_images"] == 0 and unit.config["num_latents"] == (4 if scale == "smoke" else 10)
    for unit in units("fig-c.6", scale):
        settings = TABLE_C4[full_task(unit.task)]
        assert unit.config["learner"] == "sac" and unit.config["alpha"] == ALPHAS[unit.variant]
        assert unit.config["goal_source"] == settings["goal_source"]
        assert unit.config["latent_dim"] == settings["latent_dim"]
    betas = {full_task(unit.task): unit.config["beta"] for unit in units("fig-c.6", scale)}
    assert betas[DOOR] == betas[PUSHER] and betas[PICKUP] == pytest.approx(1.5 * betas[DOOR])  # Table C.4's 20:20:30


def test_budgets_at_each_scale():
    budgets = lambda scale: {full_task(unit.task): unit.budget for unit in units("fig-c.6", scale)}
    assert budgets("smoke") == {DOOR: 40, PUSHER: 40, PICKUP: 45}
    assert budgets("quick") == {DOOR: 30_000, PUSHER: 30_000, PICKUP: 30_000}
    assert budgets("paper") == {DOOR: 85_000, PUSHER: 500_000, PICKUP: 375_000}  # the authors' scripts
    smoke = next(unit for unit in units("fig-c.5", "smoke") if unit.task == "goalbench/VisualPickup-smoke-v1")
    assert smoke.config["warmup_steps"] == 20 and smoke.config["start_skew_steps"] == 20
    assert smoke.config["sac"]["batch_size"] == 16 and smoke.config["vae_initial_train_batches"] == 2


def test_claims_use_each_tasks_plotted_metric():
    metric = {DOOR: "eval/angle_distance", PUSHER: "eval/puck_distance", PICKUP: "eval/object_distance"}
    for result, ids in (("fig-c.5", ["C-C.5"]), ("fig-c.6", ["C-C.6a", "C-C.6b", "C-C.6c"])):
        spec = SPECS[result]
        assert [claim["id"] for claim in spec.claims] == ids
        for claim in spec.claims:
            for check in claim["checks"]:
                assert check["kind"] == "comparison"
                for side in ("a", "b"):
                    assert check[side]["metric"] == metric[check[side]["task"]]
        assert {(figure["task"], figure["metric"]) for figure in spec.figures} == set(metric.items())
    assert len(SPECS["fig-c.6"].claims[0]["checks"]) == 12  # every α < 0 against α = 0 on every task


@pytest.mark.slow
def test_fig_c6_smoke_runs_of_the_pickup_panel_evaluate_no_claim(smoke_results):
    """Fig C.6's pickup panel as the session's chapter-3 smoke store holds it (trained once, through the CLI)."""
    out = smoke_results("chapter3").root
    store = Store(out, read_only=True)
    try:
        pickup = [run for run in store.runs("fig-c.6") if run.task == "goalbench/VisualPickup-smoke-v1"]
    finally:
        store.close()
    assert sorted((run.variant, run.seed) for run in pickup) == [
        (alpha, seed) for alpha in sorted(ALPHAS) for seed in (0, 1)
    ]
    assert {run.status for run in pickup} == {"finished"} and {run.progress for run in pickup} == {45}
    index = (out / "report" / "index.md").read_text()
    for claim in SPECS["fig-c.6"].claims:
        assert re.search(rf"\| {re.escape(claim['id'])} \| ⏸ not evaluated \(smoke scale\) \|", index), claim["id"]
    report = (out / "report" / "fig-c.6-smoke.md").read_text()
    # Final values: task, variant, metric, the thesis's number, then 2 seeds.
    assert re.search(r"\| VisualPickup-v1 \| α = 0 \| eval/object_distance \| [^|]+ \| 2 \|", report)
    assert "Claim tolerances" in report  # Fig C.5's deviations come with the runs
