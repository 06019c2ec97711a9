"""The resume contract of every registered method (``benchmark/interfaces.py``'s ``Method``): training two
chunks straight through equals training one, pickling ``state_dict()``, loading it into a fresh instance and
training the second there — the same diagnostics, the same evaluation (metrics and every action of its
rollouts) and the same final state, bit for bit. Only the public Method API is used, so the test guards any
rewrite of how a method declares its state.

Each method runs on a smoke task it supports with a tiny config whose first chunk already moves everything the
state holds (learner updates past the warm-up, VAE rounds, skewing, GAN iterations), so a field missing from
the state makes the resumed run diverge in its second chunk.
"""

from __future__ import annotations

import pickle
from typing import Any

import pytest
from goalbench.benchmark.interfaces import make_config
from goalbench.benchmark.registry import BUILTIN_METHODS, load_method, protocol_for
from helpers import SKEWFIT_SMALL, assert_same_state, build, offline_dataset
from rendering import requires_gl

BOX2D = "goalbench/Box2D-smoke-v1"  # horizon 30
REACHER = "goalbench/VisualReacher-smoke-v1"  # 48 px, horizon 15
ANT_MAZE = "goalbench/AntLabyrinth-smoke-v1"  # horizon 50

# Chunks of two episodes: the learner updates once the first is stored, a quarter of an update per step, so
# the first chunk ends with updates made and a fractional update credit carried.
TINY_SAC = {"hidden_sizes": [16, 16], "batch_size": 8}
TINY_TD3 = {"hidden_sizes": [16, 16], "batch_size": 8}
STATE = {"warmup_steps": 15, "buffer_capacity": 600, "updates_per_step": 0.25, "sac": TINY_SAC}
# The Skew-Fit family on images: skewing and VAE rounds from step 10.
IMAGE_SKEW = {
    **SKEWFIT_SMALL,
    "vae_batch_size": 8,
    "warmup_steps": 5,
    "vae_train_every": 10,
    "vae_initial_train_batches": 2,
    "vae_train_batches": 1,
    "prior_images": 10,
    "buffer_capacity": 300,
    "start_skew_steps": 10,
    "num_latents": 2,
    "updates_per_step": 0.25,
    "sac": TINY_SAC,
    "td3": TINY_TD3,
}
RIG_SMALL = {
    "pretrain_images": 10,
    "pretrain_batches": 2,
    "vae_batch_size": 8,
    "warmup_steps": 5,
    "vae_train_every": 10,
    "vae_train_batches": 1,
    "prior_images": 10,
    "buffer_capacity": 300,
    "updates_per_step": 0.25,
    "td3": TINY_TD3,
}
ANT_SKEW = {
    "warmup_steps": 25,
    "buffer_capacity": 500,
    "vae_train_every": 25,
    "start_skew_steps": 25,
    "vae_initial_train_batches": 2,
    "vae_train_batches": 1,
    "vae_batch_size": 16,
    "vae_hidden_sizes": [16, 16],
    "num_latents": 2,
    "updates_per_step": 0.25,
    "sac": TINY_SAC,
}
# A GAN iteration is two episodes.
GAN = {
    "gan": {"generator_sizes": [16, 16], "discriminator_sizes": [16, 16], "batch_size": 16},
    "goals_per_iteration": 2,
    "episodes_per_goal": 1,
    "gan_training_goals": 10,
    "goal_replay_capacity": 10,
    "gan_init_iterations": 2,
    "gan_iterations": 2,
}

