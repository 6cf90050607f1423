"""The iCub fingertip on a CAN bus, as a `Sensor`: frames in, taps of 100 samples out.

A python-can `Notifier` receives frames on its own thread; its listener only enqueues them, so
no decoding, logging or inference ever holds up reception. The caller's thread decodes them
(`FrameDecoder`) when it asks for a tap. Two ways to cut a tap out of the stream:

- ``trigger="platform"`` (the default): the platform calls `arm` just before it taps; the tap is
  the first ``n_samples`` samples decoded after that. Taps in air, which never touch anything,
  are cut like any other.
- ``trigger="onset"``: the tap starts ``pretrigger`` samples before contact onset, the first
  sample in which a taxel reads ``onset_counts`` below its baseline (lower is more pressure);
  `calibrate` measures the baseline (a tap calibrates on first use).

Every frame received also goes to the ``listeners`` (python-can's `can.Logger` records them),
and ``n_decoded`` counts samples decoded, so a tap's ``first_sample`` places it in a recording.
"""

from __future__ import annotations

import collections
import queue
import threading
import time

import can
import numpy as np

from palpate.io.can import FrameDecoder, SkinId
from palpate.models.data import N_SAMPLES, N_TAXELS

__all__ = ["CanFingertip", "SensorTimeout"]

TRIGGERS = ("platform", "onset")
ONSET_WAIT_TAPS = 5  # an onset trigger gives up after this many taps' worth of samples at rest


class SensorTimeout(RuntimeError):
    """Frames stopped coming (or never started) while a tap or a calibration waited for them."""


class _Enqueue(can.Listener):
    def __init__(self, frames: queue.SimpleQueue):
        self.frames, self.n_received = frames, 0
        self.received = threading.Condition()

    def on_message_received(self, msg: can.Message) -> None:
        self.frames.put((time.perf_counter(), msg))
        with self.received:
            self.n_received += 1
            self.received.notify_all()


