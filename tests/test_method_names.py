"""Built-in method names follow one scheme (``skew-fit-*``); the old names keep working for one release with a
warning a command-line user sees, and plan the very runs (run ids) the new names do, so stored runs stay found."""

from __future__ import annotations

import dataclasses
import subprocess
import sys

import pytest
from goalbench.benchmark.registry import BUILTIN_METHODS, RENAMED_METHODS, load_method, method_path
from goalbench.replication.runner import plan_runs
from goalbench.replication.spec import SCALES, load_specs

SPECS = load_specs()


def test_the_skew_fit_family_is_named_in_one_scheme():
    assert [name for name in BUILTIN_METHODS if "skewfit" in name] == []
    assert {"skew-fit", "skew-fit-state", "skew-fit-idealised", "skew-fit-vae-study"} <= set(BUILTIN_METHODS)


@pytest.mark.parametrize(("old", "new"), sorted(RENAMED_METHODS.items()))
def test_an_old_name_resolves_to_the_new_one_with_a_warning(old, new):
    assert old not in BUILTIN_METHODS and new in BUILTIN_METHODS
    with pytest.warns(FutureWarning, match=rf"{old!r} is deprecated .* use {new!r}"):
        assert method_path(old) == BUILTIN_METHODS[new]
    with pytest.warns(FutureWarning):
        assert load_method(old) is load_method(new)
    assert load_method(new).name == new


def test_the_warning_is_shown_outside_tests_too():
    """Python hides DeprecationWarning raised outside ``__main__``; the rename warning must reach `replicate`'s users,
    whose ``--method NAME`` goes through parse_outside_method."""
    old = next(iter(RENAMED_METHODS))
    code = f"from goalbench.benchmark.registry import parse_outside_method; parse_outside_method({old!r})"
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300, check=True)
    assert f"{old!r} is deprecated" in result.stderr


@pytest.mark.parametrize(("old", "new"), sorted(RENAMED_METHODS.items()))
def test_a_spec_variant_under_the_old_name_plans_the_same_run_ids(old, new):
    for spec in SPECS.values():
        if any(variant.method == new for variant in spec.variants):
            break
    else:
        pytest.fail(f"no spec runs {new!r}")
    renamed = tuple(dataclasses.replace(v, method=old) if v.method == new else v for v in spec.variants)
    with pytest.warns(FutureWarning):
        old_units = plan_runs(dataclasses.replace(spec, variants=renamed), SCALES[0], 1)
    new_units = plan_runs(spec, SCALES[0], 1)
    assert [unit.run_id for unit in old_units] == [unit.run_id for unit in new_units]


def test_no_spec_uses_an_old_name():
    assert [(s.id, v.key) for s in SPECS.values() for v in s.variants if v.method in RENAMED_METHODS] == []
