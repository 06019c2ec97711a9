"""Physics fingerprints of goalbench's own MuJoCo and PyBullet scenes: a fixed start, 40 fixed pseudo-random actions, and the
states reached, compared with the values stored in ``physics_fingerprints.json``. Random actions seldom touch an
object, so the scripted pusher, picker and block placer (``policies.py``) are fingerprinted too: their trajectories
pin the puck's friction and mass, the claws' grasp and the PyBullet gripper's.

A change to a scene, to the shared Sawyer scene or to MuJoCo or PyBullet itself that moves any trajectory by more than
``TOLERANCE`` fails here, so results of different goalbench versions are known to come from the same physics
(or a task gets a new version). After an intended change: ``python tests/test_physics_fingerprints.py --write``
prints the new values and writes them (only then, and the task ids' versions should be bumped).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import goalbench.envs  # noqa: F401
import gymnasium as gym
import numpy as np
import pytest
from goalbench.envs.goal_sets import load_goal_set
from goalbench.envs.sawyer_pickup import held
from goalbench.envs.sawyer_push import DESIRED_GOAL
from policies import PolicyAgent, PusherScriptedPolicy, ScriptedPickupAgent, push_policy, sawyer_blocks_in_focus

STORED = Path(__file__).with_name("physics_fingerprints.json")
TOLERANCE = 1e-6  # metres / radians: far below any physical effect, above run-to-run floating-point noise
STEPS = 40
# Every task whose physics goalbench builds itself (the Fetch and Meta-World tasks keep their libraries' scenes).
TASKS = (
    "goalbench/SawyerReachXY-v1",
    "goalbench/SawyerPush-v1",
    "goalbench/SawyerPushRIG-v1",
    "goalbench/SawyerPushSkewFit-v1",
    "goalbench/SawyerPushTwoPucks-v1",
    "goalbench/SawyerDoor-v1",
    "goalbench/SawyerPickup-v1",
    "goalbench/Box2D-v1",
    "goalbench/AntFullState-v1",
    "goalbench/AntLabyrinth-v1",
    "goalbench/HalfCheetahGoalVelocity-v1",
    "goalbench/AntGoalPosition-v1",
    "goalbench/AntGoalPositionMax5-v1",
    "goalbench/AntGoalPositionVelocity-v1",
    "goalbench/Reacher7Dof-v1",
    "goalbench/Pusher3Dof-v1",
    "goalbench/Navigation2D-v1",
    "goalbench/AntNavigation-v1",
    "goalbench/SawyerPushAndReach-v1",
    "goalbench/SawyerBoxBlocks-v1",
    "goalbench/CheetahVelocity-v1",
    "goalbench/AntDirection-v1",
)


def fingerprint(task_id: str) -> list[list[float]]:
    """The achieved goal every 10 steps from the task's default start, toward a goal of its own distribution,
    under actions drawn from a generator seeded by the task's name."""
    env = gym.make(task_id).unwrapped
    try:
        observation, _ = env.reset(seed=0, options={"goal": env.sample_goals(1, np.random.default_rng(0))[0]})
        rng = np.random.default_rng(sum(task_id.encode()))
        states = [observation["achieved_goal"].tolist()]
        for step in range(1, STEPS + 1):
            observation, *_ = env.step(rng.uniform(-1.0, 1.0, env.action_space.shape).astype(np.float32))
            if step % 10 == 0:
                states.append(observation["achieved_goal"].tolist())
        return states
    finally:
        env.close()


SCRIPTED_EVERY = 5  # contact is made and broken within a few steps
SCRIPTED_STEPS = 50


def first_held_test_goal(env: gym.Env) -> np.ndarray:
    return next(goal for goal in load_goal_set("sawyer_pickup_test") if held(goal))


