"""Every Chapter 2 deep method trains and is evaluated on every Chapter 2 task's smoke variant (CI plumbing)."""

from __future__ import annotations

import copy
import dataclasses

import goalbench.envs  # noqa: F401  (registers the task ids)
import gymnasium as gym
import numpy as np
import pytest
import torch
from goalbench.baselines.core.replay import TensorBatch
from goalbench.baselines.discern import DISCERNLearner, clipped_log_likelihood_reward
from goalbench.benchmark.interfaces import make_config
from goalbench.benchmark.registry import load_method, protocol_for

TASKS = ["Box2D", "AntFullState", "SawyerPush", "FetchPush", "FetchPushFixedGoal", "SawyerWindow", "SawyerFaucet"]
METHODS = {
    "odac": {"model_hidden_sizes": [16, 16]},
    "her": {"success_threshold": 0.1},
    "sac-oracle": {},
    "uvd": {},
    "discern": {"num_decoys": 4},
    "dyna": {"model_hidden_sizes": [16, 16]},
}


def critic_batch(learner, batch: TensorBatch) -> TensorBatch:
    """The batch the critic is trained on: Dyna's mixes in model transitions, DISCERN's carries its discriminator's
    reward (baselines/dyna.py, baselines/discern.py)."""
    if isinstance(learner, DISCERNLearner):
        return dataclasses.replace(batch, reward=clipped_log_likelihood_reward(learner.logits(batch)))
    return learner.critic_batch(batch) if hasattr(learner, "critic_batch") else batch


@pytest.mark.parametrize("method", sorted(METHODS))
@pytest.mark.parametrize("task", TASKS)
def test_method_trains_and_is_evaluated_on_the_smoke_task(method, task):
    task_id = f"goalbench/{task}-smoke-v1"
    horizon = gym.spec(task_id).max_episode_steps
    cls = load_method(method)
    config = make_config(
        cls.config_class,
        {
            "warmup_steps": horizon,
            "buffer_capacity": 10 * horizon,
            "sac": {"hidden_sizes": [16, 16], "batch_size": 8},
            **METHODS[method],
        },
    )
    agent = cls(task_id, config, seed=0)
    diagnostics = agent.train(2 * horizon)  # one random warm-up episode, then one learning episode
    assert agent.progress == 2 * horizon
    assert all(np.isfinite(value) for value in diagnostics.values())
    # The update's critic loss is Σ_i mean (Q_i(s, a, g) − y)², y the learner's TD target, on the batch it trains on.
    batch = agent.buffer.sample(64, np.random.default_rng(0)).to_torch("cpu")
    learner = copy.deepcopy(agent.learner)  # td_target draws a′ and moves ODAC's normaliser: on a copy
    with torch.no_grad():
        trained_on = critic_batch(learner, batch)
        target, _ = learner.td_target(trained_on, learner.log_alpha.exp())
        q = learner.critic(trained_on.observation, trained_on.desired_goal, trained_on.action)
    expected = (q - target).square().mean(dim=1).sum().item()
    assert agent.learner.update(batch)["critic_loss"] == pytest.approx(expected, rel=1e-6)
    metrics = protocol_for(task_id).evaluate(agent).metrics
    assert np.isfinite(metrics["final_distance"]) and np.isfinite(metrics["normalised_final_distance"])
