"""Tests for the tabular Box 2D grid (thesis Fig 2.1): env, tabular ODAC and the evaluator."""

from __future__ import annotations

import copy
import math

import goalbench.envs  # noqa: F401
import gymnasium as gym
import numpy as np
import pytest
from goalbench.baselines.tabular_odac import TabularODAC, TabularODACConfig
from goalbench.benchmark import box2d_grid
from goalbench.benchmark.box2d_grid import Box2DGridProtocol
from goalbench.benchmark.interfaces import make_config
from gymnasium.utils.env_checker import check_env
from scipy.special import logsumexp

TASK = "goalbench/Box2DGrid-v1"
SMOKE = "goalbench/Box2DGrid-smoke-v1"
UP, DOWN, LEFT, RIGHT = range(4)


def _env(task_id: str = TASK):
    return gym.make(task_id).unwrapped


def _index(env, column: int, row: int) -> int:
    return int(env.state_index(np.array([column, row])))


# --- environment -------------------------------------------------------------------------------------


@pytest.mark.parametrize("task_id,horizon", [(TASK, 30), (SMOKE, 15)])
def test_check_env_and_horizon(task_id: str, horizon: int) -> None:
    env = gym.make(task_id)
    check_env(env.unwrapped)
    assert env.spec.max_episode_steps == horizon
    assert env.unwrapped.max_episode_steps == horizon


def test_layout_start_goal_and_walls() -> None:
    env = _env()
    assert env.num_states == 48
    assert env.wall_mask().sum() == 16 and env.wall_mask()[2:6, 2:6].all()
    assert env.free_cells()[env.start_index].tolist() == [0, 2]
    assert env.free_cells()[env.goal_index].tolist() == [7, 5]
    np.testing.assert_allclose(env.cell_centres()[env.start_index], [-3.5, -1.5])
    np.testing.assert_allclose(env.cell_centres()[env.goal_index], [3.5, 1.5])
    assert env.state_index(np.array([-3.5, -2.0])) == env.start_index  # the thesis's start point
    observation, _ = env.reset(seed=0)
    np.testing.assert_allclose(observation["observation"], [-3.5, -1.5])
    np.testing.assert_allclose(observation["desired_goal"], [3.5, 1.5])
    with pytest.raises(ValueError, match="wall cell"):
        env.reset(options={"start_state": np.array([0.5, 0.5])})
    with pytest.raises(ValueError, match="arena"):
        env.reset(options={"goal": np.array([4.5, 0.0])})
    with pytest.raises(ValueError, match="unknown reset option"):
        env.reset(options={"goall": np.zeros(2)})


def test_reset_options_snap_to_cells() -> None:
    env = _env()
    observation, _ = env.reset(seed=0, options={"start_state": np.array([2.9, -3.1]), "goal": np.array([-4.0, 4.0])})
    np.testing.assert_allclose(observation["observation"], [2.5, -3.5])
    np.testing.assert_allclose(observation["desired_goal"], [-3.5, 3.5])
    assert env.evaluation_state()["cell"].tolist() == [6, 0]


def test_seeded_rollouts_are_deterministic() -> None:
    actions = np.random.default_rng(0).integers(4, size=60)

    def trajectory(seed: int) -> np.ndarray:
        env = _env()
        observation, _ = env.reset(seed=seed)
        points = [observation["observation"]]
        for action in actions:
            observation, *_ = env.step(int(action))
            points.append(observation["observation"])
        return np.array(points)

    np.testing.assert_array_equal(trajectory(3), trajectory(3))
    assert not np.array_equal(trajectory(3), trajectory(4))  # slips differ between seeds


