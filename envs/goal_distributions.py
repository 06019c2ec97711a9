"""DisCo RL's goal distributions over states (thesis §5.1, Eqs. 5.1-5.6, App. E.1.4), batched in numpy.

A DisCo task's reward for a state s under a goal distribution with parameters ω is r(s; ω) = log p_g(s; ω) (Eq. 5.1),
so a task variant and a method compute it from the same code, from the context in the observation:

* **Gaussian**, ω = (μ, Σ): r(s; ω) = −½ (s − μ)ᵀ P (s − μ) with P the *processed* precision of App. E.1.4.2
  (:func:`fit_gaussian`): noise of the given std added to the examples, the MLE mean and covariance, Σ's condition
  number capped at 100 by adding a multiple of the identity, P = Σ⁻¹ scaled to a largest absolute entry of 1, and
  entries below 0.25 in absolute value set to 0 (ε of §5.1). The thresholding is what lets the reward ignore
  dimensions the examples do not constrain; P need not stay positive definite, and the constant and log-determinant
  of a log-density are dropped, as the thesis's reward drops them.
* **GMM**, ω = (weights, means, covariances): the exact log-likelihood of the mixture, fitted by EM
  (:func:`fit_gmm`, Eq. 5.3's MLE), each component's covariance kept at condition number <= 100 as above.
* **Conditional Gaussian** (Conditional DisCo, Eqs. 5.5, 5.6, E.1): a joint Gaussian fitted to example pairs
  (s, s_f) and conditioned on s_f in closed form (:meth:`JointGaussian.condition`); noisy examples (Table E.2) keep
  its covariance positive definite.

Every function checks its input and names what is wrong: examples with NaN or of the wrong dimension, a covariance
that is not symmetric positive definite, mixture weights that are not a distribution.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

MAX_CONDITION = 100.0  # App. E.1.4.2: cond(Σ) <= 100
PRECISION_THRESHOLD = 0.25  # App. E.1.4.2 and §5.1's ε: |P_ij| < 0.25 (after scaling to max 1) set to 0
_LOG_2PI = float(np.log(2.0 * np.pi))


def _examples(examples: np.ndarray, dim: int | None = None, what: str = "examples") -> np.ndarray:
    examples = np.asarray(examples, dtype=np.float64)
    if examples.ndim != 2 or len(examples) < 2 or (dim is not None and examples.shape[1] != dim):
        wanted = f"(K, {dim})" if dim is not None else "(K, d)"
        raise ValueError(f"{what} must have shape {wanted} with K >= 2, got {examples.shape}")
    if not np.all(np.isfinite(examples)):
        raise ValueError(
            f"{what} contain NaN or infinite values (rows {np.flatnonzero(~np.isfinite(examples).all(1))})"
        )
    return examples


def check_covariance(covariance: np.ndarray, what: str = "covariance") -> np.ndarray:
    """``covariance`` as a float array, or a ValueError unless it is square, symmetric and positive definite."""
    covariance = np.asarray(covariance, dtype=np.float64)
    if covariance.ndim != 2 or covariance.shape[0] != covariance.shape[1]:
        raise ValueError(f"{what} must be a square matrix, got shape {covariance.shape}")
    if not np.all(np.isfinite(covariance)) or not np.allclose(covariance, covariance.T, atol=1e-9):
        raise ValueError(f"{what} must be finite and symmetric")
    smallest = float(np.linalg.eigvalsh(covariance)[0])
    if smallest <= 0.0:
        raise ValueError(f"{what} is not positive definite: its smallest eigenvalue is {smallest:.3g}")
    return covariance


def capped_condition(covariance: np.ndarray, max_condition: float = MAX_CONDITION) -> np.ndarray:
    """Σ + cI with the smallest c >= 0 that brings its condition number to at most ``max_condition``."""
    eigenvalues = np.linalg.eigvalsh(covariance)
    largest, smallest = float(eigenvalues[-1]), float(eigenvalues[0])
    if largest <= 0.0:
        raise ValueError(f"covariance has no positive eigenvalue (largest {largest:.3g})")
    shift = max(0.0, (largest - max_condition * smallest) / (max_condition - 1.0))
    return covariance + shift * np.eye(len(covariance))


@dataclass(frozen=True)
class GaussianGoal:
    """DisCo's Gaussian goal distribution: the reward −½ (s − μ)ᵀ P (s − μ) (module docstring)."""

    mean: np.ndarray
    precision: np.ndarray

    def log_likelihood(self, states: np.ndarray) -> np.ndarray:
        """r(s; ω) for states of shape (..., d), batched over the leading axes."""
        states = np.asarray(states, dtype=np.float64)
        if states.shape[-1:] != self.mean.shape:
            raise ValueError(f"states have {states.shape[-1:]} dimensions, the distribution {len(self.mean)}")
        offsets = states - self.mean
        return -0.5 * np.einsum("...i,ij,...j->...", offsets, self.precision, offsets)


