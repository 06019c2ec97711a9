"""Evaluator of Sawyer Reach XY and RIG's Visual Reacher (thesis §3.1.2, Fig 3.3 "Visual Reacher").

The thesis evaluates by setting the environment to a goal, rendering and encoding it, and reporting the
ground-truth distance of the arm to its goal at the end of the episode. Cases: ``EPISODES`` goals uniform in
the hand box from the protocol's fixed seed, each from the task's fixed start (0, 0.55); the image versions
(``goalbench/VisualReacher-v1``, 48 px) gets the goal as the image of that goal state
(``goalbench.envs.image_goal``), the state version as the state. The agent sees only what its task observes.

Metrics (``benchmark/protocol.py``'s schema, from ground-truth states): ``final_distance``, the hand's XY
distance to its goal at the last step, in metres (the thesis's "final distance to goal"); ``success_final`` /
``success_any``: below 0.06 m (the authors' ``hand_success``) at the last / any step; ``min_distance``,
``return`` (the task's own reward: −distance for the state version, −pixel distance for the image ones).
Not normalised: the thesis reports RIG's distances in metres.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np

from .. import envs  # noqa: F401  (registers the goalbench ids)
from ..envs.sawyer_reach import ACTION_SCALE, HAND_HEIGHT, HAND_HIGH, HAND_LOW, START, SUCCESS_DISTANCE
from .protocol import GoalReaching, GoalReachingProtocol, sampled_goal_cases

# task id -> number of episodes ([NS] in the thesis): 50 test goals over the box; 5 for the smoke ids.
EPISODES = {
    f"goalbench/{name}": episodes
    for names, episodes in (
        (("SawyerReachXY-v1", "VisualReacher-v1"), 50),
        (("SawyerReachXY-smoke-v1", "VisualReacher-smoke-v1"), 5),
    )
    for name in names
}


def _cases(protocol: GoalReachingProtocol) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(protocol.seed)
    return sampled_goal_cases(rng, rng.uniform(HAND_LOW, HAND_HIGH, size=(protocol.episodes, 2)), START)


class SawyerReachProtocol(GoalReachingProtocol):
    version = 1
    seed = 3103  # fixed protocol seed (any constant; "3" for the RIG chapter)
    declaration = GoalReaching(
        episodes=EPISODES,
        success_threshold=SUCCESS_DISTANCE,
        normalise=False,
        cases=_cases,
        parameters=lambda protocol: {
            "action_scale": ACTION_SCALE,
            "hand_height": HAND_HEIGHT,
            "hand_box": [HAND_LOW.tolist(), HAND_HIGH.tolist()],
            "image_size": gym.spec(protocol.task_id).kwargs.get("size"),
        },
    )
