"""Scenario files: the expression parser, the schema, the registry and the paper's scenarios."""

from __future__ import annotations

import copy
import math
from importlib import resources
from pathlib import Path
from types import MappingProxyType
from typing import Any, get_args

import numpy as np
import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pydantic import ValidationError

from formation_mpc.core.errors import ScenarioError
from formation_mpc.core.robot import RobotSpec
from formation_mpc.formations import MODELS
from formation_mpc.scenarios import (
    LEADER_MODELS,
    MIN_START_SEPARATION,
    N_FOLLOWERS,
    N_STATES,
    STATE_NAMES,
    DisturbancesConfig,
    Scenario,
    list_scenarios,
    load_scenario,
    load_scenario_text,
    parse_number,
    registered_names,
    scenario_from_dict,
)

PI = math.pi
BAD_DIR = Path(__file__).parent / "bad_scenarios"

ISSUE_YAML = """\
name: paper-fig2
description: l-psi control, circle leader, follower starts at (1, -0.8, pi/2)
model: l-psi            # l-psi | l-l
duration: 40.0          # simulated seconds
robot: {d: 0.1, v_max: 0.8, w_max: pi/2}   # v_min is 0
leader: {path: circle, center: [0, 0], radius: 0.8, rate: 0.5, phase: 0}
followers:              # l-psi: one follower (j); l-l: two (j, then k)
  - {name: j, pose: [1.0, -0.8, pi/2]}
formation: {l_ij: 0.5, psi_ij: pi}          # l-l adds l_ik and l_jk
mpc: {horizon: 2.0, step: 0.2, max_iterations: 5, P: [0.5, 0.5], S: [1, 1], K: [0.8, 0.8], terminal_region: true}
"""  # noqa: E501 - the issue's text, verbatim

CIRCLE = {"path": "circle", "center": [0.0, 0.0], "radius": 0.8, "rate": 0.5, "phase": 0.0}
SINUSOID = {
    "path": "sinusoid",
    "x0": PI / 5,
    "speed": 0.2,
    "amplitude": 1.0,
    "wavenumber": 1.0,
    "y0": 0.0,
}
LL_PATTERN = [0.5, 3 * PI / 4, 0.5, 0.5 * math.sqrt(2)]

#: MODEL_NOTES' table of the paper's simulations:
#: figure -> (model, leader, pattern, poses, T, delta).
PAPER_TABLE = {
    2: ("l-psi", CIRCLE, [0.5, PI], [(1, -0.8, PI / 2)], 2.0, 0.2),
    3: ("l-psi", CIRCLE, [0.5, PI], [(0.4, -0.4, PI / 2)], 2.0, 0.2),
    4: ("l-psi", CIRCLE, [0.5, PI], [(1.5, -0.8, PI)], 2.0, 0.2),
    5: ("l-psi", SINUSOID, [0.5, 3 * PI / 4], [(1, 2, 0)], 2.0, 0.2),
    6: ("l-psi", SINUSOID, [0.5, 3 * PI / 4], [(1, 2, 0)], 1.0, 0.1),
    7: ("l-l", CIRCLE, LL_PATTERN, [(0.8, -0.4, PI / 2), (0.8, -0.8, PI / 2)], 2.0, 0.2),
    8: ("l-l", CIRCLE, LL_PATTERN, [(1, -0.4, PI), (0.9, -0.8, 3 * PI / 4)], 2.0, 0.2),
    9: ("l-l", SINUSOID, LL_PATTERN, [(0.5, 1, 0), (1, 0, PI / 2)], 2.0, 0.2),
}


def _has_paths() -> bool:
    try:
        import formation_mpc.leaders.paths  # noqa: F401
    except ModuleNotFoundError:
        return False
    return True


needs_paths = pytest.mark.skipif(not _has_paths(), reason="leaders.paths not available")


def _problem_fields(exc: ScenarioError) -> list[str]:
    return [field for field, _ in exc.problems]


def _raw_registered(name: str) -> dict[str, Any]:
    text = resources.files("formation_mpc.scenarios").joinpath("data", f"{name}.yaml").read_text()
    return yaml.safe_load(text)


# --------------------------------------------------------------------------- expressions
@pytest.mark.parametrize(
    ("text", "value"),
    [
        ("pi/2", PI / 2),
        ("3*pi/4", 3 * PI / 4),
        ("0.5*sqrt(2)", 0.5 * math.sqrt(2)),
        ("-pi", -PI),
        ("  +2 ** -1 ", 0.5),
        ("(1 + 2) * 3", 9.0),
        ("atan2(1, 1)", PI / 4),
        ("radians(180)", PI),
        ("degrees(pi)", 180.0),
        ("sin(pi/2) + cos(0) - tan(0)", 2.0),
        ("e", math.e),
        ("1e-3", 1e-3),
        ("-2**2", -4.0),
        ("(" * 99 + "1" + ")" * 99, 1.0),
        ("-" * 199 + "1", -1.0),
    ],
)
def test_parse_number_accepts_expressions(text: str, value: float) -> None:
    assert parse_number(text, "f") == pytest.approx(value, rel=1e-15, abs=1e-15)


@pytest.mark.parametrize("value", [0, 1, -2.5, 1e300, np.float64(0.25), np.int64(3)])
def test_parse_number_accepts_numbers(value: object) -> None:
    result = parse_number(value, "f")
    assert isinstance(result, float)
    assert result == float(value)  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("value", "fragment"),
    [
        ("__import__('os')", "not allowed"),
        ("open('x')", "not allowed"),
        ("().__class__", "attribute"),
        ("math.pi", "attribute"),
        ("pi.real", "attribute"),
        ("x", "unknown name 'x'"),
        ("tau", "unknown name"),
        ("nan", "finite"),
        ("inf", "finite"),
        ("lambda: 1", "lambda"),
        ("(lambda: 1)()", "plain function calls"),
        ("10**10**10", "too large"),
        ("1e308*10", "not finite"),
        ("1e400", "not finite"),
        ("1/0", "division by zero"),
        ("sqrt(-1)", "math domain error"),
        ("(-8)**(1/3)", "not a real number"),
        ("sqrt(x=2)", "positional"),
        ("atan2(1)", "2 argument"),
        ("7 % 2", "not allowed"),
        ("1 < 2", "not allowed"),
        ("[1, 2]", "not allowed"),
        ("'a'", "not a real number"),
        ("True", "not a real number"),
        ("1j", "not a real number"),
        ("pi/", "invalid expression"),
        ("", "empty"),
        ("1" + "+1" * 200, "longer than"),
        (True, "expected a number"),
        (np.bool_(False), "expected a number"),
        (None, "null"),
        (float("inf"), "finite"),
        (float("nan"), "finite"),
        (10**400, "out of range"),
        ([1], "expected a number"),
    ],
)
def test_parse_number_refuses(value: object, fragment: str) -> None:
    with pytest.raises(ValueError, match=r"^robot\.w_max: ") as info:
        parse_number(value, "robot.w_max")
    assert fragment in str(info.value)


