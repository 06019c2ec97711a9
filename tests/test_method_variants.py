"""Registered methods are shallow: the class that trains is at most two levels below ``Method`` (composition over
inheritance). A method that is another with other parts is a ``MethodVariant`` (data), and building one gives its
base method built with exactly the parts it declares, the base class itself left as it was."""

from __future__ import annotations

import pytest
from goalbench.baselines.core.goal_proposers import PriorGoals, SkewedGoals
from goalbench.baselines.core.vae import ConvVAE
from goalbench.baselines.rig import RIG, FineTuning, RIGConfig
from goalbench.baselines.skewfit import SkewedTraining, SkewFit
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


@pytest.mark.parametrize("name", sorted(BUILTIN_METHODS))
def test_every_registered_method_is_at_most_two_levels_below_method(name):
    cls = trained_class(load_method(name))
    assert levels_below_method(cls) <= 2, [klass.__name__ for klass in cls.__mro__]


VARIANTS = sorted(name for name in BUILTIN_METHODS if isinstance(load_method(name), MethodVariant))


def test_the_variants_are_the_skew_fit_family_and_the_rig_baselines():
    assert VARIANTS == sorted(
        [
            "skew-fit",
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
# representation its VAE, the VAE training its vae_data.
BUILT_BY_PART = {"goal_proposer": "goals", "reward_bonus": "bonus", "representation": "vae", "vae_training": "vae_data"}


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
                # Skew-Fit's "prior" goal source (Table C.4's Pusher; #-Exploration) overrides the goal proposer.
                prior_source = (
                    attribute == "goal_proposer" and isinstance(method, RIG) and method.vae_data.prior_goals_only
                )
                assert type(getattr(method, BUILT_BY_PART[attribute])) is (PriorGoals if prior_source else part)
    finally:
        method.close()
    with pytest.raises(TypeError, match=variant.config_class.__name__):
        variant(task, make_config(variant.method.config_class, {}), seed=0)


def test_skew_fit_is_rig_with_the_skewed_parts_and_its_variants_extend_it():
    assert SkewFit.method is RIG
    assert SkewFit.parts == {"vae_training": SkewedTraining, "goal_proposer": SkewedGoals}
    for name in VARIANTS:  # a variant with Skew-Fit's config trains with (a subclass of) Skew-Fit's training
        variant = load_method(name)
        if issubclass(variant.config_class, SkewFit.config_class):
            assert variant.method is RIG and issubclass(variant.parts["vae_training"], SkewedTraining), name
    with pytest.raises(TypeError, match="must extend SkewFitConfig"):
        SkewFit.variant("not-skew-fit", RIGConfig, __name__, {})


@requires_gl
def test_building_variants_leaves_rig_and_skew_fit_as_they_were():
    for name in VARIANTS:
        variant = load_method(name)
        if variant.method is RIG:
            build(variant, *CASES[name][:2]).close()
    rig, skew_fit = build(RIG, *CASES["rig"][:2]), build(SkewFit, *CASES["skew-fit"][:2])
    try:
        assert rig.name == "rig" and type(rig.vae) is ConvVAE and rig.imagines_goals
        assert type(rig.vae_data) is FineTuning and type(rig.goals) is PriorGoals and rig.bonus is None
        assert skew_fit.name == "skew-fit" and type(skew_fit.vae) is ConvVAE and skew_fit.imagines_goals
        assert type(skew_fit.vae_data) is SkewedTraining and type(skew_fit.goals) is SkewedGoals
        assert skew_fit.bonus is None and skew_fit.vae_data.estimates_densities
    finally:
        rig.close()
        skew_fit.close()
