"""How a scenario's formation error degrades under disturbances (``formation-mpc robustness``)."""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from formation_mpc.apps.run import StopRequests, stop_reason
from formation_mpc.core.errors import ConfigurationError
from formation_mpc.results.criteria import SETTLING_RULE
from formation_mpc.results.files import atomic_write_text, results_folder
from formation_mpc.results.metrics import compute_metrics
from formation_mpc.results.record import SimResult
from formation_mpc.scenarios import Scenario
from formation_mpc.scenarios.building import build_controller, build_team_controller
from formation_mpc.scenarios.simulation import simulate
from formation_mpc.sim.disturbances import Disturbances
from formation_mpc.sim.loop import run_steps

__all__ = [
    "ROBUSTNESS_CASES",
    "TEAM_ROBUSTNESS_CASES",
    "RobustnessCase",
    "cases_for",
    "disturbances_note",
    "robustness_table",
]


@dataclass(frozen=True)
class RobustnessCase:
    """One row of the table: disturbances of the run, and what the controller assumes.

    Attributes:
        label: The row's label.
        disturbances: The run's disturbances (the table's seed replaces theirs).
        compensate: Input delay (steps) the MPC predicts through (``mpc.input_delay``).
    """

    label: str
    disturbances: Disturbances = field(default_factory=Disturbances)
    compensate: int | None = None


_ALL = Disturbances(
    pose_noise=(0.01, 0.01),
    actuator_noise=(0.02, 0.05),
    input_delay=1,
    leader_preview="hold",
    leader_loss=0.2,
)

#: The cases run against the clean run (the first).
ROBUSTNESS_CASES: tuple[RobustnessCase, ...] = (
    RobustnessCase("clean"),
    RobustnessCase("pose noise 1 cm, 0.01 rad", Disturbances(pose_noise=(0.01, 0.01))),
    RobustnessCase(
        "actuator noise 0.02 m/s, 0.05 rad/s", Disturbances(actuator_noise=(0.02, 0.05))
    ),
    RobustnessCase("input delay 1 step", Disturbances(input_delay=1)),
    RobustnessCase(
        "input delay 1 step, compensated (mpc.input_delay: 1)", Disturbances(input_delay=1), 1
    ),
    RobustnessCase("leader future unknown (v, w held)", Disturbances(leader_preview="hold")),
    RobustnessCase("20% of leader messages lost", Disturbances(leader_loss=0.2)),
    RobustnessCase("all of the above (delay compensated)", _ALL, 1),
)

#: The cases of a team: the paper models' cases that need no compensated delay (a team's
#: followers cannot be told of one: ``mpc.input_delay`` is for the paper's models), then
#: lost neighbour plans.
TEAM_ROBUSTNESS_CASES: tuple[RobustnessCase, ...] = (
    *(case for case in ROBUSTNESS_CASES if case.compensate is None),
    RobustnessCase("20% of neighbour plans lost", Disturbances(plan_loss=0.2)),
    RobustnessCase(
        "pose noise 1 cm, 0.01 rad and 20% of neighbour plans lost",
        Disturbances(pose_noise=(0.01, 0.01), plan_loss=0.2),
    ),
)


def cases_for(scenario: Scenario) -> tuple[RobustnessCase, ...]:
    """The table's cases for this scenario: the team's, or the paper models'."""
    return TEAM_ROBUSTNESS_CASES if scenario.is_team else ROBUSTNESS_CASES


