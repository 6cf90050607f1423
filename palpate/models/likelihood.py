"""The tactile likelihood: the `Likelihood` protocol and the numpyro program all of them share.

A likelihood says how a tap ``z`` (``[100 samples, 12 taxels]``) arises from a class. Every
likelihood in palpate is, first, a numpyro program (`TapLikelihood.model`): the class hierarchy,
then each sample of each tap drawn i.i.d. from the class's emission distribution over the 12
taxels, the class's position moving with the sensor between taps. The fast path
(`log_likelihood`) must agree with enumeration of that program (`palpate.models.enumeration`).

Tempering. Eq. 4 of the paper averages the log-likelihood over samples and taxels instead of
summing it: with ``reduction="mean"`` (the default) every observation site is scaled by
``1 / (n_samples * n_taxels)``, a tempered likelihood that keeps one tap from being decisive on
its own. ``reduction="sum"`` is the plain i.i.d. likelihood.
"""

from __future__ import annotations

import abc
from typing import Any, Protocol

import jax
import jax.numpy as jnp
import numpy as np
import numpyro
import xarray as xr
from numpyro import handlers

from palpate.models.classes import ClassSpace
from palpate.models.data import N_SAMPLES, N_TAXELS, validate

__all__ = [
    "REDUCTIONS",
    "Likelihood",
    "TapLikelihood",
    "check_finite",
    "check_likelihood_object",
    "check_taps",
    "training_taps",
]

REDUCTIONS = ("mean", "sum")


class Likelihood(Protocol):
    """What palpate needs of a likelihood; swapping one anywhere is one argument.
    `TapLikelihood` implements all but `fit`, `log_likelihood` and the emission."""

    name: str
    scale: float  # the weight of each sample's log-likelihood (1/1200 for Eq. 4's mean)

    def fit(self, train: xr.Dataset, classes: ClassSpace) -> Any:
        """Fit to a training dataset; returns the parameters, a pytree."""
        ...

    def log_likelihood(self, params, taps) -> jnp.ndarray:
        """``log P(z | c)`` for taps ``[..., 100, 12]``: ``[..., n_classes]``."""
        ...

    def model(self, params, taps=None, *, classes: ClassSpace, moves=None, n_taps: int = 1):
        """The numpyro program that draws a class and observes taps given it."""
        ...

    def check_params(self, params, classes: ClassSpace) -> None:
        """Raise ValueError unless ``params`` are finite numbers fitted for ``classes``."""
        ...

    def log_density_offset(self, params) -> float:
        """Constant that makes `log_likelihood` a log-density per count (see TapLikelihood)."""
        ...


def check_likelihood_object(likelihood) -> None:
    """TypeError unless ``likelihood`` has what `Likelihood` asks of one (a plug-in's product)."""
    missing = [attribute for attribute in ("name", "scale", "fit", "log_likelihood", "model",
                                           "check_params", "log_density_offset")
               if not hasattr(likelihood, attribute)]  # fmt: skip
    if missing:
        raise TypeError(
            f"{type(likelihood).__name__} is not a likelihood: it has no "
            f"{', '.join(missing)} (subclass palpate.models.EmissionLikelihood)"
        )


def check_finite(params, name: str) -> None:
    """ValueError unless every array of ``params`` holds real numbers, none NaN or infinite (a
    likelihood fed NaN parameters walks a rig as far as its workspace lets it)."""
    for path, leaf in jax.tree_util.tree_flatten_with_path(params)[0]:
        if isinstance(leaf, jax.core.Tracer):
            continue
        value = np.asarray(leaf)
        where = jax.tree_util.keystr(path, simple=True, separator=".") or "the parameters"
        if not (np.issubdtype(value.dtype, np.number) and not np.iscomplexobj(value)):
            raise ValueError(f"{name} parameters: {where} holds {value.dtype}, not real numbers")
        if not np.isfinite(value).all():
            raise ValueError(f"{name} parameters: {where} holds NaN or infinite values")


def check_taps(taps, name: str = "taps"):
    """Validate taps ``[..., 100, 12]`` of real numbers without NaN; returns them unconverted
    (jitted code converts them, so a tap of uint8 travels as bytes)."""
    shape = np.shape(taps)
    if len(shape) < 2 or shape[-2:] != (N_SAMPLES, N_TAXELS):
        raise ValueError(f"{name} must have shape [..., {N_SAMPLES}, {N_TAXELS}], got {shape}")
    dtype = np.dtype(taps.dtype) if hasattr(taps, "dtype") else np.asarray(taps).dtype
    if dtype == np.bool_ or not (
        np.issubdtype(dtype, np.integer) or np.issubdtype(dtype, np.floating)
    ):
        raise ValueError(f"{name} must hold integer or float counts, got dtype {dtype}")
    floating = np.issubdtype(dtype, np.floating)
    if floating and not isinstance(taps, jax.core.Tracer) and np.isnan(np.asarray(taps)).any():
        raise ValueError(f"{name} holds NaN values")  # values inside a jitted pipeline go unchecked
    return taps


