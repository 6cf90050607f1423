import numpy as np
import pandas as pd
import pytest
from scipy import stats

from palpate.analysis.statistics import (
    anova_oneway,
    cohens_d,
    describe,
    eta_squared,
    games_howell,
    kruskal,
    pairwise_anova,
    tidy_errors,
    tukey_hsd,
    welch_anova,
)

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