def _summary(res: SimResult) -> dict[str, Any]:
    m = compute_metrics(res)
    err = res.errors
    ang = np.asarray(res.angle_states)
    last = res.times >= res.times[-1] - 10.0
    settle = [f["settling_time"] for f in m["followers"].values()]
    return {
        "status": res.status,
        "rms_l": float(np.sqrt(np.mean(err[:, ~ang] ** 2))),
        "rms_psi": float(np.sqrt(np.mean(err[:, ang] ** 2))),
        "last10_l": float(np.abs(err[last][:, ~ang]).max()),
        "last10_psi": float(np.abs(err[last][:, ang]).max()),
        "settling_time": None if any(s is None for s in settle) else max(settle),
        "within_limits": all(f["commands"]["within_limits"] for f in m["followers"].values()),
        "fallbacks": sum(m.get("fallbacks", {}).values()),
        # a team's columns (one robot alone: no pair, "-")
        "team": "min_separation" in res.diagnostics,
        # metrics.json's closest robots and obstacle edge (None: no such column)
        "min_separation": ((m.get("closest") or {}).get("robots") or {}).get("distance"),
        "min_clearance": ((m.get("closest") or {}).get("obstacle") or {}).get("distance"),
        "safety_radius": res.safety_radius,
        "warnings": sorted({w["kind"] for w in m.get("warnings", ())}),
    }


def robustness_table(
    scenario: Scenario,
    out_dir: Path,
    *,
    seed: int = 0,
    controller: str = "mpc",
    echo: Callable[[str], object] = lambda s: None,
) -> Path:
    """Run the scenario clean and under each disturbance case; write a Markdown table.

    Stopped by SIGINT or SIGTERM, it writes the table of the cases that finished, marked
    interrupted, then raises :class:`KeyboardInterrupt`.

    Args:
        scenario: The scenario (a team runs :data:`TEAM_ROBUSTNESS_CASES`).
        out_dir: Where ``robustness.md`` and ``robustness.json`` go (checked before the
            first case).
        seed: Seed of every case's disturbances.
        controller: ``"mpc"`` or ``"fl"``.
        echo: Called with one line per case.

    Returns:
        The path of ``robustness.md`` (``robustness.json`` beside it).

    Raises:
        ConfigurationError: The run is too short for the delayed cases.
        OutputError: If ``out_dir`` cannot take the table.
        KeyboardInterrupt: If stopped, once the finished cases are written.
    """
    longest = max(case.disturbances.input_delay for case in cases_for(scenario))
    steps = run_steps(scenario.duration, scenario.mpc.step)
    if steps <= longest:
        raise ConfigurationError(
            "duration",
            f"{scenario.duration:g} s is {steps} step(s): the cases delay the input by up to "
            f"{longest}, which such a run never applies; give at least "
            f"{(longest + 1) * scenario.mpc.step:g} s",
        )
    rows: list[dict[str, Any]] = []
    stopped = ""
    with results_folder(out_dir), StopRequests.active() as stops:
        try:
            for case in cases_for(scenario):
                res = _run_case(scenario, case, seed, controller, stops)
                if res.status == "interrupted":
                    stopped = f"case {case.label!r} was cut short"
                    break
                row = {"case": case.label, **_summary(res)}
                rows.append(row)
                echo(
                    f"{scenario.name} [{case.label}]: RMS l~ {row['rms_l']:.4f} m, "
                    f"RMS psi~ {row['rms_psi']:.4f} rad, {row['status']}"
                )
                if stops.requested:
                    stopped = f"stopped by {stops.signal_name} after case {case.label!r}"
                    break
        except KeyboardInterrupt as exc:
            stopped = stop_reason(exc, stops)
        with stops.writing():
            text = _table(
                scenario.name, controller, seed, rows, stopped, disturbances_note(scenario)
            )
            atomic_write_text(out_dir / "robustness.md", text)
            atomic_write_text(out_dir / "robustness.json", json.dumps(rows, indent=2) + "\n")
    path = out_dir / "robustness.md"
    if stopped:
        raise KeyboardInterrupt(f"{stopped}; {path} lists the {len(rows)} case(s) that finished")
    return path


def _run_case(
    scenario: Scenario, case: RobustnessCase, seed: int, controller: str, stops: StopRequests
) -> SimResult:
    """One case's closed loop; a stop asked during a step ends it after the step."""
    overrides: dict[str, Any] = {}
    if case.compensate is not None:  # the MPC predicts through the delay
        overrides["input_delay"] = case.compensate
    ctrl = (
        build_team_controller(scenario, controller)
        if scenario.is_team
        else build_controller(scenario, controller, **overrides)
    )
    with stops.writing():
        return simulate(
            scenario,
            ctrl,
            disturbances=replace(case.disturbances, seed=seed),
            progress=stops.checkpoint,
        )


