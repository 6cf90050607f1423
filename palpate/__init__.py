"""palpate: active and adaptive Bayesian tactile perception, as numpyro programs on JAX."""

from palpate.adaptation import strategy_named
from palpate.exploration import DatasetEnvironment, run_experiment
from palpate.inference import decide
from palpate.io import collect, datasets
from palpate.models import (
    ClassSpace,
    GaussianLikelihood,
    HistogramLikelihood,
    MixtureLikelihood,
    likelihood_named,
)
from palpate.world import (
    Circle,
    EdgePose,
    FingertipParams,
    SimulatedFingertip,
    SimulatedPlatform,
    Workspace,
    WorkspaceError,
)

__version__ = "0.1.0"

__all__ = [
    "Circle",
    "ClassSpace",
    "DatasetEnvironment",
    "EdgePose",
    "FingertipParams",
    "GaussianLikelihood",
    "HistogramLikelihood",
    "MixtureLikelihood",
    "SimulatedFingertip",
    "SimulatedPlatform",
    "Workspace",
    "WorkspaceError",
    "collect",
    "datasets",
    "decide",
    "likelihood_named",
    "run_experiment",
    "strategy_named",
]
