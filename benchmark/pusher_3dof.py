"""Evaluator of the Pusher (TDM; thesis §4.1.4, Fig 4.2b, Fig 4.3b; App. D.1.1.6): the puck to a random target.

Test cases are drawn from the protocol's seed with the task's own distributions (``goalbench.envs.pusher_3dof``):
a puck start uniform in its start box, then a puck goal uniform in the goal box (the hand goal equal to it), then the
per-episode env seeds, which set the arm's start noise. Episodes end at the goal (puck within 0.1 of it, the authors'
success threshold) or the horizon. Metrics (shared schema, ``benchmark/protocol.py``): ``final_distance`` (the puck's
distance to its goal at the last step, Fig 4.2b's "final distance to goal" read so), ``hand_distance`` and
``goal_space_distance`` (the hand's, and the 4-D goal's), ``min_distance``, ``success_final`` / ``success_any``,
``return`` (of the two-stage shaped reward).
"""

from __future__ import annotations

import numpy as np

from .. import envs  # noqa: F401  (registers the goalbench ids)
from ..envs.pusher_3dof import (
    ARM_NOISE,
    GOAL_HIGH,
    GOAL_LOW,
    NOMINAL_ARM,
    PUCK_HIGH,
    PUCK_LOW,
    SUCCESS_DISTANCE,
    sample_puck_goals,
    sample_puck_starts,
)
from ..envs.tdm_arm import PHYSICS_PARAMETERS
from .protocol import GoalReaching, GoalReachingProtocol

# task id -> test episodes ([NS]; 50 as the Reacher's).
EPISODES = {"goalbench/Pusher3Dof-v1": 50, "goalbench/Pusher3Dof-smoke-v1": 5}


def _cases(protocol: GoalReachingProtocol) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(protocol.seed)
    starts = sample_puck_starts(protocol.episodes, rng)
    goals = sample_puck_goals(protocol.episodes, rng)
    seeds = rng.integers(0, 2**31 - 1, size=protocol.episodes, dtype=np.int64)
    return {"start_states": starts, "goals": goals, "episode_seeds": seeds}


class Pusher3DofProtocol(GoalReachingProtocol):
    version = 1
    seed = 4122  # fixed protocol seed (any constant; "41" for Chapter 4.1)
    declaration = GoalReaching(
        episodes=EPISODES,
        success_threshold=SUCCESS_DISTANCE,
        normalise=False,
        cases=_cases,
        parameters=lambda protocol: {
            "puck_start_box": [PUCK_LOW.tolist(), PUCK_HIGH.tolist()],
            "goal_box": [GOAL_LOW.tolist(), GOAL_HIGH.tolist()],
            "hand_goal": "the puck goal",
            "arm_start": NOMINAL_ARM.tolist(),
            "arm_noise": ARM_NOISE,
            **PHYSICS_PARAMETERS,
        },
        goals="goals",
        starts="start_states",  # the puck's start; the arm's noise comes from the episode seed
    )
