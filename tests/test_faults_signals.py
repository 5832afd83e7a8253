"""Signals at each phase of a run, on a real process: the folder ends complete, or untouched.

The child is ``formation-mpc run`` with one function slowed (and a marker file written when
it is reached), so the test can signal it at a known phase: while the solver is built,
during the closed loop, while a result file is written, while the figure is drawn. SIGTERM
is handled as SIGINT; a second signal waits for the write in progress. Every wait is bounded
and every child is killed by its pid in ``finally``.
"""

from __future__ import annotations

import json
import os
import select
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from formation_mpc.cli import main

ROOT = Path(__file__).resolve().parents[1]
FIG2 = ROOT / "src/formation_mpc/scenarios/data/paper-fig2.yaml"
WAIT = 60.0  # longest wait for a phase or an exit (s)

pytestmark = pytest.mark.slow

#: Child program: slow down one phase, write MARKER when it is reached, then run the CLI.
DRIVER = textwrap.dedent(
    """
    import sys, time
    from pathlib import Path
    phase, marker = sys.argv[1], Path(sys.argv[2])
    argv = sys.argv[3:]

    def reached():
        marker.touch()

    if phase == "build":
        from formation_mpc.apps import run as app
        real_build = app._build
        def build(*a, **k):
            reached(); time.sleep(30); return real_build(*a, **k)
        app._build = build
    elif phase in ("loop", "fast-loop"):  # the control loop, slowed down or at full speed
        from formation_mpc.mpc import FormationMPC
        real_step = FormationMPC.step
        pause = 0.05 if phase == "loop" else 0.0
        calls = [0]
        def step(self, *a, **k):
            calls[0] += 1
            if calls[0] == 5:
                reached()
            time.sleep(pause)
            return real_step(self, *a, **k)
        FormationMPC.step = step
    elif phase in ("write", "kill-write"):
        real_write = Path.write_bytes
        def write_bytes(self, data):
            if self.name.startswith(".trajectory.csv."):
                reached(); time.sleep(1.5 if phase == "write" else 30)
            return real_write(self, data)
        Path.write_bytes = write_bytes
    elif phase == "figure":
        from formation_mpc.apps import run as app
        real_plot = app.plot_result
        def plot(*a, **k):
            reached(); time.sleep(30); return real_plot(*a, **k)
        app.plot_result = plot
    from formation_mpc.cli import main
    sys.argv = ["formation-mpc", *argv]
    sys.exit(main())
    """
)


@pytest.fixture
def short(tmp_path: Path) -> Path:
    path = tmp_path / "short.yaml"
    path.write_text(FIG2.read_text().replace("duration: 40.0", "duration: 4.0"))
    return path


def _start(phase: str, marker: Path, *argv: str) -> subprocess.Popen[str]:
    return subprocess.Popen(
        [sys.executable, "-c", DRIVER, phase, str(marker), *argv],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env={**os.environ, "MPLBACKEND": "Agg", "PYTHONUNBUFFERED": "1"},
    )


def _wait_for(marker: Path, proc: subprocess.Popen[str]) -> None:
    deadline = time.monotonic() + WAIT
    while not marker.exists():
        if proc.poll() is not None:
            raise AssertionError(f"child ended early: {proc.communicate()}")
        if time.monotonic() > deadline:
            raise AssertionError("phase never reached")
        time.sleep(0.02)


def _signal_at(phase: str, signals: list[int], short: Path, out: Path, *extra: str):
    """Run the child to ``phase``, send ``signals``; its exit code, stdout and stderr."""
    marker = out.parent / f"{out.name}.reached"
    proc = _start(phase, marker, "run", str(short), "--out", str(out), "--quiet", *extra)
    try:
        _wait_for(marker, proc)
        for sig in signals:
            proc.send_signal(sig)
            time.sleep(0.05)
        stdout, stderr = proc.communicate(timeout=WAIT)
        return proc.returncode, stdout, stderr
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=10)


def _complete_and_interrupted(out: Path) -> dict:
    names = sorted(p.name for p in out.iterdir())
    assert names[:3] == ["metrics.json", "scenario.yaml", "trajectory.csv"], names
    assert not list(out.glob(".*")), list(out.glob(".*"))
    m = json.loads((out / "metrics.json").read_text())
    assert m["status"] == "interrupted" and m["reason"]
    return m


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_signal_while_the_solver_is_built_leaves_the_old_folder(sig, short, tmp_path):
    out = tmp_path / "r"
    out.mkdir()
    (out / "metrics.json").write_text("{}")  # a previous run's file, kept untouched
    code, _, err = _signal_at("build", [sig], short, out)
    assert code == 130
    assert "nothing written" in err and "Traceback" not in err
    assert sorted(p.name for p in out.iterdir()) == ["metrics.json"]
    assert (out / "metrics.json").read_text() == "{}"


