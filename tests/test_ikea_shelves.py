"""Tests for DisCo RL's IKEA shelves + pole (thesis §5.1.4, App. E.1.2-E.1.3; a numpy re-implementation): the 19-D
state, grasping, welding, ignored colliding actions, batched rules, bad input, and the fixed evaluator's count under
a scripted assembler and random actions."""

from __future__ import annotations

import goalbench.envs  # noqa: F401
import gymnasium as gym
import numpy as np
import pytest
from goalbench.benchmark.ikea_shelves import IkeaShelvesProtocol
from goalbench.envs.ikea_shelves import (
    EFFECTOR,
    GRASPING,
    POLE,
    SHELVES,
    STATE_DIM,
    WELDED,
    IkeaShelvesEnv,
    assembled_states,
    assembly_counts,
    random_states,
    shelf_positions,
    sites,
    step_states,
)
from policies import PolicyMethod, ikea_assembler, random_actions

TASK, SMOKE = "goalbench/IkeaShelves-v1", "goalbench/IkeaShelves-smoke-v1"


def scene(effector, pole, *shelves, welded=(0, 0, 0), grasping=0.0):
    state = np.zeros(STATE_DIM)
    state[EFFECTOR], state[GRASPING], state[POLE] = effector, grasping, pole
    state[SHELVES] = np.concatenate(shelves)
    state[WELDED] = welded
    return state


FAR_SHELVES = ([0.4, 0.4, -0.4], [-0.4, 0.4, -0.4], [0.4, -0.4, 0.4])


def act(state, pole_move=(0, 0, 0), effector_move=(0, 0, 0), grasp=-1.0):
    return step_states(state[None], np.r_[pole_move, effector_move, grasp][None])[0]


def test_ids_horizons_spaces_and_seeded_collision_free_starts():
    for task_id, horizon in ((TASK, 100), (SMOKE, 20)):
        assert gym.spec(task_id).max_episode_steps == horizon
    env = gym.make(TASK)
    first, _ = env.reset(seed=3)
    again, _ = env.reset(seed=3)
    assert first["observation"].shape == (STATE_DIM,) == (19,) and env.action_space.shape == (7,)
    np.testing.assert_array_equal(first["observation"], again["observation"])
    assert env.observation_space.contains(first)
    starts = random_states(200, np.random.default_rng(0))
    assert np.all(starts[:, WELDED] == 0) and np.all(starts[:, GRASPING] == 0)
    assert np.all(np.linalg.norm(shelf_positions(starts) - sites(starts[:, POLE]), axis=-1) > 0.2)
    assert assembled_states(0, np.random.default_rng(1)).shape == random_states(0, np.random.default_rng(1)).shape
    goals = assembled_states(50, np.random.default_rng(1))
    np.testing.assert_array_equal(assembly_counts(goals, goals), 4.0)
    assert np.all(np.abs(goals[:, SHELVES]) <= 0.5)  # the assembled shelves stay inside the area
    env.close()


def test_grasp_inside_a_shelf_carries_it_and_a_free_effector_passes_through():
    state = scene([0.35, 0.35, -0.395], [0.0, 0.0, 0.0], *FAR_SHELVES)
    assert act(state, effector_move=(-1, 0, 0), grasp=-1.0)[GRASPING] == 0.0
    moved = act(state, effector_move=(-1, 0, 0), grasp=1.0)  # inside shelf 0's box: grasped by its centre
    np.testing.assert_allclose(shelf_positions(moved)[0], [0.30, 0.35, -0.395])
    assert moved[GRASPING] == 1.0
    dropped = act(moved, effector_move=(-1, 0, 0), grasp=-1.0)
    np.testing.assert_allclose(shelf_positions(dropped)[0], [0.30, 0.35, -0.395])
    np.testing.assert_allclose(dropped[EFFECTOR], [0.25, 0.35, -0.395])
    assert dropped[GRASPING] == 0.0
    through = act(scene([0.0, 0.1, 0.0], [0.0, 0.0, 0.0], *FAR_SHELVES), effector_move=(0, -1, 0))
    np.testing.assert_allclose(through[EFFECTOR], [0.0, 0.05, 0.0])  # inside the pole's box: no collision
    far = act(scene([0.0, 0.0, 0.0], [0.0, 0.0, 0.0], *FAR_SHELVES), effector_move=(5, 5, 5), pole_move=(-9, 0, 0))
    np.testing.assert_allclose(far[EFFECTOR], [0.05, 0.05, 0.05])  # at most 0.05 per dimension per step
    np.testing.assert_allclose(far[POLE], [-0.05, 0.0, 0.0])


def test_a_shelf_within_the_weld_distance_is_welded_and_moves_with_the_pole():
    pole = np.array([0.0, 0.0, 0.0])
    site = sites(pole)[1]
    held = scene(site + [0.24, 0, 0], pole, FAR_SHELVES[0], site + [0.24, 0, 0], FAR_SHELVES[2], grasping=1.0)
    assert act(held, effector_move=(1, 0, 0), grasp=1.0)[WELDED].sum() == 0  # carried away: 0.29 from the site
    welded = act(held, effector_move=(-1, 0, 0), grasp=1.0)  # 0.24 -> 0.19 from the site: welded and released
    np.testing.assert_allclose(shelf_positions(welded)[1], site)
    assert welded[WELDED].tolist() == [0, 1, 0] and welded[GRASPING] == 0.0
    carried = act(welded, pole_move=(0, 1, 0))
    np.testing.assert_allclose(shelf_positions(carried)[1], site + [0, 0.05, 0])
    assert assembly_counts(carried, carried) == 2.0  # one shelf welded, the pole at its own place


