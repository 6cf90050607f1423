"""Fitted likelihood parameters in a file (``.npz``), so a live session need not refit; and a
class prior in a file (``.npz``), for the command line's ``--prior``."""

from __future__ import annotations

import os
import typing
from pathlib import Path

import jax.numpy as jnp
import numpy as np

from palpate.models.classes import ClassPrior, ClassSpace
from palpate.models.likelihood import check_finite

__all__ = ["load_params", "load_prior", "save_params", "save_prior"]


def save_params(path: str | os.PathLike, likelihood, params) -> Path:
    """Write ``params`` (a NamedTuple or a dict of arrays) fitted by ``likelihood``, under its
    name: the file is read back with the default settings of the likelihood of that name (a
    plug-in's name is its ``module:Class``, `palpate.models.likelihood_named`)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fields = params._asdict() if hasattr(params, "_asdict") else dict(params)
    check_finite(fields, likelihood.name)  # never write parameters no session can use
    arrays = {f"param_{k}": np.asarray(v) for k, v in fields.items()}
    with path.open("wb") as file:
        np.savez_compressed(file, likelihood=np.str_(likelihood.name), **arrays)
    return path


def load_params(path: str | os.PathLike):
    """``(likelihood, params)`` from a file written by `save_params`; ValueError if it is not
    one, or if its arrays are not what that likelihood's parameters hold, or not finite real
    numbers."""
    from palpate.models import likelihood_named

    path = Path(path)
    stored = _read_arrays(path, "parameter")
    if "likelihood" not in stored:
        raise ValueError(f"{path} names no likelihood; write it with save_params")
    likelihood = likelihood_named(str(stored.pop("likelihood")))
    arrays = {key.removeprefix("param_"): value for key, value in stored.items()}
    check_finite(arrays, f"{path}: {likelihood.name}")
    arrays = {key: jnp.asarray(value) for key, value in arrays.items()}
    kind = typing.get_type_hints(type(likelihood).fit).get("return")
    if not hasattr(kind, "_fields"):  # a dict of arrays
        return likelihood, arrays
    if set(arrays) != set(kind._fields):
        raise ValueError(f"{path} holds {sorted(arrays)}; {likelihood.name} parameters are "
                         f"{list(kind._fields)}")  # fmt: skip
    return likelihood, kind(**arrays)


def save_prior(path: str | os.PathLike, prior: ClassPrior) -> Path:
    """Write a `ClassPrior`'s tables (those not None) as ``angle_probs`` and ``position_probs``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    arrays = {k: np.asarray(v) for k, v in prior._asdict().items() if v is not None}
    with path.open("wb") as file:
        np.savez(file, **arrays)
    return path


def load_prior(path: str | os.PathLike, classes: ClassSpace = ClassSpace()) -> ClassPrior:
    """The `ClassPrior` in a file (``.npz`` with ``angle_probs`` and/or ``position_probs``; a
    table left out is uniform), checked against ``classes``; ValueError saying what is wrong."""
    path = Path(path)
    stored = _read_arrays(path, "prior")
    unknown = set(stored) - set(ClassPrior._fields)
    if unknown or not stored:
        raise ValueError(f"{path} must hold angle_probs and/or position_probs, got "
                         f"{sorted(stored)}")  # fmt: skip
    try:
        return ClassPrior(**stored).check(classes)
    except ValueError as error:
        raise ValueError(f"{path}: {error}") from error


def _read_arrays(path: Path, kind: str) -> dict[str, np.ndarray]:
    """The arrays of an ``.npz`` file; FileNotFoundError or ValueError naming the ``kind``."""
    if not path.is_file():
        raise FileNotFoundError(f"no {kind} file at {path}")
    try:
        with np.load(path) as arrays:
            return {key: arrays[key] for key in arrays.files}
    except (OSError, ValueError, EOFError) as error:  # an empty file: EOFError
        raise ValueError(f"{path} is not a {kind} file (.npz): {error or 'empty'}") from error
