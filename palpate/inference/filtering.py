"""Exact recursive Bayesian filtering over the classes (Eq. 1, 5-9), in log space.

Pure jitted functions, batched over any leading dims. A belief is a normalised log-probability
``[..., n_classes]`` over angle-major class indices (see `palpate.models.ClassSpace`). Within a
decision the sensor moves, and the filter's belief is over the *tracked* positions: the band and
a margin past either end (`extend_belief`, `fold_belief`), so a sensor moved off the band is
tracked where it went. Working in log space, no number of taps underflows.
"""

from __future__ import annotations

from functools import partial

import jax
import jax.numpy as jnp
from jax.scipy.special import logsumexp

from palpate.models.classes import ClassSpace
from palpate.types import Array, ArrayLike, Float, Int, LogBelief, TrackedBelief

__all__ = [
    "angle_marginal",
    "extend_belief",
    "filter_step",
    "fold_belief",
    "log_angle_marginal",
    "map_estimate",
    "marginals",
    "shift_positions",
    "update",
]


@jax.jit
def update(log_belief: LogBelief, log_lik: LogBelief) -> tuple[LogBelief, Float[Array, "*batch"]]:
    """One Bayes step (Eq. 1), normalised by the evidence (Eq. 5).

    Args:
        log_belief: prior ``[..., n_classes]``.
        log_lik: ``log P(z_t | c)`` ``[..., n_classes]``.

    Returns:
        the posterior ``[..., n_classes]`` and ``log P(z_t | z_1:t-1)`` ``[...]``.
    """
    joint = log_belief + log_lik
    peak = jnp.max(joint, axis=-1, keepdims=True)
    log_evidence = peak + jnp.log(jnp.exp(joint - peak).sum(-1, keepdims=True))
    return joint - log_evidence, log_evidence[..., 0]


def _grid(log_belief, classes: ClassSpace):
    return log_belief.reshape(*log_belief.shape[:-1], classes.n_angles, classes.n_positions)


@partial(jax.jit, static_argnames="classes")
def marginals(
    log_belief: LogBelief, classes: ClassSpace = ClassSpace()
) -> tuple[Float[Array, "*batch n_positions"], Float[Array, "*batch n_angles"]]:
    """Position and angle beliefs (Eq. 6-7): ``[..., n_positions]`` and ``[..., n_angles]``
    probabilities."""
    grid = _grid(log_belief, classes)
    return jnp.exp(logsumexp(grid, axis=-2)), jnp.exp(logsumexp(grid, axis=-1))


@partial(jax.jit, static_argnames="classes")
def log_angle_marginal(log_belief: LogBelief, classes: ClassSpace = ClassSpace()
                       ) -> Float[Array, "*batch n_angles"]:  # fmt: skip
    """The angle belief (Eq. 7) alone, as log-probabilities ``[..., n_angles]``."""
    return logsumexp(_grid(log_belief, classes), axis=-1)


@partial(jax.jit, static_argnames="classes")
def angle_marginal(log_belief: LogBelief, classes: ClassSpace = ClassSpace()
                   ) -> Float[Array, "*batch n_angles"]:  # fmt: skip
    """The angle belief (Eq. 7) alone, ``[..., n_angles]``."""
    return jnp.exp(log_angle_marginal(log_belief, classes))


@partial(jax.jit, static_argnames="classes")
def map_estimate(log_belief: LogBelief, classes: ClassSpace = ClassSpace()
                 ) -> tuple[Int[Array, "*batch"], Int[Array, "*batch"]]:  # fmt: skip
    """MAP angle and position classes of the marginals (Eq. 8-9): two int arrays ``[...]``."""
    position, angle = marginals(log_belief, classes)
    return jnp.argmax(angle, axis=-1), jnp.argmax(position, axis=-1)


def _tracked(x, classes: ClassSpace):
    return x.reshape(*x.shape[:-1], classes.n_angles, classes.n_tracked)


@partial(jax.jit, static_argnames="classes")
def extend_belief(log_belief: LogBelief, classes: ClassSpace = ClassSpace()
                  ) -> tuple[TrackedBelief, TrackedBelief]:  # fmt: skip
    """A belief over the classes as one over the tracked positions, the band and
    ``classes.margin`` positions past either end (none of it there yet).

    Args:
        log_belief: normalised ``[..., n_classes]``.

    Returns:
        the tracked belief ``[..., n_angles * n_tracked]``, as log and as probabilities.
    """
    m = classes.margin
    grid = _grid(log_belief, classes)
    grid = jnp.pad(grid, [(0, 0)] * (grid.ndim - 1) + [(m, m)], constant_values=-jnp.inf)
    tracked = grid.reshape(*log_belief.shape[:-1], -1)
    return tracked, jnp.exp(tracked)


