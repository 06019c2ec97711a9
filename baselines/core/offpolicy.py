"""The goal-conditioned off-policy training loop shared by HER and the thesis's deep methods.

One budget unit is one environment step. Training runs whole episodes: each starts from a reset seeded by
the method's own generator, acts with the learner's exploration policy (SAC's stochastic policy, or
TD3/DDPG's deterministic policy plus Gaussian noise), and after ``warmup_steps`` random-action steps does
``updates_per_step`` gradient steps per environment step (a fractional ratio accumulates as credit).
Finished episodes go to the goal-relabelling replay buffer; with DDPG's ``normalise_inputs``, a relabelled sample
of each stored episode (one transition per step) then updates the learner's input statistics, as OpenAI baselines
HER's ``store_episode`` does.

Chunks end on episode boundaries, so the harness's evaluation and checkpoint points (multiples of
``eval_every`` steps) must be multiples of the horizon: then a checkpoint never has to capture a simulator
mid-episode, and resuming from it repeats the uninterrupted run exactly (networks, optimisers, replay
buffer and every generator are in the state).
"""

from __future__ import annotations

import copy
from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym
import numpy as np
import torch

from ... import envs  # noqa: F401  (registers the task ids)
from ...benchmark.interfaces import Method, merge_nested_tables
from ...envs.core import GoalTask, reset_for_next_episode
from .ddpg import DDPG, DDPGConfig
from .replay import EpisodeReplayBuffer, RelabelConfig
from .sac import SAC, SACConfig
from .td3 import TD3, TD3Config

Learner = SAC | TD3 | DDPG
# learner name -> (class, config class); each learner's own config holds its batch size.
LEARNERS: dict[str, tuple[type, type]] = {"sac": (SAC, SACConfig), "td3": (TD3, TD3Config), "ddpg": (DDPG, DDPGConfig)}


