"""Files and hardware: datasets and results, the CAN fingertip, the RCX axes and the NXT
tapper, the rigs (simulated and real) built from them, the live loop that runs perception on
either, and the record and replay of its sessions."""

from palpate.io import datasets
from palpate.io.can_fingertip import CanFingertip, SensorTimeout
from palpate.io.collection import collect
from palpate.io.datasets import DatasetError
from palpate.io.live import LivePerception, run_live
from palpate.io.rcx import RcxAxes, RcxError
from palpate.io.rig import NxtTapper, PublishingTapper, RigPlatform, real_rig, simulated_rig
from palpate.io.session import Session, read_session, replay

__all__ = [
    "CanFingertip",
    "DatasetError",
    "LivePerception",
    "NxtTapper",
    "PublishingTapper",
    "RcxAxes",
    "RcxError",
    "RigPlatform",
    "SensorTimeout",
    "Session",
    "collect",
    "datasets",
    "read_session",
    "real_rig",
    "replay",
    "run_live",
    "simulated_rig",
]