def test_parse_number_without_field_has_no_prefix() -> None:
    with pytest.raises(ValueError) as info:
        parse_number("foo")
    assert str(info.value).startswith("invalid expression 'foo'")


# --------------------------------------------------------------------------- the issue's file
def test_issue_yaml_loads_exactly() -> None:
    s = load_scenario_text(ISSUE_YAML, "issue.yaml")
    assert s.name == "paper-fig2"
    assert s.description == "l-psi control, circle leader, follower starts at (1, -0.8, pi/2)"
    assert s.model == "l-psi"
    assert s.duration == 40.0
    assert s.robot.d == 0.1
    assert s.robot.v_max == 0.8
    assert abs(s.robot.w_max - PI / 2) <= 1e-15
    assert s.robot.v_min == 0.0
    assert s.leader_spec() == CIRCLE
    assert s.follower_names == ["j"]
    np.testing.assert_array_equal(s.initial_poses, [[1.0, -0.8, PI / 2]])
    assert s.initial_poses.shape == (1, 3)
    np.testing.assert_array_equal(s.desired, [0.5, PI])
    assert s.mpc.horizon == 2.0
    assert s.mpc.step == 0.2
    assert s.mpc.intervals == 10
    assert s.mpc.max_iterations == 5
    assert isinstance(s.mpc.max_iterations, int)
    assert s.mpc.P == (0.5, 0.5)
    assert s.mpc.S == (1.0, 1.0)
    assert s.mpc.K == (0.8, 0.8)
    assert s.mpc.terminal_region is True
    assert s.mpc.max_solve_time is None
    assert s.mpc.solver == "sqp"
    assert s.robot_spec() == RobotSpec(d=0.1, v_max=0.8, w_max=PI / 2, v_min=0.0)
    assert s == load_scenario("paper-fig2").replace(description=s.description)


def test_defaults_are_filled() -> None:
    doc = yaml.safe_load(ISSUE_YAML)
    del doc["description"]
    del doc["mpc"]["max_iterations"]
    del doc["mpc"]["terminal_region"]
    s = scenario_from_dict(doc)
    out = s.to_dict()
    assert out["description"] == ""
    assert out["robot"]["v_min"] == 0.0
    assert out["mpc"]["max_iterations"] == 5
    assert out["mpc"]["terminal_region"] is True
    assert out["mpc"]["max_solve_time"] is None
    assert out["mpc"]["solver"] == "sqp"
    assert "l_ik" not in out["formation"]


def test_optional_controller_keys() -> None:
    doc = yaml.safe_load(ISSUE_YAML)
    doc["mpc"].update(max_solve_time="0.05", solver="ipopt", terminal_region=False)
    doc["robot"]["v_min"] = "-0"
    s = scenario_from_dict(doc)
    assert s.mpc.max_solve_time == 0.05
    assert s.mpc.solver == "ipopt"
    assert s.mpc.terminal_region is False


# --------------------------------------------------------------------------- registry
def test_registered_names_and_listing() -> None:
    names = [f"paper-fig{i}" for i in range(2, 10)]
    assert [n for n in registered_names() if n.startswith("paper-fig")] == names
    listing = [(n, d) for n, d in list_scenarios() if n.startswith("paper-fig")]
    assert [name for name, _ in listing] == names
    for name, description in listing:
        fig = name.removeprefix("paper-fig")
        assert f"fig. {fig}" in description
        assert "d = 0.1" in description


@pytest.mark.parametrize("fig", sorted(PAPER_TABLE))
def test_paper_scenario_matches_table(fig: int) -> None:
    model, leader, pattern, poses, horizon, step = PAPER_TABLE[fig]
    s = load_scenario(f"paper-fig{fig}")
    assert s.name == f"paper-fig{fig}"
    assert s.model == model
    assert s.duration == (40.0 if leader is CIRCLE else 60.0)
    assert s.robot_spec() == RobotSpec(d=0.1, v_max=0.8, w_max=PI / 2, v_min=0.0)
    spec = s.leader_spec()
    assert spec.keys() == leader.keys()
    for key, value in leader.items():
        if isinstance(value, str):
            assert spec[key] == value
        else:
            np.testing.assert_allclose(spec[key], value, rtol=1e-15, atol=0)
    np.testing.assert_allclose(s.desired, pattern, rtol=1e-15, atol=0)
    np.testing.assert_allclose(s.initial_poses, poses, rtol=1e-15, atol=0)
    assert s.follower_names == ["j", "k"][: N_FOLLOWERS[model]]
    nz = N_STATES[model]
    assert (s.mpc.horizon, s.mpc.step, s.mpc.max_iterations) == (horizon, step, 5)
    assert s.mpc.P == (0.5,) * nz
    assert s.mpc.S == (1.0,) * nz
    assert s.mpc.K == (0.8,) * nz
    assert s.mpc.terminal_region is True
    assert s.mpc.solver == "sqp"
    # the raw file's own name matches its file name
    assert _raw_registered(s.name)["name"] == s.name


@needs_paths
@pytest.mark.parametrize("name", [f"paper-fig{i}" for i in range(2, 10)])
def test_paper_leader_builds(name: str) -> None:
    s = load_scenario(name)
    state = s.build_leader().state(0.0)
    if s.leader.path == "circle":
        assert (state.x, state.y, state.v, state.w) == pytest.approx((0.8, 0.0, 0.4, 0.5))
    else:  # x = t/5 + pi/5, y = sin(t/5 + pi/5)
        assert (state.x, state.y) == pytest.approx((PI / 5, math.sin(PI / 5)))


