"""The off-policy loop and HER: determinism, checkpoint/resume equality, sparse reward, errors, harness run."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from goalbench.baselines.core.rewards import DistanceReward
from goalbench.baselines.her import HER, HERConfig
from goalbench.benchmark.interfaces import config_to_dict, make_config
from goalbench.benchmark.registry import method_path, protocol_for
from goalbench.replication.runner import RunUnit, execute_run
from goalbench.replication.store import Store
from helpers import straight_and_resumed
from policies import PolicyMethod, random_actions

TASK = "goalbench/FetchPush-smoke-v1"  # horizon 10
SMALL = {
    "warmup_steps": 50,
    "buffer_capacity": 2_000,
    "sac": {"hidden_sizes": [32, 32], "batch_size": 64},
    "td3": {"hidden_sizes": [32, 32], "batch_size": 64},
    "ddpg": {"hidden_sizes": [32, 32], "batch_size": 64},
}


def her(seed: int = 0, **overrides) -> HER:
    return HER(TASK, make_config(HERConfig, {**SMALL, **overrides}), seed=seed)


def parameters(method: HER) -> list[torch.Tensor]:
    return [p.detach().clone() for p in method.learner.actor.parameters()]


def test_same_seed_gives_identical_training():
    first, second = her(3), her(3)
    assert first.train(120) == second.train(120)
    assert all(torch.equal(a, b) for a, b in zip(parameters(first), parameters(second), strict=True))
    other = her(4)
    other.train(120)
    assert not all(torch.equal(a, b) for a, b in zip(parameters(first), parameters(other), strict=True))


@pytest.mark.parametrize("learner", ["sac", "td3", "ddpg"])
def test_resume_from_state_dict_equals_uninterrupted(learner):
    straight, resumed, straight_tail, resumed_tail = straight_and_resumed(lambda: her(1, learner=learner), 100)
    assert resumed_tail == straight_tail
    assert all(torch.equal(a, b) for a, b in zip(parameters(resumed), parameters(straight), strict=True))
    protocol = protocol_for(TASK)
    assert protocol.evaluate(resumed).metrics == protocol.evaluate(straight).metrics


def test_chunks_must_be_whole_episodes():
    with pytest.raises(ValueError, match="multiples of the horizon 10"):
        her().train(15)


def ends_early(method: HER, every: int) -> list[int]:
    """Make ``method``'s env end each episode after ``every`` steps (a task that ends episodes at the goal, as TDM's
    do) and return the list the lengths of its stored episodes are appended to."""
    step, lengths = method.env.step, []
    store = method.add_episode

    def early_step(action):
        observation, reward, terminated, truncated, info = step(action)
        return observation, reward, terminated or method.env_steps % every == every - 1, truncated, info

    def counted(rows, actions, infos):
        lengths.append(len(actions))
        store(rows, actions, infos)

    method.env.step, method.add_episode = early_step, counted  # type: ignore[method-assign]
    return lengths


def test_a_chunk_is_its_budget_when_episodes_end_early_and_its_last_episode_is_cut_at_its_end():
    method = her(2)
    lengths = ends_early(method, 7)
    method.train(20)
    # episodes end at steps 7 and 14; the third is cut at the chunk's end, 20, and the next chunk starts afresh
    assert (method.progress, lengths) == (20, [7, 7, 6])
    method.train(10)
    assert (method.progress, lengths[3:]) == (30, [1, 7, 2])


def test_unknown_nested_config_key_is_named():
    with pytest.raises(ValueError, match=r"unknown config key\(s\) \['learning_rate'\].*valid keys"):
        make_config(HERConfig, {"sac": {"learning_rate": 1.0}})


def test_sparse_reward_adapter():
    method = her(success_threshold=0.1)
    assert isinstance(method.buffer.task, DistanceReward)
    achieved = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 0.0]])
    desired = np.array([[0.05, 0.0, 0.0], [0.2, 0.0, 0.0]])
    assert method.buffer.task.compute_reward(achieved, desired, {}).tolist() == [0.0, -1.0]
    plain = her()
    assert plain.buffer.task is plain.task  # FetchPush's own reward is already HER's sparse reward


def test_non_finite_loss_stops_with_the_step():
    method = her()
    method.train(80)  # past the warm-up, with a full batch in the buffer
    with torch.no_grad():
        for parameter in method.learner.critic.parameters():
            parameter.fill_(float("nan"))
    with pytest.raises(FloatingPointError, match=r"at env step \d+: .*nan"):
        method.train(10)


def her_run_unit(budget: int) -> RunUnit:
    """A harness run of HER with the small config on the task, evaluated and checkpointed every 30 steps."""
    return RunUnit(
        spec_id="test",
        variant="her",
        method=method_path("her"),
        task=TASK,
        seed=0,
        scale="smoke",
        config=config_to_dict(make_config(HERConfig, SMALL)),
        budget=budget,
        eval_every=30,
        checkpoint_every=30,
        record=False,
    )


def test_her_runs_through_the_harness(tmp_path):
    unit = her_run_unit(budget=60)
    assert execute_run(unit, str(tmp_path / "o")) == "finished"
    store = Store(tmp_path / "o", create=False)
    steps, values = store.curve(unit.run_id, "eval/final_distance")
    assert steps.tolist() == [0, 30, 60] and np.all(np.isfinite(values))


def test_a_non_finite_update_fails_the_run_and_keeps_what_was_stored(tmp_path, monkeypatch):
    from goalbench.baselines.core.sac import SAC

    unit = her_run_unit(budget=90)
    original = SAC.update

    def poisoned(self, batch):
        if self.num_updates >= 5:  # updates start near step 71, after the checkpoint at step 60
            raise FloatingPointError("critic_loss is nan")
        return original(self, batch)

    monkeypatch.setattr(SAC, "update", poisoned)
    assert execute_run(unit, str(tmp_path / "o")) == "failed"  # the other runs of a command go on
    store = Store(tmp_path / "o", create=False)
    run = store.run(unit.run_id)
    assert run.status == "failed"
    assert run.error.startswith("FloatingPointError") and "at env step" in run.error
    assert "critic_loss is nan" in run.error and "last good checkpoint at step 60" in run.error
    assert store.curve(unit.run_id, "eval/final_distance")[0].tolist() == [0, 30, 60]


def test_her_learns_on_box2d_smoke_and_beats_random_actions():
    """HER+SAC on Box 2D smoke (horizon 30) moves the ball towards the goal; random actions barely move it.

    Why Box 2D and not FetchPush smoke: at horizon 10 even the scripted expert pusher only gets the object from
    0.155 m (random) to 0.139 m from the goal on FetchPush smoke's protocol, so no policy can beat random there by
    a clear margin. Measured with this config on this machine (2 cores, shared): final distance after 12000 steps
    6.23 / 6.07 / 6.37 for seeds 1 / 2 / 3 (about 50 s each) against 7.47 for random actions and 6.00 for the
    greedy straight-at-the-goal policy (it stops at the box). The margin asked, 0.75, is about 60% of the smallest
    measured one (1.10).
    """
    config = make_config(
        HERConfig,
        {
            "warmup_steps": 1000,
            "success_threshold": 0.5,
            "sac": {"hidden_sizes": [64, 64], "batch_size": 256, "tau": 0.005, "gamma": 0.98},
        },
    )
    method = HER("goalbench/Box2D-smoke-v1", config, seed=1)
    method.train(12_000)
    protocol = protocol_for("goalbench/Box2D-smoke-v1")
    learned = protocol.evaluate(method).metrics["final_distance"]
    random = protocol.evaluate(PolicyMethod(random_actions(2, 0))).metrics["final_distance"]
    assert random - learned >= 0.75, f"HER final distance {learned:.3f} vs random actions {random:.3f}"


def test_repeat_and_random_exploration_actions(monkeypatch):
    always_repeat = her(0, warmup_steps=0, repeat_action_probability=1.0)
    always_repeat.train(10)
    batch = always_repeat.buffer.sample(64, always_repeat.rng)
    assert len(np.unique(batch.action, axis=0)) == 1  # one episode: its first action repeated throughout

    always_random = her(0, warmup_steps=0, random_action_probability=1.0)

    def no_policy(*args, **kwargs):
        raise AssertionError("the policy was asked for an exploration action")

    monkeypatch.setattr(always_random.learner, "act", no_policy)
    always_random.train(20)  # every action is the action space's uniform sample
    with pytest.raises(AssertionError, match="policy was asked"):
        mixed = her(0, warmup_steps=0, random_action_probability=0.5)
        monkeypatch.setattr(mixed.learner, "act", no_policy)
        mixed.train(20)
    with pytest.raises(ValueError, match=r"repeat_action_probability must be in \[0, 1\]"):
        make_config(HERConfig, {"repeat_action_probability": 1.5})


NORMALISED_DDPG = {"learner": "ddpg", "ddpg": {**SMALL["ddpg"], "normalise_inputs": True}}


def test_ddpg_input_normalisation_is_off_by_default_and_draws_nothing_then():
    default, normalised = her(2, learner="ddpg"), her(2, **NORMALISED_DDPG)
    explicit = her(2, learner="ddpg", ddpg={**SMALL["ddpg"], "normalise_inputs": False})
    assert default.learner.observation_normaliser is None
    for method in (default, explicit, normalised):
        method.train(100)
    # Off, the run is the run without the option: the same parameters and the same generator state (no draws).
    assert all(torch.equal(a, b) for a, b in zip(parameters(default), parameters(explicit), strict=True))
    assert default.rng.bit_generator.state == explicit.rng.bit_generator.state
    assert default.state_dict()["learner"].keys() == explicit.state_dict()["learner"].keys()
    assert not all(torch.equal(a, b) for a, b in zip(parameters(default), parameters(normalised), strict=True))
    assert default.rng.bit_generator.state != normalised.rng.bit_generator.state


def test_ddpg_input_statistics_come_from_each_stored_episode_with_relabelled_goals(monkeypatch):
    method = her(0, relabel={"future": 1.0}, **NORMALISED_DDPG)
    calls = []
    update = method.learner.update_input_statistics

    def recorded(observations, goals):
        stored = method.buffer.state_dict()
        slot = (stored["next_slot"] - 1) % method.buffer.num_slots  # the episode just stored
        calls.append((observations, goals, stored["observations"][slot], stored["achieved_goals"][slot]))
        update(observations, goals)

    monkeypatch.setattr(method.learner, "update_input_statistics", recorded)
    method.train(60)
    assert len(calls) == 6  # once per stored episode, one transition per step
    for observations, goals, episode_observations, episode_achieved in calls:
        assert observations.shape == (10, 25) and goals.shape == (10, 3)
        assert all((row == episode_observations[:10]).all(axis=1).any() for row in observations)
        # "future" relabelling: every goal is an achieved goal of a later state of that episode.
        assert all((row == episode_achieved[1:]).all(axis=1).any() for row in goals)
    assert method.learner.observation_normaliser.count == method.learner.goal_normaliser.count == 60
    np.testing.assert_allclose(
        method.learner.goal_normaliser.mean.numpy(),
        np.concatenate([goals for _, goals, _, _ in calls]).mean(axis=0),
        rtol=1e-6,
    )


def test_ddpg_with_input_normalisation_resumes_exactly():
    straight, resumed, straight_tail, resumed_tail = straight_and_resumed(lambda: her(1, **NORMALISED_DDPG), 100)
    assert resumed_tail == straight_tail
    assert all(torch.equal(a, b) for a, b in zip(parameters(resumed), parameters(straight), strict=True))
    for name in ("observation_normaliser", "goal_normaliser"):
        resumed_state, straight_state = (getattr(m.learner, name).state_dict() for m in (resumed, straight))
        assert resumed_state["count"] == straight_state["count"] == 200
        np.testing.assert_array_equal(resumed_state["sum"], straight_state["sum"])
    protocol = protocol_for(TASK)
    assert protocol.evaluate(resumed).metrics == protocol.evaluate(straight).metrics


@pytest.mark.parametrize(
    "task, carries_over", [("goalbench/SawyerDoorResetFree-smoke-v1", True), ("goalbench/SawyerDoor-smoke-v1", False)]
)
def test_the_training_loop_keeps_a_reset_free_task_reset_free(monkeypatch, task, carries_over):
    """Each episode of the loop draws a seed, and a seeded reset starts a task over (Gymnasium's contract); the loop
    resets through envs.core.reset_for_next_episode so Skew-Fit's reset-free door carries hand and door over."""
    method = HER(task, make_config(HERConfig, {**SMALL, "warmup_steps": 1_000}), seed=0)
    horizon = method.horizon
    method.train(horizon)
    end_of_first = method.env.unwrapped.evaluation_state()["achieved_goal"].copy()
    starts = []
    reset = method.env.reset

    def recording_reset(**kwargs):
        observation, info = reset(**kwargs)
        starts.append(method.env.unwrapped.evaluation_state()["achieved_goal"].copy())
        return observation, info

    monkeypatch.setattr(method.env, "reset", recording_reset)
    method.train(horizon)
    # The hand settles a little under mocap at a reset; a start over moves it centimetres (and the door)
    assert (np.abs(starts[0] - end_of_first).max() < 2e-3) == carries_over, starts[0] - end_of_first
