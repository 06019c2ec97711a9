"""Tests for DisCo RL's Sawyer box + blocks on PyBullet (thesis §5.1.4, App. E.1.2-E.1.3): the 12-D state, starts
clear of each other and of the tray, a block gripped and carried, the heavy, slow tray, the walls, batched rewards,
bad input, the example sets, and both fixed evaluators under scripted controllers and random actions."""

from __future__ import annotations

import goalbench.envs  # noqa: F401
import gymnasium as gym
import numpy as np
import pytest
from goalbench.benchmark.registry import task_kind
from goalbench.benchmark.sawyer_box import (
    SawyerBoxBlocksProtocol,
    SawyerBoxHandImageProtocol,
    SawyerBoxRedBlockGoalProtocol,
    SawyerBoxRedBlockProtocol,
)
from goalbench.envs.goal_sets import load_goal_set
from goalbench.envs.sawyer_box import (
    BLOCK_HALF,
    GROUND_Z,
    HAND_TARGET,
    IN_TRAY_Z,
    NUM_BLOCKS,
    STATE_DIM,
    TRAY,
    TRAY_OUTER_HALF,
    WALL_Y,
    SawyerBoxBlocksEnv,
    SawyerBoxHandImageEnv,
    SawyerBoxRedBlockEnv,
    SawyerBoxRedBlockGoalEnv,
    block_positions,
    blocks_at_goal,
    random_states,
    red_block_in_tray,
    subtask_examples,
)
from policies import (
    PolicyMethod,
    random_actions,
    sawyer_blocks_in_focus,
    sawyer_box_placer,
    sawyer_hand_to_place,
    sawyer_red_block_to_tray,
)

BLOCKS, RED = "goalbench/SawyerBoxBlocks-v1", "goalbench/SawyerBoxRedBlock-v1"
HAND_IMAGE = "goalbench/SawyerBoxHandImage-v1"


def start(hand=(0.0, 0.2), blocks=((-0.35, GROUND_Z), (-0.25, GROUND_Z), (0.25, GROUND_Z), (0.35, GROUND_Z)), tray=0.0):
    state = np.array([*hand, *(c for block in blocks for c in block), tray, 0.08], dtype=np.float64)
    assert state.shape == (STATE_DIM,)
    return state


def test_ids_horizons_spaces_and_seeded_starts_clear_of_each_other_and_the_tray():
    for task_id, horizon in ((BLOCKS, 400), ("goalbench/SawyerBoxBlocks-smoke-v1", 40), (RED, 100)):
        assert gym.spec(task_id).max_episode_steps == horizon
    env = gym.make(RED)
    first, _ = env.reset(seed=3)
    again, _ = env.reset(seed=3)
    np.testing.assert_array_equal(first["observation"], again["observation"])
    assert first["observation"].shape == (STATE_DIM,) and first["achieved_goal"].shape == (2,)
    assert env.action_space.shape == (3,)
    env.close()
    starts = random_states(200, np.random.default_rng(0))
    ys = block_positions(starts)[..., 0]
    gaps = np.abs(ys[:, :, None] - ys[:, None, :]) + np.eye(NUM_BLOCKS) * 9
    assert gaps.min() >= 2 * BLOCK_HALF + 0.01
    assert np.abs(ys - starts[:, TRAY, None]).min() >= TRAY_OUTER_HALF + BLOCK_HALF
    assert starts[:, TRAY].std() > 0.1  # the red-block task's tray moves between episodes
    assert np.all(random_states(20, np.random.default_rng(1), tray_y=0.0)[:, TRAY] == 0.0)


