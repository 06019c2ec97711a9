"""Sawyer box + blocks on PyBullet: DisCo RL's Sawyer tasks (thesis §5.1.4, App. E.1.2; Fig 5.4 left, Fig 5.5 left).

The thesis: a Sawyer beside a table with a tray ("a rectangular box") and 4 blocks; the arm moves in the YZ plane
(Y left-right, Z up) and its gripper opens along X (front-back); the objects are constrained to the YZ plane too. The
tray is heavy and slow. State: the end effector's position, the gripper's state, the objects' and the tray's
positions. The authors' scene (roboverse's ``SawyerLiftEnvGC``) moved the arm by inverse kinematics to end-effector
targets in the plane x = 0.75; this re-implementation keeps what the task is made of and builds it from PyBullet
primitives (no robot model: the arm's joints play no part in a planar end-effector task). Choices ([NS]):

* **Control**: App. E.1.2 says position control, §5.1.4 the end effector's velocity. Each action moves the end
  effector's target by up to ``ACTION_SCALE`` = 0.06 per dimension from where it is (the authors' action scale), and
  PD motors of bounded force track it; that is both: a commanded position, reached as a displacement per step (the
  authors' code did the same through IK). The gripper's command is binarised (> 0 closes, as the authors'), the
  fingers squeeze with bounded force. Physics: 1/120 s steps, 10 per action (the authors' timestep and repeat).
* **Bodies**: reduced-coordinate multibodies, so the plane constraint is exact: the effector is a Y slider carrying a
  Z slider (palm and two finger plates sliding along ±X); each block a 4 cm cube on a Y then Z slider, kept upright
  (the state has no angles); the tray a box open at the top, 20 cm inside, on a Y slider whose Coulomb friction and
  damping make it heavy and slow (it moves at a few mm per step under the effector's full force). Walls at
  |y| = ``WALL_Y`` keep the objects within the effector's reach.
* **Starts**: the effector uniform above the objects' height with the gripper open, the blocks on the table at
  uniform, non-overlapping places outside the tray; the tray uniform over ``TRAY_RANGE`` (the red-block task: "the
  initial tray and object positions vary") or at y = 0 (the 4-block task: "the box is at a fixed location").

State (12-D): effector (hand) Y, Z (the fingers' centre), each block's Y, Z, the tray's Y, the gripper opening (the
fingers' separation). ``observation`` = the state. Tasks:

* ``SawyerBoxBlocksEnv`` (Fig 5.5 left): move the 4 blocks to their places in a goal state s_f. Goals (Table E.1):
  half all blocks on the table at random places, half all in the tray (side by side), the hand anywhere.
  ``desired_goal`` = s_f, ``achieved_goal`` = the state (HER's oracle reward −‖s − s_g‖), and ``subtask``, the block
  in focus, each in turn for a quarter of the horizon (Flat World's schedule). A block is at its goal within 0.10
  (App. E.1.3). The horizon is the evaluation's 400 (App. E.1.3) for training too (Table E.3 trains on 100; the
  suite's loop trains on its task's horizon: a deviation the spec records).
* ``SawyerBoxRedBlockEnv`` (Fig 5.4 left): put the red block (block 0) in the tray, wherever the tray is; the others
  are distractors. ``achieved_goal`` = (red Y − tray Y, red Z), ``desired_goal`` the one goal (0, resting height in
  the tray): the SAC oracle's reward is minus the red block's distance to the tray's floor centre. The block is in
  the tray when |red Y − tray Y| ≤ 0.09 (the authors' ``obj_success``) and it is below the walls' top.

* ``SawyerBoxRedBlockGoalEnv`` (Fig E.1's goal-conditioned diagnostic): the red-block task with a goal state for
  GCRL, the oracle goal of App. E.1.3: s_g = s_0 with only the red block moved onto the tray's floor centre.
  ``desired_goal`` = s_g, ``achieved_goal`` = the state (HER's reward −‖s − s_g‖); the goals it samples for
  relabelling are random states with the red block resting in the tray.

* ``SawyerBoxHandImageEnv`` (Fig 5.4 right, "Visual Sawyer"): the same scene seen as a 48 × 48 RGB image, the task
  to move the hand to one fixed place (``HAND_TARGET``) while the tray and the blocks, at random places each episode,
  are visual distractions. ``observation`` = the image (uint8, top row first), ``achieved_goal`` = the hand's Y, Z,
  ``desired_goal`` = ``HAND_TARGET`` (the SAC oracle's reward is minus the hand's distance to it; the latent DisCo
  sees only images). Its horizon and place are [NS]: 50 steps (the whole reach is under 15 actions), the place
  (0.25, 0.25), off the tray's range so no distractor covers it.

**Example sets** (Table E.2: K = 30, noise std 0.01 added when a distribution is fitted), stored with their SHA-256 by
``envs/goal_sets.py``: ``sawyer_red_block``, 30 states with the red block resting in the tray and everything else
random (the tray, the hand, the gripper's opening, the other blocks on the table); ``sawyer_blocks``, per block 30
pairs (s, s_f), s_f a goal state and s a random state (the gripper's opening too) with that block at its place in
s_f. ``sawyer_hand_images``, 30 states with the hand at ``HAND_TARGET`` and the rest random, from
which a method renders Fig E.2's 30 example images with the task's own camera (``draw``). States are placed at rest heights, not simulated, so the sets depend on numpy alone.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from .core import GoalTask, euclidean_goal_distance
from .flat_world import subtask_in_focus
from .goal_distributions import split_example_pairs
from .renderers import close_at_exit

NUM_BLOCKS = 4
STATE_DIM = 2 + 2 * NUM_BLOCKS + 2  # hand YZ, blocks' YZ, tray Y, gripper opening
HAND = slice(0, 2)
TRAY = 2 + 2 * NUM_BLOCKS
OPENING = TRAY + 1
ACTION_SCALE = 0.06  # the authors' action scale: metres per step and dimension
TIMESTEP = 1.0 / 120.0  # the authors' timestep and action repeat
SUBSTEPS = 10
HAND_LOW = np.array([-0.42, 0.03])  # the fingers' centre: their tips reach the table
HAND_HIGH = np.array([0.42, 0.35])
START_HAND_LOW_Z = 0.10  # starts: the fingertips above the tray's walls
BLOCK_HALF = 0.02  # 4 cm cubes
WALL_Y = 0.45  # inner faces of the walls that keep objects in reach
TRAY_INNER_HALF = 0.10  # 20 cm inside
TRAY_WALL = 0.01
TRAY_FLOOR = 0.01
TRAY_WALL_TOP = 0.07
TRAY_OUTER_HALF = TRAY_INNER_HALF + TRAY_WALL
TRAY_RANGE = 0.28  # the red-block task's starts: the tray's centre within ±0.28 (clear of the walls)
GROUND_Z = BLOCK_HALF  # a block's centre resting on the table
IN_TRAY_Z = TRAY_FLOOR + BLOCK_HALF  # ... and resting on the tray's floor
IN_TRAY_Y = 0.09  # the authors' obj_success: |block Y − tray Y| ≤ 0.09
AT_GOAL_DISTANCE = 0.10  # App. E.1.3: a block within 0.10 of its goal counts
GRIPPER_OPEN = 0.08  # finger separation when open
FINGER_HALF = np.array([0.005, 0.015, 0.03])
PALM_HALF = np.array([0.05, 0.02, 0.01])
HAND_FORCE = 40.0  # N, per effector axis
FINGER_FORCE = 20.0
TRAY_FRICTION = 20.0  # N of Coulomb friction on the tray's slider, and its damping in N s / m: heavy and slow
TRAY_DAMPING = 200.0
EXAMPLES_PER_SUBTASK = 30  # Table E.2, Sawyer: K = 30
EXAMPLE_NOISE_STD = 0.01  # Table E.2, Sawyer
IN_TRAY_SLOTS = TRAY_INNER_HALF * np.array([-0.75, -0.25, 0.25, 0.75])  # the 4 blocks side by side in the tray
VIEW_CENTRE_Z = 0.2  # the camera's height: the frames show the plane from the table up
HAND_TARGET = np.array([0.25, 0.25])  # Fig 5.4 right: the hand's one place ([NS])
HAND_AT_TARGET = 0.05  # the image task's success: the hand within 5 cm of its place ([NS]; an action moves 6 cm)
IMAGE_SIZE = 48  # §5.1.4: 48 × 48 RGB
IMAGE_Z_RANGE = (-0.04, 0.41)  # the heights the image task shows: the table's edge to the hand's highest place
COLOURS = ((0.85, 0.15, 0.15), (0.15, 0.65, 0.15), (0.15, 0.3, 0.85), (0.95, 0.6, 0.1))  # block 0 is the red one


def _free_places(count: int, rng: np.random.Generator, tray_y: float, occupied: tuple[float, ...] = ()) -> list[float]:
    """``count`` Y places on the table for blocks, clear of the tray at ``tray_y``, of each other and of blocks
    already on the table at ``occupied``."""
    low, high = -WALL_Y + BLOCK_HALF, WALL_Y - BLOCK_HALF
    chosen: list[float] = []
    while len(chosen) < count:
        y = float(rng.uniform(low, high))
        clear_of_tray = abs(y - tray_y) >= TRAY_OUTER_HALF + BLOCK_HALF + 0.005
        if clear_of_tray and all(abs(y - other) >= 2 * BLOCK_HALF + 0.01 for other in (*occupied, *chosen)):
            chosen.append(y)
    return chosen


def random_states(n: int, rng: np.random.Generator, tray_y: float | None = None) -> np.ndarray:
    """``n`` start states (module docstring): the tray at ``tray_y`` or uniform over ``TRAY_RANGE``."""
    states = np.zeros((n, STATE_DIM))
    states[:, TRAY] = rng.uniform(-TRAY_RANGE, TRAY_RANGE, size=n) if tray_y is None else tray_y
    states[:, 0] = rng.uniform(HAND_LOW[0], HAND_HIGH[0], size=n)
    states[:, 1] = rng.uniform(START_HAND_LOW_Z, HAND_HIGH[1], size=n)
    states[:, 2 : 2 + 2 * NUM_BLOCKS : 2] = [_free_places(NUM_BLOCKS, rng, tray) for tray in states[:, TRAY]]
    states[:, 3 : 3 + 2 * NUM_BLOCKS : 2] = GROUND_Z
    states[:, OPENING] = GRIPPER_OPEN
    return states


def goal_states(n: int, rng: np.random.Generator) -> np.ndarray:
    """``n`` goal states of the 4-block task (Table E.1: half with every block on the table, half with all in the
    tray in a random order), the tray at y = 0, the hand anywhere in reach."""
    goals = random_states(n, rng, tray_y=0.0)
    goals[:, 1] = rng.uniform(HAND_LOW[1], HAND_HIGH[1], size=n)
    in_tray = rng.random(n) < 0.5
    for row in np.flatnonzero(in_tray):
        goals[row, 2 : 2 + 2 * NUM_BLOCKS : 2] = goals[row, TRAY] + rng.permutation(IN_TRAY_SLOTS)
        goals[row, 3 : 3 + 2 * NUM_BLOCKS : 2] = IN_TRAY_Z
    return goals


def block_positions(states: np.ndarray) -> np.ndarray:
    """The blocks' YZ, shape (..., NUM_BLOCKS, 2), of states (..., STATE_DIM)."""
    states = np.asarray(states, dtype=np.float64)
    return states[..., 2 : 2 + 2 * NUM_BLOCKS].reshape(*states.shape[:-1], NUM_BLOCKS, 2)


