"""palpate: active and adaptive Bayesian tactile perception, as numpyro programs on JAX."""

from palpate.exploration import Circle, EdgePose
from palpate.io import (
    FingertipParams,
    SimulatedFingertip,
    SimulatedPlatform,
    Workspace,
    WorkspaceError,
    collect,
    datasets,
)
from palpate.models import ClassSpace

__version__ = "0.1.0"

__all__ = [
    "Circle",
    "ClassSpace",
    "EdgePose",
    "FingertipParams",
    "SimulatedFingertip",
    "SimulatedPlatform",
    "Workspace",
    "WorkspaceError",
    "collect",
    "datasets",
]
