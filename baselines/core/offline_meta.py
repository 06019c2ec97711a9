"""What the offline meta-RL methods share (SMAC's offline phase, meta behaviour cloning; thesis §5.2): a task family's
offline dataset (``benchmark/offline_data.py``) as per-task arrays, the settings every one of them has (Table E.4's
sizes), and the plumbing of a method trained in gradient steps on it: its generators, its step count, its state
(declared once, ``core/state.py``) and its evaluation agent (``core/context.py``'s posterior sampling).
"""

from __future__ import annotations

import copy
from abc import abstractmethod
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, ClassVar, cast

import gymnasium as gym
import numpy as np
import torch

from ...benchmark import offline_data
from ...benchmark.interfaces import Method
from .context import ContextAgent, ContextEncoder, kl_to_prior, sample_latent, transition_features
from .networks import TanhGaussianActor
from .state import declared_state, load_declared_state

if TYPE_CHECKING:
    from ...envs.core import GoalTask

DIAGNOSTIC_TASKS = 8  # train tasks Fig 5.7's diagnostics are measured on
DIAGNOSTIC_SEED = 5208  # their draws' own seed (any constant)


class OfflineTasks:
    """An offline meta-RL dataset as arrays per train task: the transitions (s, a, r, s′) of every episode of the task,
    s the observation's ``observation`` entry (what the policy sees); an online phase may ``append`` to a task's
    (SMAC's labelled episodes), and its additions are its state (the dataset's part is loaded again)."""

    def __init__(self, episodes: Sequence[Any], task_indices: np.ndarray) -> None:
        grouped: dict[int, list[tuple[np.ndarray, ...]]] = {}
        for episode, index in zip(episodes, task_indices, strict=True):
            states = np.asarray(episode.observations["observation"], dtype=np.float32)
            grouped.setdefault(int(index), []).append(
                (
                    states[:-1],
                    np.asarray(episode.actions, np.float32),
                    np.asarray(episode.rewards, np.float32),
                    states[1:],
                )
            )
        self.task_ids = np.array(sorted(grouped))
        self.tasks = [tuple(np.concatenate(parts) for parts in zip(*grouped[int(t)])) for t in self.task_ids]
        self.offline_sizes = [len(task[0]) for task in self.tasks]
        self.state_dim, self.action_dim = self.tasks[0][0].shape[1], self.tasks[0][1].shape[1]
        self.transition_dim = 2 * self.state_dim + self.action_dim + 1

    def sample(
        self, tasks: np.ndarray, n: int, rng: np.random.Generator, *, offline_only: bool = False
    ) -> tuple[torch.Tensor, ...]:
        """``n`` transitions of each of ``tasks`` (positions in ``task_ids``), uniformly with replacement, from all of a
        task's transitions or only its dataset's: s, a, r, s′ as tensors (len(tasks), n, ·), r without a trailing
        axis."""
        sizes = [self.offline_sizes[t] if offline_only else len(self.tasks[t][0]) for t in tasks]
        rows = [rng.integers(size, size=n) for size in sizes]
        return tuple(
            torch.as_tensor(np.stack([self.tasks[t][part][row] for t, row in zip(tasks, rows)])) for part in range(4)
        )

    def append(self, task: int, transitions: Sequence[np.ndarray]) -> None:
        """Add (s, a, r, s′) arrays to the task at position ``task``."""
        self.tasks[task] = tuple(
            np.concatenate([old, np.asarray(new, np.float32)]) for old, new in zip(self.tasks[task], transitions)
        )

    def state_dict(self) -> dict[str, Any]:
        """What was appended to each task (copies)."""
        return {"added": [tuple(part[size:].copy() for part in task) for task, size in zip(self.tasks,
                                                                                          self.offline_sizes)]}  # fmt: skip

    def load_state_dict(self, state: dict[str, Any]) -> None:
        if len(state["added"]) != len(self.tasks):
            raise ValueError(f"state has additions for {len(state['added'])} tasks, the dataset {len(self.tasks)}")
        self.tasks = [
            tuple(np.concatenate([part[:size], added]) for part, added in zip(task, extra))
            for task, size, extra in zip(self.tasks, self.offline_sizes, state["added"])
        ]


