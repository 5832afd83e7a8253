"""Study files: validation and its messages, grid and sample expansion, the start axis."""

import math

import numpy as np
import pytest

from formation_mpc.scenarios import load_scenario
from formation_mpc.sweeps import (
    StudyError,
    build_cells,
    cell_id,
    clopper_pearson,
    grid_points,
    load_base,
    prepare_study,
    relative_to_world,
    sample_points,
    validate_study,
    world_to_relative,
)
from formation_mpc.sweeps.engine import batches, controller_key, units_of


def study(**doc):
    doc.setdefault("base", "paper-fig2")
    return validate_study(doc, name="t")


def problems(**doc):
    doc.setdefault("base", "paper-fig2")
    with pytest.raises(StudyError) as info:
        validate_study(doc, name="t", source="s.yaml")
    return info.value.problems


# ---------------------------------------------------------------- errors
def test_unknown_key_names_the_nearest():
    (p,) = problems(controlers=["mpc"])
    assert p[0] == "controlers"
    assert "did you mean 'controllers'?" in p[1]


def test_unknown_key_inside_an_axis_names_the_nearest():
    found = problems(axes={"mpc.horizon": {"linspace": {"start": 1, "stop": 2, "nmu": 3}}})
    assert ("axes.'mpc.horizon'.linspace.num", "missing required key") in found
    (p,) = [p for p in found if "unknown" in p[1]]
    assert p[0] == "axes.'mpc.horizon'.linspace.nmu"
    assert "unknown key 'nmu'; did you mean 'num'?" in p[1]


def test_unknown_key_in_the_start_axis():
    found = problems(axes={"start": {"relativ": {"x": {"values": [1]}}}})
    assert ("axes.start.relative", "missing required key") in found
    assert any(f == "axes.start.relativ" and "did you mean 'relative'?" in m for f, m in found)


@pytest.mark.parametrize(
    ("grid", "words"),
    [
        ({"values": []}, "empty"),
        ({"values": [1, 1]}, "repeated"),
        ({"range": {"start": 0, "stop": 1, "step": -0.5}}, "never reaches"),
        ({"range": {"start": 0, "stop": 1, "step": 0}}, "must not be 0"),
        ({"linspace": {"start": 0, "stop": 1, "num": 0}}, ">= 1"),
        ({"values": [1], "linspace": {"start": 0, "stop": 1, "num": 2}}, "exactly one"),
        ({}, "exactly one"),
    ],
)
def test_bad_grids_are_refused(grid, words):
    (p,) = problems(axes={"robot.d": grid})
    assert p[0].startswith("axes.'robot.d'")
    assert words in p[1]


def refuse_expanding(monkeypatch):
    """Make expanding a grid fail: sizes must be checked from the specs alone."""
    from formation_mpc.sweeps.study import LinspaceSpec, RangeSpec

    def boom(self):
        raise AssertionError("a grid was expanded")

    monkeypatch.setattr(LinspaceSpec, "expand", boom)
    monkeypatch.setattr(RangeSpec, "expand", boom)


def test_a_huge_linspace_is_refused_before_it_is_made(monkeypatch):
    refuse_expanding(monkeypatch)
    found = problems(axes={"robot.d": {"linspace": {"start": 0.1, "stop": 0.2, "num": 10**9}}})
    assert found == [("axes.'robot.d'.linspace.num", "at most 100000 values, got 1000000000")]


def test_the_cells_are_counted_not_made(monkeypatch):
    axes = {
        k: {"linspace": {"start": 0.1, "stop": 0.2, "num": 1000}}
        for k in ("robot.d", "formation.l_ij")
    }
    axes["start"] = {
        "relative": {
            "x": {"values": [0, 1]},
            "y": {"range": {"start": 0, "stop": 1, "step": 0.25}},
        }
    }
    found = problems(axes=axes)
    assert found == [("axes", "10000000 cells (1000 x 1000 x 2 x 5 x 1), at most 100000")]
    s = study(axes={"robot.d": axes["robot.d"], "start": axes["start"]})
    refuse_expanding(monkeypatch)
    assert s.grid_sizes() == [1000, 2, 5, 1] and s.cell_count() == 10000


