"""FormationMPC against do-mpc and acados on the same closed loop, in one process and one run.

    python benchmarks/bench_dompc.py [--out benchmarks/results/dompc.json] [--repeats 7]
                                     [--steps N] [--scenarios paper-fig2 paper-fig7]

Both controllers solve the paper's problem on ``paper-fig2`` (l-psi) and ``paper-fig7``
(l-l): horizon 2 s, step 0.2 s (N = 10), stage cost z'Pz with P = 0.5 I, terminal cost
1/2 z'Sz with S = I, no input weight, 0 <= v <= 0.8, |w| <= pi/2. Both closed loops run
through :func:`formation_mpc.sim.simulate`: the same exact-arc plant
(:func:`formation_mpc.core.robot.arc_step`), the same leader, the same saturation.

do-mpc is set up the way its documentation shows: a continuous-time model (follower poses
as states, ``v, w`` per follower as inputs, the leader's pose as time-varying parameters
set by ``set_tvp_fun`` at the stage times ``t + k * step``), the formation error from
formation_mpc's own ``model.error_fn`` called on the symbols, and do-mpc's defaults
(orthogonal collocation, Radau degree 2, one finite element per step; IPOPT with MUMPS to
convergence). IPOPT's printing is turned off (output only). do-mpc sums ``lterm`` at the
start of each interval without a time factor, so the stage term is ``step * z'Pz`` (the
rectangle rule of the integral our controller integrates with Simpson's rule).

acados (when installed as :mod:`peer_acados` describes) states the same problem in its OCP
template: discrete dynamics by the same exact arc, the same Simpson stage cost (nonlinear
least squares on the errors at each interval's start, middle and end), the same terminal
penalty and l1-softened terminal region, Gauss-Newton SQP capped at 5 iterations, HPIPM; see
:mod:`peer_acados` for where it differs. Two rows: acados's QP defaults (partial condensing,
HPIPM ``BALANCE``) and its fastest setting found here (full condensing, ``SPEED_ABS``).
Without acados the rows are left out and the reason printed.

do-mpc cannot impose the paper's terminal region at the last stage alone (its nonlinear
constraints apply at every stage), so FormationMPC runs both with the region (its default,
the paper's formulation) and without it (like-for-like with do-mpc); do-mpc runs without.

Measurement policy: each controller is constructed fresh for each run; construction
(FormationMPC: building the CasADi problem and compiling it to C, measured cold in a fresh
compile cache on the first construction; do-mpc: model set-up and ``MPC.setup()``) is
excluded from the per-step times and reported separately. Every step of the closed loop is
timed, including the first (cold, zero-input guess) step; no warm-up steps are dropped. The
timer is ``time.perf_counter`` around the controller call only: ``ctrl.step(t, poses,
leader)`` for ours, ``mpc.make_step(x0)`` (which calls the tvp callback) for do-mpc. The whole
set of closed loops is repeated ``--repeats`` times, in a rotated order; the tables show the
median over runs of the per-run statistics, and ratios do-mpc / ours are formed within each
run and then their median is taken.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import io
import os
import sys
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import casadi as ca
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

from formation_mpc.core.robot import RobotSpec
from formation_mpc.formations.base import FormationModel
from formation_mpc.scenarios import load_scenario
from formation_mpc.scenarios.building import build_controller, build_model
from formation_mpc.scenarios.simulation import simulate

with warnings.catch_warnings():
    # do-mpc announces its optional extras (ONNX, opcua, torch) on import.
    warnings.simplefilter("ignore")
    import do_mpc

# do-mpc's own set-up calls numpy on CasADi values; CasADi 3.8 warns about that once.
warnings.filterwarnings(
    "ignore", message=r"\s*casadi: a numpy function was called", category=FutureWarning
)

SCENARIOS = ("paper-fig2", "paper-fig7")
TIME_KEYS = ("median_ms", "p95_ms", "max_ms", "total_s", "first_ms")


# ----------------------------------------------------------------------------- controllers
@dataclass(frozen=True)
class RowSpec:
    """One controller configuration of the table."""

    key: str
    label: str
    kind: str  # "ours" or "do-mpc"
    terminal_region: bool
    overrides: dict[str, Any] = field(default_factory=dict)
    role: str = "timed"  # "timed": in the speed comparison; "reference": converged cost


ROWS = (
    RowSpec("ours_5it_tr", "FormationMPC, 5 it, terminal region (paper)", "ours", True),
    RowSpec(
        "ours_5it_notr",
        "FormationMPC, 5 it, no terminal region",
        "ours",
        False,
        {"terminal_region": False},
    ),
    RowSpec("dompc_notr", "do-mpc (collocation + IPOPT), no terminal region", "do-mpc", False),
    RowSpec(
        "acados_5it_tr",
        "acados, 5 it, HPIPM full condensing SPEED_ABS, region",
        "acados",
        True,
        {"qp_solver": "FULL_CONDENSING_HPIPM", "hpipm_mode": "SPEED_ABS"},
    ),
    RowSpec(
        "acados_5it_tr_defaults",
        "acados, 5 it, HPIPM defaults (partial condensing, BALANCE), region",
        "acados",
        True,
        {},
    ),
    RowSpec(
        "ours_sqp200_tr",
        "FormationMPC SQP to convergence (200 it), region",
        "ours",
        True,
        {"max_iterations": 200},
        "reference",
    ),
    RowSpec(
        "ours_sqp200_notr",
        "FormationMPC SQP to convergence (200 it), no region",
        "ours",
        False,
        {"max_iterations": 200, "terminal_region": False},
        "reference",
    ),
    RowSpec(
        "ours_ipopt200_tr",
        "our NLP by IPOPT to convergence (200 it), region",
        "ours",
        True,
        {"max_iterations": 200, "solver": "ipopt"},
        "reference",
    ),
    RowSpec(
        "ours_ipopt200_notr",
        "our NLP by IPOPT to convergence (200 it), no region",
        "ours",
        False,
        {"max_iterations": 200, "solver": "ipopt", "terminal_region": False},
        "reference",
    ),
)


class _TimedSolver:
    """Wraps do-mpc's ``nlpsol`` so the time inside IPOPT can be told from do-mpc's own."""

    def __init__(self, solver: ca.Function) -> None:
        self._solver = solver
        self.seconds = 0.0

    def __call__(self, **kwargs: Any) -> Any:
        t0 = time.perf_counter()
        out = self._solver(**kwargs)
        self.seconds += time.perf_counter() - t0
        return out

    def __getattr__(self, name: str) -> Any:
        return getattr(self._solver, name)


class DoMPCController:
    """do-mpc's MPC for the same problem, behind the simulator's ``step`` interface.

    Args:
        model: formation_mpc's model (its ``error_fn`` forms the cost).
        robot: Input limits.
        horizon, step: Horizon and control interval (s).
        P, S: Stage and terminal weights (diagonals).
        leader: The leader the tvp callback samples (do-mpc calls it during set-up; each
            ``step`` then uses the leader the simulator passes).
    """

    name = "do-mpc"

    def __init__(
        self,
        model: FormationModel,
        robot: RobotSpec,
        horizon: float,
        step: float,
        P: tuple[float, ...],
        S: tuple[float, ...],
        leader: Any,
    ) -> None:
        t0 = time.perf_counter()
        self.model = model
        self.nf = model.n_followers
        self.dt = float(step)
        self.N = round(horizon / step)
        m = do_mpc.model.Model("continuous")
        pose_syms = []
        for f in range(self.nf):
            x = m.set_variable("_x", f"x{f}")
            y = m.set_variable("_x", f"y{f}")
            th = m.set_variable("_x", f"th{f}")
            v = m.set_variable("_u", f"v{f}")
            w = m.set_variable("_u", f"w{f}")
            m.set_rhs(f"x{f}", v * ca.cos(th))
            m.set_rhs(f"y{f}", v * ca.sin(th))
            m.set_rhs(f"th{f}", w)
            pose_syms += [x, y, th]
        lx = m.set_variable("_tvp", "leader_x")
        ly = m.set_variable("_tvp", "leader_y")
        lth = m.set_variable("_tvp", "leader_theta")
        z = model.error_fn(ca.vertcat(lx, ly, lth), ca.vertcat(*pose_syms), ca.DM(model.desired))
        m.set_expression("stage", ca.bilin(ca.diag(ca.DM(P)), z, z))
        m.set_expression("terminal", 0.5 * ca.bilin(ca.diag(ca.DM(S)), z, z))
        m.setup()
        mpc = do_mpc.controller.MPC(m)
        mpc.settings.n_horizon = self.N
        mpc.settings.t_step = self.dt
        mpc.settings.supress_ipopt_output()  # 'ipopt.print_level': 0, 'ipopt.sb', 'print_time'
        # do-mpc sums lterm once per interval (no time factor): step * z'Pz is the integral's
        # rectangle rule, so stage and terminal terms keep the paper's relative weight.
        mpc.set_objective(lterm=self.dt * m.aux["stage"], mterm=m.aux["terminal"])
        mpc.set_rterm(**{f"{c}{f}": 0.0 for f in range(self.nf) for c in ("v", "w")})
        for f in range(self.nf):
            mpc.bounds["lower", "_u", f"v{f}"] = robot.v_min
            mpc.bounds["upper", "_u", f"v{f}"] = robot.v_max
            mpc.bounds["lower", "_u", f"w{f}"] = -robot.w_max
            mpc.bounds["upper", "_u", f"w{f}"] = robot.w_max
        self._tvp = mpc.get_tvp_template()
        self._leader = leader
        mpc.set_tvp_fun(self._tvp_fun)
        mpc.setup()
        self.mpc = mpc
        self._solver = _TimedSolver(mpc.S)
        mpc.S = self._solver
        self.setup_seconds = time.perf_counter() - t0
        self.reset()

    def _tvp_fun(self, t_now: float) -> Any:
        track = self._leader.sample(t_now + self.dt * np.arange(self.N + 1))
        for k in range(self.N + 1):
            self._tvp["_tvp", k] = track.poses[k]
        return self._tvp

    def reset(self) -> None:
        self.times: list[float] = []
        self.solver_times: list[float] = []
        self.stats: list[dict[str, Any]] = []
        self.first_plan: np.ndarray | None = None
        self._started = False

    def plan(self) -> np.ndarray:
        """The inputs of the last solution, ``(N, nf, 2)``."""
        U = [np.asarray(self.mpc.opt_x_num["_u", k, 0]).reshape(-1) for k in range(self.N)]
        return np.asarray(U).reshape(self.N, self.nf, 2)

    def step(self, t: float, poses: np.ndarray, leader: Any) -> tuple[np.ndarray, dict]:
        x0 = np.asarray(poses, dtype=float).reshape(-1, 1)
        self._leader = leader
        if not self._started:
            # do-mpc's documented start: the initial state, and the initial guess from it
            # (states at x0, inputs zero: the same first guess as the paper's u = 0).
            self.mpc.t0 = 0.0
            self.mpc.x0 = x0
            self.mpc.set_initial_guess()
            self._started = True
        t_dompc = float(np.asarray(self.mpc.t0, dtype=float).reshape(-1)[0])
        if abs(t_dompc - t) > 1e-9:
            raise RuntimeError(f"do-mpc clock {t_dompc} != closed-loop time {t}")
        s0 = self._solver.seconds
        t0 = time.perf_counter()
        u0 = self.mpc.make_step(x0)
        self.times.append(time.perf_counter() - t0)
        self.solver_times.append(self._solver.seconds - s0)
        st = self.mpc.solver_stats
        self.stats.append(
            {
                "status": str(st.get("return_status", "?")),
                "success": bool(st.get("success", False)),
                "iterations": int(st.get("iter_count", 0)),
            }
        )
        if self.first_plan is None:
            self.first_plan = self.plan()
        return np.asarray(u0, dtype=float).reshape(self.nf, 2), {
            "status": self.stats[-1]["status"],
            "iterations": self.stats[-1]["iterations"],
        }


# ----------------------------------------------------------------------------- one run
def build_row(
    spec: RowSpec, scenario: Any, built: dict[tuple[str, str], Any] | None = None
) -> tuple[Any, dict[str, Any]]:
    """A fresh controller for ``spec`` and what its construction cost.

    ``built`` keeps each acados solver's compiled code by (scenario, row), so that a repeat
    makes a new solver from it, as ours loads its cached library.
    """
    model = build_model(scenario)
    if spec.kind == "acados":
        ctrl, first = peer_acados.AcadosController.built_once(
            {} if built is None else built,
            (scenario.name, spec.key),
            model=model,
            robot=scenario.robot_spec(),
            horizon=scenario.mpc.horizon,
            step=scenario.mpc.step,
            P=tuple(scenario.mpc.P),
            S=tuple(scenario.mpc.S),
            terminal_region=spec.terminal_region,
            max_iter=scenario.mpc.max_iterations,
            **spec.overrides,
        )
        return ctrl, {
            "build_s": ctrl.setup_seconds,
            "compile_s": ctrl.setup_seconds if first else 0.0,
            "compiled": True,
            "cached": not first,
        }
    if spec.kind == "do-mpc":
        with contextlib.redirect_stdout(io.StringIO()):
            ctrl = DoMPCController(
                model,
                scenario.robot_spec(),
                scenario.mpc.horizon,
                scenario.mpc.step,
                tuple(scenario.mpc.P),
                tuple(scenario.mpc.S),
                scenario.build_leader(),
            )
        return ctrl, {
            "build_s": ctrl.setup_seconds,
            "compile_s": 0.0,
            "compiled": False,
            "cached": False,
        }
    t0 = time.perf_counter()
    inner = build_controller(scenario, "mpc", model=model, **spec.overrides)
    build_s = time.perf_counter() - t0
    ci = inner.problem.compile_info
    return TimedFormationMPC(inner), {
        "settings": {k: v for k, v in dataclasses.asdict(inner.settings).items()},
        "build_s": build_s,
        "compile_s": ci.seconds,
        "compiled": ci.compiled,
        "cached": ci.cached,
    }


def run_once(
    spec: RowSpec, scenario: Any, n_steps: int, built: dict[tuple[str, str], Any] | None = None
) -> dict[str, Any]:
    """Build the controller, run the closed loop, and measure it."""
    ctrl, build = build_row(spec, scenario, built)
    step = scenario.mpc.step
    quiet = peer_acados.quiet_fd1() if spec.kind == "acados" else contextlib.nullcontext()
    with quiet:
        result = simulate(scenario, ctrl, duration=n_steps * step)
    times = ctrl.times
    out: dict[str, Any] = dict(build)
    if spec.kind in ("do-mpc", "acados"):
        statuses = [str(s["status"]) for s in ctrl.stats]
        its = [s["iterations"] for s in ctrl.stats]
        out["failed_steps"] = [k for k, s in enumerate(ctrl.stats) if not s["success"]]
        if spec.kind == "do-mpc":
            out["solver_ms_median"] = float(np.median(np.asarray(ctrl.solver_times) * 1e3))
            out["overhead_ms_median"] = float(
                np.median((np.asarray(times) - np.asarray(ctrl.solver_times)) * 1e3)
            )
        out["first_plan"] = None if ctrl.first_plan is None else ctrl.first_plan.tolist()
        if spec.kind == "acados":
            out["first_cost_own"] = ctrl.first_cost
    else:
        statuses = [str(s) for s in result.diagnostics.get("status", [])]
        its = [int(i) for i in result.diagnostics.get("iterations", [])]
        ok = result.diagnostics.get("terminal_ok", [])
        out["terminal_ok_steps"] = int(sum(bool(x) for x in ok))
    out.update(loop_record(result, times, step, statuses))
    out["iterations_mean"] = float(np.mean(its)) if its else float("nan")
    out["iterations_max"] = int(np.max(its)) if its else 0
    return out


def per_run_ratios(
    numerator: list[dict[str, Any]], denominator: list[dict[str, Any]]
) -> dict[str, Any]:
    """Median and p95 step time of one row over another's, formed run by run.

    The medians over runs of those per-run ratios, and the ratios themselves.
    """
    per_run = {
        q: [n[f"{q}_ms"] / d[f"{q}_ms"] for n, d in zip(numerator, denominator, strict=True)]
        for q in ("median", "p95")
    }
    return {
        "median": float(np.median(per_run["median"])),
        "p95": float(np.median(per_run["p95"])),
        "median_runs": per_run["median"],
        "p95_runs": per_run["p95"],
    }


def _pack(prob: Any, poses: np.ndarray, track: Any) -> np.ndarray:
    """The problem's parameter vector (leader inputs at every instant, or the one at t + T)."""
    try:
        return prob.pack(poses, track.poses, track.inputs)
    except ValueError:  # a problem that takes only the leader's input at t + T
        return prob.pack(poses, track.poses, track.inputs[-1])


