"""Sawyer Reach XY and its image version Visual Reacher: geometry, control, goal images, the fixed evaluator."""

from __future__ import annotations

import goalbench.envs  # noqa: F401
import gymnasium as gym
import numpy as np
import pytest
from goalbench.benchmark.sawyer_reach import SawyerReachProtocol
from goalbench.envs.sawyer_reach import ACTION_SCALE, HAND_HIGH, HAND_LOW, START, SUCCESS_DISTANCE
from policies import PolicyMethod
from rendering import requires_gl

STATE = "goalbench/SawyerReachXY-v1"
IMAGE = "goalbench/VisualReacher-v1"


def greedy(observation: dict[str, np.ndarray]) -> np.ndarray:
    """Full speed towards the goal, in units of the action scale (needs the state version's observations)."""
    return np.clip((observation["desired_goal"] - observation["observation"]) / ACTION_SCALE, -1.0, 1.0)


def test_hand_starts_at_the_authors_start_and_moves_an_action_scale_per_step():
    env = gym.make(STATE).unwrapped
    observation, _ = env.reset(seed=0, options={"goal": np.array([0.1, 0.7])})
    np.testing.assert_allclose(observation["observation"], START, atol=0.005)
    positions = [env.step(np.array([1.0, 1.0]))[0]["observation"] for _ in range(6)]
    steps = np.diff(positions, axis=0)
    np.testing.assert_allclose(steps[1:], ACTION_SCALE, atol=0.002)  # after the first step of a motion
    assert abs(env.scene.hand_position()[2] - 0.055) < 0.005  # the rectangle is parallel to the table


def test_hand_stays_in_its_box_and_goals_are_uniform_in_it():
    env = gym.make(STATE).unwrapped
    env.reset(seed=0)
    for _ in range(20):
        observation, *_ = env.step(np.array([-1.0, 1.0]))
    np.testing.assert_allclose(observation["observation"], [HAND_LOW[0], HAND_HIGH[1]], atol=0.005)
    goals = env.sample_goals(5000, np.random.default_rng(0))
    assert np.all(goals >= HAND_LOW) and np.all(goals <= HAND_HIGH)
    np.testing.assert_allclose(goals.mean(axis=0), (HAND_LOW + HAND_HIGH) / 2, atol=0.005)


def test_bad_reset_options_and_actions_are_refused_with_the_valid_range():
    env = gym.make(STATE).unwrapped
    with pytest.raises(ValueError, match=r"outside the hand box x ∈ \[-0.2, 0.2\]"):
        env.reset(options={"goal": np.array([0.5, 0.6])})
    with pytest.raises(ValueError, match="shape \\(2,\\)"):
        env.reset(options={"start_state": np.zeros(3)})
    with pytest.raises(ValueError, match="unknown reset option"):
        env.reset(options={"speed": 1})
    env.reset(seed=0)
    with pytest.raises(ValueError, match="finite hand XY displacement"):
        env.step(np.array([np.nan, 0.0]))


@requires_gl
def test_image_version_sees_pixels_and_its_goal_image_shows_the_goal_state():
    env = gym.make(IMAGE).unwrapped
    goal = np.array([0.15, 0.7])
    observation, _ = env.reset(seed=0, options={"goal": goal})
    assert observation["observation"].shape == (48, 48, 3) and observation["observation"].dtype == np.uint8
    start_gap = -float(env.compute_reward(observation["achieved_goal"], observation["desired_goal"], None))
    for _ in range(25):  # a privileged controller: the test reads the ground truth the agent never gets
        hand = env.evaluation_state()["achieved_goal"]
        observation, reward, *_ = env.step(np.clip((goal - hand) / ACTION_SCALE, -1.0, 1.0))
    assert float(env.goal_distance(env.evaluation_state()["achieved_goal"], goal)["distance"]) < 0.005
    # At the goal the view is close to the goal image (the arm's redundant joint may sit slightly differently).
    assert -reward < 0.25 * start_gap, (reward, start_gap)
    other = env.goal_image(np.array([-0.15, 0.6]))
    assert -float(env.compute_reward(other, observation["desired_goal"], None)) > 0.5 * start_gap


