"""Meta-RL task families and the meta-evaluator (envs/meta_tasks.py, benchmark/meta.py; thesis §5.2): fixed, hashed
train/test splits, the toy point-direction task's batched reward, and adaptation to unseen test tasks scored so that an
agent that infers the task from its rewards beats one that cannot, without ever being shown the task."""

from __future__ import annotations

import goalbench.envs  # noqa: F401
import gymnasium as gym
import numpy as np
import pytest
from goalbench.benchmark.meta import AntDirectionProtocol, CheetahVelocityProtocol, PointDirectionProtocol, agent_view
from goalbench.envs.meta_tasks import (
    ANT_DIRECTIONS,
    CHEETAH_VELOCITIES,
    POINT_DIRECTIONS,
    STEP,
    TaskFamily,
    unit_directions,
)
from policies import AgentMethod, DirectionProbe, PolicyMethod, random_actions

POINT, POINT_SMOKE = "goalbench/PointDirection-v1", "goalbench/PointDirection-smoke-v1"


def test_a_family_splits_its_tasks_once_into_disjoint_fixed_train_and_test_sets():
    train, test = POINT_DIRECTIONS.tasks("train"), POINT_DIRECTIONS.tasks("test")
    assert train.shape == (100, 2) and test.shape == (20, 2)
    np.testing.assert_allclose(np.linalg.norm(train, axis=1), 1.0)
    assert not (train[:, None, :] == test[None, :, :]).all(axis=-1).any()
    again = TaskFamily("point_direction", unit_directions, 100, 20, POINT_DIRECTIONS.seed)
    np.testing.assert_array_equal(again.tasks("test"), test)
    assert again.content_hash() == POINT_DIRECTIONS.content_hash()
    other = TaskFamily("point_direction", unit_directions, 100, 20, POINT_DIRECTIONS.seed + 1)
    assert other.content_hash() != POINT_DIRECTIONS.content_hash()
    train[0] = 0.0  # a caller's copy: the family keeps its tasks
    assert np.linalg.norm(POINT_DIRECTIONS.tasks("train")[0]) == pytest.approx(1.0)
    with pytest.raises(
        ValueError, match=r"unknown task split 'validation' of point_direction; valid splits: \['train', 'test'\]"
    ):
        POINT_DIRECTIONS.tasks("validation")
    coarse = TaskFamily("coarse", lambda n, rng: rng.integers(0, 3, size=(n, 1)).astype(float), 10, 5, 0)
    with pytest.raises(
        ValueError, match=r"task family coarse: test task 0 \[.*\] is train task \d+: the splits overlap"
    ):
        coarse.tasks("test")  # three distinct targets cannot make 15 distinct tasks


def test_the_point_moves_by_its_velocity_and_is_rewarded_along_the_hidden_direction():
    env = gym.make(POINT)
    direction = POINT_DIRECTIONS.tasks("test")[3]
    observation, _ = env.reset(seed=0, options={"goal": direction})
    task = env.unwrapped
    np.testing.assert_array_equal(observation["observation"], [0.0])  # the clock, not the position
    np.testing.assert_array_equal(task.evaluation_state()["xy"], [0.0, 0.0])
    observation, reward, *_ = env.step(np.array([1.0, 1.0]))  # scaled into the unit disc
    np.testing.assert_allclose(observation["achieved_goal"], [2**-0.5, 2**-0.5])
    np.testing.assert_allclose(task.evaluation_state()["xy"], STEP * observation["achieved_goal"])
    np.testing.assert_allclose(observation["observation"], [1 / 50])
    assert reward == pytest.approx(float(observation["achieved_goal"] @ direction))
    velocities = np.random.default_rng(0).normal(size=(4, 7, 2))
    np.testing.assert_allclose(task.compute_reward(velocities, direction, None), velocities @ direction)
    training = task.sample_goals(50, np.random.default_rng(0))  # training draws come from the train split only
    assert (training[:, None, :] == POINT_DIRECTIONS.tasks("train")[None]).all(axis=-1).any(axis=1).all()
    with pytest.raises(ValueError, match="unit 2-D direction"):
        env.reset(options={"goal": np.array([2.0, 0.0])})
    with pytest.raises(ValueError, match="2 finite numbers"):
        env.step(np.array([np.nan, 0.0]))
    env.close()


