"""Networks and helpers shared by the goal-conditioned off-policy learners (``sac.py``, ``td3.py``, ``ddpg.py``).

* :class:`TransitionBatch`: the six tensors an update reads. The replay buffer's ``TensorBatch`` has the same
  fields (and more), so it can be passed as is; the learners only read these attributes.
* :func:`mlp`: Linear layers with a hidden activation and no output activation, built on the meta device.
* :class:`TanhGaussianActor` (SAC), :class:`DeterministicActor` (TD3, DDPG), :class:`TwinQ` (critics).
  Every network sees the observation and the goal concatenated; critics also see the action.
* :func:`soft_update` (Polyak averaging of target networks) and :func:`adam` (the optimiser of every learner).

Initialisation. Networks are built on the meta device, so construction draws nothing from the global torch RNG,
then materialised on the CPU and initialised from the passed CPU ``torch.Generator`` with PyTorch's default
``nn.Linear`` scheme (weights and biases uniform in ±1/√fan_in), then moved to ``device``: a given generator
gives the same initial weights on every device. Sampling draws from a generator on any device; a draw on
another device than the network's is made there and copied over.

Action bounds. Actors output actions in the env's box [low, high]: a tanh in [-1, 1]^d mapped affinely
(a = centre + half_range·y). SAC's log-probabilities are densities of the tanh output y ∈ [-1, 1]^d, before that
map, so the target entropy −dim(A) means the same for any bounds (SB3 and rlkit work in [-1, 1] too).
"""

from __future__ import annotations

import copy
import math
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Protocol, TypeVar

import numpy as np
import torch
from torch import nn
from torch.nn import functional as F

if TYPE_CHECKING:
    from .exploration import ActionNoise

# [NS] The thesis does not state the bounds; these are rlkit's TanhGaussianPolicy values (also SB3's).
LOG_STD_MIN = -20.0
LOG_STD_MAX = 2.0

_HALF_LOG_2PI = 0.5 * math.log(2.0 * math.pi)
_LOG_2 = math.log(2.0)


# What a learner's ``act`` takes for observations and goals: tensors or arrays, (B, ·) or (·).
Inputs = torch.Tensor | np.ndarray


@dataclass(frozen=True)
class TransitionBatch:
    """A batch of goal-conditioned transitions (s, g, a, r, s′, terminal), all on the learner's device."""

    observation: torch.Tensor  # (B, obs_dim)
    desired_goal: torch.Tensor  # (B, goal_dim), the goal of both s and s′ (after relabelling)
    action: torch.Tensor  # (B, action_dim), inside the env's action bounds
    reward: torch.Tensor  # (B,)
    next_observation: torch.Tensor  # (B, obs_dim)
    terminal: torch.Tensor  # (B,) float: 1.0 where s′ ends the episode, so the target does not bootstrap


class Transitions(Protocol):
    """What an update reads of a batch: :class:`TransitionBatch`'s six tensors (read-only), which the replay
    buffer's ``TensorBatch`` has too."""

    @property
    def observation(self) -> torch.Tensor: ...
    @property
    def desired_goal(self) -> torch.Tensor: ...
    @property
    def action(self) -> torch.Tensor: ...
    @property
    def reward(self) -> torch.Tensor: ...
    @property
    def next_observation(self) -> torch.Tensor: ...
    @property
    def terminal(self) -> torch.Tensor: ...


def check_batch(batch: Transitions, observation_dim: int, goal_dim: int, action_dim: int) -> None:
    """Raise ``ValueError`` unless the batch has the shapes a learner expects (a (B, 1) reward would broadcast
    silently against (B,) values)."""
    size = batch.observation.shape[0]
    expected = {
        "observation": (size, observation_dim),
        "desired_goal": (size, goal_dim),
        "action": (size, action_dim),
        "reward": (size,),
        "next_observation": (size, observation_dim),
        "terminal": (size,),
    }
    for name, shape in expected.items():
        actual = tuple(getattr(batch, name).shape)
        if actual != shape:
            raise ValueError(f"batch.{name} has shape {actual}, expected {shape} (batch size {size})")


