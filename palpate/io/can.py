"""iCub skin CAN frames: decoding them into 12-taxel samples, and encoding samples into them.

A fingertip is one skin triangle. Its 11-bit id is ``(message_class << 8) | (board << 4) |
triangle``, class 3 (periodic analog sensor, classic firmware) or 4 (periodic skin). Each sample
of 12 taxels travels in two frames: a head, ``data[0] = 0x40``, ``data[1:8]`` = taxels 0-6, DLC 8;
then a tail, ``data[0] = 0xC0``, ``data[1:6]`` = taxels 7-11, DLC 6 (classic) or 8 (newer
firmware, whose bytes 6-7 carry flags).

The decoder never guesses: a frame it cannot place is dropped and counted by reason, so a
sample is either exactly what the fingertip sent or absent.
"""

from __future__ import annotations

import math
import numbers
from collections import Counter
from typing import NamedTuple

import can
import numpy as np

__all__ = [
    "DROP_REASONS",
    "Decoded",
    "FrameDecoder",
    "SkinId",
    "decode_frames",
    "encode_samples",
    "publish",
]

N_TAXELS = 12
HEAD, TAIL = 0x40, 0xC0
DROP_REASONS = ("bad_dlc", "bad_header", "orphan_tail", "missing_tail", "duplicate",
                "out_of_order", "bad_frame")  # fmt: skip
"""Why a frame was dropped: a DLC its kind never has; a first byte neither 0x40 nor 0xC0; a
tail with no head of its id within ``max_gap_s`` before it; a head whose tail never came in time
(the next head came first, the gap was too long, or the stream ended); the same frame twice; a
timestamp earlier than the last frame's; a frame the classic fingertip never sends (CAN FD) or
whose timestamp is not a finite number.

Residual risk. Frames carry no sequence number, so time is what ties a tail to its head: a tail
half a sample period late may be the next sample's. Where a sample's tail and the next one's head
are both lost and the timestamps are compressed (host-stamped frames read in a burst after a
stall), the head of one sample and the tail of the next arrive within ``max_gap_s`` and are
spliced; nothing in the frames tells them apart. Stamping frames on the interface (as SocketCAN
and most USB adapters do) keeps the gaps real."""


class _SkinFields(NamedTuple):
    board: int = 14
    triangle: int = 0
    classes: tuple[int, ...] = (3, 4)


class SkinId(_SkinFields):
    """Which fingertip: the board (0-15) and triangle (0-15) of its frames and the message
    classes accepted (0-7), the three fields of an 11-bit identifier; ValueError for any other
    (a board of 16 would listen to board 0's class 3)."""

    def __new__(cls, board: int = 14, triangle: int = 0, classes: tuple[int, ...] = (3, 4)):
        for name, values, high in (("board", [board], 15), ("triangle", [triangle], 15),
                                   ("message class", list(classes), 7)):  # fmt: skip
            for value in values:
                if isinstance(value, bool) or not isinstance(value, numbers.Integral):
                    raise ValueError(f"the skin's {name} must be an integer, got {value!r}")
                if not 0 <= value <= high:
                    raise ValueError(f"the skin's {name} must be in [0, {high}], got {value}")
        if not classes:
            raise ValueError("the skin needs at least one message class")
        return super().__new__(cls, int(board), int(triangle), tuple(int(c) for c in classes))

    @classmethod
    def _make(cls, iterable) -> SkinId:  # what _replace builds with: checked as well
        return cls(*iterable)

    def arbitration_ids(self) -> set[int]:
        return {(c << 8) | (self.board << 4) | self.triangle for c in self.classes}


class Decoded(NamedTuple):
    """Attributes:
    samples: ``[n, 12]`` uint8 raw taxel values (lower is more pressure).
    timestamps: ``[n]`` seconds, the tail frame's.
    dropped: frames dropped, by reason (every one of `DROP_REASONS`, zeros included).
    """

    samples: np.ndarray
    timestamps: np.ndarray
    dropped: dict


