"""Brute-force references for the filter and the evidence it accumulates: plain NumPy loops
over classes and taps."""

import numpy as np

from palpate.models import ClassSpace

SPACE = ClassSpace()
SMALL = ClassSpace(n_angles=5, n_positions=4, position_step_mm=4.5, steps_per_position=1)


def random_belief(rng, shape=(), classes=SPACE, size=None):
    size = classes.n_classes if size is None else size
    return np.log(rng.dirichlet(np.ones(size), size=shape)).astype(np.float32)


def random_tracked(rng, shape=(), classes=SPACE):
    return random_belief(rng, shape, classes, classes.n_angles * classes.n_tracked)


def brute_force_shift(probs, move, classes):
    """Tracked probability moved position by position (piling up past the margin)."""
    k = classes.n_tracked
    out = np.zeros((classes.n_angles, k))
    grid = np.asarray(probs).reshape(classes.n_angles, k)
    for a in range(classes.n_angles):
        for j in range(k):
            out[a, min(max(j + move, 0), k - 1)] += grid[a, j]
    return out.ravel()


def brute_force_extend(probs, classes):
    grid = np.asarray(probs).reshape(classes.n_angles, classes.n_positions)
    out = np.zeros((classes.n_angles, classes.n_tracked))
    out[:, classes.margin : classes.margin + classes.n_positions] = grid
    return out.ravel()


def brute_force_fold(probs, classes):
    """A tracked position past an end of the band counts as the end's class."""
    grid = np.asarray(probs).reshape(classes.n_angles, classes.n_tracked)
    out = np.zeros((classes.n_angles, classes.n_positions))
    for j in range(classes.n_tracked):
        out[:, min(max(j - classes.margin, 0), classes.n_positions - 1)] += grid[:, j]
    return out.ravel()


def brute_force_episode(log_prior, log_liks, moves, threshold, classes):
    """Eq. 1 and 8 tap by tap over the tracked positions, a tap past the band's ends seen as
    the end's: (taps used, decided, posterior over the classes)."""
    belief = brute_force_extend(np.exp(log_prior), classes)
    seen = np.clip(np.arange(classes.n_tracked) - classes.margin, 0, classes.n_positions - 1)
    for t in range(len(log_liks)):
        belief = brute_force_shift(belief, int(moves[t]), classes)
        lik = np.exp(log_liks[t]).reshape(classes.n_angles, classes.n_positions)[:, seen]
        belief = belief * lik.ravel()
        belief = belief / belief.sum()
        if belief.reshape(classes.n_angles, -1).sum(-1).max() > threshold:
            return t + 1, True, brute_force_fold(belief, classes)
    return len(log_liks), False, brute_force_fold(belief, classes)
