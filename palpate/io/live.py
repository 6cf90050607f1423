"""Online perception and contour following on a `Platform`: the live loop, its record, replay.

The loop is the experiments' (`palpate.exploration.contour`) driven by a platform one tap at a
time: tap -> likelihood -> filter -> decision rule -> motion command, with the same
`perception_step` and `tangent_step`, so a live run and a simulated one differ only in where
the taps come from. `LivePerception` holds the three jitted steps (a decision's prior, a tap, a
decision's conclusion); `run_live` drives them. A `Session` records it all as it happens;
`read_session` and `replay` rerun inference on what a session recorded.
"""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import NamedTuple

import can
import jax
import jax.numpy as jnp
import numpy as np
import xarray as xr

from palpate.exploration.contour import following_defaults, perception_step, tangent_step
from palpate.exploration.objects import Circle
from palpate.inference.filtering import extend_belief, fold_belief, map_estimate
from palpate.io.can import SkinId, decode_frames
from palpate.io.datasets import load, save
from palpate.io.protocols import Workspace
from palpate.models.classes import ClassSpace
from palpate.models.data import N_SAMPLES, N_TAXELS

__all__ = [
    "EndOfRecording",
    "LiveDecision",
    "LivePerception",
    "Recording",
    "ReplayPlatform",
    "Session",
    "read_session",
    "replay",
    "run_live",
]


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
        if not 0.0 <= threshold <= 1.0 or max_taps < 1:
            raise ValueError(f"need a threshold in [0, 1] and max_taps >= 1, got {threshold}, "
                             f"{max_taps}")  # fmt: skip
        likelihood.check_classes(params, classes)
        self.params, self.classes = params, classes
        self.threshold, self.max_taps = np.float32(threshold), max_taps
        self.step_mm, self.u_fix = following_defaults(contour, classes, step_mm, u_fix)

        def tap(params, log_belief, belief, move, xy, taps, threshold):
            log_lik = likelihood.log_likelihood(params, taps)
            return perception_step(log_belief, belief, move, xy, log_lik, threshold,
                                   classes=classes, u_fix=self.u_fix)  # fmt: skip

        def prior(state):
            log_prior, state = strategy.prior(state, classes)
            return extend_belief(log_prior, classes), state

        def conclude(state, log_posterior, xy):
            decision, state, adaptation = strategy.conclude(
                state, fold_belief(log_posterior, classes), classes
            )
            angle, position = map_estimate(decision, classes)
            return state, adaptation, angle, position, tangent_step(xy, angle, self.step_mm,
                                                                    classes)  # fmt: skip

        self.init = lambda: strategy.init(classes)
        self.prior = jax.jit(prior)
        self.tap = jax.jit(tap)
        self.conclude = jax.jit(conclude)

    def warm_up(self) -> None:
        """Compile every step now (two decisions' worth: a strategy's state after its first
        conclusion may trace anew), so the first taps' latency is not compilation."""
        state, xy = self.init(), jnp.zeros(2, jnp.float32)
        tap = np.full((N_SAMPLES, N_TAXELS), 240, np.uint8)
        for _ in range(2):
            (log_belief, belief), state = self.prior(state)
            log_belief, *_ = self.tap(self.params, log_belief, belief, np.int32(0), xy, tap,
                                      self.threshold)  # fmt: skip
            state, *_ = jax.block_until_ready(self.conclude(state, log_belief, xy))


