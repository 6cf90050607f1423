"""The task: objects, environments, active perception and contour following, experiments."""

from palpate.exploration.contour import DecisionRecord, follow_contour
from palpate.exploration.environments import DatasetEnvironment, Environment, SimulatedEnvironment
from palpate.exploration.experiment import PAPER_THRESHOLDS, run_experiment
from palpate.exploration.objects import (
    OBJECTS,
    Circle,
    Contour,
    EdgePose,
    Ellipse,
    RoundedSquare,
    object_named,
)

__all__ = [
    "OBJECTS",
    "PAPER_THRESHOLDS",
    "Circle",
    "Contour",
    "DatasetEnvironment",
    "DecisionRecord",
    "EdgePose",
    "Ellipse",
    "Environment",
    "RoundedSquare",
    "SimulatedEnvironment",
    "follow_contour",
    "object_named",
    "run_experiment",
]