def blocks_at_goal(states: np.ndarray, goals: np.ndarray) -> np.ndarray:
    """Per block, whether it is within AT_GOAL_DISTANCE of the goal state's: shape (..., NUM_BLOCKS)."""
    return np.linalg.norm(block_positions(states) - block_positions(goals), axis=-1) <= AT_GOAL_DISTANCE


def red_block_in_tray(states: np.ndarray) -> np.ndarray:
    """Whether the red block (block 0) is in the tray (module docstring), for states (..., STATE_DIM)."""
    states = np.asarray(states, dtype=np.float64)
    return (np.abs(states[..., 2] - states[..., TRAY]) <= IN_TRAY_Y) & (states[..., 3] < TRAY_WALL_TOP)


def red_block_examples(size: int, seed: int) -> np.ndarray:
    """The ``sawyer_red_block`` example set (module docstring): the red block resting in the tray, the rest random."""
    rng = np.random.default_rng(seed)
    states = random_states(size, rng)
    states[:, 2] = states[:, TRAY] + rng.uniform(-1, 1, size=size) * (TRAY_INNER_HALF - BLOCK_HALF)
    states[:, 3] = IN_TRAY_Z
    states[:, OPENING] = rng.uniform(0.0, GRIPPER_OPEN, size=size)
    return states


