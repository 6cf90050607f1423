"""The calibration of the simulated world: its objective in numbers, and a search on a tiny case."""

import math

import jax
import numpy as np
import pytest
import xarray as xr

from palpate.analysis import calibration
from palpate.analysis.calibration import ANCHORS, FREE, anchor_table, objective
from palpate.inference import angle_major
from palpate.io import datasets
from palpate.models import ClassSpace
from palpate.models.likelihood import training_taps
from palpate.world.fingertip import FingertipParams
from tests.analysis.synthetic import calibration_curves as curves


def test_the_objective_is_the_squared_log_ratio_to_the_anchors():
    # the paper's anchors, with taps at 0.99 the geometric mean of 5 and 8 (one reaction time
    # for both): only the two taps terms remain, each (log(8 / 5) / 2)^2
    taps = math.sqrt(40.0)
    at_anchors = curves([43, 20, 10, 5], [7.5, 2, 1, 0.18], [1, 3, 4, taps])
    assert objective(at_anchors) == pytest.approx(0.5 * math.log(1.6) ** 2, rel=1e-9)
    # twice the angle error at 0.99: one more term, with the floor of 0.5 deg on both sides
    worse = curves([43, 20, 10, 10], [7.5, 2, 1, 0.18], [1, 3, 4, taps])
    assert objective(worse) - objective(at_anchors) == pytest.approx(
        math.log(10.5 / 5.5) ** 2, rel=1e-9
    )


def test_the_objective_penalises_capped_decisions_and_rising_errors():
    base = dict(angle=[43, 20, 10, 5], position=[7.5, 2, 1, 0.18], taps=[1, 3, 4, 6])
    reference = objective(curves(**base))
    # 15 % capped at beta = 0.9 with a s.e. of 1 %: 17 % two s.e. up, 12 points over the 5 %
    # allowed, (100 x 0.12)^2; at beta = 0.99 any fraction goes
    capped = objective(curves(**base, capped=[0, 0, 0.15, 0.6], capped_se=0.01))
    assert capped - reference == pytest.approx(144.0)
    # 4 % is under the bound, but not two s.e. up: 6 %, (100 x 0.01)^2
    near = objective(curves(**base, capped=[0, 0, 0.04, 0.04], capped_se=0.01))
    assert near - reference == pytest.approx(1.0)
    # angle error rising from 10 to 11 deg between 0.5 and 0.9: 1 deg over a combined s.e. of
    # 0.1 * sqrt(2), 7.07 s.e., beyond the 1 allowed
    rising = objective(curves(**dict(base, angle=[43, 10, 11, 5])))
    flat = objective(curves(**dict(base, angle=[43, 10, 10, 5])))
    assert rising - flat == pytest.approx((1 / (0.1 * math.sqrt(2)) - 1) ** 2, rel=1e-6)
    # a rise within one s.e. is noise
    within = objective(curves(**dict(base, angle=[43, 10, 10.1, 5])))
    assert within == pytest.approx(flat)


def test_the_unit_cube_maps_onto_the_ranges():
    low = calibration._from_unit(np.zeros(len(FREE)))
    high = calibration._from_unit(np.ones(len(FREE)))
    for f in FREE:
        assert low[f.name] == pytest.approx(f.low) and high[f.name] == pytest.approx(f.high)
    mid = calibration._from_unit(np.full(len(FREE), 0.5))
    pseudo = next(f for f in FREE if f.name == "pseudo_count")
    assert mid["pseudo_count"] == pytest.approx(math.sqrt(pseudo.low * pseudo.high))  # log scale
    with pytest.raises(ValueError, match="unknown free parameters"):
        calibration.world({"gain": 1.0})


