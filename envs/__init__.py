"""goalbench tasks, registered with Gymnasium under versioned ``goalbench/<Name>-v<N>`` ids.

One row of ``TASKS`` per task holds its env, its horizon, its reduced-horizon ``-smoke`` variant for CI and its
fixed evaluator (a state task and its image-goal version: one ``with_image_version`` row). Importing this package
registers them.

Importing Gymnasium-Robotics (the Fetch tasks, the Ant labyrinth's map) prints a notice, kept in
``farama_notifications``, that its Adroit hand envs' rewards changed in 1.2.1; goalbench uses no Adroit env, so this
package drops that one notice before any task module imports Gymnasium-Robotics (every other notice is kept).
"""

from dataclasses import dataclass, field
from typing import Any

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


@dataclass(frozen=True)
class Task:
    """One task: its Gymnasium entry point and kwargs, its horizon and its smoke variant's, and the fixed evaluator of
    both variants, named by import path (``package.module:Class``; ``goalbench.benchmark.registry`` imports it, so
    this package never imports the benchmark above it)."""

    name: str  # "<Name>-v<N>": registered as goalbench/<Name>-v<N> and goalbench/<Name>-smoke-v<N>
    entry_point: str
    horizon: int
    smoke_horizon: int
    protocol: str
    kwargs: dict[str, Any] = field(default_factory=dict)

    @property
    def task_id(self) -> str:
        return f"goalbench/{self.name}"

    @property
    def smoke_id(self) -> str:
        name, version = self.name.rsplit("-", 1)
        return f"goalbench/{name}-smoke-{version}"

    def registered(self) -> tuple[tuple[str, int], ...]:
        """(Gymnasium id, episode limit) of the full task and of its smoke variant."""
        return (self.task_id, self.horizon), (self.smoke_id, self.smoke_horizon)


def with_image_version(
    name: str,
    image_name: str,
    entry_point: str,
    *,
    horizon: int,
    smoke_horizon: int,
    protocol: str,
    image_size: int,
    kwargs: dict[str, Any] | None = None,
) -> tuple[Task, Task]:
    """A state task and its image-goal version (``ImageGoalEnv`` rendering that task at ``image_size`` px): same
    horizons, same evaluator."""
    state_kwargs = {} if kwargs is None else kwargs
    image_kwargs: dict[str, Any] = {"state_task": entry_point}
    if state_kwargs:
        image_kwargs["state_kwargs"] = dict(state_kwargs)  # its own copy: the two rows share no dict
    image_kwargs["size"] = image_size
    return (
        Task(name, entry_point, horizon=horizon, smoke_horizon=smoke_horizon, protocol=protocol, kwargs=state_kwargs),
        Task(
            image_name,
            "goalbench.envs.image_goal:ImageGoalEnv",
            horizon=horizon,
            smoke_horizon=smoke_horizon,
            protocol=protocol,
            kwargs=image_kwargs,
        ),
    )


def sawyer_pusher(
    name: str, image_name: str, layout: str, protocol: str, *, horizon: int = 100, image_size: int = 84
) -> tuple[Task, Task]:
    """A Sawyer pusher layout (``envs/sawyer_push.py``) and its image version, evaluated by the named protocol of
    ``benchmark/sawyer_push.py``; smoke horizon 20, enough to get behind a puck and start a push."""
    return with_image_version(
        name,
        image_name,
        "goalbench.envs.sawyer_push:SawyerPushEnv",
        horizon=horizon,
        smoke_horizon=20,
        protocol=f"goalbench.benchmark.sawyer_push:{protocol}",
        image_size=image_size,
        kwargs={"layout": layout},
    )


