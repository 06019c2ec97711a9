"""Declarative method state: a method names the attributes its checkpoint holds, and the checkpoint derives from the
names, so no field can be saved but not loaded (or forgotten in both).

Each class declares ``checkpoint_attributes``, a tuple of its *own* attribute names (dotted paths reach into parts,
e.g. ``"env.action_space.np_random"``); :func:`checkpoint_attributes` collects them over the class's MRO, base
classes first. How a part is saved follows from its type (:func:`save_part`): generators by their state, torch
modules and optimisers by a copied ``state_dict``, other objects with ``state_dict`` by theirs (which must be a copy),
arrays, dicts and lists copied, scalars and ``None`` as they are.
"""

from __future__ import annotations

import copy
from typing import Any

import numpy as np
import torch


def checkpoint_attributes(cls: type) -> tuple[str, ...]:
    """Every ``checkpoint_attributes`` entry declared by ``cls`` and its bases, base classes first, each once."""
    names: list[str] = []
    for klass in reversed(cls.__mro__):
        for name in klass.__dict__.get("checkpoint_attributes", ()):
            if name not in names:
                names.append(name)
    return tuple(names)


def _resolve(owner: Any, path: str) -> tuple[Any, str]:
    """The object holding the last attribute of a dotted ``path``, and that attribute's name."""
    *parents, name = path.split(".")
    for parent in parents:
        owner = getattr(owner, parent)
    return owner, name


def save_part(part: Any) -> Any:
    """A copy of one part's state (later training does not change it)."""
    if isinstance(part, np.random.Generator):
        return copy.deepcopy(part.bit_generator.state)
    if isinstance(part, torch.Generator):
        return part.get_state()
    if isinstance(part, (torch.nn.Module, torch.optim.Optimizer)):
        return copy.deepcopy(part.state_dict())
    if hasattr(part, "state_dict"):
        return part.state_dict()
    if isinstance(part, (np.ndarray, torch.Tensor, dict, list)):
        return copy.deepcopy(part)
    if part is None or isinstance(part, (bool, int, float, str, tuple)):
        return part
    raise TypeError(f"cannot checkpoint a part of type {type(part).__name__}")


def save_attributes(owner: Any, names: tuple[str, ...]) -> dict[str, Any]:
    """``{name: saved state}`` for each named attribute of ``owner``."""
    return {name: save_part(getattr(*_resolve(owner, name))) for name in names}


def load_attributes(owner: Any, names: tuple[str, ...], state: dict[str, Any]) -> None:
    """Load a :func:`save_attributes` state into ``owner``; the names must match exactly."""
    if set(state) != set(names):
        raise ValueError(
            f"{type(owner).__name__} state has keys {sorted(state)}, expected {sorted(names)} "
            f"(missing {sorted(set(names) - set(state))}, unexpected {sorted(set(state) - set(names))})"
        )
    for name in names:
        parent, attribute = _resolve(owner, name)
        part, saved = getattr(parent, attribute), state[name]
        if (part is None) != (saved is None):
            raise ValueError(
                f"{type(owner).__name__} state {'lacks' if saved is None else 'has'} {name!r}, which this "
                f"{type(owner).__name__} {'has' if saved is None else 'lacks'} (config mismatch)"
            )
        if isinstance(part, np.random.Generator):
            part.bit_generator.state = copy.deepcopy(saved)
        elif isinstance(part, torch.Generator):
            part.set_state(saved)
        elif hasattr(part, "load_state_dict"):
            part.load_state_dict(saved)
        elif isinstance(part, torch.Tensor):
            with torch.no_grad():
                part.copy_(saved)
        elif isinstance(part, np.ndarray):
            setattr(parent, attribute, np.array(saved, dtype=part.dtype))
        elif isinstance(part, (dict, list)):
            setattr(parent, attribute, copy.deepcopy(saved))
        elif isinstance(part, (bool, int, float, str)):
            setattr(parent, attribute, type(part)(saved))
        elif part is not None:
            setattr(parent, attribute, saved)


def declared_state(method: Any) -> dict[str, Any]:
    """A method's ``state_dict``: the attributes its class and bases name in ``checkpoint_attributes``."""
    return save_attributes(method, checkpoint_attributes(type(method)))


def load_declared_state(method: Any, state: dict[str, Any]) -> None:
    """A method's ``load_state_dict``: :func:`declared_state`'s attributes set back (a function the classes call, not a
    base class: methods stay at most two levels below ``Method``)."""
    load_attributes(method, checkpoint_attributes(type(method)), state)
