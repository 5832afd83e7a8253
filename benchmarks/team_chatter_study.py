"""Chatter and settling of teams (with avoidance, unless told) under the present defaults.

The eighteen clean runs behind README's "Smooth commands" and ``docs/settings.md``
(``rate_weight``, ``start_factor``): the five shipped team scenarios, and thirteen teams
written from the documented patterns on the documented leaders (spacing 0.5 m unless said,
``d = 0.1``, safety radius 0.3 m):

* a diamond of 3 behind a lemniscate, a wedge of 7 on a circle, a column of 6 behind a
  sinusoid, a line of 5 behind a lemniscate, a diamond of 6 on a circle started off its
  slots, a wedge of 5 behind a lemniscate with jittered starts;
* through obstacles: a wedge of 7 behind a sinusoid, a column of 5 behind a line, a line of 4
  through a gap, a diamond of 6 (spacing 0.6 m) behind a sinusoid, and three more wedges of
  7 behind a sinusoid past three obstacles each.

Per run: the kinds of feasibility warning (``warned``) and, where there are any, how many
seconds after each warned span the formation is back inside the thresholds
(``recovery_after``; ``span_verdicts``, each span's verdict or why the run cannot tell;
``recovered``: all judged ones within 15 s; see ``formation_mpc.results.recovery``),
the worst robot's chatter measure
(steps a minute, ``metrics.json``'s ``chatter_max``) and which robot, the settling time of
the last link, the closest two robots and the closest centre to an obstacle's edge.
``--rate-weight``, ``--start-factor`` and ``--max-iterations`` override the scenarios' own
values (the shipped ``team-paper-fig2``, which has no avoidance, keeps its own). About 6 minutes.

``--random K --seed S`` runs instead K teams drawn at random from the same patterns and
leaders (:func:`random_teams`), most through obstacles beside the leader's path: formations
nobody tuned anything for, the held-out check of the defaults.

    python benchmarks/team_chatter_study.py [--rate-weight 0.1,0] [--start-factor 10]
    python benchmarks/team_chatter_study.py --random 24 --seed 1

``--only NAME,...`` runs just the named teams, from the thirteen written by hand and the
random draws of seeds 1 to 3 (24 each); ``--without obstacles`` or ``--without
safety_radius`` runs them with that part of the scenario removed (the rest, and the
teams' defaults, unchanged): which of the two a burst needs. Both
``--without`` at once run the teams with no avoidance at all, as a user's team without
``safety_radius`` or ``obstacles`` (the five shipped scenarios run as they are), and
``--all-teams`` gives the overrides to such teams too.

    python benchmarks/team_chatter_study.py --only random2-10-line9-line --without obstacles
"""

from __future__ import annotations

import argparse
import json
import tempfile
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from _common import RESULTS, TEAM_LEADERS, machine_info, team_doc, write_json

from formation_mpc.apps.robustness import _summary
from formation_mpc.leaders import make_leader
from formation_mpc.results.metrics import compute_metrics
from formation_mpc.scenarios import load_scenario
from formation_mpc.scenarios.building import build_team_controller
from formation_mpc.scenarios.simulation import simulate

SHIPPED = (
    "team-wedge-10",
    "team-obstacle-gap",
    "team-stress-12",
    "team-column-20",
    "team-paper-fig2",
)
FIELDS = (
    ((0.0, -0.5), (2.5, -0.3), (4.5, 0.5)),
    ((0.5, 0.8), (3.0, 0.0), (5.0, -0.8)),
    ((-0.5, 0.2), (2.0, 0.6), (4.0, -0.2)),
)


