"""The paper's stabilising MPC: problem description, solvers, controller."""

from __future__ import annotations

from formation_mpc.mpc.batch import step_many
from formation_mpc.mpc.controller import FormationMPC, LeaderPreview, StepInfo
from formation_mpc.mpc.problem import Avoidance, MPCProblem, MPCSettings
from formation_mpc.mpc.sqp import GaussNewtonSQP, IpoptSolver, SolveResult

__all__ = [
    "Avoidance",
    "FormationMPC",
    "GaussNewtonSQP",
    "IpoptSolver",
    "LeaderPreview",
    "MPCProblem",
    "MPCSettings",
    "SolveResult",
    "StepInfo",
    "step_many",
]
