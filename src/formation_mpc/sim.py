"""Closed-loop simulation: plant unicycles, the virtual leader and a controller.

The plant integrates each follower exactly (the closed-form arc of the input held over a
step). Every ``step`` seconds the controller gets the followers' poses and the leader's
preview and returns commands; the simulator passes them through the robot's limits once
more before applying them, so no command outside ``U`` ever reaches a robot.

A run that fails or is interrupted midway returns what it computed, with ``status`` and
``reason`` saying why it stopped.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

from formation_mpc.formations.base import FormationModel
from formation_mpc.leaders.base import Leader, LeaderState
from formation_mpc.leaders.views import HeldLeader
from formation_mpc.results import DIAGNOSTIC_COLUMNS, SimResult
from formation_mpc.robot import RobotSpec, arc_step

__all__ = ["Controller", "Disturbances", "RunLog", "closed_loop", "simulate"]


class RunLog:
    """What a closed loop has recorded so far; a run that stops early keeps all of it.

    Attributes:
        times: Sample times.
        poses: Follower poses at each sample.
        commands: Commands applied over each completed step.
        diags: Diagnostic columns, one value per completed step.
        status: ``"completed"``, ``"failed"`` or ``"interrupted"``.
        reason: Why the run stopped early.
    """

    def __init__(self, step: float) -> None:
        self.step = step
        self.times: list[float] = []
        self.poses: list[NDArray[np.float64]] = []
        self.commands: list[NDArray[np.float64]] = []
        self.diags: dict[str, list[Any]] = {}
        self.status, self.reason = "completed", ""

    def sample(self, t: float, poses: NDArray[np.float64]) -> None:
        """Record the poses at the start of a step."""
        self.times.append(t)
        self.poses.append(poses.copy())

    def applied(self, command: NDArray[np.float64], row: dict[str, Any]) -> None:
        """Record a step's command and diagnostics (columns seen late are padded)."""
        n = len(self.commands)
        for key in list(self.diags) + [c for c in row if c not in self.diags]:
            self.diags.setdefault(key, [""] * n).append(row.get(key, ""))
        self.commands.append(command)

    def stopped(self, exc: BaseException, t: float) -> None:
        """Record why the run stopped early."""
        if isinstance(exc, KeyboardInterrupt):
            self.status, self.reason = "interrupted", f"interrupted by the user at t = {t:.3f} s"
        else:
            self.status = "failed"
            self.reason = f"{type(exc).__name__} at t = {t:.3f} s: {exc}"

    def close(self, poses: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Sample times and poses, the final poses last (a sample without command dropped)."""
        n = len(self.commands)
        times = [*self.times[:n], n * self.step]
        return np.asarray(times), np.asarray([*self.poses[:n], poses.copy()])

    def diagnostics(self) -> dict[str, list[Any]]:
        """Diagnostic columns, the documented ones first."""
        ordered = {c: self.diags[c] for c in DIAGNOSTIC_COLUMNS if c in self.diags}
        ordered.update({c: v for c, v in self.diags.items() if c not in ordered})
        return ordered


@dataclass(frozen=True)
class Disturbances:
    """Imperfections of a simulated run; all off by default, all seeded.

    Attributes:
        seed: Seed of the run's random generator.
        pose_noise: Standard deviations of the measurement noise on each follower's pose:
            position (m, each axis) and heading (rad).
        actuator_noise: Standard deviations of the noise on the executed ``v`` (m/s) and
            ``w`` (rad/s); the command sent stays within the limits, the plant does not.
        input_delay: Whole control steps between a command and its execution (the robots
            hold still before the first command arrives).
        leader_preview: ``"exact"`` (the virtual leader's future is known) or ``"hold"``
            (only its current state: ``v, w`` held over the horizon).
        leader_loss: Probability that the leader's message is lost at a step; the follower
            then extrapolates the last state it received.
    """

    seed: int = 0
    pose_noise: tuple[float, float] = (0.0, 0.0)
    actuator_noise: tuple[float, float] = (0.0, 0.0)
    input_delay: int = 0
    leader_preview: str = "exact"
    leader_loss: float = 0.0

    @classmethod
    def from_config(cls, cfg: Any) -> Disturbances:
        """From a scenario's ``disturbances`` block (any object with these attributes)."""
        if cfg is None:
            return cls()
        return cls(
            seed=int(getattr(cfg, "seed", 0)),
            pose_noise=tuple(float(x) for x in getattr(cfg, "pose_noise", (0.0, 0.0))),
            actuator_noise=tuple(float(x) for x in getattr(cfg, "actuator_noise", (0.0, 0.0))),
            input_delay=int(getattr(cfg, "input_delay", 0)),
            leader_preview=str(getattr(cfg, "leader_preview", "exact")),
            leader_loss=float(getattr(cfg, "leader_loss", 0.0)),
        )


class _LeaderChannel:
    """What the followers receive of the leader at each step."""

    def __init__(self, leader: Leader, dist: Disturbances, rng: np.random.Generator) -> None:
        self.leader, self.dist, self.rng = leader, dist, rng
        self.last: LeaderState | None = None
        self.lost = 0

    def view(self, t: float) -> Any:
        lost = self.last is not None and self.rng.random() < self.dist.leader_loss
        if lost:
            self.lost += 1
            return HeldLeader(self.last)  # type: ignore[arg-type]
        self.last = self.leader.state(t)
        if self.dist.leader_preview == "hold":
            return HeldLeader(self.last)
        return self.leader


class Controller(Protocol):
    """What the simulator drives: ``step(t, poses, leader) -> (commands, diagnostics)``."""

    name: str

    def reset(self) -> None:
        """Forget internal state before a run."""
        ...

    def step(
        self, t: float, poses: NDArray[np.float64], leader: Leader
    ) -> tuple[NDArray[np.float64], Any]:
        """Commands ``(n_followers, 2)`` and diagnostics (a mapping, or has ``as_row``)."""
        ...


def _diag_row(info: Any) -> dict[str, Any]:
    if hasattr(info, "as_row"):
        return dict(info.as_row())
    if isinstance(info, dict):
        return {k: v for k, v in info.items() if np.isscalar(v)}
    return {}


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
    """Run ``controller`` in closed loop and return the record of the run.

    Args:
        model: Formation model (measures the formation states).
        robot: Followers' limits; every command is clipped into them before it is applied.
        leader: The virtual leader.
        initial_poses: Followers' poses at ``t = 0``, ``(n_followers, 3)``; they start at rest.
        duration: Simulated time (s); ``round(duration / step)`` steps are run.
        step: Control interval (s).
        controller: The controller.
        name: Scenario name for the record.
        follower_names: Follower names (default ``j``, ``k``, ...).
        stage_weights: Diagonal of ``P`` for the closed-loop cost.
        progress: Called as ``progress(k, n_steps)`` after each step.
        disturbances: Measurement and actuator noise, input delay and leader information
            (default: none). The record holds the true poses and the commands in force.
    """
    dist = disturbances or Disturbances()
    rng = np.random.default_rng(dist.seed)
    channel = _LeaderChannel(leader, dist, rng)
    pending = deque(np.zeros((model.n_followers, 2)) for _ in range(dist.input_delay))
    sig_pose = np.array([dist.pose_noise[0], dist.pose_noise[0], dist.pose_noise[1]])
    sig_act = np.asarray(dist.actuator_noise, dtype=float)
    nf = model.n_followers
    poses = np.asarray(initial_poses, dtype=float).reshape(nf, 3).copy()
    names = follower_names or ["j", "k", "l", "m"][:nf]
    n_steps = round(duration / step)
    log = RunLog(step)
    controller.reset()
    k = 0
    try:
        for k in range(n_steps):
            t = k * step
            log.sample(t, poses)
            measured = poses
            if np.any(sig_pose > 0):
                measured = poses + rng.normal(0.0, 1.0, poses.shape) * sig_pose
            u, info = controller.step(t, measured, channel.view(t))
            cmd = robot.saturate(np.asarray(u, dtype=float).reshape(nf, 2))
            if dist.input_delay:
                pending.append(cmd)
                cmd = pending.popleft()
            log.applied(cmd, _diag_row(info))
            executed = cmd
            if np.any(sig_act > 0):
                executed = cmd + rng.normal(0.0, 1.0, cmd.shape) * sig_act
            poses = arc_step(poses, executed, step)
            if progress is not None:
                progress(k + 1, n_steps)
    except (KeyboardInterrupt, Exception) as exc:  # a stopped run keeps what it computed
        log.stopped(exc, k * step)
    t_arr, f_poses = log.close(poses)
    track = leader.sample(t_arr)
    states = np.array([model.states(track.poses[i], f_poses[i]) for i in range(len(t_arr))])
    commands = log.commands
    return SimResult(
        name=name,
        model=model.name,
        step=step,
        times=t_arr,
        leader_poses=track.poses,
        leader_inputs=track.inputs,
        follower_names=list(names),
        follower_poses=f_poses,
        commands=np.asarray(commands).reshape(len(commands), nf, 2),
        state_names=list(model.state_names),
        angle_states=list(model.angle_states),
        states=states,
        desired=model.desired.copy(),
        limits={"v_min": robot.v_min, "v_max": robot.v_max, "w_max": robot.w_max, "d": robot.d},
        diagnostics=log.diagnostics(),
        status=log.status,
        reason=log.reason,
        controller=getattr(controller, "name", type(controller).__name__),
        stage_weights=[] if stage_weights is None else [float(x) for x in np.ravel(stage_weights)],
        links=paper_links(model.name, list(names), model.desired),
    )


def paper_links(model: str, names: list[str], desired: NDArray[np.float64]) -> list[dict[str, Any]]:
    """The links of the paper's models, in the form :class:`SimResult` records."""
    if model == "l-psi":
        return [
            {
                "follower": names[0],
                "refs": ["leader"],
                "kind": "l-psi",
                "desired": [float(desired[0]), float(desired[1])],
            }
        ]
    if model == "l-l":
        return [
            {
                "follower": names[0],
                "refs": ["leader"],
                "kind": "l-psi",
                "desired": [float(desired[0]), float(desired[1])],
            },
            {
                "follower": names[1],
                "refs": ["leader", names[0]],
                "kind": "l-l",
                "desired": [float(desired[2]), float(desired[3])],
            },
        ]
    return []


def simulate(
    scenario: Any,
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
            scenario (see :func:`formation_mpc.build.build_controller`).
        progress: Called as ``progress(k, n_steps)`` after each step.
        duration: Simulated time (s) in place of the scenario's.
        disturbances: Disturbances in place of the scenario's (l-psi and l-l only).
    """
    from formation_mpc.build import build_controller, build_model

    if getattr(scenario, "is_team", False):
        return _simulate_team_scenario(scenario, controller, progress)
    model = build_model(scenario)
    if disturbances is None:
        disturbances = Disturbances.from_config(getattr(scenario, "disturbances", None))
    ctrl = (
        build_controller(scenario, controller, model=model)
        if isinstance(controller, str)
        else controller
    )
    return closed_loop(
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


def _simulate_team_scenario(
    scenario: Any, controller: Any, progress: Callable[[int, int], None] | None
) -> SimResult:
    from formation_mpc.build import build_team_controller
    from formation_mpc.team import simulate_team

    if Disturbances.from_config(getattr(scenario, "disturbances", None)) != Disturbances():
        raise ValueError("disturbances: not yet supported for team scenarios")
    ctrl = (
        build_team_controller(scenario, controller) if isinstance(controller, str) else controller
    )
    return simulate_team(
        graph=scenario.team_graph(),
        robot=scenario.robot_spec(),
        leader=scenario.build_leader(),
        initial_poses=scenario.initial_poses,
        duration=scenario.duration,
        step=scenario.mpc.step,
        controller=ctrl,
        obstacles=scenario.obstacles_array(),
        name=scenario.name,
        stage_weights=scenario.mpc.P,
        progress=progress,
        safety_radius=scenario.safety_radius,
    )
