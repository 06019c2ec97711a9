"""``goalbench-bench``: speed benchmarks, each measured against a reference in the same process run.

    goalbench-bench her-fetchpush --steps 3000 --seeds 1
    goalbench-bench her-fetchpush --steps 3000 --seeds 3 --success-steps 50000 --workers 2 --json bench.json
    goalbench-bench render --size 48 --frames 300 [--task goalbench/VisualDoor-v1]
    goalbench-bench tdm [--steps 300] [--device cuda]
    goalbench-bench leap [--steps 300] [--device cuda]

``her-fetchpush`` trains goalbench HER+SAC and Stable-Baselines3 HER+SAC (the optional ``bench`` extra) on
FetchPush with identical hyperparameters (2×256 networks, batch 256, 1M buffer, learning rate 1e-3, γ 0.95,
τ 0.05, one gradient step per env step after the same warm-up, ``future`` relabelling with k = 4, one torch
thread each) and reports env steps/s while training for both and their ratio (alternating rounds, so both see
the same machine), split into the gradient step and the rest; with ``--success-steps`` it also trains both
for that many steps per seed and scores them with goalbench's fixed FetchPush evaluator.
Finally it measures the GFLOP/s of one goalbench SAC update against plain matrix multiplies of the network's
own layer shapes.

``render`` prints frames/s of every image task's agent view (``SawyerScene.render_view``) and of MuJoCo's
default rendering of the same scene and camera, in the same run.

``tdm`` (``bench_tdm.py``) prints env steps/s of TDM (I = 1, 5, 10) and of the model-based MPC baseline on the
7-DoF Reacher and the Ant, and the TDM and DDPG updates' GFLOP/s beside their layer matmuls alone, with the rule
that TDM's update is no slower than DDPG's by more than its share of FLOPs. ``leap`` (``bench_leap.py``) prints
LEAP's plan time per replanning step and env steps/s on 2D Navigation, its renderer's frames/s (rule: > 5,000) and
the ant's plan cost at the thesis's CEM sizes. ``disco`` (``bench_disco.py``) prints Flat World's env steps/s
(through Gymnasium, batched, and while Conditional DisCo trains) and the seconds of DisCo's reward on a batch.
``smac`` (``bench_smac.py``) prints SMAC's and PEARL's gradient steps/s at the thesis's sizes, their online env
steps/s and the meta-evaluator's episodes/s on Cheetah Velocity.
Timings belong here, never in tests.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import platform
import statistics
import sys
import time
from collections.abc import Callable
from typing import Any, cast

import gymnasium as gym
import numpy as np
import torch

from .. import envs
from ..baselines.her import HER, HERConfig
from ..benchmark.interfaces import Method, config_to_dict, make_config
from ..benchmark.registry import protocol_for
from ..envs.image_goal import ImageGoalEnv
from . import bench_disco, bench_leap, bench_smac, bench_tdm
from .runner import git_commit, package_versions
from .stats import Interval, stratified_bootstrap_ci

TASK = "goalbench/FetchPush-v1"
HIDDEN = (256, 256)
BATCH = 256
WARMUP = 1_000


def goalbench_config() -> HERConfig:
    """HER+SAC with the hyperparameters both implementations share in this benchmark."""
    return make_config(
        HERConfig,
        {
            "buffer_capacity": 1_000_000,
            "warmup_steps": WARMUP,
            "updates_per_step": 1.0,
            "sac": {
                "hidden_sizes": list(HIDDEN),
                "batch_size": BATCH,
                "actor_lr": 1e-3,
                "critic_lr": 1e-3,
                "alpha_lr": 1e-3,
                "gamma": 0.95,
                "tau": 0.05,
            },
        },
    )


class _SB3Agent:
    """Stable-Baselines3's deterministic policy behind goalbench's Agent interface."""

    def __init__(self, model: Any) -> None:
        self._model = model

    def reset(self, observation: dict[str, np.ndarray], horizon: int) -> None:
        pass

    def act(self, observation: dict[str, np.ndarray]) -> np.ndarray:
        action, _ = self._model.predict(observation, deterministic=True)
        return action


class _Evaluated:
    """Lets the fixed evaluator score an SB3 model like any goalbench Method."""

    name = "sb3-her-sac"

    def __init__(self, model: Any) -> None:
        self._model = model

    def agent(self) -> _SB3Agent:
        return _SB3Agent(self._model)


def sb3_model(seed: int) -> Any:
    try:
        from stable_baselines3 import SAC, HerReplayBuffer
    except ImportError as error:
        raise SystemExit("her-fetchpush compares against Stable-Baselines3: pip install 'goalbench[bench]'") from error
    import gymnasium as gym

    env = gym.make(TASK)
    return SAC(
        "MultiInputPolicy",
        env,
        learning_rate=1e-3,
        buffer_size=1_000_000,
        learning_starts=WARMUP,
        batch_size=BATCH,
        tau=0.05,
        gamma=0.95,
        train_freq=1,
        gradient_steps=1,
        replay_buffer_class=HerReplayBuffer,
        replay_buffer_kwargs={"n_sampled_goal": 4, "goal_selection_strategy": "future"},
        policy_kwargs={"net_arch": list(HIDDEN)},
        seed=seed,
        device="cpu",
        verbose=0,
    )


def _timed(function: Callable[..., Any], *args: Any) -> float:
    started = time.perf_counter()
    function(*args)
    return time.perf_counter() - started


def throughput(steps: int, seed: int, rounds: int) -> dict[str, list[float]]:
    """Env steps/s while learning for both implementations, after the same warm-up, in alternating rounds
    of ``steps / rounds`` steps: timings on a shared machine drift by ±10% over minutes, and alternating
    exposes both to the same drift. Also the time of one gradient step alone (update after batch sampling)."""
    method = HER(TASK, goalbench_config(), seed=seed)
    model = sb3_model(seed)
    method.train(WARMUP)
    model.learn(WARMUP)
    chunk = steps // rounds
    timings: dict[str, list[float]] = {"goalbench": [], "sb3": [], "goalbench_update_ms": [], "sb3_update_ms": []}
    for _ in range(rounds):
        timings["goalbench"].append(chunk / _timed(method.train, chunk))
        timings["sb3"].append(chunk / _timed(lambda: model.learn(chunk, reset_num_timesteps=False)))
        batch = method.buffer.sample(BATCH, method.rng).to_torch("cpu")
        timings["goalbench_update_ms"].append(1e3 * _timed(method.learner.update, batch))
        timings["sb3_update_ms"].append(1e3 * _timed(model.train, 1, BATCH))
    return timings


def _success_pair(steps: int, seed: int) -> tuple[float, float]:
    """Final success of goalbench and SB3 on the fixed 100-episode FetchPush evaluator after ``steps``."""
    torch.set_num_threads(1)
    protocol = protocol_for(TASK)
    method = HER(TASK, goalbench_config(), seed=seed)
    method.train(steps)
    model = sb3_model(seed)
    model.learn(steps)
    sb3 = cast(Method, _Evaluated(model))  # the goal-reaching evaluator asks a method for its name and agent() only
    return protocol.evaluate(method).metrics["success_final"], protocol.evaluate(sb3).metrics["success_final"]


def success_after(steps: int, seeds: int, workers: int) -> list[tuple[float, float]]:
    """:func:`_success_pair` for seeds 0..seeds-1, in ``workers`` processes (one torch thread each)."""
    if workers == 1:
        return [_success_pair(steps, seed) for seed in range(seeds)]
    context = multiprocessing.get_context("spawn")
    with context.Pool(workers) as pool:
        return pool.starmap(_success_pair, [(steps, seed) for seed in range(seeds)])


def update_gflops(repeats: int = 200) -> dict[str, float]:
    """GFLOP/s of one goalbench SAC update vs the same layers' forward matmuls run alone."""
    from torch.utils.flop_counter import FlopCounterMode

    method = HER(
        TASK,
        make_config(HERConfig, {**config_to_dict(goalbench_config()), "warmup_steps": 0, "buffer_capacity": 10_000}),
        seed=0,
    )
    method.train(300)  # fills the buffer enough to sample batches
    batches = [method.buffer.sample(BATCH, method.rng).to_torch("cpu") for _ in range(8)]
    with FlopCounterMode(display=False) as counter:
        method.learner.update(batches[0])
    flops = counter.get_total_flops()
    started = time.perf_counter()
    for index in range(repeats):
        method.learner.update(batches[index % len(batches)])
    update_seconds = (time.perf_counter() - started) / repeats
    input_dim = batches[0].observation.shape[1] + batches[0].desired_goal.shape[1]
    shapes = [(BATCH, input_dim, HIDDEN[0]), (BATCH, HIDDEN[0], HIDDEN[1]), (BATCH, HIDDEN[1], HIDDEN[1])]
    operands = [(torch.randn(m, k), torch.randn(k, n)) for m, k, n in shapes]
    started = time.perf_counter()
    for _ in range(repeats):
        for left, right in operands:
            _ = left @ right  # only timed
    matmul_seconds = (time.perf_counter() - started) / repeats
    matmul_flops = sum(2 * m * k * n for m, k, n in shapes)
    return {
        "update_ms": 1e3 * update_seconds,
        "update_gflop": flops / 1e9,
        "update_gflops_per_s": flops / update_seconds / 1e9,
        "matmul_gflops_per_s": matmul_flops / matmul_seconds / 1e9,
    }