def user_teams() -> list[dict[str, Any]]:
    """The thirteen teams written from the documented patterns and leaders."""
    teams = [
        team_doc("diamond3-lemniscate", "diamond", 3, "lemniscate", 80.0),
        team_doc("wedge7-circle", "wedge", 7, "circle", 40.0),
        team_doc("column6-sinusoid", "column", 6, "sinusoid", 40.0),
        team_doc("line5-lemniscate", "line", 5, "lemniscate", 40.0),
        team_doc("diamond6-circle-off-slots", "diamond", 6, "circle", 40.0, offset=(-1.0, 0.3)),
        team_doc(
            "wedge7-sinusoid-field",
            "wedge",
            7,
            "sinusoid",
            60.0,
            obstacles=[((0.0, 0.5), 0.3), ((2.5, 0.3), 0.35), ((4.5, -0.5), 0.3)],
        ),
        team_doc(
            "column5-line-field",
            "column",
            5,
            "line",
            60.0,
            obstacles=[((-2.0, 0.4), 0.3), ((1.0, -0.3), 0.3), ((4.0, 0.2), 0.25)],
        ),
        team_doc(
            "line4-line-gap",
            "line",
            4,
            "line",
            60.0,
            obstacles=[((0.0, 1.4), 0.5), ((0.0, -1.4), 0.5)],
        ),
        team_doc(
            "diamond6-sinusoid-field",
            "diamond",
            6,
            "sinusoid",
            60.0,
            spacing=0.6,
            obstacles=[((1.0, 1.3), 0.3), ((1.0, -0.7), 0.3), ((4.0, 0.9), 0.25)],
        ),
        team_doc(
            "wedge5-lemniscate-jitter",
            "wedge",
            5,
            "lemniscate",
            40.0,
            offset=(-1.0, 0.5),
            jitter=0.1,
            seed=3,
        ),
    ]
    for i, field in enumerate(FIELDS, start=1):
        obstacles = list(zip(field, (0.3, 0.35, 0.3), strict=True))
        name = f"wedge7-field{i}"
        teams.append(team_doc(name, "wedge", 7, "sinusoid", 60.0, obstacles=obstacles))
    return teams


PATTERNS = ("wedge", "column", "line", "diamond")


def random_teams(k: int, seed: int) -> list[dict[str, Any]]:
    """``k`` teams drawn at random (seeded) from the documented patterns and leaders.

    Per team: a pattern, a leader, 3 to 9 robots (a diamond 3, 6 or 9), spacing 0.45 to
    0.7 m, a start offset of 0.4 to 1.2 m behind the leader with up to 0.4 m sideways, and in
    two of three teams 2 to 4 obstacles (radius 0.2 to 0.35 m) beside points of the leader's
    path between 8 s and 25 s before the end, each 0 to 0.8 m off it (so a link may put a
    robot into one).
    """
    rng = np.random.default_rng(seed)
    teams = []
    for i in range(k):
        pattern = PATTERNS[rng.integers(len(PATTERNS))]
        leader = list(TEAM_LEADERS)[rng.integers(len(TEAM_LEADERS))]
        n = int(rng.integers(3, 10))
        if pattern == "diamond":  # a diamond groups its robots in threes
            n = 3 * int(rng.integers(1, 4))
        duration = 60.0
        obstacles: list[tuple[tuple[float, float], float]] = []
        if rng.random() < 2 / 3:
            path = make_leader(TEAM_LEADERS[leader])
            times = np.sort(rng.uniform(8.0, duration - 25.0, int(rng.integers(2, 5))))
            track = path.sample(times)
            for x, y, th in track.poses:
                off = rng.uniform(-0.8, 0.8)
                c = (round(float(x - off * np.sin(th)), 2), round(float(y + off * np.cos(th)), 2))
                obstacles.append((c, round(float(rng.uniform(0.2, 0.35)), 2)))
        teams.append(
            team_doc(
                f"random{seed}-{i}-{pattern}{n}-{leader}",
                pattern,
                n,
                leader,
                duration,
                spacing=round(float(rng.uniform(0.45, 0.7)), 2),
                offset=(
                    round(float(-rng.uniform(0.4, 1.2)), 2),
                    round(float(rng.uniform(-0.4, 0.4)), 2),
                ),
                obstacles=obstacles,
            )
        )
    return teams