def hand_image_examples(size: int, seed: int) -> np.ndarray:
    """The ``sawyer_hand_images`` example set (module docstring): the hand at ``HAND_TARGET``, the tray, the blocks and
    the gripper's opening random."""
    rng = np.random.default_rng(seed)
    states = random_states(size, rng)
    states[:, HAND] = HAND_TARGET
    states[:, OPENING] = rng.uniform(0.0, GRIPPER_OPEN, size=size)
    return states


def block_examples(size: int, seed: int) -> np.ndarray:
    """The ``sawyer_blocks`` example set (module docstring): pairs (s, s_f), shape (size, 2 · STATE_DIM), one block's
    subtask after another in equal blocks; s's other blocks are drawn clear of the subtask's."""
    per_block, remainder = divmod(size, NUM_BLOCKS)
    if remainder or per_block < 2:
        raise ValueError(f"{size} examples do not split into {NUM_BLOCKS} subtasks of at least 2")
    rng = np.random.default_rng(seed)
    finals = goal_states(size, rng)
    states = random_states(size, rng, tray_y=0.0)
    for row in range(size):
        block = row // per_block
        target = finals[row, 2 + 2 * block : 4 + 2 * block]
        states[row, 2 + 2 * block : 4 + 2 * block] = target
        on_table = (float(target[0]),) if target[1] == GROUND_Z else ()
        others = [index for index in range(NUM_BLOCKS) if index != block]
        states[row, [2 + 2 * index for index in others]] = _free_places(len(others), rng, 0.0, on_table)
    states[:, OPENING] = rng.uniform(0.0, GRIPPER_OPEN, size=size)
    return np.concatenate([states, finals], axis=1)


