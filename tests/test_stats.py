"""Tests for goalbench.replication.stats: hand examples and bootstrap behaviour."""

from __future__ import annotations

import numpy as np
import pytest
from goalbench.replication import stats
from goalbench.replication.stats import (
    AGGREGATES,
    holm_adjust,
    iqm,
    one_sample_test,
    probability_of_improvement,
    stratified_bootstrap_ci,
    welch_test,
)


def _rng(seed: int = 0) -> np.random.Generator:
    return np.random.default_rng(seed)


# --- aggregates -------------------------------------------------------------


def test_iqm_hand_example() -> None:
    assert iqm(np.arange(1, 9)) == pytest.approx(4.5)  # mean of 3, 4, 5, 6


def test_iqm_ignores_one_huge_outlier() -> None:
    values = np.array([1, 2, 3, 4, 5, 6, 7, 1e9])
    assert iqm(values) == pytest.approx(4.5)
    assert np.mean(values) > 1e8


def test_iqm_along_axis() -> None:
    values = np.stack([np.arange(1, 9), np.arange(1, 9) * 10])
    np.testing.assert_allclose(iqm(values, axis=1), [4.5, 45.0])


def test_aggregates_hand_examples() -> None:
    scores = np.array([[0.0, 1.0], [2.0, 3.0], [4.0, 100.0]])
    assert AGGREGATES["mean"](scores) == pytest.approx(110.0 / 6)
    assert AGGREGATES["median"](scores) == pytest.approx(2.5)
    # 6 values, trim int(1.5) = 1 from each end -> mean of 1, 2, 3, 4
    assert AGGREGATES["iqm"](scores) == pytest.approx(2.5)


def test_optimality_gap_hand_example() -> None:
    scores = np.array([[0.2, 1.5], [0.8, 1.0]])
    # shortfalls below 1.0: 0.8, 0, 0.2, 0 -> mean 0.25; the 1.5 earns nothing
    assert AGGREGATES["optimality_gap"](scores) == pytest.approx(0.25)
    assert AGGREGATES["optimality_gap"](scores, threshold=2.0) == pytest.approx((1.8 + 0.5 + 1.2 + 1.0) / 4)


# --- stratified bootstrap -----------------------------------------------------


def test_bootstrap_ci_covers_true_mean_about_95_percent() -> None:
    rng = _rng(1)
    true_mean = 3.0
    covered = 0
    n_experiments = 200
    for _ in range(n_experiments):
        sample = rng.normal(true_mean, 2.0, size=20)
        ci = stratified_bootstrap_ci(sample, "mean", rng=rng, reps=2000)
        covered += ci.low <= true_mean <= ci.high
    assert 0.88 <= covered / n_experiments <= 0.99


def test_bootstrap_ci_contains_point_and_reports_confidence() -> None:
    sample = _rng(2).normal(size=(10, 3))
    ci = stratified_bootstrap_ci(sample, "iqm", rng=_rng(3), reps=2000, confidence=0.9)
    assert ci.point == pytest.approx(iqm(sample))
    assert ci.low < ci.point < ci.high
    assert ci.confidence == 0.9


def test_bootstrap_ci_narrows_with_more_runs() -> None:
    data_rng = _rng(4)
    small = stratified_bootstrap_ci(data_rng.normal(size=10), "mean", rng=_rng(5), reps=2000)
    large = stratified_bootstrap_ci(data_rng.normal(size=1000), "mean", rng=_rng(5), reps=2000)
    # width scales like 1 / sqrt(n): expect roughly a factor of 10
    assert large.high - large.low < (small.high - small.low) / 3


@pytest.mark.parametrize(("confidence", "z"), [(0.95, 1.960), (0.8, 1.282)])
def test_bootstrap_ci_width_matches_normal_theory(confidence: float, z: float) -> None:
    sample = _rng(35).normal(size=2000)
    ci = stratified_bootstrap_ci(sample, "mean", rng=_rng(36), reps=5000, confidence=confidence)
    expected_width = 2 * z * sample.std() / np.sqrt(sample.size)
    assert ci.high - ci.low == pytest.approx(expected_width, rel=0.06)


@pytest.mark.parametrize("name", ["mean", "median", "iqm", "optimality_gap"])
def test_fast_path_matches_callable_path_exactly(name: str) -> None:
    scores = _rng(6).normal(size=(9, 5))
    fast = stratified_bootstrap_ci(scores, name, rng=_rng(7), reps=3000)
    slow = stratified_bootstrap_ci(scores, AGGREGATES[name], rng=_rng(7), reps=3000)
    assert fast == slow


def test_fast_path_matches_plain_numpy_callable() -> None:
    scores = _rng(8).normal(size=(9, 5))
    fast = stratified_bootstrap_ci(scores, "mean", rng=_rng(9), reps=3000)
    slow = stratified_bootstrap_ci(scores, np.mean, rng=_rng(9), reps=3000)
    assert fast.point == pytest.approx(slow.point, rel=1e-12)
    assert fast.low == pytest.approx(slow.low, rel=1e-12)
    assert fast.high == pytest.approx(slow.high, rel=1e-12)


