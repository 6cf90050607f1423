"""Input and output: datasets, the simulated rig, and (later) the real one."""

from palpate.io import datasets
from palpate.io.collection import collect
from palpate.io.datasets import DatasetError
from palpate.io.fingertip import FingertipParams, SimulatedFingertip, simulate_taps
from palpate.io.platform import SimulatedPlatform
from palpate.io.protocols import Platform, Sensor, Workspace, WorkspaceError

__all__ = [
    "DatasetError",
    "FingertipParams",
    "Platform",
    "Sensor",
    "SimulatedFingertip",
    "SimulatedPlatform",
    "Workspace",
    "WorkspaceError",
    "collect",
    "datasets",
    "simulate_taps",
]