def raise_if_not_finite(learner: str, losses: dict[str, float], batch: Transitions) -> None:
    """Raise ``FloatingPointError`` naming every non-finite loss (and any non-finite batch tensor, the usual
    cause). The losses are floats the update returns anyway, so the check costs no extra device sync."""
    bad = [f"{name} is {value}" for name, value in losses.items() if not math.isfinite(value)]
    if not bad:
        return
    culprits = [
        f"batch.{name}"
        for name in ("observation", "desired_goal", "action", "reward", "next_observation", "terminal")
        if not bool(torch.isfinite(getattr(batch, name)).all())
    ]
    cause = f"; non-finite values in {', '.join(culprits)}" if culprits else "; the batch is finite"
    raise FloatingPointError(f"{learner} update: {', '.join(bad)}{cause}. No parameter was changed.")


def relu() -> nn.Module:
    """The hidden activation of every thesis network (Tables B.3, C.5, D.1, E.3). In place: it saves one
    allocation per layer (about 4% of a SAC update, measured), and is safe after a Linear, whose backward does
    not read its output."""
    return nn.ReLU(inplace=True)


def mlp(sizes: Sequence[int], activation: Callable[[], nn.Module] = relu) -> nn.Sequential:
    """Linear layers ``sizes[0] -> ... -> sizes[-1]`` with ``activation()`` between them, none after the last.

    Built on the meta device (no memory, no random draws); :func:`materialise` gives it values.
    """
    if len(sizes) < 2 or any(int(size) < 1 for size in sizes):
        raise ValueError(f"mlp sizes must be at least two positive integers, got {list(sizes)}")
    layers: list[nn.Module] = []
    for index, (fan_in, fan_out) in enumerate(zip(sizes[:-1], sizes[1:])):
        layers.append(nn.Linear(int(fan_in), int(fan_out), device="meta"))
        if index < len(sizes) - 2:
            layers.append(activation())
    return nn.Sequential(*layers)


def materialise(module: nn.Module, generator: torch.Generator, device: torch.device) -> None:
    """Allocate ``module``'s meta parameters on the CPU, initialise every ``nn.Linear`` and ``nn.Conv2d`` from
    ``generator`` (PyTorch's default for both: weight and bias uniform in ±1/√fan_in, fan_in the inputs of one
    output unit), then move it to ``device``."""
    if generator.device.type != "cpu":
        raise ValueError(
            f"initialise from a CPU torch.Generator (same weights on every device), got {generator.device}"
        )
    module.to_empty(device="cpu")
    with torch.no_grad():
        for layer in module.modules():
            if isinstance(layer, (nn.Linear, nn.Conv2d)):
                bound = 1.0 / math.sqrt(layer.weight[0].numel())
                layer.weight.uniform_(-bound, bound, generator=generator)
                assert layer.bias is not None, "the suite's layers all have a bias"
                layer.bias.uniform_(-bound, bound, generator=generator)
    module.to(device)


def standard_normal(shape: tuple[int, ...], generator: torch.Generator, device: torch.device) -> torch.Tensor:
    """N(0, I) noise of ``shape`` from ``generator``, drawn on the generator's device and returned on ``device``."""
    return torch.randn(shape, generator=generator, device=generator.device).to(device)


def _bounds(low: Sequence[float] | np.ndarray, high: Sequence[float] | np.ndarray) -> tuple[torch.Tensor, torch.Tensor]:
    """(centre, half_range) of the action box, as float32 tensors, after checking it is a valid bounded box."""
    low_array = np.asarray(low, dtype=np.float64)
    high_array = np.asarray(high, dtype=np.float64)
    if low_array.ndim != 1 or low_array.shape != high_array.shape or low_array.size == 0:
        raise ValueError(
            f"action bounds must be two 1-D arrays of one shape, got {low_array.shape} and {high_array.shape}"
        )
    if not (np.all(np.isfinite(low_array)) and np.all(np.isfinite(high_array)) and np.all(low_array < high_array)):
        raise ValueError(f"action bounds must be finite with low < high, got low={low_array}, high={high_array}")
    centre = torch.as_tensor((high_array + low_array) / 2.0, dtype=torch.float32)
    half_range = torch.as_tensor((high_array - low_array) / 2.0, dtype=torch.float32)
    return centre, half_range


