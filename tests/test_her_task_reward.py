"""Fig 4.2's model-free baselines as configurations of HER (baselines/her.py): DDPG on the task's own reward without
relabelling, DDPG-Sparse (HER's sparse reward, no relabelling) and HER (sparse, ``future``), on TDM's tasks.

The buffer recomputes each sampled reward from the goals (``compute_reward(next achieved, goal)``), so what these
check is that each configuration's rewards are the ones it names: the task's own (the Pusher's two-stage shaped
reward, the ℓ1 distances) for relabelled goals too, and −[distance ≥ ε] for the sparse ones.
"""

from __future__ import annotations

import numpy as np
import pytest
from goalbench.baselines.core.replay import Strategy
from goalbench.baselines.her import HER, HERConfig
from goalbench.benchmark.interfaces import make_config
from goalbench.envs.pusher_3dof import shaped_reward

TDM_TASKS = (
    "goalbench/Reacher7Dof-smoke-v1",
    "goalbench/Pusher3Dof-smoke-v1",
    "goalbench/HalfCheetahGoalVelocity-smoke-v1",
    "goalbench/AntGoalPosition-smoke-v1",
    "goalbench/AntGoalPositionVelocity-smoke-v1",
)
TINY = {"learner": "ddpg", "warmup_steps": 1_000, "buffer_capacity": 1_000, "ddpg": {"hidden_sizes": [8, 8]}}


def trained(task_id: str, config: dict) -> HER:
    """HER on ``task_id`` after two random-action episodes (no updates: the buffer is what is checked)."""
    method = HER(task_id, make_config(HERConfig, {**TINY, **config}), seed=0)
    method.train(2 * method.horizon)
    return method


@pytest.mark.parametrize("task_id", TDM_TASKS)
def test_task_reward_is_recomputed_for_relabelled_goals(task_id):
    method = trained(task_id, {"reward": "task", "relabel": {"future": 1.0}})
    batch = method.buffer.sample(256, method.rng)
    assert np.all(batch.strategy == Strategy.FUTURE)
    expected = method.task.compute_reward(batch.next_achieved_goal, batch.desired_goal, None)
    np.testing.assert_allclose(batch.reward, expected, rtol=1e-5, atol=1e-6)
    assert np.ptp(batch.reward) > 0, "relabelled goals must give varied rewards"


def test_ddpg_dense_on_the_pusher_trains_on_the_shaped_reward_of_the_episode_goals():
    method = trained("goalbench/Pusher3Dof-smoke-v1", {"reward": "task", "relabel": {}, "ddpg": {"tau": 0.001}})
    batch = method.buffer.sample(256, method.rng)
    assert np.all(batch.strategy == Strategy.ORIGINAL)  # no relabelling: every goal is an episode's own
    assert len(np.unique(batch.desired_goal, axis=0)) <= 2  # two episodes, one goal each
    np.testing.assert_allclose(
        batch.reward, shaped_reward(batch.next_achieved_goal, batch.desired_goal), rtol=1e-5, atol=1e-6
    )
    # The shaped reward is not the negative goal distance that reward = "dense" is.
    assert not np.allclose(
        batch.reward, -method.task.goal_distance(batch.next_achieved_goal, batch.desired_goal)["distance"]
    )


@pytest.mark.parametrize("relabel", [{}, {"future": 0.8}], ids=["ddpg-sparse", "her"])
@pytest.mark.parametrize("threshold", [0.5, "task"])  # "task": the ant's own success distance, 0.5
def test_sparse_reward_is_minus_one_unless_within_epsilon(relabel, threshold):
    epsilon = 0.5
    method = trained("goalbench/AntGoalPosition-smoke-v1", {"success_threshold": threshold, "relabel": relabel})
    batch = method.buffer.sample(512, method.rng)
    assert set(np.unique(batch.reward)) <= {-1.0, 0.0}
    distance = method.task.goal_distance(batch.next_achieved_goal, batch.desired_goal)["distance"]
    np.testing.assert_array_equal(batch.reward, -(distance >= epsilon).astype(np.float32))
    if relabel:
        assert np.any(batch.reward == 0.0) and np.any(batch.reward == -1.0)


def test_a_task_reward_takes_no_threshold_and_unknown_rewards_are_named():
    with pytest.raises(ValueError, match="a task reward has none"):
        make_config(HERConfig, {"reward": "task", "success_threshold": 0.1})
    with pytest.raises(ValueError, match="'sparse', 'dense' or 'task'"):
        make_config(HERConfig, {"reward": "shaped"})
    with pytest.raises(ValueError, match="a positive number, 'task' or None, got 'own'"):
        make_config(HERConfig, {"success_threshold": "own"})
    with pytest.raises(ValueError, match="needs a task with a success_distance; goalbench/Box2D-smoke-v1 has none"):
        trained("goalbench/Box2D-smoke-v1", {"success_threshold": "task", "warmup_steps": 10})
