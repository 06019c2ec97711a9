"""HER on pixels (Fig 3.3's HER baseline): a smoke run on images, the pixel reward of relabelled goals against the
stored images, determinism, resuming, the evaluator's agent, and bad configs."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from goalbench.baselines.core.replay import EpisodeReplayBuffer, Strategy
from goalbench.baselines.her_pixels import HERPixels, HERPixelsConfig
from goalbench.benchmark.interfaces import make_config
from goalbench.benchmark.registry import load_method
from helpers import evaluate_on_visual_reacher
from rendering import requires_gl

TASK = "goalbench/VisualReacher-smoke-v1"  # 48 px, horizon 15
# Updates from step 30, on small networks: the loop's wiring, not its learning.
SMALL = {
    "warmup_steps": 30,
    "buffer_capacity": 600,
    "updates_per_step": 1.0,
    "conv_channels": [8, 8, 8],
    "td3": {"hidden_sizes": [32, 32], "batch_size": 16},
}


def her_pixels(seed: int = 0, **overrides) -> HERPixels:
    return HERPixels(TASK, make_config(HERPixelsConfig, {**SMALL, **overrides}), seed=seed)


def parameters(method: HERPixels) -> list[torch.Tensor]:
    learner = method.learner
    return [
        parameter.detach().clone()
        for network in (learner.actor, learner.critic, learner.actor_target, learner.critic_target)
        for parameter in network.parameters()
    ]


@requires_gl
def test_smoke_run_relabels_with_the_tasks_pixel_reward_on_the_stored_images():
    method = her_pixels(updates_per_step=4.0)
    diagnostics = method.train(300)  # 20 episodes; 270 steps of 4 updates
    assert method.learner.num_updates == 4 * 270
    assert all(np.isfinite(diagnostics[name]) for name in ("critic_loss", "q_mean", "episode_return"))
    buffer, low, high = method.buffer, method.env.action_space.low, method.env.action_space.high
    actions = buffer._actions[: buffer.num_episodes]
    assert np.all(actions >= low) and np.all(actions <= high)
    assert buffer._images.dtype == np.uint8 and buffer._images.shape == (40, 17, 48, 48, 3)  # 600 // 15 slots

    ids = EpisodeReplayBuffer.sample(buffer, 500, np.random.default_rng(7))  # the same draws, before the images
    batch = buffer.sample(500, np.random.default_rng(7))
    images = lambda rows: rows.reshape(-1, 48, 48, 3)
    assert batch.observation.dtype == np.uint8 and batch.observation.shape == (500, 48 * 48 * 3)
    slot, step = np.divmod(ids.observation[:, 0].astype(int), buffer.max_episode_steps + 2)
    np.testing.assert_array_equal(images(batch.observation), buffer._images[slot, step])
    np.testing.assert_array_equal(images(batch.next_observation), buffer._images[slot, step + 1])
    # Goals: 80% a later image of the same episode (HER future, k = 4), the rest the episode's goal image.
    assert set(batch.strategy.tolist()) == {Strategy.ORIGINAL, Strategy.FUTURE}
    assert 0.7 < np.mean(batch.strategy == Strategy.FUTURE) < 0.9
    goal_slot, goal_step = np.divmod(ids.desired_goal[:, 0].astype(int), buffer.max_episode_steps + 2)
    future = batch.strategy == Strategy.FUTURE
    assert np.all(goal_slot == slot)
    assert np.all((goal_step[future] > step[future]) & (goal_step[future] <= buffer._lengths[slot[future]]))
    assert np.all(goal_step[~future] == buffer.max_episode_steps + 1)
    np.testing.assert_array_equal(images(batch.desired_goal), buffer._images[goal_slot, goal_step])
    # The reward is the task's pixel reward −‖x′ − g‖ (pixels in [0, 1]) on those next and goal images.
    expected = -np.sqrt(
        np.sum((images(batch.next_observation) / 255.0 - images(batch.desired_goal) / 255.0) ** 2, axis=(1, 2, 3))
    )
    np.testing.assert_allclose(batch.reward, expected, rtol=1e-5, atol=1e-5)
    np.testing.assert_array_equal(
        batch.reward, method.task.compute_reward(images(batch.next_achieved_goal), images(batch.desired_goal), {})
    )
    assert np.all(batch.reward[future & (goal_step == step + 1)] == 0)  # the next state as the goal: reached

    # The evaluator's agent: the deterministic policy on the test goal images, in bounds.
    agent = method.agent()
    observation, _ = method.env.reset(seed=5)
    agent.reset(observation, method.horizon)
    action = agent.act(observation)
    assert action.shape == (2,) and np.all(action >= low) and np.all(action <= high)
    evaluate_on_visual_reacher(TASK, method)
    assert load_method("her-pixels") is HERPixels


@requires_gl
def test_same_seed_same_parameters_and_another_seed_others():
    """(Resuming is the resume contract's, tests/test_resume_contract.py.)"""
    first, again = her_pixels(seed=3), her_pixels(seed=3)
    first.train(45)
    again.train(45)
    for a, b in zip(parameters(first), parameters(again)):
        torch.testing.assert_close(a, b, rtol=0, atol=0)
    assert first.learner.num_updates > 0
    other = her_pixels(seed=4)
    assert any(not torch.equal(a, b) for a, b in zip(parameters(other), parameters(her_pixels(seed=3))))


@pytest.mark.parametrize(
    "overrides, message",
    [
        ({"learner": "sac"}, "TD3-based"),
        ({"relabel": {"future": 0.5, "env": 0.5}}, "stored images only"),
        ({"random_action_probability": 0.3}, "OU noise"),
        ({"conv_channels": [16, 32]}, "one positive entry per layer"),
    ],
)
def test_bad_configs_are_refused(overrides, message):
    with pytest.raises(ValueError, match=message):
        make_config(HERPixelsConfig, overrides)


def test_state_tasks_are_refused():
    with pytest.raises(ValueError, match="not an image task"):
        HERPixels("goalbench/SawyerReachXY-smoke-v1", HERPixelsConfig(), seed=0)
