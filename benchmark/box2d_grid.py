"""Evaluator of the tabular Box 2D grid (thesis Fig 2.1): goal reaching plus a probe of the derived reward.

(a) Goal reaching. The thesis commands one fixed desired outcome, so every episode starts in the start cell
    with the goal cell as goal; episodes differ only in the env seed (slip noise). The agent is the method's
    greedy policy; metrics follow the shared schema with the ODAC normalisation (final over initial
    distance) and success = ending in the goal cell (distance < 0.5 between cell centres).
(b) Reward probe (what Fig 2.1 shows). The method's reward r(s, a, g) at every free cell for the fixed goal,
    averaged over the 4 actions ([NS] which action Fig 2.1 draws; the mean is the action-free summary;
    per-action maps are stored too), against the env's sparse reward (0 at the goal cell, −1 elsewhere):

    * ``reward_ascent_success``: fraction of free non-goal cells from which greedy ascent on the map ends in
      the goal cell. Ascent repeatedly moves to the free 4-neighbour with the highest value if that value is
      strictly higher than the current cell's, else stops (ties between neighbours: the first of up, down,
      left, right). It measures whether the reward alone points the way to the goal from everywhere.
    * ``reward_distance_rank_correlation``: Spearman correlation over free cells between the map and minus
      the shortest-path distance (4-moves around the box) to the goal cell; 0 for a constant map.
    * ``sparse_*``: the same two numbers for the sparse reward, for comparison.
    * ``max_action_*``: the same two numbers for the map of max_a r(s, a, g) (the best reward available in
      each cell). Not in the thesis; reported because the mean over actions also averages in the moves
      away from the goal, so the two summaries can disagree on whether the reward is a monotone guide.

Artifacts: ``reward_map``, ``max_action_reward_map`` and ``sparse_reward_map`` (8×8, ``[row, column]``, row 0 at y = −4, NaN on walls),
``reward_map_per_action`` (4×8×8, up/down/left/right), ``wall_mask``, ``start_cell`` and ``goal_cell``
((column, row)), and the per-episode goal-reaching arrays.
"""

from __future__ import annotations

from typing import cast

import gymnasium as gym
import numpy as np
from scipy.sparse import csr_array
from scipy.sparse.csgraph import shortest_path
from scipy.stats import spearmanr

from .. import envs  # noqa: F401  (registers the goalbench ids)
from ..envs.box2d_grid import ACTION_NAMES, GRID_SIZE, SUCCESS_DISTANCE, Box2DGridEnv
from .interfaces import Method
from .protocol import EvaluationResult, GoalReaching, GoalReachingProtocol, fixed_start_and_goal_cases

# task id -> number of goal-reaching episodes ([NS] in the thesis; 100 gives a ±0.05 standard error on success).
EPISODES = {"goalbench/Box2DGrid-v1": 100, "goalbench/Box2DGrid-smoke-v1": 20}
# Neighbour offsets (d_column, d_row) in the tie-break order up, down, left, right.
_NEIGHBOURS = np.array([[0, 1], [0, -1], [-1, 0], [1, 0]], dtype=np.int64)


def _start_and_goal(task: Box2DGridEnv) -> tuple[np.ndarray, np.ndarray]:
    centres = task.cell_centres()
    return centres[task.start_index], centres[task.goal_index]


def _cases(protocol: GoalReachingProtocol) -> dict[str, np.ndarray]:
    start, goal = _start_and_goal(cast(Box2DGridEnv, gym.make(protocol.task_id).unwrapped))
    return fixed_start_and_goal_cases(protocol.seed, protocol.episodes, start, goal)