def test_samples_are_bounded_alone_and_with_the_grid():
    sampled = {"start.x": {"low": -1, "high": 1}}
    found = problems(samples={"method": "lhs", "n": 10**8, "axes": sampled})
    assert found == [("samples.n", "at most 100000 samples, got 100000000")]
    found = problems(
        axes={"robot.d": {"values": [0.1, 0.2, 0.3]}},
        samples={"method": "random", "n": 40000, "axes": sampled},
    )
    assert found == [("samples.n", "120000 cells (3 grid points x 40000 samples), at most 100000")]
    assert study(samples={"method": "lhs", "n": 100000, "axes": sampled}).cell_count() == 100000


@pytest.mark.parametrize(
    ("seed", "message"),
    [
        (-1, "must be a whole number >= 0, got -1"),
        (True, "expected a whole number >= 0, got True"),
        (1.5, "fractional part"),
    ],
)
def test_a_bad_seed_names_its_field(seed, message):
    (p,) = problems(
        samples={"method": "lhs", "n": 2, "seed": seed, "axes": {"start.x": {"low": 0, "high": 1}}}
    )
    assert p[0] == "samples.seed" and message in p[1]


@pytest.mark.parametrize(
    ("change", "field", "message"),
    [
        ({"base": 5}, "base", "expected text, got int 5"),
        ({"name": 7}, "name", "expected text, got int 7"),
        ({"controllers": "mpc"}, "controllers", "expected a list, got str 'mpc'"),
        ({"axes": {"formation.l_ij": {"values": 0.4}}}, "axes.'formation.l_ij'.values",
         "expected a list, got float 0.4"),
    ],
)  # fmt: skip
def test_a_value_of_the_wrong_type_is_said_so_in_plain_words(change, field, message):
    found = problems(**change)
    assert (field, message) in found, found


def test_unknown_controller_and_sample_method():
    found = problems(controllers=["mpc", "pid"], samples={"method": "sobol", "n": 3, "axes": {}})
    fields = [f for f, _ in found]
    assert "controllers[1]" in fields
    assert "samples.method" in fields


def test_a_bad_cell_names_its_axis_values_and_field():
    s = study(duration=2.0, axes={"mpc.horizon": {"values": [1.0, 0.4, 0.3]}})
    with pytest.raises(StudyError) as info:
        build_cells(s, load_base(s, None))
    lines = str(info.value).splitlines()
    assert len(lines) == 1  # 1.0 and 0.4 are fine; 0.3 is not a multiple of step 0.2
    assert lines[0].startswith("cell {mpc.horizon: 0.3}: mpc")
    assert "step" in lines[0]


def test_a_path_the_scenario_lacks_is_reported_once():
    s = study(
        duration=2.0, axes={"mpc.horizn": {"values": [1.0, 2.0]}, "robot.d": {"values": [0.1, 0.2]}}
    )
    with pytest.raises(StudyError) as info:
        build_cells(s, load_base(s, None))
    ((field, message),) = info.value.problems
    assert field == "axes.'mpc.horizn'"
    assert "did you mean 'horizon'?" in message


def test_every_bad_cell_is_listed(tmp_path):
    path = tmp_path / "bad.yaml"
    path.write_text(
        "base: paper-fig2\nduration: 2\naxes:\n"
        "  robot.v_max: {values: [-1, 0.8, -2]}\n"
        "  mpc.max_iterations: {values: [0, 5]}\n"
    )
    with pytest.raises(StudyError) as info:
        prepare_study(path)
    text = str(info.value)
    assert text.count("cell {") >= 3
    assert "robot.v_max: -1" in text and "mpc.max_iterations: 0" in text
    assert str(path) in text


