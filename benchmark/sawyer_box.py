"""Evaluators of the PyBullet Sawyer box-and-blocks tasks (thesis §5.1.4, App. E.1.3; Fig 5.4 left, Fig 5.5 left).

The 4-block task (``SawyerBoxBlocksProtocol``): cases, from the protocol's fixed seed, are ``EPISODES`` start states
(the blocks on the table at random places, the tray at the middle) and goal states s_f (Table E.1: half with every
block on the table, half with all in the tray), and per-episode env seeds. The cases are drawn by numpy alone, so they
do not depend on the physics engine. Metrics (``benchmark/protocol.py``'s schema): ``final_distance`` (the 12-D state
distance), ``min_distance``, ``return``; and the thesis's count (App. E.1.3: "the number of objects within 0.10 units
of their final goal"): ``blocks_at_goal_final`` (Fig 5.5's y value), ``blocks_at_goal_any`` (the most at once per
episode) and ``success_final`` / ``success_any`` (all four).

The red-block task (``SawyerBoxRedBlockProtocol``): ``EPISODES`` random starts (the tray anywhere in its range) and
seeds, the task's one goal. Fig 5.4's caption plots a normalised distance, App. E.1.3 a success for this panel
[INCONS]: the panel's metric is ``success_final``, the red block in the tray at the last step (``success_any``: at any
step), and ``final_distance`` is its distance to the tray's floor centre, unnormalised.

Fig E.1's goal-state version (``SawyerBoxRedBlockGoalProtocol``): the red-block task's kind of starts from its own
seed, each episode's goal the oracle s_g (the start with only the red block moved onto the tray's floor centre).
Metrics: ``success_final`` / ``success_any`` as the red-block task's, ``hand_distance_final`` (Fig E.1 (a): the end
effector's final distance to its place in s_g, which is where it started) and the shared ``final_distance`` (12-D).

Fig 5.4's image task (``SawyerBoxHandImageProtocol``): ``EPISODES`` random starts (the tray and the blocks anywhere,
the visual distractions) and seeds, the task's one goal, the hand's place. Metrics: ``final_distance`` (the hand's,
in metres), ``normalised_final_distance`` (Fig 5.4's caption: "1 is no better than a random policy"): the mean final
distance over the mean final distance of uniformly random actions from the same starts, the hand's random walk
computed in the cases by numpy (each action moves the hand's target by 0.06 · a within its box, which the PD motors
track; collisions with distractors are ignored there), and ``success_final`` / ``success_any`` (within
``HAND_AT_TARGET``). Its strips are the agent's own 48 px frames after the goal's picture.

All keep ``rollout_strips`` of the first test episodes, drawn by the task (PyBullet's TinyRenderer, front view).
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np

from .. import envs  # noqa: F401  (registers the goalbench ids)
from ..envs.sawyer_box import (
    ACTION_SCALE,
    AT_GOAL_DISTANCE,
    HAND_AT_TARGET,
    HAND_HIGH,
    HAND_LOW,
    IMAGE_SIZE,
    IN_TRAY_Y,
    NUM_BLOCKS,
    SUBSTEPS,
    TIMESTEP,
    TRAY_RANGE,
    TRAY_WALL_TOP,
    SawyerBoxHandImageEnv,
    SawyerBoxRedBlockEnv,
    blocks_at_goal,
    goal_states,
    random_states,
    red_block_in_tray,
    red_block_moved_in,
)
from .interfaces import Method
from .protocol import (
    STRIP_EPISODES,
    STRIP_FRAMES,
    EvaluationResult,
    GoalReaching,
    GoalReachingProtocol,
    drawn_rollout_strips,
    record_per_episode,
)

# task id -> number of episodes ([NS] in the thesis): 20 of 400 steps, 50 of 100; 3 for the smoke ids.
EPISODES = {"goalbench/SawyerBoxBlocks-v1": 20, "goalbench/SawyerBoxBlocks-smoke-v1": 3}
RED_BLOCK_EPISODES = {"goalbench/SawyerBoxRedBlock-v1": 50, "goalbench/SawyerBoxRedBlock-smoke-v1": 3}
GOAL_EPISODES = {"goalbench/SawyerBoxRedBlockGoal-v1": 50, "goalbench/SawyerBoxRedBlockGoal-smoke-v1": 3}
HAND_IMAGE_EPISODES = {"goalbench/SawyerBoxHandImage-v1": 50, "goalbench/SawyerBoxHandImage-smoke-v1": 3}


def _scene_parameters(protocol: GoalReachingProtocol) -> dict[str, float]:
    return {"action_scale": ACTION_SCALE, "timestep": TIMESTEP, "substeps": SUBSTEPS, "blocks": NUM_BLOCKS}


def _cases(protocol: GoalReachingProtocol) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(protocol.seed)
    return {
        "start_states": random_states(protocol.episodes, rng, tray_y=0.0),
        "goals": goal_states(protocol.episodes, rng),
        "episode_seeds": rng.integers(0, 2**31 - 1, size=protocol.episodes, dtype=np.int64),
    }


def _block_counts(protocol: GoalReachingProtocol, method: Method, result: EvaluationResult) -> None:
    """The thesis's per-block count and its all-four success (module docstring)."""
    counts = [blocks_at_goal(r["achieved_goal"], r["desired_goal"]).sum(axis=-1) for r in result.rollouts]
    record_per_episode(
        result,
        {
            "blocks_at_goal_final": [float(c[-1]) for c in counts],
            "blocks_at_goal_any": [float(c.max()) for c in counts],
            "success_final": [float(c[-1] == NUM_BLOCKS) for c in counts],
            "success_any": [float((c == NUM_BLOCKS).any()) for c in counts],
        },
    )


