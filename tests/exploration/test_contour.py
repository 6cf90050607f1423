import functools
from functools import partial

import jax
import numpy as np
import pytest

from palpate.adaptation import Active
from palpate.cores import usable_cores
from palpate.exploration import DatasetEnvironment, experiment, follow_contour, run_experiment
from palpate.exploration.contour import follow_edges, start_position
from palpate.exploration.experiment import ACCELERATOR_LANES, CallPlan, call_plan
from palpate.models import ClassPrior, ClassSpace, HistogramLikelihood
from palpate.world import Circle

SPACE = ClassSpace()
CIRCLE = Circle()


def oracle(key, angle_deg, offset_mm):
    """Log-likelihoods 3 nats higher at the pose's true class: evidence that accumulates slowly,
    always pointing at the truth."""
    true = SPACE.class_of(angle_deg, offset_mm + SPACE.edge_mm)
    return 3.0 * jax.nn.one_hot(true, SPACE.n_classes)


@functools.cache
def _compiled(**settings):
    return jax.jit(partial(follow_contour, **settings))


def run(key, threshold, observe=oracle, **kwargs):
    """`follow_contour`, compiled once per setting (the key and the threshold are traced)."""
    settings = dict(observe=observe, strategy=Active(), contour=CIRCLE, classes=SPACE,
                    n_decisions=1, max_taps=2, step_mm=3.5, u_fix=9)  # fmt: skip
    settings.update(kwargs)
    return _compiled(**settings)(key, threshold)


@pytest.mark.parametrize("reposition", ["edge", "perceived"])
@pytest.mark.parametrize("seed", range(5))
def test_repositioning_moves_by_u_fix_minus_u_hat_along_the_normal(seed, reposition):
    key = jax.random.PRNGKey(seed)
    start = start_position(jax.random.split(key)[0], CIRCLE)
    first = CIRCLE.edge_pose(*start)
    record = run(key, 1.0, reposition=reposition)  # never decides: tap, move, tap
    moved = 9 - int(SPACE.position_class_of(first.offset_mm + SPACE.edge_mm))
    # along the edge's normal, or the perceived one: the oracle's MAP angle, the pose's class
    normal = np.deg2rad(float(first.angle_deg) if reposition == "edge" else
                        int(SPACE.angle_class_of(first.angle_deg)) * 5.0)  # fmt: skip
    unit = np.array([np.cos(normal), np.sin(normal)])
    second = CIRCLE.edge_pose(*(np.asarray(start) + moved * unit))
    assert int(record.taps[0]) == 2 and not bool(record.decided[0])
    assert float(record.true_offset_mm[0]) == pytest.approx(float(second.offset_mm), abs=1e-3)
    assert abs(float(second.offset_mm) - float(first.offset_mm) - moved) < 0.02
    assert int(record.true_position_class[0]) == 9  # the edge is under the sensor's centre
    assert float(record.true_angle_deg[0]) == pytest.approx(float(second.angle_deg), abs=1e-3)
    if reposition == "edge":  # the position alone changes, as on the paper's offline circle
        assert float(second.angle_deg) == pytest.approx(float(first.angle_deg), abs=1e-3)
        assert float(second.offset_mm) - float(first.offset_mm) == pytest.approx(moved, abs=1e-3)


def test_a_decision_steps_along_the_perceived_tangent():
    record = run(jax.random.PRNGKey(2), 0.0, n_decisions=3, max_taps=1)
    xy = np.stack([record.x_mm, record.y_mm], -1)
    steps = np.linalg.norm(np.diff(xy, axis=0), axis=-1)
    np.testing.assert_allclose(steps, 3.5, atol=1e-4)
    # the step is perpendicular to the perceived normal, counter-clockwise round the circle
    normal = np.deg2rad(np.asarray(record.angle_class[0]) * 5.0)
    direction = (xy[1] - xy[0]) / 3.5
    assert abs(direction @ [np.cos(normal), np.sin(normal)]) < 1e-5
    assert np.cos(normal) * direction[1] - np.sin(normal) * direction[0] > 0


