"""The goal-conditioned off-policy training loop shared by every deep goal-reaching method of the thesis.

One budget unit is one environment step. Training runs whole episodes: each starts from a reset seeded by the
method's own generator, acts with the learner's exploration action (``Learner.act(..., explore=True)``: SAC samples
its stochastic policy; TD3/DDPG add their exploration noise, ``core/exploration.py``, to μ), and after
``warmup_steps`` random-action steps does ``updates_per_step`` gradient steps per environment step (a fractional
ratio accumulates as credit). Finished episodes go to the goal-relabelling replay buffer; with DDPG's
``normalise_inputs``, a relabelled sample of each stored episode (one transition per step) then updates the
learner's input statistics, as OpenAI baselines HER's ``store_episode`` does.

Methods change the loop through hooks, never by rewriting it: the episode's goal (``exploration_goal``), the goal
of each step (``acting_goal``: HIRO's subgoals), what the policy sees of an observation (``perceive``: RIG's image
latents), ``after_step``, how the episode is stored (``store_episode``) and what follows (``end_episode``: RIG's VAE
rounds). Their checkpoints are the attributes each
class names in ``checkpoint_attributes`` (``core/state.py``).

Chunks end on episode boundaries, so the harness's evaluation and checkpoint points (multiples of
``eval_every`` steps) must be multiples of the horizon: then a checkpoint never has to capture a simulator
mid-episode, and resuming from it repeats the uninterrupted run exactly (networks, optimisers, replay
buffer and every generator are in the state). On a task whose episodes end early at the goal (TDM's, thesis
§4.1.4) a chunk holds more episodes, and its last is truncated at the chunk's end, so a chunk is exactly its
budget.
"""

from __future__ import annotations

import copy
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, ClassVar, Protocol

import gymnasium as gym
import numpy as np
import torch

from ... import envs  # noqa: F401  (registers the task ids)
from ...benchmark.interfaces import Method, merge_nested_tables
from ...envs.core import GoalTask, reset_for_next_episode
from .ddpg import DDPG, DDPGConfig
from .exploration import ActionNoise, GaussianActionNoise
from .replay import Batch, EpisodeReplayBuffer, RelabelConfig
from .sac import SAC, SACConfig
from .state import declared_state, load_declared_state
from .td3 import TD3, TD3Config


@dataclass(frozen=True)
class LearnerEntry:
    """A learner the loop can build by name: its class, its config class (which holds its batch size) and the
    exploration noise it gets from the loop's config."""

    learner_class: type
    config_class: type
    exploration: Callable[[OffPolicyConfig], ActionNoise | None]


def _gaussian(config: OffPolicyConfig) -> GaussianActionNoise:
    return GaussianActionNoise(config.exploration_noise)


LEARNERS: dict[str, LearnerEntry] = {
    "sac": LearnerEntry(SAC, SACConfig, lambda config: None),  # a stochastic policy explores by sampling
    "td3": LearnerEntry(TD3, TD3Config, _gaussian),
    "ddpg": LearnerEntry(DDPG, DDPGConfig, _gaussian),
}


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


class Learner(Protocol):
    """What the loop needs of a learner (SAC, TD3, DDPG and the methods' own SAC learners implement it)."""

    #: Whether :meth:`update_input_statistics` must be called after storing each episode (DDPG's normalise_inputs).
    normalises_inputs: bool

    def act(
        self, observation: Any, goal: Any, *, explore: bool, generator: torch.Generator | None = None
    ) -> torch.Tensor:
        """Actions (B, action_dim) for observations (B, ·) and goals (B, ·): the evaluation action when not
        ``explore``, else the exploration action (its randomness from ``generator``)."""
        ...

    def update(self, batch: Any) -> dict[str, float]: ...

    def update_input_statistics(self, observations: np.ndarray, goals: np.ndarray) -> None:
        """Add raw observations and goals to the input normalisers' statistics (only if ``normalises_inputs``)."""
        ...

    def state_dict(self) -> dict[str, Any]: ...

    def load_state_dict(self, state: dict[str, Any]) -> None: ...


