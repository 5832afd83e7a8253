"""Formations of any size: formation graphs, one MPC per robot, collision avoidance."""

from __future__ import annotations

from formation_mpc.team.controller import AVOIDANCE_ORDERS, TeamMPC, TeamStepInfo, plan_track
from formation_mpc.team.graph import LEADER, FormationGraph, Link
from formation_mpc.team.sim import simulate_team

__all__ = [
    "AVOIDANCE_ORDERS",
    "LEADER",
    "FormationGraph",
    "Link",
    "TeamMPC",
    "TeamStepInfo",
    "plan_track",
    "simulate_team",
]
