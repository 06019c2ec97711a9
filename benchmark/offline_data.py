"""Offline meta-RL datasets in Minari's format (thesis §5.2.5, App. E.2.2, Table E.5), made by the suite's own recipes
and kept locally: a dataset is created here, under Minari's local root (``MINARI_DATASETS_PATH``, else
``~/.minari/datasets``), and loaded with ``minari.load_dataset`` (never downloaded).

A recipe (``DatasetRecipe``) names its Minari id, its task, its family's train tasks and how its episodes are made
(``make``: a scripted collector run per task, ``scripted``, or a PEARL run, ``pearl_run``). Every episode belongs to
one train task: ``infos["task_index"]`` is its index in the family's train split
(meta-RL methods group context by task), the observations are what a meta-RL agent sees (the task's parameter,
``desired_goal``, is left out), the rewards are the task's own. Beside Minari's files the dataset keeps
``goalbench.json``: the recipe, its seed and settings, the command that made it, the family's name and hash, the
SHA-256 of its arrays, and the goalbench commit and package versions that made it.
``load`` refuses a dataset whose arrays no longer match that hash, or one made for another version of the family, and
says how to make the right one; ``create`` never writes over a dataset that exists.

``python -m goalbench.benchmark.offline_data list`` lists the recipes, ``create NAME`` makes one. A recipe that is cheap
enough (``made_on_demand``: the scripted ones, seconds; the smoke and quick PEARL runs, seconds and about half a
CPU-hour) is made by ``load_or_create`` the first time a method asks for it, under a lock so that parallel runs make
it once; the thesis-sized PEARL run (hours) is not.

Recipes:

* ``point-direction-scripted`` (*not in the thesis*: the toy family's data for the z-shift diagnostic of Fig 5.7):
  per train direction d, ``EPISODES_PER_TASK`` episodes, alternately of uniformly random actions and of a scripted policy that moves along d turned by an angle drawn per episode (N(0, 0.5²) rad) plus N(0, 0.3²)
  action noise per step: as a PEARL run's replay buffers hold its early exploration and its later, task-directed
  episodes (Table E.5 takes the first 1,200 transitions of the RL buffer and the last 400 of the encoder's), made
  cheaply. The random episodes make the rewards say which way d is (directed data alone earns about the same reward
  in every task).
* ``cheetah-velocity-pearl`` (Table E.5, App. E.2.2): a PEARL run with ground-truth rewards on Cheetah Velocity's 100
  train tasks at its authors' sizes, stopped after 50 iterations; per task the first 1,200 transitions of its RL
  buffer and the last 400 of its encoder buffer (1,600). ``cheetah-velocity-pearl-quick`` is the same run reduced
  (a deviation the specs list: meta batch 4, [256, 256] networks, 500 gradient steps per iteration);
  ``cheetah-velocity-pearl-smoke`` one tiny iteration on the smoke task, for CI.
* ``ant-direction-pearl`` (Table E.5): the same on Ant Direction with PEARL's ant-dir settings, 100 iterations, per
  task the last 1,200 transitions of the RL buffer and the last 400 of the encoder's; ``-quick`` and ``-smoke`` as for
  the cheetah (the quick run: 250 gradient steps per iteration).
"""

from __future__ import annotations

import argparse
import fcntl
import hashlib
import importlib
import json
import os
import sys
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, cast

import gymnasium as gym
import numpy as np

from .. import envs  # noqa: F401  (registers the goalbench ids)
from ..envs.meta_tasks import ANT_DIRECTIONS, CHEETAH_VELOCITIES, POINT_DIRECTIONS, TaskFamily
from .provenance import git_commit, package_versions

HIDDEN = "desired_goal"  # the task's parameter, left out of the stored observations
SIDECAR = "goalbench.json"
EPISODES_PER_TASK = 10  # [NS] for the toy family: 500 transitions per task at its horizon of 50

# (env, task parameter, the episode's number within its task, generator) -> one recorded episode
Collector = Callable[[gym.Env, np.ndarray, int, np.random.Generator], "EpisodeArrays"]


@dataclass(frozen=True)
class EpisodeArrays:
    """One collected episode: observations (key -> (T + 1, ·)), actions (T, ·), rewards (T,), terminations and
    truncations (T,)."""

    observations: dict[str, np.ndarray]
    actions: np.ndarray
    rewards: np.ndarray
    terminations: np.ndarray
    truncations: np.ndarray