def open_loop_check(scenario: Any, first_plans: dict[str, np.ndarray]) -> dict[str, Any]:
    """The first step's plans (from the initial poses, zero guess) scored by our cost J.

    Each plan is evaluated with formation_mpc's objective (exact arcs, Simpson quadrature,
    1/2 z_N'S z_N), so plans of different solvers can be compared on one scale.
    """
    ref = build_controller(scenario, "mpc", terminal_region=True)
    prob = ref.problem
    leader = scenario.build_leader()
    track = leader.sample(ref.preview_times(0.0))
    p = _pack(prob, np.asarray(scenario.initial_poses, dtype=float), track)
    out = {}
    for key, plan in first_plans.items():
        u = np.asarray(plan, dtype=float).reshape(-1)
        u = np.clip(u, prob.lbu, prob.ubu)
        h = prob.region_values(u, p)
        out[key] = {
            "J": prob.cost(u, p),
            "terminal_region_max_h": float(np.max(h)),
            "first_input": np.asarray(plan, dtype=float).reshape(prob.N, -1)[0].tolist(),
        }
    return out


# ----------------------------------------------------------------------------- reporting
def summarize(runs: list[dict[str, Any]]) -> dict[str, Any]:
    s = summarize_runs(runs, TIME_KEYS)
    s["build_s_first"] = runs[0]["build_s"]
    s["compile_s_first"] = runs[0]["compile_s"]
    s["build_s_median"] = float(np.median([r["build_s"] for r in runs]))
    costs = [r["closed_loop_cost"] for r in runs]
    s["closed_loop_cost"] = float(np.median(costs))
    s["closed_loop_cost_runs"] = costs
    s["final_error_max_abs"] = float(np.median([r["final_error_max_abs"] for r in runs]))
    # Solver outcomes of the first run (the loops are deterministic up to timing).
    for k in ("solver_status", "iterations_mean", "iterations_max", "terminal_ok_steps"):
        if k in runs[0]:
            s[k] = runs[0][k]
    s["run_status"] = sorted({r["run_status"] for r in runs})
    for k in ("solver_ms_median", "overhead_ms_median"):
        if k in runs[0]:
            s[k] = float(np.median([r[k] for r in runs]))
    s["failed_steps_any_run"] = sorted({k for r in runs for k in r.get("failed_steps", [])})
    s["slowest_steps_run1"] = runs[0]["slowest_steps"]
    if "settings" in runs[0]:
        s["controller_settings"] = runs[0]["settings"]
    return s


