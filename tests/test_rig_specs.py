"""The RIG specs (Figs 3.2-3.5, C.1-C.3): shared runs, the ablations' settings, the oracle on state tasks, Fig 3.2's
strips."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from goalbench.benchmark.protocol import STRIP_EPISODES, STRIP_FRAMES
from goalbench.benchmark.sawyer_presampled import PICKUP_EPISODES
from goalbench.envs.goal_sets import load_goal_set
from goalbench.replication import cli
from goalbench.replication.runner import plan_runs
from goalbench.replication.spec import SpecError, _parse, load_specs
from goalbench.replication.store import Store

SPECS = load_specs()
PUSHER = "goalbench/VisualPusher-v1"


def units(result: str, scale: str = "quick"):
    spec = SPECS[result]
    return plan_runs(spec, scale, spec.default_seeds(scale))


@pytest.mark.parametrize("scale", ["smoke", "quick", "paper"])
def test_ablations_share_rigs_runs_and_the_pusher_figures_are_panels_of_the_appendix_ones(scale):
    ids = lambda result, *variants: {
        unit.run_id for unit in units(result, scale) if not variants or unit.variant in variants
    }
    rig = ids("fig-3.3", "rig")
    ablated_tasks = set(SPECS["fig-c.1"].tasks)  # the three tasks the thesis's ablations cover
    assert ablated_tasks == set(SPECS["fig-c.2"].tasks) < set(SPECS["fig-3.3"].tasks)
    assert ids("fig-c.1", "rig") == ids("fig-c.2", "rig") < rig
    assert len(ids("fig-c.1", "rig")) == len(ablated_tasks) * SPECS["fig-3.3"].default_seeds(scale)
    assert ids("fig-3.4") <= ids("fig-c.2") and ids("fig-3.5") <= ids("fig-c.1")
    assert not ids("fig-c.3") & rig and len(ids("fig-c.3")) == 3 * SPECS["fig-c.3"].default_seeds(scale)  # own task
    assert ids("fig-3.6") <= rig and len(ids("fig-3.6")) == SPECS["fig-3.3"].default_seeds(scale)  # its evaluator
    assert len(rig) == 5 * SPECS["fig-3.3"].default_seeds(scale)  # five tasks


def test_each_variant_gets_its_ablated_setting_and_rigs_table_c1_values():
    configs = {
        (unit.spec_id, unit.variant, unit.task): unit.config
        for result in ("fig-3.3", "fig-c.1", "fig-c.2", "fig-c.3")
        for unit in units(result)
    }
    rig = configs[("fig-3.3", "rig", PUSHER)]
    assert rig["td3"]["batch_size"] == 128 and rig["td3"]["tau"] == 0.01 and rig["updates_per_step"] == 4.0
    assert (rig["ou_theta"], rig["ou_sigma"]) == (0.15, 0.3) and rig["relabel"]["future"] == rig["relabel"][
        "env"
    ] == 0.5
    assert rig["pretrain_images"] == 10_000
    assert configs[("fig-3.3", "rig", "goalbench/VisualReacher-v1")]["pretrain_images"] == 100
    assert configs[("fig-c.1", "future", PUSHER)]["relabel"] == {**rig["relabel"], "future": 1.0, "env": 0.0}
    assert configs[("fig-c.1", "vae", PUSHER)]["relabel"]["env"] == 1.0
    assert sum(configs[("fig-c.1", "none", PUSHER)]["relabel"].values()) == 0.0
    assert configs[("fig-c.2", "pixel-mse", PUSHER)]["reward"] == "pixel_mse"
    easy = "goalbench/VisualPusherEasy-v1"
    online = configs[("fig-c.3", "online", easy)]
    assert online["pretrain_images"] == 0 and online["vae_train_every"] == 3000 and online["latent_dim"] == 8
    assert configs[("fig-c.3", "untrained", easy)]["vae_train_every"] == 0
    assert configs[("fig-c.3", "rig", easy)]["pretrain_images"] == 10_000


def test_the_oracle_runs_on_each_tasks_state_version_and_is_refused_an_unknown_task():
    tasks = {unit.task for unit in units("fig-3.3") if unit.variant == "oracle"}
    assert tasks == {
        "goalbench/SawyerReachXY-v1",
        "goalbench/SawyerPushRIG-v1",
        "goalbench/SawyerPushTwoPucks-v1",
        "goalbench/SawyerDoor-v1",
        "goalbench/SawyerPickup-v1",
    }
    data = {
        "id": "x",
        "title": "x",
        "chapter": "chapter3",
        "source": "x",
        "tasks": [PUSHER],
        "seeds": 2,
        "budget_unit": "env_steps",
        "variants": [{"key": "oracle", "method": "her", "runs_on": {"goalbench/Nope-v1": "goalbench/Box2D-v1"}}],
        "scales": {name: {"budget": 10, "eval_every": 5} for name in ("smoke", "quick", "paper")},
    }
    with pytest.raises(SpecError, match="runs_on names tasks"):
        _parse(data, "x.toml")


def test_real_robot_results_are_listed_as_not_reproducible_with_their_simulated_counterparts(tmp_path, capsys):
    assert cli.main(["list"]) == 0
    listing = capsys.readouterr().out
    assert "fig-3.7            real robot" in listing and "simulated counterpart fig-3.3" in listing
    assert cli.main(["run", "fig-3.8", "--out", str(tmp_path / "o")]) == 2
    assert "not reproducible in simulation" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


@pytest.mark.slow
def test_the_report_index_lists_the_real_robot_results_as_not_reproducible(smoke_results):
    index = (smoke_results("chapter3").root / "report" / "index.md").read_text()
    assert "## Not reproducible in simulation" in index and "| fig-3.7: Real-world visual reaching" in index


@pytest.mark.slow
def test_fig_3_2_strips_show_the_evaluators_goal_images_beside_rigs_reconstructions(smoke_results):
    """Fig 3.2's pickup panel as the session's chapter-3 smoke store holds it (trained once, through the CLI)."""
    out = smoke_results("chapter3").root
    store = Store(out, read_only=True)
    try:
        run = next(run for run in store.runs("fig-3.2") if run.task == "goalbench/VisualPickup-smoke-v1")
        step, strips = store.artifact(run.run_id, "rollout_strips")
        _, reconstructions = store.artifact(run.run_id, "goal_reconstructions", step)
        episodes = PICKUP_EPISODES["goalbench/VisualPickup-smoke-v1"]
        assert strips.shape == (min(STRIP_EPISODES, episodes), 1 + STRIP_FRAMES, 48, 48, 3) and strips.dtype == np.uint8
        assert reconstructions.shape == (len(strips), 48, 48, 3)
        goals = load_goal_set("sawyer_pickup_test")[: len(strips)]
        env = gym.make("goalbench/VisualPickup-smoke-v1").unwrapped
        for goal, strip in zip(goals, strips):  # the strip's first image is the test goal's image
            np.testing.assert_array_equal(strip[0], env.goal_image(goal))
    finally:
        store.close()
    report = (out / "report" / "fig-3.2-smoke.md").read_text()
    assert "![Visual Pick and Place" in report and "its reconstruction" in report
    png = next((out / "report").glob("fig-3.2-smoke-figure-1-*.png"))
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