def _interval_text(interval: Interval | None, values: list[float]) -> str:
    if interval is None:
        return f"{np.mean(values):.3f} (one seed, no CI)"
    return f"{interval.point:.3f} [{interval.low:.3f}, {interval.high:.3f}]"


def _throughput_summary(args: argparse.Namespace) -> dict[str, Any]:
    timings = [throughput(args.steps, seed, args.rounds) for seed in range(args.seeds)]
    pooled = {key: [value for seed in timings for value in seed[key]] for key in timings[0]}
    medians = {key: statistics.median(values) for key, values in pooled.items()}
    round_ratios = [ours / theirs for ours, theirs in zip(pooled["goalbench"], pooled["sb3"])]
    result = {
        "goalbench_steps_per_s": medians["goalbench"],
        "sb3_steps_per_s": medians["sb3"],
        "speed_ratio": medians["goalbench"] / medians["sb3"],
        "round_ratios": round_ratios,
        "goalbench_update_ms": medians["goalbench_update_ms"],
        "sb3_update_ms": medians["sb3_update_ms"],
    }
    print(
        f"env steps/s while training (median of {len(round_ratios)} alternating rounds of "
        f"{args.steps // args.rounds} steps, after {WARMUP} warm-up): goalbench {medians['goalbench']:.1f}, "
        f"SB3 {medians['sb3']:.1f}, ratio {result['speed_ratio']:.2f}x (per round {min(round_ratios):.2f}-"
        f"{max(round_ratios):.2f}x)"
    )
    for name in ("goalbench", "sb3"):
        per_step_ms = 1e3 / medians[name]
        update_ms = medians[f"{name}_update_ms"]
        print(
            f"  {name}: {per_step_ms:.2f} ms per env step = {update_ms:.2f} ms gradient step + "
            f"{per_step_ms - update_ms:.2f} ms env step, action, replay sampling and bookkeeping"
        )
    return result


