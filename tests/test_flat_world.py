"""Tests for DisCo RL's Flat World (thesis §5.1.4, App. E.1.2-E.1.3): the 10-D state, the grab rule, moves clipped to
the 8 × 8 area, batched rewards, bad input, and the fixed evaluator's object counts under a scripted sorter and
random actions."""

from __future__ import annotations

import goalbench.envs  # noqa: F401
import gymnasium as gym
import numpy as np
import pytest
from goalbench.benchmark.flat_world import FlatWorldProtocol
from goalbench.envs.flat_world import STATE_DIM, FlatWorldEnv, objects_at_goal, step_states
from policies import PolicyMethod, flat_world_sorter, random_actions

TASK, SMOKE = "goalbench/FlatWorld-v1", "goalbench/FlatWorld-smoke-v1"
SMOKE_PAIR = "goalbench/FlatWorldPair-smoke-v1"


def state(agent, *objects):
    return np.array([*agent, *(coordinate for position in objects for coordinate in position)], dtype=np.float64)


def test_ids_horizons_spaces_and_seeded_random_episodes():
    for task_id, horizon in ((TASK, 100), (SMOKE, 20)):
        assert gym.spec(task_id).max_episode_steps == horizon
    env = gym.make(TASK)
    first, _ = env.reset(seed=3)
    again, _ = env.reset(seed=3)
    other, _ = env.reset(seed=4)
    assert first["observation"].shape == first["desired_goal"].shape == (STATE_DIM,) == (10,)
    np.testing.assert_array_equal(first["observation"], again["observation"])
    assert not np.allclose(first["observation"], other["observation"])
    task = env.unwrapped
    assert isinstance(task, FlatWorldEnv)
    assert env.action_space.shape == (3,) and task.goal_names[2:4] == ("object0_x", "object0_y")
    starts = np.array([env.reset(seed=seed)[0]["observation"] for seed in range(300)])
    assert starts.min() >= -4.0 and starts.max() <= 4.0 and abs(starts.mean()) < 0.2 and starts.std() > 2.0
    env.close()


def test_grab_carries_the_closest_object_within_one_unit_to_the_agents_new_position():
    start = state((0, 0), (0.6, 0), (0, -0.5), (3, 3), (-3, -3))  # objects 0 and 1 within 1 unit, 1 the closer
    carried = step_states(start[None], np.array([[1.0, 0.5, 1.0]]))[0]
    np.testing.assert_allclose(carried, state((1, 0.5), (0.6, 0), (1, 0.5), (3, 3), (-3, -3)))
    kept = step_states(carried[None], np.array([[-0.2, 0.0, 0.3]]))[0]  # still grabbing: the same object follows
    np.testing.assert_allclose(kept, state((0.8, 0.5), (0.6, 0), (0.8, 0.5), (3, 3), (-3, -3)))
    dropped = step_states(kept[None], np.array([[0.0, 1.0, 0.0]]))[0]  # grab <= 0: the agent leaves it behind
    np.testing.assert_allclose(dropped, state((0.8, 1.5), (0.6, 0), (0.8, 0.5), (3, 3), (-3, -3)))
    far = state((0, 0), (1.2, 0), (0, -1.01), (3, 3), (-3, -3))  # nothing within 1 unit: nothing is carried
    np.testing.assert_allclose(step_states(far[None], np.array([[1.0, 1.0, 1.0]]))[0][2:], far[2:])
    tie = state((0, 0), (3, 3), (0.5, 0), (0, 0.5), (-3, -3))  # objects 1 and 2 equally close: the lower index
    np.testing.assert_allclose(step_states(tie[None], np.array([[0.0, -1.0, 1.0]]))[0][4:8], [0, -1, 0, 0.5])


