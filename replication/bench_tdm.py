"""``goalbench-bench tdm``: TDM's speed (thesis §4.1) on the 7-DoF Reacher and the Ant, in one run.

    goalbench-bench tdm [--steps 300] [--updates 200 --rounds 5] [--task goalbench/Reacher7Dof-v1] [--device cuda]

Per task it prints env steps/s while training of TDM with I = 1, 5 and 10 updates per env step and of the
model-based baseline (random-shooting MPC, one model step per env step); the GFLOP/s of one TDM update and of
one DDPG update of the same sizes (App. D.1.1.2: [300, 300], batch 128), each beside the same matrix products
timed bare (``torch.mm`` on the update's forward and backward shapes); and the rule that the TDM update takes no
more time per batch than the DDPG update times TDM's share of FLOPs over DDPG's (τ is one more input column of
both networks, and TDM's critic has one output per goal dimension instead of one), as PASS or FAIL.

FLOPs are counted from the layer shapes (:func:`update_products`), 2·m·k·n per product, biases and elementwise
work not counted. Updates run on random batches of the task's sizes: their cost does not depend on the values.
"""

from __future__ import annotations

import argparse
import itertools
import math
import statistics
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np
import torch

from ..baselines.core.ddpg import DDPG, DDPGConfig
from ..baselines.core.replay import TensorBatch
from ..baselines.model_based import ModelBased, ModelBasedConfig
from ..baselines.tdm import TDM, TDMConfig, TDMLearner
from ..benchmark.interfaces import make_config
from .runner import git_commit, package_versions

TASKS = ("goalbench/Reacher7Dof-v1", "goalbench/AntGoalPosition-v1")
SMOKE_TASKS = tuple(task_id.replace("-v1", "-smoke-v1") for task_id in TASKS)  # for quick checks of the plumbing
UPDATES_PER_STEP = (1, 5, 10)  # the thesis's I sweep (§4.1.4)
TMAX = TDMConfig.tmax

# (m, k, n, layout): one matrix product of an (m, k) and a (k, n) matrix, with the operands laid out as an update's
# are: "nt" the forward pass (inputs times a Linear weight's transposed view), "nn" an input gradient (the output's
# gradient times the weight), "tn" a weight gradient (the output's gradient transposed times the layer's input).
# The layout picks the BLAS kernel, and at these narrow widths the kernels differ by several times (an (128, 300) by
# (300, 3) product takes about 3x as long with a contiguous right operand as with a transposed one).
Product = tuple[int, int, int, str]


@dataclass(frozen=True)
class Sizes:
    """What an update's cost depends on: the task's input widths, the hidden layers and the batch."""

    observation: int
    goal: int
    action: int
    hidden: tuple[int, ...]
    batch: int

    def ddpg_widths(self) -> tuple[list[int], list[int]]:
        """Layer widths of DDPG's actor μ(s, g) and critic Q(s, g, a)."""
        actor_input = self.observation + self.goal
        return [actor_input, *self.hidden, self.action], [actor_input + self.action, *self.hidden, 1]

    def tdm_widths(self) -> tuple[list[int], list[int]]:
        """TDM's: τ one more input column of both networks, and one critic output per goal dimension."""
        actor_input = self.observation + 1 + self.goal
        return [actor_input, *self.hidden, self.action], [actor_input + self.action, *self.hidden, self.goal]


def update_products(actor: Sequence[int], critic: Sequence[int], batch: int) -> list[Product]:
    """Every matrix product of one DDPG update of networks of these layer widths; TDM's update has the same graph.

    Actor: two forward passes (the target μ̄ on s′, μ on s), the weight gradients and the input gradients of all
    but the first layer (its input is data). Critic: three forward passes (the target Q̄ on s′, Q on the batch's
    actions, Q on μ's), the critic loss's weight gradients and input gradients but the first layer's, and the actor
    loss's input gradients of every layer (down to the action); the actor loss asks no critic weight gradient.
    """
    products: list[Product] = []
    for index, (fan_in, fan_out) in enumerate(zip(actor[:-1], actor[1:])):
        products += [(batch, fan_in, fan_out, "nt")] * 2 + [(fan_out, batch, fan_in, "tn")]
        products += [(batch, fan_out, fan_in, "nn")] * (index > 0)
    for index, (fan_in, fan_out) in enumerate(zip(critic[:-1], critic[1:])):
        products += [(batch, fan_in, fan_out, "nt")] * 3 + [(fan_out, batch, fan_in, "tn")]
        products += [(batch, fan_out, fan_in, "nn")] * (1 + (index > 0))
    return products


