"""Evaluator of Sawyer Push (thesis ODAC, App. B.4.1, Table B.2): push the puck, then place the hand.

The thesis commands one fixed desired outcome from one fixed start: every episode starts with the hand at
(−0.15, 0.50) and the puck 20 cm in front of it, with the goal puck (0.15, 0.65) and hand (0.05, 0.45)
(``goalbench.envs.sawyer_push``). The task is deterministic, so episodes differ only by their env seed,
which matters only to agents whose evaluation policy draws on it; 5 episodes show such spread cheaply. The
agent is the method's evaluation policy. Metrics follow the shared schema (``benchmark/protocol.py``), with
the components the thesis and the authors name:

* ``final_distance``: the 4-D state distance (hand XY, puck XY) to the goal at the last step;
* ``hand_distance`` / ``puck_distance``: the hand's and the puck's XY distances to their goals, last step;
* ``normalised_final_distance``: final over initial 4-D distance, the thesis's normalised final distance.
  With the fixed start and goal the initial distance is ‖(0.2, −0.05, 0.3, −0.05)‖ ≈ 0.367 for every
  method (the start settles within about 1 mm of the commanded one);
* ``success_final`` / ``success_any``: the 4-D distance below 0.06 m (the authors' threshold, see the task)
  at the last / any step;
* ``min_distance``, ``return`` (sum of the dense reward −‖achieved − desired‖).

Artifacts: the per-episode arrays of every metric. Rollouts: each episode's 4-D state trajectory and goal.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import gymnasium as gym
import numpy as np

from .. import envs  # noqa: F401  (registers the goalbench ids)
from ..envs.sawyer_push import (
    ACTION_SCALE,
    DESIRED_GOAL,
    HAND_HEIGHT,
    LAYOUTS,
    START_STATE,
    SUCCESS_DISTANCE,
    PushLayout,
    sample_layout_goals,
    sample_puck_starts,
    separated,
)
from ..envs.sawyer_scene import FRAME_SKIP, TIMESTEP
from .interfaces import Method
from .protocol import (
    CaseDrawer,
    EvaluationResult,
    GoalReaching,
    GoalReachingProtocol,
    ResultHook,
    fixed_start_and_goal_cases,
    sampled_goal_cases,
)

# task id -> number of episodes ([NS] in the thesis; see the module docstring). The smoke variant keeps CI fast.
EPISODES = {"goalbench/SawyerPush-v1": 5, "goalbench/SawyerPush-smoke-v1": 2}


class SawyerPushProtocol(GoalReachingProtocol):
    version = 1
    seed = 2405  # fixed protocol seed (any constant; "2" for ODAC's chapter)
    declaration = GoalReaching(
        episodes=EPISODES,
        success_threshold=SUCCESS_DISTANCE,
        normalise=True,
        cases=lambda protocol: fixed_start_and_goal_cases(protocol.seed, protocol.episodes, START_STATE, DESIRED_GOAL),
        parameters=lambda protocol: {
            "action_scale": ACTION_SCALE,
            "frame_skip": FRAME_SKIP,
            "timestep": TIMESTEP,
            "hand_height": HAND_HEIGHT,
        },
    )


# RIG's pushers and their state versions: 50 test goals ([NS]); 5 for the smoke ids.
RIG_TASKS = (
    "SawyerPushRIG",
    "VisualPusher",
    "SawyerPushRIGEasy",
    "VisualPusherEasy",
    "SawyerPushTwoPucks",
    "VisualMultiObjectPusher",
)
RIG_EPISODES = {
    f"goalbench/{name}{variant}": episodes
    for name in RIG_TASKS
    for variant, episodes in (("-v1", 50), ("-smoke-v1", 5))
}


def _layout(protocol: GoalReachingProtocol) -> PushLayout:
    kwargs = gym.spec(protocol.task_id).kwargs
    return LAYOUTS[kwargs.get("layout") or kwargs["state_kwargs"]["layout"]]


def _layout_parameters(protocol: GoalReachingProtocol) -> dict[str, Any]:
    layout = _layout(protocol)
    boxes = {
        "hand_box": layout.hand_box,
        "hand_goal_box": layout.hand_goal_box,
        **(
            {"puck_goal_box": layout.puck_goal_boxes[0]}
            if layout.pucks == 1
            else {f"puck_{index + 1}_goal_box": box for index, box in enumerate(layout.puck_goal_boxes)}
        ),
    }
    return {
        "action_scale": layout.action_scale,
        "frame_skip": FRAME_SKIP,
        "timestep": TIMESTEP,
        "hand_height": HAND_HEIGHT,
        **{name: [box[0].tolist(), box[1].tolist()] for name, box in boxes.items()},
        "image_size": gym.spec(protocol.task_id).kwargs.get("size"),
    }


def _layout_goal_cases(protocol: GoalReachingProtocol) -> dict[str, np.ndarray]:
    layout, rng = _layout(protocol), np.random.default_rng(protocol.seed)
    cases = sampled_goal_cases(rng, sample_layout_goals(layout, protocol.episodes, rng), layout.start_state)
    if layout.random_puck_starts:  # drawn after the goals and seeds, so one-puck cases are unchanged
        cases["start_states"] = sample_puck_starts(layout, protocol.episodes, rng)
    return cases


def layout_goals(
    episodes: Mapping[str, int],
    cases: CaseDrawer = _layout_goal_cases,
    extra_metrics: tuple[ResultHook, ...] = (),
) -> GoalReaching:
    """The declaration of a pusher evaluated on goals of its layout's own distribution, in metres (not normalised)."""
    return GoalReaching(
        episodes=episodes,
        success_threshold=SUCCESS_DISTANCE,
        normalise=False,
        cases=cases,
        parameters=_layout_parameters,
        extra_metrics=extra_metrics,
    )


