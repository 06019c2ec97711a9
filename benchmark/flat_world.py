"""Evaluators of Flat World's goal-state task (thesis §5.1.4, App. E.1.3; Fig 5.5's goal-reaching baseline) and of
its GMM task (Fig 5.4's middle panel).

Cases, from the protocol's fixed seed: ``EPISODES`` start states and goal states s_f, each with the agent and the
four objects uniform over the area (Table E.1: "objects in random positions", for evaluation as for training), and
per-episode env seeds (the dynamics have no noise). Metrics (``benchmark/protocol.py``'s schema): ``final_distance``
(the full 10-D state distance at the last step, not normalised), ``min_distance``, ``return``; and the thesis's
count (App. E.1.3: "the number of objects within 1 unit of their goal"): ``objects_at_goal_final`` (the mean count at
the last step, Fig 5.5's y value for a method that reaches s_f directly), ``objects_at_goal_any`` (the mean over
episodes of the most objects at their goals at once) and ``success_final`` / ``success_any`` (all four at once).

The pair task (``FlatWorldPairProtocol``, App. E.1.3's off-policy distributions experiment): cases drawn as above
from its own seed; ``pair_at_goal_final``, the mean number of the pair's two objects within 1 unit of s_f at the last
step (the experiment's metric), and ``pair_success_final``, both at once.

The GMM task (``FlatWorldGMMProtocol``): ``EPISODES`` random start states and seeds from its own fixed seed, the
task's one goal (object 0 to any of four places). Fig 5.4 plots a "normalized final distance: a value 1 is no better
than a random policy": ``normalised_final_distance`` is the mean final distance from object 0 to its nearest place
over the mean final distance a uniformly random policy leaves from the same starts (actions uniform in [−1, 1]³
from the cases' own seed, stepped by the task's rules over the task's horizon: part of the hashed cases).
``success_final`` / ``success_any``: object 0 within 1 unit of a place at the last / any step.

Every evaluator also keeps a picture of the learned behaviour (the issue's Flat World strip; the thesis shows none):
``rollout_strips`` as on image tasks, for the first ``STRIP_EPISODES`` test episodes the goal's rings alone (each
object's place in s_f, in its colour; the GMM task's four places) and ``STRIP_FRAMES`` pictures evenly spaced from the
first to the last step, drawn by the task's own ``draw`` at its render size.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from .. import envs  # noqa: F401  (registers the goalbench ids)
from ..envs.flat_world import (
    AT_GOAL_DISTANCE,
    EVALUATION_PAIR,
    GMM_LOCATIONS,
    GRAB_RADIUS,
    HALF_EXTENT,
    MAX_STEP,
    NUM_OBJECTS,
    STATE_DIM,
    FlatWorldGMMEnv,
    objects_at_goal,
    step_states,
)
from .interfaces import Method
from .protocol import EvaluationResult, GoalReaching, GoalReachingProtocol, drawn_rollout_strips, record_per_episode

# task id -> number of episodes ([NS] in the thesis): 50; 5 for the smoke id.
EPISODES = {"goalbench/FlatWorld-v1": 50, "goalbench/FlatWorld-smoke-v1": 5}
PAIR_EPISODES = {"goalbench/FlatWorldPair-v1": 50, "goalbench/FlatWorldPair-smoke-v1": 5}
GMM_EPISODES = {"goalbench/FlatWorldGMM-v1": 50, "goalbench/FlatWorldGMM-smoke-v1": 5}


def _cases(protocol: GoalReachingProtocol) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(protocol.seed)
    return {
        "start_states": rng.uniform(-HALF_EXTENT, HALF_EXTENT, size=(protocol.episodes, STATE_DIM)),
        "goals": rng.uniform(-HALF_EXTENT, HALF_EXTENT, size=(protocol.episodes, STATE_DIM)),
        "episode_seeds": rng.integers(0, 2**31 - 1, size=protocol.episodes, dtype=np.int64),
    }


def _object_counts(protocol: GoalReachingProtocol, method: Method, result: EvaluationResult) -> None:
    """The thesis's per-object count and its all-four success (module docstring), replacing the distance-only
    success of the shared schema."""
    finals, most, all_final, all_any = [], [], [], []
    for rollout in result.rollouts:
        counts = objects_at_goal(rollout["achieved_goal"], rollout["desired_goal"]).sum(axis=-1)
        finals.append(float(counts[-1]))
        most.append(float(counts.max()))
        all_final.append(float(counts[-1] == NUM_OBJECTS))
        all_any.append(float((counts == NUM_OBJECTS).any()))
    named = {
        "objects_at_goal_final": finals,
        "objects_at_goal_any": most,
        "success_final": all_final,
        "success_any": all_any,
    }
    record_per_episode(result, named)


def _world_parameters(protocol: GoalReachingProtocol) -> dict[str, Any]:
    return {
        "half_extent": HALF_EXTENT,
        "objects": NUM_OBJECTS,
        "max_step": MAX_STEP,
        "grab_radius": GRAB_RADIUS,
        "at_goal_distance": AT_GOAL_DISTANCE,
    }


class FlatWorldProtocol(GoalReachingProtocol):
    version = 1
    seed = 5104  # fixed protocol seed (any constant; "51" for §5.1)
    declaration = GoalReaching(
        episodes=EPISODES,
        success_threshold=AT_GOAL_DISTANCE,
        normalise=False,
        cases=_cases,
        parameters=_world_parameters,
        extra_metrics=(_object_counts, drawn_rollout_strips),
    )


def _pair_counts(protocol: GoalReachingProtocol, method: Method, result: EvaluationResult) -> None:
    """The off-policy distributions experiment's count (module docstring)."""
    counts = np.array(
        [
            objects_at_goal(r["achieved_goal"][-1], r["desired_goal"])[list(EVALUATION_PAIR)].sum()
            for r in result.rollouts
        ]
    )
    record_per_episode(result, {"pair_at_goal_final": counts, "pair_success_final": counts == len(EVALUATION_PAIR)})


