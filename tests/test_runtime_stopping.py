"""A launch stopped by a signal, a node that fails, options and folders checked at the door."""

from __future__ import annotations

import json
import os
import select
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytest.importorskip("zenoh")

from formation_mpc.cli import main
from formation_mpc.core.errors import ConfigurationError, OutputError
from formation_mpc.results.files import results_folder
from formation_mpc.results.record import read_trajectory
from formation_mpc.runtime import Transport
from formation_mpc.runtime.launch import Fault, launch
from formation_mpc.runtime.mailbox import Mailbox
from formation_mpc.runtime.messages import CLOCK
from formation_mpc.runtime.options import NodeOptions, endpoint_problem
from formation_mpc.scenarios import load_scenario

#: Bound on every wait for a launch (the machine may be busy).
TIMEOUT_S = 180.0


def _free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


def _wedge(tmp_path: Path, n: int = 3, duration: float = 20.0) -> Path:
    scenario = load_scenario("team-wedge-10").replace({"pattern.n": n, "duration": duration})
    path = tmp_path / "wedge.yaml"
    path.write_text(scenario.to_yaml())
    return path


def _end(proc: subprocess.Popen[bytes]) -> None:
    """End a launcher still running, and its process group, by its pid."""
    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(10)


@pytest.mark.slow
def test_ctrl_c_to_the_process_group_writes_what_ran_marked_interrupted(tmp_path):
    # Ctrl-C in a terminal sends SIGINT to every process of the group at once: the plant
    # stops its loop and hands the run over, the recorder still waits for it and writes the
    # folder, every node writes its statistics, and the launcher writes nodes.json.
    endpoint = f"tcp/127.0.0.1:{_free_port()}"
    tap = Transport(listen=[endpoint])
    mail = Mailbox()
    tap.subscribe("/clock", CLOCK, mail.receiver("clock", "plant"))
    out = tmp_path / "lt"
    cmd = [sys.executable, "-m", "formation_mpc.cli", "launch", str(_wedge(tmp_path))]
    cmd += ["--clock", "real", "--out", str(out), "--no-plot", "--connect", endpoint]
    proc = subprocess.Popen(
        cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, start_new_session=True
    )
    try:

        def running() -> bool:
            letter = mail.get("clock", "plant")
            return letter is not None and letter.value.t >= 2.0

        assert mail.wait(running, TIMEOUT_S), "the run did not reach t = 2 s"
        os.killpg(proc.pid, signal.SIGINT)
        stdout, stderr = proc.communicate(timeout=TIMEOUT_S)
    finally:
        _end(proc)
        mail.close()
        tap.close()
    assert proc.returncode == 130, stderr.decode()
    assert b"interrupted: SIGINT" in stderr
    assert b"[launch, real clock]: interrupted: stopped by SIGINT" in stdout
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["status"] == "interrupted"
    assert "interrupted" in metrics["reason"] and "t = " in metrics["reason"]
    t = [float(x) for x in read_trajectory(out / "trajectory.csv")["t"]]
    assert 2.0 <= t[-1] < 20.0
    assert (out / "scenario.yaml").is_file() and (out / "topics.json").is_file()
    nodes = json.loads((out / "nodes.json").read_text())["nodes"]
    assert set(nodes) == {"plant", "recorder", "leader", "f1", "f2", "f3"}
    assert all("ended" not in entries[-1] for entries in nodes.values())  # all have stats
    assert nodes["plant"][-1]["status"] == "interrupted"
    assert nodes["recorder"][-1]["status"] == "interrupted"


@pytest.mark.slow
def test_a_stop_request_has_the_plant_hand_over_before_the_rest_end(tmp_path):
    # The launcher's own stop (SIGTERM to it alone, as `kill PID` sends): the plant is
    # stopped first, the recorder writes the folder, then the others end.
    scenario = load_scenario("team-wedge-10").replace({"pattern.n": 3, "duration": 20.0})
    endpoint = f"tcp/127.0.0.1:{_free_port()}"
    tap = Transport(listen=[endpoint])
    mail = Mailbox()
    tap.subscribe("/clock", CLOCK, mail.receiver("clock", "plant"))

    def stop() -> str:
        letter = mail.get("clock", "plant")
        return "SIGTERM" if letter is not None and letter.value.t >= 1.5 else ""

    try:
        options = NodeOptions(clock="real", connect=(endpoint,))
        result = launch(scenario, tmp_path / "lt", options, stop=stop, timeout_s=TIMEOUT_S)
    finally:
        mail.close()
        tap.close()
    assert result.interrupted == "SIGTERM" and result.status == "interrupted"
    assert "stopped by SIGTERM" in result.reason
    metrics = json.loads((tmp_path / "lt" / "metrics.json").read_text())
    assert metrics["status"] == "interrupted"
    nodes = json.loads((tmp_path / "lt" / "nodes.json").read_text())
    assert nodes["ended"]["kind"] == "stopped"
    assert nodes["nodes"]["plant"][-1]["handed_over"] is True


@pytest.mark.slow
def test_a_plant_that_fails_ends_the_launch_at_once_and_says_why(tmp_path):
    scenario = load_scenario("team-wedge-10").replace({"pattern.n": 3, "duration": 20.0})
    with socket.socket() as busy:  # the plant cannot listen where this one does
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        port = busy.getsockname()[1]
        options = NodeOptions(listen=(f"tcp/127.0.0.1:{port}",))
        t0 = time.monotonic()
        result = launch(scenario, tmp_path / "ll", options, timeout_s=TIMEOUT_S)
        took = time.monotonic() - t0
    assert result.status == "failed"
    assert result.reason.startswith("plant exited with status 3")
    assert "TransportError" in result.reason
    assert took < 60.0  # was: the recorder's 120 s bound, and no cause
    nodes = json.loads((tmp_path / "ll" / "nodes.json").read_text())
    assert nodes["ended"]["kind"] == "failed"
    assert "recorder" in nodes["nodes"]


