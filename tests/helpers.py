"""Scaffolding shared by the tests: small configs and a one-line way to build a method with them, state comparisons,
and the checks that several task tests run on their own task.

pytest puts ``tests/`` on ``sys.path`` (rootdir-relative imports, no ``__init__.py``), so test files import this
module as ``from helpers import ...``, as they import ``rendering`` and ``policies``.
"""

from __future__ import annotations

import re
from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from goalbench.benchmark.interfaces import Method, make_config
from goalbench.benchmark.registry import load_method, protocol_for
from goalbench.envs.core import OBSERVATION_KEYS
from goalbench.envs.sawyer_reach import HAND_HIGH, HAND_LOW
from policies import PolicyMethod

# The Skew-Fit family on 48 px Visual Reacher (horizon 15, 16 stored states per episode): VAE rounds every two
# episodes from step 30, skewing from step 30, 32-unit SAC networks. The tests add what their method needs.
SKEWFIT_SMALL: dict[str, Any] = {
    "vae_batch_size": 16,
    "warmup_steps": 30,
    "vae_train_every": 30,
    "vae_initial_train_batches": 5,
    "vae_train_batches": 3,
    "prior_images": 40,
    "buffer_capacity": 600,
    "start_skew_steps": 30,
    "sac": {"hidden_sizes": [32, 32], "batch_size": 32},
}

# State Skew-Fit and the goal-proposal baselines built on it, on the Ant labyrinth smoke task (horizon 50): a VAE
# round every episode from step 50, skewing from step 100, 4 latents, 32-unit networks.
SKEWFIT_STATE_TASK = "goalbench/AntLabyrinth-smoke-v1"
SKEWFIT_STATE_SMALL: dict[str, Any] = {
    "warmup_steps": 50,
    "buffer_capacity": 2_000,
    "vae_train_every": 50,
    "start_skew_steps": 100,
    "vae_initial_train_batches": 10,
    "vae_train_batches": 5,
    "vae_batch_size": 32,
    "vae_hidden_sizes": [32, 32],
    "num_latents": 4,
    "sac": {"hidden_sizes": [32, 32], "batch_size": 32},
}
# An unbalanced buffer of labyrinth goals (fill_unbalanced): a dense cluster around the start, a sparse far room.
DENSE_CENTRE, SPARSE_LOW, SPARSE_HIGH = np.array([-10.0, 10.0]), np.array([6.0, -14.0]), np.array([14.0, -6.0])


def run_row(**fields: Any) -> dict[str, Any]:
    """The fields of a results-store run row (``Store.ensure_run`` less ``run_id``): ``fields``, and placeholders for
    those a test does not name (spec fig-x, variant a, method m:M, task goalbench/T-v1, seed 0, quick, no config,
    budget 2)."""
    defaults = {"spec_id": "fig-x", "variant": "a", "method": "m:M", "task": "goalbench/T-v1", "seed": 0}
    return {**defaults, "scale": "quick", "config": {}, "budget": 2, **fields}


def ensure_run(store: Any, run_id: str, **fields: Any) -> Any:
    """``store.ensure_run`` of a :func:`run_row`."""
    return store.ensure_run(run_id=run_id, **run_row(**fields))


def build(method: str | type[Method], task_id: str, config: dict[str, Any], *, seed: int = 0) -> Method:
    """A method (registry name or class) on ``task_id`` with ``config`` merged onto its defaults."""
    cls = load_method(method) if isinstance(method, str) else method
    return cls(task_id, make_config(cls.config_class, config), seed=seed)


def assert_same_state(actual: Any, expected: Any, path: str = "state") -> None:
    """Two state trees (dicts, sequences, arrays, tensors, scalars) are equal bit for bit, NaNs included; the
    message names the first differing entry."""
    if isinstance(expected, dict):
        assert isinstance(actual, dict) and list(actual) == list(expected), (path, sorted(actual), sorted(expected))
        for key in expected:
            assert_same_state(actual[key], expected[key], f"{path}[{key!r}]")
    elif isinstance(expected, list | tuple):
        assert type(actual) is type(expected) and len(actual) == len(expected), path
        for index, (a, b) in enumerate(zip(actual, expected)):
            assert_same_state(a, b, f"{path}[{index}]")
    elif isinstance(expected, torch.Tensor):
        assert isinstance(actual, torch.Tensor) and actual.dtype == expected.dtype, path
        assert actual.shape == expected.shape and torch.equal(actual.nan_to_num(), expected.nan_to_num()), path
        assert torch.equal(actual.isnan(), expected.isnan()), path
    elif isinstance(expected, np.ndarray):
        assert isinstance(actual, np.ndarray) and actual.dtype == expected.dtype, path
        equal_nan = expected.dtype.kind in "fc"
        assert np.array_equal(actual, expected, equal_nan=equal_nan), path
    elif isinstance(expected, float) and np.isnan(expected):
        assert isinstance(actual, float) and np.isnan(actual), path
    else:
        assert actual == expected, (path, actual, expected)


