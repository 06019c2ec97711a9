"""Registered methods are shallow: the class that trains is at most two levels below ``Method`` (composition over
inheritance). A method that is another with other parts is a ``MethodVariant`` (data), and building one gives its
base method built with exactly the parts it declares, the base class itself left as it was."""

from __future__ import annotations

import pytest
from goalbench.baselines.core.goal_proposers import SkewedGoals
from goalbench.baselines.rig import RIG
from goalbench.baselines.skewfit import SkewFit
from goalbench.benchmark.interfaces import Method, MethodVariant, make_config
from goalbench.benchmark.registry import BUILTIN_METHODS, load_method
from helpers import build
from rendering import requires_gl
from test_resume_contract import CASES, IMAGE_TASKS


def trained_class(method: type[Method] | MethodVariant) -> type[Method]:
    return method.method if isinstance(method, MethodVariant) else method


def levels_below_method(cls: type[Method]) -> int:
    """Classes between ``cls`` and ``Method`` on its MRO, ``cls`` counted (a direct subclass is one level below)."""
    return cls.__mro__.index(Method)


# Skew-Fit on images is still RIG's subclass, three levels below Method, and its image variants build it: its skewed
# VAE training, density refresh and skew start are yet to become a part of RIG (Skew-Fit then a variant of RIG, as
# L&R is). Strict: the mark must go when that lands.
STILL_THREE_LEVELS = pytest.mark.xfail(strict=True, reason="SkewFit(RIG) is three levels below Method")


@pytest.mark.parametrize(
    "name",
    [
        pytest.param(name, marks=[STILL_THREE_LEVELS] if trained_class(load_method(name)) is SkewFit else [])
        for name in sorted(BUILTIN_METHODS)
    ],
)
def test_every_registered_method_is_at_most_two_levels_below_method(name):
    cls = trained_class(load_method(name))
    assert levels_below_method(cls) <= 2, [klass.__name__ for klass in cls.__mro__]


VARIANTS = sorted(name for name in BUILTIN_METHODS if isinstance(load_method(name), MethodVariant))


def test_the_variants_are_the_skew_fit_family_and_the_rig_baselines():
    assert VARIANTS == sorted(
        [
            "rank-priority",
            "discern-g",
            "discern-images",
            "autogoal-gan",
            "hash-exploration",
            "hazan",
            "rank-priority-state",
            "discern-g-state",
            "autogoal-gan-state",
            "hash-exploration-state",
            "lange-riedmiller",
            "dsae",
        ]
    )


# What each declared part builds on the instance: the goal proposer its goals, the reward bonus its bonus, the
# representation its VAE.
BUILT_BY_PART = {"goal_proposer": "goals", "reward_bonus": "bonus", "representation": "vae"}


@pytest.mark.parametrize(
    "name", [pytest.param(name, marks=[requires_gl] if CASES[name][0] in IMAGE_TASKS else []) for name in VARIANTS]
)
def test_a_variant_builds_its_method_with_the_parts_it_declares(name):
    variant = load_method(name)
    task, config, _ = CASES[name]
    method = build(variant, task, config)
    try:
        assert type(method) is variant.method and method.name == name
        for attribute, part in variant.parts.items():
            assert getattr(method, attribute) is part, attribute
            assert getattr(variant.method, attribute) is not part, f"{attribute} leaked into the base class"
            if attribute in BUILT_BY_PART:
                assert type(getattr(method, BUILT_BY_PART[attribute])) is part, attribute
    finally:
        method.close()
    with pytest.raises(TypeError, match=variant.config_class.__name__):
        variant(task, make_config(variant.method.config_class, {}), seed=0)


@pytest.mark.parametrize(("base", "name"), [(SkewFit, "skew-fit"), (RIG, "rig")])
@requires_gl
def test_building_variants_leaves_their_base_method_as_it_was(base, name):
    for variant_name in VARIANTS:
        variant = load_method(variant_name)
        if variant.method is base:
            build(variant, *CASES[variant_name][:2]).close()
    method = build(base, *CASES[name][:2])
    try:
        assert method.name == name
        assert type(method.vae) is base.representation
        if base is SkewFit:
            assert type(method.goals) is SkewedGoals and method.bonus is None and method.estimates_densities
        else:
            assert method.imagines_goals
    finally:
        method.close()
