r"""Statistics for success rates and paired comparisons (SPEC 7). Pure functions, no state.

Wilson score interval (95 %: z = 1.959964):
    centre = (k + z^2/2) / (n + z^2),  half = z sqrt(k (n - k) / n + z^2 / 4) / (n + z^2)
McNemar on the discordant pairs b (A solved, B failed) and c (B solved, A failed):
    chi^2 = (|b - c| - 1)^2 / (b + c) with continuity correction, p = P(chi^2_1 > chi^2);
    exact: p = min(1, 2 P(Binom(b + c, 1/2) <= min(b, c))).
The paper's p-values are the corrected chi^2 form (6 discordant pairs -> 0.0412).
Paired bootstrap: resample episode indices with replacement, the mean of (A - B) per resample,
percentile 95 % CI; seeded, so the same inputs give the same interval.
"""

from __future__ import annotations

import math

import numpy as np


def _scipy_stats():
    """scipy.stats, imported on first use: it takes about a second to import, and the command line's
    parser (which names the robustness study's perturbations) imports this module for every command."""
    from scipy import stats

    return stats

Z95 = 1.959963984540054


def wilson(k: int, n: int, z: float = Z95) -> tuple[float, float]:
    if n <= 0:
        raise ValueError("wilson: n must be >= 1")
    if not 0 <= k <= n:
        raise ValueError(f"wilson: need 0 <= k <= n, got k={k}, n={n}")
    z2 = z * z
    centre = (k + z2 / 2) / (n + z2)
    half = z * math.sqrt(k * (n - k) / n + z2 / 4) / (n + z2)
    return max(0.0, centre - half), min(1.0, centre + half)


def discordant(a: np.ndarray, b: np.ndarray) -> tuple[int, int]:
    """(A solved & B failed, B solved & A failed) over paired episodes."""
    a, b = np.asarray(a, bool), np.asarray(b, bool)
    if a.shape != b.shape:
        raise ValueError(f"paired outcomes must have the same length, got {a.shape} and {b.shape}")
    return int((a & ~b).sum()), int((~a & b).sum())


def mcnemar(b: int, c: int, exact: bool = False, correction: bool = True) -> float:
    """Two-sided p-value of McNemar's test from the discordant counts."""
    if b < 0 or c < 0:
        raise ValueError("mcnemar: counts must be >= 0")
    n = b + c
    if n == 0:
        return 1.0
    if exact:
        return float(min(1.0, 2.0 * _scipy_stats().binom.cdf(min(b, c), n, 0.5)))
    stat = (max(abs(b - c) - (1.0 if correction else 0.0), 0.0)) ** 2 / n
    return float(_scipy_stats().chi2.sf(stat, 1))


