"""The plant node: the simulated robots, all at once, and the record of the run.

The plant runs the package's one closed loop (:func:`formation_mpc.scenarios.simulation.
simulate`) with a :class:`RemoteControllers` in place of the controller: at each step it
publishes ``/clock``, every robot's ``<robot>/odom`` and exact ``<robot>/state``, collects
their ``<robot>/cmd_vel`` and the nodes' diagnostics, and hands the commands back to the
loop, which saturates them into the robot's limits, moves every robot along its arc
(:func:`~formation_mpc.core.robot.arc_step`) and records the step, exactly as in one
process. So the record is the in-process run's.

When the loop has ended, the plant serves the run's log on a zenoh queryable
(:mod:`~formation_mpc.runtime.runlog`) for the recorder, which writes the results folder
(:mod:`~formation_mpc.runtime.recorder_node`). A plant given a folder of its own
(``--out``) writes it itself and needs no recorder; one without waits for a recorder to
come up before the first step, and at the end for it to have taken the log.

A robot whose command is missing when the step must be applied gets its safe behaviour: on
the lock-step clock (a dead node, or no answer within ``wait_s``) it stops; on the real clock
(no command within the step) it holds its last command for one step, then stops. Each is
counted per robot as a deadline miss.
"""

from __future__ import annotations

import logging
import math
import time
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from formation_mpc.control.team import TeamStepInfo
from formation_mpc.core.errors import ConfigurationError
from formation_mpc.mpc.controller import LeaderPreview, StepInfo
from formation_mpc.results.files import write_run
from formation_mpc.runtime.errors import MessageError
from formation_mpc.runtime.mailbox import Letter, Mailbox
from formation_mpc.runtime.messages import CLOCK, ODOMETRY, TWIST, encode_clock, encode_odometry
from formation_mpc.runtime.options import (
    LEADER_NODE,
    PLANT_NODE,
    RECORDER_NODE,
    NodeOptions,
    controller_nodes,
    scheduled_restarts,
)
from formation_mpc.runtime.presence import Presence
from formation_mpc.runtime.runlog import encode_log, record_key
from formation_mpc.runtime.stats import latency_summary, transport_summary, write_node_stats
from formation_mpc.runtime.steprecord import step_info_from_json
from formation_mpc.runtime.stopping import StopSignals
from formation_mpc.runtime.transport import Transport
from formation_mpc.runtime.wire import (
    COMMANDS_KEY,
    DIAGNOSTICS,
    STATE,
    Diagnostics,
    encode_state,
    topic,
)
from formation_mpc.scenarios.simulation import simulate

__all__ = ["PlantNode", "RemoteControllers", "check_launchable"]

_log = logging.getLogger(__name__)

#: On the lock-step clock, a step whose commands are not all in after this long is
#: published again (a message may have been lost).
_RETRY_S = 0.5
#: Longest the plant waits, after its loop, for the recorder to take the run's log.
_HANDOVER_S = 60.0


def _missed_info(fallback: str) -> StepInfo:
    """The diagnostics of a robot whose command did not arrive."""
    empty = np.zeros(0)
    return StepInfo(math.nan, 0, "missed", math.nan, False, empty, empty, empty, fallback)