def her_fetchpush(args: argparse.Namespace) -> dict[str, Any]:
    torch.set_num_threads(1)
    result: dict[str, Any] = {
        "task": TASK,
        "steps": args.steps,
        "seeds": args.seeds,
        "rounds": args.rounds,
        "commit": git_commit(),
        "packages": package_versions(),
        "machine": platform.processor() or platform.machine(),
    }
    if args.steps:
        result.update(_throughput_summary(args))
    if args.success_steps:
        pairs = success_after(args.success_steps, args.seeds, args.workers)
        ours_success, theirs_success = [p[0] for p in pairs], [p[1] for p in pairs]
        rng = np.random.default_rng(0)
        ci = lambda v: stratified_bootstrap_ci(np.array(v), "mean", rng=rng, reps=10_000) if len(v) > 1 else None
        result.update(goalbench_success=ours_success, sb3_success=theirs_success)
        print(
            f"success_final after {args.success_steps} steps: goalbench {_interval_text(ci(ours_success), ours_success)}"
            f", SB3 {_interval_text(ci(theirs_success), theirs_success)}"
        )
    flops = update_gflops()
    result.update(flops)
    print(
        f"SAC update: {flops['update_ms']:.2f} ms, {flops['update_gflop']:.3f} GFLOP, "
        f"{flops['update_gflops_per_s']:.1f} GFLOP/s vs {flops['matmul_gflops_per_s']:.1f} GFLOP/s for the "
        "network's layer matmuls alone"
    )
    return result


def render(args: argparse.Namespace) -> dict[str, Any]:
    """Frames/s of every image task's agent view, against MuJoCo's default rendering of the same scene and camera
    (multisampling, shadows, reflections and skybox on) measured in the same run."""
    result: dict[str, Any] = {
        "size": args.size,
        "frames": args.frames,
        "commit": git_commit(),
        "packages": package_versions(),
        "tasks": {},
    }
    for task_id in args.task or image_task_ids():
        env = cast(ImageGoalEnv, gym.make(task_id).unwrapped)
        try:
            env.reset(seed=0)
            scene, camera = env.state_task.scene, env.camera
            import mujoco  # here, not above: ``from .. import envs`` chooses its GL backend first (envs/headless_gl.py)

            fast = _frames_per_second(lambda: scene.render_view(args.size, args.size, camera), args.frames)  # noqa: B023 (called here)
            if not hasattr(scene, "model"):  # drawn in numpy (2D Navigation): no MuJoCo scene to compare with
                result["tasks"][task_id] = {"frames_per_s": fast}
                print(f"{task_id}: {fast:.0f} frames/s at {args.size} px (drawn in numpy)")
                continue
            default_renderer = mujoco.Renderer(scene.model, height=args.size, width=args.size)
            try:

                def render_default(renderer=default_renderer, data=scene.data, view=camera):
                    renderer.update_scene(data, camera=view.mjv_camera())
                    return renderer.render()

                default = _frames_per_second(render_default, args.frames)
            finally:
                default_renderer.close()
        finally:
            env.close()
        result["tasks"][task_id] = {"frames_per_s": fast, "default_frames_per_s": default, "speedup": fast / default}
        print(
            f"{task_id}: {fast:.0f} frames/s at {args.size} px (MuJoCo's default settings: {default:.0f} frames/s, "
            f"{fast / default:.1f}x)"
        )
    return result