@pytest.mark.parametrize("backend", ["cpu", "gpu"])
def test_experiment_equals_a_plain_loop_over_runs(fitted, backend, monkeypatch):
    """On the CPU with two lanes and two jobs a call (three calls, both cores), and on a GPU's
    plan (`call_plan`: one call at a time, as many lanes as the call has jobs: a GPU's 8192
    would idle here), the decisions are the plain loop's."""
    likelihood, params, environment = fitted
    key = jax.random.PRNGKey(11)
    thresholds = [0.3, 0.9]
    lanes, workers = [], []
    if backend == "gpu":
        compiled, pool = experiment._compiled_runs, experiment.ThreadPoolExecutor

        def counted_lanes(*args, **settings):
            lanes.append(settings["n_lanes"])
            return compiled(*args, **settings)

        def counted_workers(n):
            workers.append(n)
            return pool(n)

        monkeypatch.setattr(experiment.jax, "default_backend", lambda: "gpu")
        monkeypatch.setattr(experiment, "_compiled_runs", counted_lanes)
        monkeypatch.setattr(experiment, "ThreadPoolExecutor", counted_workers)
    plan = {"n_lanes": 2, "runs_per_call": 2} if backend == "cpu" else {}
    results = run_experiment(likelihood, params, environment, thresholds=thresholds, n_runs=3,
                             n_decisions=4, key=key, progress=False, **plan)  # fmt: skip
    if backend == "gpu":  # the strategy's 6 jobs in one call on 6 lanes, one thread
        assert (lanes, workers) == ([6], [1])
    observe = environment.observer(likelihood, params)
    # every strategy and threshold shares run i's key: the runs are paired, and say so
    np.testing.assert_array_equal(results.run_key, np.asarray(jax.random.split(key, 3)))
    assert "paired" in results.attrs["pairing"]
    for i, run_key in enumerate(jax.random.split(key, 3)):
        for j, threshold in enumerate(thresholds):
            record = run(run_key, threshold, observe=observe, n_decisions=4, max_taps=50,
                         step_mm=CIRCLE.perimeter_mm / 72)  # fmt: skip
            got = results.isel(strategy=0, threshold=j, run=i)
            np.testing.assert_array_equal(got.taps, record.taps)
            np.testing.assert_array_equal(got.angle_deg, np.asarray(record.angle_class) * 5.0)
            np.testing.assert_allclose(got.x_mm, record.x_mm, rtol=1e-6)


def test_the_call_plan_is_the_devices_where_not_given():
    assert call_plan("cpu") == CallPlan(64, 2000, usable_cores())
    assert call_plan("cpu", n_lanes=8, runs_per_call=100) == CallPlan(8, 100, usable_cores())
    assert call_plan("gpu") == CallPlan(ACCELERATOR_LANES, 8 * ACCELERATOR_LANES, 1)
    assert call_plan("gpu", n_lanes=1000) == CallPlan(1000, 8000, 1)


def test_experiments_alike_share_one_compiled_program(fitted, default_pair):
    """A second experiment with equal settings (another environment on the same recordings,
    another fit's arrays) traces and compiles nothing: a sweep's cells pay for one program. A
    strategy that holds arrays (a prior from a file) cannot be a key: it is traced afresh."""
    likelihood, params, environment = fitted
    settings = dict(thresholds=[0.5], n_runs=2, n_decisions=2, progress=False)
    run_experiment(likelihood, params, environment, **settings)
    events = []

    def listen(name, seconds, **kwargs):
        events.append(name)

    jax.monitoring.register_event_duration_secs_listener(listen)
    try:
        refit = jax.tree.map(np.array, params)  # copies: other arrays, the same shapes
        run_experiment(likelihood, refit, DatasetEnvironment(default_pair[1]), **settings)
        alike = list(events)
        prior = ClassPrior(angle_probs=np.full(SPACE.n_angles, 1 / SPACE.n_angles))
        run_experiment(likelihood, params, environment, strategies=[Active(class_prior=prior)],
                       **settings)  # fmt: skip
    finally:
        jax.monitoring.unregister_event_duration_listener(listen)
    assert not [name for name in alike if "/compile/" in name], alike
    assert "/jax/core/compile/jaxpr_trace_duration" in events[len(alike) :]


