"""Launches of whole scenarios, one process per node: equal to one process, faults, bad input."""

from __future__ import annotations

import argparse
import json
import socket
import sys
import threading
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("zenoh")

sys.path.insert(0, str(Path(__file__).resolve().parent / "golden"))
from regenerate import normalized_metrics, normalized_trajectory

from formation_mpc.apps.launch import add_launch_parsers
from formation_mpc.apps.run import run_one
from formation_mpc.core.errors import ConfigurationError
from formation_mpc.results.record import read_trajectory
from formation_mpc.runtime import Transport, encode_clock
from formation_mpc.runtime.errors import MessageError
from formation_mpc.runtime.launch import Fault, launch, parse_fault
from formation_mpc.runtime.messages import decode_twist, typestore
from formation_mpc.runtime.node import run_node
from formation_mpc.runtime.options import NodeOptions
from formation_mpc.scenarios import load_scenario

# Bounds on a whole launch in wall time (the machine may be busy).
TIMEOUT_S = 240.0


def _free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


def _assert_equal_runs(reference: Path, launched: Path) -> None:
    want = normalized_trajectory((reference / "trajectory.csv").read_text())
    got = normalized_trajectory((launched / "trajectory.csv").read_text())
    assert got == want
    want_m = normalized_metrics((reference / "metrics.json").read_text())
    got_m = normalized_metrics((launched / "metrics.json").read_text())
    assert got_m == want_m
    assert (launched / "scenario.yaml").read_text() == (reference / "scenario.yaml").read_text()


def _lockstep_equals_one_process(scenario, tmp_path: Path) -> dict:
    run_one(scenario, "mpc", tmp_path / "one", plot=False, progress=False)
    result = launch(scenario, tmp_path / "launch", NodeOptions(), timeout_s=TIMEOUT_S)
    assert result.status == "completed" and result.returncode == 0
    _assert_equal_runs(tmp_path / "one", tmp_path / "launch")
    return json.loads((tmp_path / "launch" / "nodes.json").read_text())


class _Tap:
    """A zenoh peer every node connects to: records a sample of each key, sends bad ones."""

    def __init__(self, endpoint: str) -> None:
        self.net = Transport(listen=[endpoint])
        self.samples: dict[str, list[bytes]] = {}
        self.lock = threading.Lock()
        self.stop = threading.Event()
        self.sub = self.net.session.declare_subscriber("**", self._on_sample)
        self.graph: set[str] = set()  # every rmw_zenoh graph token seen
        self.graph_sub = self.net.session.liveliness().declare_subscriber(
            "@ros2_lv/**", self._on_token, history=True
        )
        key = self.net.key("j/cmd_vel", "geometry_msgs/msg/Twist")
        self.bad = self.net.publisher("j/cmd_vel", "geometry_msgs/msg/Twist")
        assert self.bad.key == key
        self.thread = threading.Thread(target=self._spam, daemon=True)
        self.thread.start()

    def _on_sample(self, sample) -> None:
        with self.lock:
            kept = self.samples.setdefault(str(sample.key_expr), [])
            if len(kept) < 5000:
                kept.append(sample.payload.to_bytes())

    def _on_token(self, sample) -> None:
        with self.lock:
            self.graph.add(str(sample.key_expr))

    def _spam(self) -> None:
        # Garbage and a foreign message (a Clock) on the plant's command topic, all run long.
        while not self.stop.wait(0.05):
            self.bad.publish(b"\x00\x01\x00\x00not a twist")
            self.bad.publish(encode_clock(1.0))

    def close(self) -> None:
        self.stop.set()
        self.thread.join(5.0)
        self.sub.undeclare()
        self.graph_sub.undeclare()
        self.net.close()