# method -> (task, config, budget units per chunk)
CASES: dict[str, tuple[str, dict[str, Any], int]] = {
    "skew-fit-idealised": (
        "goalbench/FourRooms-smoke-v1",
        {"hidden_sizes": [16, 16], "vae_batches_per_iteration": 5, "rollouts_per_iteration": 20},
        1,
    ),
    "tabular-odac": ("goalbench/Box2DGrid-smoke-v1", {}, 5),
    "her": (BOX2D, {**STATE, "success_threshold": 0.1}, 60),
    "tdm": (BOX2D, {**STATE, "ddpg": TINY_TD3, "tmax": 5}, 60),
    "odac": (BOX2D, {**STATE, "model_hidden_sizes": [16, 16]}, 60),
    "sac-oracle": (BOX2D, STATE, 60),
    "uvd": (BOX2D, {**STATE, "model_hidden_sizes": [16, 16]}, 60),
    "discern": (BOX2D, {**STATE, "num_decoys": 4, "embedding_hidden_sizes": [16, 16], "embedding_dim": 4}, 60),
    "dyna": (BOX2D, {**STATE, "model_hidden_sizes": [16, 16]}, 60),
    "rig": (REACHER, RIG_SMALL, 30),
    "lange-riedmiller": (REACHER, RIG_SMALL, 30),
    "dsae": (REACHER, RIG_SMALL, 30),
    "her-pixels": (
        REACHER,
        {
            "warmup_steps": 5,
            "buffer_capacity": 300,
            "conv_channels": [4, 4, 4],
            "updates_per_step": 0.25,
            "td3": TINY_TD3,
        },
        30,
    ),
    "skew-fit": (REACHER, IMAGE_SKEW, 30),
    "rank-priority": (REACHER, IMAGE_SKEW, 30),
    "discern-g": (REACHER, IMAGE_SKEW, 30),
    "discern-images": (REACHER, {**IMAGE_SKEW, "num_decoys": 4}, 30),
    "hash-exploration": (REACHER, IMAGE_SKEW, 30),
    "hazan": (REACHER, IMAGE_SKEW, 30),
    "autogoal-gan": (REACHER, {**IMAGE_SKEW, **GAN, "gan_refit_iterations": 2}, 30),
    "skew-fit-state": (ANT_MAZE, ANT_SKEW, 100),
    "rank-priority-state": (ANT_MAZE, ANT_SKEW, 100),
    "discern-g-state": (ANT_MAZE, ANT_SKEW, 100),
    "hash-exploration-state": (ANT_MAZE, ANT_SKEW, 100),
    "autogoal-gan-state": (
        ANT_MAZE,
        {"warmup_steps": 25, "buffer_capacity": 500, "updates_per_step": 0.25, "sac": TINY_SAC, **GAN},
        100,
    ),
    # One random normalisation episode, then planning with model updates: both phases in the first chunk.
    "model-based": (
        "goalbench/AntGoalPosition-smoke-v1",
        {
            "hidden_sizes": [16, 16],
            "num_sequences": 8,
            "planning_horizon": 3,
            "statistics_episodes": 1,
            "batch_size": 8,
            "buffer_capacity": 300,
        },
        30,
    ),
    # VAE pretraining, then TDM updates from step 15; the evaluation plans with a tiny CEM.
    "leap": (
        "goalbench/VisualNavigation2D-smoke-v1",
        {
            "pretrain_images": 10,
            "pretrain_batches": 2,
            "vae_batch_size": 8,
            "latent_dim": 4,
            "warmup_steps": 15,
            "buffer_capacity": 300,
            "updates_per_step": 0.25,
            "td3": TINY_TD3,
            "cem_population": 8,
            "cem_elites": 2,
            "cem_iterations": 2,
        },
        40,
    ),
    # PETS: the random episode and a training round, then 20 planned steps (CEM's warm start) in the first chunk.
    "pets": (
        "goalbench/Navigation2D-smoke-v1",
        {
            "ensemble_size": 2,
            "hidden_sizes": [16, 16],
            "weight_decays": [1e-4, 1e-4, 1e-4],
            "particles": 2,
            "population": 8,
            "elites": 2,
            "iterations": 2,
            "planning_horizon": 3,
            "batch_size": 16,
            "buffer_capacity": 400,
        },
        60,
    ),
    # HIRO: segments stored after the first episode, so high-level batches (with the correction) in its second.
    "hiro": (
        "goalbench/AntNavigation-smoke-v1",
        {**STATE, "td3": TINY_TD3, "high_td3": {**TINY_TD3, "batch_size": 4}, "subgoal_period": 5},
        200,
    ),
    # DisCo and VICE on Flat World (horizon 20): updates from step 15, VICE's classifier after each episode.
    "disco": ("goalbench/FlatWorld-smoke-v1", STATE, 40),
    "vice": (
        "goalbench/FlatWorldGMM-smoke-v1",
        {**STATE, "classifier_hidden_sizes": [8], "classifier_batch_size": 8, "classifier_updates": 2},
        40,
    ),
    "vice-stages": (
        "goalbench/FlatWorld-smoke-v1",
        {**STATE, "classifier_hidden_sizes": [8], "classifier_batch_size": 8, "classifier_updates": 2},
        40,
    ),
    # Latent DisCo on the image Sawyer (horizon 10): the VAE pretrained and ω fitted at the first chunk's start.
    "disco-latent": (
        "goalbench/SawyerBoxHandImage-smoke-v1",
        {
            **STATE,
            "pretrain_images": 16,
            "pretrain_epochs": 1,
            "anneal_epochs": 1,
            "vae_batch_size": 8,
            "latent_dim": 4,
        },
        20,
    ),
    # Meta behaviour cloning on the toy family's offline data: 5 gradient steps a chunk, small networks.
    "meta-bc": (
        "goalbench/PointDirection-smoke-v1",
        {"encoder_hidden_sizes": [8], "policy_hidden_sizes": [8], "batch_size": 8, "context_size": 8},
        5,
    ),
    # SMAC: the offline phase's first 2 steps, then online episodes of 10 steps at steps 2 and 12 (one per chunk).
    "smac": (
        "goalbench/PointDirection-smoke-v1",
        {
            "encoder_hidden_sizes": [8],
            "decoder_hidden_sizes": [8],
            "hidden_sizes": [8],
            "batch_size": 8,
            "context_size": 8,
            "offline_steps": 2,
            "updates_per_transition": 1,
            "online_context": "all",
        },
        10,
    ),
    # PEARL on the toy family's smoke task: one iteration a chunk (the first collects every train task's episode).
    "pearl": (
        "goalbench/PointDirection-smoke-v1",
        {
            "encoder_hidden_sizes": [8],
            "hidden_sizes": [8],
            "batch_size": 8,
            "context_size": 8,
            "meta_batch": 2,
            "initial_steps": 10,
            "prior_steps": 10,
            "posterior_steps": 10,
            "tasks_per_iteration": 2,
            "train_steps": 3,
        },
        1,
    ),
    "skew-fit-vae-study": (
        "goalbench/VisualDoorDensity-smoke-v1",
        {"dataset_size": 32, "random_episode_steps": 16, "batch_size": 16, "latent_dim": 4, "num_latents": 2},
        1,
    ),
}
IMAGE_TASKS = (REACHER, "goalbench/VisualDoorDensity-smoke-v1")


