"""A sweep's SPEC.toml: fixed settings (``[sweep]``) and axes (``[axes]``) whose Cartesian
product is the sweep's cells, every value checked before any work."""

from __future__ import annotations

import itertools
import json
import math
import re
import tomllib
from pathlib import Path
from typing import NamedTuple

from palpate.adaptation import CONFIDENCES, FORWARD_MODELS, STRATEGIES
from palpate.analysis.reproduce import ENVIRONMENTS
from palpate.exploration import PAPER_THRESHOLDS, REPOSITION
from palpate.inference import check_thresholds
from palpate.models import likelihood_named
from palpate.world import OBJECTS, FingertipParams

__all__ = ["AXES", "DEFAULTS", "Spec", "cell_name", "read_spec"]

# the settings of a cell, and their values where SPEC names none
DEFAULTS = {
    "likelihood": "histogram",
    "strategy": "active",
    "forward": "paper",
    "confidence": "paper",
    "object": "circle",
    "seed": 0,
    "runs": 100,
    "decisions": 72,
    "thresholds": list(PAPER_THRESHOLDS),
    "max_taps": 50,
    "environment": "dataset",
    "reposition": "edge",
}
# what may be an axis: the choices of a cell, and every parameter of the simulated fingertip
AXES = ("likelihood", "strategy", "forward", "confidence", "object", "seed", "reposition",
        *FingertipParams._fields)  # fmt: skip


class Spec(NamedTuple):
    """A checked sweep: ``fixed`` settings (every key of `DEFAULTS` not an axis, and fingertip
    parameters held fixed) and ``axes`` (name -> list of values, in SPEC's order)."""

    fixed: dict
    axes: dict

    def cells(self) -> list[dict]:
        """Every cell's axis values, the last axis varying fastest."""
        return [dict(zip(self.axes, values, strict=True))
                for values in itertools.product(*self.axes.values())]  # fmt: skip

    def canonical(self) -> str:
        """The spec as JSON, the same for the same sweep."""
        return json.dumps({"fixed": self.fixed, "axes": self.axes}, sort_keys=True)


def cell_name(cell: dict) -> str:
    """A file name for a cell: its axis values, e.g. ``likelihood=histogram,seed=1``."""
    name = ",".join(f"{k}={v}" for k, v in cell.items()) or "cell"
    return re.sub(r"[^A-Za-z0-9._=,+-]", "_", name)


def read_spec(path) -> Spec:
    """The sweep of SPEC.toml at ``path``; ValueError naming the first thing wrong (a file that
    cannot be read or parsed, an unknown table, setting or axis, an empty axis, a value twice in
    an axis, an unknown name, a value out of range)."""
    path = Path(path)
    try:
        table = tomllib.loads(path.read_text())
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as error:
        raise ValueError(f"cannot read the sweep SPEC {path}: {error}") from error
    unknown = set(table) - {"sweep", "axes"}
    if unknown:
        raise ValueError(f"{path}: unknown tables {sorted(unknown)}; a SPEC has [sweep] and [axes]")
    fixed, axes = dict(table.get("sweep", {})), dict(table.get("axes", {}))
    for name in fixed:
        if name not in DEFAULTS and name not in FingertipParams._fields:
            raise ValueError(f"{path}: unknown setting {name!r} in [sweep]; known: "
                             f"{sorted(DEFAULTS)} and the fingertip's parameters")  # fmt: skip
    for name, values in axes.items():
        if name not in AXES:
            named = ", ".join(AXES[: -len(FingertipParams._fields)])
            raise ValueError(f"{path}: unknown axis {name!r}; axes are {named} "
                             "and the fingertip's parameters")  # fmt: skip
        if name in fixed:
            raise ValueError(f"{path}: {name!r} is both fixed in [sweep] and an axis")
        if not isinstance(values, list) or not values:
            raise ValueError(f"{path}: axis {name!r} must be a non-empty list, got {values!r}")
        if len({json.dumps(v) for v in values}) != len(values):
            raise ValueError(f"{path}: axis {name!r} names a value twice: {values}")
        for value in values:
            _check(path, name, value)
    for name, value in fixed.items():
        _check(path, name, value)
    fixed = {**{k: v for k, v in DEFAULTS.items() if k not in axes}, **fixed}
    return Spec(fixed, axes)


def _check(path: Path, name: str, value) -> None:
    """ValueError unless ``value`` is a valid ``name``."""
    choices = {"strategy": STRATEGIES, "forward": FORWARD_MODELS, "confidence": CONFIDENCES,
               "object": OBJECTS, "environment": ENVIRONMENTS,
               "reposition": REPOSITION}  # fmt: skip
    counts = {"runs": 1, "decisions": 1, "max_taps": 1, "seed": 0}

    def refuse(wanted: str):
        raise ValueError(f"{path}: {name} must be {wanted}, got {value!r}")

    if name in choices and value not in choices[name]:
        refuse(f"one of {sorted(choices[name])}")
    elif name in counts and (not isinstance(value, int) or isinstance(value, bool)
                             or not counts[name] <= value < 2**32):  # fmt: skip
        refuse(f"an integer in [{counts[name]}, 2**32)")
    elif name == "likelihood":
        if not isinstance(value, str):
            refuse("a likelihood's name")
        try:
            likelihood_named(value)
        except ValueError as error:
            raise ValueError(f"{path}: {error}") from error
    elif name == "thresholds":
        try:
            thresholds = check_thresholds(value, ndim=1)
        except (ValueError, TypeError):
            refuse("a list of belief thresholds in [0, 1]")
        if len(set(thresholds.tolist())) != len(thresholds):
            refuse("a list of distinct thresholds")
    elif name in FingertipParams._fields:
        default = getattr(FingertipParams(), name)
        if isinstance(default, tuple) or isinstance(value, bool):
            refuse("a number (a fingertip parameter that is one number)")
        if not isinstance(value, int | float) or not math.isfinite(value) or value < 0:
            refuse("a finite number >= 0")
