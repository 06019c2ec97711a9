"""Evaluator of Fetch Push (thesis Fig 2.4, Table 2.1 "Fetch"; App. B.4.1): goal reaching with the object.

Each test episode pins a goal and the object's start, both drawn from the protocol's seed with the task's
own samplers (``goalbench.envs.fetch_push.sample_goal_offsets`` is what ``FetchPushEnv.sample_goals``
draws; ``sample_start_offsets`` is the inner env's object-start rule), so every episode is a start and a
goal the inner env itself could have drawn. The agent is the method's evaluation policy; metrics follow
the shared schema (``benchmark/protocol.py``):

* ``final_distance`` = ``object_distance``: the object's distance to the goal at the last step, the
  thesis's "final distance of the object to the goal";
* ``normalised_final_distance``: final over initial object distance (ODAC's normalisation, App. B.4.1);
* ``success_final`` / ``success_any``: object within 5 cm of the goal (Gymnasium-Robotics'
  ``distance_threshold``; the thesis gives none) at the last step / at any step;
* ``min_distance``, ``return`` (sum of the sparse reward);
* ``hand_distance``: the gripper's distance to the goal at the last step (a diagnostic, not a thesis
  metric; ``goal_distance`` sees achieved goals only, so it is recorded from ``evaluation_state()``).

Cases are stored as XY offsets from the gripper's initial position, not as absolute positions: they then
come from the protocol's seed alone (numpy's generator), and their hash cannot change with the last bits
of MuJoCo's setup simulation on another machine or MuJoCo build. The offsets become positions with the
env's own centre and table height at evaluation time, as the inner env builds its own goals.

On ``goalbench/FetchPushFixedGoal-v1`` every episode has the task's one fixed goal and the same object starts as
FetchPush-v1's cases (the goal draws are made and then replaced, so the start stream is shared).

Artifacts: the per-episode arrays of every metric. Rollouts: the object trajectory (``achieved_goal``),
the goal and the gripper trajectory (``gripper_position``) of every episode.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from .. import envs  # noqa: F401  (registers the goalbench ids)
from ..envs.fetch_push import (
    INNER_ENV_ID,
    MIN_START_DISTANCE,
    OBJECT_RANGE,
    SUCCESS_DISTANCE,
    TARGET_RANGE,
    sample_goal_offsets,
    sample_start_offsets,
)
from .interfaces import Method
from .protocol import EvaluationResult, GoalReaching, GoalReachingProtocol

# task id -> number of test episodes ([NS] in the thesis; 100 gives a ±0.05 standard error on success).
EPISODES = {
    "goalbench/FetchPush-v1": 100,
    "goalbench/FetchPush-smoke-v1": 10,
    "goalbench/FetchPushFixedGoal-v1": 100,
    "goalbench/FetchPushFixedGoal-smoke-v1": 10,
}


def _fixed_goal_offset(protocol: GoalReachingProtocol) -> tuple[float, float] | None:
    return gym.spec(protocol.task_id).kwargs.get("fixed_goal_offset")


def _parameters(protocol: GoalReachingProtocol) -> dict[str, Any]:
    fixed_goal_offset = _fixed_goal_offset(protocol)
    return {
        "inner_env": INNER_ENV_ID,
        "goal_offset_range": TARGET_RANGE,
        "start_offset_range": OBJECT_RANGE,
        "min_start_distance": MIN_START_DISTANCE,
        "offsets_from": "gripper initial XY; goals at the table height",
        **({} if fixed_goal_offset is None else {"fixed_goal_offset": list(fixed_goal_offset)}),
    }


def _cases(protocol: GoalReachingProtocol) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(protocol.seed)
    # Goals first: the same draws as FetchPushEnv.sample_goals(episodes, default_rng(seed)).
    goal_offsets = sample_goal_offsets(protocol.episodes, rng)
    fixed_goal_offset = _fixed_goal_offset(protocol)
    if fixed_goal_offset is not None:  # the fixed-goal task: same object starts, its one goal throughout
        goal_offsets = np.tile(np.asarray(fixed_goal_offset, dtype=np.float64), (protocol.episodes, 1))
    start_offsets = sample_start_offsets(protocol.episodes, rng)
    return {
        "goal_offsets": goal_offsets,
        "start_offsets": start_offsets,
        "episode_seeds": rng.integers(0, 2**31 - 1, size=protocol.episodes, dtype=np.int64),
    }


def _add_hand_distance(protocol: GoalReachingProtocol, method: Method, result: EvaluationResult) -> None:
    hand = np.array(
        [np.linalg.norm(rollout["gripper_position"][-1] - rollout["desired_goal"]) for rollout in result.rollouts]
    )
    result.metrics["hand_distance"] = float(hand.mean())
    result.artifacts["per_episode/hand_distance"] = hand


class FetchPushProtocol(GoalReachingProtocol):
    version = 1
    seed = 2401  # fixed protocol seed (any constant; "24" for Fig 2.4)
    declaration = GoalReaching(
        episodes=EPISODES,
        success_threshold=SUCCESS_DISTANCE,
        normalise=True,
        cases=_cases,
        parameters=_parameters,
        goals="goal_offsets",
        starts="start_offsets",
        record=("gripper_position",),
        extra_metrics=(_add_hand_distance,),
    )
