"""Fetch Reach (Fig C.4): the inner env's goals, pinned goals, the evaluator against scripted policies; HER's dense
reward; the Fig C.4 spec's settings."""

from __future__ import annotations

import goalbench.envs  # noqa: F401
import gymnasium as gym
import numpy as np
import pytest
from goalbench.baselines.her import HER, HERConfig
from goalbench.benchmark.fetch_reach import FetchReachProtocol
from goalbench.benchmark.interfaces import make_config
from goalbench.replication.runner import plan_runs
from goalbench.replication.spec import load_specs
from policies import PolicyMethod, random_actions

TASK = "goalbench/FetchReach-v1"


def greedy(observation: dict[str, np.ndarray]) -> np.ndarray:
    """Scripted: move the gripper straight at the goal (5 cm per unit action)."""
    step = (observation["desired_goal"] - observation["achieved_goal"]) / 0.05
    return np.r_[np.clip(step, -1.0, 1.0), 0.0]


def test_goals_are_the_inner_envs_cube_and_a_pinned_goal_replaces_the_drawn_one():
    env = gym.make(TASK).unwrapped
    observation, _ = env.reset(seed=0)
    centre = env.region_centre
    goals = env.sample_goals(1000, np.random.default_rng(0))
    assert np.abs(goals - centre).max() <= 0.15 and np.abs(goals - centre).max() > 0.14
    np.testing.assert_allclose(observation["achieved_goal"], centre, atol=0.01)  # the gripper starts at the centre
    pinned = centre + np.array([0.1, -0.1, 0.05])
    observation, _ = env.reset(seed=1, options={"goal": pinned})
    np.testing.assert_array_equal(observation["desired_goal"], pinned)
    assert env.compute_reward(pinned, pinned, {}) == 0.0 and env.compute_reward(centre, pinned, {}) == -1.0
    with pytest.raises(ValueError, match="outside the goal cube"):
        env.reset(options={"goal": centre + np.array([0.2, 0.0, 0.0])})
    with pytest.raises(ValueError, match="no 'start_state' option"):
        env.reset(options={"start_state": centre})


def test_evaluator_separates_a_scripted_reacher_from_random_actions():
    protocol = FetchReachProtocol("goalbench/FetchReach-smoke-v1")
    protocol.verify()
    reached = protocol.evaluate(PolicyMethod(greedy)).metrics
    wandering = protocol.evaluate(PolicyMethod(random_actions(4, seed=0))).metrics
    assert reached["success_final"] == 1.0 and reached["final_distance"] < 0.02
    assert wandering["success_final"] <= 0.3 and wandering["final_distance"] > 0.1


def test_her_dense_reward_is_the_negative_distance_and_refuses_a_threshold():
    config = make_config(HERConfig, {"reward": "dense", "learner": "ddpg", "warmup_steps": 10, "buffer_capacity": 500})
    method = HER("goalbench/FetchReach-smoke-v1", config, seed=0)
    method.train(20)
    batch = method.buffer.sample(64, method.rng)
    np.testing.assert_allclose(
        batch.reward, -np.linalg.norm(batch.next_achieved_goal - batch.desired_goal, axis=1), rtol=1e-5
    )
    with pytest.raises(ValueError, match="dense reward has none"):
        make_config(HERConfig, {"reward": "dense", "success_threshold": 0.05})


def test_fig_c4_variants_get_baselines_her_settings_and_their_update_rates():
    units = plan_runs(load_specs()["fig-c.4"], "quick", 1)
    configs = {(unit.variant, unit.task): unit.config for unit in units}
    assert len(configs) == 24  # 8 variants on Fetch Reach, Push and Pick and Place
    ours = configs[("ours-sparse-256", "goalbench/FetchPush-v1")]
    assert ours["updates_per_step"] == pytest.approx(256 / 50) and ours["learner"] == "ddpg"
    assert (ours["relabel"]["future"], ours["relabel"]["env"]) == (0.4, 0.5)
    assert ours["ddpg"]["hidden_sizes"] == (256, 256, 256) and ours["ddpg"]["batch_size"] == 256
    assert ours["ddpg"]["action_l2"] == 1.0 and ours["ddpg"]["normalise_inputs"]
    her = configs[("her-dense-64", "goalbench/FetchReach-v1")]
    assert her["relabel"]["future"] == pytest.approx(0.8) and her["reward"] == "dense"
    assert her["updates_per_step"] == pytest.approx(64 / 50)


def test_ddpg_action_l2_penalises_the_actors_actions_in_half_ranges():
    import torch
    from goalbench.baselines.core.ddpg import DDPG, DDPGConfig
    from goalbench.baselines.core.replay import TensorBatch

    def learner(l2: float) -> DDPG:
        return DDPG(
            3,
            2,
            [-2.0, -2.0],
            [2.0, 2.0],
            DDPGConfig(hidden_sizes=(8,), action_l2=l2),
            generator=torch.Generator().manual_seed(0),
        )

    generator = torch.Generator().manual_seed(1)
    rand = lambda *shape: torch.randn(*shape, generator=generator)
    batch = TensorBatch(
        observation=rand(5, 3),
        achieved_goal=rand(5, 2),
        desired_goal=rand(5, 2),
        action=rand(5, 2),
        reward=rand(5),
        next_observation=rand(5, 3),
        next_achieved_goal=rand(5, 2),
        terminal=torch.zeros(5),
        strategy=torch.zeros(5, dtype=torch.int64),
    )
    plain, penalised = learner(0.0), learner(0.5)
    with torch.no_grad():
        actions = plain.actor(batch.observation, batch.desired_goal)
    expected = 0.5 * (actions / 2.0).square().mean().item()
    difference = penalised.update(batch)["actor_loss"] - plain.update(batch)["actor_loss"]
    assert difference == pytest.approx(expected, rel=1e-5)
