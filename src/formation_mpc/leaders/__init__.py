"""Virtual leaders: paths in time with heading, speed and turn rate from derivatives."""

from __future__ import annotations

from formation_mpc.leaders.base import Leader, LeaderState, LeaderTrack

__all__ = ["Leader", "LeaderState", "LeaderTrack"]