def flops(products: Sequence[Product]) -> int:
    return sum(2 * m * k * n for m, k, n, _ in products)


def product_operands(product: Product, device: torch.device) -> tuple[torch.Tensor, torch.Tensor]:
    """Random operands of ``product`` in its layout: a transposed view where the update multiplies by one."""
    m, k, n, layout = product
    left = torch.randn(k, m, device=device).t() if layout == "tn" else torch.randn(m, k, device=device)
    right = torch.randn(n, k, device=device).t() if layout == "nt" else torch.randn(k, n, device=device)
    return left, right


def verdict(measured_ratio: float, allowed_ratio: float) -> str:
    """The issue's rule: TDM's time per batch over DDPG's may not exceed their ratio of FLOPs."""
    return "PASS" if measured_ratio <= allowed_ratio else "FAIL"


def _synchronised(device: torch.device) -> Callable[[], None]:
    return torch.cuda.synchronize if device.type == "cuda" else lambda: None


def _seconds(function: Callable[[], Any], repeats: int, device: torch.device) -> float:
    """Wall seconds per call of ``function`` over ``repeats`` calls (CUDA: until its kernels have finished)."""
    synchronise = _synchronised(device)
    synchronise()
    started = time.perf_counter()
    for _ in range(repeats):
        function()
    synchronise()
    return (time.perf_counter() - started) / repeats


def task_sizes(task_id: str, hidden: tuple[int, ...], batch: int) -> tuple[Sizes, np.ndarray, np.ndarray, int]:
    """The task's sizes, its action bounds and its horizon."""
    env = gym.make(task_id)
    try:
        spaces = env.observation_space
        assert isinstance(spaces, gym.spaces.Dict) and isinstance(env.action_space, gym.spaces.Box)
        dims = [int(np.prod(spaces[key].shape or ())) for key in ("observation", "desired_goal")]
        sizes = Sizes(dims[0], dims[1], int(env.action_space.shape[0]), hidden, batch)
        horizon = env.spec.max_episode_steps if env.spec else None
        if horizon is None:
            raise ValueError(f"{task_id} has no horizon: TDM and the model-based baseline train whole episodes")
        return sizes, env.action_space.low, env.action_space.high, int(horizon)
    finally:
        env.close()


def whole_episodes(steps: int, horizon: int) -> int:
    """``steps`` rounded up to whole horizons (TDM's loop trains in whole episodes)."""
    return horizon * max(1, math.ceil(steps / horizon))


def tdm_steps_per_s(task_id: str, sizes: Sizes, updates_per_step: int, steps: int, device: str) -> float:
    """Env steps/s of TDM training ``steps`` steps after a random warm-up that fills the buffer to one batch."""
    horizon = gym.spec(task_id).max_episode_steps or 1
    warmup = whole_episodes(sizes.batch, horizon)
    config = make_config(
        TDMConfig,
        {
            "warmup_steps": warmup,
            "buffer_capacity": warmup + steps,
            "updates_per_step": updates_per_step,
            "ddpg": {"hidden_sizes": list(sizes.hidden), "batch_size": sizes.batch},
        },
    )
    method = TDM(task_id, config, seed=0, device=device)
    try:
        method.train(warmup)
        return steps / _seconds(lambda: method.train(steps), 1, torch.device(device))
    finally:
        method.close()


def model_based_steps_per_s(
    task_id: str, sizes: Sizes, steps: int, sequences: int, planning_horizon: int, device: str
) -> float:
    """Env steps/s of the model-based baseline planning every action (and one model step per env step), after just
    enough random normalisation episodes for one batch."""
    horizon = gym.spec(task_id).max_episode_steps or 1
    random_episodes = max(1, math.ceil(sizes.batch / horizon))
    config = make_config(
        ModelBasedConfig,
        {
            "hidden_sizes": list(sizes.hidden),
            "batch_size": sizes.batch,
            "buffer_capacity": random_episodes * horizon + steps,
            "statistics_episodes": random_episodes,
            "num_sequences": sequences,
            "planning_horizon": planning_horizon,
        },
    )
    method = ModelBased(task_id, config, seed=0, device=device)
    try:
        while not method.planning:
            method.train(horizon)
        return steps / _seconds(lambda: method.train(steps), 1, torch.device(device))
    finally:
        method.close()