class FrameDecoder:
    """The decoder, one frame at a time (the live fingertip feeds it as frames arrive).

    ``push(message)`` returns ``(timestamp, sample [12] uint8)`` when ``message`` completes a
    sample, else None; ``finish()`` counts a head left waiting when the stream ends. ``dropped``
    counts frames dropped, by reason. A tail must follow its head within ``max_gap_s``
    (default half the 50 Hz sample period).
    """

    def __init__(self, skin: SkinId = SkinId(), max_gap_s: float = 0.01):
        self.ids, self.max_gap_s = skin.arbitration_ids(), max_gap_s
        self.dropped = Counter({reason: 0 for reason in DROP_REASONS})
        self._head = None  # (timestamp, taxels 0-6, id) of a head waiting for its tail
        self._last = None  # (timestamp, data) of the last frame accepted

    def push(self, message: can.Message):
        if (message.arbitration_id not in self.ids or message.is_extended_id
                or message.is_remote_frame or message.is_error_frame):  # fmt: skip
            return None
        if message.is_fd or not math.isfinite(message.timestamp):
            return self._drop("bad_frame")
        data = bytes(message.data[: message.dlc])
        key, last = (message.timestamp, data), self._last
        if last is not None and key == last:
            return self._drop("duplicate")
        if last is not None and message.timestamp < last[0]:
            return self._drop("out_of_order")
        kind, sample = data[0] if data else None, None
        if kind == HEAD:
            if len(data) != 8:
                return self._drop("bad_dlc")
            if self._head is not None:
                self.dropped["missing_tail"] += 1
            self._head = (message.timestamp, data[1:8], message.arbitration_id)
        elif kind == TAIL:
            if len(data) not in (6, 8):
                return self._drop("bad_dlc")
            head = self._head
            if head is not None and (message.timestamp - head[0] > self.max_gap_s
                                     or message.arbitration_id != head[2]):  # fmt: skip
                self.dropped["missing_tail"] += 1
                head = None
            self._head = None
            if head is None:
                return self._drop("orphan_tail")
            sample = (message.timestamp, np.frombuffer(head[1] + data[1:6], np.uint8))
        else:
            return self._drop("bad_dlc" if not data else "bad_header")
        self._last = key
        return sample

    def finish(self) -> None:
        if self._head is not None:
            self.dropped["missing_tail"] += 1
            self._head = None

    def _drop(self, reason: str) -> None:
        self.dropped[reason] += 1


def decode_frames(messages, skin: SkinId = SkinId(), max_gap_s: float = 0.01) -> Decoded:
    """Samples from a stream of `can.Message`; frames of other ids, remote and error frames are
    ignored, frames of the fingertip that cannot be placed are counted in ``dropped``. A tail
    must follow its head within ``max_gap_s`` (default half the 50 Hz sample period)."""
    decoder = FrameDecoder(skin, max_gap_s)
    decoded = [sample for m in messages if (sample := decoder.push(m)) is not None]
    decoder.finish()
    stamps = np.asarray([t for t, _ in decoded], float)
    samples = np.stack([s for _, s in decoded]) if decoded else np.empty((0, N_TAXELS), np.uint8)
    return Decoded(samples, stamps, dict(decoder.dropped))


def encode_samples(samples, skin: SkinId = SkinId(), *, message_class: int = 4,
                   tail_dlc: int = 8, start_s: float = 0.0,
                   period_s: float = 0.02) -> list[can.Message]:  # fmt: skip
    """The head and tail frames of ``samples`` ``[n, 12]`` (uint8), one sample every
    ``period_s`` from ``start_s``; the tail follows its head by a hundredth of the period."""
    samples = np.asarray(samples)
    if samples.ndim != 2 or samples.shape[1] != N_TAXELS:
        raise ValueError(f"samples must have shape [n, {N_TAXELS}], got {samples.shape}")
    if samples.dtype != np.uint8:
        raise ValueError(f"samples must be uint8 taxel values, got {samples.dtype}")
    if tail_dlc not in (6, 8):
        raise ValueError(f"tail_dlc must be 6 (classic) or 8 (newer firmware), got {tail_dlc}")
    if message_class not in skin.classes:
        raise ValueError(f"message_class {message_class} is not among {skin.classes}")
    arbitration_id = (message_class << 8) | (skin.board << 4) | skin.triangle
    messages = []
    for i, sample in enumerate(samples):
        t = start_s + i * period_s
        tail = bytes([TAIL, *sample[7:]]) + bytes(tail_dlc - 6)
        for stamp, data in ((t, bytes([HEAD, *sample[:7]])), (t + period_s / 100, tail)):
            messages.append(can.Message(timestamp=stamp, arbitration_id=arbitration_id,
                                        is_extended_id=False, data=data))  # fmt: skip
    return messages


def publish(bus: can.BusABC, samples, skin: SkinId = SkinId(), **encoding) -> int:
    """Send the frames of ``samples`` ``[n, 12]`` on any python-can bus, as the fingertip would
    (a simulated fingertip's taps, for instance); returns the number of frames sent.
    ``encoding``: the keyword arguments of `encode_samples`."""
    messages = encode_samples(samples, skin, **encoding)
    for message in messages:
        bus.send(message)
    return len(messages)
