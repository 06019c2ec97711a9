"""Evaluator of the Ant labyrinth (Skew-Fit, thesis Fig 3.12: "evaluation on reaching a target XY position").

The thesis's test-goal distribution is [NS]; here every episode starts from the one fixed start (the ant's
nominal pose at rest at the start cell's centre, no reset noise) and the test goals are drawn from a fixed
seed out of the task's valid-goal set, uniform over the labyrinth's free area at least 0.75 m from the walls
(``AntLabyrinthEnv.sample_goals``), so most of them are rooms away from the start. The agent is the method's
evaluation policy. Metrics follow the shared schema (``benchmark/protocol.py``):

* ``final_distance``: the torso's XY distance to the goal at the last step, the thesis's Fig 3.12 measure;
* ``normalised_final_distance``: final over initial XY distance, per episode (≈ 1 for an ant that stays put);
* ``success_final`` / ``success_any``: XY distance below 1.5 m (the authors' LEAP ant-maze threshold; [NS] in
  the thesis) at the last / any step; ``min_distance``, ``return`` (sum of the dense reward −distance).

The cases hold the goals, the start states and the per-episode env seeds (the start is pinned, so the seeds
matter only to a method's own seeded agent). Artifacts: per-episode arrays. Rollouts: XY trajectories.
"""

from __future__ import annotations

import numpy as np

from .. import envs  # noqa: F401  (registers the goalbench ids)
from ..envs.ant_maze import (
    CELL_SIZE,
    FRAME_SKIP,
    GEAR,
    MAZE,
    START_CELL,
    SUCCESS_DISTANCE,
    TIMESTEP,
    WALL_CLEARANCE,
    WALL_HEIGHT,
    AntLabyrinthEnv,
)
from .protocol import GoalReaching, GoalReachingProtocol, sampled_goal_cases

# task id -> test goals ([NS] in the thesis); 50 goals are 15,000 steps, a few seconds; 5 for the smoke id.
EPISODES = {"goalbench/AntLabyrinth-v1": 50, "goalbench/AntLabyrinth-smoke-v1": 5}


def _cases(protocol: GoalReachingProtocol) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(protocol.seed)
    # Only the goal sampler and the nominal pose are used: no physics, so the hash needs no MuJoCo run.
    task = AntLabyrinthEnv(protocol.horizon)
    start = np.concatenate([task.nominal_start, np.zeros(task.model.nv)])
    return sampled_goal_cases(rng, task.sample_goals(protocol.episodes, rng), start)


class AntMazeProtocol(GoalReachingProtocol):
    version = 1
    seed = 3120  # fixed protocol seed (any constant; "312" for Fig 3.12)
    declaration = GoalReaching(
        episodes=EPISODES,
        success_threshold=SUCCESS_DISTANCE,
        normalise=True,
        cases=_cases,
        parameters=lambda protocol: {
            "maze": [list(row) for row in MAZE],
            "cell_size": CELL_SIZE,
            "wall_height": WALL_HEIGHT,
            "start_cell": list(START_CELL),
            "wall_clearance": WALL_CLEARANCE,
            "gear": GEAR,
            "timestep": TIMESTEP,
            "frame_skip": FRAME_SKIP,
            "start": "nominal pose at rest at the start cell's centre, no reset noise",
            "goals": "task sample_goals from the protocol seed",
        },
    )
