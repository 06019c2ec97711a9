"""TDM, temporal difference models (Pong, Gu et al. 2018; thesis §4.1, Alg. 4, App. D.1), learned with DDPG.

Q(s, a, g, τ), τ the steps left, has App. D.1.1.5's structure: Q_j = −|f_j(s, a, g, τ) − g_j| per goal dimension j,
f an MLP on concat(s, τ, g, a) with one output per goal dimension, τ fed as one plain integer. One update on a
replay batch (s, a, s′, g), goals relabelled there (App. D.1.1.1: future states), each row with its own
τ ~ Uniform{0, .., tmax} (Alg. 4 line 9), with no discount (Eq. 4.4):

    y_j = −c·|s′_j − g_j|                            if τ = 0 or s′ ends the episode (s′_j of its achieved goal)
    y_j = −|f̄_j(s′, μ̄(s′, g, τ−1), g, τ−1) − g_j|     otherwise  (f̄, μ̄ the targets; c = ddpg.reward_scale)
    critic loss  mean Σ_j (Q_j − y_j)²  (vectorised)    or    mean (Σ_j Q_j − Σ_j y_j)²  (scalar, App. D.1.1.5)
    actor loss   −mean Σ_j Q_j(s, μ(s, g, τ), g, τ); then DDPG's Adam steps and Polyak averaging (0.999).
``learner = "td3"`` is LEAP's TDM (Table D.1, ``TDMTD3Learner``): two goal models, y_j from the smaller per dimension.

Policy (Eq. 4.8): a = μ(s, g, τ), the actor given the steps left. An episode of H steps feeds
τ_t = (H − 1 − t) mod (tmax + 1): the count reaches 0 at the last step, and when H > tmax + 1 it restarts every
tmax + 1 steps (the authors' rollouts cycle τ; here the cycles are aligned so that the last ends with the episode).
Training explores with that count and DDPG's noise; the evaluation agent takes H from ``Agent.reset``.

The goal space is the task's ``desired_goal``, the task-relevant dimensions of §4.1.4 (end-effector XYZ, hand and
puck XY, velocity, ant XY and velocity). Not here: Eq. 4.7's MPC extraction, which searches the free part of
s_{t+T} with its task-relevant part fixed to the goal; with a goal of the task-relevant dimensions only, nothing is
left to search and it is Eq. 4.8 (the thesis's reacher TDM predicts all 17 state dimensions for it).
"""

from __future__ import annotations

import numbers
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np
import torch
from torch import nn

from .core.ddpg import DDPG, DDPGConfig
from .core.exploration import ActionNoise
from .core.networks import (
    DeterministicActor,
    Inputs,
    Transitions,
    check_batch,
    materialise,
    mlp,
    raise_if_not_finite,
    standard_normal,
    update_generator,
)
from .core.offpolicy import Learner, OffPolicyConfig, OffPolicyGoalMethod, PolicyAgent
from .core.replay import RelabelConfig
from .core.td3 import TD3

TDM_LEARNERS = ("ddpg", "td3")


