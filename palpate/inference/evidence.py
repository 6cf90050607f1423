"""Accumulating evidence tap by tap until a belief threshold is crossed (Eq. 1, 5-8).

The state of a decision in progress is an `EvidenceState`; `init` starts one from a prior,
`step` takes one tap into it, `running` says whether it takes another, and `tap_until` loops
one decision to its end. `decide` runs it on given taps; contour following's lanes
(`palpate.exploration.lanes`) and the live loop drive the same `step` and `running`. Pure
functions: jit and vmap them.
"""

from __future__ import annotations

from functools import partial
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from palpate.inference.filtering import filter_step, fold_belief, map_estimate
from palpate.models.classes import ClassSpace
from palpate.types import Array, ArrayLike, Bool, BoolScalar, Float, Int, IntScalar, Scalar

__all__ = [
    "Decision",
    "EvidenceState",
    "check_thresholds",
    "decide",
    "init",
    "posterior",
    "running",
    "step",
    "tap_until",
]


class EvidenceState(NamedTuple):
    """A decision in progress.

    Attributes:
        log_belief: the belief over the classes where the decision began, ``[n_classes]``
            (`palpate.inference.filter_step`; `posterior` gives it where the sensor is now).
        moved: position classes the sensor moved since the decision began; int32.
        taps: taps taken so far; crossed: whether the largest angle marginal exceeds the
            threshold (Eq. 8).
        angle: the most probable angle class (Eq. 8-9); position: the most probable position
            now, as a position class (below 0 or past the band where the belief is off it).
    """

    log_belief: Float[Array, " n_classes"]
    moved: Int[Array, ""]
    taps: Int[Array, ""]
    crossed: Bool[Array, ""]
    angle: Int[Array, ""]
    position: Int[Array, ""]


def check_thresholds(thresholds: Float[ArrayLike, ...], ndim: int | None = None) -> np.ndarray:
    """Belief thresholds as floats: a number (``ndim`` 0) or a non-empty vector (``ndim`` 1),
    either where ``ndim`` is None; ValueError unless so and every one is in [0, 1]."""
    t = np.asarray(thresholds, float)
    if (t.ndim > 1 or t.size == 0 or (ndim is not None and t.ndim != ndim) or np.isnan(t).any()
            or ((t < 0) | (t > 1)).any()):  # fmt: skip
        kind = {0: "a number", 1: "a non-empty vector"}.get(ndim, "a number or a non-empty vector")
        raise ValueError(f"thresholds must be {kind} in [0, 1], got {thresholds}")
    return t


def init(log_prior: Float[Array, " n_classes"]) -> EvidenceState:
    """A decision before its first tap, from ``log_prior`` ``[n_classes]``."""
    zero = jnp.zeros((), jnp.int32)
    return EvidenceState(jnp.asarray(log_prior), zero, zero, jnp.zeros((), bool), zero, zero)


def step(state: EvidenceState, move: IntScalar, log_lik: Float[Array, " n_classes"],
         threshold: Scalar, classes: ClassSpace) -> EvidenceState:  # fmt: skip
    """One tap: the sensor moved ``move`` position classes since the last tap (the filter's
    transition), then Bayes with the tap's ``log_lik`` ``[n_classes]`` and the decision rule
    (Eq. 8) at ``threshold``."""
    moved = state.moved + move
    log_belief, position_probs, angle_probs = filter_step(state.log_belief, moved, log_lik,
                                                          classes)  # fmt: skip
    return EvidenceState(log_belief, moved, state.taps + 1, angle_probs.max() > threshold,
                         jnp.argmax(angle_probs), jnp.argmax(position_probs) + moved)  # fmt: skip


def posterior(state: EvidenceState, classes: ClassSpace) -> Float[Array, " n_classes"]:
    """The decision's belief over the classes where the sensor is now (Eq. 1), normalised."""
    return fold_belief(state.log_belief, state.moved, classes)


def running(state: EvidenceState, max_taps: int) -> BoolScalar:
    """Whether a decision takes another tap: below ``max_taps`` and the threshold not crossed."""
    return (state.taps < max_taps) & ~state.crossed


def tap_until(tap, state: EvidenceState, *, max_taps: int) -> EvidenceState:
    """The tap-until-threshold loop: ``state = tap(state)`` while `running` (``tap`` calls
    `step`)."""
    return jax.lax.while_loop(lambda s: running(s, max_taps), tap, state)


