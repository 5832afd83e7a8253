"""Checks that need more of the file than one section: the scenario's cross-field checks.

Each function here is the body of one of :class:`~formation_mpc.scenarios.document.Scenario`'s
validators; ``data`` holds the sections validated before the one checked (pydantic validates
the sections in the order :class:`Scenario` declares them), so a check skips what an earlier,
refused section would need. Team scenarios' own checks are in
:mod:`formation_mpc.scenarios.team_checks`.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

import numpy as np

from formation_mpc.core.errors import ConfigurationError
from formation_mpc.core.geometry import circle_meet
from formation_mpc.formations import FormationModel, make_model
from formation_mpc.formations.ll import l_jk_outside, l_jk_range
from formation_mpc.leaders import Leader
from formation_mpc.scenarios.disturbances import DisturbancesConfig
from formation_mpc.scenarios.fields import Section, fmt, problem_error, within
from formation_mpc.scenarios.followers import (
    LINK_KEYS,
    FollowerConfig,
    FormationConfig,
    duplicate_names,
)
from formation_mpc.scenarios.leader import build_leader, leader_of, leader_speed_problem
from formation_mpc.scenarios.models import (
    FOLLOWER_ROLES,
    N_FOLLOWERS,
    N_STATES,
    STATE_NAMES,
    TEAM_MODEL,
)
from formation_mpc.scenarios.mpc import MpcConfig
from formation_mpc.scenarios.robot import RobotConfig
from formation_mpc.scenarios.starts import start_problems
from formation_mpc.scenarios.team import DEFAULT_AVOIDANCE_ORDER, DEFAULT_AVOIDANCE_WEIGHT
from formation_mpc.scenarios.team_checks import safety_problem, team_followers
from formation_mpc.sim.loop import run_steps

if TYPE_CHECKING:
    from formation_mpc.scenarios.document import Scenario

__all__ = [
    "MAX_RUN_STEPS",
    "SINGULARITY_TOLERANCE",
    "delay_fits",
    "followers_fit",
    "formation_fits",
    "leader_builds",
    "links_only_for_team",
    "no_formation_for_team",
    "run_problems",
    "team_only",
    "weights_fit",
]

#: Below this ``|sin(g_jk - g_ik)| / l_ij`` the l-l pattern is degenerate (``G`` singular).
SINGULARITY_TOLERANCE = 1e-6
#: Most control steps a run may take; more is surely a typo.
MAX_RUN_STEPS = 1_000_000


def _start_problems(
    followers: tuple[FollowerConfig, ...], d: float, roles: tuple[str, ...], leader: Leader | None
) -> list[tuple[str, str]]:
    """Followers starting on top of each other, or with a hand point on the leader."""
    poses = np.array([f.pose for f in followers], dtype=float).reshape(-1, 3)
    return start_problems(
        [f.name for f in followers],
        poses,
        d,
        [True] * len(followers),
        leader,
        (),
        lambda i, kind: f"[{i}].pose",
        lambda j: f" (followers[{j}])",
        lambda i: f"the separation l_i{roles[i] if i < len(roles) else i}",
    )


@functools.lru_cache(maxsize=8)
def _ll_model(d: float) -> FormationModel:
    # Any valid pattern: the checks pass their own to the model's functions.
    return make_model("l-l", d, np.ones(N_STATES["l-l"]))


def ll_pattern_problems(formation: FormationConfig, d: float) -> list[tuple[str, str]]:
    """Whether the l-l pattern exists, and whether ``G`` is singular at its steady state."""
    with np.errstate(all="ignore"):
        return _ll_pattern_checks(formation, d)


def _ll_pattern_checks(formation: FormationConfig, d: float) -> list[tuple[str, str]]:
    l_ij, psi_ij = formation.l_ij, formation.psi_ij
    l_ik, l_jk = formation.l_ik, formation.l_jk
    assert l_ik is not None and l_jk is not None
    # j's centre = j's hand point - d (cos, sin)(j's heading): |leader - centre| takes every
    # value in [|l_ij - d|, l_ij + d] as j's heading turns
    near, far = abs(l_ij - d), l_ij + d
    lo, hi = l_jk_range(l_ij, l_ik, d)  # also quoted below, for the singular case
    if l_jk_outside(l_ij, l_ik, l_jk, d) is not None:
        allowed = f"{fmt(lo)} <= l_jk <= {fmt(hi)} m" if lo > 0 else f"0 < l_jk <= {fmt(hi)} m"
        return [
            (
                "l_jk",
                f"no placement of the robots gives l_jk = {fmt(l_jk)} m: j's centre lies "
                f"{fmt(near)}..{fmt(far)} m from the leader (l_ij = {fmt(l_ij)} m, "
                f"d = {fmt(d)} m), and k's hand point, l_ik = {fmt(l_ik)} m from the leader, "
                f"is then {fmt(lo)}..{fmt(hi)} m from j's centre; allowed: {allowed}",
            )
        ]
    # steady state of a formation moving straight: every robot heads as the leader (0)
    hand_j = np.array([l_ij * math.cos(psi_ij), l_ij * math.sin(psi_ij)])
    centre_j = hand_j - np.array([d, 0.0])
    gap = float(np.hypot(*centre_j))
    scale = max(l_ik, l_jk, gap)
    collinear = f"{fmt(abs(gap - l_ik))} and {fmt(gap + l_ik)} m"
    if gap <= 1e-12 * scale:
        if abs(l_ik - l_jk) > 1e-12 * scale:
            return []  # no steady state with shared headings; nothing to evaluate
        return [
            (
                "",
                "degenerate pattern: G_jk is singular: with every robot heading as the leader, "
                "j's centre sits on the leader's centre, so l_ik = l_jk measure the same "
                "distance and fix nothing of k's bearing; change psi_ij (away from 0) or l_ij "
                f"(away from d = {fmt(d)} m), or make l_jk differ from l_ik",
            )
        ]
    meet = circle_meet(np.zeros(2), centre_j, l_ik, l_jk)
    if meet is None:
        return []  # the circles do not meet with shared headings; nothing to evaluate
    leader = np.zeros(3)
    desired = np.array([l_ij, psi_ij, l_ik, l_jk])
    model = _ll_model(d)
    values = []
    for hand_k in meet:
        poses = [centre_j[0], centre_j[1], 0.0, hand_k[0] - d, hand_k[1], 0.0]
        values.append(float(model.singularity_fn(leader, poses, desired)))
    if all(abs(v) < SINGULARITY_TOLERANCE for v in values):
        return [
            (
                "",
                "degenerate pattern: G_jk is singular at this pattern: with every robot heading "
                "as the leader (a formation moving straight), k's hand point is collinear with "
                f"the leader's centre and j's centre (|sin(g_jk - g_ik)| / l_ij = "
                f"{max(abs(v) for v in values):.2g} < {SINGULARITY_TOLERANCE:g}), so l_ik and "
                f"l_jk cannot steer k sideways; move l_jk away from {collinear} "
                f"(allowed: {fmt(lo)} <= l_jk <= {fmt(hi)} m, off those two values)",
            )
        ]
    return []


def leader_builds(leader: Section) -> Section:
    """The leader section, if its leader builds (the leader checks its own parameters)."""
    try:
        build_leader(leader)
    except ConfigurationError as exc:
        raise problem_error([(within("leader", exc.field), exc.problem)]) from None
    except (ValueError, OSError) as exc:  # not a parameter check: the path cannot be built
        raise problem_error([("", str(exc))]) from None
    return leader


def team_only(value: Any, key: str, data: Mapping[str, Any]) -> Any:
    """A team key: its default for a team, refused for the other models."""
    model = data.get("model")
    if model == TEAM_MODEL:
        if key == "avoidance_weight" and value is None:
            return DEFAULT_AVOIDANCE_WEIGHT
        if key == "avoidance_order" and value is None:
            return DEFAULT_AVOIDANCE_ORDER
        if key == "obstacles" and value is None:
            return ()
        return value
    if value is not None and isinstance(model, str):
        raise problem_error(
            [
                (
                    "",
                    f"only for model {TEAM_MODEL} (collision avoidance between followers and "
                    f"obstacles); model {model} has no such key (remove it, or use model "
                    f"{TEAM_MODEL})",
                )
            ]
        )
    return value


def links_only_for_team(value: object, data: Mapping[str, Any]) -> object:
    """The raw followers, refused if they carry links outside a team."""
    model = data.get("model")
    if model == TEAM_MODEL or not isinstance(model, str) or not isinstance(value, list):
        return value
    problems = [
        (
            f"[{i}].{key}",
            f"only for model {TEAM_MODEL} (a follower's own link); model {model} keeps its "
            "pattern in formation",
        )
        for i, item in enumerate(value)
        if isinstance(item, Mapping)
        for key in LINK_KEYS
        if key in item
    ]
    if problems:
        raise problem_error(problems)
    return value


def followers_fit(
    followers: tuple[FollowerConfig, ...] | None, data: Mapping[str, Any]
) -> tuple[FollowerConfig, ...] | None:
    """The followers: as many as the model needs, distinct names, starting apart."""
    model = data.get("model")
    if model == TEAM_MODEL:
        return team_followers(followers, data)
    if followers is None:
        if not isinstance(model, str):
            return None  # the model is refused; which followers it needs is unknown
        roles = ", then ".join(FOLLOWER_ROLES.get(model, ()))
        raise problem_error([("", f"missing required key (model {model} needs {roles})")])
    problems: list[tuple[str, str]] = []
    if isinstance(model, str) and model in N_FOLLOWERS:
        n = N_FOLLOWERS[model]
        if len(followers) != n:
            roles = ", then ".join(FOLLOWER_ROLES[model])
            problems.append(
                ("", f"model {model} needs {n} follower(s) ({roles}), got {len(followers)}")
            )
    elif not followers:
        problems.append(("", "needs at least one follower"))
    problems += duplicate_names(followers)
    if problems:
        raise problem_error(problems)
    robot = data.get("robot")
    if isinstance(robot, RobotConfig):
        leader = leader_of(data.get("leader"))
        named = FOLLOWER_ROLES.get(model, ()) if isinstance(model, str) else ()
        problems = _start_problems(followers, robot.d, named, leader)
    if problems:
        raise problem_error(problems)
    return followers


def no_formation_for_team(value: object, data: Mapping[str, Any]) -> object:
    """The raw formation section, refused for a team."""
    if data.get("model") == TEAM_MODEL and value is not None:
        raise problem_error(
            [
                (
                    "",
                    f"not used by model {TEAM_MODEL}: its desired values sit on the links "
                    "(followers[i].l and psi, or the pattern's spacing); remove formation",
                )
            ]
        )
    return value


def formation_fits(
    formation: FormationConfig | None, data: Mapping[str, Any]
) -> FormationConfig | None:
    """The formation section: the model's keys, and a possible l-l pattern."""
    model = data.get("model")
    if not (isinstance(model, str) and model in STATE_NAMES):
        return formation
    wanted = STATE_NAMES[model]
    if formation is None:
        raise problem_error(
            [("", f"missing required key (model {model} needs {', '.join(wanted)})")]
        )
    problems: list[tuple[str, str]] = []
    for key in FormationConfig.model_fields:
        present = getattr(formation, key) is not None
        if key in wanted and not present:
            problems.append(
                (key, f"missing required key (model {model} needs {', '.join(wanted)})")
            )
        elif key not in wanted and present:
            owners = [m for m, names in STATE_NAMES.items() if key in names]
            problems.append(
                (
                    key,
                    f"not a formation key of model {model} (its keys: {', '.join(wanted)}); "
                    f"{key} belongs to model {' / '.join(owners)}",
                )
            )
    robot = data.get("robot")
    if not problems and model == "l-l" and isinstance(robot, RobotConfig):
        problems = ll_pattern_problems(formation, robot.d)
    if problems:
        raise problem_error(problems)
    return formation