def fit_gaussian(
    examples: np.ndarray,
    noise_std: float,
    rng: np.random.Generator,
    *,
    max_condition: float = MAX_CONDITION,
    threshold: float = PRECISION_THRESHOLD,
) -> GaussianGoal:
    """App. E.1.4.2's seven steps on K example states (K, d): noise, MLE fit, condition cap, inverse, scaling to a
    largest absolute entry of 1, thresholding below ``threshold``."""
    examples = _examples(examples)
    if not noise_std >= 0.0 or not max_condition > 1.0 or not 0.0 <= threshold < 1.0:
        raise ValueError(
            f"need noise_std >= 0, max_condition > 1 and threshold in [0, 1), got {noise_std}, {max_condition}, "
            f"{threshold}"
        )
    noisy = examples + rng.normal(0.0, noise_std, size=examples.shape)
    covariance = np.cov(noisy, rowvar=False, bias=True)
    return GaussianGoal(noisy.mean(axis=0), processed_precision(covariance, max_condition, threshold))


def processed_precision(
    covariance: np.ndarray, max_condition: float = MAX_CONDITION, threshold: float = PRECISION_THRESHOLD
) -> np.ndarray:
    """Steps 3-6 of App. E.1.4.2 on a fitted covariance: the condition cap, the inverse, scaling to a largest absolute
    entry of 1 and zeroing the entries below ``threshold`` (symmetric)."""
    precision = np.linalg.inv(capped_condition(covariance, max_condition))
    precision = precision / np.abs(precision).max()
    precision[np.abs(precision) < threshold] = 0.0
    return (precision + precision.T) / 2


def gaussian_log_density(states: np.ndarray, mean: np.ndarray, covariance: np.ndarray) -> np.ndarray:
    """log N(s; mean, covariance), batched over the leading axes of ``states``."""
    factor = np.linalg.cholesky(covariance)
    offsets = np.asarray(states, dtype=np.float64) - mean
    solved = np.linalg.solve(factor, offsets.reshape(-1, len(mean)).T).T.reshape(offsets.shape)
    log_det = 2.0 * np.log(np.diag(factor)).sum()
    return -0.5 * (np.sum(solved**2, axis=-1) + log_det + len(mean) * _LOG_2PI)


@dataclass(frozen=True)
class GMMGoal:
    """A Gaussian mixture goal distribution: weights (M,), means (M, d), covariances (M, d, d)."""

    weights: np.ndarray
    means: np.ndarray
    covariances: np.ndarray

    def __post_init__(self) -> None:
        weights = np.asarray(self.weights, dtype=np.float64)
        if weights.ndim != 1 or np.any(weights < 0) or not np.isclose(weights.sum(), 1.0, atol=1e-6):
            raise ValueError(
                f"GMM weights must be non-negative and sum to 1, got {weights.tolist()} (sum {weights.sum():.6g})"
            )
        means, covariances = np.asarray(self.means, np.float64), np.asarray(self.covariances, np.float64)
        if means.shape[0] != len(weights) or covariances.shape != (len(weights), means.shape[1], means.shape[1]):
            raise ValueError(
                f"a GMM of {len(weights)} modes needs means (M, d) and covariances (M, d, d), got {means.shape} and "
                f"{covariances.shape}"
            )
        for mode, covariance in enumerate(covariances):
            check_covariance(covariance, f"GMM mode {mode}'s covariance")

    def log_likelihood(self, states: np.ndarray) -> np.ndarray:
        """log Σ_m w_m N(s; μ_m, Σ_m), batched over the leading axes of ``states`` (log-sum-exp)."""
        with np.errstate(divide="ignore"):
            logs = np.stack(
                [
                    np.log(weight) + gaussian_log_density(states, mean, covariance)
                    for weight, mean, covariance in zip(self.weights, self.means, self.covariances)
                ]
            )
        top = logs.max(axis=0)
        return top + np.log(np.exp(logs - top).sum(axis=0))