def test_default_reps_on_small_table_is_fast_and_sane() -> None:
    scores = _rng(10).normal(5.0, 1.0, size=(9, 5))
    ci = stratified_bootstrap_ci(scores, "iqm", rng=_rng(11))  # 50k reps, chunked
    assert ci.low < 5.0 < ci.high


def test_callable_on_1d_input_sees_1d_samples() -> None:
    shapes: set[tuple[int, ...]] = set()

    def record(sample: np.ndarray) -> float:
        shapes.add(sample.shape)
        return float(sample.mean())

    stratified_bootstrap_ci(np.arange(6.0), record, rng=_rng(12), reps=50)
    assert shapes == {(6,)}


def test_resampling_never_mixes_task_columns() -> None:
    rng = _rng(13)
    scores = np.column_stack([rng.uniform(0, 1, size=8), rng.uniform(1000, 1001, size=8)])

    def gap_between_tasks(sample: np.ndarray) -> float:
        # positive only if column 1 holds nothing but task-1 values and vice versa
        return float(sample[:, 1].min() - sample[:, 0].max())

    ci = stratified_bootstrap_ci(scores, gap_between_tasks, rng=_rng(14), reps=2000)
    assert ci.low > 998


def test_resampling_varies_runs_within_a_task() -> None:
    scores = _rng(15).normal(size=(8, 2))
    ci = stratified_bootstrap_ci(scores, lambda s: float(s[:, 0].mean()), rng=_rng(16), reps=500)
    assert ci.high - ci.low > 0.1


def test_same_seed_gives_identical_intervals() -> None:
    scores = _rng(17).normal(size=(6, 4))
    first = stratified_bootstrap_ci(scores, "median", rng=_rng(18), reps=1000)
    again = stratified_bootstrap_ci(scores, "median", rng=_rng(18), reps=1000)
    other = stratified_bootstrap_ci(scores, "median", rng=_rng(19), reps=1000)
    assert first == again
    assert (first.low, first.high) != (other.low, other.high)

    x, y = scores, scores + 0.5
    assert probability_of_improvement(x, y, rng=_rng(20)) == probability_of_improvement(x, y, rng=_rng(20))


def test_small_chunks_give_the_same_interval_shape(monkeypatch: pytest.MonkeyPatch) -> None:
    scores = _rng(22).normal(size=(9, 5))
    whole = stratified_bootstrap_ci(scores, "mean", rng=_rng(23), reps=4000)
    monkeypatch.setattr(stats, "_CHUNK_ELEMENTS", 45 * 7)  # 7 reps per chunk, ragged tail
    chunked = stratified_bootstrap_ci(scores, "mean", rng=_rng(23), reps=4000)
    assert chunked.point == whole.point
    assert chunked.low == pytest.approx(whole.low, abs=0.05)
    assert chunked.high == pytest.approx(whole.high, abs=0.05)


# --- probability of improvement ----------------------------------------------


def test_poi_all_greater_is_one() -> None:
    rng = _rng(24)
    y = rng.normal(size=(5, 3))
    x = y.max() + 1 + rng.uniform(size=(7, 3))
    ci = probability_of_improvement(x, y, rng=_rng(25), reps=500)
    assert ci.point == 1.0
    assert ci.low == 1.0 and ci.high == 1.0


def test_poi_identical_distributions_near_half() -> None:
    rng = _rng(26)
    x, y = rng.normal(size=(50, 5)), rng.normal(size=(50, 5))
    ci = probability_of_improvement(x, y, rng=_rng(27))
    assert abs(ci.point - 0.5) < 0.05
    assert ci.low < 0.5 < ci.high


def test_poi_ties_count_half() -> None:
    x = np.full((4, 2), 3.0)
    ci = probability_of_improvement(x, x.copy()[:3], rng=_rng(28), reps=200)
    assert ci.point == 0.5 and ci.low == 0.5 and ci.high == 0.5


def test_poi_hand_example_with_ties() -> None:
    # pairs (x, y): 2>1, 2=2, 3>1, 3>2 -> (1 + 0.5 + 1 + 1) / 4
    ci = probability_of_improvement([2.0, 3.0], [1.0, 2.0], rng=_rng(29), reps=100)
    assert ci.point == pytest.approx(0.875)


def test_poi_lower_is_better_flips() -> None:
    rng = _rng(30)
    x, y = rng.normal(0.0, 1.0, size=(8, 3)), rng.normal(1.5, 1.0, size=(6, 3))
    higher = probability_of_improvement(x, y, rng=_rng(31), reps=500)
    lower = probability_of_improvement(x, y, rng=_rng(31), reps=500, higher_is_better=False)
    assert lower.point == pytest.approx(1.0 - higher.point)
    assert lower == probability_of_improvement(y, x, rng=_rng(31), reps=500)
    assert higher.point < 0.5 < lower.point


