"""HER (Andrychowicz et al., 2017): hindsight relabelling with a sparse reward, on SAC.

The thesis's HER baseline (Fig 2.4, §2.3.5) uses a sparse reward, −1 until the achieved goal is
within ε of the desired goal and 0 within it, and ``future`` relabelling. On a task whose own reward is
already that sparse reward (FetchPush: ε = 0.05 m) ``success_threshold`` stays ``None`` and the task's reward
is used; otherwise HER recomputes −[distance ≥ ε] from the task's ``goal_distance``. ``reward = "dense"`` is the
HER paper's other reward, −‖achieved − desired‖ (thesis Fig C.4 compares both). ``reward = "task"`` is the task's own
``compute_reward`` whatever it is: on TDM's tasks (thesis §4.1.4, App. D.1.1.6) the shaped two-stage Pusher reward
and the ℓ1 distances of the cheetah and the ants, which Fig 4.2's dense-reward DDPG trains on.

Fig 4.2's model-free baselines are configurations of this class (App. D.1.1.2: DDPG, Polyak 0.999 for DDPG and 0.95
for HER and DDPG-Sparse, which is ``ddpg.tau`` 0.001 and 0.05):

* DDPG: ``learner = "ddpg"``, ``reward = "task"``, ``relabel = {}`` (no relabelling), ``ddpg.tau = 0.001``;
* DDPG-Sparse: ``learner = "ddpg"``, ``success_threshold = ε``, ``relabel = {}``, ``ddpg.tau = 0.05``;
* HER: ``learner = "ddpg"``, ``success_threshold = ε``, ``relabel = { future = 0.8 }``, ``ddpg.tau = 0.05``.

ε is [NS] for these tasks; ``success_threshold = "task"`` takes each task's own success distance (its
``success_distance``, where its episodes end), so one spec variant gives every task its own ε.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal

from .core.offpolicy import OffPolicyConfig, OffPolicyGoalMethod
from .core.rewards import DistanceReward, negative_distance, sparse_reward


@dataclass
class HERConfig(OffPolicyConfig):
    # [NS] ε of the thesis's HER; None keeps the task's own (sparse) reward; "task": the task's success_distance.
    success_threshold: float | Literal["task"] | None = None
    # "dense": −‖achieved − desired‖ (Fig C.4); "task": the task's own reward (Fig 4.2's DDPG).
    reward: Literal["sparse", "dense", "task"] = "sparse"

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.reward not in ("sparse", "dense", "task"):
            raise ValueError(f"HER's reward must be 'sparse', 'dense' or 'task', got {self.reward!r}")
        if self.reward != "sparse" and self.success_threshold is not None:
            raise ValueError(
                f"success_threshold is the sparse reward's ε; a {self.reward} reward has none (leave it None)"
            )
        threshold = self.success_threshold
        if isinstance(threshold, str) and threshold != "task":
            raise ValueError(f"success_threshold must be a positive number, 'task' or None, got {threshold!r}")
        if threshold is not None and threshold != "task" and not threshold > 0:
            raise ValueError(f"success_threshold must be a positive number, 'task' or None, got {threshold}")


class HER(OffPolicyGoalMethod):
    name = "her"
    config_class = HERConfig

    def relabelling_task(self) -> Any:
        if self.config.reward == "dense":
            return DistanceReward(self.task, negative_distance)
        if self.config.reward == "task" or self.config.success_threshold is None:
            return self.task
        threshold = self.config.success_threshold
        if threshold == "task":
            threshold = getattr(self.task, "success_distance", None)
            if threshold is None:
                raise ValueError(
                    f"success_threshold = 'task' needs a task with a success_distance; {self.task_id} has none "
                    "(give ε as a number)"
                )
        return DistanceReward(self.task, sparse_reward(float(threshold)))
