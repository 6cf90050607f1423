import jax
import jax.numpy as jnp
import numpy as np
import pytest

from palpate.adaptation import strategy_named
from palpate.exploration import follow_contour
from palpate.exploration.contour import start_position
from palpate.inference import angle_marginal
from palpate.inference.evidence import posterior
from palpate.io import datasets
from palpate.io.live import LivePerception, run_live
from palpate.io.rig import simulated_rig
from palpate.io.session import Session, read_session, replay
from palpate.models import GaussianLikelihood
from palpate.world.objects import Circle
from palpate.world.protocols import Workspace

TAP_KEY = jax.random.PRNGKey(7)


class PosePlatform:
    """Taps that depend on the pose alone (a recorded tap per class), as the scan's observer."""

    workspace = Workspace()

    def __init__(self, environment, contour, start):
        self.environment, self.contour, self.xy = environment, contour, tuple(start)

    def move_to(self, x_mm, y_mm):
        self.xy = (float(x_mm), float(y_mm))

    def position(self):
        return self.xy

    def tap(self):
        pose = self.contour.edge_pose(*jnp.asarray(self.xy, jnp.float32))
        return np.asarray(self.environment.tap(TAP_KEY, pose.angle_deg, pose.offset_mm))


@pytest.mark.parametrize("name", ["active", "weighted_posterior"])
def test_the_live_loop_takes_the_decisions_of_the_simulated_experiment(fitted, name):
    likelihood, params, environment = fitted
    contour, strategy, key = Circle(), strategy_named(name, "bayes"), jax.random.PRNGKey(5)
    perception = LivePerception(likelihood, params, strategy, threshold=0.9, max_taps=6)

    def observe(_, angle_deg, offset_mm):
        return likelihood.log_likelihood(params, environment.tap(TAP_KEY, angle_deg, offset_mm))

    record = follow_contour(  # a rig moves along the perceived normal: it knows no other
        key, np.float32(0.9), observe=observe, strategy=strategy, contour=contour,
        classes=environment.classes, n_decisions=8, max_taps=6, step_mm=perception.step_mm,
        u_fix=perception.u_fix, reposition="perceived",
    )  # fmt: skip
    k_start, _ = jax.random.split(key)  # follow_contour's start
    start = np.asarray(start_position(k_start, contour), float)
    decisions = run_live(PosePlatform(environment, contour, start), perception, n_decisions=8)
    np.testing.assert_array_equal([d.angle_deg for d in decisions], record.angle_class * 5.0)
    np.testing.assert_array_equal([d.taps for d in decisions], record.taps)
    np.testing.assert_allclose([d.x_mm for d in decisions], record.x_mm, atol=1e-4)
    np.testing.assert_allclose([d.y_mm for d in decisions], record.y_mm, atol=1e-4)
    assert any(d.taps > 1 for d in decisions)  # repositioning was exercised


def test_the_live_loop_follows_the_circle_over_a_faulty_virtual_bus(perception, tmp_path):
    circle = Circle()
    session = Session(tmp_path / "session", {"likelihood": "gaussian-full"})
    with simulated_rig(jax.random.PRNGKey(2), start_mm=circle.point(0.0, 0.0), stimulus=circle,
                       fault_rate=0.03, listeners=[session.frames]) as rig:  # fmt: skip
        decisions = run_live(rig, perception, n_decisions=12, session=session)
        spoilt, dropped = rig.tapper.spoilt, rig.sensor.dropped
    session.close()
    # a quarter of the circle (12 of 72 angle classes), edge after edge
    true = [float(circle.edge_pose(d.x_mm, d.y_mm).angle_deg) for d in decisions]
    errors = np.abs((np.array([d.angle_deg for d in decisions]) - true + 180) % 360 - 180)
    assert errors.max() <= 10.0 and np.mean(errors) < 5.0
    assert true[-1] > 45.0  # it went round, counter-clockwise
    assert spoilt > 20 and sum(dropped.values()) >= spoilt  # each spoilt frame costs one or two
    assert dropped["bad_header"] > 0 and dropped["bad_dlc"] > 0 and dropped["orphan_tail"] > 0
    assert all(d.latency_ms < 1000 for d in decisions)

    recording = read_session(tmp_path / "session")
    assert recording.status == "completed"
    assert all(recording.dropped[k] >= n for k, n in dropped.items())  # the log holds them all
    assert len(recording.taps) == sum(d.taps for d in decisions)
    replayed, left = replay(recording, perception)
    assert left == 0 and [d.angle_deg for d in replayed] == [d.angle_deg for d in decisions]
    assert [r["angle_deg"] for r in recording.decisions] == [d.angle_deg for d in decisions]
    taps = datasets.load(tmp_path / "session" / "taps.nc")
    np.testing.assert_array_equal(taps["taps"].values, recording.taps)
    np.testing.assert_allclose(taps["x_mm"].values[0], circle.point(0.0, 0.0)[0])


class Blind(GaussianLikelihood):
    """A likelihood that rules out every class (what NaN parameters amount to at a tap)."""

    def log_likelihood(self, params, taps):
        return jnp.full((*taps.shape[:-2], 1296), -jnp.inf)


def test_the_pictures_angle_belief_is_the_posteriors(fitted):
    """The live picture's angle belief, read off the start classes, is the angle marginal of the
    belief where the sensor is now, after taps that moved it."""
    likelihood, params, environment = fitted
    perception = LivePerception(likelihood, params, strategy_named("active"), threshold=1.0)
    state, _ = perception.prior(perception.init(), jnp.zeros(2, jnp.float32))
    for angle_deg, offset_mm in ((40.0, 3.0), (45.0, -1.0), (40.0, 0.5)):
        tap = environment.tap(TAP_KEY, jnp.float32(angle_deg), jnp.float32(offset_mm))
        state, *_ = perception.tap(params, state, np.asarray(tap), perception.threshold)
    assert int(state.evidence.moved) != 0
    expected = angle_marginal(posterior(state.evidence, environment.classes), environment.classes)
    np.testing.assert_allclose(perception.angle_belief(state), expected, atol=1e-6)


def test_nan_parameters_and_a_belief_gone_non_finite_send_no_move(fitted):
    likelihood, params, environment = fitted
    nan = params._replace(loc=params.loc * np.nan)
    with pytest.raises(ValueError, match="gaussian-full parameters: loc holds NaN"):
        LivePerception(likelihood, nan, strategy_named("active"), threshold=0.5)
    perception = LivePerception(Blind(covariance="full"), params, strategy_named("active"),
                                threshold=0.5)  # fmt: skip
    platform = PosePlatform(environment, Circle(), Circle().point(0.0, 0.0))
    moves = []
    platform.move_to = lambda x, y: moves.append((x, y))
    with pytest.raises(RuntimeError, match="decision 0: the belief or the next move is not finite"):
        run_live(platform, perception, n_decisions=2)
    assert moves == []