def test_calibrate_on_a_tiny_case_keeps_the_best_world_and_is_deterministic():
    tiny = dict(n_design=1, n_polish=1, runs=2, decisions=2, progress=False)
    found = calibration.calibrate(**tiny)
    # the initial values and one design point: Nelder-Mead's one evaluation is the design's
    # best, not measured again
    assert len(found.history) == 2
    assert found.history.objective.min() == pytest.approx(objective(found.curves))
    assert set(found.parameters.parameter) == {f.name for f in FREE}
    for f, value in zip(FREE, found.parameters.calibrated, strict=True):
        assert f.low * (1 - 1e-9) <= value <= f.high * (1 + 1e-9)
    assert len(found.anchors) == len(ANCHORS)
    # common random numbers: the best world measured again gives the same curves, exactly
    again = calibration.measure(found.values, runs=2, decisions=2)
    xr.testing.assert_identical(again, found.curves)


def test_anchor_table_reads_each_anchor_at_its_threshold():
    table = anchor_table(curves([40, 20, 10, 6], [7.5, 2, 1, 0.18], [1, 3, 4, 6]))
    row = table[(table.threshold == 0.99) & (table.value == "angle_error_deg")].iloc[0]
    assert row.palpate == 6 and row.ratio == pytest.approx(1.2) and row.within_30pc
    assert table.within_30pc.all()  # 6 taps are within 30 % of both 5 and 8


def test_single_taps_reads_eq9_and_the_map_class_from_one_tap():
    values = calibration.defaults()
    found = calibration.single_taps(values)
    likelihood, params, environment = calibration.world(values)
    classes = ClassSpace()
    a, k, per = classes.n_angles, classes.n_positions, classes.steps_per_position
    table = np.asarray(environment.log_likelihood_table(likelihood, params), float)
    # brute force: from a flat prior the posterior is the likelihood normalised; Eq. 9 sums it
    # over the angles, the MAP class is its largest joint entry
    grid = np.exp(table - table.max(-1, keepdims=True)).reshape(a, k * per, a, k)
    marginal, joint = grid.sum(-2).argmax(-1), grid.reshape(a, k * per, -1).argmax(-1) % k
    true = np.arange(k * per) // per
    for name, estimate in (("marginal_error_mm", marginal), ("joint_error_mm", joint)):
        expected = [np.abs(estimate[:, true == c] - c).mean() for c in range(k)]
        np.testing.assert_allclose(found[name], expected, atol=0.02)
    np.testing.assert_allclose(found.deepest_share, [(marginal[:, true == c] < 2).mean()
                                                     for c in range(k)], atol=0.01)  # fmt: skip
    # the bins a class's 5 training taps fill, counted from the taps themselves
    fingertip = FingertipParams()._replace(**calibration._split(values)["fingertip"])
    train = datasets.simulate("train", 0, params=fingertip)
    bins = np.asarray(likelihood.observation(params, training_taps(train, classes)))
    for c in (0, 9, 17):  # [angle, tap, sample, taxel] -> distinct bins per angle and taxel
        filled = [[len(np.unique(bins[i, c, ..., t])) for t in range(12)] for i in range(a)]
        assert found.bins[c] == pytest.approx(np.mean(filled))


def test_rises_are_in_standard_errors_of_the_two_thresholds():
    found = calibration.rises(curves([43, 10, 11, 5], [7.5, 2, 1, 0.18], [1, 3, 4, 6]),
                              "angle_error_deg")  # fmt: skip
    np.testing.assert_allclose(found, np.array([-33, 1, -6]) / (0.1 * math.sqrt(2)), rtol=1e-6)


