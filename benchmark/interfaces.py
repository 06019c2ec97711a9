"""The public interfaces a method implements: the suite's own methods use exactly these.

A :class:`Method` trains on one task with one seed, in budget units it names (iterations or
environment steps); the harness, not the method, drives the loop, calls the fixed evaluator and
checkpoints, so no method can change how it is evaluated. What the evaluator needs from a method is
asked through one of three narrow capabilities:

* :meth:`Method.agent`: an :class:`Agent` that acts in the task (goal-reaching protocols);
* :meth:`Method.goal_distribution`: a :class:`GoalSampler` (goal-coverage protocols, e.g. Skew-Fit);
* :meth:`Method.reward_function`: a :class:`RewardFunction` (reward-shaping probes, e.g. ODAC's Fig 2.1);
* :meth:`Method.discount_function`: a :class:`DiscountFunction` (the learned discount along a trajectory,
  ODAC's q_Δ of Fig B.3);
* :meth:`Method.value_function`: a :class:`ValueFunction` (a horizon-conditioned value V(s, g, t), LEAP's value
  maps of Fig 4.7).

Density evaluators (Table C.2's NLL) ask :meth:`Method.density_model`, which returns None unless a method has
one.

See ``benchmark/DESIGN.md`` for how TDM, DisCo, RIG/Skew-Fit/LEAP, meta-RL and offline methods map onto these.
"""

from __future__ import annotations

import copy
import dataclasses
from abc import ABC, abstractmethod
from typing import Any, ClassVar, Literal, Protocol, runtime_checkable

import numpy as np

BudgetUnit = Literal["iterations", "env_steps"]
# What a protocol may ask a method for (the Method methods of those names).
CAPABILITIES = ("agent", "goal_distribution", "reward_function", "discount_function", "value_function", "density_model")
# Kinds of task: image observations and goals, state vectors, or the small grid tasks of Figs 2.1 and 3.11.
TaskKind = Literal["state", "image", "tabular"]


@runtime_checkable
class Agent(Protocol):
    """Acts in a task during evaluation. It sees observations only, never the evaluator's ground truth."""

    def reset(self, observation: dict[str, np.ndarray], horizon: int) -> None:
        """Start an episode of ``horizon`` steps (TDM-style agents derive their τ input from it)."""
        ...

    def act(self, observation: dict[str, np.ndarray]) -> np.ndarray:
        """The evaluation action (the policy mean or mode, as the thesis evaluates)."""
        ...