# Name → (task, the goal the episode is reset to, the scripted agent). Each pushes or lifts the object within the
# steps recorded: the pusher moves the puck of each one-puck layout to its goal, the picker lifts the object and
# holds it in the air (it slips slowly in the claws), the placer grips block 0, carries it to its goal and lets go.
SCRIPTED = {
    "goalbench/SawyerPush-v1 scripted push": (
        "goalbench/SawyerPush-v1",
        lambda env: DESIRED_GOAL,
        lambda: PolicyAgent(push_policy),
    ),
    "goalbench/SawyerPushRIG-v1 scripted push": (
        "goalbench/SawyerPushRIG-v1",
        lambda env: env.sample_goals(1, np.random.default_rng(0))[0],
        lambda: PolicyAgent(push_policy),
    ),
    "goalbench/SawyerPushSkewFit-v1 scripted push": (
        "goalbench/SawyerPushSkewFit-v1",
        lambda env: env.sample_goals(1, np.random.default_rng(0))[0],
        lambda: PolicyAgent(push_policy),
    ),
    "goalbench/SawyerPickup-v1 scripted pick": ("goalbench/SawyerPickup-v1", first_held_test_goal, ScriptedPickupAgent),
    "goalbench/Pusher3Dof-v1 scripted push": (
        "goalbench/Pusher3Dof-v1",
        lambda env: env.sample_goals(1, np.random.default_rng(0))[0],
        lambda: PolicyAgent(PusherScriptedPolicy()),
    ),
    "goalbench/SawyerBoxBlocks-v1 scripted place": (
        "goalbench/SawyerBoxBlocks-v1",
        lambda env: env.sample_goals(1, np.random.default_rng(1))[0],  # rng(0) draws the start's own places
        lambda: PolicyAgent(sawyer_blocks_in_focus),
    ),
}


def scripted_fingerprint(name: str) -> list[list[float]]:
    """The achieved goal (hand and object) every ``SCRIPTED_EVERY`` steps while the scripted agent pushes or lifts."""
    task_id, goal_for, make_agent = SCRIPTED[name]
    env = gym.make(task_id).unwrapped
    try:
        observation, _ = env.reset(seed=0, options={"goal": goal_for(env)})
        agent = make_agent()
        agent.reset(observation, SCRIPTED_STEPS)
        states = [observation["achieved_goal"].tolist()]
        for step in range(1, SCRIPTED_STEPS + 1):
            observation, *_ = env.step(np.asarray(agent.act(observation), dtype=np.float32))
            if step % SCRIPTED_EVERY == 0:
                states.append(observation["achieved_goal"].tolist())
        return states
    finally:
        env.close()


def all_fingerprints() -> dict[str, list[list[float]]]:
    return {
        **{task_id: fingerprint(task_id) for task_id in TASKS},
        **{name: scripted_fingerprint(name) for name in SCRIPTED},
    }


@pytest.mark.parametrize("task_id", TASKS)
def test_physics_matches_the_stored_fingerprint(task_id):
    stored = json.loads(STORED.read_text())
    assert task_id in stored, (
        f"no stored fingerprint for {task_id}: run python tests/test_physics_fingerprints.py --write"
    )
    np.testing.assert_allclose(fingerprint(task_id), stored[task_id], atol=TOLERANCE, rtol=0)


@pytest.mark.parametrize("name", SCRIPTED)
def test_scripted_contact_matches_the_stored_fingerprint(name):
    stored = json.loads(STORED.read_text())
    assert name in stored, f"no stored fingerprint for {name}: run python tests/test_physics_fingerprints.py --write"
    states = scripted_fingerprint(name)
    np.testing.assert_allclose(states, stored[name], atol=TOLERANCE, rtol=0)
    start, end = np.asarray(states[0]), np.asarray(states[-1])
    assert np.linalg.norm(end[2:4] - start[2:4]) > 0.05, "the scripted agent no longer moves the object"


if __name__ == "__main__":
    if sys.argv[1:] != ["--write"]:
        sys.exit("usage: python tests/test_physics_fingerprints.py --write  (after an intended physics change)")
    STORED.write_text(json.dumps(all_fingerprints(), indent=1) + "\n")
    print(f"wrote {STORED}")
