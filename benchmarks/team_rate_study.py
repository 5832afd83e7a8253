"""The input-rate penalty of teams: smooth under noise, held back where avoidance binds.

Runs teams with collision avoidance under candidate ``rate_weight`` values and records, per
run, whether every link settled, the worst link error over the last 10 s, the chatter measure
of the worst robot (steps a minute, ``metrics.json``'s ``chatter_max``) and the closest two
robots. The cases:

* twelve obstacle-free teams written from the documented patterns (``wedge`` of 7,
  ``column`` of 6, ``line`` of 5, ``diamond`` of 6; spacing 0.5 m, ``d = 0.1``, safety radius
  0.3 m) on the documented leaders (a 4 m circle at 0.1 rad/s, a sinusoid at 0.25 m/s, a
  4 m lemniscate at 0.05 rad/s), 40 s, clean and with 1 cm / 0.01 rad of pose noise and 20%
  of the neighbour plans lost (seed 0);
* four wedges of seven behind a sinusoid past three obstacles (the field of
  ``tests/test_stress.py`` and three others), 60 s, clean;
* the shipped teams with avoidance, clean.

It is what ``docs/settings.md`` (``rate_weight``) and README report for its noise runs. By
default every step chooses its first guess as the paper does (``start_factor`` 10), as when
the first of those numbers were measured (``results/team_rate_study.json``);
``--start-factor 1`` runs it with the teams' present default
(``results/team_rate_study_start1.json``, ``[0.1, 0.05]`` only; see
``team_chatter_study.py`` for more clean runs under the present defaults). About 4 minutes
per weight:

    python benchmarks/team_rate_study.py [--weights 0.1,0 0.1,0.05] [--start-factor 10] [--out PATH]
"""

from __future__ import annotations

import argparse
import json
import tempfile
from pathlib import Path

import yaml
from _common import RESULTS, machine_info, team_doc, write_json

from formation_mpc.apps.robustness import _summary
from formation_mpc.results.metrics import compute_metrics
from formation_mpc.scenarios import load_scenario
from formation_mpc.scenarios.building import build_team_controller
from formation_mpc.scenarios.simulation import simulate
from formation_mpc.sim.disturbances import Disturbances

#: The leaders of the obstacle-free teams (of the documented ones in ``TEAM_LEADERS``).
LEADERS = ("circle", "sinusoid", "lemniscate")
PATTERNS = {"wedge": 7, "column": 6, "line": 5, "diamond": 6}
FIELDS = (
    ((0.0, 0.5), (2.5, 0.3), (4.5, -0.5)),
    ((0.0, -0.5), (2.5, -0.3), (4.5, 0.5)),
    ((0.5, 0.8), (3.0, 0.0), (5.0, -0.8)),
    ((-0.5, 0.2), (2.0, 0.6), (4.0, -0.2)),
)
SHIPPED = ("team-wedge-10", "team-obstacle-gap", "team-stress-12", "team-column-20")
NOISY = Disturbances(pose_noise=(0.01, 0.01), plan_loss=0.2)


def cases(folder: Path) -> list[tuple[str, str, Disturbances | None]]:
    """``(case name, scenario path or name, disturbances)`` of the study."""
    out: list[tuple[str, str, Disturbances | None]] = []

    def written(doc: dict) -> str:
        path = folder / f"{doc['name']}.yaml"
        path.write_text(yaml.safe_dump(doc))
        return str(path)

    for pattern, n in PATTERNS.items():
        for leader in LEADERS:
            path = written(team_doc(f"{pattern}-{leader}", pattern, n, leader, 40.0))
            out += [(f"{pattern}-{leader}", path, None), (f"{pattern}-{leader} noisy", path, NOISY)]
    for i, field in enumerate(FIELDS):
        obstacles = list(zip(field, (0.3, 0.35, 0.3), strict=True))
        doc = team_doc(f"wedge-of-seven-{i}", "wedge", 7, "sinusoid", 60.0, obstacles=obstacles)
        out.append((doc["name"], written(doc), None))
    out += [(name, name, None) for name in SHIPPED]
    return out


def run_case(
    path: str,
    weight: tuple[float, float],
    disturbances: Disturbances | None,
    start_factor: float = 10.0,
) -> dict:
    """One run's settling, last-10-s errors, chatter and closest robots."""
    sc = load_scenario(path)
    ctrl = build_team_controller(sc, rate_weight=weight, start_factor=start_factor)
    res = simulate(sc, ctrl, disturbances=disturbances)
    s = _summary(res)
    return {
        "settling_time": s["settling_time"],
        "last10_l": s["last10_l"],
        "last10_psi": s["last10_psi"],
        "chatter_max": compute_metrics(res).get("chatter_max"),
        "min_separation": s["min_separation"],
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--weights", nargs="+", default=["0.1,0", "0.1,0.01", "0.1,0.02", "0.1,0.05"]
    )
    parser.add_argument("--start-factor", type=float, default=10.0)
    parser.add_argument("--out", default=str(RESULTS / "team_rate_study.json"))
    args = parser.parse_args()
    weights = [tuple(float(x) for x in w.split(",")) for w in args.weights]
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for case, path, dist in cases(Path(tmp)):
            for weight in weights:
                measured = run_case(path, weight, dist, args.start_factor)
                row = {"case": case, "rate_weight": list(weight), **measured}
                rows.append(row)
                print(json.dumps(row), flush=True)
    write_json(
        Path(args.out),
        {
            "benchmark": "team_rate_study",
            "machine": machine_info(),
            "start_factor": args.start_factor,
            "rows": rows,
        },
    )


if __name__ == "__main__":
    main()