def offline_tasks(task_id: str, dataset: str) -> tuple[OfflineTasks, gym.spaces.Box]:
    """A task's offline dataset as ``OfflineTasks`` and the task's action box; a dataset made on another task family
    is an error naming the datasets there are."""
    recipe = offline_data.recipe_for(dataset)
    base_task = task_id.replace("-smoke-", "-")
    if recipe.task_id != base_task:
        raise ValueError(
            f"dataset {dataset!r} was made on {recipe.task_id}, not {base_task}: a dataset of another task family; "
            f"datasets: {sorted(offline_data.RECIPES)}"
        )
    minari_dataset, tasks = offline_data.load_or_create(dataset)
    unknown = sorted(set(tasks.tolist()) - set(range(recipe.family.train_count)))
    if unknown:
        raise ValueError(
            f"dataset {dataset!r} holds episodes of train task indices {unknown[:5]}, which {recipe.family.name} does not "
            f"have (its train tasks are 0-{recipe.family.train_count - 1})"
        )
    env = gym.make(task_id)
    action_space = env.action_space
    env.close()
    assert isinstance(action_space, gym.spaces.Box)
    return OfflineTasks(list(minari_dataset.iterate_episodes()), tasks), action_space


@dataclass
class OfflineMetaConfig:
    dataset: str = "point-direction-scripted"  # an offline_data recipe for the task's family
    latent_dim: int = 5  # Table E.4: d_z = 5
    encoder_hidden_sizes: tuple[int, ...] = (200, 200, 200)  # Table E.4
    meta_batch: int = 4  # Table E.4: tasks per gradient step
    context_size: int = 64  # Table E.4: the encoder's batch of transitions per task
    batch_size: int = 256  # Table E.4: the RL batch, per task
    lr: float = 3e-4  # Table E.4: every network

    def __post_init__(self) -> None:
        for name in ("latent_dim", "meta_batch", "context_size", "batch_size"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"{name} must be a positive integer, got {value!r}")
        if not self.lr > 0:
            raise ValueError(f"lr must be positive, got {self.lr}")
        offline_data.recipe_for(self.dataset)  # an unknown dataset is an error naming the valid ones