def test_a_gripped_block_is_carried_and_released_into_the_tray():
    env = SawyerBoxRedBlockEnv()
    observation, _ = env.reset(options={"start_state": start(hand=(-0.35, 0.15))})
    lifted = False
    for _ in range(100):
        state = observation["observation"]
        lifted |= state[3] > 0.1 and abs(state[0] - state[2]) < 0.02  # the red block up in the air, at the hand
        observation, _, _, _, info = env.step(sawyer_red_block_to_tray(observation))
    assert lifted and info["red_block_in_tray"]
    np.testing.assert_allclose(observation["achieved_goal"], [0.0, IN_TRAY_Z], atol=0.02)
    assert abs(observation["observation"][TRAY]) < 0.02  # carried over the wall, not pushed there
    np.testing.assert_allclose(block_positions(observation["observation"])[1:, 0], [-0.25, 0.25, 0.35], atol=0.01)
    env.close()


def test_an_open_gripper_leaves_the_block_and_the_tray_is_heavy_and_slow():
    env = SawyerBoxBlocksEnv()
    observation, _ = env.reset(options={"start_state": start(hand=(-0.35, 0.03))})
    for _ in range(5):  # sweep the open gripper right along the table: its fingers pass either side of the blocks
        observation, *_ = env.step(np.array([1.0, 0.0, -1.0]))
    np.testing.assert_allclose(
        block_positions(observation["observation"])[:2], [[-0.35, GROUND_Z], [-0.25, GROUND_Z]], atol=0.002
    )
    # ... and then meet the tray's wall, which is deeper than a block
    moves = []
    for _ in range(10):
        before = env.unwrapped.scene.state()[TRAY]
        observation, *_ = env.step(np.array([1.0, 0.0, -1.0]))
        moves.append(observation["observation"][TRAY] - before)
    assert 0.0 < np.mean(moves) < 0.02  # it moves, at a fraction of the effector's 0.06 per step
    env.close()


def test_the_walls_keep_the_blocks_within_reach():
    env = SawyerBoxBlocksEnv()
    observation, _ = env.reset(options={"start_state": start(hand=(0.2, 0.03))})
    for _ in range(30):
        observation, *_ = env.step(np.array([1.0, 0.0, -1.0]))
    assert block_positions(observation["observation"])[:, 0].max() <= WALL_Y
    env.close()


def test_rewards_are_batched_and_the_counts_are_per_block():
    task = SawyerBoxBlocksEnv()
    goal = start()
    moved = goal.copy()
    moved[[2, 4]] += [0.05, 0.3]  # block 0 within 0.10 of its goal, block 1 not
    np.testing.assert_allclose(
        task.compute_reward(np.stack([goal, moved]), np.stack([goal, goal]), None), [0, -np.hypot(0.05, 0.3)]
    )
    np.testing.assert_array_equal(blocks_at_goal(np.stack([goal, moved]), goal).sum(axis=-1), [4, 3])
    red = SawyerBoxRedBlockEnv()
    relative = np.array([[0.0, IN_TRAY_Z], [0.3, GROUND_Z]])
    np.testing.assert_allclose(red.compute_reward(relative, red.fixed_goal[None], None), [0.0, -np.hypot(0.3, 0.01)])
    in_tray = start(blocks=((0.05, IN_TRAY_Z), (-0.25, GROUND_Z), (0.25, GROUND_Z), (0.35, GROUND_Z)))
    assert red_block_in_tray(np.stack([in_tray, start()])).tolist() == [True, False]


def test_bad_input_names_the_value_and_what_is_valid():
    env = gym.make(BLOCKS)
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"action is 3 finite numbers \(dy, dz, gripper\)"):
        env.step(np.array([0.0, np.nan, 1.0]))
    with pytest.raises(ValueError, match=r"start state is 12 finite numbers .* between"):
        env.reset(options={"start_state": start(hand=(0.0, 2.0))})
    with pytest.raises(ValueError, match=r"unknown reset option"):
        env.reset(options={"tray": 0.1})
    env.close()
    red = gym.make(RED)
    with pytest.raises(ValueError, match=r"one goal, the red block on the tray's floor"):
        red.reset(options={"goal": np.array([0.1, 0.1])})
    red.close()


