"""``goalbench-bench disco``: DisCo RL's speed (thesis §5.1) on Flat World, IKEA shelves + pole and the PyBullet
Sawyer box + blocks, in one run.

    goalbench-bench disco [--steps 500] [--batch 256] [--hidden 256 256]

Flat World's, IKEA's and the Sawyer's env steps/s through Gymnasium (one environment, random actions), the Sawyer's
48 × 48 frames/s (PyBullet's TinyRenderer, the image version's size); Flat World's batched
(``step_states`` on ``--states`` states at once, the rule the relabelling and the evaluator's cases use); env steps/s
while Conditional DisCo trains on Flat World (one SAC update per step at ``--hidden`` and ``--batch``; the spec's
quick scale uses [256, 256] and 256, Table E.3 [400, 300] and 2048); and the seconds of the DisCo reward on one batch
of ``--reward-batch`` states and contexts, for the conditional Gaussians and for the GMM. The image Sawyer (Fig 5.4
right): its env steps/s through Gymnasium (each step renders the 48 px observation) and env steps/s while the
latent-variable DisCo trains on it (every frame encoded, one SAC update per step; its VAE pretrained beforehand on
``--vae-images`` frames for one epoch, untimed: the rate does not depend on how well the VAE fits).
"""

from __future__ import annotations

import argparse
import time
from typing import Any

import gymnasium as gym
import numpy as np
import torch

from ..baselines.disco import DisCo, DisCoConfig, fit_contexts
from ..baselines.disco_latent import DisCoLatent
from ..benchmark.interfaces import make_config
from ..envs.flat_world import STATE_DIM, step_states
from .bench_tdm import whole_episodes
from .runner import git_commit, package_versions

TASK = "goalbench/FlatWorld-v1"
IKEA_TASK = "goalbench/IkeaShelves-v1"
SAWYER_TASK = "goalbench/SawyerBoxBlocks-v1"
IMAGE_TASK = "goalbench/SawyerBoxHandImage-v1"
IMAGE_SIZE = 48  # the image version's frames (§5.1.4)
FAMILIES = {
    "conditional": {"family": "conditional", "examples": "flat_world_objects"},
    "mixture": {
        "family": "mixture",
        "examples": "flat_world_gmm",
        "future_fraction": 0.0,
        "distribution_fraction": 0.0,
    },
}


def gym_steps_per_s(steps: int, task: str = TASK) -> float:
    env = gym.make(task)
    try:
        env.reset(seed=0)
        env.action_space.seed(0)
        actions = [env.action_space.sample() for _ in range(steps)]
        start = time.perf_counter()
        for action in actions:
            _, _, terminated, truncated, _ = env.step(action)
            if terminated or truncated:
                env.reset()
        return steps / (time.perf_counter() - start)
    finally:
        env.close()


def frames_per_s(frames: int) -> float:
    """The Sawyer scene's 48 × 48 frames/s (the image version's observations), each after a random step; only the
    renders are timed."""
    env = gym.make(SAWYER_TASK, render_mode="rgb_array", width=IMAGE_SIZE, height=IMAGE_SIZE)
    try:
        env.reset(seed=0)
        env.action_space.seed(0)
        env.render()  # Gymnasium's checker warns on the first render; keep it out of the timing
        rendering = 0.0
        for _ in range(frames):
            env.step(env.action_space.sample())
            start = time.perf_counter()
            env.render()
            rendering += time.perf_counter() - start
        return frames / rendering
    finally:
        env.close()


def batched_steps_per_s(states: int, repeats: int) -> float:
    rng = np.random.default_rng(0)
    batch = rng.uniform(-4.0, 4.0, size=(states, STATE_DIM))
    actions = rng.uniform(-1.0, 1.0, size=(repeats, states, 3))
    start = time.perf_counter()
    for action in actions:
        batch = step_states(batch, action)
    return states * repeats / (time.perf_counter() - start)


def training_steps_per_s(args: argparse.Namespace, method_class: type[DisCo] | type[DisCoLatent] = DisCo) -> float:
    """Env steps/s while ``method_class`` trains, after a random warm-up that fills one batch: Conditional DisCo on
    Flat World, or the latent-variable DisCo on the image Sawyer after its (untimed) VAE pretraining."""
    task = TASK if method_class is DisCo else IMAGE_TASK
    horizon = gym.spec(task).max_episode_steps or 1
    warmup = whole_episodes(args.batch, horizon)
    overrides: dict[str, Any] = {
        "warmup_steps": warmup,
        "sac": {"hidden_sizes": list(args.hidden), "batch_size": args.batch},
    }
    if method_class is DisCoLatent:
        overrides.update(pretrain_images=args.vae_images, pretrain_epochs=1, anneal_epochs=0)
    method = method_class(task, make_config(method_class.config_class, overrides), seed=0, device=args.device)
    try:
        method.train(warmup)
        steps = whole_episodes(args.steps, horizon)
        start = time.perf_counter()
        method.train(steps)
        return steps / (time.perf_counter() - start)
    finally:
        method.close()


