"""Fast exact filtering in JAX, and the evidence it accumulates: the engine that makes decisions."""

from palpate.inference.evidence import (
    Decision,
    EvidenceState,
    check_thresholds,
    decide,
)
from palpate.inference.filtering import (
    angle_major,
    angle_marginal,
    filter_step,
    fold_belief,
    log_angle_marginal,
    map_estimate,
    marginals,
    position_major,
    update,
)

__all__ = [
    "Decision",
    "EvidenceState",
    "angle_major",
    "angle_marginal",
    "check_thresholds",
    "decide",
    "filter_step",
    "fold_belief",
    "log_angle_marginal",
    "map_estimate",
    "marginals",
    "position_major",
    "update",
]