class SawyerPushRIGProtocol(GoalReachingProtocol):
    """Evaluator of RIG's Visual Pusher and Visual Multi-Object Pusher (thesis §3.1.2, Fig 3.3) and of their state
    versions.

    Cases: goals from the layout's own distribution (hand and puck goals uniform in their boxes, their objects
    apart so that each can be shown in a goal image) drawn with the protocol's fixed seed, each from the
    authors' start (hand (0, 0.5); one puck at (0, 0.6), or two pucks drawn in their halves from the same seed);
    the image versions get the image of the goal state. Metrics from ground-truth states, not normalised (the
    thesis reports metres): ``final_distance`` (the whole state), ``hand_distance`` and each puck's distance
    (``puck_distance``; ``puck_1_distance``, ``puck_2_distance``) — RIG's "distance of objects (including the
    arm) to their goals" — at the last step, ``success_final`` / ``success_any`` below 0.06 m,
    ``min_distance``, ``return``.
    """

    version = 1
    seed = 3104  # fixed protocol seed (any constant; "3" for the RIG chapter)
    declaration = layout_goals(RIG_EPISODES)


VARIABLE_OBJECTS = "variable_objects/"  # the prefix of the variable-object test's cases, metrics and artifacts


def variable_object_cases(protocol: GoalReachingProtocol) -> dict[str, np.ndarray]:
    """The variable-object test's episodes (:class:`SawyerPushTwoPucksProtocol`), from a seed of their own."""
    layout, rng = _layout(protocol), np.random.default_rng(protocol.seed + 1)
    goals, starts, present = [], [], []
    counts = np.arange(protocol.episodes) % 3  # 0, 1, 2 pucks, in turn
    for count in counts:
        while True:
            goal = sample_layout_goals(layout, 1, rng)[0]
            start = sample_puck_starts(layout, 1, rng)[0]
            shown = np.zeros(layout.pucks, dtype=bool)
            shown[rng.choice(layout.pucks, size=count, replace=False)] = True
            shown_goal = goal.copy()
            for index in np.flatnonzero(~shown):  # an absent puck stays at its start
                shown_goal[2 + 2 * index : 4 + 2 * index] = start[2 + 2 * index : 4 + 2 * index]
            if separated(shown_goal):
                break
        goals.append(goal)
        starts.append(start)
        present.append(shown)
    return {
        "goals": np.array(goals),
        "start_states": np.array(starts),
        "present_pucks": np.array(present),
        "episode_seeds": rng.integers(0, 2**31 - 1, size=protocol.episodes, dtype=np.int64),
    }


def _with_variable_object_cases(protocol: GoalReachingProtocol) -> dict[str, np.ndarray]:
    variable = variable_object_cases(protocol)
    return {**_layout_goal_cases(protocol), **{VARIABLE_OBJECTS + key: value for key, value in variable.items()}}


