"""Time per FormationMPC.step as the horizon grows, dense QP against structured QP.

    python benchmarks/bench_horizon.py [--out benchmarks/results/horizon.json]
                                       [--png benchmarks/results/horizon.png]
                                       [--ns 10 20 30 50 70 100] [--steps 60] [--repeats 3]
                                       [--dense-max-n 50] [--converged-iterations 50]

On ``paper-fig2`` (l-psi) and ``paper-fig7`` (l-l), with the scenario's step (0.2 s) and
the paper's formulation otherwise (5-iteration cap, terminal region on), the horizon is set
to ``N * step`` and the first ``--steps`` steps of the closed loop are run.

Two QP forms of the same SQP (``mpc.qp``, see :mod:`formation_mpc.mpc.shooting`):

* ``dense``: the Gauss-Newton QP condensed on the inputs, solved by DAQP. Its C source
  grows with ``N^2`` to ``N^3``; sources beyond 4 MB of C stay in CasADi's virtual machine
  (the row then reads ``dense (vm)``), and its construction time and memory grow as fast
  (l-l: about 20 s at N = 50, 80 s and 4 GB at N = 100), so it is run only up to
  ``--dense-max-n`` (beyond it a point would take well over a minute).
* ``structured``: the same QP in stage-wise form (the predicted states as variables), one
  small interval function mapped over the horizon, solved by HPIPM. Both take the same
  step from the same plan, to the QP solvers' tolerances.

* ``structured-ff``: the structured form with ``mpc.guess_law: feedforward`` (the next
  step's first guess ends with the feed-forward law instead of the paper's terminal law),
  for the closed-loop cost of the capped iterations at long horizons.
* ``structured-long``: the same with ``mpc.region_penalty: 1`` as well (the SQP's l1
  penalty on the terminal region, 10 by default).
* ``acados`` (when installed, see :mod:`peer_acados`): the same problem in acados's OCP
  template, Gauss-Newton SQP capped at 5 iterations, HPIPM on the partially condensed QP
  (``SPEED_ABS``), its Cython wrapper; generated and compiled once per point (its
  ``compile s``), a new solver from that code for every run.

Per point, the closed-loop cost of the capped runs is compared with the *converged* cost of
that horizon: the same closed loop with ``--converged-iterations`` SQP iterations per step
(structured form), i.e. the cost the 5-iteration cap approximates.

Measurement policy as in ``bench_dompc.py``: controllers are built fresh for each run;
construction (and the C compile, measured cold in a fresh cache on the first construction) is
excluded from per-step times and reported separately; every step is timed with
``time.perf_counter`` around ``ctrl.step(...)``, the first step included; the tables give the
median over ``--repeats`` runs of each run's median / 95th percentile. Ratios against linear
scaling divide those medians (over runs of one invocation).
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import peer_acados
from _common import (
    RESULTS,
    TimedFormationMPC,
    code_state,
    compile_cache,
    fmt,
    loop_record,
    machine_info,
    summarize_runs,
    write_json,
)

from formation_mpc.scenarios import load_scenario
from formation_mpc.scenarios.building import build_controller, build_model
from formation_mpc.scenarios.simulation import simulate

SCENARIOS = ("paper-fig2", "paper-fig7")
NS = (10, 20, 30, 50, 70, 100)
MODES = ("dense", "structured", "structured-ff", "structured-long", "acados")

#: Settings of our modes beyond ``mpc.qp``, pinned (the library's defaults choose them by
#: the horizon: the paper's up to 10 intervals, structured-long's beyond).
PAPER_SETTINGS: dict[str, Any] = {"guess_law": "paper", "region_penalty": 10.0}
MODE_SETTINGS: dict[str, dict[str, Any]] = {
    "dense": PAPER_SETTINGS,
    "structured": PAPER_SETTINGS,
    "structured-ff": {"guess_law": "feedforward", "region_penalty": 10.0},
    "structured-long": {"guess_law": "feedforward", "region_penalty": 1.0},
}


def run_once(
    scenario: Any, N: int, mode: str, n_steps: int, max_iterations: int | None = None
) -> dict[str, Any]:
    """Build a controller of horizon ``N * step``, run ``n_steps`` of the loop, measure."""
    step = float(scenario.mpc.step)
    model = build_model(scenario)
    overrides: dict[str, Any] = {"horizon": N * step, "qp": mode.split("-")[0]}
    overrides.update(MODE_SETTINGS[mode])
    if max_iterations is not None:
        overrides["max_iterations"] = max_iterations
    t0 = time.perf_counter()
    inner = build_controller(scenario, "mpc", model=model, **overrides)
    build_s = time.perf_counter() - t0
    ci = inner.problem.compile_info
    settings = dataclasses.asdict(inner.settings)
    ctrl = TimedFormationMPC(inner)
    result = simulate(scenario, ctrl, duration=n_steps * step)
    statuses = [str(s) for s in result.diagnostics.get("status", [])]
    out = loop_record(result, ctrl.times, step, statuses)
    out.update(
        settings=settings,
        qp_form=inner.problem.qp_form,
        build_s=build_s,
        compile_s=ci.seconds,
        compiled=ci.compiled,
        cached=ci.cached,
        compile_reason=ci.reason,
    )
    return out


def run_acados(
    scenario: Any, N: int, n_steps: int, built: dict[tuple[str, int], Any]
) -> dict[str, Any]:
    """acados's capped SQP on the same closed loop (built once per point, then new solvers)."""
    step = float(scenario.mpc.step)
    ctrl, first = peer_acados.AcadosController.built_once(
        built,
        (scenario.name, N),
        model=build_model(scenario),
        robot=scenario.robot_spec(),
        horizon=N * step,
        step=step,
        P=tuple(scenario.mpc.P),
        S=tuple(scenario.mpc.S),
        max_iter=scenario.mpc.max_iterations,
        qp_solver="PARTIAL_CONDENSING_HPIPM",
        hpipm_mode="SPEED_ABS",
    )
    with peer_acados.quiet_fd1():
        result = simulate(scenario, ctrl, duration=n_steps * step)
    out = loop_record(result, ctrl.times, step, [str(s["status"]) for s in ctrl.stats])
    out.update(
        settings={
            "acados": peer_acados.version(),
            "qp_solver": "PARTIAL_CONDENSING_HPIPM",
            "hpipm_mode": "SPEED_ABS",
            "max_iter": scenario.mpc.max_iterations,
        },
        qp_form="acados",
        build_s=ctrl.setup_seconds,
        compile_s=ctrl.setup_seconds if first else 0.0,
        compiled=True,
        cached=not first,
        compile_reason="",
    )
    return out


