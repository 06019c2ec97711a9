"""TDM (thesis §4.1, App. D.1): its target, its horizon relabelling, its τ countdown, its errors, and that it learns.

The resume contract (a pickled state resumes bit for bit) is checked with every other method's in
``test_resume_contract.py``. The learning test trains on the 2-D reach of RIG's Visual Reacher, state version
(horizon 15), with small networks and DDPG's Polyak 0.99, I = 4 updates per step and tmax = horizon − 1 = 14
(App. D.1.1.4's grid). Final distances at seeds 1 / 2 / 3 after 900 steps: 0.045 / 0.058 / 0.086 m (random actions
0.176 m; smallest gap 0.090 m, the margin is two thirds of it); about 13 s each on one loaded core. With I = 1 the
same config ended 0.17-0.30 m away (a stuck corner at 0.298 m), with I = 4 and no original goals 0.09-0.23 m.
"""

from __future__ import annotations

import time

import numpy as np
import pytest
import torch
from goalbench.baselines.core.replay import TensorBatch
from goalbench.baselines.tdm import TDM, HorizonCountdown, TDMConfig, TDMLearner, with_horizon
from goalbench.benchmark.interfaces import make_config
from goalbench.benchmark.registry import load_method, protocol_for
from policies import PolicyMethod, random_actions

REACH = "goalbench/SawyerReachXY-smoke-v1"  # state 2-D hand XY, goal the same two dimensions, horizon 15
RANDOM_ACTION_SEEDS = (0, 1, 2)  # final distances 0.165, 0.189, 0.174 m
OBSERVATION_DIM, GOAL_DIM, ACTION_DIM, TMAX = 3, 2, 2, 4
LEARNS = {
    "warmup_steps": 150,
    "buffer_capacity": 3_000,
    "updates_per_step": 4,
    "tmax": 14,
    "ddpg": {"hidden_sizes": [64, 64], "actor_lr": 1e-3, "critic_lr": 1e-3, "tau": 0.01},
}
STEPS, MARGIN = 900, 0.06


def learner(*, vectorised: bool = True, reward_scale: float = 1.0, seed: int = 0) -> TDMLearner:
    config = make_config(TDMConfig, {"ddpg": {"hidden_sizes": [16, 16], "reward_scale": reward_scale}}).ddpg
    low, high = -np.ones(ACTION_DIM), np.ones(ACTION_DIM)
    generator = torch.Generator().manual_seed(seed)
    return TDMLearner(
        OBSERVATION_DIM, GOAL_DIM, low, high, config, tmax=TMAX, vectorised=vectorised, generator=generator
    )


def batch(size: int = 64, seed: int = 0) -> TensorBatch:
    generator = torch.Generator().manual_seed(seed)
    normal = lambda *shape: torch.randn(*shape, generator=generator)
    return TensorBatch(
        observation=normal(size, OBSERVATION_DIM),
        achieved_goal=normal(size, GOAL_DIM),
        desired_goal=normal(size, GOAL_DIM),
        action=torch.rand(size, ACTION_DIM, generator=generator) * 2 - 1,
        reward=torch.zeros(size),
        next_observation=normal(size, OBSERVATION_DIM),
        next_achieved_goal=normal(size, GOAL_DIM),
        terminal=torch.zeros(size),
        strategy=torch.zeros(size, dtype=torch.int64),
    )


def test_the_target_at_horizon_zero_is_the_negative_per_dimension_distance():
    tdm, data = learner(reward_scale=2.5), batch()
    horizon = torch.arange(len(data.observation)) % (TMAX + 1)
    target = tdm.targets(data, horizon)
    distance = (data.next_achieved_goal - data.desired_goal).abs()
    final = horizon == 0
    torch.testing.assert_close(target[final], -2.5 * distance[final])
    # τ > 0: the target networks' Q_j one step later, with the target actor's action at τ − 1.
    later = with_horizon(data.next_observation, horizon - 1)[~final]
    goal = data.desired_goal[~final]
    expected = -(tdm.critic_target(later, goal, tdm.actor_target(later, goal)) - goal).abs()
    torch.testing.assert_close(target[~final], expected)


def test_a_terminal_next_state_ends_the_recursion_whatever_the_horizon():
    tdm, data = learner(), batch()
    ended = TensorBatch(**{**data.__dict__, "terminal": torch.ones(len(data.observation))})
    target = tdm.targets(ended, torch.full((len(data.observation),), TMAX))
    torch.testing.assert_close(target, -(data.next_achieved_goal - data.desired_goal).abs())


