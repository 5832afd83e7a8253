"""Time per control step as the formation grows, on one core and on two (issue 13, item 1).

A column of n followers (n = 1, 10, 50, 100, 200, 1000; spacing 0.5 m, safety radius 0.3 m)
behind a circle leader (radius 4 m, rate 0.1 rad/s), 0.2 s steps. Per n and repeat, the same
run twice, back to back: every follower in this process (``workers=1``), and in two
processes (``workers=2``: this one steps half of the followers while one worker process
steps the other half); the two must give the same commands to the last bit (checked).
Per n: the median, 95th percentile and maximum wall time of a whole synchronous team step,
the same per robot, how much faster than real time the team runs (control interval / median
step), and the second core's speed-up (median step on one / on two), each a median over
repeats; and the CPU time of all processes per step (per robot), which a shared machine
inflates far less than the wall time. The machine may be shared: the load average is
recorded at the start and after each n, and the speed-up compares runs of the same repeat,
seconds apart.

Teams from ``--large`` followers on run ``--large-steps`` steps (fewer than ``--steps``). The
first step of a run (which starts the workers) is left out of the statistics and reported
on its own, as is the build of the team (problems from the compile cache).

First, what the machine can give two processes at all: the same in-process 50-follower run,
alone and as two copies at once (``capacity`` in the results; a throughput of 2 means two
free cores). The second worker cannot gain more than that.

    python benchmarks/bench_team.py [--ns 1 10 50 100 200 1000] [--steps 60] [--repeats 3]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
from _common import RESULTS, fmt, machine_info, step_stats, summarize_runs, write_json

from formation_mpc.control import TeamMPC
from formation_mpc.scenarios import load_scenario
from formation_mpc.scenarios.building import build_team_controller
from formation_mpc.sim.team import simulate_team

WORKERS = (1, 2)


def cpu_seconds(ctrl: TeamMPC) -> float:
    """CPU time used so far by this process and by the team's worker processes (s)."""
    total = time.process_time()
    tick = os.sysconf("SC_CLK_TCK")
    for pid in ctrl.worker_pids:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
        total += (int(fields[11]) + int(fields[12])) / tick  # utime, stime
    return total


class Timed:
    """A team controller with ``perf_counter`` around each step, and the CPU time used."""

    def __init__(self, ctrl: TeamMPC) -> None:
        self.ctrl, self.times, self.cpu, self.name = ctrl, [], [], "team-mpc"

    def reset(self) -> None:
        self.ctrl.reset()
        self.times, self.cpu = [], []

    def published_plans(self) -> dict[str, np.ndarray]:
        return self.ctrl.published_plans()

    def step(self, t, poses, leader, order=None, plans=None):
        t0 = time.perf_counter()
        out = self.ctrl.step(t, poses, leader, order, plans)
        self.times.append(time.perf_counter() - t0)
        self.cpu.append(cpu_seconds(self.ctrl))
        return out


def scenario(n: int):
    base = load_scenario("team-wedge-10")
    return base.replace({"pattern.type": "column", "pattern.n": n, "name": f"bench-column-{n}"})


def run_once(sc: Any, workers: int, steps: int) -> tuple[dict[str, float], np.ndarray]:
    """One closed-loop run: its step statistics and the commands sent."""
    t0 = time.perf_counter()
    ctrl = build_team_controller(sc)
    ctrl.workers = workers
    build_s = time.perf_counter() - t0
    timed = Timed(ctrl)
    with ctrl:
        res = simulate_team(
            graph=sc.team_graph(),
            robot=sc.robot_spec(),
            leader=sc.build_leader(),
            initial_poses=sc.initial_poses,
            duration=steps * sc.mpc.step,
            step=sc.mpc.step,
            controller=timed,
            safety_radius=sc.safety_radius,
        )
    if len(timed.times) < steps:
        raise RuntimeError(
            f"{sc.name}, workers={workers}: the run stopped at step {len(timed.times)}"
        )
    st = step_stats(timed.times[1:])
    st["first_ms"] = timed.times[0] * 1e3
    # CPU of every process per step, the first step (which starts the workers) left out.
    st["cpu_ms"] = (timed.cpu[-1] - timed.cpu[0]) / (len(timed.cpu) - 1) * 1e3
    st["build_s"] = build_s
    st["min_separation"] = float(min(res.diagnostics["min_separation"]))
    return st, np.asarray(res.commands)


def measure(n: int, steps: int, repeats: int) -> dict[str, Any]:
    """Both worker counts for ``n`` followers, ``repeats`` times, interleaved."""
    sc = scenario(n)
    runs: dict[int, list[dict[str, float]]] = {w: [] for w in WORKERS}
    speedups, identical = [], True
    for _ in range(repeats):
        commands = {}
        for w in WORKERS:
            st, commands[w] = run_once(sc, w, steps)
            runs[w].append(st)
        identical &= bool(np.array_equal(commands[1], commands[2]))
        speedups.append(runs[1][-1]["median_ms"] / runs[2][-1]["median_ms"])
    keys = ["median_ms", "p95_ms", "max_ms", "first_ms", "cpu_ms", "build_s"]
    row: dict[str, Any] = {"n": n, "steps": steps, "identical": identical}
    for w in WORKERS:
        s = summarize_runs(runs[w], keys)
        s["per_robot_median_ms"] = s["median_ms"] / n
        s["per_robot_cpu_ms"] = s["cpu_ms"] / n
        s["real_time_factor"] = sc.mpc.step * 1e3 / s["median_ms"]
        row[f"workers_{w}"] = s
    row["min_separation"] = runs[1][0]["min_separation"]
    row["speedup"] = float(np.median(speedups))
    row["speedup_runs"] = speedups
    return row


