"""Statistics: the paper's own printed intervals and p-values from its counts, and scipy agreement."""

import math

import numpy as np
import pytest
from scipy import stats as st

from robofish_ros.evaluation import stats

# (successes, n, printed Wilson 95 % CI in %) from Tables 2, 3, 5, 6, 7 and section 3.3
PAPER_WILSON = [
    (100, 100, (96.30, 100.00)), (94, 100, (87.52, 97.22)), (77, 100, (67.85, 84.16)),
    (89, 100, (81.37, 93.75)), (93, 100, (86.25, 96.57)), (50, 50, (92.87, 100.00)),
    (15, 15, (79.61, 100.00)), (10, 10, (72.25, 100.00)), (4, 10, (16.82, 68.73)),
    (49, 50, (89.51, 99.65)), (9, 15, (35.75, 80.18)), (0, 10, (0.00, 27.75)),
    (13, 15, (62.12, 96.26)), (6, 10, (31.27, 83.18)), (7, 10, (39.68, 89.22)),
    (98, 100, (93.00, 99.45)), (2, 100, (0.55, 7.00)), (88, 96, (84.41, 95.72)),
    (7, 96, (3.58, 14.29)), (1, 96, (0.18, 5.67)),
]


@pytest.mark.parametrize("k,n,ci", PAPER_WILSON)
def test_wilson_reproduces_the_papers_intervals(k, n, ci):
    lo, hi = stats.wilson(k, n)
    assert 100 * lo == pytest.approx(ci[0], abs=0.006)
    assert 100 * hi == pytest.approx(ci[1], abs=0.006)


def test_wilson_agrees_with_scipy():
    for k, n in [(0, 7), (3, 7), (50, 120), (119, 120)]:
        ref = st.binomtest(k, n).proportion_ci(0.95, method="wilson")
        assert stats.wilson(k, n) == pytest.approx((ref.low, ref.high), abs=1e-12)


def test_wilson_refuses_bad_counts():
    with pytest.raises(ValueError, match="k <= n"):
        stats.wilson(5, 4)
    with pytest.raises(ValueError, match="n must be"):
        stats.wilson(0, 0)


# Table 4: TD3-CPG 100/100 vs each baseline, so the discordant count is 100 - baseline successes
@pytest.mark.parametrize("b,printed", [(6, "0.0412"), (23, "4.49e-6"), (11, "0.0026"), (7, "0.0233")])
def test_mcnemar_reproduces_table_4(b, printed):
    """Equal to the printed value at the printed number of significant digits."""
    digits = len(printed.split("e")[0].replace(".", "").lstrip("0"))
    assert f"{stats.mcnemar(b, 0):.{digits - 1}e}" == f"{float(printed):.{digits - 1}e}"


def test_mcnemar_forms_against_independent_formulas():
    b, c = 9, 3
    chi2 = (abs(b - c) - 1) ** 2 / (b + c)
    assert stats.mcnemar(b, c) == pytest.approx(st.chi2.sf(chi2, 1))
    assert stats.mcnemar(b, c, correction=False) == pytest.approx(st.chi2.sf((b - c) ** 2 / (b + c), 1))
    assert stats.mcnemar(b, c, exact=True) == pytest.approx(st.binomtest(b, b + c, 0.5).pvalue)
    assert stats.mcnemar(0, 0) == 1.0
    assert stats.mcnemar(4, 4) == pytest.approx(1.0)


def test_discordant_pairs():
    a = np.array([1, 1, 0, 0, 1], bool)
    b = np.array([1, 0, 1, 0, 0], bool)
    assert stats.discordant(a, b) == (2, 1)
    with pytest.raises(ValueError, match="same length"):
        stats.discordant(a, b[:3])