def image_task_ids() -> list[str]:
    """The registered image tasks (full ids; their smoke variants render the same scenes)."""
    return [
        task_id
        for task_id in envs.task_ids(include_smoke=False)
        if gym.spec(task_id).entry_point == "goalbench.envs.image_goal:ImageGoalEnv"
    ]


def _frames_per_second(render_frame: Callable[[], Any], frames: int) -> float:
    render_frame()  # the first frame builds the renderer and uploads the meshes
    start = time.perf_counter()
    for _ in range(frames):
        render_frame()
    return frames / (time.perf_counter() - start)


def _her_checks(parser: argparse.ArgumentParser, args: argparse.Namespace) -> None:
    if args.rounds < 1 or args.workers < 1 or args.seeds < 1:
        parser.error("--rounds, --workers and --seeds must be >= 1")
    if args.steps % (50 * args.rounds) or args.steps < 0 or args.success_steps % 50 or args.success_steps < 0:
        parser.error(
            "--steps must be a multiple of 50 x --rounds (whole 50-step episodes per round) and "
            "--success-steps a multiple of 50"
        )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="goalbench-bench", description=(__doc__ or "").split("\n\n")[0])
    sub = parser.add_subparsers(dest="benchmark", required=True, metavar="{her-fetchpush,render,tdm,leap,disco,smac}")
    her = sub.add_parser("her-fetchpush", help="goalbench vs Stable-Baselines3 HER+SAC on FetchPush")
    her.add_argument(
        "--steps",
        type=int,
        default=3_000,
        help="timed env steps per implementation and seed (0 = skip the throughput measurement)",
    )
    her.add_argument("--seeds", type=int, default=1, help="seeds (default 1)")
    her.add_argument(
        "--success-steps",
        type=int,
        default=0,
        help="also train this many steps per seed and compare success (0 = skip; the issue asks 50000)",
    )
    her.add_argument("--rounds", type=int, default=5, help="alternating timing rounds per seed (default 5)")
    her.add_argument(
        "--workers",
        type=int,
        default=1,
        help="processes for the --success-steps runs, one seed each (one per core; default 1)",
    )
    views = sub.add_parser("render", help="frames/s of every image task's agent view")
    views.add_argument("--size", type=int, default=48, help="image width and height in pixels (default 48)")
    views.add_argument("--frames", type=int, default=300, help="timed frames per task and setting (default 300)")
    views.add_argument(
        "--task", action="append", default=[], metavar="TASK_ID", help="only this image task (full id); may repeat"
    )
    tdm = sub.add_parser("tdm", help="env steps/s of TDM and MPC, TDM's update vs DDPG's")
    bench_tdm.add_arguments(tdm)
    leap = sub.add_parser("leap", help="LEAP's plan time, env steps/s and renderer frames/s; the ant's plan cost")
    bench_leap.add_arguments(leap)
    disco = sub.add_parser("disco", help="Flat World's env steps/s (raw, batched, training DisCo) and DisCo's reward")
    bench_disco.add_arguments(disco)
    smac = sub.add_parser("smac", help="SMAC's and PEARL's gradient steps/s, online env steps/s, meta-evaluator")
    bench_smac.add_arguments(smac)
    for command in (her, views, tdm, leap, disco, smac):
        command.add_argument("--json", help="write the numbers to this file")
    args = parser.parse_args(argv)
    if args.benchmark == "her-fetchpush":
        _her_checks(her, args)
        result = her_fetchpush(args)
    elif args.benchmark == "tdm":
        bench_tdm.check_arguments(tdm, args)
        result = bench_tdm.run(args)
    elif args.benchmark == "leap":
        bench_leap.check_arguments(leap, args)
        result = bench_leap.run(args)
    elif args.benchmark == "disco":
        bench_disco.check_arguments(disco, args)
        result = bench_disco.run(args)
    elif args.benchmark == "smac":
        bench_smac.check_arguments(smac, args)
        result = bench_smac.run(args)
    else:
        if args.size < 8 or args.frames < 1:
            views.error("--size must be >= 8 and --frames >= 1")
        unknown = sorted(set(args.task) - set(image_task_ids()))
        if unknown:
            views.error(f"not image tasks: {', '.join(unknown)}; image tasks: {', '.join(image_task_ids())}")
        result = render(args)
    if args.json:
        with open(args.json, "w") as handle:
            json.dump(result, handle, indent=2)
    return 0


if __name__ == "__main__":
    sys.exit(main())