def weights_fit(mpc: MpcConfig, data: Mapping[str, Any]) -> MpcConfig:
    """The mpc section: one weight per state, the stability condition, l-l's s1 = s3."""
    model = data.get("model")
    weights = {"P": mpc.P, "S": mpc.S, "K": mpc.K}
    problems: list[tuple[str, str]] = []
    if isinstance(model, str) and model in N_STATES:
        nz = N_STATES[model]
        names = ", ".join(STATE_NAMES[model])
        for key, values in weights.items():
            if len(values) != nz:
                problems.append(
                    (
                        key,
                        f"model {model} has {nz} formation states ({names}); "
                        f"give {nz} weights, got {len(values)}",
                    )
                )
    elif model == TEAM_MODEL:
        for key, values in weights.items():
            if len(values) != 2:
                problems.append(
                    (
                        key,
                        f"model {TEAM_MODEL} weighs every link alike: 2 weights (l, psi of an "
                        f"l-psi link; l_a, l_b of an l-l link), got {len(values)}",
                    )
                )
    else:
        lengths = {len(v) for v in weights.values()}
        if len(lengths) != 1 or 0 in lengths:
            shown = ", ".join(f"{k}: {len(v)}" for k, v in weights.items())
            problems.append(("", f"P, S and K need one, non-zero length each, got {shown}"))
    if problems:
        raise problem_error(problems)
    try:  # the counts agree by now: the stability condition, and l-l's s1 = s3
        mpc.settings().validate(len(mpc.P))
    except ConfigurationError as exc:
        raise problem_error([(within("mpc", exc.field), exc.problem)]) from None
    except (ValueError, ArithmeticError, np.linalg.LinAlgError) as exc:
        raise problem_error([("P", f"cannot check the stability condition: {exc}")]) from None
    return mpc


