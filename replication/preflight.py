"""Checks before any training: every method a command would run fits every result it is asked to run.

A result's runs ask three things of a method, and each is known before anything trains:

* **capabilities**: what the task's fixed evaluator calls (``EvaluationProtocol.capabilities``: an agent, a goal
  distribution, a reward or discount function, a density model), plus any optional probe whose metrics or
  artifacts the result reads (``EvaluationProtocol.probes``: Fig B.4 reads Box 2D's reward probe);
* **budget unit**: the spec's budgets count ``iterations`` or ``env_steps``, and the method must count the same;
* **task kind**: the method's ``task_kinds`` (image, state, tabular; None for any) must include the task's.

``replicate`` runs these over every (result, variant, task) first and refuses the whole command, listing every
mismatch, so a method that cannot be evaluated is found out in a second rather than after hours of training.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

from ..benchmark.interfaces import Method, MethodVariant
from ..benchmark.registry import OutsideMethod, load_method, protocol_class, task_kind
from .spec import Spec


def _operand_names(node: Any) -> Iterator[str]:
    """Every ``metric`` a claim's checks (and their ``learned`` conditions) read, at any depth."""
    if isinstance(node, dict):
        if isinstance(node.get("metric"), str):
            yield node["metric"]
        for value in node.values():
            yield from _operand_names(value)
    elif isinstance(node, list):
        for value in node:
            yield from _operand_names(value)


def spec_reads(spec: Spec) -> set[str]:
    """The evaluator outputs a result reads (metric names without ``eval/``, artifact names): its table, its
    figures (curves' metrics, panels' artifacts) and its claims."""
    names = set(spec.table_metrics) | set(_operand_names(list(spec.claims)))
    for figure in spec.figures:
        if "metric" in figure:
            names.add(figure["metric"])
        names.update(panel["artifact"] for panel in figure.get("panels", []) if "artifact" in panel)
    return {name.removeprefix("eval/") for name in names}


def needed_capabilities(spec: Spec, task_id: str) -> dict[str, str]:
    """capability -> why the result needs it, on one registered task id."""
    protocol = protocol_class(task_id)
    needed = {capability: f"{task_id}'s evaluator asks for it" for capability in protocol.capabilities}
    reads = spec_reads(spec)
    for capability, outputs in protocol.probes.items():
        used = sorted(reads.intersection(outputs))
        if used:
            needed.setdefault(capability, f"{spec.id} reads {', '.join(used)} from its probe")
    return needed


def method_mismatches(spec: Spec, scale: str, variant_key: str, cls: type[Method] | MethodVariant) -> list[str]:
    """What keeps ``cls`` (as variant ``variant_key``) from running ``spec`` at ``scale``; empty when it fits."""
    problems = []
    if cls.budget_unit != spec.budget_unit:
        problems.append(
            f"{spec.id}: {variant_key} counts its budget in {cls.budget_unit}, but {spec.id}'s budgets are "
            f"{spec.budget_unit} (set budget_unit = {spec.budget_unit!r} if it can train in those)"
        )
    for task in spec.tasks:
        task_id = spec.task_for(task, scale, variant_key)
        kind = task_kind(task_id)
        if cls.task_kinds is not None and kind not in cls.task_kinds:
            problems.append(
                f"{spec.id}: {variant_key} trains on {'/'.join(sorted(cls.task_kinds))} tasks, but "
                f"{task_id} is a {kind} task"
            )
        for capability, why in needed_capabilities(spec, task_id).items():
            if not cls.provides(capability):
                trained = cls.method if isinstance(cls, MethodVariant) else cls  # the class to implement it on
                problems.append(
                    f"{spec.id}: {variant_key} has no {capability}() ({why}); implement "
                    f"{trained.__name__}.{capability}() or leave {spec.id} out"
                )
    return problems


def plan_mismatches(specs: list[Spec], scale: str, outside: tuple[OutsideMethod, ...] = ()) -> list[str]:
    """Every mismatch of the specs' own variants and the outside methods with the specs, at ``scale``."""
    problems = []
    for spec in specs:
        for key, path in [(v.key, v.method) for v in spec.variants] + [(m.key, m.path) for m in outside]:
            problems += method_mismatches(spec, scale, key, load_method(path))
    return problems
