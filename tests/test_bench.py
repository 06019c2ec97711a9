"""goalbench-bench runs end to end and reports every number it promises (values are not asserted: timings
belong to the benchmark, not to tests)."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch
from goalbench.replication import bench, bench_tdm


def test_her_fetchpush_benchmark_reports_all_numbers(tmp_path, capsys):
    pytest.importorskip("stable_baselines3")
    out = tmp_path / "bench.json"
    assert bench.main(["her-fetchpush", "--steps", "100", "--rounds", "2", "--json", str(out)]) == 0
    result = json.loads(out.read_text())
    for key in (
        "goalbench_steps_per_s",
        "sb3_steps_per_s",
        "speed_ratio",
        "update_ms",
        "update_gflop",
        "update_gflops_per_s",
        "matmul_gflops_per_s",
        "goalbench_update_ms",
        "sb3_update_ms",
    ):
        assert result[key] > 0, key
    assert len(result["round_ratios"]) == 2
    assert "ratio" in capsys.readouterr().out


def test_bad_step_counts_are_rejected(capsys):
    with pytest.raises(SystemExit):
        bench.main(["her-fetchpush", "--steps", "150", "--rounds", "2"])
    assert "multiple of 50 x --rounds" in capsys.readouterr().err


def test_render_benchmark_reports_frames_per_second_for_every_image_task(tmp_path, capsys):
    out = tmp_path / "render.json"
    assert bench.main(["render", "--frames", "3", "--json", str(out)]) == 0
    result = json.loads(out.read_text())
    assert set(result["tasks"]) == set(bench.image_task_ids()) and "goalbench/VisualReacher-v1" in result["tasks"]
    for task_id, numbers in result["tasks"].items():
        if task_id.startswith("goalbench/VisualNavigation2D-"):  # drawn in numpy: no MuJoCo renderer to compare with
            assert set(numbers) == {"frames_per_s"} and numbers["frames_per_s"] > 0
            continue
        assert numbers["frames_per_s"] > 0 and numbers["default_frames_per_s"] > 0 and numbers["speedup"] > 0
    assert "frames/s at 48 px" in capsys.readouterr().out


# One update's matrix products at observation 2, goal 1, action 1, one hidden layer of 4, batch 3, counted by hand:
# DDPG's actor [3, 4, 1] costs 2·3·(4·16 − 12) = 312 FLOPs (two forward passes, weight gradients, input gradients
# but the first layer's: 4·Σ k·n − k₁·n₁) and its critic [4, 4, 1] 2·3·(6·20 − 16) = 624 (three forward passes,
# weight gradients, the critic loss's input gradients but the first layer's and the actor loss's of all: 6·Σ k·n −
# k₁·n₁); TDM's actor [4, 4, 1] 2·3·(4·20 − 16) = 384 and critic [5, 4, 1] (τ's column, one output per goal
# dimension) 2·3·(6·24 − 20) = 744.
TINY = bench_tdm.Sizes(observation=2, goal=1, action=1, hidden=(4,), batch=3)
DDPG_FLOPS, TDM_FLOPS = 312 + 624, 384 + 744


def test_update_flops_are_the_hand_count_and_what_the_updates_run():
    from torch.utils.flop_counter import FlopCounterMode

    assert bench_tdm.flops(bench_tdm.update_products(*TINY.ddpg_widths(), TINY.batch)) == DDPG_FLOPS
    assert bench_tdm.flops(bench_tdm.update_products(*TINY.tdm_widths(), TINY.batch)) == TDM_FLOPS
    bounds = -np.ones(1), np.ones(1)
    tdm, ddpg = bench_tdm.learners(TINY, *bounds, torch.device("cpu"))
    batch = bench_tdm.random_batch(TINY, torch.Generator().manual_seed(0), torch.device("cpu"))
    for learner, expected in ((ddpg, DDPG_FLOPS), (tdm, TDM_FLOPS)):
        with FlopCounterMode(display=False) as counter:
            learner.update(batch)
        assert counter.get_total_flops() == expected, type(learner).__name__


def test_tdm_rule_fails_only_above_the_flop_share():
    assert bench_tdm.verdict(TDM_FLOPS / DDPG_FLOPS, TDM_FLOPS / DDPG_FLOPS) == "PASS"
    assert bench_tdm.verdict(1.0, TDM_FLOPS / DDPG_FLOPS) == "PASS"
    assert bench_tdm.verdict(1.21, TDM_FLOPS / DDPG_FLOPS) == "FAIL"


def test_tdm_benchmark_prints_every_line(tmp_path, capsys):
    out = tmp_path / "tdm.json"
    tiny = ["--steps", "1", "--updates", "2", "--rounds", "2", "--hidden", "4", "--batch", "8"]
    task = "goalbench/Reacher7Dof-smoke-v1"
    assert (
        bench.main(["tdm", "--task", task, *tiny, "--sequences", "4", "--planning-horizon", "2", "--json", str(out)])
        == 0
    )
    numbers = json.loads(out.read_text())["tasks"][task]
    assert numbers["steps"] == 25  # one whole smoke episode
    for key in ("tdm_i1", "tdm_i5", "tdm_i10", "mpc"):
        assert numbers[f"{key}_steps_per_s"] > 0, key
    for name in ("tdm", "ddpg"):
        assert numbers[f"{name}_gflops_per_s"] > 0 and numbers[f"{name}_matmul_gflops_per_s"] > 0, name
    sizes = bench_tdm.Sizes(observation=17, goal=3, action=7, hidden=(4,), batch=8)
    flop_counts = [
        bench_tdm.flops(bench_tdm.update_products(*widths, 8)) for widths in (sizes.tdm_widths(), sizes.ddpg_widths())
    ]
    assert numbers["allowed_ratio"] == pytest.approx(flop_counts[0] / flop_counts[1])
    assert numbers["verdict"] == bench_tdm.verdict(numbers["measured_ratio"], numbers["allowed_ratio"])
    assert numbers["matmul_ratio"] > 0
    for name in ("tdm", "ddpg"):  # the update's time is its products' plus what lies outside them
        assert numbers[f"{name}_outside_products_ms"] == pytest.approx(
            numbers[f"{name}_update_ms"] - numbers[f"{name}_matmul_ms"]
        )
    printed = capsys.readouterr().out
    for line in (
        "TDM, I = 1:",
        "TDM, I = 5:",
        "TDM, I = 10:",
        "model-based MPC (K = 4, H = 2)",
        "TDM update:",
        "DDPG update:",
    ):
        assert line in printed, line
    assert "layer matmuls alone" in printed and f"allowed {numbers['allowed_ratio']:.3f}" in printed
    assert numbers["verdict"] in printed and "their layer matmuls alone" in printed
    assert f"time outside the matmuls: TDM {numbers['tdm_outside_products_ms']:.3f} ms" in printed


def test_tdm_benchmark_rejects_bad_sizes(capsys):
    with pytest.raises(SystemExit):
        bench.main(["tdm", "--steps", "0", "--hidden", "0"])
    assert "--steps, --hidden must be >= 1" in capsys.readouterr().err


def test_leap_benchmark_prints_every_line(tmp_path, capsys):
    out = tmp_path / "leap.json"
    tiny = ["--steps", "1", "--hidden", "4", "--batch", "8", "--population", "20", "--iterations", "1"]
    ant = ["--ant-samples", "10", "--ant-timed-iterations", "1", "--frames", "10"]
    task = "goalbench/VisualNavigation2D-smoke-v1"
    assert bench.main(["leap", "--task", task, *tiny, *ant, "--json", str(out)]) == 0
    numbers = json.loads(out.read_text())
    assert numbers["subgoals"] == [3, 2, 1] and len(numbers["plan_s"]) == 3  # K = 3: replanned at 3 segment starts
    for key in ("rate", "other_step_ms", "frames_per_s", "ant_plan_s"):
        assert numbers[key] > 0, key
    assert numbers["renderer_verdict"] in ("PASS", "FAIL")
    printed = capsys.readouterr().out
    for line in (
        "replanning with K = 3 subgoals",
        "env steps/s",
        "frames/s",
        "untrained VAE and TDM",
        "10 samples x 50",
    ):
        assert line in printed, line
    with pytest.raises(SystemExit):
        bench.main(["leap", "--population", "10"])
    assert "--population must be >= 20" in capsys.readouterr().err


def test_disco_benchmark_prints_every_line(tmp_path, capsys):
    out = tmp_path / "disco.json"
    tiny = ["--steps", "1", "--hidden", "4", "--batch", "8", "--raw-steps", "50", "--states", "16", "--repeats", "2"]
    tiny += ["--vae-images", "16"]
    assert bench.main(["disco", *tiny, "--reward-batch", "32", "--json", str(out)]) == 0
    numbers = json.loads(out.read_text())
    keys = ("gym_steps_per_s", "ikea_gym_steps_per_s", "sawyer_gym_steps_per_s", "sawyer_frames_per_s")
    for key in (*keys, "batched_steps_per_s", "training_steps_per_s", "image_gym_steps_per_s"):
        assert numbers[key] > 0, key
    assert numbers["latent_training_steps_per_s"] > 0
    assert numbers["reward_ms_conditional"] > 0 and numbers["reward_ms_mixture"] > 0
    printed = capsys.readouterr().out
    for line in (
        "IkeaShelves-v1:",
        "SawyerBoxBlocks-v1:",
        "48 x 48 frames:",
        "through Gymnasium",
        "batched:",
        "training Conditional DisCo",
        "DisCo reward (mixture",
        "SawyerBoxHandImage-v1:",
        "training latent DisCo",
    ):
        assert line in printed, line
    with pytest.raises(SystemExit):
        bench.main(["disco", "--reward-batch", "0", "--vae-images", "0"])
    assert "--reward-batch, --vae-images must be >= 1" in capsys.readouterr().err


def test_smac_benchmark_prints_every_line(tmp_path, capsys, monkeypatch):
    from goalbench.replication import bench_smac

    # the smoke task's 20-step episodes: the same per-step costs at the thesis's network sizes, a tenth of the time
    monkeypatch.setattr(bench_smac, "TASK", "goalbench/CheetahVelocity-smoke-v1")
    monkeypatch.setattr(bench_smac, "HORIZON", 20)
    out = tmp_path / "smac.json"
    assert bench.main(["smac", "--steps", "1", "--eval-tasks", "1", "--json", str(out)]) == 0
    numbers = json.loads(out.read_text())
    for key in ("smac_gradient_steps_per_s", "pearl_gradient_steps_per_s", "pearl_collection_steps_per_s",
                "smac_online_steps_per_s", "evaluator_episodes_per_s"):  # fmt: skip
        assert numbers[key] > 0, key
    printed = capsys.readouterr().out
    for line in ("SMAC offline", "PEARL", "PEARL online collection", "SMAC online phase", "meta-evaluator"):
        assert line in printed, line
    with pytest.raises(SystemExit):
        bench.main(["smac", "--steps", "0", "--eval-tasks", "31"])
    assert "--steps, --eval-tasks must be >= 1 (--eval-tasks at most 30)" in capsys.readouterr().err
