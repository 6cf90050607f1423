"""The simulated world: objects on the table, the fingertip's physics and its sessions, the
simulated platform, and the `Sensor`/`Platform` roles that the simulated and the real rig play."""

from palpate.world.fingertip import (
    FingertipParams,
    FingertipSession,
    SimulatedFingertip,
    draw_session,
    nominal_session,
    simulate_taps,
)
from palpate.world.objects import (
    OBJECTS,
    Circle,
    Contour,
    EdgePose,
    Ellipse,
    RoundedSquare,
    object_named,
)
from palpate.world.platform import SimulatedPlatform
from palpate.world.protocols import Platform, Sensor, Workspace, WorkspaceError

__all__ = [
    "OBJECTS",
    "Circle",
    "Contour",
    "EdgePose",
    "Ellipse",
    "FingertipParams",
    "FingertipSession",
    "Platform",
    "RoundedSquare",
    "Sensor",
    "SimulatedFingertip",
    "SimulatedPlatform",
    "Workspace",
    "WorkspaceError",
    "draw_session",
    "nominal_session",
    "object_named",
    "simulate_taps",
]
