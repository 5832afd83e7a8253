"""A controller node: one follower's MPC of a team, or a paper scenario's one MPC.

Each step starts when the plant's ``<robot>/state`` messages of a step arrive. A team
follower then announces the plan it committed to (``<robot>/plan_inputs``, exact, and
``<robot>/plan``, a ``nav_msgs/msg/Path`` for RViz), gathers the other followers' plans
(see :mod:`~formation_mpc.runtime.plans`; it uses those of the robots it follows or keeps
clear of, and the safety filter those within its reach), solves, and publishes its command
(``<robot>/cmd_vel``, saturated into the robot's limits) and diagnostics.

On the lock-step clock every wait lasts until what it waits for is there, a node that is
gone (its liveliness token withdrawn) is not waited for, and every wait is bounded by
``wait_s``. When the plant publishes a step's states again (it does when a command is
late, which a lost message makes it), the node publishes that step's messages again. On the
real clock the node takes the newest states, waits for its neighbours' plans a fraction of a
step, and uses older plans shifted by their age.
"""

from __future__ import annotations

import logging
import signal
import time
from collections.abc import Callable
from types import FrameType
from typing import Any

import numpy as np
from numpy.typing import NDArray

from formation_mpc.control.team import TeamMPC
from formation_mpc.core.errors import ConfigurationError
from formation_mpc.mpc import FormationMPC
from formation_mpc.runtime.mailbox import Mailbox
from formation_mpc.runtime.messages import PATH, TWIST, encode_path, encode_twist
from formation_mpc.runtime.options import PLANT_NODE, NodeOptions, controller_nodes
from formation_mpc.runtime.plans import resolve_plan
from formation_mpc.runtime.presence import Presence
from formation_mpc.runtime.stats import latency_summary, transport_summary, write_node_stats
from formation_mpc.runtime.steprecord import step_info_to_json
from formation_mpc.runtime.transport import Publisher
from formation_mpc.runtime.wire import (
    COMMANDS_KEY,
    DIAGNOSTICS,
    PLAN_INPUTS,
    STATE,
    encode_diagnostics,
    encode_plan_inputs,
    topic,
)
from formation_mpc.scenarios.building import build_controller, build_team_controller

__all__ = ["ControllerNode"]

_log = logging.getLogger(__name__)

#: On the real clock: share of a step spent waiting for the other robots' states, and for
#: the neighbours' plans, after the node's own state arrived.
_STATE_GRACE = 0.05
_PLAN_BUDGET = 0.3
#: A neighbour's plan older than this many steps is not used (the robot is taken to stand).
_STALE_STEPS = 2.0


