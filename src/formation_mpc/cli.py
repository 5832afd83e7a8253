"""The ``formation-mpc`` command.

Subcommands: ``list``, ``validate``, ``run``, ``plot``, ``animate``, ``robustness``,
``paper``, ``sweep``, ``launch`` and ``node``.

Exit status:
    0: done.
    1: the command ran but did not succeed: a run failed midway (what it computed is
    written), a file could not be written (``error: <path>: <what>``: a read-only place, a
    full disk, a folder another run holds), the figure failed (``metrics.json`` says so in
    ``figure_error``), or ``run --strict`` found warnings in ``metrics.json``.
    2: the command was refused: an invalid scenario (one line per problem: file, field,
    what is wrong) or arguments, a missing results file.
    130: interrupted by SIGINT (Ctrl-C) or SIGTERM; what finished is written and marked
    interrupted (a run's ``metrics.json``, the summary of ``paper`` and ``robustness``).
    A second signal waits for the write in progress; a third stops at once (no file is
    left half-written, but the last ones may be missing).

No error prints a traceback unless ``--debug`` is given.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import logging
import math
import os
import sys
import time
import traceback
import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from formation_mpc import __version__
from formation_mpc._entry import STARTUP_INTERRUPTED
from formation_mpc.apps.paper import reproduce_paper
from formation_mpc.apps.robustness import disturbances_note, robustness_table
from formation_mpc.apps.run import (
    LONG_RUN_STEPS,
    StopRequests,
    progress_printer,
    run_estimate,
    run_one,
    summary_line,
)
from formation_mpc.core.errors import (
    ConfigurationError,
    FormationMPCError,
    OutputError,
    ScenarioError,
)
from formation_mpc.plots.animate import animate_result
from formation_mpc.plots.certificate import plot_certificate
from formation_mpc.plots.figure import plot_result
from formation_mpc.results.files import load_result, os_problem
from formation_mpc.results.warnings import nearest_obstacle
from formation_mpc.scenarios import (
    DEFAULT_AVOIDANCE_ORDER,
    DEFAULT_AVOIDANCE_WEIGHT,
    Scenario,
    list_scenarios,
    load_scenario,
)
from formation_mpc.scenarios.registry import strict_yaml
from formation_mpc.sim.loop import run_steps

__all__ = ["main"]

EXIT_OK, EXIT_FAILED, EXIT_USAGE, EXIT_INTERRUPTED = 0, 1, 2, 130


def _load(ref: str) -> Scenario:
    """The scenario ``ref`` (a registered name or a YAML path)."""
    return load_scenario(ref)


def _warn_feasibility(sc: Scenario, source: str) -> int:
    """Print where the pattern cannot be held along the leader's path; return the count.

    Also notes a recorded leader that ends before the run (and its last horizon) does.
    """
    _note_recording_end(sc, source)
    _note_duration(sc, source)
    if sc.is_team:
        _note_unused_avoidance(sc, source)
        _note_close_starts(sc, source)
    # The paper's models too: a leader faster than v_max, or turning faster than the
    # pattern allows, was accepted in silence (none of the paper's scenarios is warned).
    warnings = sc.feasibility_warnings()
    for w in warnings:
        print(f"warning: {source}: {w.message}{_spans_note(w.spans)}", file=sys.stderr)
    return len(warnings)


def _note_unused_avoidance(sc: Scenario, source: str) -> None:
    """Avoidance settings a team gives that its other settings leave without effect."""
    radius, obstacles = sc.safety_radius, len(sc.obstacles_array())
    if radius is None and sc.avoidance_order not in (None, DEFAULT_AVOIDANCE_ORDER):
        print(
            f"note: {source}: avoidance_order: {sc.avoidance_order!r} has no effect without "
            "safety_radius (it says which robots keep clear of each other)",
            file=sys.stderr,
        )
    weight = sc.avoidance_weight
    if radius is None and not obstacles and weight not in (None, DEFAULT_AVOIDANCE_WEIGHT):
        print(
            f"note: {source}: avoidance_weight: {weight:g} has no effect without "
            "safety_radius or obstacles (nothing to avoid)",
            file=sys.stderr,
        )


def _note_close_starts(sc: Scenario, source: str) -> None:
    """Robots that start inside the safety radius, or inside an obstacle's clearance.

    The run then warns of a breach at 0 s, which is where the robots were put, not what the
    controller did: say so before it runs.
    """
    radius = sc.safety_radius
    if radius is None:
        return
    poses = np.asarray(sc.initial_poses, dtype=float)
    names = list(sc.follower_names)
    c = poses[:, :2]
    gaps = np.linalg.norm(c[:, None, :] - c[None, :, :], axis=-1)
    close = [(i, j) for i in range(len(c)) for j in range(i + 1, len(c)) if gaps[i, j] < radius]
    if close:
        i, j = min(close, key=lambda ij: gaps[ij])
        more = f" (and {len(close) - 1} more pairs)" if len(close) > 1 else ""
        print(
            f"note: {source}: {names[i]} and {names[j]} start {gaps[i, j]:.3f} m apart, inside "
            f"safety_radius = {radius:g} m{more}: the run warns of it at 0 s; the safety "
            "filter then keeps them from coming closer",
            file=sys.stderr,
        )
    obst = sc.obstacles_array()
    if len(obst):
        need = 0.5 * radius
        inside = []  # (edge gap, robot, obstacle) of each robot that starts inside
        for f, name in enumerate(names):
            robot, o, edge = nearest_obstacle(poses[f : f + 1], [name], obst)
            if edge < need:
                inside.append((edge, robot, o))
        if inside:
            listed = ", ".join(
                f"{r} {e:.3f} m from obstacles[{o}]'s edge" for e, r, o in inside[:5]
            ) + (f" and {len(inside) - 5} more" if len(inside) > 5 else "")
            print(
                f"note: {source}: {len(inside)} robot(s) start inside the clearance of half "
                f"the safety radius ({need:g} m): {listed}; the run warns of it at 0 s",
                file=sys.stderr,
            )


def _note_duration(sc: Scenario, source: str) -> None:
    """A duration that is not a whole number of control steps: say how long the run is."""
    ratio = sc.duration / sc.mpc.step
    steps = run_steps(sc.duration, sc.mpc.step)
    if abs(ratio - steps) > 1e-6:
        print(
            f"note: {source}: duration: {sc.duration!r} s is {ratio:.12g} steps of "
            f"{sc.mpc.step!r} s; the run takes the nearest whole number, {steps} "
            f"({round(steps * sc.mpc.step, 9)!r} s; a half step rounds up)",
            file=sys.stderr,
        )


def _note_recording_end(sc: Scenario, source: str) -> None:
    """A ``csv`` leader whose samples start after 0 or end before the run needs them."""
    if getattr(sc.leader, "path", None) != "csv":
        return
    leader = sc.build_leader()
    start = float(getattr(leader, "t", (-math.inf,))[0])
    if start > 0.0:
        print(
            f"note: {source}: leader: the recording starts at {start:g} s and the run at 0 s; "
            "before its first sample the leader drives straight at its first velocity "
            "(times are the run's: shift them to start the recording at 0)",
            file=sys.stderr,
        )
    end = float(getattr(leader, "t", (math.inf,))[-1])
    needed = sc.duration + sc.mpc.horizon
    if end < needed:
        print(
            f"note: {source}: leader: the recording ends at {end:g} s, and the run needs the "
            f"leader up to {needed:g} s (duration {sc.duration:g} s and the {sc.mpc.horizon:g} s "
            "horizon); after its last sample the leader drives straight on at its last velocity",
            file=sys.stderr,
        )


def _spans_note(spans: tuple[tuple[float, float], ...]) -> str:
    """``" (over 15.6-20.5 s and 42.35-47.25 s)"``: every interval a warning holds in.

    Nothing for a warning of a single instant (its message names the time).
    """
    if not spans or (len(spans) == 1 and spans[0][0] == spans[0][1]):
        return ""
    parts = [f"{a:.4g} s" if a == b else f"{a:.4g}-{b:.4g} s" for a, b in spans]
    if len(parts) > 4:
        text = ", ".join(parts[:4]) + f" and {len(parts) - 4} more"
    elif len(parts) == 1:
        text = parts[0]
    else:
        text = ", ".join(parts[:-1]) + " and " + parts[-1]
    return f" (over {text})"


def _cmd_list(args: argparse.Namespace) -> int:
    rows = list_scenarios()
    if args.json:
        entries = []
        for name, desc in rows:
            sc = load_scenario(name)
            entries.append(
                {
                    "name": name,
                    "description": desc,
                    "model": sc.model,
                    "followers": list(sc.follower_names),
                }
            )
        print(json.dumps(entries, indent=2))
        return EXIT_OK
    width = max((len(n) for n, _ in rows), default=0)
    for name, desc in rows:
        print(f"{name:<{width}}  {desc}")
    return EXIT_OK


def _cmd_validate(args: argparse.Namespace) -> int:
    """Check every file given (a bad one does not stop the others); 2 if any is refused."""
    refused = False
    for ref in args.scenarios:
        try:
            sc = _load(ref)
        except (ScenarioError, ConfigurationError, FileNotFoundError, ValueError) as exc:
            if len(args.scenarios) == 1:
                raise
            _traceback_if(args.debug)  # and the next file is checked still
            for line in _error_lines(exc):
                print(line, file=sys.stderr)
            refused = True
            continue
        n = _warn_feasibility(sc, ref)
        extra = f", {n} feasibility warning(s)" if n else ""
        print(
            f"{ref}: ok ({sc.name}, model {sc.model}, {len(sc.follower_names)} follower(s){extra})"
        )
    return EXIT_USAGE if refused else EXIT_OK


def _note_long_run(sc: Scenario) -> None:
    """Say before it starts that a run of many steps takes a while, and roughly how long."""
    n, fast, slow, size = run_estimate(sc)
    if n > LONG_RUN_STEPS:
        print(
            f"note: {n} steps ({sc.duration:g} s at {sc.mpc.step:g} s): roughly "
            f"{_duration(fast)} to {_duration(slow)} and up to {size / 1e6:.0f} MB of results; "
            "the progress line shows the time left",
            file=sys.stderr,
        )


def _duration(seconds: float) -> str:
    """``40 s``, ``12 min`` or ``3.5 h``."""
    if seconds < 120:
        return f"{seconds:.0f} s"
    if seconds < 7200:
        return f"{seconds / 60:.0f} min"
    return f"{seconds / 3600:.1f} h"


def _overrides(pairs: Sequence[str]) -> dict[str, Any]:
    """``--set PATH=VALUE`` options as changes by dotted path (values read as YAML)."""
    changes: dict[str, Any] = {}
    problems: list[tuple[str, str]] = []
    for pair in pairs:
        path, sep, text = pair.partition("=")
        if not sep or not path.strip():
            problems.append(("--set", f"expected PATH=VALUE (e.g. mpc.horizon=1), got {pair!r}"))
            continue
        try:
            changes[path.strip()] = strict_yaml(text) if text.strip() else None
        except yaml.YAMLError as exc:
            problems.append((f"--set {path.strip()}", f"not a YAML value: {exc}".splitlines()[0]))
    if problems:
        raise ScenarioError(problems)
    return changes


def _load_with_overrides(ref: str, pairs: Sequence[str] | None) -> Scenario:
    """The scenario ``ref`` with the ``--set`` changes applied and validated like the file.

    A file that is invalid by itself is validated with the changes set in it as written,
    so that ``--set`` can mend it (``--set safety_radius=0.2`` for a radius it refuses).
    """
    if not pairs:
        return _load(ref)
    changes = _overrides(pairs)
    try:
        sc = _load(ref)
    except ScenarioError:
        try:
            return load_scenario(ref, changes)
        except ScenarioError as exc:
            raise _named_set_problem(exc, ref) from None
    try:
        return sc.replace(changes)
    except ScenarioError as exc:
        raise _named_set_problem(exc, ref) from None


def _named_set_problem(exc: ScenarioError, ref: str) -> ScenarioError:
    """A path that cannot be set names the option it came from, and the file.

    Those come without a source; a scenario found invalid with the changes has its own.
    """
    if exc.source is not None:
        return exc
    problems = [(f if f.startswith("--set") else f"--set {f}", m) for f, m in exc.problems]
    return ScenarioError(problems, ref)


def _cmd_run(args: argparse.Namespace) -> int:
    sc = _load_with_overrides(args.scenario, args.set)
    _warn_feasibility(sc, args.scenario)
    out = Path(args.out) if args.out else Path("results") / sc.name
    _note_long_run(sc)
    result, metrics = run_one(
        sc, args.controller, out, plot=not args.no_plot, progress=not args.quiet
    )
    print(summary_line(metrics))
    print(f"wrote {out}/")
    if metrics["status"] == "interrupted":
        print(f"run interrupted: {metrics['reason']}", file=sys.stderr)
        return EXIT_INTERRUPTED
    if result.status != "completed":
        print(f"run {result.status}: {result.reason}", file=sys.stderr)
        return EXIT_FAILED
    if "figure_error" in metrics:
        print(
            f"error: {out / 'figure.png'}: not written ({metrics['figure_error']}); "
            "the run's files are complete",
            file=sys.stderr,
        )
        return EXIT_FAILED
    found = metrics.get("warnings") or []
    if args.strict and found:
        for w in found:
            print(f"warning: {w['message']}", file=sys.stderr)
        print(f"--strict: {len(found)} warning(s) in {out / 'metrics.json'}", file=sys.stderr)
        return EXIT_FAILED
    return EXIT_OK


def _cmd_plot(args: argparse.Namespace) -> int:
    res = load_result(args.results_dir)
    default = "certificate.png" if args.certificate else "figure.png"
    out = Path(args.out) if args.out else Path(args.results_dir) / default
    if args.certificate:
        plot_certificate(res, path=out)
    else:
        from formation_mpc.apps.launch import run_events

        plot_result(res, path=out, events=run_events(Path(args.results_dir)))
    print(f"wrote {out}")
    return EXIT_OK


def _cmd_animate(args: argparse.Namespace) -> int:
    default = "animation.mp4" if args.mp4 else "animation.gif"
    out = Path(args.out) if args.out else Path(args.results_dir) / default
    if args.mp4 and out.suffix.lower() != ".mp4":
        print(
            f"error: animate: --out {out} and --mp4 disagree: --mp4 writes an MP4; give "
            "--out a name ending in .mp4, or leave out --mp4 (the name's ending picks the format)",
            file=sys.stderr,
        )
        return EXIT_USAGE
    res = load_result(args.results_dir)
    try:
        info = animate_result(
            res,
            out,
            fps=args.fps,
            speedup=args.speedup,
            trail=args.trail,
            progress=progress_printer(f"{res.name} [animate]", not args.quiet),
        )
    except OutputError:
        raise
    except RuntimeError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_FAILED
    print(f"wrote {out} ({info.frames} frames, {info.speed:g}x real time, {info.fps:g} fps)")
    return EXIT_OK


def _cmd_paper(args: argparse.Namespace) -> int:
    t0 = time.perf_counter()
    summary, all_completed = reproduce_paper(
        Path(args.out), baseline=not args.no_baseline, progress=not args.quiet, echo=print
    )
    print(f"wrote {summary} ({time.perf_counter() - t0:.1f} s)")
    if not all_completed:
        print("some runs did not complete: see the status column of the summary", file=sys.stderr)
        return EXIT_FAILED
    return EXIT_OK


def _seed(text: str) -> int:
    """``--seed``: a whole number >= 0 (argparse names the option in its message)."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"a whole number >= 0, got {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"a whole number >= 0, got {value}")
    return value