class CanFingertip:
    """A fingertip on ``bus`` (any python-can bus: ``can.Bus(interface="virtual", ...)``).

    Args:
        bus: the bus; the fingertip listens to it until `close`.
        skin: board, triangle and message classes of its frames.
        trigger: "platform" or "onset" (see the module's docstring).
        n_samples: samples in a tap (100 = 2 s at 50 Hz).
        pretrigger: samples kept before contact onset ("onset" only; the simulated and the
            collected taps start 0.2 s = 10 samples before contact).
        onset_counts: drop below baseline that marks contact ("onset" only).
        timeout_s: longest wait for a frame before `SensorTimeout`.
        max_gap_s: longest gap from a head frame to its tail (`FrameDecoder`).
        listeners: python-can listeners given every frame received (a `can.Logger`).
    """

    n_taxels = N_TAXELS

    def __init__(self, bus: can.BusABC, skin: SkinId = SkinId(), *, trigger: str = "platform",
                 n_samples: int = N_SAMPLES, pretrigger: int = 10, onset_counts: float = 8.0,
                 timeout_s: float = 1.0, max_gap_s: float = 0.01, listeners=()):  # fmt: skip
        if trigger not in TRIGGERS:
            raise ValueError(f"trigger must be one of {TRIGGERS}, got {trigger!r}")
        if not 0 <= pretrigger < n_samples:
            raise ValueError(f"pretrigger must be in [0, n_samples={n_samples}), got {pretrigger}")
        self.skin, self.trigger, self.n_samples = skin, trigger, n_samples
        self.pretrigger, self.onset_counts, self.timeout_s = pretrigger, onset_counts, timeout_s
        self.decoder = FrameDecoder(skin, max_gap_s)
        self.baseline = None  # [12] counts at rest, once calibrated
        self.n_decoded = 0
        self.first_sample = None  # index of the last tap's first sample among those decoded
        self.last_frame_at = None  # time.perf_counter() when the last tap's last frame arrived
        self._frames = queue.SimpleQueue()
        self._enqueue = _Enqueue(self._frames)
        self._listeners = list(listeners)
        self._notifier = can.Notifier(bus, [self._enqueue, *self._listeners])

    @property
    def dropped(self) -> dict:
        """Frames dropped so far, by reason (`palpate.io.can.DROP_REASONS`)."""
        return dict(self.decoder.dropped)

    def _next_sample(self, waiting_for: str, index: int = 0) -> np.ndarray:
        """The next decoded sample; ``waiting_for`` (with ``{}`` for ``index + 1``) says, in the
        timeout's message, what it was wanted for (formatted only then: this is the hot path)."""
        while True:
            try:
                arrived, frame = self._frames.get(timeout=self.timeout_s)
            except queue.Empty:
                ids = ", ".join(f"0x{i:03X}" for i in sorted(self.skin.arbitration_ids()))
                dropped = {k: v for k, v in self.decoder.dropped.items() if v}
                why = (f"frames of its ids came but {sum(dropped.values())} were dropped "
                       f"({dropped}): check the wiring and the fingertip's firmware" if dropped
                       else "check the bus, its bitrate and the skin's ids")  # fmt: skip
                raise SensorTimeout(
                    f"no frame of the fingertip (ids {ids}) for {self.timeout_s:g} s while "
                    f"waiting for {waiting_for.format(index + 1)}; {why}"
                ) from None
            decoded = self.decoder.push(frame)
            if decoded is not None:
                self.n_decoded += 1
                self.last_frame_at = arrived
                return decoded[1]

    def wait_received(self, n_frames: int) -> None:
        """Block until ``n_frames`` frames in all have been received (a simulator that sends a
        tap's frames in one burst calls this, so that the next `arm` discards all of them: the
        receiving thread may lag the sender by a whole tap on a loaded machine). Raises
        `SensorTimeout` if no frame comes for ``timeout_s``."""
        enqueue = self._enqueue
        with enqueue.received:
            while enqueue.n_received < n_frames:
                if not enqueue.received.wait(self.timeout_s):
                    raise SensorTimeout(
                        f"no frame for {self.timeout_s:g} s with {enqueue.n_received} of the "
                        f"{n_frames} frames sent received"
                    )

    def arm(self) -> None:
        """Start a tap's window now: what arrived before is decoded and discarded."""
        while True:
            try:
                _, frame = self._frames.get_nowait()
            except queue.Empty:
                return
            self.n_decoded += self.decoder.push(frame) is not None

    def calibrate(self, n_samples: int = 25) -> np.ndarray:
        """The baseline: each taxel's mean over the next ``n_samples`` (the sensor at rest)."""
        waiting_for = f"calibration sample {{}} of {n_samples}"
        window = [self._next_sample(waiting_for, i) for i in range(n_samples)]
        self.baseline = np.mean(window, axis=0)
        return self.baseline

    def tap(self, key=None, pose=None) -> np.ndarray:
        """The next tap, ``[n_samples, 12]`` uint8 (``key`` and ``pose`` are ignored: the world
        supplies both). Raises `SensorTimeout` if frames stop coming."""
        waiting_for = f"sample {{}} of {self.n_samples} of a tap"
        if self.trigger == "platform":
            first = self.n_decoded
            samples = [self._next_sample(waiting_for, i) for i in range(self.n_samples)]
        else:
            if self.baseline is None:
                self.calibrate()
            before = collections.deque(maxlen=self.pretrigger + 1)
            for _ in range(ONSET_WAIT_TAPS * self.n_samples):
                before.append(self._next_sample("contact onset"))
                if (before[-1] < self.baseline - self.onset_counts).any():
                    break
            else:
                raise SensorTimeout(
                    f"no contact onset in {ONSET_WAIT_TAPS * self.n_samples} samples: the tap "
                    f"touched nothing (taps in air need trigger='platform')"
                )
            first = self.n_decoded - len(before)
            samples = list(before)
            while len(samples) < self.n_samples:
                samples.append(self._next_sample(waiting_for, len(samples)))
        self.first_sample = first
        return np.stack(samples)

    def close(self) -> None:
        """Stop listening. The bus and the ``listeners`` stay open: their owners close them
        (python-can's `Notifier.stop` would stop the listeners too, so they are taken off first)."""
        for listener in self._listeners:
            self._notifier.remove_listener(listener)
        self._notifier.stop()

    def __repr__(self) -> str:
        return f"CanFingertip(skin={self.skin!r}, trigger={self.trigger!r})"
