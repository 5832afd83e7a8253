"""Virtual leaders: paths in time with heading, speed and turn rate from derivatives."""

from __future__ import annotations

from formation_mpc.leaders.base import Leader, LeaderState, LeaderTrack
from formation_mpc.leaders.paths import (
    LEADER_PARAMETERS,
    Circle,
    Lemniscate,
    Line,
    RecordedPath,
    Sinusoid,
    Waypoints,
    make_leader,
)
from formation_mpc.leaders.views import HeldLeader

__all__ = [
    "LEADER_PARAMETERS",
    "Circle",
    "HeldLeader",
    "Leader",
    "LeaderState",
    "LeaderTrack",
    "Lemniscate",
    "Line",
    "RecordedPath",
    "Sinusoid",
    "Waypoints",
    "make_leader",
]