def _cmd_robustness(args: argparse.Namespace) -> int:
    sc = _load(args.scenario)
    note = disturbances_note(sc)
    if note:
        print(f"note: {note}", file=sys.stderr)
    out = Path(args.out) if args.out else Path("results") / sc.name / "robustness"
    path = robustness_table(
        sc,
        out,
        seed=args.seed,
        controller=args.controller,
        echo=(lambda s: None) if args.quiet else print,
    )
    print(path.read_text())
    print(f"wrote {path}")
    return EXIT_OK


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``formation-mpc``."""
    p = argparse.ArgumentParser(
        prog="formation-mpc",
        description="Leader-following formation control of unicycle robots by MPC.",
        epilog=(
            "exit status: 0 done; 1 ran but did not succeed (a failed run, a file that "
            "could not be written, a failed figure, run --strict warnings); 2 refused "
            "(invalid scenario or arguments); 130 interrupted (SIGINT or SIGTERM: what "
            "finished is written and marked interrupted)"
        ),
    )
    p.add_argument(
        "--debug",
        action="store_true",
        help="show tracebacks on errors (the exit status stays the same), and the debug log",
    )
    p.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument(
        "--debug",
        action="store_true",
        default=argparse.SUPPRESS,
        help="show tracebacks on errors (the exit status stays the same), and the debug log",
    )
    sub = p.add_subparsers(dest="command", required=True)

    _add_scenario_parsers(sub, common)
    _add_run_parsers(sub, common)
    _add_table_parsers(sub, common)
    _add_optional_parsers(sub, common)
    return p


def _add_scenario_parsers(sub: argparse._SubParsersAction, common: argparse.ArgumentParser) -> None:
    """``list`` and ``validate``."""
    s = sub.add_parser(parents=[common], name="list", help="list the registered scenarios")
    s.add_argument(
        "--json",
        action="store_true",
        help="print a JSON list: name, description, model and followers of each scenario",
    )
    s.set_defaults(func=_cmd_list)

    s = sub.add_parser(
        parents=[common], name="validate", help="check scenario files without running them"
    )
    s.add_argument(
        "scenarios", nargs="+", metavar="SCENARIO", help="a registered name or a YAML path"
    )
    s.set_defaults(func=_cmd_validate)


def _add_run_parsers(sub: argparse._SubParsersAction, common: argparse.ArgumentParser) -> None:
    """``run``, ``plot`` and ``animate``."""
    s = sub.add_parser(
        parents=[common], name="run", help="simulate a scenario and write results/<name>/"
    )
    s.add_argument("scenario", metavar="SCENARIO", help="a registered name or a YAML path")
    s.add_argument("--out", help="output folder (default results/<name>)")
    s.add_argument(
        "--controller",
        default="mpc",
        choices=["mpc", "fl"],
        help="mpc: the paper's MPC; fl: saturated feedback linearisation",
    )
    s.add_argument("--no-plot", action="store_true", help="skip figure.png")
    s.add_argument("--quiet", action="store_true", help="no progress line")
    s.add_argument("--strict", action="store_true", help="exit 1 if metrics.json carries warnings")
    s.add_argument(
        "--set",
        action="append",
        metavar="PATH=VALUE",
        help="change one value by its dotted path (mpc.horizon=1, followers[0].pose=[1,0,0]); "
        "validated like the file, together with it (so it can mend a file refused by "
        "itself); repeatable",
    )
    s.set_defaults(func=_cmd_run)

    s = sub.add_parser(
        parents=[common], name="plot", help="draw the three panels of a results folder"
    )
    s.add_argument("results_dir", metavar="RESULTS_DIR")
    s.add_argument("--out", help="figure path; .png, .pdf or .svg (default RESULTS_DIR/figure.png)")
    s.add_argument(
        "--certificate",
        action="store_true",
        help="draw the stability certificate instead: J(k) against the theorem's bound, "
        "failed steps by cause (default RESULTS_DIR/certificate.png)",
    )
    s.set_defaults(func=_cmd_plot)

    s = sub.add_parser(
        parents=[common],
        name="animate",
        help="animate a results folder as a GIF (or MP4 with ffmpeg)",
    )
    s.add_argument("results_dir", metavar="RESULTS_DIR")
    s.add_argument("--out", help="output file (default RESULTS_DIR/animation.gif, or .mp4)")
    s.add_argument("--fps", type=float, default=10, help="frames per second (default 10)")
    s.add_argument(
        "--speedup",
        type=float,
        default=None,
        help="playback speed vs real time (default: the slowest that keeps the animation "
        "within 400 frames)",
    )
    s.add_argument("--trail", type=float, default=None, help="seconds of trail (default: all)")
    s.add_argument("--mp4", action="store_true", help="write an MP4 through ffmpeg")
    s.add_argument("--quiet", action="store_true", help="no progress line")
    s.set_defaults(func=_cmd_animate)


def _add_table_parsers(sub: argparse._SubParsersAction, common: argparse.ArgumentParser) -> None:
    """``robustness`` and ``paper``."""
    s = sub.add_parser(
        parents=[common],
        name="robustness",
        help="formation error under noise, delay and leader loss",
    )
    s.add_argument("scenario", metavar="SCENARIO", help="a registered name or a YAML path")
    s.add_argument("--out", help="output folder (default results/<name>/robustness)")
    s.add_argument(
        "--seed", type=_seed, default=0, help="seed of the disturbances (default 0), >= 0"
    )
    s.add_argument("--controller", default="mpc", choices=["mpc", "fl"])
    s.add_argument("--quiet", action="store_true", help="no progress lines")
    s.set_defaults(func=_cmd_robustness)

    s = sub.add_parser(
        parents=[common], name="paper", help="reproduce every simulation of the paper (figures 2-9)"
    )
    s.add_argument("--out", default="results/paper", help="output folder (default results/paper)")
    s.add_argument(
        "--no-baseline", action="store_true", help="skip the feedback-linearisation runs"
    )
    s.add_argument("--quiet", action="store_true", help="no progress lines")
    s.set_defaults(func=_cmd_paper)


def _add_optional_parsers(sub: argparse._SubParsersAction, common: argparse.ArgumentParser) -> None:
    """``sweep``, ``launch`` and ``node``: their modules register their own options."""
    from formation_mpc.apps.launch import add_launch_parsers
    from formation_mpc.apps.sweep import add_sweep_parser

    add_sweep_parser(sub, common)
    add_launch_parsers(sub, common)


def _error_lines(exc: BaseException) -> list[str]:
    """The ``error:`` lines of an exception (one per problem of a scenario)."""
    text = str(exc) or type(exc).__name__
    if isinstance(exc, ScenarioError):
        return [f"error: {line}" for line in text.splitlines()]
    if isinstance(exc, OSError) and not isinstance(exc, FormationMPCError):
        where = f"{exc.filename}: " if exc.filename else ""
        return [f"error: {where}{os_problem(exc)}"]
    return [f"error: {_short(text, 400)}"]


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``formation-mpc`` command; returns the exit status.

    0 done; 1 ran but did not succeed (a failed run, a file that could not be written, a
    figure that failed, ``--strict`` warnings); 2 refused (invalid scenario or arguments);
    130 interrupted (SIGINT or SIGTERM), with what finished written and marked interrupted.
    Run as the program (``argv`` None), an interrupted command ignores further signals
    while it exits, so a second Ctrl-C cannot turn the exit into a traceback.
    """
    try:  # the optional commands' parsers import their libraries (Dask, SciPy's stats)
        parser = build_parser()
        args = parser.parse_args(argv)
    except KeyboardInterrupt:
        print(STARTUP_INTERRUPTED, file=sys.stderr)
        return EXIT_INTERRUPTED
    out = getattr(args, "out", None)
    if isinstance(out, str) and not out.strip():
        # An empty --out fell back to the default folder (or, for sweep, the current one).
        print("error: --out: an empty name; give a path, or leave --out out", file=sys.stderr)
        return EXIT_USAGE
    logging.basicConfig(level=logging.INFO, format="%(message)s", stream=sys.stderr)
    if args.debug:  # and the details the library logs (a failed QP's inputs, ...)
        logging.getLogger("formation_mpc").setLevel(logging.DEBUG)
    with StopRequests() as stops, warnings.catch_warnings():
        if not args.debug:
            warnings.simplefilter("ignore", RuntimeWarning)
        code = _dispatch(args)
        stops.saving = True  # from here on a signal is only counted
        if stops.requested:
            code = EXIT_INTERRUPTED
        if code == EXIT_INTERRUPTED and argv is None:
            stops.ignore_further()
        return code