class SawyerBoxBlocksProtocol(GoalReachingProtocol):
    version = 1
    seed = 5108  # fixed protocol seed (any constant; "51" for §5.1)
    declaration = GoalReaching(
        episodes=EPISODES,
        success_threshold=AT_GOAL_DISTANCE,
        normalise=False,
        cases=_cases,
        parameters=lambda protocol: {**_scene_parameters(protocol), "at_goal_distance": AT_GOAL_DISTANCE},
        extra_metrics=(_block_counts, drawn_rollout_strips),
    )


def _red_block_cases(protocol: GoalReachingProtocol) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(protocol.seed)
    return {
        "start_states": random_states(protocol.episodes, rng),
        "episode_seeds": rng.integers(0, 2**31 - 1, size=protocol.episodes, dtype=np.int64),
    }


def _in_tray(protocol: GoalReachingProtocol, method: Method, result: EvaluationResult) -> None:
    """The red block in the tray (module docstring), replacing the distance-only success of the shared schema; the
    achieved goal is (red Y − tray Y, red Z)."""
    inside = [
        (np.abs(r["achieved_goal"][:, 0]) <= IN_TRAY_Y) & (r["achieved_goal"][:, 1] < TRAY_WALL_TOP)
        for r in result.rollouts
    ]
    record_per_episode(result, {"success_final": [i[-1] for i in inside], "success_any": [i.any() for i in inside]})


class SawyerBoxRedBlockProtocol(GoalReachingProtocol):
    version = 1
    seed = 5109  # fixed protocol seed (any constant)
    declaration = GoalReaching(
        episodes=RED_BLOCK_EPISODES,
        success_threshold=IN_TRAY_Y,
        normalise=False,
        cases=_red_block_cases,
        goals="task.fixed_goal",
        parameters=lambda protocol: {
            **_scene_parameters(protocol),
            "in_tray_y": IN_TRAY_Y,
            "tray_wall_top": TRAY_WALL_TOP,
            "tray_range": TRAY_RANGE,
            "goal": SawyerBoxRedBlockEnv.fixed_goal.tolist(),
        },
        extra_metrics=(_in_tray, drawn_rollout_strips),
    )


def _goal_state_cases(protocol: GoalReachingProtocol) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(protocol.seed)
    starts = random_states(protocol.episodes, rng)
    return {
        "start_states": starts,
        "goals": red_block_moved_in(starts),
        "episode_seeds": rng.integers(0, 2**31 - 1, size=protocol.episodes, dtype=np.int64),
    }


