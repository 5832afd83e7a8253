"""formation-mpc: leader-following formation control of unicycle robots by MPC.

The main entry point for your own robots is :class:`FormationMPC` (see ``step``); the
formation models are :class:`LPsiModel` and :class:`LLModel`; scenarios load with
:func:`load_scenario` and run with :func:`simulate`.
"""

from __future__ import annotations

from formation_mpc.control.baselines import FeedbackLinearization
from formation_mpc.core.errors import (
    ConfigurationError,
    ExternalToolError,
    FormationMPCError,
    LeaderError,
    MissingExtraError,
    OutputError,
    ResultsError,
    ScenarioError,
    SingularGeometryError,
    SolverError,
    UsageError,
)
from formation_mpc.core.robot import RobotSpec
from formation_mpc.formations import LLModel, LPsiModel
from formation_mpc.mpc import FormationMPC, MPCSettings, StepInfo
from formation_mpc.scenarios import load_scenario
from formation_mpc.scenarios.simulation import simulate

__version__ = "0.1.0"

__all__ = [
    "ConfigurationError",
    "ExternalToolError",
    "FeedbackLinearization",
    "FormationMPC",
    "FormationMPCError",
    "LLModel",
    "LPsiModel",
    "LeaderError",
    "MPCSettings",
    "MissingExtraError",
    "OutputError",
    "ResultsError",
    "RobotSpec",
    "ScenarioError",
    "SingularGeometryError",
    "SolverError",
    "StepInfo",
    "UsageError",
    "load_scenario",
    "simulate",
]