def subtask_examples(pairs: np.ndarray, subtasks: int) -> list[tuple[np.ndarray, np.ndarray]]:
    """A stored pair set split into its subtasks' (states, final states), each (K, STATE_DIM)."""
    return split_example_pairs(pairs, subtasks, STATE_DIM)


class BoxBlocksScene:
    """The PyBullet scene (module docstring), in its own headless physics client: set and read 12-D states, step."""

    def __init__(self) -> None:
        import pybullet

        self._p = pybullet
        self.client = pybullet.connect(pybullet.DIRECT)
        close_at_exit(self)
        call = self._call
        call(pybullet.setGravity, 0, 0, -9.81)
        call(pybullet.setTimeStep, TIMESTEP)
        table = self._box([0.3, WALL_Y + 0.1, 0.05], (0.55, 0.45, 0.35))
        call(pybullet.createMultiBody, 0, table[0], table[1], [0, 0, -0.05])
        side = self._box([0.3, 0.02, 0.1], (0.8, 0.8, 0.8))
        for sign in (-1, 1):
            call(pybullet.createMultiBody, 0, side[0], side[1], [0, sign * (WALL_Y + 0.02), 0.1])
        self.blocks = [self._block(colour) for colour in COLOURS]
        self.tray = self._tray()
        self.hand = self._hand()

    def _call(self, function: Any, *args: Any, **kwargs: Any) -> Any:
        return function(*args, **kwargs, physicsClientId=self.client)

    def _box(self, half: Any, colour: tuple[float, float, float]) -> tuple[int, int]:
        p = self._p
        collision = self._call(p.createCollisionShape, p.GEOM_BOX, halfExtents=list(half))
        visual = self._call(p.createVisualShape, p.GEOM_BOX, halfExtents=list(half), rgbaColor=[*colour, 1.0])
        return collision, visual

    def _chain(
        self,
        shapes: list[tuple[int, int]],
        masses: list[float],
        offsets: list[Any],
        parents: list[int],
        joints: list[int],
        axes: list[Any],
    ) -> int:
        """A fixed-base multibody of links (one joint each) on the plane x = 0."""
        count = len(shapes)
        return self._call(
            self._p.createMultiBody,
            baseMass=0,
            basePosition=[0, 0, 0],
            linkMasses=masses,
            linkCollisionShapeIndices=[shape[0] for shape in shapes],
            linkVisualShapeIndices=[shape[1] for shape in shapes],
            linkPositions=offsets,
            linkOrientations=[[0, 0, 0, 1]] * count,
            linkInertialFramePositions=[[0, 0, 0]] * count,
            linkInertialFrameOrientations=[[0, 0, 0, 1]] * count,
            linkParentIndices=parents,
            linkJointTypes=joints,
            linkJointAxis=axes,
        )

    def _block(self, colour: tuple[float, float, float]) -> int:
        p = self._p
        body = self._chain(
            [(-1, -1), self._box([BLOCK_HALF] * 3, colour)],
            [0.01, 0.05],
            [[0, 0, 0]] * 2,
            [0, 1],
            [p.JOINT_PRISMATIC] * 2,
            [[0, 1, 0], [0, 0, 1]],
        )
        for joint in range(2):  # free sliders: no default velocity motors
            self._call(p.setJointMotorControl2, body, joint, p.VELOCITY_CONTROL, force=0)
        self._call(p.changeDynamics, body, 1, lateralFriction=1.0)
        return body

    def _tray(self) -> int:
        p = self._p
        colour = (0.45, 0.32, 0.2)
        depth = 0.06
        floor = self._box([depth, TRAY_OUTER_HALF, TRAY_FLOOR / 2], colour)
        wall = self._box([depth, TRAY_WALL / 2, (TRAY_WALL_TOP - TRAY_FLOOR) / 2], colour)
        wall_z = TRAY_FLOOR + (TRAY_WALL_TOP - TRAY_FLOOR) / 2 - TRAY_FLOOR / 2
        body = self._chain(
            [(-1, -1), floor, wall, wall],
            [0.01, 2.0, 0.2, 0.2],
            [
                [0, 0, 0],
                [0, 0, TRAY_FLOOR / 2],
                [0, -TRAY_INNER_HALF - TRAY_WALL / 2, wall_z],
                [0, TRAY_INNER_HALF + TRAY_WALL / 2, wall_z],
            ],
            [0, 1, 2, 2],
            [p.JOINT_PRISMATIC, p.JOINT_FIXED, p.JOINT_FIXED, p.JOINT_FIXED],
            [[0, 1, 0], [0, 0, 1], [0, 0, 1], [0, 0, 1]],
        )
        self._call(p.setJointMotorControl2, body, 0, p.VELOCITY_CONTROL, targetVelocity=0, force=TRAY_FRICTION)
        self._call(p.changeDynamics, body, 0, jointDamping=TRAY_DAMPING)
        return body

    def _hand(self) -> int:
        p = self._p
        palm = self._box(PALM_HALF, (0.25, 0.25, 0.25))
        finger = self._box(FINGER_HALF, (0.35, 0.35, 0.35))
        palm_z = FINGER_HALF[2] + PALM_HALF[2]  # the palm sits on the fingers' tops; the Z joint is the fingers' centre
        body = self._chain(
            [(-1, -1), (-1, -1), palm, finger, finger],
            [0.1, 0.2, 0.1, 0.05, 0.05],
            [[0, 0, 0], [0, 0, 0], [0, 0, palm_z], [0, 0, 0], [0, 0, 0]],
            [0, 1, 2, 2, 2],
            [p.JOINT_PRISMATIC, p.JOINT_PRISMATIC, p.JOINT_FIXED, p.JOINT_PRISMATIC, p.JOINT_PRISMATIC],
            [[0, 1, 0], [0, 0, 1], [0, 0, 1], [1, 0, 0], [-1, 0, 0]],
        )
        for link in (2, 3, 4):
            self._call(p.changeDynamics, body, link, lateralFriction=1.0)
        return body

    def set_state(self, state: np.ndarray) -> None:
        """Put every body where ``state`` says, at rest, and hold it there for one action's worth of physics."""
        self.place(state)
        self._drive(state[HAND], closed=state[OPENING] < GRIPPER_OPEN / 2)

    def place(self, state: np.ndarray) -> None:
        """Put every body where ``state`` says, without stepping the physics (pictures of any state)."""
        reset = self._p.resetJointState
        self._call(reset, self.hand, 0, state[0])
        self._call(reset, self.hand, 1, state[1])
        for finger in (3, 4):
            self._call(reset, self.hand, finger, state[OPENING] / 2)
        for index, body in enumerate(self.blocks):
            self._call(reset, body, 0, state[2 + 2 * index])
            self._call(reset, body, 1, state[3 + 2 * index])
        self._call(reset, self.tray, 0, state[TRAY])

    def step(self, action: np.ndarray) -> None:
        """One action (dy, dz, gripper) in [−1, 1]: the effector's target moves from where it is (module docstring)."""
        target = np.clip(self.state()[HAND] + ACTION_SCALE * action[:2], HAND_LOW, HAND_HIGH)
        self._drive(target, closed=bool(action[2] > 0))

    def _drive(self, target: np.ndarray, closed: bool) -> None:
        p = self._p
        control = p.setJointMotorControl2
        for joint, position in ((0, target[0]), (1, target[1])):
            self._call(
                control,
                self.hand,
                joint,
                p.POSITION_CONTROL,
                targetPosition=float(position),
                force=HAND_FORCE,
                maxVelocity=1.0,
            )
        finger_target = 0.0 if closed else GRIPPER_OPEN / 2
        for finger in (3, 4):
            self._call(
                control,
                self.hand,
                finger,
                p.POSITION_CONTROL,
                targetPosition=finger_target,
                force=FINGER_FORCE,
                maxVelocity=0.5,
            )
        for _ in range(SUBSTEPS):
            self._call(p.stepSimulation)

    def state(self) -> np.ndarray:
        joint = self._p.getJointState
        values = [self._call(joint, self.hand, 0)[0], self._call(joint, self.hand, 1)[0]]
        for body in self.blocks:
            values += [self._call(joint, body, 0)[0], self._call(joint, body, 1)[0]]
        values.append(self._call(joint, self.tray, 0)[0])
        values.append(self._call(joint, self.hand, 3)[0] + self._call(joint, self.hand, 4)[0])
        return np.array(values, dtype=np.float64)

    def render(self, width: int, height: int, z_range: tuple[float, float] | None = None) -> np.ndarray:
        """A front view of the plane (Y to the right, Z up) by PyBullet's TinyRenderer, the walls' inner faces at the
        left and right edges; ``z_range`` (low, high) stretches the view vertically to show just those heights."""
        p = self._p
        if z_range is None:  # square pixels
            centre, half_height = VIEW_CENTRE_Z, WALL_Y * height / width
        else:
            centre, half_height = (z_range[0] + z_range[1]) / 2, (z_range[1] - z_range[0]) / 2
        view = self._call(p.computeViewMatrix, [1.2, 0.0, centre], [0.0, 0.0, centre], [0, 0, 1])
        vertical = 2 * np.degrees(np.arctan(half_height / 1.2))
        projection = self._call(p.computeProjectionMatrixFOV, float(vertical), WALL_Y / half_height, 0.1, 3.0)
        _, _, pixels, _, _ = self._call(
            p.getCameraImage, width, height, viewMatrix=view, projectionMatrix=projection, renderer=p.ER_TINY_RENDERER
        )
        return np.asarray(pixels, dtype=np.uint8).reshape(height, width, 4)[:, :, :3].copy()

    def close(self) -> None:
        if self.client >= 0 and self._p.isConnected(physicsClientId=self.client):
            self._p.disconnect(physicsClientId=self.client)
        self.client = -1