def _in_tray_and_hand(protocol: GoalReachingProtocol, method: Method, result: EvaluationResult) -> None:
    """The red block in the tray and the hand's final distance to s_g's (module docstring); states are 12-D here."""
    inside = [red_block_in_tray(r["achieved_goal"]) for r in result.rollouts]
    hand = [np.linalg.norm(r["achieved_goal"][-1, :2] - r["desired_goal"][:2]) for r in result.rollouts]
    record_per_episode(
        result,
        {
            "success_final": [i[-1] for i in inside],
            "success_any": [i.any() for i in inside],
            "hand_distance_final": hand,
        },
    )


class SawyerBoxRedBlockGoalProtocol(GoalReachingProtocol):
    version = 1
    seed = 5110  # fixed protocol seed (any constant)
    declaration = GoalReaching(
        episodes=GOAL_EPISODES,
        success_threshold=IN_TRAY_Y,
        normalise=False,
        cases=_goal_state_cases,
        parameters=lambda protocol: {
            **_scene_parameters(protocol),
            "in_tray_y": IN_TRAY_Y,
            "tray_wall_top": TRAY_WALL_TOP,
            "tray_range": TRAY_RANGE,
        },
        extra_metrics=(_in_tray_and_hand, drawn_rollout_strips),
    )


def _hand_image_strips(protocol: GoalReachingProtocol, method: Method, result: EvaluationResult) -> None:
    """``rollout_strips``: the goal's picture (the hand at its place), then the agent's own frames of the episode."""
    env = gym.make(protocol.task_id)
    task = env.unwrapped
    assert isinstance(task, SawyerBoxHandImageEnv)
    try:
        goal = task.goal_image()
    finally:
        env.close()
    strips = []
    for rollout in result.rollouts[:STRIP_EPISODES]:
        frames = rollout["observation"]
        steps = np.linspace(0, len(frames) - 1, STRIP_FRAMES).round().astype(int)
        strips.append(np.concatenate([goal[None], frames[steps]]))
    result.artifacts["rollout_strips"] = np.asarray(strips, dtype=np.uint8)


def _hand_image_cases(protocol: GoalReachingProtocol) -> dict[str, np.ndarray]:
    cases = _red_block_cases(protocol)  # the same kind of starts: the tray and the blocks anywhere
    rng = np.random.default_rng(
        [protocol.seed, 1]
    )  # the random walks' own stream: the starts stay the red block's kind
    hands = cases["start_states"][:, :2].copy()
    for _ in range(int(gym.spec(protocol.task_id).max_episode_steps or 0)):
        hands = np.clip(hands + ACTION_SCALE * rng.uniform(-1.0, 1.0, size=hands.shape), HAND_LOW, HAND_HIGH)
    return {**cases, "random_final_distance": np.linalg.norm(hands - SawyerBoxHandImageEnv.fixed_goal, axis=-1)}


def _normalised_by_random(protocol: GoalReachingProtocol, method: Method, result: EvaluationResult) -> None:
    """Fig 5.4's normalisation (module docstring)."""
    finals = np.array([np.linalg.norm(r["achieved_goal"][-1] - r["desired_goal"]) for r in result.rollouts])
    result.metrics["normalised_final_distance"] = float(
        finals.mean() / protocol.cases()["random_final_distance"].mean()
    )


class SawyerBoxHandImageProtocol(GoalReachingProtocol):
    version = 1
    seed = 5115  # fixed protocol seed (any constant)
    declaration = GoalReaching(
        episodes=HAND_IMAGE_EPISODES,
        success_threshold=HAND_AT_TARGET,
        normalise=False,
        cases=_hand_image_cases,
        goals="task.fixed_goal",
        parameters=lambda protocol: {
            **_scene_parameters(protocol),
            "image_size": IMAGE_SIZE,
            "tray_range": TRAY_RANGE,
            "goal": SawyerBoxHandImageEnv.fixed_goal.tolist(),
        },
        extra_metrics=(_normalised_by_random, _hand_image_strips),
    )
