"""Fig 4.2's model-based baseline: the model-based component of Nagabandi et al. (2018), thesis App. D.1.1.3.

    data     the first N = 20 episodes act uniformly at random; their (s, a, Δs = s′ − s) give per-dimension
             means μ and standard deviations σ of states, actions and state changes, fixed from then on
    model    f_θ(ŝ, â) ≈ (Δs − μ_Δ) / σ_Δ,  ŝ = (s − μ_s) / σ_s,  â = (a − μ_a) / σ_a;  an MLP [300, 300], ReLU
    loss     mean (f_θ(ŝ, â) − (Δs − μ_Δ) / σ_Δ)² over 128 replay transitions, one Adam step per env step after N
    predict  s_{t+1} = s_t + μ_Δ + σ_Δ · f_θ(ŝ_t, â_t)
    plan     K = 512 action sequences (a_0^k … a_{H−1}^k), H = 15, every a_t^k ~ U(action box);
             s_0^k = s,  s_{t+1}^k = predict(s_t^k, a_t^k): one batched model call on all K sequences per t
             R^k = Σ_{t=1..H} r(s_t^k, g),  r = the task's compute_reward on the goal's dimensions of s_t^k
    act      a = a_0^{k*},  k* = argmax_k R^k;  replanned from the observed state at every step (MPC)

r is the task's public reward (``GoalTask.compute_reward``, batched) on the achieved goal read out of each predicted
state by name (``observation_indices(goal_names)``): the thesis's task reward "for MPC and the model-free
baselines" (§4.1.4), never re-implemented per task. Training acts with the planner after the N episodes
(Nagabandi et al.'s on-policy aggregation), evaluation with it on a frozen copy of the model, at ``Agent.act`` time.
One action costs H model passes of K rows: about 1.6 GFLOP at the defaults on the Reacher and the Ant.

[NS] choices are marked at ``ModelBasedConfig`` and ``MIN_STD``; R^k sums the H rewards (Nagabandi et al.'s sum;
the thesis: "the highest reward") and ignores the tasks' termination at the goal. Nagabandi et al.'s networks were
wider (2 × 500); App. D.1.1.3's sizes are used. Budget: env steps; ``train(units)`` takes exactly ``units`` steps
in whole episodes (TDM's tasks end episodes at the goal, so the chunk's last episode is truncated at its end).
"""

from __future__ import annotations

import copy
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, ClassVar, Protocol, TypeVar

import gymnasium as gym
import numpy as np
import torch
from torch import nn

from ..benchmark.interfaces import Method
from ..envs.core import OBSERVATION_KEYS, GoalTask, reset_for_next_episode
from .core.networks import adam, materialise, mlp
from .core.offpolicy import make_goal_task
from .core.replay import EpisodeReplayBuffer, RelabelConfig
from .core.state import declared_state, load_declared_state

MIN_STD = 1e-3  # [NS] floor of the normalisation's σ: a dimension constant in the random data divides by it

# (states (..., obs_dim), goal (goal_dim,)) -> rewards (...): the task's reward of predicted states.
StateReward = Callable[[np.ndarray, np.ndarray], np.ndarray]
# (states (K, obs_dim), actions (K, action_dim)) -> next states (K, obs_dim), one batched call.
Dynamics = Callable[[torch.Tensor, torch.Tensor], torch.Tensor]


def positive_int(name: str, value: Any) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
        raise ValueError(f"{name} must be a positive integer (at least 1), got {value!r}")


