"""The closed loop in one process on a simulated clock: plant, leader channel, controller.

One loop runs every formation: the paper's l-psi and l-l models (a one- and a two-link
graph) and teams of any graph alike. Every ``step`` seconds the controller gets what the
plant measures of the followers' poses and what the leader channel lets through, and
returns commands; the loop passes them through the robot's limits once more before the
plant executes them, so no command outside ``U`` ever reaches a robot. Disturbances are
wrappers around the plant and the channel (see :mod:`formation_mpc.sim.channels`).

A run that fails or is interrupted midway returns what it computed, with ``status`` and
``reason`` saying why it stopped.
"""

from __future__ import annotations

import contextlib
import copy
import math
import sys
from collections.abc import Callable
from typing import Any, Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

from formation_mpc.core.robot import RobotSpec
from formation_mpc.formations.base import FormationModel
from formation_mpc.leaders.base import Leader
from formation_mpc.mpc.controller import LeaderPreview
from formation_mpc.results.record import SimResult
from formation_mpc.sim.channels import LeaderChannel, Plant, UnicyclePlant
from formation_mpc.sim.disturbances import Disturbances
from formation_mpc.sim.log import RunLog
from formation_mpc.sim.measure import FormationMeasure

__all__ = ["Controller", "Probe", "closed_loop", "record_run", "run_closed_loop", "run_steps"]

#: Extra diagnostic columns measured on the true poses at the start of each step.
Probe = Callable[[NDArray[np.float64]], dict[str, float]]


class Controller(Protocol):
    """What the simulator drives: ``step(t, poses, leader) -> (commands, diagnostics)``."""

    name: str

    def reset(self) -> None:
        """Forget internal state before a run."""
        ...

    def step(
        self, t: float, poses: NDArray[np.float64], leader: LeaderPreview
    ) -> tuple[NDArray[np.float64], Any]:
        """Commands ``(n_followers, 2)`` and diagnostics (a mapping, or has ``as_row``)."""
        ...


def run_steps(duration: float, step: float) -> int:
    """Control steps a run of ``duration`` takes at ``step``: the nearest whole number.

    A half step rounds up (``0.7`` s at ``0.2`` s steps runs 4), and the quotient's
    floating-point error does not decide it (``0.7 / 0.2`` is 3.4999...).
    """
    ratio = duration / step
    if not math.isfinite(ratio):  # a length the checks refuse: no steps, not an error here
        return 0 if ratio != ratio or ratio < 0 else sys.maxsize
    return math.floor(ratio + 0.5 + 1e-9)


def _diag_row(info: Any) -> dict[str, Any]:
    """A step's diagnostics as scalar columns (``info.as_row()``, or a mapping's scalars)."""
    if hasattr(info, "as_row"):  # the controllers' StepInfo classes
        return dict(info.as_row())
    if isinstance(info, dict):
        return {k: v for k, v in info.items() if np.isscalar(v)}
    return {}


def run_closed_loop(
    *,
    formation: FormationMeasure,
    controller: Controller,
    leader: Leader,
    robot: RobotSpec,
    initial_poses: ArrayLike,
    duration: float,
    step: float,
    disturbances: Disturbances | None = None,
    probe: Probe | None = None,
    name: str = "",
    stage_weights: ArrayLike | None = None,
    obstacles: ArrayLike | None = None,
    safety_radius: float | None = None,
    progress: Callable[[int, int], None] | None = None,
    log: RunLog | None = None,
) -> SimResult:
    """Run ``controller`` in closed loop on any formation and return the record of the run.

    Args:
        formation: What the record measures (:meth:`FormationMeasure.of_model` for the
            paper's models, :meth:`FormationMeasure.of_graph` for a team); its followers are
            the rows of the poses.
        controller: The controller.
        leader: The virtual leader.
        robot: Followers' limits; every command is clipped into them before it is applied.
        initial_poses: Followers' poses at ``t = 0``, ``(n_followers, 3)``; they start at rest.
        duration: Simulated time (s); :func:`run_steps` steps are run.
        step: Control interval (s).
        disturbances: Noise, delay and leader information, as wrappers around the plant and
            the leader channel (default: none). The record holds the true poses and the
            commands in force.
        probe: Extra diagnostic columns measured on the true poses at each step.
        name: Scenario name for the record.
        stage_weights: Diagonal of ``P`` for the closed-loop cost.
        obstacles: ``(m, 3)`` circles ``x, y, radius`` kept with the record.
        safety_radius: Kept with the record (for figures and checks).
        progress: Called as ``progress(k, n_steps)`` after each step.
        log: Where the steps are recorded (default: a new one); it keeps them if the call
            is abandoned.
    """
    nf = formation.n_followers
    plant: Plant = UnicyclePlant(np.asarray(initial_poses, dtype=float).reshape(nf, 3))
    channel = LeaderChannel(leader)
    plant, channel = (disturbances or Disturbances()).wrap(plant, channel, nf)
    log = RunLog(step) if log is None else log
    n_steps = run_steps(duration, step)
    controller.reset()
    k = 0
    try:
        for k in range(n_steps):
            t = k * step
            poses = plant.poses
            log.sample(t, poses)
            measured = plant.measure()  # before the leader's view: the generator's order
            u, info = controller.step(t, measured, channel.view(t))
            cmd = robot.saturate(np.asarray(u, dtype=float).reshape(nf, 2))
            row = _diag_row(info)
            if probe is not None:
                row.update(probe(poses))
            log.applied(plant.apply(cmd, step), row)
            if progress is not None:
                progress(k + 1, n_steps)
    except (KeyboardInterrupt, Exception) as exc:  # a stopped run keeps what it computed
        log.stopped(exc, k * step)
    if probe is not None:  # the final poses are measured like every other sample
        with contextlib.suppress(Exception):
            log.final = probe(plant.poses)

    def build() -> SimResult:
        return record_run(
            formation,
            log,
            plant.poses,
            leader=leader,
            robot=robot,
            controller=controller.name,
            name=name,
            stage_weights=stage_weights,
            obstacles=obstacles,
            safety_radius=safety_radius,
        )

    try:
        return build()
    except KeyboardInterrupt as exc:
        # A first stop that raises where it lands (a launch's plant after a failed step)
        # came while the record was built: the steps are all in the log, which building the
        # record does not change, so build it again, marked interrupted (so that a caller
        # that stops on it still does). A third signal ("SIGINT x3") stops at once.
        if " x" in str(exc):
            raise
        if log.status == "completed":
            log.stopped(exc, len(log.commands) * step)
        return build()


