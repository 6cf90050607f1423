"""A live session's record and its replay: `Session` writes every frame, tap and decision of
`palpate.io.live.run_live` as it happens; `read_session` reads them back and `replay` reruns
online inference on what a session recorded, even one that was killed."""

from __future__ import annotations

import json
import shutil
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

__all__ = [
    "KEPT",
    "EndOfRecording",
    "Recording",
    "ReplayPlatform",
    "Session",
    "kept_file",
    "read_session",
    "replay",
]

# files a session's configuration names, kept in the session directory as <name>.npz, so a
# session is whole by itself and replay follows no path out of it
KEPT = ("params", "prior")
PICTURE = "path.png"  # the session so far (`palpate.io.picture.SessionPicture`), kept by live


class Session:
    """The record of a live session in ``directory``, written as it happens, so a crash loses at
    most the tap in progress:

    - ``frames.asc``: every CAN frame received (python-can's ASC logger, flushed at every tap;
      a ``.blf`` name gives BLF, which python-can writes in blocks: a crash loses the last).
    - ``taps.nc``: every tap, a dataset of the session kind (`palpate.models.data`), replaced
      atomically after each tap (an HDF5 file appended to in place is not crash-safe).
    - ``session.jsonl``: one JSON object a line: ``start`` (the configuration), ``tap``,
      ``decision`` and ``end`` (how it ended).
    - ``path.png``: left to ``palpate live`` (`PICTURE`), never found there before.
    - ``params.npz`` and ``prior.npz``: copies of the files the configuration's `KEPT` entries
      name (recorded as these names, the originals as ``params_from`` and ``prior_from``).

    ``frames`` is the logger to give the fingertip as a listener.
    """

    def __init__(self, directory, config: dict, *, frames_name: str = "frames.asc"):
        self.directory = Path(directory)
        if (self.directory / "session.jsonl").exists():
            raise FileExistsError(f"{self.directory} already holds a session; choose another")
        if Path(frames_name).name != frames_name:
            raise ValueError(f"frames_name must be a file name, got {frames_name!r}")
        kept = {key: config[key] for key in KEPT if config.get(key) is not None}
        names = (frames_name, "taps.nc", "session.jsonl", PICTURE,
                 *(f"{key}.npz" for key in kept))  # fmt: skip
        paths = {name: self.directory / name for name in names}
        taken = [name for name, p in paths.items() if p.exists() or p.is_symlink()]
        if taken:  # another's data, or a link that would write through to another file
            raise FileExistsError(f"{self.directory} already holds {', '.join(taken)} that are "
                                  "not a session's own; choose another directory")  # fmt: skip
        self.directory.mkdir(parents=True, exist_ok=True)
        for key, source in kept.items():
            shutil.copyfile(source, self.directory / f"{key}.npz")
        self.config = {**config, "frames": frames_name, **{f"{k}_from": str(v) for k, v in
                       kept.items()}, **{key: f"{key}.npz" for key in kept}}  # fmt: skip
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
        problems: what of the record was missing or damaged, and what was read instead.
    """

    config: dict
    taps: np.ndarray
    xy: np.ndarray
    decisions: list
    dropped: dict
    status: str | None
    problems: list


def read_session(directory) -> Recording:
    """Read a session's record. The taps are decoded again from its frames log and checked
    against ``taps.nc``; a tap the log lacks (no CAN fingertip took it, or the log is missing or
    cut short) is read from ``taps.nc``. A line of ``session.jsonl`` cut short is skipped: the
    last one silently (a kill cuts it), any other with a problem said. Nothing is dropped
    without a word in ``problems``; ValueError only where a tap is in neither record."""
    directory = Path(directory)
    path = directory / "session.jsonl"
    if not path.is_file():
        raise FileNotFoundError(f"no session.jsonl in {directory}: not a live session's record")
    lines, events, problems = path.read_text().splitlines(), [], []
    for number, line in enumerate(lines, 1):
        try:
            events.append(json.loads(line))
        except json.JSONDecodeError:
            if number < len(lines):  # the last line is the one a kill cuts short
                problems.append(f"line {number} of session.jsonl is not JSON; skipped")
    if not events or not isinstance(events[0], dict) or events[0].get("event") != "start":
        raise ValueError(f"{path} does not begin with the session's start event")
    config = events[0]
    _check_config(config, path)
    known = [e for e in events[1:] if isinstance(e, dict) and e.get("event") in EVENTS]
    if len(known) < len(events) - 1:
        problems.append(f"{len(events) - 1 - len(known)} lines of session.jsonl are no event "
                        f"palpate records ({', '.join(EVENTS)}); skipped")  # fmt: skip
    decisions = [e for e in known if e["event"] == "decision"]
    if not all(isinstance(d.get("angle_deg"), int | float) and _is_count(d.get("taps"))
               for d in decisions):  # fmt: skip
        raise ValueError(f"{path}: a decision event lacks its angle_deg or taps")
    events = [config, *known]
    taps = [e for e in events if e.get("event") == "tap"]
    for event in taps:
        first, where = event.get("first_sample"), (event.get("x_mm"), event.get("y_mm"))
        if not (_is_count(event.get("index")) and (first is None or _is_count(first))
                and all(isinstance(v, int | float) for v in where)):  # fmt: skip
            raise ValueError(f"{path}: a tap event is damaged: {event}")
    board, triangle, classes = config.get("skin", SkinId())
    skin = SkinId(board, triangle, tuple(classes))
    decoded = _decode_log(directory, config.get("frames", "frames.asc"), skin, problems)
    saved = directory / "taps.nc"
    stored = load(saved)["taps"].values if saved.is_file() else np.empty((0, N_SAMPLES, N_TAXELS))
    cut = []
    for event in taps:
        first, index = event["first_sample"], event["index"]
        tap = np.empty((0, N_TAXELS))
        if first is not None:
            tap = decoded.samples[first : first + N_SAMPLES]
        if len(tap) < N_SAMPLES and index < len(stored):  # not in the log: taps.nc has it
            if first is not None:
                problems.append(f"tap {index} is not in the frames log; read from taps.nc")
            tap = stored[index]
        if len(tap) < N_SAMPLES:
            raise ValueError(f"tap {index} is neither in {config.get('frames')} "
                             f"({len(decoded.samples)} samples) nor in taps.nc "
                             f"({len(stored)} taps)")  # fmt: skip
        cut.append(tap)
    cut = np.stack(cut) if cut else np.empty((0, N_SAMPLES, N_TAXELS), np.uint8)
    indices = np.array([e["index"] for e in taps], int)
    kept = indices < len(stored)
    if not np.array_equal(stored[indices[kept]], cut[kept]):
        raise ValueError(f"the taps in {saved} differ from those decoded "
                         f"from {config['frames']}")  # fmt: skip
    ended = [e["status"] for e in events if e.get("event") == "end"]
    return Recording(
        config, cut, np.array([[e["x_mm"], e["y_mm"]] for e in taps]).reshape(-1, 2),
        [{k: v for k, v in e.items() if k != "event"} for e in events
         if e.get("event") == "decision"],
        decoded.dropped, ended[0] if ended else None, problems,
    )  # fmt: skip


EVENTS = ("tap", "decision", "end")
RECORDED = {
    "likelihood": str,
    "strategy": str,
    "forward": str,
    "confidence": str,
    "threshold": int | float,
    "max_taps": int,
    "params": str | None,
    "prior": str | None,
}


def _check_config(config: dict, path: Path) -> None:
    """ValueError naming the first setting of a start event that is not what live records."""
    for name, kind in RECORDED.items():
        value = config.get(name)
        if name in config and (not isinstance(value, kind) or isinstance(value, bool)):
            raise ValueError(f"{path}: the recorded {name} {value!r} is not a {kind}")
    skin = config.get("skin", list(SkinId()))
    if not (
        isinstance(skin, list | tuple) and len(skin) == 3 and isinstance(skin[2], list | tuple)
    ):
        raise ValueError(f"{path}: the recorded skin {skin!r} is not [board, triangle, classes]")
    if "max_taps" in config and config["max_taps"] < 1:
        raise ValueError(f"{path}: the recorded max_taps {config['max_taps']} is not >= 1")


def _is_count(value) -> bool:
    return isinstance(value, int) and not isinstance(value, bool) and value >= 0


def kept_file(directory, config: dict, key: str) -> Path | None:
    """The session's own copy of the file its configuration names under ``key`` (`KEPT`), or
    None where it names none; ValueError where the name leads out of the session directory or
    the file is gone."""
    name = config.get(key)
    if name is None:
        return None
    path = Path(directory) / str(name)
    if not _plain_name(name) or not path.is_file() or path.is_symlink():
        raise ValueError(f"the recorded {key} {name!r} is not a file of the session directory "
                         f"{directory}; give --{key} to choose one")  # fmt: skip
    return path


def _plain_name(name) -> bool:
    """Whether ``name`` names a file in a directory itself, not a path leading elsewhere."""
    return isinstance(name, str) and Path(name).name == name and name not in ("", ".", "..")


def _decode_log(directory: Path, name, skin: SkinId, problems: list):
    """The session's frames log decoded; a log that is missing or names a file outside the
    session directory decodes to nothing, with the problem said."""
    if not _plain_name(name):
        problems.append(f"the frames log {name!r} is not a file of the session directory; "
                        "taps are read from taps.nc")  # fmt: skip
        return decode_frames([], skin)
    if not (directory / name).is_file() or (directory / name).is_symlink():
        problems.append(f"no frames log {name}; taps are read from taps.nc")
        return decode_frames([], skin)
    with can.LogReader(directory / name) as frames:
        return decode_frames(_readable(frames, name, problems), skin)


def _readable(frames, name: str, problems: list):
    """The frames of a log up to the first it cannot read (a log cut short mid-line)."""
    frames = iter(frames)
    while True:
        try:
            yield next(frames)
        except StopIteration:
            return
        except (ValueError, IndexError, OSError) as error:
            problems.append(f"the frames log {name} is cut short ({error}); the taps after it "
                            "are read from taps.nc")  # fmt: skip
            return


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


def replay(recording: Recording, perception: LivePerception, *, on_decision=None, picture=None):
    """Rerun online inference on a recording's taps, in order, until they run out
    (``on_decision`` and ``picture`` as `run_live`'s).

    With the recorded settings the decisions are the recorded ones; with others the taps are
    still those taken where the recorded session went. Returns the decisions and the number of
    taps left over (those of a decision the recording ends in the middle of)."""
    if len(recording.taps) == 0:
        raise ValueError("the session recorded no taps: there is nothing to replay")
    platform, decisions = ReplayPlatform(recording), []

    def collect(decision):
        decisions.append(decision)
        if on_decision is not None:
            on_decision(decision)

    try:
        run_live(platform, perception, n_decisions=len(recording.taps), on_decision=collect,
                 picture=picture)  # fmt: skip
    except EndOfRecording:
        pass
    used = sum(d.taps for d in decisions)
    return decisions, len(recording.taps) - used