class Decision(NamedTuple):
    """The outcome of decision episodes, each field ``[...]`` (with a leading ``[n_thresholds]``
    where the threshold was a vector).

    Attributes:
        taps: taps used, the reaction time (1-based).
        decided: whether the largest angle marginal exceeded the threshold (False: stopped at
            ``max_taps``).
        angle_class, position_class: the MAP estimates (Eq. 8-9) at the last tap.
        log_posterior: the belief at the last tap, ``[..., n_classes]``.
    """

    taps: Int[Array, "*batch"]
    decided: Bool[Array, "*batch"]
    angle_class: Int[Array, "*batch"]
    position_class: Int[Array, "*batch"]
    log_posterior: Float[Array, "*batch n_classes"]


def decide(log_prior: Float[ArrayLike, "*batch n_classes"],
           log_liks: Float[ArrayLike, "*batch n_taps n_classes"],
           threshold: Float[ArrayLike, ""] | Float[ArrayLike, " n_thresholds"], *,
           max_taps: int | None = None, moves: Int[ArrayLike, "*batch n_taps"] | None = None,
           classes: ClassSpace = ClassSpace()) -> Decision:  # fmt: skip
    """Accumulate evidence tap by tap until the largest angle marginal exceeds ``threshold``.

    Args:
        log_prior: ``[..., n_classes]``.
        log_liks: ``[..., n_taps, n_classes]``, the likelihood of each tap in turn.
        threshold: the belief threshold beta in [0, 1], or a vector ``[n_thresholds]`` of them
            (one episode per threshold, in one call).
        max_taps: the cap on taps (default: all of ``log_liks``).
        moves: integer ``[..., n_taps]``; ``moves[..., t]`` position classes moved just before tap
            ``t``; a tap past either end of the band is the end's. None: the sensor stays
            put.
        classes: the class space of the beliefs.

    Returns:
        a `Decision`.
    """
    log_prior, log_liks = jnp.asarray(log_prior), jnp.asarray(log_liks)
    if log_prior.shape[-1:] != (classes.n_classes,):
        raise ValueError(
            f"log_prior must have shape [..., {classes.n_classes}], got {log_prior.shape}"
        )
    if log_liks.ndim < 2 or log_liks.shape[-1] != classes.n_classes:
        raise ValueError(
            f"log_liks must have shape [..., n_taps, {classes.n_classes}], got {log_liks.shape}"
        )
    if bool(jnp.isnan(log_liks).any()) or bool(jnp.isnan(log_prior).any()):
        raise ValueError("log_prior and log_liks must not hold NaN")
    n_taps = log_liks.shape[-2]
    max_taps = n_taps if max_taps is None else int(max_taps)
    if not 1 <= max_taps <= n_taps:
        raise ValueError(f"max_taps must be in [1, {n_taps}] (the taps given), got {max_taps}")
    threshold = check_thresholds(threshold)
    moves = jnp.zeros(log_liks.shape[:-1], jnp.int32) if moves is None else jnp.asarray(moves)
    if moves.shape != log_liks.shape[:-1]:
        raise ValueError(f"moves must have shape {log_liks.shape[:-1]}, got {moves.shape}")
    episodes = partial(_decide, max_taps=max_taps, classes=classes)
    if threshold.ndim == 1:
        return jax.vmap(episodes, in_axes=(None, None, 0, None))(
            log_prior, log_liks, jnp.asarray(threshold), moves
        )
    return episodes(log_prior, log_liks, jnp.asarray(threshold), moves)


@partial(jax.jit, static_argnames=("max_taps", "classes"))
def _decide(log_prior, log_liks, threshold, moves, *, max_taps, classes):
    """`decide` for one threshold: `tap_until` vmapped over the batch's episodes."""
    batch = log_liks.shape[:-2]

    def episode(log_prior, log_liks, moves):
        def tap(state):
            return step(state, moves[state.taps], log_liks[state.taps], threshold, classes)

        state = tap_until(tap, init(log_prior), max_taps=max_taps)
        log_posterior = posterior(state, classes)
        return Decision(state.taps, state.crossed, *map_estimate(log_posterior, classes),
                        log_posterior)  # fmt: skip

    flat = [x.reshape(-1, *x.shape[len(batch):]) for x in (
        jnp.broadcast_to(log_prior, (*batch, classes.n_classes)), log_liks, moves)]  # fmt: skip
    return jax.tree.map(lambda x: x.reshape(*batch, *x.shape[1:]), jax.vmap(episode)(*flat))
