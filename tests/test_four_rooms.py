"""Tests for Four Rooms (env), the shared VAE core, idealised Skew-Fit and the coverage evaluator."""

from __future__ import annotations

import math
import pickle
import warnings

import goalbench.envs  # noqa: F401  (registers the task ids)
import gymnasium as gym
import numpy as np
import pytest
import torch
from goalbench.baselines.core.vae import VAE
from goalbench.baselines.skewfit_idealised import IdealisedSkewFit, IdealisedSkewFitConfig
from goalbench.benchmark.four_rooms import FourRoomsCoverageProtocol
from goalbench.benchmark.interfaces import Method, make_config
from goalbench.envs.four_rooms import FourRoomsEnv
from gymnasium.utils.env_checker import check_env

TASK_IDS = ("goalbench/FourRooms-v1", "goalbench/FourRooms-smoke-v1")
SMOKE = "goalbench/FourRooms-smoke-v1"


@pytest.fixture(scope="module")
def env() -> FourRoomsEnv:
    return FourRoomsEnv(max_episode_steps=8)


# --- environment --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("task_id", TASK_IDS)
def test_check_env(task_id: str) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the checker only advises a [-1, 1] action box; positions are [0, 11]
        check_env(gym.make(task_id).unwrapped)


def test_registered_horizons() -> None:
    assert gym.make(TASK_IDS[0]).unwrapped.max_episode_steps == 8
    assert gym.make(TASK_IDS[1]).unwrapped.max_episode_steps == 4


def test_seeded_determinism() -> None:
    actions = np.random.default_rng(0).uniform(0.0, 11.0, size=(8, 2))

    def episode() -> list[np.ndarray]:
        env = gym.make(TASK_IDS[0])
        observation, _ = env.reset(seed=5)
        trace = [observation["observation"], observation["desired_goal"]]
        for action in actions:
            observation, reward, _, truncated, _ = env.step(action)
            trace += [observation["observation"], np.array([reward])]
        assert truncated
        return trace

    first, second = episode(), episode()
    for a, b in zip(first, second):
        np.testing.assert_array_equal(a, b)


def test_layout(env: FourRoomsEnv) -> None:
    valid = env.valid_mask()
    assert valid.shape == (11, 11) and valid.sum() == 104
    assert not valid[:, 5].all() and valid[2, 5] and valid[9, 5]  # vertical wall with its two doors
    assert valid[5, 1] and not valid[5, 0] and valid[6, 8] and not valid[6, 9]
    np.testing.assert_allclose(env.start_position, [10.5, 0.5])


def test_wall_blocks_straight_move_across_vertical_wall(env: FourRoomsEnv) -> None:
    np.testing.assert_array_equal(env.move(np.array([4.5, 4.5]), np.array([6.5, 4.5])), [5.0, 4.5])
    np.testing.assert_allclose(env.move(np.array([4.5, 2.5]), np.array([6.5, 2.5])), [6.5, 2.5])  # the door
    env.reset(seed=0, options={"start_state": np.array([4.5, 4.5]), "goal": np.array([6.5, 4.5])})
    observation, *_ = env.step(np.array([6.5, 4.5]))
    assert observation["observation"][0] <= 5.0  # the displacement noise is stopped by the wall too


def test_moves_never_enter_walls_and_reach_free_targets(env: FourRoomsEnv) -> None:
    rng = np.random.default_rng(1)
    starts = env.sample_goals(2000, rng)
    targets = rng.uniform(-1.0, 12.0, size=(2000, 2))
    final = env.move(starts, targets)
    fractions = np.linspace(0.0, 1.0, 301)[:, None, None]
    assert env.is_valid(starts + fractions * (final - starts)).all()  # no travelled point lies inside a wall
    # Every move stops on its straight path, no farther than the target.
    along = np.sum((final - starts) * (targets - starts), axis=1) / np.sum((targets - starts) ** 2, axis=1)
    np.testing.assert_allclose(starts + along[:, None] * (targets - starts), final, atol=1e-9)
    assert np.all((along >= 0.0) & (along <= 1.0 + 1e-12))
    # A move stops short only where its path is about to enter a wall or leave the arena.
    arrived = np.abs(along - 1.0) < 1e-12
    assert 100 < arrived.sum() < 1900
    direction = (targets - starts) / np.linalg.norm(targets - starts, axis=1, keepdims=True)
    beyond = final[~arrived] + 1e-7 * direction[~arrived]
    assert not env.is_valid(beyond).any()


