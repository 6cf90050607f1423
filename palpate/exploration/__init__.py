"""The task: environments, active perception and contour following, experiments."""

from palpate.exploration.contour import DecisionRecord, contour_runs, follow_contour
from palpate.exploration.environments import DatasetEnvironment, Environment, SimulatedEnvironment
from palpate.exploration.experiment import PAPER_THRESHOLDS, run_experiment
from palpate.exploration.lanes import REPOSITION

__all__ = [
    "PAPER_THRESHOLDS",
    "REPOSITION",
    "DatasetEnvironment",
    "DecisionRecord",
    "Environment",
    "SimulatedEnvironment",
    "contour_runs",
    "follow_contour",
    "run_experiment",
]