def fit_gmm(
    examples: np.ndarray,
    modes: int,
    rng: np.random.Generator,
    *,
    iterations: int = 100,
    restarts: int = 10,
    max_condition: float = MAX_CONDITION,
) -> GMMGoal:
    """EM for a ``modes``-component GMM on the examples (Eq. 5.3's MLE): ``restarts`` runs from k-means++ seeds drawn
    with ``rng``, the one of highest likelihood kept (the modes may differ in a few of many dimensions: Flat World's
    object 0 among 8 free coordinates); each covariance is kept at condition number <= ``max_condition``."""
    examples = _examples(examples)
    if modes < 1 or len(examples) < modes or iterations < 1 or restarts < 1:
        raise ValueError(
            f"need 1 <= modes <= K examples, iterations >= 1 and restarts >= 1, got {modes}, {len(examples)}, "
            f"{iterations}, {restarts}"
        )
    fits = [_em(examples, modes, rng, iterations, max_condition) for _ in range(restarts)]
    return max(fits, key=lambda fit: float(fit.log_likelihood(examples).sum()))


def _em(examples: np.ndarray, modes: int, rng: np.random.Generator, iterations: int, max_condition: float) -> GMMGoal:
    centres = [examples[rng.integers(len(examples))]]
    while len(centres) < modes:  # k-means++: the next seed far from those chosen
        gaps = np.min([np.sum((examples - centre) ** 2, axis=1) for centre in centres], axis=0)
        centres.append(examples[rng.choice(len(examples), p=gaps / gaps.sum())])
    ridge = 1e-9 * np.eye(examples.shape[1])
    spread = capped_condition(np.cov(examples, rowvar=False, bias=True) + ridge, max_condition)
    means, covariances = np.array(centres), np.repeat(spread[None], modes, axis=0)
    weights = np.full(modes, 1.0 / modes)
    for _ in range(iterations):
        joint = np.stack(
            [np.log(w) + gaussian_log_density(examples, m, c) for w, m, c in zip(weights, means, covariances)]
        )
        top = joint.max(axis=0)
        responsibilities = np.exp(joint - (top + np.log(np.exp(joint - top).sum(axis=0))))  # (M, K)
        totals = responsibilities.sum(axis=1) + 1e-12
        weights = totals / totals.sum()
        means = responsibilities @ examples / totals[:, None]
        covariances = np.stack(
            [
                capped_condition((r[:, None] * (examples - m)).T @ (examples - m) / t + ridge, max_condition)
                for r, m, t in zip(responsibilities, means, totals)
            ]
        )
    return GMMGoal(weights, means, covariances)