def markdown(report: dict[str, Any]) -> str:
    lines = []
    m = report["machine"]
    lines.append(
        f"Machine: {m['cpu_model'] or m['processor']} ({m['machine']}, {m['cpu_count']} CPUs), "
        f"Python {m['python']}, CasADi {m['casadi']}, do-mpc {m['do_mpc']}, "
        f"acados {m.get('acados') or 'not run: ' + str(report.get('acados_missing'))}, "
        f"{m['date_utc']}; "
        f"load average at start {m['loadavg_start']}, at end {m.get('loadavg_end')}; "
        f"code: commit {m['code']['commit'][:10]}, uncommitted src changes "
        f"{m['code']['src_changes_uncommitted'] or 'none'}."
    )
    lines.append(
        f"{report['repeats']} runs of {report['steps']} steps per controller and scenario; "
        "per-step times are medians over runs of the per-run statistic (spread = "
        "(max - min) / median of the per-run medians); construction excluded."
    )
    for sc_name, sc in report["scenarios"].items():
        lines.append("")
        lines.append(f"### {sc_name} ({sc['model']}, N = {sc['N']})")
        lines.append("")
        lines.append(
            "| controller | median ms | p95 ms | max ms | total s | spread % | "
            "closed-loop cost | final max abs z | iters mean/max | solver status | build s "
            "(first, compile) |"
        )
        lines.append("|---|---|---|---|---|---|---|---|---|---|---|")
        for row in sc["rows"].values():
            status = ", ".join(f"{k}: {v}" for k, v in row["solver_status"].items())
            lines.append(
                f"| {row['label']} | {fmt(row['median_ms'], 3)} | {fmt(row['p95_ms'], 3)} | "
                f"{fmt(row['max_ms'], 3)} | {fmt(row['total_s'], 3)} | "
                f"{fmt(row['median_ms_spread_pct'], 2)} | {fmt(row['closed_loop_cost'], 5)} | "
                f"{fmt(row['final_error_max_abs'], 2)} | "
                f"{fmt(row['iterations_mean'], 3)}/{row['iterations_max']} | {status} | "
                f"{fmt(row['build_s_first'], 3)} ({fmt(row['compile_s_first'], 3)}) |"
            )
        r = sc["ratios"]
        lines.append("")
        lines.append("| ratio do-mpc / ours (median over runs of per-run ratios) | median | p95 |")
        lines.append("|---|---|---|")
        for label, key in (
            ("vs FormationMPC 5 it, no region (like-for-like)", "vs_ours_5it_notr"),
            ("vs FormationMPC 5 it, region (paper)", "vs_ours_5it_tr"),
        ):
            lines.append(f"| {label} | {fmt(r[key]['median'], 3)} | {fmt(r[key]['p95'], 3)} |")
        acados_ratios = [(k, v) for k, v in r.items() if k.startswith("ours_vs_")]
        if acados_ratios:
            lines.append("")
            lines.append(
                "| ratio ours (5 it, region) / acados (median over runs of per-run ratios) "
                "| median | p95 |"
            )
            lines.append("|---|---|---|")
            for key, v in acados_ratios:
                label = sc["rows"][key.removeprefix("ours_vs_")]["label"]
                lines.append(f"| vs {label} | {fmt(v['median'], 3)} | {fmt(v['p95'], 3)} |")
        c = sc["cost_check"]
        lines.append("")
        lines.append("| closed-loop cost check | 5 it | converged | relative difference |")
        lines.append("|---|---|---|---|")
        for item in c:
            verdict = "within 2 %" if abs(item["rel_diff"]) <= 0.02 else "NOT within 2 %"
            lines.append(
                f"| {item['label']} | {fmt(item['cost'], 5)} | {fmt(item['reference'], 5)} | "
                f"{item['rel_diff'] * 100:+.2f} % ({verdict}) |"
            )
        ol = sc["open_loop_t0"]
        lines.append("")
        lines.append(
            "| first step (t = 0, zero guess): plan scored by our J | J | max h (region) | "
            "first input |"
        )
        lines.append("|---|---|---|---|")
        for key, item in ol.items():
            own = f" (acados's own: {fmt(item['own_cost'], 5)})" if "own_cost" in item else ""
            lines.append(
                f"| {sc['rows'][key]['label']} | {fmt(item['J'], 5)}{own} | "
                f"{fmt(item['terminal_region_max_h'], 3)} | "
                f"{np.round(item['first_input'], 3).tolist()} |"
            )
    lines.append("")
    lines.append(
        "do-mpc cannot state the paper's terminal region at the last stage only, so it runs "
        "without it; compare it with the 'no terminal region' rows."
    )
    return "\n".join(lines)