def test_vectorised_compute_reward_matches_loop(env: FourRoomsEnv) -> None:
    rng = np.random.default_rng(2)
    achieved, desired = rng.uniform(0, 11, size=(3, 4, 2)), rng.uniform(0, 11, size=(3, 4, 2))
    rewards = env.compute_reward(achieved, desired, None)
    assert rewards.shape == (3, 4)
    loop = [[-math.dist(achieved[i, j], desired[i, j]) for j in range(4)] for i in range(3)]
    np.testing.assert_allclose(rewards, loop)


def test_project_to_valid(env: FourRoomsEnv) -> None:
    rng = np.random.default_rng(3)
    points = rng.uniform(-2.0, 13.0, size=(5000, 2))
    projected = env.project_to_valid(points)
    cells = env.cell_index(projected)
    assert env.valid_mask()[cells[:, 0], cells[:, 1]].all()
    valid_points = env.sample_goals(1000, rng)
    np.testing.assert_array_equal(env.project_to_valid(valid_points), valid_points)
    # A point inside the vertical wall goes to the nearer face; one above the arena to its edge.
    np.testing.assert_allclose(
        env.project_to_valid(np.array([[5.3, 4.5], [5.8, 7.5], [3.0, 12.0]])), [[5.0, 4.5], [6.0, 7.5], [3.0, 11.0]]
    )
    # Projection is the nearest valid point: no valid sample is closer.
    wall_points = points[~env.is_valid(points)][:200]
    nearest = np.linalg.norm(env.project_to_valid(wall_points) - wall_points, axis=1)
    others = np.linalg.norm(wall_points[:, None] - valid_points[None], axis=-1).min(axis=1)
    assert np.all(nearest <= others + 1e-12)


def test_room_mask(env: FourRoomsEnv) -> None:
    room = env.room_mask(env.start_position)
    assert room.sum() == 30 and room[0:6, 6:11].all()  # the bottom-right room: rows 0-5, columns 6-10
    assert env.room_mask(np.array([0.5, 10.5])).sum() == 25
    with pytest.raises(ValueError, match="door"):
        env.room_mask(np.array([5.5, 2.5]))
    points = env.sample_in_cells(room, 500, np.random.default_rng(0))
    cells = env.cell_index(points)
    assert room[cells[:, 0], cells[:, 1]].all()


def test_reset_rejects_start_inside_a_wall(env: FourRoomsEnv) -> None:
    with pytest.raises(ValueError, match="start_state"):
        env.reset(options={"start_state": np.array([5.5, 5.5])})


# --- VAE core -----------------------------------------------------------------------------------------------


def _trained_vae(data: torch.Tensor, decoder_std: float, steps: int) -> tuple[VAE, torch.Generator]:
    generator = torch.Generator().manual_seed(0)
    vae = VAE(2, 4, hidden_sizes=(64, 64), decoder_std=decoder_std, generator=generator)
    optimizer = torch.optim.Adam(vae.parameters(), lr=1e-3)
    for _ in range(steps):
        batch = data[torch.randint(len(data), (128,), generator=generator)]
        loss = vae.loss(batch, 1.0, generator)
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
    return vae, generator


def test_vae_log_density_prefers_training_data() -> None:
    data = 0.1 * torch.randn(2000, 2, generator=torch.Generator().manual_seed(1)) + 0.5
    vae, generator = _trained_vae(data, decoder_std=0.05, steps=100)
    on_data = vae.log_density(data[:200], generator).mean()
    far_away = vae.log_density(torch.full((200, 2), -2.0), generator).mean()
    assert on_data > far_away + 50.0


def test_vae_density_estimate_integrates_to_one() -> None:
    """The estimate is unbiased for q(x), so its integral over the plane is ≈ 1: checks every constant."""
    data = 0.5 * torch.randn(2000, 2, generator=torch.Generator().manual_seed(2))
    vae, generator = _trained_vae(data, decoder_std=0.3, steps=100)
    axis = torch.linspace(-4.0, 4.0, 121)
    grid = torch.stack(torch.meshgrid(axis, axis, indexing="ij"), dim=-1).reshape(-1, 2)
    density = torch.exp(vae.log_density(grid, generator, num_latents=50))
    integral = float(density.sum() * (axis[1] - axis[0]) ** 2)
    assert integral == pytest.approx(1.0, abs=0.05)


