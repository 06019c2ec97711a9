"""Evaluators of TDM's locomotion tasks (thesis §4.1.4, Fig 4.2 c-e and Fig D.1; App. D.1.1.6): Half-Cheetah goal
velocity, Ant goal position (and its Fig D.1 variant with targets up to 5 m), Ant goal position and velocity.

The thesis plots the final distance to the goal of test rollouts whose goals are drawn as the training goals are
(v* ~ U[−6, 6]; the ant's targets uniform in their boxes; the number of test rollouts is [NS]). Here each evaluator
draws its test goals once from its own fixed seed with the task's ``sample_goals``, and each episode starts from the
task's own seeded reset (Gym's nominal pose plus its reset noise; the per-episode env seeds are in the cases). The
agent is the method's evaluation policy, reset with the goal and the horizon (TDM's τ). Episodes end at the horizon or
when the goal is reached (the task's ``success_distance``, module ``goalbench.envs.tdm_locomotion``), so the final
distance of a reached goal is the distance when it was reached. Metrics follow the shared schema
(``benchmark/protocol.py``):

* ``final_distance``: the task's distance at the last step (|v − v*| for the cheetah; the ℓ1 torso-XY distance for
  the ant position task; 0.1·ℓ1 position + 0.9·ℓ1 velocity for the position-and-velocity task, which also reports
  ``position_distance`` and ``velocity_distance``, its two unweighted parts);
* ``success_final`` / ``success_any``: the distance below the task's threshold at the last / any step;
  ``min_distance``, ``return`` (the sum of the dense reward −distance). No normalisation: the thesis plots raw
  distances.

Artifacts: the per-episode arrays of every metric. Rollouts: each episode's achieved goals and its goal.
"""

from __future__ import annotations

from typing import Any, cast

import gymnasium as gym
import numpy as np

from .. import envs  # noqa: F401  (registers the goalbench ids)
from ..envs.ant_full_state import FRAME_SKIP, RESET_NOISE_SCALE, TIMESTEP
from ..envs.tdm_locomotion import (
    ANT_GEAR,
    CHEETAH_FRAME_SKIP,
    CHEETAH_SUCCESS_DISTANCE,
    POSITION_SUCCESS_DISTANCE,
    POSITION_VELOCITY_SUCCESS_DISTANCE,
    POSITION_WEIGHT,
    VELOCITY_WEIGHT,
    EndsAtGoal,
)
from .protocol import GoalReaching, GoalReachingProtocol

CHEETAH_EPISODES = {"goalbench/HalfCheetahGoalVelocity-v1": 50, "goalbench/HalfCheetahGoalVelocity-smoke-v1": 5}
POSITION_EPISODES = {
    "goalbench/AntGoalPosition-v1": 50,
    "goalbench/AntGoalPosition-smoke-v1": 5,
    "goalbench/AntGoalPositionMax5-v1": 50,  # Fig D.1's targets up to 5 m
    "goalbench/AntGoalPositionMax5-smoke-v1": 5,
}
POSITION_VELOCITY_EPISODES = {
    "goalbench/AntGoalPositionVelocity-v1": 50,
    "goalbench/AntGoalPositionVelocity-smoke-v1": 5,
}


def _cases(protocol: GoalReachingProtocol) -> dict[str, np.ndarray]:
    """Test goals from the task's own goal box and then per-episode env seeds, both from the protocol seed (building
    the task runs no physics, so the hash does not depend on MuJoCo's last bits)."""
    rng = np.random.default_rng(protocol.seed)
    env = gym.make(protocol.task_id)
    try:
        goals = cast(EndsAtGoal, env.unwrapped).sample_goals(protocol.episodes, rng)
    finally:
        env.close()
    return {"goals": goals, "episode_seeds": rng.integers(0, 2**31 - 1, size=protocol.episodes, dtype=np.int64)}


def _parameters(protocol: GoalReachingProtocol, **task: Any) -> dict[str, Any]:
    env = gym.make(protocol.task_id)
    try:
        unwrapped = cast(EndsAtGoal, env.unwrapped)
        box = {"goal_low": unwrapped.goal_low.tolist(), "goal_high": unwrapped.goal_high.tolist()}
        names = {"goal_names": list(unwrapped.goal_names)}
    finally:
        env.close()
    return {
        **box,
        **names,
        "timestep": TIMESTEP,
        "reset_noise_scale": RESET_NOISE_SCALE,
        "start": "task reset (Gym's nominal pose + reset noise)",
        "goals": "task sample_goals from the protocol seed",
        "terminates": "when the distance is below the success threshold",
        **task,
    }


class HalfCheetahGoalVelocityProtocol(GoalReachingProtocol):
    version = 1
    seed = 4121  # fixed protocol seed (any constant; "42" for Fig 4.2, "1" for the cheetah)
    declaration = GoalReaching(
        episodes=CHEETAH_EPISODES,
        success_threshold=CHEETAH_SUCCESS_DISTANCE,
        normalise=False,
        cases=_cases,
        parameters=lambda protocol: _parameters(protocol, frame_skip=CHEETAH_FRAME_SKIP, distance="|v - v*|"),
        starts=None,  # the task's own seeded reset
    )


class AntGoalPositionProtocol(GoalReachingProtocol):
    version = 1
    seed = 4122  # unused: each task has its own seed below
    declaration = GoalReaching(
        episodes=POSITION_EPISODES,
        success_threshold=POSITION_SUCCESS_DISTANCE,
        normalise=False,
        cases=_cases,
        parameters=lambda protocol: _parameters(protocol, gear=ANT_GEAR, frame_skip=FRAME_SKIP, distance="l1 torso XY"),
        starts=None,
        seeds={
            "goalbench/AntGoalPosition-v1": 4122,
            "goalbench/AntGoalPosition-smoke-v1": 4122,
            "goalbench/AntGoalPositionMax5-v1": 4125,  # Fig D.1
            "goalbench/AntGoalPositionMax5-smoke-v1": 4125,
        },
    )


class AntGoalPositionVelocityProtocol(GoalReachingProtocol):
    version = 1
    seed = 4123
    declaration = GoalReaching(
        episodes=POSITION_VELOCITY_EPISODES,
        success_threshold=POSITION_VELOCITY_SUCCESS_DISTANCE,
        normalise=False,
        cases=_cases,
        parameters=lambda protocol: _parameters(
            protocol,
            gear=ANT_GEAR,
            frame_skip=FRAME_SKIP,
            distance="position_weight * l1 torso XY + velocity_weight * l1 torso XY displacement per step",
            position_weight=POSITION_WEIGHT,
            velocity_weight=VELOCITY_WEIGHT,
        ),
        starts=None,
    )
