"""Every result's budgets are whole episodes of every task it runs: the off-policy loop trains whole episodes, so an
evaluation or checkpoint interval that is not a multiple of a task's horizon stops the run at its first chunk."""

from __future__ import annotations

import goalbench.envs  # noqa: F401
import gymnasium as gym
from goalbench.replication.spec import load_specs


def test_env_step_budgets_evaluations_and_checkpoints_are_whole_episodes_of_each_task():
    broken = []
    for spec_id, spec in load_specs().items():
        if spec.budget_unit != "env_steps":
            continue
        for scale_name, scale in spec.scales.items():
            for task in spec.tasks:
                budget = scale.budget_for(task)
                for variant in spec.variants:
                    run_task = spec.task_for(task, scale_name, variant.key)
                    horizon = gym.spec(run_task).max_episode_steps or 1
                    for what in ("budget", "eval_every", "checkpoint_every"):
                        value = getattr(budget, what)
                        if value % horizon:
                            broken.append(
                                f"{spec_id} {scale_name} {run_task} ({variant.key}): {what} {value} % {horizon}"
                            )
    assert not broken, "\n".join(sorted(set(broken)))