# ----------------------------------------------------------------------------- main
def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=RESULTS / "dompc.json")
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--steps", type=int, default=None, help="steps per run (default: scenario)")
    ap.add_argument("--scenarios", nargs="+", default=list(SCENARIOS))
    ap.add_argument(
        "--user-cache",
        action="store_true",
        help="use formation_mpc's usual compile cache (default: a fresh one, so compile "
        "time is measured cold)",
    )
    args = ap.parse_args(argv)
    if args.repeats < 1:
        ap.error("--repeats must be >= 1")

    acados_ok, acados_missing = peer_acados.available()
    rows_run = tuple(spec for spec in ROWS if spec.kind != "acados" or acados_ok)
    if not acados_ok:
        print(f"acados rows left out: {acados_missing}", file=sys.stderr, flush=True)
    versions = {"do_mpc": do_mpc.__version__}
    if acados_ok:
        versions["acados"] = f"comma-deps-acados {peer_acados.version()}"
    machine = machine_info(versions)
    report: dict[str, Any] = {
        "benchmark": "bench_dompc",
        "machine": machine,
        "repeats": args.repeats,
        "acados_missing": None if acados_ok else acados_missing,
        "policy": {
            "timer": "time.perf_counter around ctrl.step(...) / mpc.make_step(x0) only",
            "warm_up": "no steps dropped; the first (cold) step is included and also reported "
            "as first_ms; construction/compile/setup excluded and reported as build_s, "
            "compile_s",
            "repeats": "each run builds fresh controllers; order of controllers rotated per "
            "run; tables give medians over runs; ratios are per run, then median",
            "compile_cache": "user" if args.user_cache else "fresh temporary folder",
            "terminal_region": "do-mpc runs without the paper's terminal region (it cannot "
            "impose a constraint at the last stage only); FormationMPC runs with and without",
            "acados_setup": "discrete exact-arc dynamics, NONLINEAR_LS Simpson stage cost, "
            "terminal NONLINEAR_LS 1/2 z'Sz, terminal region h_e <= 0 l1-softened (penalty 10), "
            "stage W = 2/6 (P, 4P, P) (acados scales stage costs by dt itself), GAUSS_NEWTON, "
            "SQP FIXED_STEP capped at the scenario's 5, HPIPM, Cython wrapper; generated and "
            "compiled once per scenario and row (reported as compile_s of run 1), a new solver "
            "from that code for every run",
            "do_mpc_setup": "continuous model, leader pose as tvp, lterm = step * z'Pz at "
            "interval starts, mterm = 1/2 z'Sz, rterm 0, defaults: collocation radau deg 2 "
            "ni 1, IPOPT (MUMPS) to convergence, printing off",
        },
        "scenarios": {},
    }
    runs: dict[str, dict[str, list[dict[str, Any]]]] = {}
    built: dict[tuple[str, str], Any] = {}
    t_all = time.perf_counter()
    with compile_cache(args.user_cache):
        scenarios = {name: load_scenario(name) for name in args.scenarios}
        steps = {n: (args.steps or round(s.duration / s.mpc.step)) for n, s in scenarios.items()}
        report["steps"] = steps if len(set(steps.values())) > 1 else next(iter(steps.values()))
        for r in range(args.repeats):
            for name, sc in scenarios.items():
                order = list(rows_run[r % len(rows_run) :] + rows_run[: r % len(rows_run)])
                for spec in order:
                    t0 = time.perf_counter()
                    res = run_once(spec, sc, steps[name], built)
                    runs.setdefault(name, {}).setdefault(spec.key, []).append(res)
                    print(
                        f"[run {r + 1}/{args.repeats}] {name:11s} {spec.key:20s} "
                        f"median {res['median_ms']:7.3f} ms  p95 {res['p95_ms']:7.3f} ms  "
                        f"cost {res['closed_loop_cost']:.6f}  ({time.perf_counter() - t0:.1f} s)",
                        file=sys.stderr,
                        flush=True,
                    )
                    if res["run_status"] != "completed":
                        print(
                            f"    run {res['run_status']}: {res['run_reason']}",
                            file=sys.stderr,
                            flush=True,
                        )
        for name, sc in scenarios.items():
            model = build_model(sc)
            rows = {}
            for spec in rows_run:
                row = summarize(runs[name][spec.key])
                row.update(
                    label=spec.label,
                    kind=spec.kind,
                    role=spec.role,
                    terminal_region=spec.terminal_region,
                    settings=dict(spec.overrides),
                )
                rows[spec.key] = row
            sc_runs = runs[name]
            ratios = {
                f"vs_{ours}": per_run_ratios(sc_runs["dompc_notr"], sc_runs[ours])
                for ours in ("ours_5it_notr", "ours_5it_tr")
            }
            for spec in rows_run:
                if spec.kind == "acados":
                    ratios[f"ours_vs_{spec.key}"] = per_run_ratios(
                        sc_runs["ours_5it_tr"], sc_runs[spec.key]
                    )

            def check(label: str, a: str, b: str, rows: dict = rows) -> dict[str, Any]:
                ca_, cb = rows[a]["closed_loop_cost"], rows[b]["closed_loop_cost"]
                return {
                    "label": label,
                    "row": a,
                    "reference_row": b,
                    "cost": ca_,
                    "reference": cb,
                    "rel_diff": (ca_ - cb) / cb,
                }

            cost_check = [
                check("5 it vs SQP 200 it, region", "ours_5it_tr", "ours_sqp200_tr"),
                *[
                    check(f"{spec.label} vs our SQP 200 it, region", spec.key, "ours_sqp200_tr")
                    for spec in rows_run
                    if spec.kind == "acados"
                ],
                check("5 it vs SQP 200 it, no region", "ours_5it_notr", "ours_sqp200_notr"),
                check("5 it vs IPOPT 200 it, region", "ours_5it_tr", "ours_ipopt200_tr"),
                check("5 it vs IPOPT 200 it, no region", "ours_5it_notr", "ours_ipopt200_notr"),
                check(
                    "do-mpc vs IPOPT 200 it on our NLP, no region",
                    "dompc_notr",
                    "ours_ipopt200_notr",
                ),
            ]
            # First-step plans: ours from a fresh controller, do-mpc from its first run.
            first_plans = {
                spec.key: np.asarray(runs[name][spec.key][0]["first_plan"])
                for spec in rows_run
                if spec.kind in ("do-mpc", "acados")
            }
            for spec in rows_run:
                if spec.kind != "ours":
                    continue
                c = build_controller(sc, "mpc", model=model, **spec.overrides)
                _, info = c.step(0.0, np.asarray(sc.initial_poses, dtype=float), sc.build_leader())
                first_plans[spec.key] = info.plan
            report["scenarios"][name] = {
                "model": sc.model,
                "N": round(sc.mpc.horizon / sc.mpc.step),
                "horizon_s": sc.mpc.horizon,
                "step_s": sc.mpc.step,
                "rows": rows,
                "ratios": ratios,
                "cost_check": cost_check,
                "open_loop_t0": open_loop_check(sc, first_plans),
            }
            # acados's own cost of its first plan against ours of the same plan: the check
            # that it states the same cost (equal when the plan is inside the region, where
            # the l1 term is zero).
            for spec in rows_run:
                if spec.kind == "acados":
                    item = report["scenarios"][name]["open_loop_t0"][spec.key]
                    item["own_cost"] = runs[name][spec.key][0]["first_cost_own"]
    report["machine"]["loadavg_end"] = list(os.getloadavg())
    report["machine"]["code_end"] = code_state()
    report["wall_s"] = time.perf_counter() - t_all
    report["runs"] = {
        n: {
            k: [{kk: vv for kk, vv in r.items() if kk != "first_plan"} for r in v]
            for k, v in d.items()
        }
        for n, d in runs.items()
    }
    text = markdown(report)
    report["markdown"] = text
    write_json(args.out, report)
    print(text)
    print(f"\nwrote {args.out}  ({report['wall_s']:.0f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
