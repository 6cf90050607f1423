import tracemalloc

import numpy as np
import pandas as pd
import pytest
import xarray as xr
from scipy import stats

from palpate.analysis.statistics import (
    anova_oneway,
    cohens_d,
    describe,
    eta_squared,
    games_howell,
    kruskal,
    paired_comparison,
    pairwise_anova,
    paper_observations,
    rm_anova,
    run_means,
    tidy_errors,
    tukey_hsd,
    welch_anova,
)
from tests.analysis.synthetic import paired_results, true_difference

# Montgomery, Design and Analysis of Experiments, Example 3.1: tensile strength (lb/in^2) of a
# synthetic fibre by cotton weight percentage, five replicates each.
COTTON = {15: [7, 7, 15, 11, 9], 20: [12, 17, 12, 18, 18], 25: [14, 18, 18, 19, 19],
          30: [19, 25, 22, 19, 23], 35: [7, 10, 11, 15, 11]}  # fmt: skip


def tidy(groups, value="y", group="g"):
    return pd.DataFrame([{group: g, value: float(v)} for g, vs in groups.items() for v in vs])


def test_anova_reproduces_the_textbook_table():
    # the book's ANOVA table: SS 475.76 (4 df) and 161.20 (20 df), MS 118.94 and 8.06, F 14.76
    r = anova_oneway(tidy(COTTON), "y", "g")
    assert (r.df_between, r.df_within) == (4, 20)
    assert r.ms_between * 4 == pytest.approx(475.76) and r.ms_within * 20 == pytest.approx(161.20)
    assert r.ms_between == pytest.approx(118.94) and r.ms_within == pytest.approx(8.06)
    assert r.f == pytest.approx(14.76, abs=5e-3)
    expected = stats.f_oneway(*COTTON.values())
    assert r.f == pytest.approx(expected.statistic) and r.p == pytest.approx(expected.pvalue)
    assert r.p < 0.01  # the book: reject equal means at 1 %


def test_kruskal_wallis_reproduces_the_textbook_rank_sums():
    # the book's Example 3.11 ranks the same data: rank sums 27.5, 66.0, 85.0, 113.0, 33.5
    values = np.concatenate(list(COTTON.values())).astype(float)
    ranks = stats.rankdata(values).reshape(5, 5)
    np.testing.assert_allclose(ranks.sum(1), [27.5, 66.0, 85.0, 113.0, 33.5])
    n = values.size
    s2 = (np.sum(ranks**2) - n * (n + 1) ** 2 / 4) / (n - 1)  # the book's tie-corrected H
    expected = (np.sum(ranks.sum(1) ** 2 / 5) - n * (n + 1) ** 2 / 4) / s2
    h, p = kruskal(tidy(COTTON), "y", "g")
    assert h == pytest.approx(expected) and p == pytest.approx(stats.chi2.sf(expected, 4))
    assert p < 0.01


def test_welch_anova_matches_a_hand_computation():
    frame = tidy(COTTON)
    welch = welch_anova(frame, "y", "g")
    assert welch.df_between == 4 and 9 < welch.df_within < 20  # Welch's df
    # hand computation of Welch's F
    groups = [np.asarray(v, float) for v in COTTON.values()]
    w = np.array([len(g) / g.var(ddof=1) for g in groups])
    means = np.array([g.mean() for g in groups])
    centre = np.sum(w * means) / w.sum()
    lam = np.sum((1 - w / w.sum()) ** 2 / (np.array([len(g) for g in groups]) - 1))
    f = np.sum(w * (means - centre) ** 2) / 4 / (1 + 2 * 3 / (5**2 - 1) * lam)
    assert welch.f == pytest.approx(f)


def test_pairwise_tables_decide_at_the_papers_level():
    table = pairwise_anova(tidy(COTTON), ["y"], "g", pairs=[(15, 30), (15, 35)])
    assert list(table.decision) == ["reject H0", "fail to reject H0"]
    one = anova_oneway(tidy({15: COTTON[15], 30: COTTON[30]}), "y", "g")
    assert table.f[0] == pytest.approx(one.f) and table.msc[0] == pytest.approx(one.ms_between)


def test_tukey_and_games_howell_agree_for_balanced_groups_of_similar_variance():
    frame = tidy(COTTON)
    tukey, gh = tukey_hsd(frame, "y", "g"), games_howell(frame, "y", "g")
    assert len(tukey) == len(gh) == 10
    np.testing.assert_allclose(tukey.difference.astype(float), gh.difference, atol=1e-3)
    scipy_tukey = stats.tukey_hsd(*COTTON.values())
    np.testing.assert_allclose(tukey.p.astype(float), scipy_tukey.pvalue[np.triu_indices(5, 1)],
                               atol=2e-3)  # fmt: skip
    # Games-Howell is more conservative where the variances differ: 15 vs 30 has s.d. 3.3 and 2.8
    assert (gh.p > 0).all() and (gh.p <= 1).all()
    assert bool(gh.loc[(gh.a == 15) & (gh.b == 30), "reject"].item())


