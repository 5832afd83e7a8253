"""Run one scenario: build its objects, close the loop, write its results folder.

What a stopped command keeps: SIGINT (Ctrl-C) and SIGTERM are one stop request
(:class:`StopRequests`). The first one during the closed loop ends the loop, which returns
what it computed; from then on (and whenever the results are being written) further signals
wait for the write in progress, so the folder always ends complete: ``trajectory.csv``,
``scenario.yaml`` and ``metrics.json`` with ``status: interrupted`` and the reason. A
signal while the figure is drawn leaves the figure out and says so in ``metrics.json``.

The results folder is held by one run at a time, checked at the door (see
:func:`formation_mpc.results.files.results_folder`); the files of its previous run are
removed when this run starts writing, so they never mix.
"""

from __future__ import annotations

import contextlib
import shutil
import signal
import sys
import tempfile
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from types import FrameType
from typing import Any

from formation_mpc.core.errors import FormationMPCError, OutputError
from formation_mpc.core.signals import CaughtSignals
from formation_mpc.plots.figure import plot_result
from formation_mpc.results.certificate import certificate_line
from formation_mpc.results.files import (
    ResultsFolder,
    expected_run_bytes,
    results_folder,
    write_metrics,
    write_run,
)
from formation_mpc.results.record import SimResult
from formation_mpc.results.warnings import CHATTER_LIMIT, rate_text
from formation_mpc.scenarios import Scenario
from formation_mpc.scenarios.building import build_controller, build_team_controller
from formation_mpc.scenarios.simulation import simulate
from formation_mpc.sim.loop import run_steps

__all__ = [
    "LONG_RUN_STEPS",
    "Progress",
    "StopRequests",
    "controller_label",
    "progress_printer",
    "run_estimate",
    "run_one",
    "stop_reason",
    "summary_line",
]

#: ``progress(k, n)``: called after step ``k`` of ``n``.
Progress = Callable[[int, int], None]

#: Runs of more steps than this get a note on their length before they start.
LONG_RUN_STEPS = 10_000
#: Seconds between two progress lines when stderr is not a terminal.
_PLAIN_EVERY = 10.0
#: Followers named one by one in the summary line; larger teams are summarised.
_NAMED_FOLLOWERS = 4


class StopRequests(CaughtSignals):
    """SIGINT and SIGTERM as one stop request, that never cuts a step or a write short.

    Used as a context manager around a command's work (in the main thread; elsewhere it
    does nothing). The first signal raises :class:`KeyboardInterrupt` where the program is
    (while a solver is built, say: nothing is lost) unless :attr:`saving` is set, as it is
    during the closed loop and while results are written: then it is only counted, the
    loop stops at the end of the step (:meth:`checkpoint`, called after each step, raises
    there, so the loop keeps every whole step), and the command checks :attr:`requested`
    once the write is done. A second signal is only counted. A third raises
    :class:`KeyboardInterrupt` wherever the program is (an atomic write in progress is
    abandoned whole), so a command that hangs can still be stopped.

    Attributes:
        signals: The signals received, first first.
        saving: Set while a loop runs or results are written (signals are only counted).
    """

    def __init__(self) -> None:
        super().__init__()
        self.saving = False
        self._told = False
        self._raised = False

    @staticmethod
    def active() -> StopRequests:
        """The stop requests whose handler is installed (a command's), else new ones.

        A run inside a command (``paper`` runs many) shares the command's requests, so a
        signal between two runs is seen by both and never falls to Python's default.
        """
        owner = getattr(signal.getsignal(signal.SIGINT), "__self__", None)
        return owner if isinstance(owner, StopRequests) else StopRequests()

    def checkpoint(self, k: int = 0, n: int = -1) -> None:
        """After step ``k`` of ``n``: raise :class:`KeyboardInterrupt` if a stop was asked.

        Raises once, and not after the last step (the run is then complete).
        """
        if self.signals and not self._raised and k != n:
            self._raised = True
            raise KeyboardInterrupt(self.signal_name)

    def ignore_further(self) -> None:
        """Ignore SIGINT and SIGTERM from now on, even after the block (a program exiting)."""
        if threading.current_thread() is threading.main_thread():
            for sig in (signal.SIGINT, signal.SIGTERM):
                signal.signal(sig, signal.SIG_IGN)
        self._previous.clear()

    def _on_signal(self, signum: int, _frame: FrameType | None) -> None:
        super()._on_signal(signum, _frame)  # counts it; the third raises
        if self.saving or len(self.signals) > 1:
            if not self._told:
                self._told = True
                print(
                    "stopping: writing what was computed first (signal twice more to stop at "
                    "once; no file is left half-written, but some may be missing)",
                    file=sys.stderr,
                )
            return
        raise KeyboardInterrupt(signal.Signals(signum).name)

    @contextlib.contextmanager
    def writing(self) -> Iterator[None]:
        """A block during which signals are counted, not raised."""
        before, self.saving = self.saving, True
        try:
            yield
        finally:
            self.saving = before