def _add_variable_object_test(protocol: GoalReachingProtocol, method: Method, result: EvaluationResult) -> None:
    """Run the variable-object episodes and add their metrics, and the per-object distance of both tests."""
    variable = variable_object_cases(protocol)
    mixed = protocol.run_episodes(method, variable, reset_options=("present_pucks",))
    pucks = _layout(protocol).pucks
    puck_keys = [f"puck_{index + 1}_distance" for index in range(pucks)]
    both_pucks = np.ones((protocol.episodes, pucks), dtype=bool)
    for scored, shown, prefix in ((result, both_pucks, ""), (mixed, variable["present_pucks"], VARIABLE_OBJECTS)):
        hand = scored.artifacts["per_episode/hand_distance"]
        distances = np.stack([scored.artifacts[f"per_episode/{key}"] for key in puck_keys], axis=1)
        objects = (hand + (distances * shown).sum(axis=1)) / (1 + shown.sum(axis=1))
        result.metrics[f"{prefix}object_distance"] = float(objects.mean())
        result.artifacts[f"{prefix}per_episode/object_distance"] = objects
        if prefix:
            result.metrics.update({prefix + key: value for key, value in mixed.metrics.items()})
            result.artifacts.update({prefix + key: value for key, value in mixed.artifacts.items()})
            result.artifacts[prefix + "present_pucks"] = shown
    result.rollouts.extend(mixed.rollouts)


class SawyerPushTwoPucksProtocol(GoalReachingProtocol):
    """The two-puck evaluator (version 2) with RIG's variable-object test (thesis Fig 3.6): the version-1 episodes
    (both pucks, RIG's pusher evaluator), then as many again in which the scene holds 0, 1 or 2 pucks (a third
    each, which puck at random for one), the policy trained with both.

    An absent puck is hidden from the agent's view and the physics and its goal is where it stays
    (``present_pucks`` reset option of the task), so the distances count the present objects only. For a
    comparison across object counts, ``object_distance`` is the mean XY distance of the present objects (the hand
    and each present puck) to their goals at the last step. Metrics of the test episodes carry the prefix
    ``variable_objects/``; the version-1 metrics are unchanged. Cases whose absent puck would overlap another
    object of the goal image are redrawn.
    """

    version = 2
    seed = SawyerPushRIGProtocol.seed
    declaration = layout_goals(
        RIG_EPISODES, cases=_with_variable_object_cases, extra_metrics=(_add_variable_object_test,)
    )


# Skew-Fit's Visual Pusher and its state version: 50 test goals ([NS]; the authors evaluate 10 episodes of fresh
# goals per epoch), 5 for the smoke ids.
SKEWFIT_EPISODES = {
    f"goalbench/{name}{variant}": episodes
    for name in ("SawyerPushSkewFit", "VisualPusherSkewFit")
    for variant, episodes in (("-v1", 50), ("-smoke-v1", 5))
}


class SawyerPushSkewFitProtocol(GoalReachingProtocol):
    """Evaluator of Skew-Fit's Visual Pusher (thesis Fig 3.14, App. C.2.4) and of its state version.

    Built as RIG's pusher evaluator, with a seed of its own: test goals from the layout's own distribution (the
    authors evaluate on "reset_of_env" goals, the env's goal distribution shown through ``set_to_goal``; the
    thesis: "test goals sampled uniformly over valid states"), hand goals uniform in the 10 × 10 cm box and puck
    goals in the 30 × 20 cm box, hand and puck apart, drawn with the fixed seed; every episode from the authors'
    start (hand (0, 0.5), puck (0, 0.6)); the image version gets the image of the goal state. The thesis's
    metric is ``puck_distance``, the puck's XY distance to its goal at the last step (the authors' "Final
    puck_distance"); ``hand_distance`` and ``final_distance`` (the 4-D state) are reported beside it, with
    ``success_final`` / ``success_any`` below 0.06 m, ``min_distance`` and ``return``, all in metres, not
    normalised.
    """

    version = 1
    seed = 3214  # fixed protocol seed (any constant; "3" for the chapter, "14" for Fig 3.14)
    declaration = layout_goals(SKEWFIT_EPISODES)
