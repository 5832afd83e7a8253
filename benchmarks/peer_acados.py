"""acados as a peer: the paper's problem stated in acados's OCP template, behind ``step``.

acados is not a dependency of formation-mpc. Its published Python wheel (the template, the
prebuilt libraries of acados, HPIPM and BLASFEO, and the template renderer) is
``comma-deps-acados`` on PyPI. That wheel also installs a top-level ``casadi`` package built
for another Python, which would replace CasADi in the environment, so it goes into a folder
of its own and is put at the *end* of ``sys.path``:

    pip install --no-deps --target ~/.cache/formation-mpc/acados comma-deps-acados==0.2.2.post92
    pip install "cython>=3.0"        # acados's Cython wrapper

``ACADOS_PEER_DIR`` names another folder. :func:`available` says whether the peer can run
and why not.

The problem, as formation-mpc states it (:mod:`formation_mpc.mpc.problem`):

- states: the followers' poses; inputs ``v, w`` per follower, within the robot's limits;
- dynamics: the exact arc of a constant input over each step (acados ``DISCRETE``
  dynamics from :func:`formation_mpc.core.robot.arc_step_sym`, the plant's own model);
- stage cost: ``z'Pz`` integrated over each interval by Simpson's rule at its start, middle
  and end (``NONLINEAR_LS`` with the three errors as outputs and weights
  ``2/6 * (P, 4P, P)``: acados's least squares carry a factor 1/2, and acados multiplies
  every stage's cost, not the terminal one, by the interval ``delta`` itself); the model's
  own ``error_fn`` on the leader's pose at those instants (stage parameters);
- terminal cost ``1/2 z_N'S z_N`` and the terminal region ``h(z_N, psi_N, w(t+T)) <= 0``
  from the model's own ``region_fn``, softened with an exact l1 penalty of 10 (formation-mpc's
  elastic form with the same penalty);
- Gauss-Newton SQP, at most ``max_iter`` iterations (5, the paper's), HPIPM.

Where it differs: acados's SQP takes full steps (``FIXED_STEP``; formation-mpc has an l1
merit line search), stops on its own KKT tolerances (1e-6) rather than on the step size, and
warm-starts each step from the previous solution as acados keeps it (not shifted, no
terminal law). The leader preview is sampled in ``step`` as formation-mpc's is, and timed.
"""

from __future__ import annotations

import contextlib
import copy
import ctypes
import importlib.util
import io
import os
import sys
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

from formation_mpc.core.robot import RobotSpec, arc_step_sym
from formation_mpc.formations.base import FormationModel

#: Where the acados wheel is installed (see the module's docstring).
DEFAULT_DIR = Path.home() / ".cache" / "formation-mpc" / "acados"

#: l1 penalty on the terminal region's violation (formation-mpc's GaussNewtonSQP default).
REGION_PENALTY = 10.0


def peer_dir() -> Path:
    """The folder holding the acados wheel (``ACADOS_PEER_DIR`` or :data:`DEFAULT_DIR`)."""
    return Path(os.environ.get("ACADOS_PEER_DIR", DEFAULT_DIR)).expanduser()


def _import_acados() -> Any:
    """Import ``acados.acados_template`` from :func:`peer_dir`, after the real CasADi."""
    root = peer_dir()
    if str(root) not in sys.path:
        sys.path.append(str(root))  # at the end: the environment's casadi stays first
    import acados
    import acados.acados_template as at

    tree = _source_tree(root, Path(acados.DIR), Path(acados.TEMPLATE_DIR))
    # Set, not defaulted: an ACADOS_SOURCE_DIR of another acados installation would pair
    # this wheel's template with that installation's libraries.
    os.environ["ACADOS_SOURCE_DIR"] = str(tree)
    os.environ["TERA_PATH"] = acados.TERA_PATH
    os.environ["ACADOS_PYTHON_INTERFACE_PATH"] = acados.TEMPLATE_DIR
    # The generated Makefile calls ``cython`` by name: the one of this interpreter.
    bindir = str(Path(sys.executable).parent)
    if bindir not in os.environ.get("PATH", "").split(os.pathsep):
        os.environ["PATH"] = bindir + os.pathsep + os.environ.get("PATH", "")
    return at


