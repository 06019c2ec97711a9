"""Scaffolding shared by the method tests: small configs and a one-line way to build a method with them.

pytest puts ``tests/`` on ``sys.path`` (rootdir-relative imports, no ``__init__.py``), so test files import this
module as ``from helpers import ...``, as they import ``rendering`` and ``policies``.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch
from goalbench.benchmark.interfaces import Method, make_config
from goalbench.benchmark.registry import load_method, protocol_for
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