def test_formation_model_of_scenario() -> None:
    s = load_scenario("paper-fig7")
    model = s.formation_model()
    assert model.name == "l-l"
    np.testing.assert_array_equal(model.desired, s.desired)
    assert model.d == s.robot.d


def test_unknown_name_lists_registered() -> None:
    with pytest.raises(ScenarioError) as info:
        load_scenario("paper-fig22")
    message = str(info.value)
    assert "did you mean 'paper-fig2'?" in message
    for name in registered_names():
        assert name in message


def test_missing_file_is_clear(tmp_path: Path) -> None:
    missing = tmp_path / "nope.yaml"
    with pytest.raises(ScenarioError) as info:
        load_scenario(str(missing))
    assert "no such file" in str(info.value)
    assert "paper-fig2" in str(info.value)
    with pytest.raises(ScenarioError):
        load_scenario(missing)


def test_load_from_path_object(tmp_path: Path) -> None:
    file = tmp_path / "mine.yaml"
    file.write_text(ISSUE_YAML.replace("name: paper-fig2", "name: mine"))
    s = load_scenario(file)
    assert s.name == "mine"
    assert load_scenario(str(file)) == s


def test_csv_leader_path_is_resolved_from_the_file(tmp_path: Path) -> None:
    folder = tmp_path / "runs"
    folder.mkdir()
    rows = "\n".join(f"{t},{0.3 * t},{0.1 * t * t}" for t in range(6))
    (folder / "rec.csv").write_text("t,x,y\n" + rows + "\n")
    text = ISSUE_YAML.replace(
        "{path: circle, center: [0, 0], radius: 0.8, rate: 0.5, phase: 0}",
        "{path: csv, file: rec.csv}",
    )
    (folder / "s.yaml").write_text(text)
    s = load_scenario(folder / "s.yaml")
    assert s.leader.file == str((folder / "rec.csv").resolve())
    assert Path(s.leader.file).is_absolute()
    assert load_scenario_text(s.to_yaml()) == s
    if _has_paths():
        assert s.build_leader().state(1.0).x == pytest.approx(0.3)
    # from text without a folder, the relative name is taken from the working directory
    with pytest.raises(ScenarioError) as info:
        load_scenario_text(text)
    assert "leader.file" in _problem_fields(info.value)


# --------------------------------------------------------------------------- the object
@pytest.mark.parametrize("name", [f"paper-fig{i}" for i in range(2, 10)])
def test_to_yaml_round_trips(name: str) -> None:
    s = load_scenario(name)
    again = load_scenario_text(s.to_yaml(), "round-trip")
    assert again == s
    assert again.to_dict() == s.to_dict()


def test_to_dict_is_plain_and_resolved() -> None:
    out = load_scenario("paper-fig9").to_dict()

    def walk(node: Any, path: str) -> None:
        if isinstance(node, dict):
            for key, value in node.items():
                assert isinstance(key, str)
                walk(value, f"{path}.{key}")
        elif isinstance(node, list):
            for i, value in enumerate(node):
                walk(value, f"{path}[{i}]")
        elif path.endswith(("max_iterations", "input_delay")):
            assert type(node) is int
        else:
            assert node is None or isinstance(node, bool | str | float), path

    walk(out, "")
    assert out["leader"]["x0"] == PI / 5
    assert out["formation"]["l_jk"] == 0.5 * math.sqrt(2)


def test_scenario_is_frozen_and_views_are_copies() -> None:
    s = load_scenario("paper-fig7")
    with pytest.raises(ValidationError):
        s.duration = 1.0  # type: ignore[misc]
    with pytest.raises(ValidationError):
        s.mpc.horizon = 1.0  # type: ignore[misc]
    poses = s.initial_poses
    poses[:] = 0.0
    desired = s.desired
    desired[:] = 0.0
    names = s.follower_names
    names.append("x")
    assert s.initial_poses[0, 0] == 0.8
    assert s.desired[0] == 0.5
    assert s.follower_names == ["j", "k"]
    assert isinstance(s.mpc.P, tuple)
    assert isinstance(s.followers, tuple)


def test_constants_are_immutable_and_match_models() -> None:
    for table in (N_STATES, STATE_NAMES, N_FOLLOWERS, LEADER_MODELS):
        assert isinstance(table, MappingProxyType)
        with pytest.raises(TypeError):
            table["x"] = 1  # type: ignore[index]
    assert dict(N_STATES) == {"l-psi": 2, "l-l": 4}
    assert dict(N_FOLLOWERS) == {"l-psi": 1, "l-l": 2}
    for name, cls in MODELS.items():
        assert STATE_NAMES[name] == tuple(cls.state_names)
    assert set(get_args(Scenario.model_fields["model"].annotation)) == set(MODELS) | {"team"}


def test_replace_gives_a_new_validated_scenario() -> None:
    s = load_scenario("paper-fig8")
    t = s.replace(mpc__solver="ipopt", **{"mpc.max_iterations": 20, "followers[1].pose": [0, 0, 0]})
    assert (t.mpc.solver, t.mpc.max_iterations) == ("ipopt", 20)
    np.testing.assert_array_equal(t.initial_poses[1], [0, 0, 0])
    assert (s.mpc.solver, s.mpc.max_iterations) == ("sqp", 5)
    assert (
        t.replace(mpc__solver="sqp", mpc__max_iterations=5, followers__1__pose=s.followers[1].pose)
        == s
    )
    u = s.replace({"leader": {"path": "line", "heading": "pi/4", "speed": 0.3}})
    assert u.leader_spec() == {"path": "line", "start": [0.0, 0.0], "heading": PI / 4, "speed": 0.3}
    with pytest.raises(ScenarioError) as info:
        s.replace(mpc__step=0.3)
    assert "mpc.step" in _problem_fields(info.value)
    with pytest.raises(ScenarioError) as info:
        s.replace(mpc__horizn=3.0)
    assert "did you mean 'horizon'?" in str(info.value)
    with pytest.raises(ScenarioError):
        s.replace(**{"followers[5].pose": [0, 0, 0]})