def test_paired_bootstrap_is_seeded_and_brackets_the_mean():
    rng = np.random.default_rng(3)
    x = rng.normal(1.0, 1.0, 200)
    y = x - 0.5 + rng.normal(0, 0.1, 200)
    m, lo, hi = stats.paired_bootstrap(x, y, 4000, seed=7)
    assert m == pytest.approx(0.5, abs=0.03)
    assert lo < m < hi and hi - lo < 0.06
    assert stats.paired_bootstrap(x, y, 4000, seed=7) == (m, lo, hi)
    # NaN pairs (an episode one method failed) are dropped, not propagated
    x2 = np.append(x, np.nan)
    y2 = np.append(y, 3.0)
    assert stats.paired_bootstrap(x2, y2, 4000, seed=7) == (m, lo, hi)
    # standard error agrees with the normal-theory width to ~10 %
    se = np.std(x - y, ddof=1) / math.sqrt(len(x))
    assert (hi - lo) / (2 * 1.96 * se) == pytest.approx(1.0, abs=0.1)


def test_mean_ci_matches_scipy_t_interval():
    x = np.random.default_rng(0).normal(14.5, 3.5, 49)
    m, lo, hi = stats.mean_ci(x)
    ref = st.t.interval(0.95, len(x) - 1, loc=x.mean(), scale=st.sem(x))
    assert (lo, hi) == pytest.approx(ref)


def test_wilson_small_and_extreme_counts():
    for k, n in [(0, 1), (1, 1), (1, 2)]:
        ref = st.binomtest(k, n).proportion_ci(0.95, method="wilson")
        assert stats.wilson(k, n) == pytest.approx((ref.low, ref.high), abs=1e-12)
    for n in range(1, 301):  # the clamps keep the interval inside [0, 1] however it rounds
        assert stats.wilson(n, n)[1] <= 1.0 and stats.wilson(0, n)[0] >= 0.0
    with pytest.raises(ValueError, match=r"^wilson: n must be >= 1$"):
        stats.wilson(0, -3)
    with pytest.raises(ValueError, match=r"^wilson: need 0 <= k <= n, got k=-1, n=4$"):
        stats.wilson(-1, 4)


def test_discordant_counts_each_direction():
    a = np.array([1, 1, 0, 0, 1, 1, 1], bool)
    b = np.array([1, 0, 1, 0, 0, 1, 1], bool)
    assert stats.discordant(a, b) == (2, 1)  # agreements (3 both solved) are not counted
    assert stats.discordant(b, a) == (1, 2)
    with pytest.raises(ValueError, match=r"^paired outcomes must have the same length, got \(7,\) and \(3,\)$"):
        stats.discordant(a, b[:3])


def test_mcnemar_edges():
    assert stats.mcnemar(4, 4, exact=True) == 1.0  # 2 P(X <= 4) > 1 is clamped
    assert stats.mcnemar(5, 4, correction=True) == 1.0  # |b - c| - 1 = 0
    for b, c in ((-1, 3), (3, -1)):
        with pytest.raises(ValueError, match=r"^mcnemar: counts must be >= 0$"):
            stats.mcnemar(b, c)


def test_bootstrap_by_hand():
    """Percentile interval of the means of resampled indices, written out with the same generator."""
    x = np.random.default_rng(5).normal(2.0, 1.0, 40)
    m, lo, hi = stats.bootstrap_mean(x, 3000, seed=11, level=0.9)
    idx = np.random.default_rng(11).integers(0, 40, (3000, 40))
    means = x[idx].mean(axis=1)
    assert (m, lo, hi) == (x.mean(), np.quantile(means, 0.05), np.quantile(means, 0.95))
    # defaults: 10 000 resamples, seed 0, 95 %
    assert stats.bootstrap_mean(x) == stats.bootstrap_mean(x, 10_000, 0, 0.95)
    y = x[::-1].copy()
    assert stats.paired_bootstrap(x, y) == stats.paired_bootstrap(x, y, 10_000, 0, 0.95)
    with pytest.raises(ValueError, match=r"^paired samples must have the same length, got \(40,\) and \(39,\)$"):
        stats.paired_bootstrap(x, y[1:])
    # both ends of the data are reachable by the resampling
    m, lo, hi = stats.bootstrap_mean([0.0, 1.0], 4000, seed=0)
    assert (m, lo, hi) == (0.5, 0.0, 1.0)