def test_lockstep_launch_of_paper_fig2_equals_the_run_and_speaks_ros2(tmp_path):
    scenario = load_scenario("paper-fig2").replace({"duration": 2.0})
    endpoint = f"tcp/127.0.0.1:{_free_port()}"
    tap = _Tap(endpoint)
    try:
        run_one(scenario, "mpc", tmp_path / "one", plot=False, progress=False)
        options = NodeOptions(connect=(endpoint,))
        result = launch(scenario, tmp_path / "launch", options, timeout_s=TIMEOUT_S)
    finally:
        tap.close()
    assert result.status == "completed"
    _assert_equal_runs(tmp_path / "one", tmp_path / "launch")
    # Every sample is the CDR of the type its rmw_zenoh key names.
    store = typestore()
    seen = {}
    for key, payloads in tap.samples.items():
        if "::msg::dds_::" not in key:
            continue
        parts = key.split("/")
        pkg, _, _, name = parts[-2].split("::")
        msg_type = f"{pkg}/msg/{name.rstrip('_')}"
        for payload in payloads:  # the tap's own bad samples on j/cmd_vel do not decode
            try:
                store.deserialize_cdr(payload, msg_type)
            except Exception:
                continue
            seen["/".join(parts[1:-2])] = msg_type
    assert seen["clock"] == "rosgraph_msgs/msg/Clock"
    assert seen["j/odom"] == seen["leader/odom"] == "nav_msgs/msg/Odometry"
    assert seen["j/cmd_vel"] == "geometry_msgs/msg/Twist"
    assert seen["j/plan"] == "nav_msgs/msg/Path"
    assert seen["j/state"] == seen["j/plan_inputs"] == "std_msgs/msg/Float64MultiArray"
    assert seen["formation/diagnostics"] == "diagnostic_msgs/msg/DiagnosticArray"
    # Every command published lies in the robot's limits.
    robot = scenario.robot_spec()
    commands = []
    for key, payloads in tap.samples.items():
        if "/j/cmd_vel/" in key:
            for payload in payloads:
                try:
                    commands.append(decode_twist(payload))
                except MessageError:
                    continue  # the tap's own
    assert len(commands) >= 10
    assert all(robot.contains([c.v, c.w]) for c in commands)
    # The bad samples reached the plant and were dropped and counted.
    nodes = json.loads((tmp_path / "launch" / "nodes.json").read_text())
    plant = nodes["nodes"]["plant"][0]
    assert plant["transport"]["malformed_payload"] >= 2
    # Every node was in rmw_zenoh's graph, with its publishers and subscriptions.
    nodes_seen = {k.rsplit("/", 1)[-1] for k in tap.graph if k.split("/")[5] == "NN"}
    assert {"plant", "recorder", "leader", "formation"} <= nodes_seen
    entities = [k.split("/") for k in tap.graph if k.split("/")[5] in ("MP", "MS")]
    topics_seen = {(parts[5], parts[8], parts[9]) for parts in entities}
    assert ("MP", "formation", "%j%cmd_vel") in topics_seen
    assert ("MS", "plant", "%j%cmd_vel") in topics_seen
    assert ("MP", "plant", "%clock") in topics_seen
    assert plant["robots"]["j"]["deadline_misses"] == 0
    # The recorder wrote the folder from the plant's log and counted what the topics carried.
    recorder = nodes["nodes"]["recorder"][0]
    assert recorder["status"] == "completed" and recorder["steps"] == 10
    topics = json.loads((tmp_path / "launch" / "topics.json").read_text())
    assert topics["messages"]["j/state"] >= 11 and topics["messages"]["/clock"] >= 11
    assert topics["messages"]["formation/diagnostics"] >= 10
    # A latency is counted for a step whose state, command and diagnostics all reached the
    # recorder, the command after the state (matched to its step by the diagnostics); the
    # state and the command travel different paths (plant -> recorder, controller ->
    # recorder), so a loaded machine can reverse a few of the 10 (measured once: 8). Half of
    # them bounds the claim that the recorder measures it, not how often the race is won.
    assert topics["robots"]["j"]["command_latency_ms"]["count"] >= 5
    assert topics["events"] == [] and "events" not in json.loads(
        (tmp_path / "launch" / "metrics.json").read_text()
    )