def run_case(path: str, overrides: dict[str, Any], everywhere: bool = False) -> dict[str, Any]:
    """One clean run's chatter, settling and clearances.

    ``overrides`` apply to a team with avoidance, and with ``everywhere`` to any team.
    """
    sc = load_scenario(path)
    has_avoidance = sc.safety_radius is not None or len(sc.obstacles_array()) > 0
    ctrl = build_team_controller(sc, **(overrides if has_avoidance or everywhere else {}))
    res = simulate(sc, ctrl)
    s = _summary(res)
    m = compute_metrics(res)
    chatter = m.get("chatter", {})
    clear = [float(v) for v in res.diagnostics.get("min_clearance", []) if v != ""]
    clear = [v for v in clear if np.isfinite(v)]  # no obstacle: inf
    return {
        # Where the feasibility check says the slots need more than the robots can do (the
        # issue then asks for recovery within 15 s of the warned interval, not settling).
        "warned": sorted({w.kind for w in sc.feasibility_warnings()}),
        # per warned span: seconds after its end until the formation is back (None: not back
        # before the next span or the end), and whether every judged span is back in 15 s
        "recovery_after": [x["after"] for x in (m["recovery"] or {}).get("spans", [])],
        # per span True / False, or why the run cannot tell ("approach", "too short", ...)
        "span_verdicts": [
            x["recovered"] if x["recovered"] is not None else x.get("reason")
            for x in (m["recovery"] or {}).get("spans", [])
        ],
        "recovered": (m["recovery"] or {}).get("recovered"),
        "chatter_max": m.get("chatter_max"),
        "worst_robot": max(chatter, key=chatter.get) if chatter else None,
        "settling_time": s["settling_time"],
        "min_separation": s["min_separation"],
        "min_clearance": min(clear) if clear else None,
        "last10_l": s["last10_l"],
        "last10_psi": s["last10_psi"],
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rate-weight", help="r_v,r_w for every team with avoidance")
    parser.add_argument("--start-factor", type=float, help="for every team with avoidance")
    parser.add_argument("--max-iterations", type=int, help="for every team with avoidance")
    parser.add_argument(
        "--all-teams",
        action="store_true",
        help="the three overrides above for teams without avoidance too",
    )
    parser.add_argument(
        "--random", type=int, default=0, metavar="K", help="run K random teams instead"
    )
    parser.add_argument("--seed", type=int, default=0, help="of the random teams")
    parser.add_argument(
        "--only", help="comma-separated team names (hand-written, or random of seeds 1-3)"
    )
    parser.add_argument(
        "--without",
        choices=("obstacles", "safety_radius"),
        action="append",
        default=[],
        help="remove this part of every team run (may be given twice)",
    )
    parser.add_argument(
        "--out", help="default results/team_chatter.json (random: team_chatter_random<S>.json)"
    )
    args = parser.parse_args()
    if args.out is None and (args.only or args.without):
        parser.error("--only and --without need --out (not to overwrite the study's results)")
    if args.out is None:
        name = f"team_chatter_random{args.seed}.json" if args.random else "team_chatter.json"
        args.out = str(RESULTS / name)
    overrides: dict[str, Any] = {}
    if args.rate_weight:
        overrides["rate_weight"] = tuple(float(x) for x in args.rate_weight.split(","))
    if args.start_factor is not None:
        overrides["start_factor"] = args.start_factor
    if args.max_iterations is not None:
        overrides["max_iterations"] = args.max_iterations
    if args.only:
        wanted = args.only.split(",")
        known = {d["name"]: d for d in user_teams()}
        for seed in (1, 2, 3):
            known.update({d["name"]: d for d in random_teams(24, seed)})
        unknown = [n for n in wanted if n not in known]
        if unknown:
            parser.error(f"--only: no team named {', '.join(unknown)}")
        docs = [known[n] for n in wanted]
    else:
        docs = random_teams(args.random, args.seed) if args.random else user_teams()
    if args.without:
        docs = [{k: v for k, v in d.items() if k not in args.without} for d in docs]
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        paths = [] if args.random or args.only else [(name, name) for name in SHIPPED]
        for doc in docs:
            path = Path(tmp) / f"{doc['name']}.yaml"
            path.write_text(yaml.safe_dump(doc))
            paths.append((doc["name"], str(path)))
        for name, path in paths:
            row = {"case": name, **run_case(path, overrides, args.all_teams)}
            rows.append(row)
            print(json.dumps(row), flush=True)
    chatty = [r["case"] for r in rows if (r["chatter_max"] or 0) > 1.0]
    unsettled = [r["case"] for r in rows if r["settling_time"] is None]
    unwarned = [c for c in unsettled if not next(r for r in rows if r["case"] == c)["warned"]]
    summary = {
        "runs": len(rows),
        "chatter_over_1": chatty,
        "not_settled": unsettled,
        "not_settled_unwarned": unwarned,
        "warned_not_recovered": [r["case"] for r in rows if r["recovered"] is False],
        "warned_recovered": [r["case"] for r in rows if r["recovered"] is True],
    }
    print(json.dumps(summary))
    out = {
        "machine": machine_info(),
        "overrides": overrides,
        "without": args.without,
        "all_teams": args.all_teams,
        "summary": summary,
        "rows": rows,
    }
    write_json(Path(args.out), out)


if __name__ == "__main__":
    main()
