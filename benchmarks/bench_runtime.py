"""Real-clock launches: deadlines, latency, formation error against lock step, team size, faults.

Three measurements, each printed as a Markdown table (and kept as JSON in ``--out``):

* ``real``: ``team-wedge-10`` on the real clock at real time, per robot: deadline misses and
  the latency from the plant publishing a step's odometry to the robot's command arriving
  (median, p99), and the formation error against the lock-step launch of the same run;
* ``sizes``: wedges of growing size at real time, to see how many followers this machine
  serves before deadlines are missed;
* ``fault``: ``team-wedge-10`` on the real clock with ``f3`` killed at 20 s and restarted at
  25 s: the smallest separation of any two robots (no collision: above the safety radius)
  and whether the formation settles again.

Usage::

    python benchmarks/bench_runtime.py [real sizes fault] [--duration 60] [--out DIR]
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from formation_mpc.results.files import load_result
from formation_mpc.runtime.launch import Fault, launch
from formation_mpc.runtime.options import NodeOptions
from formation_mpc.scenarios import load_scenario


def _launch(scenario, out: Path, clock: str, **faults):
    t0 = time.monotonic()
    # A busy machine starts twelve Python processes slowly: allow them five minutes.
    result = launch(scenario, out, NodeOptions(clock=clock, startup_s=300.0), **faults)
    if result.status != "completed":
        raise SystemExit(f"launch {out} {result.status}: see {out}/launch/logs")
    wall = time.monotonic() - t0
    return result, load_result(out), wall


def _errors(run) -> np.ndarray:
    return np.abs(run.errors)


def bench_real(base: Path, duration: float, reuse: bool = False) -> dict:
    scenario = load_scenario("team-wedge-10").replace({"duration": duration})
    if reuse:  # the two launches are in base already: analyse them again
        lock_run, lock_wall = load_result(base / "wedge10-lockstep"), float("nan")
        real_run, real_wall = load_result(base / "wedge10-real"), float("nan")
        nodes = json.loads((base / "wedge10-real" / "nodes.json").read_text())["nodes"]
    else:
        _, lock_run, lock_wall = _launch(scenario, base / "wedge10-lockstep", "lockstep")
        real, real_run, real_wall = _launch(scenario, base / "wedge10-real", "real")
        nodes = real.nodes
    robots = nodes["plant"][0]["robots"]
    diff = np.abs(real_run.states - lock_run.states)
    rows = {}
    for name, stats in robots.items():
        me = real_run.follower_names.index(name)
        cols = [i for i, owner in enumerate(real_run.state_followers) if owner == me]
        rows[name] = {
            "deadline_misses": stats["deadline_misses"],
            "latency_median_ms": stats["latency_ms"]["median"],
            "latency_p99_ms": stats["latency_ms"]["p99"],
            "max_state_diff": float(diff[:, cols].max()),
            "final_error_real": float(_errors(real_run)[-1, cols].max()),
            "final_error_lockstep": float(_errors(lock_run)[-1, cols].max()),
        }
    print(f"\n### team-wedge-10, real clock at real time, {duration:.0f} s\n")
    print(
        "| robot | deadline misses | latency median (ms) | latency p99 (ms) "
        "| max abs diff of its states vs lock step | final error real / lock step |"
    )
    print("|---|---|---|---|---|---|")
    for name, r in rows.items():
        print(
            f"| {name} | {r['deadline_misses']} | {r['latency_median_ms']:.1f} "
            f"| {r['latency_p99_ms']:.1f} | {r['max_state_diff']:.3g} "
            f"| {r['final_error_real']:.3g} / {r['final_error_lockstep']:.3g} |"
        )
    print(f"\nwall time: lock step {lock_wall:.1f} s, real {real_wall:.1f} s (with start-up)")
    return {"robots": rows, "wall_s": {"lockstep": lock_wall, "real": real_wall}}


def bench_sizes(base: Path, sizes: list[int], duration: float) -> dict:
    out = {}
    print(f"\n### wedges at real time, {duration:.0f} s each\n")
    print(
        "| followers | deadline misses (all robots) | steps | latency median (ms) "
        "| latency p99 (ms) |"
    )
    print("|---|---|---|---|---|")
    for n in sizes:
        scenario = load_scenario("team-wedge-10").replace({"pattern.n": n, "duration": duration})
        result, _, _ = _launch(scenario, base / f"wedge{n}-real", "real")
        robots = result.nodes["plant"][0]["robots"]
        misses = sum(s["deadline_misses"] for s in robots.values())
        steps = result.nodes["plant"][0].get("steps", 0)
        lat = [s["latency_ms"] for s in robots.values()]
        median = float(np.median([x["median"] for x in lat if x["median"] is not None]))
        p99 = float(max(x["p99"] for x in lat if x["p99"] is not None))
        out[n] = {"misses": misses, "steps": steps, "median_ms": median, "p99_ms": p99}
        print(f"| {n} | {misses} | {steps} x {n} | {median:.1f} | {p99:.1f} |")
    return out


def _settled_again(times: np.ndarray, errors: np.ndarray, after: float, tol: float = 0.05):
    """First time after ``after`` from which every formation error stays below ``tol``."""
    later = times > after
    bad = np.nonzero(later & (errors >= tol))[0]
    if not later.any():
        return None
    if len(bad) == 0:
        return float(times[later][0])
    return float(times[bad[-1] + 1]) if bad[-1] + 1 < len(times) else None


def bench_fault(base: Path, duration: float) -> dict:
    scenario = load_scenario("team-wedge-10").replace({"duration": max(duration, 40.0)})
    result, run, _ = _launch(
        scenario,
        base / "wedge10-kill",
        "real",
        kills=[Fault("f3", 20.0)],
        restarts=[Fault("f3", 25.0)],
    )
    sep = np.asarray(run.diagnostics["min_separation"], dtype=float)
    times = run.times[: len(sep)]
    errors = _errors(run).max(axis=1)[: len(sep)]
    last = times >= times[-1] - 5.0
    robots = result.nodes["plant"][0]["robots"]
    doc = {
        "events": result.events,
        "min_separation": float(sep.min()),
        "min_separation_at": float(times[int(sep.argmin())]),
        "safety_radius": run.safety_radius,
        "max_error_before_kill": float(errors[(times > 15) & (times < 20)].max()),
        "max_error_after_restart_peak": float(errors[times > 25].max()),
        "max_error_last_5s": float(errors[last].max()),
        "settled_again_at": _settled_again(times, errors, 25.0),
        "f3": robots["f3"],
    }
    print("\n### team-wedge-10, real clock, f3 killed at 20 s and restarted at 25 s\n")
    for key, value in doc.items():
        print(f"- {key}: {value}")
    return doc


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("parts", nargs="*", default=["real", "sizes", "fault"])
    parser.add_argument("--duration", type=float, default=60.0)
    parser.add_argument("--size-duration", type=float, default=10.0)
    parser.add_argument("--sizes", type=int, nargs="+", default=[2, 4, 6, 8, 10, 14])
    parser.add_argument("--out", type=Path, default=Path("results/bench-runtime"))
    parser.add_argument("--reuse", action="store_true", help="real: analyse earlier launches")
    args = parser.parse_args()
    report = {}
    if "real" in args.parts:
        report["real"] = bench_real(args.out, args.duration, args.reuse)
    if "sizes" in args.parts:
        report["sizes"] = bench_sizes(args.out, args.sizes, args.size_duration)
    if "fault" in args.parts:
        report["fault"] = bench_fault(args.out, args.duration)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "bench.json").write_text(json.dumps(report, indent=2, default=str) + "\n")


if __name__ == "__main__":
    main()
