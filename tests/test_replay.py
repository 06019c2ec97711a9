"""The goal-relabelling episode replay buffer: storage, FIFO, relabelling sources and fractions, rewards,
checkpoints and memory.

Most tests use a fake task whose stored values name their origin: in episode ``e`` the state at step ``t``
has ``observation = achieved_goal = (e, t)`` and the episode's goal is ``(e + 0.5, -1)``; env goals have
first coordinate 1000 + ..., sampler goals -1000 - ..., so every relabelled goal shows where it came from.
"""

from __future__ import annotations

import goalbench.envs  # noqa: F401  (registers the task ids)
import gymnasium as gym
import numpy as np
import pytest
import torch
from goalbench.baselines.core.replay import Batch, EpisodeReplayBuffer, RelabelConfig, Strategy

ENV_MARK, SAMPLER_MARK = 1000.0, -1000.0


class FakeTask:
    """A GoalTask-like object: reward −distance, never terminates, marked env goals."""

    def compute_reward(self, achieved_goal, desired_goal, info):
        return -np.linalg.norm(np.asarray(achieved_goal, dtype=np.float64) - desired_goal, axis=-1)

    def compute_terminated(self, achieved_goal, desired_goal, info):
        return np.zeros(np.shape(achieved_goal)[:-1], dtype=bool)

    def sample_goals(self, n, rng):
        return np.stack([ENV_MARK + rng.random(n), rng.random(n)], axis=1)


def sampler_goals(n: int, rng: np.random.Generator) -> np.ndarray:
    return np.stack([SAMPLER_MARK - rng.random(n), rng.random(n)], axis=1)


def episode(index: int, steps: int) -> tuple[dict[str, np.ndarray], np.ndarray]:
    states = np.stack([np.full(steps + 1, float(index)), np.arange(steps + 1, dtype=float)], axis=1)
    goals = np.tile([index + 0.5, -1.0], (steps + 1, 1))
    actions = np.stack([np.full(steps, float(index)), np.arange(steps, dtype=float)], axis=1)
    return {"observation": states, "achieved_goal": states.copy(), "desired_goal": goals}, actions


def make_buffer(relabel: RelabelConfig, lengths=(5, 1, 8, 3, 8), capacity: int = 80) -> EpisodeReplayBuffer:
    buffer = EpisodeReplayBuffer(
        FakeTask(), capacity=capacity, max_episode_steps=8, observation_dim=2, goal_dim=2, action_dim=2, relabel=relabel
    )
    for index, steps in enumerate(lengths):
        buffer.add_episode(*episode(index, steps))
    return buffer


def lengths_of(buffer: EpisodeReplayBuffer) -> dict[int, int]:
    return {
        int(e): int(t) for e, t in zip(buffer.state_dict()["observations"][:, 0, 0], buffer.state_dict()["lengths"])
    }


MIXTURE = RelabelConfig(future=0.3, final=0.1, episode=0.1, buffer=0.1, env=0.1, sampler=0.1)


def test_fractions_match_the_config_statistically():
    buffer = make_buffer(MIXTURE)
    batch = buffer.sample(20_000, np.random.default_rng(0), goal_sampler=sampler_goals)
    expected = {
        Strategy.ORIGINAL: 0.2,
        Strategy.FUTURE: 0.3,
        Strategy.FINAL: 0.1,
        Strategy.EPISODE: 0.1,
        Strategy.BUFFER: 0.1,
        Strategy.ENV: 0.1,
        Strategy.SAMPLER: 0.1,
    }
    n = len(batch.strategy)
    for strategy, fraction in expected.items():
        observed = np.mean(batch.strategy == strategy)
        standard_error = np.sqrt(fraction * (1 - fraction) / n)
        assert abs(observed - fraction) < 4 * standard_error, (strategy.name, observed, fraction)