@pytest.mark.slow
def test_lockstep_launch_of_paper_fig7_equals_the_run(tmp_path):
    scenario = load_scenario("paper-fig7").replace({"duration": 4.0})
    nodes = _lockstep_equals_one_process(scenario, tmp_path)
    assert set(nodes["nodes"]) == {"plant", "recorder", "leader", "formation"}


@pytest.mark.slow
def test_lockstep_launch_of_a_team_equals_the_run(tmp_path):
    scenario = load_scenario("team-wedge-10").replace({"duration": 4.0})
    nodes = _lockstep_equals_one_process(scenario, tmp_path)
    assert {f"f{i}" for i in range(1, 11)} <= set(nodes["nodes"])
    assert all(nodes["nodes"][f"f{i}"][0]["plans"]["none"] == 0 for i in range(1, 11))


@pytest.mark.slow
def test_a_killed_node_s_robot_stops_and_the_run_completes(tmp_path):
    scenario = load_scenario("team-wedge-10").replace({"pattern.n": 3, "duration": 3.0})
    result = launch(
        scenario,
        tmp_path / "launch",
        NodeOptions(wait_s=5.0),
        kills=[Fault("f2", 1.0)],
        timeout_s=TIMEOUT_S,
    )
    assert result.status == "completed"
    assert [e["action"] for e in result.events] == ["kill"]
    killed_at = result.events[0]["t"]
    cols = read_trajectory(tmp_path / "launch" / "trajectory.csv")
    t = np.array([float(x) for x in cols["t"][:-1]])
    v = np.array([float(x) for x in cols["f2_v"][:-1]])
    w = np.array([float(x) for x in cols["f2_w"][:-1]])
    after = t > killed_at + 0.2 + 1e-9  # the step under way when it died may still be its own
    assert after.any() and not v[after].any() and not w[after].any()
    assert {"f2:stop"} == {f for f, a in zip(cols["fallback"][:-1], after, strict=True) if a}
    plant = result.nodes["plant"][0]
    assert plant["robots"]["f2"]["stopped"] >= after.sum()
    assert plant["robots"]["f1"]["deadline_misses"] == 0
    assert result.nodes["f2"][0]["ended"].startswith("without statistics")
    # The recorder saw the node go: the event is in metrics.json, on the simulated clock.
    events = json.loads((tmp_path / "launch" / "metrics.json").read_text())["events"]
    assert [(e["node"], e["kind"]) for e in events] == [("f2", "lost")]
    assert killed_at <= events[0]["t"] <= killed_at + 1.0


@pytest.mark.slow
def test_a_restarted_node_rejoins_and_both_events_are_recorded(tmp_path):
    scenario = load_scenario("team-wedge-10").replace({"pattern.n": 3, "duration": 14.0})
    result = launch(
        scenario,
        tmp_path / "launch",
        NodeOptions(clock="real", rate=1.0),
        kills=[Fault("f2", 2.0)],
        restarts=[Fault("f2", 3.0)],
        timeout_s=TIMEOUT_S,
    )
    assert result.status == "completed"
    assert [e["action"] for e in result.events] == ["kill", "restart"]
    events = json.loads((tmp_path / "launch" / "metrics.json").read_text())["events"]
    assert [(e["node"], e["kind"]) for e in events] == [("f2", "lost"), ("f2", "joined")]
    lost, joined = (e["t"] for e in events)
    assert 2.0 <= lost < 3.0 <= joined < 14.0  # it joins once its controller is built
    # After it joined, its robot is commanded again.
    cols = read_trajectory(tmp_path / "launch" / "trajectory.csv")
    t = np.array([float(x) for x in cols["t"][:-1]])
    v = np.array([float(x) for x in cols["f2_v"][:-1]])
    assert v[t > joined + 1.0].any()
    assert len(result.nodes["f2"]) == 2 and result.nodes["f2"][1]["steps"] > 0