def test_transition_matrix_rule_by_hand() -> None:
    env = _env()
    matrix = env.transition_matrix()
    assert matrix.shape == (48, 4, 48)
    assert np.all(matrix >= 0)
    np.testing.assert_allclose(matrix.sum(axis=2), 1.0)
    start = env.start_index  # (0, 2): left is the boundary, right is (1, 2)
    slip = 0.1 / 5  # ε spread over the current cell and its 4 neighbours
    expected_up = {(0, 3): 0.9 + slip, (0, 1): slip, (1, 2): slip, (0, 2): 2 * slip}  # stay + blocked left
    for cell, probability in expected_up.items():
        assert matrix[start, UP, _index(env, *cell)] == pytest.approx(probability)
    # Walls block: from (1, 2) moving right hits the box and stays; from (0, 2) left hits the boundary.
    beside_box = _index(env, 1, 2)
    assert matrix[beside_box, RIGHT, beside_box] == pytest.approx(0.9 + 2 * slip)  # commanded + slip stay + slip right
    assert matrix[start, LEFT, start] == pytest.approx(0.9 + 2 * slip)
    # No move ever enters a wall cell or jumps more than one cell.
    cells = env.free_cells()
    reachable = matrix.sum(axis=1) > 0
    jumps = np.abs(cells[:, None, :] - cells[None, :, :]).sum(axis=-1)
    assert np.all(jumps[reachable] <= 1)


def test_transition_matrix_matches_empirical_steps() -> None:
    env = _env()
    matrix = env.transition_matrix()
    samples = 3000
    env.reset(seed=123)
    for cell, action in (((0, 2), UP), ((1, 2), RIGHT), ((7, 7), RIGHT), ((6, 4), LEFT)):
        state = _index(env, *cell)
        counts = np.zeros(env.num_states)
        for _ in range(samples):
            env.reset(options={"start_state": env.cell_centres()[state]})  # keeps the seeded np_random
            observation, *_ = env.step(action)
            counts[env.state_index(observation["observation"])] += 1
        probability = matrix[state, action]
        tolerance = 5 * np.sqrt(probability * (1 - probability) / samples) + 1e-12
        assert np.all(np.abs(counts / samples - probability) <= tolerance), (cell, action)


def test_vectorised_reward_and_distance_match_loop() -> None:
    env = _env()
    rng = np.random.default_rng(1)
    achieved, desired = env.sample_goals(200, rng), env.sample_goals(200, rng)
    desired[:50] = achieved[:50]
    batched = env.compute_reward(achieved, desired, None)
    looped = [env.compute_reward(a, d, None) for a, d in zip(achieved, desired)]
    np.testing.assert_array_equal(batched, looped)
    assert set(np.unique(batched)) == {-1.0, 0.0}
    assert np.all(batched[:50] == 0.0)
    np.testing.assert_allclose(
        env.goal_distance(achieved, desired)["distance"], np.linalg.norm(achieved - desired, axis=1)
    )
    grid = env.compute_reward(achieved.reshape(20, 10, 2), desired.reshape(20, 10, 2), None)
    np.testing.assert_array_equal(grid.reshape(-1), batched)
    # Sampled goals are centres of free cells.
    assert np.all(env.state_index(achieved) >= 0)


def test_step_reward_and_success_info() -> None:
    env = _env()
    env.reset(seed=0, options={"start_state": np.array([3.5, 2.5])})  # the goal's upper neighbour
    rewards = []
    for _ in range(20):
        observation, reward, terminated, truncated, info = env.step(DOWN)
        rewards.append(reward)
        assert reward == (0.0 if info["is_success"] else -1.0)
        assert not terminated
    assert 0.0 in rewards


# --- tabular ODAC ------------------------------------------------------------------------------------


def _trained(iterations: int, seed: int = 0, task_id: str = TASK, **overrides) -> TabularODAC:
    method = TabularODAC(task_id, make_config(TabularODACConfig, overrides), seed=seed)
    method.train(iterations)
    return method


def _reference_iteration(state: dict, true_model: np.ndarray, goal: int, config: TabularODACConfig) -> dict:
    """One App. B.3 iteration written out per (s, a) with Python loops, to check the vectorised code."""
    model = (1 - config.model_mixing) * state["model"] + config.model_mixing * true_model
    q, log_policy = state["q"].copy(), state["log_policy"]
    policy = np.exp(log_policy)
    num_states, num_actions = q.shape
    p0, w = 1 - config.time_prior, config.entropy_weight
    value = np.array(
        [
            sum(policy[s, a] * (q[s, a] - w * (log_policy[s, a] + math.log(num_actions))) for a in range(num_actions))
            for s in range(num_states)
        ]
    )
    new_q = np.zeros_like(q)
    for s in range(num_states):
        for a in range(num_actions):
            log_likelihood = math.log(model[s, a, goal])
            expected_q = sum(
                model[s, a, t] * sum(policy[t, b] * q[t, b] for b in range(num_actions)) for t in range(num_states)
            )
            q0 = 1 / (1 + math.exp(-(expected_q - log_likelihood + math.log(p0 / (1 - p0)))))
            kl = q0 * math.log(q0 / p0) + (1 - q0) * math.log((1 - q0) / (1 - p0))
            reward = (1 - q0) * log_likelihood - kl
            new_q[s, a] = reward + q0 * sum(model[s, a, t] * value[t] for t in range(num_states))
    logits = new_q / w - math.log(num_actions)
    new_log_policy = logits - logsumexp(logits, axis=1, keepdims=True)
    return {"model": model, "q": new_q, "log_policy": new_log_policy}