@dataclass
class TDMConfig(OffPolicyConfig):
    # App. D.1.1.2: TDM is learned with DDPG; "td3" is LEAP's TDM (its TD3 settings are LEAPConfig's, Table D.1).
    learner: str = "ddpg"
    # TDM does not discount (Eq. 4.4); the rest are App. D.1.1.2's DDPG settings (ddpg.py). reward_scale is [NS]:
    # App. D.1.1.4 tunes it per task over {0.01, 1, 100, 10000}.
    ddpg: DDPGConfig = field(default_factory=lambda: DDPGConfig(gamma=1.0))
    # App. D.1.1.1: goals are future states g = s_{t+k}, k > 0. The share that keeps the episode's own goal is [NS]; a
    # quarter, as the authors' TDM replay buffer keeps (measured on the SawyerReachXY smoke task, tests/test_tdm.py:
    # with no original goals the hand ends 0.09-0.23 m from the test goals, with a quarter 0.05-0.09 m).
    relabel: RelabelConfig = field(default_factory=lambda: RelabelConfig(future=0.75))
    # [NS] per task: App. D.1.1.4 tunes it over {15, 25, horizon − 1} (the half-cheetah's extra search found 9).
    tmax: int = 25
    vectorised: bool = True  # App. D.1.1.5's per-dimension supervision; False: the scalar variant (Fig 4.3a)

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.learner not in TDM_LEARNERS:
            raise ValueError(
                f"TDM is learned with DDPG (App. D.1.1.2) or, as LEAP's, with TD3 (Table D.1): learner must be one "
                f"of {list(TDM_LEARNERS)}, got {self.learner!r}"
            )
        if isinstance(self.tmax, bool) or not isinstance(self.tmax, numbers.Integral) or self.tmax < 0:
            raise ValueError(f"tmax must be an integer >= 0 (the largest horizon τ TDM learns), got {self.tmax!r}")
        if not isinstance(self.vectorised, bool):
            raise ValueError(f"vectorised must be true or false, got {self.vectorised!r}")
        if self.learner_config.gamma != 1.0:
            raise ValueError(
                f"TDM does not discount (Eq. 4.4): {self.learner}.gamma must be 1.0, got {self.learner_config.gamma}"
            )
        if self.ddpg.normalise_inputs:
            raise ValueError("TDM learns on raw inputs (App. D.1.1.2): ddpg.normalise_inputs must be false")


class GoalTransitions(Transitions, Protocol):
    """A replay batch with the achieved goal of each next state (the replay buffer's ``TensorBatch`` has it)."""

    @property
    def next_achieved_goal(self) -> torch.Tensor: ...


def with_horizon(observation: torch.Tensor, horizon: torch.Tensor) -> torch.Tensor:
    """concat(s, τ): what TDM's networks see of a state (App. D.1.1.5: τ concatenated as one integer)."""
    return torch.cat([observation, horizon.to(observation.dtype).unsqueeze(-1)], dim=-1)