def stop_reason(exc: KeyboardInterrupt, stops: StopRequests) -> str:
    """Why a command stopped, for its summary: ``stopped by SIGTERM`` or the message."""
    text = str(exc)
    if not text or text == stops.signal_name:
        return f"stopped by {stops.signal_name or 'an interrupt'}"
    return text


def controller_label(scenario: Scenario, controller: str) -> str:
    """The name the run records for ``controller`` (``team-mpc`` for a team's MPC)."""
    return "team-mpc" if scenario.is_team and controller == "mpc" else controller


def progress_printer(label: str, enabled: bool) -> Progress | None:
    """A ``progress(k, n)`` callback showing ``label``'s steps and the time left, or None.

    On a terminal the line is drawn with ``rich`` when it is installed (else redrawn in
    place); otherwise a plain line is printed every few seconds and at the end.
    """
    if not enabled:
        return None
    if sys.stderr.isatty():
        return _terminal_progress(label)
    return _plain_progress(label)


class _Pace:
    """The time left, from the pace since the first step reported.

    The first step pays for what runs once (a team's worker processes starting, caches
    warming), so the pace is taken from it on: no estimate before a second step is done.
    """

    def __init__(self) -> None:
        self._first: tuple[float, int] | None = None

    def left(self, k: int, n: int) -> str:
        """``, about 1 min 20 s left``, or ``""`` while there is no pace yet."""
        now = time.monotonic()
        if self._first is None:
            if k >= 1:
                self._first = (now, k)
            return ""
        t0, k0 = self._first
        if k <= k0:
            return ""
        rest = (now - t0) / (k - k0) * (n - k)
        minutes, seconds = divmod(int(rest), 60)
        return f", about {minutes} min {seconds} s left" if minutes else f", about {seconds} s left"


def _plain_progress(label: str) -> Progress:
    start = time.monotonic()
    last = [start]
    pace = _Pace()

    def show(k: int, n: int) -> None:
        now = time.monotonic()
        left = "" if k == n else pace.left(k, n)
        if k == n or now - last[0] >= _PLAIN_EVERY:
            last[0] = now
            print(f"{label}: step {k}/{n}{left}", file=sys.stderr, flush=True)

    return show


