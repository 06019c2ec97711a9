"""The decision rule of claims, and robust aggregates and bootstrap intervals for replication reports.

Built on numpy and scipy only, so the replication suite never pulls in matplotlib through rliable.

**Decision rule.** A check is a one-sided t-test at level ``ALPHA`` = 0.025 (the side of a 95% two-sided
t-interval): Welch's test for two independent arms, the one-sample test on per-seed differences when both
operands come from the same runs, the one-sample test against a bound for thresholds. Seeds are the unit: a
check over several tasks averages each seed's tasks first (every task weighs the same). Below ``MIN_SEEDS``
observed seeds in an arm a check is "too few seeds", whatever its data. Why this rule and not another:

* the percentile bootstrap's interval is too narrow at 2-9 seeds (n resamples of n values understate the
  spread and have no t tails): with no true effect it said "reproduced" 18% / 11% / 7% of the time at
  2 / 3 / 5 seeds per arm unpaired, and 25% / 13% / 10% paired, against a nominal 2.5%;
* an exact permutation test is exact under exchangeability but coarse at these counts: 3 against 3 seeds have
  C(6, 3) = 20 splits, so its smallest one-sided p-value is 1/20 = 0.05 and it could never decide at 0.025;
  2 against 2 have 6 splits, 5 paired seeds 2^5 = 32 sign flips (smallest p 0.031);
* the t-test is exact for normal seeds and, when both arms have the same distribution (the null it guards),
  its statistic is symmetric, so its false-positive rate stays at or below nominal for skewed seeds too.
  ``tests/test_decision_rule.py`` measures it at every seed count the specs use.

At 2 seeds a t-interval has one degree of freedom (critical value 12.7): no power, and calibration that leans
entirely on two values being normal; hence ``MIN_SEEDS`` = 3.

Scores of the bootstrap helpers are laid out as ``(runs, tasks)``; a 1-D array is one task.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal

import numpy as np
import numpy.typing as npt
from scipy import stats as scipy_stats
from scipy.stats import rankdata, trim_mean

Verdict = Literal["reproduced", "not reproduced", "inconclusive", "too few seeds", "not evaluated"]

ALPHA = 0.025  # one-sided, per test: the side of a 95% two-sided interval
MIN_SEEDS = 3  # observed seeds per arm below which a check is not decided

Statistic = str | Callable[[np.ndarray], float]

# Upper bound on resampled values held at once (about 32 MiB of float64 plus
# as much again in indices), so 50k reps never materialise in one block.
_CHUNK_ELEMENTS = 1 << 22


def iqm(values: npt.ArrayLike, axis: int | None = None) -> float | np.ndarray:
    """Interquartile mean: the mean of the middle 50% of values.

    As robust to outlier runs as the median, but it averages half the data,
    so it is much less noisy than the median when there are few seeds.
    """
    result = trim_mean(np.asarray(values, dtype=float), 0.25, axis=axis)  # pyright: ignore[reportArgumentType]  (SciPy takes axis=None: all values; its stub says int)
    return float(result) if np.ndim(result) == 0 else result


def _optimality_gap_last(flat: np.ndarray, threshold: float = 1.0) -> np.ndarray:
    return np.mean(np.maximum(threshold - flat, 0.0), axis=-1)


def optimality_gap(scores: npt.ArrayLike, threshold: float = 1.0) -> float:
    """Mean shortfall below ``threshold``; overshooting it earns nothing.

    Reports how far runs stay from "good enough" without letting a few
    runs far above the threshold hide many that fall short.
    """
    flat = np.ravel(np.asarray(scores, dtype=float))
    return float(_optimality_gap_last(flat, threshold))


# Each reducer collapses the last axis.  Bootstrap batches are flattened to
# (reps, runs * tasks), so one reducer serves both the single-sample
# aggregates below and the vectorised fast path, and the two agree exactly.
_REDUCERS: dict[str, Callable[[np.ndarray], np.ndarray]] = {
    "mean": lambda flat: np.mean(flat, axis=-1),
    "median": lambda flat: np.median(flat, axis=-1),
    "iqm": lambda flat: trim_mean(flat, 0.25, axis=-1),
    "optimality_gap": _optimality_gap_last,
}


def _aggregate(reducer: Callable[[np.ndarray], np.ndarray]) -> Callable[[npt.ArrayLike], float]:
    """Lift a last-axis reducer to an aggregate over every run of every task."""

    def aggregate(scores: npt.ArrayLike) -> float:
        return float(reducer(np.ravel(np.asarray(scores, dtype=float))))

    return aggregate


AGGREGATES: dict[str, Callable[..., float]] = {
    "mean": _aggregate(_REDUCERS["mean"]),
    "median": _aggregate(_REDUCERS["median"]),
    "iqm": _aggregate(_REDUCERS["iqm"]),
    "optimality_gap": optimality_gap,
}


@dataclass(frozen=True)
class Interval:
    """A point estimate with its percentile bootstrap interval."""

    point: float
    low: float
    high: float
    confidence: float

    def __post_init__(self) -> None:
        # NaN fails this too, which is what we want: a NaN bound would make
        # every verdict silently "inconclusive".
        if not self.low <= self.high:
            raise ValueError(f"interval bounds out of order: low={self.low}, high={self.high}")
        if not 0.0 < self.confidence < 1.0:
            raise ValueError(f"confidence must be in (0, 1); got {self.confidence}")


def _as_scores(values: npt.ArrayLike, name: str) -> np.ndarray:
    """Validate ``values`` and return them as a (runs, tasks) float array."""
    scores = np.asarray(values, dtype=float)
    if scores.ndim == 1:
        scores = scores[:, None]
    if scores.ndim != 2:
        raise ValueError(f"{name} must be 1-D (runs) or 2-D (runs, tasks); got shape {scores.shape}")
    if scores.shape[1] == 0:
        raise ValueError(f"{name} has no tasks (shape {scores.shape})")
    n_nan = int(np.isnan(scores).sum())
    if n_nan:
        raise ValueError(
            f"{name} contains {n_nan} NaN value(s) out of {scores.size}; "
            "drop or impute failed runs explicitly before computing statistics"
        )
    if scores.shape[0] < 2:
        raise ValueError(f"{name} needs at least 2 runs per task to bootstrap; got {scores.shape[0]}")
    return scores


def _same_tasks(x: np.ndarray, y: np.ndarray) -> None:
    if x.shape[1] != y.shape[1]:
        raise ValueError(f"x and y must cover the same tasks; got {x.shape[1]} and {y.shape[1]} task columns")


def _check_bootstrap(reps: int, confidence: float) -> None:
    if reps < 1:
        raise ValueError(f"reps must be at least 1; got {reps}")
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence must be in (0, 1); got {confidence}")


def _batched(statistic: Statistic, one_dim: bool) -> Callable[[np.ndarray], np.ndarray]:
    """Map a (reps, runs, tasks) batch to one statistic value per rep.

    A named aggregate runs vectorised over the whole batch; a callable is
    applied per rep and sees samples shaped like the caller's input.
    """
    if isinstance(statistic, str):
        try:
            reducer = _REDUCERS[statistic]
        except KeyError:
            raise ValueError(
                f"unknown statistic {statistic!r}; expected one of {sorted(_REDUCERS)} or a callable"
            ) from None
        return lambda batch: reducer(batch.reshape(len(batch), -1))

    def per_rep(batch: np.ndarray) -> np.ndarray:
        samples = batch[..., 0] if one_dim else batch
        return np.fromiter((statistic(sample) for sample in samples), dtype=float, count=len(batch))

    return per_rep


def _chunk_sizes(reps: int, elements_per_rep: int) -> list[int]:
    """Split ``reps`` so that each chunk holds at most ``_CHUNK_ELEMENTS`` values."""
    chunk = max(1, _CHUNK_ELEMENTS // elements_per_rep)
    return [min(chunk, reps - start) for start in range(0, reps, chunk)]


def _resample(scores: np.ndarray, rng: np.random.Generator, size: int) -> np.ndarray:
    """Draw ``size`` stratified bootstrap samples, shaped (size, runs, tasks).

    Runs are resampled with replacement within each task column and never
    across columns, so every sample keeps each task's own score scale.
    """
    runs, tasks = scores.shape
    rows = rng.integers(0, runs, size=(size, runs, tasks))
    return scores[rows, np.arange(tasks)]


def _percentile_interval(point: float, samples: np.ndarray, confidence: float) -> Interval:
    tail = (1.0 - confidence) / 2.0
    low, high = np.quantile(samples, [tail, 1.0 - tail])
    return Interval(point=float(point), low=float(low), high=float(high), confidence=confidence)


def stratified_bootstrap_ci(
    scores: npt.ArrayLike,
    statistic: Statistic,
    *,
    rng: np.random.Generator,
    reps: int = 50_000,
    confidence: float = 0.95,
) -> Interval:
    """Percentile bootstrap interval for ``statistic`` of ``scores``.

    ``statistic`` is a name from ``AGGREGATES`` (vectorised over all reps)
    or a callable on one sample.  Both paths draw identical resamples from
    the same ``rng`` state, so they agree up to floating-point rounding.
    """
    _check_bootstrap(reps, confidence)
    scores_2d = _as_scores(scores, "scores")
    evaluate = _batched(statistic, one_dim=np.ndim(scores) == 1)
    point = evaluate(scores_2d[None])[0]
    samples = np.concatenate([evaluate(_resample(scores_2d, rng, size)) for size in _chunk_sizes(reps, scores_2d.size)])
    return _percentile_interval(point, samples, confidence)


def _prob_greater(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """P(X > Y) + P(X == Y) / 2 per task, for batches shaped (..., runs, tasks).

    Computed as the Mann-Whitney U statistic from mid-ranks, divided by
    n * m: O(n log n) per task rather than comparing every pair.
    """
    n_x, n_y = x.shape[-2], y.shape[-2]
    ranks = rankdata(np.concatenate([x, y], axis=-2), axis=-2)
    u = ranks[..., :n_x, :].sum(axis=-2) - n_x * (n_x + 1) / 2.0
    return u / (n_x * n_y)


def probability_of_improvement(
    x: npt.ArrayLike,
    y: npt.ArrayLike,
    *,
    rng: np.random.Generator,
    reps: int = 2_000,
    confidence: float = 0.95,
    higher_is_better: bool = True,
) -> Interval:
    """Probability that a run of X beats a run of Y, averaged over tasks.

    Ties count one half.  Unlike a difference in means this ignores the
    size of improvements, so one lucky seed cannot dominate it.  Runs of x
    and y are bootstrapped independently within each task.
    """
    _check_bootstrap(reps, confidence)
    x_2d, y_2d = _as_scores(x, "x"), _as_scores(y, "y")
    _same_tasks(x_2d, y_2d)
    if not higher_is_better:
        x_2d, y_2d = y_2d, x_2d
    point = float(np.mean(_prob_greater(x_2d, y_2d)))
    samples = np.concatenate(
        [
            _prob_greater(_resample(x_2d, rng, size), _resample(y_2d, rng, size)).mean(axis=-1)
            for size in _chunk_sizes(reps, x_2d.size + y_2d.size)
        ]
    )
    return _percentile_interval(point, samples, confidence)


@dataclass(frozen=True)
class TestResult:
    """A one-sided test of "effect > 0": the effect with its t-interval, and a p-value for each side.

    ``p_holds`` is small when the data say the effect is positive (the claim holds), ``p_fails`` when they say
    it is negative (the claim fails); ``n`` is the number of seeds in each arm.
    """

    effect: Interval
    p_holds: float
    p_fails: float
    n: tuple[int, ...]
    df: float


def t_parts(x: np.ndarray, y: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(effect, standard error, degrees of freedom) along the last axis: Student's one-sample t-test of x when
    ``y`` is None, Welch's test of x - y otherwise (Welch-Satterthwaite degrees of freedom; infinite when every
    seed has the same value). Vectorised, so the simulations in the tests run the rule itself."""
    if y is None:
        n = x.shape[-1]
        return x.mean(axis=-1), x.std(axis=-1, ddof=1) / np.sqrt(n), np.full(x.shape[:-1], n - 1.0)
    var_x, var_y = x.var(axis=-1, ddof=1) / x.shape[-1], y.var(axis=-1, ddof=1) / y.shape[-1]
    total = var_x + var_y
    with np.errstate(invalid="ignore", divide="ignore"):
        df = total**2 / (var_x**2 / (x.shape[-1] - 1) + var_y**2 / (y.shape[-1] - 1))
    return x.mean(axis=-1) - y.mean(axis=-1), np.sqrt(total), np.where(total > 0, df, np.inf)