@pytest.mark.slow
def test_on_the_lockstep_clock_a_restarted_node_rejoins_at_its_restart_time(tmp_path):
    # A restarted node takes seconds to build its controller; the lock-step clock holds at
    # the restart's time for it instead of running on (without the hold, the 3 s left of
    # this run take well under that, and the node came back at the end of the run or not at
    # all).
    scenario = load_scenario("team-wedge-10").replace({"pattern.n": 3, "duration": 5.0})
    result = launch(
        scenario,
        tmp_path / "launch",
        NodeOptions(),
        kills=[Fault("f2", 1.0)],
        restarts=[Fault("f2", 2.0)],
        timeout_s=TIMEOUT_S,
    )
    assert result.status == "completed"
    # The plant holds the clock at 2.0 s, the first step at the restart's time, so that is
    # the clock the launch read when it restarted f2.
    assert [(e["action"], e["t"]) for e in result.events][1] == ("restart", 2.0)
    events = json.loads((tmp_path / "launch" / "metrics.json").read_text())["events"]
    assert [(e["node"], e["kind"]) for e in events] == [("f2", "lost"), ("f2", "joined")]
    # The recorder stamps an event with the last clock it read: 2.0 s, or the next step's
    # if the plant moved on (with f2's command) before it looked.
    assert 2.0 <= events[1]["t"] <= 2.2 + 1e-9
    cols = read_trajectory(tmp_path / "launch" / "trajectory.csv")
    t = np.array([float(x) for x in cols["t"][:-1]])
    v = np.array([float(x) for x in cols["f2_v"][:-1]])
    killed_at = result.events[0]["t"]  # the clock the launch read when it killed f2
    stopped = (t > killed_at + 0.2 + 1e-9) & (t < 2.0 - 1e-9)
    assert not v[stopped].any()  # dead from the step after the kill until the restart ...
    assert v[np.isclose(t, 2.0)].all()  # ... and commanded again at the restart's step
    assert result.nodes["plant"][0]["robots"]["f2"]["deadline_misses"] <= 6


@pytest.mark.slow
def test_lost_and_late_messages_do_not_change_a_lockstep_launch(tmp_path):
    scenario = load_scenario("paper-fig2").replace({"duration": 2.0})
    run_one(scenario, "mpc", tmp_path / "one", plot=False, progress=False)
    options = NodeOptions(drop=0.15, latency_ms=2.0, seed=5)
    result = launch(scenario, tmp_path / "launch", options, timeout_s=TIMEOUT_S)
    assert result.status == "completed"
    _assert_equal_runs(tmp_path / "one", tmp_path / "launch")
    dropped = sum(e[-1]["transport"]["dropped"] for e in result.nodes.values())
    assert dropped > 0
    assert result.nodes["plant"][0]["robots"]["j"]["deadline_misses"] == 0


@pytest.mark.slow
def test_a_real_clock_launch_keeps_time(tmp_path):
    scenario = load_scenario("paper-fig2").replace({"duration": 4.0})
    result = launch(scenario, tmp_path / "launch", NodeOptions(clock="real", rate=2.0))
    assert result.status == "completed"
    plant = result.nodes["plant"][0]
    # 20 steps of 0.1 s of wall time each, the first awaited as in lock step. The bounds are
    # wide on purpose: this 2-core machine runs the suite beside the nodes, so a step may be
    # late; what must hold is that the clock runs (not lock step: over 1.8 s) and that every
    # step is either a command or a counted miss.
    assert 1.8 <= plant["wall_s"] < 6.0
    robot = plant["robots"]["j"]
    assert robot["commands"] + robot["deadline_misses"] == 20
    assert robot["commands"] >= 15
    run = read_trajectory(tmp_path / "launch" / "trajectory.csv")
    v = np.array([float(x) for x in run["j_v"][:-1]])
    w = np.array([float(x) for x in run["j_w"][:-1]])
    assert np.all((v >= 0.0) & (v <= 0.8)) and np.all(np.abs(w) <= np.pi / 2)


