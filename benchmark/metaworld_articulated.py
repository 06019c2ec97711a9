"""Evaluators of Sawyer Window and Sawyer Faucet (thesis Fig 2.4, Tables 2.1 and B.1; App. B.4.1).

The thesis commands one fixed desired outcome, so every episode has the same goal: the hand at the
handle's start position and the window closed / the faucet turned 90° counter-clockwise
(``MetaWorldArticulatedEnv.desired_outcome``). Every episode also starts from the same object state
(window open, faucet at 0). What differs between episodes is the hand's start, drawn from the protocol's
seed with the task's own sampler (``sample_hand_starts``: within a 4 cm box at Meta-World's hand start,
what a plain ``reset(seed=...)`` draws). Meta-World's dynamics are deterministic, so without it every
episode of a deterministic policy would be the same one. The agent is the method's evaluation policy.
Metrics follow the shared schema (``benchmark/protocol.py``):

* ``final_distance``: the 6-D distance (hand and end point) to the desired outcome at the last step;
* ``hand_distance`` / ``object_distance``: its hand and window/faucet end-point parts;
* ``normalised_final_distance``: final over initial 6-D distance, the thesis's metric (ODAC's
  normalisation, App. B.4.1). With a fixed goal and a hand start varying by ≤ 4 cm it hardly depends on
  the start: the initial distance is about 0.42 m (window) and 0.34 m (faucet);
* ``success_final`` / ``success_any``: 6-D distance below 0.05 m (``SUCCESS_DISTANCE``, [NS]: Meta-World's
  window target radius, about a tenth of the initial distance) at the last step / at any step;
* ``min_distance``, ``return`` (sum of the task's −distance reward; Meta-World's benchmark reward is not
  what is summed).

Cases hold numbers only (hand start targets and the start articulation), not simulator positions, so
their hash comes from the protocol's seed alone; the desired outcome is built by the env from its scene.
Artifacts: the per-episode arrays of every metric. Rollouts: each episode's 6-D state trajectory and goal.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .. import envs  # noqa: F401  (registers the goalbench ids)
from ..envs.metaworld_articulated import (
    ACTION_SCALE,
    FAUCET,
    GRIPPER_COMMAND,
    HAND_START_HIGH,
    HAND_START_LOW,
    SUCCESS_DISTANCE,
    WINDOW,
    ArticulatedScene,
    sample_hand_starts,
)
from .protocol import GoalReaching, GoalReachingProtocol

# task id -> (scene, number of episodes, protocol seed). Episodes [NS]: the goal and object start are fixed
# and the hand start varies little, so 20 suffice; the smoke variants keep CI fast. Seeds: any constants
# ("24" for Fig 2.4).
_PROTOCOLS: dict[str, tuple[ArticulatedScene, int, int]] = {
    "goalbench/SawyerWindow-v1": (WINDOW, 20, 2403),
    "goalbench/SawyerWindow-smoke-v1": (WINDOW, 5, 2403),
    "goalbench/SawyerFaucet-v1": (FAUCET, 20, 2404),
    "goalbench/SawyerFaucet-smoke-v1": (FAUCET, 5, 2404),
}
EPISODES = {task_id: episodes for task_id, (_, episodes, _) in _PROTOCOLS.items()}
SCENES = {task_id: scene for task_id, (scene, _, _) in _PROTOCOLS.items()}


def _parameters(protocol: GoalReachingProtocol) -> dict[str, Any]:
    scene = SCENES[protocol.task_id]
    return {
        "inner_env": scene.inner_env,
        "object_position": list(scene.object_position),
        "start_articulation": scene.start_articulation,
        "goal_articulation": scene.goal_articulation,
        "hand_start_box": [HAND_START_LOW.tolist(), HAND_START_HIGH.tolist()],
        "action_scale": ACTION_SCALE,
        "gripper_command": GRIPPER_COMMAND,
    }


def _cases(protocol: GoalReachingProtocol) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(protocol.seed)
    hand_starts = sample_hand_starts(protocol.episodes, rng)
    articulations = np.full((protocol.episodes, 1), SCENES[protocol.task_id].start_articulation)
    return {
        "start_states": np.concatenate([hand_starts, articulations], axis=1),
        "episode_seeds": rng.integers(0, 2**31 - 1, size=protocol.episodes, dtype=np.int64),
    }


class MetaWorldArticulatedProtocol(GoalReachingProtocol):
    version = 1
    declaration = GoalReaching(
        episodes=EPISODES,
        success_threshold=SUCCESS_DISTANCE,
        normalise=True,
        cases=_cases,
        parameters=_parameters,
        goals="task.desired_outcome",
        seeds={task_id: seed for task_id, (_, _, seed) in _PROTOCOLS.items()},
    )