def test_the_paper_experiment_on_the_default_data(default_pair):
    """Section 4.1 in small, with the paper's histogram on the default sessions: errors fall and
    reaction times rise with the threshold (runs start within the central half of the band);
    past beta = 0.5 the error levels off (within a class)."""
    likelihood = HistogramLikelihood()
    params, environment = likelihood.fit(default_pair[0]), DatasetEnvironment(default_pair[1])
    results = run_experiment(likelihood, params, environment, thresholds=[0.0, 0.5, 0.99],
                             n_runs=12, n_decisions=24, start_spread_mm=4.5,
                             progress=False)  # fmt: skip
    mean = results.mean(("run", "decision")).isel(strategy=0)
    angle, position, taps = (mean[v].values for v in ("angle_error_deg", "position_error_mm",
                                                       "taps"))  # fmt: skip
    assert np.all(results.taps.sel(threshold=0.0) == 1)
    assert angle[0] > 2 * max(angle[1], angle[2]) and position[0] > position[2]
    assert taps[0] < taps[1] < taps[2]
    assert angle[2] < 25 and position[2] < 2.0 and 5 <= taps[2] <= 45
    offset = np.abs(results.true_offset_mm.isel(strategy=0))
    assert float(offset.sel(threshold=0.99).median()) < 1.5  # on the edge all the way round
    # beta = 0 loses the contour: more decisions off the band, the sensor further from the edge
    lost = results.lost.isel(strategy=0).mean(("run", "decision"))
    assert float(lost.sel(threshold=0.0)) > float(lost.sel(threshold=0.99))
    assert float(offset.sel(threshold=0.0).mean()) > 2.5 * float(offset.sel(threshold=0.99).mean())


def test_bad_experiment_input_is_refused(fitted):
    likelihood, params, environment = fitted
    with pytest.raises(ValueError, match="thresholds must be a non-empty vector in"):
        run_experiment(likelihood, params, environment, thresholds=[0.5, 1.2], progress=False)
    with pytest.raises(ValueError, match="unknown strategy 'lazy'"):
        run_experiment(likelihood, params, environment, strategies=["lazy"], progress=False)
    with pytest.raises(ValueError, match="n_runs"):
        run_experiment(likelihood, params, environment, n_runs=0, progress=False)
    with pytest.raises(ValueError, match="reposition must be one of"):
        run_experiment(likelihood, params, environment, reposition="sideways", progress=False)
    wrong = type(params)(*(field[:36] for field in params))
    with pytest.raises(ValueError, match="fitted for 36 x 18"):
        run_experiment(likelihood, wrong, environment, progress=False)


def test_follow_edges_keeps_the_offset_from_one_edge_to_the_next():
    angles = jax.numpy.array([10.0, 95.0, 300.0, 43.0])
    record = jax.jit(partial(follow_edges, observe=oracle, strategy=Active(), classes=SPACE,
                             max_taps=1, u_fix=9, start_offset_mm=1.3))(jax.random.PRNGKey(0),
                                                                        0.0, angles)  # fmt: skip
    np.testing.assert_allclose(record.true_angle_deg, angles, atol=1e-4)
    np.testing.assert_allclose(record.true_offset_mm, 1.3, atol=1e-5)  # one tap: no move
    np.testing.assert_array_equal(record.true_angle_class, [2, 19, 60, 9])
    assert np.isnan(record.alpha).all() and np.isnan(record.prediction_correct).all()
    # with repositioning the sensor moves by u_fix - u_hat along the normal, here the true one
    moved = jax.jit(partial(follow_edges, observe=oracle, strategy=Active(), classes=SPACE,
                            max_taps=2, u_fix=9, start_offset_mm=1.3))(jax.random.PRNGKey(0),
                                                                       1.0, angles)  # fmt: skip
    np.testing.assert_allclose(moved.true_offset_mm, 0.3, atol=1e-4)


@pytest.mark.parametrize(
    "start_offset_mm, lost",
    [(0.0, False), (-8.99, False), (8.99, False), (-9.01, True), (9.01, True), (30.0, True)],
)
def test_a_decision_is_lost_off_the_band(start_offset_mm, lost):
    """Constructed paths: straight edges with the sensor kept at a known offset (one tap a
    decision, no repositioning). The band runs from 9 mm over the object to 9 mm over air."""
    record = jax.jit(partial(follow_edges, observe=oracle, strategy=Active(), classes=SPACE,
                             max_taps=1, u_fix=9, start_offset_mm=start_offset_mm))(
        jax.random.PRNGKey(0), 0.0, jax.numpy.array([10.0, 200.0]))  # fmt: skip
    np.testing.assert_array_equal(SPACE.off_band(record.true_offset_mm), [lost, lost])


def test_results_record_lost_decisions(fitted):
    likelihood, params, environment = fitted
    results = run_experiment(likelihood, params, environment, thresholds=[0.0], n_runs=4,
                             n_decisions=30, progress=False)  # fmt: skip
    assert results.attrs["reposition"] == "edge"  # the default, recorded with the results
    displacement = results.true_offset_mm + SPACE.edge_mm
    expected = (displacement < 0) | (displacement > SPACE.band_mm)
    np.testing.assert_array_equal(results.lost, expected)
