"""Launch a scenario as one process per node on this machine, and end every one of them.

:func:`launch` starts the recorder (which writes the results folder), the plant, the
leader and one controller node per follower (one for a paper scenario's followers) as ``python -m
formation_mpc.runtime.node`` processes. The launcher listens on a free loopback port, the
hub, that every node connects to (zenoh's gossip then links the peers directly); the
launch's ``connect`` endpoints are added to every node's, its ``listen`` endpoints are the
plant's (where a ROS 2 user or a node on another computer joins).

Faults are scheduled on the simulated time read from ``/clock``: a kill ends a controller
node with SIGKILL (as a crash would), a restart starts it again, to rejoin from the robot's
measured pose. Whatever happens, every child is ended by its pid before :func:`launch`
returns: SIGTERM, then SIGKILL after a bound.

The results folder gets the usual ``trajectory.csv``, ``metrics.json`` (with the
``events`` the recorder saw: nodes lost and joined during the run) and ``scenario.yaml``
and ``topics.json`` (from the recorder), ``nodes.json`` (every node's statistics, each
incarnation of a restarted node apart), and ``launch/`` with the scenario the nodes loaded
and each node's log.
"""

from __future__ import annotations

import json
import logging
import re
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any, TextIO

from formation_mpc.core.errors import ConfigurationError
from formation_mpc.results.files import atomic_write_text, results_folder
from formation_mpc.runtime.mailbox import Mailbox
from formation_mpc.runtime.messages import CLOCK
from formation_mpc.runtime.options import (
    LEADER_NODE,
    PLANT_NODE,
    RECORDER_NODE,
    NodeOptions,
    controller_nodes,
    restart_token,
)
from formation_mpc.scenarios.building import build_controller, build_team_controller
from formation_mpc.sim.loop import run_steps

if TYPE_CHECKING:  # zenoh is an extra: it is imported where a launch runs
    from formation_mpc.runtime.transport import Transport

__all__ = ["Fault", "LaunchResult", "launch", "parse_fault"]

_log = logging.getLogger(__name__)

#: How long a child gets to end after SIGTERM before SIGKILL.
#: The nodes without which the run cannot go on: their failure ends the launch.
_RUN_NODES = frozenset((PLANT_NODE, RECORDER_NODE, LEADER_NODE))
_TERMINATE_S = 5.0
#: How long the recorder may take to write the folder once the plant has ended.
_RECORDER_S = 120.0
#: When a launch is stopped: how long the plant may take to hand its log over and end, and
#: the recorder to write the folder after that.
_HANDOVER_S = 30.0
_RECORDER_STOPPING_S = 60.0
#: A log line that tells of an error, and the time stamp that starts a node's log lines.
_ERROR_LINE = re.compile(r"\bERROR\b|^\w[\w.]*(Error|Exception|Interrupt)\b")
_LOG_PREFIX = re.compile(r"^\d{4}-\d\d-\d\d \d\d:\d\d:\d\d,\d+ ")
_POLL_S = 0.02


@dataclass(frozen=True)
class Fault:
    """A controller node killed or restarted when the simulated clock reaches ``t``.

    Attributes:
        robot: A follower (its node is the one killed or restarted).
        t: Simulated time (s).
    """

    robot: str
    t: float


def parse_fault(text: str, option: str = "fault") -> Fault:
    """Parse ``ROBOT@T`` (e.g. ``f3@20``); ``option`` names it in the error (``--kill``).

    Raises:
        ConfigurationError: Not of that form, or a time that is not a finite number >= 0.
    """
    robot, sep, when = text.partition("@")
    try:
        t = float(when)
    except ValueError:
        t = float("nan")
    if not sep or not robot or not 0.0 <= t < float("inf"):
        raise ConfigurationError(
            option, f"expected ROBOT@SECONDS such as f3@20 (a time >= 0), got {text!r}"
        )
    return Fault(robot, t)