def test_the_example_sets_place_the_subtasks_block_and_leave_the_rest_free():
    red = load_goal_set("sawyer_red_block")
    assert red.shape == (30, STATE_DIM) and red_block_in_tray(red).all()
    assert red[:, TRAY].std() > 0.1 and block_positions(red)[:, 1:, 0].std() > 0.1
    for block, (states, finals) in enumerate(subtask_examples(load_goal_set("sawyer_blocks"), NUM_BLOCKS)):
        assert states.shape == finals.shape == (30, STATE_DIM)
        np.testing.assert_array_equal(block_positions(states)[:, block], block_positions(finals)[:, block])
        others = [index for index in range(NUM_BLOCKS) if index != block]
        assert not np.allclose(block_positions(states)[:, others], block_positions(finals)[:, others])
        assert 0.2 < (block_positions(finals)[:, block, 1] == IN_TRAY_Z).mean() < 0.8  # Table E.1: half in the tray


def test_red_block_evaluator_separates_the_scripted_placer_from_random_actions():
    protocol = SawyerBoxRedBlockProtocol(RED)
    protocol.verify()
    scripted = protocol.evaluate(PolicyMethod(sawyer_red_block_to_tray)).metrics
    random = protocol.evaluate(PolicyMethod(random_actions(3, seed=0))).metrics
    assert scripted["success_final"] >= 0.9 and random["success_final"] <= 0.05
    assert scripted["final_distance"] < 0.05 < 0.2 < random["final_distance"]


def test_blocks_evaluator_counts_the_scripted_controller_far_above_random_actions():
    protocol = SawyerBoxBlocksProtocol(BLOCKS)
    protocol.verify()
    scripted = protocol.evaluate(PolicyMethod(sawyer_blocks_in_focus))
    random = protocol.evaluate(PolicyMethod(random_actions(3, seed=0))).metrics
    assert scripted.metrics["blocks_at_goal_final"] >= 3.5 and random["blocks_at_goal_final"] <= 1.0
    assert scripted.metrics["success_final"] >= 0.6 > random["success_final"]
    strips = scripted.artifacts["rollout_strips"]
    assert strips.shape[1:] == (7, 48, 96, 3) and strips.std() > 10  # the goal, then frames of the episode


def test_a_placer_for_another_block_leaves_the_red_block_where_it_is():
    env = SawyerBoxBlocksEnv()
    observation, _ = env.reset(options={"start_state": start(hand=(0.25, 0.15))})
    for _ in range(60):
        observation, *_ = env.step(sawyer_box_placer(2, np.array([-0.05, IN_TRAY_Z]), observation["observation"]))
    positions = block_positions(observation["observation"])
    np.testing.assert_allclose(positions[2], [-0.05, IN_TRAY_Z], atol=0.02)
    np.testing.assert_allclose(positions[0], [-0.35, GROUND_Z], atol=0.005)
    env.close()


def hand_to_goal(observation):
    """What GCRL learns first in Fig E.1: the hand to its place in s_g, the block left where it is."""
    state, goal = observation["observation"], observation["desired_goal"]
    return np.r_[np.clip((goal[:2] - state[:2]) / 0.06, -1.0, 1.0), -1.0]


def test_the_goal_state_task_asks_for_the_start_with_only_the_red_block_in_the_tray():
    env = gym.make("goalbench/SawyerBoxRedBlockGoal-v1")
    observation, _ = env.reset(seed=4)
    state, goal = observation["observation"], observation["desired_goal"]
    np.testing.assert_allclose(np.delete(goal, [2, 3]), np.delete(state, [2, 3]), atol=1e-3)
    np.testing.assert_allclose(goal[2:4], [state[TRAY], IN_TRAY_Z], atol=1e-3)
    assert red_block_in_tray(goal) and not red_block_in_tray(state)
    np.testing.assert_array_equal(env.reset(seed=4)[0]["desired_goal"], goal)
    task = env.unwrapped
    assert isinstance(task, SawyerBoxRedBlockGoalEnv)
    assert red_block_in_tray(task.sample_goals(20, np.random.default_rng(0))).all()  # relabelling's env goals
    np.testing.assert_allclose(task.compute_reward(state[None], goal[None], None), [-np.linalg.norm(state - goal)])
    env.close()