def test_the_agent_sees_no_task_parameter_and_the_last_reward():
    view = agent_view({"observation": np.zeros(2), "achieved_goal": np.ones(2), "desired_goal": np.ones(2)}, -0.5)
    assert sorted(view) == ["achieved_goal", "observation", "previous_reward"]
    np.testing.assert_array_equal(view["previous_reward"], [-0.5])


def test_the_meta_evaluator_scores_an_agent_that_adapts_above_ones_that_cannot():
    protocol = PointDirectionProtocol(POINT)
    protocol.verify()
    agents: list[DirectionProbe] = []

    def fresh_probe() -> DirectionProbe:
        agents.append(DirectionProbe())
        return agents[-1]

    adaptive = protocol.evaluate(AgentMethod(fresh_probe))
    assert len(agents) == 20 and all(agent.episodes == 3 for agent in agents)  # a fresh context per test task
    fixed = protocol.evaluate(PolicyMethod(lambda observation: np.array([1.0, 0.0]))).metrics
    random = protocol.evaluate(PolicyMethod(random_actions(2, seed=0))).metrics
    horizon = 50
    assert adaptive.metrics["post_adaptation_return"] > 0.99 * horizon  # v = d once d is known
    assert adaptive.metrics["first_episode_return"] < 0.8 * horizon  # probing costs the first episode
    assert (
        abs(fixed["post_adaptation_return"]) < 0.4 * horizon and abs(random["post_adaptation_return"]) < 0.2 * horizon
    )
    assert adaptive.artifacts["per_task/returns"].shape == (20, 3)
    xy = adaptive.artifacts["xy_trajectories"]
    assert xy.shape == (20, 3, horizon + 1, 2)
    np.testing.assert_allclose(xy[:, -1, -1] / (STEP * horizon), protocol.cases()["tasks"], atol=1e-6)


def test_the_smoke_evaluator_adapts_to_fewer_tasks_on_shorter_episodes():
    protocol = PointDirectionProtocol(POINT_SMOKE)
    protocol.verify()
    result = protocol.evaluate(AgentMethod(DirectionProbe))
    assert result.artifacts["per_task/returns"].shape == (5, 3)
    assert result.metrics["post_adaptation_return"] > 0.99 * 10


CHEETAH, CHEETAH_SMOKE = "goalbench/CheetahVelocity-v1", "goalbench/CheetahVelocity-smoke-v1"


def test_cheetah_velocity_has_the_thesis_s_20_d_state_and_split_and_never_ends_at_its_target():
    train, test = CHEETAH_VELOCITIES.tasks("train"), CHEETAH_VELOCITIES.tasks("test")
    assert train.shape == (100, 1) and test.shape == (30, 1)  # Table E.5
    assert 0.0 <= min(train.min(), test.min()) and max(train.max(), test.max()) <= 3.0
    env = gym.make(CHEETAH)
    assert gym.spec(CHEETAH).max_episode_steps == 200
    observation, _ = env.reset(seed=1, options={"goal": np.array([0.0])})
    assert observation["observation"].shape == (20,)
    task = env.unwrapped
    np.testing.assert_allclose(observation["observation"][-3:], task.data.subtree_com[0])  # the centre of mass
    steps = 0
    for _ in range(200):  # standing still at a target of 0 m/s: at the target often, yet the episode runs on
        observation, reward, terminated, truncated, _ = env.step(np.zeros(6))
        assert reward == pytest.approx(-abs(observation["achieved_goal"][0]))
        assert not terminated
        steps += 1
    assert truncated and steps == 200
    velocities = np.random.default_rng(0).normal(size=(5, 1))
    np.testing.assert_allclose(
        task.compute_reward(velocities, np.full((5, 1), 2.0), None), -np.abs(velocities[:, 0] - 2)
    )
    with pytest.raises(ValueError, match=r"outside the task's goal box \[0\.\.3\]"):
        env.reset(options={"goal": np.array([4.0])})
    env.close()


