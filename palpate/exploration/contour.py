"""Active perception and contour following for one run (Eq. 1-10, the paper's Figure 4).

A run is a sequence of decisions from a random start near the edge, each driven through the
kernel of `palpate.exploration.perception`: the strategy's prior, taps until the largest angle
marginal exceeds the threshold (or ``max_taps``) with the sensor repositioned by ``u_fix - u_hat``
position classes along the estimated edge normal between them (Eq. 9-10), and the strategy's
conclusion. After a decision the sensor steps ``step_mm`` along the perceived edge's tangent
(counter-clockwise). Pure and jittable: experiments vmap it over runs.
"""

from __future__ import annotations

from functools import partial
from typing import NamedTuple

import jax
import jax.numpy as jnp

from palpate.adaptation.strategies import Strategy
from palpate.exploration.perception import Perception, PerceptionState, active_perception, unit
from palpate.inference.evidence import tap_until
from palpate.models.classes import ClassSpace
from palpate.types import (
    XY,
    Array,
    ArrayLike,
    Bool,
    Float,
    Int,
    IntScalar,
    Observe,
    PRNGKeyArray,
    Scalar,
)
from palpate.world.objects import Contour, EdgePose

__all__ = [
    "START_SPREAD_MM",
    "DecisionRecord",
    "follow_contour",
    "follow_edges",
    "following_defaults",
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

    angle_class: Int[Array, " n_decisions"]
    position_class: Int[Array, " n_decisions"]
    true_angle_class: Int[Array, " n_decisions"]
    true_position_class: Int[Array, " n_decisions"]
    true_angle_deg: Float[Array, " n_decisions"]
    true_offset_mm: Float[Array, " n_decisions"]
    taps: Int[Array, " n_decisions"]
    decided: Bool[Array, " n_decisions"]
    x_mm: Float[Array, " n_decisions"]
    y_mm: Float[Array, " n_decisions"]
    delta: Float[Array, " n_decisions"]
    alpha: Float[Array, " n_decisions"]
    prediction_correct: Float[Array, " n_decisions"]


START_SPREAD_MM = 4.434047577735392


def start_position(key: PRNGKeyArray, contour: Contour, spread_mm: float = START_SPREAD_MM) -> XY:
    """A random start: a uniform point of the edge, then a uniform offset within ``spread_mm``
    of it along the normal. The paper says only that the start is random; the default is fitted
    with the simulated world (`palpate.analysis.calibration`), a little wider than the central
    half of the band (4.5 mm), so some runs start where the taxels barely reach the edge."""
    k_where, k_depth = jax.random.split(key)
    edge = jnp.stack(contour.boundary(jax.random.uniform(k_where)))
    normal = contour.edge_pose(edge[0], edge[1]).angle_deg
    offset = jax.random.uniform(k_depth, minval=-spread_mm, maxval=spread_mm)
    return edge + offset * unit(normal)


def following_defaults(contour: Contour, classes: ClassSpace, step_mm: float | None = None,
                       u_fix: int | None = None) -> tuple[float, int]:  # fmt: skip
    """``(step_mm, u_fix)`` with the defaults filled in: a step of one angle class of the
    contour's perimeter, and the position class that holds the edge."""
    step_mm = contour.perimeter_mm / classes.n_angles if step_mm is None else step_mm
    return step_mm, int(classes.position_class_of(classes.edge_mm)) if u_fix is None else u_fix


def tangent_step(xy: XY, angle_class: IntScalar, step_mm: float, classes: ClassSpace) -> XY:
    """The position ``step_mm`` along the tangent of an edge whose normal is ``angle_class``
    (counter-clockwise): where contour following goes after a decision."""
    return xy + step_mm * unit(angle_class * classes.angle_step_deg + 90.0)


class _Taps(NamedTuple):
    """The loop state of one decision's taps: the kernel's state and the pose of the last tap
    (what the decision is scored against)."""

    state: PerceptionState
    pose: EdgePose


def _perceive(key, threshold, state, *, kernel: Perception, pose_at, observe,
              max_taps: int) -> _Taps:  # fmt: skip
    """One decision's taps: ``kernel.tap`` at the pose of each until the threshold is crossed or
    ``max_taps`` (`palpate.inference.tap_until`)."""

    def tap(loop: _Taps) -> _Taps:
        pose = pose_at(loop.state.xy)
        log_lik = observe(jax.random.fold_in(key, loop.state.evidence.taps), pose.angle_deg,
                          pose.offset_mm)  # fmt: skip
        return _Taps(kernel.tap(loop.state, log_lik, threshold), pose)

    return tap_until(tap, _Taps(state, pose_at(state.xy)), max_taps=max_taps,
                     evidence=lambda loop: loop.state.evidence)  # fmt: skip


def _decisions(key, threshold, targets, start, *, pose_of, next_xy, strategy,
               classes: ClassSpace, u_fix: int, **perceive) -> DecisionRecord:  # fmt: skip
    """Decisions scanned over ``targets``, one each: the kernel's prior, its taps at
    ``pose_of(target)``, its conclusion, then ``next_xy`` for the next one."""
    kernel = active_perception(strategy, classes, u_fix=u_fix)

    def decision(carry, indexed):
        index, target = indexed
        xy, strategy_state = carry
        state, strategy_state = kernel.prior(strategy_state, xy)
        state, pose = _perceive(jax.random.fold_in(key, index), threshold, state, kernel=kernel,
                                pose_at=partial(pose_of, target), **perceive)  # fmt: skip
        strategy_state, (angle, position, adaptation) = kernel.conclude(strategy_state, state)
        true_angle = classes.angle_class_of(pose.angle_deg)
        xy = state.xy
        record = DecisionRecord(
            angle, position, true_angle,
            classes.position_class_of(pose.offset_mm + classes.edge_mm),
            pose.angle_deg, pose.offset_mm, state.evidence.taps, state.evidence.crossed,
            xy[0], xy[1], adaptation.delta, adaptation.alpha,
            jnp.where(adaptation.predicted_angle < 0, jnp.nan,
                      adaptation.predicted_angle == true_angle).astype(jnp.float32),
        )  # fmt: skip
        return (next_xy(xy, angle, target), strategy_state), record

    n = jax.tree.leaves(targets)[0].shape[0]
    _, records = jax.lax.scan(decision, (start, kernel.init()), (jnp.arange(n), targets))
    return records


def follow_contour(
    key: PRNGKeyArray, threshold: Scalar, *, observe: Observe, strategy: Strategy,
    contour: Contour, classes: ClassSpace, n_decisions: int, max_taps: int, step_mm: float,
    u_fix: int, start_spread_mm: float = START_SPREAD_MM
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
    key: PRNGKeyArray, threshold: Scalar, angles_deg: Float[ArrayLike, " n_decisions"], *,
    observe: Observe, strategy: Strategy, classes: ClassSpace, max_taps: int, u_fix: int,
    start_offset_mm: float = 0.0
) -> DecisionRecord:  # fmt: skip
    """Decisions on a sequence of straight edges, one per decision, whose normals point at
    ``angles_deg`` ``[n_decisions]``: a traversal with any angle sequence (a constant turn, random
    jumps), without the geometry of an object. Each edge passes through the origin; the sensor
    starts ``start_offset_mm`` from the first and keeps its offset from one edge to the next.
    """
    angles_deg = jnp.asarray(angles_deg, jnp.float32)

    def pose_of(target, xy):
        angle, _ = target
        return EdgePose(jnp.mod(angle, 360.0), xy @ unit(angle))

    def keep_offset(xy, _, target):
        angle, next_angle = target
        return (xy @ unit(angle)) * unit(next_angle)

    return _decisions(
        key, threshold, (angles_deg, jnp.roll(angles_deg, -1)),
        start_offset_mm * unit(angles_deg[0]), pose_of=pose_of, next_xy=keep_offset,
        strategy=strategy, classes=classes, observe=observe, max_taps=max_taps, u_fix=u_fix,
    )  # fmt: skip