def run_live(platform, perception: LivePerception, *, n_decisions: int, session=None,
             on_decision=None) -> list[LiveDecision]:  # fmt: skip
    """Contour following on ``platform`` from where it stands: ``n_decisions`` decisions.

    Args:
        platform: a `Platform`; where it has a ``sensor`` with ``last_frame_at`` (a
            `CanFingertip`), the latency of each decision is measured from that frame.
        perception: the jitted steps.
        session: a `Session` recording every tap and decision, or None.
        on_decision: called with each `LiveDecision` as it is taken (to print it, for one).

    Errors (a refused move, a timeout of the sensor) propagate: the platform has stopped itself.
    """
    if n_decisions < 1:
        raise ValueError(f"n_decisions must be >= 1, got {n_decisions}")
    p, sensor = perception, getattr(platform, "sensor", None)
    state, decisions = p.init(), []
    for index in range(n_decisions):
        (log_belief, belief), state = p.prior(state)
        move = np.int32(0)
        xy = jnp.asarray(platform.position(), jnp.float32)
        for taps in range(1, p.max_taps + 1):
            tap, at = platform.tap(), np.asarray(xy)
            log_belief, belief, move, xy, crossed = p.tap(p.params, log_belief, belief, move, xy,
                                                         tap, p.threshold)  # fmt: skip
            crossed = bool(crossed)
            done = crossed or taps == p.max_taps
            if done:  # decide first: recording the tap is not on the way to the decision
                state, adaptation, angle, position, next_xy = p.conclude(state, log_belief, xy)
                angle, position = int(angle), int(position)
                arrived = getattr(sensor, "last_frame_at", None)
                latency = np.nan if arrived is None else 1e3 * (time.perf_counter() - arrived)
            if session is not None:
                session.record_tap(tap, at, index, getattr(sensor, "first_sample", None),
                                   getattr(sensor, "dropped", None))  # fmt: skip
            if done:
                break
            platform.move_to(*np.asarray(xy, float))
        x, y = (float(v) for v in np.asarray(xy))
        decision = LiveDecision(
            index, angle * p.classes.angle_step_deg, float(p.classes.positions_mm[position]),
            taps, crossed, x, y, float(adaptation.delta), float(adaptation.alpha), latency,
        )  # fmt: skip
        decisions.append(decision)
        if session is not None:
            session.record_decision(decision)
        if on_decision is not None:
            on_decision(decision)
        if index + 1 < n_decisions:
            platform.move_to(*np.asarray(next_xy, float))
    return decisions


class Session:
    """The record of a live session in ``directory``, written as it happens, so a crash loses at
    most the tap in progress:

    - ``frames.asc``: every CAN frame received (python-can's ASC logger, flushed at every tap;
      a ``.blf`` name gives BLF, which python-can writes in blocks: a crash loses the last).
    - ``taps.nc``: every tap, a dataset of the session kind (`palpate.models.data`), replaced
      atomically after each tap (an HDF5 file appended to in place is not crash-safe).
    - ``session.jsonl``: one JSON object a line: ``start`` (the configuration), ``tap``,
      ``decision`` and ``end`` (how it ended).

    ``frames`` is the logger to give the fingertip as a listener.
    """

    def __init__(self, directory, config: dict, *, frames_name: str = "frames.asc"):
        self.directory = Path(directory)
        if (self.directory / "session.jsonl").exists():
            raise FileExistsError(f"{self.directory} already holds a session; choose another")
        self.directory.mkdir(parents=True, exist_ok=True)
        self.config = {**config, "frames": frames_name}
        self.frames = can.Logger(self.directory / frames_name)
        self._events = (self.directory / "session.jsonl").open("a")
        self._taps, self._where, self._decision = [], [], []
        self._write({"event": "start", "time": time.time(), **self.config})

    def _write(self, event: dict) -> None:
        self._events.write(json.dumps(event) + "\n")
        self._events.flush()

    def record_tap(self, tap, xy, decision: int, first_sample=None, dropped=None) -> None:
        """Append one tap, taken at ``xy`` for decision number ``decision``."""
        file = getattr(self.frames, "file", None)
        if file is not None:
            file.flush()  # the tap's frames reach the disk before the tap is recorded
        self._taps.append(np.asarray(tap, np.uint8))
        self._where.append(np.asarray(xy, float))
        self._decision.append(decision)
        where = np.array(self._where)
        taps = xr.Dataset(
            {"taps": (("tap", "sample", "taxel"), np.stack(self._taps)),
             "x_mm": ("tap", where[:, 0]), "y_mm": ("tap", where[:, 1]),
             "decision": ("tap", np.array(self._decision))},
            attrs={"session": json.dumps(self.config)},
        )  # fmt: skip
        save(taps, self.directory / "taps.nc")
        self._write({"event": "tap", "index": len(self._taps) - 1, "decision": decision,
                     "x_mm": where[-1, 0], "y_mm": where[-1, 1], "first_sample": first_sample,
                     "dropped": dropped})  # fmt: skip

    def record_decision(self, decision: LiveDecision) -> None:
        self._write({"event": "decision", **decision._asdict()})

    def close(self, error: BaseException | None = None) -> None:
        """Write how the session ended and close its files."""
        status = "completed" if error is None else f"{type(error).__name__}: {error}"
        self._write({"event": "end", "time": time.time(), "status": status})
        self._events.close()
        self.frames.stop()


