"""Active perception and contour following for one run (Eq. 1-10, the paper's Figure 4A).

A run is a sequence of decisions from a random start near the edge. Within a decision the sensor
taps until the largest angle marginal exceeds the threshold (or ``max_taps``); between taps it is
repositioned by ``u_fix - u_hat`` position classes along the estimated edge normal (Eq. 9-10) and
the belief's position axis is shifted by that move (the filter's transition). After a decision it
steps ``step_mm`` along the perceived edge's tangent (counter-clockwise). Pure and jittable:
experiments vmap it over runs and thresholds.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from palpate.inference.filtering import filter_step, map_estimate
from palpate.models.classes import ClassSpace

__all__ = ["DecisionRecord", "follow_contour", "start_position"]


class DecisionRecord(NamedTuple):
    """What a run records per decision, each field ``[n_decisions]``.

    Attributes:
        angle_class, position_class: the perceived classes (MAP of the decision's posterior).
        true_angle_class, true_position_class: the classes of the pose of the decision's last tap.
        true_angle_deg, true_offset_mm: that pose itself (offset from the edge, not clamped).
        taps: taps used (the reaction time); decided: whether the threshold was crossed.
        x_mm, y_mm: the sensor's position at the decision (the path).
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


def _unit(angle_deg):
    a = jnp.deg2rad(angle_deg)
    return jnp.stack([jnp.cos(a), jnp.sin(a)])


def start_position(key, contour, classes: ClassSpace):
    """A random start: a uniform point of the edge, then a uniform displacement within the
    central half of the band, where the taxels reach the edge (on the flat surface or in air
    the angle cannot be perceived, so a start there is lost from the outset)."""
    k_where, k_depth = jax.random.split(key)
    edge = jnp.stack(contour.boundary(jax.random.uniform(k_where)))
    normal = contour.edge_pose(edge[0], edge[1]).angle_deg
    quarter = classes.band_mm / 4
    offset = jax.random.uniform(k_depth, minval=-quarter, maxval=quarter)
    return edge + offset * _unit(normal)


def follow_contour(
    key, threshold, *, observe, strategy, contour, classes: ClassSpace, n_decisions: int,
    max_taps: int, step_mm: float, u_fix: int
) -> DecisionRecord:  # fmt: skip
    """One run of ``n_decisions`` decisions at one belief threshold.

    Args:
        key: PRNG key of the run (its start and every tap).
        threshold: the belief threshold beta.
        observe: ``(key, angle_deg, offset_mm) -> log_lik [n_classes]``, from an environment.
        strategy: a `palpate.adaptation.Strategy`.
        contour: the object followed.
        u_fix: the position class active perception moves the sensor to.
    """
    k_start, k_run = jax.random.split(key)
    step_class_mm = classes.position_step_mm

    def tap_step(state):
        t, log_belief, belief, xy, move, _, key_decision, pose = state
        pose = contour.edge_pose(xy[0], xy[1])
        log_lik = observe(jax.random.fold_in(key_decision, t), pose.angle_deg, pose.offset_mm)
        log_belief, belief, position_probs, angle_probs = filter_step(
            log_belief, belief, move, log_lik, classes
        )
        crossed = angle_probs.max() > threshold  # Eq. 8
        angle, position = jnp.argmax(angle_probs), jnp.argmax(position_probs)  # Eq. 8-9
        # Eq. 10: reposition towards u_fix along the estimated normal, unless decided
        move = jnp.where(crossed, 0, u_fix - position)
        xy = xy + move * step_class_mm * _unit(angle * classes.angle_step_deg)
        return t + 1, log_belief, belief, xy, move, crossed, key_decision, pose

    def running(state):
        t, *_, crossed, _, _ = state
        return (t < max_taps) & ~crossed

    def decision(carry, index):
        xy, strategy_state = carry
        key_decision = jax.random.fold_in(k_run, index)
        prior = strategy.prior(strategy_state, classes)
        init = (0, prior, jnp.exp(prior), xy, 0, False, key_decision,
                contour.edge_pose(xy[0], xy[1]))  # fmt: skip
        taps, belief, _, xy, _, crossed, _, pose = jax.lax.while_loop(running, tap_step, init)
        belief, strategy_state = strategy.conclude(strategy_state, belief, classes)
        angle, position = map_estimate(belief, classes)
        record = DecisionRecord(
            angle, position,
            classes.angle_class_of(pose.angle_deg),
            classes.position_class_of(pose.offset_mm + classes.edge_mm),
            pose.angle_deg, pose.offset_mm, taps, crossed, xy[0], xy[1],
        )  # fmt: skip
        tangent = _unit(angle * classes.angle_step_deg + 90.0)
        return (xy + step_mm * tangent, strategy_state), record

    start = start_position(k_start, contour, classes)
    _, records = jax.lax.scan(decision, (start, strategy.init(classes)), jnp.arange(n_decisions))
    return records