def markdown(report: dict[str, Any]) -> str:
    m = report["machine"]
    lines = [
        f"Machine: {m['cpu_model'] or m['processor']} ({m['machine']}, {m['cpu_count']} CPUs), "
        f"Python {m['python']}, CasADi {m['casadi']}, {m['date_utc']}; load average at start "
        f"{m['loadavg_start']}, at end {m.get('loadavg_end')}; code: commit "
        f"{m['code']['commit'][:10]}, uncommitted src changes "
        f"{m['code']['src_changes_uncommitted'] or 'none'}; acados "
        f"{m.get('acados') or 'not run: ' + str(report.get('acados_missing'))}.",
        f"FormationMPC, 5-iteration cap, terminal region on, step {report['step_s']} s; "
        f"{report['steps']} closed-loop steps per run, {report['repeats']} runs; medians over "
        "runs. 'compile s' is the cold C compile of the first construction; 'build s' the "
        "construction time once the library is cached (median of runs 2..). 'vs linear': "
        "the median against the structured form's N = 10 median scaled by N / 10 (acados: "
        "against its own N = 10). 'cost vs "
        f"converged': the closed-loop cost against that of {report['converged_iterations']} "
        "iterations per step at the same horizon. Dense is not run beyond "
        f"N = {report['dense_max_n']} (a point would take well over a minute).",
        "",
        "| scenario | N | mode | median ms | p95 ms | max ms | spread % | vs linear | "
        "compile s | build s | closed-loop cost | cost vs converged % | solver status (run 1) |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in report["rows"]:
        status = ", ".join(f"{k}: {v}" for k, v in r["solver_status"].items())
        lines.append(
            f"| {r['scenario']} | {r['N']} | {r['mode']} | "
            f"{fmt(r['median_ms'], 3)} | {fmt(r['p95_ms'], 3)} | {fmt(r['max_ms'], 3)} | "
            f"{fmt(r['median_ms_spread_pct'], 2)} | {fmt(r.get('vs_linear'), 3)} | "
            f"{fmt(r['compile_s_first'], 3)} | {fmt(r['build_s_warm'], 3)} | "
            f"{fmt(r['closed_loop_cost'], 6)} | {fmt(r.get('cost_vs_converged_pct'), 3)} | "
            f"{status} |"
        )
    return "\n".join(lines)


def plot(report: dict[str, Any], path: Path) -> None:
    """Per-step time against N with a linear reference; cost against the converged cost."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(13, 4.4), layout="constrained")
    ax_t, ax_c, ax_b = fig.subplots(1, 3)
    colours = {"paper-fig2": "tab:blue", "paper-fig7": "tab:red"}
    styles = {
        "dense": ("--", "s"),
        "structured": ("-", "o"),
        "structured-ff": (":", "D"),
        "structured-long": ("-", "v"),
        "acados": ("-.", "^"),
    }
    for sc in report["scenarios"]:
        c = colours.get(sc)
        for mode in MODES:
            rows = [r for r in report["rows"] if r["scenario"] == sc and r["qp"] == mode]
            if not rows:
                continue
            n = np.array([r["N"] for r in rows])
            ls, mk = styles[mode]
            label = f"{sc} ({rows[0]['model']}), {mode}"
            ax_t.plot(n, [r["median_ms"] for r in rows], ls, marker=mk, color=c, label=label)
            ax_c.plot(
                n,
                [r.get("cost_vs_converged_pct", np.nan) for r in rows],
                ls,
                marker=mk,
                color=c,
                label=label,
            )
            ax_b.plot(
                n,
                [max(r["compile_s_first"], r["build_s_warm"]) for r in rows],
                ls,
                marker=mk,
                color=c,
                label=label,
            )
        ref = [r for r in report["rows"] if r["scenario"] == sc and r["qp"] == "structured"]
        if ref and ref[0]["N"] == min(report["ns"]):
            n0, t0 = ref[0]["N"], ref[0]["median_ms"]
            nn = np.array(report["ns"], dtype=float)
            ax_t.plot(nn, t0 * nn / n0, ":", color=c, lw=1.0, label=f"{sc}: linear from N = {n0}")
            ax_t.fill_between(nn, t0 * nn / n0, 1.2 * t0 * nn / n0, color=c, alpha=0.12)
    ax_t.set_xscale("log")
    ax_t.set_yscale("log")
    ax_t.set_xlabel("horizon intervals N = T / delta (step 0.2 s)")
    ax_t.set_ylabel("median time per controller step (ms)")
    ax_t.set_title("Per-step time, 5 SQP iterations (band: linear to 1.2x)")
    ax_t.grid(True, which="both", alpha=0.3)
    ax_t.legend(fontsize=6.5, loc="upper left")
    ax_c.axhline(1.0, color="k", lw=0.8, ls=":", label="1% (the target)")
    # Linear within +-1 %, logarithmic beyond: ours near 0 and the far misses both show.
    ax_c.set_yscale("symlog", linthresh=1.0)
    ax_c.set_ylim(bottom=-1.0)
    ax_c.set_xlabel("horizon intervals N")
    ax_c.set_ylabel("closed-loop cost above converged (%)")
    ax_c.set_title(f"5-iteration cap vs {report['converged_iterations']} iterations")
    ax_c.grid(True, alpha=0.3)
    ax_c.legend(fontsize=6.5)
    ax_b.set_yscale("log")
    ax_b.set_xlabel("horizon intervals N")
    ax_b.set_ylabel("one-off time (s)")
    ax_b.set_title("One-off: cold C compile (or build, if longer)")
    ax_b.grid(True, which="both", alpha=0.3)
    ax_b.legend(fontsize=6.5)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=RESULTS / "horizon.json")
    ap.add_argument("--png", type=Path, default=RESULTS / "horizon.png")
    ap.add_argument("--ns", type=int, nargs="+", default=list(NS))
    ap.add_argument("--steps", type=int, default=60)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--scenarios", nargs="+", default=list(SCENARIOS))
    ap.add_argument(
        "--dense-max-n", type=int, default=50, help="largest N run with the dense QP (50)"
    )
    ap.add_argument(
        "--converged-iterations",
        type=int,
        default=50,
        help="SQP iterations per step of the converged reference run (50)",
    )
    ap.add_argument(
        "--user-cache",
        action="store_true",
        help="use formation_mpc's usual compile cache instead of a fresh one",
    )
    ap.add_argument("--no-acados", action="store_true", help="leave the acados rows out")
    args = ap.parse_args(argv)
    acados_ok, acados_missing = peer_acados.available()
    if args.no_acados:
        acados_ok, acados_missing = False, "--no-acados"
    if not acados_ok:
        print(f"acados rows left out: {acados_missing}", file=sys.stderr, flush=True)

    report: dict[str, Any] = {
        "benchmark": "bench_horizon",
        "machine": machine_info(
            {"acados": f"comma-deps-acados {peer_acados.version()}"} if acados_ok else None
        ),
        "acados_missing": None if acados_ok else acados_missing,
        "repeats": args.repeats,
        "steps": args.steps,
        "ns": args.ns,
        "dense_max_n": args.dense_max_n,
        "converged_iterations": args.converged_iterations,
        "scenarios": args.scenarios,
        "policy": {
            "timer": "time.perf_counter around ctrl.step(...) only",
            "warm_up": "no steps dropped; construction and compile excluded, reported apart",
            "repeats": "fresh controller per run; medians over runs of per-run statistics",
            "compile_cache": "user" if args.user_cache else "fresh temporary folder",
            "settings": "scenario's mpc block with horizon = N * step and mpc.qp forced; "
            "5 iterations; terminal region on",
        },
        "rows": [],
    }
    t_all = time.perf_counter()
    with compile_cache(args.user_cache):
        scenarios = {n: load_scenario(n) for n in args.scenarios}
        report["step_s"] = float(next(iter(scenarios.values())).mpc.step)
        plan = [
            (name, N, mode)
            for name in args.scenarios
            for N in args.ns
            for mode in MODES
            if mode in ("structured", "structured-ff", "structured-long")
            or (mode == "dense" and N <= args.dense_max_n)
            or (mode == "acados" and acados_ok)
        ]
        built: dict[tuple[str, int], Any] = {}
        runs: dict[tuple[str, int, str], list[dict[str, Any]]] = {}
        for r in range(args.repeats):
            for name, N, mode in plan:
                t0 = time.perf_counter()
                if mode == "acados":
                    res = run_acados(scenarios[name], N, args.steps, built)
                else:
                    res = run_once(scenarios[name], N, mode, args.steps)
                runs.setdefault((name, N, mode), []).append(res)
                print(
                    f"[run {r + 1}/{args.repeats}] {name:11s} N={N:3d} {mode:10s} "
                    f"median {res['median_ms']:8.3f} ms  p95 {res['p95_ms']:8.3f} ms  "
                    f"build {res['build_s']:6.2f} s (compile {res['compile_s']:.2f} s, "
                    f"compiled={res['compiled']})  cost {res['closed_loop_cost']:.6f}  "
                    f"({time.perf_counter() - t0:.1f} s)",
                    file=sys.stderr,
                    flush=True,
                )
                if not res["compiled"]:
                    print(f"    not compiled: {res['compile_reason']}", file=sys.stderr)
                if res["run_status"] != "completed":
                    print(f"    run {res['run_status']}: {res['run_reason']}", file=sys.stderr)
        converged: dict[tuple[str, int], dict[str, Any]] = {}
        for name in args.scenarios:
            for N in args.ns:
                res = run_once(
                    scenarios[name], N, "structured", args.steps, args.converged_iterations
                )
                converged[(name, N)] = res
                print(
                    f"[converged] {name:11s} N={N:3d} cost {res['closed_loop_cost']:.6f} "
                    f"median {res['median_ms']:.3f} ms  {res['solver_status']}",
                    file=sys.stderr,
                    flush=True,
                )
        for name, N, mode in plan:
            rs = runs[(name, N, mode)]
            row = summarize_runs(rs, ("median_ms", "p95_ms", "max_ms", "total_s", "first_ms"))
            sc = scenarios[name]
            ref = converged[(name, N)]
            cost = float(np.median([x["closed_loop_cost"] for x in rs]))
            row.update(
                scenario=name,
                model=sc.model,
                N=N,
                horizon_s=N * float(sc.mpc.step),
                qp=mode,
                # Sources beyond formation_mpc.mpc.codegen.MAX_SOURCE_BYTES stay in the VM.
                mode=mode if rs[0]["compiled"] else f"{mode} (vm)",
                compiled=rs[0]["compiled"],
                compile_s_first=rs[0]["compile_s"],
                compile_reason=rs[0]["compile_reason"],
                build_s_first=rs[0]["build_s"],
                build_s_median=float(np.median([x["build_s"] for x in rs])),
                # Construction once the compiled library is cached (runs after the first).
                build_s_warm=float(np.median([x["build_s"] for x in (rs[1:] or rs)])),
                closed_loop_cost=cost,
                converged_cost=ref["closed_loop_cost"],
                converged_solver_status=ref["solver_status"],
                cost_vs_converged_pct=100.0
                * (cost - ref["closed_loop_cost"])
                / ref["closed_loop_cost"],
                final_error_max_abs=float(np.median([x["final_error_max_abs"] for x in rs])),
                solver_status=rs[0]["solver_status"],
                slowest_steps_run1=rs[0]["slowest_steps"],
                run_status=sorted({x["run_status"] for x in rs}),
                controller_settings=rs[0]["settings"],
            )
            report["rows"].append(row)
        for name in args.scenarios:
            base = [r for r in report["rows"] if r["scenario"] == name and r["qp"] == "structured"]
            # acados against its own shortest horizon, our three forms against the structured one.
            peer = [r for r in report["rows"] if r["scenario"] == name and r["qp"] == "acados"]
            for ref_rows, own in (
                (base, lambda r: r["qp"] != "acados"),
                (peer, lambda r: r["qp"] == "acados"),
            ):
                if ref_rows:
                    n0, t0 = ref_rows[0]["N"], ref_rows[0]["median_ms"]
                    for r in report["rows"]:
                        if r["scenario"] == name and own(r):
                            r["vs_linear"] = r["median_ms"] / (t0 * r["N"] / n0)
    report["machine"]["loadavg_end"] = list(os.getloadavg())
    report["machine"]["code_end"] = code_state()
    report["wall_s"] = time.perf_counter() - t_all
    text = markdown(report)
    report["markdown"] = text
    write_json(args.out, report)
    plot(report, args.png)
    print(text)
    print(f"\nwrote {args.out} and {args.png}  ({report['wall_s']:.0f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