def random_batch(sizes: Sizes, generator: torch.Generator, device: torch.device) -> TensorBatch:
    def normal(*shape: int) -> torch.Tensor:
        return torch.randn(*shape, generator=generator).to(device)

    rows = sizes.batch
    return TensorBatch(
        observation=normal(rows, sizes.observation),
        achieved_goal=normal(rows, sizes.goal),
        desired_goal=normal(rows, sizes.goal),
        action=normal(rows, sizes.action).clamp(-1.0, 1.0),
        reward=normal(rows),
        next_observation=normal(rows, sizes.observation),
        next_achieved_goal=normal(rows, sizes.goal),
        terminal=torch.zeros(rows, device=device),
        strategy=torch.zeros(rows, dtype=torch.int64, device=device),
    )


def learners(sizes: Sizes, low: np.ndarray, high: np.ndarray, device: torch.device) -> tuple[TDMLearner, DDPG]:
    """TDM's learner and a DDPG learner of the same sizes, both at TDM's default settings (no discount)."""
    config = make_config(TDMConfig, {"ddpg": {"hidden_sizes": list(sizes.hidden), "batch_size": sizes.batch}}).ddpg
    assert isinstance(config, DDPGConfig)
    tdm = TDMLearner(
        sizes.observation, sizes.goal, low, high, config, tmax=TMAX, vectorised=True,
        generator=torch.Generator().manual_seed(0), device=device,
    )  # fmt: skip
    ddpg = DDPG(
        sizes.observation, sizes.goal, low, high, config, generator=torch.Generator().manual_seed(0), device=device
    )
    return tdm, ddpg


def matmul_seconds(products: Sequence[Product], repeats: int, device: torch.device) -> float:
    """Seconds per pass of bare ``torch.mm`` over ``products``, on random operands of their shapes and layouts."""
    operands = [product_operands(product, device) for product in products]

    def multiply_all() -> None:
        for left, right in operands:
            torch.mm(left, right)

    multiply_all()
    return _seconds(multiply_all, repeats, device)


def update_speed(
    sizes: Sizes, low: np.ndarray, high: np.ndarray, updates: int, rounds: int, device: torch.device
) -> dict[str, float]:
    """The TDM and DDPG updates of ``sizes``, timed in alternating rounds of ``updates`` updates each (a shared
    machine drifts; alternating exposes both to the same drift), and their matrix products timed bare."""
    tdm, ddpg = learners(sizes, low, high, device)
    generator = torch.Generator().manual_seed(0)
    batches = [random_batch(sizes, generator, device) for _ in range(4)]
    cycle = itertools.count()

    def tdm_update() -> None:
        tdm.update(batches[next(cycle) % len(batches)])

    def ddpg_update() -> None:
        ddpg.update(batches[next(cycle) % len(batches)])

    for update in (tdm_update, ddpg_update):  # first calls allocate (Adam's state, autograd buffers)
        _seconds(update, 5, device)
    times: dict[str, list[float]] = {"tdm": [], "ddpg": []}
    for _ in range(rounds):
        times["tdm"].append(_seconds(tdm_update, updates, device))
        times["ddpg"].append(_seconds(ddpg_update, updates, device))
    result: dict[str, float] = {}
    for name, widths in (("tdm", sizes.tdm_widths()), ("ddpg", sizes.ddpg_widths())):
        products = update_products(*widths, sizes.batch)
        seconds = statistics.median(times[name])
        result[f"{name}_update_ms"] = 1e3 * seconds
        result[f"{name}_gflop"] = flops(products) / 1e9
        result[f"{name}_gflops_per_s"] = flops(products) / seconds / 1e9
        bare = matmul_seconds(products, updates, device)
        result[f"{name}_matmul_ms"] = 1e3 * bare
        result[f"{name}_matmul_gflops_per_s"] = flops(products) / bare / 1e9
    result["measured_ratio"] = statistics.median(t / d for t, d in zip(times["tdm"], times["ddpg"]))
    result["allowed_ratio"] = result["tdm_gflop"] / result["ddpg_gflop"]
    # Where an excess comes from: the products themselves (TDM's narrow per-dimension outputs), or the time outside
    # them, which FLOP counts leave out: TDM's elementwise work (drawing τ, appending it to both batches' states,
    # Q_j = −|f_j − g_j|, the τ = 0 and terminal choice) and its extra autograd nodes, each a fixed cost per call.
    result["matmul_ratio"] = result["tdm_matmul_ms"] / result["ddpg_matmul_ms"]
    for name in ("tdm", "ddpg"):
        result[f"{name}_outside_products_ms"] = result[f"{name}_update_ms"] - result[f"{name}_matmul_ms"]
    return result


