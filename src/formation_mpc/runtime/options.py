"""What every node of a launch is told: the clock, the network, its bounds and the team."""

from __future__ import annotations

import ipaddress
import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal, get_args

from formation_mpc.core.addresses import dotted_host_problem
from formation_mpc.core.errors import ConfigurationError
from formation_mpc.runtime.errors import TopicNameError
from formation_mpc.runtime.keys import Layout, normalize_namespace
from formation_mpc.runtime.transport import Transport

__all__ = [
    "CLOCKS",
    "FORMATION_NODE",
    "LEADER_NODE",
    "PLANT_NODE",
    "RECORDER_NODE",
    "ClockMode",
    "NodeOptions",
    "controller_nodes",
    "endpoint_problem",
]

ClockMode = Literal["lockstep", "real"]
CLOCKS: tuple[ClockMode, ...] = get_args(ClockMode)

#: The node that runs a paper (l-psi or l-l) scenario's single controller for all followers.
FORMATION_NODE = "formation"
#: The plant node's name.
PLANT_NODE = "plant"
LEADER_NODE = "leader"
#: The recorder node's name (it writes a launch's results folder).
RECORDER_NODE = "recorder"
#: Prefix of the tokens a launch declares, one per scheduled restart, for the plant to hold
#: the lock-step clock at that time until the node is up: ``restart-NODE-at-MS`` (see
#: :func:`restart_token` and :func:`scheduled_restarts`).
RESTART_PREFIX = "restart-"


def restart_token(node: str, t: float) -> str:
    """The name of the token that announces a restart of ``node`` at ``t`` seconds."""
    return f"{RESTART_PREFIX}{node}-at-{round(t * 1000.0)}"


def scheduled_restarts(alive: frozenset[str] | set[str]) -> list[tuple[float, str]]:
    """The restarts ``(t, node)`` that tokens among ``alive`` announce, earliest first."""
    out = []
    for name in alive:
        if not name.startswith(RESTART_PREFIX):
            continue
        node, sep, ms = name[len(RESTART_PREFIX) :].rpartition("-at-")
        if sep and node and ms.isdigit():
            out.append((int(ms) / 1000.0, node))
    return sorted(out)


