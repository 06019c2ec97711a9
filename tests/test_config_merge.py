"""The one rule for config overrides (``benchmark/interfaces.py``): learner tables merge key by key onto the method's
own defaults, a mixture table (``relabel``) replaces the default whole, unknown keys are an error naming the valid
ones. Both ways a config is built (``make_config`` and the runner's scale, task and variant layers) follow it."""

from __future__ import annotations

import dataclasses

import pytest
from goalbench.baselines.core.replay import RelabelConfig
from goalbench.baselines.core.sac import SACConfig
from goalbench.baselines.rig import RIGConfig
from goalbench.baselines.skewfit_state import SkewFitStateConfig
from goalbench.benchmark.interfaces import make_config, merge_overrides
from goalbench.replication.runner import plan_runs
from goalbench.replication.spec import load_specs

SPECS = load_specs()
TABLE_C5_GAMMA = 299 / 300  # Skew-Fit-state's SAC discount and reward scale (Table C.5), not the library's
TABLE_C5_REWARD_SCALE = 10.0


def test_a_partial_learner_table_keeps_the_methods_own_learner_defaults():
    assert (SACConfig().gamma, SACConfig().reward_scale) != (TABLE_C5_GAMMA, TABLE_C5_REWARD_SCALE)
    for config in (
        make_config(SkewFitStateConfig, {"sac": {"batch_size": 16}}),
        SkewFitStateConfig(sac={"batch_size": 16}),  # built directly, as from a plain dict
    ):
        assert config.sac.batch_size == 16
        assert config.sac.gamma == TABLE_C5_GAMMA
        assert config.sac.reward_scale == TABLE_C5_REWARD_SCALE
        assert tuple(config.sac.hidden_sizes) == (400, 300)


def test_the_fig_3_12_smoke_runs_keep_table_c5s_discount_without_restating_it():
    spec = SPECS["fig-3.12"]
    assert "gamma" not in spec.scales["smoke"].config["sac"]  # no workaround left in the spec
    for unit in plan_runs(spec, "smoke", 1):
        assert unit.config["sac"]["batch_size"] == 16 and list(unit.config["sac"]["hidden_sizes"]) == [32, 32]
        assert unit.config["sac"]["gamma"] == TABLE_C5_GAMMA, unit.variant
        assert unit.config["sac"]["reward_scale"] == TABLE_C5_REWARD_SCALE, unit.variant


def test_a_relabelling_table_replaces_the_methods_mixture_whole():
    assert RIGConfig().relabel == RelabelConfig(future=0.5, env=0.5)
    assert make_config(RIGConfig, {"relabel": {}}).relabel == RelabelConfig()  # fig-c.1's "no relabelling"
    assert make_config(RIGConfig, {"relabel": {"env": 1.0}}).relabel == RelabelConfig(env=1.0)
    assert RIGConfig(relabel={"env": 1.0}).relabel == RelabelConfig(env=1.0)


def test_the_runner_layers_merge_learner_tables_and_replace_mixtures():
    merged = merge_overrides(
        RIGConfig,
        {"relabel": {"future": 1.0}, "td3": {"batch_size": 16}, "warmup_steps": 5},
        {"relabel": {"env": 1.0}, "td3": {"gamma": 0.9}},
    )
    assert merged == {"relabel": {"env": 1.0}, "td3": {"batch_size": 16, "gamma": 0.9}, "warmup_steps": 5}


def test_a_variants_empty_relabelling_table_overrides_a_scale_wide_mixture():
    """fig-c.1's variants with a scale that sets a mixture of its own: the variant's table still has the last word."""
    spec = SPECS["fig-c.1"]
    smoke = spec.scales["smoke"]
    with_mixture = dataclasses.replace(smoke, config={**smoke.config, "relabel": {"future": 0.25, "env": 0.25}})
    spec = dataclasses.replace(spec, scales={**spec.scales, "smoke": with_mixture})
    relabel = {unit.variant: unit.config["relabel"] for unit in plan_runs(spec, "smoke", 1)}
    assert relabel["none"] == dataclasses.asdict(RelabelConfig())
    assert relabel["vae"] == dataclasses.asdict(RelabelConfig(env=1.0))
    assert relabel["future"] == dataclasses.asdict(RelabelConfig(future=1.0))


def test_the_task_and_scale_learner_tables_merge_key_by_key():
    """fig-2.4: the task's network sizes (Table B.2) and the smoke scale's batch both reach the run."""
    box2d = [unit for unit in plan_runs(SPECS["fig-2.4"], "smoke", 1) if unit.task == "goalbench/Box2D-smoke-v1"]
    assert {unit.variant for unit in box2d} == {"odac", "her", "uvd", "discern", "sac-oracle"}
    for unit in box2d:
        assert list(unit.config["sac"]["hidden_sizes"]) == [64, 64] and unit.config["sac"]["batch_size"] == 16


@pytest.mark.parametrize(
    ("overrides", "where", "valid"),
    [
        ({"sac": {"batchsize": 16}}, "SACConfig", "batch_size"),
        ({"relabel": {"futur": 1.0}}, "RelabelConfig", "future"),
        ({"alhpa": -1.0}, "SkewFitStateConfig", "alpha"),
    ],
)
def test_unknown_keys_error_naming_the_valid_ones(overrides, where, valid):
    with pytest.raises(ValueError, match=rf"unknown config key.*for {where}; valid keys: \[.*'{valid}'"):
        make_config(SkewFitStateConfig, overrides)


def test_a_field_added_later_stays_out_of_a_runs_config_at_its_default():
    import dataclasses

    from goalbench.benchmark.interfaces import added_later, make_config, run_config

    @dataclasses.dataclass
    class Inner:
        rate: float = 0.1
        shape: str = added_later("round")

    @dataclasses.dataclass
    class Outer:
        inner: Inner = dataclasses.field(default_factory=Inner)
        steps: int = 3
        mode: str = added_later("old")

    assert run_config(Outer()) == {"inner": {"rate": 0.1}, "steps": 3}  # what runs made before the fields stored
    changed = make_config(Outer, {"mode": "new", "inner": {"shape": "square"}})
    assert run_config(changed) == {"inner": {"rate": 0.1, "shape": "square"}, "steps": 3, "mode": "new"}
    assert make_config(Outer, run_config(Outer())) == Outer()  # the stored config builds the same method config
