"""Many runs of decisions on a fixed number of lanes, none waiting for another's taps.

A batch of runs vmapped over a scan of decisions, each a while loop of taps, makes every run
wait at every decision for the slowest run's taps (up to ``max_taps``), and every batch for its
longest run. Here each of ``n_lanes`` lanes carries one decision in progress: all running
lanes tap at once; a lane whose decision is over waits until ``n_lanes // 4`` lanes wait (or no
lane taps), and those are then advanced together (the strategy's conclusion, the record, the next
decision's prior, or the first of the next run from the queue). Concluding only the lanes that
need it keeps the cost of the strategies' conclusions per decision, not per tap.

Each run keeps its own keys (a decision's key is ``fold_in(run_key, decision)``, a tap's
``fold_in(decision_key, taps)``), so the lanes and the order of runs change no draw. They can
change the last bit of a float (XLA compiles each batch shape apart), which in the adaptive
strategies may, rarely, tip a later decision (docs/performance.md).
"""

from __future__ import annotations

from functools import partial
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp

from palpate.exploration.perception import Perception, PerceptionState
from palpate.inference.evidence import running, tap_exactly
from palpate.models.classes import ClassSpace
from palpate.types import XY, Array, Bool, Float, Int, IntScalar, PRNGKeyArray
from palpate.world.objects import EdgePose

__all__ = ["REPOSITION", "DecisionRecord", "check_reposition", "run_lanes"]

REPOSITION = {
    "edge": "along the edge's normal where the sensor stands: Eq. 10's u = u + pi(u_hat) moves "
    "the position alone, as on the paper's offline circle built from data",
    "perceived": "along the perceived angle's normal, all a rig knows, so a wrong angle moves "
    "the sensor along the edge too",
}
"""The normals active perception can move the sensor along between taps (Eq. 10)."""


def check_reposition(reposition: str) -> None:
    """ValueError unless ``reposition`` is one of `REPOSITION`."""
    if reposition not in REPOSITION:
        raise ValueError(f"reposition must be one of {sorted(REPOSITION)}, got {reposition!r}")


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


class _Lane(NamedTuple):
    """One lane: its run (``job``, the number of runs once the queue is empty), the decision in
    progress and its key, the strategy's state, the kernel's state and the pose of the last
    tap."""

    job: IntScalar
    decision: IntScalar
    key: PRNGKeyArray
    strategy: Any
    state: PerceptionState
    pose: EdgePose


