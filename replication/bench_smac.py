"""``goalbench-bench smac``: the speed of SMAC and PEARL (thesis §5.2) on Cheetah Velocity, in one run.

    goalbench-bench smac [--steps 20] [--episodes 1] [--eval-tasks 30]

SMAC's offline gradient steps/s at Table E.4's sizes (meta batch 4 × RL batch 256, [300, 300, 300] policy and twin
critics, [200, 200, 200] encoder, [64, 64] decoder; on the smoke PEARL dataset, whose contents do not change the
cost) and PEARL's at its authors' (meta batch 16 × 256, context 100, [300, 300, 300] networks; its buffers first
filled with one episode per train task, untimed); online env steps/s: PEARL's collection (the policy sampled every
step) and SMAC's self-supervised phase (an episode labelled by the decoder and Table E.4's 4 gradient steps per
transition); and the meta-evaluator's episodes/s (``CheetahVelocityProtocol`` on ``--eval-tasks`` test tasks, 3
episodes of 200 steps each, the untrained SMAC agent adapting by posterior sampling).
"""

from __future__ import annotations

import argparse
import time
from typing import Any

import torch

from ..baselines.pearl import PEARL, PEARLConfig
from ..baselines.smac import SMAC, SMACConfig
from ..benchmark import offline_data
from ..benchmark.interfaces import make_config
from ..benchmark.meta import CheetahVelocityProtocol
from .runner import git_commit, package_versions

TASK = "goalbench/CheetahVelocity-v1"
DATASET = "cheetah-velocity-pearl-smoke"  # the same arrays' shapes as the full data, made in seconds
HORIZON = 200


def smac(overrides: dict[str, Any], device: str) -> SMAC:
    offline_data.load_or_create(DATASET)
    return SMAC(TASK, make_config(SMACConfig, {"dataset": DATASET, **overrides}), seed=0, device=device)


def smac_gradient_steps_per_s(steps: int, device: str) -> float:
    method = smac({}, device)
    method.train(1)  # warm-up: first calls allocate
    start = time.perf_counter()
    method.train(steps)
    return steps / (time.perf_counter() - start)


def smac_online_steps_per_s(episodes: int, device: str) -> float:
    method = smac({"offline_steps": 1}, device)
    try:
        method.train(1)  # the offline step
        updates = HORIZON * method.config.updates_per_transition * episodes
        start = time.perf_counter()
        method.train(updates)
        elapsed = time.perf_counter() - start
        assert method.online_env_steps == HORIZON * episodes
        return method.online_env_steps / elapsed
    finally:
        method.close()


def pearl_rates(steps: int, episodes: int, device: str) -> tuple[float, float]:
    """PEARL's gradient steps/s and its collection's env steps/s, after one untimed episode per train task."""
    config = make_config(PEARLConfig, {"initial_steps": HORIZON, "prior_steps": 0, "posterior_steps": 0})
    method = PEARL(TASK, config, seed=0, device=device)
    try:
        for task in range(len(method.train_tasks)):
            method.collect(task, HORIZON, posterior=False)
        method.gradient_step()  # warm-up
        start = time.perf_counter()
        for _ in range(steps):
            method.gradient_step()
        gradient_rate = steps / (time.perf_counter() - start)
        start = time.perf_counter()
        method.collect(0, HORIZON * episodes, posterior=True)
        return gradient_rate, HORIZON * episodes / (time.perf_counter() - start)
    finally:
        method.close()


def evaluator_episodes_per_s(tasks: int, device: str) -> float:
    protocol = CheetahVelocityProtocol(TASK)
    protocol.episodes = tasks
    method = smac({}, device)
    start = time.perf_counter()
    protocol.evaluate(method)
    return tasks * protocol.adaptation_episodes / (time.perf_counter() - start)


def run(args: argparse.Namespace) -> dict[str, Any]:
    torch.set_num_threads(1)
    result: dict[str, Any] = {"commit": git_commit(), "packages": package_versions(), "device": args.device}
    result["smac_gradient_steps_per_s"] = rate = smac_gradient_steps_per_s(args.steps, args.device)
    print(f"{TASK}: SMAC offline {rate:.2f} gradient steps/s (Table E.4: meta batch 4 x 256, [300, 300, 300], "
          f"encoder [200, 200, 200], decoder [64, 64]; {args.steps} steps, {args.device}, one torch thread)")  # fmt: skip
    pearl_gradient, pearl_collection = pearl_rates(args.steps, args.episodes, args.device)
    result["pearl_gradient_steps_per_s"], result["pearl_collection_steps_per_s"] = pearl_gradient, pearl_collection
    print(f"  PEARL {pearl_gradient:.2f} gradient steps/s (its authors' sizes: meta batch 16 x 256, context 100, "
          f"[300, 300, 300])")  # fmt: skip
    print(f"  PEARL online collection: {pearl_collection:,.0f} env steps/s (posterior z, the policy sampled per step)")
    result["smac_online_steps_per_s"] = rate = smac_online_steps_per_s(args.episodes, args.device)
    print(f"  SMAC online phase: {rate:.2f} env steps/s (decoder-labelled episodes, 4 gradient steps per transition)")
    result["evaluator_episodes_per_s"] = rate = evaluator_episodes_per_s(args.eval_tasks, args.device)
    print(f"  meta-evaluator: {rate:.2f} episodes/s ({args.eval_tasks} test tasks x 3 episodes of {HORIZON} steps, "
          "posterior sampling)")  # fmt: skip
    return result


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--steps", type=int, default=20, help="timed gradient steps per method (default 20)")
    parser.add_argument("--episodes", type=int, default=1, help="timed online episodes of 200 steps (default 1)")
    parser.add_argument(
        "--eval-tasks", type=int, default=30, help="test tasks the meta-evaluator adapts to (default 30, all)"
    )
    parser.add_argument("--device", default="cpu", choices=("cpu", "cuda"), help="torch device (default cpu)")


def check_arguments(parser: argparse.ArgumentParser, args: argparse.Namespace) -> None:
    bad = [name for name in ("steps", "episodes") if getattr(args, name) < 1]
    if not 1 <= args.eval_tasks <= 30:
        bad.append("eval_tasks")
    if bad:
        parser.error(f"--{', --'.join(n.replace('_', '-') for n in bad)} must be >= 1 (--eval-tasks at most 30)")
    if args.device == "cuda" and not torch.cuda.is_available():
        parser.error("--device cuda: torch sees no CUDA device here")
