"""Input and output: datasets, the simulated rig, the real one (CAN fingertip, RCX axes, NXT
tapper) and the live loop that runs perception on either."""

from palpate.io import datasets
from palpate.io.can_fingertip import CanFingertip, SensorTimeout
from palpate.io.collection import collect
from palpate.io.datasets import DatasetError
from palpate.io.fingertip import (
    FingertipParams,
    FingertipSession,
    SimulatedFingertip,
    draw_session,
    simulate_taps,
)
from palpate.io.live import LivePerception, Session, read_session, replay, run_live
from palpate.io.platform import SimulatedPlatform
from palpate.io.protocols import Platform, Sensor, Workspace, WorkspaceError
from palpate.io.rcx import RcxAxes, RcxError
from palpate.io.rig import NxtTapper, PublishingTapper, RigPlatform, real_rig, simulated_rig

__all__ = [
    "CanFingertip",
    "DatasetError",
    "FingertipParams",
    "FingertipSession",
    "LivePerception",
    "NxtTapper",
    "Platform",
    "PublishingTapper",
    "RcxAxes",
    "RcxError",
    "RigPlatform",
    "Sensor",
    "SensorTimeout",
    "Session",
    "SimulatedFingertip",
    "SimulatedPlatform",
    "Workspace",
    "WorkspaceError",
    "collect",
    "datasets",
    "draw_session",
    "read_session",
    "real_rig",
    "replay",
    "run_live",
    "simulate_taps",
    "simulated_rig",
]