@dataclass
class ModelBasedConfig:
    hidden_sizes: tuple[int, ...] = (300, 300)  # App. D.1.1.3: two hidden layers of 300, ReLU
    learning_rate: float = 1e-3  # [NS]; Adam (Nagabandi et al.'s rate)
    batch_size: int = 128  # App. D.1.1.3
    buffer_capacity: int = 1_000_000  # App. D.1.1.3
    updates_per_step: int = 1  # App. D.1.1.3: one gradient step after each observed state
    # App. D.1.1.3: "twenty rollouts" give the normalisation; that they act at random is [NS] (Nagabandi's D_rand).
    statistics_episodes: int = 20
    num_sequences: int = 512  # App. D.1.1.3: K random action sequences
    planning_horizon: int = 15  # App. D.1.1.3: of length H

    def __post_init__(self) -> None:
        self.hidden_sizes = tuple(int(size) for size in self.hidden_sizes)
        for name in ("batch_size", "buffer_capacity", "statistics_episodes", "num_sequences", "planning_horizon"):
            positive_int(name, getattr(self, name))
        if isinstance(self.updates_per_step, bool) or not isinstance(self.updates_per_step, int):
            raise ValueError(f"updates_per_step must be a non-negative integer, got {self.updates_per_step!r}")
        if self.updates_per_step < 0:
            raise ValueError(f"updates_per_step must be a non-negative integer, got {self.updates_per_step!r}")
        if not self.learning_rate > 0:
            raise ValueError(f"learning_rate must be positive, got {self.learning_rate!r}")
        if not self.hidden_sizes or min(self.hidden_sizes) < 1:
            raise ValueError(f"hidden_sizes must be positive layer widths, got {list(self.hidden_sizes)}")