def test_smoothing_scan_measures_each_pseudo_count_and_reads_the_criteria(monkeypatch):
    asked = []

    def measure(values, *, runs, decisions, seed, histogram=None):
        # the angle error at beta = 0.99 rises above 0.9's by 0.1 deg per decade of smoothing,
        # and halving the bins counts as a decade
        pseudo = values["pseudo_count"]
        asked.append((pseudo, histogram))
        decades = math.log10(pseudo) + 10 + (histogram == {"n_bins": 50})
        return curves([43, 10, 5, 5 + 0.1 * decades], [7.5, 8, 1, 0.18], [1, 3, 4, 6],
                      capped=[0, 0, 0.01 * decades, 0.2], capped_se=0.01)  # fmt: skip

    monkeypatch.setattr(calibration, "measure", measure)
    values = calibration.defaults() | {"pseudo_count": 1e-10}
    own = measure(values, runs=2, decisions=2, seed=0)
    asked.clear()
    found = calibration.smoothing_scan(values, pseudo_counts=(1e-6, 1e-8), bins=(50, 100),
                                       runs=2, decisions=2, measured=own)  # fmt: skip
    # the calibrated world's curves are reused, and 100 bins are the calibrated world's
    assert asked == [(1e-8, None), (1e-6, None), (1e-10, {"n_bins": 50})]
    np.testing.assert_allclose(found.pseudo_count, [1e-10, 1e-8, 1e-6, 1e-10])
    assert found.n_bins.tolist() == [100, 100, 100, 50]
    assert found.calibrated.tolist() == [True, False, False, False]
    np.testing.assert_allclose(found["capped_0.9"], [0.0, 0.02, 0.04, 0.01])
    np.testing.assert_allclose(found["capped_0.9_2se_up"], [0.02, 0.04, 0.06, 0.03])
    se = 0.1 * math.sqrt(2)
    np.testing.assert_allclose(found["position_rise_lowest_se"], 0.5 / se, rtol=1e-6)
    np.testing.assert_allclose(found["angle_rise_from_0.9_se"],
                               [0, 0.2 / se, 0.4 / se, 0.1 / se], atol=1e-6)  # fmt: skip
    np.testing.assert_allclose(found.angle_error_deg_at_top, [5, 5.2, 5.4, 5.1])
    # the objective counts the rises beyond one s.e. and the capped fractions over the bound
    assert found.objective.iloc[2] > found.objective.iloc[1] > found.objective.iloc[0]


def test_fixed_pose_decides_each_threshold_on_the_same_taps():
    values, thresholds = calibration.defaults(), (0.0, 0.5, 0.99)
    found = calibration.fixed_pose(values, repeats=2, max_taps=4, thresholds=thresholds)
    # brute force: the same draws, the posterior tap by tap, the first tap over each threshold
    likelihood, params, environment = calibration.world(values)
    classes = environment.classes
    observe = environment.observer(likelihood, params)
    angles = np.repeat(np.arange(classes.n_angles), 2)
    keys = jax.random.split(jax.random.PRNGKey(0), (len(angles), 4))
    offset = classes.displacements_mm[47] - classes.edge_mm  # the middle step of class 9
    errors, capped = np.zeros((3, len(angles))), np.zeros((3, len(angles)), bool)
    for e, a in enumerate(angles):
        taps = [observe(keys[e, t], a * 5.0, offset) for t in range(4)]  # scaled per angle
        k = classes.n_positions
        rows = np.array([np.log(np.asarray(tap.ratios, float)) + np.tile(tap.log_scales, k)
                         for tap in taps])  # fmt: skip
        rows = np.asarray(angle_major(rows, classes))  # the ratios are position-major
        log_post = np.cumsum(rows, 0)
        post = np.exp(log_post - log_post.max(1, keepdims=True))
        post = (post / post.sum(1, keepdims=True)).reshape(4, classes.n_angles, -1).sum(-1)
        for i, beta in enumerate(thresholds):
            over = np.nonzero(post.max(1) > beta)[0]
            t = over[0] if len(over) else 3
            d = abs(post[t].argmax() - a) % 72
            errors[i, e], capped[i, e] = 5.0 * min(d, 72 - d), not len(over)
    np.testing.assert_allclose(found.angle_error_deg, errors.mean(1))
    np.testing.assert_allclose(found.capped, capped.mean(1))
    changed = np.abs(np.diff(errors, axis=0)) > 0  # a changed class changes the error or not
    assert (found.changed.values[1:] >= changed.mean(1) - 1e-12).all()
    np.testing.assert_allclose(found.worse.values[1:], (np.diff(errors, axis=0) > 0).mean(1))
    np.testing.assert_allclose(found.better.values[1:], (np.diff(errors, axis=0) < 0).mean(1))
    assert found.changed[0] == 0 and found.threshold.tolist() == list(thresholds)