class RemoteControllers:
    """The controllers of a launch, seen from the plant as one controller of the loop.

    Args:
        scenario: The scenario.
        net: The plant's transport.
        presence: Which nodes are alive.
        options: Clock settings.
    """

    def __init__(
        self, scenario: Any, net: Transport, presence: Presence, options: NodeOptions
    ) -> None:
        self.team_mode = bool(getattr(scenario, "is_team", False))
        self.name = "team-mpc" if self.team_mode else "mpc"
        self.names = list(scenario.follower_names)
        self.nodes = controller_nodes(scenario)
        self.node_of = {r: node for node, robots in self.nodes.items() for r in robots}
        self.robot = scenario.robot_spec()
        self.options = options
        self.presence = presence
        self.wall_step = options.wall_step(float(scenario.mpc.step))
        self.mail = Mailbox()
        self.pub_clock = net.publisher("/clock", CLOCK)
        self.pub_odom = {r: net.publisher(topic(r, "odom"), ODOMETRY) for r in self.names}
        self.pub_state = {r: net.publisher(topic(r, "state"), STATE) for r in self.names}
        for r in self.names:
            net.subscribe(topic(r, "cmd_vel"), TWIST, self.mail.receiver("cmd", r))
        for node in self.nodes:
            net.subscribe(topic(node, "diagnostics"), DIAGNOSTICS, self.mail.receiver("diag", node))
        self.applied = np.zeros((len(self.names), 2))
        self.k = 0
        self.start = 0.0
        self.misses = dict.fromkeys(self.names, 0)
        self.stats: dict[str, dict[str, Any]] = {
            r: {"commands": 0, "deadline_misses": 0, "held": 0, "stopped": 0} for r in self.names
        }
        self.latency_ms: dict[str, list[float]] = {r: [] for r in self.names}
        self._restarts_done: set[tuple[float, str]] = set()

    def reset(self) -> None:
        """Nothing to forget: the nodes reset their own controllers when they start."""

    def publish(self, k: int, t: float, poses: NDArray[np.float64]) -> None:
        """Publish the clock and every robot's odometry and state of step ``k``."""
        self.pub_clock.publish(encode_clock(t))
        for i, r in enumerate(self.names):
            v, w = float(self.applied[i, 0]), float(self.applied[i, 1])
            self.pub_state[r].publish(encode_state(k, t, poses[i], v, w))
            self.pub_odom[r].publish(
                encode_odometry(t, poses[i], v, w, frame_id="map", child_frame_id=f"{r}/base_link")
            )

    def step(
        self, t: float, poses: NDArray[np.float64], leader: LeaderPreview
    ) -> tuple[NDArray[np.float64], dict[str, Any]]:
        """One step of the loop: publish, collect the commands, apply the safe behaviours."""
        k = self.k
        self.k += 1
        lockstep = self.options.clock == "lockstep"
        if k > 0 and not lockstep:
            _sleep_until(self.start + k * self.wall_step)
        t0 = time.perf_counter()
        self.publish(k, t, poses)
        mark = time.monotonic()
        if lockstep:
            self._await_restarts(k, t)
        if lockstep or k == 0:
            # On the real clock too the first step waits for every node's first answer (a
            # first solve loads code and warms caches): the clock starts when all are ready.
            self._await_lockstep(k, t, poses, mark)
            self.start = time.monotonic() - self.wall_step
        else:
            self.mail.wait(
                lambda: self._complete(k, mark),
                self.start + (k + 1) * self.wall_step - time.monotonic(),
            )
        commands, infos = self._collect(k, mark, lockstep)
        self.applied = commands
        solve_ms = (time.perf_counter() - t0) * 1e3
        if self.team_mode:
            return commands, TeamStepInfo(per_robot=infos, solve_ms=solve_ms).as_row()
        return commands, _info_row(next(iter(infos.values())))

    def _await_restarts(self, k: int, t: float) -> None:
        """Hold the lock-step clock at a scheduled restart until the node is up.

        A restarted node needs seconds to build its controller, in which the lock-step clock
        would run on without it. The launch announces each restart (node and time) with a
        token from the start; at the first step at or after its time, once the clock and
        states are out (the launch restarts the node when it reads that clock), the plant
        waits for the node, at most ``startup_s`` and once per restart, so the node rejoins
        at that step; it gets the step's states when they are published again.
        """
        for when, node in scheduled_restarts(self.presence.alive()):
            if (when, node) in self._restarts_done or t + 1e-9 < when:
                continue
            self._restarts_done.add((when, node))
            if not self.presence.wait_for([node], self.options.startup_s):
                _log.warning("step %d: %s did not come back in time", k, node)

    def _awaited(self) -> list[str]:
        alive = self.presence.alive()
        return [r for r in self.names if self.node_of[r] in alive]

    def _complete(self, k: int, mark: float) -> bool:
        return all(self._command(r, k, mark, True) is not None for r in self._awaited())

    def _command(self, robot: str, k: int, mark: float, strict: bool) -> Letter[Any] | None:
        """Step ``k``'s ``cmd_vel`` of ``robot``, if it is in.

        A Twist carries no step, so a command is taken as step ``k``'s when it arrived
        after the step's states were published and it equals the command the node's
        diagnostics of step ``k`` say it sent. A repeat of the previous step's command (its
        node answers the plant's repeated states again) can arrive after ``mark`` too; with
        this step's own command lost, it would otherwise be applied in its place. With
        ``strict`` the diagnostics of step ``k`` must be in; without (the real clock, where a
        lost diagnostics message must not stop a robot), a command is taken on its arrival
        alone when they are not.
        """
        cmd = self.mail.get("cmd", robot)
        if cmd is None or cmd.arrived < mark:
            return None
        node = self.node_of[robot]
        diag = self.mail.get("diag", node)
        if diag is None or diag.value.k != k:
            return None if strict else cmd
        sent = diag.value.rows.get(node, {}).get(COMMANDS_KEY, {}).get(robot)
        if sent is not None and [float(cmd.value.v), float(cmd.value.w)] != sent:
            return None
        return cmd

    def _await_lockstep(self, k: int, t: float, poses: NDArray[np.float64], mark: float) -> None:
        deadline = mark + self.options.wait_s
        while not self.mail.wait(lambda: self._complete(k, mark), _RETRY_S):
            if time.monotonic() >= deadline or self.mail.closed:
                return
            self.publish(k, t, poses)

    def _collect(
        self, k: int, mark: float, lockstep: bool
    ) -> tuple[NDArray[np.float64], dict[str, StepInfo]]:
        commands = np.zeros((len(self.names), 2))
        infos: dict[str, StepInfo] = {}
        for i, r in enumerate(self.names):
            cmd = self._command(r, k, mark, lockstep)
            diag = self.mail.get("diag", self.node_of[r])
            stats = self.stats[r]
            if cmd is not None:
                commands[i] = self.robot.saturate([cmd.value.v, cmd.value.w])
                self.misses[r] = 0
                stats["commands"] += 1
                latency = (cmd.arrived - mark) * 1e3
                if k == 0:  # the first solve of each node: start-up, kept apart
                    stats["first_step_ms"] = latency
                else:
                    self.latency_ms[r].append(latency)
                infos[r] = self._info(r, k, diag)
                continue
            self.misses[r] += 1
            stats["deadline_misses"] += 1
            if not lockstep and self.misses[r] == 1:
                commands[i] = self.applied[i]
                stats["held"] += 1
                infos[r] = _missed_info("hold")
            else:
                stats["stopped"] += 1
                infos[r] = _missed_info("stop")
        return commands, infos

    def _info(self, robot: str, k: int, diag: Letter[Diagnostics] | None) -> StepInfo:
        """The robot's step diagnostics as its node sent them (``missed`` if it did not)."""
        key = robot if self.team_mode else self.node_of[robot]
        if diag is None or diag.value.k != k or key not in diag.value.details:
            return _missed_info("")
        try:
            return step_info_from_json(diag.value.details[key])
        except MessageError as exc:
            _log.warning("diagnostics of %s at step %d: %s", robot, k, exc)
            return _missed_info("")

    def summary(self) -> dict[str, Any]:
        """Per-robot counts and command latencies (state published -> command arrived).

        The latencies are those of the steps after the first; the first step's (which
        includes each node's first solve) is ``first_step_ms``.
        """
        return {
            r: {**self.stats[r], "latency_ms": latency_summary(self.latency_ms[r])}
            for r in self.names
        }


