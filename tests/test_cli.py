"""The command line: run, plot, list, validate, and the files a run writes."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from formation_mpc.cli import main
from formation_mpc.results import read_trajectory
from formation_mpc.results.files import load_result
from formation_mpc.scenarios import load_scenario

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def fig7_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("fig7")
    assert main(["run", "paper-fig7", "--out", str(out), "--quiet"]) == 0
    return out


def test_list_shows_every_paper_scenario(capsys):
    assert main(["list"]) == 0
    text = capsys.readouterr().out
    for i in range(2, 10):
        assert f"paper-fig{i}" in text


def test_trajectory_columns_and_rows(fig7_run):
    cols = read_trajectory(fig7_run / "trajectory.csv")
    expected = ["t", "leader_x", "leader_y", "leader_theta", "leader_v", "leader_w"]
    for n in ("j", "k"):
        expected += [f"{n}_{c}" for c in ("x", "y", "theta", "v", "w")]
    expected += [
        "l_ij",
        "psi_ij",
        "l_ik",
        "l_jk",
        "cost",
        "iterations",
        "status",
        "solve_ms",
        "terminal_ok",
    ]
    assert list(cols)[: len(expected)] == expected
    t = np.array([float(v) for v in cols["t"]])
    assert len(t) == 201  # 40 s at 0.2 s, plus the final poses
    assert np.allclose(t, np.arange(201) * 0.2)
    for c in ("j_v", "j_w", "k_v", "k_w", "cost", "status", "solve_ms"):
        assert cols[c][-1] == ""  # no command after the last pose
        assert all(v != "" for v in cols[c][:-1])


def test_metrics_json(fig7_run):
    m = json.loads((fig7_run / "metrics.json").read_text())
    assert m["status"] == "completed"
    assert set(m["followers"]) == {"j", "k"}
    for f in m["followers"].values():
        assert {"final_error", "rms_error", "max_error", "settling_time", "commands"} <= set(f)
        assert f["commands"]["within_limits"] is True
    assert m["solve_ms"]["median"] > 0


def test_resolved_scenario_reproduces_the_run(fig7_run, tmp_path):
    sc = load_scenario(str(fig7_run / "scenario.yaml"))
    assert sc == load_scenario("paper-fig7")
    assert (
        main(
            ["run", str(fig7_run / "scenario.yaml"), "--out", str(tmp_path), "--quiet", "--no-plot"]
        )
        == 0
    )
    a = read_trajectory(fig7_run / "trajectory.csv")
    b = read_trajectory(tmp_path / "trajectory.csv")
    for col in a:
        if col != "solve_ms":  # wall time differs; everything else is deterministic
            assert a[col] == b[col], col


def test_plot_from_results_dir(fig7_run, tmp_path):
    out = tmp_path / "again.png"
    assert main(["plot", str(fig7_run), "--out", str(out)]) == 0
    assert out.stat().st_size > 10_000
    res = load_result(fig7_run)
    assert res.commands.shape == (200, 2, 2)
    assert (fig7_run / "figure.png").is_file()


def test_baseline_controller(tmp_path):
    assert (
        main(
            [
                "run",
                "paper-fig2",
                "--controller",
                "fl",
                "--out",
                str(tmp_path),
                "--quiet",
                "--no-plot",
            ]
        )
        == 0
    )
    m = json.loads((tmp_path / "metrics.json").read_text())
    assert m["controller"] == "fl"


def test_bad_scenario_exits_2_naming_the_field(tmp_path, capsys):
    bad = tmp_path / "bad.yaml"
    text = (ROOT / "src/formation_mpc/scenarios/data/paper-fig2.yaml").read_text()
    bad.write_text(text.replace("v_max: 0.8", "v_max: -0.8"))
    assert main(["validate", str(bad)]) == 2
    err = capsys.readouterr().err
    assert "robot.v_max" in err and "Traceback" not in err
    assert main(["run", str(bad), "--out", str(tmp_path / "r")]) == 2
    assert not (tmp_path / "r").exists()


def test_unknown_scenario_name(capsys):
    assert main(["run", "no-such-scenario"]) == 2
    assert "paper-fig2" in capsys.readouterr().err  # lists what exists


def test_example_runs_headless():
    proc = subprocess.run(
        [sys.executable, str(ROOT / "examples/own_loop.py")],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr
    last = proc.stdout.strip().splitlines()[-1]
    assert "|z|=0.0000" in last  # settled by t = 16 s


def test_robustness_command(tmp_path, capsys):
    short = tmp_path / "short.yaml"
    text = (ROOT / "src/formation_mpc/scenarios/data/paper-fig2.yaml").read_text()
    short.write_text(text.replace("duration: 40.0", "duration: 12.0"))
    assert main(["robustness", str(short), "--out", str(tmp_path / "rob"), "--quiet"]) == 0
    rows = json.loads((tmp_path / "rob" / "robustness.json").read_text())
    assert rows[0]["case"] == "clean"
    assert len(rows) == 8
    assert all(r["within_limits"] for r in rows)
    clean, noisy = rows[0], rows[1]
    assert noisy["last10_l"] > clean["last10_l"]  # noise shows in the steady state
    assert "x clean" in capsys.readouterr().out


def test_robustness_of_a_team_runs_the_team_cases(tmp_path, capsys):
    sc = tmp_path / "team.yaml"
    text = (ROOT / "src/formation_mpc/scenarios/data/team-paper-fig2.yaml").read_text()
    sc.write_text(text.replace("duration: 40.0", "duration: 2.0"))
    out = tmp_path / "rob"
    assert main(["robustness", str(sc), "--out", str(out), "--quiet"]) == 0
    table = (out / "robustness.md").read_text()
    assert "20% of neighbour plans lost" in table
    assert "compensated" not in table  # a team's followers are not told of a delay
    assert "closest robots (m)" in table


def test_robustness_says_the_file_s_own_disturbances_are_not_used(tmp_path, capsys):
    sc = tmp_path / "team.yaml"
    text = (ROOT / "src/formation_mpc/scenarios/data/team-paper-fig2.yaml").read_text()
    sc.write_text(text.replace("duration: 40.0", "duration: 1.0") + "disturbances: {seed: 3}\n")
    out = tmp_path / "rob"
    assert main(["robustness", str(sc), "--out", str(out), "--quiet"]) == 0
    assert "note: the scenario's own disturbances are not used" in capsys.readouterr().err
    table = (out / "robustness.md").read_text()
    assert "Note: the scenario's own disturbances are not used" in table


def _validate_recording(tmp_path, capsys, t, header="t,x,y"):
    """stderr of validating paper-fig2 (10 s) behind a recording at times ``t``."""
    rows = "\n".join(f"{a},{0.2 * a},{0.1 * np.sin(a)}" for a in t)
    (tmp_path / "rec.csv").write_bytes((header + "\n" + rows + "\n").encode("utf-8"))
    doc = yaml.safe_load((ROOT / "src/formation_mpc/scenarios/data/paper-fig2.yaml").read_text())
    doc.update(duration=10.0, leader={"path": "csv", "file": "rec.csv"})
    doc["followers"][0]["pose"] = [-1.0, 0.0, 0.0]
    path = tmp_path / "rec.yaml"
    path.write_text(yaml.safe_dump(doc))
    assert main(["validate", str(path)]) == 0
    return capsys.readouterr().err


@pytest.mark.parametrize(("samples", "noted"), [(4, True), (80, False)])
def test_a_recording_shorter_than_the_run_is_noted(tmp_path, capsys, samples, noted):
    # 4 samples 0.5 s apart end at 1.5 s, before the 10 s run and its 2 s horizon; 80 at
    # 39.5 s cover it.
    err = _validate_recording(tmp_path, capsys, np.arange(samples) * 0.5)
    assert ("leader: the recording ends at 1.5 s" in err) is noted
    assert ("drives straight on at its last velocity" in err) is noted


@pytest.mark.parametrize(("first", "noted"), [(5.0, True), (0.0, False)])
def test_a_recording_that_starts_after_zero_is_noted(tmp_path, capsys, first, noted):
    # 80 samples 0.5 s apart from `first`: the run starts at 0 s, before a recording at 5 s;
    # with a byte-order mark, as spreadsheets save it: not part of the header's "t"
    err = _validate_recording(tmp_path, capsys, first + np.arange(80) * 0.5, "\ufefft,x,y")
    assert ("leader: the recording starts at 5 s and the run at 0 s" in err) is noted, err
    assert ("drives straight at its first velocity" in err) is noted


def test_a_folder_named_as_the_recording_is_refused_as_a_folder(tmp_path, capsys):
    (tmp_path / "rec.csv").mkdir()
    doc = yaml.safe_load((ROOT / "src/formation_mpc/scenarios/data/paper-fig2.yaml").read_text())
    doc["leader"] = {"path": "csv", "file": "rec.csv"}
    path = tmp_path / "rec.yaml"
    path.write_text(yaml.safe_dump(doc))
    assert main(["validate", str(path)]) == 2
    err = capsys.readouterr().err
    assert f"leader.file: {tmp_path / 'rec.csv'} is a folder, expected a CSV file" in err, err


def test_robustness_refuses_a_negative_seed_naming_the_option(capsys):
    with pytest.raises(SystemExit) as info:
        main(["robustness", "paper-fig2", "--seed", "-1"])
    assert info.value.code == 2
    assert "argument --seed: a whole number >= 0, got -1" in capsys.readouterr().err


def test_team_pattern_that_cannot_turn_is_warned(tmp_path, capsys):
    f = tmp_path / "tight.yaml"
    f.write_text(
        "name: tight-line\nmodel: team\nduration: 20\n"
        "robot: {d: 0.1, v_max: 0.8, w_max: pi/2}\n"
        "leader: {path: circle, center: [0, 0], radius: 1.0, rate: 0.3}\n"
        "pattern: {type: line, n: 10, spacing: 0.5, start_offset: [-0.5, 0]}\n"
        "mpc: {horizon: 2.0, step: 0.2, P: [0.5, 0.5], S: [1, 1], K: [0.8, 0.8]}\n"
    )
    assert main(["validate", str(f)]) == 0
    err = capsys.readouterr().err
    assert "f10 would need v = " in err and "> v_max" in err  # the outer robot
    assert "would need to circle the turn's centre" in err  # an inner one
    assert "at t = 0 s (over 0-20 s)" in err  # a steady turn: all along


def test_a_warning_names_every_interval_it_holds_in(tmp_path, capsys):
    f = tmp_path / "lemniscate.yaml"
    f.write_text(
        "name: lemniscate-wedge\nmodel: team\nduration: 60\n"
        "robot: {d: 0.1, v_max: 0.8, w_max: pi/2}\n"
        "leader: {path: lemniscate, center: [0, 0], size: 4.0, rate: 0.05, phase: 0}\n"
        "pattern: {type: wedge, n: 8, spacing: 0.58, start_offset: [-0.8, 0]}\n"
        "mpc: {horizon: 2.0, step: 0.2, P: [0.5, 0.5], S: [1, 1], K: [0.8, 0.8]}\n"
    )
    assert main(["validate", str(f)]) == 0
    (line,) = [ln for ln in capsys.readouterr().err.splitlines() if "backwards" in ln]
    assert line.endswith(" (over 15.6-20.5 s and 42.35-47.25 s)")


@pytest.mark.parametrize(
    ("exc", "status"),
    [(RuntimeError("solver died"), "failed"), (KeyboardInterrupt(), "interrupted")],
)
def test_a_run_stopped_midway_keeps_what_it_computed(tmp_path, monkeypatch, exc, status):
    from formation_mpc.mpc import FormationMPC

    real = FormationMPC.step
    calls = {"n": 0}

    def flaky(self, t, poses, leader):
        calls["n"] += 1
        if calls["n"] > 30:
            raise exc
        return real(self, t, poses, leader)

    monkeypatch.setattr(FormationMPC, "step", flaky)
    code = main(["run", "paper-fig2", "--out", str(tmp_path), "--quiet", "--no-plot"])
    assert code == (130 if status == "interrupted" else 1)
    m = json.loads((tmp_path / "metrics.json").read_text())
    assert m["status"] == status
    assert "t = 6.000 s" in m["reason"]
    cols = read_trajectory(tmp_path / "trajectory.csv")
    assert len(cols["t"]) == 31  # 30 completed steps and the poses where it stopped
    assert not list(tmp_path.glob(".*"))  # no temporary files left behind


def test_version(capsys):
    from formation_mpc import __version__

    with pytest.raises(SystemExit) as info:
        main(["--version"])
    assert info.value.code == 0
    assert capsys.readouterr().out.strip() == f"formation-mpc {__version__}"


def test_list_json(capsys):
    assert main(["list", "--json"]) == 0
    entries = json.loads(capsys.readouterr().out)
    by_name = {e["name"]: e for e in entries}
    assert by_name["paper-fig9"]["model"] == "l-l"
    assert by_name["paper-fig9"]["followers"] == ["j", "k"]
    assert all(set(e) == {"name", "description", "model", "followers"} for e in entries)


def _fake_metrics(n: int) -> dict:
    followers = {
        f"f{i}": {
            "settling_time": None if i % 5 == 0 else float(i),
            "final_error": {"l": 0.001 * i, "psi": 0.0},
        }
        for i in range(1, n + 1)
    }
    return {
        "scenario": "big",
        "controller": "team-mpc",
        "status": "completed",
        "followers": followers,
        "solve_ms": {"median": 1.5},
    }


def test_summary_line_stays_short_for_a_large_team():
    from formation_mpc.apps.run import summary_line

    line = summary_line(_fake_metrics(40))
    assert len(line) < 200
    assert "40 followers: 32 settled (last at 39.0 s), 8 never" in line
    assert "worst final |z| f40 4.00e-02, f39 3.90e-02, f38 3.80e-02" in line
    assert summary_line(_fake_metrics(3)).count("settled") == 3  # small teams: one by one


def test_progress_and_summary_name_the_controller_alike():
    from formation_mpc.apps.run import controller_label

    team = load_scenario("team-wedge-10")
    assert controller_label(team, "mpc") == "team-mpc"
    assert controller_label(load_scenario("paper-fig2"), "fl") == "fl"


def test_plain_progress_when_not_a_terminal(tmp_path, capsys):
    path = tmp_path / "s.yaml"
    text = (ROOT / "src/formation_mpc/scenarios/data/paper-fig2.yaml").read_text()
    path.write_text(text.replace("duration: 40.0", "duration: 1.0"))
    assert main(["run", str(path), "--out", str(tmp_path / "r"), "--no-plot"]) == 0
    assert "paper-fig2 [mpc]: step 5/5" in capsys.readouterr().err


HELD = {"kind": "saturation", "message": "a command held at its limit"}


@pytest.mark.parametrize(("warnings", "code"), [([HELD], 1), ([], 0)])
def test_strict_fails_on_warnings(tmp_path, monkeypatch, capsys, warnings, code):
    from formation_mpc.apps import run

    real = run.write_run

    def with_warnings(result, out, yaml_text=None):
        metrics = real(result, out, yaml_text)
        metrics["warnings"] = warnings
        return metrics

    monkeypatch.setattr(run, "write_run", with_warnings)
    path = tmp_path / "s.yaml"
    text = (ROOT / "src/formation_mpc/scenarios/data/paper-fig2.yaml").read_text()
    path.write_text(text.replace("duration: 40.0", "duration: 1.0"))
    argv = ["run", str(path), "--out", str(tmp_path / "r"), "--quiet", "--no-plot"]
    assert main([*argv, "--strict"]) == code
    assert main(argv) == 0  # without --strict, warnings do not fail the run
    if warnings:
        err = capsys.readouterr().err
        assert "--strict: 1 warning(s)" in err
        assert "warning: a command held at its limit" in err


def test_run_set_overrides_values_by_dotted_path(tmp_path, capsys):
    out = tmp_path / "r"
    argv = ["run", "paper-fig2", "--out", str(out), "--no-plot", "--quiet"]
    assert main([*argv, "--set", "duration=1", "--set", "followers[0].pose=[1, -0.8, pi/2]"]) == 0
    sc = load_scenario(str(out / "scenario.yaml"))
    assert sc.duration == 1.0
    assert sc.followers[0].pose == (1.0, -0.8, pytest.approx(np.pi / 2))


@pytest.mark.parametrize(
    ("change", "field"),
    [("mpc.horizon=0.3", "mpc.step"), ("robot.d=-1", "robot.d"), ("nokey", "--set")],
)
def test_run_set_refuses_a_bad_value_naming_the_field(tmp_path, capsys, change, field):
    out = tmp_path / "r"
    assert main(["run", "paper-fig2", "--out", str(out), "--quiet", "--set", change]) == 2
    assert f"{field}:" in capsys.readouterr().err
    assert not (out / "trajectory.csv").exists()


def test_the_paper_models_are_checked_for_feasibility_too(tmp_path, capsys):
    # A leader faster than v_max allows the slot was accepted in silence for l-psi and l-l.
    from formation_mpc.scenarios import load_scenario

    for name in ("paper-fig2", "paper-fig9"):
        assert main(["validate", name]) == 0
        assert "warning" not in capsys.readouterr().err  # the paper's scenarios are feasible
        slow = tmp_path / f"{name}-slow.yaml"
        slow.write_text(load_scenario(name).replace({"robot.v_max": 0.1}).to_yaml())
        assert main(["validate", str(slow)]) == 0
        err = capsys.readouterr().err
        assert "j would need v = " in err and "> v_max = 0.1 m/s" in err, err
    # and the run records the warned span, judged as a team's are
    out = tmp_path / "slow-run"
    assert main(["run", str(slow), "--out", str(out), "--quiet", "--set", "duration=2"]) == 0
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["run"]["warned_spans"] == [[0.0, 2.0]]
    assert metrics["recovery"] is not None


def test_set_can_mend_a_file_refused_by_itself(tmp_path, capsys):
    # The file alone is refused (robot.v_max); with the change set in it, it is valid.
    from formation_mpc.scenarios import load_scenario

    bad = tmp_path / "bad.yaml"
    doc = load_scenario("paper-fig2").to_dict()
    doc["robot"]["v_max"] = -1
    doc["duration"] = 0.4
    bad.write_text(yaml.safe_dump(doc))
    out = tmp_path / "r"
    assert main(["run", str(bad), "--out", str(out), "--quiet"]) == 2
    assert "robot.v_max" in capsys.readouterr().err
    argv = ["run", str(bad), "--out", str(out), "--quiet", "--set", "robot.v_max=0.8"]
    assert main(argv) == 0
    assert yaml.safe_load((out / "scenario.yaml").read_text())["robot"]["v_max"] == 0.8
    # A change that mends nothing leaves the file's own problem, named as in the file.
    assert main([*argv[:-1], "duration=0.6"]) == 2
    err = capsys.readouterr().err
    assert "robot.v_max" in err and "--set robot.v_max" not in err


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ("followers[5].pose=[0, 0, 0]", "--set followers[5].pose: cannot set: no list item [5]"),
        ("followers[-1].pose=[0, 0, 0]", "--set followers[-1].pose: cannot set: list items are "
         "counted from [0]"),
        ("mpc..horizon=1", "--set mpc..horizon: cannot set: an empty name between dots"),
        # Each of these was applied as if well formed.
        ("followers[0]]pose=[0, 0, 0]", "--set followers[0]]pose: cannot set: not a dotted path"),
        ("followers[0]name=z", "--set followers[0]name: cannot set: not a dotted path"),
        ("followers[00].pose=[0, 0, 0]", "--set followers[00].pose: cannot set: not a dotted"),
    ],
)  # fmt: skip
def test_a_set_path_that_cannot_be_set_names_the_file_and_the_option(tmp_path, capsys, change,
                                                                     message):  # fmt: skip
    out = tmp_path / "r"
    assert main(["run", "paper-fig2", "--out", str(out), "--quiet", "--set", change]) == 2
    assert capsys.readouterr().err.startswith(f"error: paper-fig2: {message}")


def test_the_time_left_is_paced_from_the_first_step_on(monkeypatch):
    from types import SimpleNamespace

    from formation_mpc.apps import run as run_app

    clock = iter([100.0, 101.0, 102.0])
    monkeypatch.setattr(run_app, "time", SimpleNamespace(monotonic=lambda: next(clock)))
    pace = run_app._Pace()
    # A first step that took long (a team's workers starting) gives no estimate ...
    assert pace.left(1, 11) == ""
    # ... the pace is 1 s a step from it on: 9 steps left after the second.
    assert pace.left(2, 11) == ", about 9 s left"
    assert pace.left(3, 11) == ", about 8 s left"


def test_avoidance_settings_without_effect_are_noted(tmp_path, capsys):
    # avoidance_order orders how robots keep clear of each other, avoidance_weight weighs
    # the soft terms: without a safety radius (and, for the weight, obstacles) neither does
    # anything, which used to pass in silence.
    f = tmp_path / "unused.yaml"
    f.write_text(
        "name: unused\nmodel: team\nduration: 10\n"
        "robot: {d: 0.1, v_max: 0.8, w_max: pi/2}\n"
        "leader: {path: line, start: [0, 0], heading: 0, speed: 0.25}\n"
        "pattern: {type: column, n: 3, spacing: 0.5}\n"
        "avoidance_order: mutual\navoidance_weight: 50\n"
        "mpc: {horizon: 2.0, step: 0.2, P: [0.5, 0.5], S: [1, 1], K: [0.8, 0.8]}\n"
    )
    assert main(["validate", str(f)]) == 0
    err = capsys.readouterr().err
    assert "avoidance_order: 'mutual' has no effect without safety_radius" in err
    assert "avoidance_weight: 50 has no effect without safety_radius or obstacles" in err
    # with a safety radius both act: no note
    f.write_text(f.read_text() + "safety_radius: 0.3\n")
    assert main(["validate", str(f)]) == 0
    assert "no effect" not in capsys.readouterr().err


@pytest.mark.parametrize(
    ("duration", "steps"), [(0.7, 4), (0.3, 2), (12.5, 63), (12.1, 61), (12.0, 60), (0.09, 0)]
)
def test_a_run_takes_the_nearest_whole_number_of_steps_a_half_rounding_up(duration, steps):
    from formation_mpc.sim.loop import run_steps

    # 0.7 / 0.2 is 3.4999... and 12.5 / 0.2 is 62.5: round() gave 3 and 62 (float error, and
    # half to even), so whether a half step ran depended on the numbers
    assert run_steps(duration, 0.2) == steps


def test_a_duration_off_the_step_grid_is_noted(tmp_path, capsys):
    doc = yaml.safe_load((ROOT / "src/formation_mpc/scenarios/data/paper-fig2.yaml").read_text())
    for duration, noted in ((0.7, True), (0.6, False)):
        doc["duration"] = duration
        path = tmp_path / "d.yaml"
        path.write_text(yaml.safe_dump(doc))
        assert main(["validate", str(path)]) == 0
        err = capsys.readouterr().err
        note = "duration: 0.7 s is 3.5 steps of 0.2 s; the run takes the nearest whole number, 4"
        assert (note in err) is noted, err


def test_starts_inside_the_safety_radius_or_an_obstacles_clearance_are_noted(tmp_path, capsys):
    # They used to pass validate in silence, and the run's first warning (a breach at 0 s)
    # read like a controller failure.
    doc = {
        "name": "close-starts",
        "model": "team",
        "duration": 10.0,
        "robot": {"d": 0.1, "v_max": 0.8, "w_max": "pi/2"},
        "leader": {"path": "line", "start": [0, 0], "heading": 0, "speed": 0.3},
        "followers": [
            {"name": "a", "pose": [-0.5, 0.1, 0], "leader": "leader", "l": 0.5, "psi": 2.5},
            {"name": "b", "pose": [-0.5, -0.05, 0], "leader": "leader", "l": 0.5, "psi": -2.5},
        ],
        "safety_radius": 0.3,
        "obstacles": [
            {"center": [-0.5, 0.3], "radius": 0.15},
            {"center": [-0.5, -0.3], "radius": 0.15},
        ],
        "mpc": {"horizon": 2.0, "step": 0.2, "P": [0.5, 0.5], "S": [1, 1], "K": [0.8, 0.8]},
    }
    path = tmp_path / "s.yaml"
    path.write_text(yaml.safe_dump(doc))
    assert main(["validate", str(path)]) == 0
    err = capsys.readouterr().err
    assert "a and b start 0.150 m apart, inside safety_radius = 0.3 m" in err, err
    # every robot that starts inside is named, each with its nearest obstacle
    assert (
        "2 robot(s) start inside the clearance of half the safety radius (0.15 m): "
        "a 0.050 m from obstacles[0]'s edge, b 0.100 m from obstacles[1]'s edge" in err
    ), err
    # apart, and clear of the edge: no note
    doc["followers"][1]["pose"] = [-0.5, -0.4, 0]
    doc["obstacles"] = [{"center": [-0.5, 0.6], "radius": 0.15}]
    path.write_text(yaml.safe_dump(doc))
    assert main(["validate", str(path)]) == 0
    assert "note:" not in capsys.readouterr().err


def test_an_interrupt_while_the_command_line_loads_exits_130_without_a_traceback(
    monkeypatch, capsys
):
    import builtins

    from formation_mpc import _entry

    real = builtins.__import__

    def interrupted(name, *args, **kwargs):
        # as a Ctrl-C in the second it takes to import CasADi and SciPy
        if name == "formation_mpc.cli":
            raise KeyboardInterrupt
        return real(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", interrupted)
    assert _entry.main() == 130
    assert capsys.readouterr().err == "interrupted: stopped while starting up; nothing written\n"


def test_the_package_imports_its_public_names_on_first_use():
    import subprocess
    import sys

    code = (
        "import sys, formation_mpc as f; light = 'casadi' not in sys.modules; "
        "from formation_mpc import FormationMPC, load_scenario; "
        "print(light, FormationMPC.__module__, set(f.__all__) <= set(dir(f)))"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=True
    ).stdout.split()
    assert out == ["True", "formation_mpc.mpc.controller", "True"], out


def test_the_package_lazy_names_are_its_all():
    import formation_mpc

    # __all__ is written out (for linters and readers); every name in it is importable lazily
    assert sorted(formation_mpc.__all__) == sorted(formation_mpc._WHERE)


def test_validate_with_debug_still_checks_every_file(tmp_path, capsys):
    # --debug re-raised at the first refused file, so the files after it went unchecked
    bad = tmp_path / "bad.yaml"
    doc = yaml.safe_load((ROOT / "src/formation_mpc/scenarios/data/paper-fig2.yaml").read_text())
    bad.write_text(yaml.safe_dump({**doc, "duration": -1.0}))
    assert main(["--debug", "validate", str(bad), "paper-fig3"]) == 2
    captured = capsys.readouterr()
    assert "Traceback (most recent call last)" in captured.err
    assert f"error: {bad}: duration:" in captured.err
    assert captured.out.startswith("paper-fig3: ok (paper-fig3, model ")


def test_a_duration_of_1e308_is_refused_not_an_internal_error(tmp_path, capsys):
    doc = yaml.safe_load((ROOT / "src/formation_mpc/scenarios/data/paper-fig2.yaml").read_text())
    path = tmp_path / "long.yaml"
    path.write_text(yaml.safe_dump({**doc, "duration": 1e308}))
    assert main(["validate", str(path)]) == 2
    err = capsys.readouterr().err
    assert "duration / mpc.step = inf control steps; at most 1000000" in err, err
    assert "internal error" not in err


def test_the_summary_line_names_a_teams_closest_robots_and_obstacle_edge():
    from formation_mpc.apps.run import summary_line

    metrics = {
        "scenario": "t",
        "controller": "team-mpc",
        "status": "completed",
        "followers": {},
        "closest": {
            "robots": {"distance": 0.3719, "time": 21.8, "pair": ["f1", "f3"]},
            "obstacle": {"distance": 0.1848, "time": 25.8, "robot": "f5", "obstacle": 0},
        },
    }
    line = summary_line(metrics)
    assert "closest robots 0.372 m (f1-f3), obstacle edge 0.185 m (f5)" in line, line
    metrics["closest"] = {"robots": {"distance": 0.5, "pair": None}, "obstacle": None}
    assert "closest robots 0.500 m;" in summary_line(metrics) + ";"
    del metrics["closest"]  # a paper model's run
    assert "closest" not in summary_line(metrics)