def test_effect_sizes():
    frame = tidy(COTTON)
    eta2, low, high = eta_squared(frame, "y", "g", n_boot=300)
    assert eta2 == pytest.approx(475.76 / 636.96)
    assert low < eta2 < high <= 1
    d = cohens_d(frame, "y", "g", pairs=[(15, 30)]).iloc[0]
    x, y = np.asarray(COTTON[15], float), np.asarray(COTTON[30], float)
    pooled = np.sqrt((x.var(ddof=1) + y.var(ddof=1)) / 2)
    assert d.d == pytest.approx((y.mean() - x.mean()) / pooled)
    assert d.low < d.d < d.high


def test_table_1_and_tidy_errors():
    import xarray as xr

    dims = ("strategy", "threshold", "run", "decision")
    errors = np.arange(2 * 2 * 3 * 4, dtype=float).reshape(2, 2, 3, 4)
    results = xr.Dataset(
        {"angle_error_deg": (dims, errors), "position_error_mm": (dims, errors / 10)},
        coords={"strategy": ["active", "weighted_prior"], "threshold": [0.0, 0.5]},
    )
    runs = tidy_errors(results)
    assert len(runs) == 12 and runs.angle_error_deg.iloc[0] == pytest.approx(1.5)
    assert len(tidy_errors(results, unit="decision", thresholds=0.5)) == 24
    table = describe(results)
    assert table.loc["mean", ("active", "angle_error_deg")] == pytest.approx(errors[0].mean())
    assert table.loc["max", ("weighted_prior", "position_error_mm")] == pytest.approx(
        errors[1].mean(-1).max() / 10
    )


def test_bad_input_gives_clear_errors():
    frame = tidy(COTTON)
    with pytest.raises(ValueError, match=r"unknown g \[40\]"):
        pairwise_anova(frame, ["y"], "g", pairs=[(15, 40)])
    with pytest.raises(ValueError, match="at least 2 observations"):
        anova_oneway(tidy({1: [1.0, 2.0], 2: [3.0]}), "y", "g")
    with pytest.raises(ValueError, match="1 NaN values"):
        kruskal(tidy({1: [1.0, np.nan], 2: [3.0, 4.0]}), "y", "g")
    with pytest.raises(ValueError, match="no column 'z'"):
        welch_anova(frame, "z", "g")
    with pytest.raises(ValueError, match="at least 2 groups"):
        anova_oneway(tidy({1: [1.0, 2.0]}), "y", "g")


# Rutherford, Introducing ANOVA and ANCOVA (2001), p. 86: a two-factor (A: 2, B: 3) fully
# repeated-measures design, 8 subjects; y[a, b, subject]
RUTHERFORD = np.array([[[7, 3, 6, 6, 5, 8, 6, 7], [7, 11, 9, 11, 10, 10, 11, 11],
                        [8, 14, 10, 11, 12, 10, 11, 12]],
                       [[16, 7, 11, 9, 10, 11, 8, 8], [16, 10, 13, 10, 10, 14, 11, 12],
                        [24, 29, 10, 22, 25, 28, 22, 24]]], float)  # fmt: skip


def test_the_repeated_measures_anova_reproduces_the_textbook_table():
    # the book's table: MS 432 / 336 / 112 against 10.76 (7 df) / 11.50 (14) / 6.55 (14),
    # F 40.14 / 29.22 / 17.11
    table = rm_anova(RUTHERFORD.transpose(2, 0, 1))
    np.testing.assert_allclose(table.ms, [432, 336, 112])
    np.testing.assert_allclose(table.ms_error, [10.76, 11.50, 6.55], atol=5e-3)
    np.testing.assert_allclose(table.f, [40.14, 29.22, 17.11], atol=5e-3)
    np.testing.assert_array_equal(table.df_num, [1, 2, 2])
    np.testing.assert_array_equal(table.df_den, [7, 14, 14])
    assert (table.p < 0.001).all()


def test_the_repeated_measures_anova_matches_statsmodels_anovarm():
    from statsmodels.stats.anova import AnovaRM

    rng = np.random.default_rng(3)
    y = rng.normal(size=(6, 3, 4)) + rng.normal(size=(6, 1, 1)) + [[[0.0], [0.5], [1.0]]]
    frame = pd.DataFrame([{"s": i, "a": str(j), "b": str(k), "y": y[i, j, k]}
                          for i, j, k in np.ndindex(y.shape)])  # fmt: skip
    expected = AnovaRM(frame, "y", "s", within=["a", "b"]).fit().anova_table
    table = rm_anova(y)
    np.testing.assert_allclose(table.f, expected["F Value"])
    np.testing.assert_allclose(table.p, expected["Pr > F"])


