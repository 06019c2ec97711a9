"""Every Chapter 2 deep method trains and is evaluated on every Chapter 2 task's smoke variant (CI plumbing)."""

from __future__ import annotations

import goalbench.envs  # noqa: F401  (registers the task ids)
import gymnasium as gym
import numpy as np
import pytest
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
    assert agent.progress == 2 * horizon and diagnostics["critic_loss"] >= 0.0
    assert all(np.isfinite(value) for value in diagnostics.values())
    metrics = protocol_for(task_id).evaluate(agent).metrics
    assert np.isfinite(metrics["final_distance"]) and np.isfinite(metrics["normalised_final_distance"])
