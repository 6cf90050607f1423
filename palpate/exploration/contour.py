"""Active perception and contour following for one run (Eq. 1-10, the paper's Figure 4).

A run is a sequence of decisions from a random start near the edge. Each starts from the
strategy's prior and ends with the strategy's conclusion. Within a decision the sensor
taps until the largest angle marginal exceeds the threshold (or ``max_taps``); between taps it is
repositioned by ``u_fix - u_hat`` position classes along the estimated edge normal (Eq. 9-10) and
the belief's position axis is shifted by that move (the filter's transition). After a decision it
steps ``step_mm`` along the perceived edge's tangent (counter-clockwise). Pure and jittable:
experiments vmap it over runs.
"""

from __future__ import annotations

from functools import partial
from typing import NamedTuple

import jax
import jax.numpy as jnp

from palpate.exploration.objects import EdgePose
from palpate.inference.filtering import extend_belief, filter_step, fold_belief, map_estimate
from palpate.models.classes import ClassSpace

__all__ = [
    "START_SPREAD_MM",
    "DecisionRecord",
    "follow_contour",
    "follow_edges",
    "following_defaults",
    "perception_step",
    "start_position",
    "tangent_step",
]


class DecisionRecord(NamedTuple):
    """What a run records per decision, each field ``[n_decisions]``.

    Attributes:
        angle_class, position_class: the perceived classes (MAP of the decision's posterior).
        true_angle_class, true_position_class: the classes of the pose of the decision's last tap.
        true_angle_deg, true_offset_mm: that pose itself (offset from the edge, not clamped).
        taps: taps used (the reaction time); decided: whether the threshold was crossed.
        x_mm, y_mm: the sensor's position at the decision (the path).
        delta, alpha: the strategy's shift and confidence (`palpate.adaptation.Adaptation`).
        prediction_correct: 1 where the prediction's most probable angle class was the true
            one, 0 where not, NaN where the strategy made no prediction.
    """

    angle_class: jnp.ndarray
    position_class: jnp.ndarray
    true_angle_class: jnp.ndarray
    true_position_class: jnp.ndarray
    true_angle_deg: jnp.ndarray
    true_offset_mm: jnp.ndarray
    taps: jnp.ndarray
    decided: jnp.ndarray
    x_mm: jnp.ndarray
    y_mm: jnp.ndarray
    delta: jnp.ndarray
    alpha: jnp.ndarray
    prediction_correct: jnp.ndarray


def _unit(angle_deg):
    a = jnp.deg2rad(angle_deg)
    return jnp.stack([jnp.cos(a), jnp.sin(a)])


START_SPREAD_MM = 4.434047577735392


def start_position(key, contour, spread_mm: float = START_SPREAD_MM):
    """A random start: a uniform point of the edge, then a uniform offset within ``spread_mm``
    of it along the normal. The paper says only that the start is random; the default is fitted
    with the simulated world (`palpate.analysis.calibration`), a little wider than the central
    half of the band (4.5 mm), so some runs start where the taxels barely reach the edge."""
    k_where, k_depth = jax.random.split(key)
    edge = jnp.stack(contour.boundary(jax.random.uniform(k_where)))
    normal = contour.edge_pose(edge[0], edge[1]).angle_deg
    offset = jax.random.uniform(k_depth, minval=-spread_mm, maxval=spread_mm)
    return edge + offset * _unit(normal)


def perception_step(log_belief, belief, move, xy, log_lik, threshold, *, classes: ClassSpace,
                    u_fix: int):  # fmt: skip
    """One tap of active perception: the filter (shift by the last ``move``, then Bayes with
    ``log_lik``), the decision rule (Eq. 8) and the next move (Eq. 9-10), ``u_fix -`` the most
    probable position along the estimated normal (past the band's ends too), none once decided.

    Args:
        log_belief, belief: the tracked belief (`palpate.inference.extend_belief`),
            ``[n_angles * n_tracked]``.
        move: the move made since the last tap (position classes); xy: where the tap was,
            ``[2]``; log_lik: the tap's ``[n_classes]``.

    Returns:
        ``(log_belief, belief, move, xy, crossed)``: the tracked posterior (log and
        probabilities), the move, the position to tap next, whether the threshold was crossed.
    """
    log_belief, belief, position_probs, angle_probs = filter_step(
        log_belief, belief, move, log_lik, classes
    )
    crossed = angle_probs.max() > threshold  # Eq. 8
    angle = jnp.argmax(angle_probs)  # Eq. 8-9
    position = jnp.argmax(position_probs) - classes.margin
    move = jnp.where(crossed, 0, u_fix - position)  # Eq. 10
    xy = xy + move * classes.position_step_mm * _unit(angle * classes.angle_step_deg)
    return log_belief, belief, move, xy, crossed


def following_defaults(contour, classes: ClassSpace, step_mm: float | None = None,
                       u_fix: int | None = None) -> tuple[float, int]:  # fmt: skip
    """``(step_mm, u_fix)`` with the defaults filled in: a step of one angle class of the
    contour's perimeter, and the position class that holds the edge."""
    step_mm = contour.perimeter_mm / classes.n_angles if step_mm is None else step_mm
    return step_mm, int(classes.position_class_of(classes.edge_mm)) if u_fix is None else u_fix


def tangent_step(xy, angle_class, step_mm: float, classes: ClassSpace):
    """The position ``step_mm`` along the tangent of an edge whose normal is ``angle_class``
    (counter-clockwise): where contour following goes after a decision."""
    return xy + step_mm * _unit(angle_class * classes.angle_step_deg + 90.0)


