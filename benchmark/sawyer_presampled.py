"""Evaluators of the Sawyer tasks whose test goals are presampled: Sawyer Door / Visual Door and Sawyer Pickup /
Visual Pickup (thesis §3.1.2, App. C.2.4; Figs 3.3 and 3.14).

The authors evaluate these tasks on fixed goal files (the door's ``door_goals.npy``, the pickup's "corrected"
goals), not on the task's sampler: a goal must be a state the simulator can be in. Cases: the first
``EPISODES`` goals of the task's stored test set (``goalbench.envs.goal_sets``: states reached by driving the
simulator, hashed; the set's hash is part of the cases, so a changed set changes the protocol's hash), each
from the task's fixed start (door closed, hand at its start; object on the table under the open hand). The
image versions get each goal as the image of that state, the state versions as the state.

Metrics (``benchmark/protocol.py``'s schema, from ground-truth states): Door: ``angle_distance`` (the final
|goal angle − angle| in radians: the thesis's door metric), ``hand_distance`` (3-D, metres) and
``final_distance`` (their sum, the authors' total distance). Pickup: ``object_distance`` (the final object's
distance to its goal in the y-z plane, metres: the thesis's pickup metric), ``hand_distance`` and
``final_distance`` (their sum). ``success_final`` / ``success_any``: ``final_distance`` below 0.06 at the last /
any step ([NS]; the authors' threshold). Pickup test goals are 75% in the air (every fourth on the ground).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import gymnasium as gym
import numpy as np

from .. import envs  # noqa: F401  (registers the goalbench ids)
from ..envs import sawyer_door, sawyer_pickup
from ..envs.goal_sets import GOAL_SETS, load_goal_set
from .protocol import GoalReaching, GoalReachingProtocol, sampled_goal_cases

# task id -> test episodes ([NS]): 50 door goals (RIG's other tasks use 50); 100 pickup goals, so that the 75/25
# split is exact; 5 and 4 for the smoke ids.
DOOR_EPISODES = {
    f"goalbench/{name}{variant}": episodes
    for name in ("SawyerDoor", "VisualDoor", "SawyerDoorResetFree", "VisualDoorResetFree")
    for variant, episodes in (("-v1", 50), ("-smoke-v1", 5))
}
PICKUP_EPISODES = {
    "goalbench/SawyerPickup-v1": 100,
    "goalbench/VisualPickup-v1": 100,
    "goalbench/SawyerPickup-smoke-v1": 4,
    "goalbench/VisualPickup-smoke-v1": 4,
}


def presampled_goals(
    goal_set: str, start_state: np.ndarray, success_threshold: float, episodes: Mapping[str, int]
) -> GoalReaching:
    """The declaration of a task evaluated on the first goals of its stored test set, each from ``start_state``;
    the set's name, version and hash are hashed parameters."""

    def cases(protocol: GoalReachingProtocol) -> dict[str, np.ndarray]:
        rng = np.random.default_rng(protocol.seed)
        return sampled_goal_cases(rng, load_goal_set(goal_set)[: protocol.episodes], start_state)

    def parameters(protocol: GoalReachingProtocol) -> dict[str, Any]:
        spec = GOAL_SETS[goal_set]
        return {
            "goal_set": f"{spec.name}-v{spec.version}",
            "goal_set_sha256": spec.sha256,
            "image_size": gym.spec(protocol.task_id).kwargs.get("size"),
        }

    return GoalReaching(
        episodes=episodes,
        success_threshold=success_threshold,
        normalise=False,
        cases=cases,
        parameters=parameters,
    )


class SawyerDoorProtocol(GoalReachingProtocol):
    version = 1
    seed = 3331  # fixed protocol seed (any constant; "3" for the RIG chapter)
    declaration = presampled_goals(
        "sawyer_door_test", sawyer_door.START_STATE, sawyer_door.SUCCESS_DISTANCE, DOOR_EPISODES
    )


class SawyerPickupProtocol(GoalReachingProtocol):
    version = 1
    seed = 3332
    declaration = presampled_goals(
        "sawyer_pickup_test", sawyer_pickup.START_STATE, sawyer_pickup.SUCCESS_DISTANCE, PICKUP_EPISODES
    )
