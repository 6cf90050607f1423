"""The lanes against a plain loop: each run decision by decision and tap by tap, in Python."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from palpate.adaptation import strategy_named
from palpate.exploration.contour import tangent_step
from palpate.exploration.lanes import DecisionRecord, run_lanes
from palpate.exploration.perception import active_perception
from palpate.models import ClassSpace
from palpate.world import Circle

SPACE = ClassSpace(n_angles=8, n_positions=6, position_step_mm=3.0, steps_per_position=1)
CIRCLE = Circle()
THRESHOLDS = np.array([0.0, 0.9, 0.5, 0.97, 0.3, 0.8, 0.6], np.float32)
STEP_MM = CIRCLE.perimeter_mm / SPACE.n_angles


def observe(key, angle_deg, offset_mm):
    """Noisy evidence for the pose's class: decisions of very different lengths."""
    true = SPACE.class_of(angle_deg, offset_mm + SPACE.edge_mm)
    noise = jax.random.normal(key, (SPACE.n_classes,))
    return 1.5 * jax.nn.one_hot(true, SPACE.n_classes) + noise


def pose_of(_, xy):
    return CIRCLE.edge_pose(xy[0], xy[1])


def next_xy(xy, angle, _):
    return tangent_step(xy, angle, STEP_MM, SPACE)


def plain_runs(kernel, keys, thresholds, starts, n_decisions, max_taps, reposition="edge"):
    """Every run in turn, every decision in turn, every tap in turn, moving along the edge's
    normal or (``reposition="perceived"``) the perceived one."""
    prior, tap, conclude = (jax.jit(f) for f in (kernel.prior, kernel.tap, kernel.conclude))
    rows = []
    for key, threshold, xy in zip(keys, thresholds, starts, strict=True):
        strategy, records = kernel.init(), []
        for decision in range(n_decisions):
            state, strategy = prior(strategy, xy)
            pose = pose_of(None, state.xy)
            while int(state.evidence.taps) < max_taps and not bool(state.evidence.crossed):
                pose = pose_of(None, state.xy)
                tap_key = jax.random.fold_in(jax.random.fold_in(key, decision),
                                             state.evidence.taps)  # fmt: skip
                normal = pose.angle_deg if reposition == "edge" else None
                state = tap(state, observe(tap_key, pose.angle_deg, pose.offset_mm), threshold,
                            normal)  # fmt: skip
            strategy, (angle, position, adaptation) = conclude(strategy, state)
            true_angle = SPACE.angle_class_of(pose.angle_deg)
            records.append([
                angle, position, true_angle,
                SPACE.position_class_of(pose.offset_mm + SPACE.edge_mm), pose.angle_deg,
                pose.offset_mm, state.evidence.taps, state.evidence.crossed, state.xy[0],
                state.xy[1], adaptation.delta, adaptation.alpha,
                np.nan if adaptation.predicted_angle < 0 else
                float(adaptation.predicted_angle == true_angle),
            ])  # fmt: skip
            xy = next_xy(state.xy, angle, None)
        rows.append(records)
    return DecisionRecord(*(np.array([[r[f] for r in run] for run in rows])
                            for f in range(len(DecisionRecord._fields))))  # fmt: skip


@pytest.fixture(scope="module")
def jobs():
    keys = jax.random.split(jax.random.PRNGKey(3), len(THRESHOLDS))
    offsets = np.linspace(-4.0, 4.0, len(THRESHOLDS))
    angles = np.linspace(0.0, 2 * np.pi, len(THRESHOLDS), endpoint=False)
    radius = CIRCLE.radius_mm + offsets
    starts = np.stack([CIRCLE.centre_x_mm + radius * np.cos(angles),
                       CIRCLE.centre_y_mm + radius * np.sin(angles)], -1)  # fmt: skip
    return keys, jnp.asarray(THRESHOLDS), jnp.asarray(starts, jnp.float32)


@pytest.mark.parametrize("strategy, reposition", [("active", "edge"), ("active", "perceived"),
                                                  ("weighted_posterior", "edge")])  # fmt: skip
def test_lanes_take_the_decisions_of_a_plain_loop(jobs, strategy, reposition):
    keys, thresholds, starts = jobs
    kernel = active_perception(strategy_named(strategy), SPACE, u_fix=3)
    expected = plain_runs(kernel, keys, thresholds, starts, n_decisions=5, max_taps=12,
                          reposition=reposition)  # fmt: skip
    assert len(np.unique(expected.taps)) > 4  # decisions of many lengths: lanes fall out of step
    for n_lanes in (1, 3, 8):
        got = jax.jit(lambda k, t, s, n_lanes=n_lanes: run_lanes(
            k, t, s, jnp.zeros(5), len(THRESHOLDS), kernel=kernel, pose_of=pose_of,
            next_xy=next_xy, observe=observe, classes=SPACE, max_taps=12, n_lanes=n_lanes,
            reposition=reposition,
        ))(keys, thresholds, starts)  # fmt: skip
        for field, want, have in zip(DecisionRecord._fields, expected, got, strict=True):
            message = f"{field}, {n_lanes} lanes"
            if np.issubdtype(have.dtype, np.floating):  # mm and degrees: float32 rounding
                np.testing.assert_allclose(have, want, atol=1e-4, err_msg=message)
            else:
                np.testing.assert_array_equal(have, want, err_msg=message)


def test_runs_past_the_count_are_not_run(jobs):
    keys, thresholds, starts = jobs
    kernel = active_perception(strategy_named("active"), SPACE, u_fix=3)
    got = run_lanes(keys, thresholds, starts, jnp.zeros(4), 3, kernel=kernel, pose_of=pose_of,
                    next_xy=next_xy, observe=observe, classes=SPACE, max_taps=12,
                    n_lanes=2)  # fmt: skip
    assert np.all(np.asarray(got.taps[:3]) >= 1) and np.all(np.asarray(got.taps[3:]) == 0)
    expected = plain_runs(kernel, keys[:3], thresholds[:3], starts[:3], n_decisions=4,
                          max_taps=12)  # fmt: skip
    np.testing.assert_array_equal(got.taps[:3], expected.taps)