def test_vae_construction_leaves_global_rng_alone() -> None:
    state = torch.get_rng_state()
    first = VAE(2, 3, decoder_std=0.1, generator=torch.Generator().manual_seed(4))
    second = VAE(2, 3, decoder_std=0.1, generator=torch.Generator().manual_seed(4))
    assert torch.equal(state, torch.get_rng_state())
    for a, b in zip(first.parameters(), second.parameters()):
        assert torch.equal(a, b)


# --- idealised Skew-Fit -------------------------------------------------------------------------------------

# Mechanics tests use a tiny network; behaviour tests the thesis's [400, 300] network at a small budget.
TINY = {"hidden_sizes": [32, 32], "vae_batches_per_iteration": 20, "rollouts_per_iteration": 100}
SMALL = {"vae_batches_per_iteration": 50, "rollouts_per_iteration": 200}


def _method(seed: int = 0, **overrides) -> IdealisedSkewFit:
    config = make_config(IdealisedSkewFitConfig, {**TINY, **overrides})
    return IdealisedSkewFit(SMOKE, config, seed=seed)


def test_state_dict_round_trip_continues_identically() -> None:
    method = _method()
    method.train(1)
    state = pickle.loads(pickle.dumps(method.state_dict()))
    expected = method.train(1)
    expected_goals = method.goal_distribution().sample(100, np.random.default_rng(9))

    resumed = _method(seed=123)
    resumed.load_state_dict(state)
    assert resumed.progress == 1
    assert resumed.train(1) == expected
    np.testing.assert_array_equal(resumed.goal_distribution().sample(100, np.random.default_rng(9)), expected_goals)
    for name, array in method.recording().items():
        np.testing.assert_array_equal(resumed.recording()[name], array)


def test_goal_sampling_uses_only_the_callers_rng() -> None:
    method = _method()
    before = method.state_dict()
    sampler = method.goal_distribution()
    first, second = sampler.sample(50, np.random.default_rng(1)), sampler.sample(50, np.random.default_rng(1))
    np.testing.assert_array_equal(first, second)
    after = method.state_dict()
    assert after["numpy_rng"] == before["numpy_rng"]
    assert torch.equal(after["torch_generator"], before["torch_generator"])


def test_initial_goal_distribution_covers_the_start_room(env: FourRoomsEnv) -> None:
    room = env.room_mask(env.start_position)
    goals = _method(**SMALL, hidden_sizes=[400, 300]).goal_distribution().sample(2000, np.random.default_rng(0))
    cells = env.cell_index(env.project_to_valid(goals))
    assert room[cells[:, 0], cells[:, 1]].mean() > 0.95
    assert len(set(map(tuple, cells))) > 20  # spread over most of the room's 30 cells, not a point


def test_initial_buffer(env: FourRoomsEnv) -> None:
    room = env.room_mask(env.start_position)
    cells = env.cell_index(_method().buffer)
    assert len(cells) == TINY["rollouts_per_iteration"] and room[cells[:, 0], cells[:, 1]].all()
    np.testing.assert_array_equal(_method(initial_states="start_state").buffer, [env.start_position])


def _goals_outside_start_room(method: IdealisedSkewFit) -> float:
    env = method.env
    room = env.room_mask(env.start_position)
    goals = env.project_to_valid(method.goal_distribution().sample(2000, np.random.default_rng(0)))
    cells = env.cell_index(goals)
    return float(np.mean(~room[cells[:, 0], cells[:, 1]]))


