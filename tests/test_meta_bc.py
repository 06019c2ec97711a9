"""Meta behaviour cloning (baselines/meta_bc.py; Fig 5.10's baseline): PEARL-style task inference trained by cloning
the offline data's actions, which learns to act along a toy task's direction when its context comes from that task's
offline data; evaluation at progress 0; bad configs and datasets of another task family refused."""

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
    "policy_hidden_sizes": [64, 64],
    "encoder_hidden_sizes": [64, 64],
    "batch_size": 64,
    "meta_batch": 8,
    "lr": 1e-3,
}


@pytest.fixture(scope="module", autouse=True)
def toy_data():
    offline_dataset("point-direction-scripted")


def test_it_evaluates_before_training_and_learns_to_follow_the_task_its_offline_context_shows():
    method = build("meta-bc", TOY, SMALL)
    assert method.progress == 0
    assert (
        "post_adaptation_return" in PointDirectionProtocol("goalbench/PointDirection-smoke-v1").evaluate(method).metrics
    )
    diagnostics = method.train(2000)
    assert method.progress == 2000 and diagnostics["kl"] > 0.3  # the posterior carries the task: not the prior
    rng, tasks = np.random.default_rng(0), np.arange(20)
    with torch.no_grad():
        mean, _ = method.encoder.posterior(transition_features(*method.data.sample(tasks, 64, rng)))
        action = method.actor.mean_action(torch.zeros(20, 1), mean).numpy()
    heading = action / np.linalg.norm(action, axis=1, keepdims=True)  # the data's random half shrinks the mean action
    directions = POINT_DIRECTIONS.tasks("train")[method.data.task_ids[tasks]]
    assert np.sum(heading * directions, axis=1).mean() > 0.8  # along d, as the data's directed half went


@pytest.mark.parametrize(
    ("task_id", "config", "message"),
    [
        (TOY, {"dataset": "nope"}, r"unknown offline dataset 'nope'; valid datasets: \[.*'point-direction-scripted'\]"),
        (TOY, {"meta_batch": 0}, r"meta_batch must be a positive integer"),
        ("goalbench/CheetahVelocity-v1", {}, r"made on goalbench/PointDirection-v1, not goalbench/CheetahVelocity-v1"),
    ],
)
def test_bad_configs_and_another_family_s_data_are_refused(task_id, config, message):
    with pytest.raises(ValueError, match=message):
        build("meta-bc", task_id, config)


def test_a_dataset_with_episodes_of_tasks_the_family_lacks_is_refused(monkeypatch):
    from goalbench.benchmark import offline_data

    real = offline_data.load_or_create

    def with_a_stray_task(name):
        dataset, tasks = real(name)
        return dataset, np.where(np.arange(len(tasks)) == 7, 100, tasks)  # one episode of "train task 100"

    monkeypatch.setattr(offline_data, "load_or_create", with_a_stray_task)
    with pytest.raises(ValueError, match=r"train task indices \[100\], which point_direction does not have .*0-99"):
        build("meta-bc", TOY, SMALL)
