"""A scenario in closed loop: build its leader, robots and controller, then run the loop."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from formation_mpc.results.record import SimResult
from formation_mpc.results.recovery import clip_spans
from formation_mpc.scenarios.building import (
    build_controller,
    build_disturbances,
    build_model,
    build_team_controller,
)
from formation_mpc.scenarios.document import Scenario
from formation_mpc.sim.disturbances import Disturbances
from formation_mpc.sim.loop import Controller, closed_loop
from formation_mpc.sim.team import simulate_team

__all__ = ["simulate"]


def simulate(
    scenario: Scenario,
    controller: Controller | str = "mpc",
    *,
    progress: Callable[[int, int], None] | None = None,
    duration: float | None = None,
    disturbances: Disturbances | None = None,
) -> SimResult:
    """Run a scenario in closed loop.

    Args:
        scenario: A validated :class:`~formation_mpc.scenarios.Scenario`.
        controller: A controller object, or ``"mpc"`` / ``"fl"`` to build one from the
            scenario (see :func:`formation_mpc.scenarios.building.build_controller`).
        progress: Called as ``progress(k, n_steps)`` after each step.
        duration: Simulated time (s) in place of the scenario's.
        disturbances: Disturbances in place of the scenario's.
    """
    if scenario.is_team:
        return _simulate_team_scenario(scenario, controller, progress, duration, disturbances)
    model = build_model(scenario)
    if disturbances is None:
        disturbances = build_disturbances(scenario)
    ctrl = (
        build_controller(scenario, controller, model=model)
        if isinstance(controller, str)
        else controller
    )
    result = closed_loop(
        model=model,
        robot=scenario.robot_spec(),
        leader=scenario.build_leader(),
        initial_poses=scenario.initial_poses,
        duration=scenario.duration if duration is None else duration,
        step=scenario.mpc.step,
        controller=ctrl,
        name=scenario.name,
        follower_names=scenario.follower_names,
        stage_weights=scenario.mpc.P,
        progress=progress,
        disturbances=disturbances,
    )
    return _with_warned_spans(result, scenario, duration)


def _with_warned_spans(result: SimResult, scenario: Scenario, duration: float | None) -> SimResult:
    """The run with the feasibility check's warned spans (clipped to its end) recorded."""
    if len(result.times):
        spans = scenario.warned_spans(scenario.duration if duration is None else duration)
        result.warned_spans = clip_spans(spans, float(result.times[-1]))
    return result


def _simulate_team_scenario(
    scenario: Scenario,
    controller: Any,
    progress: Callable[[int, int], None] | None,
    duration: float | None,
    disturbances: Disturbances | None,
) -> SimResult:
    ctrl = (
        build_team_controller(scenario, controller) if isinstance(controller, str) else controller
    )
    result = simulate_team(
        graph=scenario.team_graph(),
        robot=scenario.robot_spec(),
        leader=scenario.build_leader(),
        initial_poses=scenario.initial_poses,
        duration=scenario.duration if duration is None else duration,
        step=scenario.mpc.step,
        controller=ctrl,
        obstacles=scenario.obstacles_array(),
        name=scenario.name,
        stage_weights=scenario.mpc.P,
        progress=progress,
        safety_radius=scenario.safety_radius,
        disturbances=build_disturbances(scenario) if disturbances is None else disturbances,
    )
    return _with_warned_spans(result, scenario, duration)
