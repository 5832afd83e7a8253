"""Results files: the one atomic writer, and reading back a results folder or refusing it."""

from __future__ import annotations

import json
import stat

import numpy as np
import pytest

from formation_mpc.core.errors import FormationMPCError, ResultsError
from formation_mpc.results import SimResult
from formation_mpc.results.files import (
    atomic_path,
    atomic_write_bytes,
    atomic_write_text,
    load_result,
    write_run,
)


def _result() -> SimResult:
    k = 4
    t = np.arange(k + 1) * 0.5
    return SimResult(
        name="tiny",
        model="l-psi",
        step=0.5,
        times=t,
        leader_poses=np.column_stack([t, 0 * t, 0 * t]),
        leader_inputs=np.column_stack([1 + 0 * t, 0 * t]),
        follower_names=["j"],
        follower_poses=np.column_stack([t - 1, 0 * t + 0.1, 0 * t])[:, None, :],
        commands=np.tile([[[1.0, 0.0]]], (k, 1, 1)),
        state_names=["l_ij", "psi_ij"],
        angle_states=[False, True],
        states=np.column_stack([1 + 0 * t, np.pi + 0 * t]),
        desired=np.array([1.0, np.pi]),
        limits={"v_min": 0.0, "v_max": 2.0, "w_max": 1.0, "d": 0.1},
        diagnostics={"status": ["ok"] * k, "solve_ms": [0.1] * k},
        controller="mpc",
        stage_weights=[1.0, 1.0],
    )


def test_atomic_text_and_bytes_replace_and_leave_nothing_else(tmp_path):
    dest = tmp_path / "sub" / "a.txt"
    atomic_write_text(dest, "x\r\ny\n")
    assert dest.read_bytes() == b"x\r\ny\n"
    atomic_write_bytes(dest, b"\x00\x01")
    assert dest.read_bytes() == b"\x00\x01"
    assert stat.S_IMODE(dest.stat().st_mode) == 0o644
    assert [p.name for p in dest.parent.iterdir()] == ["a.txt"]


def test_atomic_path_gives_a_name_in_the_same_folder(tmp_path):
    dest = tmp_path / "movie.gif"
    with atomic_path(dest) as tmp:
        assert tmp.parent == tmp_path
        assert tmp.suffix == ".gif"
        assert not dest.exists()
        tmp.write_bytes(b"GIF89a")
    assert dest.read_bytes() == b"GIF89a"
    with atomic_path(dest, suffix=".part") as tmp:
        assert tmp.suffix == ".part"
        tmp.write_bytes(b"new")
    assert [p.name for p in tmp_path.iterdir()] == ["movie.gif"]


def test_atomic_path_failure_keeps_the_old_file(tmp_path):
    dest = tmp_path / "out.png"
    dest.write_bytes(b"old")
    with pytest.raises(OSError, match="disk full"), atomic_path(dest) as tmp:
        tmp.write_bytes(b"half")
        raise OSError("disk full")
    assert dest.read_bytes() == b"old"
    assert [p.name for p in tmp_path.iterdir()] == ["out.png"]


def test_write_then_load_round_trips(tmp_path):
    res = _result()
    write_run(res, tmp_path)
    back = load_result(tmp_path)
    assert back.follower_names == ["j"]
    np.testing.assert_array_equal(back.follower_poses, res.follower_poses)
    np.testing.assert_array_equal(back.commands, res.commands)
    assert back.diagnostics["status"] == ["ok"] * 4
    assert back.diagnostics["solve_ms"] == [0.1] * 4


def test_missing_file_is_file_not_found(tmp_path):
    with pytest.raises(FileNotFoundError, match=r"trajectory\.csv"):
        load_result(tmp_path)
    # A missing folder, or a file, said "no trajectory.csv" too.
    with pytest.raises(FileNotFoundError, match=r"nothere: no such folder$"):
        load_result(tmp_path / "nothere")
    (tmp_path / "f.txt").write_text("x")
    with pytest.raises(FileNotFoundError, match=r"f\.txt: a file, not a results folder$"):
        load_result(tmp_path / "f.txt")


