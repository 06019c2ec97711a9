"""Stand-in methods for evaluator tests (only the ``agent()`` capability a protocol asks a method for) and the scripted
policies that solve goalbench's own Sawyer push and pickup scenes and 2D Navigation's hard cases (the evaluator tests
and the physics fingerprints drive them)."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
from goalbench.envs import navigation2d
from goalbench.envs.sawyer_pickup import ACTION_SCALE, HAND_HIGH, HAND_LOW, held
from goalbench.envs.sawyer_push import TABLE_HIGH, TABLE_LOW, PushLayout

Policy = Callable[[dict[str, np.ndarray]], np.ndarray]


class PolicyAgent:
    """An agent acting with ``policy(observation)``, keeping no state between episodes."""

    def __init__(self, policy: Policy) -> None:
        self.policy = policy

    def reset(self, observation: dict[str, np.ndarray], horizon: int) -> None:
        pass

    def act(self, observation: dict[str, np.ndarray]) -> np.ndarray:
        return self.policy(observation)


class PolicyMethod:
    """A method whose evaluation agent acts with ``policy``."""

    def __init__(self, policy: Policy) -> None:
        self.policy = policy

    def agent(self) -> PolicyAgent:
        return PolicyAgent(self.policy)


class AgentMethod:
    """A method whose evaluation agent is ``make_agent()`` (for agents with state of their own)."""

    def __init__(self, make_agent: Callable[[], Any]) -> None:
        self.make_agent = make_agent

    def agent(self) -> Any:
        return self.make_agent()


def random_actions(action_dim: int, seed: int) -> Policy:
    """Uniform actions in [−1, 1]^action_dim (float32) from a generator of its own."""
    rng = np.random.default_rng(seed)
    return lambda observation: rng.uniform(-1.0, 1.0, action_dim).astype(np.float32)


def push_policy(observation: dict[str, np.ndarray]) -> np.ndarray:
    """Sawyer Push, scripted: get behind the puck (around its side), push it to its goal, then move the hand to its
    goal.

    Actions are hand displacements in units of 3 cm, so (target − hand) / 0.03 moves straight at the target.
    "Behind" is on the far side of the puck from its goal; the hand centre pushes from 5.5 cm (puck radius
    plus the fingers' half-width), so aiming it 5.5 cm short of the puck goal pushes the puck onto it.
    """
    hand, puck = observation["observation"][:2], observation["observation"][2:]
    hand_goal, puck_goal = observation["desired_goal"][:2], observation["desired_goal"][2:]
    to_goal = puck_goal - puck
    if np.linalg.norm(to_goal) < 0.015:
        target = hand_goal
    else:
        direction = to_goal / np.linalg.norm(to_goal)
        normal = np.array([-direction[1], direction[0]])
        along, lateral = (hand - puck) @ direction, (hand - puck) @ normal
        if along < -0.05 and abs(lateral) < 0.01:  # behind and in line: push
            target = puck_goal - 0.055 * direction
        elif along < -0.05:  # behind but off the line: line up
            target = puck - 0.065 * direction
        else:  # beside or in front: go around the puck's side to behind it
            target = np.clip(puck + np.copysign(0.08, lateral) * normal - 0.06 * direction, TABLE_LOW, TABLE_HIGH)
    return np.clip((target - hand) / 0.03, -1.0, 1.0)


def layout_push_policy(layout: PushLayout, reach: bool = False) -> Policy:
    """RIG's and Skew-Fit's one-puck pushers, scripted (state version): go around the puck to behind it, line up, push
    it onto its goal, in the layout's action units within its hand box; the hand centre pushes from about 5.5 cm
    behind the puck's. With ``reach`` (LEAP's Push and Reach), the hand then goes to its own goal
    (``around_the_puck``)."""

    def policy(observation: dict[str, np.ndarray]) -> np.ndarray:
        hand, puck = observation["observation"][:2], observation["observation"][2:]
        puck_goal = observation["desired_goal"][2:]
        to_goal = puck_goal - puck
        if np.linalg.norm(to_goal) < 0.015:
            if not reach:
                return np.zeros(2)
            target = around_the_puck(hand, puck, observation["desired_goal"][:2], layout.hand_box)
            return np.clip((target - hand) / layout.action_scale, -1.0, 1.0)
        direction = to_goal / np.linalg.norm(to_goal)
        normal = np.array([-direction[1], direction[0]])
        along, lateral = (hand - puck) @ direction, (hand - puck) @ normal
        if along < -0.05 and abs(lateral) < 0.01:  # behind and in line: push
            target = puck_goal - 0.055 * direction
        elif along < -0.05:  # behind but off the line: line up
            target = puck - 0.065 * direction
        else:  # beside or in front: around the puck's side
            target = puck + np.copysign(0.08, lateral) * normal - 0.06 * direction
        return np.clip((np.clip(target, *layout.hand_box) - hand) / layout.action_scale, -1.0, 1.0)

    return policy


def around_the_puck(hand: np.ndarray, puck: np.ndarray, hand_goal: np.ndarray, hand_box: tuple) -> np.ndarray:
    """Where the hand heads for ``hand_goal`` without touching the puck: the goal itself when the straight way keeps
    8 cm from the puck's centre (its radius plus the fingers' half-diagonal and a margin), else a point 10 cm beside
    the puck on the side the hand passes (the other side where the hand box has no room)."""
    way = hand_goal - hand
    along = np.clip((puck - hand) @ way / max(way @ way, 1e-12), 0.0, 1.0)
    offset = hand + along * way - puck
    if np.linalg.norm(offset) >= 0.08:
        return hand_goal
    side = offset / np.linalg.norm(offset) if np.linalg.norm(offset) > 1e-6 else np.array([-way[1], way[0]])
    side /= np.linalg.norm(side)
    for direction in (side, -side):
        waypoint = puck + 0.1 * direction + 0.04 * way / max(np.linalg.norm(way), 1e-12)
        if np.all(waypoint >= hand_box[0]) and np.all(waypoint <= hand_box[1]):
            return waypoint
    return np.clip(puck + 0.1 * side, *hand_box)


def toward(position: np.ndarray, target: np.ndarray, grip: float) -> np.ndarray:
    """Sawyer Pickup's action moving the hand straight at ``target`` (saturating) with the claws at ``grip``."""
    return np.r_[np.clip((target - position) / ACTION_SCALE, -1.0, 1.0), grip]