@dataclass(frozen=True)
class DatasetRecipe:
    name: str
    dataset_id: str  # Minari's "namespace/name-vN"
    task_id: str
    family: TaskFamily
    make: Callable[[DatasetRecipe], tuple[list[EpisodeArrays], list[int]]]  # the episodes and their task indices
    seed: int
    algorithm: str  # what collected the data, in Minari's metadata
    summary: str  # what ``list`` says of it
    made_on_demand: bool = True  # cheap enough for load_or_create to make when it is missing
    settings: Mapping[str, Any] = field(default_factory=dict)  # what ``make`` reads beyond the fields above

    @property
    def command(self) -> str:
        return f"python -m goalbench.benchmark.offline_data create {self.name}"


def run_episode(env: gym.Env, task: np.ndarray, seed: int, policy: Callable[[dict[str, np.ndarray]], np.ndarray]):
    """One episode of ``task`` under ``policy`` (observation -> action), recorded as ``EpisodeArrays``."""
    observation, _ = env.reset(seed=seed, options={"goal": task})
    observations, actions, rewards, terminations, truncations = [observation], [], [], [], []
    while True:
        actions.append(np.asarray(policy(observation), dtype=np.float32))
        observation, reward, terminated, truncated, _ = env.step(actions[-1])
        observations.append(observation)
        rewards.append(float(reward))
        terminations.append(bool(terminated))
        truncations.append(bool(truncated))
        if terminated or truncated:
            break
    keys = [key for key in observations[0] if key != HIDDEN]
    return EpisodeArrays(
        {key: np.asarray([o[key] for o in observations]) for key in keys},
        np.asarray(actions),
        np.asarray(rewards),
        np.asarray(terminations),
        np.asarray(truncations),
    )


def direction_biased(env: gym.Env, task: np.ndarray, number: int, rng: np.random.Generator) -> EpisodeArrays:
    """The toy family's scripted data (module docstring): random actions in a task's even-numbered episodes, in the
    odd ones along d turned by a per-episode angle, with action noise."""
    if number % 2 == 0:
        return run_episode(env, task, int(rng.integers(2**31)), lambda observation: rng.uniform(-1.0, 1.0, 2))
    turn = rng.normal(0.0, 0.5)
    rotation = np.array([[np.cos(turn), -np.sin(turn)], [np.sin(turn), np.cos(turn)]])
    heading = rotation @ task
    return run_episode(
        env, task, int(rng.integers(2**31)), lambda observation: np.clip(heading + rng.normal(0.0, 0.3, 2), -1, 1)
    )


def scripted(collect: Collector, episodes_per_task: int) -> Callable[[DatasetRecipe], tuple[list, list[int]]]:
    """A recipe's ``make`` that runs ``collect`` for ``episodes_per_task`` episodes of each train task, in order,
    from one generator seeded by the recipe's seed."""

    def make(recipe: DatasetRecipe) -> tuple[list[EpisodeArrays], list[int]]:
        env = gym.make(recipe.task_id)
        rng = np.random.default_rng(recipe.seed)
        episodes, indices = [], []
        try:
            for index, task in enumerate(recipe.family.tasks("train")):
                for number in range(episodes_per_task):
                    episodes.append(collect(env, task, number, rng))
                    indices.append(index)
        finally:
            env.close()
        return episodes, indices

    return make


def pearl_run(recipe: DatasetRecipe) -> tuple[list[EpisodeArrays], list[int]]:
    """A recipe's ``make`` that is a PEARL run with ground-truth rewards (``baselines/pearl.py``) on
    ``settings["run_task"]`` (the recipe's task, or its smoke variant), stopped after ``settings["iterations"]``, and
    Table E.5's per-task ``settings["selection"]`` of its buffers. PEARL is imported here, when data is made, so the
    benchmark's modules do not depend on any method's."""
    pearl = importlib.import_module("..baselines.pearl", __package__)
    settings = recipe.settings
    return pearl.offline_dataset(
        settings.get("run_task", recipe.task_id), recipe.seed, settings["iterations"], tuple(settings["selection"]),
        dict(settings["config"]),
    )  # fmt: skip


CHEETAH, ANT = "goalbench/CheetahVelocity-v1", "goalbench/AntDirection-v1"
# Table E.5 / App. E.2.2. Cheetah: 50 PEARL iterations; per task the RL buffer's first 1,200 transitions and the
# encoder buffer's last 400. Ant: 100 iterations, the RL buffer's last 1,200 and the encoder buffer's last 400, with
# PEARL's ant-dir settings (meta batch 4, context 256, 4,000 gradient steps per iteration).
CHEETAH_RUN = {"iterations": 50, "selection": ("first", 1200, 400)}
ANT_RUN = {"iterations": 100, "selection": ("last", 1200, 400)}
ANT_PEARL = {"meta_batch": 4, "context_size": 256, "train_steps": 4000}
QUICK_PEARL = {"meta_batch": 4, "hidden_sizes": [256, 256]}  # the quick runs' reduction, besides fewer steps
SMOKE_PEARL = {
    "hidden_sizes": [8], "encoder_hidden_sizes": [8], "initial_steps": 20, "prior_steps": 20, "posterior_steps": 20,
    "train_steps": 2, "meta_batch": 2, "batch_size": 8, "context_size": 8, "tasks_per_iteration": 2,
}  # fmt: skip


