"""``formation-mpc launch`` and ``formation-mpc node``: a scenario as one process per robot.

``launch`` runs a whole scenario on this machine (plant, leader, one controller node per
follower, the recorder) and writes the usual results folder plus ``nodes.json`` and
``topics.json``, then draws ``figure.png`` with the run's events (nodes lost and joined);
``node`` runs one controller alone, for a robot's own computer, connected to a running
launch or router. Both need the ``runtime`` extra (zenoh, rosbags); without it they say
so in one line.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from formation_mpc.core.errors import FormationMPCError
from formation_mpc.scenarios import load_scenario

__all__ = ["add_launch_parsers", "cmd_launch", "cmd_node", "draw_figure", "run_events"]

EXIT_OK, EXIT_FAILED, EXIT_INTERRUPTED = 0, 1, 130


def _network_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--clock",
        choices=("lockstep", "real"),
        default="lockstep",
        help="lockstep: every step waits for every message (equals `run`); real: wall time",
    )
    parser.add_argument(
        "--rate", type=float, default=1.0, help="real clock: times faster than real time"
    )
    parser.add_argument(
        "--connect", action="append", default=[], metavar="EP", help="zenoh endpoint to join"
    )
    parser.add_argument(
        "--listen", action="append", default=None, metavar="EP", help="zenoh endpoint to serve"
    )
    parser.add_argument("--layout", choices=("rmw_zenoh", "ros2dds"), default="rmw_zenoh")
    parser.add_argument("--domain-id", type=int, default=0, help="ROS_DOMAIN_ID (rmw_zenoh)")
    parser.add_argument("--namespace", default="", help="ROS namespace of the team's topics")
    parser.add_argument(
        "--drop", type=float, default=0.0, metavar="P", help="probability a message is lost"
    )
    parser.add_argument(
        "--latency", type=float, default=0.0, metavar="MS", help="delay added to each message"
    )
    parser.add_argument("--seed", type=int, default=0, help="seed of the losses")
    parser.add_argument(
        "--wait", type=float, default=10.0, metavar="S", help="longest lock-step wait"
    )


def add_launch_parsers(subparsers: Any, common_parent: argparse.ArgumentParser) -> None:
    """Register ``launch`` and ``node`` on the command line's subparsers.

    Args:
        subparsers: What ``ArgumentParser.add_subparsers`` returned.
        common_parent: The parser of the options every subcommand takes (``--debug``).
    """
    s = subparsers.add_parser(
        "launch",
        parents=[common_parent],
        help="run a scenario as one process per robot over zenoh (ROS 2 messages)",
    )
    s.add_argument("scenario", metavar="SCENARIO", help="a registered name or a YAML path")
    s.add_argument("--out", help="output folder (default results/<name>-launch)")
    s.add_argument(
        "--kill", action="append", default=[], metavar="ROBOT@T", help="kill a robot's node at T"
    )
    s.add_argument(
        "--restart", action="append", default=[], metavar="ROBOT@T", help="start it again at T"
    )
    s.add_argument(
        "--remote",
        action="append",
        default=[],
        metavar="NODE",
        help="do not start this controller node: it runs elsewhere (formation-mpc node)",
    )
    s.add_argument("--no-plot", action="store_true", help="do not draw figure.png")
    _network_options(s)
    s.set_defaults(func=cmd_launch)

    s = subparsers.add_parser(
        "node",
        parents=[common_parent],
        help="run one robot's controller node alone, joined to a running launch",
    )
    s.add_argument("scenario", metavar="SCENARIO", help="a registered name or a YAML path")
    s.add_argument(
        "--robot", required=True, help="the follower (or 'formation' for an l-psi/l-l scenario)"
    )
    s.add_argument("--stats", type=Path, default=None, help="write the node's statistics here")
    _network_options(s)
    s.set_defaults(func=cmd_node)


def _options(args: argparse.Namespace, stats: Path | None = None) -> Any:
    from formation_mpc.runtime.node import options_from

    return options_from(args, stats)


def cmd_launch(args: argparse.Namespace) -> int:
    """``formation-mpc launch``: run the scenario, print where its results are."""
    import formation_mpc.runtime  # noqa: F401  (raises MissingExtraError naming the extra)
    from formation_mpc.apps.run import StopRequests
    from formation_mpc.runtime.launch import launch, parse_fault

    scenario = load_scenario(args.scenario)
    out = Path(args.out) if args.out else Path("results") / f"{scenario.name}-launch"
    options = _options(args)
    kills = [parse_fault(x, "--kill") for x in args.kill]
    restarts = [parse_fault(x, "--restart") for x in args.restart]
    stops = StopRequests.active()
    # Signals are counted, not raised, while the launch runs: it polls them and, stopped,
    # has the plant hand over its log and the recorder write it before it ends the rest.
    with stops, stops.writing():
        result = launch(
            scenario,
            out,
            options,
            kills=kills,
            restarts=restarts,
            remote=list(args.remote),
            stop=lambda: stops.signal_name,
        )
    plant = (result.nodes.get("plant") or [{}])[-1]
    misses = {r: s["deadline_misses"] for r, s in plant.get("robots", {}).items()}
    status = result.status + (f": {result.reason}" if result.reason else "")
    print(f"{scenario.name} [launch, {args.clock} clock]: {status}")
    if misses:
        print("deadline misses: " + ", ".join(f"{r} {n}" for r, n in misses.items()))
    for event in result.events:
        print(f"{event['action']} {event['node']} at t = {event['t']:.2f} s")
    if not args.no_plot and not result.interrupted and (out / "metrics.json").exists():
        draw_figure(out)
    print(f"wrote {out}/")
    if result.interrupted:
        kept = (
            "what ran is written"
            if (out / "trajectory.csv").exists()
            else "no step was recorded (nodes.json says what each node did)"
        )
        print(f"interrupted: {result.interrupted}; {kept}", file=sys.stderr)
        return EXIT_INTERRUPTED
    return EXIT_OK if result.status == "completed" else EXIT_FAILED


def run_events(out: Path) -> list[dict[str, Any]]:
    """The events of a results folder's run (``metrics.json["events"]``; none if absent)."""
    try:
        events = json.loads((out / "metrics.json").read_text(encoding="utf-8")).get("events")
    except (OSError, ValueError, AttributeError):
        return []
    return list(events) if isinstance(events, list) else []