def record_run(
    formation: FormationMeasure,
    log: RunLog,
    final_poses: NDArray[np.float64],
    *,
    leader: Leader,
    robot: RobotSpec,
    controller: str,
    name: str = "",
    stage_weights: ArrayLike | None = None,
    obstacles: ArrayLike | None = None,
    safety_radius: float | None = None,
) -> SimResult:
    """The record of a run from its log: the formation states measured on the true poses.

    :func:`run_closed_loop` ends with it; a process that received a run's log from
    elsewhere (the runtime's recorder) builds the same record with it.

    Args:
        formation: What the record measures (as for :func:`run_closed_loop`).
        log: The run's log: sample times, true poses, applied commands, diagnostics, status.
        final_poses: The followers' true poses after the last applied command.
        leader: The virtual leader (sampled at the log's times).
        robot: Followers' limits (recorded).
        controller: The controller's name (recorded).
        name: Scenario name for the record.
        stage_weights: Diagonal of ``P`` for the closed-loop cost.
        obstacles: ``(m, 3)`` circles ``x, y, radius`` kept with the record.
        safety_radius: Kept with the record.
    """
    nf = formation.n_followers
    times, poses = log.close(final_poses)
    track = leader.sample(times)
    states = np.array([formation.states(track.poses[i], poses[i]) for i in range(len(times))])
    commands = log.commands
    obst = np.zeros((0, 3)) if obstacles is None else np.asarray(obstacles, float).reshape(-1, 3)
    return SimResult(
        name=name,
        model=formation.model,
        step=log.step,
        times=times,
        leader_poses=track.poses,
        leader_inputs=track.inputs,
        follower_names=list(formation.follower_names),
        follower_poses=poses,
        commands=np.asarray(commands).reshape(len(commands), nf, 2),
        state_names=list(formation.state_names),
        angle_states=list(formation.angle_states),
        states=states,
        desired=formation.desired.copy(),
        limits={"v_min": robot.v_min, "v_max": robot.v_max, "w_max": robot.w_max, "d": robot.d},
        diagnostics=log.diagnostics(),
        status=log.status,
        reason=log.reason,
        controller=controller,
        stage_weights=[] if stage_weights is None else [float(x) for x in np.ravel(stage_weights)],
        state_followers=list(formation.owners),
        links=copy.deepcopy(list(formation.links)),
        obstacles=obst.tolist(),
        safety_radius=safety_radius,
    )


def closed_loop(
    *,
    model: FormationModel,
    robot: RobotSpec,
    leader: Leader,
    initial_poses: ArrayLike,
    duration: float,
    step: float,
    controller: Controller,
    name: str = "",
    follower_names: list[str] | None = None,
    stage_weights: ArrayLike | None = None,
    progress: Callable[[int, int], None] | None = None,
    disturbances: Disturbances | None = None,
) -> SimResult:
    """Run ``controller`` in closed loop on one of the paper's models.

    :func:`run_closed_loop` with the model's measure; the arguments are its.

    Args:
        model: Formation model (measures the formation states).
        robot: Followers' limits.
        leader: The virtual leader.
        initial_poses: Followers' poses at ``t = 0``, ``(n_followers, 3)``.
        duration: Simulated time (s).
        step: Control interval (s).
        controller: The controller.
        name: Scenario name for the record.
        follower_names: Follower names (default ``j``, ``k``, ...).
        stage_weights: Diagonal of ``P`` for the closed-loop cost.
        progress: Called as ``progress(k, n_steps)`` after each step.
        disturbances: Measurement and actuator noise, input delay and leader information.
    """
    return run_closed_loop(
        formation=FormationMeasure.of_model(model, follower_names),
        controller=controller,
        leader=leader,
        robot=robot,
        initial_poses=initial_poses,
        duration=duration,
        step=step,
        disturbances=disturbances,
        name=name,
        stage_weights=stage_weights,
        progress=progress,
    )
