"""Array types in jaxtyping's notation, as dynamax writes them: each dim is named for what its
axis is. ``*batch`` is any leading dims. Annotations document; nothing checks them at run time."""

from collections.abc import Callable
from typing import Any

from jaxtyping import Array, ArrayLike, Bool, Float, Int, PRNGKeyArray, Shaped, UInt8

__all__ = [
    "Array",
    "ArrayLike",
    "Bool",
    "BoolScalar",
    "Float",
    "Int",
    "IntScalar",
    "LogBelief",
    "Observe",
    "PRNGKeyArray",
    "Scalar",
    "Shaped",
    "UInt8",
    "XY",
]

Scalar = Float[ArrayLike, ""]
IntScalar = Int[ArrayLike, ""]
BoolScalar = Bool[ArrayLike, ""]
LogBelief = Float[Array, "*batch n_classes"]
"""Normalised log-probabilities over the classes (or a tap's log-likelihood over them)."""
XY = Float[ArrayLike, "2"]
"""A position on the table, mm."""
Observe = Callable[[PRNGKeyArray, Float[ArrayLike, ""], Float[ArrayLike, ""]], Any]
"""``observe(key, angle_deg, offset_mm)``: the likelihood of a tap at an edge pose, its
log-likelihood ``[n_classes]`` or a `palpate.inference.TapLikelihood`, from an environment
(`palpate.exploration.Environment.observer`)."""
