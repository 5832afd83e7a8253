"""Turn a validated scenario into the objects that run it: model, settings, controller."""

from __future__ import annotations

from typing import Any

from formation_mpc.control.baselines import FeedbackLinearization
from formation_mpc.control.registry import CONTROLLERS
from formation_mpc.control.team import TeamMPC
from formation_mpc.core.errors import ConfigurationError
from formation_mpc.formations import FormationModel, make_model
from formation_mpc.mpc import Avoidance, FormationMPC, MPCSettings
from formation_mpc.scenarios.document import Scenario
from formation_mpc.scenarios.team import DEFAULT_AVOIDANCE_ORDER, DEFAULT_AVOIDANCE_WEIGHT
from formation_mpc.sim.disturbances import Disturbances

__all__ = [
    "build_controller",
    "build_disturbances",
    "build_model",
    "build_settings",
    "build_team_controller",
]


def build_model(scenario: Scenario) -> FormationModel:
    """The scenario's formation model with its desired pattern and hand-point offset."""
    return make_model(scenario.model, scenario.robot.d, scenario.desired)


def build_settings(scenario: Scenario, **overrides: Any) -> MPCSettings:
    """:class:`MPCSettings` from the scenario's ``mpc`` block, with optional overrides."""
    return scenario.mpc.settings(**overrides)


def build_disturbances(scenario: Scenario) -> Disturbances:
    """The run's :class:`~formation_mpc.sim.disturbances.Disturbances` (``disturbances``)."""
    # The section's fields are the domain value's, name for name.
    return Disturbances(**scenario.disturbances.model_dump())


def build_team_controller(
    scenario: Scenario, kind: str = "mpc", *, workers: int | None = None, **overrides: Any
) -> TeamMPC:
    """One MPC per follower for a team scenario (``model: team``).

    Args:
        scenario: The team scenario.
        kind: ``"mpc"`` (the only controller of teams).
        workers: Processes the team steps in (see :class:`~formation_mpc.control.TeamMPC`;
            default: by team size). A caller that already runs many closed loops at once,
            such as a sweep, passes 1.
        **overrides: Settings in place of the scenario's (see :func:`build_settings`).
    """
    if kind != "mpc":
        raise ConfigurationError("controller", f"team scenarios run with 'mpc' only, got {kind!r}")
    obstacles = scenario.obstacles_array()
    radius = scenario.safety_radius
    avoidance = None
    if radius is not None or len(obstacles):
        weight = scenario.avoidance_weight
        avoidance = Avoidance(
            safety_radius=0.0 if radius is None else radius,
            weight=DEFAULT_AVOIDANCE_WEIGHT if weight is None else weight,
            n_neighbors=4 if radius is not None else 0,
            n_obstacles=len(obstacles),
        )
    order = scenario.avoidance_order
    return TeamMPC(
        scenario.team_graph(),
        scenario.robot_spec(),
        build_settings(scenario, **overrides),
        avoidance=avoidance,
        obstacles=obstacles,
        avoidance_order=DEFAULT_AVOIDANCE_ORDER if order is None else order,
        workers=workers,
    )


def build_controller(
    scenario: Scenario, kind: str = "mpc", *, model: FormationModel | None = None, **overrides: Any
) -> FormationMPC | FeedbackLinearization:
    """A controller for the scenario: ``"mpc"`` (the paper's) or ``"fl"`` (the baseline)."""
    model = model or build_model(scenario)
    robot = scenario.robot_spec()
    if kind == "mpc":
        return FormationMPC(model, robot, build_settings(scenario, **overrides))
    if kind == "fl":
        return FeedbackLinearization(model, robot, scenario.mpc.K)
    raise ValueError(
        f"controller: unknown controller {kind!r}; choose one of {sorted(CONTROLLERS)}"
    )