def test_her_k_gives_future_fraction_k_over_k_plus_one():
    assert RelabelConfig.her(4) == RelabelConfig(future=0.8)
    assert RelabelConfig.her(0) == RelabelConfig()
    batch = make_buffer(RelabelConfig.her(4)).sample(20_000, np.random.default_rng(1))
    assert abs(np.mean(batch.strategy == Strategy.FUTURE) - 0.8) < 4 * np.sqrt(0.8 * 0.2 / 20_000)
    assert set(np.unique(batch.strategy)) == {Strategy.ORIGINAL, Strategy.FUTURE}


def test_every_goal_comes_from_its_labelled_source():
    buffer = make_buffer(MIXTURE)
    lengths = lengths_of(buffer)
    batch = buffer.sample(20_000, np.random.default_rng(2), goal_sampler=sampler_goals)
    episode_id, step = batch.observation[:, 0], batch.observation[:, 1]
    length = np.array([lengths[int(e)] for e in episode_id])
    goal, code = batch.desired_goal, batch.strategy

    rows = code == Strategy.ORIGINAL
    np.testing.assert_array_equal(goal[rows], np.stack([episode_id[rows] + 0.5, -np.ones(rows.sum())], axis=1))
    rows = code == Strategy.FUTURE  # a strictly later state of the same episode: t' in (t, T]
    assert np.all(goal[rows, 0] == episode_id[rows])
    assert np.all((goal[rows, 1] > step[rows]) & (goal[rows, 1] <= length[rows]))
    rows = code == Strategy.FINAL
    np.testing.assert_array_equal(goal[rows], np.stack([episode_id[rows], length[rows]], axis=1))
    rows = code == Strategy.EPISODE
    assert np.all(goal[rows, 0] == episode_id[rows])
    assert np.all((goal[rows, 1] >= 0) & (goal[rows, 1] <= length[rows]))
    assert set(goal[rows, 1]) == set(range(9))  # the initial state and the final one both occur
    rows = code == Strategy.BUFFER  # a stored next achieved goal of any episode
    stored = {(e, t) for e, steps in lengths.items() for t in range(1, steps + 1)}
    drawn = {tuple(int(x) for x in g) for g in goal[rows]}
    assert drawn == stored  # every stored next state is drawn, and nothing else
    assert np.mean(goal[rows, 0] != episode_id[rows]) > 0.5
    rows = code == Strategy.ENV
    assert np.all((goal[rows, 0] >= ENV_MARK) & (goal[rows, 0] < ENV_MARK + 1))
    rows = code == Strategy.SAMPLER
    assert np.all((goal[rows, 0] <= SAMPLER_MARK) & (goal[rows, 0] > SAMPLER_MARK - 1))


def test_future_is_uniform_over_later_states_including_the_next():
    buffer = make_buffer(RelabelConfig(future=1.0), lengths=(4,))
    batch = buffer.sample(20_000, np.random.default_rng(3))
    first = batch.observation[:, 1] == 0  # from s_0 the later states are s_1 .. s_4
    counts = np.bincount(batch.desired_goal[first, 1].astype(int), minlength=5)
    assert counts[0] == 0
    share = counts[1:] / first.sum()
    assert np.all(np.abs(share - 0.25) < 4 * np.sqrt(0.25 * 0.75 / first.sum()))
    last = batch.observation[:, 1] == 3  # the last transition can only use the final state
    assert np.all(batch.desired_goal[last, 1] == 4)


def test_transitions_are_uniform_and_consistent():
    buffer = make_buffer(RelabelConfig(), lengths=(1, 8))
    batch = buffer.sample(20_000, np.random.default_rng(4))
    share_long = np.mean(batch.observation[:, 0] == 1)  # 8 of the 9 stored transitions
    assert abs(share_long - 8 / 9) < 4 * np.sqrt(8 / 9 * 1 / 9 / 20_000)
    np.testing.assert_array_equal(batch.action, batch.observation)  # action t of episode e is (e, t)
    np.testing.assert_array_equal(batch.next_observation, batch.observation + [0.0, 1.0])
    np.testing.assert_array_equal(batch.next_achieved_goal, batch.next_observation)
    np.testing.assert_array_equal(batch.achieved_goal, batch.observation)
    assert all(
        getattr(batch, name).dtype == np.float32
        for name in ("observation", "desired_goal", "action", "reward", "next_observation", "terminal")
    )
    assert batch.strategy.dtype == np.int64


