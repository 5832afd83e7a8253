"""The error tree: every error raised on purpose is a FormationMPCError of the right nature."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import formation_mpc.core as core
from formation_mpc.core import (
    ConfigurationError,
    FormationMPCError,
    LeaderError,
    MissingExtraError,
    ResultsError,
    ScenarioError,
    SingularGeometryError,
    SolverError,
    UsageError,
)
from formation_mpc.core.robot import RobotSpec
from formation_mpc.formations import make_model
from formation_mpc.formations.feasibility import check_feasibility
from formation_mpc.leaders import Line
from formation_mpc.leaders.base import LeaderTrack


@pytest.mark.parametrize(
    ("cls", "builtin"),
    [
        (ConfigurationError, ValueError),
        (ScenarioError, ValueError),
        (LeaderError, ValueError),
        (ResultsError, ValueError),
        (SingularGeometryError, ArithmeticError),
        (SolverError, RuntimeError),
        (UsageError, TypeError),
        (MissingExtraError, ImportError),
    ],
)
def test_each_error_is_a_formation_error_and_a_builtin(cls, builtin):
    assert issubclass(cls, FormationMPCError)
    assert issubclass(cls, builtin)
    assert cls.__doc__
    assert cls.__name__ in core.__all__


def test_configuration_error_names_the_field():
    err = ConfigurationError("mpc.P", "must be positive definite")
    assert str(err) == "mpc.P: must be positive definite"
    assert (err.field, err.problem) == ("mpc.P", "must be positive definite")


def test_leader_error_names_the_leader():
    err = LeaderError("MyLeader", "sample() raised KeyError: 3")
    assert str(err) == "leader MyLeader: sample() raised KeyError: 3"
    assert (err.leader, err.problem) == ("MyLeader", "sample() raised KeyError: 3")


def test_results_error_names_the_path():
    err = ResultsError("out/run/metrics.json", "not valid JSON")
    assert str(err) == "out/run/metrics.json: not valid JSON"
    assert err.path == "out/run/metrics.json"


def test_missing_extra_error_says_what_to_install():
    err = MissingExtraError("runtime")
    assert str(err) == "the 'runtime' extra is needed: pip install 'formation-mpc[runtime]'"
    assert err.extra == "runtime"
    assert err.missing == ()
    assert err.name is None
    err = MissingExtraError("sweep", ("dask", "pyarrow"))
    assert str(err) == (
        "the 'sweep' extra is needed: pip install 'formation-mpc[sweep]' (missing: dask, pyarrow)"
    )
    assert err.name == "dask"
    assert err.missing == ("dask", "pyarrow")


def test_solver_and_usage_errors_keep_their_message():
    assert str(SolverError("f: evaluation failed (return code 1)")) == (
        "f: evaluation failed (return code 1)"
    )
    assert str(UsageError("f: expected 1 arguments, got 2")) == "f: expected 1 arguments, got 2"


# ----------------------------------------------------------------- lower layers' raises


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"d": 0.0}, "robot.d"),
        ({"v_max": float("nan")}, "robot.v_max"),
        ({"w_max": -1.0}, "robot.w_max"),
        ({"v_min": 1.0}, "robot.v_min"),
        ({"d": "0.1"}, "robot.d"),  # a string, not a number (numpy's isfinite raised)
        ({"v_max": None}, "robot.v_max"),
    ],
)
def test_robot_spec_raises_configuration_errors(kwargs, field):
    with pytest.raises(ConfigurationError) as info:
        RobotSpec(**kwargs)
    assert info.value.field == field
    assert str(info.value).startswith(f"{field}: ")


def test_unknown_model_is_a_configuration_error():
    with pytest.raises(ConfigurationError, match="model: unknown formation model 'x-y'"):
        make_model("x-y", 0.1, [0.5, np.pi])


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [({"duration": 0.0}, "duration"), ({"duration": 5.0, "n_samples": 2}, "n_samples")],
)
def test_feasibility_arguments_are_checked(kwargs, field):
    from formation_mpc.formations.graph import FormationGraph, Link

    graph = FormationGraph((Link("f1", ("leader",), "l-psi", (0.5, np.pi)),))
    with pytest.raises(ConfigurationError) as info:
        check_feasibility(graph, Line(heading=0.0, speed=0.3), RobotSpec(), **kwargs)
    assert info.value.field == field


def test_track_type_is_the_leader_sample_type():
    track = Line(heading=0.0, speed=0.3).sample([0.0, 0.1])
    assert isinstance(track, LeaderTrack)


# ----------------------------------------------------------------- FormationMPC misuse


@pytest.fixture(scope="module")
def controller():
    from formation_mpc.formations import LPsiModel
    from formation_mpc.mpc import FormationMPC, MPCSettings

    settings = MPCSettings(horizon=0.6, step=0.2)
    return FormationMPC(LPsiModel(0.1, [0.5, np.pi]), RobotSpec(), settings, compile=False)


class RaisingLeader:
    def sample(self, times):
        raise KeyError("no such time")


class ShortLeader:
    def sample(self, times):
        return Line(heading=0.0, speed=0.3).sample(np.asarray(times)[:-1])


class WrongInputsLeader:
    def sample(self, times):
        tr = Line(heading=0.0, speed=0.3).sample(times)
        return LeaderTrack(times=tr.times, poses=tr.poses, inputs=tr.inputs[:, :1])


class NotATrackLeader:
    def sample(self, times):
        return np.zeros((len(times), 5))


POSE = np.array([[-0.5, 0.0, 0.0]])


@pytest.mark.parametrize("poses", [np.zeros(4), np.zeros((2, 3)), np.zeros((1, 2))])
def test_step_refuses_poses_of_the_wrong_shape(controller, poses):
    with pytest.raises(ConfigurationError, match=r"^poses: expected shape \(1, 3\)") as info:
        controller.step(0.0, poses, Line(heading=0.0, speed=0.3))
    assert info.value.field == "poses"
    assert str(poses.shape) in str(info.value)


def test_step_takes_a_flat_pose(controller):
    controller.reset()
    command, _ = controller.step(0.0, POSE.reshape(-1), Line(heading=0.0, speed=0.3))
    assert command.shape == (1, 2)


def test_a_leader_that_raises_is_named(controller):
    match = r"^leader RaisingLeader: sample\(\) raised KeyError"
    with pytest.raises(LeaderError, match=match) as info:
        controller.step(0.0, POSE, RaisingLeader())
    assert info.value.leader == "RaisingLeader"
    assert isinstance(info.value.__cause__, KeyError)


@pytest.mark.parametrize(
    ("leader", "what"),
    [
        (ShortLeader(), r"poses of shape \(6, 3\) for 7 times, expected \(7, 3\)"),
        (WrongInputsLeader(), r"inputs of shape \(7, 1\) for 7 times, expected \(7, 2\)"),
        (NotATrackLeader(), r"returned a ndarray, expected a LeaderTrack"),
    ],
)
def test_a_leader_with_wrong_samples_is_named(controller, leader, what):
    with pytest.raises(LeaderError, match=what) as info:
        controller.step(0.0, POSE, leader)
    assert info.value.leader == type(leader).__name__
    assert isinstance(info.value, ValueError)  # callers catching ValueError still do


# ----------------------------------------------------------------- desired patterns


@pytest.mark.parametrize(
    ("name", "desired", "message"),
    [
        ("l-psi", [np.nan, np.pi], "desired: l_ij must be finite, got nan"),
        ("l-psi", [0.0, np.pi], "desired: l_ij is a separation and must be > 0 m, got 0"),
        ("l-psi", [-0.5, np.pi], "desired: l_ij is a separation and must be > 0 m, got -0.5"),
        ("l-psi", [0.5, np.inf], "desired: psi_ij must be finite, got inf"),
        ("l-l", [0.5, np.pi, 0.0, 0.5], "desired: l_ik is a separation and must be > 0 m, got 0"),
        ("l-l", [0.5, np.pi, 0.5, np.nan], "desired: l_jk must be finite, got nan"),
    ],
)
def test_models_refuse_impossible_patterns(name, desired, message):
    with pytest.raises(ConfigurationError) as info:
        make_model(name, 0.1, desired)
    assert str(info.value) == message
    assert info.value.field == "desired"


@pytest.mark.parametrize(
    ("desired", "message"),
    [
        ([0.5, -1.0], "desired: l_b is a separation and must be > 0 m, got -1"),
        ([np.inf, 0.5], "desired: l_a must be finite, got inf"),
    ],
)
def test_two_distance_link_refuses_impossible_patterns(desired, message):
    from formation_mpc.formations import DistanceDistanceModel

    with pytest.raises(ConfigurationError) as info:
        DistanceDistanceModel(0.1, desired)
    assert str(info.value) == message


def test_lpsi_keyword_desired_is_checked_too():
    from formation_mpc.formations import LPsiModel

    with pytest.raises(ConfigurationError, match=r"^desired: l_ij must be finite"):
        LPsiModel(d=0.1, desired=[np.nan, np.pi])
    # a bearing may be any finite angle, negative or zero
    assert LPsiModel(d=0.1, desired=[0.5, 0.0]).desired.tolist() == [0.5, 0.0]
    assert LPsiModel(d=0.1, desired=[0.5, -np.pi / 2]).desired[1] == -np.pi / 2


@pytest.mark.parametrize(
    ("kwargs", "field", "fragment"),
    [
        ({"step": "0.2"}, "mpc.step", "must be a number"),
        ({"P": "ab"}, "mpc.P", "must be a list of numbers"),
        ({"P": 0.5}, "mpc.P", "must be a list of numbers"),
        # A non-empty string is truthy: "no" turned the terminal region on.
        ({"terminal_region": "no"}, "mpc.terminal_region", "True or False"),
        ({"max_iterations": True}, "mpc.max_iterations", "must be a number"),
        # Each iteration is unrolled into the step's function: 10**9 never finished building.
        ({"max_iterations": 10**9}, "mpc.max_iterations", "at most 1000"),
    ],
)
def test_mpc_settings_refuse_values_of_the_wrong_type_or_size(kwargs, field, fragment):
    from formation_mpc.mpc import MPCSettings

    with pytest.raises(ConfigurationError) as info:
        MPCSettings(**kwargs)
    assert info.value.field == field and fragment in str(info.value)


def test_a_link_s_desired_values_must_be_finite():
    from formation_mpc.formations.graph import Link

    with pytest.raises(ConfigurationError) as info:
        Link("a", ("leader",), "l-psi", (0.5, float("inf")))
    assert info.value.field == "followers.a.psi"


def test_a_team_step_checks_its_poses_order_and_leader():
    from formation_mpc.control.team import TeamMPC
    from formation_mpc.formations.graph import FormationGraph, Link
    from formation_mpc.mpc import MPCSettings

    graph = FormationGraph(
        (
            Link("a", ("leader",), "l-psi", (0.5, np.pi)),
            Link("b", ("a",), "l-psi", (0.5, np.pi)),
        )
    )
    team = TeamMPC(graph, RobotSpec(), MPCSettings(), compile=False, workers=1)
    poses = np.array([[-0.6, 0.0, 0.0], [-1.2, 0.0, 0.0]])
    leader = Line(start=(0.0, 0.0), heading=0.0, speed=0.2)
    with pytest.raises(ConfigurationError, match="expected shape"):
        team.step(0.0, poses[:1], leader)
    with pytest.raises(ConfigurationError) as info:
        team.step(0.0, poses, leader, order=["a"])  # b would not be stepped
    assert info.value.field == "order"

    class Lost:
        def sample(self, times):
            raise RuntimeError("gps lost")

    with pytest.raises(LeaderError, match="gps lost"):
        team.step(0.0, poses, Lost())
    commands, _ = team.step(0.0, poses, leader, order=["b", "a"])
    assert commands.shape == (2, 2) and np.all(np.isfinite(commands))
    with pytest.raises(ConfigurationError, match="a whole number >= 1"):
        TeamMPC(graph, RobotSpec(), MPCSettings(), compile=False, workers=2.5)


# ----------------------------------------------------------------- arguments of the API


def test_ll_step_refuses_transposed_poses():
    # (3, 2) has the six values of two poses; reshaped, it would scramble them silently.
    from formation_mpc.formations import LLModel
    from formation_mpc.mpc import FormationMPC, MPCSettings

    model = LLModel(0.1, [0.5, 3 * np.pi / 4, 0.5, 0.5 * np.sqrt(2)])
    settings = MPCSettings(P=[0.5] * 4, S=[1] * 4, K=[0.8] * 4)
    ctrl = FormationMPC(model, RobotSpec(), settings, compile=False)
    poses = np.array([[0.0, -0.4, np.pi / 2], [0.0, -0.8, np.pi / 2]])
    with pytest.raises(ConfigurationError, match=r"expected shape \(2, 3\).*got \(3, 2\)"):
        ctrl.step(0.0, poses.T, Line(heading=0.0, speed=0.3))
    command, _ = ctrl.step(0.0, poses.reshape(-1), Line(heading=0.0, speed=0.3))
    assert command.shape == (2, 2)


@pytest.mark.parametrize(
    ("t", "poses", "field"),
    [
        (0.0, "abc", "poses"),
        (0.0, [[0.0, "x", 0.0]], "poses"),
        (None, POSE, "t"),
        ("soon", POSE, "t"),
        (float("nan"), POSE, "t"),
    ],
)
def test_step_names_a_bad_time_or_pose(controller, t, poses, field):
    with pytest.raises(ConfigurationError) as info:
        controller.step(t, poses, Line(heading=0.0, speed=0.3))
    assert info.value.field == field


def test_baseline_checks_its_arguments_as_the_mpc_does():
    from formation_mpc.control import FeedbackLinearization
    from formation_mpc.formations import LPsiModel

    fl = FeedbackLinearization(LPsiModel(0.1, [0.5, np.pi]), RobotSpec(), [0.8, 0.8])
    leader = Line(heading=0.0, speed=0.3)
    with pytest.raises(ConfigurationError, match=r"^poses: expected shape \(1, 3\)"):
        fl.step(0.0, np.zeros((2, 3)), leader)
    with pytest.raises(ConfigurationError) as info:
        fl.step(None, POSE, leader)
    assert info.value.field == "t"
    with pytest.raises(LeaderError, match="RaisingLeader"):
        fl.step(0.0, POSE, RaisingLeader())


def test_controller_parts_must_be_of_their_types_and_agree_on_d():
    from formation_mpc.formations import LPsiModel
    from formation_mpc.mpc import FormationMPC, MPCSettings

    model = LPsiModel(0.1, [0.5, np.pi])
    with pytest.raises(ConfigurationError) as info:
        FormationMPC(model, RobotSpec(), {"horizon": 2.0})  # type: ignore[arg-type]
    assert info.value.field == "settings" and "MPCSettings" in str(info.value)
    with pytest.raises(ConfigurationError) as info:
        FormationMPC(model, (0.8, 1.57), MPCSettings())  # type: ignore[arg-type]
    assert info.value.field == "robot"
    # The model's d would be used and the robot's ignored, silently.
    with pytest.raises(ConfigurationError, match=r"^robot.d: 0.2 m, but the model's hand point"):
        FormationMPC(model, RobotSpec(d=0.2), MPCSettings(), compile=False)


@pytest.mark.parametrize(
    ("d", "desired", "field", "fragment"),
    [
        (0.1, "ab", "desired", "needs 2 numbers"),
        ("0.1", [0.5, np.pi], "robot.d", "must be a number"),
    ],
)
def test_models_name_arguments_that_are_not_numbers(d, desired, field, fragment):
    from formation_mpc.formations import LPsiModel

    with pytest.raises(ConfigurationError) as info:
        LPsiModel(d, desired)
    assert info.value.field == field and fragment in str(info.value)


def test_ll_model_refuses_a_separation_no_placement_gives():
    # validate refuses the same numbers in a scenario file (formation.l_jk).
    from formation_mpc.formations import LLModel

    with pytest.raises(ConfigurationError, match=r"allowed: 0\.3 <= l_jk <= 0\.7 m") as info:
        LLModel(0.1, [0.5, np.pi, 0.1, 5.0])
    assert info.value.field == "desired"
    assert LLModel(0.1, [0.5, np.pi, 0.1, 0.7]).desired[3] == 0.7  # the end of the range


def _two_robot_team(**kw):
    from formation_mpc.control.team import TeamMPC
    from formation_mpc.formations.graph import FormationGraph, Link
    from formation_mpc.mpc import MPCSettings

    graph = FormationGraph(
        (
            Link("a", ("leader",), "l-psi", (0.5, np.pi)),
            Link("b", ("a",), "l-psi", (0.5, np.pi)),
        )
    )
    return TeamMPC(graph, RobotSpec(), MPCSettings(**kw), compile=False, workers=1)


def test_a_team_step_checks_the_plans_it_is_given():
    team = _two_robot_team()
    poses = np.array([[-0.6, 0.0, 0.0], [-1.2, 0.0, 0.0]])
    leader = Line(start=(0.0, 0.0), heading=0.0, speed=0.2)
    good = team.published_plans()
    cases = [
        ({"b": good["b"]}, "plans", "no plan of 'a', which 'b' follows"),
        ({**good, "c": good["a"]}, "plans", "'c' is not a follower of the team"),
        ({**good, "a": good["a"][:, :1]}, "plans['a']", "got (10, 1)"),
        ({**good, "a": "x"}, "plans['a']", "must be numbers"),
    ]
    for plans, field, fragment in cases:
        with pytest.raises(ConfigurationError) as info:
            team.step(0.0, poses, leader, plans=plans)
        assert info.value.field == field and fragment in str(info.value), plans.keys()
    with pytest.raises(ConfigurationError, match="no plan of 'a'"):
        team.step_follower("b", 0.0, poses, leader.sample(np.arange(21) * 0.1), {})
    commands, _ = team.step(0.0, poses, leader, plans=good)
    assert commands.shape == (2, 2)


def test_a_team_refuses_a_compensated_input_delay():
    with pytest.raises(ConfigurationError) as info:
        _two_robot_team(input_delay=1)
    assert info.value.field == "settings.input_delay"


def test_an_endless_or_huge_file_is_refused_before_it_fills_the_memory(tmp_path):
    # validate /dev/zero read until the kernel killed it at 24 GB.
    from formation_mpc.scenarios import load_scenario
    from formation_mpc.scenarios.registry import MAX_FILE_BYTES
    from formation_mpc.sweeps.study import StudyError, load_study

    big = tmp_path / "big.yaml"
    big.write_bytes(b"#" * (MAX_FILE_BYTES + 1))
    for path in ("/dev/zero", str(big)):
        with pytest.raises(ScenarioError, match="holds more than 10 MB"):
            load_scenario(path)
        with pytest.raises(StudyError, match="holds more than 10 MB"):
            load_study(path)


def test_a_study_file_refuses_a_key_given_twice_and_names_itself_for_bytes(tmp_path):
    from formation_mpc.sweeps.study import StudyError, load_study

    twice = tmp_path / "twice.yaml"
    twice.write_text(
        "name: s\nbase: paper-fig2\naxes:\n  formation.l_ij: {values: [0.4]}\n"
        "  formation.l_ij: {values: [0.6]}\n"
    )
    with pytest.raises(StudyError, match=r"duplicate key 'formation\.l_ij'"):
        load_study(twice)
    binary = tmp_path / "b.yaml"
    binary.write_bytes(b"\xa4\x00\xff")
    with pytest.raises(StudyError, match="not UTF-8 text") as info:
        load_study(binary)
    assert str(binary) in str(info.value)


def test_a_base_60_number_is_not_taken_for_a_number(tmp_path):
    # YAML 1.1 reads 1:30 as 90: a duration of 1:30 ran 90 s.
    from formation_mpc.scenarios import load_scenario_text
    from formation_mpc.scenarios.registry import strict_yaml

    assert strict_yaml("a: 1:30") == {"a": "1:30"}
    assert strict_yaml("a: [90, 1.5, -2, .5, 0x1f, .inf]") == {
        "a": [90, 1.5, -2, 0.5, 31, float("inf")]
    }
    text = Path(__file__).parents[1] / "src/formation_mpc/scenarios/data/paper-fig2.yaml"
    changed = text.read_text().replace("duration: 40.0", "duration: 1:30")
    assert "duration: 1:30" in changed
    with pytest.raises(ScenarioError, match="duration: invalid expression '1:30'"):
        load_scenario_text(changed)


def test_a_team_names_parts_of_the_wrong_type():
    from formation_mpc.control.team import TeamMPC
    from formation_mpc.formations.graph import FormationGraph, Link
    from formation_mpc.mpc import MPCSettings

    graph = FormationGraph((Link("a", ("leader",), "l-psi", (0.5, np.pi)),))
    for args, field in (
        ((graph, RobotSpec(), {"horizon": 2.0}), "settings"),
        ((graph, {"d": 0.1}, MPCSettings()), "robot"),
    ):
        with pytest.raises(ConfigurationError) as info:
            TeamMPC(*args, compile=False, workers=1)
        assert info.value.field == field
    team = _two_robot_team()
    poses = np.array([[-0.6, 0.0, 0.0], [-1.2, 0.0, 0.0]])
    with pytest.raises(ConfigurationError, match="must map follower names to plans"):
        team.step(0.0, poses, Line(heading=0.0, speed=0.2), plans=[np.zeros((10, 2))])