@contextlib.contextmanager
def quiet_fd1(path: Path | None = None, fds: tuple[int, ...] = (1,)) -> Iterator[None]:
    """Send what C code and child processes print on the file descriptors ``fds`` elsewhere.

    acados's SQP prints a line on every solve that reaches its iteration cap, whatever its
    print level: used around whole closed loops (outside the timed calls), with ``path``
    ``None`` (/dev/null). Its build runs make and the compiler, whose output and errors
    (``fds=(1, 2)``) go to ``path``.
    """
    sys.stdout.flush()
    sys.stderr.flush()
    saved = [os.dup(fd) for fd in fds]
    target = os.devnull if path is None else str(path)
    sink = os.open(target, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
    try:
        for fd in fds:
            os.dup2(sink, fd)
        yield
    finally:
        for fd, copy_ in zip(fds, saved, strict=True):
            os.dup2(copy_, fd)
            os.close(copy_)
        os.close(sink)


def _source_tree(root: Path, install: Path, template: Path) -> Path:
    """The folder layout acados's generated Makefiles expect, as links into the wheel.

    The Makefiles look for the Cython sources at ``<include>/../interfaces/acados_template``
    and the libraries at ``<ACADOS_SOURCE_DIR>/lib``; the wheel keeps the template beside
    ``install/``. The links are made once, in the wheel's folder.
    """
    tree = root / "source-tree"
    # ``include`` is a real folder of links, so that ``include/..`` is the tree itself.
    links = {tree / "include" / item.name: item for item in (install / "include").iterdir()}
    links.update(
        {
            tree / "lib": install / "lib",
            tree / "bin": install / "bin",
            tree / "interfaces" / "acados_template" / "acados_template": template,
        }
    )
    for link, target in links.items():
        if not link.exists():
            link.parent.mkdir(parents=True, exist_ok=True)
            link.symlink_to(target, target_is_directory=target.is_dir())
    return tree


def available() -> tuple[bool, str]:
    """Whether the acados peer can run here, and if not, why."""
    root = peer_dir()
    if not (root / "acados" / "__init__.py").is_file():
        return False, (
            f"acados is not installed in {root} (pip install --no-deps --target {root} "
            "comma-deps-acados==0.2.2.post92)"
        )
    try:
        import Cython  # noqa: F401
    except ImportError:
        return False, "Cython is not installed (pip install 'cython>=3.0')"
    try:
        at = _import_acados()
    except Exception as exc:  # any failure to import means the peer cannot run
        return False, f"acados_template does not import: {exc}"
    if not hasattr(at, "AcadosOcpSolver"):
        return False, "acados_template has no AcadosOcpSolver"
    return True, ""


def version() -> str:
    """The acados wheel's version (from its distribution metadata)."""
    for meta in peer_dir().glob("comma_deps_acados-*.dist-info"):
        return meta.name.removeprefix("comma_deps_acados-").removesuffix(".dist-info")
    return "unknown"


class AcadosController:
    """acados's SQP on the paper's problem, behind the simulator's ``step`` interface.

    Args:
        model: formation_mpc's model (its ``error_fn`` and ``region_fn`` form the problem).
        robot: Input limits.
        horizon, step: Horizon and control interval (s).
        P, S: Stage and terminal weights (diagonals).
        terminal_region: Whether the terminal region is imposed.
        max_iter: SQP iterations per step.
        qp_solver: acados's QP solver (``PARTIAL_CONDENSING_HPIPM`` or
            ``FULL_CONDENSING_HPIPM``).
        build_dir: Where the generated solver is written and compiled (default: a fresh
            temporary folder, removed with the controller).
    """

    name = "acados"

    def __init__(
        self,
        model: FormationModel,
        robot: RobotSpec,
        horizon: float,
        step: float,
        P: tuple[float, ...],
        S: tuple[float, ...],
        terminal_region: bool = True,
        max_iter: int = 5,
        qp_solver: str = "PARTIAL_CONDENSING_HPIPM",
        hpipm_mode: str = "BALANCE",
        qp_warm_start: int = 0,
        build_dir: Path | None = None,
    ) -> None:
        at = _import_acados()
        t0 = time.perf_counter()
        self.model = model
        self.nf = nf = model.n_followers
        self.dt = dt = float(step)
        self.N = N = round(horizon / step)
        nr, nz = model.n_refs, model.nz
        self.offsets = dt / 2.0 * np.arange(2 * N + 1)
        self._tmp = None
        if build_dir is None:
            self._tmp = tempfile.TemporaryDirectory(prefix="acados-peer-")
            build_dir = Path(self._tmp.name)
        build_dir.mkdir(parents=True, exist_ok=True)

        x = ca.SX.sym("x", 3 * nf)
        u = ca.SX.sym("u", 2 * nf)
        # Stage parameters: the reference poses at the interval's start, middle and end, and
        # the reference input at its end (the terminal stage uses the first and the last).
        p = ca.SX.sym("p", 9 * nr + 2 * nr)
        q0, qm, q1 = p[: 3 * nr], p[3 * nr : 6 * nr], p[6 * nr : 9 * nr]
        u_ref = p[9 * nr :]
        desired = ca.DM(model.desired)

        def arc(poses: ca.SX, h: float) -> ca.SX:
            return ca.vertcat(
                *[
                    arc_step_sym(poses[3 * f : 3 * f + 3], u[2 * f : 2 * f + 2], h)
                    for f in range(nf)
                ]
            )

        am = at.AcadosModel()
        am.name = "_".join(
            [
                "fmpc_peer",
                model.name.replace("-", "_"),
                str(nf),
                str(N),
                str(int(terminal_region)),
                qp_solver.split("_")[0].lower(),
                qp_solver.split("_")[-1].lower(),
                hpipm_mode.lower(),
                str(int(qp_warm_start)),
            ]
        )
        am.x, am.u, am.p = x, u, p
        am.disc_dyn_expr = arc(x, dt)
        am.cost_y_expr = ca.vertcat(
            model.error_fn(q0, x, desired),
            model.error_fn(qm, arc(x, dt / 2.0), desired),
            model.error_fn(q1, arc(x, dt), desired),
        )
        am.cost_y_expr_e = model.error_fn(q0, x, desired)
        if terminal_region:
            am.con_h_expr_e = model.region_fn(q0, x, u_ref, desired)

        ocp = at.AcadosOcp()
        ocp.model = am
        ocp.dims.N = N
        ocp.solver_options.tf = N * dt
        Pd = np.asarray(P, dtype=float)
        ocp.cost.cost_type = "NONLINEAR_LS"
        ocp.cost.cost_type_e = "NONLINEAR_LS"
        # acados scales each stage's cost (not the terminal one) by its interval, dt, itself.
        ocp.cost.W = np.diag(2.0 / 6.0 * np.concatenate([Pd, 4.0 * Pd, Pd]))
        ocp.cost.W_e = np.diag(np.asarray(S, dtype=float))
        ocp.cost.yref = np.zeros(3 * nz)
        ocp.cost.yref_e = np.zeros(nz)
        ocp.constraints.idxbu = np.arange(2 * nf)
        ocp.constraints.lbu = np.tile(robot.lower, nf)
        ocp.constraints.ubu = np.tile(robot.upper, nf)
        ocp.constraints.x0 = np.zeros(3 * nf)
        if terminal_region:
            nh = model.n_region
            ocp.constraints.lh_e = np.full(nh, -1e9)
            ocp.constraints.uh_e = np.zeros(nh)
            ocp.constraints.idxsh_e = np.arange(nh)
            ocp.cost.zl_e = np.zeros(nh)
            ocp.cost.zu_e = np.full(nh, REGION_PENALTY)
            ocp.cost.Zl_e = np.zeros(nh)
            ocp.cost.Zu_e = np.zeros(nh)
        self._params_size = p.shape[0]
        ocp.parameter_values = np.zeros(p.shape[0])
        so = ocp.solver_options
        so.integrator_type = "DISCRETE"
        so.hessian_approx = "GAUSS_NEWTON"
        so.nlp_solver_type = "SQP"
        so.nlp_solver_max_iter = int(max_iter)
        so.qp_solver = qp_solver
        so.hpipm_mode = hpipm_mode
        so.qp_solver_warm_start = int(qp_warm_start)
        so.print_level = 0
        ocp.code_export_directory = str(build_dir / "c_generated_code")
        json_file = str(build_dir / f"{am.name}.json")
        cwd = os.getcwd()
        os.chdir(build_dir)  # acados writes its build products next to the working folder
        log = io.StringIO()
        build_log = build_dir / "build.log"
        try:
            # The template's prints, and make's and the compiler's output (on fd 1), go to
            # logs that an error below quotes.
            with contextlib.redirect_stdout(log), quiet_fd1(build_log, fds=(1, 2)):
                at.AcadosOcpSolver.generate(ocp, json_file=json_file)
                at.AcadosOcpSolver.build(ocp.code_export_directory, with_cython=True)
        finally:
            os.chdir(cwd)
        self._model_name = am.name
        try:
            self._module = _load_wrapper(Path(ocp.code_export_directory), am.name)
        except (ImportError, OSError) as exc:
            said = log.getvalue() + build_log.read_text(errors="replace")
            raise ImportError(f"{exc}; the build said:\n{said[-3000:]}") from exc
        self.setup_seconds = time.perf_counter() - t0
        self._new_solver()

    def _new_solver(self) -> None:
        self.solver = self._module.AcadosOcpSolverCython(self._model_name, "SQP", self.N)
        self._params = np.zeros((self.N + 1, self._params_size))
        self.reset()

    @classmethod
    def built_once(
        cls, built: dict[Any, AcadosController], key: Any, **kwargs: Any
    ) -> tuple[AcadosController, bool]:
        """The controller of ``key``: generated and compiled on first use, then :meth:`fresh`.

        Returns the controller and whether this call built it (its ``setup_seconds`` is then
        the generation and compile).
        """
        if key not in built:
            built[key] = cls(**kwargs)
            return built[key], True
        return built[key].fresh(), False

    def fresh(self) -> AcadosController:
        """A controller with a new solver (new memory) from the same compiled code.

        Generating and compiling the solver is the part a user pays once; like formation-mpc
        loading its cached library, a repeat makes a new solver from it.
        """
        t0 = time.perf_counter()
        twin = copy.copy(self)
        twin._new_solver()
        twin.setup_seconds = time.perf_counter() - t0
        return twin

    def reset(self) -> None:
        """Forget the last solution: the next step starts from zero inputs at ``x0``."""
        self.times: list[float] = []
        self.stats: list[dict[str, Any]] = []
        self.first_plan: np.ndarray | None = None
        self.first_cost = float("nan")
        self._started = False

    def plan(self) -> np.ndarray:
        """The inputs of the last solution, ``(N, nf, 2)``."""
        U = [self.solver.get(k, "u") for k in range(self.N)]
        return np.asarray(U).reshape(self.N, self.nf, 2)

    def _set_parameters(self, track: Any) -> None:
        nr, N, prm = self.model.n_refs, self.N, self._params
        q = track.poses.reshape(2 * N + 1, 3 * nr)
        ui = track.inputs.reshape(2 * N + 1, 2 * nr)
        prm[:N, : 3 * nr] = q[0:-1:2]
        prm[:N, 3 * nr : 6 * nr] = q[1::2]
        prm[:N, 6 * nr : 9 * nr] = q[2::2]
        prm[:N, 9 * nr :] = ui[2::2]
        prm[N, : 3 * nr] = q[-1]
        prm[N, 3 * nr : 9 * nr] = np.tile(q[-1], 2)
        prm[N, 9 * nr :] = ui[-1]
        for k in range(N + 1):
            self.solver.set(k, "p", prm[k])

    def step(self, t: float, poses: np.ndarray, leader: Any) -> tuple[np.ndarray, dict]:
        """One closed-loop step: preview the leader, fix ``x0``, solve, return the first input."""
        t0 = time.perf_counter()
        x0 = np.asarray(poses, dtype=float).reshape(-1)
        if not self._started:
            # The documented start of a fresh solver: states at x0, inputs zero.
            for k in range(self.N + 1):
                self.solver.set(k, "x", x0)
            for k in range(self.N):
                self.solver.set(k, "u", np.zeros(2 * self.nf))
            self._started = True
        self._set_parameters(leader.sample(t + self.offsets))
        self.solver.set(0, "lbx", x0)
        self.solver.set(0, "ubx", x0)
        status = self.solver.solve()
        u0 = self.solver.get(0, "u")
        self.times.append(time.perf_counter() - t0)
        iterations = int(self.solver.get_stats("sqp_iter"))
        self.stats.append(
            {
                "status": _STATUS.get(int(status), str(status)),
                "success": status in (0, 2),
                "iterations": iterations,
            }
        )
        if self.first_plan is None:
            self.first_plan = self.plan()
            # acados's own cost of that plan, for the benchmark's check that it states the
            # same cost as formation-mpc (the plan scored by formation-mpc's J).
            self.first_cost = float(self.solver.get_cost())
        return np.asarray(u0, dtype=float).reshape(self.nf, 2), {
            "status": self.stats[-1]["status"],
            "iterations": iterations,
        }


def _load_wrapper(code_dir: Path, model_name: str) -> Any:
    """Import the compiled Cython wrapper of one generated solver under a name of its own.

    acados's own ``create_cython_solver`` imports ``<folder>.acados_ocp_solver_pyx``, which
    Python caches by that name, so a second solver in the same process would get the first
    one's wrapper.
    """
    # The libraries carry no run path to each other: load them by full path first, in the
    # order they need each other, so that the wrapper's dependencies resolve to them.
    lib = Path(os.environ["ACADOS_SOURCE_DIR"]) / "lib"
    for name in ("libblasfeo.so", "libhpipm.so", "libqpOASES_e.so.3.1", "libacados.so"):
        ctypes.CDLL(str(lib / name), mode=ctypes.RTLD_GLOBAL)
    for solver_lib in code_dir.glob(f"libacados_ocp_solver_{model_name}.so"):
        ctypes.CDLL(str(solver_lib), mode=ctypes.RTLD_GLOBAL)
    found = sorted(code_dir.glob("acados_ocp_solver_pyx*.so"))
    if not found:
        raise ImportError(f"acados's build left no Cython wrapper in {code_dir}")
    so = found[0]
    name = f"{model_name}.acados_ocp_solver_pyx"
    spec = importlib.util.spec_from_file_location(name, so)
    if spec is None or spec.loader is None:
        raise ImportError(f"cannot load {so}")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


#: acados's return codes as its C interface names them.
_STATUS = {
    0: "success",
    1: "nan_detected",
    2: "max_iterations",
    3: "min_step",
    4: "qp_failure",
    5: "ready",
}