class SawyerBoxBlocksEnv(GoalTask):
    """Fig 5.5's 4-block task (module docstring): every block to its place in a goal state s_f."""

    metadata: dict[str, Any] = {"render_modes": ["rgb_array"], "render_fps": round(1 / (TIMESTEP * SUBSTEPS))}
    subtask_count = NUM_BLOCKS  # the length of the ``subtask`` one-hot
    start_tray_y: float | None = 0.0  # "the box is at a fixed location"

    def __init__(self, max_episode_steps: int = 400, render_mode: str | None = None, width: int = 96, height: int = 48):
        self._set_episode_settings(max_episode_steps, render_mode)
        self._set_frame_size(width, height)
        state = gym.spaces.Box(-1.0, 1.0, shape=(STATE_DIM,), dtype=np.float64)
        self.observation_space = gym.spaces.Dict(
            {
                "observation": state,
                "achieved_goal": self._goal_space(),
                "desired_goal": self._goal_space(),
                **self._extra_spaces(),
            }
        )
        self.action_space = gym.spaces.Box(-1.0, 1.0, shape=(3,), dtype=np.float32)
        self.observation_names = (
            ("hand_y", "hand_z")
            + tuple(f"block{index}_{axis}" for index in range(NUM_BLOCKS) for axis in "yz")
            + ("tray_y", "gripper_opening")
        )
        self.goal_names = self._goal_names()
        self._scene: BoxBlocksScene | None = None
        self._state = np.zeros(STATE_DIM)
        self._goal = self.sample_goals(1, np.random.default_rng(0))[0]
        self._steps = 0

    def _goal_space(self) -> gym.spaces.Box:
        return gym.spaces.Box(-1.0, 1.0, shape=(STATE_DIM,), dtype=np.float64)

    def _extra_spaces(self) -> dict[str, gym.spaces.Box]:
        return {"subtask": gym.spaces.Box(0.0, 1.0, shape=(self.subtask_count,), dtype=np.float64)}

    def _goal_names(self) -> tuple[str, ...]:
        return self.observation_names

    @property
    def scene(self) -> BoxBlocksScene:
        if self._scene is None:  # built on first use: a task made only for its spaces starts no physics
            self._scene = BoxBlocksScene()
        return self._scene

    def _checked_state(self, state: Any, what: str) -> np.ndarray:
        state = np.asarray(state, dtype=np.float64)
        low = np.r_[HAND_LOW, np.tile([-WALL_Y, 0.0], NUM_BLOCKS), -WALL_Y, 0.0]
        high = np.r_[HAND_HIGH, np.tile([WALL_Y, 1.0], NUM_BLOCKS), WALL_Y, GRIPPER_OPEN]
        if state.shape != (STATE_DIM,) or not np.all(np.isfinite(state)) or np.any((state < low) | (state > high)):
            raise ValueError(
                f"a Sawyer box-and-blocks {what} is {STATE_DIM} finite numbers (hand Y, Z; 4 blocks' Y, Z; tray Y; "
                f"gripper opening) between {low.round(3).tolist()} and {high.round(3).tolist()}, got "
                f"{state.tolist() if state.size < 40 else state.shape}"
            )
        return state.copy()

    def sample_goals(self, n: int, rng: np.random.Generator) -> np.ndarray:
        return goal_states(n, rng)

    def random_starts(self, n: int, rng: np.random.Generator) -> np.ndarray:
        return random_states(n, rng, tray_y=self.start_tray_y)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        options = self._reset_options(options)
        self._goal = self._reset_goal(options)
        if "start_state" in options:
            start = self._checked_state(options["start_state"], "start state")
        else:
            start = self.random_starts(1, self.np_random)[0]
        self.scene.set_state(start)
        self._state = self.scene.state()
        self._steps = 0
        return self._observation(), self._info()

    def _reset_goal(self, options: dict[str, Any]) -> np.ndarray:
        if "goal" in options:
            return self._checked_state(options["goal"], "goal")
        return self.sample_goals(1, self.np_random)[0]

    def step(self, action: Any):
        action = np.asarray(action, dtype=np.float64)
        if action.shape != (3,) or not np.all(np.isfinite(action)):
            raise ValueError(
                f"a Sawyer box-and-blocks action is 3 finite numbers (dy, dz, gripper), got {action.tolist()}"
            )
        self.scene.step(np.clip(action, -1.0, 1.0))
        self._state = self.scene.state()
        return self._step_result()

    def compute_reward(self, achieved_goal: np.ndarray, desired_goal: np.ndarray, info: Any) -> np.ndarray:
        return -self.goal_distance(achieved_goal, desired_goal)["distance"]

    def goal_distance(self, achieved_goal: np.ndarray, desired_goal: np.ndarray) -> dict[str, np.ndarray]:
        """The full state distance (HER's oracle reward, Fig 5.5) and the mean distance of the blocks alone."""
        gaps = np.linalg.norm(block_positions(achieved_goal) - block_positions(desired_goal), axis=-1)
        return {**euclidean_goal_distance(achieved_goal, desired_goal), "block": gaps.mean(axis=-1)}

    def evaluation_state(self) -> dict[str, np.ndarray]:
        return {"achieved_goal": self._achieved(), "desired_goal": self._goal.copy(), "state": self._state.copy()}

    def _achieved(self) -> np.ndarray:
        return self._state.copy()

    def _observation(self) -> dict[str, np.ndarray]:
        return {
            "observation": self._state.copy(),
            "achieved_goal": self._achieved(),
            "desired_goal": self._goal.copy(),
            "subtask": np.eye(NUM_BLOCKS)[subtask_in_focus(self._steps, self.max_episode_steps, NUM_BLOCKS)],
        }

    def _info(self) -> dict[str, Any]:
        return {"blocks_at_goal": blocks_at_goal(self._state, self._goal)}

    def render(self) -> np.ndarray | None:
        if self.render_mode is None:
            return None
        return self.scene.render(self.width, self.height)

    def draw(self, state: np.ndarray | None, goal: np.ndarray) -> np.ndarray:
        """The picture of ``state`` (or, for None, of the goal state itself) at the render size; the scene is moved
        there without physics, so this is for pictures of stored states, not during an episode."""
        self.scene.place(self._goal_picture(goal) if state is None else np.asarray(state, dtype=np.float64))
        return self.scene.render(self.width, self.height)

    def _goal_picture(self, goal: np.ndarray) -> np.ndarray:
        return np.asarray(goal, dtype=np.float64)

    def close(self) -> None:
        if self._scene is not None:
            self._scene.close()
            self._scene = None


