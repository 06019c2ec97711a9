"""Simulations of the claims' decision rule at the seed counts the specs use (2 to 9 per arm).

Under no true effect the rule must say "reproduced" at most at its nominal rate, paired and unpaired, and a
claim of 24 checks must not be refuted more often than that; under a large effect its power at 5 seeds is
measured and printed. Fixed seeds; 40,000 trials per single-check case, so the estimate's own standard error
at a rate of 0.025 is under 0.0008, and 4,000 per many-check claim (0.0025). The trials run the rule's own
vectorised t-test (``stats.t_parts``, ``stats.p_values``), the same code the claims call one check at a time;
the first test shows the two paths decide identically.
"""

from __future__ import annotations

import numpy as np
import pytest
from goalbench.replication import stats
from goalbench.replication.claims import CheckResult, check_result, combine, one_sample_tests, two_sample_tests

TRIALS = 40_000
CLAIM_TRIALS = 4_000
SEED_COUNTS = (2, 3, 4, 5, 9)
TOLERANCE = 4 * np.sqrt(stats.ALPHA * (1 - stats.ALPHA) / TRIALS)  # four standard errors of a rate at ALPHA


def reproduced(x: np.ndarray, y: np.ndarray, paired: bool) -> np.ndarray:
    """Per trial (leading axis), whether one check "x better than y" is reproduced."""
    parts = stats.t_parts(x - y) if paired else stats.t_parts(x, y)
    return stats.p_values(*parts)[0] <= stats.ALPHA


def check_of(x: np.ndarray, y: np.ndarray, paired: bool) -> CheckResult:
    """The same check through the claims' per-check path."""
    holds, fails = one_sample_tests(x - y, 0) if paired else two_sample_tests(x, 0, y, 0, 0.0)
    return check_result("simulated", holds, fails, (len(x),) if paired else (len(x), len(y)), (0,), "")


def batch_checks(x: np.ndarray, y: np.ndarray) -> list[list[CheckResult]]:
    """Unpaired checks x[..., k, :] better than y[..., k, :] as CheckResults, one list per trial."""
    p_holds, p_fails = stats.p_values(*stats.t_parts(x, y))
    return [
        [CheckResult("simulated", None, "inconclusive", p_holds=h, p_fails=f) for h, f in zip(row_h, row_f)]
        for row_h, row_f in zip(p_holds, p_fails)
    ]


@pytest.mark.parametrize("paired", [False, True], ids=["unpaired", "paired"])
def test_the_vectorised_rule_decides_as_the_claims_do(paired):
    rng = np.random.default_rng(1)
    x, y = rng.normal(size=(300, 3)) + 1.5, rng.normal(size=(300, 3))
    fast = reproduced(x, y, paired)
    slow = [combine([check_of(a, b, paired)])[0] == "reproduced" for a, b in zip(x, y)]
    assert fast.tolist() == slow and 0 < fast.sum() < 300


@pytest.mark.parametrize("paired", [False, True], ids=["unpaired", "paired"])
@pytest.mark.parametrize("n", SEED_COUNTS)
def test_no_effect_is_reproduced_at_most_at_the_nominal_rate(n, paired):
    rng = np.random.default_rng(n + 10 * paired)
    rate = reproduced(rng.normal(size=(TRIALS, n)), rng.normal(size=(TRIALS, n)), paired).mean()
    print(f"n={n} {'paired' if paired else 'unpaired'}: P(reproduced | no effect) = {rate:.4f}")
    assert rate <= 0.05 and rate <= stats.ALPHA + TOLERANCE


@pytest.mark.parametrize(("n_x", "n_y"), [(3, 5), (5, 3), (3, 9)])
def test_unequal_seed_counts_with_no_effect(n_x, n_y):
    rng = np.random.default_rng(100 * n_x + n_y)
    rate = reproduced(rng.normal(size=(TRIALS, n_x)), rng.normal(0, 2, size=(TRIALS, n_y)), False).mean()
    print(f"{n_x} vs {n_y} seeds, spreads 1 and 2: P(reproduced | no effect) = {rate:.4f}")
    assert rate <= 0.05


@pytest.mark.parametrize("n", (3, 5, 9))
def test_a_skewed_metric_with_no_effect_is_not_reproduced_more_often(n):
    rng = np.random.default_rng(200 + n)  # right-skewed, like a distance with rare failures
    rate = reproduced(rng.exponential(size=(TRIALS, n)), rng.exponential(size=(TRIALS, n)), False).mean()
    print(f"n={n} exponential, unpaired: P(reproduced | no effect) = {rate:.4f}")
    assert rate <= 0.05


def test_a_claim_of_24_checks_is_not_refuted_by_chance():
    """Shaped like C-3.14a: Skew-Fit against 8 methods on 3 tasks, 3 seeds each, all arms alike."""
    rng = np.random.default_rng(7)
    arms = rng.normal(size=(CLAIM_TRIALS, 9, 3, 3))  # trial, method, task, seed; method 0 is the claimed best
    best = np.broadcast_to(arms[:, :1], (CLAIM_TRIALS, 8, 3, 3)).reshape(CLAIM_TRIALS, 24, 3)
    others = arms[:, 1:].reshape(CLAIM_TRIALS, 24, 3)
    verdicts = [combine(checks)[0] for checks in batch_checks(-best, -others)]  # lower is better
    refuted = verdicts.count("not reproduced") / CLAIM_TRIALS
    print(
        f"24 checks, 3 seeds, no effect: P(not reproduced) = {refuted:.4f}, "
        f"P(reproduced) = {verdicts.count('reproduced') / CLAIM_TRIALS:.4f}"
    )
    assert refuted <= 0.05 and verdicts.count("reproduced") / CLAIM_TRIALS <= 0.05


def test_an_any_claim_is_not_reproduced_by_chance():
    """Shaped like C-C.6c: nine checks of which one suffices, no true effect: Holm keeps the rate at nominal."""
    rng = np.random.default_rng(8)
    arms = rng.normal(size=(CLAIM_TRIALS, 4, 3, 3))
    reference = np.broadcast_to(arms[:, :1], (CLAIM_TRIALS, 3, 3, 3)).reshape(CLAIM_TRIALS, 9, 3)
    verdicts = [
        combine(checks, "any")[0] for checks in batch_checks(arms[:, 1:].reshape(CLAIM_TRIALS, 9, 3), reference)
    ]
    rate = verdicts.count("reproduced") / CLAIM_TRIALS
    print(f"any of 9 checks, 3 seeds, no effect: P(reproduced) = {rate:.4f}")
    assert rate <= 0.05


@pytest.mark.parametrize("paired", [False, True], ids=["unpaired", "paired"])
def test_power_at_five_seeds_under_a_large_effect(paired):
    rng = np.random.default_rng(11)
    powers = {
        effect: reproduced(rng.normal(size=(TRIALS, 5)) + effect, rng.normal(size=(TRIALS, 5)), paired).mean()
        for effect in (1.0, 2.0, 3.0)
    }
    print(
        f"5 seeds {'paired' if paired else 'unpaired'}: power at effects of 1, 2, 3 sd = "
        + ", ".join(f"{power:.3f}" for power in powers.values())
    )
    assert powers[1.0] < powers[2.0] < powers[3.0]
    assert powers[3.0] > 0.9