class Recorder:
    """A progress that records what it is told."""

    def __init__(self):
        self.calls = []

    def start(self, total, done):
        self.calls.append(("start", total, done))

    def advance(self, rows, failed):
        self.calls.append(("advance", rows, failed))

    def stop(self):
        self.calls.append(("stop",))


def test_checking_the_cells_reports_progress(monkeypatch):
    from formation_mpc.sweeps import cells as cells_module

    s = study(duration=2.0, axes={"mpc.horizon": {"values": [1.0, 0.4, 0.3, 2.0, 0.5]}})
    base = load_base(s, None)
    quiet = Recorder()
    build_cells(study(duration=2.0, axes={"mpc.horizon": {"values": [1.0]}}), base, progress=quiet)
    assert quiet.calls == []  # a small study is checked in a moment: no bar
    monkeypatch.setattr(cells_module, "PROGRESS_MIN_CELLS", 1)
    monkeypatch.setattr(cells_module, "PROGRESS_EVERY", 2)
    seen = Recorder()
    with pytest.raises(StudyError):  # 0.3 and 0.5 are no multiples of the 0.2 s step
        build_cells(s, base, progress=seen)
    assert seen.calls == [
        ("start", 5, 0),
        ("advance", 2, 0),
        ("advance", 2, 1),
        ("advance", 1, 1),
        ("stop",),
    ]


def test_base_relative_to_the_study_file(tmp_path):
    (tmp_path / "sc.yaml").write_text(load_scenario("paper-fig2").to_yaml())
    (tmp_path / "st.yaml").write_text("base: sc.yaml\naxes: {robot.d: {values: [0.1]}}\n")
    prepared = prepare_study(tmp_path / "st.yaml")
    assert prepared.study.name == "st"
    assert len(prepared.cells) == 1


def test_unknown_base_is_a_study_error(tmp_path):
    (tmp_path / "st.yaml").write_text("base: paper-fig22\n")
    with pytest.raises(StudyError) as info:
        prepare_study(tmp_path / "st.yaml")
    assert info.value.problems[0][0] == "base"


# ---------------------------------------------------------------- expansion
def test_grids_expand_to_tidy_values():
    s = study(
        axes={
            "mpc.horizon": {"range": {"start": 0.4, "stop": 2.0, "step": 0.4}},
            "robot.d": {"linspace": {"start": 0.05, "stop": 0.2, "num": 4}},
            "mpc.solver": {"values": ["sqp", "ipopt"]},
        }
    )
    pts = grid_points(s)
    assert len(pts) == 5 * 4 * 2
    assert sorted({p["mpc.horizon"] for p in pts}) == [0.4, 0.8, 1.2, 1.6, 2.0]
    assert sorted({p["robot.d"] for p in pts}) == [0.05, 0.1, 0.15, 0.2]
    assert list(pts[0]) == ["mpc.horizon", "robot.d", "mpc.solver"]


def test_expressions_are_numbers():
    s = study(
        axes={
            "start": {
                "relative": {
                    "x": {"values": [1]},
                    "y": {"values": [0]},
                    "theta": {"values": ["pi/2", "-pi"]},
                }
            }
        }
    )
    assert [p["start_theta"] for p in grid_points(s)] == [math.pi / 2, -math.pi]


@pytest.mark.parametrize("method", ["random", "lhs"])
def test_samples_are_seeded_and_in_bounds(method):
    spec = {
        "method": method,
        "n": 50,
        "seed": 7,
        "axes": {"start.x": {"low": -1, "high": 1}, "robot.d": {"low": 0.05, "high": 0.2}},
    }
    a = sample_points(study(samples=spec).samples)
    b = sample_points(study(samples=spec).samples)
    c = sample_points(study(samples={**spec, "seed": 8}).samples)
    assert a == b and a != c
    x = np.array([p["start_x"] for p in a])
    d = np.array([p["robot.d"] for p in a])
    assert x.min() >= -1 and x.max() < 1 and d.min() >= 0.05 and d.max() < 0.2
    if method == "lhs":  # one point in each of the n strata of every axis
        assert sorted(np.floor((x + 1) / 2 * 50).astype(int)) == list(range(50))
        assert sorted(np.floor((d - 0.05) / 0.15 * 50).astype(int)) == list(range(50))


