"""Evaluator of LEAP's 2D Navigation and its image version (thesis §4.2.2.1, Figs 4.6, 4.9, D.5; App. D.2.2.1).

Training draws random starts and goals; evaluation uses the thesis's deliberately hard configuration: "we
initialize the policy randomly inside the center square and sample a goal from the region directly below the
U-shaped wall", so the agent must first move away from the goal, out of the U's open top and around an arm. Cases,
from the protocol's fixed seed: ``EPISODES`` starts uniform over the centres that keep the whole agent inside the
centre square, goals uniform over the free centres below the base and within its span (``envs/navigation2d.py``'s
``START_REGION`` and ``GOAL_REGION``), and per-episode env seeds (the dynamics have no noise). The image version
(``goalbench/VisualNavigation2D-v1``, 48 px) gets the image of its goal state; both are scored on ground truth.

Metrics (``benchmark/protocol.py``'s schema): ``final_distance``, the centre's distance to the goal at the last step
(Fig 4.6's "final distance"; not normalised); ``success_final`` / ``success_any``: the thesis's success (Fig D.5)
at the last / any step, the centre below the horizontal wall and within one diameter (1.0) of the goal; further
``below_wall_final``, the share of episodes ending below the wall at any distance (the non-greedy half of success);
``min_distance``, ``return`` (the task's reward: −distance for the state version, −pixel distance for the image one).
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np

from .. import envs  # noqa: F401  (registers the goalbench ids)
from ..envs.navigation2d import (
    AGENT_RADIUS,
    BELOW_WALL_Y,
    GOAL_REGION,
    MAX_STEP,
    ROOM_HALF_EXTENT,
    START_REGION,
    SUCCESS_DISTANCE,
    WALLS,
    reached,
)
from .interfaces import Method
from .protocol import EvaluationResult, GoalReaching, GoalReachingProtocol

# task id -> number of episodes ([NS] in the thesis): 50 hard cases; 5 for the smoke ids.
EPISODES = {
    f"goalbench/{name}": episodes
    for names, episodes in (
        (("Navigation2D-v1", "VisualNavigation2D-v1"), 50),
        (("Navigation2D-smoke-v1", "VisualNavigation2D-smoke-v1"), 5),
    )
    for name in names
}


def _hard_cases(protocol: GoalReachingProtocol) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(protocol.seed)
    starts = rng.uniform(*START_REGION, size=(protocol.episodes, 2))
    goals = rng.uniform(*GOAL_REGION, size=(protocol.episodes, 2))
    return {
        "start_states": starts,
        "goals": goals,
        "episode_seeds": rng.integers(0, 2**31 - 1, size=protocol.episodes, dtype=np.int64),
    }


def _thesis_success(protocol: GoalReachingProtocol, method: Method, result: EvaluationResult) -> None:
    """Replace the distance-only success of the shared schema by the thesis's (module docstring)."""
    finals, anys, below = [], [], []
    for rollout in result.rollouts:
        trajectory = rollout["achieved_goal"]
        success = reached(trajectory, rollout["desired_goal"])
        finals.append(float(success[-1]))
        anys.append(float(success.any()))
        below.append(float(trajectory[-1, 1] < BELOW_WALL_Y))
    for name, values in (("success_final", finals), ("success_any", anys), ("below_wall_final", below)):
        result.metrics[name] = float(np.mean(values))
        result.artifacts[f"per_episode/{name}"] = np.asarray(values)


class Navigation2DProtocol(GoalReachingProtocol):
    version = 1
    seed = 4202  # fixed protocol seed (any constant; "42" for §4.2)
    declaration = GoalReaching(
        episodes=EPISODES,
        success_threshold=SUCCESS_DISTANCE,
        normalise=False,
        cases=_hard_cases,
        parameters=lambda protocol: {
            "room_half_extent": ROOM_HALF_EXTENT,
            "walls": WALLS.tolist(),
            "agent_radius": AGENT_RADIUS,
            "max_step": MAX_STEP,
            "below_wall_y": BELOW_WALL_Y,
            "start_region": [corner.tolist() for corner in START_REGION],
            "goal_region": [corner.tolist() for corner in GOAL_REGION],
            "image_size": gym.spec(protocol.task_id).kwargs.get("size"),
        },
        extra_metrics=(_thesis_success,),
    )
