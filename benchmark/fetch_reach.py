"""Evaluator of Fetch Reach (thesis Fig C.4, App. C.1.1.4): the gripper to a goal in the air.

Test goals are drawn from the protocol's seed with the task's own sampler (offsets from the gripper's start,
uniform in ±0.15 m per axis, ``goalbench.envs.fetch_reach.sample_goal_offsets``), stored as offsets so the cases
cannot change with MuJoCo's setup, and turned into positions with the env's own centre at evaluation time. The
gripper always starts at its initial position. Metrics (shared schema, ``benchmark/protocol.py``):
``success_final`` / ``success_any`` (the gripper within 5 cm of the goal, Gymnasium-Robotics' threshold, at the
last / any step: the success rate Fig C.4 plots), ``final_distance``, ``min_distance``, ``return``.
"""

from __future__ import annotations

from .. import envs  # noqa: F401  (registers the goalbench ids)
from ..envs.fetch_reach import INNER_ENV_ID, SUCCESS_DISTANCE, TARGET_RANGE, sample_goal_offsets
from .protocol import GoalReaching, GoalReachingProtocol, goal_offset_cases

# task id -> test episodes ([NS]; 100, as Fetch Push's and the HER code's averaging window).
EPISODES = {"goalbench/FetchReach-v1": 100, "goalbench/FetchReach-smoke-v1": 10}


class FetchReachProtocol(GoalReachingProtocol):
    version = 1
    seed = 3141  # fixed protocol seed (any constant; "3" for the RIG chapter)
    declaration = GoalReaching(
        episodes=EPISODES,
        success_threshold=SUCCESS_DISTANCE,
        normalise=False,
        cases=goal_offset_cases(sample_goal_offsets),
        parameters=lambda protocol: {
            "inner_env": INNER_ENV_ID,
            "goal_offset_range": TARGET_RANGE,
            "offsets_from": "gripper initial position",
        },
        goals="goal_offsets",
        starts=None,  # the gripper's own start
    )