class OfflineMetaMethod(Method):
    """An offline meta-RL method: ``data`` (the task's dataset), ``generator`` and ``rng`` seeded by the run's seed,
    ``steps`` (one budget unit is one gradient step), an ``encoder`` and an ``actor`` that its evaluation agent acts
    with; a method adds its networks and its ``_step``."""

    budget_unit = "iterations"
    task_kinds = frozenset({"state"})
    checkpoint_attributes: ClassVar[tuple[str, ...]] = ("encoder", "actor", "rng", "generator", "steps")
    config: OfflineMetaConfig
    encoder: ContextEncoder
    actor: TanhGaussianActor

    def __init__(self, task_id: str, config: OfflineMetaConfig, *, seed: int, device: str = "cpu") -> None:
        super().__init__(task_id, config, seed=seed, device=device)
        self.data, self.action_space = offline_tasks(task_id, config.dataset)
        self.generator = torch.Generator().manual_seed(seed)
        self.rng = np.random.default_rng(seed)
        self.steps = 0
        self._paths: dict[str, np.ndarray] = {}  # the last diagnostics' XY paths (not state: remade every evaluation)

    @property
    def progress(self) -> int:
        return self.steps

    def train(self, units: int) -> dict[str, float]:
        values = np.mean([self._step() for _ in range(units)], axis=0)
        return dict(zip(self.diagnostics, map(float, values)))

    diagnostics: ClassVar[tuple[str, ...]]  # the names of what ``_step`` returns

    @abstractmethod
    def _step(self) -> Sequence[float]:
        """One gradient step; its diagnostics in the order of ``diagnostics``."""

    def sample(self, size: int, tasks: np.ndarray, *, offline_only: bool = False) -> tuple[torch.Tensor, ...]:
        """``size`` transitions (s, a, r, s′) of each of ``tasks`` (of the dataset's alone with ``offline_only``), on
        the method's device."""
        return tuple(
            part.to(self.device) for part in self.data.sample(tasks, size, self.rng, offline_only=offline_only)
        )

    def agent(self) -> ContextAgent:
        return ContextAgent(copy.deepcopy(self.actor).mean_action, copy.deepcopy(self.encoder), seed=0)

    @torch.no_grad()
    def evaluation_diagnostics(self) -> dict[str, float]:
        """Fig 5.7's z-shift on ``DIAGNOSTIC_TASKS`` train tasks, from draws of its own (the method's are untouched):
        the mean KL(q_φ(z | h) ‖ N(0, I)) of offline histories h (``context_size`` of the task's offline
        transitions) and of online ones (one episode of the policy on z ~ N(0, I), the exploration SMAC's online
        phase collects with), and the return of an episode acting on z ~ q_φ(z | h) for each; where the task reports
        a position, those episodes' XY paths are ``evaluation_artifacts`` (Fig 5.11)."""
        rng, generator = np.random.default_rng(DIAGNOSTIC_SEED), torch.Generator().manual_seed(DIAGNOSTIC_SEED)
        positions = np.arange(min(DIAGNOSTIC_TASKS, len(self.data.tasks)))
        parameters = offline_data.recipe_for(self.config.dataset).family.tasks("train")[self.data.task_ids[positions]]
        offline = transition_features(*self.data.sample(positions, self.config.context_size, rng, offline_only=True))
        offline = offline.to(self.device)
        env = gym.make(self.task_id)
        self._paths = {}
        try:
            online = []
            for task in parameters:
                prior = torch.randn(self.config.latent_dim, generator=generator)
                online.append(self._rollout(env, task, prior, int(rng.integers(2**31)))[1])
            results: dict[str, float] = {}
            for name, histories in (("offline", [offline[i] for i in range(len(positions))]), ("online", online)):
                posteriors = [self.encoder.posterior(history[None].to(self.device)) for history in histories]
                results[f"kl_{name}"] = float(np.mean([kl_to_prior(*posterior).item() for posterior in posteriors]))
                episodes = [
                    self._rollout(env, task, sample_latent(*posterior, generator)[0].cpu(), int(rng.integers(2**31)))
                    for task, posterior in zip(parameters, posteriors)
                ]
                results[f"return_{name}_z"] = float(np.mean([episode[0] for episode in episodes]))
                paths = [episode[2] for episode in episodes if episode[2] is not None]
                if paths:  # tasks × one episode × steps + 1 × 2, as the meta-evaluator's
                    self._paths[f"xy_{name}_z"] = np.stack(paths)[:, None]
            return results
        finally:
            env.close()

    def evaluation_artifacts(self) -> dict[str, np.ndarray]:
        return dict(self._paths)

    def _rollout(
        self, env: gym.Env, task: np.ndarray, latent: torch.Tensor, seed: int
    ) -> tuple[float, torch.Tensor, np.ndarray | None]:
        """One episode of ``task`` acting on the policy's mean at ``latent``: its return, its transitions and, where
        the task reports one, its XY path."""
        observation, _ = env.reset(seed=seed, options={"goal": task})
        task_env = cast("GoalTask", env.unwrapped)
        path = [task_env.evaluation_state()["xy"]] if "xy" in task_env.evaluation_state() else None
        total, transitions, done = 0.0, [], False
        while not done:
            state = torch.as_tensor(observation["observation"], dtype=torch.float32)
            action = self.actor.mean_action(state[None].to(self.device), latent[None].to(self.device))[0].cpu()
            observation, reward, terminated, truncated, _ = env.step(action.numpy())
            transitions.append(
                transition_features(state, action, np.array(reward, np.float32), observation["observation"])
            )
            if path is not None:
                path.append(task_env.evaluation_state()["xy"])
            total, done = total + float(reward), terminated or truncated
        return total, torch.stack(transitions), None if path is None else np.asarray(path)

    def state_dict(self) -> dict[str, Any]:
        return declared_state(self)

    def load_state_dict(self, state: dict[str, Any]) -> None:
        load_declared_state(self, state)