class NormalisedTransitions(nn.Module):
    """The normalisation of a dynamics model's inputs and targets (module docstring's ŝ, â and normalised Δs): per-
    dimension statistics held as buffers of the module, so a copy of a model (and its checkpoint) carries them. The
    models of this baseline and of PETS (``pets.py``) extend it."""

    def __init__(self, observation_dim: int, action_dim: int, *, device: torch.device) -> None:
        super().__init__()
        for name, size in (("state", observation_dim), ("action", action_dim), ("delta", observation_dim)):
            self.register_buffer(f"{name}_mean", torch.zeros(size, device=device))
            self.register_buffer(f"{name}_std", torch.ones(size, device=device))

    def statistic(self, name: str) -> torch.Tensor:
        value = self.get_buffer(name)
        assert isinstance(value, torch.Tensor)
        return value

    def set_statistics(self, states: np.ndarray, actions: np.ndarray, deltas: np.ndarray) -> None:
        """Per-dimension means and (floored) standard deviations of the rows of each array."""
        with torch.no_grad():
            for name, rows in (("state", states), ("action", actions), ("delta", deltas)):
                self.statistic(f"{name}_mean").copy_(torch.as_tensor(rows.mean(axis=0)))
                self.statistic(f"{name}_std").copy_(torch.as_tensor(np.maximum(rows.std(axis=0), MIN_STD)))

    def normalised_inputs(self, states: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        """concat(ŝ, â) over the last axis."""
        return torch.cat(
            [
                (states - self.statistic("state_mean")) / self.statistic("state_std"),
                (actions - self.statistic("action_mean")) / self.statistic("action_std"),
            ],
            dim=-1,
        )

    def normalised_target(self, states: torch.Tensor, next_states: torch.Tensor) -> torch.Tensor:
        """(s′ − s − μ_Δ) / σ_Δ: what the model predicts."""
        return (next_states - states - self.statistic("delta_mean")) / self.statistic("delta_std")

    def next_states(self, states: torch.Tensor, normalised_delta: torch.Tensor) -> torch.Tensor:
        """s + μ_Δ + σ_Δ · (a normalised state change)."""
        return states + self.statistic("delta_mean") + self.statistic("delta_std") * normalised_delta


class DynamicsModel(NormalisedTransitions):
    """f_θ on normalised (s, a), predicting the normalised state change."""

    def __init__(
        self,
        observation_dim: int,
        action_dim: int,
        hidden_sizes: tuple[int, ...],
        *,
        generator: torch.Generator,
        device: torch.device,
    ) -> None:
        super().__init__(observation_dim, action_dim, device=device)
        self.network = mlp([observation_dim + action_dim, *hidden_sizes, observation_dim])
        materialise(self.network, generator, device)

    def normalised_delta(self, states: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        """f_θ(ŝ, â): the predicted normalised state change, (B, obs_dim)."""
        return self.network(self.normalised_inputs(states, actions))

    def loss(self, states: torch.Tensor, actions: torch.Tensor, next_states: torch.Tensor) -> torch.Tensor:
        target = self.normalised_target(states, next_states)
        return (self.normalised_delta(states, actions) - target).square().mean()

    def forward(self, states: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        """The predicted next states s + μ_Δ + σ_Δ · f_θ(ŝ, â), (B, obs_dim)."""
        return self.next_states(states, self.normalised_delta(states, actions))


def goal_indices(task: GoalTask) -> np.ndarray:
    """Where a task's achieved goal lies in its state: the dimensions it names (``goal_names``), or the whole state
    where its achieved goal is its observation (the same space: the point-mass and pusher tasks)."""
    if task.goal_names:
        return task.observation_indices(task.goal_names)
    spaces = task.observation_space
    assert isinstance(spaces, gym.spaces.Dict)
    if spaces["observation"] == spaces["achieved_goal"]:
        shape = spaces["observation"].shape
        assert shape is not None  # a Box's
        return np.arange(int(np.prod(shape)))
    raise ValueError(
        f"a model-based planner needs a task whose goal dimensions are named state dimensions (goal_names) or whose "
        f"achieved goal is its observation; {type(task).__name__} names none and its achieved goal "
        f"{spaces['achieved_goal']} is not its observation {spaces['observation']}"
    )


def task_state_reward(task: GoalTask) -> StateReward:
    """The task's own reward of (predicted) states: its ``compute_reward`` on the goal's dimensions of each state."""
    indices = goal_indices(task)

    def reward(states: np.ndarray, goal: np.ndarray) -> np.ndarray:
        achieved = np.asarray(states, dtype=np.float64)[..., indices]
        return task.compute_reward(achieved, np.broadcast_to(goal, achieved.shape), None)

    return reward


class Planner(Protocol):
    """MPC through a learned model: the action to take in ``state`` for ``goal``, planned afresh at every step."""

    def reset(self) -> None:
        """Start an episode (forget what the last episode's plans carry over)."""
        ...

    def plan(self, state: np.ndarray, goal: np.ndarray, generator: torch.Generator) -> np.ndarray: ...


class RandomShootingPlanner:
    """Random-shooting MPC (module docstring's ``plan`` and ``act``) through any batched ``dynamics``."""

    def __init__(
        self,
        dynamics: Dynamics,
        reward: StateReward,
        action_low: np.ndarray,
        action_high: np.ndarray,
        *,
        num_sequences: int,
        horizon: int,
        device: torch.device,
    ) -> None:
        positive_int("num_sequences", num_sequences)
        positive_int("planning horizon", horizon)
        self.dynamics, self.reward = dynamics, reward
        self.low = torch.as_tensor(action_low, dtype=torch.float32, device=device)
        self.high = torch.as_tensor(action_high, dtype=torch.float32, device=device)
        self.num_sequences, self.horizon, self.device = int(num_sequences), int(horizon), device

    def reset(self) -> None:
        pass  # every plan starts from fresh random sequences

    @torch.no_grad()
    def plan(self, state: np.ndarray, goal: np.ndarray, generator: torch.Generator) -> np.ndarray:
        """The first action of the sequence whose predicted states earn the most reward, float64."""
        shape = (self.horizon, self.num_sequences, len(self.low))
        uniform = torch.rand(shape, generator=generator, device=generator.device).to(self.device)
        actions = self.low + (self.high - self.low) * uniform
        states = torch.as_tensor(state, dtype=torch.float32, device=self.device).expand(self.num_sequences, -1)
        predicted = []
        for step in range(self.horizon):  # over time only: each call predicts all K sequences at once
            states = self.dynamics(states, actions[step])
            predicted.append(states)
        rewards = self.reward(torch.stack(predicted).cpu().numpy(), np.asarray(goal, dtype=np.float64))
        returns = np.nan_to_num(np.asarray(rewards, dtype=np.float64).sum(axis=0), nan=-np.inf)
        return actions[0, int(np.argmax(returns))].cpu().numpy().astype(np.float64)


class ModelBasedAgent:
    """The evaluation agent: the planner on a frozen copy of the model, with its own copy of the planning noise."""

    def __init__(self, planner: Planner, generator: torch.Generator) -> None:
        self._planner, self._generator = planner, generator

    def reset(self, observation: dict[str, np.ndarray], horizon: int) -> None:
        self._planner.reset()

    def act(self, observation: dict[str, np.ndarray]) -> np.ndarray:
        return self._planner.plan(observation["observation"], observation["desired_goal"], self._generator)


Model = TypeVar("Model", bound=nn.Module)
EpisodeResult = TypeVar("EpisodeResult")


def box_goal_task(method: str, task_id: str) -> tuple[gym.Env, GoalTask, int, np.ndarray, np.ndarray]:
    """:func:`make_goal_task`'s env, task and horizon, and the action box's bounds (float64): a planner's search space."""
    env, task, horizon = make_goal_task(method, task_id)
    action_space = env.action_space
    if not isinstance(action_space, gym.spaces.Box):
        raise TypeError(f"{method} needs a Box action space, got {action_space} for {task_id!r}")
    return env, task, horizon, action_space.low.astype(np.float64), action_space.high.astype(np.float64)


def train_in_episodes(
    units: int, horizon: int, env_steps: Callable[[], int], run_episode: Callable[[int], EpisodeResult]
) -> list[EpisodeResult]:
    """Whole episodes (``run_episode(steps)``) until ``units`` env steps are taken: exactly ``units``, the last
    episode truncated at the chunk's end where the task has not ended it before."""
    positive_int("units", units)
    start, results = env_steps(), []
    while env_steps() - start < units:
        results.append(run_episode(min(horizon, start + units - env_steps())))
    return results


def planning_agent(
    model: Model, make_planner: Callable[[Model], Planner], generator: torch.Generator
) -> ModelBasedAgent:
    """The evaluation agent of a model-based method: its planner on a frozen copy of ``model``, with a copy of the
    planning noise, so that evaluating leaves training exactly as it was."""
    frozen = copy.deepcopy(model).requires_grad_(False)
    noise = torch.Generator().manual_seed(0)
    noise.set_state(generator.get_state())
    return ModelBasedAgent(make_planner(frozen), noise)


@dataclass
class CollectedEpisode:
    """One episode as :func:`collect_episode` saw it."""

    rows: dict[str, np.ndarray]  # the GoalTask keys, (T + 1, dim) each: s_0 .. s_T
    actions: np.ndarray  # (T, action_dim)
    episode_return: float


def collect_episode(
    env: gym.Env,
    seed: int,
    steps: int,
    act: Callable[[dict[str, np.ndarray]], np.ndarray],
    after_step: Callable[[], None],
) -> CollectedEpisode:
    """An episode of at most ``steps`` steps from a reset seeded by ``seed``: ``act`` picks each action, ``after_step``
    runs after each transition (a model update, a count), and the episode ends early where the task ends it."""
    observation, _ = reset_for_next_episode(env, seed)
    rows = {key: [observation[key]] for key in OBSERVATION_KEYS}
    actions, rewards = [], []
    for _ in range(steps):
        action = act(observation)
        observation, reward, terminated, truncated, _ = env.step(action)
        for key, values in rows.items():
            values.append(observation[key])
        actions.append(action)
        rewards.append(float(reward))
        after_step()
        if terminated or truncated:
            break
    return CollectedEpisode(
        {key: np.asarray(values) for key, values in rows.items()}, np.asarray(actions), sum(rewards)
    )


class ModelBased(Method):
    """Nagabandi et al.'s model-based RL: a learned dynamics model and random-shooting MPC (module docstring)."""

    name = "model-based"
    config_class = ModelBasedConfig
    budget_unit = "env_steps"
    task_kinds = frozenset({"state"})
    config: ModelBasedConfig
    checkpoint_attributes: ClassVar[tuple[str, ...]] = (
        "env_steps",
        "episodes",
        "statistics_rows",
        "model",
        "optimizer",
        "buffer",
        "rng",
        "generator",
        "last_loss",
    )

    def __init__(self, task_id: str, config: ModelBasedConfig, *, seed: int, device: str = "cpu") -> None:
        super().__init__(task_id, config, seed=seed, device=device)
        self.env, self.task, self.horizon, self.action_low, self.action_high = box_goal_task(self.name, task_id)
        reward = task_state_reward(self.task)
        self.buffer = EpisodeReplayBuffer.for_task(self.task, capacity=config.buffer_capacity, relabel=RelabelConfig())
        self.rng = np.random.default_rng(seed)
        self.generator = torch.Generator().manual_seed(seed)  # the model's initialisation, then the planning noise
        self.torch_device = torch.device(device)
        observation_dim = self.buffer.observation_dim
        self.model = DynamicsModel(
            observation_dim,
            len(self.action_low),
            config.hidden_sizes,
            generator=self.generator,
            device=self.torch_device,
        )
        self.optimizer = adam(self.model.parameters(), config.learning_rate)
        self.planner = self._planner(self.model, reward)
        self.env_steps = 0
        self.episodes = 0
        self.statistics_rows: list[np.ndarray] = []  # [s, a, Δs] rows of the normalisation episodes, until N
        self.last_loss = float("nan")

    def _planner(self, dynamics: Dynamics, reward: StateReward) -> RandomShootingPlanner:
        return RandomShootingPlanner(
            dynamics,
            reward,
            self.action_low,
            self.action_high,
            num_sequences=self.config.num_sequences,
            horizon=self.config.planning_horizon,
            device=self.torch_device,
        )

    @property
    def progress(self) -> int:
        return self.env_steps

    @property
    def planning(self) -> bool:
        """Whether the normalisation episodes are over: from then on the model learns and the planner acts."""
        return self.episodes >= self.config.statistics_episodes

    def train(self, units: int) -> dict[str, float]:
        episodes = train_in_episodes(units, self.horizon, lambda: self.env_steps, self._run_episode)
        returns = [episode_return for episode_return, _ in episodes]
        losses = [loss for _, episode_losses in episodes for loss in episode_losses]
        if losses:
            self.last_loss = float(np.mean(losses))
        diagnostics = {"episode_return": float(np.mean(returns)), "buffer_transitions": float(len(self.buffer))}
        # No model loss before the model's first update (the random normalisation episodes): absent, not NaN, which
        # the harness would take for a diverged run.
        return diagnostics | ({} if np.isnan(self.last_loss) else {"model_loss": self.last_loss})

    def _run_episode(self, steps: int) -> tuple[float, list[float]]:
        planning, losses = self.planning, []

        def act(observation: dict[str, np.ndarray]) -> np.ndarray:
            if planning:  # no exploration noise beyond the random sequences ([NS])
                return self.planner.plan(observation["observation"], observation["desired_goal"], self.generator)
            return self.rng.uniform(self.action_low, self.action_high)

        def after_step() -> None:
            self.env_steps += 1
            if planning:
                losses.extend(self._update() for _ in range(self.config.updates_per_step))

        episode = collect_episode(self.env, int(self.rng.integers(2**31)), steps, act, after_step)
        self.buffer.add_episode(episode.rows, episode.actions)
        self.episodes += 1
        if not planning:
            self._collect_statistics(episode.rows["observation"], episode.actions)
        return episode.episode_return, [loss for loss in losses if loss is not None]

    def _collect_statistics(self, states: np.ndarray, actions: np.ndarray) -> None:
        """Keep a normalisation episode's rows; after the N-th, set the model's statistics from all of them."""
        self.statistics_rows.append(np.concatenate([states[:-1], actions, states[1:] - states[:-1]], axis=1))
        if self.planning:
            rows = np.concatenate(self.statistics_rows)
            observation_dim = states.shape[1]
            split = [observation_dim, observation_dim + actions.shape[1]]
            self.model.set_statistics(*np.split(rows, split, axis=1))
            self.statistics_rows = []

    def _update(self) -> float | None:
        if len(self.buffer) < self.config.batch_size:
            return None
        batch = self.buffer.sample(self.config.batch_size, self.rng).to_torch(self.torch_device)
        loss = self.model.loss(batch.observation, batch.action, batch.next_observation)
        if not torch.isfinite(loss):
            raise FloatingPointError(f"at env step {self.env_steps}: the dynamics model's loss is {loss.item()}")
        self.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        self.optimizer.step()
        return float(loss.item())

    def agent(self) -> ModelBasedAgent:
        return planning_agent(self.model, lambda model: self._planner(model, self.planner.reward), self.generator)

    def close(self) -> None:
        self.env.close()

    def state_dict(self) -> dict[str, Any]:
        return declared_state(self)

    def load_state_dict(self, state: dict[str, Any]) -> None:
        load_declared_state(self, state)
