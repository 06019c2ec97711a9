"""The model-based baseline of Fig 4.2 (baselines/model_based.py): its dynamics model learns, its random-shooting MPC
beats random actions by a measured margin, the shooting is batched, and its reward is the task's own.

The resume contract (checkpoint, reload, continue bit for bit) is tests/test_resume_contract.py's "model-based" case.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch
from goalbench.baselines.core.networks import adam
from goalbench.baselines.model_based import (
    DynamicsModel,
    ModelBased,
    ModelBasedConfig,
    RandomShootingPlanner,
    task_state_reward,
)
from goalbench.benchmark.interfaces import make_config
from goalbench.benchmark.registry import protocol_for
from goalbench.envs.pusher_3dof import shaped_reward

REACHER = "goalbench/Reacher7Dof-smoke-v1"  # horizon 25
ANT = "goalbench/AntGoalPosition-smoke-v1"  # horizon 15
SMALL = {"hidden_sizes": [64, 64], "num_sequences": 256, "planning_horizon": 10, "buffer_capacity": 20_000}


def random_transitions(task_id: str, episodes: int, seed: int) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """(s, a, s′) rows of ``episodes`` uniform-random-action episodes, float32."""
    env = gym.make(task_id)
    space = env.action_space
    assert isinstance(space, gym.spaces.Box)
    rng = np.random.default_rng(seed)
    rows: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
    for episode in range(episodes):
        observation, _ = env.reset(seed=seed * 1_000 + episode)
        done = False
        while not done:
            action = rng.uniform(space.low, space.high)
            next_observation, _, terminated, truncated, _ = env.step(action)
            rows.append((observation["observation"], action, next_observation["observation"]))
            observation, done = next_observation, terminated or truncated
    env.close()
    states, actions, next_states = (torch.as_tensor(np.array(column), dtype=torch.float32) for column in zip(*rows))
    return states, actions, next_states


def test_one_step_prediction_error_falls_well_below_a_constant_state_predictor():
    states, actions, next_states = random_transitions(ANT, episodes=20, seed=0)
    test_states, test_actions, test_next = random_transitions(ANT, episodes=10, seed=1)
    model = DynamicsModel(
        states.shape[1],
        actions.shape[1],
        (64, 64),
        generator=torch.Generator().manual_seed(0),
        device=torch.device("cpu"),
    )
    model.set_statistics(states.numpy(), actions.numpy(), (next_states - states).numpy())
    optimizer, rng = adam(model.parameters(), 1e-3), np.random.default_rng(0)
    for _ in range(1_000):
        rows = rng.integers(len(states), size=128)
        loss = model.loss(states[rows], actions[rows], next_states[rows])
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
    with torch.no_grad():
        model_error = (model(test_states, test_actions) - test_next).square().sum(dim=1).mean().item()
    constant_error = (test_states - test_next).square().sum(dim=1).mean().item()
    # Measured: 0.25 of the constant predictor's squared error on held-out episodes (12.9 vs 52.6).
    assert model_error < 0.4 * constant_error, (model_error, constant_error)


def test_mpc_with_the_trained_model_beats_random_actions():
    method = ModelBased(REACHER, make_config(ModelBasedConfig, SMALL), seed=0)
    random_phase = method.train(20 * method.horizon)  # the 20 random normalisation episodes
    assert method.planning and np.isnan(method.last_loss)
    assert "model_loss" not in random_phase  # no loss yet: absent, not a NaN the harness would call divergence
    diagnostics = method.train(20 * method.horizon)  # 20 planned episodes, one model step per env step
    assert np.isfinite(diagnostics["model_loss"])
    protocol = protocol_for(REACHER)
    planned = protocol.evaluate(method).metrics

    class RandomActions:
        def agent(self):
            rng = np.random.default_rng(0)
            low, high = method.action_low, method.action_high

            class Agent:
                def reset(self, observation, horizon):
                    pass

                def act(self, observation):
                    return rng.uniform(low, high)

            return Agent()

    random = protocol.evaluate(RandomActions()).metrics
    # Measured on the evaluator's 50 goals: final tip distance 0.407 m, closest 0.364 m, against random's 0.842 m
    # (neither within the 5 cm success radius: the small planner gets about halfway).
    assert planned["final_distance"] < 0.6 * random["final_distance"], (planned, random)
    assert planned["min_distance"] < 0.6 * random["min_distance"], (planned, random)
    method.close()


def test_shooting_is_one_batched_model_call_per_predicted_step_and_acts_with_the_best_first_action():
    calls: list[tuple[int, ...]] = []

    def integrator(states: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        calls.append(tuple(states.shape))
        return states + actions

    def reward(states: np.ndarray, goal: np.ndarray) -> np.ndarray:
        return -np.abs(states - goal).sum(axis=-1)

    planner = RandomShootingPlanner(
        integrator, reward, np.array([-1.0]), np.array([1.0]), num_sequences=512, horizon=4, device=torch.device("cpu")
    )
    generator = torch.Generator().manual_seed(0)
    draws = torch.Generator().manual_seed(0)  # the same stream, to see which sequences the planner drew
    action = planner.plan(np.zeros(1), np.array([0.5]), generator)
    assert calls == [(512, 1)] * 4  # one call per predicted step, all 512 sequences in it
    sequences = (-1.0 + 2.0 * torch.rand((4, 512, 1), generator=draws)).numpy()
    returns = -np.abs(np.cumsum(sequences, axis=0) - 0.5).sum(axis=(0, 2))
    np.testing.assert_array_equal(action, sequences[0, np.argmax(returns)].astype(np.float64))


def test_single_step_planning_picks_the_action_closest_to_the_goal():
    planner = RandomShootingPlanner(
        lambda states, actions: states + actions,
        lambda states, goal: -np.abs(states - goal).sum(axis=-1),
        np.array([-1.0, -1.0]),
        np.array([1.0, 1.0]),
        num_sequences=4_096,
        horizon=1,
        device=torch.device("cpu"),
    )
    action = planner.plan(np.zeros(2), np.array([0.5, -0.25]), torch.Generator().manual_seed(0))
    np.testing.assert_allclose(action, [0.5, -0.25], atol=0.05)


def test_the_planner_reward_is_the_task_reward_on_the_goal_dimensions_of_states():
    task = gym.make("goalbench/Pusher3Dof-smoke-v1").unwrapped
    reward = task_state_reward(task)
    states = np.random.default_rng(0).uniform(-1.0, 1.0, size=(15, 32, 10))  # (H, K, state)
    goal = np.array([0.7, 0.1, 0.7, 0.1])
    expected = shaped_reward(states[..., 6:10], np.broadcast_to(goal, (15, 32, 4)))  # hand XY, puck XY
    np.testing.assert_allclose(reward(states, goal), expected)
    # A task whose achieved goal is its observation (the point mass): the whole state; else named dimensions only.
    point_reward = task_state_reward(gym.make("goalbench/Box2D-smoke-v1").unwrapped)
    np.testing.assert_allclose(
        point_reward(states[..., :2], goal[:2]), -np.linalg.norm(states[..., :2] - goal[:2], axis=-1)
    )
    with pytest.raises(ValueError, match="names none and its achieved goal"):
        task_state_reward(gym.make("goalbench/AntLabyrinth-smoke-v1").unwrapped)


@pytest.mark.parametrize(
    ("override", "message"),
    [
        ({"num_sequences": 0}, r"num_sequences must be a positive integer \(at least 1\), got 0"),
        ({"planning_horizon": -3}, r"planning_horizon must be a positive integer \(at least 1\), got -3"),
        ({"statistics_episodes": 0}, "statistics_episodes must be a positive integer"),
        ({"learning_rate": 0.0}, "learning_rate must be positive"),
    ],
)
def test_bad_settings_are_named_with_the_valid_range(override, message):
    with pytest.raises(ValueError, match=message):
        make_config(ModelBasedConfig, override)
