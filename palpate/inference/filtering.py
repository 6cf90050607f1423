"""Exact recursive Bayesian filtering over the classes (Eq. 1, 5-9), in log space.

Pure jitted functions, batched over any leading dims. A belief is a normalised log-probability
``[..., n_classes]`` over angle-major class indices (see `palpate.models.ClassSpace`). Within a
decision the sensor moves; the filter keeps its belief over the classes where the decision
*began* and the sensor's displacement since, so a move is one integer, not a shift of the
belief, and a sensor moved off the band and back is where it went, however far
(`filter_step`, `fold_belief`). That belief alone is position-major (`position_major`): a tap's
angle marginal then adds up rows of 72 contiguous floats, which XLA vectorises, where over
angle-major classes it summed runs of 18 (docs/performance.md). Working in log space, no number
of taps underflows.
"""

from __future__ import annotations

from functools import partial

import jax
import jax.numpy as jnp
import numpy as np
from jax.scipy.special import logsumexp

from palpate.models.classes import ClassSpace
from palpate.types import Array, ArrayLike, Float, Int, LogBelief

__all__ = [
    "angle_major",
    "angle_marginal",
    "filter_step",
    "fold_belief",
    "log_angle_marginal",
    "map_estimate",
    "marginals",
    "normalise",
    "position_major",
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


def _transposed(log_belief, rows: int, columns: int):
    """``[..., rows * columns]`` as ``[..., columns * rows]``, each grid transposed: a gather of a
    constant permutation, which XLA's CPU runs in half the time of its transposition."""
    order = np.arange(rows * columns).reshape(rows, columns).T.ravel()
    return log_belief[..., order]


def position_major(log_belief: LogBelief, classes: ClassSpace = ClassSpace()) -> LogBelief:
    """A belief over angle-major classes as the filter keeps its own: position-major,
    ``[..., n_positions * n_angles]``, index ``position * n_angles + angle``."""
    return _transposed(log_belief, classes.n_angles, classes.n_positions)


def angle_major(log_belief: LogBelief, classes: ClassSpace = ClassSpace()) -> LogBelief:
    """A position-major belief (`position_major`) over angle-major classes again."""
    return _transposed(log_belief, classes.n_positions, classes.n_angles)


def _seen(log_lik: LogBelief, moved: Int[ArrayLike, "*batch"], classes: ClassSpace) -> LogBelief:
    """A tap's log-likelihood (angle-major) as each start class sees it, position-major: the class
    that started at position ``p`` is now at ``p + moved``, and a tap past either end of the band
    is the end's. XLA's CPU runs this gather and transposition as one copy, three times as fast
    as a gather of the position-major classes themselves."""
    k = classes.n_positions
    grid = _grid(log_lik, classes)
    index = jnp.clip(jnp.arange(k) + jnp.asarray(moved, jnp.int32)[..., None], 0, k - 1)
    seen = jnp.take_along_axis(grid, jnp.broadcast_to(index[..., None, :], grid.shape), -1)
    return jnp.swapaxes(seen, -1, -2).reshape(log_lik.shape)


@partial(jax.jit, static_argnames="classes")
def fold_belief(log_belief: LogBelief, moved: Int[ArrayLike, "*batch"],
                classes: ClassSpace = ClassSpace()) -> LogBelief:  # fmt: skip
    """The filter's belief over the start classes (position-major, `position_major`)
    ``[..., n_classes]`` of a sensor moved ``moved [...]`` position classes since, as one over the
    angle-major classes where it is now: a position past either end of the band counts as the
    end's class, which is what the sensor perceives there."""
    k, n = classes.n_positions, classes.n_angles
    if k == 1:  # every position is the one class
        return log_belief
    grid = log_belief.reshape(*log_belief.shape[:-1], k, n)
    moved = jnp.asarray(moved, jnp.int32)[..., None]
    source = jnp.arange(k) - moved  # the start position now at each class
    inside = jnp.take_along_axis(
        grid, jnp.broadcast_to(jnp.clip(source, 0, k - 1)[..., :, None], grid.shape), -2
    )
    inside = jnp.where(((source >= 0) & (source < k))[..., :, None], inside, -jnp.inf)
    # one end at most gathers several start positions: the low one after a move down, the high
    # one after a move up (after none, each end is its own start position)
    down = moved < 0
    now = jnp.arange(k) + moved  # where each start position is now
    piled = jnp.where(down, now <= 0, now >= k - 1)[..., :, None]
    end = logsumexp(jnp.where(piled, grid, -jnp.inf), axis=-2)
    low = jnp.where(down, end, inside[..., 0, :])
    high = jnp.where(down, inside[..., k - 1, :], end)
    folded = inside.at[..., 0, :].set(low).at[..., k - 1, :].set(high)
    return jnp.swapaxes(folded, -1, -2).reshape(log_belief.shape)


def filter_step(log_belief: LogBelief, moved: Int[ArrayLike, "*batch"], log_lik: LogBelief,
                classes: ClassSpace
                ) -> tuple[LogBelief, Float[Array, "*batch n_positions"],
                           Float[Array, "*batch n_angles"]]:  # fmt: skip
    """One tap of the filter, fused: Bayes with the tap's ``log_lik`` as each start class sees it
    (`_seen`), the normalisation and both marginals, from one exponential per class.

    Args:
        log_belief: normalised, over the start classes, position-major ``[..., n_classes]``.
        moved: integer ``[...]``, position classes the sensor moved since the decision began.
        log_lik: the tap's ``log P(z | c)`` over the (angle-major) classes, ``[..., n_classes]``.

    Returns:
        ``(log_posterior, position_marginal [..., n_positions], angle_marginal
        [..., n_angles])``, the posterior position-major, the position marginal over the start
        positions (a sensor's position now is its start position plus ``moved``).
    """
    return normalise(log_belief + _seen(log_lik, moved, classes), classes)


def normalise(joint: LogBelief, classes: ClassSpace
              ) -> tuple[LogBelief, Float[Array, "*batch n_positions"],
                         Float[Array, "*batch n_angles"]]:  # fmt: skip
    """A position-major belief ``[..., n_classes]``, not normalised, normalised, and its position
    and angle marginals, from one exponential per class (`filter_step`'s outputs)."""
    peak = jnp.max(joint, axis=-1, keepdims=True)
    scaled = jnp.exp(joint - peak)
    grid = scaled.reshape(*scaled.shape[:-1], classes.n_positions, classes.n_angles)
    angles = grid.sum(-2)
    total = angles.sum(-1, keepdims=True)
    return joint - peak - jnp.log(total), grid.sum(-1) / total, angles / total