@pytest.mark.parametrize(
    ("breakage", "match"),
    [
        (lambda d: (d / "metrics.json").write_text("{not json"), "not JSON"),
        (lambda d: (d / "metrics.json").write_text('{"status": "completed"}'), "no 'run'"),
        (lambda d: (d / "trajectory.csv").write_text(""), "empty file"),
        (lambda d: (d / "trajectory.csv").write_text("t,leader_x\n0,0\n"), "no column"),
        (
            lambda d: (d / "metrics.json").write_text(
                json.dumps({"run": {"name": "x", "step": 0.1}})
            ),
            "missing model",
        ),
    ],
)
def test_broken_folder_is_a_results_error_naming_the_file(tmp_path, breakage, match):
    write_run(_result(), tmp_path)
    breakage(tmp_path)
    with pytest.raises(ResultsError, match=match) as info:
        load_result(tmp_path)
    assert isinstance(info.value, FormationMPCError)
    assert isinstance(info.value, ValueError)
    assert info.value.path.startswith(str(tmp_path))


def test_a_cell_that_is_not_a_number_is_a_results_error(tmp_path):
    write_run(_result(), tmp_path)
    csv = tmp_path / "trajectory.csv"
    lines = csv.read_text().splitlines()
    lines[1] = "zero" + lines[1][lines[1].index(",") :]
    csv.write_text("\n".join(lines) + "\n")
    with pytest.raises(ResultsError, match="zero"):
        load_result(tmp_path)


# ---------------------------------------------------------------------------- corrupted folders
def _rewrite_csv(folder, change):
    """Rewrite ``trajectory.csv`` by ``change(lines) -> lines`` (lines without their ends)."""
    csv = folder / "trajectory.csv"
    csv.write_text("\n".join(change(csv.read_text().splitlines())) + "\n")
    return csv


def _set_cell(lines, row, column, value):
    """``lines`` with the cell of data row ``row`` (0: the first) in ``column`` set."""
    header = lines[0].split(",")
    cells = lines[row + 1].split(",")
    cells[header.index(column)] = value
    return [*lines[: row + 1], ",".join(cells), *lines[row + 2 :]]


def _refused(folder, match):
    with pytest.raises(ResultsError, match=match) as info:
        load_result(folder)
    return info.value


def test_a_trajectory_with_only_its_header_has_no_data_rows(tmp_path):
    write_run(_result(), tmp_path)
    csv = _rewrite_csv(tmp_path, lambda lines: lines[:1])
    err = _refused(tmp_path, "no data rows")
    assert err.path == str(csv)


@pytest.mark.parametrize(
    ("value", "match"),
    [
        ("1e308", r"line 3: j_x is 1e308 m, beyond the ±1e12 m no run reaches"),
        ("-1e13", r"line 3: j_x is -1e13 m, beyond"),
        ("nan", r"line 3: j_x is not finite \(nan\)"),
        ("inf", r"line 3: j_x is not finite \(inf\)"),
        ("", r"line 3: j_x is empty"),
    ],
)
def test_a_pose_that_cannot_be_drawn_is_refused_naming_line_and_column(tmp_path, value, match):
    write_run(_result(), tmp_path)
    csv = _rewrite_csv(tmp_path, lambda lines: _set_cell(lines, 1, "j_x", value))
    assert _refused(tmp_path, match).path == str(csv)


def test_the_earliest_bad_line_is_named_whatever_its_column(tmp_path):
    write_run(_result(), tmp_path)
    _rewrite_csv(
        tmp_path,
        lambda lines: _set_cell(_set_cell(lines, 3, "leader_x", "inf"), 1, "j_y", "-1e308"),
    )
    _refused(tmp_path, r"line 3: j_y is -1e308 m")


def test_poses_far_but_within_reach_are_read(tmp_path):
    write_run(_result(), tmp_path)
    _rewrite_csv(tmp_path, lambda lines: _set_cell(lines, 1, "j_x", "2e7"))
    assert load_result(tmp_path).follower_poses[1, 0, 0] == 2e7


