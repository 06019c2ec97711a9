"""DISCERN: discriminator loss and clipped reward against a written-out reference, learning, checkpoints, errors."""

from __future__ import annotations

import copy
import dataclasses
import math

import numpy as np
import pytest
import torch
from goalbench.baselines.core.replay import RelabelConfig, Strategy, TensorBatch
from goalbench.baselines.core.sac import SAC
from goalbench.baselines.discern import DISCERN, DISCERNConfig, clipped_log_likelihood_reward
from goalbench.benchmark.interfaces import make_config
from goalbench.benchmark.registry import load_method, protocol_for

TASK = "goalbench/Box2D-smoke-v1"  # horizon 30
SMALL = {
    "warmup_steps": 60,
    "buffer_capacity": 3_000,
    "sac": {"hidden_sizes": [32, 32], "batch_size": 64},
    "embedding_hidden_sizes": [32, 32],
    "embedding_dim": 8,
}


def discern(seed: int = 0, **overrides) -> DISCERN:
    return DISCERN(TASK, make_config(DISCERNConfig, {**SMALL, **overrides}), seed=seed)


def batch_from(method: DISCERN, size: int = 64) -> TensorBatch:
    return method.buffer.sample(size, method.rng).to_torch("cpu")


def _reference(method: DISCERN, batch: TensorBatch) -> tuple[float, np.ndarray]:
    """The discriminator loss and the reward written out row by row: q(g | s) is a softmax over β cosines with
    the goal and the states of the K following rows; the loss averages −log q over hindsight rows."""
    config = method.config
    beta, decoys = config.num_decoys + 1.0, config.num_decoys
    with torch.no_grad():

        def xi(x: torch.Tensor) -> np.ndarray:
            e = method.learner.embedding.net(x).double().numpy()
            return e / np.linalg.norm(e, axis=1, keepdims=True)

        state, goal = xi(batch.next_achieved_goal), xi(batch.desired_goal)
    size = len(state)
    losses, rewards = [], []
    for i in range(size):
        scores = [beta * state[i] @ goal[i]] + [beta * state[i] @ state[(i + k) % size] for k in range(1, decoys + 1)]
        log_q = scores[0] - math.log(sum(math.exp(score) for score in scores))
        rewards.append(max(0.0, log_q + math.log(decoys + 1)))
        if int(batch.strategy[i]) in (Strategy.FUTURE, Strategy.FINAL, Strategy.EPISODE):
            losses.append(-log_q)
    return float(np.mean(losses)), np.array(rewards)


@pytest.mark.parametrize("relabel", [{"future": 0.8}, {"final": 0.3, "episode": 0.3, "buffer": 0.2}])
def test_loss_and_reward_are_the_written_out_equations(monkeypatch, relabel):
    method = discern(relabel=relabel)
    method.train(90)  # past the warm-up: the embedding has moved from its initialisation
    batch = batch_from(method)
    assert torch.all(batch.reward == 0)  # the buffer's placeholder: no task reward reaches the learner
    assert len(set(batch.strategy.tolist())) > 1  # hindsight and non-hindsight rows both present
    expected_loss, expected_reward = _reference(method, batch)
    seen = {}
    original = SAC.update

    def recording(self, sac_batch):
        seen["reward"] = sac_batch.reward.clone()
        return original(self, sac_batch)

    monkeypatch.setattr(SAC, "update", recording)
    diagnostics = method.learner.update(batch)
    assert diagnostics["discriminator_loss"] == pytest.approx(expected_loss, rel=1e-5)
    np.testing.assert_allclose(seen["reward"].numpy(), expected_reward, rtol=1e-4, atol=1e-5)
    assert 0 < (expected_reward > 0).mean() < 1  # the clip is exercised on both sides


def test_reward_is_zero_at_chance_and_the_log_likelihood_gain_above_it():
    chance = torch.zeros(3, 16)  # the goal scores like every decoy: q = 1/(K + 1)
    chance[1, 0] = -0.5  # worse than chance
    chance[2, 1:] = -2.0  # better than chance
    reward = clipped_log_likelihood_reward(chance)
    assert reward[0].item() == pytest.approx(0.0, abs=1e-6) and reward[1].item() == 0.0
    expected = math.log(1.0 / (1.0 + 15 * math.exp(-2.0))) + math.log(16)
    assert reward[2].item() == pytest.approx(expected, rel=1e-6)