@dataclass(frozen=True)
class NodeOptions:
    """A node's clock and network settings.

    Attributes:
        clock: ``"lockstep"`` (every step waits for every message it needs) or ``"real"``
            (wall time at the scenario's step, divided by ``rate``).
        rate: How many times faster than real time the real clock runs.
        wait_s: Longest wait for one message in lock-step (a dead node's is not awaited).
        startup_s: Longest wait for the other nodes to come up.
        layout: Key layout, ``"rmw_zenoh"`` or ``"ros2dds"``.
        domain_id: ROS domain id.
        namespace: ROS namespace of the team's topics.
        connect: Zenoh endpoints to connect to.
        listen: Zenoh endpoints to listen on (``None``: any loopback port).
        drop: Probability that a published message is lost.
        latency_ms: Delay added to each published message (ms).
        seed: Seed of the losses.
        stats_path: Where the node writes its statistics when it ends.
    """

    clock: ClockMode = "lockstep"
    rate: float = 1.0
    wait_s: float = 10.0
    startup_s: float = 180.0
    layout: Layout = "rmw_zenoh"
    domain_id: int = 0
    namespace: str = ""
    connect: tuple[str, ...] = ()
    listen: tuple[str, ...] | None = None
    drop: float = 0.0
    latency_ms: float = 0.0
    seed: int = 0
    stats_path: Path | None = field(default=None)

    def __post_init__(self) -> None:
        if self.clock not in CLOCKS:
            raise ConfigurationError("--clock", f"one of {', '.join(CLOCKS)}, got {self.clock!r}")
        if not self.rate > 0.0 or self.rate == float("inf"):
            raise ConfigurationError("--rate", f"must be a positive number, got {self.rate!r}")
        if self.rate != 1.0 and self.clock != "real":
            raise ConfigurationError(
                "--rate",
                f"paces the real clock: give --clock real with it (the clock is {self.clock})",
            )
        if not self.wait_s > 0.0:
            raise ConfigurationError(
                "--wait", f"must be a positive number of s, got {self.wait_s!r}"
            )
        if not self.startup_s > 0.0:
            raise ConfigurationError(
                "startup_s", f"must be a positive number of s, got {self.startup_s!r}"
            )
        domain = self.domain_id
        if isinstance(domain, bool) or not isinstance(domain, int) or domain < 0:
            raise ConfigurationError("--domain-id", f"must be a whole number >= 0, got {domain!r}")
        try:
            normalize_namespace(self.namespace)
        except TopicNameError as exc:
            raise ConfigurationError("--namespace", str(exc)) from None
        seed = self.seed
        if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed < 2**32:
            raise ConfigurationError(
                "--seed", f"must be a whole number in [0, 2**32), got {seed!r}"
            )
        if not 0.0 <= self.drop < 1.0:
            raise ConfigurationError(
                "--drop", f"must be a probability in [0, 1), got {self.drop!r}"
            )
        if not 0.0 <= self.latency_ms < math.inf:
            raise ConfigurationError(
                "--latency", f"must be a finite number of ms >= 0, got {self.latency_ms!r}"
            )
        for option, endpoints in (("--connect", self.connect), ("--listen", self.listen or ())):
            for endpoint in endpoints:
                problem = endpoint_problem(endpoint)
                if problem:
                    raise ConfigurationError(option, f"{endpoint!r}: {problem}")

    def transport(self, seed_offset: int = 0, node: str | None = None) -> Transport:
        """Open this node's transport (``node``: its name in rmw_zenoh's graph)."""
        return Transport(
            self.layout,
            domain_id=self.domain_id,
            namespace=self.namespace,
            connect=self.connect,
            listen=self.listen,
            drop=self.drop,
            latency_ms=self.latency_ms,
            seed=self.seed + seed_offset,
            node=node,
        )

    def wall_step(self, step: float) -> float:
        """Wall seconds of one control step on the real clock."""
        return step / self.rate


#: Zenoh's link protocols whose address is ``host:port``.
_IP_PROTOCOLS = ("tcp", "udp", "tls", "quic", "ws")
_HOSTNAME = re.compile(r"[A-Za-z0-9]([A-Za-z0-9-]{0,62})(\.[A-Za-z0-9]([A-Za-z0-9-]{0,62}))*\.?")


def endpoint_problem(endpoint: str) -> str:
    """What is wrong with a zenoh endpoint's syntax (``tcp/127.0.0.1:7447``), or ``""``.

    Only the form is checked (protocol, host, port; an IP address must be one): a name that
    does not resolve, or a port in use, is the transport's to find.
    """
    locator = endpoint.split("#", 1)[0].split("?", 1)[0]
    proto, sep, address = locator.partition("/")
    if not sep or not proto or not address:
        return "expected PROTOCOL/ADDRESS such as tcp/127.0.0.1:7447"
    if proto not in _IP_PROTOCOLS:
        return ""  # unixsock-stream/PATH, serial/..., ...: not checked here
    host, colon, port = address.rpartition(":")
    if not colon or not port.isdigit() or not 0 <= int(port) <= 65535:
        return "expected HOST:PORT after the protocol, the port a number from 0 to 65535"
    if host.startswith("[") and host.endswith("]"):
        try:
            ipaddress.IPv6Address(host[1:-1].split("%", 1)[0])
        except ValueError:
            return f"{host} is not an IPv6 address"
        return ""
    if (problem := dotted_host_problem(host)) is not None:
        return problem
    if not _HOSTNAME.fullmatch(host):
        return f"{host!r} is not a host name or an IP address"
    return ""


def controller_nodes(scenario: Any) -> dict[str, list[str]]:
    """The controller nodes of a scenario and the robots each commands.

    A team has one node per follower, named after it. A paper scenario (l-psi, l-l) has one
    node, :data:`FORMATION_NODE`, for all its followers: the l-l model plans both followers
    in one problem.
    """
    names = list(scenario.follower_names)
    if getattr(scenario, "is_team", False):
        return {name: [name] for name in names}
    return {FORMATION_NODE: names}