class GoalModel(nn.Module):
    """f(s, a, g, τ): an MLP on concat(s‖τ, g, a) with one output per goal dimension, no output activation (App.
    D.1.1.5); Q_j = −|f_j − g_j|."""

    def __init__(
        self, sizes: tuple[int, int, int], hidden_sizes: Sequence[int], *, generator: torch.Generator, device: str
    ) -> None:
        """``sizes``: the widths of concat(s, τ), of the goal and of the action."""
        super().__init__()
        observation_dim, goal_dim, action_dim = sizes
        self.net = mlp([observation_dim + goal_dim + action_dim, *hidden_sizes, goal_dim])
        materialise(self.net, generator, torch.device(device))

    def forward(self, observation: torch.Tensor, goal: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        """The predicted goal-space state f, (B, goal_dim); ``observation`` is concat(s, τ)."""
        return self.net(torch.cat([observation, goal, action], dim=-1))

    def q(self, observation: torch.Tensor, goal: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        """The vector of Q_j = −|f_j − g_j|, (B, goal_dim)."""
        return -(self(observation, goal, action) - goal).abs()


class TwinGoalModels(nn.Module):
    """TD3's two critics as goal models: Q_ij = −|f_ij(s, a, g, τ) − g_j|, i = 1, 2 (LEAP's TDM, Table D.1)."""

    goal_model: type[GoalModel] = GoalModel

    def __init__(
        self, sizes: tuple[int, int, int], hidden_sizes: Sequence[int], *, generator: torch.Generator, device: str
    ) -> None:
        super().__init__()
        self.first = self.goal_model(sizes, hidden_sizes, generator=generator, device=device)
        self.second = self.goal_model(sizes, hidden_sizes, generator=generator, device=device)

    def q(self, observation: torch.Tensor, goal: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        """Both critics' vectors of Q_j, (2, B, goal_dim)."""
        return torch.stack([self.first.q(observation, goal, action), self.second.q(observation, goal, action)])

    def q1(self, observation: torch.Tensor, goal: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        """The first critic's Q_j, (B, goal_dim): the actor's objective and LEAP's V."""
        return self.first.q(observation, goal, action)


class HorizonConditioned:
    """What TDM's two learners (DDPG's and TD3's) share: τ's stream and checks, the inputs ``act`` takes, the
    target's end of recursion and the critic loss. Mixed in before the base learner."""

    tmax: int
    vectorised: bool
    device: torch.device
    observation_dim: int  # the state's dimension plus τ's column
    goal_dim: int
    action_dim: int
    config: Any
    goal_models: type[GoalModel] | type[TwinGoalModels]  # the critic: DDPG's one goal model, TD3's two
    actor_class: type[DeterministicActor] = DeterministicActor  # on concat(s, τ) and g (LEAP's −shared: on pixels)

    def __init__(
        self,
        observation_dim: int,
        goal_dim: int,
        action_low: Sequence[float] | np.ndarray,
        action_high: Sequence[float] | np.ndarray,
        config: Any,
        *,
        tmax: int,
        vectorised: bool,
        generator: torch.Generator,
        device: torch.device | str = "cpu",
        exploration: ActionNoise | None = None,
    ) -> None:
        """``observation_dim`` is the state's; ``config`` the base learner's."""
        self.tmax = tmax
        self.vectorised = vectorised
        # The actor on concat(s, τ) and g, then the goal model(s), drawn from ``generator`` in that order.
        actor = self.actor_class(
            observation_dim + 1, goal_dim, action_low, action_high, config.hidden_sizes, generator=generator,
            device=device,
        )  # fmt: skip
        sizes = (observation_dim + 1, goal_dim, actor.action_dim)
        critic = self.goal_models(sizes, config.hidden_sizes, generator=generator, device=str(device))
        # The base learner's (DDPG's or TD3's) constructor, with a vector critic instead of its TwinQ.
        base = super().__init__
        base(observation_dim + 1, goal_dim, action_low, action_high, config, generator=generator, device=device,  # pyright: ignore[reportCallIssue]
             exploration=exploration, networks=(actor, critic))  # fmt: skip

    def set_up(self, generator: torch.Generator) -> None:
        super().set_up(generator)  # pyright: ignore[reportAttributeAccessIssue]  (the base learner's)
        self.horizon_stream = update_generator(generator, self.device)

    def sample_horizons(self, n: int) -> torch.Tensor:
        """``n`` horizons uniform in {0, .., tmax} (Alg. 4 line 9), int64 on the learner's device."""
        return torch.randint(0, self.tmax + 1, (n,), generator=self.horizon_stream, device=self.device)

    def final_or(self, batch: GoalTransitions, horizon: torch.Tensor, bootstrapped: torch.Tensor) -> torch.Tensor:
        """−c·|s′_j − g_j| where τ = 0 or s′ is terminal, else ``bootstrapped`` (B, goal_dim)."""
        reached = -self.config.reward_scale * (batch.next_achieved_goal - batch.desired_goal).abs()
        final = (horizon == 0) | (batch.terminal > 0)
        return torch.where(final.unsqueeze(-1), reached, bootstrapped)

    def critic_terms(
        self, batch: GoalTransitions, horizon: torch.Tensor | None
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
        """An update's horizons (``horizon`` checked, or drawn), concat(s, τ), the goals, the critic's Q_j of the
        batch's actions and the targets y_j (``targets``)."""
        horizon = self.checked_batch_horizons(batch, horizon)
        goal = batch.desired_goal
        target = self.targets(batch, horizon)  # pyright: ignore[reportAttributeAccessIssue]  (each learner's own)
        observation = with_horizon(batch.observation, horizon)
        q = self.critic.q(observation, goal, batch.action)  # pyright: ignore[reportAttributeAccessIssue]
        return horizon, observation, goal, q, target

    def critic_error(self, q: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
        """Per row (over q's leading axes): Σ_j (Q_j − y_j)² (vectorised) or (Σ_j Q_j − Σ_j y_j)² (scalar)."""
        if self.vectorised:
            return (q - target).square().sum(dim=-1)
        return (q.sum(dim=-1) - target.sum(dim=-1)).square()

    def checked_batch_horizons(self, batch: GoalTransitions, horizon: torch.Tensor | None) -> torch.Tensor:
        """The batch checked, and its horizons: ``horizon`` checked, or drawn by :meth:`sample_horizons`."""
        check_batch(batch, self.observation_dim - 1, self.goal_dim, self.action_dim)
        size = batch.observation.shape[0]
        if tuple(batch.next_achieved_goal.shape) != (size, self.goal_dim):
            raise ValueError(
                f"batch.next_achieved_goal has shape {tuple(batch.next_achieved_goal.shape)}, expected "
                f"{(size, self.goal_dim)}"
            )
        return self.sample_horizons(size) if horizon is None else self._checked_horizons(horizon, size)

    def checked_inputs(self, observation: Inputs, goal: Inputs) -> tuple[torch.Tensor, torch.Tensor]:
        """``act``'s observations concat(s, τ) (B, state dim + 1) and goals (B, goal_dim) as checked tensors."""
        observation = torch.as_tensor(observation, dtype=torch.float32, device=self.device)
        goal = torch.as_tensor(goal, dtype=torch.float32, device=self.device)
        if goal.ndim != 2 or goal.shape[1] != self.goal_dim:
            raise ValueError(
                f"TDM's goals are the task's desired_goal, {self.goal_dim} dimensions: expected shape "
                f"(B, {self.goal_dim}), got {tuple(goal.shape)}"
            )
        if observation.ndim != 2 or observation.shape[1] != self.observation_dim:
            raise ValueError(
                f"TDM acts on states with the horizon τ appended: expected shape (B, {self.observation_dim}), got "
                f"{tuple(observation.shape)}"
            )
        self._checked_horizons(observation[:, -1], observation.shape[0])
        return observation, goal

    def _checked_horizons(self, horizon: torch.Tensor, size: int) -> torch.Tensor:
        if tuple(horizon.shape) != (size,):
            raise ValueError(f"horizons must have shape ({size},), one per row, got {tuple(horizon.shape)}")
        bad = horizon[(horizon < 0) | (horizon > self.tmax) | (horizon != horizon.round())]
        if len(bad):
            raise ValueError(
                f"horizon τ must be an integer in [0, tmax] = [0, {self.tmax}], got {bad[0].item()} "
                f"({len(bad)} of {size} rows outside)"
            )
        return horizon

    def _parts(self) -> dict[str, Any]:
        return {**super()._parts(), "horizon_stream": self.horizon_stream}  # pyright: ignore[reportAttributeAccessIssue]


class TDMLearner(HorizonConditioned, DDPG):
    """DDPG whose networks see concat(s, τ) and g, with the goal model as critic and TDM's target.

    ``observation_dim`` is the state's; ``act`` takes observations with τ appended as their last column. Each
    :meth:`update` draws the batch's horizons from its own stream (part of the state).
    """

    goal_models = GoalModel
    # TDM's critic outputs a vector (one Q_j per goal dimension), not DDPG's scalar.
    critic: GoalModel  # pyright: ignore[reportIncompatibleVariableOverride]
    critic_target: GoalModel  # pyright: ignore[reportIncompatibleVariableOverride]

    def targets(self, batch: GoalTransitions, horizon: torch.Tensor) -> torch.Tensor:
        """y_j of every row, (B, goal_dim): −c·|s′_j − g_j| where τ = 0 or s′ is terminal, else the target networks'
        Q_j at (s′, μ̄(s′, g, τ − 1), g, τ − 1)."""
        goal = batch.desired_goal
        with torch.no_grad():
            next_input = with_horizon(batch.next_observation, (horizon - 1).clamp(min=0))
            bootstrapped = self.critic_target.q(next_input, goal, self.actor_target(next_input, goal))
            return self.final_or(batch, horizon, bootstrapped)

    def update(self, batch: GoalTransitions, horizon: torch.Tensor | None = None) -> dict[str, float]:  # pyright: ignore[reportIncompatibleMethodOverride]
        """One critic and one actor step on ``batch`` with ``horizon`` (None: drawn by :meth:`sample_horizons`)."""
        horizon, observation, goal, q, target = self.critic_terms(batch, horizon)
        critic_loss = self.critic_error(q, target).mean()
        action = self.actor(observation, goal)
        actor_loss = -self.critic.q(observation, goal, action).sum(dim=-1).mean()
        if self.config.action_l2:
            actor_loss = actor_loss + self.config.action_l2 * (action / self.actor.half_range).square().mean()

        values = torch.stack([critic_loss, actor_loss, q.sum(dim=-1).mean(), horizon.float().mean()]).tolist()
        raise_if_not_finite("TDM", {"critic_loss": values[0], "actor_loss": values[1]}, batch)
        self.apply_losses(critic_loss, actor_loss)
        return dict(zip(("critic_loss", "actor_loss", "q_mean", "horizon_mean"), values))

    @torch.no_grad()
    def act(
        self, observation: Inputs, goal: Inputs, *, explore: bool, generator: torch.Generator | None = None
    ) -> torch.Tensor:
        """μ(s, g, τ) for observations concat(s, τ) (B, state dim + 1) and goals (B, goal_dim), plus DDPG's
        exploration noise when ``explore``."""
        observation, goal = self.checked_inputs(observation, goal)
        return super().act(observation, goal, explore=explore, generator=generator)

    def value(self, observation: torch.Tensor, goal: torch.Tensor) -> torch.Tensor:
        """Q_j(s, μ(s, g, τ), g, τ) of observations concat(s, τ), (B, goal_dim): TDM's vector V (LEAP, Eq. 4.9)."""
        return self.critic.q(observation, goal, self.actor(observation, goal))


class TDMTD3Learner(HorizonConditioned, TD3):
    """TD3 whose networks see concat(s, τ) and g, two goal models as critics and TDM's target (LEAP's TDM, Table
    D.1). Per row, with a′ = clip(μ̄(s′, g, τ − 1) + ε) (TD3's target smoothing):

        y_j = −c·|s′_j − g_j| if τ = 0 or s′ is terminal, else min_i Q̄_ij(s′, a′, g, τ − 1)   ([NS]: per dimension)
        critic loss  Σ_i mean Σ_j (Q_ij − y_j)² (vectorised; scalar: on the sums), the actor every policy_delay
        updates on −mean Σ_j Q_1j(s, μ(s, g, τ), g, τ), then TD3's steps (``TD3.apply_losses``).
    """

    goal_models = TwinGoalModels
    critic: TwinGoalModels  # pyright: ignore[reportIncompatibleVariableOverride]
    critic_target: TwinGoalModels  # pyright: ignore[reportIncompatibleVariableOverride]

    def targets(self, batch: GoalTransitions, horizon: torch.Tensor) -> torch.Tensor:
        """y_j of every row, (B, goal_dim) (class docstring)."""
        config, goal = self.config, batch.desired_goal
        with torch.no_grad():
            next_input = with_horizon(batch.next_observation, (horizon - 1).clamp(min=0))
            noise = standard_normal((batch.action.shape[0], self.action_dim), self.generator, self.device)
            smoothing = (config.target_noise * noise).clamp(-config.target_noise_clip, config.target_noise_clip)
            next_action = self.actor.clamp(self.actor_target(next_input, goal) + smoothing * self.actor.half_range)
            bootstrapped = self.critic_target.q(next_input, goal, next_action).min(dim=0).values
            return self.final_or(batch, horizon, bootstrapped)

    def update(self, batch: GoalTransitions, horizon: torch.Tensor | None = None) -> dict[str, float]:  # pyright: ignore[reportIncompatibleMethodOverride]
        """One critic step (and every ``policy_delay`` updates an actor step and the target updates)."""
        horizon, observation, goal, q, target = self.critic_terms(batch, horizon)
        critic_loss = self.critic_error(q, target).mean(dim=1).sum()
        losses = [critic_loss, q[0].sum(dim=-1).mean(), horizon.float().mean()]
        actor_loss = None
        if self.num_updates % self.config.policy_delay == 0:
            actor_loss = -self.critic.q1(observation, goal, self.actor(observation, goal)).sum(dim=-1).mean()
            losses.append(actor_loss)
        names = ("critic_loss", "q_mean", "horizon_mean", "actor_loss")
        diagnostics: dict[str, float] = dict(zip(names, torch.stack(losses).tolist()))
        raise_if_not_finite("TDM", {name: diagnostics[name] for name in diagnostics if name.endswith("loss")}, batch)
        self.apply_losses(critic_loss, actor_loss)
        return diagnostics

    @torch.no_grad()
    def act(
        self, observation: Inputs, goal: Inputs, *, explore: bool, generator: torch.Generator | None = None
    ) -> torch.Tensor:
        """μ(s, g, τ) for observations concat(s, τ) and goals, plus the exploration noise when ``explore``."""
        observation, goal = self.checked_inputs(observation, goal)
        return super().act(observation, goal, explore=explore, generator=generator)

    def value(self, observation: torch.Tensor, goal: torch.Tensor) -> torch.Tensor:
        """Q_1j(s, μ(s, g, τ), g, τ) of observations concat(s, τ), (B, goal_dim): TDM's vector V (LEAP, Eq. 4.9;
        [NS] the first critic, the one the actor follows)."""
        return self.critic.q1(observation, goal, self.actor(observation, goal))


def build_tdm_learner(
    config: TDMConfig,
    sizes: tuple[int, int],
    action_space: Any,
    *,
    generator: torch.Generator,
    device: str,
    exploration: ActionNoise | None,
    td3_learner: type[TDMTD3Learner] | None = None,
) -> TDMLearner | TDMTD3Learner:
    """TDM's learner of ``config.learner`` for states and goals of ``sizes`` (state dim, goal dim); ``td3_learner``
    replaces TD3's (LEAP's −shared networks on pixels)."""
    learner = TDMLearner if config.learner == "ddpg" else td3_learner or TDMTD3Learner
    return learner(
        *sizes,
        action_space.low,
        action_space.high,
        config.learner_config,  # pyright: ignore[reportArgumentType]  (the chosen learner's config)
        tmax=config.tmax,
        vectorised=config.vectorised,
        generator=generator,
        device=device,
        exploration=exploration,
    )


class HorizonCountdown:
    """τ at each step of an episode of ``horizon`` steps: (horizon − 1 − t) mod (tmax + 1), so τ = 0 at the last
    step and the count restarts every tmax + 1 steps of a longer episode."""

    def __init__(self, horizon: int, tmax: int) -> None:
        if isinstance(horizon, bool) or not isinstance(horizon, numbers.Integral) or horizon < 1:
            raise ValueError(f"an episode's horizon must be an integer >= 1, got {horizon!r}")
        self.horizon, self.tmax, self.step = int(horizon), tmax, 0

    def perceive(self, observation: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        """The observation with this step's τ appended to its "observation" entry; advances the count."""
        horizon = (self.horizon - 1 - self.step) % (self.tmax + 1)
        self.step += 1
        return {**observation, "observation": np.append(observation["observation"], horizon)}


class TDMAgent(PolicyAgent):
    """Eq. 4.8's policy μ(s, g, τ), τ counted down from the evaluator's horizon (:class:`HorizonCountdown`)."""

    def __init__(self, learner: Learner, tmax: int) -> None:
        super().__init__(learner)
        self.tmax = tmax
        self.countdown: HorizonCountdown | None = None

    def reset(self, observation: dict[str, np.ndarray], horizon: int) -> None:
        self.countdown = HorizonCountdown(horizon, self.tmax)

    def act(self, observation: dict[str, np.ndarray]) -> np.ndarray:
        if self.countdown is None:
            raise RuntimeError("TDM's agent needs reset(observation, horizon) before each episode: τ comes from it")
        return super().act(self.countdown.perceive(observation))


class TDM(OffPolicyGoalMethod):
    name = "tdm"
    config_class = TDMConfig
    countdown: HorizonCountdown  # the current training episode's τ (restarted by each episode's goal)

    def build_learner(self, observation_dim: int, goal_dim: int) -> TDMLearner | TDMTD3Learner:
        sizes = (observation_dim, goal_dim)
        return build_tdm_learner(
            self.config, sizes, self.action_space, generator=self.generator, device=self.device,
            exploration=self.exploration,
        )  # fmt: skip

    def exploration_goal(self, observation: dict[str, np.ndarray]) -> np.ndarray:
        self.countdown = HorizonCountdown(self.horizon, self.config.tmax)
        return observation["desired_goal"]

    def perceive(self, observation: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        """The policy's input at the episode's next step: the state with its τ (the loop calls this once per state)."""
        return self.countdown.perceive(observation)

    def agent(self) -> TDMAgent:
        return TDMAgent(self.learner, self.config.tmax)