class _BoundedActor(nn.Module):
    """An MLP on concat(s, g) with ``outputs_per_action`` outputs per action dimension, and the action bounds
    as centre ± half_range (what both actors share)."""

    outputs_per_action: int
    centre: torch.Tensor  # buffers (registered in __init__)
    half_range: torch.Tensor

    def __init__(
        self,
        observation_dim: int,
        goal_dim: int,
        action_low: Sequence[float] | np.ndarray,
        action_high: Sequence[float] | np.ndarray,
        hidden_sizes: Sequence[int],
        *,
        generator: torch.Generator,
        device: torch.device | str = "cpu",
        activation: Callable[[], nn.Module] = relu,
    ) -> None:
        super().__init__()
        centre, half_range = _bounds(action_low, action_high)
        self.action_dim = centre.numel()
        self.net = mlp(
            [observation_dim + goal_dim, *hidden_sizes, self.outputs_per_action * self.action_dim], activation
        )
        materialise(self.net, generator, torch.device(device))
        # Buffers, so .to(device) moves them; not persistent: they come from the constructor arguments.
        self.register_buffer("centre", centre.to(device), persistent=False)
        self.register_buffer("half_range", half_range.to(device), persistent=False)

    def clamp(self, action: torch.Tensor) -> torch.Tensor:
        """``action`` clipped into the action bounds (after adding noise)."""
        return torch.maximum(torch.minimum(action, self.centre + self.half_range), self.centre - self.half_range)


BoundedActorT = TypeVar("BoundedActorT", bound=_BoundedActor)