def test_bootstrap_and_mean_ci_of_tiny_samples():
    assert stats.bootstrap_mean([2.5]) == (2.5, 2.5, 2.5)
    assert all(math.isnan(v) for v in stats.bootstrap_mean([]))
    assert all(math.isnan(v) for v in stats.bootstrap_mean([np.nan, np.inf]))
    m, lo, hi = stats.mean_ci([2.0])
    assert m == 2.0 and math.isnan(lo) and math.isnan(hi)
    assert all(math.isnan(v) for v in stats.mean_ci([]))
    m, lo, hi = stats.mean_ci([1.0, 3.0])  # two values: t with one degree of freedom
    ref = st.t.interval(0.95, 1, loc=2.0, scale=1.0)
    assert (m, lo, hi) == pytest.approx((2.0, *ref))
    m, lo, hi = stats.mean_ci([1.0, 3.0, np.nan, 5.0], level=0.8)
    assert (m, lo, hi) == pytest.approx((3.0, *st.t.interval(0.8, 2, loc=3.0, scale=2.0 / math.sqrt(3))))


# ------------------------------------------------------------------ across seeds (rliable)
def test_iqm_is_the_25_percent_trimmed_mean():
    from scipy.stats import trim_mean

    rng = np.random.default_rng(3)
    for n in (4, 5, 8, 13):
        x = rng.normal(size=n)
        assert stats.iqm(x) == pytest.approx(trim_mean(x, 0.25))
    # by hand: 8 values, the 2 lowest and 2 highest go, the middle 4 are averaged
    assert stats.iqm([100.0, 1.0, 2.0, 3.0, 4.0, -50.0, 5.0, 6.0]) == pytest.approx((2 + 3 + 4 + 5) / 4)
    assert stats.iqm([1.0, np.nan, 3.0, 2.0, 4.0]) == pytest.approx(2.5)  # NaN dropped: 1..4 -> (2 + 3) / 2
    assert math.isnan(stats.iqm([np.nan]))


def test_iqm_rows_is_the_iqm_of_each_row_to_the_bit():
    """The bootstraps' vectorised IQM: each row's value is :func:`iqm`'s of that row, bit for bit (the
    verdicts and the seeds studies rendered before it stay as they were), and by hand."""
    rng = np.random.default_rng(5)
    for n in (1, 2, 3, 4, 5, 8, 13, 16, 40, 101):  # past 16 values numpy's pairwise summation takes over
        x = rng.normal(size=n) * 37.0
        rows = x[rng.integers(0, n, (300, n))]
        one_by_one = np.array([stats.iqm(r) for r in rows])
        assert np.array_equal(stats.iqm_rows(rows).view(np.int64), one_by_one.view(np.int64))
    by_hand = stats.iqm_rows([[100.0, 1.0, 2.0, 3.0, 4.0, -50.0, 5.0, 6.0], [4.0, 3.0, 2.0, 1.0, 8.0, 7.0, 6.0, 5.0]])
    assert by_hand.tolist() == [3.5, 4.5]


def test_stratified_bootstrap_resamples_runs_within_each_task():
    """Against a hand-written loop with the same generator draws: within each task (column) runs
    are drawn with replacement independently; the statistic sees the whole resampled matrix."""
    rng = np.random.default_rng(0)
    s = rng.normal(size=(5, 3))
    m, lo, hi = stats.stratified_bootstrap(s, np.mean, resamples=500, seed=7)
    g = np.random.default_rng(7)
    idx = g.integers(0, 5, (500, 5, 3))
    ref = [np.mean(np.stack([s[idx[b, :, j], j] for j in range(3)], axis=1)) for b in range(500)]
    assert m == pytest.approx(s.mean())
    assert (lo, hi) == pytest.approx(tuple(np.quantile(ref, [0.025, 0.975])))
    assert lo < m < hi
    # identical seeds: no spread; a 1-D input is one task
    assert stats.stratified_bootstrap([2.0] * 5, stats.iqm, 200) == (2.0, 2.0, 2.0)


