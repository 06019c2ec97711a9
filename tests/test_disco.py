"""DisCo RL, Conditional DisCo RL, VICE and VICE per subtask (baselines/disco.py, vice.py, vice_stages.py) and the
goal distributions they fit from the tasks' example sets: each test breaks when the part it names does."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch
from goalbench.baselines.core.replay import Strategy
from goalbench.baselines.disco import GoalContexts, fit_contexts
from goalbench.envs.flat_world import GMM_LOCATIONS, STATE_DIM, gmm_example_modes, object_positions, subtask_examples
from goalbench.envs.goal_distributions import ConditionalGoal, MixtureGoal, fit_mixture
from goalbench.envs.goal_sets import load_goal_set
from helpers import build

FLAT = "goalbench/FlatWorld-smoke-v1"  # horizon 20
GMM = "goalbench/FlatWorldGMM-smoke-v1"
TINY = {"warmup_steps": 15, "buffer_capacity": 2000, "sac": {"hidden_sizes": [16, 16], "batch_size": 64}}
MIXTURE_FRACTIONS = {"future_fraction": 0.0, "distribution_fraction": 0.0}  # one fixed distribution: no relabelling
MIXTURE = {"family": "mixture", "examples": "flat_world_gmm", **MIXTURE_FRACTIONS}


def assert_masks(precision: np.ndarray, index: int) -> None:
    """The processed precision constrains object ``index``'s two coordinates (about 1) and zeroes everything else."""
    mask = object_mask(index)
    np.testing.assert_allclose(precision, mask, atol=0.02)
    np.testing.assert_array_equal(precision[mask == 0], 0.0)


def object_mask(index: int) -> np.ndarray:
    mask = np.zeros((STATE_DIM, STATE_DIM))
    mask[2 + 2 * index, 2 + 2 * index] = mask[3 + 2 * index, 3 + 2 * index] = 1.0
    return mask


# --- the fitted distributions -----------------------------------------------------------------------------------


def test_the_labelled_mixture_puts_a_mode_on_each_place_and_constrains_object_0_only():
    examples = load_goal_set("flat_world_gmm")
    mixture = fit_mixture(examples, gmm_example_modes(len(examples)), 0.01, np.random.default_rng(0))
    np.testing.assert_allclose(mixture.means[:, 2:4], GMM_LOCATIONS, atol=0.01)
    assert_masks(mixture.precision, 0)  # App. E.1.4.2's thresholding
    states = np.random.default_rng(1).uniform(-4, 4, size=(200, STATE_DIM))
    moved = states.copy()
    moved[:, 2:4] = GMM_LOCATIONS[np.arange(200) % 4]
    at_place = mixture.log_likelihood(moved)  # log w_m: the other places are 4 units away (terms of e^−8)
    np.testing.assert_allclose(at_place, np.log(mixture.weights[np.arange(200) % 4]), atol=1e-3)
    assert mixture.log_likelihood(states).mean() < at_place.mean() - 1.0
    others = moved.copy()
    others[:, [0, 1, 4, 5, 6, 7, 8, 9]] = 0.0  # the agent and the other objects do not matter
    np.testing.assert_allclose(mixture.log_likelihood(others), mixture.log_likelihood(moved))


def test_mixture_inputs_are_checked():
    with pytest.raises(ValueError, match="sum to 1"):
        MixtureGoal(np.array([0.5, 0.6]), np.zeros((2, 3)), np.eye(3))
    with pytest.raises(ValueError, match="one integer >= 0 per example"):
        fit_mixture(np.zeros((8, 3)), np.zeros(7, dtype=int), 0.01, np.random.default_rng(0))
    with pytest.raises(ValueError, match="at least 2 examples"):
        fit_mixture(
            np.random.default_rng(0).normal(size=(5, 3)), np.array([0, 0, 0, 0, 1]), 0.01, np.random.default_rng(0)
        )
    with pytest.raises(ValueError, match="NaN"):
        fit_mixture(np.full((4, 3), np.nan), np.array([0, 0, 1, 1]), 0.01, np.random.default_rng(0))


@pytest.mark.parametrize("subtask", range(4))
def test_each_conditional_follows_s_f_on_its_own_object_and_ignores_the_rest(subtask):
    states, finals = subtask_examples(load_goal_set("flat_world_objects"), 4)[subtask]
    goal = ConditionalGoal.fit(states, finals, 0.01, np.random.default_rng(subtask))
    assert_masks(goal.precision, subtask)
    final = np.random.default_rng(9).uniform(-4, 4, size=(50, STATE_DIM))
    means = goal.means(final)
    np.testing.assert_allclose(object_positions(means)[:, subtask], object_positions(final)[:, subtask], atol=0.05)