def test_skewing_proposes_goals_beyond_the_start_room() -> None:
    """Fig 3.11's mechanism at a tiny budget (3 iterations of 50 batches, 200 rollouts).

    Measured over seeds 0-5, the share of projected goals outside the start room was 0.06-0.38 for α = −1 and
    0.004-0.033 for α = 0. The goal entropy itself is not yet ordered at this budget (α = −1 dips while its
    skew weights sit on a few frontier states), so it is not what this test checks.
    """
    plain, skewed = (_method(alpha=alpha, **SMALL, hidden_sizes=[400, 300]) for alpha in (0.0, -1.0))
    plain.train(3)
    skewed.train(3)
    outside_plain, outside_skewed = _goals_outside_start_room(plain), _goals_outside_start_room(skewed)
    assert outside_plain < 0.05
    assert outside_skewed > 2.0 * outside_plain + 0.02


def test_recording_and_diagnostics() -> None:
    method = _method()
    diagnostics = method.train(2)
    assert diagnostics["buffer_size"] == 3 * TINY["rollouts_per_iteration"]  # start-room states + 2 iterations
    assert 0.0 < diagnostics["skew_weight_ess_fraction"] <= 1.0
    recording = method.recording()
    assert recording["proposed_goals"].shape == (TINY["rollouts_per_iteration"], 2)
    assert recording["visited_states"].shape == (300, 2) and recording["skewed_samples"].shape[1] == 2


def test_alpha_zero_is_unweighted() -> None:
    method = _method(alpha=0.0)
    assert method.train(1)["skew_weight_ess_fraction"] == pytest.approx(1.0)


def test_config_validation() -> None:
    with pytest.raises(ValueError, match="alpha"):
        IdealisedSkewFitConfig(alpha=0.5)
    with pytest.raises(ValueError, match="unknown config key"):
        make_config(IdealisedSkewFitConfig, {"alpah": -1.0})
    with pytest.raises(ValueError, match="FourRooms"):
        IdealisedSkewFit("goalbench/Box2DGrid-v1", IdealisedSkewFitConfig(), seed=0)


# --- coverage protocol --------------------------------------------------------------------------------------


class _SamplerMethod(Method):
    """A stand-in method whose goal distribution is a fixed function of the caller's RNG."""

    name = "test-sampler"
    config_class = dict
    budget_unit = "iterations"

    def __init__(self, sample) -> None:
        super().__init__(SMOKE, {}, seed=0)
        self._sample = sample

    progress = 0

    def train(self, units: int) -> dict[str, float]:
        return {}

    def state_dict(self) -> dict:
        return {}

    def load_state_dict(self, state: dict) -> None:
        pass

    def goal_distribution(self):
        method = self

        class Sampler:
            def sample(self, n: int, rng: np.random.Generator) -> np.ndarray:
                return method._sample(n, rng)

        return Sampler()


def test_protocol_uniform_and_point_mass(env: FourRoomsEnv) -> None:
    protocol = FourRoomsCoverageProtocol(TASK_IDS[0])
    uniform = protocol.evaluate(_SamplerMethod(env.sample_goals))
    assert uniform.metrics["goal_entropy"] == pytest.approx(math.log(104), abs=0.02)
    assert uniform.metrics["goal_entropy_fraction"] == pytest.approx(1.0, abs=0.005)
    assert uniform.metrics["valid_cell_coverage"] == 1.0
    assert uniform.artifacts["goal_histogram"].sum() == 10_000
    assert uniform.artifacts["goal_histogram"][~env.valid_mask()].sum() == 0

    point = protocol.evaluate(_SamplerMethod(lambda n, rng: np.tile([5.6, 5.4], (n, 1))))  # inside a wall
    assert point.metrics["goal_entropy"] == 0.0 and point.metrics["goal_entropy_raw"] == 0.0
    assert point.metrics["valid_cell_coverage"] == pytest.approx(1 / 104)
    assert point.rollouts[0]["proposed_goals"].shape == (2000, 2)


def test_protocol_is_deterministic() -> None:
    protocol = FourRoomsCoverageProtocol(SMOKE)
    method = _method()
    method.train(1)
    first, second = protocol.evaluate(method), protocol.evaluate(method)
    assert first.metrics == second.metrics
    np.testing.assert_array_equal(first.artifacts["goal_histogram"], second.artifacts["goal_histogram"])
    assert protocol.parameters() == {"num_samples": 2000, "grid_size": 11, "env_size": 11.0}


def test_protocol_rejects_other_tasks() -> None:
    with pytest.raises(ValueError, match="FourRooms"):
        FourRoomsCoverageProtocol("goalbench/Box2DGrid-v1")
