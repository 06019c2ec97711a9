"""Where methods and evaluators are found.

The suite's own methods are listed by import path and loaded exactly as a user's method is
(``package.module:ClassName``), so ``replicate ... --method mypkg.mod:MyMethod`` takes the same path
through the harness as the reference implementations do.
"""

from __future__ import annotations

import importlib
import tomllib
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym

from .. import envs  # registers the task ids that task_kind looks up
from .interfaces import Method, MethodVariant, TaskKind, make_config
from .protocol import EvaluationProtocol

BUILTIN_METHODS: dict[str, str] = {
    "skew-fit-idealised": "goalbench.baselines.skewfit_idealised:IdealisedSkewFit",
    "tabular-odac": "goalbench.baselines.tabular_odac:TabularODAC",
    "her": "goalbench.baselines.her:HER",
    "odac": "goalbench.baselines.odac:ODAC",
    "sac-oracle": "goalbench.baselines.sac_oracle:SACOracle",
    "uvd": "goalbench.baselines.uvd:UVD",
    "discern": "goalbench.baselines.discern:DISCERN",
    "dyna": "goalbench.baselines.dyna:Dyna",
    "rig": "goalbench.baselines.rig:RIG",
    "skew-fit": "goalbench.baselines.skewfit:SkewFit",
    "rank-priority": "goalbench.baselines.rank_priority:RankPriority",
    "discern-g": "goalbench.baselines.discern_g:DISCERNGoals",
    "discern-images": "goalbench.baselines.discern:DISCERNImages",
    "autogoal-gan": "goalbench.baselines.autogoal_gan:AutoGoalGAN",
    "autogoal-gan-state": "goalbench.baselines.autogoal_gan:AutoGoalGANState",
    "hash-exploration": "goalbench.baselines.hash_exploration:HashExploration",
    "hazan": "goalbench.baselines.hazan:Hazan",
    "skew-fit-state": "goalbench.baselines.skewfit_state:SkewFitState",
    "skew-fit-vae-study": "goalbench.baselines.skewfit_vae_study:SkewFitVAEStudy",
    "rank-priority-state": "goalbench.baselines.rank_priority:RankPriorityState",
    "discern-g-state": "goalbench.baselines.discern_g:DISCERNGoalsState",
    "hash-exploration-state": "goalbench.baselines.hash_exploration:HashExplorationState",
    "lange-riedmiller": "goalbench.baselines.lange_riedmiller:LangeRiedmiller",
    "dsae": "goalbench.baselines.dsae:DSAE",
    "her-pixels": "goalbench.baselines.her_pixels:HERPixels",
    "model-based": "goalbench.baselines.model_based:ModelBased",
    "tdm": "goalbench.baselines.tdm:TDM",
    "leap": "goalbench.baselines.leap:LEAP",
    "pets": "goalbench.baselines.pets:PETS",
    "hiro": "goalbench.baselines.hiro:HIRO",
    "disco": "goalbench.baselines.disco:DisCo",
    "disco-latent": "goalbench.baselines.disco_latent:DisCoLatent",
    "vice": "goalbench.baselines.vice:VICE",
    "vice-stages": "goalbench.baselines.vice_stages:StagedVICE",
    "meta-bc": "goalbench.baselines.meta_bc:MetaBC",
    "smac": "goalbench.baselines.smac:SMAC",
    "pearl": "goalbench.baselines.pearl:PEARL",
}

# Old name -> new name, kept working for one release with a warning. Run ids hash a method's import path, never its
# name, so runs stored under an old name are the runs the new one plans.
RENAMED_METHODS: dict[str, str] = {
    "skewfit-idealised": "skew-fit-idealised",
    "skewfit-vae-study": "skew-fit-vae-study",
}

# task id -> protocol class import path, from the task table (one row per task, ``goalbench.envs.TASKS``); each class
# takes the task id (full or smoke variant).
PROTOCOLS: dict[str, str] = {task_id: task.protocol for task in envs.TASKS for task_id, _ in task.registered()}


class MethodNotFound(ValueError):
    pass


def _import(reference: str) -> object:
    module_name, _, attribute = reference.partition(":")
    if not module_name or not attribute:
        raise MethodNotFound(f"{reference!r} is not an import path of the form 'package.module:ClassName'")
    try:
        module = importlib.import_module(module_name)
    except ModuleNotFoundError as error:
        # The module itself is missing (not a package it imports): say where Python looks for it.
        missing_itself = error.name is not None and (
            module_name == error.name or module_name.startswith(error.name + ".")
        )
        hint = (
            f"; if {module_name!r} is a file of yours, run from its folder with PYTHONPATH set to that folder "
            "(e.g. `PYTHONPATH=. replicate ...`), or install the package that provides it (`pip install -e .`)"
            if missing_itself
            else ""
        )
        raise MethodNotFound(f"could not import module {module_name!r} (from {reference!r}): {error}{hint}") from error
    except ImportError as error:
        raise MethodNotFound(f"could not import module {module_name!r} (from {reference!r}): {error}") from error
    try:
        return getattr(module, attribute)
    except AttributeError as error:
        raise MethodNotFound(f"module {module_name!r} has no attribute {attribute!r} (from {reference!r})") from error