@pytest.mark.parametrize(
    "signals",
    [[signal.SIGTERM], [signal.SIGINT, signal.SIGINT], [signal.SIGTERM, signal.SIGINT]],
    ids=["term", "int-int", "term-int"],
)
def test_signal_during_the_loop(signals, short, tmp_path):
    out = tmp_path / "r"
    code, _, err = _signal_at("loop", signals, short, out)
    assert code == 130 and "Traceback" not in err
    m = _complete_and_interrupted(out)
    assert "t = " in m["reason"]
    # the first signal names the stop; no figure, and the folder says so
    by = "SIGTERM" if signals[0] == signal.SIGTERM else "the user (SIGINT)"
    assert m["reason"].startswith(f"interrupted by {by} at t = "), m["reason"]
    assert not (out / "figure.png").exists()
    assert m["figure_error"].startswith("not drawn: the run was interrupted; `formation-mpc plot")


@pytest.mark.parametrize(
    "signals", [[signal.SIGTERM], [signal.SIGINT, signal.SIGINT]], ids=["term", "int-int"]
)
def test_signal_while_writing_waits_for_the_write(signals, short, tmp_path):
    out = tmp_path / "r"
    code, _, err = _signal_at("write", signals, short, out)
    assert code == 130 and "Traceback" not in err
    m = _complete_and_interrupted(out)
    assert "while the results were written" in m["reason"]
    assert not (out / "figure.png").exists()


def test_signal_while_drawing(short, tmp_path):
    out = tmp_path / "r"
    code, _, err = _signal_at("figure", [signal.SIGTERM, signal.SIGINT], short, out)
    assert code == 130 and "Traceback" not in err
    m = _complete_and_interrupted(out)
    assert "figure" in m["figure_error"]
    assert not (out / "figure.png").exists()


def test_sigkill_while_writing_leaves_a_temporary_the_next_run_removes(short, tmp_path):
    out = tmp_path / "r"
    marker = tmp_path / "reached"
    proc = _start("kill-write", marker, "run", str(short), "--out", str(out), "--quiet")
    try:
        _wait_for(marker, proc)
        proc.kill()
        proc.wait(timeout=WAIT)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert list(out.glob(".trajectory.csv.*"))  # what SIGKILL leaves
    assert main(["run", str(short), "--out", str(out), "--quiet", "--no-plot"]) == 0
    assert sorted(p.name for p in out.iterdir()) == [
        "metrics.json",
        "scenario.yaml",
        "trajectory.csv",
    ]


def test_two_runs_into_one_folder(tmp_path):
    # 100 steps of 0.05 s: the first run holds the folder for about 5 s after the marker,
    # time enough for a second interpreter to start and reach the lock (with the 20 steps
    # of ``short`` the first run sometimes ended first on a busy machine).
    first_file = tmp_path / "first.yaml"
    first_file.write_text(FIG2.read_text().replace("duration: 40.0", "duration: 20.0"))
    short = first_file
    out = tmp_path / "r"
    marker = tmp_path / "reached"
    first = _start("loop", marker, "run", str(short), "--out", str(out), "--quiet")
    try:
        _wait_for(marker, first)
        other = tmp_path / "other.yaml"
        other.write_text(short.read_text().replace("name: paper-fig2", "name: other"))
        second = subprocess.run(
            [sys.executable, "-m", "formation_mpc", "run", str(other), "--out", str(out)],
            capture_output=True,
            text=True,
            timeout=WAIT,
        )
        assert second.returncode == 1
        assert f"pid {first.pid}" in second.stderr and str(out) in second.stderr
        assert "Traceback" not in second.stderr
        _, err = first.communicate(timeout=WAIT)
        assert first.returncode == 0, err
    finally:
        if first.poll() is None:
            first.kill()
            first.wait(timeout=10)
    m = json.loads((out / "metrics.json").read_text())
    assert m["scenario"] == "paper-fig2"
    assert "name: paper-fig2" in (out / "scenario.yaml").read_text()