def training_taps(train: xr.Dataset, classes: ClassSpace) -> np.ndarray:
    """A validated training set grouped by class: ``[n_angles, n_positions, taps, 100, 12]``."""
    validate(train, classes, source="training dataset")
    taps = train["taps"].values.astype(np.float32)
    return taps.reshape(
        classes.n_angles, classes.n_positions, classes.steps_per_position, N_SAMPLES, N_TAXELS
    )


class TapLikelihood(abc.ABC):
    """Base of palpate's likelihoods: the numpyro program, written once.

    A subclass gives its parameters' ``[n_angles, n_positions, ...]`` tables, how a tap is
    observed (`observation`: raw counts, or histogram bins), the emission distribution of one
    sample given a class (`emission`), and a fast `log_likelihood` that agrees with the program.
    """

    name: str
    reduction: str = "mean"

    def __init__(self, reduction: str = "mean"):
        if reduction not in REDUCTIONS:
            raise ValueError(f"reduction must be one of {REDUCTIONS}, got {reduction!r}")
        self.reduction = reduction

    @property
    def scale(self) -> float:
        """Weight of each sample's log-likelihood: Eq. 4's mean, or 1 for the plain sum."""
        return 1.0 / (N_SAMPLES * N_TAXELS) if self.reduction == "mean" else 1.0

    @abc.abstractmethod
    def fit(self, train: xr.Dataset, classes: ClassSpace = ClassSpace()): ...

    def observation(self, params, taps) -> jnp.ndarray:
        """What the program observes of taps ``[..., 100, 12]``: the counts themselves, unless a
        likelihood observes something derived (the histogram: bin indices)."""
        return taps

    @abc.abstractmethod
    def emission(self, params, angle, position):
        """Distribution of one sample's 12 taxels (event shape ``(12,)``) given the class; the
        class indices may be arrays and broadcast (as under enumeration)."""

    @abc.abstractmethod
    def log_likelihood(self, params, taps) -> jnp.ndarray: ...

    @staticmethod
    @abc.abstractmethod
    def class_grid(params) -> tuple[int, int]:
        """``(n_angles, n_positions)`` the parameters were fitted for."""

    def log_density_offset(self, params) -> float:
        """What turns `log_likelihood` into a log-density per count of each sample and taxel
        (0 for likelihoods of counts; see the histogram). The same for every class, so it never
        changes a posterior; it makes held-out log-likelihoods comparable across likelihoods."""
        return 0.0

    def check_params(self, params, classes: ClassSpace) -> None:
        """Raise ValueError unless ``params`` are finite numbers fitted for ``classes``."""
        check_finite(params, self.name)
        grid = tuple(int(n) for n in self.class_grid(params))
        if grid != (classes.n_angles, classes.n_positions):
            raise ValueError(
                f"classes has {classes.n_angles} angles x {classes.n_positions} positions, but "
                f"the {self.name} parameters were fitted for {grid[0]} x {grid[1]}"
            )

    def model(
        self,
        params,
        taps=None,
        *,
        classes: ClassSpace = ClassSpace(),
        moves=None,
        n_taps: int = 1,
        angle_probs=None,
        position_probs=None,
    ):
        """Draw a class from the hierarchy, then observe taps ``[n_taps, 100, 12]`` of it.

        Between taps the sensor moves: ``moves[t]`` position classes just before tap ``t``
        (zeros if None). A sensor moved past an end of the band is there, and its taps are the
        end's (air, or the flat surface), as the environments serve them. The latent
        ``position`` is the position of the first tap.
        """
        self.check_params(params, classes)
        if taps is not None:
            taps = jnp.asarray(check_taps(taps), jnp.float32)
            taps = taps[None] if taps.ndim == 2 else taps
            n_taps = taps.shape[0]
        moves = jnp.zeros(n_taps, int) if moves is None else jnp.asarray(moves)
        angle, position = classes.hierarchy(angle_probs, position_probs)
        positions = []
        for move in moves:  # a deterministic walk of the position, tap by tap
            position = position + move
            seen = jnp.clip(position, 0, classes.n_positions - 1)
            positions.append(jnp.atleast_2d(seen))  # enumerated: [..., 1, 1] already
        positions = jnp.concatenate(positions, axis=-2)  # [..., n_taps, 1]: the tap plate's dim
        obs = None if taps is None else self.observation(params, taps)
        with numpyro.plate("tap", n_taps, dim=-2), numpyro.plate("sample", N_SAMPLES, dim=-1):
            with handlers.scale(scale=self.scale):
                numpyro.sample("z", self.emission(params, angle, positions), obs=obs)

    def __repr__(self) -> str:
        fields = ", ".join(f"{k}={v!r}" for k, v in vars(self).items() if not k.startswith("_"))
        return f"{type(self).__name__}({fields})"