class TanhGaussianActor(_BoundedActor):
    """π(a | s, g): a = centre + half_range · tanh(u), u ~ N(μ(s, g), σ(s, g)²) (SAC, App. B.4.3).

    One MLP outputs μ and log σ side by side (one matmul for both heads); log σ is clamped to
    [LOG_STD_MIN, LOG_STD_MAX].
    """

    outputs_per_action = 2  # μ and log σ

    def forward(self, observation: torch.Tensor, goal: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """μ and clamped log σ of the pre-tanh Gaussian, each (..., action_dim)."""
        mean, log_std = self.net(torch.cat([observation, goal], dim=-1)).chunk(2, dim=-1)
        return mean, log_std.clamp(LOG_STD_MIN, LOG_STD_MAX)

    def sample(
        self, observation: torch.Tensor, goal: torch.Tensor, generator: torch.Generator
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """A reparameterised action (differentiable in the parameters) and its log-density, (..., action_dim) and (...).

        The log-density is of y = tanh(u) (change of variables): log N(u; μ, σ) − Σ_i log(1 − tanh(u_i)²), with
        log(1 − tanh(u)²) = 2·(log 2 − u − softplus(−2u)), which stays finite where tanh(u) rounds to ±1.
        """
        mean, log_std = self(observation, goal)
        noise = standard_normal(tuple(mean.shape), generator, mean.device)
        pre_tanh = mean + log_std.exp() * noise
        log_gaussian = -0.5 * noise.square() - log_std - _HALF_LOG_2PI
        log_det_tanh = 2.0 * (_LOG_2 - pre_tanh - F.softplus(-2.0 * pre_tanh))
        log_prob = (log_gaussian - log_det_tanh).sum(dim=-1)
        return self.centre + self.half_range * torch.tanh(pre_tanh), log_prob

    def log_prob(self, observation: torch.Tensor, goal: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        """log π(a | s, g) of given actions (behaviour cloning, AWAC's weighted likelihood), (...): ``sample``'s density
        at u = atanh of the action scaled into (−1, 1), clipped 1e-6 inside the bounds so data on them stays finite."""
        mean, log_std = self(observation, goal)
        scaled = ((action - self.centre) / self.half_range).clamp(-1.0 + 1e-6, 1.0 - 1e-6)
        pre_tanh = torch.atanh(scaled)
        log_gaussian = -0.5 * ((pre_tanh - mean) / log_std.exp()).square() - log_std - _HALF_LOG_2PI
        log_det_tanh = 2.0 * (_LOG_2 - pre_tanh - F.softplus(-2.0 * pre_tanh))
        return (log_gaussian - log_det_tanh).sum(dim=-1)

    def mean_action(self, observation: torch.Tensor, goal: torch.Tensor) -> torch.Tensor:
        """The deterministic action centre + half_range · tanh(μ) (the thesis evaluates the policy mean)."""
        mean, _ = self(observation, goal)
        return self.centre + self.half_range * torch.tanh(mean)


class DeterministicActor(_BoundedActor):
    """μ(s, g) = centre + half_range · tanh(MLP(s, g)) (TD3, DDPG; tanh output per Table D.1 and App. D.1.1.2)."""

    outputs_per_action = 1

    def forward(self, observation: torch.Tensor, goal: torch.Tensor) -> torch.Tensor:
        return self.centre + self.half_range * torch.tanh(self.net(torch.cat([observation, goal], dim=-1)))

    @torch.no_grad()
    def act(self, observation: torch.Tensor | np.ndarray, goal: torch.Tensor | np.ndarray) -> torch.Tensor:
        """μ(s, g) of (batches of) arrays or tensors, on the actor's device (TD3 and DDPG act through this; their
        exploration noise is added on top, ``core/exploration.py``)."""
        device = self.centre.device
        observation = torch.as_tensor(observation, dtype=torch.float32, device=device)
        goal = torch.as_tensor(goal, dtype=torch.float32, device=device)
        return self(observation, goal)


class TwinQ(nn.Module):
    """``num_q`` independent critics Q_i(s, g, a), each an MLP on concat(s, g, a) with a scalar output.

    Two for SAC and TD3 (clipped double Q), one for DDPG. Two separate MLPs measured as fast as one stacked
    batched-matmul network, so the readable form is kept.
    """

    def __init__(
        self,
        observation_dim: int,
        goal_dim: int,
        action_dim: int,
        hidden_sizes: Sequence[int],
        *,
        generator: torch.Generator,
        device: torch.device | str = "cpu",
        num_q: int = 2,
        activation: Callable[[], nn.Module] = relu,
    ) -> None:
        super().__init__()
        if num_q not in (1, 2):
            raise ValueError(f"num_q must be 1 (DDPG) or 2 (SAC, TD3), got {num_q}")
        sizes = [observation_dim + goal_dim + action_dim, *hidden_sizes, 1]
        self.critics = nn.ModuleList(mlp(sizes, activation) for _ in range(num_q))
        materialise(self.critics, generator, torch.device(device))

    def forward(self, observation: torch.Tensor, goal: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        """Q-values stacked as (num_q, B)."""
        inputs = torch.cat([observation, goal, action], dim=-1)
        return torch.stack([critic(inputs).squeeze(-1) for critic in self.critics])

    def q1(self, observation: torch.Tensor, goal: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        """The first critic alone, (B,) (TD3's and DDPG's actor loss)."""
        return self.critics[0](torch.cat([observation, goal, action], dim=-1)).squeeze(-1)


def soft_update(target: nn.Module, source: nn.Module, tau: float) -> None:
    """Polyak averaging in place: θ_target ← (1 − τ)·θ_target + τ·θ_source, over all parameters at once.

    ``torch._foreach_lerp_`` computes target + τ·(source − target) for τ < 0.5 and
    source − (1 − τ)·(source − target) otherwise, so τ = 0 keeps the target and τ = 1 copies the source
    exactly.
    One call for all tensors: measured 20 µs against 40 µs for a per-tensor loop at 2x256 (listing a module's
    parameters costs another 30 µs; either way well under 1% of an update).
    """
    if not 0.0 <= tau <= 1.0:
        raise ValueError(f"tau must be in [0, 1], got {tau}")
    target_parameters = list(target.parameters())
    source_parameters = list(source.parameters())
    if len(target_parameters) != len(source_parameters):
        raise ValueError(f"target has {len(target_parameters)} parameter tensors, source {len(source_parameters)}")
    with torch.no_grad():
        # torch's stub neither exports _foreach_lerp_ nor takes list[Parameter] (a list of Tensor subclasses) for it
        torch._foreach_lerp_(target_parameters, source_parameters, tau)  # pyright: ignore[reportPrivateImportUsage, reportCallIssue, reportArgumentType]


def check_learner_config(config: Any, positive: Sequence[str]) -> None:
    """The checks every learner config shares; normalises ``hidden_sizes`` to a tuple of ints."""
    config.hidden_sizes = tuple(int(size) for size in config.hidden_sizes)
    if not config.hidden_sizes or min(config.hidden_sizes) < 1:
        raise ValueError(f"hidden_sizes must be one or more positive integers, got {config.hidden_sizes}")
    for name in positive:
        if not getattr(config, name) > 0:
            raise ValueError(f"{name} must be positive, got {getattr(config, name)}")
    if not 0.0 <= config.gamma <= 1.0:
        raise ValueError(f"gamma must be in [0, 1], got {config.gamma}")
    if not 0.0 < config.tau <= 1.0:
        raise ValueError(f"tau must be in (0, 1], got {config.tau}")
    if config.batch_size < 1:
        raise ValueError(f"batch_size must be positive, got {config.batch_size}")


def snapshot(parts: dict[str, Any]) -> dict[str, Any]:
    """A deep-copied state of a learner's parts (modules, optimisers, generators, tensors, counters)."""
    state = {}
    for name, part in parts.items():
        if isinstance(part, torch.Generator):
            state[name] = part.get_state()
        elif hasattr(part, "state_dict"):
            state[name] = part.state_dict()
        else:
            state[name] = part
    return copy.deepcopy(state)


def restore(learner: str, parts: dict[str, Any], state: dict[str, Any]) -> None:
    """Load a :func:`snapshot` into the parts it was taken from; the key sets must match exactly."""
    if set(state) != set(parts):
        raise ValueError(f"{learner} state has keys {sorted(state)}, expected {sorted(parts)}")
    for name, part in parts.items():
        if isinstance(part, torch.Generator):
            part.set_state(state[name].cpu())
        elif isinstance(part, torch.Tensor):
            with torch.no_grad():
                part.copy_(state[name])
        elif part is None:
            if state[name] is not None:
                raise ValueError(f"{learner} state has {name!r} but this learner has none (config mismatch)")
        elif hasattr(part, "load_state_dict"):
            if state[name] is None:
                raise ValueError(f"{learner} state lacks {name!r} that this learner has (config mismatch)")
            part.load_state_dict(state[name])


class Checkpointable:
    """``state_dict`` / ``load_state_dict`` for a learner that names its state in ``_parts()``."""

    num_updates: int

    def _parts(self) -> dict[str, Any]:
        raise NotImplementedError

    def state_dict(self) -> dict[str, Any]:
        """A snapshot (copied, so later updates do not change it) of everything ``update`` reads or changes."""
        return snapshot(self._parts())

    def load_state_dict(self, state: dict[str, Any]) -> None:
        restore(type(self).__name__, self._parts(), state)
        self.num_updates = int(state["num_updates"])


class ActorCriticLearner(Checkpointable):
    """What SAC, TD3 and DDPG set up alike, in this order: the config, the input sizes, the device, the exploration
    noise ``act`` adds, a bounded actor of ``actor_class`` with ``num_q`` critics on concat(s, g) (drawn from
    ``generator``, the actor first), the critics' target and the diagnostics' update count. Each learner builds the
    rest (its other targets, optimisers, noise stream) in :meth:`set_up`, as SB3's ``OffPolicyAlgorithm`` leaves
    ``_setup_model`` to SAC and TD3."""

    actor_class: type[_BoundedActor]
    num_q = 2
    actor: _BoundedActor
    critic: TwinQ

    def __init__(
        self,
        observation_dim: int,
        goal_dim: int,
        action_low: Sequence[float] | np.ndarray,
        action_high: Sequence[float] | np.ndarray,
        config: Any,
        *,
        generator: torch.Generator,
        device: torch.device | str = "cpu",
        exploration: ActionNoise | None = None,
        networks: tuple[_BoundedActor, TwinQ] | None = None,
    ) -> None:
        """``config``: the learner's config (``hidden_sizes`` and the learning rates). ``exploration``: the noise
        ``act(..., explore=True)`` adds (none: the policy's own action). ``networks``: an actor and critics the
        caller built on ``device`` for these dims and bounds (HER on pixels' convolutional ones); None builds MLPs
        of ``config.hidden_sizes``."""
        self.config = config
        self.exploration = exploration
        self.device = torch.device(device)
        self.observation_dim = observation_dim
        self.goal_dim = goal_dim
        if networks is None:
            networks = self.build_networks(
                self.actor_class, action_low, action_high, config.hidden_sizes, generator=generator, num_q=self.num_q
            )
        self.actor, self.critic = networks
        self.action_dim = self.actor.action_dim
        self.critic_target = copy.deepcopy(self.critic).requires_grad_(False)
        self.num_updates = 0
        self._actor_parameters = list(self.actor.parameters())
        self._critic_parameters = list(self.critic.parameters())
        self.set_up(generator)

    def set_up(self, generator: torch.Generator) -> None:
        """Build what only this learner has (after the networks, from the same ``generator``)."""
        raise NotImplementedError

    def update_input_statistics(self, observations: np.ndarray, goals: np.ndarray) -> None:
        """Only a learner that normalises its inputs (DDPG's ``normalise_inputs``) keeps input statistics."""
        raise ValueError(f"{type(self).__name__} does not normalise its inputs: no statistics to update")

    def build_networks(
        self,
        actor_class: type[BoundedActorT],
        action_low: Sequence[float] | np.ndarray,
        action_high: Sequence[float] | np.ndarray,
        hidden_sizes: Sequence[int],
        *,
        generator: torch.Generator,
        num_q: int = 2,
    ) -> tuple[BoundedActorT, TwinQ]:
        """An actor and ``num_q`` critics of ``hidden_sizes``, the actor drawn first from ``generator``."""
        actor = actor_class(
            self.observation_dim,
            self.goal_dim,
            action_low,
            action_high,
            hidden_sizes,
            generator=generator,
            device=self.device,
        )
        critic = TwinQ(
            self.observation_dim,
            self.goal_dim,
            actor.action_dim,
            hidden_sizes,
            generator=generator,
            device=self.device,
            num_q=num_q,
        )
        return actor, critic

    def with_exploration(
        self, action: torch.Tensor, actor: _BoundedActor, generator: torch.Generator | None
    ) -> torch.Tensor:
        """``action`` plus the ``exploration`` noise drawn with ``generator`` (none: ``action`` itself)."""
        return action if self.exploration is None else self.exploration(action, actor, generator)


def update_generator(generator: torch.Generator, device: torch.device) -> torch.Generator:
    """A learner's own noise stream for its updates, seeded from the construction generator (one seed fixes
    everything)."""
    update_stream = torch.Generator(device=device)
    update_stream.manual_seed(int(torch.randint(0, 2**62, (), generator=generator)))
    return update_stream


def adam(parameters: Iterable[torch.Tensor] | list[dict[str, Any]], lr: float) -> torch.optim.Adam:
    """Adam with PyTorch's defaults otherwise (Table C.1, Table D.1 and App. D.1.1.2 name Adam). ``parameters``
    may be parameter groups with their own ``lr``; ``lr`` is the default for groups without one."""
    if not lr > 0:
        raise ValueError(f"learning rate must be positive, got {lr}")
    # Fused: one kernel for all parameter tensors, measurably faster per SAC update than the default per-tensor
    # loop. Deterministic, also on CUDA.
    return torch.optim.Adam(parameters, lr=lr, fused=True)