class ScriptedPickupAgent:
    """Sawyer Pickup, scripted: grasps the object, carries it to its goal (setting it down there if the goal is on the
    table) and then brings the hand to its goal."""

    def reset(self, observation: dict[str, np.ndarray], horizon: int) -> None:
        self.phase, self.count = "over", 0

    def act(self, observation: dict[str, np.ndarray]) -> np.ndarray:
        hand, obj, goal = observation["observation"][:2], observation["observation"][2:4], observation["desired_goal"]
        on_ground = not held(goal)
        if self.phase == "over":  # open, above the object
            if abs(hand[0] - obj[0]) > 0.003:
                return toward(hand, np.array([obj[0], HAND_HIGH[1]]), -1.0)
            self.phase = "down"
        if self.phase == "down":
            if hand[1] > HAND_LOW[1] + 0.003:
                return toward(hand, np.array([obj[0], HAND_LOW[1]]), -1.0)
            self.phase = "grip"
        if self.phase == "grip" and self.count < 4:
            self.count += 1
            return np.array([0.0, 0.0, 1.0])
        if self.phase == "grip":
            self.phase = "carry"
        carry_to = np.array([goal[2], HAND_LOW[1]]) if on_ground else goal[:2]
        if self.phase == "carry":
            if not on_ground or np.abs(hand - carry_to).max() > 0.003:
                return toward(hand, carry_to, 1.0)
            self.phase = "release"
        return toward(hand, goal[:2] if hand[1] > HAND_LOW[1] + 0.03 else hand + [0.0, 0.05], -1.0)


class ReacherJacobianPolicy:
    """7-DoF Reacher, analytic: a Jacobian-transpose PD controller on the tip, τ = Jᵀ(kp (goal − tip) − kd ẋ) − kq q̇,
    clipped to the torque range. J is the tip's positional Jacobian (``mj_jacBodyCom``) at the observed joint angles,
    computed on a model of its own; the arm has no gravity, so no compensation is needed. Gains measured on 50
    reachable goals: every final tip error below 2 cm after 100 steps."""

    def __init__(self, kp: float = 60.0, kd: float = 6.0, kq: float = 0.5) -> None:
        import mujoco
        from goalbench.envs.reacher_7dof import TIP_BODY, build_model

        self.mujoco, self.model = mujoco, build_model()
        self.data, self.tip = mujoco.MjData(self.model), self.model.body(TIP_BODY).id
        self.kp, self.kd, self.kq = kp, kd, kq

    def __call__(self, observation: dict[str, np.ndarray]) -> np.ndarray:
        state = observation["observation"]
        angles, velocities = state[:7], state[7:14]
        self.data.qpos[:] = angles
        self.mujoco.mj_kinematics(self.model, self.data)
        self.mujoco.mj_comPos(self.model, self.data)
        jacobian = np.zeros((3, self.model.nv))
        self.mujoco.mj_jacBodyCom(self.model, self.data, jacobian, None, self.tip)
        error = observation["desired_goal"] - self.data.xipos[self.tip]
        torque = jacobian.T @ (self.kp * error - self.kd * (jacobian @ velocities)) - self.kq * velocities
        return np.clip(torque, -2.0, 2.0)