def evaluate_on_visual_reacher(task_id: str, method: Method) -> dict[str, float]:
    """The Sawyer Reach evaluator's metrics for ``method``, checked to mean something: the final distance is
    finite and within the hand box's diagonal (0.45 m, the largest distance between a goal and the hand, which
    the task keeps in the box), and differs from where an agent sending zero actions ends on the same goals:
    the method's actions reach the arm."""
    protocol = protocol_for(task_id)
    metrics = protocol.evaluate(method).metrics
    standing_still = protocol.evaluate(PolicyMethod(lambda observation: np.zeros(2))).metrics["final_distance"]
    assert 0.0 <= metrics["final_distance"] <= float(np.linalg.norm(HAND_HIGH - HAND_LOW)), metrics
    assert abs(metrics["final_distance"] - standing_still) > 1e-4, (metrics, standing_still)
    return metrics


def straight_and_resumed(make: Callable[[], Any], steps: int) -> tuple[Any, Any, dict, dict]:
    """A method (``make()``, seeded) trained ``2 * steps`` straight, and one resumed from the state of another's first
    ``steps`` and trained ``steps``: both, with the diagnostics of their last ``steps``."""
    straight = make()
    straight.train(steps)
    straight_tail = straight.train(steps)
    interrupted = make()
    interrupted.train(steps)
    resumed = make()
    resumed.load_state_dict(interrupted.state_dict())
    return straight, resumed, straight_tail, resumed.train(steps)


def assert_resume_equals_uninterrupted(make: Callable[[], Any], steps: int) -> tuple[Any, Any]:
    """A Skew-Fit-family method trained after a resume ends as one trained straight (:func:`straight_and_resumed`):
    the same diagnostics (all but the wall-time share ``skew_time_share``), actor and VAE parameters and stored
    observations, bit for bit. Returns (straight, resumed) for the method's own parts."""
    straight, resumed, expected, diagnostics = straight_and_resumed(make, steps)
    assert {key: value for key, value in diagnostics.items() if key != "skew_time_share"} == {
        key: value for key, value in expected.items() if key != "skew_time_share"
    }
    for a, b in zip(
        [*straight.learner.actor.parameters(), *straight.vae.parameters()],
        [*resumed.learner.actor.parameters(), *resumed.vae.parameters()],
        strict=True,
    ):
        torch.testing.assert_close(a, b, rtol=0, atol=0)
    np.testing.assert_array_equal(straight.buffer._observations, resumed.buffer._observations)
    return straight, resumed


def fill_unbalanced(method: Any, rng: np.random.Generator) -> None:
    """Ten episodes of labyrinth goals in ``method.buffer``: nine packed around the start, one spread over a far room
    (a tenth of the goals), so that the start is over-represented."""
    horizon = method.horizon
    for episode in range(10):
        if episode < 9:
            goals = DENSE_CENTRE + 0.5 * rng.standard_normal((horizon + 1, 2))
        else:
            goals = rng.uniform(SPARSE_LOW, SPARSE_HIGH, size=(horizon + 1, 2))
        rows = {
            "observation": np.zeros((horizon + 1, 29)),
            "achieved_goal": goals,
            "desired_goal": np.zeros((horizon + 1, 2)),
        }
        method.buffer.add_episode(rows, np.zeros((horizon, 8)))


def in_sparse_room(goals: np.ndarray) -> np.ndarray:
    return np.all((goals >= SPARSE_LOW) & (goals <= SPARSE_HIGH), axis=1)