@pytest.mark.slow
def test_a_node_started_elsewhere_joins_a_launch(tmp_path):
    scenario = load_scenario("paper-fig2").replace({"duration": 2.0})
    run_one(scenario, "mpc", tmp_path / "one", plot=False, progress=False)
    endpoint = f"tcp/127.0.0.1:{_free_port()}"
    done: dict = {}

    def run_launch() -> None:
        options = NodeOptions(listen=(endpoint,))
        done["result"] = launch(
            scenario, tmp_path / "launch", options, remote=["formation"], timeout_s=TIMEOUT_S
        )

    thread = threading.Thread(target=run_launch)
    thread.start()
    try:
        node_options = NodeOptions(connect=(endpoint,))
        stats = run_node("controller", scenario, node_options, robot="formation")
    finally:
        thread.join(TIMEOUT_S)
    assert stats["steps"] >= 10
    assert done["result"].status == "completed"
    assert "formation" not in done["result"].nodes  # it ran here, not as a child
    _assert_equal_runs(tmp_path / "one", tmp_path / "launch")


def test_faults_and_launch_options_are_checked():
    assert parse_fault("f3@20") == Fault("f3", 20.0)
    for bad in ("f3", "@2", "f3@x", "f3@-1"):
        with pytest.raises(ConfigurationError):
            parse_fault(bad)
    with pytest.raises(ConfigurationError):
        NodeOptions(clock="fast")  # type: ignore[arg-type]
    with pytest.raises(ConfigurationError):
        NodeOptions(rate=0.0)
    # --rate paces the real clock; with the lock step it was ignored in silence.
    with pytest.raises(ConfigurationError, match="give --clock real") as info:
        NodeOptions(rate=2.0)
    assert info.value.field == "--rate"
    for bad in ("j@nan", "j@inf"):
        with pytest.raises(ConfigurationError) as info:
            parse_fault(bad, "--kill")
        assert info.value.field == "--kill"
    scenario = load_scenario("paper-fig2")
    with pytest.raises(ConfigurationError, match="not a follower") as info:
        launch(scenario, Path("unused"), kills=[Fault("nobody", 1.0)])
    assert info.value.field == "--kill"  # it said "fault"
    lossy = load_scenario("team-wedge-10").replace({"disturbances.plan_loss": 0.1})
    with pytest.raises(ConfigurationError, match="plan_loss"):
        launch(lossy, Path("unused"))


@pytest.mark.slow
def test_measurement_noise_is_the_plant_s_and_a_launch_still_equals_the_run(tmp_path):
    scenario = load_scenario("paper-fig2").replace(
        {"duration": 2.0, "disturbances.pose_noise": [0.01, 0.02], "disturbances.seed": 4}
    )
    _lockstep_equals_one_process(scenario, tmp_path)


def test_the_command_line_parsers():
    parser = argparse.ArgumentParser()
    common = argparse.ArgumentParser(add_help=False)
    add_launch_parsers(parser.add_subparsers(dest="command"), common)
    args = parser.parse_args(
        [
            "launch",
            "team-wedge-10",
            "--clock",
            "real",
            "--rate",
            "2",
            "--kill",
            "f3@20",
            "--restart",
            "f3@25",
            "--drop",
            "0.1",
            "--latency",
            "5",
            "--layout",
            "ros2dds",
        ]
    )
    assert (args.clock, args.rate, args.kill, args.restart) == ("real", 2.0, ["f3@20"], ["f3@25"])
    assert (args.drop, args.latency, args.layout) == (0.1, 5.0, "ros2dds")
    assert not args.no_plot
    assert parser.parse_args(["launch", "paper-fig2", "--no-plot"]).no_plot
    args = parser.parse_args(["node", "--robot", "f2", "team-wedge-10", "--connect", "tcp/h:7447"])
    assert (args.robot, args.connect) == ("f2", ["tcp/h:7447"])


def test_a_node_refuses_a_scenario_that_a_launch_refuses(tmp_path, capsys):
    from formation_mpc.cli import main

    # it started and waited for a plant that no launch of this scenario would start
    path = tmp_path / "lossy.yaml"
    doc = load_scenario("team-wedge-10").replace({"disturbances.plan_loss": 0.2}).to_yaml()
    path.write_text(doc)
    assert main(["node", "--robot", "f1", str(path)]) == 2
    assert "plan_loss" in capsys.readouterr().err