class PusherScriptedPolicy:
    """Pusher (TDM), scripted approach-then-push: go around the puck to behind it (the side away from its goal), line
    up, push it onto its goal; the hand is moved by a Jacobian-transpose PD controller on the hand site, with the hand
    target at most ``reach`` ahead so the arm moves at a bounded speed. When hand and puck touch their centres are
    0.075 apart (fingertip and puck radii), so the push aims the hand that far short of the puck goal."""

    CONTACT = 0.075

    def __init__(self, kp: float = 30.0, kd: float = 3.0, kq: float = 0.3, reach: float = 0.15) -> None:
        import mujoco
        from goalbench.envs.pusher_3dof import build_model

        self.mujoco, self.model = mujoco, build_model()
        self.data, self.hand = mujoco.MjData(self.model), self.model.site("hand").id
        self.kp, self.kd, self.kq, self.reach = kp, kd, kq, reach

    def target(self, hand: np.ndarray, puck: np.ndarray, puck_goal: np.ndarray) -> np.ndarray:
        to_goal = puck_goal - puck
        if np.linalg.norm(to_goal) < 0.01:
            return hand
        direction = to_goal / np.linalg.norm(to_goal)
        normal = np.array([-direction[1], direction[0]])
        along, lateral = (hand - puck) @ direction, (hand - puck) @ normal
        if along < -0.6 * self.CONTACT and abs(lateral) < 0.02:  # behind and in line: push
            return puck_goal - self.CONTACT * direction
        if along < -0.6 * self.CONTACT:  # behind but off the line: line up
            return puck - (self.CONTACT + 0.02) * direction
        side = np.copysign(1.0, lateral) if lateral != 0.0 else 1.0  # beside or in front: around the puck's side
        return puck + side * (self.CONTACT + 0.06) * normal - (self.CONTACT + 0.03) * direction

    def __call__(self, observation: dict[str, np.ndarray]) -> np.ndarray:
        state = observation["observation"]
        angles, velocities, hand, puck = state[:3], state[3:6], state[6:8], state[8:10]
        self.data.qpos[:3] = angles
        self.mujoco.mj_kinematics(self.model, self.data)
        self.mujoco.mj_comPos(self.model, self.data)
        jacobian = np.zeros((3, self.model.nv))
        self.mujoco.mj_jacSite(self.model, self.data, jacobian, None, self.hand)
        jacobian = jacobian[:2, :3]
        error = self.target(hand, puck, observation["desired_goal"][2:]) - hand
        if np.linalg.norm(error) > self.reach:
            error *= self.reach / np.linalg.norm(error)
        torque = jacobian.T @ (self.kp * error - self.kd * (jacobian @ velocities)) - self.kq * velocities
        return np.clip(torque, -1.0, 1.0)


def around_the_u(observation: dict[str, np.ndarray]) -> np.ndarray:
    """2D Navigation, scripted for its hard cases (from inside the U to below it): up and out of the U's open top
    toward the goal's side, over the arm, down the corridor beside it, then straight to the goal once below the base.
    Each target is a corridor's centre line (0.25 inside the room's edge); the action saturates toward it."""
    return _around_the_u(observation["observation"], observation["desired_goal"])


def around_the_u_from_images(observation: dict[str, np.ndarray]) -> np.ndarray:
    """``around_the_u`` on the image version: the agent's centre and the goal's read off the observation and the goal
    image (the weighted centroid of the agent's blue disc)."""
    return _around_the_u(disc_centre(observation["observation"]), disc_centre(observation["desired_goal"]))


