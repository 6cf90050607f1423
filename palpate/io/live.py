"""Online perception and contour following on a `Platform`: the live loop.

The loop drives the experiments' kernel (`palpate.exploration.perception`) on a platform one tap
at a time: tap -> likelihood -> filter -> decision rule -> motion command, then
`tangent_step`, so a live run and a simulated one differ only in where the taps come from.
`LivePerception` holds the kernel's jitted steps (a decision's prior, a tap, a decision's
conclusion); `run_live` drives them, and a `palpate.io.session.Session` records it all as it
happens.
"""

from __future__ import annotations

import time
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from palpate.exploration.contour import following_defaults, tangent_step
from palpate.exploration.perception import active_perception
from palpate.inference.evidence import (
    check_thresholds,
    posterior_marginals,
    running,
    tap_exactly,
)
from palpate.models.classes import ClassSpace
from palpate.models.data import N_SAMPLES, N_TAXELS
from palpate.world.objects import Circle

__all__ = ["LiveDecision", "LivePerception", "run_live"]


class LiveDecision(NamedTuple):
    """One decision of the live loop.

    Attributes:
        index: the decision's number, from 0.
        angle_deg, position_mm: the perceived edge (the MAP classes).
        taps: taps it took; decided: whether the belief threshold was crossed.
        x_mm, y_mm: where the sensor was when it decided.
        delta, alpha: the strategy's shift and confidence (NaN where it made no prediction).
        latency_ms: from the arrival of the last tap's last frame to the decision (NaN where the
            platform's sensor does not time its frames).
    """

    index: int
    angle_deg: float
    position_mm: float
    taps: int
    decided: bool
    x_mm: float
    y_mm: float
    delta: float
    alpha: float
    latency_ms: float


class LivePerception:
    """The jitted steps of online perception with ``likelihood`` (its fitted ``params``) and a
    `palpate.adaptation.Strategy`, at belief threshold ``threshold``.

    ``step_mm`` and ``u_fix`` default as in `palpate.exploration.run_experiment`
    (`following_defaults` of ``contour``, the object followed).
    """

    def __init__(self, likelihood, params, strategy, *, threshold: float,
                 classes: ClassSpace = ClassSpace(), max_taps: int = 50, contour=Circle(),
                 step_mm: float | None = None, u_fix: int | None = None):  # fmt: skip
        if max_taps < 1:
            raise ValueError(f"max_taps must be >= 1, got {max_taps}")
        likelihood.check_params(params, classes)
        self.params, self.classes, self.max_taps = params, classes, max_taps
        self.threshold = np.float32(check_thresholds(threshold, ndim=0))
        self.step_mm, self.u_fix = following_defaults(contour, classes, step_mm, u_fix)
        kernel = active_perception(strategy, classes, u_fix=self.u_fix)

        def tap(params, state, taps, threshold):
            """The state after a tap, whether it is still running, and whether it is sound (a
            finite next move and a belief not -inf everywhere), in one dispatch."""
            log_lik = likelihood.log_likelihood(params, taps)

            def take(safe):
                tapped = kernel.tap(state, log_lik, threshold, safe=safe)
                return tapped, tapped.evidence.underflow

            after = tap_exactly(take, True)
            sound = (jnp.isfinite(after.xy).all()
                     & jnp.isfinite(after.evidence.belief.log_angles).any())  # fmt: skip
            return after, running(after.evidence, max_taps), sound

        def conclude(strategy_state, state):
            strategy_state, conclusion = kernel.conclude(strategy_state, state)
            next_xy = tangent_step(state.xy, conclusion.angle, self.step_mm, classes)
            return strategy_state, conclusion, next_xy

        self.init = kernel.init
        self.prior = jax.jit(kernel.prior)
        self.tap = jax.jit(tap)
        self.conclude = jax.jit(conclude)
        self.angle_belief = jax.jit(lambda state: posterior_marginals(state.evidence, classes)[1])

    def warm_up(self) -> None:
        """Compile every step now (two decisions' worth: a strategy's state after its first
        conclusion may trace anew), so the first taps' latency is not compilation."""
        strategy_state, xy = self.init(), jnp.zeros(2, jnp.float32)
        tap = np.full((N_SAMPLES, N_TAXELS), 240, np.uint8)
        for _ in range(2):
            state, strategy_state = self.prior(strategy_state, xy)
            state, *_ = self.tap(self.params, state, tap, self.threshold)
            strategy_state, *_ = jax.block_until_ready(self.conclude(strategy_state, state))
        self.angle_belief(state).block_until_ready()


def run_live(platform, perception: LivePerception, *, n_decisions: int, session=None,
             on_decision=None, picture=None) -> list[LiveDecision]:  # fmt: skip
    """Contour following on ``platform`` from where it stands: ``n_decisions`` decisions.

    Args:
        platform: a `Platform`; where it has a ``sensor`` with ``last_frame_at`` (a
            `CanFingertip`), the latency of each decision is measured from that frame.
        perception: the jitted steps.
        session: a `Session` recording every tap and decision, or None.
        on_decision: called with each `LiveDecision` as it is taken (to print it, for one).
        picture: a `palpate.io.picture.SessionPicture` given each decision and its angle
            belief, after the move to the next decision is sent.

    Errors (a refused move, a timeout of the sensor) propagate: the platform has stopped itself.
    """
    if n_decisions < 1:
        raise ValueError(f"n_decisions must be >= 1, got {n_decisions}")
    p, sensor = perception, getattr(platform, "sensor", None)
    strategy_state, decisions = p.init(), []
    for index in range(n_decisions):
        state, strategy_state = p.prior(strategy_state,
                                        jnp.asarray(platform.position(), jnp.float32))  # fmt: skip
        while True:
            tap, at = platform.tap(), np.asarray(state.xy)
            state, still_running, sound = p.tap(p.params, state, tap, p.threshold)
            if not bool(sound):
                raise RuntimeError(f"decision {index}: the belief or the next move is not finite "
                                   "(the likelihood gave NaN or -inf for every class); no move "
                                   "was sent")  # fmt: skip
            done = not bool(still_running)
            if done:  # decide first: recording the tap is not on the way to the decision
                strategy_state, conclusion, next_xy = p.conclude(strategy_state, state)
                arrived = getattr(sensor, "last_frame_at", None)
                latency = np.nan if arrived is None else 1e3 * (time.perf_counter() - arrived)
            if session is not None:
                session.record_tap(tap, at, index, getattr(sensor, "first_sample", None),
                                   getattr(sensor, "dropped", None))  # fmt: skip
            if done:
                break
            platform.move_to(*np.asarray(state.xy, float))
        angle, position, adaptation = conclusion
        x, y = (float(v) for v in np.asarray(state.xy))
        decision = LiveDecision(
            index, int(angle) * p.classes.angle_step_deg,
            float(p.classes.positions_mm[int(position)]), int(state.evidence.taps),
            bool(state.evidence.crossed), x, y, float(adaptation.delta), float(adaptation.alpha),
            latency,
        )  # fmt: skip
        decisions.append(decision)
        if session is not None:
            session.record_decision(decision)
        if on_decision is not None:
            on_decision(decision)
        if index + 1 < n_decisions:
            platform.move_to(*np.asarray(next_xy, float))
        if picture is not None:
            picture.add(decision, np.asarray(p.angle_belief(state)))
    return decisions