def test_moves_are_clipped_to_one_unit_and_to_the_area_batched():
    starts = np.stack(
        [state((3.5, -3.9), (3.5, -3.9), (0, 0), (1, 1), (2, 2)), state((0, 0), (3, 3), (1, 1), (2, 2), (-2, -2))]
    )
    after = step_states(starts, np.array([[5.0, -5.0, 1.0], [0.25, -2.0, -1.0]]))
    np.testing.assert_allclose(after[0, :4], [4.0, -4.0, 4.0, -4.0])  # clipped to the area, the object with it
    np.testing.assert_allclose(after[1, :2], [0.25, -1.0])
    np.testing.assert_allclose(after[1, 2:], starts[1, 2:])


def test_rewards_and_distances_are_batched_and_the_count_is_per_object():
    task = FlatWorldEnv()
    goal = state((0, 0), (1, 1), (2, 2), (3, 3), (-3, -3))
    states = np.stack([goal, goal + np.r_[0, 0, 0.9, 0, 1.5, 0, 0, 0, 0, 3]])
    np.testing.assert_allclose(
        task.compute_reward(states, np.stack([goal, goal]), None), [0.0, -np.sqrt(0.81 + 2.25 + 9)]
    )
    np.testing.assert_array_equal(objects_at_goal(states, goal).sum(axis=-1), [4, 2])
    np.testing.assert_allclose(task.goal_distance(states, goal)["object"], [0.0, (0.9 + 1.5 + 3) / 4])


def test_bad_input_names_the_value_and_what_is_valid():
    env = gym.make(TASK)
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"a Flat World action is 3 finite numbers \(dx, dy, grab\)"):
        env.step(np.array([0.0, np.nan, 1.0]))
    with pytest.raises(ValueError, match=r"a Flat World action is 3 finite numbers"):
        env.step(np.zeros(2))
    with pytest.raises(ValueError, match=r"start state is 10 finite coordinates .* in \[−4.0, 4.0\]"):
        env.reset(options={"start_state": np.full(10, 5.0)})
    with pytest.raises(ValueError, match="goal is 10 finite coordinates"):
        env.reset(options={"goal": np.zeros(8)})
    with pytest.raises(ValueError, match=r"need states of shape \(n, 10\) and actions of shape \(n, 3\)"):
        step_states(np.zeros((2, 10)), np.zeros((3, 3)))
    env.close()


def test_evaluator_counts_every_object_for_a_scripted_sorter_and_almost_none_for_random_actions():
    """The scripted sorter (walk to each object in turn, grab, carry, drop) puts all four on their goals in all 50
    cases; random actions leave about 4 · π/64 ≈ 0.2 objects within 1 unit; the smoke horizon's 20 steps leave the
    sorter partway."""
    protocol = FlatWorldProtocol(TASK)
    protocol.verify()
    sorted_ = protocol.evaluate(PolicyMethod(flat_world_sorter)).metrics
    random = protocol.evaluate(PolicyMethod(random_actions(3, seed=0))).metrics
    assert sorted_["objects_at_goal_final"] == 4.0 and sorted_["success_final"] == 1.0
    assert sorted_["final_distance"] > 0.0  # the agent's own position is not sorted
    assert random["objects_at_goal_final"] < 0.6 and random["success_final"] == 0.0
    short = FlatWorldProtocol(SMOKE).evaluate(PolicyMethod(flat_world_sorter)).metrics
    assert (
        0.5 <= short["objects_at_goal_final"] < 4.0 and short["objects_at_goal_any"] >= short["objects_at_goal_final"]
    )