def test_leader_keys_match_the_leader_module() -> None:
    paths = pytest.importorskip("formation_mpc.leaders.paths")
    assert set(paths.LEADER_PARAMETERS) == set(LEADER_MODELS)
    for kind, (required, optional) in paths.LEADER_PARAMETERS.items():
        fields = {k: f for k, f in LEADER_MODELS[kind].model_fields.items() if k != "path"}
        assert {k for k, f in fields.items() if f.is_required()} == set(required), kind
        assert {k for k, f in fields.items() if not f.is_required()} == set(optional), kind


# --------------------------------------------------------------------------- refusals
BAD_FILES = sorted(BAD_DIR.glob("*.yaml"))


def test_enough_bad_scenarios() -> None:
    assert len(BAD_FILES) >= 15


@pytest.mark.parametrize("path", BAD_FILES, ids=[p.stem for p in BAD_FILES])
def test_bad_scenario_is_refused(path: Path) -> None:
    first = path.read_text().splitlines()[0]
    assert first.startswith("# expect: "), f"{path.name} must start with '# expect: <field>'"
    expected = first.removeprefix("# expect: ").strip()
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    assert expected in _problem_fields(info.value), str(info.value)
    assert info.value.source == str(path)
    assert all(message for _, message in info.value.problems)


@pytest.mark.parametrize(
    ("file", "fragment"),
    [
        ("unknown-top-level-key", "unknown key 'formaton'; did you mean 'formation'?"),
        ("unknown-leader-key", "unknown key 'radus'; did you mean 'radius'?"),
        ("stability-condition", "P - (SK+KS)/2 <= 0"),
        ("ll-s1-not-s3", "s1 = s3"),
        ("step-not-dividing-horizon", "divide the horizon"),
        ("unknown-model", "did you mean 'l-psi'?"),
        ("unknown-leader-path", "choose one of circle"),
        ("yaml-syntax-error", "flow mapping started on line 7"),
        ("yaml-duplicate-key", "duplicate key 'duration'"),
        ("unknown-leader-key", "did you mean 'radius'? allowed: center, radius, rate, phase"),
        ("v-max-not-positive", "must be > 0 m/s, got 0"),
        ("d-not-positive", "must be > 0 m, got 0"),
        ("w-max-not-positive", "must be > 0 rad/s, got -1.5708"),
        ("max-solve-time-negative", "must be > 0 s, got -1"),
        ("max-solve-time-infinite", "finite"),
        ("leader-stands-still", "the paper's terminal region assumes v_i > 0 (lower bounded)"),
        ("leader-stands-still", "allowed: speed > 1e-06 m/s for t in [0, 42] s"),
        ("leader-amplitude-huge", "must be within [-10000, 10000] m"),
        ("ll-pattern-impossible", "allowed: 0 < l_jk <= 1.1 m"),
        ("ll-pattern-degenerate", "G_jk is singular at this pattern"),
        ("ll-pattern-degenerate", "move l_jk away from 0.3 and 0.9 m"),
        ("follower-at-leader", "starts 0.0000 m from the leader's position (0.8, 0) at t = 0"),
        ("followers-on-top", "k's hand point starts 0.0000 m from j's hand point"),
        ("followers-on-top", "robots must start apart (> 0.001 m"),
        ("follower-hand-on-other-centre", "k's hand point starts 0.0000 m from j's centre"),
        ("disturbances-unknown-key", "unknown key 'sed'; did you mean 'seed'? allowed: seed,"),
        ("disturbances-negative-pose-noise", "must be >= 0 rad (a standard deviation), got -0.02"),
        ("disturbances-negative-actuator-noise", "must be >= 0 m/s (a standard deviation)"),
        ("disturbances-leader-loss-one", "must be a probability in [0, 1)"),
        (
            "disturbances-delay-fraction",
            "whole number of control steps >= 0 (0 = no delay), got 1.5",
        ),
        ("disturbances-delay-longer-than-run", "allowed: 0 <= input_delay < 200"),
        ("disturbances-unknown-preview", "'sometimes' (choose one of exact, hold)"),
        ("disturbances-negative-seed", "must be a whole number >= 0, got -1"),
        ("disturbances-noise-wrong-length", "2 standard deviations [position, heading] (m, rad)"),
        ("run-too-long", "at most 1000000"),
    ],
)
def test_bad_scenario_messages(file: str, fragment: str) -> None:
    with pytest.raises(ScenarioError) as info:
        load_scenario(BAD_DIR / f"{file}.yaml")
    assert fragment in str(info.value)


def test_all_problems_are_collected() -> None:
    doc = yaml.safe_load(ISSUE_YAML)
    doc["robot"]["v_max"] = 0
    doc["leader"]["radius"] = "-1"
    doc["followers"][0]["pose"] = [1, 2]
    doc["mpc"]["step"] = 0.3
    doc["mpc"]["P"] = [0.5, 0.5, 0.5]
    doc["colour"] = "red"
    with pytest.raises(ScenarioError) as info:
        scenario_from_dict(doc, source="doc")
    fields = _problem_fields(info.value)
    for field in (
        "robot.v_max",
        "leader.radius",
        "followers[0].pose",
        "mpc.step",
        "colour",
    ):
        assert field in fields
    assert str(info.value).startswith("doc: ")


def test_weights_checked_against_the_model_when_mpc_is_otherwise_fine() -> None:
    doc = yaml.safe_load(ISSUE_YAML)
    doc["mpc"]["P"] = [0.5, 0.5, 0.5]
    doc["mpc"]["K"] = [0.8]
    with pytest.raises(ScenarioError) as info:
        scenario_from_dict(doc)
    assert _problem_fields(info.value) == ["mpc.P", "mpc.K"]


@pytest.mark.parametrize("doc", [None, [], "text", 3])
def test_top_level_must_be_a_mapping(doc: object) -> None:
    with pytest.raises(ScenarioError) as info:
        scenario_from_dict(doc)  # type: ignore[arg-type]
    assert _problem_fields(info.value) == ["scenario"]


def test_non_text_keys_are_refused() -> None:
    doc = yaml.safe_load(ISSUE_YAML)
    doc["robot"][3] = 1
    with pytest.raises(ScenarioError) as info:
        scenario_from_dict(doc)
    assert "robot.3" in _problem_fields(info.value)


