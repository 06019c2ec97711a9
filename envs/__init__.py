"""goalbench tasks, registered with Gymnasium under versioned ``goalbench/<Name>-v<N>`` ids.

Every task has a reduced-horizon ``-smoke`` variant for CI. Importing this package registers them.

Importing Gymnasium-Robotics (the Fetch tasks, the Ant labyrinth's map) prints a notice, kept in
``farama_notifications``, that its Adroit hand envs' rewards changed in 1.2.1; goalbench uses no Adroit env, so this
package drops that one notice before any task module imports Gymnasium-Robotics (every other notice is kept).
"""

from gymnasium.envs.registration import register, registry

from .headless_gl import choose_mujoco_gl

choose_mujoco_gl()  # before any task module imports MuJoCo (envs/headless_gl.py)


def _drop_adroit_notice() -> None:
    """Remove Gymnasium-Robotics' Adroit notice from those its ``__init__`` prints at import (module docstring)."""
    try:
        from farama_notifications import notifications
    except ImportError:  # no notices to print
        return
    robotics = notifications.get("gymnasium_robotics")
    if isinstance(robotics, dict):
        for version in [version for version, notice in robotics.items() if "AdroitHand" in str(notice)]:
            del robotics[version]


_drop_adroit_notice()

# (id, entry point, full horizon, smoke horizon, kwargs)
TASKS = (
    ("FourRooms-v1", "goalbench.envs.four_rooms:FourRoomsEnv", 8, 4, {}),
    ("Box2DGrid-v1", "goalbench.envs.box2d_grid:Box2DGridEnv", 30, 15, {}),
    ("FetchPush-v1", "goalbench.envs.fetch_push:FetchPushTask", 50, 10, {}),
    # Fig C.4's Fetch Reach (the gripper is the goal); smoke horizon 10, as Fetch Push's.
    ("FetchReach-v1", "goalbench.envs.fetch_reach:FetchReachTask", 50, 10, {}),
    # Fig C.4's third Fetch task, Pick and Place (the object to goals on the table or in the air); smoke horizon 10.
    ("FetchPickAndPlace-v1", "goalbench.envs.fetch_pick_and_place:FetchPickAndPlaceTask", 50, 10, {}),
    # Fig 2.4's Fetch: one fixed desired goal far from the start (envs/fetch_push.py); FetchPush-v1 is Fig B.2's.
    ("FetchPushFixedGoal-v1", "goalbench.envs.fetch_push:FetchPushTask", 50, 10, {"fixed_goal_offset": (0.15, 0.15)}),
    # Smoke horizon 30: long enough to show progress around the box (going around it takes about 50 steps).
    ("Box2D-v1", "goalbench.envs.box2d:Box2DEnv", 100, 30, {}),
    # Smoke horizon 25: a quarter of the thesis's 100 steps, enough for the ant to move off its start.
    ("AntFullState-v1", "goalbench.envs.ant_full_state:AntFullStateEnv", 100, 25, {}),
    # Skew-Fit's Ant labyrinth (Fig 3.12): path length 300 (Table C.5); smoke 50, enough to leave the start.
    ("AntLabyrinth-v1", "goalbench.envs.ant_maze:AntMazeEnv", 300, 50, {}),
    # Smoke horizon 30: enough for the hand to reach the handle (about 30 steps from its start).
    ("SawyerWindow-v1", "goalbench.envs.metaworld_articulated:SawyerWindowEnv", 100, 30, {}),
    ("SawyerFaucet-v1", "goalbench.envs.metaworld_articulated:SawyerFaucetEnv", 100, 30, {}),
    # Smoke horizon 40: long enough for a scripted push and the hand's return (about 37 steps).
    ("SawyerPush-v1", "goalbench.envs.sawyer_push:SawyerPushEnv", 100, 40, {}),
    # RIG's Visual Reacher: the state task and its 48 px image version (smoke horizon 15: enough for the hand
    # to cover two thirds of its box).
    ("SawyerReachXY-v1", "goalbench.envs.sawyer_reach:SawyerReachXYEnv", 50, 15, {}),
    (
        "VisualReacher-v1",
        "goalbench.envs.image_goal:ImageGoalEnv",
        50,
        15,
        {"state_task": "goalbench.envs.sawyer_reach:SawyerReachXYEnv", "size": 48},
    ),
    # RIG's Visual Pusher: the state task (the authors' SawyerPushNIPS-v0 layout) and its 84 px image version,
    # RIG's resolution; horizon 100, the authors' RIG path length (smoke 20).
    ("SawyerPushRIG-v1", "goalbench.envs.sawyer_push:SawyerPushEnv", 100, 20, {"layout": "rig"}),
    (
        "VisualPusher-v1",
        "goalbench.envs.image_goal:ImageGoalEnv",
        100,
        20,
        {"state_task": "goalbench.envs.sawyer_push:SawyerPushEnv", "state_kwargs": {"layout": "rig"}, "size": 84},
    ),
    # Fig C.3's easier Visual Pusher: the goal space three quarters as wide.
    ("SawyerPushRIGEasy-v1", "goalbench.envs.sawyer_push:SawyerPushEnv", 100, 20, {"layout": "rig_easy"}),
    (
        "VisualPusherEasy-v1",
        "goalbench.envs.image_goal:ImageGoalEnv",
        100,
        20,
        {"state_task": "goalbench.envs.sawyer_push:SawyerPushEnv", "state_kwargs": {"layout": "rig_easy"}, "size": 84},
    ),
    # Skew-Fit's Visual Pusher (App. C.2.4): its goal boxes, path length 50 (Table C.4), 48 px (App. C.2.3.5);
    # smoke 20, as RIG's pushers (enough to get behind the puck and start a push).
    ("SawyerPushSkewFit-v1", "goalbench.envs.sawyer_push:SawyerPushEnv", 50, 20, {"layout": "skewfit"}),
    (
        "VisualPusherSkewFit-v1",
        "goalbench.envs.image_goal:ImageGoalEnv",
        50,
        20,
        {"state_task": "goalbench.envs.sawyer_push:SawyerPushEnv", "state_kwargs": {"layout": "skewfit"}, "size": 48},
    ),
    # RIG's Visual Multi-Object Pusher: two pucks, each with its goal in its own half (same horizon and size).
    ("SawyerPushTwoPucks-v1", "goalbench.envs.sawyer_push:SawyerPushEnv", 100, 20, {"layout": "rig_two_pucks"}),
    (
        "VisualMultiObjectPusher-v1",
        "goalbench.envs.image_goal:ImageGoalEnv",
        100,
        20,
        {
            "state_task": "goalbench.envs.sawyer_push:SawyerPushEnv",
            "state_kwargs": {"layout": "rig_two_pucks"},
            "size": 84,
        },
    ),
    # Visual Door (RIG, Skew-Fit): horizon 100 (Skew-Fit's), 48 px; smoke 20: enough to hook the handle and pull.
    ("SawyerDoor-v1", "goalbench.envs.sawyer_door:SawyerDoorEnv", 100, 20, {}),
    (
        "VisualDoor-v1",
        "goalbench.envs.image_goal:ImageGoalEnv",
        100,
        20,
        {"state_task": "goalbench.envs.sawyer_door:SawyerDoorEnv", "size": 48},
    ),
    # Fig C.7 / Table C.2's VAE-only study: Visual Door's image env under its own id, so that its fixed evaluator is
    # the density protocol (benchmark/door_density.py) and the method renders its training images through it.
    (
        "VisualDoorDensity-v1",
        "goalbench.envs.image_goal:ImageGoalEnv",
        100,
        20,
        {"state_task": "goalbench.envs.sawyer_door:SawyerDoorEnv", "size": 48},
    ),
    # Skew-Fit's door: the hand and the door are never reset between episodes (only the goal changes).
    ("SawyerDoorResetFree-v1", "goalbench.envs.sawyer_door:SawyerDoorEnv", 100, 20, {"reset_free": True}),
    (
        "VisualDoorResetFree-v1",
        "goalbench.envs.image_goal:ImageGoalEnv",
        100,
        20,
        {"state_task": "goalbench.envs.sawyer_door:SawyerDoorEnv", "state_kwargs": {"reset_free": True}, "size": 48},
    ),
    # Visual Pick and Place / Pickup: horizon 50 (Skew-Fit's), 48 px; smoke 15: enough to grasp and lift.
    ("SawyerPickup-v1", "goalbench.envs.sawyer_pickup:SawyerPickupEnv", 50, 15, {}),
    (
        "VisualPickup-v1",
        "goalbench.envs.image_goal:ImageGoalEnv",
        50,
        15,
        {"state_task": "goalbench.envs.sawyer_pickup:SawyerPickupEnv", "size": 48},
    ),
)


def _register_all() -> None:
    for task_id, entry_point, horizon, smoke_horizon, kwargs in TASKS:
        name, version = task_id.rsplit("-", 1)
        for full_id, steps in ((f"goalbench/{task_id}", horizon), (f"goalbench/{name}-smoke-{version}", smoke_horizon)):
            if full_id not in registry:
                register(
                    id=full_id,
                    entry_point=entry_point,
                    max_episode_steps=steps,
                    kwargs={**kwargs, "max_episode_steps": steps},
                )


_register_all()


def task_ids(include_smoke: bool = True) -> list[str]:
    """All registered goalbench task ids."""
    return sorted(i for i in registry if i.startswith("goalbench/") and (include_smoke or "-smoke-" not in i))