def run_lanes(keys: PRNGKeyArray, thresholds: Float[Array, " n_jobs"], starts: XY,
              targets: Any, n_runs: IntScalar, *, kernel: Perception, pose_of, next_xy, observe,
              classes: ClassSpace, max_taps: int, n_lanes: int,
              reposition: str = "edge") -> DecisionRecord:  # fmt: skip
    """Runs of decisions over ``targets``, one decision per target, on ``n_lanes`` lanes.

    Args:
        keys, thresholds, starts: per run, ``[n_jobs]`` keys (of the decisions' taps), belief
            thresholds and starting positions ``[n_jobs, 2]``; only the first ``n_runs`` are run
            (a traced count, so calls padded to one size compile once).
        targets: a pytree of ``[n_decisions, ...]``, what each decision is of.
        kernel: the active-perception kernel (`palpate.exploration.perception`).
        pose_of: ``(target, xy) -> EdgePose``, the pose of a tap at ``xy``.
        next_xy: ``(xy, angle_class, target) -> xy``, where the next decision starts.
        observe: ``(key, angle_deg, offset_mm) -> lik``, a tap's log-likelihood ``[n_classes]``
            or `palpate.inference.TapLikelihood`.
        reposition: the normal Eq. 10 moves the sensor along (`REPOSITION`).

    Returns:
        a `DecisionRecord` of fields ``[n_jobs, n_decisions]`` (runs past ``n_runs`` zero).
    """
    check_reposition(reposition)
    n_jobs = keys.shape[0]
    n_decisions = jax.tree.leaves(targets)[0].shape[0]
    batch = max(1, n_lanes // 4)  # lanes advanced together

    def target_of(decision):
        return jax.tree.map(lambda t: t[decision], targets)

    def begin(job, decision, strategy, xy) -> _Lane:
        state, strategy = kernel.prior(strategy, xy)
        key = jax.random.fold_in(keys[jnp.minimum(job, n_jobs - 1)], decision)
        return _Lane(job, decision, key, strategy, state, pose_of(target_of(decision), xy))

    def tap(lane: _Lane, safe: bool) -> _Lane:
        job = jnp.minimum(lane.job, n_jobs - 1)
        key = jax.random.fold_in(lane.key, lane.state.evidence.taps)
        pose = pose_of(target_of(lane.decision), lane.state.xy)
        lik = observe(key, pose.angle_deg, pose.offset_mm)
        normal_deg = pose.angle_deg if reposition == "edge" else None
        return lane._replace(state=kernel.tap(lane.state, lik, thresholds[job], normal_deg, safe),
                             pose=pose)  # fmt: skip

    def conclude(lane: _Lane):
        strategy, (angle, position, adaptation) = kernel.conclude(lane.strategy, lane.state)
        pose, e, xy = lane.pose, lane.state.evidence, lane.state.xy
        true_angle = classes.angle_class_of(pose.angle_deg)
        record = DecisionRecord(
            angle, position, true_angle,
            classes.position_class_of(pose.offset_mm + classes.edge_mm),
            pose.angle_deg, pose.offset_mm, e.taps, e.crossed, xy[0], xy[1],
            adaptation.delta, adaptation.alpha,
            jnp.where(adaptation.predicted_angle < 0, jnp.nan,
                      adaptation.predicted_angle == true_angle).astype(jnp.float32),
        )  # fmt: skip
        return record, strategy, next_xy(xy, angle, target_of(lane.decision))

    def active(lanes):
        return lanes.job < n_runs

    def tapping(lanes):
        return active(lanes) & jax.vmap(running, (0, None))(lanes.state.evidence, max_taps)

    def waiting(lanes):
        return active(lanes) & ~tapping(lanes)

    def tap_all(lanes):
        def take(safe):
            tapped = jax.vmap(partial(tap, safe=safe))(lanes)
            return tapped, tapped.state.evidence.underflow

        on = tapping(lanes)
        tapped = tap_exactly(take, on)  # a tap changes a lane's state and pose, nothing else
        state, pose = _select(on, (tapped.state, tapped.pose), (lanes.state, lanes.pose))
        return lanes._replace(state=state, pose=pose)

    def advance(carry):
        lanes, next_job, records = carry
        lanes = jax.lax.while_loop(
            lambda lanes: (waiting(lanes).sum() < batch) & tapping(lanes).any(), tap_all, lanes
        )
        index = jnp.nonzero(waiting(lanes), size=batch, fill_value=n_lanes)[0]
        lane = jax.tree.map(lambda x: x[jnp.minimum(index, n_lanes - 1)], lanes)
        record, strategy, xy = jax.vmap(conclude)(lane)
        row = jnp.where(index < n_lanes, lane.job, n_jobs)  # padding is dropped
        records = jax.tree.map(lambda r, new: r.at[row, lane.decision].set(new, mode="drop"),
                               records, record)  # fmt: skip
        over = lane.decision + 1 == n_decisions
        new = over & (index < n_lanes)
        job = jnp.where(new, next_job + jnp.cumsum(new) - 1, lane.job)
        first = jnp.minimum(job, n_jobs - 1)
        strategy = _select(over, jax.vmap(lambda _: kernel.init())(job), strategy)
        fresh = jax.vmap(begin)(job, jnp.where(over, 0, lane.decision + 1), strategy,
                                jnp.where(over[:, None], starts[first], xy))  # fmt: skip
        lanes = jax.tree.map(lambda x, f: x.at[index].set(f, mode="drop"), lanes, fresh)
        return lanes, next_job + new.sum(), records

    first = jnp.arange(n_lanes)
    # the strategies' first states are constants: behind the barrier, XLA does not fold every
    # lane's first decision while it compiles (over a second at a GPU's 8192 lanes)
    strategy = jax.lax.optimization_barrier(jax.vmap(lambda _: kernel.init())(first))
    lanes = jax.vmap(begin)(first, jnp.zeros(n_lanes, jnp.int32), strategy,
                            starts[jnp.minimum(first, n_jobs - 1)])  # fmt: skip
    lane = jax.tree.map(lambda x: x[0], lanes)
    shapes = jax.eval_shape(lambda lane: conclude(lane)[0], lane)
    records = jax.tree.map(lambda s: jnp.zeros((n_jobs, n_decisions), s.dtype), shapes)
    carry = (lanes, jnp.minimum(n_lanes, n_runs), records)
    _, _, records = jax.lax.while_loop(lambda c: active(c[0]).any(), advance, carry)
    return records


def _select(when, new, old):
    """``new`` where ``when`` (per lane, ``[n_lanes]``), else ``old``, leaf by leaf."""
    return jax.tree.map(
        lambda a, b: jnp.where(when.reshape(-1, *[1] * (a.ndim - 1)), a, b), new, old
    )