def test_a_cell_that_is_not_a_number_names_its_line_and_column(tmp_path):
    write_run(_result(), tmp_path)
    _rewrite_csv(tmp_path, lambda lines: _set_cell(lines, 2, "l_ij", "abc"))
    _refused(tmp_path, r"trajectory\.csv: line 4: l_ij is not a number \('abc'\)")


@pytest.mark.parametrize(
    ("times", "match"),
    [
        (["0.0", "1.0", "0.5"], r"line 4: t is 0\.5, not after the 1\.0 of line 3"),
        (["0.0", "1e300"], r"line 3: t is 1e300 s, beyond"),
        (["0.0", "inf"], r"line 3: t is not finite"),
    ],
)
def test_times_must_be_finite_and_increase(tmp_path, times, match):
    write_run(_result(), tmp_path)

    def change(lines):
        for row, t in enumerate(times):
            lines = _set_cell(lines, row, "t", t)
        return lines

    _rewrite_csv(tmp_path, change)
    _refused(tmp_path, match)


def test_a_status_that_is_not_a_string_names_the_field(tmp_path):
    write_run(_result(), tmp_path)
    path = tmp_path / "metrics.json"
    metrics = json.loads(path.read_text())
    metrics["status"] = 5
    path.write_text(json.dumps(metrics))
    err = _refused(tmp_path, r"metrics\.json: status: expected a string, got 5$")
    assert err.path == str(path)


@pytest.mark.parametrize(
    ("key", "value", "match"),
    [
        # Each was an internal error in plot and animate (IndexError, AttributeError).
        ("angle_states", [False], r"angle_states: expected 2 true/false values, got \[false\]"),
        ("desired", [0.5], r"desired: expected 2 numbers, got \[0.5\]"),
        ("desired", ["a", 1], r"desired: expected 2 numbers"),
        ("links", "x", r'links: expected a list of links, got "x"'),
        ("limits", {"v_max": "a"}, r"limits: expected numbers v_min, v_max, w_max and d"),
        ("follower_names", 5, r"follower_names: expected a list of names, got 5"),
        ("obstacles", [[1, 2]], r"obstacles: expected a list of \[x, y, radius\]"),
        ("step", "0.2", r'step: expected a number > 0, got "0.2"'),
    ],
)
def test_a_run_section_edited_out_of_shape_names_the_field(tmp_path, key, value, match):
    write_run(_result(), tmp_path)
    path = tmp_path / "metrics.json"
    metrics = json.loads(path.read_text())
    metrics["run"][key] = value
    path.write_text(json.dumps(metrics))
    err = _refused(tmp_path, rf"metrics\.json: run section: {match}")
    assert err.path == str(path)


def test_a_trajectory_that_is_not_utf8_names_the_byte_and_line(tmp_path):
    write_run(_result(), tmp_path)
    csv = tmp_path / "trajectory.csv"
    text = csv.read_bytes()
    csv.write_bytes(text + b"\xff\xfe\x00garbage\n")
    lines = text.count(b"\n") + 1
    err = _refused(tmp_path, rf"not UTF-8 text \(byte 0xff at line {lines}, offset {len(text)}\)")
    assert err.path == str(csv)


def test_a_column_named_twice_is_refused_as_such(tmp_path):
    write_run(_result(), tmp_path)
    _rewrite_csv(tmp_path, lambda lines: [lines[0].replace("j_y", "j_x"), *lines[1:]])
    _refused(tmp_path, r"trajectory\.csv: column j_x appears twice$")


@pytest.mark.parametrize("extra", [-3, 2])
def test_a_row_of_the_wrong_length_in_the_middle_names_its_line(tmp_path, extra):
    write_run(_result(), tmp_path)
    width = len((tmp_path / "trajectory.csv").read_text().splitlines()[0].split(","))

    def change(lines):
        cells = lines[3].split(",")
        cells = cells[:extra] if extra < 0 else cells + ["1"] * extra
        return [*lines[:3], ",".join(cells), *lines[4:]]

    _rewrite_csv(tmp_path, change)
    _refused(tmp_path, rf"line 4 has {width + extra} values, the header {width}$")