# --------------------------------------------------------------- the leader keeps moving
def _csv_scenario(folder: Path, rows: list[tuple[float, float, float]], **changes: Any) -> Path:
    """A copy of ISSUE_YAML with a recorded leader through ``rows`` (t, x, y)."""
    (folder / "rec.csv").write_text(
        "t,x,y\n" + "".join(f"{t!r},{x!r},{y!r}\n" for t, x, y in rows), encoding="utf-8"
    )
    doc = yaml.safe_load(ISSUE_YAML)
    doc["leader"] = {"path": "csv", "file": "rec.csv"}
    doc["followers"][0]["pose"] = [-1.0, 0.5, 0.0]
    for key, value in changes.items():
        section, _, name = key.partition("__")
        if name:
            doc[section][name] = value
        else:
            doc[section] = value
    file = folder / "s.yaml"
    file.write_text(yaml.safe_dump(doc), encoding="utf-8")
    return file


def _moving_then_still(
    t_stop: float, t_go: float, t_end: int = 60
) -> list[tuple[float, float, float]]:
    """Along x at 0.2 m/s, standing still on [t_stop, t_go] (1 s samples)."""
    rows = []
    for t in range(t_end + 1):
        x = 0.2 * (min(t, t_stop) + max(t - t_go, 0))
        rows.append((float(t), x, 0.3 * x))
    return rows


@needs_paths
def test_recorded_leader_that_stands_still_is_refused(tmp_path: Path) -> None:
    file = _csv_scenario(tmp_path, _moving_then_still(12, 20))
    with pytest.raises(ScenarioError) as info:
        load_scenario(file)
    assert _problem_fields(info.value) == ["leader"]
    (message,) = [m for _, m in info.value.problems]
    assert message.startswith("leader speed drops to ")
    when = float(message.split(" at t = ")[1].split(" s")[0])
    assert 11.5 <= when <= 20.5  # where the recording stands still (or its spline rings)
    assert "the paper's terminal region assumes v_i > 0 (lower bounded)" in message
    assert "allowed: speed > 1e-06 m/s for t in [0, 42] s" in message
    assert str(tmp_path / "rec.csv") in message


@needs_paths
def test_leader_speed_is_checked_one_horizon_past_the_end(tmp_path: Path) -> None:
    rows = _moving_then_still(41, 1000, t_end=60)  # stops at t = 41 s for good
    with pytest.raises(ScenarioError) as info:
        load_scenario(_csv_scenario(tmp_path, rows))  # 40 s run + 2 s horizon reaches it
    assert _problem_fields(info.value) == ["leader"]
    assert load_scenario(_csv_scenario(tmp_path, rows, duration=37.0)).duration == 37.0
    with pytest.raises(ScenarioError):
        load_scenario(_csv_scenario(tmp_path, rows, duration=37.0, mpc__horizon=5.0))


@needs_paths
def test_recorded_leader_that_keeps_moving_is_accepted(tmp_path: Path) -> None:
    rows = [(float(t), 0.3 * t, 0.5 * math.sin(0.2 * t)) for t in range(61)]
    s = load_scenario(_csv_scenario(tmp_path, rows))
    assert s.leader.path == "csv"
    # a recording standing still from its first sample is refused at t = 0
    with pytest.raises(ScenarioError) as info:
        load_scenario(_csv_scenario(tmp_path, [(float(t), 1.0, 2.0) for t in range(10)]))
    assert "at t = 0 s" in info.value.problems[0][1]


@needs_paths
@pytest.mark.parametrize(
    ("far", "expected"),
    [
        # one sample 1e300 m off: the spline through it is that fast from the start
        (1e300, "leader speed 8.33e+298 m/s is over 100 m/s (as robot.v_max) at t = 0 s"),
        # 1e9 m: within float range, and 8e7 m/s where the first samples move at 0.3 m/s
        (1e9, "leader speed 8.33e+07 m/s is over 100 m/s (as robot.v_max) at t = 0 s"),
    ],
)
def test_recorded_leader_is_held_to_the_bounds_at_the_door(
    tmp_path: Path, far: float, expected: str
) -> None:
    # Before, both ran: every step a fallback on a non-finite leader, or a leader at 1.9e9 m/s.
    rows = [(0.0, 0.0, 0.0), (1.0, 0.3, 0.0), (2.0, 0.6, 0.0), (3.0, 0.9, 0.0), (4.0, far, 0.0)]
    with pytest.raises(ScenarioError) as info:
        load_scenario(_csv_scenario(tmp_path, rows))
    assert _problem_fields(info.value) == ["leader"]
    (message,) = [m for _, m in info.value.problems]
    assert message.startswith(expected), message
    assert f"the spline through the recording {tmp_path / 'rec.csv'} gives that" in message


@needs_paths
def test_recorded_leader_far_off_but_slow_is_refused_by_position(tmp_path: Path) -> None:
    # 2e6 m off, moving at 0.3 m/s: fine for the speed check, beyond 1e6 m for the position
    rows = [(float(t), 2e6 + 0.3 * t, 0.0) for t in range(61)]
    with pytest.raises(ScenarioError) as info:
        load_scenario(_csv_scenario(tmp_path, rows))
    (message,) = [m for _, m in info.value.problems]
    assert message.startswith("leader position (2e+06, 0) m leaves [-1e+06, 1e+06] m at t = 0 s")
    # the same recording near the origin runs
    near = [(t, x - 2e6, y) for t, x, y in rows]
    assert load_scenario(_csv_scenario(tmp_path, near)).leader.path == "csv"


@needs_paths
@pytest.mark.parametrize(
    "leader",
    [
        {"path": "circle", "radius": 2e-3, "rate": 1e-3},
        {"path": "line", "heading": 1.0, "speed": 2e-6},
        {"path": "lemniscate", "size": 2.0, "rate": -0.3, "phase": "pi/2"},
        {"path": "sinusoid", "x0": 0, "speed": 1e-5, "amplitude": 3, "wavenumber": 5},
        {"path": "waypoints", "points": [[0, 0], [1, 0], [1, 1], [0, 1]], "speed": 1e-4},
        {"path": "waypoints", "points": [[0, 0], [1, 0], [0, 1]], "speed": 0.3, "closed": True},
    ],
)
def test_analytic_leaders_never_stop(leader: dict[str, Any]) -> None:
    doc = yaml.safe_load(ISSUE_YAML)
    doc["leader"] = leader
    doc["followers"][0]["pose"] = [5.0, 5.0, 0.0]
    assert scenario_from_dict(doc).leader.path == leader["path"]


