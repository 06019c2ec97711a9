"""The SAC oracle of thesis Fig 2.4: SAC with a hand-crafted reward instead of a derived one.

"Oracle" because the reward is engineered for the task rather than derived, as ODAC's is. The thesis uses
Meta-World's own benchmark reward on Sawyer Window and Faucet and the Euclidean distance elsewhere, which is
``reward = "thesis"`` (the default): the benchmark reward on tasks that provide one
(``GoalTask.provides_benchmark_reward``), −‖achieved goal − desired goal‖ on the others. ``reward = "distance"``
uses the Euclidean reward everywhere.

With the distance reward, relabelling is the same HER ``future`` 80% as ODAC and HER ([NS] for the oracle; the
same data reuse keeps the comparison about the reward alone). The benchmark reward is Meta-World's reward for
the task's one fixed goal and is not a function of the goals, so it cannot be recomputed for a relabelled goal:
with it the buffer stores each transition's reward and relabelling is off, whatever ``relabel`` says.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from .core.offpolicy import OffPolicyConfig, OffPolicyGoalMethod
from .core.replay import EpisodeReplayBuffer, RelabelConfig, StoredRewardReplayBuffer
from .core.rewards import DistanceReward, negative_distance


@dataclass
class SACOracleConfig(OffPolicyConfig):
    # "thesis": Meta-World's benchmark reward where the task provides it, the Euclidean distance elsewhere.
    reward: Literal["thesis", "distance"] = "thesis"

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.reward not in ("thesis", "distance"):
            raise ValueError(f"reward must be 'thesis' or 'distance', got {self.reward!r}")


class SACOracle(OffPolicyGoalMethod):
    name = "sac-oracle"
    config_class = SACOracleConfig

    @property
    def uses_benchmark_reward(self) -> bool:
        return self.config.reward == "thesis" and self.task.provides_benchmark_reward

    def build_buffer(self) -> EpisodeReplayBuffer:
        if self.uses_benchmark_reward:
            return StoredRewardReplayBuffer.for_task(
                self.task, capacity=self.config.buffer_capacity, relabel=RelabelConfig()
            )
        return super().build_buffer()

    def relabelling_task(self) -> Any:
        return self.task if self.uses_benchmark_reward else DistanceReward(self.task, negative_distance)

    def add_episode(self, rows: dict[str, np.ndarray], actions: np.ndarray, infos: list[dict[str, Any]]) -> None:
        if self.uses_benchmark_reward:
            assert isinstance(self.buffer, StoredRewardReplayBuffer)  # build_buffer's, with a benchmark reward
            self.buffer.add_episode(rows, actions, [info["benchmark_reward"] for info in infos])
        else:
            self.buffer.add_episode(rows, actions)
