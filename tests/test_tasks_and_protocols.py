"""Contract tests every registered task and every evaluation protocol must pass (new tasks included)."""

from __future__ import annotations

import importlib
import json
from pathlib import Path

import goalbench.envs
import gymnasium as gym
import numpy as np
import pytest
from goalbench.benchmark.freeze import frozen_record
from goalbench.benchmark.protocol import ProtocolHashMismatch
from goalbench.benchmark.registry import PROTOCOLS, protocol_class, protocol_for
from goalbench.envs.core import OBSERVATION_KEYS

TASK_IDS = goalbench.envs.task_ids()
# Every registered id's entry point, kwargs, episode limit and protocol class, as registered at 93d8baf: a task table
# that is restructured must register the same envs and key them to the same evaluators.
PINNED_REGISTRY = json.loads((Path(__file__).parent / "task_registry.json").read_text())


def test_every_id_registers_the_pinned_entry_point_kwargs_horizon_and_protocol():
    registered = {}
    for task_id in TASK_IDS:
        spec, protocol = gym.spec(task_id), protocol_class(task_id)
        registered[task_id] = {
            "entry_point": spec.entry_point,
            "kwargs": json.loads(json.dumps(spec.kwargs)),  # tuples as the pinned JSON lists
            "max_episode_steps": spec.max_episode_steps,
            "protocol": f"{protocol.__module__}:{protocol.__qualname__}",
        }
    assert registered == PINNED_REGISTRY


def test_every_task_has_a_smoke_variant_and_a_protocol():
    full = goalbench.envs.task_ids(include_smoke=False)
    assert full, "no tasks registered"
    for task_id in full:
        name, version = task_id.rsplit("-", 1)
        smoke = f"{name}-smoke-{version}"
        assert smoke in TASK_IDS
        assert gym.spec(smoke).max_episode_steps < gym.spec(task_id).max_episode_steps
    assert set(TASK_IDS) == set(PROTOCOLS)


def _rollout(task_id: str, seed: int, steps: int):
    env = gym.make(task_id)
    env.action_space.seed(seed)
    observation, _ = env.reset(seed=seed)
    trace = [np.concatenate([observation[k].ravel() for k in OBSERVATION_KEYS])]
    for _ in range(steps):
        observation, reward, terminated, truncated, _ = env.step(env.action_space.sample())
        trace.append(np.concatenate([observation[k].ravel() for k in OBSERVATION_KEYS] + [[reward]]))
        if terminated or truncated:
            observation, _ = env.reset()
    return trace


@pytest.mark.parametrize("task_id", TASK_IDS)
def test_task_is_deterministic_under_seeding(task_id):
    first, second = _rollout(task_id, 7, 25), _rollout(task_id, 7, 25)
    assert all(np.array_equal(a, b) for a, b in zip(first, second, strict=True))
    other = _rollout(task_id, 8, 25)
    assert not all(np.array_equal(a, b) for a, b in zip(first, other, strict=True))


@pytest.mark.parametrize("task_id", TASK_IDS)
def test_batched_goal_utilities(task_id):
    task = gym.make(task_id).unwrapped
    rng = np.random.default_rng(0)
    shape = task.observation_space["desired_goal"].shape
    n = 20 if len(shape) > 1 else 1000  # image goals are rendered one by one
    goals = task.sample_goals(n, rng)
    assert goals.shape == (n, *shape)
    achieved = task.sample_goals(n, rng)
    rewards = task.compute_reward(achieved, goals, {})
    assert rewards.shape == (n,)
    looped = np.array([task.compute_reward(a, g, {}) for a, g in zip(achieved[:20], goals[:20], strict=True)])
    assert np.allclose(rewards[:20], looped)
    assert task.compute_terminated(achieved, goals, {}).shape == (n,)
    assert task.compute_truncated(achieved, goals, {}).shape == (n,)
    batched = (10, n // 10, *shape)
    assert task.compute_reward(achieved.reshape(batched), goals.reshape(batched), {}).shape == (10, n // 10)


@pytest.mark.parametrize("task_id", sorted(PROTOCOLS))
def test_protocol_cases_match_their_frozen_hash(task_id):
    protocol = protocol_for(task_id)
    protocol.verify()
    assert protocol.content_hash() == protocol_for(task_id).content_hash()
    path, record = frozen_record(task_id)
    assert path.exists(), f"run python -m goalbench.benchmark.freeze for {task_id}"


def test_a_drifted_protocol_is_refused(monkeypatch):
    protocol = protocol_for("goalbench/Box2DGrid-v1")
    monkeypatch.setattr(type(protocol), "parameters", lambda self: {"episodes": 1})
    with pytest.raises(ProtocolHashMismatch, match="needs a new version"):
        protocol.verify()


@pytest.mark.parametrize(
    ("module", "old", "new"),
    [
        ("fetch_push", "FetchPushTask", "FetchPushEnv"),
        ("fetch_reach", "FetchReachTask", "FetchReachEnv"),
        ("fetch_pick_and_place", "FetchPickAndPlaceTask", "FetchPickAndPlaceEnv"),
        ("ant_maze", "AntMazeEnv", "AntLabyrinthEnv"),
        ("metaworld_articulated", "MetaWorldArticulatedTask", "MetaWorldArticulatedEnv"),
    ],
)
def test_renamed_env_classes_keep_their_old_names_for_one_release(module, old, new):
    namespace = importlib.import_module(f"goalbench.envs.{module}")
    with pytest.warns(DeprecationWarning, match=f"{old} is deprecated.*use {new}"):
        assert getattr(namespace, old) is getattr(namespace, new)
    with pytest.raises(AttributeError):
        namespace.NoSuchClass  # noqa: B018
