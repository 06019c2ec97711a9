"""Methods written outside goalbench, as a user would: the tests import this module by its file path (PYTHONPATH),
exactly as ``replicate --method outside_methods:GreedyToGoal`` does."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from goalbench.benchmark.interfaces import Method


@dataclass
class ScriptedConfig:
    gain: float = 1.0  # action = gain * (goal - position), clipped to the action box
    action_noise: float = 0.0  # std of Gaussian noise added to each action


class _ScriptedAgent:
    def __init__(self, config: ScriptedConfig, rng: np.random.Generator, random_actions: bool) -> None:
        self.config, self.rng, self.random_actions = config, rng, random_actions

    def reset(self, observation, horizon):
        pass

    def act(self, observation):
        if self.random_actions:
            return self.rng.uniform(-1.0, 1.0, size=np.shape(observation["desired_goal"]))
        step = self.config.gain * (observation["desired_goal"] - observation["achieved_goal"])
        return np.clip(step + self.config.action_noise * self.rng.standard_normal(step.shape), -1.0, 1.0)


class _Scripted(Method):
    config_class = ScriptedConfig
    budget_unit = "env_steps"
    random_actions = False

    def __init__(self, task_id, config, *, seed, device="cpu"):
        super().__init__(task_id, config, seed=seed, device=device)
        self.steps = 0
        self.rng = np.random.default_rng(seed)

    @property
    def progress(self):
        return self.steps

    def train(self, units):
        self.steps += units  # nothing to learn: the budget is only counted
        return {}

    def agent(self):
        return _ScriptedAgent(self.config, self.rng, self.random_actions)

    def state_dict(self):
        return {"steps": self.steps, "rng": self.rng.bit_generator.state}

    def load_state_dict(self, state):
        self.steps = state["steps"]
        self.rng.bit_generator.state = state["rng"]


class GreedyToGoal(_Scripted):
    """Heads straight for the goal: on Box 2D it runs into the box's face and stays there."""

    name = "greedy-to-goal"


class RandomActions(_Scripted):
    name = "random-actions"
    random_actions = True


class CountsIterations(_Scripted):
    """Right capabilities, wrong budget unit for an env_steps result."""

    name = "counts-iterations"
    budget_unit = "iterations"


class NoAgent(Method):
    """Trains, but offers the evaluator nothing to act with."""

    name = "no-agent"
    config_class = ScriptedConfig
    budget_unit = "env_steps"

    def __init__(self, task_id, config, *, seed, device="cpu"):
        super().__init__(task_id, config, seed=seed, device=device)
        self.steps = 0

    @property
    def progress(self):
        return self.steps

    def train(self, units):
        self.steps += units
        return {}

    def state_dict(self):
        return {"steps": self.steps}

    def load_state_dict(self, state):
        self.steps = state["steps"]


class Explodes(_Scripted):
    """Fails in training on seed 1: the command must go on with the other runs and count the lost seed."""

    name = "explodes"

    def train(self, units):
        if self.seed == 1:
            raise RuntimeError("simulated crash in the user's training loop")
        return super().train(units)