def run(args: argparse.Namespace) -> dict[str, Any]:
    torch.set_num_threads(1)
    device = torch.device(args.device)
    hidden, batch = tuple(args.hidden), args.batch
    result: dict[str, Any] = {
        "commit": git_commit(),
        "packages": package_versions(),
        "device": args.device,
        "hidden": list(hidden),
        "batch": batch,
        "tasks": {},
    }
    for task_id in args.task or TASKS:
        sizes, low, high, horizon = task_sizes(task_id, hidden, batch)
        steps = whole_episodes(args.steps, horizon)
        print(
            f"{task_id}: observation {sizes.observation}, goal {sizes.goal}, action {sizes.action}; hidden "
            f"{list(hidden)}, batch {batch}, {args.device}, one torch thread"
        )
        numbers: dict[str, Any] = {"steps": steps}
        for updates_per_step in UPDATES_PER_STEP:
            numbers[f"tdm_i{updates_per_step}_steps_per_s"] = rate = tdm_steps_per_s(
                task_id, sizes, updates_per_step, steps, args.device
            )
            print(f"  TDM, I = {updates_per_step}: {rate:.1f} env steps/s while training ({steps} steps)")
        numbers["mpc_steps_per_s"] = rate = model_based_steps_per_s(
            task_id, sizes, steps, args.sequences, args.planning_horizon, args.device
        )
        print(
            f"  model-based MPC (K = {args.sequences}, H = {args.planning_horizon}): {rate:.1f} env steps/s while "
            f"training ({steps} steps, {1e3 / rate:.1f} ms per step)"
        )
        speed = update_speed(sizes, low, high, args.updates, args.rounds, device)
        numbers.update(speed)
        for name, label in (("tdm", "TDM"), ("ddpg", "DDPG")):
            print(
                f"  {label} update: {speed[f'{name}_update_ms']:.3f} ms, {speed[f'{name}_gflop']:.5f} GFLOP, "
                f"{speed[f'{name}_gflops_per_s']:.2f} GFLOP/s vs {speed[f'{name}_matmul_gflops_per_s']:.2f} GFLOP/s "
                "for its layer matmuls alone (forward and backward)"
            )
        numbers["verdict"] = verdict(speed["measured_ratio"], speed["allowed_ratio"])
        print(
            f"  TDM/DDPG time per batch: measured {speed['measured_ratio']:.3f} (median of {args.rounds} alternating "
            f"rounds of {args.updates} updates), allowed {speed['allowed_ratio']:.3f} (TDM's FLOPs / DDPG's): "
            f"{numbers['verdict']} (their layer matmuls alone: {speed['matmul_ratio']:.3f}; time outside the "
            f"matmuls: TDM {speed['tdm_outside_products_ms']:.3f} ms, DDPG {speed['ddpg_outside_products_ms']:.3f} ms)"
        )
        result["tasks"][task_id] = numbers
    return result


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--steps",
        type=int,
        default=300,
        help="timed env steps per method and task, rounded up to whole episodes (default 300)",
    )
    parser.add_argument("--updates", type=int, default=200, help="timed updates per round and learner (default 200)")
    parser.add_argument("--rounds", type=int, default=5, help="alternating TDM/DDPG timing rounds (default 5)")
    parser.add_argument(
        "--hidden", type=int, nargs="+", default=[300, 300], help="hidden layer widths (default 300 300)"
    )
    parser.add_argument("--batch", type=int, default=128, help="batch size of every update (default 128)")
    parser.add_argument("--sequences", type=int, default=512, help="MPC's action sequences K (default 512)")
    parser.add_argument("--planning-horizon", type=int, default=15, help="MPC's planning horizon H (default 15)")
    parser.add_argument("--device", default="cpu", choices=("cpu", "cuda"), help="torch device (default cpu)")
    parser.add_argument(
        "--task",
        action="append",
        default=[],
        choices=TASKS + SMOKE_TASKS,
        metavar="TASK_ID",
        help=f"only this task (one of {', '.join(TASKS + SMOKE_TASKS)}); may repeat",
    )


def check_arguments(parser: argparse.ArgumentParser, args: argparse.Namespace) -> None:
    counts = ("steps", "updates", "rounds", "batch", "sequences", "planning_horizon")
    bad = [name for name in counts if getattr(args, name) < 1] + (["hidden"] if min(args.hidden) < 1 else [])
    if bad:
        parser.error(f"--{', --'.join(name.replace('_', '-') for name in bad)} must be >= 1")
    if args.device == "cuda" and not torch.cuda.is_available():
        parser.error("--device cuda: torch sees no CUDA device here")