def _dispatch(args: argparse.Namespace) -> int:
    """Run the subcommand; every error it can meet becomes a message and an exit status."""
    try:
        return int(args.func(args))
    except BrokenPipeError:  # stdout closed early (``| head``): stop without a word
        with contextlib.suppress(OSError):
            devnull = os.open(os.devnull, os.O_WRONLY)
            os.dup2(devnull, sys.stdout.fileno())
        return EXIT_FAILED
    except KeyboardInterrupt as exc:
        detail = str(exc)
        print(f"interrupted: {detail}" if detail else "interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except (ScenarioError, ConfigurationError, FileNotFoundError, ValueError, TypeError) as exc:
        _traceback_if(args.debug)
        for line in _error_lines(exc):
            print(line, file=sys.stderr)
        return EXIT_USAGE
    except (FormationMPCError, OSError, RuntimeError, MemoryError, RecursionError) as exc:
        _traceback_if(args.debug)
        code = EXIT_USAGE if _is_refusal(exc) else EXIT_FAILED
        for line in _error_lines(exc):
            print(line, file=sys.stderr)
        return code
    except Exception as exc:
        _traceback_if(args.debug)
        hint = "" if args.debug else "; rerun with --debug for the traceback"
        print(
            f"error: internal error ({type(exc).__name__}: {_short(str(exc))}){hint}",
            file=sys.stderr,
        )
        return EXIT_FAILED


def _traceback_if(debug: bool) -> None:
    """With ``--debug``, the traceback of the error being handled (its exit status stays)."""
    if debug:
        traceback.print_exc(file=sys.stderr)


def _short(text: str, limit: int = 200) -> str:
    """``text`` on one line, cut to ``limit`` characters."""
    flat = " ".join(text.split())
    return flat if len(flat) <= limit else flat[: limit - 3] + "..."


def _is_refusal(exc: BaseException) -> bool:
    """Errors that refuse the command as given (exit 2) rather than fail while it runs."""
    from formation_mpc.core.errors import MissingExtraError, ResultsError, UsageError

    return isinstance(exc, ResultsError | MissingExtraError | UsageError)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
