"""Per-task replay of whole episodes, as the online meta-RL methods keep it (PEARL's RL and encoder buffers, thesis
§5.2.5): each train task has its own list of episodes, sampled uniformly over that task's transitions, so a batch
of one task never mixes in another's data. Episodes stay whole, so that a buffer's first or last transitions can be
taken episode by episode (Table E.5's offline datasets) and stored in Minari's episode format.
"""

from __future__ import annotations

import copy
from typing import Any

import numpy as np
import torch

from ...benchmark.offline_data import EpisodeArrays


class TaskEpisodes:
    """``num_tasks`` lists of episodes (``EpisodeArrays``: the observation entry ``observation`` is the state)."""

    def __init__(self, num_tasks: int) -> None:
        if num_tasks < 1:
            raise ValueError(f"num_tasks must be positive, got {num_tasks}")
        self.episodes: list[list[EpisodeArrays]] = [[] for _ in range(num_tasks)]
        self._flat: list[tuple[np.ndarray, ...] | None] = [None] * num_tasks  # (s, a, r, s′) of a task, concatenated

    def add(self, task: int, episode: EpisodeArrays) -> None:
        self.episodes[task].append(episode)
        self._flat[task] = None

    def clear(self, task: int) -> None:
        self.episodes[task] = []
        self._flat[task] = None

    def size(self, task: int) -> int:
        """How many transitions task ``task`` holds."""
        return sum(len(episode.rewards) for episode in self.episodes[task])

    def transitions(self, task: int) -> tuple[np.ndarray, ...]:
        """A task's (s, a, r, s′) as float32 arrays, episodes in the order they were added."""
        if self._flat[task] is None:
            if not self.episodes[task]:
                raise ValueError(f"task {task} has no transitions yet")
            parts = []
            for episode in self.episodes[task]:
                states = np.asarray(episode.observations["observation"], np.float32)
                parts.append((states[:-1], np.asarray(episode.actions, np.float32),
                              np.asarray(episode.rewards, np.float32), states[1:]))  # fmt: skip
            self._flat[task] = tuple(np.concatenate(column) for column in zip(*parts))
        flat = self._flat[task]
        assert flat is not None
        return flat

    def sample(self, tasks: np.ndarray, n: int, rng: np.random.Generator) -> tuple[torch.Tensor, ...]:
        """``n`` transitions of each of ``tasks``, uniformly with replacement: s, a, r, s′ as tensors (len(tasks), n,
        ·), r without a trailing axis."""
        columns: list[list[np.ndarray]] = [[], [], [], []]
        for task in tasks:
            flat = self.transitions(int(task))
            rows = rng.integers(len(flat[2]), size=n)
            for column, values in zip(columns, flat):
                column.append(values[rows])
        return tuple(torch.as_tensor(np.stack(column)) for column in columns)

    def first(self, task: int, transitions: int) -> list[EpisodeArrays]:
        """The task's earliest episodes holding exactly ``transitions`` transitions."""
        return _whole_episodes(self.episodes[task], transitions, task, "first")

    def last(self, task: int, transitions: int) -> list[EpisodeArrays]:
        """The task's latest episodes holding exactly ``transitions`` transitions, oldest first."""
        return _whole_episodes(self.episodes[task][::-1], transitions, task, "last")[::-1]

    def state_dict(self) -> dict[str, Any]:
        """Every task's episodes as plain dicts of arrays (copies)."""
        return {"episodes": [[copy.deepcopy(vars(episode)) for episode in task] for task in self.episodes]}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        if len(state["episodes"]) != len(self.episodes):
            raise ValueError(f"state has {len(state['episodes'])} tasks' episodes, this buffer {len(self.episodes)}")
        self.episodes = [[EpisodeArrays(**copy.deepcopy(episode)) for episode in task] for task in state["episodes"]]
        self._flat = [None] * len(self.episodes)


def _whole_episodes(episodes: list[EpisodeArrays], transitions: int, task: int, end: str) -> list[EpisodeArrays]:
    taken, count = [], 0
    for episode in episodes:
        if count >= transitions:
            break
        taken.append(episode)
        count += len(episode.rewards)
    if count != transitions:
        raise ValueError(
            f"the {end} {transitions} transitions of task {task} are not whole episodes (episodes of "
            f"{[len(episode.rewards) for episode in episodes]} transitions; {count} taken)"
        )
    return taken
