"""Settings for long horizons: ``mpc.guess_law`` and ``mpc.region_penalty``.

``guess_law`` says which law fills the last interval of the next step's first guess.

With the iteration cap and a long horizon, the paper's terminal controller stops the robot
over the shifted plan's last interval, the plan leaves the terminal region, and a
``warm_start: best`` step restarts from the feed-forward roll-out every time, so that the
capped iterations never build on each other. The feed-forward tail keeps the shifted plan
(``benchmarks/bench_horizon.py`` measures both against the converged closed loop).
"""

import numpy as np
import pytest
from pydantic import ValidationError

from formation_mpc.core.errors import ConfigurationError
from formation_mpc.mpc import FormationMPC, MPCSettings
from formation_mpc.results.metrics import closed_loop_cost
from formation_mpc.scenarios import load_scenario
from formation_mpc.scenarios.building import build_controller, build_model, build_settings
from formation_mpc.scenarios.simulation import simulate


def test_the_setting_is_checked_and_reaches_the_controller():
    with pytest.raises(ConfigurationError, match=r"mpc\.guess_law"):
        MPCSettings(guess_law="terminal")
    sc = load_scenario("paper-fig2")
    assert sc.mpc.guess_law == "auto"
    # "auto": the paper's eq. 13 at the paper's 10 intervals, the feed-forward tail beyond.
    assert build_controller(sc, "mpc").guess_law == "paper"
    assert build_controller(sc, "mpc", horizon=4.0).guess_law == "feedforward"
    ctrl = build_controller(sc, "mpc", guess_law="feedforward")
    assert ctrl.settings.guess_law == ctrl.guess_law == "feedforward"
    # The constructor's argument still overrides the setting (the certificate study's use).
    model = build_model(sc)
    other = FormationMPC(model, sc.robot_spec(), build_settings(sc), guess_law="feedforward")
    assert other.guess_law == other.settings.guess_law == "feedforward"
    # The law is no part of the problem: controllers of either law share one.
    paper = FormationMPC(model, sc.robot_spec(), build_settings(sc), problem=other.problem)
    assert paper.guess_law == "paper" and paper.problem is other.problem
    with pytest.raises(ConfigurationError, match="guess_law"):
        FormationMPC(model, sc.robot_spec(), build_settings(sc), guess_law="terminal")


def test_a_scenario_file_names_the_law():
    sc = load_scenario("paper-fig7")
    doc = sc.model_dump()
    doc["mpc"]["guess_law"] = "feedforward"
    assert type(sc).model_validate(doc).mpc.settings().guess_law == "feedforward"
    doc["mpc"]["guess_law"] = "terminal"
    with pytest.raises(ValidationError, match="guess_law"):
        type(sc).model_validate(doc)


def test_the_shifted_plan_with_the_feedforward_tail_is_kept_at_a_long_horizon():
    """l-l at N = 20, 60 steps: the capped loop lands on the converged closed-loop cost.

    Measured: 0.178597 for the feed-forward tail and for 50 iterations a step, against
    0.186051 (+4.2%) with the paper's tail, whose every step restarted from the roll-out.
    """
    sc = load_scenario("paper-fig7")
    horizon = 20 * float(sc.mpc.step)
    costs = {}
    for key, overrides in (
        ("paper", {"guess_law": "paper", "region_penalty": 10.0}),
        ("feedforward", {"guess_law": "feedforward", "region_penalty": 10.0}),
        ("converged", {"max_iterations": 50}),
    ):
        ctrl = build_controller(sc, "mpc", horizon=horizon, qp="structured", **overrides)
        res = simulate(sc, ctrl, duration=60 * float(sc.mpc.step))
        assert res.status == "completed"
        costs[key] = closed_loop_cost(res)
    # The 5-iteration cap within 1% of the converged cost (the horizon study's target).
    assert costs["feedforward"] == pytest.approx(costs["converged"], rel=1e-2)
    # ... and the paper's tail, on the same loop, more than 1% above it: the reason for the
    # setting (measured +4.2%).
    assert costs["paper"] > 1.01 * costs["converged"]


def test_the_region_penalty_is_checked_and_reaches_the_solver():
    for bad in (0.0, -1.0, float("nan")):
        with pytest.raises(ConfigurationError, match=r"mpc\.region_penalty"):
            MPCSettings(region_penalty=bad)
    sc = load_scenario("paper-fig2")
    assert build_controller(sc, "mpc").solver.penalty == 10.0  # the paper's 10 intervals
    assert build_controller(sc, "mpc", horizon=4.0).solver.penalty == 1.0  # longer
    assert build_controller(sc, "mpc", region_penalty=3.0).solver.penalty == 3.0


def test_the_long_horizon_defaults_land_on_the_converged_closed_loop():
    """l-psi at N = 50, 60 steps: the 5-iteration cap within 1% of 50 iterations a step.

    The defaults at 50 intervals are the feed-forward tail and a region penalty of 1.

    Measured: 0.0172095 against 0.0172095; the feed-forward tail alone gives 0.021439
    (+24.6%): with the region's penalty at 10 the line search takes short steps while the
    first plans are far from converged.
    """
    sc = load_scenario("paper-fig2")
    horizon = 50 * float(sc.mpc.step)
    costs = {}
    for key, overrides in (
        ("long", {}),
        ("converged", {"max_iterations": 50, "guess_law": "paper", "region_penalty": 10.0}),
    ):
        ctrl = build_controller(sc, "mpc", horizon=horizon, qp="structured", **overrides)
        res = simulate(sc, ctrl, duration=60 * float(sc.mpc.step))
        assert res.status == "completed"
        costs[key] = closed_loop_cost(res)
        if key == "long":
            assert (ctrl.guess_law, ctrl.solver.penalty) == ("feedforward", 1.0)
    assert costs["long"] == pytest.approx(costs["converged"], rel=1e-2)


def test_start_factor_is_checked_and_decides_which_first_guess_a_step_takes():
    from formation_mpc.core.errors import ConfigurationError
    from formation_mpc.mpc import MPCSettings

    for bad in (0.5, float("nan"), float("inf")):
        with pytest.raises(ConfigurationError, match=r"mpc.start_factor: must be >= 1"):
            MPCSettings(start_factor=bad)
    # At fig. 2's first step the roll-out is ten times better than the zero first guess; at
    # the next two (same poses, so the shifted plan is good) better, but not ten times: with
    # 10 those start from the constructed plan, with 1 from the roll-out (measured).
    sc = load_scenario("paper-fig2")
    leader, poses = sc.build_leader(), np.asarray(sc.initial_poses, dtype=float)
    starts = {}
    for factor in (10.0, 1.0):
        c = build_controller(sc, start_factor=factor)
        starts[factor] = [c.step(0.2 * k, poses, leader)[1].extra["warm_start"] for k in range(3)]
    assert starts[10.0] == ["rollout", "eq13", "eq13"]
    assert starts[1.0] == ["rollout", "rollout", "rollout"]