def test_one_iteration_matches_loop_reference() -> None:
    method = _trained(7, seed=2)
    before = method.state_dict()
    env = _env()
    expected = _reference_iteration(before, env.transition_matrix(), env.goal_index, method.config)
    method.train(1)
    after = method.state_dict()
    for key in ("model", "q", "log_policy"):
        np.testing.assert_allclose(after[key], expected[key], rtol=1e-10, atol=1e-10, err_msg=key)
    assert after["iteration"] == 8


def test_model_mixing_closed_form_and_diagnostics() -> None:
    method = TabularODAC(TASK, TabularODACConfig(), seed=0)
    diagnostics = method.train(100)
    weight = 1 - 0.99**100
    assert diagnostics["model_true_weight"] == pytest.approx(weight)
    expected_model = (1 - weight) / 48 + weight * _env().transition_matrix()
    np.testing.assert_allclose(method.state_dict()["model"], expected_model, rtol=1e-12)
    assert 0 < diagnostics["q0_min"] <= diagnostics["q0_mean"] <= diagnostics["q0_max"] < 1
    assert 0 <= diagnostics["policy_entropy"] <= math.log(4)
    assert method.progress == 100
    assert method.train(0) == {} and method.progress == 100


def test_state_dict_round_trip_continues_bit_identically() -> None:
    uninterrupted = _trained(30, seed=5)
    checkpoint = copy.deepcopy(uninterrupted.state_dict())
    diagnostics = uninterrupted.train(40)

    resumed = TabularODAC(
        TASK, TabularODACConfig(), seed=999
    )  # a different seed: everything must come from the checkpoint
    resumed.load_state_dict(checkpoint)
    assert resumed.progress == 30
    assert resumed.train(40) == diagnostics
    final, expected = resumed.state_dict(), uninterrupted.state_dict()
    for key in ("q", "log_policy", "model"):
        np.testing.assert_array_equal(final[key], expected[key])
    assert final["rng"] == expected["rng"] and final["iteration"] == 70


def test_seeds_change_initial_tables() -> None:
    a, b = _trained(0, seed=0).state_dict(), _trained(0, seed=1).state_dict()
    assert not np.array_equal(a["q"], b["q"])
    np.testing.assert_array_equal(a["q"], _trained(0, seed=0).state_dict()["q"])


def test_bad_inputs_raise_clear_errors() -> None:
    with pytest.raises(ValueError, match="time_prior"):
        TabularODACConfig(time_prior=1.0)
    with pytest.raises(ValueError, match="unknown config key"):
        make_config(TabularODACConfig, {"entropy": 0.1})
    with pytest.raises(ValueError, match="Box2DGrid"):
        TabularODAC("CartPole-v1", TabularODACConfig(), seed=0)
    method = _trained(5)
    with pytest.raises(ValueError, match="missing"):
        method.load_state_dict({"q": np.zeros((48, 4))})
    reward = method.reward_function()
    centres = _env().cell_centres()
    with pytest.raises(ValueError, match="configured goal"):
        reward(centres[:2], np.zeros(2, dtype=np.int64), centres[:2])
    agent = method.agent()
    env = _env()
    observation, _ = env.reset(seed=0, options={"goal": centres[0]})
    with pytest.raises(ValueError, match="trained for the goal"):
        agent.reset(observation, 30)


