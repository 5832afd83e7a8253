"""formation-mpc: leader-following formation control of unicycle robots by MPC.

The main entry point for your own robots is :class:`FormationMPC` (see ``step``); the
formation models are :class:`LPsiModel` and :class:`LLModel`; scenarios load with
:func:`load_scenario` and run with :func:`simulate`.

The names below are imported on first use (``formation_mpc.FormationMPC`` loads CasADi then),
so that ``import formation_mpc`` alone, and the command line's start, stay light.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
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

#: Where each public name lives.
_WHERE = {
    "FeedbackLinearization": "formation_mpc.control.baselines",
    "ConfigurationError": "formation_mpc.core.errors",
    "ExternalToolError": "formation_mpc.core.errors",
    "FormationMPCError": "formation_mpc.core.errors",
    "LeaderError": "formation_mpc.core.errors",
    "MissingExtraError": "formation_mpc.core.errors",
    "OutputError": "formation_mpc.core.errors",
    "ResultsError": "formation_mpc.core.errors",
    "ScenarioError": "formation_mpc.core.errors",
    "SingularGeometryError": "formation_mpc.core.errors",
    "SolverError": "formation_mpc.core.errors",
    "UsageError": "formation_mpc.core.errors",
    "RobotSpec": "formation_mpc.core.robot",
    "LLModel": "formation_mpc.formations",
    "LPsiModel": "formation_mpc.formations",
    "FormationMPC": "formation_mpc.mpc",
    "MPCSettings": "formation_mpc.mpc",
    "StepInfo": "formation_mpc.mpc",
    "load_scenario": "formation_mpc.scenarios",
    "simulate": "formation_mpc.scenarios.simulation",
}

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


def __getattr__(name: str) -> Any:
    """The public name ``name``, imported from its module on first use."""
    if name in _WHERE:
        value = getattr(importlib.import_module(_WHERE[name]), name)
        globals()[name] = value  # later lookups find it directly
        return value
    raise AttributeError(f"module 'formation_mpc' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted([*globals(), *_WHERE])