# --------------------------------------------------------------------------- l-l geometry
def _ll(l_ij: float, psi_ij: float, l_ik: float, l_jk: float, d: float = 0.1) -> Scenario:
    return load_scenario("paper-fig7").replace(
        {
            "robot.d": d,
            "formation": {"l_ij": l_ij, "psi_ij": psi_ij, "l_ik": l_ik, "l_jk": l_jk},
        }
    )


def _brute_force_possible(
    l_ij: float, psi_ij: float, l_ik: float, l_jk: float, d: float, tol: float = 1e-6
) -> bool:
    """Some heading of j puts a point l_ik from the leader and l_jk from j's centre."""
    theta = np.linspace(-PI, PI, 20001)
    hand = l_ij * np.array([math.cos(psi_ij), math.sin(psi_ij)])
    gap = np.hypot(hand[0] - d * np.cos(theta), hand[1] - d * np.sin(theta))
    return bool(np.any((abs(l_ik - l_jk) <= gap + tol) & (gap <= l_ik + l_jk + tol)))


@pytest.mark.parametrize(
    ("pattern", "allowed"),
    [
        ((0.5, 3 * PI / 4, 0.5, 1.5), "allowed: 0 < l_jk <= 1.1 m"),
        ((0.5, 3 * PI / 4, 0.9, 0.05), "allowed: 0.3 <= l_jk <= 1.5 m"),
        ((0.5, PI, 0.05, 0.3), "allowed: 0.35 <= l_jk <= 0.65 m"),
        ((0.02, PI, 0.01, 0.05), "allowed: 0.07 <= l_jk <= 0.13 m"),  # l_ij < d
    ],
)
def test_impossible_ll_pattern_is_refused(pattern: tuple[float, ...], allowed: str) -> None:
    with pytest.raises(ScenarioError) as info:
        _ll(*pattern)
    assert _problem_fields(info.value) == ["formation.l_jk"]
    assert allowed in str(info.value)
    assert not _brute_force_possible(*pattern, 0.1)


@settings(max_examples=60, deadline=None)
@given(
    st.floats(0.01, 2.0),
    st.floats(-PI, PI),
    st.floats(0.01, 2.0),
    st.floats(0.01, 4.0),
    st.floats(0.01, 0.5),
)
def test_ll_feasibility_matches_brute_force(
    l_ij: float, psi_ij: float, l_ik: float, l_jk: float, d: float
) -> None:
    try:
        _ll(l_ij, psi_ij, l_ik, l_jk, d)
    except ScenarioError as exc:
        fields = _problem_fields(exc)
        if "formation.l_jk" in fields:  # impossible: not even the grid finds a placement
            assert not _brute_force_possible(l_ij, psi_ij, l_ik, l_jk, d, tol=0.0)
            return
        # refused for another reason (degenerate, or fig. 7's poses meet the leader)
        assert set(fields) <= {"formation", "followers[0].pose", "followers[1].pose"}, fields
    assert _brute_force_possible(l_ij, psi_ij, l_ik, l_jk, d)


@pytest.mark.parametrize(
    "pattern",
    [
        (0.5, PI, 0.3, 0.3),  # k between the leader and j, tangent circles
        (0.5, PI, 0.3, 0.9),  # k ahead of the leader, j behind: tangent circles
        (0.5, PI, 1.0, 0.4),  # k behind j
        (0.5, PI / 2, 0.2, math.hypot(-0.1, 0.5) - 0.2),  # j beside the leader
        (0.1, 0.0, 0.4, 0.4),  # j's centre on the leader's centre
    ],
)
def test_degenerate_ll_pattern_is_refused(pattern: tuple[float, ...]) -> None:
    with pytest.raises(ScenarioError) as info:
        _ll(*pattern)
    assert _problem_fields(info.value) == ["formation"]
    assert "G_jk is singular" in str(info.value)


@pytest.mark.parametrize(
    "pattern",
    [
        (0.5, PI, 0.3, 0.31),
        (0.5, PI, 0.3, 0.89),
        (0.5, 3 * PI / 4, 0.5, 0.5 * math.sqrt(2)),  # the paper's
        (0.5, PI, 0.3, 0.2),  # possible with turned headings, no straight steady state
    ],
)
def test_regular_ll_pattern_is_accepted(pattern: tuple[float, ...]) -> None:
    np.testing.assert_allclose(_ll(*pattern).desired, pattern)


def test_degenerate_message_names_the_values_to_avoid() -> None:
    with pytest.raises(ScenarioError) as info:
        _ll(0.5, PI, 0.3, 0.9)
    message = info.value.problems[0][1]
    assert "collinear with the leader's centre and j's centre" in message
    assert "move l_jk away from 0.3 and 0.9 m" in message


# --------------------------------------------------------------------------- starting apart
@pytest.mark.parametrize(
    ("k_pose", "fragment"),
    [
        ([0.8, -0.4, PI / 2], "k's hand point starts 0.0000 m from j's hand point"),
        ([0.8, -0.4, 0.0], "k's centre starts 0.0000 m from j's centre"),
        ([0.8, -0.5, PI / 2], "k's hand point starts 0.0000 m from j's centre"),
        ([0.8, -0.2, -PI / 2], "k's hand point starts 0.0000 m from j's hand point"),
        ([0.8, -0.3, PI], "k's centre starts 0.0000 m from j's hand point"),
        ([0.8 + 4e-4, -0.3, PI], "k's centre starts 0.0004 m from j's hand point"),
    ],
)
def test_followers_starting_on_each_other_are_refused(k_pose: list[float], fragment: str) -> None:
    with pytest.raises(ScenarioError) as info:
        load_scenario("paper-fig7").replace({"followers[1].pose": k_pose})
    assert _problem_fields(info.value) == ["followers[1].pose"]
    assert fragment in str(info.value)
    assert "robots must start apart (> 0.001 m" in str(info.value)


