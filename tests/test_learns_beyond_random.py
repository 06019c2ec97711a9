"""Every goal-reaching deep method learns a policy that beats random actions on a cheap task, by a measured margin.

The other tests of these methods check their equations and that their losses move; this one checks that the whole
method (exploration, relabelling, its own reward, updates, the evaluation agent) adds up to a goal-reaching policy.
Each case trains one method at one fixed seed on the 2-D reach of RIG's Visual Reacher (thesis §3.1.2; its state
version for the state methods, its 48 px images for the image methods; horizon 15), evaluates it with the task's
fixed evaluator, and compares its final distance to the goal with uniform random actions on the same test goals.

Why this task: a straight-at-the-goal policy ends 0.0001 m from the goals of the smoke protocol, standing still
0.185 m and random actions 0.165-0.189 m (three action seeds), so a policy that learned anything is clearly apart
from one that did not, in a few hundred updates. The configs are small and short-sighted (γ = 0.8: the optimal
reach is greedy), the same SAC settings for every SAC-based method. The measured numbers, over seeds 1, 2 and 3,
are beside each case's margin; the margin is at most about two thirds of the smallest measured gap (RIG's:
three quarters, see there).

Left out: the tabular methods (``tabular-odac``, ``skewfit-idealised``: their own tests already compare with random
behaviour), the Skew-Fit variants that only change its goal proposal or add a reward bonus, L&R and DSAE (Fig 3.3's
representation baselines) and the VAE-only study (no agent). Two methods did not beat random by a margin within
this file's budget (about a minute), so they have no case rather than one that could not pass. Final distances at
seeds 1 / 2 / 3, random actions 0.176 m:

* Skew-Fit (900 steps, the SAC above, a VAE round every 150 steps, skew from step 300): with Table C.4's α = −1,
  p_skewed collapses onto one or two stored states (effective sample size 1.0-2.3 of 960 rows: this β = 0.01 VAE's
  log q̂ spreads over 32 nats (s.d.; re-estimation noise 1.3), so q̂^−1 is a point mass), and every goal and VAE
  batch is that state: 0.156 / 0.174 / 0.232 from an untrained VAE (β = 1: 14 nats, still one state; 0.298 at
  seed 1). With α = −0.1 the skew is too weak to leave the start's edge of the box (the goals' mean y 0.56-0.58 m
  in a 0.55-0.75 m box; the test goals are uniform):
  0.138 / 0.153 / 0.265. With no skew (α = 0, uniform buffer goals), 0.116 / 0.191 / 0.179: within this budget a
  VAE trained from scratch on the buffer's images fails with or without the skew. With α = −0.1, RIG's pretrained
  VAE and the prior as goal source (Table C.4's Pusher choice): 0.105 / 0.121 / 0.190 (TD3 as RIG's, seed 3:
  0.137, no better than RIG with a frozen actor, 0.133).
* HER on pixels (600 steps, TD3 with [8, 16, 16] convolutions, [64, 64] heads, batch 64, γ = 0.8, rewards ×0.1,
  one update a step): 0.298 / 0.298 / 0.298, every test episode in one corner. The actor's own image encoder
  drifts until its output no longer depends on the images (pre-tanh means 31 / −22, s.d. 0.4 over a batch, at 450
  steps, seed 1; the untrained policy ends 0.197 m away); with actor lr 1e-4, 0.287 (seed 1); RIG's convolutions
  and unscaled rewards, 0.298 (seed 1).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pytest
from goalbench.benchmark.registry import protocol_for
from helpers import build
from policies import PolicyMethod, random_actions
from rendering import requires_gl

STATE_TASK = "goalbench/SawyerReachXY-smoke-v1"
IMAGE_TASK = "goalbench/VisualReacher-smoke-v1"  # the same scene and test goals, seen as 48 px images
SEED = 1
RANDOM_ACTION_SEEDS = (0, 1, 2)  # final distances 0.165, 0.189, 0.174 m on both tasks: their mean is compared

# SAC for every SAC-based method: small networks, a large batch (cheap here, and steadier), fast learning rates,
# τ = 0.01, γ = 0.8, rewards in metres scaled ×10, α starting at 0.1 (α = 1 would drown rewards of a few cm).
SAC = {
    "hidden_sizes": [64, 64],
    "batch_size": 256,
    "tau": 0.01,
    "gamma": 0.8,
    "reward_scale": 10,
    "initial_alpha": 0.1,
    "actor_lr": 3e-3,
    "critic_lr": 3e-3,
}
STATE = {"warmup_steps": 150, "buffer_capacity": 3_000, "sac": SAC}
# ODAC's and Dyna's learned models bound log b to ±2 by default (b ≥ 0.14, for Box 2D's units); the hand moves 2 cm a
# step here, so the bound is widened to ±5 (b ≥ 0.007 m) or the model could not tell one step from another.
MODEL = {"model_hidden_sizes": [32, 32], "log_scale_bound": 5.0}
# RIG's TD3 with its defaults otherwise (4 updates a step, OU exploration), small networks and γ = 0.8.
RIG = {
    "pretrain_images": 100,
    "pretrain_batches": 200,
    "vae_batch_size": 32,
    "vae_train_every": 0,
    "prior_images": 100,
    "warmup_steps": 150,
    "buffer_capacity": 3_000,
    "td3": {"hidden_sizes": [64, 64], "batch_size": 128, "gamma": 0.8},
}


@dataclass(frozen=True)
class Case:
    method: str
    task: str
    steps: int
    margin: float  # metres below random actions' mean final distance (0.176 m) that the trained policy must reach
    config: dict[str, Any] = field(default_factory=dict)
    marks: tuple[Any, ...] = ()


CASES = [
    # Final distance (m) at seeds 1 / 2 / 3: 0.085 / 0.088 / 0.087 (mean 0.087); smallest gap to random 0.088.
    Case("her", STATE_TASK, 900, 0.055, STATE),
    # The oracle's reward on this task is HER's (−distance, through the oracle's own relabelling task): HER's numbers.
    Case("sac-oracle", STATE_TASK, 900, 0.055, STATE),
    # 0.060 / 0.057 / 0.075 (mean 0.064); smallest gap 0.101.
    Case("odac", STATE_TASK, 900, 0.065, {**STATE, **MODEL}),
    # 0.069 / 0.053 / 0.061 (mean 0.061); smallest gap 0.107.
    Case("dyna", STATE_TASK, 900, 0.07, {**STATE, **MODEL, "updates_per_step": 1.0}),
    # 0.127 / 0.088 / 0.066 (mean 0.094); smallest gap 0.049. Its reward only tells the goal from 15 decoys, so it
    # sharpens more slowly than the distance-based rewards.
    Case("discern", STATE_TASK, 1200, 0.03, {**STATE, "embedding_hidden_sizes": [32, 32], "embedding_dim": 8}),
    # 0.085 / 0.097 / 0.087 (mean 0.090); smallest gap 0.079. The critic keeps the collected goals (UVD's default:
    # no relabelling), so it needs more episodes than the relabelling methods.
    Case("uvd", STATE_TASK, 1500, 0.05, {**STATE, "model_hidden_sizes": [32, 32]}),
    # 0.097 / 0.110 / 0.086 (mean 0.098); smallest gap 0.066. RL on the latents of a VAE pretrained on 100 random
    # images (§3.1.2's number for Visual Reacher), not fine-tuned again within this short run. The margin is tighter
    # than two thirds of the gap: with its actor frozen (actor_lr 1e-12) RIG still ends at 0.133 (seed 1), 0.043
    # below random, so the margin must exceed that (0.05: at most 0.126 m; seed 2's 0.110 is the closest pass).
    Case("rig", IMAGE_TASK, 900, 0.05, RIG, marks=(requires_gl,)),
]


_random_distance: dict[str, float] = {}


def random_final_distance(task_id: str) -> float:
    """Mean final distance of uniform random actions over ``RANDOM_ACTION_SEEDS``, on the task's fixed test goals."""
    if task_id not in _random_distance:
        protocol = protocol_for(task_id)
        distances = [
            protocol.evaluate(PolicyMethod(random_actions(2, seed))).metrics["final_distance"]
            for seed in RANDOM_ACTION_SEEDS
        ]
        _random_distance[task_id] = float(np.mean(distances))
    return _random_distance[task_id]


@pytest.mark.parametrize("case", [pytest.param(case, id=case.method, marks=case.marks) for case in CASES])
def test_trained_policy_beats_random_actions(case: Case) -> None:
    method = build(case.method, case.task, case.config, seed=SEED)
    try:
        method.train(case.steps)
        trained = protocol_for(case.task).evaluate(method).metrics["final_distance"]
    finally:
        method.close()
    random = random_final_distance(case.task)
    assert trained <= random - case.margin, (
        f"{case.method} after {case.steps} steps: final distance {trained:.4f} m, random actions {random:.4f} m; "
        f"needs {case.margin} m below random"
    )
