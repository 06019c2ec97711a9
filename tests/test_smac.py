"""SMAC's offline phase (baselines/smac.py; thesis Alg. 7, Eqs. 5.7-5.9) on the toy family's offline data: the encoder
learns from the reward decoder alone (no critic or actor gradient reaches it), the decoder explains unseen rewards
of a task given its inferred z, the AWAC actor follows the task, and it adapts to unseen test directions from its own
exploration far beyond its first episode; bad configs refused."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from goalbench.baselines.core.context import transition_features
from goalbench.benchmark.meta import PointDirectionProtocol
from goalbench.envs.meta_tasks import POINT_DIRECTIONS
from helpers import build, offline_dataset

TOY = "goalbench/PointDirection-v1"
SMALL = {
    "hidden_sizes": [64, 64],
    "encoder_hidden_sizes": [64, 64],
    "batch_size": 64,
    "meta_batch": 8,
    "lr": 1e-3,
    "reward_scale": 1.0,
    "awr_temperature": 1.0,
}


@pytest.fixture(scope="module", autouse=True)
def toy_data():
    offline_dataset("point-direction-scripted")


def test_no_critic_or_actor_gradient_reaches_the_encoder():
    method = build("smac", TOY, SMALL)
    seen: list[bool] = []
    critic_forward, actor_log_prob = method.critic.forward, method.actor.log_prob

    def critic(observation, goal, action):
        seen.append(goal.requires_grad)
        return critic_forward(observation, goal, action)

    def log_prob(observation, goal, action):
        seen.append(goal.requires_grad)
        return actor_log_prob(observation, goal, action)

    method.critic.forward, method.actor.log_prob = critic, log_prob  # pyright: ignore[reportAttributeAccessIssue]
    method.train(2)
    assert seen and not any(seen)


def test_it_learns_the_task_from_rewards_and_adapts_from_its_own_exploration():
    method = build("smac", TOY, SMALL)
    smoke = PointDirectionProtocol("goalbench/PointDirection-smoke-v1")
    assert "post_adaptation_return" in smoke.evaluate(method).metrics  # before any training
    method.train(1000)
    rng, tasks = np.random.default_rng(0), np.arange(20)
    with torch.no_grad():
        mean, _ = method.encoder.posterior(transition_features(*method.data.sample(tasks, 64, rng)))
        states, actions, rewards, next_states = method.data.sample(tasks, 64, rng)  # other transitions, same tasks
        latent = mean[:, None].expand(-1, 64, -1)
        explained = 1 - float(
            (method.decoder(states, actions, next_states, latent) - rewards).square().mean() / rewards.var()
        )
        heading = method.actor.mean_action(torch.zeros(20, 1), mean).numpy()
    assert explained > 0.5
    directions = POINT_DIRECTIONS.tasks("train")[method.data.task_ids[tasks]]
    assert np.sum(heading / np.linalg.norm(heading, axis=1, keepdims=True) * directions, axis=1).mean() > 0.8
    metrics = PointDirectionProtocol(TOY).evaluate(method).metrics  # 20 unseen directions, 3 episodes of 50
    assert metrics["post_adaptation_return"] > 20 and metrics["first_episode_return"] < 5
    # Fig 5.7's diagnostics, from draws of their own: the method's generators are left as they were.
    before = (method.rng.bit_generator.state, method.generator.get_state())
    shift = method.evaluation_diagnostics()
    assert method.rng.bit_generator.state == before[0] and torch.equal(method.generator.get_state(), before[1])
    assert shift["return_offline_z"] > 40 and shift["return_offline_z"] > shift["return_online_z"]
    assert shift["kl_offline"] > 0.5 and shift["kl_online"] > 0.5  # both posteriors hold information
    assert shift == method.evaluation_diagnostics()  # the same numbers every time
    paths = method.evaluation_artifacts()  # Fig 5.11's XY paths of those episodes, one per diagnostic task
    assert paths["xy_offline_z"].shape == paths["xy_online_z"].shape == (8, 1, 51, 2)
    directions = POINT_DIRECTIONS.tasks("train")[method.data.task_ids[:8]]
    along = np.sum(paths["xy_offline_z"][:, 0, -1] * directions, axis=1)  # where each ended, along its direction
    assert along.mean() == pytest.approx(0.1 * shift["return_offline_z"])  # the episodes that earned the returns


ONLINE = {**SMALL, "offline_steps": 20, "updates_per_transition": 1, "context_size": 16}


def labelled_by_a_constant_decoder(method) -> None:
    """Make the decoder label every online reward 7 (the toy's own rewards are in [−1, 1])."""
    method.decoder.forward = lambda states, actions, next_states, latent: torch.full(states.shape[:-1], 7.0)


@pytest.mark.parametrize("rewards", ["decoder", "ground_truth"])
def test_the_online_phase_labels_its_own_episodes_and_trains_only_the_actor_and_critics(rewards):
    method = build("smac", TOY, {**ONLINE, "online_rewards": rewards})
    method.train(20)  # the offline phase
    assert method.online and method.online_env_steps == 0
    frozen = [parameter.detach().clone() for parameter in [*method.encoder.parameters(), *method.decoder.parameters()]]
    trained = [parameter.detach().clone() for parameter in method.actor.parameters()]
    labelled_by_a_constant_decoder(method)
    sizes = [len(task[2]) for task in method.data.tasks]
    diagnostics = method.train(100)  # an episode of 50 steps every 50 gradient steps: two
    assert diagnostics["online_env_steps"] == method.online_env_steps == 100
    grown = [position for position, task in enumerate(method.data.tasks) if len(task[2]) > sizes[position]]
    added = np.concatenate([method.data.tasks[position][2][sizes[position] :] for position in grown])
    assert len(added) == 100
    if rewards == "decoder":
        assert np.all(added == 7.0)  # Eq. 5.10: the decoder's labels, not the task's rewards
    else:
        assert np.all(np.abs(added) <= 1.0)  # the Online Oracle's ground truth
    after = [*method.encoder.parameters(), *method.decoder.parameters()]
    assert all(torch.equal(before, now) for before, now in zip(frozen, after))  # φ and ψ frozen online
    assert not all(torch.equal(before, now) for before, now in zip(trained, method.actor.parameters()))


def test_a_checkpoint_from_before_the_online_phase_still_loads():
    method = build("smac", TOY, {**ONLINE, "offline_steps": None})
    method.train(3)
    state = method.state_dict()
    del state["data"], state["online_env_steps"]  # what an offline-only SMAC's checkpoint held
    resumed = build("smac", TOY, {**ONLINE, "offline_steps": None}, seed=1)
    resumed.load_state_dict(state)
    assert resumed.steps == 3 and resumed.online_env_steps == 0
    assert resumed.train(2) == method.train(2)


@pytest.mark.parametrize(("online_context", "sees_online"), [("offline", False), ("all", True)])
def test_the_online_context_comes_from_the_dataset_alone_unless_asked(online_context, sees_online):
    method = build("smac", TOY, {**ONLINE, "online_context": online_context, "meta_batch": 100})
    method.train(20)
    labelled_by_a_constant_decoder(method)
    contexts: list[torch.Tensor] = []
    posterior = method.encoder.posterior

    def recording(context):
        contexts.append(context)
        return posterior(context)

    method.encoder.posterior = recording  # pyright: ignore[reportAttributeAccessIssue]
    method.train(200)  # four online episodes; 100 tasks' contexts per step
    assert bool((torch.cat([c.flatten(0, 1) for c in contexts])[:, 3] == 7.0).any()) == sees_online


@pytest.mark.parametrize(
    ("config", "message"),
    [
        ({"online_context": "both"}, r"online_context must be one of \['offline', 'all'\], got 'both'"),
        ({"offline_steps": -1}, r"offline_steps must be None or a non-negative integer"),
        ({"awr_temperature": 0.0}, r"need awr_temperature and max_weight positive"),
        ({"dataset": "nope"}, r"unknown offline dataset 'nope'"),
        ({"context_size": 0}, r"context_size must be a positive integer"),
    ],
)
def test_bad_configs_are_refused(config, message):
    with pytest.raises(ValueError, match=message):
        build("smac", TOY, config)