def pearl_recipes(name: str, task_id: str, family: TaskFamily, run: dict[str, Any], full: dict[str, Any],
                  quick_steps: int, hours: str) -> list[DatasetRecipe]:  # fmt: skip
    """A family's three PEARL-made recipes: Table E.5's run, the quick reduction and the smoke one."""
    smoke_id = task_id.replace("-v1", "-smoke-v1")
    algorithm = "PEARL with ground-truth rewards (goalbench.baselines.pearl)"
    return [
        DatasetRecipe(
            f"{name}-pearl", f"goalbench/{name}-pearl-v1", task_id, family, pearl_run, 5209, algorithm,
            f"Table E.5's: {run['iterations']} iterations of PEARL at its authors' sizes ({hours}), 1,600 transitions "
            "per task", made_on_demand=False, settings={**run, "config": full},
        ),
        DatasetRecipe(
            f"{name}-pearl-quick", f"goalbench/{name}-pearl-quick-v1", task_id, family, pearl_run, 5209,
            f"{algorithm}, reduced", f"reduced: {run['iterations']} PEARL iterations of {quick_steps} gradient steps, "
            "meta batch 4, [256, 256] networks (under an hour), Table E.5's 1,600 transitions per task",
            settings={**run, "config": {**full, **QUICK_PEARL, "train_steps": quick_steps}},
        ),
        DatasetRecipe(
            f"{name}-pearl-smoke", f"goalbench/{name}-pearl-smoke-v1", task_id, family, pearl_run, 5209,
            f"{algorithm}, one tiny iteration", "CI plumbing only: one PEARL iteration of tiny networks on 20-step "
            "episodes, 40 transitions per task",
            settings={"run_task": smoke_id, "iterations": 1, "selection": (run["selection"][0], 20, 20),
                      "config": SMOKE_PEARL},
        ),
    ]  # fmt: skip


RECIPES = {
    recipe.name: recipe
    for recipe in (
        DatasetRecipe(
            "point-direction-scripted",
            "goalbench/point-direction-scripted-v1",
            "goalbench/PointDirection-v1",
            POINT_DIRECTIONS,
            scripted(direction_biased, EPISODES_PER_TASK),
            5207,
            "scripted, direction-biased (goalbench.benchmark.offline_data.direction_biased)",
            f"{EPISODES_PER_TASK} scripted episodes per task (seconds)",
        ),
        *pearl_recipes("cheetah-velocity", CHEETAH, CHEETAH_VELOCITIES, CHEETAH_RUN, {}, 500, "about 15 CPU-hours"),
        *pearl_recipes("ant-direction", ANT, ANT_DIRECTIONS, ANT_RUN, ANT_PEARL, 250, "about a CPU-day"),
    )
}


def recipe_for(name: str) -> DatasetRecipe:
    if name not in RECIPES:
        raise ValueError(f"unknown offline dataset {name!r}; valid datasets: {sorted(RECIPES)}")
    return RECIPES[name]


def arrays_hash(episodes: list[EpisodeArrays], task_indices: list[int]) -> str:
    """SHA-256 over every episode's arrays (dtype, shape and bytes) and its task index, in order."""
    digest = hashlib.sha256()
    for episode, index in zip(episodes, task_indices, strict=True):
        digest.update(f"task {index}".encode())
        named = [*sorted(episode.observations.items()), ("actions", episode.actions), ("rewards", episode.rewards)]
        named += [("terminations", episode.terminations), ("truncations", episode.truncations)]
        for key, array in named:
            array = np.ascontiguousarray(array)
            digest.update(f"{key}:{array.dtype.str}:{array.shape}".encode())
            digest.update(array.tobytes())
    return digest.hexdigest()


def dataset_path(recipe: DatasetRecipe) -> Path:
    import minari.storage.local

    return Path(minari.storage.local.get_dataset_path(recipe.dataset_id))


