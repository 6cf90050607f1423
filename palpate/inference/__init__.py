"""Fast exact filtering in JAX: the engine that makes decisions."""

from palpate.inference.filtering import (
    Decision,
    angle_marginal,
    decide,
    extend_belief,
    filter_step,
    fold_belief,
    log_angle_marginal,
    map_estimate,
    marginals,
    shift_positions,
    update,
)

__all__ = [
    "Decision",
    "angle_marginal",
    "decide",
    "extend_belief",
    "filter_step",
    "fold_belief",
    "log_angle_marginal",
    "map_estimate",
    "marginals",
    "shift_positions",
    "update",
]