@pytest.mark.parametrize(("index", "role"), [(0, "j"), (1, "k")])
def test_hand_point_on_the_leader_is_refused(index: int, role: str) -> None:
    # the circle leader starts at (0.8, 0); a hand point there makes l_i<role> = 0
    with pytest.raises(ScenarioError) as info:
        load_scenario("paper-fig7").replace({f"followers[{index}].pose": [0.8, -0.1, PI / 2]})
    assert _problem_fields(info.value) == [f"followers[{index}].pose"]
    assert f"the separation l_i{role} would be 0" in str(info.value)


def test_followers_just_apart_are_accepted() -> None:
    s = load_scenario("paper-fig7")
    gap = 2 * MIN_START_SEPARATION
    t = s.replace({"followers[1].pose": [0.8 + gap, -0.4, PI / 2]})
    assert t.initial_poses[1, 0] == 0.8 + gap
    u = s.replace({"followers[0].pose": [0.8 - gap, -0.1, PI / 2]})  # near the leader
    assert u.initial_poses[0, 0] == 0.8 - gap


# --------------------------------------------------------------------------- disturbances
def test_disturbances_default_to_none() -> None:
    s = load_scenario_text(ISSUE_YAML)
    assert s.disturbances == DisturbancesConfig()
    dist = s.disturbances
    assert (dist.seed, dist.pose_noise, dist.actuator_noise) == (0, (0.0, 0.0), (0.0, 0.0))
    assert (dist.input_delay, dist.leader_preview, dist.leader_loss) == (0, "exact", 0.0)
    assert type(dist.seed) is int and type(dist.input_delay) is int
    assert not dist.active
    assert "disturbances" not in s.to_dict()
    for empty in ("disturbances:\n", "disturbances: {}\n", "disturbances: {seed: 0}\n"):
        assert load_scenario_text(ISSUE_YAML + empty) == s


def test_disturbances_are_read_and_round_trip() -> None:
    text = ISSUE_YAML + (
        "disturbances:\n"
        "  seed: 12345678901234567890123\n"
        "  pose_noise: [0.01, pi/180]\n"
        "  actuator_noise: [0.02, '0.05']\n"
        "  input_delay: 2\n"
        "  leader_preview: hold\n"
        "  leader_loss: 0.25\n"
    )
    s = load_scenario_text(text)
    dist = s.disturbances
    assert dist.seed == 12345678901234567890123
    assert dist.pose_noise == (0.01, PI / 180)
    assert dist.actuator_noise == (0.02, 0.05)
    assert (dist.input_delay, dist.leader_preview, dist.leader_loss) == (2, "hold", 0.25)
    assert dist.active
    out = s.to_dict()["disturbances"]
    assert out == {
        "seed": 12345678901234567890123,
        "pose_noise": [0.01, PI / 180],
        "actuator_noise": [0.02, 0.05],
        "input_delay": 2,
        "leader_preview": "hold",
        "leader_loss": 0.25,
        "plan_loss": 0.0,
    }
    assert load_scenario_text(s.to_yaml()) == s
    # the seed alone does not make a run disturbed, but is kept
    t = s.replace(disturbances=None).replace(disturbances__seed=7)
    assert t.disturbances.seed == 7 and not t.disturbances.active
    assert load_scenario_text(t.to_yaml()) == t
    assert t.replace(disturbances__seed=0) == s.replace(disturbances=None)
    with pytest.raises(ValidationError):
        dist.seed = 1  # type: ignore[misc]


@pytest.mark.parametrize(
    ("changes", "field"),
    [
        ({"sed": 3}, "disturbances.sed"),
        ({"seed": -1}, "disturbances.seed"),
        ({"seed": 1.5}, "disturbances.seed"),
        ({"seed": True}, "disturbances.seed"),
        ({"seed": "1e20"}, "disturbances.seed"),
        ({"pose_noise": [-0.1, 0]}, "disturbances.pose_noise[0]"),
        ({"pose_noise": 0.1}, "disturbances.pose_noise"),
        ({"pose_noise": [0.1]}, "disturbances.pose_noise"),
        ({"pose_noise": [0.1, "nan"]}, "disturbances.pose_noise[1]"),
        ({"actuator_noise": [0, -1e-9]}, "disturbances.actuator_noise[1]"),
        ({"actuator_noise": [0, 0, 0]}, "disturbances.actuator_noise"),
        ({"input_delay": 1.5}, "disturbances.input_delay"),
        ({"input_delay": -1}, "disturbances.input_delay"),
        ({"input_delay": 200}, "disturbances.input_delay"),
        ({"leader_preview": "sometimes"}, "disturbances.leader_preview"),
        ({"leader_preview": None}, "disturbances.leader_preview"),
        ({"leader_loss": 1}, "disturbances.leader_loss"),
        ({"leader_loss": -0.1}, "disturbances.leader_loss"),
        ({"leader_loss": "1/0"}, "disturbances.leader_loss"),
    ],
)
def test_bad_disturbances_are_refused(changes: dict[str, Any], field: str) -> None:
    doc = yaml.safe_load(ISSUE_YAML)
    doc["disturbances"] = changes
    with pytest.raises(ScenarioError) as info:
        scenario_from_dict(doc)
    assert _problem_fields(info.value) == [field]


def test_disturbances_extremes_are_accepted() -> None:
    doc = yaml.safe_load(ISSUE_YAML)
    doc["disturbances"] = {"input_delay": "199", "leader_loss": 0.999, "seed": "2**40"}
    dist = scenario_from_dict(doc).disturbances
    assert (dist.input_delay, dist.leader_loss, dist.seed) == (199, 0.999, 2**40)


def test_disturbances_not_a_mapping() -> None:
    doc = yaml.safe_load(ISSUE_YAML)
    doc["disturbances"] = "none"
    with pytest.raises(ScenarioError) as info:
        scenario_from_dict(doc)
    assert _problem_fields(info.value) == ["disturbances"]


@pytest.mark.parametrize("value", [".inf", "0", "-0.5", "1e400"])
def test_max_solve_time_must_be_positive_and_finite(value: str) -> None:
    with pytest.raises(ScenarioError) as info:
        load_scenario_text(ISSUE_YAML.replace("max_iterations: 5", f"max_solve_time: {value}"))
    assert _problem_fields(info.value) == ["mpc.max_solve_time"]
    s = load_scenario_text(ISSUE_YAML.replace("max_iterations: 5", "max_solve_time: null"))
    assert s.mpc.max_solve_time is None


