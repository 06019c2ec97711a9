"""Offline meta-RL datasets in Minari's format (benchmark/offline_data.py; thesis App. E.2.2, Table E.5): made by the
suite's recipe under a local Minari root, loaded with minari.load_dataset, grouped by train task with the task's
parameter left out, and refused when their arrays or their task family changed; nothing stored is overwritten."""

from __future__ import annotations

import json

import gymnasium as gym
import h5py
import numpy as np
import pytest
from goalbench.benchmark import offline_data
from goalbench.envs.meta_tasks import POINT_DIRECTIONS, TaskFamily, unit_directions

NAME = "point-direction-scripted"


@pytest.fixture
def minari_root(tmp_path, monkeypatch):
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "minari"))
    return tmp_path / "minari"


@pytest.fixture
def small_recipe(monkeypatch):
    """The recipe with 2 episodes per task: the same code, a tenth of the data."""
    recipe = offline_data.RECIPES[NAME]
    make = offline_data.scripted(offline_data.direction_biased, 2)
    monkeypatch.setitem(offline_data.RECIPES, NAME, offline_data.DatasetRecipe(**{**recipe.__dict__, "make": make}))


def test_a_made_dataset_loads_through_minari_grouped_by_train_task_without_the_task(minari_root, small_recipe):
    path = offline_data.create(NAME)
    assert path.is_relative_to(minari_root)
    dataset, tasks = offline_data.load(NAME)
    assert dataset.total_episodes == 200 and dataset.total_steps == 200 * 50
    np.testing.assert_array_equal(np.bincount(tasks), np.full(100, 2))
    env = gym.make("goalbench/PointDirection-v1")
    train = POINT_DIRECTIONS.tasks("train")
    alignment = {0: [], 1: []}  # a task's even episodes: random actions; odd: along its direction
    for number, (episode, index) in enumerate(zip(dataset.iterate_episodes(), tasks)):
        assert "desired_goal" not in episode.observations  # the task's parameter stays hidden
        velocity = episode.observations["achieved_goal"][1:]
        expected = env.unwrapped.compute_reward(velocity, train[index], None)
        np.testing.assert_allclose(episode.rewards, expected)  # the task's own rewards
        alignment[number % 2].append(episode.rewards.mean())
    assert np.mean(alignment[1]) > 0.7 and abs(np.mean(alignment[0])) < 0.1
    sidecar = json.loads((path / "goalbench.json").read_text())
    assert sidecar["command"] == "python -m goalbench.benchmark.offline_data create point-direction-scripted"
    assert sidecar["family_hash"] == POINT_DIRECTIONS.content_hash()
    assert sidecar["seed"] == 5207 and sidecar["versions"]["numpy"] == np.__version__
    assert sidecar["git_commit"] is None or len(sidecar["git_commit"]) >= 40  # where the code that made it is
    env.close()


def test_nothing_stored_is_overwritten_and_a_missing_dataset_says_how_to_make_it(minari_root, small_recipe):
    with pytest.raises(FileNotFoundError, match="make it with `python -m goalbench.benchmark.offline_data create"):
        offline_data.load(NAME)
    path = offline_data.create(NAME)
    before = (path / "data" / "main_data.hdf5").read_bytes()
    with pytest.raises(FileExistsError, match="already exists"):
        offline_data.create(NAME)
    assert (path / "data" / "main_data.hdf5").read_bytes() == before
    with pytest.raises(ValueError, match=r"unknown offline dataset 'cheetah'; valid datasets: \['ant-direction-pearl'"):
        offline_data.load("cheetah")


def test_a_changed_dataset_or_another_family_s_is_refused(minari_root, small_recipe, monkeypatch):
    path = offline_data.create(NAME)
    with h5py.File(path / "data" / "main_data.hdf5", "r+") as stored:
        stored["episode_3"]["rewards"][0] += 1.0
    with pytest.raises(ValueError, match="do not match the SHA-256 recorded when it was made"):
        offline_data.load(NAME)
    other = TaskFamily("point_direction", unit_directions, 100, 20, POINT_DIRECTIONS.seed + 1)
    recipe = offline_data.RECIPES[NAME]
    monkeypatch.setitem(offline_data.RECIPES, NAME, offline_data.DatasetRecipe(**{**recipe.__dict__, "family": other}))
    with pytest.raises(ValueError, match="a dataset of another task family"):
        offline_data.load(NAME)


def test_a_cheap_recipe_is_made_on_first_use_and_then_only_loaded(minari_root, small_recipe):
    dataset, tasks = offline_data.load_or_create(NAME)
    path = offline_data.dataset_path(offline_data.RECIPES[NAME])
    made = (path / "data" / "main_data.hdf5").stat().st_mtime_ns
    again, again_tasks = offline_data.load_or_create(NAME)
    assert (path / "data" / "main_data.hdf5").stat().st_mtime_ns == made  # loaded, not made again
    np.testing.assert_array_equal(tasks, again_tasks)
    assert dataset.total_steps == again.total_steps == 200 * 50