def test_the_example_sets_are_stored_hashed_and_put_each_subtasks_objects_in_place():
    """Table E.2's K = 30 per subtask: the GMM task's states hold object 0 at the four locations in turn; each pair
    set's subtask objects sit at their places in s_f and nothing else does; a joint Gaussian fitted to subtask 0's
    pairs (with Table E.2's noise) predicts object 0 at s_f's and leaves the others where their means are."""
    from goalbench.envs.flat_world import (
        EXAMPLE_NOISE_STD,
        GMM_LOCATIONS,
        OFF_POLICY_SUBTASKS,
        subtask_examples,
    )
    from goalbench.envs.goal_distributions import JointGaussian
    from goalbench.envs.goal_sets import load_goal_set

    gmm = load_goal_set("flat_world_gmm")
    assert gmm.shape == (30, 10)
    np.testing.assert_array_equal(gmm[:4, 2:4], GMM_LOCATIONS)
    rng = np.random.default_rng(0)
    for name, subtasks in (
        ("flat_world_objects", OFF_POLICY_SUBTASKS[:4]),
        ("flat_world_off_policy", OFF_POLICY_SUBTASKS),
    ):
        pairs = load_goal_set(name)
        for objects, (states, finals) in zip(subtasks, subtask_examples(pairs, len(subtasks)), strict=True):
            assert len(states) == 30
            same = np.all(
                object_positions_equal := np.isclose(states[:, 2:], finals[:, 2:]).reshape(30, 4, 2), axis=(0, 2)
            )
            np.testing.assert_array_equal(np.flatnonzero(same), objects)
            assert object_positions_equal.shape == (30, 4, 2)
    states, finals = subtask_examples(load_goal_set("flat_world_objects"), 4)[0]
    joint = JointGaussian.fit(
        states + rng.normal(0, EXAMPLE_NOISE_STD, states.shape), finals + rng.normal(0, EXAMPLE_NOISE_STD, finals.shape)
    )
    target = np.full(10, 3.0)
    mean, covariance = joint.condition(target)
    np.testing.assert_allclose(mean[2:4], [3.0, 3.0], atol=0.05)
    assert np.all(np.diag(covariance)[2:4] < 1e-3) and np.all(np.diag(covariance)[[0, 1, 4, 5]] > 1.0)
    with pytest.raises(ValueError, match=r"example pairs must be \(subtasks · K, 20\)"):
        subtask_examples(np.zeros((30, 10)), 1)


def _carry_object_0_to_its_nearest_place(observation: dict[str, np.ndarray]) -> np.ndarray:
    from goalbench.envs.flat_world import GMM_LOCATIONS

    state = observation["observation"]
    agent, target = state[:2], state[2:4]
    place = GMM_LOCATIONS[np.argmin(np.linalg.norm(GMM_LOCATIONS - target, axis=1))]
    if np.linalg.norm(target - agent) < 1e-9:
        return np.r_[np.clip(place - agent, -1.0, 1.0), 1.0]
    return np.r_[np.clip(target - agent, -1.0, 1.0), -1.0]


def test_the_gmm_task_normalises_by_a_random_policy_and_rewards_the_nearest_place():
    """Fig 5.4's GMM task: a controller carrying object 0 to its nearest place scores 0 and succeeds everywhere;
    random actions (not the normaliser's own draws) score about 1, "no better than a random policy"; the oracle
    reward is minus the distance to the nearest place; the one goal is the only goal a reset accepts."""
    from goalbench.benchmark.flat_world import FlatWorldGMMProtocol
    from goalbench.envs.flat_world import GMM_LOCATIONS, FlatWorldGMMEnv

    protocol = FlatWorldGMMProtocol("goalbench/FlatWorldGMM-v1")
    protocol.verify()
    carried = protocol.evaluate(PolicyMethod(_carry_object_0_to_its_nearest_place)).metrics
    random = protocol.evaluate(PolicyMethod(random_actions(3, seed=1))).metrics
    assert carried["normalised_final_distance"] == 0.0 and carried["success_final"] == 1.0
    assert 0.75 < random["normalised_final_distance"] < 1.25 and random["success_final"] < 0.3
    task = FlatWorldGMMEnv()
    observation, _ = task.reset(seed=0)
    assert observation["achieved_goal"].shape == observation["desired_goal"].shape == (8,)
    np.testing.assert_array_equal(observation["achieved_goal"], np.tile(observation["observation"][2:4], 4))
    achieved = np.tile(np.array([[2.0, 2.5], [0.0, 0.0]]), (1, 4))
    np.testing.assert_allclose(
        task.compute_reward(achieved, np.tile(GMM_LOCATIONS.reshape(-1), (2, 1)), None), [-0.5, -np.sqrt(8.0)]
    )
    with pytest.raises(ValueError, match="the GMM task has one goal, the four locations"):
        task.reset(options={"goal": np.zeros(8)})