def test_samples_cross_the_grid_and_ids_are_stable():
    s = study(
        duration=2.0,
        axes={"robot.d": {"values": [0.1, 0.15]}},
        samples={
            "method": "random",
            "n": 3,
            "seed": 1,
            "axes": {"formation.l_ij": {"low": 0.4, "high": 0.6}},
        },
    )
    cells = build_cells(s, load_base(s, None))
    assert len(cells) == 6
    assert [c.id for c in cells] == [c.id for c in build_cells(s, load_base(s, None))]
    assert cells[0].id == cell_id(cells[0].values)
    assert len({c.id for c in cells}) == 6


def test_a_sampled_axis_may_not_also_be_a_grid_axis():
    found = problems(
        axes={"robot.d": {"values": [0.1]}},
        samples={"method": "lhs", "n": 2, "axes": {"robot.d": {"low": 0, "high": 1}}},
    )
    assert found[0][0] == "samples.axes.'robot.d'"


# ---------------------------------------------------------------- start axis
def test_frames_round_trip():
    leader = [0.3, -0.2, 2.0]
    rel = [0.5, -0.25, 0.7]
    assert np.allclose(world_to_relative(leader, relative_to_world(leader, rel)), rel)


def test_start_axis_places_the_follower_relative_to_the_leader():
    s = study(
        duration=2.0,
        axes={
            "start": {
                "relative": {
                    "x": {"values": [-0.5]},
                    "y": {"values": [0.25]},
                    "theta": {"values": [0.3]},
                }
            }
        },
    )
    base = load_base(s, None)
    (cell,) = build_cells(s, base)
    leader = base.build_leader().state(0.0)  # paper-fig2: at (0.8, 0), heading pi/2
    assert np.allclose(leader.pose, [0.8, 0.0, math.pi / 2])
    pose = cell.scenario["followers"][0]["pose"]
    # 0.5 m behind the leader (along its heading, -y here) and 0.25 m to its left (-x).
    assert np.allclose(pose, [0.8 - 0.25, -0.5, math.pi / 2 + 0.3])
    assert np.allclose(world_to_relative(leader.pose, pose), [-0.5, 0.25, 0.3])


def test_start_axis_moves_the_named_follower():
    s = validate_study(
        {
            "base": "paper-fig7",
            "duration": 2.0,
            "axes": {
                "start": {
                    "follower": "k",
                    "relative": {"x": {"values": [-1.0]}, "y": {"values": [0.0]}},
                }
            },
        },
        name="t",
    )
    base = load_base(s, None)
    (cell,) = build_cells(s, base)
    j, k = cell.scenario["followers"]
    assert j["pose"] == list(base.followers[0].pose)
    assert np.allclose(k["pose"], [0.8, -1.0, math.pi / 2])
    assert cell.values == {"start_x": -1.0, "start_y": 0.0, "start_theta": 0.0}


def test_start_axis_with_an_unknown_follower():
    s = study(
        axes={"start": {"follower": "q", "relative": {"x": {"values": [1]}, "y": {"values": [1]}}}}
    )
    with pytest.raises(StudyError) as info:
        build_cells(s, load_base(s, None))
    assert info.value.problems[0][0] == "axes.start.follower"


