import numpy as np
import pytest
import xarray as xr

from palpate.analysis.figures import plot_adaptation, plot_errors


def adaptation_results(alpha):
    dims = ("strategy", "threshold", "run", "decision")
    shape = (2, 2, 3, 5)
    rng = np.random.default_rng(0)
    names = ("angle_error_deg", "position_error_mm", "taps", "prediction_correct")
    data = {name: (dims, rng.uniform(size=shape)) for name in names}
    data["alpha"] = (dims, np.broadcast_to(np.asarray(alpha, float)[:, None, None, None], shape))
    return xr.Dataset(data, coords={"strategy": ["active", "weighted_prior"],
                                    "threshold": [0.5, 0.9]})  # fmt: skip


def test_plot_adaptation_draws_a_row_per_adaptive_strategy():
    fig = plot_adaptation(adaptation_results([np.nan, 0.5]))
    assert len(fig.axes) == 2 and fig.axes[0].get_title() == "weighted_prior"
    assert len(fig.axes[1].lines) == 2  # one curve per threshold
    np.testing.assert_allclose(fig.axes[1].lines[0].get_ydata(), 0.5)
    with pytest.raises(ValueError, match="no adaptive strategy"):
        plot_adaptation(adaptation_results([np.nan, np.nan]))


def test_plot_errors_draws_the_strategies_asked_for():
    fig = plot_errors(adaptation_results([np.nan, 0.5]), ["weighted_prior"], title="t")
    assert [line.get_label() for line in fig.axes[0].lines] == ["weighted_prior"]
