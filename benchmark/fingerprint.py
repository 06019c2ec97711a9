"""Physics fingerprints of tasks at run time: is this installation's simulation the one a result came from?

A fingerprint resets a task to a fixed start (env seed 0, a goal from the task's own distribution drawn with
generator seed 0), steps it with a fixed pseudo-random action sequence (a generator seeded by the task id's
sha256) for ``STEPS`` steps (or the task's horizon, where it is shorter), and keeps the ground-truth achieved goal
(``evaluation_state()``, never an image) after the reset and after every step. An image task is fingerprinted
through its state task: the physics, not the rendering. Its ``sha256`` is the hash of those
states rounded to multiples of ``TOLERANCE``.

:func:`compare` decides whether two fingerprints show the same physics: the states must agree within the
tolerance, and each fingerprint's hash must be the hash of its own states (so an edited hash is found out as
well as edited states). The states, not only the hash, decide: a value that lies within floating-point noise of a
rounding boundary can round either way on another machine while the physics is the same.

``tests/test_physics_fingerprints.py`` guards goalbench's own scenes against stored values in the test suite;
this module is what result bundles (``replicate submit`` / ``replicate verify``) record and check.
"""

from __future__ import annotations

import hashlib
from typing import TYPE_CHECKING, Any, cast

import gymnasium as gym
import numpy as np

from .. import envs  # noqa: F401  (registers the goalbench ids)

if TYPE_CHECKING:
    from ..envs.core import GoalTask

FINGERPRINT_VERSION = 1  # bump when the procedure changes: fingerprints of different versions never compare
STEPS = 40
TOLERANCE = 1e-6  # metres / radians: far below any physical effect, above run-to-run floating-point noise
PROCEDURE = (
    f"reset(seed=0, goal=sample_goals(1, default_rng(0))[0]); up to {STEPS} steps (the task's horizon if "
    "shorter) of uniform actions from default_rng(first 8 bytes of sha256(task id)); evaluation_state()"
    f"['achieved_goal'] after the reset and every step; sha256 of the states rounded to {TOLERANCE:g}"
)


def _action(space: gym.Space, rng: np.random.Generator) -> Any:
    if isinstance(space, gym.spaces.Discrete):
        return int(space.start + rng.integers(space.n))
    if isinstance(space, gym.spaces.Box):
        low = np.where(np.isfinite(space.low), space.low, -1.0)
        high = np.where(np.isfinite(space.high), space.high, 1.0)
        return rng.uniform(low, high).astype(space.dtype)
    raise TypeError(f"no fingerprint actions for a {type(space).__name__} action space")


def states_hash(states: Any, tolerance: float = TOLERANCE) -> str:
    """sha256 of ``states`` rounded to multiples of ``tolerance`` (their shape included)."""
    grid = np.rint(np.asarray(states, dtype=np.float64) / tolerance).astype(np.int64)
    return hashlib.sha256(f"{grid.shape}".encode() + grid.tobytes()).hexdigest()


def fingerprint(task_id: str) -> dict[str, Any]:
    """The fingerprint of ``task_id`` on this installation (its procedure: :data:`PROCEDURE`)."""
    outer = gym.make(task_id).unwrapped
    # an image task's physics is its state task's (no rendering); every goalbench task is a GoalTask
    env = cast("GoalTask", getattr(outer, "state_task", outer))
    try:
        env.reset(seed=0, options={"goal": env.sample_goals(1, np.random.default_rng(0))[0]})
        rng = np.random.default_rng(int.from_bytes(hashlib.sha256(task_id.encode()).digest()[:8], "little"))
        steps = min(STEPS, env.max_episode_steps)
        states = [np.asarray(env.evaluation_state()["achieved_goal"], dtype=np.float64)]
        for _ in range(steps):
            env.step(_action(env.action_space, rng))
            states.append(np.asarray(env.evaluation_state()["achieved_goal"], dtype=np.float64))
    finally:
        outer.close()
    values = np.stack(states)
    return {
        "task": task_id,
        "version": FINGERPRINT_VERSION,
        "steps": steps,
        "tolerance": TOLERANCE,
        "procedure": PROCEDURE,
        "sha256": states_hash(values),
        "states": values.tolist(),
    }


def compare(stored: dict[str, Any], current: dict[str, Any]) -> str | None:
    """Why ``stored`` (e.g. a bundle's) and ``current`` (this installation's) are not the same physics, in words;
    None when they are."""
    task = current["task"]
    try:
        version, steps, tolerance = stored["version"], stored["steps"], float(stored["tolerance"])
        states = np.asarray(stored["states"], dtype=np.float64)
        claimed = stored["sha256"]
    except (KeyError, TypeError, ValueError) as error:
        return f"{task}: the stored fingerprint is incomplete or malformed ({type(error).__name__}: {error})"
    if version != current["version"] or steps != current["steps"] or tolerance != current["tolerance"]:
        return (
            f"{task}: the stored fingerprint was taken another way (version {version}, {steps} steps, tolerance "
            f"{tolerance:g}); this installation takes version {current['version']}, {current['steps']} steps, "
            f"tolerance {current['tolerance']:g}"
        )
    if states_hash(states, tolerance) != claimed:
        return (
            f"{task}: the stored fingerprint's sha256 {str(claimed)[:12]} is not the hash of its own states "
            f"({states_hash(states, tolerance)[:12]}): the fingerprint was edited"
        )
    reached = np.asarray(current["states"], dtype=np.float64)
    if states.shape != reached.shape:
        return f"{task}: the stored fingerprint has states of shape {states.shape}, this installation {reached.shape}"
    deviation = np.abs(states - reached)
    if not np.all(deviation <= tolerance):
        step = int(np.unravel_index(np.argmax(deviation), deviation.shape)[0])
        return (
            f"{task}: the physics differs: the states reached deviate by up to {deviation.max():.3g} (first "
            f"largest at step {step}), beyond the tolerance {tolerance:g}; stored sha256 {str(claimed)[:12]}, "
            f"this installation's {current['sha256'][:12]}"
        )
    return None