def test_every_registered_method_has_a_case():
    assert sorted(CASES) == sorted(BUILTIN_METHODS)


def deterministic(diagnostics: dict[str, float]) -> dict[str, float]:
    """The diagnostics less the shares of wall time (Skew-Fit's ``skew_time_share``, ``vae_time_share``)."""
    return {name: value for name, value in diagnostics.items() if not name.endswith("_time_share")}


def evaluation(task_id: str, method) -> dict[str, Any]:
    """What the task's evaluator makes of the method: its metrics and the arrays of its rollouts and artifacts."""
    result = protocol_for(task_id).evaluate(method)
    return {"metrics": result.metrics, "rollouts": result.rollouts, "artifacts": result.artifacts}


@pytest.mark.parametrize(
    "name",
    [pytest.param(name, marks=[requires_gl] if CASES[name][0] in IMAGE_TASKS else []) for name in CASES],
)
def test_resume_from_a_pickled_state_equals_the_uninterrupted_run(name):
    task_id, config, chunk = CASES[name]
    dataset = getattr(make_config(load_method(name).config_class, config), "dataset", None)
    if dataset is not None:  # an offline method: its data made once per test process
        offline_dataset(dataset)
    straight = build(name, task_id, config, seed=1)
    first_chunk = straight.train(chunk)
    state = pickle.dumps(straight.state_dict())  # a checkpoint, as the harness takes one, then straight on
    second_chunk = straight.train(chunk)

    resumed = build(name, task_id, config, seed=2)  # another seed: everything must come from the state
    resumed.load_state_dict(pickle.loads(state))
    assert resumed.progress == chunk
    resumed_chunk = resumed.train(chunk)

    assert resumed.progress == straight.progress == 2 * chunk
    assert first_chunk != second_chunk, "the second chunk must train on what the first left"
    assert_same_state(deterministic(resumed_chunk), deterministic(second_chunk), "diagnostics")
    assert_same_state(evaluation(task_id, resumed), evaluation(task_id, straight), "evaluation")
    assert_same_state(
        pickle.loads(pickle.dumps(resumed.state_dict())), pickle.loads(pickle.dumps(straight.state_dict()))
    )
    resumed.close()
    straight.close()