def _carry_objects_0_and_1(observation: dict[str, np.ndarray]) -> np.ndarray:
    """The sorter restricted to the evaluation pair: objects 2 and 3 are never touched."""
    goal = observation["desired_goal"].copy()
    goal[6:] = observation["observation"][6:]  # objects 2 and 3 count as placed where they are
    return flat_world_sorter({**observation, "desired_goal": goal})


def test_the_pair_task_announces_objects_0_and_1_and_counts_only_them():
    """The off-policy distributions experiment's task: its subtask one-hot is the pair (0, 1) among the ten
    distributions for every step; a controller placing objects 0 and 1 scores 2 of 2 in every case although objects 2
    and 3 stay off their goals; random actions almost never place both."""
    from goalbench.benchmark.flat_world import FlatWorldPairProtocol
    from goalbench.envs.flat_world import OFF_POLICY_SUBTASKS

    env = gym.make("goalbench/FlatWorldPair-v1")
    observation, _ = env.reset(seed=0)
    expected = np.eye(10)[OFF_POLICY_SUBTASKS.index((0, 1))]
    for _ in range(30):
        np.testing.assert_array_equal(observation["subtask"], expected)
        observation, *_ = env.step(env.action_space.sample())
    env.close()
    protocol = FlatWorldPairProtocol("goalbench/FlatWorldPair-v1")
    protocol.verify()
    placed = protocol.evaluate(PolicyMethod(_carry_objects_0_and_1)).metrics
    random = protocol.evaluate(PolicyMethod(random_actions(3, seed=2))).metrics
    assert placed["pair_at_goal_final"] == 2.0 and placed["pair_success_final"] == 1.0
    assert placed["success_final"] == 0.0  # objects 2 and 3 are left where they started, so s_f is not reached
    assert random["pair_at_goal_final"] < 0.4 and random["pair_success_final"] < 0.1


def test_every_evaluator_keeps_a_strip_of_the_first_test_episodes():
    """The picture of the learned behaviour: per episode the goal's rings alone, then frames from the first to the
    last step drawn by the task; with the scripted sorter the last frame shows each object's colour at its ring's
    centre, which the goal cell leaves as floor."""
    from goalbench.benchmark.flat_world import FlatWorldGMMProtocol, FlatWorldPairProtocol
    from goalbench.benchmark.protocol import STRIP_EPISODES, STRIP_FRAMES
    from goalbench.envs.flat_world import AGENT_COLOUR, COLOURS, FLOOR, HALF_EXTENT, object_positions

    result = FlatWorldProtocol(TASK).evaluate(PolicyMethod(flat_world_sorter))
    strips = result.artifacts["rollout_strips"]
    assert strips.shape == (STRIP_EPISODES, 1 + STRIP_FRAMES, 64, 64, 3) and strips.dtype == np.uint8
    goal = result.rollouts[0]["desired_goal"]
    shown = 0
    for index, place in enumerate(object_positions(goal)):
        column, row = ((place[0] + HALF_EXTENT) * 8).astype(int), ((HALF_EXTENT - place[1]) * 8).astype(int)
        np.testing.assert_array_equal(strips[0, 0, row, column], FLOOR)  # a ring's centre, no object yet
        last = strips[0, -1, row, column]
        assert np.array_equal(last, COLOURS[index]) or np.array_equal(last, AGENT_COLOUR)  # the agent drew over it
        shown += np.array_equal(last, COLOURS[index])
    assert shown >= 3  # the agent stands on at most one: where it dropped the last object
    assert not np.array_equal(strips[0, 1], strips[0, -1])
    for protocol in (FlatWorldGMMProtocol("goalbench/FlatWorldGMM-smoke-v1"), FlatWorldPairProtocol(SMOKE_PAIR)):
        shape = protocol.evaluate(PolicyMethod(random_actions(3, seed=0))).artifacts["rollout_strips"].shape
        assert shape == (STRIP_EPISODES, 1 + STRIP_FRAMES, 64, 64, 3)