def disturbances_note(scenario: Scenario) -> str:
    """What the table says of the scenario's own ``disturbances``: they are not used."""
    if scenario.disturbances == type(scenario.disturbances)():
        return ""
    return (
        "the scenario's own disturbances are not used: each row runs its case's alone "
        "(the first none), with the table's seed"
    )


def _table(
    name: str,
    controller: str,
    seed: int,
    rows: list[dict[str, Any]],
    stopped: str = "",
    note: str = "",
) -> str:
    """The Markdown table of the cases' rows (the first is the clean run)."""
    clean = rows[0] if rows else {"rms_l": 0.0, "rms_psi": 0.0}
    lines = [f"# Robustness of {name} ({controller}, seed {seed})", ""]
    if stopped:
        lines += [f"**Interrupted** ({stopped}): the table lists the cases that finished.", ""]
    if note:
        lines += [f"Note: {note}.", ""]
    team = any(r.get("team", r.get("min_separation") is not None) for r in rows)
    edges = any(r.get("min_clearance") is not None for r in rows)
    lines += [
        "| case | RMS l~ (m) | RMS psi~ (rad) | x clean (l, psi) | last 10 s max l~ (m) "
        "| last 10 s max psi~ (rad) | settling time (s) | fallbacks | in limits |"
        + (" closest robots (m) |" if team else "")
        + (" closest obstacle edge (m) |" if edges else ""),
        "|---|---|---|---|---|---|---|---|---|"
        + ("---|" if team else "")
        + ("---|" if edges else ""),
    ]
    for r in rows:
        ratio = (
            f"{r['rms_l'] / clean['rms_l']:.2f}, {r['rms_psi'] / clean['rms_psi']:.2f}"
            if clean["rms_l"] > 0 and clean["rms_psi"] > 0
            else "-"
        )
        settle = "never" if r["settling_time"] is None else f"{r['settling_time']:.1f}"
        lines.append(
            f"| {r['case']} | {r['rms_l']:.4f} | {r['rms_psi']:.4f} | {ratio} "
            f"| {r['last10_l']:.4f} | {r['last10_psi']:.4f} | {settle} | {r['fallbacks']} "
            f"| {'yes' if r['within_limits'] else 'NO'} |"
            + (f" {_cell(r.get('min_separation'))} |" if team else "")
            + (f" {_cell(r.get('min_clearance'))} |" if edges else "")
        )
    lines += [
        "",
        f"Errors are measured on the true poses. {SETTLING_RULE} With noise this may never "
        "happen: see the last-10-s columns.",
        "",
        _columns_note(rows, team, edges),
        "",
    ]
    return "\n".join(lines)


def _cell(value: float | None) -> str:
    return "-" if value is None else f"{value:.3f}"


def _columns_note(rows: list[dict[str, Any]], team: bool, edges: bool) -> str:
    """What each column holds (and, for a team, the limits its distances compare with)."""
    text = (
        "Columns: RMS l~ and psi~ pool every distance (an l-l link's two included) and every "
        "bearing error of the formation over every step; x clean divides them by the first "
        "row's; the last-10-s columns give the largest error of any of them over the last "
        "10 s; fallbacks counts the commands that came from a fallback, over all robots; in "
        "limits says whether every command was within the robot's limits."
    )
    radius = next((r.get("safety_radius") for r in rows if r.get("safety_radius")), None)
    if team:
        text += " Closest robots: the smallest distance between two robots' centres at a step"
        text += f" (safety radius {radius:g} m)." if radius else "."
    if edges:
        text += " Closest obstacle edge: the smallest distance of a centre to an obstacle's edge"
        text += f" (clearance {0.5 * radius:g} m)." if radius else " (inside: negative)."
    return text + " robustness.json lists each case's warnings (kinds) as well."