def _terminal_progress(label: str) -> Progress:
    try:
        from rich.console import Console
        from rich.markup import escape
        from rich.progress import BarColumn, MofNCompleteColumn, TimeRemainingColumn
        from rich.progress import Progress as RichProgress
    except ImportError:  # rich is optional: redraw one plain line
        return _redrawn_progress(label)
    bar = RichProgress(
        escape(f"{label}:"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeRemainingColumn(),
        console=Console(stderr=True),
        auto_refresh=False,
        transient=False,
    )
    return _RichLine(bar, bar.add_task(label, total=None))


class _RichLine:
    """A ``progress(k, n)`` callback drawing a ``rich`` bar; :meth:`close` ends it."""

    def __init__(self, bar: Any, task: Any) -> None:
        self._bar, self._task = bar, task
        self._last = 0.0
        self._started = False

    def __call__(self, k: int, n: int) -> None:
        now = time.monotonic()
        if not self._started:
            self._started = True
            self._bar.start()
        self._bar.update(self._task, completed=k, total=n)
        if k == n or now - self._last > 0.2:
            self._last = now
            self._bar.refresh()
        if k == n:
            self.close()

    def close(self) -> None:
        """Stop drawing (the cursor comes back), also for a run cut short."""
        if self._started:
            self._started = False
            self._bar.stop()


def _redrawn_progress(label: str) -> Progress:
    last = [0.0]
    pace = _Pace()

    def show(k: int, n: int) -> None:
        now = time.monotonic()
        left = "" if k == n else pace.left(k, n)
        if k == n or now - last[0] > 0.2:
            last[0] = now
            sys.stderr.write(f"\r{label}: step {k}/{n}{left}\033[K")
            if k == n:
                sys.stderr.write("\n")
            sys.stderr.flush()

    return show


def _expected_bytes(scenario: Scenario) -> int:
    """Room a run's folder needs: steps x columns (poses, commands, states, diagnostics)."""
    n_steps = run_steps(scenario.duration, scenario.mpc.step)
    nf = len(scenario.follower_names)
    return expected_run_bytes(n_steps, 1 + 5 * (nf + 1) + 3 * nf + 12)


def run_estimate(scenario: Scenario) -> tuple[int, float, float, int]:
    """A rough size of the run: steps, seconds (fast and slow guesses), bytes on disk.

    The time assumes 1 to 5 ms per follower and step (the paper's problems on one core);
    larger horizons and more iterations are slower.
    """
    n_steps = run_steps(scenario.duration, scenario.mpc.step)
    work = n_steps * len(scenario.follower_names) * max(scenario.mpc.intervals / 10, 1.0)
    return n_steps, work * 0.001, work * 0.005, _expected_bytes(scenario)


def _build(scenario: Scenario, controller: str) -> Any:
    """The controller object the run drives (its CasADi solver built here)."""
    if scenario.is_team:
        return build_team_controller(scenario, controller)
    return build_controller(scenario, controller)


def run_one(
    scenario: Scenario,
    controller: str,
    out_dir: Path,
    *,
    plot: bool,
    progress: bool,
    compare: SimResult | None = None,
    stops: StopRequests | None = None,
) -> tuple[SimResult, dict[str, Any]]:
    """Simulate one scenario with one controller and write its results folder.

    Args:
        scenario: The scenario.
        controller: ``"mpc"`` or ``"fl"``.
        out_dir: The results folder (checked and locked before the run starts).
        plot: Also draw ``figure.png``; if that fails, ``metrics.json`` says why in
            ``figure_error`` (the run's ``status`` is that of the simulation).
        progress: Show the steps and the time left on stderr.
        compare: A run drawn beside this one in the figure.
        stops: The command's stop requests (default: this run's own).

    Returns:
        The run's record and its metrics (as written to ``metrics.json``).

    Raises:
        OutputError: If the folder cannot take the run (at the door) or a write fails.
        KeyboardInterrupt: If stopped before the first step (nothing is written).
    """
    if (Path(out_dir) / "study.json").exists():
        raise OutputError(
            str(out_dir), "holds a study's results (study.json); choose another --out"
        )
    with contextlib.ExitStack() as stack:
        folder = stack.enter_context(results_folder(out_dir, _expected_bytes(scenario)))
        stops = stack.enter_context(StopRequests.active() if stops is None else stops)
        return _run_in(folder, scenario, controller, plot, progress, compare, stops)
    raise AssertionError("unreachable")  # pragma: no cover


def _run_in(
    folder: ResultsFolder,
    scenario: Scenario,
    controller: str,
    plot: bool,
    progress: bool,
    compare: SimResult | None,
    stops: StopRequests,
) -> tuple[SimResult, dict[str, Any]]:
    """The body of :func:`run_one` once the folder is held."""
    label = f"{scenario.name} [{controller_label(scenario, controller)}]"
    show = progress_printer(label, progress)

    def step_done(k: int, n: int) -> None:
        if show is not None:
            show(k, n)
        stops.checkpoint(k, n)  # a stop asked during the step ends the loop here

    try:
        ctrl = _build(scenario, controller)
    except KeyboardInterrupt:
        msg = f"{label}: stopped before the first step; nothing written"
        raise KeyboardInterrupt(msg) from None
    with stops.writing():  # from here on a signal waits for the step, then the files
        try:
            result = simulate(scenario, ctrl, progress=step_done)
        finally:
            close = getattr(show, "close", None)
            if close is not None:
                close()
        folder.clear_previous()
        try:
            metrics = write_run(result, folder.path, scenario.to_yaml())
        except OutputError as exc:
            raise _saved_elsewhere(exc, result, scenario) from exc
        if stops.requested and result.status == "completed":
            metrics["status"] = "interrupted"
            metrics["reason"] = (
                f"interrupted by {stops.signal_name} while the results were written "
                "(the run itself had completed)"
            )
            write_metrics(folder.path, metrics)
    if plot and not stops.requested:
        _draw(result, folder.path, metrics, compare, stops)
    elif plot:  # a stop asked for: no figure drawn, and the folder says so
        metrics["figure_error"] = (
            f"not drawn: the run was interrupted; `formation-mpc plot {folder.path}` draws it"
        )
        with stops.writing():
            write_metrics(folder.path, metrics)
    return result, metrics


def _saved_elsewhere(exc: OutputError, result: SimResult, scenario: Scenario) -> OutputError:
    """The run's files written to a new temporary folder when its own folder failed a write.

    A write that fails after the run (a full disk, a file in the way) would otherwise lose
    all it computed. Returns the error to raise: the first one, saying where the files are
    now, or that they could not be saved there either.
    """
    spare: Path | None = None
    try:
        spare = Path(tempfile.mkdtemp(prefix=f"formation-mpc-{scenario.name}-"))
        write_run(result, spare, scenario.to_yaml())
    except (OSError, FormationMPCError) as again:
        if spare is not None:
            shutil.rmtree(spare, ignore_errors=True)
        return OutputError(exc.path, f"{exc.problem} (nor could they be saved elsewhere: {again})")
    return OutputError(exc.path, f"{exc.problem}; the run's files are in {spare}/ instead")


def _draw(
    result: SimResult,
    out: Path,
    metrics: dict[str, Any],
    compare: SimResult | None,
    stops: StopRequests,
) -> None:
    """Draw ``figure.png``; a failure or a stop goes to ``metrics.json`` (``figure_error``)."""
    path = out / "figure.png"
    try:
        plot_result(result, path=path, compare=compare)
        return
    except KeyboardInterrupt:
        metrics["figure_error"] = "interrupted before the figure was written"
        if metrics["status"] == "completed":
            metrics["status"] = "interrupted"
            metrics["reason"] = f"interrupted by {stops.signal_name} while the figure was drawn"
    except OutputError as exc:
        metrics["figure_error"] = exc.problem if exc.path == str(path) else str(exc)
    except (FormationMPCError, OSError, ValueError, ArithmeticError, RuntimeError) as exc:
        metrics["figure_error"] = f"{type(exc).__name__}: {exc}"
    with stops.writing():
        write_metrics(out, metrics)


def summary_line(metrics: dict[str, Any]) -> str:
    """One short line for a run: status, settling, final errors, the median solve, chatter.

    Where the feasibility check warned, it says whether the formation came back after each
    warned span in time (a late one is among the warnings).

    Up to four followers are named one by one; a larger team is summarised by counts and
    its worst followers (the detail is in ``metrics.json``).
    """
    parts = [f"{metrics['scenario']} [{metrics['controller']}]: {metrics['status']}"]
    followers: dict[str, Any] = metrics["followers"]
    if len(followers) <= _NAMED_FOLLOWERS:
        for name, f in followers.items():
            st = f["settling_time"]
            fe = max(f["final_error"].values())
            parts.append(
                f"{name}: settled {'never' if st is None else f'at {st:.1f} s'}, final |z| {fe:.2e}"
            )
    else:
        parts.append(_team_summary(followers))
    if "solve_ms" in metrics:
        parts.append(f"solve {metrics['solve_ms']['median']:.2f} ms median")
    if (chatter := _chatter_part(metrics)) is not None:
        parts.append(chatter)
    if (closest := _closest_part(metrics)) is not None:
        parts.append(closest)
    if (recovered := _recovery_part(metrics.get("recovery"))) is not None:
        parts.append(recovered)
    if certified := certificate_line(metrics.get("certificate")):
        parts.append(certified)
    parts += [f"WARNING {w['message']}" for w in metrics.get("warnings", ())]
    return "; ".join(parts)


def _closest_part(metrics: dict[str, Any]) -> str | None:
    """``closest robots 0.320 m (f1-f2), obstacle edge 0.170 m (f3)``, or None (no such run)."""
    closest = metrics.get("closest") or {}
    parts = []
    if (robots := closest.get("robots")) is not None:
        pair = f" ({'-'.join(robots['pair'])})" if robots.get("pair") else ""
        parts.append(f"closest robots {robots['distance']:.3f} m{pair}")
    if (edge := closest.get("obstacle")) is not None:
        parts.append(f"obstacle edge {edge['distance']:.3f} m ({edge['robot']})")
    return ", ".join(parts) if parts else None


def _chatter_part(metrics: dict[str, Any]) -> str | None:
    """``chatter 0``, or the worst robot's measure up to the warning's limit.

    Above :data:`~formation_mpc.results.warnings.CHATTER_LIMIT` the run's ``chatter``
    warning says it, so the line does not repeat it.
    """
    per_robot: dict[str, float] = metrics.get("chatter") or {}
    if not per_robot:
        return None
    worst = max(per_robot, key=lambda n: per_robot[n])
    if per_robot[worst] <= 0:
        return "chatter 0"
    if per_robot[worst] > CHATTER_LIMIT:
        return None
    return f"chatter {rate_text(per_robot[worst])} steps/min ({worst})"


def _recovery_part(summary: dict[str, Any] | None) -> str | None:
    """How the formation came back after the warned spans (a late return is a warning).

    ``back within 15 s after 2 warned spans (worst 6.9 s)``, ``back within 15 s after 1 of
    2 warned spans (3.9 s); 1 not judged: too short``, or ``recovery not judged: 2 warned
    spans, too short`` where the run can tell of none.
    """
    if not summary:
        return None
    entries = summary["spans"]
    spans, judged = len(entries), summary["judged"]
    reasons = sorted({str(x.get("reason", "")) for x in entries if x["recovered"] is None})
    why = ", ".join(r for r in reasons if r)
    if summary["recovered"] is None:
        return f"recovery not judged: {spans} warned span{_plural(spans)}, {why}"
    if summary["recovered"] is not True:
        return None
    within = f"{summary['within_s']:g}"
    worst = f"{summary['worst_after']:.1f} s"
    if judged == spans:
        worst = f"worst {worst}" if spans > 1 else worst
        return f"back within {within} s after {spans} warned span{_plural(spans)} ({worst})"
    return (
        f"back within {within} s after {judged} of {spans} warned spans "
        f"({'worst ' if judged > 1 else ''}{worst}); {spans - judged} not judged: {why}"
    )


def _plural(n: int) -> str:
    return "" if n == 1 else "s"


def _team_summary(followers: dict[str, Any]) -> str:
    """``12 followers: 10 settled (last at 8.2 s), 2 never; worst final |z| f7 3.1e-02, ...``."""
    times = {n: f["settling_time"] for n, f in followers.items()}
    settled = [t for t in times.values() if t is not None]
    never = len(times) - len(settled)
    worst = sorted(
        ((max(f["final_error"].values(), default=0.0), n) for n, f in followers.items()),
        reverse=True,
    )[:3]
    text = f"{len(followers)} followers: {len(settled)} settled"
    if settled:
        text += f" (last at {max(settled):.1f} s)"
    if never:
        text += f", {never} never"
    return text + "; worst final |z| " + ", ".join(f"{n} {e:.2e}" for e, n in worst)