def paired_bootstrap(x: np.ndarray, y: np.ndarray, resamples: int = 10_000, seed: int = 0,
                     level: float = 0.95) -> tuple[float, float, float]:
    """Mean of x - y and its percentile bootstrap CI over paired samples (NaN pairs dropped)."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    if x.shape != y.shape:
        raise ValueError(f"paired samples must have the same length, got {x.shape} and {y.shape}")
    return bootstrap_mean(x - y, resamples, seed, level)  # a pair with a NaN side is NaN, and dropped there


def bootstrap_mean(x: np.ndarray, resamples: int = 10_000, seed: int = 0,
                   level: float = 0.95) -> tuple[float, float, float]:
    """Mean of x and its percentile bootstrap CI (non-finite values dropped; all NaN if none is left)."""
    x = np.asarray(x, float)
    x = x[np.isfinite(x)]
    if len(x) == 0:
        return float("nan"), float("nan"), float("nan")
    rng = np.random.default_rng(seed)
    means = x[rng.integers(0, len(x), (resamples, len(x)))].mean(axis=1)
    a = (1.0 - level) / 2
    lo, hi = np.quantile(means, [a, 1.0 - a])
    return float(x.mean()), float(lo), float(hi)


def mean_ci(x: np.ndarray, level: float = 0.95) -> tuple[float, float, float]:
    """Mean and Student-t CI of the mean (Table 5's 'CI for mean arrival time')."""
    x = np.asarray(x, float)
    x = x[np.isfinite(x)]
    if len(x) < 2:
        m = float(x.mean()) if len(x) else float("nan")
        return m, float("nan"), float("nan")
    m, se = float(x.mean()), float(x.std(ddof=1) / math.sqrt(len(x)))
    h = float(_scipy_stats().t.ppf(0.5 + level / 2, len(x) - 1)) * se
    return m, m - h, m + h


# --------------------------------------------------------------- across seeds (rliable's methodology)
def iqm(x) -> float:
    """Interquartile mean: the mean of the middle 50 % (25 % trimmed from each end, as
    ``scipy.stats.trim_mean(x, 0.25)`` and rliable's ``aggregate_iqm``); NaN values dropped."""
    x = np.asarray(x, float).ravel()
    x = x[np.isfinite(x)]
    return float(_scipy_stats().trim_mean(x, 0.25)) if len(x) else float("nan")


def iqm_rows(X) -> np.ndarray:
    """:func:`iqm` of every row of X (rows of finite values, all one length), in one call: a bootstrap's
    10,000 resamples at once, not one by one (each row's partition and mean are the ones :func:`iqm`
    takes, so the values are its, to the bit)."""
    X = np.asarray(X, float)
    return np.asarray(_scipy_stats().trim_mean(X, 0.25, axis=1), float)


def stratified_bootstrap(scores, statistic=iqm, resamples: int = 10_000, seed: int = 0,
                         level: float = 0.95) -> tuple[float, float, float]:
    """statistic(scores) and its percentile CI under rliable's stratified bootstrap.

    ``scores``: (runs, tasks), one row per seed; each resample draws runs with replacement within
    every task (column) independently and applies ``statistic`` to the whole resampled matrix.
    With one task it is the ordinary bootstrap over seeds.
    """
    s = np.asarray(scores, float)
    if s.ndim == 1:
        s = s[:, None]
    runs, tasks = s.shape
    if runs == 0:
        return float("nan"), float("nan"), float("nan")
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, runs, (resamples, runs, tasks))
    boot = s[idx, np.arange(tasks)[None, None, :]]  # (resamples, runs, tasks)
    if statistic is iqm and np.isfinite(s).all():  # the same numbers, vectorised over the resamples
        vals = iqm_rows(boot.reshape(resamples, -1))
    else:
        vals = np.array([statistic(boot[b]) for b in range(resamples)])
    vals = vals[np.isfinite(vals)]
    if len(vals) == 0:
        return float(statistic(s)), float("nan"), float("nan")
    a = (1.0 - level) / 2
    lo, hi = np.quantile(vals, [a, 1.0 - a])
    return float(statistic(s)), float(lo), float(hi)


def probability_of_improvement(x, y, resamples: int = 10_000, seed: int = 0, level: float = 0.95,
                               higher_is_better: bool = True) -> tuple[float, float, float]:
    """P(X > Y) of rliable (Agarwal et al. 2021): the chance that a random run of X scores better
    than a random run of Y, ties counting a half (the Mann-Whitney U statistic over the runs' pairs),
    with its percentile CI under the stratified bootstrap (X's and Y's runs resampled apart).
    ``higher_is_better=False`` (arrival times) counts x < y as the improvement. NaN runs are dropped."""
    x, y = np.asarray(x, float).ravel(), np.asarray(y, float).ravel()
    x, y = x[np.isfinite(x)], y[np.isfinite(y)]
    if len(x) == 0 or len(y) == 0:
        return float("nan"), float("nan"), float("nan")
    sign = 1.0 if higher_is_better else -1.0

    def poi(a, b):  # (..., m) and (..., n) -> (...)
        d = sign * (a[..., :, None] - b[..., None, :])
        return ((d > 0) + 0.5 * (d == 0)).mean(axis=(-2, -1))

    rng = np.random.default_rng(seed)
    bx = x[rng.integers(0, len(x), (resamples, len(x)))]
    by = y[rng.integers(0, len(y), (resamples, len(y)))]
    vals = poi(bx, by)
    a = (1.0 - level) / 2
    lo, hi = np.quantile(vals, [a, 1.0 - a])
    return float(poi(x, y)), float(lo), float(hi)


def performance_profile(values, taus, higher_is_better: bool = True) -> np.ndarray:
    """Fraction of ``values`` better than each threshold tau (> tau, or <= tau when lower is
    better, e.g. arrival times with a failure as +inf); NaN values count as failures."""
    v = np.asarray(values, float).ravel()
    v = np.where(np.isnan(v), -np.inf if higher_is_better else np.inf, v)
    t = np.asarray(taus, float)[:, None]
    return ((v[None, :] > t) if higher_is_better else (v[None, :] <= t)).mean(axis=1)
