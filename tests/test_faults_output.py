"""Output faults: every file-system problem is one line and exit 1, and keeps what was written.

Read-only places and a small full file system are real mounts when the tests may mount
(root in a container); otherwise the same faults are forced by making the writer raise the
errno the kernel would.
"""

from __future__ import annotations

import errno
import json
import os
import subprocess
from pathlib import Path

import pytest

from formation_mpc.cli import main
from formation_mpc.results.files import results_folder

ROOT = Path(__file__).resolve().parents[1]
FIG2 = ROOT / "src/formation_mpc/scenarios/data/paper-fig2.yaml"


@pytest.fixture
def short(tmp_path: Path) -> Path:
    """paper-fig2 for 2 s (10 steps)."""
    path = tmp_path / "short.yaml"
    path.write_text(FIG2.read_text().replace("duration: 40.0", "duration: 2.0"))
    return path


def _mount(*args: str) -> bool:
    try:
        done = subprocess.run(["mount", *args], capture_output=True, timeout=10, check=False)
    except (OSError, subprocess.TimeoutExpired):
        return False
    return done.returncode == 0


def _umount(path: Path) -> None:
    subprocess.run(["umount", str(path)], capture_output=True, timeout=10, check=False)


@pytest.fixture
def readonly(tmp_path: Path):
    """A read-only folder: a read-only bind mount, or a folder without write permission."""
    place = tmp_path / "ro"
    place.mkdir()
    if os.geteuid() == 0:
        if not _mount("--bind", str(place), str(place)):
            pytest.skip("cannot make a read-only place as root without mount rights")
        if not _mount("-o", "remount,bind,ro", str(place)):
            _umount(place)
            pytest.skip("cannot remount read-only")
        try:
            yield place
        finally:
            _umount(place)
    else:
        place.chmod(0o555)
        try:
            yield place
        finally:
            place.chmod(0o755)


@pytest.fixture
def tiny_fs(tmp_path: Path):
    """A 300 kB file system (tmpfs), or a skip where the test may not mount."""
    place = tmp_path / "tiny"
    place.mkdir()
    if not _mount("-t", "tmpfs", "-o", "size=300k", "tmpfs", str(place)):
        pytest.skip("cannot mount a small tmpfs here")
    try:
        yield place
    finally:
        _umount(place)


def _one_error(capsys) -> str:
    """The one ``error:`` line of stderr; no traceback."""
    err = capsys.readouterr().err
    assert "Traceback" not in err
    lines = [ln for ln in err.splitlines() if ln.startswith("error:")]
    assert len(lines) == 1, err
    return lines[0]


def _run(short: Path, out: Path, *extra: str) -> int:
    return main(["run", str(short), "--out", str(out), "--quiet", *extra])


def test_read_only_place_is_refused_at_the_door(short, readonly, capsys):
    assert _run(short, readonly / "r") == 1
    assert "read-only file system" in _one_error(capsys) or os.geteuid() != 0


def test_parent_that_is_a_file(short, tmp_path, capsys):
    (tmp_path / "afile").write_text("x")
    assert _run(short, tmp_path / "afile" / "r") == 1
    assert "is a file, not a folder" in _one_error(capsys)


def test_out_naming_an_existing_file(short, tmp_path, capsys):
    (tmp_path / "afile").write_text("x")
    assert _run(short, tmp_path / "afile") == 1
    assert "exists and is not a folder" in _one_error(capsys)
    assert (tmp_path / "afile").read_text() == "x"


def test_name_too_long(short, tmp_path, capsys):
    assert _run(short, tmp_path / ("a" * 300)) == 1
    assert "file name too long" in _one_error(capsys)


def test_full_file_system_is_refused_before_the_run(short, tiny_fs, capsys):
    assert _run(short, tiny_fs / "r") == 1
    line = _one_error(capsys)
    assert "not enough free space" in line and "are free" in line
    assert not (tiny_fs / "r").exists()  # nothing made, nothing left


def test_disk_full_while_writing_the_trajectory(short, tmp_path, monkeypatch, capsys):
    real = Path.write_bytes

    def full(self, data):
        if self.name.startswith(".trajectory.csv."):
            real(self, data[:100])  # the disk fills midway
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        return real(self, data)

    monkeypatch.setattr(Path, "write_bytes", full)
    out = tmp_path / "r"
    assert _run(short, out) == 1
    assert "trajectory.csv: no space left on the device" in _one_error(capsys)
    assert not list(out.glob(".*"))  # no temporary file left
    assert not (out / "trajectory.csv").exists()  # and no half of one


def test_a_failed_write_saves_the_run_elsewhere_and_says_where(
    short, tmp_path, monkeypatch, capsys
):
    # The run had computed everything; a write into its folder failing lost all of it.
    real = Path.write_bytes
    out = tmp_path / "r"

    def full_there(self, data):
        if self.parent == out and self.name.startswith(".trajectory.csv."):
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        return real(self, data)

    monkeypatch.setattr(Path, "write_bytes", full_there)
    monkeypatch.setenv("TMPDIR", str(tmp_path / "spare"))
    (tmp_path / "spare").mkdir()
    import tempfile

    monkeypatch.setattr(tempfile, "tempdir", None)  # TMPDIR is read again
    assert _run(short, out) == 1
    line = _one_error(capsys)
    assert "trajectory.csv: no space left on the device; the run's files are in " in line
    (spare,) = (tmp_path / "spare").iterdir()
    assert str(spare) in line
    assert json.loads((spare / "metrics.json").read_text())["status"] == "completed"
    assert (spare / "trajectory.csv").is_file() and (spare / "scenario.yaml").is_file()


