"""A live session's record and its replay: `Session` writes every frame, tap and decision of
`palpate.io.live.run_live` as it happens; `read_session` reads them back and `replay` reruns
online inference on what a session recorded, even one that was killed."""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import NamedTuple

import can
import numpy as np
import xarray as xr

from palpate.io.can import SkinId, decode_frames
from palpate.io.datasets import load, save
from palpate.io.live import LiveDecision, LivePerception, run_live
from palpate.models.data import N_SAMPLES, N_TAXELS
from palpate.world.protocols import Workspace

__all__ = ["EndOfRecording", "Recording", "ReplayPlatform", "Session", "read_session", "replay"]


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
