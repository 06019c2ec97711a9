"""Evaluator of the 7-DoF Reacher (thesis §4.1.4, Fig 4.2a, Fig 4.3a; App. D.1.1.6): the tip to reachable targets.

Test goals are drawn from the protocol's seed with the task's own sampler (tip positions of joint configurations
uniform within the limits, inside the authors' box and clear of the table; ``goalbench.envs.reacher_7dof``), rounded
to micrometres so the hashed cases do not change with the last bits of a MuJoCo build. Every episode starts from the
task's own seeded reset (joints at 0, the authors' small velocity noise); episodes end at the goal (tip within 5 cm,
[NS]) or the horizon. Metrics (shared schema, ``benchmark/protocol.py``): ``final_distance`` (the tip's Euclidean
distance to the target at the last step: Fig 4.2a's "final distance to goal"), ``min_distance``,
``success_final`` / ``success_any``, ``return``.
"""

from __future__ import annotations

import numpy as np

from .. import envs  # noqa: F401  (registers the goalbench ids)
from ..envs.reacher_7dof import (
    GOAL_HIGH,
    GOAL_LOW,
    START_VELOCITY_NOISE,
    SUCCESS_DISTANCE,
    build_model,
    sample_reachable_goals,
)
from ..envs.tdm_arm import PHYSICS_PARAMETERS
from .protocol import GoalReaching, GoalReachingProtocol

# task id -> test episodes ([NS]; 50, about 5,000 simulated steps, a second or two).
EPISODES = {"goalbench/Reacher7Dof-v1": 50, "goalbench/Reacher7Dof-smoke-v1": 5}
GOAL_DECIMALS = 6  # micrometres


def _cases(protocol: GoalReachingProtocol) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(protocol.seed)
    goals = np.round(sample_reachable_goals(build_model(), protocol.episodes, rng), GOAL_DECIMALS)
    return {"goals": goals, "episode_seeds": rng.integers(0, 2**31 - 1, size=protocol.episodes, dtype=np.int64)}


class Reacher7DofProtocol(GoalReachingProtocol):
    version = 1
    seed = 4121  # fixed protocol seed (any constant; "41" for Chapter 4.1)
    declaration = GoalReaching(
        episodes=EPISODES,
        success_threshold=SUCCESS_DISTANCE,
        normalise=False,
        cases=_cases,
        parameters=lambda protocol: {
            "goal_box": [GOAL_LOW.tolist(), GOAL_HIGH.tolist()],
            "goals": "tip of joint angles uniform in the limits, in the box, clear of the table",
            "start": "task reset (joints 0, velocity noise)",
            "start_velocity_noise": START_VELOCITY_NOISE,
            **PHYSICS_PARAMETERS,
        },
        goals="goals",
        starts=None,  # the task's own seeded reset
    )