@requires_gl
def test_goal_markers_never_appear_in_the_agent_view():
    env = gym.make(STATE).unwrapped
    env.reset(seed=0, options={"goal": np.array([-0.15, 0.6])})
    views = []
    for marker in ([-0.15, 0.6, 0.055], [0.15, 0.7, 0.055]):  # each move recomputes the kinematics, so both
        env.scene.set_site_position("hand_goal", np.array(marker))  # views show the same arm pose
        views.append(env.scene.render_view(48, 48, env.view_camera))
    np.testing.assert_array_equal(views[0], views[1])
    env.render_mode = "rgb_array"
    assert env.render().shape == (128, 128, 3)


@requires_gl
def test_agent_views_draw_simplified_arm_meshes_in_the_full_models_poses():
    """The view model's decimated meshes keep every geom where the simulated model puts it: the fast view and a
    view of the full meshes (same settings) differ only along mesh outlines, and decimation is deterministic."""
    import copy

    from goalbench.envs.sawyer_scene import VIEW_MESH_FACES, simplify_view_meshes

    env = gym.make(STATE).unwrapped
    env.reset(seed=0, options={"goal": np.array([0.1, 0.7])})
    scene = env.scene
    assert scene.model.mesh_facenum.max() > 10 * VIEW_MESH_FACES
    assert scene._view_model.mesh_facenum.sum() < scene.model.mesh_facenum.sum() / 5
    full = copy.copy(scene.model)
    full.vis.quality.offsamples = 0
    scene._view_model, fast_model = full, scene._view_model  # render the same state with the full meshes
    scene._view_renderers.clear()
    reference = scene.render_view(48, 48, env.view_camera).astype(float)
    scene._view_model = fast_model
    scene._view_renderers.clear()
    fast = scene.render_view(48, 48, env.view_camera).astype(float)
    changed = np.abs(fast - reference).max(axis=-1) > 30
    assert changed.mean() < 0.03, changed.mean()  # outline pixels only
    again = copy.copy(scene.model)
    simplify_view_meshes(again, VIEW_MESH_FACES)
    np.testing.assert_array_equal(again.mesh_vert, fast_model.mesh_vert)
    np.testing.assert_array_equal(again.mesh_face, fast_model.mesh_face)


def test_evaluator_scores_ground_truth_and_separates_greedy_from_random():
    protocol = SawyerReachProtocol(STATE)
    protocol.verify()
    reached = protocol.evaluate(PolicyMethod(greedy)).metrics
    rng = np.random.default_rng(0)
    wandering = protocol.evaluate(PolicyMethod(lambda o: rng.uniform(-1, 1, 2))).metrics
    assert reached["success_final"] == 1.0 and reached["final_distance"] < 0.01
    assert wandering["final_distance"] > 2 * SUCCESS_DISTANCE and wandering["success_final"] < 0.2
    assert "normalised_final_distance" not in reached  # RIG reports metres


@requires_gl
def test_image_evaluator_pins_the_same_goals_and_scores_ground_truth():
    state, image = (
        SawyerReachProtocol("goalbench/SawyerReachXY-smoke-v1"),
        SawyerReachProtocol("goalbench/VisualReacher-smoke-v1"),
    )
    image.verify()
    np.testing.assert_array_equal(state.cases()["goals"], image.cases()["goals"])
    result = image.evaluate(PolicyMethod(lambda o: np.zeros(2)))
    distances = np.linalg.norm(image.cases()["goals"] - START, axis=1)
    np.testing.assert_allclose(result.artifacts["per_episode/final_distance"], distances, atol=0.005)
    assert result.rollouts[0]["observation"].dtype == np.uint8