@runtime_checkable
class GoalSampler(Protocol):
    """The goal distribution a method proposes (for exploration), sampled with the caller's RNG."""

    def sample(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """``n`` goals, shape ``(n, goal_dim)``, in the task's goal space."""
        ...


@runtime_checkable
class RewardFunction(Protocol):
    """The reward a method optimises, queried on batches of states, actions and goals."""

    def __call__(self, states: np.ndarray, actions: np.ndarray, goals: np.ndarray) -> np.ndarray:
        """Rewards of shape ``(batch,)``."""
        ...


@runtime_checkable
class DiscountFunction(Protocol):
    """The per-transition discount (probability of continuing) a method learned, on batches of transitions."""

    def __call__(
        self,
        observations: np.ndarray,
        achieved_goals: np.ndarray,
        actions: np.ndarray,
        next_observations: np.ndarray,
        next_achieved_goals: np.ndarray,
        goals: np.ndarray,
    ) -> np.ndarray:
        """Discounts of shape ``(batch,)``, in [0, 1]."""
        ...


@runtime_checkable
class ValueFunction(Protocol):
    """A goal- and horizon-conditioned value a method learned (TDM's V(s, g, τ) = Q(s, π(s, g, τ), g, τ)), on batches
    of observations and goals in the task's own format (images for an image task)."""

    def __call__(self, observations: np.ndarray, goals: np.ndarray, horizon: int) -> np.ndarray:
        """Values of shape ``(batch,)`` with ``horizon`` steps left (higher: the goal is nearer)."""
        ...


class CapabilityMissing(RuntimeError):
    """Raised when a protocol asks a method for a capability it does not provide."""


class Method(ABC):
    """A learning method, trained by the harness on one task with one seed.

    Subclasses set ``name``, ``config_class`` (a dataclass of hyperparameters with the thesis's
    defaults) and ``budget_unit``, and implement training in resumable steps plus state (de)serialisation.
    All randomness must come from generators seeded by ``seed`` and held in the state, so that
    resuming from :meth:`state_dict` continues exactly as an uninterrupted run would.
    """

    name: ClassVar[str]
    config_class: ClassVar[type]
    budget_unit: ClassVar[BudgetUnit]
    # The kinds of task the method can train on; None: any. The harness refuses other tasks before training.
    task_kinds: ClassVar[frozenset[TaskKind] | None] = None
    # Raised by one whenever a change to the method changes what its runs compute (same config and seed, other
    # numbers): every run records it, and runs made under an older version are stale, left out of verdicts.
    behaviour_version: ClassVar[int] = 1

    @classmethod
    def provides(cls, capability: str) -> bool:
        """Whether the method implements ``capability`` (one of ``CAPABILITIES``) rather than inheriting the
        refusal (or the None) of this base class."""
        if capability not in CAPABILITIES:
            raise ValueError(f"unknown capability {capability!r}; capabilities: {list(CAPABILITIES)}")
        return getattr(cls, capability) is not getattr(Method, capability)

    def __init__(self, task_id: str, config: Any, *, seed: int, device: str = "cpu") -> None:
        if not isinstance(config, self.config_class):
            raise TypeError(
                f"{type(self).__name__} expects a {self.config_class.__name__}, got {type(config).__name__}"
            )
        self.task_id = task_id
        self.config = config
        self.seed = seed
        self.device = device

    @property
    @abstractmethod
    def progress(self) -> int:
        """Budget units consumed so far."""

    @abstractmethod
    def train(self, units: int) -> dict[str, float]:
        """Advance training by ``units`` budget units; return scalar diagnostics of that stretch."""

    @abstractmethod
    def state_dict(self) -> dict[str, Any]:
        """Everything needed to resume: parameters, optimisers, buffers, RNG states, counters (picklable)."""

    @abstractmethod
    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore from :meth:`state_dict`."""

    def agent(self) -> Agent:
        raise CapabilityMissing(f"method {self.name!r} provides no agent for goal-reaching evaluation")

    def goal_distribution(self) -> GoalSampler:
        raise CapabilityMissing(f"method {self.name!r} provides no goal distribution for coverage evaluation")

    def reward_function(self) -> RewardFunction:
        raise CapabilityMissing(f"method {self.name!r} provides no reward function for reward probes")

    def discount_function(self) -> DiscountFunction:
        raise CapabilityMissing(f"method {self.name!r} provides no learned discount for discount probes")

    def value_function(self) -> ValueFunction:
        raise CapabilityMissing(f"method {self.name!r} provides no horizon-conditioned value for value maps")

    def close(self) -> None:  # noqa: B027 (an optional hook: most methods hold nothing)
        """Release what the method holds outside Python (simulators, renderers); the harness calls it at the end."""

    def recording(self) -> dict[str, np.ndarray]:
        """Extra arrays worth showing in the evaluation's rerun recording (e.g. Skew-Fit's skewed samples)."""
        return {}

    def evaluation_diagnostics(self) -> dict[str, float]:
        """Scalars the method measured of its own agent during the evaluation just made (e.g. LEAP's plan losses, Fig
        D.3), stored as ``agent/<name>`` beside the evaluator's ``eval/`` metrics and never mixed with them: the
        evaluator's metrics stay the evaluator's. Read right after each evaluation; {} for a method with none."""
        return {}

    def evaluation_artifacts(self) -> dict[str, np.ndarray]:
        """Arrays the method's own ``evaluation_diagnostics`` produced of its agent (e.g. SMAC's XY paths on z from
        offline and from online histories, Fig 5.11), stored as ``agent/<name>`` artifacts beside the evaluator's and
        never mixed with them. Read right after ``evaluation_diagnostics``; {} for a method with none."""
        return {}

    def reconstruct(self, images: np.ndarray) -> np.ndarray | None:
        """What the method's learned representation makes of ``images`` (n, H, W, 3) uint8, as uint8 images
        (any size; gray or RGB), or None for a method without one. The harness stores it beside the
        evaluation's goal images (the thesis's Fig 3.2 shows each goal image g beside its VAE reconstruction ĝ)."""
        return None

    def density_model(self) -> Any | None:
        """A copy of the method's density model over observations for density evaluators (``benchmark/
        door_density.py``), implementing ``baselines.core.skew.GaussianLatentModel`` (e.g. a ``ConvVAE``), or None
        for a method without one. A copy, so that evaluating it leaves training exactly as it was."""
        return None

    def proposed_goal_images(self, n: int) -> np.ndarray | None:
        """``n`` goals as the method proposes them for exploration now, as uint8 images (n, H, W, 3), or None for
        a method that proposes no goals (or none that can be shown). It must leave training exactly as it was
        (no random draw may advance the method's generators). The harness stores them at every evaluation
        (Figs 3.9, C.8: the goals RIG and Skew-Fit propose)."""
        return None


@dataclasses.dataclass(frozen=True, eq=False)
class MethodVariant:
    """A method that is another method with other parts: data, not a subclass (composition over inheritance).

    ``method`` is the class that trains; ``parts`` replace its part attributes (e.g. Skew-Fit's ``goal_proposer``,
    RIG's ``representation``) on each instance it builds, set before the method's ``__init__`` runs, so that the
    instance is built exactly as a subclass declaring them would be. Called like a method class, ``variant(task_id,
    config, seed=..., device=...)``, and read like one by the harness (``name``, ``config_class``, ``budget_unit``,
    ``task_kinds``, ``provides``, ``behaviour_version``). ``module`` is the module that declares it (its docstring
    describes it). ``behaviour_changes`` counts the changes of its own parts' behaviour: its behaviour version is its
    method's plus those, so a change to either makes its older runs stale."""

    method: type[Method]
    name: str
    config_class: type
    module: str
    parts: dict[str, Any] = dataclasses.field(default_factory=dict)
    behaviour_changes: int = 0

    def __post_init__(self) -> None:
        unknown = sorted(part for part in self.parts if not hasattr(self.method, part))
        if unknown:
            raise ValueError(f"{self.method.__name__} has no parts named {unknown}; a variant only replaces parts")
        if not issubclass(self.config_class, self.method.config_class):
            raise TypeError(
                f"{self.name}'s config_class {self.config_class.__name__} must extend "
                f"{self.method.__name__}'s {self.method.config_class.__name__}"
            )
        object.__setattr__(self, "__module__", self.module)  # so that inspect.getmodule finds the declaring module

    @property
    def budget_unit(self) -> BudgetUnit:
        return self.method.budget_unit

    @property
    def task_kinds(self) -> frozenset[TaskKind] | None:
        return self.method.task_kinds

    @property
    def behaviour_version(self) -> int:
        return self.method.behaviour_version + self.behaviour_changes

    def provides(self, capability: str) -> bool:
        return self.method.provides(capability)

    def part(self, attribute: str) -> Any:
        """The part ``attribute`` of the methods it builds: its own, else the method's."""
        return self.parts[attribute] if attribute in self.parts else getattr(self.method, attribute)

    def variant(self, name: str, config_class: type, module: str, parts: dict[str, Any]) -> MethodVariant:
        """A variant of this variant: the same method with this variant's parts updated by ``parts`` (Skew-Fit's
        goal-proposal baselines are Skew-Fit with another goal proposer or a reward bonus)."""
        if not issubclass(config_class, self.config_class):
            raise TypeError(f"{name}'s config_class {config_class.__name__} must extend {self.config_class.__name__}")
        return MethodVariant(self.method, name, config_class, module, {**self.parts, **parts}, self.behaviour_changes)

    def __call__(self, task_id: str, config: Any, *, seed: int, device: str = "cpu") -> Method:
        if not isinstance(config, self.config_class):
            raise TypeError(f"{self.name} expects a {self.config_class.__name__}, got {type(config).__name__}")
        method = self.method.__new__(self.method)
        for attribute, value in {"name": self.name, **self.parts}.items():
            setattr(method, attribute, value)
        method.__init__(task_id, config, seed=seed, device=device)
        return method


# The one rule for config overrides (spec tables, test configs, ``--method ...@CONFIG.toml``): a nested config table
# (a learner's ``sac``/``td3``/``ddpg``, AutoGoal GAN's ``gan``) merges key by key onto the *method's* default of that
# table (Skew-Fit-state's ``sac = { batch_size = 16 }`` keeps its Table C.5 discount and reward scale); a table whose
# class is marked :func:`replace_whole` (a mixture such as ``relabel``) replaces the default whole, from its class's
# defaults (``relabel = {}`` means no relabelling); anything else replaces the default. Unknown keys are an error that
# names the valid ones, at every level.
_REPLACE_WHOLE = "__goalbench_replace_whole__"


def replace_whole(config_class: type) -> type:
    """Mark a nested config class whose override table replaces the method's default whole instead of merging onto
    it: the fractions of a mixture only mean something together (fig-c.1's ``relabel = { env = 1.0 }``, no future)."""
    setattr(config_class, _REPLACE_WHOLE, True)
    return config_class


def make_config(config_class: type, overrides: dict[str, Any]) -> Any:
    """Build ``config_class`` from the thesis defaults plus ``overrides``, nested tables by the rule above."""
    _check_keys(config_class, overrides)
    return config_class(
        **{name: _resolved(_field_default(config_class, name), value) for name, value in overrides.items()}
    )


def merge_overrides(config_class: type, base: dict[str, Any], overrides: dict[str, Any]) -> dict[str, Any]:
    """Two layers of overrides of ``config_class`` (the runner's scale, task and variant tables) as one, by the same
    rule: nested config tables merge key by key, :func:`replace_whole` tables and plain values are replaced."""
    merged = dict(base)
    for name, value in overrides.items():
        default = _field_default(config_class, name)
        if _merges(default, value) and isinstance(merged.get(name), dict):
            merged[name] = merge_overrides(type(default), merged[name], value)
        else:
            merged[name] = value
    return merged


def merge_nested_tables(config: Any) -> None:
    """Turn the plain-dict tables of a config built directly (``SkewFitStateConfig(sac={...})``, as TOML and JSON give
    them) into config objects by the rule above; a config's ``__post_init__`` calls it."""
    for field in dataclasses.fields(config):
        value = getattr(config, field.name)
        if isinstance(value, dict):
            object.__setattr__(config, field.name, _resolved(_field_default(type(config), field.name), value))


def _merges(default: Any, value: Any) -> bool:
    return isinstance(value, dict) and dataclasses.is_dataclass(default) and not getattr(default, _REPLACE_WHOLE, False)


def _resolved(default: Any, value: Any) -> Any:
    """``value`` (an override) applied to a field whose default is ``default``."""
    if not isinstance(value, dict) or not dataclasses.is_dataclass(default):
        return value
    if not _merges(default, value):
        return make_config(type(default), value)
    assert not isinstance(default, type)  # a field's default is a config instance, not a class
    _check_keys(type(default), value)
    changes = {name: _resolved(getattr(default, name), nested) for name, nested in value.items()}
    return dataclasses.replace(default, **changes)


def _field_default(config_class: type, name: str) -> Any:
    """The method's default of field ``name`` (MISSING for a name that is no field: make_config reports it)."""
    field = {f.name: f for f in dataclasses.fields(config_class)}.get(name)
    if field is None:
        return dataclasses.MISSING
    if field.default_factory is not dataclasses.MISSING:
        return field.default_factory()
    return field.default


def _check_keys(config_class: type, overrides: dict[str, Any]) -> None:
    fields = sorted(f.name for f in dataclasses.fields(config_class))
    unknown = sorted(set(overrides) - set(fields))
    if unknown:
        raise ValueError(f"unknown config key(s) {unknown} for {config_class.__name__}; valid keys: {fields}")


def config_to_dict(config: Any) -> dict[str, Any]:
    return dataclasses.asdict(config)


ADDED_LATER = "goalbench_added_later"  # config field metadata: see added_later


def added_later(default: Any) -> Any:
    """A config field added to a method after runs were made with it, whose ``default`` is what those runs did: a run
    at this default leaves it out of its config (:func:`run_config`), so runs made before it keep their ids and cost
    measurements; any other value is part of the run's config and id."""
    return dataclasses.field(default=default, metadata={ADDED_LATER: True})


def run_config(config: Any) -> dict[str, Any]:
    """``config`` as a run stores it and its id hashes it: every field (nested configs as dicts), less the fields
    :func:`added_later` marks that are at their defaults (``make_config`` restores them)."""
    stored: dict[str, Any] = {}
    for spec_field in dataclasses.fields(config):
        value = getattr(config, spec_field.name)
        if spec_field.metadata.get(ADDED_LATER) and value == _field_default(type(config), spec_field.name):
            continue
        is_config = dataclasses.is_dataclass(value) and not isinstance(value, type)
        stored[spec_field.name] = run_config(value) if is_config else copy.deepcopy(value)
    return stored
