"""Virtual leaders: paths in time with heading, speed and turn rate from derivatives."""

from __future__ import annotations

from formation_mpc.leaders.base import Leader, LeaderState, LeaderTrack
from formation_mpc.leaders.views import HeldLeader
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

__all__ = [
    "HeldLeader",
    "LEADER_PARAMETERS",
    "Circle",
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
