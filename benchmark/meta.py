"""The meta-evaluator of Chapter 5.2 (SMAC, PEARL and their baselines): adaptation to the unseen test tasks.

Per test task of the task family's test split (``envs/meta_tasks.py``; the split's parameters are part of the hashed
cases) a fresh agent, ``method.agent()``, so that its context starts empty, runs ``adaptation_episodes`` episodes of
the task's horizon (T_adapt = 3, Table E.5), each from a seeded reset to that task. The agent never sees the task's
parameter: each observation it gets is the task's without ``desired_goal`` and with ``previous_reward``, the reward its
last action earned; at a reset that is the reward of the previous episode's last action (0 before the first), and
``previous_final_observation`` is the state that action reached, so no transition is lost to an agent that collects
its context. Whatever it infers, it infers inside its own ``act`` from its history, episode after episode
(``benchmark/DESIGN.md``). Evaluating at progress 0 works as every protocol does: meta-evaluation before
any training.

Metrics: ``post_adaptation_return`` (the last episode's return, mean over test tasks: Fig 5.10's y value),
``first_episode_return`` (before any adaptation but the first episode's own) and ``return_episode_<k>`` per episode;
the per-task values as ``per_task/<metric>`` artifacts, and where the task reports a position (``evaluation_state``'s
``xy``), every episode's XY trajectory as ``xy_trajectories`` (tasks × episodes × steps + 1 × 2: Fig 5.11).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING, Any, ClassVar, cast

import gymnasium as gym
import numpy as np

from .. import envs  # noqa: F401  (registers the goalbench ids)
from ..envs.meta_tasks import ANT_DIRECTIONS, CHEETAH_VELOCITIES, POINT_DIRECTIONS, TaskFamily
from .interfaces import Agent, Method
from .protocol import EvaluationProtocol, EvaluationResult

if TYPE_CHECKING:
    from ..envs.core import GoalTask

HIDDEN = "desired_goal"  # the task's parameter: never shown to a meta-RL agent


def agent_view(
    observation: Mapping[str, np.ndarray], previous_reward: float, previous_final: np.ndarray | None = None
) -> dict[str, np.ndarray]:
    """What a meta-RL agent sees of an observation: everything but the task's parameter, the last reward and, at a
    reset after an episode of the same task, the state that episode ended in."""
    view = {key: value for key, value in observation.items() if key != HIDDEN}
    view["previous_reward"] = np.array([previous_reward], dtype=np.float64)
    if previous_final is not None:
        view["previous_final_observation"] = np.asarray(previous_final)
    return view


class MetaAdaptationProtocol(EvaluationProtocol):
    """The meta-evaluator (module docstring). A family's protocol holds data only: ``version``, ``seed``, ``family``,
    ``adaptation_episodes`` and ``test_tasks`` (task id -> how many of the test split it evaluates)."""

    family: ClassVar[TaskFamily]
    adaptation_episodes: ClassVar[int]
    test_tasks: ClassVar[Mapping[str, int]]

    def __init__(self, task_id: str) -> None:
        self._set_episodic_task(task_id, self.test_tasks, type(self).__name__.removesuffix("Protocol"))

    def parameters(self) -> dict[str, Any]:
        return {
            "family": self.family.name,
            "family_hash": self.family.content_hash(),
            "test_tasks": self.episodes,
            "adaptation_episodes": self.adaptation_episodes,
            "horizon": self.horizon,
        }

    def cases(self) -> dict[str, np.ndarray]:
        rng = np.random.default_rng(self.seed)
        tasks = self.family.tasks("test")[: self.episodes]
        seeds = rng.integers(0, 2**31 - 1, size=(len(tasks), self.adaptation_episodes), dtype=np.int64)
        return {"tasks": tasks, "episode_seeds": seeds}

    def evaluate(self, method: Method) -> EvaluationResult:
        cases = self.cases()
        env = gym.make(self.task_id)
        returns, trajectories = [], []
        try:
            for task, seeds in zip(cases["tasks"], cases["episode_seeds"]):
                agent = method.agent()  # a fresh context per test task
                task_returns, task_xy = [], []
                ending: tuple[float, np.ndarray] | None = None  # the previous episode's last reward and state
                for seed in seeds:
                    total, xy, ending = self._episode(env, agent, task, int(seed), ending)
                    task_returns.append(total)
                    task_xy.append(xy)
                returns.append(task_returns)
                trajectories.append(task_xy)
        finally:
            env.close()
        per_task = np.asarray(returns, dtype=np.float64)  # (tasks, episodes)
        metrics = {
            "post_adaptation_return": float(per_task[:, -1].mean()),
            "first_episode_return": float(per_task[:, 0].mean()),
            **{f"return_episode_{k}": float(per_task[:, k].mean()) for k in range(self.adaptation_episodes)},
        }
        artifacts: dict[str, np.ndarray] = {
            "per_task/post_adaptation_return": per_task[:, -1].copy(),
            "per_task/returns": per_task,
        }
        if trajectories[0][0] is not None:
            artifacts["xy_trajectories"] = np.asarray(trajectories, dtype=np.float64)
        return EvaluationResult(metrics=metrics, artifacts=artifacts, rollouts=[])

    def _episode(
        self, env: gym.Env, agent: Agent, task: np.ndarray, seed: int, ending: tuple[float, np.ndarray] | None
    ) -> tuple[float, np.ndarray | None, tuple[float, np.ndarray]]:
        """One episode of ``task`` after the one that ended with ``ending`` (its last reward and state; None for the
        first): its return, its XY trajectory where the task reports one, and how it ended."""
        task_env = cast("GoalTask", env.unwrapped)
        observation, _ = env.reset(seed=seed, options={"goal": task})
        state = task_env.evaluation_state()
        xy = [state["xy"]] if "xy" in state else None
        reset_view = agent_view(observation, 0.0) if ending is None else agent_view(observation, *ending)
        agent.reset(reset_view, self.horizon)
        reward, total = 0.0, 0.0
        for _ in range(self.horizon):
            observation, step_reward, terminated, truncated, _ = env.step(agent.act(agent_view(observation, reward)))
            reward = float(step_reward)
            total += reward
            if xy is not None:
                xy.append(task_env.evaluation_state()["xy"])
            if terminated or truncated:
                break
        return total, None if xy is None else np.asarray(xy), (reward, observation["observation"])


class PointDirectionProtocol(MetaAdaptationProtocol):
    version = 1
    seed = 5202  # fixed protocol seed (any constant)
    family = POINT_DIRECTIONS
    adaptation_episodes = 3  # as Table E.5's T_adapt
    test_tasks = {"goalbench/PointDirection-v1": 20, "goalbench/PointDirection-smoke-v1": 5}


class CheetahVelocityProtocol(MetaAdaptationProtocol):
    version = 1
    seed = 5204  # fixed protocol seed (any constant)
    family = CHEETAH_VELOCITIES
    adaptation_episodes = 3  # Table E.5: T_adapt = 3 episodes of 200 steps, the last one scored
    test_tasks = {"goalbench/CheetahVelocity-v1": 30, "goalbench/CheetahVelocity-smoke-v1": 3}


class AntDirectionProtocol(MetaAdaptationProtocol):
    version = 1
    seed = 5206  # fixed protocol seed (any constant)
    family = ANT_DIRECTIONS
    adaptation_episodes = 3  # Table E.5: T_adapt = 3 episodes of 200 steps, the last one scored
    test_tasks = {"goalbench/AntDirection-v1": 20, "goalbench/AntDirection-smoke-v1": 3}