@dataclass(frozen=True)
class JointGaussian:
    """A Gaussian over (s, s_f) pairs, conditioned on s_f in closed form (Conditional DisCo, Eqs. 5.5, 5.6)."""

    mean: np.ndarray  # (2d,): μ_s then μ_sf
    covariance: np.ndarray  # (2d, 2d)

    @classmethod
    def fit(cls, states: np.ndarray, final_states: np.ndarray) -> JointGaussian:
        """The MLE joint Gaussian of example pairs (s(k), s_f(k)), each (K, d). Its covariance is not capped: the
        coupling of s to s_f is what the conditional keeps (App. E.1.4.2's processing applies to the conditional)."""
        states = _examples(states, what="example states")
        final_states = _examples(final_states, states.shape[1], what="example final states")
        if len(final_states) != len(states):
            raise ValueError(f"need one final state per example state, got {len(final_states)} for {len(states)}")
        pairs = np.concatenate([states, final_states], axis=1)
        covariance = check_covariance(np.cov(pairs, rowvar=False, bias=True), "the example pairs' covariance")
        return cls(pairs.mean(axis=0), covariance)

    def condition(self, final_state: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(μ̄, Σ̄) of p(s | s_f): μ_s + Σ_ssf Σ_sfsf⁻¹ (s_f − μ_sf) and Σ_ss − Σ_ssf Σ_sfsf⁻¹ Σ_sfs; s_f may be batched
        (..., d), giving means (..., d) and one covariance (it does not depend on s_f)."""
        d = len(self.mean) // 2
        final_state = np.asarray(final_state, dtype=np.float64)
        if final_state.shape[-1] != d:
            raise ValueError(f"s_f must have {d} dimensions, got shape {final_state.shape}")
        cross, final = self.covariance[:d, d:], self.covariance[d:, d:]
        gain = np.linalg.solve(final, cross.T).T  # Σ_ssf Σ_sfsf⁻¹
        means = self.mean[:d] + (final_state - self.mean[d:]) @ gain.T
        return means, self.covariance[:d, :d] - gain @ cross.T


@dataclass(frozen=True)
class MixtureGoal:
    """A mixture goal distribution whose modes share one processed precision P (App. E.1.4.2):
    r(s) = log Σ_m w_m exp(−½ (s − μ_m)ᵀ P (s − μ_m)), the mixture of the Gaussian reward above (its constants and
    log-determinant dropped, as there). Weights (M,), means (M, d), precision (d, d)."""

    weights: np.ndarray
    means: np.ndarray
    precision: np.ndarray

    def __post_init__(self) -> None:
        weights = np.asarray(self.weights, dtype=np.float64)
        if weights.ndim != 1 or np.any(weights <= 0) or not np.isclose(weights.sum(), 1.0, atol=1e-6):
            raise ValueError(
                f"mixture weights must be positive and sum to 1, got {weights.tolist()} (sum {weights.sum():.6g})"
            )
        means, precision = np.asarray(self.means, np.float64), np.asarray(self.precision, np.float64)
        if means.shape[0] != len(weights) or means.ndim != 2 or precision.shape != (means.shape[1],) * 2:
            raise ValueError(
                f"a mixture of {len(weights)} modes needs means (M, d) and a precision (d, d), got {means.shape} and "
                f"{precision.shape}"
            )

    def log_likelihood(self, states: np.ndarray) -> np.ndarray:
        """r(s) for states of shape (..., d), batched over the leading axes (log-sum-exp over the modes)."""
        states = np.asarray(states, dtype=np.float64)
        if states.shape[-1:] != self.means.shape[1:]:
            raise ValueError(f"states have {states.shape[-1:]} dimensions, the distribution {self.means.shape[1]}")
        offsets = states[..., None, :] - self.means  # (..., M, d)
        logs = np.log(self.weights) - 0.5 * np.einsum("...mi,ij,...mj->...m", offsets, self.precision, offsets)
        top = logs.max(axis=-1)
        return top + np.log(np.exp(logs - top[..., None]).sum(axis=-1))


def fit_mixture(
    examples: np.ndarray,
    modes: np.ndarray,
    noise_std: float,
    rng: np.random.Generator,
    *,
    max_condition: float = MAX_CONDITION,
    threshold: float = PRECISION_THRESHOLD,
) -> MixtureGoal:
    """The labelled MLE of a mixture with a shared covariance on examples (K, d) whose modes are given, ``modes`` (K,)
    integers 0 .. M − 1: noise as in :func:`fit_gaussian`, each mode's mean its examples', the weights their shares,
    the pooled within-mode covariance processed as App. E.1.4.2 processes a Gaussian's. Pooling keeps the covariance
    of full rank where a mode's own few examples (7 or 8 in 10-D on Flat World) would not."""
    examples = _examples(examples)
    modes = np.asarray(modes)
    count = int(modes.max()) + 1 if modes.size else 0
    if modes.shape != (len(examples),) or modes.dtype.kind not in "iu" or modes.min() < 0:
        raise ValueError(f"modes must be one integer >= 0 per example, shape ({len(examples)},), got {modes.shape}")
    sizes = np.bincount(modes, minlength=count)
    if np.any(sizes < 2):
        raise ValueError(f"every mode 0 .. {count - 1} needs at least 2 examples, got {sizes.tolist()}")
    noisy = examples + rng.normal(0.0, noise_std, size=examples.shape)
    means = np.stack([noisy[modes == mode].mean(axis=0) for mode in range(count)])
    within = noisy - means[modes]
    covariance = within.T @ within / len(within)
    return MixtureGoal(sizes / sizes.sum(), means, processed_precision(covariance, max_condition, threshold))


@dataclass(frozen=True)
class ConditionalGoal:
    """One subtask's p(s | s_f) for Conditional DisCo's reward: μ̄(s_f) = μ_s + G (s_f − μ_sf) (Eq. E.1) and the
    conditional covariance Σ̄ processed into a precision P as App. E.1.4.2 processes a Gaussian's;
    r(s; s_f) = −½ (s − μ̄(s_f))ᵀ P (s − μ̄(s_f))."""

    state_mean: np.ndarray  # μ_s (d,)
    final_mean: np.ndarray  # μ_sf (d,)
    gain: np.ndarray  # G = Σ_ssf Σ_sfsf⁻¹ (d, d)
    precision: np.ndarray  # P (d, d)

    @classmethod
    def fit(
        cls,
        states: np.ndarray,
        final_states: np.ndarray,
        noise_std: float,
        rng: np.random.Generator,
        *,
        max_condition: float = MAX_CONDITION,
        threshold: float = PRECISION_THRESHOLD,
    ) -> ConditionalGoal:
        """Noise of std ``noise_std`` on the example pairs (Table E.2), the joint MLE (:class:`JointGaussian`), its
        conditional, and the conditional covariance processed."""
        states = _examples(states, what="example states")
        final_states = _examples(final_states, states.shape[1], what="example final states")
        joint = JointGaussian.fit(
            states + rng.normal(0.0, noise_std, size=states.shape),
            final_states + rng.normal(0.0, noise_std, size=final_states.shape),
        )
        d = states.shape[1]
        gain = np.linalg.solve(joint.covariance[d:, d:], joint.covariance[:d, d:].T).T
        _, covariance = joint.condition(joint.mean[d:])
        return cls(joint.mean[:d], joint.mean[d:], gain, processed_precision(covariance, max_condition, threshold))

    def means(self, final_states: np.ndarray) -> np.ndarray:
        """μ̄(s_f) for final states (..., d)."""
        final_states = np.asarray(final_states, dtype=np.float64)
        if final_states.shape[-1:] != self.final_mean.shape:
            raise ValueError(f"s_f must have {len(self.final_mean)} dimensions, got shape {final_states.shape}")
        return self.state_mean + (final_states - self.final_mean) @ self.gain.T


def split_example_pairs(pairs: np.ndarray, subtasks: int, dim: int) -> list[tuple[np.ndarray, np.ndarray]]:
    """A stored example-pair set (M·K, 2·dim), subtask by subtask in equal blocks, as each subtask's (s, s_f) arrays."""
    pairs = np.asarray(pairs, dtype=np.float64)
    if subtasks < 1 or pairs.ndim != 2 or pairs.shape[1] != 2 * dim or len(pairs) % subtasks:
        raise ValueError(
            f"example pairs must be (subtasks · K, {2 * dim}) = an s and an s_f of {dim} dimensions per row, in "
            f"{subtasks} equal blocks; got shape {pairs.shape}"
        )
    return [(block[:, :dim], block[:, dim:]) for block in np.split(pairs, subtasks)]