def test_vectorised_rewards_match_a_per_sample_loop_on_four_rooms():
    task = gym.make("goalbench/FourRooms-v1").unwrapped
    buffer = EpisodeReplayBuffer.for_task(task, capacity=1000, relabel=MIXTURE)
    rng = np.random.default_rng(5)
    for _ in range(4):
        observation, _ = task.reset(seed=int(rng.integers(1 << 30)))
        states = [observation]
        actions = task.sample_goals(task.max_episode_steps, rng)
        for action in actions:
            states.append(task.step(action)[0])
        buffer.add_episode({key: np.stack([s[key] for s in states]) for key in states[0]}, actions)
    prior = lambda n, generator: task.sample_goals(n, generator)  # noqa: E731
    batch = buffer.sample(512, rng, goal_sampler=prior)
    reference = [task.compute_reward(batch.next_achieved_goal[i], batch.desired_goal[i], {}) for i in range(512)]
    np.testing.assert_allclose(batch.reward, np.array(reference, dtype=np.float32), rtol=0, atol=0)
    assert np.all(batch.reward <= 0) and np.any(batch.reward < 0)
    np.testing.assert_array_equal(batch.terminal, np.zeros(512, dtype=np.float32))
    assert len(np.unique(batch.strategy)) == len(Strategy)


def test_fifo_overwrites_the_oldest_episode():
    buffer = make_buffer(RelabelConfig(), lengths=(8, 8, 8), capacity=3 * 8 + 7)  # room for 3 episodes
    assert buffer.num_slots == 3 and len(buffer) == 24
    buffer.add_episode(*episode(3, 2))  # replaces episode 0
    buffer.add_episode(*episode(4, 5))  # replaces episode 1
    assert lengths_of(buffer) == {3: 2, 4: 5, 2: 8}
    assert len(buffer) == 15 and buffer.num_episodes == 3 and buffer.episodes_added == 5
    batch = buffer.sample(5000, np.random.default_rng(6))
    assert set(np.unique(batch.observation[:, 0])) == {2.0, 3.0, 4.0}
    short = batch.observation[:, 0] == 3  # the stale rows of episode 0 behind it are never sampled
    assert set(np.unique(batch.observation[short, 1])) == {0.0, 1.0}
    assert np.all(buffer.state_dict()["observations"][0, 3:] == 0)


@pytest.mark.parametrize("lengths", [(5, 1, 8), (8, 8, 8, 6)])  # partly full, and wrapped around to slot 0
def test_latest_episode_samples_only_the_episode_added_last_relabelled(lengths):
    buffer = make_buffer(RelabelConfig(future=0.5, env=0.2), lengths=lengths, capacity=3 * 8)
    latest, steps = len(lengths) - 1, lengths[-1]
    batch = buffer.sample(5000, np.random.default_rng(7), latest_episode=True)
    assert np.all(batch.observation[:, 0] == latest)
    assert set(np.unique(batch.observation[:, 1])) == set(range(steps))  # uniform over its steps
    future = batch.strategy == Strategy.FUTURE
    assert np.all(batch.desired_goal[future, 0] == latest) and np.all(batch.desired_goal[future, 1] >= 1)
    assert np.all(batch.desired_goal[batch.strategy == Strategy.ENV, 0] >= ENV_MARK)
    expected_reward = FakeTask().compute_reward(batch.next_achieved_goal, batch.desired_goal, {})
    np.testing.assert_allclose(batch.reward, expected_reward, rtol=1e-6)