def _delay_too_long(delay: int, step: float, steps: int) -> str:
    """Why an input delay of ``delay`` steps does not fit a run of ``steps``."""
    return (
        f"{delay} control steps ({fmt(delay * step)} s) is as long as the whole run "
        f"({steps} steps of {fmt(step)} s); allowed: 0 <= input_delay < {max(steps, 1)}"
    )


def delay_fits(disturbances: DisturbancesConfig, data: Mapping[str, Any]) -> DisturbancesConfig:
    """The disturbances section: an input delay shorter than the run."""
    duration, mpc = data.get("duration"), data.get("mpc")
    if not isinstance(mpc, MpcConfig) or not isinstance(duration, float):
        return disturbances
    ratio = duration / mpc.step
    if not ratio <= MAX_RUN_STEPS:
        return disturbances  # the run's length is refused on its own
    steps = run_steps(duration, mpc.step)
    if disturbances.input_delay >= max(steps, 1):
        raise problem_error(
            [("input_delay", _delay_too_long(disturbances.input_delay, mpc.step, steps))]
        )
    return disturbances


def run_problems(scenario: Scenario) -> list[tuple[str, str]]:
    """The whole file's checks: the run's length, the leader's speed, team restrictions."""
    problems: list[tuple[str, str]] = []
    steps = scenario.duration / scenario.mpc.step
    if steps > MAX_RUN_STEPS:
        problems.append(
            (
                "duration",
                f"duration / mpc.step = {fmt(steps)} control steps; at most "
                f"{MAX_RUN_STEPS} (duration <= {fmt(MAX_RUN_STEPS * scenario.mpc.step)} s "
                f"at step {fmt(scenario.mpc.step)} s)",
            )
        )
    elif run_steps(scenario.duration, scenario.mpc.step) < 1:
        problems.append(
            (
                "duration",
                f"must cover at least one control step (mpc.step = {fmt(scenario.mpc.step)} s), "
                f"got {fmt(scenario.duration)} s",
            )
        )
    else:
        speed = leader_speed_problem(scenario.leader, scenario.duration, scenario.mpc.horizon)
        if speed is not None:
            problems.append(("leader", speed))
    if scenario.model != TEAM_MODEL and scenario.disturbances.plan_loss:
        reason = f"only for model team (no plans are sent in {scenario.model})"
        problems.append(("disturbances.plan_loss", reason))
    if scenario.model == TEAM_MODEL and scenario.mpc.input_delay:
        problems.append(("mpc.input_delay", "not yet supported for model team; allowed: 0"))
    elif 1 <= (n := run_steps(scenario.duration, scenario.mpc.step)) <= MAX_RUN_STEPS and (
        scenario.mpc.input_delay >= n
    ):
        # The MPC predicts through the commands in flight: one per step of the delay.
        delay = _delay_too_long(scenario.mpc.input_delay, scenario.mpc.step, n)
        problems.append(("mpc.input_delay", delay))
    if scenario.model == TEAM_MODEL and scenario.safety_radius is not None and not problems:
        problem = safety_problem(scenario, scenario.safety_radius)
        if problem is not None:
            problems.append(problem)
    return problems
