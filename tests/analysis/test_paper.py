"""The report's summaries of decisions against the paper: lost and capped decisions in numbers."""

import numpy as np
import pytest
import xarray as xr

from palpate.analysis.paper import lost_summary


def test_lost_summary_counts_lost_and_capped_decisions_and_their_errors():
    # one strategy at one threshold, 2 runs of 2 decisions: run 0's second decision lost off
    # the band, run 1's first capped at max_taps
    dims = ("strategy", "threshold", "run", "decision")
    cell = lambda v: (dims, np.asarray(v)[None, None])  # noqa: E731
    results = xr.Dataset(
        {"angle_error_deg": cell([[10.0, 20.0], [30.0, 40.0]]),
         "position_error_mm": cell([[1.0, 2.0], [3.0, 4.0]]),
         "lost": cell([[False, True], [False, False]]),
         "decided": cell([[True, True], [False, True]]),
         "taps": cell([[1, 2], [50, 3]])},
        coords={"strategy": ["active"], "threshold": [0.5]},
    )  # fmt: skip
    row = lost_summary(results).iloc[0]
    assert (row.strategy, row.threshold, row.lost, row.capped) == ("active", 0.5, 0.25, 0.25)
    assert row.angle_error_deg == 25.0 and row.taps == 14.0
    assert row.angle_error_deg_on_band == pytest.approx(80 / 3)  # all but the lost one
    assert row.angle_error_deg_decided == pytest.approx(70 / 3)  # all but the capped one
    assert row.position_error_mm_on_band == pytest.approx(8 / 3)
    assert row.position_error_mm_decided == pytest.approx(7 / 3)