def test_contexts_score_a_batch_as_each_subtasks_conditional_does():
    contexts = fit_contexts(build("disco", FLAT, TINY).config, STATE_DIM)
    assert contexts.conditionals is not None
    rng = np.random.default_rng(0)
    finals, states = rng.uniform(-4, 4, size=(2, 40, STATE_DIM))
    components = rng.integers(4, size=40)
    stored = np.stack([contexts.context(f, int(c)) for f, c in zip(finals, components)])
    rewards = contexts.log_likelihood(states, stored)
    for row, (final, state, component) in enumerate(zip(finals, states, components)):
        goal = contexts.conditionals[component]
        offset = state - goal.means(final)
        assert rewards[row] == pytest.approx(-0.5 * offset @ goal.precision @ offset, rel=1e-5, abs=1e-5)
    features = contexts.features(stored)
    assert features.shape == (40, STATE_DIM + STATE_DIM**2)
    for row in range(40):
        assert_masks(features[row, STATE_DIM:].reshape(STATE_DIM, STATE_DIM), components[row])
    with pytest.raises(ValueError, match=r"contexts must be \(B, 14\)"):
        contexts.log_likelihood(states, stored[:, :10])


# --- DisCo's training --------------------------------------------------------------------------------------------


def trained(config: dict, steps: int = 200, task: str = FLAT, seed: int = 0):
    method = build("disco", task, {**TINY, **config}, seed=seed)
    method.train(steps)
    return method


def test_exploration_visits_every_subtask_in_turn_or_keeps_one():
    method = build("disco", FLAT, TINY)
    observation, _ = method.env.reset(seed=0)
    sequential = 0
    for _ in range(200):
        method.exploration_goal(observation)
        quarters = method.schedule[:20].reshape(4, 5)
        assert np.all(quarters == quarters[:, :1])  # H/M = 5 steps per subtask
        visited = set(quarters[:, 0].tolist())
        assert len(visited) in (1, 4)
        sequential += len(visited) == 4
    assert 70 < sequential < 130  # sequential_fraction 0.5


def test_off_policy_exploration_draws_only_the_first_components_and_relabels_with_all():
    """App. E.1.3: exploring with the 4 single-object distributions of the 10 never pursues a pair, while the relabelled
    training contexts still cover all 10, so the pairs are learned off-policy."""
    config = {**TINY, "examples": "flat_world_off_policy", "components": 10, "exploration_components": 4}
    method = trained(config, task="goalbench/FlatWorldPair-smoke-v1")
    observation, _ = method.env.reset(seed=0)
    drawn = set()
    for _ in range(100):
        method.exploration_goal(observation)
        drawn |= set(method.schedule.tolist())
    assert drawn == {0, 1, 2, 3}
    batch = method.buffer.sample(512, method.rng)
    subtasks = method.relabelled_contexts(batch)[:, STATE_DIM:].argmax(axis=1)
    assert set(subtasks.tolist()) == set(range(10))


def relabelled(config: dict, batches: int = 20):
    method = trained(config)
    d = STATE_DIM
    rows = []
    for _ in range(batches):
        batch = method.buffer.sample(method.batch_size, method.rng)
        rows.append((batch, method.relabelled_contexts(batch)))
    return method, d, rows


def test_relabelling_moves_s_f_and_the_subtask_at_the_configured_rates():
    method, d, rows = relabelled({})
    moved_goal = moved_subtask = total = 0
    for batch, contexts in rows:
        stored = batch.desired_goal.astype(np.float64)
        future = batch.strategy == Strategy.FUTURE
        np.testing.assert_array_equal(contexts[future, :d], stored[future, :d])  # the buffer's later state
        changed = ~np.all(np.isclose(contexts[:, :d], batch.desired_goal[:, :d]), axis=1)
        original_subtask = np.argmax(batch.achieved_goal[:, d:], axis=1)
        moved_goal += int((changed | future).sum())
        moved_subtask += int((np.argmax(contexts[:, d:], axis=1) != original_subtask).sum())
        total += len(contexts)
    assert 0.72 < moved_goal / total < 0.88  # future 0.4 + distribution 0.4
    assert 0.5 < moved_subtask / total < 0.7  # 80% get a uniform subtask: 3/4 of them a new one


def test_without_covariance_relabelling_every_row_keeps_its_own_subtask():
    _, d, rows = relabelled({"relabel_covariance": False})
    for batch, contexts in rows:
        np.testing.assert_array_equal(np.argmax(contexts[:, d:], 1), np.argmax(batch.achieved_goal[:, d:], 1))