@dataclass
class OffPolicyConfig:
    """Loop settings; the hyperparameters of the chosen learner are in ``sac``, ``td3`` or ``ddpg``."""

    learner: str = "sac"
    sac: SACConfig = field(default_factory=SACConfig)
    td3: TD3Config = field(default_factory=TD3Config)
    ddpg: DDPGConfig = field(default_factory=DDPGConfig)
    buffer_capacity: int = 1_000_000  # ODAC Table B.3 and most thesis methods: 1e6 transitions
    updates_per_step: float = 1.0  # ODAC Table B.3: one training batch per environment step
    warmup_steps: int = 1_000  # [NS] uniform random actions before learning starts (fills the buffer)
    # TD3/DDPG exploration: Gaussian noise in half action ranges ([NS] in the thesis; TD3's usual 0.1).
    exploration_noise: float = 0.1
    # ODAC's Box 2D exploration (App. B.4.3: "a random action with probability 0.3 and repeats its…", truncated;
    # the authors' code wraps ε-greedy 0.3 in an occasional repeat of the previous action, probability 0.5).
    # Each step: repeat the previous action with repeat_action_probability, else a uniform random action with
    # random_action_probability, else the policy's exploration action. 0 and 0 (the default) is the plain policy.
    random_action_probability: float = 0.0
    repeat_action_probability: float = 0.0
    relabel: RelabelConfig = field(default_factory=lambda: RelabelConfig.her(4))

    def __post_init__(self) -> None:
        merge_nested_tables(self)  # configs arrive from TOML/JSON as plain dicts
        if self.learner not in LEARNERS:
            raise ValueError(f"unknown learner {self.learner!r}; valid learners: {sorted(LEARNERS)}")
        if self.updates_per_step < 0 or self.warmup_steps < 0 or self.exploration_noise < 0:
            raise ValueError("updates_per_step, warmup_steps and exploration_noise must be >= 0")
        for name in ("random_action_probability", "repeat_action_probability"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ValueError(f"{name} must be in [0, 1], got {getattr(self, name)}")
        if self.buffer_capacity < 1:
            raise ValueError(f"buffer_capacity must be >= 1, got {self.buffer_capacity}")

    @property
    def learner_config(self) -> SACConfig | TD3Config | DDPGConfig:
        return getattr(self, self.learner)


def evaluation_action(learner: Learner, observation: np.ndarray, goal: np.ndarray) -> torch.Tensor:
    """The deterministic action (SAC's policy mean; TD3/DDPG's μ without noise), as the thesis evaluates."""
    if isinstance(learner, SAC):
        return learner.act(observation, goal, deterministic=True)
    return learner.act(observation, goal, noise_std=0.0)


class PolicyAgent:
    """The evaluation agent: a frozen copy of the learner acting deterministically."""

    def __init__(self, learner: Learner) -> None:
        self._learner = copy.deepcopy(learner)

    def reset(self, observation: dict[str, np.ndarray], horizon: int) -> None:
        pass

    def act(self, observation: dict[str, np.ndarray]) -> np.ndarray:
        action = evaluation_action(self._learner, observation["observation"][None], observation["desired_goal"][None])
        return action[0].cpu().numpy().astype(np.float64)


class OffPolicyGoalMethod(Method):
    """A goal-conditioned off-policy method: one learner, one relabelling buffer, the loop above."""

    name = "off-policy-goal"
    config_class = OffPolicyConfig
    budget_unit = "env_steps"
    task_kinds = frozenset({"state"})

    def __init__(self, task_id: str, config: OffPolicyConfig, *, seed: int, device: str = "cpu") -> None:
        super().__init__(task_id, config, seed=seed, device=device)
        self.env = gym.make(task_id)
        task = self.env.unwrapped
        if not isinstance(task, GoalTask):
            raise ValueError(f"{self.name} needs a goalbench GoalTask, got {type(task).__name__} for {task_id!r}")
        self.task: GoalTask = task
        self.horizon = int(self.env.spec.max_episode_steps)
        spaces = self.env.observation_space
        self.buffer = self.build_buffer()
        self.buffer.task = self.relabelling_task()  # sizes come from the task; rewards from the method's choice
        self.rng = np.random.default_rng(seed)
        self.generator = torch.Generator().manual_seed(seed)  # network initialisation and exploration noise
        self.learner: Learner = self.build_learner(spaces["observation"].shape[0], spaces["desired_goal"].shape[0])
        self.batch_size = config.learner_config.batch_size
        self.env.action_space.seed(int(self.rng.integers(2**31)))
        self.env_steps = 0
        self.update_credit = 0.0
        self.last_diagnostics: dict[str, float] = {}

    #: A SAC subclass of the method's own (ODAC, UVD, DISCERN), built with SAC's config and then the method's
    #: whole config; None builds ``config.learner`` from ``LEARNERS``.
    sac_learner: type[SAC] | None = None

    def build_buffer(self) -> EpisodeReplayBuffer:
        """The relabelling replay buffer, sized from the task; methods that sample more from it override this."""
        return EpisodeReplayBuffer.for_task(
            self.task, capacity=self.config.buffer_capacity, relabel=self.config.relabel
        )

    def build_learner(self, observation_dim: int, goal_dim: int) -> Learner:
        """``sac_learner`` when the method has one, else the configured learner (``config.learner``)."""
        low, high = self.env.action_space.low, self.env.action_space.high
        if self.sac_learner is not None:
            return self.sac_learner(
                observation_dim,
                goal_dim,
                low,
                high,
                self.config.sac,
                self.config,
                generator=self.generator,
                device=self.device,
            )
        learner_class, _ = LEARNERS[self.config.learner]
        return learner_class(
            observation_dim,
            goal_dim,
            low,
            high,
            self.config.learner_config,
            generator=self.generator,
            device=self.device,
        )

    def relabelling_task(self) -> Any:
        """What recomputes rewards for relabelled goals: the task itself unless a method defines its own reward."""
        return self.task

    @property
    def progress(self) -> int:
        return self.env_steps

    def train(self, units: int) -> dict[str, float]:
        if units % self.horizon:
            raise ValueError(
                f"{self.name} trains whole episodes: eval_every/checkpoint_every must be multiples of the horizon "
                f"{self.horizon} of {self.task_id}, got a chunk of {units} steps"
            )
        returns = []
        for _ in range(units // self.horizon):
            returns.append(self._run_episode())
        return {
            "episode_return": float(np.mean(returns)),
            "buffer_transitions": float(len(self.buffer)),
            **self.last_diagnostics,
        }

    def _run_episode(self) -> float:
        observation, _ = reset_for_next_episode(self.env, int(self.rng.integers(2**31)))  # reset-free tasks carry over
        keys = ("observation", "achieved_goal", "desired_goal")
        rows = {key: [observation[key]] for key in keys}
        actions, infos, total = [], [], 0.0
        for _ in range(self.horizon):
            if self.env_steps < self.config.warmup_steps:
                action = self.env.action_space.sample()
            else:
                action = self._exploration_action(observation, actions[-1] if actions else None)
            observation, reward, terminated, truncated, info = self.env.step(action)
            total += float(reward)
            infos.append(info)
            for key in keys:
                rows[key].append(observation[key])
            actions.append(action)
            self.env_steps += 1
            self._learn()
            if terminated or truncated:
                break
        self.add_episode({key: np.asarray(value) for key, value in rows.items()}, np.asarray(actions), infos)
        if isinstance(self.learner, DDPG) and self.learner.config.normalise_inputs:
            # Only when on: no draws from self.rng otherwise, so runs without it are unchanged.
            sample = self.buffer.sample(len(actions), self.rng, latest_episode=True)
            self.learner.update_input_statistics(sample.observation, sample.desired_goal)
        return total

    def add_episode(self, rows: dict[str, np.ndarray], actions: np.ndarray, infos: list[dict[str, Any]]) -> None:
        """Store a finished episode; methods whose reward comes from the step infos store it from them."""
        self.buffer.add_episode(rows, actions)

    def _exploration_action(self, observation: dict[str, np.ndarray], previous: np.ndarray | None) -> np.ndarray:
        """SAC samples its stochastic policy; TD3/DDPG add Gaussian noise to μ; optionally repeated or random
        actions (``repeat_action_probability``, ``random_action_probability``; no draws when they are 0)."""
        config = self.config
        repeat = config.repeat_action_probability
        if previous is not None and repeat and self.rng.random() < repeat:
            return previous
        if config.random_action_probability and self.rng.random() < config.random_action_probability:
            return self.env.action_space.sample()
        inputs = (observation["observation"][None], observation["desired_goal"][None])
        if isinstance(self.learner, SAC):
            action = self.learner.act(*inputs, deterministic=False, generator=self.generator)
        else:
            action = self.learner.act(*inputs, noise_std=self.config.exploration_noise, generator=self.generator)
        return action[0].cpu().numpy()

    def _learn(self) -> None:
        if self.env_steps < self.config.warmup_steps or len(self.buffer) < self.batch_size:
            return
        self.update_credit += self.config.updates_per_step
        while self.update_credit >= 1.0:
            batch = self.buffer.sample(self.batch_size, self.rng).to_torch(self.device)
            try:
                self.last_diagnostics = self.learner.update(batch)
            except FloatingPointError as error:
                raise FloatingPointError(f"at env step {self.env_steps}: {error}") from error
            self.update_credit -= 1.0

    def agent(self) -> PolicyAgent:
        return PolicyAgent(self.learner)

    def close(self) -> None:
        self.env.close()

    def state_dict(self) -> dict[str, Any]:
        return {
            "env_steps": self.env_steps,
            "update_credit": self.update_credit,
            "learner": self.learner.state_dict(),
            "buffer": self.buffer.state_dict(),
            "rng": copy.deepcopy(self.rng.bit_generator.state),
            "generator": self.generator.get_state(),
            "action_space_rng": copy.deepcopy(self.env.action_space.np_random.bit_generator.state),
            "last_diagnostics": dict(self.last_diagnostics),
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.env_steps = int(state["env_steps"])
        self.update_credit = float(state["update_credit"])
        self.learner.load_state_dict(state["learner"])
        self.buffer.load_state_dict(state["buffer"])
        self.rng.bit_generator.state = copy.deepcopy(state["rng"])
        self.generator.set_state(state["generator"])
        self.env.action_space.np_random.bit_generator.state = copy.deepcopy(state["action_space_rng"])
        self.last_diagnostics = dict(state["last_diagnostics"])
