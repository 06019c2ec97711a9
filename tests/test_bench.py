"""goalbench-bench runs end to end and reports every number it promises (values are not asserted: timings
belong to the benchmark, not to tests)."""

from __future__ import annotations

import json

import pytest
from goalbench.replication import bench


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
    for numbers in result["tasks"].values():
        assert numbers["frames_per_s"] > 0 and numbers["default_frames_per_s"] > 0 and numbers["speedup"] > 0
    assert "frames/s at 48 px" in capsys.readouterr().out