@pytest.mark.parametrize("lengths", [(5, 1, 8), (5, 1, 8, 3, 8, 2, 7)])  # partly full, and wrapped around
def test_state_dict_round_trip_gives_identical_samples(lengths):
    buffer = make_buffer(MIXTURE, lengths=lengths, capacity=40)
    state = buffer.state_dict()
    restored = make_buffer(MIXTURE, lengths=(8, 8, 8, 8, 8), capacity=40)  # a used buffer: loading replaces all
    restored.load_state_dict(state)
    buffer.add_episode(*episode(10, 6))  # the checkpoint is a copy: later writes do not change it
    restored.add_episode(*episode(10, 6))  # and the write pointer continues where it was
    first, second = np.random.default_rng(7), np.random.default_rng(7)
    for _ in range(3):
        a = buffer.sample(64, first, goal_sampler=sampler_goals)
        b = restored.sample(64, second, goal_sampler=sampler_goals)
        for name in Batch.__dataclass_fields__:
            np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    assert len(restored) == len(buffer) and restored.episodes_added == buffer.episodes_added
    for key, value in buffer.state_dict().items():
        np.testing.assert_array_equal(value, restored.state_dict()[key])


def test_load_state_dict_rejects_another_layout():
    state = make_buffer(RelabelConfig()).state_dict()
    other = EpisodeReplayBuffer(
        FakeTask(),
        capacity=80,
        max_episode_steps=8,
        observation_dim=3,
        goal_dim=2,
        action_dim=2,
        relabel=RelabelConfig(),
    )
    with pytest.raises(ValueError, match="layout"):
        other.load_state_dict(state)
    state["lengths"] = state["lengths"][:-1]
    with pytest.raises(ValueError, match="'lengths' has shape"):
        make_buffer(RelabelConfig(), lengths=()).load_state_dict(state)


@pytest.mark.parametrize(
    "fractions, message",
    [
        ({"future": -0.1}, r"in \[0, 1\]"),
        ({"env": 1.5}, r"in \[0, 1\]"),
        ({"final": float("nan")}, r"in \[0, 1\]"),
        ({"buffer": "0.5"}, r"in \[0, 1\]"),
        ({"future": 0.6, "env": 0.5}, "sum to at most 1"),
    ],
)
def test_invalid_fractions_raise(fractions, message):
    with pytest.raises(ValueError, match=message):
        RelabelConfig(**fractions)


def test_fractions_summing_to_one_up_to_rounding_are_accepted():
    config = RelabelConfig(future=0.4, env=0.2, buffer=0.2, episode=0.2)
    assert config.probabilities()[Strategy.ORIGINAL] == 0.0
    batch = make_buffer(config).sample(2000, np.random.default_rng(8))
    assert not np.any(batch.strategy == Strategy.ORIGINAL)


class AlmostOneUniforms:
    """A generator whose ``random`` returns the largest float below 1; everything else is a real generator."""

    def __init__(self, seed: int) -> None:
        self._rng = np.random.default_rng(seed)

    def random(self, size: int) -> np.ndarray:
        return np.full(size, np.nextafter(1.0, 0.0))

    def __getattr__(self, name: str):
        return getattr(self._rng, name)


def test_rounding_in_the_fractions_never_picks_a_zero_fraction_source():
    # These fractions' cumulative probabilities end just below 1, so u = 1 - 2⁻⁵³ falls past all of them.
    config = RelabelConfig(
        future=0.33372856549583013, final=0.29352021020146213, episode=0.23697422362377832, buffer=0.028669851035833232
    )
    assert np.cumsum(config.probabilities())[-1] <= np.nextafter(1.0, 0.0)
    batch = make_buffer(config).sample(16, AlmostOneUniforms(0))  # no goal_sampler: sampler must never be used
    np.testing.assert_array_equal(batch.strategy, np.full(16, Strategy.BUFFER))


