"""VICE per subtask: the thesis's VICE baseline on multi-stage tasks (Fig 5.5, App. E.1.4.4), on SAC.

M separate VICE learners (``baselines/vice.py``), one per subtask i of the task's M, share nothing:
    stage i   classifier D_i(s, s_f) = σ(f_i(s, s_f) − log π_i(a | s, s_f)) from subtask i's K example pairs (s, s_f)
              (positives) and its own buffer's (s′, s_f) (negatives), with mixup; reward r_i = f_i(s′, s_f)
              policy π_i(a | s, s_f) by SAC on r_i, its own replay buffer and its own episodes toward the task's s_f
"Sharing data among different tasks would not respect the adversarial optimization", so each policy collects its
own experience: a budget of T steps trains every stage for T steps of its own, M·T environment steps in all (the
thesis: VICE "is generously allowed to experience N× the data"). The x-axis of a VICE curve is steps per stage.
Evaluation runs the policies in sequence, as DisCo's is: π_i acts while the task announces subtask i in focus
(its ``subtask`` observation, H/M steps each). Stage i's generators are seeded by seed + i · STAGE_SEED_STRIDE.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np

from ..benchmark.interfaces import Agent, Method
from .vice import VICE, VICEConfig

STAGE_SEED_STRIDE = 7919  # any constant: stage i's seed is seed + i · 7919, so no two stages share generators


@dataclass
class StagedVICEConfig(VICEConfig):
    examples: str = "flat_world_objects"  # a pair set (s, s_f) in ``components`` subtask blocks
    components: int = 4

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.subtask != -1:
            raise ValueError(
                f"VICE per subtask sets each stage's subtask itself; leave subtask at -1, got {self.subtask}"
            )


class StagedAgent:
    """The stages' agents, the one of the subtask in focus acting (the task's ``subtask`` one-hot)."""

    def __init__(self, agents: list[Agent]) -> None:
        self.agents = agents

    def reset(self, observation: dict[str, np.ndarray], horizon: int) -> None:
        for agent in self.agents:
            agent.reset(observation, horizon)

    def act(self, observation: dict[str, np.ndarray]) -> np.ndarray:
        if "subtask" not in observation:
            raise ValueError("VICE per subtask acts on the subtask in focus: the task's observation needs 'subtask'")
        return self.agents[int(np.argmax(observation["subtask"]))].act(observation)


class StagedVICE(Method):
    name = "vice-stages"
    config_class = StagedVICEConfig
    budget_unit = "env_steps"
    task_kinds = frozenset({"state"})

    def __init__(self, task_id: str, config: StagedVICEConfig, *, seed: int, device: str = "cpu") -> None:
        super().__init__(task_id, config, seed=seed, device=device)
        stage_fields = {f.name: getattr(config, f.name) for f in dataclasses.fields(VICEConfig)}
        self.stages = [
            VICE(
                task_id,
                VICEConfig(**{**stage_fields, "subtask": index}),
                seed=seed + index * STAGE_SEED_STRIDE,
                device=device,
            )
            for index in range(config.components)
        ]
        spaces = self.stages[0].env.observation_space
        subtask = spaces.spaces.get("subtask") if isinstance(spaces, gym.spaces.Dict) else None
        announced = subtask.shape[0] if subtask is not None and subtask.shape else None
        if announced != config.components:
            raise ValueError(
                f"VICE per subtask needs a task announcing one of {config.components} subtasks ('subtask'); "
                f"{task_id} announces {announced or 'none'}"
            )

    @property
    def progress(self) -> int:
        return self.stages[0].progress  # steps per stage: every stage trains the same number

    def train(self, units: int) -> dict[str, float]:
        diagnostics: dict[str, float] = {}
        for index, stage in enumerate(self.stages):
            diagnostics.update({f"stage{index}/{name}": value for name, value in stage.train(units).items()})
        for name in ("episode_return", "classifier_loss"):
            values = [diagnostics[key] for key in diagnostics if key.endswith(f"/{name}")]
            if values:
                diagnostics[name] = float(np.mean(values))
        return diagnostics

    def agent(self) -> StagedAgent:
        return StagedAgent([stage.agent() for stage in self.stages])

    def close(self) -> None:
        for stage in self.stages:
            stage.close()

    def state_dict(self) -> dict[str, Any]:
        return {"stages": [stage.state_dict() for stage in self.stages]}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        for stage, stage_state in zip(self.stages, state["stages"], strict=True):
            stage.load_state_dict(stage_state)