def test_poi_rejects_mismatched_tasks() -> None:
    with pytest.raises(ValueError, match="same tasks"):
        probability_of_improvement(np.zeros((3, 2)), np.zeros((3, 4)), rng=_rng())


# --- the decision rule's tests ----------------------------------------------------


def test_welch_test_matches_scipy_and_its_interval_matches_its_p_value() -> None:
    from scipy.stats import ttest_ind

    x, y = np.array([1.0, 2.0, 3.5]), np.array([0.0, 1.0, 0.5, 0.2])
    result = welch_test(x, y)
    reference = ttest_ind(x, y, equal_var=False, alternative="greater")
    assert result.p_holds == pytest.approx(reference.pvalue)
    assert result.p_fails == pytest.approx(1 - reference.pvalue)
    assert result.df == pytest.approx(reference.df)
    assert result.n == (3, 4) and result.effect.point == pytest.approx(x.mean() - y.mean())
    # The 95% interval's lower end is above 0 exactly when the one-sided p-value is below 0.025.
    shifted = welch_test(x + 1.6, y)
    assert (shifted.effect.low > 0) == (shifted.p_holds < 0.025)
    assert (welch_test(x + 1.0, y).effect.low > 0) == (welch_test(x + 1.0, y).p_holds < 0.025)


def test_one_sample_test_hand_example() -> None:
    # mean 2, sd 0.816 (ddof 1), n 4: 3 degrees of freedom, t_{0.975, 3} = 3.182
    result = one_sample_test([1.0, 2.0, 2.0, 3.0])
    values = np.array([1.0, 2.0, 2.0, 3.0])
    se = values.std(ddof=1) / 2
    assert result.effect.point == pytest.approx(2.0)
    assert result.effect.low == pytest.approx(2.0 - 3.1824463 * se, rel=1e-6)
    assert result.df == 3 and result.n == (4,)
    assert result.p_holds < 0.025 < result.p_fails


def test_zero_spread_decides_on_the_sign_alone() -> None:
    assert one_sample_test([0.5, 0.5, 0.5]).p_holds == 0.0
    assert one_sample_test([-0.5, -0.5, -0.5]).p_fails == 0.0
    tie = welch_test([1.0, 1.0, 1.0], [1.0, 1.0, 1.0])
    assert tie.p_holds == tie.p_fails == 1.0


def test_tests_refuse_lost_seeds_left_in() -> None:
    with pytest.raises(ValueError, match="non-finite"):
        welch_test([1.0, np.nan, 2.0], [1.0, 2.0, 3.0])
    with pytest.raises(ValueError, match="at least 2 seeds"):
        one_sample_test([1.0])


def test_holm_hand_example() -> None:
    # sorted 0.01, 0.03, 0.04 -> 3 * 0.01, max(0.03, 2 * 0.03), max(0.06, 1 * 0.04)
    np.testing.assert_allclose(holm_adjust([0.01, 0.04, 0.03]), [0.03, 0.06, 0.06])
    np.testing.assert_allclose(holm_adjust([0.5, 0.9]), [1.0, 1.0])


# --- input errors -----------------------------------------------------------------


def test_nan_scores_raise_with_count() -> None:
    scores = np.ones((4, 2))
    scores[0, 0] = scores[2, 1] = np.nan
    with pytest.raises(ValueError, match=r"scores contains 2 NaN"):
        stratified_bootstrap_ci(scores, "mean", rng=_rng())
    with pytest.raises(ValueError, match=r"y contains 2 NaN"):
        probability_of_improvement(np.ones((4, 2)), scores, rng=_rng())


def test_single_run_raises() -> None:
    with pytest.raises(ValueError, match=r"at least 2 runs.*got 1"):
        stratified_bootstrap_ci(np.ones((1, 3)), "mean", rng=_rng())
    with pytest.raises(ValueError, match=r"x needs at least 2 runs"):
        probability_of_improvement([1.0], [1.0, 2.0], rng=_rng())


def test_unknown_statistic_and_bad_arguments_raise() -> None:
    with pytest.raises(ValueError, match="unknown statistic 'mode'"):
        stratified_bootstrap_ci(np.ones(4), "mode", rng=_rng())
    with pytest.raises(ValueError, match="confidence"):
        stratified_bootstrap_ci(np.ones(4), "mean", rng=_rng(), confidence=95)
    with pytest.raises(ValueError, match="reps"):
        stratified_bootstrap_ci(np.ones(4), "mean", rng=_rng(), reps=0)
    with pytest.raises(ValueError, match="shape"):
        stratified_bootstrap_ci(np.ones((2, 2, 2)), "mean", rng=_rng())