# ---------------------------------------------------------------- batching
def test_cells_differing_in_start_share_a_controller_key():
    s = study(
        duration=2.0,
        axes={
            "robot.d": {"values": [0.1, 0.2]},
            "start": {"relative": {"x": {"values": [-1, 1]}, "y": {"values": [0.5]}}},
        },
    )
    cells = build_cells(s, load_base(s, None))
    keys = {controller_key(c.scenario, "mpc") for c in cells}
    assert len(cells) == 4 and len(keys) == 2
    units = units_of(cells, ["mpc", "fl"])
    groups = batches(units, size=3)
    assert sorted(len(g) for g in groups) == [2, 3, 3]
    assert sorted(u.cell_id + u.controller for g in groups for u in g) == sorted(
        u.cell_id + u.controller for u in units
    )


# ---------------------------------------------------------------- statistics
@pytest.mark.parametrize(
    ("k", "n", "low", "high"),
    [(0, 10, 0.0, 0.3085), (5, 10, 0.1871, 0.8129), (10, 10, 0.6915, 1.0), (1, 4, 0.0063, 0.8059)],
)
def test_clopper_pearson_known_values(k, n, low, high):
    lo, hi = clopper_pearson(k, n)
    assert lo == pytest.approx(low, abs=5e-5) and hi == pytest.approx(high, abs=5e-5)


def test_clopper_pearson_refuses_bad_counts():
    with pytest.raises(ValueError):
        clopper_pearson(3, 2)
    with pytest.raises(ValueError):
        clopper_pearson(1, 2, confidence=1.0)


# ---------------------------------------------------------------- optional packages
def test_a_missing_extra_is_one_clear_line():
    from formation_mpc.core.errors import MissingExtraError
    from formation_mpc.sweeps._extra import require

    with pytest.raises(MissingExtraError) as info:
        require("pyarrow", "formation_mpc_no_such_module")
    assert str(info.value) == (
        "the sweep needs the 'sweep' extra: pip install 'formation-mpc[sweep]'"
    )
    assert info.value.missing == ("formation_mpc_no_such_module",)


def test_importing_the_sweeps_loads_no_heavy_package():
    import subprocess
    import sys

    code = (
        "import sys, formation_mpc.sweeps, formation_mpc.apps.sweep, formation_mpc.plots.study;"
        "print(sorted(m for m in ('dask', 'distributed', 'pyarrow', 'rich', 'matplotlib')"
        " if m in sys.modules))"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, timeout=120
    )
    assert out.stdout.strip() == "[]"


@pytest.mark.parametrize(
    ("axes", "field", "other"),
    [
        # The runs used 0.4 and 0.3 while the mpc.P column said [0.5, 0.5].
        ({"mpc.P": {"values": [[0.5, 0.5]]}, "mpc.P[0]": {"values": [0.4, 0.3]}},
         "axes.mpc.P[0]", "axes.mpc.P"),
        # The start axis won, and the table listed poses that never ran.
        ({"followers[0].pose": {"values": [[1, 0, 0], [2, 0, 0]]},
          "start": {"relative": {"x": {"values": [0.1]}, "y": {"values": [0]},
                                 "theta": {"values": [0]}}}},
         "axes.start", "axes.followers[0].pose"),
        ({"formation": {"values": [{"l_ij": 0.5, "psi_ij": 3.1}]},
          "formation.l_ij": {"values": [0.4]}},
         "axes.formation.l_ij", "axes.formation"),
    ],
)  # fmt: skip
def test_axes_that_set_the_same_value_are_refused(axes, field, other):
    (problem,) = [p for p in problems(axes=axes) if p[0] == field]
    assert f"sets what {other} sets" in problem[1]


def test_axes_on_neighbouring_values_are_not_overlaps():
    s = study(axes={"mpc.P[0]": {"values": [0.4]}, "mpc.P[1]": {"values": [0.3]},
                    "mpc.horizon": {"values": [2.0]}, "mpc.step": {"values": [0.2]}})  # fmt: skip
    assert s.grid_columns() == ["mpc.P[0]", "mpc.P[1]", "mpc.horizon", "mpc.step"]
