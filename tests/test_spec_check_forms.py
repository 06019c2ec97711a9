"""A spec check written once for "A vs each of B, C, D on each task" (``versus``, ``tasks``) stands for exactly the
checks a reader would write out, in that order, and a malformed one is refused with a message that says why."""

from __future__ import annotations

import copy

import pytest
from goalbench.replication.spec import SpecError, _parse, _read, load_specs

SPECS = load_specs()
RIVALS = ["her", "uvd", "discern", "sac-oracle"]
METRIC = "eval/normalised_final_distance"


def test_fig_2_4s_compact_claim_expands_to_the_24_per_task_checks_and_4_overall_ones():
    spec = SPECS["fig-2.4"]
    per_task = [
        {
            "kind": "comparison",
            "a": {"variant": "odac", "metric": METRIC, "at": "final", "task": task},
            "b": {"variant": rival, "metric": METRIC, "at": "final", "task": task},
            "better": "lower",
            "margin": -0.05,
            "learned": {"below_start": 0.75},
        }
        for task in spec.tasks
        for rival in RIVALS
    ]
    overall = [
        {
            "kind": "comparison",
            "a": {"variant": "odac", "metric": METRIC, "at": "final"},
            "b": {"variant": rival, "metric": METRIC, "at": "final"},
            "better": "lower",
        }
        for rival in RIVALS
    ]
    (claim,) = [claim for claim in spec.claims if claim["id"] == "C-2.4a"]
    assert claim["checks"] == per_task + overall
    written = [claim for claim in _read("fig-2.4.toml")["claims"] if claim["id"] == "C-2.4a"][0]["checks"]
    assert len(written) == 2  # the compact form is what the spec holds


def test_an_explicit_b_overrides_the_operand_it_inherits_from_a():
    data = _with_checks(
        [
            {
                "kind": "comparison",
                "a": {"variant": "odac", "metric": METRIC, "at": "final", "task": "goalbench/Box2D-v1"},
                "b": {"at": "start", "times": 0.5},
                "versus": ["her"],
                "better": "lower",
            }
        ]
    )
    (check,) = _parse(data, "test.toml").claims[0]["checks"]
    assert check["b"] == {
        "variant": "her",
        "metric": METRIC,
        "at": "start",
        "task": "goalbench/Box2D-v1",
        "times": 0.5,
    }


def test_tasks_expand_a_threshold_check_on_each_task():
    data = _with_checks(
        [
            {
                "kind": "threshold",
                "variant": "odac",
                "metric": METRIC,
                "at": "final",
                "op": "<=",
                "value": 0.5,
                "tasks": "all",
            }
        ]
    )
    checks = _parse(data, "test.toml").claims[0]["checks"]
    assert [check["task"] for check in checks] == list(SPECS["fig-2.4"].tasks)


COMPARISON = {"kind": "comparison", "a": {"variant": "odac", "metric": METRIC, "at": "final"}, "better": "lower"}


@pytest.mark.parametrize(
    ("check", "message"),
    [
        ({**COMPARISON, "versus": []}, "versus must be a non-empty list of variant keys"),
        ({**COMPARISON, "versus": ["her", "her"]}, "versus names a variant twice"),
        ({**COMPARISON, "versus": ["her"], "b": {"variant": "uvd"}}, "with versus, b names no variant"),
        (
            {"kind": "threshold", "variant": "odac", "metric": METRIC, "op": "<=", "value": 1.0, "versus": ["her"]},
            "versus belongs to comparisons",
        ),
        ({**COMPARISON, "versus": ["herr"]}, r"names variant 'herr'; variants: \["),
        ({**COMPARISON, "versus": ["her"], "tasks": "each"}, 'tasks must be "all" or a non-empty list'),
        (
            {**COMPARISON, "versus": ["her"], "tasks": ["goalbench/Box3D-v1"]},
            r"names task 'goalbench/Box3D-v1'; tasks: ",
        ),
        (
            {**COMPARISON, "a": {**COMPARISON["a"], "task": "goalbench/Box2D-v1"}, "versus": ["her"], "tasks": "all"},
            "with tasks, no operand names its own task",
        ),
    ],
)
def test_a_malformed_compact_check_is_refused(check, message):
    with pytest.raises(SpecError, match=message):
        _parse(_with_checks([check]), "test.toml")


def _with_checks(checks: list[dict]) -> dict:
    """fig-2.4's spec data with one claim holding ``checks``."""
    data = copy.deepcopy(_read("fig-2.4.toml"))
    data["claims"] = [{"id": "C-test", "text": "a test claim", "checks": checks}]
    return data
