"""Stable-Baselines3's HER (``HerReplayBuffer`` with ``MultiInputPolicy``) trains unchanged on every goal-conditioned
goalbench id, image tasks included.

SB3 stores image observations channel-first and relabels with ``env.compute_reward(achieved, desired, infos)`` on
goals of shape (N, 3, H, W); the image tasks take both layouts (``goalbench.envs.image_goal``). Each id trains at a
tiny budget (one episode collected, then a few gradient steps on HER-relabelled minibatches): enough to run SB3's
sampling, relabelling and training, not to learn. Continuous actions train SAC, discrete ones (Box 2D Grid) DQN,
SB3's HER algorithms for each. The smoke variant of a task stands for it (same task, shorter horizon).
"""

from __future__ import annotations

import goalbench.envs  # noqa: F401  (registers the goalbench ids)
import gymnasium as gym
import numpy as np
import pytest
from goalbench.envs.core import OBSERVATION_KEYS

sb3 = pytest.importorskip("stable_baselines3")

GRADIENT_STEPS = 3  # after the first episode: each one samples a relabelled minibatch and updates the networks


def _smoke_id(task_id: str) -> str:
    name, version = task_id.rsplit("-", 1)
    return f"{name}-smoke-{version}"


# Every registered goalbench id, through its smoke variant where it has one.
TASK_IDS = sorted(
    {
        _smoke_id(task_id) if _smoke_id(task_id) in gym.registry else task_id
        for task_id in gym.registry
        if task_id.startswith("goalbench/") and "-smoke-" not in task_id
    }
)


def _goal_conditioned(env: gym.Env) -> bool:
    """What HER needs: dict observations with the three goal keys, and a ``compute_reward``."""
    space = env.observation_space
    return (
        isinstance(space, gym.spaces.Dict)
        and set(OBSERVATION_KEYS) <= set(space.spaces)
        and callable(getattr(env.unwrapped, "compute_reward", None))
    )


@pytest.mark.parametrize("task_id", TASK_IDS)
def test_sb3_her_trains_on_the_task(task_id):
    env = gym.make(task_id)
    if not _goal_conditioned(env):
        pytest.skip(f"{task_id} is not goal-conditioned: HER does not apply")
    horizon = env.spec.max_episode_steps
    algorithm = sb3.DQN if isinstance(env.action_space, gym.spaces.Discrete) else sb3.SAC
    settings = {"target_update_interval": GRADIENT_STEPS} if algorithm is sb3.DQN else {}
    model = algorithm(
        "MultiInputPolicy",
        env,
        learning_starts=horizon,
        batch_size=8,
        buffer_size=2 * horizon,
        train_freq=1,
        gradient_steps=1,
        policy_kwargs={"net_arch": [16, 16]},
        device="cpu",
        seed=0,
        replay_buffer_class=sb3.HerReplayBuffer,
        replay_buffer_kwargs={"n_sampled_goal": 4, "goal_selection_strategy": "future"},
        **settings,
    )
    try:
        model.learn(total_timesteps=horizon + GRADIENT_STEPS)
        assert model._n_updates == GRADIENT_STEPS
        assert model.replay_buffer.size() == horizon + GRADIENT_STEPS
        if len(env.observation_space["desired_goal"].shape) == 3:  # images: SB3 relabelled them channel-first
            assert model.observation_space["desired_goal"].shape[0] == 3
    finally:
        model.env.close()


@pytest.fixture(scope="module")
def image_task():
    env = gym.make("goalbench/VisualReacher-smoke-v1").unwrapped
    yield env
    env.close()


def test_image_rewards_are_the_same_channel_last_and_channel_first(image_task):
    rng = np.random.default_rng(0)
    achieved, desired = (rng.integers(0, 256, size=(5, 48, 48, 3), dtype=np.uint8) for _ in range(2))
    rewards = image_task.compute_reward(achieved, desired, None)
    assert rewards.shape == (5,) and np.all(rewards < 0)
    first = (np.moveaxis(achieved, -1, -3), np.moveaxis(desired, -1, -3))  # (5, 3, 48, 48), as SB3 stores them
    np.testing.assert_array_equal(image_task.compute_reward(*first, None), rewards)
    np.testing.assert_array_equal(image_task.compute_reward(first[0], desired, None), rewards)  # mixed layouts
    assert image_task.compute_reward(achieved[0], achieved[0], None) == 0.0  # one image, no batch axis
    assert image_task.compute_terminated(*first, None).shape == (5,)


def test_image_rewards_of_other_shapes_are_an_error_naming_both_layouts(image_task):
    with pytest.raises(ValueError, match=r"\(48, 48, 3\).*\(3, 48, 48\)"):
        image_task.compute_reward(np.zeros((2, 48, 3, 48)), np.zeros((2, 48, 48, 3)), None)
    with pytest.raises(ValueError, match="desired_goal"):
        image_task.compute_reward(np.zeros((2, 48, 48, 3)), np.zeros((2, 84, 84, 3)), None)
