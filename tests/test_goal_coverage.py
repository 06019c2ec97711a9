"""Goal coverage in ground-truth state space (issue 6's entropy proxy): nearest-latent mapping, the entropy's range,
bad input, and RIG's diagnostics (the coverage entropies, the pickup count) leaving training untouched."""

from __future__ import annotations

import numpy as np
import pytest
from goalbench.baselines.core.goal_coverage import GoalCoverage
from goalbench.baselines.rig import RIG, RIGConfig
from goalbench.benchmark.interfaces import make_config
from rendering import requires_gl

SMALL = {
    "pretrain_images": 20,
    "pretrain_batches": 2,
    "vae_batch_size": 8,
    "warmup_steps": 10,
    "vae_train_every": 0,
    "prior_images": 10,
    "buffer_capacity": 400,
    "latent_dim": 4,
    "td3": {"hidden_sizes": [16, 16], "batch_size": 8},
}


def test_stored_latents_map_to_their_own_states_and_entropy_spans_the_grid():
    coverage = GoalCoverage(num_rows=4, coverage_dims=(1,), low=np.array([0.0]), high=np.array([1.0]), bins=2)
    coverage.record(np.arange(4), np.array([[9.0, 0.1], [9.0, 0.2], [9.0, 0.8], [9.0, 0.9]]))
    latents = np.array([[0.0, 0.0], [0.1, 0.0], [5.0, 5.0], [5.1, 5.0]])
    rows = np.arange(4)
    assert coverage.entropy_of_latents(latents[:2], rows, latents) == 0.0  # both in the first cell
    assert coverage.entropy_of_latents(latents[[0, 3]], rows, latents) == pytest.approx(np.log(2))
    # A generated latent near the second pair takes its nearest stored state's cell.
    assert coverage.entropy_of_latents(np.array([[0.0, 0.1], [4.0, 4.0]]), rows, latents) == pytest.approx(np.log(2))
    assert coverage.entropy(np.array([[-3.0], [7.0]])) == pytest.approx(np.log(2))  # clipped onto the edge cells


def test_bad_coverage_input_is_refused():
    with pytest.raises(ValueError, match="coverage_dims is empty"):
        GoalCoverage(4, (), np.zeros(0), np.zeros(0))
    with pytest.raises(ValueError, match="high > low"):
        GoalCoverage(4, (0,), np.array([1.0]), np.array([0.0]))
    coverage = GoalCoverage(4, (2,), np.array([0.0]), np.array([1.0]))
    with pytest.raises(ValueError, match="states must be"):
        coverage.record(np.arange(2), np.zeros((2, 2)))  # dimension 2 is missing


@requires_gl
def test_rig_logs_coverage_and_pickups_without_disturbing_training():
    method = RIG("goalbench/VisualPickup-smoke-v1", make_config(RIGConfig, SMALL), seed=0)
    diagnostics = method.train(2 * method.horizon)
    assert 0.0 <= diagnostics["goal_coverage_entropy"] <= np.log(121)
    assert 0.0 <= diagnostics["buffer_coverage_entropy"] <= np.log(121)
    before = diagnostics["cumulative_pickups"]
    lifted = [False, True, True, False, True]  # two lifts; holding the object counts once
    method._record_ground_truth([{"picked_up": flag, "state_achieved_goal": np.zeros(4)} for flag in lifted])
    assert method._exploration_diagnostics()["cumulative_pickups"] == before + 2
    rng_state, torch_state = method.rng.bit_generator.state, method.generator.get_state()
    method._exploration_diagnostics()
    assert method.rng.bit_generator.state == rng_state
    assert np.array_equal(method.generator.get_state().numpy(), torch_state.numpy())


@requires_gl
def test_door_coverage_is_measured_on_the_angle():
    method = RIG("goalbench/VisualDoor-smoke-v1", make_config(RIGConfig, SMALL), seed=0)
    assert method.coverage.coverage_dims == (3,)
    diagnostics = method.train(method.horizon)
    assert 0.0 <= diagnostics["goal_coverage_entropy"] <= np.log(11)
    assert "cumulative_pickups" not in diagnostics  # the door has no object to pick up
