"""Brute-force references for the filter and the evidence it accumulates: plain NumPy loops
over classes and taps."""

import numpy as np

from palpate.models import ClassSpace

SPACE = ClassSpace()
SMALL = ClassSpace(n_angles=5, n_positions=4, position_step_mm=4.5, steps_per_position=1)


def random_belief(rng, shape=(), classes=SPACE, size=None):
    size = classes.n_classes if size is None else size
    return np.log(rng.dirichlet(np.ones(size), size=shape)).astype(np.float32)


def brute_force_fold(probs, moved, classes):
    """A belief over the start classes of a sensor moved ``moved`` since, over the classes where
    it is now: a position past an end of the band counts as the end's class."""
    grid = np.asarray(probs).reshape(classes.n_angles, classes.n_positions)
    out = np.zeros_like(grid, dtype=float)
    for j in range(classes.n_positions):
        out[:, min(max(j + moved, 0), classes.n_positions - 1)] += grid[:, j]
    return out.ravel()


def brute_force_episode(log_prior, log_liks, moves, threshold, classes):
    """Eq. 1 and 8 tap by tap over the classes where the decision began, each tap seen where
    each class has been moved to (past the band's ends as the end's): (taps used, decided,
    posterior over the classes where the sensor is at the end)."""
    k = classes.n_positions
    belief, moved = np.exp(np.asarray(log_prior, float)), 0
    for t in range(len(log_liks)):
        moved += int(moves[t])
        seen = np.clip(np.arange(k) + moved, 0, k - 1)
        belief = belief * np.exp(log_liks[t]).reshape(classes.n_angles, k)[:, seen].ravel()
        belief = belief / belief.sum()
        if belief.reshape(classes.n_angles, -1).sum(-1).max() > threshold:
            return t + 1, True, brute_force_fold(belief, moved, classes)
    return len(log_liks), False, brute_force_fold(belief, moved, classes)