def test_performance_profile_counts_failures_as_never_arriving():
    times = [5.0, 10.0, np.inf, np.nan]  # two failures
    prof = stats.performance_profile(times, [0.0, 5.0, 7.0, 10.0, 1e9], higher_is_better=False)
    np.testing.assert_allclose(prof, [0.0, 0.25, 0.25, 0.5, 0.5])
    np.testing.assert_allclose(stats.performance_profile([0.2, 0.9, np.nan], [0.0, 0.5, 0.9]), [2 / 3, 1 / 3, 0.0])


def test_stratified_bootstrap_of_the_iqm_is_the_same_vectorised_or_not():
    """The vectorised IQM path (finite scores) gives the resample-by-resample loop's interval."""
    s = np.random.default_rng(4).normal(size=(6, 2))
    fast = stats.stratified_bootstrap(s, stats.iqm, resamples=400, seed=3)
    slow = stats.stratified_bootstrap(s, lambda x: stats.iqm(x), resamples=400, seed=3)
    assert fast == pytest.approx(slow, abs=1e-12)
    with_nan = s.copy()
    with_nan[0, 0] = np.nan  # NaN: the loop, which drops it
    m, lo, hi = stats.stratified_bootstrap(with_nan, stats.iqm, resamples=400, seed=3)
    assert np.isfinite([m, lo, hi]).all() and lo <= m <= hi


def test_stratified_bootstrap_edge_cases():
    """No runs: all NaN. One run: no spread. Every score NaN: the statistic is NaN and so is the CI."""
    assert all(math.isnan(v) for v in stats.stratified_bootstrap(np.zeros((0, 1)), stats.iqm, 50))
    assert stats.stratified_bootstrap([[0.7]], stats.iqm, 50) == (0.7, 0.7, 0.7)
    assert all(math.isnan(v) for v in stats.stratified_bootstrap([[np.nan], [np.nan]], stats.iqm, 50))


def test_probability_of_improvement_by_hand_and_against_mann_whitney():
    """P(X > Y) counts the pairs a run of X beats a run of Y, ties a half: by hand, and as SciPy's
    Mann-Whitney U over m n; lower-is-better turns it round; the CI brackets it."""
    from scipy.stats import mannwhitneyu

    from robofish_ros.evaluation.stats import probability_of_improvement as poi

    assert poi([1, 2, 3], [0, 0, 0])[0] == 1.0
    assert poi([1, 3], [2, 2])[0] == 0.5  # 3 beats both 2s, 1 beats neither
    assert poi([2, 2], [2, 2])[0] == 0.5
    assert poi([1, 2, 2], [2, 5])[0] == pytest.approx((0 + 0 + 0.5 + 0 + 0.5 + 0) / 6)
    assert poi([10.0, 11.0], [12.0, 9.0], higher_is_better=False)[0] == pytest.approx(0.5)
    assert poi([8.0, 9.0], [12.0, 14.0], higher_is_better=False)[0] == 1.0
    rng = np.random.default_rng(3)
    x, y = rng.normal(0.3, 1, 7), rng.normal(0, 1, 5)
    p, lo, hi = poi(x, y, resamples=4000)
    assert p == pytest.approx(mannwhitneyu(x, y).statistic / (7 * 5), rel=1e-12)
    assert lo <= p <= hi and 0 <= lo < hi <= 1
    assert np.isnan(poi([np.nan], [1.0])[0])  # NaN runs dropped: nothing left to compare