def assert_renders_rgb_array(task_id: str, width: int, height: int) -> None:
    """The task renders a (height, width, 3) uint8 image that is not blank in ``rgb_array`` mode, and nothing
    without a render mode."""
    task = gym.make(task_id, render_mode="rgb_array", width=width, height=height).unwrapped
    task.reset(seed=0)
    image = task.render()
    assert image.shape == (height, width, 3) and image.dtype == np.uint8 and image.std() > 0
    task.close()
    assert gym.make(task_id).unwrapped.render() is None


def assert_fetch_spaces_and_truncation(task_id: str, horizon: int) -> None:
    """A Fetch task keeps the inner env's spaces (25-D observation, 3-D goals, 4-D action), is registered with
    ``horizon``, never terminates and truncates at the horizon."""
    env = gym.make(task_id)
    task = env.unwrapped
    assert env.spec is not None and env.spec.max_episode_steps == horizon and task.max_episode_steps == horizon
    assert {k: s.shape for k, s in env.observation_space.spaces.items()} == {
        "observation": (25,),
        "achieved_goal": (3,),
        "desired_goal": (3,),
    }
    assert env.action_space.shape == (4,)
    task.reset(seed=0)
    flags = [task.step(np.zeros(4, dtype=np.float32))[2:4] for _ in range(horizon)]
    assert flags == [(False, False)] * (horizon - 1) + [(False, True)]


def assert_sparse_reward_of_the_inner_env(task: Any, inner: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A Fetch task's vectorised reward on 200 of its goals and achieved goals around them (both sides of the 5 cm
    threshold) takes both sparse values, 0 and −1, and equals the inner env's. Returns (achieved, goals, rewards)."""
    rng = np.random.default_rng(1)
    goals = task.sample_goals(200, rng)
    achieved = goals + rng.normal(scale=0.04, size=goals.shape)
    rewards = task.compute_reward(achieved, goals, {})
    assert set(np.unique(rewards)) == {-1.0, 0.0}
    np.testing.assert_array_equal(rewards, inner.compute_reward(achieved, goals, {}))
    return achieved, goals, rewards


def observation_rows(
    env: Any, seed: int, policy: Callable[[dict[str, np.ndarray]], np.ndarray], steps: int, options: Any = None
) -> list[np.ndarray]:
    """A seeded episode of ``steps`` steps as rows: the reset's observation (every key, flattened), then each step's
    with its reward."""
    observation, _ = env.reset(seed=seed, options=options)
    rows = [np.concatenate([observation[k] for k in OBSERVATION_KEYS])]
    for _ in range(steps):
        observation, reward, *_ = env.step(policy(observation))
        rows.append(np.concatenate([observation[k] for k in OBSERVATION_KEYS] + [[reward]]))
    return rows


def assert_steps_equal_the_inner_env(task_id: str, inner_id: str) -> None:
    """A wrapped Fetch task steps as the Gymnasium-Robotics env ``inner_id`` it wraps, unchanged, and is seeded: 30
    random actions from the same seed give the same observations and rewards, another seed another start."""
    actions = np.random.default_rng(0).uniform(-1, 1, size=(30, 4)).astype(np.float32)

    def trace(env: Any, seed: int) -> list[np.ndarray]:
        replay = iter(actions)
        return observation_rows(env, seed, lambda observation: next(replay), len(actions))

    first, second = trace(gym.make(task_id).unwrapped, 3), trace(gym.make(task_id).unwrapped, 3)
    assert all(np.array_equal(a, b) for a, b in zip(first, second, strict=True))
    assert not np.array_equal(first[0], trace(gym.make(task_id).unwrapped, 4)[0])
    assert all(np.array_equal(a, b) for a, b in zip(first, trace(gym.make(inner_id).unwrapped, 3), strict=True))


def assert_each_refused(cases: list[tuple[str, Callable[[], object]]]) -> None:
    """Each call raises a ValueError whose message matches its pattern (``re.search``, as ``pytest.raises``)."""
    for pattern, call in cases:
        try:
            call()
        except ValueError as error:
            assert re.search(pattern, str(error)), f"{pattern!r} not in the error {str(error)!r}"
        else:
            raise AssertionError(f"no ValueError matching {pattern!r}")


def offline_dataset(name: str) -> None:
    """Make an offline dataset recipe's data in this test process's Minari root (conftest.py's) unless it is there."""
    from goalbench.benchmark import offline_data

    if not (offline_data.dataset_path(offline_data.recipe_for(name)) / offline_data.SIDECAR).is_file():
        offline_data.create(name)
