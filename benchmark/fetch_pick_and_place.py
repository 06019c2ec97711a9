"""Evaluator of Fetch Pick and Place (thesis Fig C.4, App. C.1.1.4): the object to a goal on the table or in the air.

Test goals are drawn from the protocol's seed with the task's own sampler (offsets from the region's centre: XY
uniform in ±0.15 m of the gripper's start, on the table or, for half of them, up to 0.45 m above it;
``goalbench.envs.fetch_pick_and_place.sample_goal_offsets``), stored as offsets so the cases cannot change with
MuJoCo's setup, and turned into positions with the env's own centre at evaluation time. The object start is the
inner env's draw from each episode's seed (the task has no ``start_state`` option), so the cases are the goals and
the episode seeds, as Fetch Reach's. Metrics (shared schema, ``benchmark/protocol.py``): ``success_final`` /
``success_any`` (the object within 5 cm of the goal, Gymnasium-Robotics' threshold, at the last / any step: the
success rate Fig C.4 plots), ``final_distance`` = ``object_distance``, ``min_distance``, ``return``.
"""

from __future__ import annotations

from .. import envs  # noqa: F401  (registers the goalbench ids)
from ..envs.fetch_pick_and_place import (
    AIR_HEIGHT,
    AIR_PROBABILITY,
    INNER_ENV_ID,
    SUCCESS_DISTANCE,
    TARGET_RANGE,
    sample_goal_offsets,
)
from .protocol import GoalReaching, GoalReachingProtocol, goal_offset_cases

# task id -> test episodes ([NS]; 100, as the other Fetch tasks' and the HER code's averaging window).
EPISODES = {"goalbench/FetchPickAndPlace-v1": 100, "goalbench/FetchPickAndPlace-smoke-v1": 10}


class FetchPickAndPlaceProtocol(GoalReachingProtocol):
    version = 1
    seed = 3142  # fixed protocol seed (any constant; next to Fetch Reach's 3141)
    declaration = GoalReaching(
        episodes=EPISODES,
        success_threshold=SUCCESS_DISTANCE,
        normalise=False,
        cases=goal_offset_cases(sample_goal_offsets),
        parameters=lambda protocol: {
            "inner_env": INNER_ENV_ID,
            "goal_offset_range": TARGET_RANGE,
            "air_height": AIR_HEIGHT,
            "air_probability": AIR_PROBABILITY,
            "offsets_from": "gripper initial XY, object resting height",
        },
        goals="goal_offsets",
        starts=None,  # the inner env's object start, drawn from each episode's seed
    )