def _info_row(info: StepInfo) -> dict[str, Any]:
    return dict(info.as_row())


def _sleep_until(when: float) -> None:
    left = when - time.monotonic()
    if left > 0:
        time.sleep(left)


def check_launchable(scenario: Any) -> None:
    """Refuse the disturbances a launch cannot honour.

    The plant applies pose and actuator noise and input delay as one process does, but the
    leader's channel and the neighbours' plans travel over the network here: their losses
    are the transport's (``drop``, ``latency``), not the scenario's.

    Raises:
        ConfigurationError: The scenario sets ``leader_preview``, ``leader_loss`` or
            ``plan_loss``.
    """
    d = getattr(scenario, "disturbances", None)
    if d is None:
        return
    for name, none in (("leader_preview", "exact"), ("leader_loss", 0.0), ("plan_loss", 0.0)):
        if getattr(d, name, none) != none:
            raise ConfigurationError(
                f"disturbances.{name}",
                "not simulated by a launch: messages travel over the network there "
                "(use --drop and --latency)",
            )


class PlantNode:
    """Simulates the robots over the network; hands the run to the recorder or writes it.

    Args:
        scenario: The scenario.
        options: Clock and network settings.
        out_dir: A results folder the plant writes itself (``trajectory.csv``,
            ``metrics.json``, ``scenario.yaml``), or ``None``: a recorder writes it.
    """

    def __init__(self, scenario: Any, options: NodeOptions, out_dir: Path | None = None) -> None:
        check_launchable(scenario)
        self.scenario = scenario
        self.options = options
        self.out_dir = None if out_dir is None else Path(out_dir)

    def run(self) -> dict[str, Any]:
        """Wait for the nodes, run the loop, hand over the results; return the statistics.

        SIGINT or SIGTERM (see :class:`~formation_mpc.runtime.stopping.StopSignals`) stops
        the loop where it is: the run so far is handed over (or written) as usual, marked
        ``interrupted`` with the time; further signals wait for that, but a third.
        """
        with StopSignals(raising=True) as stops:
            return self._run(stops)

    def _run(self, stops: StopSignals) -> dict[str, Any]:
        net = self.options.transport(node=PLANT_NODE)
        presence = Presence(net, None)
        remote = RemoteControllers(self.scenario, net, presence, self.options)
        stats: dict[str, Any] = {"node": PLANT_NODE}
        queryable: Any = None
        try:
            own = Presence(net, PLANT_NODE)
            wanted = [*remote.nodes, LEADER_NODE]
            if self.out_dir is None:
                wanted.append(RECORDER_NODE)
            if not presence.wait_for(wanted, self.options.startup_s):
                missing = sorted(set(wanted) - presence.alive())
                raise TimeoutError(f"nodes did not come up: {', '.join(missing)}")
            t0 = time.monotonic()

            def after(k: int, n: int) -> None:
                if k >= n:  # the last step is done: a signal now waits for the handover
                    stops.raising = False

            result = simulate(self.scenario, remote, progress=after)
            stops.raising = False  # from here on a signal waits for the handover
            stats["wall_s"] = time.monotonic() - t0
            remote.applied = result.commands[-1] if len(result.commands) else remote.applied
            remote.publish(len(result.commands), float(result.times[-1]), result.follower_poses[-1])
            stats.update(status=result.status, reason=result.reason, steps=len(result.commands))
            if stops.requested:
                stats["signal"] = stops.signal_name
            if self.out_dir is not None:
                write_run(result, self.out_dir, self.scenario.to_yaml())
            queryable = _serve_log(net, encode_log(result, remote.name))
            if presence.is_alive(RECORDER_NODE):
                stats["handed_over"] = presence.wait_gone(RECORDER_NODE, _HANDOVER_S)
            own.close()
        finally:
            stops.raising = False
            if queryable is not None:
                queryable.undeclare()
            remote.mail.close()
            stats["robots"] = remote.summary()
            stats["transport"] = transport_summary(net.stats)
            write_node_stats(self.options.stats_path, stats)
            presence.close()
            net.close()
        return stats


def _serve_log(net: Transport, payload: bytes) -> Any:
    """Answer every query on the record key with the run's log."""
    key = record_key(net.domain_id, net.namespace)

    def answer(query: Any) -> None:
        try:
            query.reply(key, payload)
        except Exception:  # the querier went away: it will ask again
            _log.warning("could not answer a query for the run's log", exc_info=True)

    return net.session.declare_queryable(key, answer)