@pytest.mark.parametrize("keep_end", [True, False])
def test_a_last_row_cut_short_is_still_called_cut_short(tmp_path, keep_end):
    write_run(_result(), tmp_path)
    csv = tmp_path / "trajectory.csv"
    text = csv.read_text()
    cut = text[: text.rindex(",", 0, len(text) - 10)]
    csv.write_text(cut + ("\n" if keep_end else ""))
    _refused(tmp_path, r"cut short: its last row is incomplete")


def test_a_long_last_row_is_not_taken_for_one_cut_short(tmp_path):
    write_run(_result(), tmp_path)
    _rewrite_csv(tmp_path, lambda lines: [*lines[:-1], lines[-1] + ",1"])
    _refused(tmp_path, r"line 6 has \d+ values, the header \d+$")


def test_blank_lines_are_skipped_and_the_lines_after_them_counted(tmp_path):
    write_run(_result(), tmp_path)
    good = (tmp_path / "trajectory.csv").read_text().splitlines()
    _rewrite_csv(tmp_path, lambda lines: [*lines[:2], "", *lines[2:], ""])
    assert len(load_result(tmp_path).times) == 5
    bad = _set_cell(good, 1, "j_x", "nan")  # the second data row, line 3 of the file
    _rewrite_csv(tmp_path, lambda lines: [*bad[:2], "", *bad[2:]])
    _refused(tmp_path, r"line 4: j_x is not finite")  # the blank line 3 counts


@pytest.mark.parametrize(
    ("breakage", "message"),
    [
        (lambda d: _rewrite_csv(d, lambda lines: lines[:1]), "trajectory.csv: no data rows"),
        (
            lambda d: _rewrite_csv(
                d, lambda lines: _set_cell(_set_cell(lines, 1, "j_x", "1e308"), 1, "j_y", "-1e308")
            ),
            "trajectory.csv: line 3: j_x is 1e308 m",
        ),
        (
            lambda d: (d / "trajectory.csv").write_bytes(
                (d / "trajectory.csv").read_bytes() + b"\xff\xfe"
            ),
            "trajectory.csv: not UTF-8 text (byte 0xff",
        ),
    ],
)
@pytest.mark.parametrize("certificate", [False, True])
def test_plot_refuses_a_corrupted_folder_with_exit_2_and_the_file(
    tmp_path, capsys, breakage, message, certificate
):
    from formation_mpc.cli import main

    write_run(_result(), tmp_path)
    breakage(tmp_path)
    extra = ["--certificate"] if certificate else []
    assert main(["plot", str(tmp_path), "--out", str(tmp_path / "f.png"), *extra]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: ") and message in err[0]
    assert str(tmp_path) in err[0] and "Traceback" not in err[0]
    assert not (tmp_path / "f.png").exists()


def test_plot_refuses_a_status_that_is_not_a_string(tmp_path, capsys):
    from formation_mpc.cli import main

    write_run(_result(), tmp_path)
    path = tmp_path / "metrics.json"
    path.write_text(path.read_text().replace('"status": "completed"', '"status": 5'))
    assert main(["plot", str(tmp_path), "--out", str(tmp_path / "f.png")]) == 2
    assert capsys.readouterr().err.strip() == f"error: {path}: status: expected a string, got 5"


@pytest.mark.parametrize("name", ["trajectory.csv", "metrics.json"])
def test_an_unreadable_file_is_a_results_error_naming_it(tmp_path, monkeypatch, name):
    import builtins
    from pathlib import Path

    write_run(_result(), tmp_path)
    real_open, real_read_text = builtins.open, Path.read_text

    def refuse(file):
        if Path(file).name == name:
            raise PermissionError(13, "Permission denied", str(file))

    def guarded_open(file, *args, **kwargs):
        refuse(file)
        return real_open(file, *args, **kwargs)

    def guarded_read_text(self, *args, **kwargs):
        refuse(self)
        return real_read_text(self, *args, **kwargs)

    monkeypatch.setattr(builtins, "open", guarded_open)
    monkeypatch.setattr(Path, "read_text", guarded_read_text)
    err = _refused(tmp_path, "permission denied$")
    assert err.path == str(tmp_path / name)