def p_values(effect: np.ndarray, standard_error: np.ndarray, df: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """One-sided p-values (effect > 0, effect < 0) of t = effect / standard error. With no spread at all the sign
    of the effect is certain: p = 0 on its side, 1 on the other, 1 on both for an exact tie."""
    with np.errstate(invalid="ignore", divide="ignore"):
        statistic = effect / standard_error
    spread = standard_error > 0
    p_holds = np.where(spread, scipy_stats.t.sf(np.where(spread, statistic, 0.0), df), np.where(effect > 0, 0.0, 1.0))
    p_fails = np.where(spread, scipy_stats.t.cdf(np.where(spread, statistic, 0.0), df), np.where(effect < 0, 0.0, 1.0))
    return p_holds, p_fails


def _t_result(point: float, standard_error: float, df: float, n: tuple[int, ...], confidence: float) -> TestResult:
    if not np.isfinite(point):
        raise ValueError(f"the effect is not finite ({point}); lost seeds must be handled before testing")
    p_holds, p_fails = p_values(np.asarray(point), np.asarray(standard_error), np.asarray(df))
    half_width = scipy_stats.t.ppf(0.5 + confidence / 2.0, df) * standard_error if standard_error > 0 else 0.0
    return TestResult(
        Interval(float(point), float(point - half_width), float(point + half_width), confidence),
        p_holds=float(p_holds),
        p_fails=float(p_fails),
        n=n,
        df=float(df),
    )


def _as_seeds(values: npt.ArrayLike, name: str) -> np.ndarray:
    array = np.asarray(values, dtype=float)
    if array.ndim != 1:
        raise ValueError(f"{name} must be one value per seed (1-D); got shape {array.shape}")
    if array.size < 2:
        raise ValueError(f"{name} needs at least 2 seeds for a t-test; got {array.size}")
    if not np.all(np.isfinite(array)):
        raise ValueError(f"{name} contains non-finite values; count lost seeds explicitly before testing")
    return array


def one_sample_test(values: npt.ArrayLike, *, confidence: float = 0.95) -> TestResult:
    """Student's one-sample t-test of mean(values) > 0: a threshold (values minus the bound) or a paired
    comparison (per-seed differences)."""
    x = _as_seeds(values, "values")
    point, standard_error, df = (float(part) for part in t_parts(x))
    return _t_result(point, standard_error, df, (x.size,), confidence)


def welch_test(x: npt.ArrayLike, y: npt.ArrayLike, *, confidence: float = 0.95) -> TestResult:
    """Welch's t-test of mean(x) - mean(y) > 0 for independent arms (unequal variances allowed)."""
    x, y = _as_seeds(x, "x"), _as_seeds(y, "y")
    point, standard_error, df = (float(part) for part in t_parts(x, y))
    return _t_result(point, standard_error, df, (x.size, y.size), confidence)


def holm_adjust(p_values: npt.ArrayLike) -> np.ndarray:
    """Holm's step-down adjusted p-values: rejecting every adjusted p <= alpha controls the family-wise error
    rate at alpha under any dependence between the tests."""
    p = np.asarray(p_values, dtype=float)
    order = np.argsort(p)
    factors = len(p) - np.arange(len(p))
    adjusted_sorted = np.minimum(1.0, np.maximum.accumulate(p[order] * factors))
    adjusted = np.empty_like(p)
    adjusted[order] = adjusted_sorted
    return adjusted


def mean_interval(values: npt.ArrayLike, confidence: float = 0.95) -> Interval:
    """The t-interval of the mean over seeds (the interval the decision rule uses), for tables and curves."""
    return one_sample_test(values, confidence=confidence).effect