class ControllerNode:
    """The controller of one node of a launch.

    Args:
        scenario: The scenario (a team, or a paper l-psi / l-l scenario).
        name: The node: a team follower's name, or ``"formation"`` for a paper scenario.
        options: Clock and network settings.

    Raises:
        ConfigurationError: ``name`` is not a controller node of the scenario.
    """

    def __init__(self, scenario: Any, name: str, options: NodeOptions) -> None:
        nodes = controller_nodes(scenario)
        if name not in nodes:
            raise ConfigurationError("robot", f"one of {', '.join(nodes)}, got {name!r}")
        self.name = name
        self.robots = nodes[name]
        self.options = options
        self.team_mode = bool(getattr(scenario, "is_team", False))
        self.names = list(scenario.follower_names)
        self.leader = scenario.build_leader()
        self.robot = scenario.robot_spec()
        self.step_s = float(scenario.mpc.step)
        self.team: TeamMPC | None = None
        if self.team_mode:
            self.team = build_team_controller(scenario)
            self.controller: FormationMPC = self.team.controllers[name]
            self.team.reset()
        else:
            built = build_controller(scenario)
            if not isinstance(built, FormationMPC):  # pragma: no cover - "mpc" builds one
                raise ConfigurationError("controller", "a launch runs the MPC")
            self.controller = built
            self.controller.reset()
        self.n_intervals = int(self.controller.problem.N)
        self.dt = float(self.controller.problem.dt)
        self.mail = Mailbox()
        self.stats: dict[str, Any] = {
            "node": name,
            "robots": self.robots,
            "steps": 0,
            "republished": 0,
            "plans": {"fresh": 0, "shifted": 0, "none": 0},
            "plan_wait_timeouts": 0,
            "state_wait_timeouts": 0,
        }
        self._solve_ms: list[float] = []
        self._cache: list[tuple[Publisher, bytes]] = []
        self._stop = False

    # --- lifetime -------------------------------------------------------------------------

    def run(self) -> dict[str, Any]:
        """Serve until the plant ends (or a signal asks to stop); return the statistics."""
        previous = _on_signals(self._request_stop)
        net = self.options.transport(
            seed_offset=1 + self.names.index(self.robots[0]), node=self.name
        )
        presence: Presence | None = None
        try:
            self._declare(net)
            presence = Presence(net, self.name)
            self._presence = presence
            _log.info(
                "controller %s ready (robots %s); waiting up to %g s for the plant",
                self.name,
                ", ".join(self.robots),
                self.options.startup_s,
            )
            deadline = time.monotonic() + self.options.startup_s
            while not presence.wait_for([PLANT_NODE], 0.2):
                if self._stop:
                    break
                if time.monotonic() > deadline:
                    raise TimeoutError("the plant did not come up")
            self._serve(presence)
            _log.info("controller %s ending after %d steps", self.name, self.stats["steps"])
        finally:
            self.mail.close()
            self.stats["transport"] = transport_summary(net.stats)
            self.stats["solve_ms"] = latency_summary(self._solve_ms)
            if presence is not None:
                presence.close()
            write_node_stats(self.options.stats_path, self.stats)
            net.close()
            _restore_signals(previous)
        return self.stats

    def _request_stop(self) -> None:
        self._stop = True
        self.stats["stopped_by_signal"] = True  # not by the plant's end
        self.mail.close()

    def _declare(self, net: Any) -> None:
        for robot in self.names:
            net.subscribe(topic(robot, "state"), STATE, self.mail.receiver("state", robot))
            if self.team_mode and robot != self.name:
                net.subscribe(
                    topic(robot, "plan_inputs"), PLAN_INPUTS, self.mail.receiver("plan", robot)
                )
        self.pub_cmd = {r: net.publisher(topic(r, "cmd_vel"), TWIST) for r in self.robots}
        self.pub_path = {r: net.publisher(topic(r, "plan"), PATH) for r in self.robots}
        self.pub_inputs = {
            r: net.publisher(topic(r, "plan_inputs"), PLAN_INPUTS) for r in self.robots
        }
        self.pub_diag = net.publisher(topic(self.name, "diagnostics"), DIAGNOSTICS)

    def _serve(self, presence: Presence) -> None:
        last_k, last_serial = -1, 0
        while not self._stop:
            got = self._next_states(last_k, last_serial)
            if got is None:
                if not presence.is_alive(PLANT_NODE) or self.mail.closed:
                    return
                continue
            k, t, poses, serial = got
            if k == last_k:  # the plant published this step again: so do we
                self.stats["republished"] += 1
                for pub, payload in self._cache:
                    pub.publish(payload)
                last_serial = serial
                continue
            self._cache = []
            self._step(k, t, poses)
            last_k, last_serial = k, serial

    # --- one step -------------------------------------------------------------------------

    def _next_states(
        self, last_k: int, last_serial: int
    ) -> tuple[int, float, NDArray[np.float64], int] | None:
        """The next step's states of every robot: ``(k, t, poses, own serial)`` or ``None``."""
        own = self.robots[0]
        lockstep = self.options.clock == "lockstep"

        def fresh() -> bool:
            letter = self.mail.get("state", own)
            return letter is not None and (letter.value.k > last_k or letter.serial > last_serial)

        if not self.mail.wait(fresh, 0.5):
            return None
        mine = self.mail.get("state", own)
        assert mine is not None
        k = mine.value.k

        def complete() -> bool:
            letters = [self.mail.get("state", r) for r in self.names]
            if lockstep:
                return all(x is not None and x.value.k == k for x in letters)
            return all(x is not None and x.value.k >= k for x in letters)

        bound = (
            self.options.wait_s if lockstep else _STATE_GRACE * self.options.wall_step(self.step_s)
        )
        if not self.mail.wait(complete, bound):
            self.stats["state_wait_timeouts"] += 1
            if lockstep or any(self.mail.get("state", r) is None for r in self.names):
                return None
        letters = [self.mail.get("state", r) for r in self.names]
        poses = np.array([x.value.pose for x in letters if x is not None])
        return k, float(mine.value.t), poses, mine.serial

    def _publish(self, pub: Publisher, payload: bytes) -> None:
        self._cache.append((pub, payload))
        pub.publish(payload)

    def _step(self, k: int, t: float, poses: NDArray[np.float64]) -> None:
        t0 = time.perf_counter()
        if self.team is not None:
            own = poses[self.names.index(self.name)]
            published = self.controller.published[:, 0, :]
            self._publish(self.pub_inputs[self.name], encode_plan_inputs(k, t, own, published))
            plans = {**self._gather_plans(k, t), self.name: np.array(published)}
            times = t + np.arange(2 * self.n_intervals + 1) * self.dt / 2
            leader = self.leader.sample(times)
            u, info = self.team.step_follower(self.name, t, poses, leader, plans)
            commands = self.robot.saturate(np.reshape(u, (1, 2)))
        else:
            rows_poses = poses[[self.names.index(r) for r in self.robots]]
            commands, info = self.controller.step(t, rows_poses, self.leader)
            commands = self.robot.saturate(np.reshape(commands, (len(self.robots), 2)))
            for i, r in enumerate(self.robots):
                plan = self.controller.published[:, i, :]
                self._publish(self.pub_inputs[r], encode_plan_inputs(k, t, rows_poses[i], plan))
        for i, r in enumerate(self.robots):
            self._publish(self.pub_cmd[r], encode_twist(*commands[i]))
        # The commands sent ride with the step's diagnostics: a Twist has no stamp, so this
        # is how the plant tells this step's command from a repeat of the last step's.
        sent = {r: [float(v), float(w)] for r, (v, w) in zip(self.robots, commands, strict=True)}
        rows = {self.name: {**info.as_row(), COMMANDS_KEY: sent}}
        details = {self.name: step_info_to_json(info)}
        self._publish(self.pub_diag, encode_diagnostics(k, t, rows, self.name, details))
        self._publish_paths(t, info.predicted_poses)
        self.stats["steps"] += 1
        self._solve_ms.append((time.perf_counter() - t0) * 1e3)

    def _publish_paths(self, t: float, predicted: NDArray[np.float64]) -> None:
        if not np.all(np.isfinite(predicted)):
            return
        times = t + np.arange(predicted.shape[0]) * self.dt
        for i, r in enumerate(self.robots):
            self.pub_path[r].publish(encode_path(t, times, predicted[:, i, :]))

    def _gather_plans(self, k: int, t: float) -> dict[str, NDArray[np.float64]]:
        """The announced inputs of every other follower at step ``k``.

        All of them, not only the robots this one follows or keeps clear of: the team's
        safety filter checks the command against every robot within its reach.
        """
        needed = [r for r in self.names if r != self.name]
        presence = self._presence

        def arrived() -> bool:
            for r in needed:
                letter = self.mail.get("plan", r)
                if (letter is None or letter.value.k != k) and presence.is_alive(r):
                    return False
            return True

        lockstep = self.options.clock == "lockstep"
        bound = (
            self.options.wait_s if lockstep else _PLAN_BUDGET * self.options.wall_step(self.step_s)
        )
        if not self.mail.wait(arrived, bound):
            self.stats["plan_wait_timeouts"] += 1
        stale = _STALE_STEPS * self.step_s
        plans: dict[str, NDArray[np.float64]] = {}
        for r in needed:
            letter = self.mail.get("plan", r)
            use = resolve_plan(
                None if letter is None else letter.value, k, t, self.n_intervals, self.dt, stale
            )
            self.stats["plans"][use.kind] += 1
            plans[r] = use.inputs
        return plans


def _on_signals(handler: Callable[[], None]) -> dict[int, Any]:
    """Make SIGTERM and SIGINT call ``handler``; return the previous handlers."""

    def on_signal(_signum: int, _frame: FrameType | None) -> None:
        handler()

    previous: dict[int, Any] = {}
    for sig in (signal.SIGTERM, signal.SIGINT):
        try:
            previous[sig] = signal.signal(sig, on_signal)
        except ValueError:  # not the main thread: the caller stops us another way
            pass
    return previous


def _restore_signals(previous: dict[int, Any]) -> None:
    for sig, handler in previous.items():
        signal.signal(sig, handler)