def test_reward_function_is_a_snapshot() -> None:
    method = _trained(20)
    env = _env()
    centres = env.cell_centres()
    goals = np.tile(centres[env.goal_index], (len(centres), 1))
    actions = np.full(len(centres), RIGHT)
    reward = method.reward_function()
    before = reward(centres, actions, goals)
    method.train(10)
    np.testing.assert_array_equal(reward(centres, actions, goals), before)
    assert not np.array_equal(method.reward_function()(centres, actions, goals), before)


# --- evaluator ---------------------------------------------------------------------------------------


def test_protocol_cases_and_determinism() -> None:
    protocol = Box2DGridProtocol(TASK)
    cases = protocol.cases()
    assert cases["goals"].shape == (100, 2) and cases["start_states"].shape == (100, 2)
    np.testing.assert_allclose(cases["goals"], np.tile([3.5, 1.5], (100, 1)))
    assert len(np.unique(cases["episode_seeds"])) == 100
    assert protocol.content_hash() == Box2DGridProtocol(TASK).content_hash()
    assert protocol.content_hash() != Box2DGridProtocol(SMOKE).content_hash()
    assert Box2DGridProtocol(SMOKE).cases()["goals"].shape == (20, 2)
    with pytest.raises(ValueError, match="valid task ids"):
        Box2DGridProtocol("goalbench/FourRooms-v1")
    env = _env()
    distance = box2d_grid._shortest_path_to_goal(box2d_grid._neighbour_table(env), env.goal_index)
    assert distance[env.start_index] == 12  # around the box: the agent cannot go straight
    assert distance[env.goal_index] == 0 and np.all(np.isfinite(distance))

    method = _trained(15, seed=3)
    state = copy.deepcopy(method.state_dict())
    first, second = protocol.evaluate(method), protocol.evaluate(method)
    assert first.metrics == second.metrics
    for name, array in first.artifacts.items():
        np.testing.assert_array_equal(array, second.artifacts[name])
    after = method.state_dict()  # evaluation consumed nothing of the method
    assert after["rng"] == state["rng"] and np.array_equal(after["q"], state["q"])


def test_fig_2_1_untrained_vs_100_iterations() -> None:
    """What this implementation reproduces of Fig 2.1 (measured over seeds 0-4; thresholds keep a margin)."""
    protocol = Box2DGridProtocol(TASK)
    method = _trained(0, seed=1)
    start = protocol.evaluate(method)
    method.train(100)
    end = protocol.evaluate(method)

    # Untrained (uniform model): the derived reward is identical in every cell; the random policy fails.
    assert np.nanmax(start.artifacts["reward_map"]) - np.nanmin(start.artifacts["reward_map"]) < 1e-12
    assert start.metrics["success_final"] <= 0.2
    # C-2.1a: after 100 iterations the greedy agent reaches the goal (observed 0.95, the rest are last-step slips).
    assert end.metrics["success_final"] >= 0.85
    assert end.metrics["normalised_final_distance"] <= 0.1
    # C-2.1b: the derived reward is dense and ordered by distance; the sparse one is flat off the goal.
    assert end.metrics["reward_distance_rank_correlation"] >= 0.9  # observed 0.995
    assert end.metrics["sparse_reward_distance_rank_correlation"] <= 0.5  # observed 0.25
    assert end.metrics["sparse_reward_ascent_success"] <= 0.1  # only the goal's 3 neighbours (3/47)
    assert end.metrics["max_action_reward_ascent_success"] >= 0.95  # observed 1.0
    # The action-averaged map guides ascent from most but not all cells (observed 0.617: (6, 4) is a local
    # maximum), so it is not a monotone potential at iteration 100.
    assert 0.5 <= end.metrics["reward_ascent_success"] < 1.0
    reward_map, walls = end.artifacts["reward_map"], end.artifacts["wall_mask"]
    assert np.all(np.isnan(reward_map[walls])) and not np.any(np.isnan(reward_map[~walls]))
    assert np.nanargmax(reward_map) == np.ravel_multi_index((5, 7), (8, 8))  # [row, column] of the goal
    assert not np.allclose(start.artifacts["reward_map"][~walls], reward_map[~walls])
    np.testing.assert_array_equal(
        end.artifacts["sparse_reward_map"][~walls] == 0, reward_map[~walls] == reward_map[5, 7]
    )
    assert end.artifacts["start_cell"].tolist() == [0, 2] and end.artifacts["goal_cell"].tolist() == [7, 5]
