import numpy as np
import pytest
import xarray as xr

from palpate.analysis.shifts import shift_summary


def constructed() -> xr.Dataset:
    """Two runs of four decisions; the second wraps past 0 deg and loses its last decision.
    The adaptive strategy's Delta is known; active perception has none."""
    true = [[0.0, 5.0, 10.0, 15.0], [355.0, 0.0, 5.0, 10.0]]  # classes 0 1 2 3 / 71 0 1 2
    decided = [[5.0, 5.0, 15.0, 15.0], [355.0, 355.0, 0.0, 10.0]]  # 1 1 3 3 / 71 71 0 2
    lost = [[False] * 4, [False, False, False, True]]
    delta = [[np.nan, np.nan, 0.0, 2.0], [np.nan, np.nan, 1.0, 0.0]]
    dims = ("strategy", "threshold", "run", "decision")

    def both(values, without=None):
        values = np.asarray(values)
        other = values if without is None else np.full(values.shape, without)
        return dims, np.stack([values, other])[:, None]

    return xr.Dataset(
        {"true_angle_deg": both(true), "angle_deg": both(decided), "lost": both(lost),
         "delta": both(delta, np.nan)},
        coords={"strategy": ["weighted_prior", "active"], "threshold": [0.5]},
    )  # fmt: skip


def test_shift_summary_counts_shifts_bias_and_delta_on_constructed_runs():
    table = shift_summary(constructed()).set_index("strategy")
    adaptive = table.loc["weighted_prior"]
    assert adaptive.true_shift == 1.0  # the wrap from 355 to 0 deg is one class on
    # decided shifts 0 2 0 / 0 1 2
    assert adaptive.decided_same == 0.5 and adaptive.decided_mode == 0
    # mean class error at true classes 0 1 2 3 71: 0, -0.5, 1, 0, 0 (the lost decision left out)
    assert adaptive.bias_sd == pytest.approx(np.std([0.0, -0.5, 1.0, 0.0, 0.0]))
    assert adaptive.delta_true == 0.25  # only run 1's third decision predicts the true shift
    assert adaptive.delta_zero == 0.5
    assert adaptive.delta_last == 0.5  # run 0 repeats its last decided shift; run 1 never
    active = table.loc["active"]
    assert np.isnan([active.delta_true, active.delta_zero, active.delta_last]).all()
    assert active.decided_same == 0.5 and active.bias_sd == adaptive.bias_sd


def test_shift_summary_refuses_runs_too_short_for_a_pair_of_shifts():
    with pytest.raises(ValueError, match="at least 3 decisions"):
        shift_summary(constructed().isel(decision=slice(0, 2)))