class _FixedGoalTask(SawyerBoxBlocksEnv):
    """What the one-goal tasks share: a goal of 2 numbers that every episode has (``fixed_goal``, described by
    ``goal_description`` in errors), the Euclidean distance to it, and no ``subtask``."""

    fixed_goal: np.ndarray
    goal_description: str

    def _goal_space(self) -> gym.spaces.Box:
        return gym.spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float64)

    def _extra_spaces(self) -> dict[str, gym.spaces.Box]:
        return {}

    def _goal_names(self) -> tuple[str, ...]:
        return ()  # relative coordinates (the red block's) or a place no observation dimension holds (the image task's)

    def sample_goals(self, n: int, rng: np.random.Generator) -> np.ndarray:
        return np.tile(self.fixed_goal, (n, 1))

    def _reset_goal(self, options: dict[str, Any]) -> np.ndarray:
        goal = np.asarray(options.get("goal", self.fixed_goal), dtype=np.float64)
        if goal.shape != self.fixed_goal.shape or not np.allclose(goal, self.fixed_goal):
            raise ValueError(f"{self.goal_description} {self.fixed_goal.tolist()}; got {goal.tolist()}")
        return self.fixed_goal.copy()

    def goal_distance(self, achieved_goal: np.ndarray, desired_goal: np.ndarray) -> dict[str, np.ndarray]:
        return euclidean_goal_distance(achieved_goal, desired_goal)