def reward_seconds(overrides: dict[str, Any], size: int, repeats: int) -> float:
    """Mean seconds of one batched log-likelihood of ``size`` next states under ``size`` contexts."""
    contexts = fit_contexts(make_config(DisCoConfig, overrides), STATE_DIM)
    rng = np.random.default_rng(0)
    states = rng.uniform(-4.0, 4.0, size=(size, STATE_DIM))
    stored = np.stack(
        [
            contexts.context(anchor, int(i))
            for anchor, i in zip(states[::-1], rng.integers(contexts.components, size=size))
        ]
    )
    contexts.log_likelihood(states, stored)  # warm-up
    start = time.perf_counter()
    for _ in range(repeats):
        contexts.log_likelihood(states, stored)
    return (time.perf_counter() - start) / repeats


def run(args: argparse.Namespace) -> dict[str, Any]:
    torch.set_num_threads(1)
    result: dict[str, Any] = {"commit": git_commit(), "packages": package_versions(), "device": args.device}
    result["gym_steps_per_s"] = rate = gym_steps_per_s(args.raw_steps)
    print(f"{TASK}: {rate:,.0f} env steps/s through Gymnasium ({args.raw_steps} random steps, one environment)")
    result["ikea_gym_steps_per_s"] = rate = gym_steps_per_s(args.raw_steps, IKEA_TASK)
    print(f"{IKEA_TASK}: {rate:,.0f} env steps/s through Gymnasium (the same, collisions checked along each move)")
    result["sawyer_gym_steps_per_s"] = rate = gym_steps_per_s(args.raw_steps, SAWYER_TASK)
    print(f"{SAWYER_TASK}: {rate:,.0f} env steps/s through Gymnasium (PyBullet, 10 physics steps per action)")
    result["sawyer_frames_per_s"] = rate = frames_per_s(args.raw_steps)
    print(f"  {IMAGE_SIZE} x {IMAGE_SIZE} frames: {rate:,.0f} frames/s (TinyRenderer, the renders alone timed)")
    result["batched_steps_per_s"] = rate = batched_steps_per_s(args.states, args.repeats)
    print(f"  batched: {rate:,.0f} state steps/s (step_states on {args.states} states, {args.repeats} times)")
    result["training_steps_per_s"] = rate = training_steps_per_s(args)
    print(
        f"  training Conditional DisCo: {rate:.1f} env steps/s (hidden {list(args.hidden)}, batch {args.batch}, "
        f"one SAC update per step, {args.device}, one torch thread)"
    )
    for family, overrides in FAMILIES.items():
        result[f"reward_ms_{family}"] = ms = 1e3 * reward_seconds(overrides, args.reward_batch, args.repeats)
        print(f"  DisCo reward ({family}, {overrides['examples']}): {ms:.2f} ms per batch of {args.reward_batch}")
    result["image_gym_steps_per_s"] = rate = gym_steps_per_s(args.raw_steps, IMAGE_TASK)
    print(f"{IMAGE_TASK}: {rate:,.0f} env steps/s through Gymnasium (each step renders its 48 x 48 observation)")
    result["latent_training_steps_per_s"] = rate = training_steps_per_s(args, DisCoLatent)
    print(
        f"  training latent DisCo: {rate:.1f} env steps/s (every frame encoded, hidden {list(args.hidden)}, batch "
        f"{args.batch}, one SAC update per step, {args.device}, one torch thread)"
    )
    return result


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--steps", type=int, default=500, help="timed training steps, rounded up to whole episodes (default 500)"
    )
    parser.add_argument("--hidden", type=int, nargs="+", default=[256, 256], help="SAC's widths (default 256 256)")
    parser.add_argument("--batch", type=int, default=256, help="SAC's batch size (default 256)")
    parser.add_argument("--raw-steps", type=int, default=20_000, help="timed Gymnasium steps (default 20000)")
    parser.add_argument("--states", type=int, default=2_048, help="states stepped at once (default 2048)")
    parser.add_argument("--reward-batch", type=int, default=2_048, help="states per reward batch (default 2048)")
    parser.add_argument("--repeats", type=int, default=50, help="timed repeats of the batched parts (default 50)")
    parser.add_argument(
        "--vae-images", type=int, default=1_000, help="frames the latent DisCo's VAE pretrains on (default 1000)"
    )
    parser.add_argument("--device", default="cpu", choices=("cpu", "cuda"), help="torch device (default cpu)")


def check_arguments(parser: argparse.ArgumentParser, args: argparse.Namespace) -> None:
    counts = ("steps", "batch", "raw_steps", "states", "reward_batch", "repeats", "vae_images")
    bad = [name for name in counts if getattr(args, name) < 1] + (["hidden"] if min(args.hidden) < 1 else [])
    if bad:
        parser.error(f"--{', --'.join(name.replace('_', '-') for name in bad)} must be >= 1")
    if args.device == "cuda" and not torch.cuda.is_available():
        parser.error("--device cuda: torch sees no CUDA device here")