def disc_centre(image: np.ndarray) -> np.ndarray:
    """The agent's centre in room coordinates from a 2D Navigation image: blue minus red is the disc's coverage times
    160 over the white floor and the grey walls alike, and the coverage-weighted centroid is the disc's centre."""
    pixels = image.astype(np.float64)
    weight = np.clip(pixels[..., 2] - pixels[..., 0], 0.0, None)
    rows, columns = np.indices(weight.shape) + 0.5
    scale = image.shape[0] / (2 * navigation2d.ROOM_HALF_EXTENT)
    column, row = (weight * columns).sum() / weight.sum(), (weight * rows).sum() / weight.sum()
    return np.array([column / scale - navigation2d.ROOM_HALF_EXTENT, navigation2d.ROOM_HALF_EXTENT - row / scale])


def _around_the_u(position: np.ndarray, goal: np.ndarray) -> np.ndarray:
    blocked = navigation2d.BLOCKED  # the walls inflated by the agent's radius: left arm, right arm, base
    corridor = (blocked[1, 2] + navigation2d.CENTRE_LIMIT) / 2  # 3.25: the centre line beside and above the arms
    below = (blocked[2, 1] - navigation2d.CENTRE_LIMIT) / 2  # -2.75: the centre line below the base
    x, y = position
    if y <= blocked[2, 1]:  # below the base: straight to the goal
        target = goal
    elif abs(x) >= blocked[1, 2]:  # beside an arm: down its corridor
        target = np.array([np.sign(x) * corridor, below])
    else:  # inside the U or above it: up and over to the goal's side (sliding along the arm)
        target = np.array([np.copysign(corridor, goal[0]), corridor])
    return np.clip((target - position) / navigation2d.MAX_STEP, -1.0, 1.0)


def flat_world_sorter(observation: dict[str, np.ndarray]) -> np.ndarray:
    """Flat World's scripted controller: the first object (by index) not yet on its goal is walked to, grabbed and
    carried onto its goal, then dropped; each leg takes at most 8 steps of 1 unit per axis, so 4 objects fit in 64."""
    state, goal = observation["observation"], observation["desired_goal"]
    agent = state[:2]
    for index in range(4):
        position, target = state[2 + 2 * index : 4 + 2 * index], goal[2 + 2 * index : 4 + 2 * index]
        if np.linalg.norm(position - target) < 0.3:
            continue
        if np.linalg.norm(position - agent) < 1e-9:  # carried: it sits at the agent
            return np.r_[np.clip(target - agent, -1.0, 1.0), 1.0]
        return np.r_[np.clip(position - agent, -1.0, 1.0), -1.0]
    return np.zeros(3)


def ikea_assembler(observation: dict[str, np.ndarray]) -> np.ndarray:
    """The IKEA task's scripted controller: walk the free effector to the first unwelded shelf, grasp it at its
    centre, carry it to its site on the pole while the pole moves to its goal; of the candidate actions the first that
    is not a collision (the task's own rule says which) is taken, so boxes in the way are walked round, not pushed."""
    from goalbench.envs.ikea_shelves import (
        EFFECTOR,
        GRASPING,
        MAX_STEP,
        NUM_SHELVES,
        POLE,
        WELDED,
        shelf_positions,
        sites,
        step_states,
    )

    state, goal = observation["observation"], observation["desired_goal"]
    pole_move = np.clip((goal[POLE] - state[POLE]) / MAX_STEP, -1.0, 1.0)
    effector, shelves = state[EFFECTOR], shelf_positions(state)
    unwelded = [index for index in range(NUM_SHELVES) if state[WELDED][index] < 0.5]
    effector_move, grasp = np.zeros(3), -1.0
    if unwelded:
        shelf = shelves[unwelded[0]]
        held = state[GRASPING] > 0.5 and np.linalg.norm(shelf - effector) < 1e-9
        target = sites(state[POLE])[unwelded[0]] if held else shelf
        effector_move = np.clip((target - effector) / MAX_STEP, -1.0, 1.0)
        grasp = 1.0 if held or np.all(np.abs(shelf - effector) <= 0.04) else -1.0
    up = np.array([0.0, 0.0, 1.0])
    for candidate in (
        np.r_[pole_move, effector_move, grasp],
        np.r_[np.zeros(3), effector_move, grasp],
        np.r_[pole_move, np.zeros(3), grasp],
        np.r_[np.zeros(3), up, grasp],
        np.r_[up, np.zeros(3), grasp],
    ):
        if not np.array_equal(step_states(state[None], candidate[None])[0], state):
            return candidate
    return np.zeros(7)