def test_run_length_is_bounded() -> None:
    with pytest.raises(ScenarioError) as info:
        load_scenario("paper-fig2").replace(duration=1e9)
    assert _problem_fields(info.value) == ["duration"]
    assert load_scenario("paper-fig2").replace(duration=2e5).duration == 2e5


# --------------------------------------------------------------------------- property
_KEYS = sorted(
    {"name", "model", "path", "pose", "l_ik", "l_jk", "P", "S", "K", "closed", "points", "file"}
    | set(Scenario.model_fields)
    | set(DisturbancesConfig.model_fields)
)
_ODD = [
    "pi/2",
    "-pi",
    "0.5*sqrt(2)",
    "1/0",
    "10**10**10",
    "sqrt(-1)",
    "__import__('os')",
    "nan",
    ".inf",
    "",
    "j",
    "circle",
    "sinusoid",
    "line",
    "lemniscate",
    "waypoints",
    "csv",
    "l-l",
    "l-psi",
    "ipopt",
    "exact",
    "hold",
    0.5,
    1,
    1.5,
    2**70,
    [0.01, 0.02],
    [0.01, -0.02],
    0,
    -1,
    1e308,
    -1e-308,
    float("inf"),
    float("nan"),
    [0, 0],
    [1, 2, 3],
    [[0, 0], [1, 0], [1, 1]],
]
_VALUES = st.recursive(
    st.none()
    | st.booleans()
    | st.integers(-(10**30), 10**30)
    | st.floats()
    | st.text(max_size=8)
    | st.sampled_from(_ODD).map(copy.deepcopy),  # fresh copies: documents get mutated
    lambda inner: (
        st.lists(inner, max_size=4)
        | st.dictionaries(
            st.sampled_from(_KEYS) | st.text(max_size=5) | st.integers(), inner, max_size=3
        )
    ),
    max_leaves=6,
)

_BASE_DOCS = [
    _raw_registered("paper-fig2"),
    _raw_registered("paper-fig9"),
    {
        **_raw_registered("paper-fig5"),
        "leader": {"path": "waypoints", "points": [[0, 0], [1, 0], [1, 1]], "speed": 0.3},
    },
    {
        **_raw_registered("paper-fig7"),
        "leader": {"path": "lemniscate", "size": 1.0, "rate": "-0.2"},
    },
    {
        **_raw_registered("paper-fig8"),
        "disturbances": {
            "seed": 3,
            "pose_noise": [0.01, "pi/180"],
            "actuator_noise": [0.02, 0.05],
            "input_delay": 1,
            "leader_preview": "hold",
            "leader_loss": 0.1,
        },
    },
    {**_raw_registered("paper-fig6"), "disturbances": {"input_delay": 2}},
]


def _locations(node: Any, here: tuple[Any, ...] = ()) -> list[tuple[Any, ...]]:
    out = [here]
    if isinstance(node, dict):
        for key, value in node.items():
            out += _locations(value, (*here, key))
    elif isinstance(node, list):
        for i, value in enumerate(node):
            out += _locations(value, (*here, i))
    return out


def _container(doc: Any, loc: tuple[Any, ...]) -> Any:
    for key in loc:
        doc = doc[key]
    return doc


@st.composite
def mutated_documents(draw: st.DrawFn) -> Any:
    doc: Any = copy.deepcopy(draw(st.sampled_from(_BASE_DOCS)))
    for _ in range(draw(st.integers(1, 4))):
        locs = _locations(doc)
        loc = draw(st.sampled_from(locs))
        action = draw(st.sampled_from(["set", "set", "delete", "add"]))
        if not loc:
            if action == "set":
                doc = draw(_VALUES)
            continue
        parent = _container(doc, loc[:-1])
        if action == "set":
            parent[loc[-1]] = draw(_VALUES)
        elif action == "delete":
            del parent[loc[-1]]
        else:
            target = _container(doc, loc)
            if isinstance(target, dict):
                target[draw(st.sampled_from(_KEYS) | st.text(max_size=6))] = draw(_VALUES)
            elif isinstance(target, list):
                target.append(draw(_VALUES))
    return doc


@settings(max_examples=250, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(mutated_documents())
def test_mutated_documents_validate_or_raise_scenario_error(doc: Any) -> None:
    try:
        s = scenario_from_dict(doc)
    except ScenarioError as exc:
        assert exc.problems
        assert all(isinstance(f, str) and f and isinstance(m, str) and m for f, m in exc.problems)
        return
    assert isinstance(s, Scenario)
    assert load_scenario_text(s.to_yaml()) == s


@settings(max_examples=100, deadline=None)
@given(st.data())
def test_mangled_yaml_text_loads_or_raises_scenario_error(data: st.DataObject) -> None:
    text = ISSUE_YAML
    for _ in range(data.draw(st.integers(1, 3))):
        i = data.draw(st.integers(0, len(text)))
        j = data.draw(st.integers(i, min(len(text), i + 8)))
        text = text[:i] + data.draw(st.text(max_size=6) | st.sampled_from(_YAML_BITS)) + text[j:]
    try:
        s = load_scenario_text(text)
    except ScenarioError as exc:
        assert exc.problems
        return
    assert load_scenario_text(s.to_yaml()) == s


_YAML_BITS = [
    "{",
    "}",
    "[",
    "]",
    ":",
    "- ",
    "\n",
    "  ",
    "&a ",
    "*a",
    "!!python/tuple ",
    "!!set ",
    "~",
]


@pytest.mark.parametrize(
    ("weights", "message"),
    [
        ("[1, 0, 0]", "mpc.rate_weight: expected at most 2 values, got 3"),
        ("[1]", "mpc.rate_weight: too few values: item [1] is missing"),
    ],
)
def test_a_list_of_the_wrong_length_is_said_so_in_plain_words(weights, message) -> None:
    doc = _raw_registered("paper-fig2")
    doc["mpc"]["rate_weight"] = yaml.safe_load(weights)
    with pytest.raises(ScenarioError) as info:
        load_scenario_text(yaml.safe_dump(doc), "w.yaml")
    assert str(info.value) == f"w.yaml: {message}"
