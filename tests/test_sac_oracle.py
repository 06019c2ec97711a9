"""The SAC oracle: Meta-World's benchmark reward on Window and Faucet (stored, never relabelled), distance elsewhere."""

from __future__ import annotations

import numpy as np
import pytest
from goalbench.baselines.core.replay import RelabelConfig, StoredRewardReplayBuffer
from goalbench.baselines.sac_oracle import SACOracle, SACOracleConfig
from goalbench.benchmark.interfaces import make_config
from goalbench.envs.box2d import Box2DEnv

SMALL = {"warmup_steps": 60, "buffer_capacity": 600, "sac": {"hidden_sizes": [16, 16], "batch_size": 16}}


def oracle(task: str, **overrides) -> SACOracle:
    return SACOracle(task, make_config(SACOracleConfig, {**SMALL, **overrides}), seed=0)


def test_on_window_the_oracle_trains_on_the_benchmark_reward_it_received_without_relabelling():
    method = oracle("goalbench/SawyerWindow-smoke-v1")
    assert method.uses_benchmark_reward and isinstance(method.buffer, StoredRewardReplayBuffer)
    received = []
    step = method.env.step

    def recording_step(action):
        result = step(action)
        received.append(result[4]["benchmark_reward"])
        return result

    method.env.step = recording_step
    method.train(30)
    received = np.array(received, dtype=np.float32)
    assert np.ptp(received) > 0  # the benchmark reward varies along the episode, so the check can fail
    np.testing.assert_array_equal(method.buffer._rewards[0, :30], received)
    batch = method.buffer.sample(64, np.random.default_rng(1))
    assert set(batch.strategy.tolist()) == {0}  # original goals only
    rows = batch.action[:, None, :] == method.buffer._actions[0][None]
    step = np.flatnonzero(rows.all(axis=-1)[0])[0]
    assert batch.reward[0] == method.buffer._rewards[0, step]


def test_distance_reward_and_non_metaworld_tasks_keep_her_relabelling():
    assert not oracle("goalbench/SawyerWindow-smoke-v1", reward="distance").uses_benchmark_reward
    box = oracle("goalbench/Box2D-smoke-v1")
    assert not box.uses_benchmark_reward and box.buffer.relabel.future == pytest.approx(0.8)
    with pytest.raises(ValueError, match="reward must be 'thesis' or 'distance'"):
        make_config(SACOracleConfig, {"reward": "dense"})


def _buffer(relabel: RelabelConfig | None = None) -> StoredRewardReplayBuffer:
    relabel = relabel or RelabelConfig()
    return StoredRewardReplayBuffer.for_task(Box2DEnv(max_episode_steps=3), capacity=6, relabel=relabel)


def _episode(offset: float) -> dict[str, np.ndarray]:
    states = np.arange(8, dtype=np.float32).reshape(4, 2) + offset
    return {"observation": states, "achieved_goal": states, "desired_goal": np.zeros((4, 2), np.float32)}


def test_stored_reward_buffer_refuses_relabelling_and_missing_or_misshaped_rewards():
    with pytest.raises(ValueError, match="relabelling must be off.*future"):
        _buffer(RelabelConfig.her(4))
    buffer = _buffer()
    with pytest.raises(ValueError, match="pass rewards"):
        buffer.add_episode(_episode(0), np.zeros((3, 2)))
    with pytest.raises(ValueError, match="3 finite values"):
        buffer.add_episode(_episode(0), np.zeros((3, 2)), [1.0, 2.0])
    assert len(buffer) == 0


def test_stored_rewards_follow_their_transitions_through_fifo_and_checkpoints():
    buffer = _buffer()  # 2 slots of 3 steps
    for episode in range(3):  # the third overwrites the first
        buffer.add_episode(
            _episode(10 * episode), np.full((3, 2), episode, np.float32), [episode + 0.1 * t for t in range(3)]
        )
    restored = _buffer()
    restored.load_state_dict(buffer.state_dict())
    for source in (buffer, restored):
        batch = source.sample(200, np.random.default_rng(0))
        episode, step = batch.action[:, 0], batch.observation[:, 0] % 10 / 2
        assert set(episode.tolist()) == {1.0, 2.0}
        np.testing.assert_allclose(batch.reward, episode + 0.1 * step, rtol=1e-6)