def test_a_colliding_action_is_ignored_and_the_state_stays():
    """Shelf 0, held, carried up into shelf 1 just above it: the whole action (the pole's move too) is ignored. (A
    shelf cannot touch the pole without coming within the weld distance of a site: it is welded instead.)"""
    below, above = np.array([0.3, 0.3, -0.3]), np.array([0.3, 0.3, -0.28])  # touching: the boxes are 0.02 thick
    state = scene(below, [0.0, 0.0, 0.0], below, above, FAR_SHELVES[2], grasping=1.0)
    pushed = act(state, pole_move=(-1, 0, 0), effector_move=(0, 0, 1), grasp=1.0)  # its end clear, its path not
    np.testing.assert_array_equal(pushed, state)
    away = act(state, pole_move=(-1, 0, 0), effector_move=(0, 0, -1), grasp=1.0)
    np.testing.assert_allclose(shelf_positions(away)[0], below - [0, 0, 0.05])
    assert away[POLE][0] == -0.05


def test_bad_input_names_the_value_and_what_is_valid():
    env = IkeaShelvesEnv()
    env.reset(seed=0)
    with pytest.raises(ValueError, match="an IKEA action is 7 finite numbers"):
        env.step(np.zeros(6))
    with pytest.raises(ValueError, match=r"an IKEA goal is 19 finite numbers \(effector_x"):
        env.reset(options={"goal": np.zeros(18)})
    with pytest.raises(ValueError, match="flags in \\[0, 1\\]"):
        env.reset(options={"start_state": np.full(19, 2.0)})
    with pytest.raises(ValueError, match=r"need states of shape \(n, 19\) and actions of shape \(n, 7\)"):
        step_states(np.zeros((2, 19)), np.zeros((3, 7)))


def test_evaluator_counts_a_scripted_assembler_far_above_random_actions():
    """The count is shelves welded plus the pole within 0.10 of its goal (0-4): the scripted assembler (which walks
    round collisions) gets most of the four in 100 steps, random actions under one; smoke-horizon episodes fewer."""
    protocol = IkeaShelvesProtocol(TASK)
    protocol.verify()
    scripted = protocol.evaluate(PolicyMethod(ikea_assembler)).metrics
    random = protocol.evaluate(PolicyMethod(random_actions(7, seed=0))).metrics
    assert scripted["assembled_final"] > 2.5 and scripted["success_final"] > 0.4
    assert scripted["assembled_any"] >= scripted["assembled_final"]
    assert scripted["assembled_final"] == pytest.approx(
        scripted["shelves_welded_final"] + scripted["pole_at_goal_final"]
    )
    assert random["assembled_final"] < 0.8 and random["success_final"] == 0.0
    short = IkeaShelvesProtocol(SMOKE).evaluate(PolicyMethod(ikea_assembler))
    assert short.metrics["assembled_final"] < scripted["assembled_final"]
    strips = short.artifacts["rollout_strips"]  # the goal's outlines, then frames from the first to the last step
    assert strips.shape == (3, 7, 64, 64, 3) and not np.array_equal(strips[0, 1], strips[0, -1])
    outlines = (strips[0, 0] != strips[0, 0, 0, 0]).any(axis=-1)  # the goal cell: outlines only, thin
    assert 0 < outlines.mean() < (strips[0, 1] != strips[0, 1, 0, 0]).any(axis=-1).mean() + 0.05


def test_the_example_set_welds_each_subtasks_shelf_at_s_fs_pole_and_leaves_the_rest_free():
    """Table E.2's K = 50 per subtask: in subtask i's pairs s has the pole at s_f's place and shelf i welded there;
    the other shelves' welds and the grasp vary, so the fitted p_i(s | s_f) constrains the pole and shelf i, not the
    grasp flag."""
    from goalbench.baselines.disco import DisCoConfig, fit_contexts
    from goalbench.benchmark.interfaces import make_config
    from goalbench.envs.goal_sets import load_goal_set

    pairs = load_goal_set("ikea_shelves")
    assert pairs.shape == (150, 2 * STATE_DIM)
    states, finals = pairs[:, :STATE_DIM], pairs[:, STATE_DIM:]
    np.testing.assert_array_equal(states[:, POLE], finals[:, POLE])
    np.testing.assert_array_equal(finals[:, WELDED], 1.0)
    for shelf in range(3):
        rows = slice(50 * shelf, 50 * (shelf + 1))
        np.testing.assert_array_equal(states[rows, WELDED][:, shelf], 1.0)
        np.testing.assert_allclose(shelf_positions(states[rows])[:, shelf], shelf_positions(finals[rows])[:, shelf])
    assert 0.2 < states[:, GRASPING].mean() < 0.5 and 0.3 < states[:, WELDED].mean() < 0.9
    config = make_config(DisCoConfig, {"examples": "ikea_shelves", "components": 3, "example_noise_std": 0.1})
    for shelf, goal in enumerate(fit_contexts(config, STATE_DIM).conditionals or []):
        diagonal = np.diag(goal.precision)
        assert np.all(diagonal[POLE] > 0.3) and np.all(diagonal[SHELVES][3 * shelf : 3 * shelf + 3] > 0.3)
        assert diagonal[GRASPING] == 0.0 and np.all(diagonal[EFFECTOR] == 0.0)