class Recording(NamedTuple):
    """What a session recorded (`read_session`).

    Attributes:
        config: the session's configuration (its ``start`` event).
        taps: ``[n, 100, 12]`` uint8, decoded from the frames log.
        xy: ``[n, 2]`` where each was taken.
        decisions: the recorded decisions, as dicts of `LiveDecision` fields.
        dropped: frames the decoder dropped over the whole log, by reason.
        status: how the session ended (None if it was killed before it could say).
    """

    config: dict
    taps: np.ndarray
    xy: np.ndarray
    decisions: list
    dropped: dict
    status: str | None


def read_session(directory) -> Recording:
    """Read a session's record. The taps are decoded again from its frames log (taken from
    ``taps.nc`` where no CAN fingertip took them) and checked against ``taps.nc``. A killed
    session's last line may be cut short: it is ignored."""
    directory = Path(directory)
    path = directory / "session.jsonl"
    if not path.is_file():
        raise FileNotFoundError(f"no session.jsonl in {directory}: not a live session's record")
    events = []
    for line in path.read_text().splitlines():
        try:
            events.append(json.loads(line))
        except json.JSONDecodeError:
            break  # a line cut short by a kill: nothing after it was written either
    if not events or events[0].get("event") != "start":
        raise ValueError(f"{path} does not begin with the session's start event")
    config = events[0]
    taps = [e for e in events if e["event"] == "tap"]
    board, triangle, classes = config.get("skin", SkinId())
    skin = SkinId(board, triangle, tuple(classes))
    with can.LogReader(directory / config["frames"]) as frames:
        decoded = decode_frames(frames, skin)
    saved = directory / "taps.nc"
    stored = load(saved)["taps"].values if saved.is_file() else np.empty((0, N_SAMPLES, N_TAXELS))
    cut = []
    for event in taps:
        first, index = event["first_sample"], event["index"]
        if first is not None:
            tap = decoded.samples[first : first + N_SAMPLES]
        else:  # a platform without a CAN fingertip: taps.nc is the only record
            tap = stored[index : index + 1].reshape(-1, N_TAXELS)
        if len(tap) < N_SAMPLES:
            raise ValueError(f"tap {index} is neither in {config['frames']} "
                             f"({len(decoded.samples)} samples) nor in taps.nc")  # fmt: skip
        cut.append(tap)
    cut = np.stack(cut) if cut else np.empty((0, N_SAMPLES, N_TAXELS), np.uint8)
    if not np.array_equal(stored[: len(cut)], cut[: len(stored)]):
        raise ValueError(f"the taps in {saved} differ from those decoded "
                         f"from {config['frames']}")  # fmt: skip
    ended = [e["status"] for e in events if e["event"] == "end"]
    return Recording(
        config, cut, np.array([[e["x_mm"], e["y_mm"]] for e in taps]).reshape(-1, 2),
        [{k: v for k, v in e.items() if k != "event"} for e in events if e["event"] == "decision"],
        decoded.dropped, ended[0] if ended else None,
    )  # fmt: skip


class EndOfRecording(Exception):
    """A replay asked for a tap the recording does not hold."""


class ReplayPlatform:
    """A `Platform` that gives a recording's taps in order and goes where it is told (moves are
    kept in ``moves``); it starts where the first tap was taken."""

    def __init__(self, recording: Recording, workspace: Workspace = Workspace()):
        self.recording, self.workspace, self.moves, self.next = recording, workspace, [], 0
        self._xy = tuple(recording.xy[0]) if len(recording.xy) else (0.0, 0.0)

    def move_to(self, x_mm: float, y_mm: float) -> None:
        self.workspace.check(x_mm, y_mm)
        self._xy = (float(x_mm), float(y_mm))
        self.moves.append(self._xy)

    def position(self) -> tuple[float, float]:
        return self._xy

    def tap(self) -> np.ndarray:
        if self.next >= len(self.recording.taps):
            raise EndOfRecording(f"the recording holds {len(self.recording.taps)} taps")
        self.next += 1
        return self.recording.taps[self.next - 1]


def replay(recording: Recording, perception: LivePerception, *, on_decision=None):
    """Rerun online inference on a recording's taps, in order, until they run out.

    With the recorded settings the decisions are the recorded ones; with others the taps are
    still those taken where the recorded session went. Returns the decisions and the number of
    taps left over (those of a decision the recording ends in the middle of)."""
    platform, decisions = ReplayPlatform(recording), []

    def collect(decision):
        decisions.append(decision)
        if on_decision is not None:
            on_decision(decision)

    try:
        run_live(platform, perception, n_decisions=len(recording.taps), on_decision=collect)
    except EndOfRecording:
        pass
    used = sum(d.taps for d in decisions)
    return decisions, len(recording.taps) - used