def sawyer_box_placer(block: int, place: np.ndarray, state: np.ndarray) -> np.ndarray:
    """The Sawyer box-and-blocks scene's scripted controller for one block: over it with the gripper open, down,
    close, up to a carrying height, over ``place`` (Y, Z), down, open; once the block is there, up and away."""
    from goalbench.envs.sawyer_box import ACTION_SCALE as STEP
    from goalbench.envs.sawyer_box import GRIPPER_OPEN, OPENING

    hand, position, opening = state[:2], state[2 + 2 * block : 4 + 2 * block], state[OPENING]

    def toward(target: Any, close: bool) -> np.ndarray:
        return np.r_[np.clip((np.asarray(target) - hand) / STEP, -1.0, 1.0), 1.0 if close else -1.0]

    if np.linalg.norm(position - place) < 0.02:
        return toward((hand[0], 0.15), False)
    held = opening < GRIPPER_OPEN - 0.01 and abs(hand[0] - position[0]) < 0.02 and abs(hand[1] - position[1]) < 0.03
    if held:
        if abs(hand[0] - place[0]) > 0.01:
            return toward((hand[0], 0.15) if hand[1] < 0.12 else (place[0], 0.15), True)
        return toward((place[0], place[1] + 0.01), hand[1] > place[1] + 0.02)
    if abs(hand[0] - position[0]) > 0.008:
        return toward((hand[0], 0.13) if hand[1] < 0.1 else (position[0], 0.13), False)
    if opening < GRIPPER_OPEN - 0.005 and hand[1] > position[1] + 0.03:
        return toward(hand, False)  # let the fingers open before going down
    return toward((position[0], position[1] + 0.01), hand[1] < position[1] + 0.02)


def sawyer_red_block_to_tray(observation: dict[str, np.ndarray]) -> np.ndarray:
    """Fig 5.4's red-block task, scripted: the red block onto the tray's floor, wherever the tray is."""
    from goalbench.envs.sawyer_box import IN_TRAY_Z, TRAY

    state = observation["observation"]
    return sawyer_box_placer(0, np.array([state[TRAY], IN_TRAY_Z]), state)


def sawyer_blocks_in_focus(observation: dict[str, np.ndarray]) -> np.ndarray:
    """Fig 5.5's 4-block task, scripted: the block the task puts in focus to its place in s_f."""
    state, goal = observation["observation"], observation["desired_goal"]
    block = int(np.argmax(observation["subtask"]))
    return sawyer_box_placer(block, goal[2 + 2 * block : 4 + 2 * block], state)


def sawyer_hand_to_place(observation: dict[str, np.ndarray]) -> np.ndarray:
    """Fig 5.4's image task, scripted from the ground truth it also reports: the hand straight to its place."""
    from goalbench.envs.sawyer_box import ACTION_SCALE

    step = (observation["desired_goal"] - observation["achieved_goal"]) / ACTION_SCALE
    return np.r_[np.clip(step, -1.0, 1.0), -1.0]


class DirectionProbe:
    """The toy point-direction family's adaptive agent: in its first episode of a task it moves along +x for the first
    half and +y for the second, reading d's components off the rewards (r = v · d); then it moves along them. Fails
    loudly if the meta-evaluator shows it the task's parameter."""

    def __init__(self) -> None:
        self.episodes, self.step, self.horizon = 0, 0, 1
        self.sums, self.counts = np.zeros(2), np.zeros(2)

    def reset(self, observation: dict[str, np.ndarray], horizon: int) -> None:
        assert "desired_goal" not in observation, "a meta-RL agent must not see the task's parameter"
        self.episodes, self.step, self.horizon = self.episodes + 1, 0, horizon

    def act(self, observation: dict[str, np.ndarray]) -> np.ndarray:
        assert "desired_goal" not in observation, "a meta-RL agent must not see the task's parameter"
        if self.episodes == 1:
            if self.step > 0:  # the reward of the previous step's probe
                axis = int(self.step - 1 >= self.horizon // 2)
                self.sums[axis] += float(observation["previous_reward"][0])
                self.counts[axis] += 1
            self.step += 1
            return np.eye(2)[int(self.step - 1 >= self.horizon // 2)]
        estimate = self.sums / np.maximum(self.counts, 1)
        return estimate / max(np.linalg.norm(estimate), 1e-9)