class SawyerBoxRedBlockEnv(_FixedGoalTask):
    """Fig 5.4's red-block task (module docstring): the red block into the tray, wherever the tray starts."""

    start_tray_y = None  # "the initial tray and object positions vary per episode"
    fixed_goal = np.array([0.0, IN_TRAY_Z])  # the red block on the tray's floor, at its centre
    goal_description = "the red-block task has one goal, the red block on the tray's floor (Y relative to the tray, Z)"

    def __init__(self, max_episode_steps: int = 100, render_mode: str | None = None, width: int = 96, height: int = 48):
        super().__init__(max_episode_steps, render_mode, width, height)

    def _achieved(self) -> np.ndarray:
        return np.array([self._state[2] - self._state[TRAY], self._state[3]])

    def _observation(self) -> dict[str, np.ndarray]:
        return {"observation": self._state.copy(), "achieved_goal": self._achieved(), "desired_goal": self._goal.copy()}

    def _info(self) -> dict[str, Any]:
        return {"red_block_in_tray": bool(red_block_in_tray(self._state))}

    def _goal_picture(self, goal: np.ndarray) -> np.ndarray:
        """The tray at the middle with the red block where the goal puts it, the distractors out of sight."""
        state = random_states(1, np.random.default_rng(0), tray_y=0.0)[0]
        state[2:4] = goal[0], goal[1]
        state[5 : 4 + 2 * NUM_BLOCKS : 2] = -0.5  # the other blocks' Z: below the table
        return state


