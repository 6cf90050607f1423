import numpy as np
import pytest
import xarray as xr

from palpate.analysis.tradeoff import excess_error, taps_to_reach


def results(errors, taps):
    """Results of known means: ``errors``, ``taps`` ``[strategy, threshold, run]``, constant
    over 4 decisions."""
    errors, taps = np.asarray(errors, float), np.asarray(taps, float)
    dims = ("strategy", "threshold", "run", "decision")
    return xr.Dataset(
        {"angle_error_deg": (dims, np.repeat(errors[..., None], 4, -1)),
         "taps": (dims, np.repeat(taps[..., None], 4, -1))},
        coords={"strategy": ["active", "adaptive"], "threshold": [0.0, 0.5, 0.9]},
    )  # fmt: skip


def test_taps_to_reach_picks_the_fewest_taps_within_the_reference_best_plus_noise():
    errors = [
        [[9, 11], [6, 6], [2, 4]],  # active: best 3 deg at 0.9, standard error 1
        [[6, 6], [4, 4], [1, 1]],
    ]
    taps = [[[1, 1], [3, 3], [8, 8]], [[1, 1], [2, 2], [5, 5]]]
    table = taps_to_reach(results(errors, taps))
    assert table.target.iloc[0] == pytest.approx(3 + 2 * 1.0)
    assert table.loc["active", "threshold"] == 0.9 and table.loc["active", "taps"] == 8
    assert table.loc["adaptive", "threshold"] == 0.5 and table.loc["adaptive", "taps"] == 2
    unreachable = taps_to_reach(results([[[1, 1]] * 3, [[7, 7]] * 3], taps))
    assert np.isnan(unreachable.loc["adaptive", "taps"])
    with pytest.raises(ValueError, match="reference 'passive'"):
        taps_to_reach(results(errors, taps), reference="passive")


def test_excess_error_is_the_difference_of_run_means_against_its_standard_error():
    errors = [[[1, 3], [1, 3], [1, 3]], [[2, 4], [8, 10], [0, 2]]]
    table = excess_error(results(errors, np.ones((2, 3, 2))))
    np.testing.assert_allclose(table.excess, [1, 7, -1])
    np.testing.assert_allclose(table.standard_error, np.sqrt((2 + 2) / 2))
    assert list(table.worse) == [False, True, False]
    with pytest.raises(ValueError, match="at least 2 runs"):
        excess_error(results(np.ones((2, 3, 1)), np.ones((2, 3, 1))))