def test_without_mean_relabelling_s_f_stays_and_only_the_subtask_moves():
    _, d, rows = relabelled({"relabel_mean": False})
    moved = 0
    for batch, contexts in rows:
        assert not np.any(batch.strategy == Strategy.FUTURE)
        np.testing.assert_array_equal(contexts[:, :d], batch.desired_goal[:, :d])
        moved += int((np.argmax(contexts[:, d:], 1) != np.argmax(batch.desired_goal[:, d:], 1)).sum())
    assert moved > 0


def test_without_either_the_stored_contexts_are_the_training_contexts():
    _, _, rows = relabelled({"relabel_mean": False, "relabel_covariance": False})
    for batch, contexts in rows:
        np.testing.assert_array_equal(contexts, batch.desired_goal)


def test_the_training_reward_is_the_log_likelihood_of_the_next_state_under_the_relabelled_goal():
    method = trained({})
    state = method.rng.bit_generator.state
    batch = method.training_batch()
    method.rng.bit_generator.state = state
    raw = method.buffer.sample(method.batch_size, method.rng)
    contexts = method.relabelled_contexts(raw)
    np.testing.assert_allclose(batch.reward, method.contexts.log_likelihood(raw.next_observation, contexts), rtol=1e-6)
    np.testing.assert_allclose(batch.desired_goal, method.contexts.features(contexts))
    assert batch.desired_goal.shape[1] == method.contexts.feature_dim


def test_the_agent_conditions_on_the_subtask_the_task_announces():
    method = trained({})
    agent = method.agent()
    observation, _ = gym.make(FLAT).reset(seed=3)
    actions = []
    for subtask in range(4):
        agent.reset(observation, 20)
        actions.append(agent.act({**observation, "subtask": np.eye(4)[subtask]}))
    assert len({tuple(np.round(a, 6)) for a in actions}) == 4
    with pytest.raises(ValueError, match="needs a 'subtask' one-hot"):
        agent.act({key: value for key, value in observation.items() if key != "subtask"})


def test_flat_world_announces_each_subtask_for_a_quarter_of_the_horizon():
    env = gym.make(FLAT)
    observation, _ = env.reset(seed=0)
    focus = [int(np.argmax(observation["subtask"]))]
    for _ in range(20):
        observation, *_ = env.step(np.zeros(3))
        focus.append(int(np.argmax(observation["subtask"])))
    assert focus == [0] * 5 + [1] * 5 + [2] * 5 + [3] * 6


def test_disco_on_the_gmm_task_scores_states_with_the_mixture():
    method = trained(MIXTURE, task=GMM)
    assert method.contexts.mixture is not None
    batch = method.training_batch()
    np.testing.assert_allclose(batch.reward, method.contexts.mixture.log_likelihood(batch.next_observation), rtol=1e-6)


@pytest.mark.parametrize(
    ("config", "message"),
    [
        ({"family": "gaussian"}, "family must be 'conditional' or 'mixture'"),
        ({"examples": "nope"}, "examples must name a goal set"),
        ({"relabel": {"future": 0.5}}, "leave relabel empty"),
        ({"family": "mixture", "examples": "flat_world_gmm"}, "no mean to relabel"),
        ({"future_fraction": 0.7, "distribution_fraction": 0.4}, "at most 1"),
        ({"components": 7}, "in 7 equal blocks"),
    ],
)
def test_bad_disco_configs_are_refused_with_the_field_named(config, message):
    with pytest.raises(ValueError, match=message):
        build("disco", FLAT, {**TINY, **config})


def test_conditional_disco_refuses_a_task_whose_goal_is_not_a_state():
    with pytest.raises(ValueError, match="goal state s_f"):
        build("disco", GMM, {**TINY, "examples": "flat_world_objects"})


def test_contexts_are_a_function_of_the_config_not_the_seed():
    first = build("disco", FLAT, TINY, seed=0).contexts
    second = build("disco", FLAT, TINY, seed=5).contexts
    assert isinstance(first, GoalContexts) and first.conditionals and second.conditionals
    for a, b in zip(first.conditionals, second.conditionals):
        np.testing.assert_array_equal(a.gain, b.gain)


# --- VICE ---------------------------------------------------------------------------------------------------------

VICE_TINY = {**TINY, "classifier_updates": 20, "classifier_batch_size": 64}


@pytest.mark.parametrize("mixup", [1.0, 0.0])
def test_vices_classifier_tells_the_examples_from_the_buffers_states(mixup):
    method = build("vice", GMM, {**VICE_TINY, "mixup_alpha": mixup})
    method.train(200)
    with torch.no_grad():
        examples = method.logits(torch.as_tensor(method.examples, dtype=torch.float32)).mean()
        batch = method.buffer.sample(256, np.random.default_rng(0))
        visited = method.logits(torch.as_tensor(batch.next_observation)).mean()
    assert float(examples) > float(visited) + 0.5