def red_block_moved_in(states: np.ndarray) -> np.ndarray:
    """Fig E.1's oracle goals: each state with only the red block moved onto the tray's floor centre."""
    goals = np.array(states, dtype=np.float64)
    goals[..., 2], goals[..., 3] = goals[..., TRAY], IN_TRAY_Z
    return goals


class SawyerBoxRedBlockGoalEnv(SawyerBoxBlocksEnv):
    """Fig E.1's task (module docstring): the red block into the tray, the goal a whole state s_g."""

    start_tray_y = None  # as the red-block task's

    def __init__(self, max_episode_steps: int = 100, render_mode: str | None = None, width: int = 96, height: int = 48):
        super().__init__(max_episode_steps, render_mode, width, height)

    def _extra_spaces(self) -> dict[str, gym.spaces.Box]:
        return {}

    def sample_goals(self, n: int, rng: np.random.Generator) -> np.ndarray:
        return red_block_moved_in(random_states(n, rng))

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        options = self._reset_options(options)
        if "goal" in options:
            return super().reset(seed=seed, options=options)
        gym.Env.reset(self, seed=seed)  # the goal is the start's own: draw the start, then reset to both
        if "start_state" in options:
            start = self._checked_state(options["start_state"], "start state")
        else:
            start = self.random_starts(1, self.np_random)[0]
        return super().reset(options={"start_state": start, "goal": red_block_moved_in(start)})

    def _observation(self) -> dict[str, np.ndarray]:
        return {
            "observation": self._state.copy(),
            "achieved_goal": self._state.copy(),
            "desired_goal": self._goal.copy(),
        }

    def _info(self) -> dict[str, Any]:
        return {"red_block_in_tray": bool(red_block_in_tray(self._state))}


class SawyerBoxHandImageEnv(_FixedGoalTask):
    """Fig 5.4's image task (module docstring): the hand to ``HAND_TARGET``, seen only as 48 × 48 images."""

    start_tray_y = None  # the distractors move between episodes: the tray as well as the blocks
    fixed_goal = HAND_TARGET
    goal_description = "the hand task has one goal, the hand's place (Y, Z)"

    def __init__(self, max_episode_steps: int = 50, render_mode: str | None = None, width: int = 96, height: int = 48):
        super().__init__(max_episode_steps, render_mode, width, height)
        image = gym.spaces.Box(0, 255, shape=(IMAGE_SIZE, IMAGE_SIZE, 3), dtype=np.uint8)
        spaces = self.observation_space
        assert isinstance(spaces, gym.spaces.Dict)
        self.observation_space = gym.spaces.Dict({**spaces.spaces, "observation": image})
        self.observation_names = ()  # the observation is an image: no named state dimensions

    def _achieved(self) -> np.ndarray:
        return self._state[HAND].copy()

    def image(self) -> np.ndarray:
        """What the agent sees: the scene now, 48 × 48 RGB uint8, stretched vertically over ``IMAGE_Z_RANGE``."""
        return self.scene.render(IMAGE_SIZE, IMAGE_SIZE, IMAGE_Z_RANGE)

    def state_image(self, state: np.ndarray) -> np.ndarray:
        """The agent's view of a stored ``state`` (the example images): the scene placed there, without physics."""
        self.scene.place(self._checked_state(state, "state"))
        return self.image()

    def _observation(self) -> dict[str, np.ndarray]:
        return {"observation": self.image(), "achieved_goal": self._achieved(), "desired_goal": self._goal.copy()}

    def _info(self) -> dict[str, Any]:
        return {"hand_distance": float(np.linalg.norm(self._state[HAND] - self.fixed_goal))}

    def goal_image(self) -> np.ndarray:
        """The agent's view of the goal (the first picture of the report's strips): the hand at its place."""
        self.scene.place(self._goal_picture(self.fixed_goal))
        return self.image()

    def _goal_picture(self, goal: np.ndarray) -> np.ndarray:
        """The hand at its place with the tray in the middle and the blocks out of sight."""
        state = random_states(1, np.random.default_rng(0), tray_y=0.0)[0]
        state[HAND] = goal
        state[3 : 3 + 2 * NUM_BLOCKS : 2] = -0.5  # the blocks' Z: below the table
        return state
