import json

import numpy as np
import pandas as pd
import pytest

from palpate.analysis.likelihoods import compare_likelihoods, write_comparison
from palpate.io import datasets
from palpate.models import ClassSpace, GaussianLikelihood, HistogramLikelihood

SMALL = ClassSpace(n_angles=8, n_positions=6, position_step_mm=3.0, steps_per_position=2)


@pytest.fixture(scope="module")
def small_pair():
    return tuple(datasets.simulate(split, seed=2, classes=SMALL)
                 for split in datasets.SPLITS)  # fmt: skip


def test_class_errors_wrap_around_the_circle():
    angle, position = ClassSpace().class_errors([0, 71, 36, 10], [0, 3, 17, 5], [71, 0, 0, 10],
                                                [2, 3, 0, 5])  # fmt: skip
    np.testing.assert_allclose(angle, [5.0, 5.0, 180.0, 0.0])
    np.testing.assert_allclose(position, [2.0, 0.0, 17.0, 0.0])


def test_comparison_matches_a_direct_computation(small_pair):
    train, test = small_pair
    likelihoods = [HistogramLikelihood(), GaussianLikelihood(covariance="full")]
    table = compare_likelihoods(train, test, likelihoods, SMALL, batch=7)
    assert list(table.index) == ["histogram", "gaussian-full"]
    assert list(table.columns) == ["fit_s", "held_out_log_lik", "held_out_log_lik_se",
                                   "angle_error_deg", "angle_error_deg_se", "position_error_mm",
                                   "position_error_mm_se"]  # fmt: skip

    histogram = likelihoods[0]
    params = histogram.fit(train, SMALL)
    log_lik = np.asarray(histogram.log_likelihood(params, test["taps"].values))  # [8, 12, 48]
    truth = SMALL.index(np.arange(12) // 2, np.arange(8)[:, None])  # [8, 12]
    at_truth = np.take_along_axis(log_lik, np.asarray(truth)[..., None], -1)
    expected = at_truth.mean() - np.log(np.asarray(params.width)).mean()
    assert table.loc["histogram", "held_out_log_lik"] == pytest.approx(expected, rel=1e-5)
    per_tap = at_truth.ravel() / (100 * 12 * histogram.scale)
    assert table.loc["histogram", "held_out_log_lik_se"] == pytest.approx(
        per_tap.std(ddof=1) / np.sqrt(per_tap.size), rel=1e-4
    )
    grid = np.exp(log_lik - log_lik.max(-1, keepdims=True)).reshape(8, 12, 8, 6)
    angle_hat, position_hat = grid.sum(-1).argmax(-1), grid.sum(-2).argmax(-1)
    d = np.abs(angle_hat - np.arange(8)[:, None])
    angle_error = (np.minimum(d, 8 - d) * 45.0).mean()
    position_error = (np.abs(position_hat - np.arange(12) // 2) * 3.0).mean()
    assert table.loc["histogram", "angle_error_deg"] == pytest.approx(angle_error)
    assert table.loc["histogram", "position_error_mm"] == pytest.approx(position_error)
    errors = np.minimum(d, 8 - d) * 45.0
    assert table.loc["histogram", "angle_error_deg_se"] == pytest.approx(
        errors.std(ddof=1) / np.sqrt(errors.size)
    )
    # the full covariance sees the joint pattern of the taxels: a better held-out fit
    assert (
        table.loc["gaussian-full", "held_out_log_lik"] > table.loc["histogram", "held_out_log_lik"]
    )


def test_comparison_is_written_as_csv_and_json(tmp_path):
    table = pd.DataFrame({"likelihood": ["a", "b"], "fit_s": [1.0, 2.0]}).set_index("likelihood")
    csv, js = write_comparison(table, tmp_path / "out")
    assert pd.read_csv(csv, index_col=0).equals(table)
    assert json.loads(js.read_text()) == [{"likelihood": "a", "fit_s": 1.0},
                                          {"likelihood": "b", "fit_s": 2.0}]  # fmt: skip


def test_unknown_likelihood_is_refused_before_fitting(small_pair):
    with pytest.raises(ValueError, match="unknown likelihood 'kde'"):
        compare_likelihoods(*small_pair, ["kde"], SMALL)