def _add_reward_probe(protocol: GoalReachingProtocol, method: Method, result: EvaluationResult) -> None:
    """(b) of the module docstring."""
    task = cast(Box2DGridEnv, gym.make(protocol.task_id).unwrapped)
    centres = task.cell_centres()
    goals = np.tile(_start_and_goal(task)[1], (len(centres), 1))
    reward = method.reward_function()
    per_action = np.stack(
        [
            np.asarray(reward(centres, np.full(len(centres), a, dtype=np.int64), goals), dtype=np.float64)
            for a in range(len(ACTION_NAMES))
        ],
        axis=1,
    )  # (S, A)
    derived = per_action.mean(axis=1)
    best_action = per_action.max(axis=1)
    sparse = np.asarray(task.compute_reward(centres, goals, None), dtype=np.float64)

    neighbours = _neighbour_table(task)
    distance = _shortest_path_to_goal(neighbours, task.goal_index)
    for prefix, values in (("", derived), ("max_action_", best_action), ("sparse_", sparse)):
        result.metrics[f"{prefix}reward_ascent_success"] = _ascent_success(values, neighbours, task.goal_index)
        result.metrics[f"{prefix}reward_distance_rank_correlation"] = _rank_correlation(values, -distance)

    cells = task.free_cells()
    result.artifacts.update(
        {
            "reward_map": _to_grid(derived, cells),
            "max_action_reward_map": _to_grid(best_action, cells),
            "reward_map_per_action": np.stack([_to_grid(per_action[:, a], cells) for a in range(per_action.shape[1])]),
            "sparse_reward_map": _to_grid(sparse, cells),
            "wall_mask": task.wall_mask(),
            "start_cell": cells[task.start_index].copy(),
            "goal_cell": cells[task.goal_index].copy(),
        }
    )


class Box2DGridProtocol(GoalReachingProtocol):
    version = 1
    seed = 2101  # fixed protocol seed (any constant; "21" for Fig 2.1)
    capabilities = ("agent", "reward_function")
    declaration = GoalReaching(
        episodes=EPISODES,
        success_threshold=SUCCESS_DISTANCE,
        normalise=True,
        cases=_cases,
        parameters=lambda protocol: {
            "reward_map_reduction": "mean over actions",
            "ascent": "strictly increasing 4-neighbour steps, ties up/down/left/right",
        },
        extra_metrics=(_add_reward_probe,),
    )


def _neighbour_table(task: Box2DGridEnv) -> np.ndarray:
    """(S, 4) state index of each free 4-neighbour (up, down, left, right); −1 where wall or outside."""
    cells = task.free_cells()
    targets = cells[:, None, :] + _NEIGHBOURS[None, :, :]
    inside = np.all((targets >= 0) & (targets < GRID_SIZE), axis=-1)
    index_grid = np.full((GRID_SIZE, GRID_SIZE), -1, dtype=np.int64)
    index_grid[cells[:, 1], cells[:, 0]] = np.arange(len(cells))
    clipped = np.clip(targets, 0, GRID_SIZE - 1)
    return np.where(inside, index_grid[clipped[..., 1], clipped[..., 0]], -1)


def _shortest_path_to_goal(neighbours: np.ndarray, goal: int) -> np.ndarray:
    rows, columns = np.nonzero(neighbours >= 0)
    size = len(neighbours)
    graph = csr_array((np.ones(len(rows)), (rows, neighbours[rows, columns])), shape=(size, size))
    return shortest_path(graph, unweighted=True, indices=goal)


def _ascent_success(values: np.ndarray, neighbours: np.ndarray, goal: int) -> float:
    neighbour_values = np.where(neighbours >= 0, values[np.maximum(neighbours, 0)], -np.inf)
    best = np.argmax(neighbour_values, axis=1)  # first maximum: the up/down/left/right tie-break
    best_value = neighbour_values[np.arange(len(values)), best]
    step = np.where(best_value > values, neighbours[np.arange(len(values)), best], np.arange(len(values)))
    position = np.arange(len(values))
    for _ in range(len(values)):  # values rise strictly along a path, so no path is longer than S − 1 moves
        position = step[position]
    starts = np.arange(len(values)) != goal
    return float(np.mean(position[starts] == goal))


def _rank_correlation(values: np.ndarray, reference: np.ndarray) -> float:
    if np.ptp(values) == 0:
        return 0.0  # a constant map carries no rank information
    return float(spearmanr(values, reference).statistic)  # pyright: ignore[reportAttributeAccessIssue]  (SciPy's result type is untyped)


def _to_grid(values: np.ndarray, cells: np.ndarray) -> np.ndarray:
    grid = np.full((GRID_SIZE, GRID_SIZE), np.nan)
    grid[cells[:, 1], cells[:, 0]] = values
    return grid