def test_the_paired_bootstrap_covers_the_truth_and_holds_its_level():
    """200 data sets (one a threshold) of 100 runs, as the default experiment, with run
    effects and noise as spread as active perception's (c.v. 1/2) and 5 % lost runs; in such
    tails the nominal 95 % covers about 92 %, with a tighter bulk about 90 %."""
    rng = np.random.default_rng(0)
    factors = np.full(200, 1.15)
    lost = dict(n_runs=100, lost=0.05, cv=0.5)
    table = paired_comparison(paired_results(rng, factors, **lost), "angle_error_deg", "a", "b",
                              n_resamples=2000)  # fmt: skip
    truth = true_difference(factors, lost["lost"])
    covered = (table.ci_low <= truth) & (truth <= table.ci_high)
    assert covered.mean() >= 0.90
    assert set(table.test) <= {"t", "wilcoxon"} and (table.n == 100).all()
    null = paired_comparison(paired_results(rng, np.ones(200), **lost), "angle_error_deg", "a",
                             "b", n_resamples=2000)  # fmt: skip
    assert (null.p < 0.05).mean() <= 0.08
    assert (null.p_holm >= null.p).all() and null.p_holm.max() <= 1.0


def test_paired_comparison_detects_a_shift_and_adjusts_over_thresholds():
    rng = np.random.default_rng(1)
    results = paired_results(rng, [1.0, 1.6], 60, lost=0.0)
    table = paired_comparison(results, "angle_error_deg", "a", "b")
    assert table.p_holm.iloc[1] < 1e-4 < 0.05 < table.p_holm.iloc[0]
    assert table.ci_high.iloc[1] < 0 < table.ci_high.iloc[0]
    assert table.mean_difference.iloc[1] == pytest.approx(true_difference([1.6])[0], rel=0.2)


def test_the_bootstrap_in_batches_gives_the_interval_of_one_batch(monkeypatch):
    """Large results resample in batches (memory); the batches draw the same resamples."""
    from palpate.analysis import statistics

    results = paired_results(np.random.default_rng(2), [1.0, 1.3], 40, lost=0.05)

    def compare():  # the table, and the most memory it held at once
        tracemalloc.start()
        try:
            table = paired_comparison(results, "angle_error_deg", "a", "b", n_resamples=5000)
            return table, tracemalloc.get_traced_memory()[1]
        finally:
            tracemalloc.stop()

    whole, whole_peak = compare()  # one batch: 5000 resamples of 40 runs, 1.6 MB a copy
    monkeypatch.setattr(statistics, "BOOTSTRAP_BATCH_VALUES", 40 * 7)  # batches of 7 resamples
    batched, batched_peak = compare()
    pd.testing.assert_frame_equal(batched, whole)
    assert batched_peak < whole_peak / 4


def test_runs_are_paired_by_their_key():
    rng = np.random.default_rng(2)
    results = paired_results(rng, [1.2], 6)
    # b's runs recorded in another order, and one of them missing: matched by key
    shuffled = results.sel(strategy=["b"]).isel(run=[5, 3, 1, 0, 2])
    shuffled["run_key"] = results.run_key.isel(run=[5, 3, 1, 0, 2])
    shuffled = shuffled.assign_coords(run=np.arange(5))
    combined = xr.concat([results.sel(strategy=["a"]), shuffled], "strategy", join="outer",
                         data_vars="all")  # fmt: skip
    means = run_means(combined, "angle_error_deg")
    expected = results.angle_error_deg.isel(decision=0)
    np.testing.assert_array_equal(means.sel(strategy="b"), expected.sel(strategy="b").isel(
        run=[0, 1, 2, 3, 5]))  # fmt: skip
    np.testing.assert_array_equal(means.sel(strategy="a"), expected.sel(strategy="a").isel(
        run=[0, 1, 2, 3, 5]))  # fmt: skip
    with pytest.raises(ValueError, match="cannot be paired"):
        run_means(results.drop_vars("run_key"), "angle_error_deg")
    apart = combined.copy()
    apart["run_key"] = apart.run_key + xr.DataArray([0, 100], dims="strategy").astype(np.uint32)
    with pytest.raises(ValueError, match="share no run key"):
        run_means(apart, "angle_error_deg")


def test_the_paper_unit_is_seven_runs_a_threshold_in_classes():
    rng = np.random.default_rng(4)
    results = paired_results(rng, [1.0, 1.1, 1.2], 9)
    frame = paper_observations(results)
    assert frame.groupby("strategy").size().tolist() == [21, 21]
    expected = results.angle_error_deg.isel(run=slice(7)).values.ravel() / 5.0
    np.testing.assert_allclose(np.sort(frame.angle_error_classes), np.sort(expected))
    with pytest.raises(ValueError, match="runs_per_threshold"):
        paper_observations(results, 10)