@partial(jax.jit, static_argnames="classes")
def fold_belief(log_tracked: TrackedBelief, classes: ClassSpace = ClassSpace()) -> LogBelief:
    """A tracked belief ``[..., n_angles * n_tracked]`` over the classes ``[..., n_classes]``:
    a position past either end of the band counts as the end's class, which is what the sensor
    perceives there."""
    k, m = classes.n_positions, classes.margin
    grid = _tracked(log_tracked, classes)
    if k == 1:
        return logsumexp(grid, axis=-1)
    # one pass over the margins, not a [n_tracked, n_positions] fold per belief
    low = logsumexp(grid[..., : m + 1], axis=-1, keepdims=True)
    high = logsumexp(grid[..., m + k - 1 :], axis=-1, keepdims=True)
    folded = jnp.concatenate([low, grid[..., m + 1 : m + k - 1], high], axis=-1)
    return folded.reshape(*log_tracked.shape[:-1], classes.n_classes)


@partial(jax.jit, static_argnames="classes")
def shift_positions(log_belief: TrackedBelief, move: Int[ArrayLike, "*batch"],
                    classes: ClassSpace = ClassSpace()) -> TrackedBelief:  # fmt: skip
    """The transition between taps: the sensor moved ``move`` position classes along the edge
    normal, so each class's position shifts by ``move`` (a deterministic hidden-Markov step).

    Beliefs are over the tracked positions (`extend_belief`), so a sensor moved past an end of
    the band and back returns where it was. Only belief shifted past the margin piles up in the
    last tracked position (in single decisions of the calibrated world a margin of 18 gave the
    same errors as the default 9).

    Args:
        log_belief: normalised ``[..., n_angles * n_tracked]``.
        move: integer moves ``[...]`` (broadcast against the belief's leading dims).
    """
    return _shift(log_belief, jnp.exp(log_belief), move, classes)


def _shift(log_belief, belief, move, classes: ClassSpace):
    """`shift_positions` given the belief both as log and as probabilities (the filter has both:
    the piles at the ends are sums of probabilities, so no further exponentials)."""
    k = classes.n_tracked
    log_grid, grid = _tracked(log_belief, classes), _tracked(belief, classes)
    m = jnp.asarray(move, jnp.int32)[..., None, None]
    source = jnp.arange(k) - m
    index = jnp.broadcast_to(jnp.clip(source, 0, k - 1), log_grid.shape)
    moved = jnp.where((source >= 0) & (source < k), jnp.take_along_axis(log_grid, index, -1),
                      -jnp.inf)  # fmt: skip
    position = jnp.arange(k)
    # masks [..., position, 2] selecting what lands on the first and on the last position
    m = m[..., 0, :]
    ends = jnp.stack(jnp.broadcast_arrays(position <= -m, position >= k - 1 - m), -1)
    piles = jnp.log(jnp.einsum("...ak,...ke->...ae", grid, ends.astype(grid.dtype)))
    moved = moved.at[..., :1].set(piles[..., :1]).at[..., k - 1 :].set(piles[..., 1:])
    return moved.reshape(log_belief.shape)


def filter_step(log_belief: TrackedBelief, belief: TrackedBelief, move: Int[ArrayLike, "*batch"],
                log_lik: LogBelief, classes: ClassSpace
                ) -> tuple[TrackedBelief, TrackedBelief, Float[Array, "*batch n_tracked"],
                           Float[Array, "*batch n_angles"]]:  # fmt: skip
    """One tap of the filter, fused: shift by ``move``, update with ``log_lik``, marginals.

    Takes and returns the belief both as log and as probabilities, so one exponential per class
    serves the normalisation, both marginals and the next shift.

    Args:
        log_belief, belief: the tracked belief before the move, ``[..., n_angles * n_tracked]``.
        move: integer ``[...]``, position classes moved since the last tap.
        log_lik: the tap's ``log P(z | c)`` over the classes, ``[..., n_classes]``; past either
            end of the band a tap is the end's.

    Returns:
        ``(log_posterior, posterior, position_marginal [..., n_tracked],
        angle_marginal [..., n_angles])``.
    """
    m = classes.margin
    lik = _grid(log_lik, classes)
    lik = jnp.pad(lik, [(0, 0)] * (lik.ndim - 1) + [(m, m)], mode="edge")
    joint = _shift(log_belief, belief, move, classes) + lik.reshape(log_belief.shape)
    peak = jnp.max(joint, axis=-1, keepdims=True)
    scaled = jnp.exp(joint - peak)
    total = scaled.sum(-1, keepdims=True)
    posterior = scaled / total
    grid = _tracked(posterior, classes)
    return joint - peak - jnp.log(total), posterior, grid.sum(-2), grid.sum(-1)