class PolicyAgent:
    """The evaluation agent: a frozen copy of the learner acting deterministically."""

    def __init__(self, learner: Learner) -> None:
        self._learner = copy.deepcopy(learner)

    def reset(self, observation: dict[str, np.ndarray], horizon: int) -> None:
        pass

    def act(self, observation: dict[str, np.ndarray]) -> np.ndarray:
        action = self._learner.act(observation["observation"][None], observation["desired_goal"][None], explore=False)
        return action[0].cpu().numpy().astype(np.float64)


@dataclass
class Episode:
    """One training episode as the loop collected it, for the hooks that store it and learn from it."""

    goal: np.ndarray  # the goal the policy pursued (``exploration_goal``)
    reset_info: dict[str, Any]
    observations: list[dict[str, np.ndarray]] = field(default_factory=list)  # s_0 .. s_T as the env gave them
    perceived: list[dict[str, np.ndarray]] = field(default_factory=list)  # ``perceive`` of each observation
    actions: list[np.ndarray] = field(default_factory=list)
    rewards: list[float] = field(default_factory=list)  # the env's rewards
    infos: list[dict[str, Any]] = field(default_factory=list)  # the T step infos

    def rows(self, key: str) -> np.ndarray:
        """The stacked ``key`` entries of s_0 .. s_T, (T + 1, ·)."""
        return np.asarray([observation[key] for observation in self.observations])


def make_goal_task(method: str, task_id: str) -> tuple[gym.Env, GoalTask, int]:
    """``gym.make(task_id)``, its goalbench task and its horizon, for a method that trains whole episodes on it."""
    env = gym.make(task_id)
    task = env.unwrapped
    if not isinstance(task, GoalTask):
        raise ValueError(f"{method} needs a goalbench GoalTask, got {type(task).__name__} for {task_id!r}")
    spec = env.spec
    if spec is None or spec.max_episode_steps is None:
        raise ValueError(f"{method} trains whole episodes: {task_id!r} must be registered with a horizon")
    return env, task, int(spec.max_episode_steps)


