"""Evaluator of LEAP's Push and Reach and of its state version (thesis §4.2.2, App. D.2.2; Figs 4.6, D.6).

Training draws random starts and goals; evaluation uses the thesis's "5 hard scenarios", of which it describes two
kinds: the hand and the puck start on opposite sides and must switch sides; the robot must reach across to a
corner, go around the puck and move it to another corner. Their coordinates are [NS]; the five here, in the
``"leap"`` layout's boxes (``envs/sawyer_push.py``: hand in [−0.2, 0.2] × [0.5, 0.7], puck kept in [−0.145, 0.145] ×
[0.57, 0.63]), are (hand XY, puck XY) start → goal:

1. switch sides: hand top right, puck bottom left → hand bottom left, puck top right (the authors' first case, in
   these boxes);
2. the mirror image of 1;
3. reach across: hand bottom left, puck top right → puck bottom left, hand top right (around the puck twice);
4. the mirror image of 3;
5. through the middle: hand right, puck centre → puck right, hand left (around the puck to push it right, then back
   around it).

Each scenario is run ``REPEATS`` times with its own env seed (the dynamics have no noise: the seeds matter only to
a method's own seeded agent). The image version (``goalbench/VisualPushAndReach-v1``, 84 px) gets the image of the
goal state; both are scored on ground truth, in metres, not normalised: ``final_distance``, the distance between the
goal and concat(hand XY, puck XY) at the last step (Fig 4.6's summary metric), ``puck_distance`` and
``hand_distance`` (Fig 4.6's two panels), ``success_final`` / ``success_any``: the thesis's success, the puck within
6 cm of its goal (Fig D.6), at the last / any step; ``min_distance`` and ``return``.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .. import envs  # noqa: F401  (registers the goalbench ids)
from ..envs.sawyer_push import LAYOUTS, SUCCESS_DISTANCE
from .interfaces import Method
from .protocol import EvaluationResult, GoalReaching, GoalReachingProtocol
from .sawyer_push import _layout_parameters

# (start, goal), each hand XY then puck XY ([NS] in the thesis; module docstring).
SCENARIOS = np.array(
    [
        [[0.18, 0.68, -0.12, 0.58], [-0.18, 0.52, 0.12, 0.62]],
        [[-0.18, 0.68, 0.12, 0.58], [0.18, 0.52, -0.12, 0.62]],
        [[-0.18, 0.52, 0.12, 0.62], [0.18, 0.68, -0.12, 0.58]],
        [[0.18, 0.52, -0.12, 0.62], [-0.18, 0.68, 0.12, 0.58]],
        [[0.18, 0.60, 0.0, 0.60], [-0.18, 0.60, 0.12, 0.60]],
    ]
)
REPEATS = 4  # 20 episodes of the full task; the smoke ids run each scenario once
EPISODES = {
    f"goalbench/{name}{variant}": episodes
    for name in ("SawyerPushAndReach", "VisualPushAndReach")
    for variant, episodes in (("-v1", REPEATS * len(SCENARIOS)), ("-smoke-v1", len(SCENARIOS)))
}


def _hard_cases(protocol: GoalReachingProtocol) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(protocol.seed)
    scenario = np.arange(protocol.episodes) % len(SCENARIOS)
    return {
        "start_states": SCENARIOS[scenario, 0],
        "goals": SCENARIOS[scenario, 1],
        "episode_seeds": rng.integers(0, 2**31 - 1, size=protocol.episodes, dtype=np.int64),
    }


def _puck_success(protocol: GoalReachingProtocol, method: Method, result: EvaluationResult) -> None:
    """Success as Fig D.6 defines it, on the puck alone (the shared schema thresholds the 4-D distance)."""
    finals, anys = [], []
    for rollout in result.rollouts:
        puck = np.linalg.norm(rollout["achieved_goal"][:, 2:4] - rollout["desired_goal"][2:4], axis=-1)
        finals.append(float(puck[-1] < SUCCESS_DISTANCE))
        anys.append(float((puck < SUCCESS_DISTANCE).any()))
    for name, values in (("success_final", finals), ("success_any", anys)):
        result.metrics[name] = float(np.mean(values))
        result.artifacts[f"per_episode/{name}"] = np.asarray(values)


def _parameters(protocol: GoalReachingProtocol) -> dict[str, Any]:
    return {
        **_layout_parameters(protocol),
        "puck_box": [corner.tolist() for corner in LAYOUTS["leap"].puck_boxes[0]],
        "scenarios": SCENARIOS.tolist(),
    }


class PushAndReachProtocol(GoalReachingProtocol):
    version = 1
    seed = 4206  # fixed protocol seed (any constant; "42" for §4.2, "6" for Fig 4.6)
    declaration = GoalReaching(
        episodes=EPISODES,
        success_threshold=SUCCESS_DISTANCE,
        normalise=False,
        cases=_hard_cases,
        parameters=_parameters,
        extra_metrics=(_puck_success,),
    )