@dataclass
class LaunchResult:
    """What a launch did.

    Attributes:
        out_dir: The results folder.
        status: The run's status as the recorder wrote it, ``"interrupted"`` when the
            launch was stopped (what ran is written, marked so), or ``"failed"`` when a node
            failed, the launch took too long or the recorder wrote no record.
        returncode: The plant's exit status (``None`` if it had not ended).
        nodes: Every node's statistics (as in ``nodes.json``).
        events: Kills and restarts, with the simulated time they happened at.
        reason: Why the run did not complete (``""`` when it did), e.g. ``plant exited
            with status 3: plant:  ERROR plant failed: ...``.
        interrupted: The signal that stopped the launch (``"SIGTERM"``), or ``""``.
    """

    out_dir: Path
    status: str
    returncode: int | None
    nodes: dict[str, Any] = field(default_factory=dict)
    events: list[dict[str, Any]] = field(default_factory=list)
    reason: str = ""
    interrupted: str = ""


def _free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


class _Children:
    """The launch's child processes, each started with its log file, ended by its pid."""

    def __init__(self, scenario_path: Path, run_dir: Path, options: NodeOptions) -> None:
        self.scenario_path = scenario_path
        self.run_dir = run_dir
        self.options = options
        self.procs: dict[str, subprocess.Popen[bytes]] = {}
        self.logs: list[TextIO] = []
        self.incarnations: dict[str, int] = {}
        self.stats_files: dict[str, list[Path]] = {}
        self.log_files: dict[str, Path] = {}
        self.killed: set[str] = set()

    def start(self, name: str, role: str, extra: list[str], opts: NodeOptions) -> None:
        n = self.incarnations.get(name, 0) + 1
        self.incarnations[name] = n
        stats = self.run_dir / "stats" / f"{name}-{n}.json"
        self.stats_files.setdefault(name, []).append(stats)
        cmd = [sys.executable, "-m", "formation_mpc.runtime.node", str(self.scenario_path)]
        cmd += ["--role", role, "--stats", str(stats), *extra, *_network_args(opts)]
        log_path = self.run_dir / "logs" / f"{name}-{n}.log"
        self.log_files[name] = log_path
        log = open(log_path, "w", encoding="utf-8")
        self.logs.append(log)
        self.killed.discard(name)
        self.procs[name] = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT)

    def alive(self, name: str) -> bool:
        proc = self.procs.get(name)
        return proc is not None and proc.poll() is None

    def wait(self, name: str, timeout_s: float) -> None:
        """Wait at most ``timeout_s`` for a child to end by itself."""
        try:
            self.procs[name].wait(timeout_s)
        except subprocess.TimeoutExpired:
            _log.error("%s did not end within %.0f s", name, timeout_s)

    def kill(self, name: str) -> None:
        proc = self.procs[name]
        self.killed.add(name)
        proc.kill()
        proc.wait(_TERMINATE_S)

    def failed(self) -> tuple[str, int] | None:
        """A child that ended with an error, and its exit status (``None``: none did).

        The plant fails when it ends by a signal or with an error status (1 is a run that
        did not complete, handed over as usual); the recorder and the leader when they end
        with anything but 0 or 1. A robot's controller node is not among them: its robot
        is stopped and the run goes on without it, as for a node killed by a fault (its
        exit is in ``nodes.json`` and its log).
        """
        for name, proc in self.procs.items():
            code = proc.poll()
            if code is None or name in self.killed or code in (0, 1):
                continue
            if name not in _RUN_NODES:
                continue
            return name, code
        return None

    def last_error(self, name: str) -> str:
        """The last line of a child's log that tells of an error (else its last line)."""
        path = self.log_files.get(name)
        try:
            text = "" if path is None else path.read_text(encoding="utf-8", errors="replace")
        except OSError:
            return ""
        lines = [line.strip() for line in text.splitlines() if line.strip()]
        errors = [x for x in lines if _ERROR_LINE.search(x)]
        line = (errors or lines or [""])[-1]
        line = _LOG_PREFIX.sub("", line)
        return line if len(line) <= 300 else line[:297] + "..."

    def end_all(self, grace_s: float = 0.0) -> None:
        """End every child still running: SIGTERM after ``grace_s``, then SIGKILL."""
        deadline = time.monotonic() + grace_s
        while time.monotonic() < deadline and any(p.poll() is None for p in self.procs.values()):
            time.sleep(_POLL_S)
        running = [p for p in self.procs.values() if p.poll() is None]
        for proc in running:
            proc.terminate()
        deadline = time.monotonic() + _TERMINATE_S
        for proc in running:
            try:
                proc.wait(max(0.0, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait(_TERMINATE_S)
        for log in self.logs:
            log.close()


def _network_args(opts: NodeOptions) -> list[str]:
    args = ["--clock", opts.clock, "--rate", repr(opts.rate), "--layout", opts.layout]
    args += ["--domain-id", str(opts.domain_id), "--wait", repr(opts.wait_s)]
    args += ["--drop", repr(opts.drop), "--latency", repr(opts.latency_ms)]
    args += ["--seed", str(opts.seed)]
    if opts.namespace:
        args += ["--namespace", opts.namespace]
    for ep in opts.connect:
        args += ["--connect", ep]
    for ep in opts.listen or ():
        args += ["--listen", ep]
    return args


def _warm_up(scenario: Any) -> None:
    """Build the controller once here, so the nodes find its compiled code in the cache."""
    if getattr(scenario, "is_team", False):
        build_team_controller(scenario)
    else:
        build_controller(scenario)


def _check_faults(scenario: Any, kills: list[Fault], restarts: list[Fault]) -> dict[str, str]:
    """The node of each follower, the faults checked.

    Refused: a fault of no follower, one not within the run, a restart of a node not
    killed (again) before it.
    """
    node_of = {r: n for n, robots in controller_nodes(scenario).items() for r in robots}
    # the run's end: its whole steps (0.7 s at 0.2 s steps runs to 0.8 s)
    duration = round(run_steps(float(scenario.duration), scenario.mpc.step) * scenario.mpc.step, 9)
    for option, faults in (("--kill", kills), ("--restart", restarts)):
        for fault in faults:
            if fault.robot not in node_of:
                raise ConfigurationError(
                    option,
                    f"{fault.robot!r} is not a follower; choose one of {', '.join(node_of)}",
                )
            if fault.t >= duration:
                raise ConfigurationError(
                    option,
                    f"{fault.robot}@{fault.t:g} is not within the run (it ends at {duration:g} s)",
                )
    for restart in restarts:
        node = node_of[restart.robot]
        killed = sorted(k.t for k in kills if node_of[k.robot] == node and k.t < restart.t)
        others = [r.t for r in restarts if node_of[r.robot] == node and r.t < restart.t]
        if not killed or (others and max(others) > killed[-1]):
            raise ConfigurationError(
                "--restart",
                f"{restart.robot}@{restart.t:g}: its node is not killed (--kill) before then",
            )
    return node_of


@dataclass
class _Outcome:
    """How the supervision ended.

    ``ended`` (the plant did), ``stopped`` (a signal, a timeout) or ``failed`` (a node
    ended with an error); ``reason`` says more.
    """

    kind: str
    reason: str = ""
    signal: str = ""
    node: str = ""


def launch(
    scenario: Any,
    out_dir: str | Path,
    options: NodeOptions | None = None,
    *,
    kills: list[Fault] | None = None,
    restarts: list[Fault] | None = None,
    remote: list[str] | None = None,
    timeout_s: float | None = None,
    stop: Callable[[], str] | None = None,
) -> LaunchResult:
    """Run a scenario with one process per node and write its results folder.

    A stop (``stop`` says so, or :class:`KeyboardInterrupt`), a node that ends with an
    error or a launch over its time ends the run in order: the plant is stopped first
    (SIGTERM: it hands the run so far over, marked ``interrupted``), the recorder gets the
    time to write the results folder, then the rest are ended. ``nodes.json`` is written
    in any case.

    Args:
        scenario: A validated scenario (team, l-psi or l-l; no leader-channel disturbances).
        out_dir: The results folder (held for this launch: a second one into it is refused).
        options: Clock and network settings of every node (default: lock-step, loopback).
        kills: Controller nodes to kill, each at a simulated time.
        restarts: Controller nodes to start again, each at a simulated time.
        remote: Controller nodes not to start: they run elsewhere (``formation-mpc node``)
            and join through ``options.listen``; the plant waits for them to come up.
        timeout_s: Longest the whole launch may take in wall time (default: the start-up
            bound plus five times the scenario's duration at the clock's rate, plus 60 s).
        stop: Polled while the launch runs: the name of the signal that asks it to stop
            (``"SIGTERM"``), or ``""``.

    Returns:
        What happened; the results folder holds the run (``status`` ``interrupted`` and
        :attr:`LaunchResult.interrupted` set when it was stopped).

    Raises:
        ConfigurationError: A fault names no follower.
        OutputError: The folder is a file, cannot be written, or another run holds it.
    """
    opts = options or NodeOptions()
    from formation_mpc.runtime.plant_node import check_launchable

    check_launchable(scenario)
    node_of = _check_faults(scenario, kills or [], restarts or [])
    unknown = sorted(set(remote or ()) - set(controller_nodes(scenario)))
    if unknown:
        raise ConfigurationError("remote", f"not controller nodes of the scenario: {unknown}")
    with results_folder(out_dir) as folder:
        folder.clear_previous()
        for name in ("nodes.json", "topics.json"):
            (folder.path / name).unlink(missing_ok=True)
        return _launch_in(
            scenario,
            Path(out_dir),
            opts,
            node_of,
            kills or [],
            restarts or [],
            remote or [],
            timeout_s,
            stop or (lambda: ""),
        )
    raise AssertionError("unreachable")  # pragma: no cover


def _launch_in(
    scenario: Any,
    out: Path,
    opts: NodeOptions,
    node_of: dict[str, str],
    kills: list[Fault],
    restarts: list[Fault],
    remote: list[str],
    timeout_s: float | None,
    stop: Callable[[], str],
) -> LaunchResult:
    """The body of :func:`launch` once the folder is held."""
    from formation_mpc.runtime.transport import Transport

    run_dir = out / "launch"
    for sub in ("logs", "stats"):
        (run_dir / sub).mkdir(parents=True, exist_ok=True)
    scenario_path = run_dir / "scenario.yaml"
    atomic_write_text(scenario_path, scenario.to_yaml())
    _warm_up(scenario)
    hub = f"tcp/127.0.0.1:{_free_port()}"
    plant_opts = replace(opts, connect=(hub, *opts.connect), stats_path=None)
    node_opts = replace(opts, connect=(hub, *opts.connect), listen=None, stats_path=None)
    limit = (
        timeout_s
        if timeout_s is not None
        else (opts.startup_s + 5.0 * float(scenario.duration) / opts.rate + 60.0)
    )
    children = _Children(scenario_path, run_dir, opts)
    schedule = sorted(
        [(f.t, "kill", f.robot) for f in kills] + [(f.t, "restart", f.robot) for f in restarts]
    )
    events: list[dict[str, Any]] = []
    watcher: Transport | None = None
    outcome = _Outcome("stopped", "the launch did not start")
    try:
        # This process is the hub: it listens before any node starts, so none finds it shut.
        mail = Mailbox()
        watcher = Transport(
            opts.layout, domain_id=opts.domain_id, namespace=opts.namespace, listen=[hub]
        )
        watcher.subscribe("/clock", CLOCK, mail.receiver("clock", PLANT_NODE))
        children.start(RECORDER_NODE, "recorder", ["--out", str(out)], node_opts)
        children.start(PLANT_NODE, "plant", [], plant_opts)
        children.start(LEADER_NODE, "leader", [], node_opts)
        for node in controller_nodes(scenario):
            if node not in remote:
                children.start(node, "controller", ["--robot", node], node_opts)
        try:
            outcome = _supervise(
                children, mail, schedule, node_of, node_opts, limit, events, watcher, stop
            )
        except KeyboardInterrupt as exc:  # a caller without a stop of its own: Ctrl-C
            outcome = _Outcome("stopped", "interrupted", signal=str(exc) or "SIGINT")
        if outcome.kind == "ended":
            _await_recorder(children, _RECORDER_S)
        else:
            _wind_down(children, outcome)
    finally:
        # Nodes end by themselves when the plant has gone; give them the time to.
        children.end_all(_TERMINATE_S if outcome.kind in ("ended", "stopped") else 0.0)
        if watcher is not None:
            watcher.close()
        nodes = _gather_stats(children.stats_files)
        doc = {"clock": opts.clock, "rate": opts.rate, "events": events, "nodes": nodes}
        if outcome.kind != "ended":
            doc["ended"] = {"kind": outcome.kind, "reason": outcome.reason}
        try:
            atomic_write_text(out / "nodes.json", json.dumps(doc, indent=2) + "\n")
        except OSError as exc:  # do not hide why the launch stopped
            _log.error("nodes.json not written: %s", exc)
    return _result(out, outcome, children, nodes, events)


def _result(
    out: Path,
    outcome: _Outcome,
    children: _Children,
    nodes: dict[str, Any],
    events: list[dict[str, Any]],
) -> LaunchResult:
    """The launch's result: the recorder's status, or why there is none."""
    plant = children.procs.get(PLANT_NODE)
    returncode = None if plant is None else plant.returncode
    recorder = (nodes.get(RECORDER_NODE) or [{}])[-1]
    recorded = str(recorder.get("status", "failed"))
    if outcome.kind == "stopped" and outcome.signal:
        status = "interrupted" if recorded in ("interrupted", "completed") else "failed"
        reason = f"stopped by {outcome.signal}"
        plant_stats = (nodes.get(PLANT_NODE) or [{}])[-1]
        if plant_stats.get("reason"):
            reason += f" (the run: {plant_stats['reason']})"
        if status == "failed":
            reason += "; " + _recorder_problem(children)
        return LaunchResult(out, status, returncode, nodes, events, reason, outcome.signal)
    if outcome.kind != "ended":
        return LaunchResult(out, "failed", returncode, nodes, events, outcome.reason)
    if "status" not in recorder:
        return LaunchResult(out, "failed", returncode, nodes, events, _recorder_problem(children))
    plant_stats = (nodes.get(PLANT_NODE) or [{}])[-1]
    reason = "" if recorded == "completed" else str(plant_stats.get("reason", ""))
    return LaunchResult(out, recorded, returncode, nodes, events, reason)


def _recorder_problem(children: _Children) -> str:
    line = children.last_error(RECORDER_NODE)
    return "the recorder wrote no record" + (f": {line}" if line else "")


def _await_recorder(children: _Children, timeout_s: float) -> None:
    """Wait for the recorder to write the folder (it ends once it has), at most ``timeout_s``."""
    if RECORDER_NODE in children.procs:
        children.wait(RECORDER_NODE, timeout_s)


def _wind_down(children: _Children, outcome: _Outcome) -> None:
    """Stop the plant first, so that it hands its log over, and let the recorder write it."""
    if children.alive(PLANT_NODE):
        _log.info("stopping the plant (%s)", outcome.reason)
        children.procs[PLANT_NODE].terminate()
        children.wait(PLANT_NODE, _HANDOVER_S)
    if outcome.node != RECORDER_NODE and children.alive(RECORDER_NODE):
        # The plant has gone: the recorder holds its log by now or will never get it, so a
        # stop request (SIGTERM: noted, not raised) only ends a wait that cannot succeed.
        children.procs[RECORDER_NODE].terminate()
        _await_recorder(children, _RECORDER_STOPPING_S)


def _describe_exit(returncode: int) -> str:
    if returncode < 0:
        try:
            return f"was killed by {signal.Signals(-returncode).name}"
        except ValueError:
            return f"was killed by signal {-returncode}"
    return f"exited with status {returncode}"


def _supervise(
    children: _Children,
    mail: Mailbox,
    schedule: list[tuple[float, str, str]],
    node_of: dict[str, str],
    node_opts: NodeOptions,
    limit: float,
    events: list[dict[str, Any]],
    net: Transport,
    stop: Callable[[], str],
) -> _Outcome:
    """Wait for the plant to end, applying the faults when their time comes.

    Ends early when ``stop`` names a signal, when the launch takes longer than ``limit``
    seconds, or when a node ends with an error (the plant by a signal or an error status,
    another node by anything but 0 or 1, a node killed by a fault apart).

    On the lock-step clock every restart is announced from the start by a token
    (:func:`~formation_mpc.runtime.options.restart_token`), with which the plant holds its
    clock at the restart's time until the node is up (see
    :meth:`~formation_mpc.runtime.plant_node.RemoteControllers.step`); a token is
    withdrawn once its node has come back.
    """
    from formation_mpc.runtime.entities import undeclare
    from formation_mpc.runtime.presence import Presence, announce

    deadline = time.monotonic() + limit
    pending = list(schedule)
    plant = children.procs[PLANT_NODE]
    watch = Presence(net)
    announced: dict[tuple[float, str], Any] = {}
    if node_opts.clock == "lockstep":
        for when, action, robot in schedule:
            key = (when, node_of[robot])
            if action == "restart" and key not in announced:
                announced[key] = announce(net, restart_token(key[1], when))
    now = -1.0
    try:
        while True:
            sig = stop()
            if sig:
                return _Outcome("stopped", f"interrupted by {sig}", signal=sig)
            failed = children.failed()
            if failed is not None:
                name, code = failed
                line = children.last_error(name)
                reason = f"{name} {_describe_exit(code)}" + (f": {line}" if line else "")
                _log.error("%s; ending the launch", reason)
                return _Outcome("failed", reason, node=name)
            if plant.poll() is not None:
                return _Outcome("ended")
            if time.monotonic() > deadline:
                _log.error("the launch took longer than %.0f s; ending it", limit)
                return _Outcome("stopped", f"the launch took longer than {limit:.0f} s")
            # A restart carried out (its time passed) whose node is up again: withdrawn.
            for key in [k for k in announced if k[0] <= now and watch.is_alive(k[1])]:
                undeclare(announced.pop(key), "a restart's token")
            letter = mail.get("clock", PLANT_NODE)
            now = -1.0 if letter is None else letter.value.t
            while pending and pending[0][0] <= now:
                _, action, robot = pending.pop(0)
                node = node_of[robot]
                if action == "kill" and children.alive(node):
                    children.kill(node)
                elif action == "restart" and not children.alive(node):
                    children.start(node, "controller", ["--robot", node], node_opts)
                else:
                    _log.warning(
                        "%s of %s at t = %.2f s skipped: node already %s",
                        action,
                        node,
                        now,
                        "dead" if action == "kill" else "running",
                    )
                    continue
                events.append({"action": action, "node": node, "t": now})
            time.sleep(_POLL_S)
    finally:
        for token in announced.values():
            undeclare(token, "a restart's token")
        watch.close()


def _gather_stats(files: dict[str, list[Path]]) -> dict[str, Any]:
    """Each node's statistics, one entry per incarnation (a killed one has none to give)."""
    out: dict[str, Any] = {}
    for name, paths in files.items():
        entries = []
        for n, path in enumerate(paths, start=1):
            try:
                entry = json.loads(path.read_text(encoding="utf-8"))
            except (OSError, ValueError):
                entry = {"node": name, "ended": "without statistics (killed)"}
            entry["incarnation"] = n
            entries.append(entry)
        out[name] = entries
    return out