def _perceive(key, threshold, log_prior, xy, *, pose_at, observe, classes: ClassSpace,
              max_taps: int, u_fix: int):  # fmt: skip
    """One decision of active perception from ``xy``: `perception_step` at every tap until the
    threshold is crossed or ``max_taps``.

    Returns:
        ``(taps, log_posterior, xy, crossed, pose)`` at the last tap, the posterior over the
        classes (`palpate.inference.fold_belief`).
    """

    def tap_step(state):
        t, log_belief, belief, xy, move, _, pose = state
        pose = pose_at(xy)
        log_lik = observe(jax.random.fold_in(key, t), pose.angle_deg, pose.offset_mm)
        log_belief, belief, move, xy, crossed = perception_step(
            log_belief, belief, move, xy, log_lik, threshold, classes=classes, u_fix=u_fix
        )
        return t + 1, log_belief, belief, xy, move, crossed, pose

    def running(state):
        t, *_, crossed, _ = state
        return (t < max_taps) & ~crossed

    init = (0, *extend_belief(log_prior, classes), xy, 0, False, pose_at(xy))
    taps, log_posterior, _, xy, _, crossed, pose = jax.lax.while_loop(running, tap_step, init)
    return taps, fold_belief(log_posterior, classes), xy, crossed, pose


def _decisions(key, threshold, targets, start, *, pose_of, next_xy, strategy,
               classes: ClassSpace, **perceive) -> DecisionRecord:  # fmt: skip
    """Decisions scanned over ``targets``, one each: the strategy's prior, active perception at
    ``pose_of(target)``, the strategy's conclusion, then ``next_xy`` for the next one."""

    def decision(carry, indexed):
        index, target = indexed
        xy, strategy_state = carry
        log_prior, strategy_state = strategy.prior(strategy_state, classes)
        taps, log_posterior, xy, crossed, pose = _perceive(
            jax.random.fold_in(key, index), threshold, log_prior, xy,
            pose_at=partial(pose_of, target), classes=classes, **perceive,
        )  # fmt: skip
        belief, strategy_state, adaptation = strategy.conclude(strategy_state, log_posterior,
                                                               classes)  # fmt: skip
        angle, position = map_estimate(belief, classes)
        true_angle = classes.angle_class_of(pose.angle_deg)
        record = DecisionRecord(
            angle, position, true_angle,
            classes.position_class_of(pose.offset_mm + classes.edge_mm),
            pose.angle_deg, pose.offset_mm, taps, crossed, xy[0], xy[1],
            adaptation.delta, adaptation.alpha,
            jnp.where(adaptation.predicted_angle < 0, jnp.nan,
                      adaptation.predicted_angle == true_angle).astype(jnp.float32),
        )  # fmt: skip
        return (next_xy(xy, angle, target), strategy_state), record

    n = jax.tree.leaves(targets)[0].shape[0]
    carry = (start, strategy.init(classes))
    _, records = jax.lax.scan(decision, carry, (jnp.arange(n), targets))
    return records


def follow_contour(
    key, threshold, *, observe, strategy, contour, classes: ClassSpace, n_decisions: int,
    max_taps: int, step_mm: float, u_fix: int, start_spread_mm: float = START_SPREAD_MM
) -> DecisionRecord:  # fmt: skip
    """One run of ``n_decisions`` decisions at one belief threshold.

    Args:
        key: PRNG key of the run (its start and every tap).
        threshold: the belief threshold beta.
        observe: ``(key, angle_deg, offset_mm) -> log_lik [n_classes]``, from an environment.
        strategy: a `palpate.adaptation.Strategy`.
        contour: the object followed.
        u_fix: the position class active perception moves the sensor to.
        start_spread_mm: the run starts within this distance of the edge (`start_position`).
    """
    k_start, k_run = jax.random.split(key)

    return _decisions(
        k_run, threshold, jnp.zeros(n_decisions), start_position(k_start, contour, start_spread_mm),
        pose_of=lambda _, xy: contour.edge_pose(xy[0], xy[1]),
        next_xy=lambda xy, angle, _: tangent_step(xy, angle, step_mm, classes),
        strategy=strategy, classes=classes, observe=observe, max_taps=max_taps, u_fix=u_fix,
    )  # fmt: skip


def follow_edges(
    key, threshold, angles_deg, *, observe, strategy, classes: ClassSpace, max_taps: int,
    u_fix: int, start_offset_mm: float = 0.0
) -> DecisionRecord:  # fmt: skip
    """Decisions on a sequence of straight edges, one per decision, whose normals point at
    ``angles_deg`` ``[n_decisions]``: a traversal with any angle sequence (a constant turn, random
    jumps), without the geometry of an object. Each edge passes through the origin; the sensor
    starts ``start_offset_mm`` from the first and keeps its offset from one edge to the next.
    """
    angles_deg = jnp.asarray(angles_deg, jnp.float32)

    def pose_of(target, xy):
        angle, _ = target
        return EdgePose(jnp.mod(angle, 360.0), xy @ _unit(angle))

    def keep_offset(xy, _, target):
        angle, next_angle = target
        return (xy @ _unit(angle)) * _unit(next_angle)

    return _decisions(
        key, threshold, (angles_deg, jnp.roll(angles_deg, -1)),
        start_offset_mm * _unit(angles_deg[0]), pose_of=pose_of, next_xy=keep_offset,
        strategy=strategy, classes=classes, observe=observe, max_taps=max_taps, u_fix=u_fix,
    )  # fmt: skip