@pytest.mark.parametrize("k", [-1, 1.5, True])
def test_her_rejects_bad_k(k):
    with pytest.raises(ValueError, match="non-negative integer"):
        RelabelConfig.her(k)


def test_invalid_buffer_arguments_and_samples_raise():
    with pytest.raises(ValueError, match="capacity"):
        EpisodeReplayBuffer(
            FakeTask(),
            capacity=7,
            max_episode_steps=8,
            observation_dim=2,
            goal_dim=2,
            action_dim=2,
            relabel=RelabelConfig(),
        )
    with pytest.raises(ValueError, match="goal_dim"):
        EpisodeReplayBuffer(
            FakeTask(),
            capacity=80,
            max_episode_steps=8,
            observation_dim=2,
            goal_dim=0,
            action_dim=2,
            relabel=RelabelConfig(),
        )
    with pytest.raises(ValueError, match="empty replay buffer"):
        make_buffer(RelabelConfig(), lengths=()).sample(4, np.random.default_rng(0))
    buffer = make_buffer(RelabelConfig(sampler=0.5))
    with pytest.raises(ValueError, match="batch_size"):
        buffer.sample(0, np.random.default_rng(0), goal_sampler=sampler_goals)
    with pytest.raises(ValueError, match="needs a goal_sampler"):
        buffer.sample(4, np.random.default_rng(0))
    with pytest.raises(ValueError, match=r"goal_sampler must return goals of shape"):
        buffer.sample(64, np.random.default_rng(0), goal_sampler=lambda n, rng: np.zeros((n, 3)))


def test_invalid_episodes_raise():
    buffer = make_buffer(RelabelConfig(), lengths=())
    observations, actions = episode(0, 4)
    with pytest.raises(ValueError, match="exactly the keys"):
        buffer.add_episode({"observation": observations["observation"]}, actions)
    with pytest.raises(ValueError, match=r"actions must have shape \(T, 2\)"):
        buffer.add_episode(*episode(0, 9))  # longer than max_episode_steps
    with pytest.raises(ValueError, match=r"\(T \+ 1, 2\)"):
        buffer.add_episode(observations, actions[:-1])  # T + 1 states need T actions
    observations["achieved_goal"] = observations["achieved_goal"].copy()
    observations["achieved_goal"][2, 0] = np.nan
    with pytest.raises(ValueError, match="non-finite"):
        buffer.add_episode(observations, actions)
    assert len(buffer) == 0  # nothing was written by the failed calls


def test_memory_per_transition_matches_the_documented_formula():
    obs_dim, goal_dim, action_dim, horizon = 25, 3, 4, 50  # FetchPush
    buffer = EpisodeReplayBuffer(
        FakeTask(),
        capacity=1_000_000,
        max_episode_steps=horizon,
        observation_dim=obs_dim,
        goal_dim=goal_dim,
        action_dim=action_dim,
        relabel=RelabelConfig(),
    )
    per_transition = 4 * (horizon + 1) / horizon * (obs_dim + goal_dim) + 4 * (goal_dim + action_dim) + 8 / horizon
    assert per_transition == pytest.approx(142.4)
    assert buffer.num_slots * horizon == 1_000_000
    assert buffer.nbytes == pytest.approx(per_transition * 1_000_000, rel=1e-12)
    assert buffer.nbytes < 2 * 2**30  # comfortably inside the machine's 24 GiB


def test_to_torch_keeps_values_and_dtypes():
    batch = make_buffer(MIXTURE).sample(32, np.random.default_rng(9), goal_sampler=sampler_goals)
    tensors = batch.to_torch("cpu")
    for name in Batch.__dataclass_fields__:
        tensor = getattr(tensors, name)
        assert isinstance(tensor, torch.Tensor) and tensor.device.type == "cpu"
        np.testing.assert_array_equal(tensor.numpy(), getattr(batch, name))
    assert tensors.strategy.dtype == torch.int64 and tensors.reward.dtype == torch.float32