def test_the_goal_state_evaluator_tells_the_hand_metric_from_the_task():
    protocol = SawyerBoxRedBlockGoalProtocol("goalbench/SawyerBoxRedBlockGoal-v1")
    protocol.verify()
    scripted = protocol.evaluate(PolicyMethod(sawyer_red_block_to_tray)).metrics
    assert scripted["success_final"] >= 0.9
    smoke = SawyerBoxRedBlockGoalProtocol("goalbench/SawyerBoxRedBlockGoal-smoke-v1")
    hand = smoke.evaluate(PolicyMethod(hand_to_goal)).metrics
    random = smoke.evaluate(PolicyMethod(random_actions(3, seed=0))).metrics
    assert hand["success_final"] == 0.0 and hand["hand_distance_final"] < 0.01 < 0.1 < random["hand_distance_final"]


def test_the_image_task_shows_the_hand_where_the_state_has_it_and_hides_the_state():
    env = gym.make(HAND_IMAGE)
    assert task_kind(HAND_IMAGE) == "image" and gym.spec(HAND_IMAGE).max_episode_steps == 50
    observation, _ = env.reset(seed=2)
    assert observation["observation"].shape == (48, 48, 3) and observation["observation"].dtype == np.uint8
    np.testing.assert_array_equal(env.reset(seed=2)[0]["observation"], observation["observation"])
    np.testing.assert_array_equal(observation["desired_goal"], HAND_TARGET)
    task = env.unwrapped
    assert isinstance(task, SawyerBoxHandImageEnv)
    state = task.evaluation_state()["state"]
    np.testing.assert_allclose(observation["achieved_goal"], state[:2])
    # Moving only the hand changes the picture; moving it back restores it exactly.
    moved = state.copy()
    moved[0] = -state[0]
    before, after = task.state_image(state), task.state_image(moved)
    assert np.abs(before.astype(int) - after.astype(int)).sum(axis=-1).astype(bool).sum() >= 20
    np.testing.assert_array_equal(task.state_image(state), before)
    with pytest.raises(ValueError, match=r"one goal, the hand's place \(Y, Z\) \[0.25, 0.25\]"):
        env.reset(options={"goal": np.array([0.0, 0.2])})
    env.close()


def test_the_hand_examples_hold_the_hand_at_its_place_among_random_distractors():
    examples = load_goal_set("sawyer_hand_images")
    assert examples.shape == (30, STATE_DIM)
    np.testing.assert_array_equal(examples[:, :2], np.tile(HAND_TARGET, (30, 1)))
    assert examples[:, TRAY].std() > 0.1 and block_positions(examples)[..., 0].std(axis=0).min() > 0.1


def test_hand_image_evaluator_separates_the_scripted_reach_from_random_actions():
    protocol = SawyerBoxHandImageProtocol(HAND_IMAGE)
    protocol.verify()
    scripted = protocol.evaluate(PolicyMethod(sawyer_hand_to_place))
    random = protocol.evaluate(PolicyMethod(random_actions(3, seed=0))).metrics
    assert scripted.metrics["success_final"] == 1.0 and random["success_final"] <= 0.1
    assert scripted.metrics["normalised_final_distance"] < 0.05 < 0.6 < random["normalised_final_distance"]
    strips = scripted.artifacts["rollout_strips"]
    assert strips.shape[1:] == (7, 48, 48, 3) and strips.std() > 10  # the goal's picture, then the agent's frames