def _first_line(proc: subprocess.Popen[str]) -> str:
    """The child's first line on stdout, waited for at most WAIT seconds."""
    assert proc.stdout is not None
    ready, _, _ = select.select([proc.stdout], [], [], WAIT)
    assert ready, "no line in time"
    return proc.stdout.readline()


@pytest.mark.parametrize("command", ["robustness", "paper"])
def test_robustness_and_paper_keep_what_finished(command, tmp_path):
    out = tmp_path / "r"
    if command == "robustness":
        argv = ["robustness", "paper-fig2", "--out", str(out)]
        summary = out / "robustness.md"
    else:
        argv = ["paper", "--out", str(out), "--quiet", "--no-baseline"]
        summary = out / "summary.md"
    proc = _start("none", tmp_path / "unused", *argv)
    try:
        assert "paper-fig2 [" in _first_line(proc)  # one case or run has finished
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=WAIT)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=10)
    assert proc.returncode == 130, err
    assert "Traceback" not in err and "finished" in err
    text = summary.read_text()
    assert "**Interrupted**" in text
    first_row = "| clean |" if command == "robustness" else "| paper-fig2 | mpc | completed"
    assert first_row in text


def test_a_third_signal_stops_at_once_leaving_no_half_file(short, tmp_path):
    out = tmp_path / "r"
    code, _, err = _signal_at(
        "kill-write", [signal.SIGTERM, signal.SIGINT, signal.SIGINT], short, out
    )
    assert code == 130 and "Traceback" not in err
    assert not list(out.glob(".*"))  # the write in progress was abandoned whole
    assert not (out / "trajectory.csv").exists() and not (out / "metrics.json").exists()


@pytest.mark.parametrize("delay", [0.0, 0.13, 0.31])
def test_a_signal_at_any_moment_of_a_fast_loop_keeps_a_readable_run(delay, tmp_path):
    from formation_mpc.results.files import load_result

    long = tmp_path / "long.yaml"
    long.write_text(FIG2.read_text().replace("duration: 40.0", "duration: 4000.0"))
    out = tmp_path / "r"
    marker = tmp_path / "reached"
    proc = _start("fast-loop", marker, "run", str(long), "--out", str(out), "--quiet")
    try:
        _wait_for(marker, proc)
        time.sleep(delay)
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=WAIT)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=10)
    assert proc.returncode == 130 and "Traceback" not in err, err
    _complete_and_interrupted(out)
    run = load_result(out)
    assert run.status == "interrupted" and len(run.times) == len(run.commands) + 1


def test_a_third_signal_is_named_too():
    from formation_mpc.sim.log import RunLog

    # the third signal raises KeyboardInterrupt("SIGTERM x3"): still SIGTERM, not "the user"
    for text, by in (("SIGTERM x3", "SIGTERM"), ("SIGINT", "the user (SIGINT)"), ("", "the user")):
        log = RunLog(0.2)
        log.stopped(KeyboardInterrupt(text), 1.0)
        assert log.reason == f"interrupted by {by} at t = 1.000 s"


def test_a_stop_that_lands_while_the_record_is_built_keeps_the_run(monkeypatch):
    # A launch's plant raises a first signal where it lands; one arriving as the loop ended
    # escaped from building the record, and the whole run was lost.
    from formation_mpc.scenarios import load_scenario
    from formation_mpc.scenarios.simulation import simulate
    from formation_mpc.sim import loop

    real = loop.record_run
    calls = []

    def interrupted_once(*args, **kwargs):
        calls.append(1)
        if len(calls) == 1:
            raise KeyboardInterrupt("SIGTERM")
        return real(*args, **kwargs)

    monkeypatch.setattr(loop, "record_run", interrupted_once)
    sc = load_scenario("paper-fig2").replace({"duration": 1.0})
    res = simulate(sc, "fl")
    # every step kept, and the stop not swallowed: the run says it was interrupted
    assert len(calls) == 2 and len(res.commands) == 5
    assert res.status == "interrupted" and res.reason.startswith("interrupted by SIGTERM")


def test_a_third_signal_while_the_record_is_built_still_stops_at_once(monkeypatch):
    from formation_mpc.scenarios import load_scenario
    from formation_mpc.scenarios.simulation import simulate
    from formation_mpc.sim import loop

    def forced(*args, **kwargs):
        raise KeyboardInterrupt("SIGINT x3")

    monkeypatch.setattr(loop, "record_run", forced)
    sc = load_scenario("paper-fig2").replace({"duration": 0.4})
    with pytest.raises(KeyboardInterrupt, match="SIGINT x3"):
        simulate(sc, "fl")