TASKS: tuple[Task, ...] = (
    Task(
        "FourRooms-v1",
        "goalbench.envs.four_rooms:FourRoomsEnv",
        horizon=8,
        smoke_horizon=4,
        protocol="goalbench.benchmark.four_rooms:FourRoomsCoverageProtocol",
    ),
    Task(
        "Box2DGrid-v1",
        "goalbench.envs.box2d_grid:Box2DGridEnv",
        horizon=30,
        smoke_horizon=15,
        protocol="goalbench.benchmark.box2d_grid:Box2DGridProtocol",
    ),
    Task(
        "FetchPush-v1",
        "goalbench.envs.fetch_push:FetchPushEnv",
        horizon=50,
        smoke_horizon=10,
        protocol="goalbench.benchmark.fetch_push:FetchPushProtocol",
    ),
    # Fig C.4's Fetch Reach (the gripper is the goal); smoke horizon 10, as Fetch Push's.
    Task(
        "FetchReach-v1",
        "goalbench.envs.fetch_reach:FetchReachEnv",
        horizon=50,
        smoke_horizon=10,
        protocol="goalbench.benchmark.fetch_reach:FetchReachProtocol",
    ),
    # Fig C.4's third Fetch task, Pick and Place (the object to goals on the table or in the air); smoke horizon 10.
    Task(
        "FetchPickAndPlace-v1",
        "goalbench.envs.fetch_pick_and_place:FetchPickAndPlaceEnv",
        horizon=50,
        smoke_horizon=10,
        protocol="goalbench.benchmark.fetch_pick_and_place:FetchPickAndPlaceProtocol",
    ),
    # Fig 2.4's Fetch: one fixed desired goal far from the start (envs/fetch_push.py); FetchPush-v1 is Fig B.2's.
    Task(
        "FetchPushFixedGoal-v1",
        "goalbench.envs.fetch_push:FetchPushEnv",
        horizon=50,
        smoke_horizon=10,
        protocol="goalbench.benchmark.fetch_push:FetchPushProtocol",
        kwargs={"fixed_goal_offset": (0.15, 0.15)},
    ),
    # Smoke horizon 30: long enough to show progress around the box (going around it takes about 50 steps).
    Task(
        "Box2D-v1",
        "goalbench.envs.box2d:Box2DEnv",
        horizon=100,
        smoke_horizon=30,
        protocol="goalbench.benchmark.box2d:Box2DProtocol",
    ),
    # Smoke horizon 25: a quarter of the thesis's 100 steps, enough for the ant to move off its start.
    Task(
        "AntFullState-v1",
        "goalbench.envs.ant_full_state:AntFullStateEnv",
        horizon=100,
        smoke_horizon=25,
        protocol="goalbench.benchmark.ant_full_state:AntFullStateProtocol",
    ),
    # Skew-Fit's Ant labyrinth (Fig 3.12): path length 300 (Table C.5); smoke 50, enough to leave the start.
    Task(
        "AntLabyrinth-v1",
        "goalbench.envs.ant_maze:AntLabyrinthEnv",
        horizon=300,
        smoke_horizon=50,
        protocol="goalbench.benchmark.ant_maze:AntMazeProtocol",
    ),
    # TDM's locomotion tasks (Fig 4.2 c-e, Fig D.1; envs/tdm_locomotion.py): horizons 99 and 50 (App. D.1.1.6);
    # smoke horizons of about a third, enough for the cheetah to reach 2 m/s and the ant to take its first steps.
    Task(
        "HalfCheetahGoalVelocity-v1",
        "goalbench.envs.tdm_locomotion:HalfCheetahGoalVelocityEnv",
        horizon=99,
        smoke_horizon=30,
        protocol="goalbench.benchmark.tdm_locomotion:HalfCheetahGoalVelocityProtocol",
    ),
    Task(
        "AntGoalPosition-v1",
        "goalbench.envs.tdm_locomotion:AntGoalPositionEnv",
        horizon=50,
        smoke_horizon=15,
        protocol="goalbench.benchmark.tdm_locomotion:AntGoalPositionProtocol",
    ),
    # Fig D.1's variant: targets up to 5 m instead of 6.
    Task(
        "AntGoalPositionMax5-v1",
        "goalbench.envs.tdm_locomotion:AntGoalPositionEnv",
        horizon=50,
        smoke_horizon=15,
        protocol="goalbench.benchmark.tdm_locomotion:AntGoalPositionProtocol",
        kwargs={"max_target_distance": 5.0},
    ),
    Task(
        "AntGoalPositionVelocity-v1",
        "goalbench.envs.tdm_locomotion:AntGoalPositionVelocityEnv",
        horizon=50,
        smoke_horizon=15,
        protocol="goalbench.benchmark.tdm_locomotion:AntGoalPositionVelocityProtocol",
    ),
    # Smoke horizon 30: enough for the hand to reach the handle (about 30 steps from its start).
    Task(
        "SawyerWindow-v1",
        "goalbench.envs.metaworld_articulated:SawyerWindowEnv",
        horizon=100,
        smoke_horizon=30,
        protocol="goalbench.benchmark.metaworld_articulated:MetaWorldArticulatedProtocol",
    ),
    Task(
        "SawyerFaucet-v1",
        "goalbench.envs.metaworld_articulated:SawyerFaucetEnv",
        horizon=100,
        smoke_horizon=30,
        protocol="goalbench.benchmark.metaworld_articulated:MetaWorldArticulatedProtocol",
    ),
    # Smoke horizon 40: long enough for a scripted push and the hand's return (about 37 steps).
    Task(
        "SawyerPush-v1",
        "goalbench.envs.sawyer_push:SawyerPushEnv",
        horizon=100,
        smoke_horizon=40,
        protocol="goalbench.benchmark.sawyer_push:SawyerPushProtocol",
    ),
    # RIG's Visual Reacher: the state task and its 48 px image version (smoke horizon 15: enough for the hand
    # to cover two thirds of its box).
    *with_image_version(
        "SawyerReachXY-v1",
        "VisualReacher-v1",
        "goalbench.envs.sawyer_reach:SawyerReachXYEnv",
        horizon=50,
        smoke_horizon=15,
        protocol="goalbench.benchmark.sawyer_reach:SawyerReachProtocol",
        image_size=48,
    ),
    # RIG's Visual Pusher: the state task (the authors' SawyerPushNIPS-v0 layout) and its 84 px image version,
    # RIG's resolution; horizon 100, the authors' RIG path length (smoke 20).
    *sawyer_pusher("SawyerPushRIG-v1", "VisualPusher-v1", "rig", "SawyerPushRIGProtocol"),
    # Fig C.3's easier Visual Pusher: the goal space three quarters as wide.
    *sawyer_pusher("SawyerPushRIGEasy-v1", "VisualPusherEasy-v1", "rig_easy", "SawyerPushRIGProtocol"),
    # Skew-Fit's Visual Pusher (App. C.2.4): its goal boxes, path length 50 (Table C.4), 48 px (App. C.2.3.5);
    # smoke 20, as RIG's pushers (enough to get behind the puck and start a push).
    *sawyer_pusher(
        "SawyerPushSkewFit-v1",
        "VisualPusherSkewFit-v1",
        "skewfit",
        "SawyerPushSkewFitProtocol",
        horizon=50,
        image_size=48,
    ),
    # RIG's Visual Multi-Object Pusher: two pucks, each with its goal in its own half (same horizon and size).
    *sawyer_pusher(
        "SawyerPushTwoPucks-v1", "VisualMultiObjectPusher-v1", "rig_two_pucks", "SawyerPushTwoPucksProtocol"
    ),
    # Visual Door (RIG, Skew-Fit): horizon 100 (Skew-Fit's), 48 px; smoke 20: enough to hook the handle and pull.
    *with_image_version(
        "SawyerDoor-v1",
        "VisualDoor-v1",
        "goalbench.envs.sawyer_door:SawyerDoorEnv",
        horizon=100,
        smoke_horizon=20,
        protocol="goalbench.benchmark.sawyer_presampled:SawyerDoorProtocol",
        image_size=48,
    ),
    # Fig C.7 / Table C.2's VAE-only study: Visual Door's image env under its own id, so that its fixed evaluator is
    # the density protocol (benchmark/door_density.py) and the method renders its training images through it.
    Task(
        "VisualDoorDensity-v1",
        "goalbench.envs.image_goal:ImageGoalEnv",
        horizon=100,
        smoke_horizon=20,
        protocol="goalbench.benchmark.door_density:DoorDensityProtocol",
        kwargs={"state_task": "goalbench.envs.sawyer_door:SawyerDoorEnv", "size": 48},
    ),
    # Skew-Fit's door: the hand and the door are never reset between episodes (only the goal changes).
    *with_image_version(
        "SawyerDoorResetFree-v1",
        "VisualDoorResetFree-v1",
        "goalbench.envs.sawyer_door:SawyerDoorEnv",
        horizon=100,
        smoke_horizon=20,
        protocol="goalbench.benchmark.sawyer_presampled:SawyerDoorProtocol",
        image_size=48,
        kwargs={"reset_free": True},
    ),
    # Visual Pick and Place / Pickup: horizon 50 (Skew-Fit's), 48 px; smoke 15: enough to grasp and lift.
    *with_image_version(
        "SawyerPickup-v1",
        "VisualPickup-v1",
        "goalbench.envs.sawyer_pickup:SawyerPickupEnv",
        horizon=50,
        smoke_horizon=15,
        protocol="goalbench.benchmark.sawyer_presampled:SawyerPickupProtocol",
        image_size=48,
    ),
    # TDM's arm tasks (Fig 4.2 a-b, Fig 4.3; envs/reacher_7dof.py, envs/pusher_3dof.py): horizons 100 and 50 (App.
    # D.1.1.6); smoke horizons 25 (the tip covers three quarters of its way) and 20 (the hand gets behind the puck).
    Task(
        "Reacher7Dof-v1",
        "goalbench.envs.reacher_7dof:Reacher7DofEnv",
        horizon=100,
        smoke_horizon=25,
        protocol="goalbench.benchmark.reacher_7dof:Reacher7DofProtocol",
    ),
    Task(
        "Pusher3Dof-v1",
        "goalbench.envs.pusher_3dof:Pusher3DofEnv",
        horizon=50,
        smoke_horizon=20,
        protocol="goalbench.benchmark.pusher_3dof:Pusher3DofProtocol",
    ),
    # LEAP's 2D Navigation (Figs 4.6, 4.9; envs/navigation2d.py) and its 48 px image version: Tmax 100 (§4.2.2.1);
    # smoke horizon 40, enough to climb out of the U and round the top of an arm.
    *with_image_version(
        "Navigation2D-v1",
        "VisualNavigation2D-v1",
        "goalbench.envs.navigation2d:Navigation2DEnv",
        horizon=100,
        smoke_horizon=40,
        protocol="goalbench.benchmark.navigation2d:Navigation2DProtocol",
        image_size=48,
    ),
    # LEAP's Ant Navigation around the long wall (Fig 4.8; envs/ant_navigation.py): Tmax 600 (§4.2.2); smoke horizon
    # 100, enough for the ant to leave its start.
    Task(
        "AntNavigation-v1",
        "goalbench.envs.ant_navigation:AntNavigationEnv",
        horizon=600,
        smoke_horizon=100,
        protocol="goalbench.benchmark.ant_navigation:AntNavigationProtocol",
    ),
    # LEAP's Push and Reach (Figs 4.6, D.6; envs/sawyer_push.py's "leap" layout) and its 84 px image version: Tmax 100
    # (§4.2.2); smoke horizon 20, as the other pushers' (enough to get behind the puck and start a push).
    *with_image_version(
        "SawyerPushAndReach-v1",
        "VisualPushAndReach-v1",
        "goalbench.envs.sawyer_push:SawyerPushEnv",
        horizon=100,
        smoke_horizon=20,
        protocol="goalbench.benchmark.push_and_reach:PushAndReachProtocol",
        image_size=84,
        kwargs={"layout": "leap"},
    ),
    # DisCo RL's Flat World (§5.1.4; envs/flat_world.py): H = 100 (Table E.3); smoke horizon 20, enough to carry an
    # object a few units.
    Task(
        "FlatWorld-v1",
        "goalbench.envs.flat_world:FlatWorldEnv",
        horizon=100,
        smoke_horizon=20,
        protocol="goalbench.benchmark.flat_world:FlatWorldProtocol",
    ),
    # Fig 5.4's GMM task on Flat World: object 0 to any of four places (envs/flat_world.py), the same horizons.
    Task(
        "FlatWorldGMM-v1",
        "goalbench.envs.flat_world:FlatWorldGMMEnv",
        horizon=100,
        smoke_horizon=20,
        protocol="goalbench.benchmark.flat_world:FlatWorldGMMProtocol",
    ),
    # App. E.1.3's off-policy distributions experiment: Flat World with the pair (0, 1) in focus, the same horizons.
    Task(
        "FlatWorldPair-v1",
        "goalbench.envs.flat_world:FlatWorldPairEnv",
        horizon=100,
        smoke_horizon=20,
        protocol="goalbench.benchmark.flat_world:FlatWorldPairProtocol",
    ),
    # DisCo RL's IKEA shelves + pole (§5.1.4; envs/ikea_shelves.py, a numpy re-implementation): H = 100 (Table E.3);
    # smoke horizon 20.
    Task(
        "IkeaShelves-v1",
        "goalbench.envs.ikea_shelves:IkeaShelvesEnv",
        horizon=100,
        smoke_horizon=20,
        protocol="goalbench.benchmark.ikea_shelves:IkeaShelvesProtocol",
    ),
    # DisCo RL's Sawyer box + blocks on PyBullet (§5.1.4; envs/sawyer_box.py): the 4-block task at the evaluation
    # horizon 400 (App. E.1.3; smoke 40), the red-block task at H = 100 (Table E.3; smoke 20).
    Task(
        "SawyerBoxBlocks-v1",
        "goalbench.envs.sawyer_box:SawyerBoxBlocksEnv",
        horizon=400,
        smoke_horizon=40,
        protocol="goalbench.benchmark.sawyer_box:SawyerBoxBlocksProtocol",
    ),
    Task(
        "SawyerBoxRedBlock-v1",
        "goalbench.envs.sawyer_box:SawyerBoxRedBlockEnv",
        horizon=100,
        smoke_horizon=20,
        protocol="goalbench.benchmark.sawyer_box:SawyerBoxRedBlockProtocol",
    ),
    # Fig E.1's goal-conditioned diagnostic: the red-block task with the oracle goal state s_g, the same horizons.
    Task(
        "SawyerBoxRedBlockGoal-v1",
        "goalbench.envs.sawyer_box:SawyerBoxRedBlockGoalEnv",
        horizon=100,
        smoke_horizon=20,
        protocol="goalbench.benchmark.sawyer_box:SawyerBoxRedBlockGoalProtocol",
    ),
    # Chapter 5.2's toy meta-RL family (envs/meta_tasks.py; not in the thesis): a point rewarded for its velocity along a
    # hidden direction, 50 steps per episode (smoke 10), evaluated by adaptation to unseen directions.
    Task(
        "PointDirection-v1",
        "goalbench.envs.meta_tasks:PointDirectionEnv",
        horizon=50,
        smoke_horizon=10,
        protocol="goalbench.benchmark.meta:PointDirectionProtocol",
    ),
    # SMAC's Cheetah Velocity (envs/meta_tasks.py; App. E.2.2): 200-step episodes (smoke 20), target velocities hidden.
    Task(
        "CheetahVelocity-v1",
        "goalbench.envs.meta_tasks:CheetahVelocityEnv",
        horizon=200,
        smoke_horizon=20,
        protocol="goalbench.benchmark.meta:CheetahVelocityProtocol",
    ),
    # SMAC's Ant Direction (envs/meta_tasks.py; App. E.2.2): 200-step episodes (smoke 20), directions hidden.
    Task(
        "AntDirection-v1",
        "goalbench.envs.meta_tasks:AntDirectionEnv",
        horizon=200,
        smoke_horizon=20,
        protocol="goalbench.benchmark.meta:AntDirectionProtocol",
    ),
    # Fig 5.4 right, the image Sawyer: the hand to one place from 48 px images, H = 50 ([NS]; smoke 10).
    Task(
        "SawyerBoxHandImage-v1",
        "goalbench.envs.sawyer_box:SawyerBoxHandImageEnv",
        horizon=50,
        smoke_horizon=10,
        protocol="goalbench.benchmark.sawyer_box:SawyerBoxHandImageProtocol",
    ),
)


def _register_all() -> None:
    for task in TASKS:
        for task_id, steps in task.registered():
            if task_id not in registry:
                register(
                    id=task_id,
                    entry_point=task.entry_point,
                    max_episode_steps=steps,
                    kwargs={**task.kwargs, "max_episode_steps": steps},
                )


_register_all()


def task_ids(include_smoke: bool = True) -> list[str]:
    """All registered goalbench task ids."""
    return sorted(i for i in registry if i.startswith("goalbench/") and (include_smoke or "-smoke-" not in i))
