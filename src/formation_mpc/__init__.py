"""formation-mpc: leader-following formation control of unicycle robots by MPC.

The main entry point for your own robots is :class:`FormationMPC` (see ``step``); the
formation models are :class:`LPsiModel` and :class:`LLModel`; scenarios load with
:func:`load_scenario` and run with :func:`simulate`.
"""

from __future__ import annotations

from formation_mpc.baselines import FeedbackLinearization
from formation_mpc.errors import ConfigurationError, ScenarioError, SingularGeometryError
from formation_mpc.formations import LLModel, LPsiModel
from formation_mpc.mpc import FormationMPC, MPCSettings, StepInfo
from formation_mpc.robot import RobotSpec

__version__ = "0.1.0"

__all__ = [
    "ConfigurationError",
    "FeedbackLinearization",
    "FormationMPC",
    "LLModel",
    "LPsiModel",
    "MPCSettings",
    "RobotSpec",
    "ScenarioError",
    "SingularGeometryError",
    "StepInfo",
    "load_scenario",
    "simulate",
]


def load_scenario(name_or_path: str):
    """Load a registered scenario or a YAML file (see :mod:`formation_mpc.scenarios`)."""
    from formation_mpc.scenarios import load_scenario as _load

    return _load(name_or_path)


def simulate(scenario, controller="mpc", **kwargs):
    """Run a scenario in closed loop (see :func:`formation_mpc.sim.simulate`)."""
    from formation_mpc.sim import simulate as _simulate

    return _simulate(scenario, controller, **kwargs)