def draw_figure(out: Path) -> None:
    """Draw ``figure.png`` of a launch's folder with its events; a failure is one line."""
    from formation_mpc.plots.figure import plot_result
    from formation_mpc.results.files import load_result

    try:
        plot_result(load_result(out), path=out / "figure.png", events=run_events(out))
    except (FormationMPCError, OSError, ValueError, ArithmeticError, RuntimeError) as exc:
        print(f"figure not drawn: {type(exc).__name__}: {exc}", file=sys.stderr)


def cmd_node(args: argparse.Namespace) -> int:
    """``formation-mpc node``: run one controller node until the plant ends."""
    import formation_mpc.runtime  # noqa: F401  (raises MissingExtraError naming the extra)
    from formation_mpc.runtime.node import run_node
    from formation_mpc.runtime.plant_node import check_launchable

    scenario = load_scenario(args.scenario)
    check_launchable(scenario)  # what a launch refuses, a node joined to one refuses too
    options = _options(args, args.stats)
    # it logs "controller NAME ready (...); waiting up to S s for the plant" once it is
    stats = run_node("controller", scenario, options, robot=args.robot)
    if stats.get("stopped_by_signal"):
        print(
            f"node {args.robot}: stopped by a signal after {stats['steps']} steps", file=sys.stderr
        )
        return EXIT_INTERRUPTED
    print(f"node {args.robot}: {stats['steps']} steps", file=sys.stderr)
    return EXIT_OK