@pytest.mark.parametrize("vectorised", [True, False])
def test_the_critic_loss_is_per_dimension_or_on_the_sum(vectorised):
    tdm, data = learner(vectorised=vectorised), batch()
    horizon = torch.arange(len(data.observation)) % (TMAX + 1)
    q = tdm.critic.q(with_horizon(data.observation, horizon), data.desired_goal, data.action)
    target = tdm.targets(data, horizon)
    error = (q - target).square().sum(-1) if vectorised else (q.sum(-1) - target.sum(-1)).square()
    diagnostics = tdm.update(data, horizon)
    assert diagnostics["critic_loss"] == pytest.approx(error.mean().item(), rel=1e-5)
    assert diagnostics["q_mean"] == pytest.approx(q.sum(-1).mean().item(), rel=1e-5)  # the mean of Σ_j Q_j


def test_horizon_relabelling_draws_every_tau_in_zero_to_tmax_uniformly():
    tdm = learner()
    horizons = tdm.sample_horizons(50_000)
    counts = torch.bincount(horizons, minlength=TMAX + 1)
    assert len(counts) == TMAX + 1 and int(horizons.min()) == 0
    np.testing.assert_allclose(counts.numpy() / 50_000, 1 / (TMAX + 1), atol=0.01)
    # An update without horizons draws its own: their mean over a large batch is tmax / 2.
    assert tdm.update(batch(4_000))["horizon_mean"] == pytest.approx(TMAX / 2, abs=0.1)


def test_the_horizon_stream_is_part_of_the_state():
    tdm = learner()
    state = tdm.state_dict()
    first = tdm.sample_horizons(100)
    resumed = learner(seed=1)
    resumed.load_state_dict(state)
    assert torch.equal(resumed.sample_horizons(100), first)


@pytest.mark.parametrize(
    ("horizon", "tmax", "expected"),
    [(5, 9, [4, 3, 2, 1, 0]), (7, 2, [0, 2, 1, 0, 2, 1, 0]), (1, 0, [0])],
)
def test_the_countdown_reaches_zero_at_the_last_step_and_cycles(horizon, tmax, expected):
    countdown = HorizonCountdown(horizon, tmax)
    observation = {"observation": np.zeros(2), "desired_goal": np.zeros(2)}
    seen = [countdown.perceive(observation)["observation"][-1] for _ in range(horizon)]
    assert seen == expected


def test_the_agent_counts_down_from_the_evaluators_horizon():
    method = TDM(REACH, make_config(TDMConfig, {"tmax": 3, "ddpg": {"hidden_sizes": [8]}}), seed=0)
    agent = method.agent()
    seen: list[float] = []
    agent._learner.act = lambda observation, goal, **kwargs: seen.append(float(observation[0, -1])) or torch.zeros(1, 2)
    observation, _ = method.env.reset(seed=0)
    with pytest.raises(RuntimeError, match="reset"):
        agent.act(observation)
    agent.reset(observation, 6)
    for _ in range(6):
        agent.act(observation)
    assert seen == [1, 0, 3, 2, 1, 0]
    method.close()


def test_bad_horizons_goals_and_configs_are_refused_with_what_is_valid():
    tdm = learner()
    state = np.zeros((1, OBSERVATION_DIM))
    with pytest.raises(ValueError, match=r"τ must be an integer in \[0, tmax\] = \[0, 4\], got 5"):
        tdm.act(np.append(state, [[TMAX + 1]], axis=1), np.zeros((1, GOAL_DIM)), explore=False)
    with pytest.raises(ValueError, match=r"got -1"):
        tdm.update(batch(4), torch.tensor([0, 1, -1, 2]))
    with pytest.raises(ValueError, match=r"desired_goal, 2 dimensions: expected shape \(B, 2\), got \(1, 3\)"):
        tdm.act(np.append(state, [[0]], axis=1), np.zeros((1, 3)), explore=False)
    with pytest.raises(ValueError, match=r"horizon τ appended: expected shape \(B, 4\), got \(1, 3\)"):
        tdm.act(state, np.zeros((1, GOAL_DIM)), explore=False)
    with pytest.raises(ValueError, match="tmax must be an integer >= 0"):
        make_config(TDMConfig, {"tmax": -1})
    with pytest.raises(ValueError, match="ddpg.gamma must be 1.0"):
        make_config(TDMConfig, {"ddpg": {"gamma": 0.99}})
    with pytest.raises(ValueError, match="horizon must be an integer >= 1, got 0"):
        HorizonCountdown(0, TMAX)


def test_tdm_is_registered():
    assert load_method("tdm") is TDM


def test_trained_tdm_beats_random_actions():
    random = np.mean(
        [
            protocol_for(REACH).evaluate(PolicyMethod(random_actions(2, seed))).metrics["final_distance"]
            for seed in RANDOM_ACTION_SEEDS
        ]
    )
    start = time.perf_counter()
    method = TDM(REACH, make_config(TDMConfig, LEARNS), seed=1)
    try:
        method.train(STEPS)
        trained = protocol_for(REACH).evaluate(method).metrics["final_distance"]
    finally:
        method.close()
    assert trained <= random - MARGIN, (
        f"TDM after {STEPS} steps ({time.perf_counter() - start:.0f} s): final distance {trained:.4f} m, random "
        f"actions {random:.4f} m; needs {MARGIN} m below random"
    )
