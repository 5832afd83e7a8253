"""Closed loops in one process on a simulated clock: plant, leader channel, controller, log."""

from __future__ import annotations

from formation_mpc.sim.channels import (
    ActuatorNoise,
    HoldPreview,
    InputDelay,
    LeaderChannel,
    LeaderLoss,
    Plant,
    PoseNoise,
    UnicyclePlant,
)
from formation_mpc.sim.disturbances import Disturbances
from formation_mpc.sim.log import RunLog
from formation_mpc.sim.loop import Controller, Probe, closed_loop, run_closed_loop, run_steps
from formation_mpc.sim.measure import FormationMeasure, formation_states, paper_links
from formation_mpc.sim.team import Proximity, min_clearance, min_separation, simulate_team

__all__ = [
    "ActuatorNoise",
    "Controller",
    "Disturbances",
    "FormationMeasure",
    "HoldPreview",
    "InputDelay",
    "LeaderChannel",
    "LeaderLoss",
    "Plant",
    "PoseNoise",
    "Probe",
    "Proximity",
    "RunLog",
    "UnicyclePlant",
    "closed_loop",
    "formation_states",
    "min_clearance",
    "min_separation",
    "paper_links",
    "run_closed_loop",
    "run_steps",
    "simulate_team",
]