def test_discriminator_learns_to_identify_the_goal_and_rewards_reaching_it():
    """On hindsight pairs (s_{t+1}, a state achieved later in the episode) against 15 decoys: the trained
    discriminator's loss beats the untrained embedding's on the same probe by a measured margin."""
    method = discern(1)
    untrained = copy.deepcopy(method.learner.embedding)
    method.train(1500)
    learner = method.learner
    probe = batch_from(method, 1024)
    hindsight = learner.hindsight_rows(probe)
    with torch.no_grad():
        trained_loss, _ = learner.discriminator_loss(learner.logits(probe), hindsight)
        # Each state paired with itself as the goal, against the same decoys.
        at_goal = clipped_log_likelihood_reward(
            learner.logits(dataclasses.replace(probe, desired_goal=probe.next_achieved_goal))
        )
        learner.embedding = untrained
        untrained_loss, _ = learner.discriminator_loss(learner.logits(probe), hindsight)
    # Measured on this probe, seeds 1-4: loss 2.15 / 2.10 / 2.13 / 2.07 trained vs 2.67 / 2.68 / 2.74 / 2.57
    # untrained (gains 0.51-0.61; the margin is about half the smallest). Accuracy is no measure of it: 0.395 /
    # 0.388 / 0.389 / 0.386 trained vs 0.352 / 0.351 / 0.352 / 0.396 untrained (seed 4: the untrained one ahead),
    # and chance (1/16) is none either: the untrained embedding, already smooth, scores 5.6 times chance.
    assert trained_loss.item() < untrained_loss.item() - 0.3, (trained_loss.item(), untrained_loss.item())
    assert (at_goal > 0).float().mean().item() > 0.9 and at_goal.mean().item() > 1.0


def test_resume_equals_uninterrupted_and_runs_are_seeded():
    straight = discern(2)
    straight.train(90)
    tail = straight.train(90)
    interrupted = discern(2)
    interrupted.train(90)
    state = interrupted.state_dict()
    assert {"embedding", "embedding_optimizer"} <= set(state["learner"])
    resumed = discern(2)
    resumed.load_state_dict(state)
    assert resumed.train(90) == tail
    for a, b in zip(resumed.learner.embedding.parameters(), straight.learner.embedding.parameters(), strict=True):
        assert torch.equal(a, b)
    protocol = protocol_for(TASK)
    assert protocol.evaluate(resumed).metrics == protocol.evaluate(straight).metrics
    assert discern(2).train(180) == discern(2).train(180)
    assert discern(3).train(180) != discern(2).train(180)


def test_bad_config_is_refused_with_the_valid_values():
    with pytest.raises(ValueError, match="learner must be 'sac'"):
        make_config(DISCERNConfig, {"learner": "td3"})
    with pytest.raises(ValueError, match=r"num_decoys must be an integer in \[1, 63\]"):
        make_config(DISCERNConfig, {"num_decoys": 64, "sac": {"batch_size": 64}})
    with pytest.raises(ValueError, match=r"num_decoys must be an integer in \[1, 255\]"):
        make_config(DISCERNConfig, {"num_decoys": 0})
    with pytest.raises(ValueError, match="inverse_temperature must be positive or None"):
        make_config(DISCERNConfig, {"inverse_temperature": -1.0})
    with pytest.raises(ValueError, match="one of relabel.future, relabel.final, relabel.episode must be positive"):
        make_config(DISCERNConfig, {"relabel": RelabelConfig(buffer=0.5)})
    with pytest.raises(ValueError, match="embedding_dim must be a positive integer"):
        make_config(DISCERNConfig, {"embedding_dim": 0})
    with pytest.raises(ValueError, match=r"unknown config key\(s\) \['temperature'\]"):
        make_config(DISCERNConfig, {"temperature": 1.0})
    assert make_config(DISCERNConfig, {"inverse_temperature": 3.0}).beta == 3.0
    assert make_config(DISCERNConfig, {}).beta == 16.0
    assert load_method("discern") is DISCERN


def test_non_finite_discriminator_stops_the_run_and_changes_nothing():
    method = discern()
    method.train(90)
    batch = batch_from(method)
    with torch.no_grad():
        for parameter in method.learner.embedding.parameters():
            parameter.fill_(float("nan"))
    critic = [p.clone() for p in method.learner.critic.parameters()]
    with pytest.raises(FloatingPointError, match="discriminator_loss is nan"):
        method.learner.update(batch)
    assert all(torch.equal(a, b) for a, b in zip(critic, method.learner.critic.parameters(), strict=True))
    with pytest.raises(FloatingPointError, match=r"at env step \d+: DISCERN discriminator_loss is nan"):
        method.train(30)