def method_path(name_or_path: str) -> str:
    """A built-in method name or an import path -> the import path."""
    if name_or_path in RENAMED_METHODS:
        new_name = RENAMED_METHODS[name_or_path]
        # FutureWarning, not DeprecationWarning: Python shows it by default, so `replicate` users see it too.
        warnings.warn(
            f"method name {name_or_path!r} is deprecated and will be removed in the next release; use {new_name!r}",
            FutureWarning,
            stacklevel=2,
        )
        name_or_path = new_name
    if name_or_path in BUILTIN_METHODS:
        return BUILTIN_METHODS[name_or_path]
    if ":" not in name_or_path:
        raise MethodNotFound(
            f"unknown method {name_or_path!r}; built-in methods: {sorted(BUILTIN_METHODS)}, "
            "or give an import path 'package.module:ClassName'"
        )
    return name_or_path


def load_method(name_or_path: str) -> type[Method] | MethodVariant:
    """The method class, or the :class:`MethodVariant` (a method with other parts), behind a name or import path."""
    cls = _import(method_path(name_or_path))
    if not (isinstance(cls, MethodVariant) or (isinstance(cls, type) and issubclass(cls, Method))):
        raise MethodNotFound(
            f"{name_or_path!r} is neither a subclass of goalbench.benchmark.interfaces.Method nor a MethodVariant"
        )
    return cls


def behaviour_version(name_or_path: str) -> int:
    """The behaviour version the method behind a name or import path declares now (``Method.behaviour_version``)."""
    return load_method(name_or_path).behaviour_version


@dataclass(frozen=True)
class OutsideMethod:
    """A method added to a result from outside the spec (``--method MODULE:CLASS[@CONFIG.toml]``): its import path
    and the config overrides read from its TOML file, validated against the method's ``config_class``."""

    path: str
    config: dict[str, Any] = field(default_factory=dict)
    config_file: str | None = None

    @property
    def key(self) -> str:
        """The variant key its runs are stored under: the import path, and the config file's name when it has one
        (two configs of one class are two variants)."""
        return self.path if self.config_file is None else f"{self.path}@{Path(self.config_file).name}"


def parse_outside_method(argument: str) -> OutsideMethod:
    """``MODULE:CLASS`` or ``MODULE:CLASS@CONFIG.toml`` (or a built-in name) -> an :class:`OutsideMethod` whose
    config has been checked against the class's ``config_class`` with the same errors as the suite's methods."""
    reference, _, config_file = argument.partition("@")
    cls = load_method(reference)
    overrides: dict[str, Any] = {}
    if config_file:
        try:
            overrides = tomllib.loads(Path(config_file).read_text())
        except OSError as error:
            raise MethodNotFound(
                f"--method {argument}: cannot read the config file {config_file!r}: {error.strerror}"
            ) from error
        except (tomllib.TOMLDecodeError, UnicodeDecodeError) as error:
            raise MethodNotFound(f"--method {argument}: {config_file} is not valid TOML: {error}") from error
    try:
        make_config(cls.config_class, overrides)
    except (TypeError, ValueError) as error:
        raise MethodNotFound(f"--method {argument}: {error}") from error
    return OutsideMethod(path=method_path(reference), config=overrides, config_file=config_file or None)


def protocol_class(task_id: str) -> type[EvaluationProtocol]:
    """The evaluator class of ``task_id`` (its capabilities and probes are class attributes: nothing is built)."""
    if task_id not in PROTOCOLS:
        raise ValueError(f"no evaluation protocol for task {task_id!r}; tasks with one: {sorted(PROTOCOLS)}")
    cls = _import(PROTOCOLS[task_id])
    if not (isinstance(cls, type) and issubclass(cls, EvaluationProtocol)):
        raise TypeError(f"{PROTOCOLS[task_id]!r}, the protocol of {task_id!r}, is not an EvaluationProtocol subclass")
    return cls


def protocol_for(task_id: str) -> EvaluationProtocol:
    return protocol_class(task_id)(task_id)


TABULAR_TASKS = ("goalbench/FourRooms-", "goalbench/Box2DGrid-")  # the grids of Figs 3.11 and 2.1
# Entry points of the camera-image tasks: the image versions of the state Sawyer tasks, and Fig 5.4's image Sawyer.
IMAGE_ENTRY_POINTS = (":ImageGoalEnv", ":SawyerBoxHandImageEnv")


def task_kind(task_id: str) -> TaskKind:
    """ "image" for the camera-image tasks, "tabular" for the small grids, "state" for the others."""
    if task_id.startswith(TABULAR_TASKS):
        return "tabular"
    entry_point = gym.spec(task_id).entry_point
    return "image" if str(entry_point).endswith(IMAGE_ENTRY_POINTS) else "state"
