"""Evaluator of the IKEA shelves + pole task (thesis §5.1.4, App. E.1.3; Fig 5.5's right panel).

Cases, from the protocol's fixed seed: ``EPISODES`` start states ("objects in random positions", Table E.1: no boxes
overlapping, no shelf already at its site) and goal states s_f (the shelves assembled on the pole at a random
place), and per-episode env seeds (the rule has no noise). Metrics (``benchmark/protocol.py``'s schema):
``final_distance`` (the 19-D state distance at the last step), ``pole_distance``, ``min_distance``, ``return``; and
the thesis's count (App. E.1.3: "the number of shelves connected, plus an indicator that the pole is within 0.10 of
its goal"): ``assembled_final`` (its mean at the last step, 0 to 4, Fig 5.5's y value), ``assembled_any`` (the most
at once, per episode), ``shelves_welded_final``, ``pole_at_goal_final``, and ``success_final`` / ``success_any``
(all four at once). Like Flat World's, the evaluator keeps ``rollout_strips`` of the first test episodes, drawn by
the task (a front view: the goal's boxes as outlines, the state's filled).
"""

from __future__ import annotations

import numpy as np

from .. import envs  # noqa: F401  (registers the goalbench ids)
from ..envs.ikea_shelves import (
    MAX_STEP,
    NUM_SHELVES,
    POLE_AT_GOAL,
    POLE_HALF,
    SHELF_HALF,
    SITE_OFFSETS,
    WELD_DISTANCE,
    WELDED,
    assembled_states,
    assembly_counts,
    random_states,
)
from .interfaces import Method
from .protocol import EvaluationResult, GoalReaching, GoalReachingProtocol, drawn_rollout_strips, record_per_episode

# task id -> number of episodes ([NS] in the thesis): 50; 5 for the smoke id.
EPISODES = {"goalbench/IkeaShelves-v1": 50, "goalbench/IkeaShelves-smoke-v1": 5}
FULL_COUNT = NUM_SHELVES + 1


def _cases(protocol: GoalReachingProtocol) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(protocol.seed)
    return {
        "start_states": random_states(protocol.episodes, rng),
        "goals": assembled_states(protocol.episodes, rng),
        "episode_seeds": rng.integers(0, 2**31 - 1, size=protocol.episodes, dtype=np.int64),
    }


def _assembly(protocol: GoalReachingProtocol, method: Method, result: EvaluationResult) -> None:
    """The thesis's count and its parts (module docstring)."""
    named: dict[str, list[float]] = {
        name: [] for name in ("assembled_final", "assembled_any", "shelves_welded_final", "pole_at_goal_final")
    }
    for rollout in result.rollouts:
        states, goal = rollout["achieved_goal"], rollout["desired_goal"]
        counts = assembly_counts(states, goal)
        welded = float(states[-1, WELDED].sum())
        named["assembled_final"].append(float(counts[-1]))
        named["assembled_any"].append(float(counts.max()))
        named["shelves_welded_final"].append(welded)
        named["pole_at_goal_final"].append(float(counts[-1]) - welded)
    named["success_final"] = [float(count == FULL_COUNT) for count in named["assembled_final"]]
    named["success_any"] = [float(count == FULL_COUNT) for count in named["assembled_any"]]
    record_per_episode(result, named)


class IkeaShelvesProtocol(GoalReachingProtocol):
    version = 1
    seed = 5107  # fixed protocol seed (any constant; "51" for §5.1)
    declaration = GoalReaching(
        episodes=EPISODES,
        success_threshold=POLE_AT_GOAL,
        normalise=False,
        cases=_cases,
        parameters=lambda protocol: {
            "max_step": MAX_STEP,
            "weld_distance": WELD_DISTANCE,
            "pole_at_goal": POLE_AT_GOAL,
            "pole_half": POLE_HALF.tolist(),
            "shelf_half": SHELF_HALF.tolist(),
            "site_offsets": SITE_OFFSETS.tolist(),
        },
        extra_metrics=(_assembly, drawn_rollout_strips),
    )