def probe(n: int, steps: int, start_at: float) -> None:
    """One in-process run of ``n`` followers from ``start_at`` (epoch s); prints ms per step."""
    from formation_mpc.core.robot import arc_step

    sc = scenario(n)
    team = build_team_controller(sc)
    team.workers = 1
    leader, poses = sc.build_leader(), np.asarray(sc.initial_poses, dtype=float)
    for k in range(5):  # past the start-up
        u, _ = team.step(0.2 * k, poses, leader)
        poses = arc_step(poses, u, 0.2)
    time.sleep(max(0.0, start_at - time.time()))
    c0, w0 = time.process_time(), time.perf_counter()
    for k in range(5, 5 + steps):
        u, _ = team.step(0.2 * k, poses, leader)
        poses = arc_step(poses, u, 0.2)
    wall, cpu = time.perf_counter() - w0, time.process_time() - c0
    print(json.dumps({"wall_ms": wall / steps * 1e3, "cpu_ms": cpu / steps * 1e3}))


def capacity(n: int = 50, steps: int = 40, lead: float = 20.0) -> dict[str, Any]:
    """What two processes get done on this machine at once, against one alone.

    The same in-process run of ``n`` followers, alone and then as two copies at once (each
    its own process, started together): ``throughput`` is twice the alone time per step
    over the copies' mean, 2 on two free cores, 1 when the two share one core's worth.
    """

    def runs(copies: int) -> list[dict[str, float]]:
        at = str(time.time() + lead)  # both built and warm by then
        cmd = [sys.executable, __file__, "--probe", str(n), str(steps), at]
        procs = [subprocess.Popen(cmd, stdout=subprocess.PIPE, text=True) for _ in range(copies)]
        outs = [p.communicate(timeout=600)[0] for p in procs]
        return [json.loads(o.strip().splitlines()[-1]) for o in outs]

    alone = runs(1)[0]
    both = runs(2)
    mean = float(np.mean([b["wall_ms"] for b in both]))
    return {
        "n": n,
        "steps": steps,
        "alone": alone,
        "two_at_once": both,
        "throughput": 2.0 * alone["wall_ms"] / mean,
        "loadavg_after": list(os.getloadavg()),
    }


def table(rows: list[dict[str, Any]]) -> str:
    """The Markdown table of the rows."""
    lines = [
        "| followers | steps | 1 worker: step median (ms) | per robot (ms) | x real time "
        "| 2 workers: step median (ms) | p95 (ms) | per robot (ms) | x real time "
        "| speed-up | CPU per robot, 1 / 2 workers (ms) | same commands |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        one, two = r["workers_1"], r["workers_2"]
        lines.append(
            f"| {r['n']} | {r['steps']} | {fmt(one['median_ms'])} "
            f"| {fmt(one['per_robot_median_ms'], 3)} | {fmt(one['real_time_factor'], 3)} "
            f"| {fmt(two['median_ms'])} | {fmt(two['p95_ms'])} "
            f"| {fmt(two['per_robot_median_ms'], 3)} | {fmt(two['real_time_factor'], 3)} "
            f"| {fmt(r['speedup'], 3)} | {fmt(one['per_robot_cpu_ms'], 3)} / "
            f"{fmt(two['per_robot_cpu_ms'], 3)} | {'yes' if r['identical'] else 'NO'} |"
        )
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--ns", type=int, nargs="+", default=[1, 10, 50, 100, 200, 1000])
    ap.add_argument("--steps", type=int, default=60)
    ap.add_argument("--large", type=int, default=500, help="teams from this size on run...")
    ap.add_argument("--large-steps", type=int, default=15, help="...this many steps")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--out", type=Path, default=RESULTS / "team.json")
    ap.add_argument("--probe", nargs=3, metavar=("N", "STEPS", "START_AT"), help=argparse.SUPPRESS)
    ap.add_argument("--no-capacity", action="store_true", help="skip the two-process probe")
    args = ap.parse_args()
    if args.probe:
        probe(int(args.probe[0]), int(args.probe[1]), float(args.probe[2]))
        return
    machine = machine_info()
    cap = None if args.no_capacity else capacity()
    if cap is not None:
        print(f"two processes at once: x{cap['throughput']:.2f} one's throughput", flush=True)
    rows = []
    for n in args.ns:
        steps = args.large_steps if n >= args.large else args.steps
        row = measure(n, steps, args.repeats)
        row["loadavg_after"] = list(os.getloadavg())
        rows.append(row)
        print(
            f"n={n}: {row['workers_1']['median_ms']:.2f} ms on one worker, "
            f"{row['workers_2']['median_ms']:.2f} ms on two (x{row['speedup']:.2f}), "
            f"load {row['loadavg_after'][0]:.2f}",
            flush=True,
        )
    text = table(rows)
    print(text)
    write_json(
        args.out,
        {
            "machine": machine,
            "loadavg_end": list(os.getloadavg()),
            "steps": args.steps,
            "large": args.large,
            "large_steps": args.large_steps,
            "repeats": args.repeats,
            "rows": rows,
            "capacity": cap,
            "table": text,
        },
    )


if __name__ == "__main__":
    main()