def test_a_run_file_name_taken_by_a_folder_is_refused_before_the_run(short, tmp_path, capsys):
    out = tmp_path / "r"
    (out / "trajectory.csv").mkdir(parents=True)
    assert _run(short, out) == 1
    assert "trajectory.csv: is in the way, not a file" in _one_error(capsys)
    assert not (out / "metrics.json").exists()


def test_disk_full_while_drawing_keeps_the_run_and_says_so(short, tmp_path, monkeypatch, capsys):
    from matplotlib.figure import Figure

    def full(self, *args, **kwargs):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(Figure, "savefig", full)
    out = tmp_path / "r"
    assert _run(short, out) == 1
    line = _one_error(capsys)
    assert "figure.png" in line and "no space left" in line
    m = json.loads((out / "metrics.json").read_text())
    assert m["status"] == "completed"
    assert "no space left" in m["figure_error"]
    assert (out / "trajectory.csv").is_file() and (out / "scenario.yaml").is_file()
    assert not (out / "figure.png").exists()
    assert not list(out.glob(".*"))


def test_read_only_file_system_raised_by_the_writer(short, tmp_path, monkeypatch, capsys):
    import tempfile

    from formation_mpc.results import files

    real = tempfile.mkstemp

    def readonly(*args, **kwargs):
        if kwargs.get("prefix", "").startswith(".trajectory"):
            raise OSError(errno.EROFS, os.strerror(errno.EROFS))
        return real(*args, **kwargs)

    monkeypatch.setattr(files.tempfile, "mkstemp", readonly)
    assert _run(short, tmp_path / "r") == 1
    line = _one_error(capsys)
    assert "trajectory.csv: read-only file system" in line


@pytest.fixture(scope="module")
def done(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("done")
    text = FIG2.read_text().replace("duration: 40.0", "duration: 2.0")
    (out / "s.yaml").write_text(text)
    assert main(["run", str(out / "s.yaml"), "--out", str(out / "r"), "--quiet"]) == 0
    return out / "r"


def test_plot_and_animate_into_a_read_only_place(done, readonly, capsys):
    assert main(["plot", str(done), "--out", str(readonly / "f.png")]) == 1
    line = _one_error(capsys)
    assert str(readonly / "f.png") in line
    assert main(["animate", str(done), "--out", str(readonly / "a.gif"), "--fps", "2"]) == 1
    assert str(readonly / "a.gif") in _one_error(capsys)


def test_plot_of_a_trajectory_cut_mid_row(done, tmp_path, capsys):
    cut = tmp_path / "cut"
    cut.mkdir()
    for name in ("metrics.json", "scenario.yaml"):
        (cut / name).write_bytes((done / name).read_bytes())
    text = (done / "trajectory.csv").read_bytes()
    (cut / "trajectory.csv").write_bytes(text[: len(text) - 40])
    assert main(["plot", str(cut)]) == 2
    assert "cut short" in _one_error(capsys)
    assert not (cut / "figure.png").exists()


def test_no_plot_into_an_old_folder_removes_the_old_figure(done, tmp_path, short):
    out = tmp_path / "again"
    out.mkdir()
    for f in done.iterdir():
        (out / f.name).write_bytes(f.read_bytes())
    (out / "animation.gif").write_bytes(b"GIF89a")
    assert _run(short, out, "--no-plot") == 0
    assert sorted(p.name for p in out.iterdir()) == [
        "metrics.json",
        "scenario.yaml",
        "trajectory.csv",
    ]


def test_stray_temporaries_of_a_killed_run_are_removed(short, tmp_path):
    out = tmp_path / "r"
    out.mkdir()
    for stray in (".trajectory.csv.x1y2.csv", ".metrics.json.ab.json", ".figure.png.q.tmp"):
        (out / stray).write_bytes(b"")
    (out / ".lock").write_text("999999\n")  # a lock file whose run is gone
    (out / "notes.txt").write_text("mine")
    assert _run(short, out, "--no-plot") == 0
    assert sorted(p.name for p in out.iterdir()) == [
        "metrics.json",
        "notes.txt",
        "scenario.yaml",
        "trajectory.csv",
    ]


def test_a_folder_held_by_another_run(short, tmp_path, capsys):
    out = tmp_path / "r"
    with results_folder(out):
        assert _run(short, out) == 1
    line = _one_error(capsys)
    assert str(out) in line and f"pid {os.getpid()}" in line
    assert not list(out.iterdir())  # the refused run wrote nothing


def test_no_traceback_for_an_unexpected_error(short, tmp_path, monkeypatch, capsys):
    from formation_mpc.apps import run

    def broken(*args, **kwargs):
        raise KeyError("boom")

    monkeypatch.setattr(run, "simulate", broken)
    assert _run(short, tmp_path / "r") == 1
    line = _one_error(capsys)
    assert "internal error" in line and "--debug" in line
    # --debug shows where it came from, with the same exit status
    assert main(["--debug", "run", str(short), "--out", str(tmp_path / "r2"), "--quiet"]) == 1
    err = capsys.readouterr().err
    assert "Traceback (most recent call last)" in err and "KeyError: 'boom'" in err