def test_vices_reward_is_the_classifier_logit_of_the_next_state():
    method = build("vice", GMM, VICE_TINY)
    method.train(100)
    batch = method.training_batch()
    with torch.no_grad():
        logits = method.logits(torch.as_tensor(batch.next_observation)).numpy()
    np.testing.assert_allclose(batch.reward, logits, rtol=1e-6)


def test_vice_refuses_examples_of_another_dimension():
    with pytest.raises(ValueError, match="states of the task"):
        build("vice", GMM, {**VICE_TINY, "examples": "flat_world_objects"})


def test_the_sawyers_gaussian_rewards_the_red_block_in_the_tray_wherever_the_tray_is():
    """Fig 5.4's left panel: one Gaussian from sawyer_red_block's states keeps the correlation of the red block's Y with
    the tray's, so a block in the tray scores above the same block on the table beside it at every tray place."""
    from goalbench.envs.sawyer_box import GROUND_Z, IN_TRAY_Z, TRAY, random_states

    config = {"family": "mixture", "examples": "sawyer_red_block", "components": 1}
    method = build("disco", "goalbench/SawyerBoxRedBlock-smoke-v1", {**TINY, **config, **MIXTURE_FRACTIONS})
    mixture = method.contexts.mixture
    assert mixture is not None and mixture.precision[2, TRAY] < 0 < mixture.precision[2, 2]
    base = random_states(1, np.random.default_rng(3))[0]
    for tray in (-0.2, 0.0, 0.25):
        inside, beside = base.copy(), base.copy()
        inside[[2, 3, TRAY]] = tray + 0.03, IN_TRAY_Z, tray
        beside[[2, 3, TRAY]] = tray + (0.3 if tray < 0.1 else -0.3), GROUND_Z, tray
        scores = mixture.log_likelihood(np.stack([inside, beside]))
        assert scores[0] > scores[1] + 0.005, (tray, scores)


# --- VICE per subtask -----------------------------------------------------------------------------------------------

STAGES_TINY = {**VICE_TINY, "classifier_updates": 2, "buffer_capacity": 500}


def test_vice_per_subtask_trains_each_stage_on_its_own_steps_and_data():
    method = build("vice-stages", FLAT, STAGES_TINY)
    method.train(40)
    assert method.progress == 40 and [stage.env_steps for stage in method.stages] == [40] * 4
    assert len({id(stage.buffer) for stage in method.stages}) == 4
    first, second = (stage.buffer.sample(8, np.random.default_rng(0)).observation for stage in method.stages[:2])
    assert not np.allclose(first, second)  # separate episodes, not one shared stream
    for index, stage in enumerate(method.stages):  # each classifier learns subtask index's pairs [s; s_f]
        states, finals = subtask_examples(load_goal_set("flat_world_objects"), 4)[index]
        np.testing.assert_array_equal(stage.examples, np.concatenate([states, finals], axis=1))
        assert stage.config.subtask == index and stage.examples.shape == (30, 2 * STATE_DIM)


def test_a_stages_reward_is_its_classifier_on_the_next_state_and_the_goal():
    stage = build("vice-stages", FLAT, STAGES_TINY).stages[2]
    stage.train(20)
    batch = stage.training_batch()
    inputs = np.concatenate([batch.next_observation, batch.desired_goal], axis=1)
    with torch.no_grad():
        logits = stage.logits(torch.as_tensor(inputs, dtype=torch.float32)).numpy()
    np.testing.assert_allclose(batch.reward, logits, rtol=1e-6)


def test_the_agent_of_the_subtask_in_focus_acts():
    method = build("vice-stages", FLAT, STAGES_TINY)
    method.train(20)
    observation, _ = gym.make(FLAT).reset(seed=0)
    agent = method.agent()
    agent.reset(observation, 20)
    for index, stage in enumerate(method.stages):
        focused = {**observation, "subtask": np.eye(4)[index]}
        np.testing.assert_array_equal(agent.act(focused), stage.agent().act(focused))
    assert not np.allclose(method.stages[0].agent().act(observation), method.stages[1].agent().act(observation))


@pytest.mark.parametrize(
    ("task", "config", "message"),
    [
        (FLAT, {"subtask": 1}, "leave subtask at -1"),
        (GMM, {"examples": "flat_world_gmm"}, "goal states s_f"),
        (FLAT, {"components": 3}, "announcing one of 3 subtasks"),
        ("goalbench/FlatWorldPair-smoke-v1", {"examples": "flat_world_objects"}, "announces 10"),
    ],
)
def test_bad_vice_per_subtask_settings_are_refused(task, config, message):
    with pytest.raises(ValueError, match=message):
        build("vice-stages", task, {**STAGES_TINY, **config})
