"""PEARL (baselines/pearl.py; Rakelly et al., 2019; thesis §5.2.5's Online Oracle and data generator): the critic is
what trains the encoder (the actor and value see z detached), it learns the toy family online and adapts to unseen
directions from its own exploration, its buffers follow PEARL's rules (the encoder buffer of a revisited task emptied,
posterior episodes in the RL buffer only), Table E.5's selection of whole episodes becomes a Minari dataset SMAC and
meta-BC load, and bad configs are refused."""

from __future__ import annotations

import numpy as np
import pytest
from goalbench.benchmark import offline_data
from goalbench.benchmark.meta import PointDirectionProtocol
from helpers import build

TOY = "goalbench/PointDirection-v1"
SMALL = {
    "hidden_sizes": [64, 64],
    "encoder_hidden_sizes": [64, 64],
    "meta_batch": 8,
    "batch_size": 64,
    "context_size": 32,
    "lr": 1e-3,
    "initial_steps": 50,
    "prior_steps": 50,
    "posterior_steps": 50,
    "tasks_per_iteration": 10,
    "train_steps": 100,
}


def test_only_the_critic_loss_and_the_kl_reach_the_encoder():
    method = build("pearl", TOY, {**SMALL, "train_steps": 1})
    seen: dict[str, list[bool]] = {"critic": [], "actor": [], "value": []}
    critic_forward, actor_sample, value_forward = method.critic.forward, method.actor.sample, method.value.forward

    def critic(observation, goal, action):
        seen["critic"].append(goal.requires_grad)
        return critic_forward(observation, goal, action)

    def actor(observation, goal, generator):
        seen["actor"].append(goal.requires_grad)
        return actor_sample(observation, goal, generator)

    def value(state, latent):
        seen["value"].append(latent.requires_grad)
        return value_forward(state, latent)

    method.critic.forward, method.actor.sample, method.value.forward = critic, actor, value  # pyright: ignore[reportAttributeAccessIssue]
    method.train(1)
    assert seen["critic"][:2] == [True, False]  # Q(s, a, z) trains φ; Q(s, ã, z̄) in the value and actor losses not
    assert seen["actor"] and not any(seen["actor"]) and seen["value"] and not any(seen["value"])
    assert all(parameter.grad is not None for parameter in method.encoder.parameters())


def test_it_learns_the_toy_family_online_and_adapts_from_its_own_exploration():
    method = build("pearl", TOY, SMALL)
    protocol = PointDirectionProtocol(TOY)  # 20 unseen directions, 3 episodes of 50
    before = protocol.evaluate(method).metrics  # meta-evaluation works before any training
    diagnostics = method.train(6)
    assert method.progress == 6 and method.env_steps == 100 * 50 + 6 * 10 * 100
    metrics = protocol.evaluate(method).metrics
    assert diagnostics["posterior_return"] > diagnostics["prior_return"] + 10  # the posterior found the task
    assert metrics["post_adaptation_return"] > 25 and metrics["first_episode_return"] < 10
    assert metrics["post_adaptation_return"] > before["post_adaptation_return"] + 20


def test_buffers_follow_pearl_and_table_e5_keeps_whole_episodes():
    method = build("pearl", TOY, {**SMALL, "train_steps": 1, "tasks_per_iteration": 3})
    method.train(1)
    sizes = [(method.rl_buffers.size(task), method.encoder_buffers.size(task)) for task in range(100)]
    visited = {task for task, (rl, _) in enumerate(sizes) if rl > 50}
    for task, (rl, encoder) in enumerate(sizes):
        # a visited task: its initial episode, then prior and posterior ones in the RL buffer; only the new prior one
        # in its emptied encoder buffer
        assert (rl, encoder) == ((150, 50) if task in visited else (50, 50))
    task = min(visited)
    assert method.rl_buffers.first(task, 50) == method.rl_buffers.episodes[task][:1]
    assert method.encoder_buffers.last(task, 50) == method.rl_buffers.episodes[task][1:2]
    with pytest.raises(ValueError, match=r"the first 60 transitions of task \d+ are not whole episodes"):
        method.rl_buffers.first(task, 60)
    episodes, indices = method.offline_episodes(50, 50)  # Cheetah's rule: the RL buffer's first transitions
    assert len(episodes) == 200 and np.array_equal(np.bincount(indices), np.full(100, 2))
    assert episodes[2 * task] is method.rl_buffers.episodes[task][0]
    episodes, _ = method.offline_episodes(50, 50, rl_end="last")  # Ant's: its last
    assert episodes[2 * task] is method.rl_buffers.episodes[task][-1]
    with pytest.raises(ValueError, match="rl_end must be 'first' or 'last', got 'middle'"):
        method.offline_episodes(50, 50, rl_end="middle")


def test_a_pearl_made_dataset_loads_for_the_offline_methods():
    from goalbench.baselines.core.offline_meta import offline_tasks

    name = "cheetah-velocity-pearl-smoke"
    if not (offline_data.dataset_path(offline_data.recipe_for(name)) / offline_data.SIDECAR).is_file():
        offline_data.create(name)
    data, space = offline_tasks("goalbench/CheetahVelocity-smoke-v1", name)
    assert len(data.tasks) == 100 and data.state_dim == 20 and space.shape == (6,)
    assert all(len(task[2]) == 40 for task in data.tasks)  # Table E.5's selection, scaled: 20 + 20 per task
    method = build("smac", "goalbench/CheetahVelocity-smoke-v1", {"dataset": name, "hidden_sizes": [8],
                   "encoder_hidden_sizes": [8], "decoder_hidden_sizes": [8], "batch_size": 8, "context_size": 8})  # fmt: skip
    assert np.isfinite(list(method.train(2).values())).all()


@pytest.mark.parametrize(
    ("config", "message"),
    [
        ({"meta_batch": 0}, r"meta_batch must be a positive integer, got 0"),
        ({"initial_steps": 0, "prior_steps": 0}, r"the encoder buffers would stay empty"),
        ({"tau": 2.0}, r"tau in \[0, 1\]"),
    ],
)
def test_bad_configs_are_refused(config, message):
    with pytest.raises(ValueError, match=message):
        build("pearl", TOY, config)
