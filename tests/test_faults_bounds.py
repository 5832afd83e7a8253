"""Values that look valid but cannot run are refused at the door, in one quiet message each.

Every case is validated in this process (no solver is built): it must exit 2, with
exactly one ``error:`` line naming the field, no warning and no ``nan`` in the output.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from formation_mpc.cli import main
from formation_mpc.core.errors import ScenarioError
from formation_mpc.scenarios import load_scenario_text
from formation_mpc.scenarios.fields import MAX_ANGLE, MAX_LENGTH, MAX_MAGNITUDE
from formation_mpc.scenarios.mpc import (
    MAX_HORIZON_INTERVALS,
    MAX_ITERATIONS,
    MAX_STRUCTURED_INTERVALS,
)
from formation_mpc.scenarios.team import MAX_OBSTACLES

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "src/formation_mpc/scenarios/data"
FIG2 = (DATA / "paper-fig2.yaml").read_text().replace("duration: 40.0", "duration: 0.4")
FIG9 = (DATA / "paper-fig9.yaml").read_text().replace("duration: 60.0", "duration: 0.4")
WEDGE = (DATA / "team-wedge-10.yaml").read_text()


def _refused(tmp_path: Path, capsys, text: str, field: str) -> str:
    path = tmp_path / "s.yaml"
    path.write_text(text)
    code = main(["validate", str(path)])
    out = capsys.readouterr()
    assert code == 2, out
    lines = out.err.splitlines()
    assert len(lines) == 1, out.err
    assert lines[0].startswith(f"error: {path}: {field}"), lines[0]
    assert "Warning" not in out.err and "nan" not in lines[0]
    assert len(lines[0]) < 400
    return lines[0]


@pytest.mark.parametrize(
    ("old", "new", "field", "fragment"),
    [
        ("max_iterations: 5", "max_iterations: 1000000000", "mpc.max_iterations", "at most"),
        ("horizon: 2.0", "horizon: 2000.0", "mpc.horizon", "intervals"),
        ("d: 0.1", "d: 1e308", "robot.d", "at most"),
        ("d: 0.1", "d: 11", "robot.d", "at most 10 m"),
        ("w_max: pi/2", "w_max: 1e308", "robot.w_max", "at most"),
        ("w_max: pi/2", "w_max: 101", "robot.w_max", "at most 100 rad/s"),
        ("v_max: 0.8", "v_max: 1e308", "robot.v_max", "at most"),
        ("v_max: 0.8", "v_max: 101", "robot.v_max", "at most 100 m/s"),
        ("psi_ij: pi", "psi_ij: 1e308", "formation.psi_ij", "within"),
        ("l_ij: 0.5", "l_ij: 1e300", "formation.l_ij", "at most"),
        ("pose: [1.0, -0.8, pi/2]", "pose: [1e300, -0.8, pi/2]", "followers[0].pose", "within"),
        ("name: j", "name: leader", "followers[0].name", "reserved"),
        ("name: j", "name: t", "followers[0].name", "reserved"),
        # Magnitudes that overflowed the run (an infinite error, every step a fallback).
        ("rate: 0.5", "rate: 1e6", "leader.rate", "within [-100, 100] rad/s"),
        ("phase: 0", "phase: 1e300", "leader.phase", "within [-1000, 1000] rad"),
        ("radius: 0.8", "radius: 1e300", "leader.radius", "within [-10000, 10000] m"),
        ("S: [1, 1]", "S: [1e300, 1]", "mpc.S[0]", "at most 1e+06"),
        ("terminal_region: true}", "terminal_region: true, input_delay: 1e7}", "mpc.input_delay",
         "allowed: 0 <= input_delay < 2"),
        # Accepted, then nearly every step fell back (1e12), or the costs reached 1e238 and
        # the robot never moved (1e300); 1e6 runs as before.
        ("terminal_region: true}", "terminal_region: true, region_penalty: 1e12}",
         "mpc.region_penalty", "at most 1e+06"),
        ("terminal_region: true}", "terminal_region: true, rate_weight: [1e300, 0]}",
         "mpc.rate_weight[0]", "at most 1e+06"),
    ],
)  # fmt: skip
def test_absurd_values_of_l_psi(tmp_path, capsys, old, new, field, fragment):
    assert old in FIG2
    assert fragment in _refused(tmp_path, capsys, FIG2.replace(old, new), field)


def test_a_follower_named_leader_in_l_l(tmp_path, capsys):
    text = FIG9.replace("name: k", "name: leader")
    assert "reserved" in _refused(tmp_path, capsys, text, "followers[1].name")


@pytest.mark.parametrize(
    ("leader", "field", "fragment"),
    [
        ("{path: sinusoid, x0: 1e300, speed: 0.2, amplitude: 1, wavenumber: 1}", "leader.x0",
         "within [-1e+06, 1e+06] m"),
        ("{path: sinusoid, x0: 0, y0: 2e6, speed: 0.2, amplitude: 1, wavenumber: 1}",
         "leader.y0", "within [-1e+06, 1e+06] m"),
        ("{path: sinusoid, x0: 0, speed: 0.2, amplitude: 1e300, wavenumber: 1}",
         "leader.amplitude", "within [-10000, 10000] m"),
        ("{path: sinusoid, x0: 0, speed: 0.2, amplitude: 1, wavenumber: 1e300}",
         "leader.wavenumber", "within [-1000, 1000] rad/m"),
        ("{path: line, heading: 1e7, speed: 0.2}", "leader.heading", "within [-1000, 1000] rad"),
        ("{path: line, heading: 0, speed: 1e300}", "leader.speed", "within [-100, 100] m/s"),
        ("{path: lemniscate, size: 2, rate: 1e300}", "leader.rate", "within [-100, 100] rad/s"),
        ("{path: waypoints, points: [[0, 0], [5, 0]], speed: 1e300}", "leader.speed",
         "within [-100, 100] m/s"),
    ],
)  # fmt: skip
def test_absurd_leaders(tmp_path, capsys, leader, field, fragment):
    old = "{path: circle, center: [0, 0], radius: 0.8, rate: 0.5, phase: 0}"
    assert old in FIG2
    assert fragment in _refused(tmp_path, capsys, FIG2.replace(old, leader), field)


@pytest.mark.parametrize(
    ("old", "new", "field", "fragment"),
    [
        ("start_offset: [-0.5, 0]}", "start_offset: [-0.5, 0], jitter: 1e300}", "pattern.jitter",
         "at most 10000 m"),
        ("safety_radius: 0.3", "safety_radius: 0.3\navoidance_weight: 1e300",
         "avoidance_weight", "at most 1e+06"),
        ("safety_radius: 0.3", "safety_radius: 0.3\ndisturbances: {pose_noise: [1e300, 0]}",
         "disturbances.pose_noise[0]", "at most 10000 m"),
    ],
)  # fmt: skip
def test_absurd_values_of_a_team(tmp_path, capsys, old, new, field, fragment):
    assert old in WEDGE
    text = WEDGE.replace(old, new.replace("\\n", "\n"))
    assert fragment in _refused(tmp_path, capsys, text, field)


def test_too_many_obstacles(tmp_path, capsys):
    # 1200 obstacles grew the problem's build past 5.6 GB; the bound is at the door.
    rows = "".join(
        f"  - {{center: [{10 + i % 40}, {10 + i // 40}], radius: 0.1}}\n"
        for i in range(MAX_OBSTACLES + 1)
    )
    line = _refused(tmp_path, capsys, WEDGE + "obstacles:\n" + rows, "obstacles")
    assert f"at most {MAX_OBSTACLES} obstacles" in line and f"got {MAX_OBSTACLES + 1}" in line


def test_pattern_spacing_far_too_large(tmp_path, capsys):
    text = WEDGE.replace("spacing: 0.5", "spacing: 1e308")
    assert "at most" in _refused(tmp_path, capsys, text, "pattern.spacing")


def test_waypoints_far_away(tmp_path, capsys):
    text = FIG2.replace(
        "leader: {path: circle, center: [0, 0], radius: 0.8, rate: 0.5, phase: 0}",
        "leader: {path: waypoints, points: [[0, 0], [1e300, 0]], speed: 0.5}",
    )
    assert "within" in _refused(tmp_path, capsys, text, "leader.points[1]")


def _bomb(levels: int) -> str:
    lines = ['a0: &a0 ["x", "x", "x", "x", "x", "x", "x", "x", "x"]']
    for i in range(1, levels):
        lines.append(f"a{i}: &a{i} [" + ", ".join([f"*a{i - 1}"] * 9) + "]")
    return "\n".join(lines) + "\n"


def test_yaml_alias_bomb_is_refused_at_once(tmp_path, capsys):
    line = _refused(tmp_path, capsys, FIG2 + _bomb(9), "yaml")
    assert "aliases" in line


def test_a_bomb_under_a_key_is_refused_at_once(tmp_path, capsys):
    text = FIG2.replace("duration: 0.4", "duration: *a8") + _bomb(9)
    _refused(tmp_path, capsys, text, "yaml")


def test_a_large_document_without_aliases_is_not_blamed_on_them(tmp_path, capsys):
    # 5000 waypoints: too many values, and no alias in sight; the message says which key.
    points = ", ".join(f"[{i}, 0]" for i in range(5000))
    old = "{path: circle, center: [0, 0], radius: 0.8, rate: 0.5, phase: 0}"
    text = FIG2.replace(old, f"{{path: waypoints, points: [{points}], speed: 0.5}}")
    line = _refused(tmp_path, capsys, text, "yaml")
    assert "aliases" not in line
    assert "holds more than 10000 values (the count passes it in key leader, of " in line


def test_a_few_aliases_are_fine():
    text = FIG2.replace("S: [1, 1], K: [0.8, 0.8]", "S: &w [0.8, 0.8], K: *w")
    assert load_scenario_text(text).mpc.K == (0.8, 0.8)


def test_a_message_never_renders_a_whole_value(tmp_path, capsys):
    huge = "[" + ", ".join(["[1, 2, 3]"] * 2000) + "]"
    line = _refused(tmp_path, capsys, FIG2.replace("radius: 0.8", f"radius: {huge}"), "leader")
    assert "..." in line


def test_nul_byte_is_one_message(tmp_path, capsys):
    line = _refused(tmp_path, capsys, FIG2[:300] + "\x00" + FIG2[300:], "yaml")
    assert "#x0000" in line and "position" in line


def test_caps_are_what_the_settings_page_says():
    page = (ROOT / "docs/settings.md").read_text()
    assert f"at most {MAX_ITERATIONS}" in page
    assert f"at most {MAX_HORIZON_INTERVALS} intervals with `qp: dense`" in page
    assert f"at most {MAX_STRUCTURED_INTERVALS} intervals" in page
    for cap in (MAX_MAGNITUDE, MAX_LENGTH, MAX_ANGLE):
        assert f"{cap:g}" in page


def test_the_largest_accepted_robot_runs_and_draws(tmp_path):
    text = FIG2.replace("d: 0.1", "d: 1").replace("v_max: 0.8", "v_max: 100")
    text = text.replace("w_max: pi/2", "w_max: 100").replace("l_ij: 0.5", "l_ij: 3")
    path = tmp_path / "s.yaml"
    path.write_text(text)
    out = tmp_path / "r"
    assert main(["run", str(path), "--out", str(out), "--quiet"]) == 0
    assert (out / "figure.png").is_file()


def test_a_long_run_is_announced(capsys):
    from formation_mpc.cli import _note_long_run

    sc = load_scenario_text(FIG2.replace("duration: 0.4", "duration: 4000"))
    _note_long_run(sc)
    err = capsys.readouterr().err
    assert "20000 steps" in err and "time left" in err


def test_the_interval_cap_depends_on_the_qp_form():
    # 60 intervals: past the dense form's cap, within the structured form's (auto is
    # structured there). Validation only; nothing is built.
    long = FIG2.replace("horizon: 2.0", "horizon: 12.0")
    assert load_scenario_text(long).mpc.horizon == 12.0
    dense = long.replace("horizon: 12.0", "horizon: 12.0, qp: dense")
    with pytest.raises(ScenarioError, match="at most 50 intervals with qp: dense"):
        load_scenario_text(dense)
    too_long = FIG2.replace("horizon: 2.0", "horizon: 20.4")  # 102 intervals
    with pytest.raises(ScenarioError, match="at most 100 intervals"):
        load_scenario_text(too_long)
