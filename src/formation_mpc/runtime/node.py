r"""One node of a launch as its own process: ``python -m formation_mpc.runtime.node``.

The launcher starts every node this way::

    python -m formation_mpc.runtime.node --role controller --robot f3 SCENARIO.yaml \
        --connect tcp/127.0.0.1:7447 --clock lockstep --stats out/nodes/f3.json

``--role`` is ``plant`` (the simulated robots; it writes the results folder itself when
given ``--out``), ``recorder`` (writes the results folder ``--out`` from what the plant
and the topics give it), ``leader``, ``controller`` (with ``--robot``: a team follower,
or ``formation`` for a paper scenario) or ``relay`` (with ``--robot``: a real robot's
driver's ``odom`` as the controllers' ``state``, see :mod:`~formation_mpc.runtime.relay`).
The exit status is 0 when the node ended normally, 1 when its run did not complete (a plant
or recorder whose run failed or was interrupted, its record written all the same),
:data:`EXIT_ERROR` when the node itself failed (its last log line says why:
``... ERROR plant failed: TransportError: ...``) and 130 when a signal stopped it before
it had anything to save.
"""

from __future__ import annotations

import argparse
import logging
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from formation_mpc.runtime.options import CLOCKS, NodeOptions
from formation_mpc.scenarios import load_scenario

__all__ = ["add_network_arguments", "main", "options_from", "run_node"]

ROLES = ("plant", "recorder", "leader", "controller", "relay")
#: The exit status of a node that failed (an exception), apart from a run that did not
#: complete (1): the launcher stops the launch when a node ends so.
EXIT_ERROR = 3
EXIT_INTERRUPTED = 130

_log = logging.getLogger("formation_mpc.runtime.node")


def add_network_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the clock and network options every node takes."""
    parser.add_argument("--clock", choices=CLOCKS, default="lockstep")
    parser.add_argument("--rate", type=float, default=1.0, help="times faster than real time")
    parser.add_argument("--connect", action="append", default=[], metavar="EP")
    parser.add_argument("--listen", action="append", default=None, metavar="EP")
    parser.add_argument("--layout", choices=("rmw_zenoh", "ros2dds"), default="rmw_zenoh")
    parser.add_argument("--domain-id", type=int, default=0)
    parser.add_argument("--namespace", default="")
    parser.add_argument("--drop", type=float, default=0.0, metavar="P")
    parser.add_argument("--latency", type=float, default=0.0, metavar="MS")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--wait",
        type=float,
        default=10.0,
        metavar="S",
        help="longest lock-step wait for one message",
    )


def options_from(args: argparse.Namespace, stats: Path | None = None) -> NodeOptions:
    """The :class:`NodeOptions` of parsed arguments."""
    return NodeOptions(
        clock=args.clock,
        rate=args.rate,
        wait_s=args.wait,
        layout=args.layout,
        domain_id=args.domain_id,
        namespace=args.namespace,
        connect=tuple(args.connect),
        listen=None if args.listen is None else tuple(args.listen),
        drop=args.drop,
        latency_ms=args.latency,
        seed=args.seed,
        stats_path=stats,
    )


def run_node(
    role: str, scenario: Any, options: NodeOptions, *, robot: str = "", out: Path | None = None
) -> dict[str, Any]:
    """Run one node in this process until it ends; return its statistics.

    Args:
        role: ``plant``, ``recorder``, ``leader``, ``controller`` or ``relay``.
        scenario: The scenario.
        options: Clock and network settings.
        robot: The controller node's name (``controller``), or the robot whose driver's
            odometry is relayed (``relay``).
        out: The results folder: the recorder's (default ``results/<name>-launch``), or
            the plant's own (default: none, a recorder writes it).
    """
    if role == "plant":
        from formation_mpc.runtime.plant_node import PlantNode

        return PlantNode(scenario, options, out).run()
    if role == "recorder":
        from formation_mpc.runtime.recorder_node import RecorderNode

        folder = out or Path("results") / f"{scenario.name}-launch"
        return RecorderNode(scenario, options, folder).run()
    if role == "leader":
        from formation_mpc.runtime.leader_node import LeaderNode

        return LeaderNode(scenario, options).run()
    if role == "relay":
        from formation_mpc.runtime.relay import OdomRelay

        return OdomRelay(robot, float(scenario.mpc.step), options).run()
    from formation_mpc.runtime.controller_node import ControllerNode

    return ControllerNode(scenario, robot, options).run()


def main(argv: Sequence[str] | None = None) -> int:
    """The node process's entry point."""
    parser = argparse.ArgumentParser(prog="python -m formation_mpc.runtime.node")
    parser.add_argument("scenario", help="scenario name or YAML file")
    parser.add_argument("--role", choices=ROLES, required=True)
    parser.add_argument("--robot", default="", help="the controller node (a follower's name)")
    parser.add_argument(
        "--out", type=Path, default=None, help="results folder (recorder; plant: its own)"
    )
    parser.add_argument("--stats", type=Path, default=None, help="where to write statistics")
    add_network_arguments(parser)
    args = parser.parse_args(argv)
    logging.basicConfig(
        level=logging.INFO, format=f"%(asctime)s {args.role}:{args.robot} %(levelname)s %(message)s"
    )
    name = args.robot or args.role
    try:
        scenario = load_scenario(args.scenario)
        stats = run_node(
            args.role, scenario, options_from(args, args.stats), robot=args.robot, out=args.out
        )
    except KeyboardInterrupt as exc:
        _log.warning("%s stopped: %s", name, exc or "interrupted")
        return EXIT_INTERRUPTED
    except Exception as exc:
        _log.info("%s failed; the traceback:", name, exc_info=True)
        _log.error("%s failed: %s: %s", name, type(exc).__name__, " ".join(str(exc).split()))
        return EXIT_ERROR
    return 0 if stats.get("status", "completed") == "completed" else 1


if __name__ == "__main__":
    sys.exit(main())
