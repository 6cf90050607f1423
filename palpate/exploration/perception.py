"""Active perception as one kernel for simulation and rig (Eq. 8-10, with a strategy's Eq. 11-12).

`active_perception` returns a `Perception`, blackjax-style: ``init`` (the strategy's state),
``prior`` (a decision starts where the sensor stands), ``tap`` (one tap into the evidence, then
the move Eq. 10 asks for) and ``conclude`` (the strategy's decision). The experiments' scan
(`palpate.exploration.contour`) and the live loop (`palpate.io.live`) drive the same kernel, so a
simulated run and a live one differ only in where the taps come from. Pure functions: jit them.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import jax.numpy as jnp

from palpate.adaptation.strategies import Adaptation, Strategy
from palpate.inference import evidence
from palpate.inference.evidence import EvidenceState
from palpate.inference.filtering import argmax
from palpate.models.classes import ClassSpace
from palpate.types import XY, Array, Int, Scalar

__all__ = ["Conclusion", "Perception", "PerceptionState", "active_perception", "unit"]


def unit(angle_deg: Scalar) -> XY:
    """The unit vector ``[2]`` at ``angle_deg``."""
    a = jnp.deg2rad(angle_deg)
    return jnp.stack([jnp.cos(a), jnp.sin(a)])


class PerceptionState(NamedTuple):
    """A decision of active perception in progress.

    Attributes:
        evidence: the belief and the decision rule's state (`palpate.inference.EvidenceState`).
        move: position classes moved since the last tap (Eq. 10), which the next tap's filter
            step shifts the belief by; int32.
        xy: where the sensor taps next, ``[2]`` mm.
    """

    evidence: EvidenceState
    move: Int[Array, ""]
    xy: XY


class Conclusion(NamedTuple):
    """A decision: ``angle`` and ``position``, the MAP classes (Eq. 8-9) of the strategy's
    conclusion, and its ``adaptation`` (`palpate.adaptation.Adaptation`)."""

    angle: Int[Array, ""]
    position: Int[Array, ""]
    adaptation: Adaptation


class Perception(NamedTuple):
    """The kernel's functions (`active_perception`).

    Attributes:
        init: ``() -> strategy_state``, before a run's first decision.
        prior: ``(strategy_state, xy [2]) -> (PerceptionState, strategy_state)``: a decision
            starts at ``xy`` from the strategy's prior.
        tap: ``(PerceptionState, lik, threshold, normal_deg=None, safe=False) ->
            PerceptionState``: one tap taken at ``state.xy`` (its likelihood ``lik``, a
            log-likelihood ``[n_classes]`` or a `palpate.inference.TapLikelihood`), then the move
            to the next (none once the threshold is crossed) along ``normal_deg``, the edge's
            normal where a world knows it, or (None) the perceived angle's, all a rig knows;
            ``safe`` as in `palpate.inference.filter_step` (`palpate.inference.tap_exactly`).
        conclude: ``(strategy_state, PerceptionState) -> (strategy_state, Conclusion)``.
    """

    init: Callable
    prior: Callable
    tap: Callable
    conclude: Callable


def active_perception(strategy: Strategy, classes: ClassSpace, *, u_fix: int) -> Perception:
    """Active perception with ``strategy`` (a `palpate.adaptation.Strategy`), repositioning the
    sensor towards position class ``u_fix`` along an edge normal between taps."""

    def init():
        return strategy.init(classes)

    def prior(strategy_state, xy):
        log_prior, strategy_state = strategy.prior(strategy_state, classes)
        zero = jnp.zeros((), jnp.int32)
        return PerceptionState(evidence.init(log_prior, classes), zero, xy), strategy_state

    def tap(state, lik, threshold, normal_deg=None, safe=False):
        e = evidence.step(state.evidence, state.move, lik, threshold, classes, safe)
        move = jnp.where(e.crossed, 0, u_fix - e.position)  # Eq. 10, past the band's ends too
        if normal_deg is None:
            normal_deg = e.angle * classes.angle_step_deg
        xy = state.xy + move * classes.position_step_mm * unit(normal_deg)
        return PerceptionState(e, move, xy)

    def conclude(strategy_state, state):
        decision, strategy_state, adaptation = strategy.conclude(strategy_state, state.evidence,
                                                                 classes)  # fmt: skip
        return strategy_state, Conclusion(argmax(decision.angle), argmax(decision.position),
                                          adaptation)  # fmt: skip

    return Perception(init, prior, tap, conclude)
