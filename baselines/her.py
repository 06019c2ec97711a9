"""HER (Andrychowicz et al., 2017): hindsight relabelling with a sparse reward, on SAC.

The thesis's HER baseline (Fig 2.4, §2.3.5) uses a sparse reward, −1 until the achieved goal is
within ε of the desired goal and 0 within it, and ``future`` relabelling. On a task whose own reward is
already that sparse reward (FetchPush: ε = 0.05 m) ``success_threshold`` stays ``None`` and the task's reward
is used; otherwise HER recomputes −[distance ≥ ε] from the task's ``goal_distance``. ``reward = "dense"`` is the
HER paper's other reward, −‖achieved − desired‖ (thesis Fig C.4 compares both).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal

from .core.offpolicy import OffPolicyConfig, OffPolicyGoalMethod
from .core.rewards import DistanceReward, negative_distance, sparse_reward


@dataclass
class HERConfig(OffPolicyConfig):
    # [NS] ε of the thesis's HER; None keeps the task's own (sparse) reward.
    success_threshold: float | None = None
    reward: Literal["sparse", "dense"] = "sparse"  # "dense": −‖achieved − desired‖ (Fig C.4)

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.reward not in ("sparse", "dense"):
            raise ValueError(f"HER's reward must be 'sparse' or 'dense', got {self.reward!r}")
        if self.reward == "dense" and self.success_threshold is not None:
            raise ValueError("success_threshold is the sparse reward's ε; a dense reward has none (leave it None)")
        if self.success_threshold is not None and not self.success_threshold > 0:
            raise ValueError(f"success_threshold must be positive or None, got {self.success_threshold}")


class HER(OffPolicyGoalMethod):
    name = "her"
    config_class = HERConfig

    def relabelling_task(self) -> Any:
        if self.config.reward == "dense":
            return DistanceReward(self.task, negative_distance)
        if self.config.success_threshold is None:
            return self.task
        return DistanceReward(self.task, sparse_reward(self.config.success_threshold))