def test_cheetah_meta_evaluator_scores_standing_still_as_minus_the_targets():
    protocol = CheetahVelocityProtocol(CHEETAH_SMOKE)
    protocol.verify()
    result = protocol.evaluate(PolicyMethod(lambda observation: np.zeros(6)))
    targets = protocol.cases()["tasks"][:, 0]
    assert result.artifacts["per_task/returns"].shape == (3, 3)
    # About −20 · v* per episode (the reset noise's small velocities aside), averaged over the 3 test targets.
    assert result.metrics["post_adaptation_return"] == pytest.approx(-20 * targets.mean(), abs=0.1 * 20)


ANT, ANT_SMOKE = "goalbench/AntDirection-v1", "goalbench/AntDirection-smoke-v1"


def test_ant_direction_rewards_the_xy_velocity_along_the_hidden_direction_on_the_thesis_s_20_d_state():
    assert ANT_DIRECTIONS.tasks("train").shape == (100, 2) and ANT_DIRECTIONS.tasks("test").shape == (20, 2)
    env = gym.make(ANT)
    direction = ANT_DIRECTIONS.tasks("test")[0]
    observation, _ = env.reset(seed=2, options={"goal": direction})
    task = env.unwrapped
    assert observation["observation"].shape == (20,)
    np.testing.assert_array_equal(observation["observation"][:4], task.data.qpos[3:7])  # the quaternion, no position
    start = task.evaluation_state()["xy"]
    rng, total = np.random.default_rng(0), 0.0
    for _ in range(50):
        observation, reward, terminated, _, _ = env.step(rng.uniform(-1, 1, 8))
        assert reward == pytest.approx(float(observation["achieved_goal"] @ direction)) and not terminated
        total += reward
    # The velocities are displacements over 0.05 s: their sum along d is the distance travelled along d over 0.05.
    travelled = task.evaluation_state()["xy"] - start
    assert total == pytest.approx(float(travelled @ direction) / 0.05, rel=1e-9, abs=1e-9)
    with pytest.raises(ValueError, match="unit 2-D direction"):
        env.reset(options={"goal": np.array([0.5, 0.5])})
    env.close()


def test_ant_meta_evaluator_keeps_every_episode_s_trajectory():
    protocol = AntDirectionProtocol(ANT_SMOKE)
    protocol.verify()
    result = protocol.evaluate(PolicyMethod(random_actions(8, seed=0)))
    xy = result.artifacts["xy_trajectories"]
    assert xy.shape == (3, 3, 21, 2)  # test tasks × adaptation episodes × (steps + 1) × XY: Fig 5.11
    directions = protocol.cases()["tasks"]
    along = np.einsum("tk,tk->t", xy[:, -1, -1] - xy[:, -1, 0], directions) / 0.05
    np.testing.assert_allclose(result.artifacts["per_task/post_adaptation_return"], along, rtol=1e-9, atol=1e-9)


class Recorder:
    """An agent that keeps every view the meta-evaluator shows it, acting along +x."""

    def __init__(self) -> None:
        self.resets: list[dict[str, np.ndarray]] = []
        self.steps: list[dict[str, np.ndarray]] = []

    def reset(self, observation: dict[str, np.ndarray], horizon: int) -> None:
        self.resets.append(observation)

    def act(self, observation: dict[str, np.ndarray]) -> np.ndarray:
        self.steps.append(observation)
        return np.array([1.0, 0.0])


def test_a_reset_shows_how_the_previous_episode_of_the_task_ended():
    protocol = PointDirectionProtocol(POINT_SMOKE)
    recorders: list[Recorder] = []

    def fresh() -> Recorder:
        recorders.append(Recorder())
        return recorders[-1]

    protocol.evaluate(AgentMethod(fresh))
    first, direction = recorders[0], protocol.cases()["tasks"][0]
    assert "previous_final_observation" not in first.resets[0] and first.resets[0]["previous_reward"][0] == 0.0
    for episode in (1, 2):  # the last step's reward (+x along d) and the state it reached (the clock at its end)
        np.testing.assert_allclose(first.resets[episode]["previous_reward"], [direction[0]])
        np.testing.assert_allclose(first.resets[episode]["previous_final_observation"], [1.0])
