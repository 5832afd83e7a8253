"""``formation-mpc validate``: every bad scenario file is refused by field, without a traceback."""

from __future__ import annotations

from pathlib import Path

import pytest

from formation_mpc.cli import main
from formation_mpc.scenarios import registered_names

BAD_DIR = Path(__file__).parent / "bad_scenarios"
BAD_FILES = sorted(BAD_DIR.glob("*.yaml"))


def _expected_field(path: Path) -> str:
    first = path.read_text(encoding="utf-8").splitlines()[0]
    assert first.startswith("# expect: "), f"{path.name} must start with '# expect: <field>'"
    return first.removeprefix("# expect: ").strip()


def test_there_are_bad_files() -> None:
    assert len(BAD_FILES) >= 40


@pytest.mark.parametrize("path", BAD_FILES, ids=[p.stem for p in BAD_FILES])
def test_validate_refuses_bad_file(path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    expected = _expected_field(path)
    status = main(["validate", str(path)])
    out, err = capsys.readouterr()
    assert status == 2, err
    assert out == ""
    assert "Traceback" not in err
    assert path.name in err
    lines = err.splitlines()
    assert lines, "nothing on stderr"
    prefix = f"error: {path}: "
    assert all(line.startswith(prefix) for line in lines), err
    # each line is "error: <file>: <field>: <message>", the message saying what is allowed
    fields = [line.removeprefix(prefix).split(": ", 1)[0] for line in lines]
    assert expected in fields, err
    assert all(len(line.removeprefix(prefix).split(": ", 1)) == 2 for line in lines), err


@pytest.mark.parametrize("path", BAD_FILES, ids=[p.stem for p in BAD_FILES])
def test_validate_with_debug_shows_the_traceback_and_keeps_the_status(
    path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # --debug adds the traceback; a refused file still exits 2, as without it
    assert main(["--debug", "validate", str(path)]) == 2
    err = capsys.readouterr().err
    assert "Traceback (most recent call last)" in err
    errors = [line for line in err.splitlines() if line.startswith("error: ")]
    assert any(_expected_field(path) in line for line in errors), err


@pytest.mark.parametrize("name", registered_names())
def test_validate_accepts_registered_scenario(
    name: str, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["validate", name]) == 0
    out, err = capsys.readouterr()
    assert out.startswith(f"{name}: ok ({name}, model ")
    assert err == ""


def test_validate_accepts_all_registered_scenarios_at_once(
    capsys: pytest.CaptureFixture[str],
) -> None:
    names = registered_names()
    assert len(names) == 13  # eight paper figures, five team scenarios (one a stress test)
    assert main(["validate", *names]) == 0
    out, err = capsys.readouterr()
    assert [line.split(":")[0] for line in out.splitlines()] == names
    assert err == ""


def test_validate_checks_every_file_and_exits_2_if_one_is_bad(
    capsys: pytest.CaptureFixture[str],
) -> None:
    bad = BAD_DIR / "ll-pattern-impossible.yaml"
    other = BAD_DIR / "d-not-positive.yaml"
    assert main(["validate", "paper-fig2", str(bad), "paper-fig3", str(other)]) == 2
    out, err = capsys.readouterr()
    # The good files after a bad one are checked too, and each bad one gets its lines.
    assert [line.split(":")[0] for line in out.splitlines()] == ["paper-fig2", "paper-fig3"]
    assert f"error: {bad}: formation.l_jk: " in err
    assert f"error: {other}: robot.d: " in err


def test_disturbed_scenario_file_validates(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    good = (BAD_DIR / "disturbances-leader-loss-one.yaml").read_text(encoding="utf-8")
    good = good.replace("disturbances: {leader_loss: 1}", "disturbances: {leader_loss: 0.5}")
    file = tmp_path / "disturbed.yaml"
    file.write_text(good, encoding="utf-8")
    assert main(["validate", str(file)]) == 0
    out, err = capsys.readouterr()
    assert out.startswith(f"{file}: ok (bad, model l-psi")
    assert err == ""