def create(name: str) -> Path:
    """Collect and store a recipe's dataset; refuses to replace one that exists (nothing stored is lost)."""
    import minari
    from minari.data_collector.episode_buffer import EpisodeBuffer

    recipe = recipe_for(name)
    path = dataset_path(recipe)
    if (path / "data").exists():
        raise FileExistsError(f"{recipe.dataset_id} already exists at {path}; delete it first to make it again")
    episodes, indices = recipe.make(recipe)
    env = gym.make(recipe.task_id)
    spaces, action_space = env.observation_space, env.action_space
    env.close()
    assert isinstance(spaces, gym.spaces.Dict)
    observation_space = gym.spaces.Dict({key: space for key, space in spaces.spaces.items() if key != HIDDEN})
    buffers = [
        EpisodeBuffer(
            id=number,
            observations=episode.observations,
            actions=cast(Any, episode.actions),  # an array, which Minari takes though its stub says list
            rewards=list(episode.rewards),
            terminations=list(episode.terminations),
            truncations=list(episode.truncations),
            infos={"task_index": np.full(len(episode.rewards) + 1, index)},
        )
        for number, (episode, index) in enumerate(zip(episodes, indices))
    ]
    minari.create_dataset_from_buffers(
        recipe.dataset_id, buffers, env=gym.spec(recipe.task_id), eval_env=gym.spec(recipe.task_id),
        observation_space=observation_space, action_space=action_space, algorithm_name=recipe.algorithm,
        author="goalbench", author_email="goalbench@localhost", code_permalink="goalbench.benchmark.offline_data",
        description=f"{recipe.algorithm} on {recipe.task_id}'s train tasks; made by `{recipe.command}`",
        data_format="hdf5",
    )  # fmt: skip
    sidecar = {
        "recipe": recipe.name,
        "command": recipe.command,
        "family": recipe.family.name,
        "family_hash": recipe.family.content_hash(),
        "arrays_sha256": arrays_hash(episodes, indices),
        "episodes": len(episodes),
        "seed": recipe.seed,
        "settings": recipe.settings,
        "git_commit": git_commit(),
        "versions": package_versions(),
    }
    (path / SIDECAR).write_text(json.dumps(sidecar, indent=1, sort_keys=True) + "\n")
    return path


def load(name: str) -> tuple[Any, np.ndarray]:
    """The recipe's local dataset (``minari.load_dataset``, no download) and each episode's task index, after checking
    its arrays and family against what made it."""
    import minari

    recipe = recipe_for(name)
    path = dataset_path(recipe)
    if not (path / SIDECAR).is_file():
        raise FileNotFoundError(f"{recipe.dataset_id} is not at {path}; make it with `{recipe.command}`")
    sidecar = json.loads((path / SIDECAR).read_text())
    if sidecar["family"] != recipe.family.name or sidecar["family_hash"] != recipe.family.content_hash():
        raise ValueError(
            f"{recipe.dataset_id} was made for task family {sidecar['family']} {sidecar['family_hash'][:12]}, not "
            f"{recipe.family.name} {recipe.family.content_hash()[:12]}: a dataset of another task family; make it "
            f"again with `{recipe.command}`"
        )
    dataset = minari.load_dataset(recipe.dataset_id, download=False)
    episodes, indices = [], []
    for episode in dataset.iterate_episodes():
        episodes.append(
            EpisodeArrays(
                dict(episode.observations), episode.actions, episode.rewards, episode.terminations, episode.truncations
            )
        )
        indices.append(int(episode.infos["task_index"][0]))
    if arrays_hash(episodes, indices) != sidecar["arrays_sha256"]:
        raise ValueError(
            f"{recipe.dataset_id}'s arrays do not match the SHA-256 recorded when it was made "
            f"({sidecar['arrays_sha256'][:12]}): the files at {path} were changed; make it again with `{recipe.command}`"
        )
    return dataset, np.asarray(indices)


def load_or_create(name: str) -> tuple[Any, np.ndarray]:
    """``load``, after making the dataset first where it is missing and its recipe is ``made_on_demand`` (under a lock
    file beside it, so that runs in parallel make it once)."""
    recipe = recipe_for(name)
    path = dataset_path(recipe)
    if recipe.made_on_demand and not (path / SIDECAR).is_file():
        path.parent.mkdir(parents=True, exist_ok=True)
        with open(path.parent / f".{path.name}.lock", "w") as lock:
            fcntl.flock(lock, fcntl.LOCK_EX)
            if not (path / SIDECAR).is_file():
                print(f"making offline dataset {recipe.dataset_id} ({recipe.command})", file=sys.stderr)
                create(name)
    return load(name)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m goalbench.benchmark.offline_data", description=__doc__)
    commands = parser.add_subparsers(dest="command", required=True)
    commands.add_parser("list", help="the recipes")
    make = commands.add_parser("create", help="collect and store a recipe's dataset")
    make.add_argument("name", choices=sorted(RECIPES))
    args = parser.parse_args(argv)
    if args.command == "list":
        for recipe in RECIPES.values():
            made = "made on demand" if recipe.made_on_demand else f"made by `{recipe.command}`"
            print(f"{recipe.name}: {recipe.dataset_id} on {recipe.task_id}: {recipe.summary}; {made}")
        return 0
    print(f"wrote {create(args.name)} (Minari root {os.environ.get('MINARI_DATASETS_PATH', '~/.minari/datasets')})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