class OffPolicyGoalMethod(Method):
    """A goal-conditioned off-policy method: one learner, one relabelling buffer, one episode loop.

    The loop (:meth:`_run_episode`) is the same for every method; methods change it through hooks:
    ``exploration_goal`` (the episode's goal), ``acting_goal`` (the goal of each step), ``perceive`` (what the policy
    sees of an observation), ``after_step``, ``store_episode`` (how a finished episode is stored), ``end_episode``
    (what follows storing it), ``training_batch`` (the batch of each update) and ``episode_return``; and build their
    parts with ``build_buffer``, ``relabelling_task``, ``build_learner`` and ``build_exploration``. Checkpoints hold
    the attributes every class declares in ``checkpoint_attributes``.
    """

    name = "off-policy-goal"
    config_class = OffPolicyConfig
    budget_unit = "env_steps"
    task_kinds = frozenset({"state"})
    checkpoint_attributes: ClassVar[tuple[str, ...]] = (
        "env_steps",
        "update_credit",
        "learner",
        "buffer",
        "rng",
        "generator",
        "env.action_space.np_random",
        "exploration",
        "last_diagnostics",
    )

    #: A SAC subclass of the method's own (ODAC, UVD, DISCERN), built from the method's whole config and then SAC's
    #: arguments; None builds ``config.learner`` from ``LEARNERS``.
    sac_learner: Callable[..., SAC] | None = None

    def __init__(self, task_id: str, config: OffPolicyConfig, *, seed: int, device: str = "cpu") -> None:
        super().__init__(task_id, config, seed=seed, device=device)
        self.env, self.task, self.horizon = make_goal_task(self.name, task_id)
        self.buffer = self.build_buffer()
        self.buffer.task = self.relabelling_task()  # sizes come from the task; rewards from the method's choice
        self.rng = np.random.default_rng(seed)
        self.generator = torch.Generator().manual_seed(seed)  # network initialisation and exploration noise
        self.exploration = self.build_exploration()
        observation_dim, goal_dim = (self.observation_box(key).shape[0] for key in ("observation", "desired_goal"))
        self.learner: Learner = self.build_learner(observation_dim, goal_dim)
        self.batch_size = config.learner_config.batch_size
        self.env.action_space.seed(int(self.rng.integers(2**31)))
        self.env_steps = 0
        self.update_credit = 0.0
        self.last_diagnostics: dict[str, float] = {}

    @property
    def action_space(self) -> gym.spaces.Box:
        """The task's action box (a goal task acts in a box)."""
        space = self.env.action_space
        if not isinstance(space, gym.spaces.Box):
            raise TypeError(f"{self.name} needs a Box action space, got {space} for {self.task_id!r}")
        return space

    def observation_box(self, key: str) -> gym.spaces.Box:
        """The box of one entry of the task's observation dict ("observation", "achieved_goal", "desired_goal")."""
        spaces = self.env.observation_space
        space = spaces[key] if isinstance(spaces, gym.spaces.Dict) else None
        if not isinstance(space, gym.spaces.Box):
            raise TypeError(f"{self.name} needs a dict of boxes as observations, got {spaces} for {self.task_id!r}")
        return space

    # --- construction hooks -----------------------------------------------------------------------------------

    def build_buffer(self) -> EpisodeReplayBuffer:
        """The relabelling replay buffer, sized from the task; methods that sample more from it override this."""
        return EpisodeReplayBuffer.for_task(
            self.task, capacity=self.config.buffer_capacity, relabel=self.config.relabel
        )

    def relabelling_task(self) -> Any:
        """What recomputes rewards for relabelled goals: the task itself unless a method defines its own reward."""
        return self.task

    def build_exploration(self) -> ActionNoise | None:
        """The noise the learner adds when it explores: Gaussian for TD3 and DDPG (``exploration_noise``), none for
        SAC, whose policy is stochastic."""
        return LEARNERS[self.config.learner].exploration(self.config)

    def build_learner(self, observation_dim: int, goal_dim: int) -> Learner:
        """``sac_learner`` when the method has one, else the configured learner (``config.learner``)."""
        low, high = self.action_space.low, self.action_space.high
        if self.sac_learner is not None:
            return self.sac_learner(
                self.config,
                observation_dim,
                goal_dim,
                low,
                high,
                self.config.sac,
                generator=self.generator,
                device=self.device,
            )
        return LEARNERS[self.config.learner].learner_class(
            observation_dim,
            goal_dim,
            low,
            high,
            self.config.learner_config,
            generator=self.generator,
            device=self.device,
            exploration=self.exploration,
        )

    # --- the loop and its hooks ---------------------------------------------------------------------------------

    @property
    def progress(self) -> int:
        return self.env_steps

    def train(self, units: int) -> dict[str, float]:
        if units % self.horizon:
            raise ValueError(
                f"{self.name} trains whole episodes: eval_every/checkpoint_every must be multiples of the horizon "
                f"{self.horizon} of {self.task_id}, got a chunk of {units} steps"
            )
        returns, end = [], self.env_steps + units
        while self.env_steps < end:  # whole episodes; on a task that ends episodes early at the goal, more of them
            returns.append(self._run_episode(min(self.horizon, end - self.env_steps)))
        return {
            "episode_return": float(np.mean(returns)),
            "buffer_transitions": float(len(self.buffer)),
            **self.last_diagnostics,
        }

    def _run_episode(self, steps: int) -> float:
        """One episode of at most ``steps`` steps: the horizon, or what is left of the chunk when episodes that ended
        early at the goal used part of it (that last episode is truncated there, so chunks still end on episode
        boundaries and training takes exactly its budget)."""
        observation, reset_info = reset_for_next_episode(self.env, int(self.rng.integers(2**31)))  # reset-free: carry
        episode = Episode(self.exploration_goal(observation), reset_info)
        if self.exploration is not None:
            self.exploration.reset()
        episode.observations.append(observation)
        episode.perceived.append(self.perceive(observation))
        for _ in range(steps):
            goal = self.acting_goal(episode)  # every step, warm-up included: HIRO's subgoals are chosen here
            if self.env_steps < self.config.warmup_steps:
                action = self.env.action_space.sample()
            else:
                action = self._exploration_action(episode, goal)
            observation, reward, terminated, truncated, info = self.env.step(action)
            episode.observations.append(observation)
            episode.perceived.append(self.perceive(observation))
            episode.actions.append(action)
            episode.rewards.append(float(reward))
            episode.infos.append(info)
            self.env_steps += 1
            self._learn()
            self.after_step()
            if terminated or truncated:
                break
        self.store_episode(episode)
        if self.learner.normalises_inputs:
            # Only then: no draws from self.rng otherwise, so runs without it are unchanged.
            sample = self.buffer.sample(len(episode.actions), self.rng, latest_episode=True)
            self.learner.update_input_statistics(sample.observation, sample.desired_goal)
        self.end_episode(episode)
        return self.episode_return(episode)

    def exploration_goal(self, observation: dict[str, np.ndarray]) -> np.ndarray:
        """The goal the policy pursues this episode, from the reset's observation: the task's own goal by default."""
        return observation["desired_goal"]

    def acting_goal(self, episode: Episode) -> np.ndarray:
        """The goal the policy acts toward at the episode's next step (called once per step): the episode's goal by
        default; HIRO's changing subgoal target."""
        return episode.goal

    def perceive(self, observation: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        """What the method keeps of an observation; its "observation" entry is what the policy sees (RIG: the
        latent of the image). By default the observation itself."""
        return observation

    def after_step(self) -> None:
        """Called after every environment step and its learning (RIG checks whether a VAE round falls due)."""

    def store_episode(self, episode: Episode) -> None:
        """Store a finished episode: by default its observations as the env gave them (each with its own desired
        goal), through ``add_episode``."""
        rows = {key: episode.rows(key) for key in ("observation", "achieved_goal", "desired_goal")}
        self.add_episode(rows, np.asarray(episode.actions), episode.infos)

    def add_episode(self, rows: dict[str, np.ndarray], actions: np.ndarray, infos: list[dict[str, Any]]) -> None:
        """Store an episode's rows; methods whose reward comes from the step infos store it from them."""
        self.buffer.add_episode(rows, actions)

    def end_episode(self, episode: Episode) -> None:
        """Called after the episode is stored (RIG trains its VAE here); nothing by default."""

    def episode_return(self, episode: Episode) -> float:
        """The ``episode_return`` diagnostic: the sum of the env's rewards by default."""
        return float(sum(episode.rewards))

    def _exploration_action(self, episode: Episode, goal: np.ndarray) -> np.ndarray:
        """The learner's exploration action on what the policy sees and ``goal``; optionally repeated or
        random actions (``repeat_action_probability``, ``random_action_probability``; no draws when they are 0)."""
        config = self.config
        repeat = config.repeat_action_probability
        if episode.actions and repeat and self.rng.random() < repeat:
            return episode.actions[-1]
        if config.random_action_probability and self.rng.random() < config.random_action_probability:
            return self.env.action_space.sample()
        observation = episode.perceived[-1]["observation"]
        action = self.learner.act(observation[None], goal[None], explore=True, generator=self.generator)
        return action[0].cpu().numpy()

    def _learn(self) -> None:
        if self.env_steps < self.config.warmup_steps or len(self.buffer) < self.batch_size:
            return
        self.update_credit += self.config.updates_per_step
        while self.update_credit >= 1.0:
            batch = self.training_batch().to_torch(self.device)
            try:
                self.last_diagnostics = self.learner.update(batch)
            except FloatingPointError as error:
                raise FloatingPointError(f"at env step {self.env_steps}: {error}") from error
            self.update_credit -= 1.0

    def training_batch(self) -> Batch:
        """The batch of one learner update: a relabelled sample of the buffer by default; DisCo relabels its goal
        distributions and recomputes the rewards here."""
        return self.buffer.sample(self.batch_size, self.rng)

    # --- evaluation and checkpoints -----------------------------------------------------------------------------

    def agent(self) -> PolicyAgent:
        return PolicyAgent(self.learner)

    def close(self) -> None:
        self.env.close()

    def state_dict(self) -> dict[str, Any]:
        return declared_state(self)

    def load_state_dict(self, state: dict[str, Any]) -> None:
        load_declared_state(self, state)
        self.after_load()

    def after_load(self) -> None:
        """Recompute what derives from the loaded state (nothing by default)."""