class FlatWorldPairProtocol(GoalReachingProtocol):
    version = 1
    seed = 5106  # fixed protocol seed (any constant)
    declaration = GoalReaching(
        episodes=PAIR_EPISODES,
        success_threshold=AT_GOAL_DISTANCE,
        normalise=False,
        cases=_cases,
        parameters=lambda protocol: {**_world_parameters(protocol), "pair": list(EVALUATION_PAIR)},
        extra_metrics=(_pair_counts, drawn_rollout_strips),
    )


def _nearest_place_distance(objects: np.ndarray) -> np.ndarray:
    """Distance from object 0's XY (..., 2) to the nearest of the GMM task's places."""
    return np.linalg.norm(GMM_LOCATIONS - np.asarray(objects)[..., None, :], axis=-1).min(axis=-1)


def _gmm_cases(protocol: GoalReachingProtocol) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(protocol.seed)
    starts = rng.uniform(-HALF_EXTENT, HALF_EXTENT, size=(protocol.episodes, STATE_DIM))
    seeds = rng.integers(0, 2**31 - 1, size=protocol.episodes, dtype=np.int64)
    states = starts.copy()
    for _ in range(int(gym.spec(protocol.task_id).max_episode_steps or 0)):
        states = step_states(states, rng.uniform(-1.0, 1.0, size=(protocol.episodes, 3)))
    return {
        "start_states": starts,
        "episode_seeds": seeds,
        "random_final_distance": _nearest_place_distance(states[:, 2:4]),
    }


def _normalised_by_random(protocol: GoalReachingProtocol, method: Method, result: EvaluationResult) -> None:
    """Fig 5.4's normalisation and the GMM task's success (module docstring)."""
    finals = np.array([rollout["achieved_goal"][-1, :2] for rollout in result.rollouts])  # object 0's XY
    random_finals = protocol.cases()["random_final_distance"]
    result.metrics["normalised_final_distance"] = float(_nearest_place_distance(finals).mean() / random_finals.mean())
    near = [_nearest_place_distance(rollout["achieved_goal"][:, :2]) <= AT_GOAL_DISTANCE for rollout in result.rollouts]
    record_per_episode(result, {"success_final": [n[-1] for n in near], "success_any": [n.any() for n in near]})


class FlatWorldGMMProtocol(GoalReachingProtocol):
    version = 1
    seed = 5105  # fixed protocol seed (any constant)
    declaration = GoalReaching(
        episodes=GMM_EPISODES,
        success_threshold=AT_GOAL_DISTANCE,
        normalise=False,
        cases=_gmm_cases,
        goals="task.fixed_goal",
        parameters=lambda protocol: {
            "half_extent": HALF_EXTENT,
            "max_step": MAX_STEP,
            "grab_radius": GRAB_RADIUS,
            "at_goal_distance": AT_GOAL_DISTANCE,
            "places": FlatWorldGMMEnv.fixed_goal.tolist(),
        },
        extra_metrics=(_normalised_by_random, drawn_rollout_strips),
    )
