"""The data collection procedure of the paper (section 3.3), written once for any `Platform`.

For each orientation around a circular stimulus, the sensor taps along the radius from the flat
surface across the edge to air. On the simulated platform this builds the default datasets; on a
real platform the same code collects real data. A `Journal` keeps each tap on disk as it is
taken, so a killed collection resumes where it stopped.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import xarray as xr
from tqdm.auto import tqdm

from palpate.io.files import write_atomic
from palpate.models.classes import ClassSpace
from palpate.models.data import N_SAMPLES, N_TAXELS
from palpate.world.objects import Circle
from palpate.world.protocols import Platform

__all__ = ["ENCODING", "Journal", "collect", "collection_dataset", "collection_plan"]

ENCODING = "iCub MTB raw counts: 8-bit, about 244 with no load, lower under more pressure"


def collection_plan(stimulus: Circle, classes: ClassSpace = ClassSpace()) -> np.ndarray:
    """Where the procedure taps: ``[orientation, step, xy]`` table positions, from the flat
    surface across the edge of ``stimulus`` to air, along the radius at every angle class."""
    return np.array(
        [[stimulus.point(a, d - classes.edge_mm) for d in classes.displacements_mm]
         for a in classes.angles_deg]
    )  # fmt: skip


TAP_BYTES = N_SAMPLES * N_TAXELS


class Journal:
    """The taps of a collection in progress, in ``directory``: ``plan.json`` (the settings it was
    begun with) and ``taps.u8`` (each tap's bytes, appended in plan order and synced to disk
    before the next move). A tap cut short by a kill is dropped when the journal is reopened.

    Args:
        directory: the journal's directory (made if absent).
        settings: what the collection is (JSON-able): reopening with other settings is refused.
        resume: continue the journal in ``directory``; without it an existing one is refused.

    ``taps`` is ``[n, 100, 12]`` uint8, the taps taken so far.
    """

    def __init__(self, directory, settings: dict, *, resume: bool = False):
        self.directory = Path(directory)
        plan, path = self.directory / "plan.json", self.directory / "taps.u8"
        settings = json.loads(json.dumps(settings))  # as it reads back: tuples become lists
        if any(p.is_symlink() for p in (self.directory, plan, path)):
            raise FileExistsError(f"{self.directory} holds a symlink; a journal never writes "
                                  "through one")  # fmt: skip
        if plan.is_file() and not resume:
            raise FileExistsError(f"{self.directory} holds a collection begun before: --resume "
                                  "continues it; or remove it")  # fmt: skip
        if resume and not plan.is_file():
            raise FileNotFoundError(f"no collection to resume in {self.directory}")
        if resume:
            begun = json.loads(plan.read_text())
            changed = sorted(k for k in begun.keys() | settings.keys()
                             if begun.get(k) != settings.get(k))  # fmt: skip
            if changed:
                raise ValueError(f"{self.directory} holds a collection begun with other "
                                 f"{', '.join(changed)}: resume it with those, or remove "
                                 "it")  # fmt: skip
        else:
            self.directory.mkdir(parents=True, exist_ok=True)
            if path.exists():
                raise FileExistsError(f"{path} is not a journal's own; choose another directory")
            write_atomic(plan, lambda tmp: tmp.write_text(json.dumps(settings, indent=1)))
        self._file = path.open("ab")
        whole = self._file.tell() // TAP_BYTES
        self._file.truncate(whole * TAP_BYTES)  # a tap a kill cut short
        kept = np.fromfile(path, np.uint8, whole * TAP_BYTES)
        self._taps = list(kept.reshape(-1, N_SAMPLES, N_TAXELS))

    @property
    def taps(self) -> np.ndarray:
        return np.array(self._taps, np.uint8).reshape(-1, N_SAMPLES, N_TAXELS)

    def append(self, tap) -> None:
        """Keep one tap ``[100, 12]`` uint8, on disk before this returns."""
        tap = np.asarray(tap)
        if tap.shape != (N_SAMPLES, N_TAXELS) or tap.dtype != np.uint8:
            raise ValueError(f"a tap must be uint8 [{N_SAMPLES}, {N_TAXELS}], got {tap.dtype} "
                             f"{list(tap.shape)}")  # fmt: skip
        self._file.write(tap.tobytes())
        self._file.flush()
        os.fsync(self._file.fileno())
        self._taps.append(tap)

    def close(self) -> None:
        self._file.close()


def collect(
    platform: Platform,
    stimulus: Circle,
    classes: ClassSpace = ClassSpace(),
    *,
    journal: Journal | None = None,
    sample_rate_hz: float = 50.0,
    attrs: dict | None = None,
    progress: bool = True,
) -> xr.Dataset:
    """Tap every (orientation, step) of the class space's band around ``stimulus``.

    Args:
        platform: moves and taps; every target is checked against its workspace before the first
            move, so a stimulus placed too near the limits fails before any tap.
        stimulus: where the object lies on the table (for a real rig: as measured).
        classes: orientations (its angle classes) and displacement steps to record.
        journal: keeps every tap as it is taken; the taps it holds already are not taken again
            (a resumed collection goes on from the next target).
        sample_rate_hz: the sensor's sampling rate, recorded in the attributes.
        attrs: extra attributes to record (the seed, the rig, ...).
        progress: show a progress bar (with the time left).

    Returns:
        the dataset of `collection_dataset`.
    """
    targets = collection_plan(stimulus, classes)
    plan = targets.reshape(-1, 2)
    for x, y in plan:
        platform.workspace.check(x, y)
    taps = [] if journal is None else list(journal.taps)
    if len(taps) > len(plan):
        raise ValueError(f"the journal holds {len(taps)} taps, the plan {len(plan)}")
    with tqdm(total=len(plan), initial=len(taps), desc="tapping", unit="tap",
              disable=not progress) as bar:  # fmt: skip
        for x, y in plan[len(taps) :]:
            platform.move_to(x, y)
            tap = np.asarray(platform.tap(), np.uint8)
            if journal is not None:
                journal.append(tap)
            taps.append(tap)
            bar.update()
    taps = np.stack(taps).reshape(targets.shape[:2] + taps[0].shape)
    attrs = {"stimulus": repr(stimulus), "platform": repr(platform), **(attrs or {})}
    return collection_dataset(taps, targets, classes, sample_rate_hz=sample_rate_hz, attrs=attrs)


def collection_dataset(taps: np.ndarray, targets: np.ndarray, classes: ClassSpace, *,
                       sample_rate_hz: float, attrs: dict) -> xr.Dataset:  # fmt: skip
    """The dataset of design.md from taps ``[orientation, step, sample, taxel]`` (uint8) taken at
    ``targets`` (`collection_plan`): ``taps`` with coordinates ``orientation_deg``,
    ``displacement_mm``, ``sample`` and ``taxel``, and the table position of every tap in
    ``x_mm`` and ``y_mm`` ``[orientation, step]``."""
    return xr.Dataset(
        {
            "taps": (("orientation", "step", "sample", "taxel"), np.asarray(taps, np.uint8)),
            "x_mm": (("orientation", "step"), targets[..., 0]),
            "y_mm": (("orientation", "step"), targets[..., 1]),
        },
        coords={
            "orientation_deg": ("orientation", classes.angles_deg),
            "displacement_mm": ("step", classes.displacements_mm),
            "sample": ("sample", np.arange(taps.shape[2])),
            "taxel": ("taxel", np.arange(taps.shape[3])),
        },
        attrs={
            "encoding": ENCODING,
            "sample_rate_hz": sample_rate_hz,
            "edge_mm": classes.edge_mm,
            **attrs,
        },
    )