@pytest.mark.parametrize(
    ("args", "option"),
    [
        (["--drop", "1.5"], "--drop"),
        (["--drop", "-0.1"], "--drop"),
        (["--drop", "nan"], "--drop"),
        (["--latency", "-5"], "--latency"),
        (["--latency", "inf"], "--latency"),
        (["--listen", "tcp/999.0.0.1:1"], "--listen"),
        (["--connect", "tcp/localhost"], "--connect"),
        (["--connect", "7447"], "--connect"),
    ],
)
def test_launch_options_are_refused_at_the_door(tmp_path, capsys, args, option):
    out = tmp_path / "never"
    assert main(["launch", "paper-fig2", "--out", str(out), *args]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"error: {option}: ")
    assert not out.exists()


def test_endpoint_syntax():
    for good in ("tcp/127.0.0.1:7447", "tcp/[::1]:7447", "udp/robot-3.lan:0", "tcp/h:7447"):
        assert endpoint_problem(good) == "", good
    for bad in ("tcp/999.0.0.1:1", "tcp/host", "tcp/h:70000", "tcp", "tcp/[zz]:1"):
        assert endpoint_problem(bad), bad
    with pytest.raises(ConfigurationError, match="--drop"):
        NodeOptions(drop=1.0)


def test_a_launch_refuses_a_folder_another_run_holds_or_a_file(tmp_path):
    scenario = load_scenario("paper-fig2").replace({"duration": 1.0})
    with results_folder(tmp_path / "same") as held:
        assert held.path.is_dir()
        with pytest.raises(OutputError, match=r"another run \(pid \d+\) is writing"):
            launch(scenario, tmp_path / "same")
    assert not (tmp_path / "same" / "launch").exists()  # refused before it started
    (tmp_path / "afile").write_text("")
    with pytest.raises(OutputError, match="exists and is not a folder"):
        launch(scenario, tmp_path / "afile")


def test_faults_out_of_the_run_or_a_restart_without_a_kill_are_refused():
    scenario = load_scenario("team-wedge-10").replace({"pattern.n": 3, "duration": 5.0})
    with pytest.raises(ConfigurationError, match=r"--kill: f1@100 is not within the run"):
        launch(scenario, Path("unused"), kills=[Fault("f1", 100.0)])
    # the run's end is its whole steps: 0.65 s at 0.2 s steps ends at 0.6 s, so a kill at
    # 0.62 s would never come (it was accepted against the duration)
    short = scenario.replace({"duration": 0.65})
    with pytest.raises(
        ConfigurationError, match=r"f1@0.62 is not within the run \(it ends at 0.6 s"
    ):
        launch(short, Path("unused"), kills=[Fault("f1", 0.62)])
    with pytest.raises(ConfigurationError, match=r"--restart: f2@1: its node is not killed"):
        launch(scenario, Path("unused"), kills=[Fault("f2", 2.0)], restarts=[Fault("f2", 1.0)])
    with pytest.raises(ConfigurationError, match=r"--restart: f2@3"):
        launch(
            scenario,
            Path("unused"),
            kills=[Fault("f2", 1.0)],
            restarts=[Fault("f2", 2.0), Fault("f2", 3.0)],
        )
    assert not Path("unused").exists()


@pytest.mark.parametrize(
    ("args", "field"),
    [
        (["--domain-id", "-1"], "--domain-id"),
        (["--namespace", "x y"], "--namespace"),
        (["--seed", "-1"], "--seed"),
    ],
)
def test_a_bad_domain_id_or_namespace_is_refused_before_old_results_are_cleared(
    tmp_path, capsys, args, field
):
    # They were refused only once the folder's previous run had been deleted; the options
    # check them now, for launch, node and every node process alike.
    out = tmp_path / "old"
    out.mkdir()
    (out / "metrics.json").write_text("{}")
    assert main(["launch", "team-paper-fig2", "--out", str(out), *args]) == 2
    assert capsys.readouterr().err.startswith(f"error: {field}: ")
    assert sorted(p.name for p in out.iterdir()) == ["metrics.json"]
    bad = {"--domain-id": {"domain_id": -1}, "--namespace": {"namespace": "x y"}}
    with pytest.raises(ConfigurationError) as info:
        NodeOptions(**bad.get(field, {"seed": -1}))
    assert info.value.field == field


def test_a_node_waiting_for_a_plant_says_so_and_a_signal_ends_it_with_130(tmp_path):
    # It waited in silence, and a SIGTERM ended it with 0 ("node f1: 0 steps").
    cmd = [sys.executable, "-m", "formation_mpc", "node", "--robot", "j", "team-paper-fig2"]
    cmd += ["--connect", f"tcp/127.0.0.1:{_free_port()}"]  # nothing listens there
    proc = subprocess.Popen(cmd, stderr=subprocess.PIPE, text=True, cwd=tmp_path)
    try:
        assert proc.stderr is not None
        deadline = time.monotonic() + 300.0  # a cold cache compiles the problem first
        line = ""
        while "waiting up to" not in line:
            left = deadline - time.monotonic()
            ready, _, _ = select.select([proc.stderr], [], [], max(left, 0.0))
            assert ready, "the node did not say it waits within 300 s"
            line = proc.stderr.readline()
            assert line, "the node ended before it waited"
        assert line.startswith("controller j ready (robots j); waiting up to 180 s"), line
        time.sleep(0.5)
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=60)
        assert proc.returncode == 130, err
        assert "node j: stopped by a signal after 0 steps" in err
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=10)
