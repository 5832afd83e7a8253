"""One MPC per follower, with local information only (the paper's distributed mode).

Each follower solves its own problem: its link model (l-psi to one robot, or two distances
to two robots), its own measured pose, and, for every robot it follows or avoids, that
robot's measured pose and *published plan*: the plan that robot applied at the previous
step, shifted by one interval (see :meth:`TeamMPC.published_plans`). The virtual leader's
future is known exactly. Steps are synchronous: all plans are published before anyone
solves, so the order in which followers solve within a step cannot change the result.

What followers share within a step (their neighbours' predicted tracks, the distances
between robots, the safety filter's arcs) is computed once per step for all of them
(:mod:`formation_mpc.control.tracks`), and the followers of one link kind share one fused
step function (:mod:`formation_mpc.control.solvers`). Large teams step in worker processes
that each own a fixed share of the followers (:mod:`formation_mpc.control.parallel`); none
of this changes a number, to the last bit.
"""

from __future__ import annotations

import dataclasses
import functools
import itertools
import os
import time
from collections.abc import Collection, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from formation_mpc.control.gaps import bridge_gaps
from formation_mpc.control.parallel import ParallelTeam, PartStep, split
from formation_mpc.control.safety import SafetyFilter, SafetyOutcome
from formation_mpc.control.solvers import follower_solver
from formation_mpc.control.tracks import (
    SharedStep,
    nearest_rows,
    nearest_rows_of_many,
    plan_tracks,
)
from formation_mpc.core.errors import ConfigurationError, check_kinds
from formation_mpc.core.robot import RobotSpec, measured_poses, measured_time
from formation_mpc.formations import DistanceDistanceModel, LPsiModel
from formation_mpc.formations.graph import LEADER, FormationGraph
from formation_mpc.formations.patterns import slot_sides
from formation_mpc.leaders.base import LeaderTrack
from formation_mpc.mpc import Avoidance, FormationMPC, MPCProblem, MPCSettings
from formation_mpc.mpc.batch import step_many
from formation_mpc.mpc.controller import LeaderPreview, StepInfo, sample_leader

__all__ = ["AVOIDANCE_ORDERS", "PARALLEL_MIN_FOLLOWERS", "TeamMPC", "TeamStepInfo", "plan_track"]

#: Values of ``TeamMPC(avoidance_order=...)`` (and of a team scenario's ``avoidance_order``).
AVOIDANCE_ORDERS = ("priority", "mutual")

#: Followers from which a team steps in worker processes by default (``workers=None``);
#: below it the messages between processes would cost more than the second core saves.
PARALLEL_MIN_FOLLOWERS = 24


def _usable_cores() -> int:
    """Cores this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on every platform
        return os.cpu_count() or 1


def _team_part(config: dict[str, Any], part: Sequence[str]) -> TeamMPC:
    """A worker's team: the same team, with controllers for the followers of ``part`` only."""
    return TeamMPC(**config, workers=1, followers=part)


def plan_track(
    pose: NDArray[np.float64], plan: NDArray[np.float64], dt: float, t0: float
) -> LeaderTrack:
    """A robot's predicted poses and inputs at the quadrature instants of its plan.

    Args:
        pose: The robot's current pose ``(3,)``.
        plan: Its piecewise-constant inputs ``(N, 2)``.
        dt: Interval length (s).
        t0: Current time (s).

    Returns:
        ``2N + 1`` samples at ``t0 + k dt / 2``; the input at the last one is the last
        interval's.
    """
    P = np.asarray(plan, dtype=float)
    poses, inputs = plan_tracks(np.asarray(pose, dtype=float)[None, :], P[None], dt)
    return LeaderTrack(
        times=t0 + np.arange(2 * len(P) + 1) * dt / 2, poses=poses[:, 0], inputs=inputs[:, 0]
    )


@dataclass
class TeamStepInfo:
    """Diagnostics of one synchronous team step.

    Attributes:
        per_robot: Each follower's :class:`~formation_mpc.mpc.StepInfo`; where the safety
            filter changed a command, its ``extra["safety"]`` holds the
            :class:`~formation_mpc.control.safety.SafetyOutcome`.
        solve_ms: Wall time of the whole step (all followers), ms.
    """

    per_robot: dict[str, StepInfo] = field(default_factory=dict)
    solve_ms: float = 0.0

    @property
    def safety(self) -> dict[str, SafetyOutcome]:
        """The robots at which the safety filter acted at this step, and what it did."""
        return {
            n: i.extra["safety"]
            for n, i in self.per_robot.items()
            if isinstance(i.extra.get("safety"), SafetyOutcome)
        }

    def as_row(self) -> dict[str, Any]:
        """Aggregated diagnostics for ``trajectory.csv``.

        Besides the solver's columns: ``safety_active``, the number of robots at which the
        safety filter acted (it changed the command, or found that it could not keep the
        distance), and ``safety_breach``, one ``robot~other distance`` per robot whose
        command sent is predicted to break the distance (``;``-separated, empty if none).
        ``fallback`` holds one ``robot:fallback`` per robot whose command came from a
        fallback (``,``-separated, empty if none).
        """
        infos = list(self.per_robot.values())
        safety = self.safety
        fallbacks = [f"{n}:{i.fallback}" for n, i in self.per_robot.items() if i.fallback]
        statuses = sorted({i.status.split(":")[0] for i in infos})
        return {
            "cost": float(sum(i.cost for i in infos)),
            "iterations": float(np.mean([i.iterations for i in infos])),
            "status": "+".join(statuses),
            "solve_ms": self.solve_ms,
            "terminal_ok": all(i.terminal_ok for i in infos),
            "fallback": ",".join(fallbacks),
            "safety_active": len(safety),
            "safety_breach": "; ".join(o.describe(n) for n, o in safety.items() if o.breach),
        }


class TeamMPC:
    """One :class:`FormationMPC` per follower of a formation graph.

    Followers of one link kind share one compiled problem (the desired pattern is a
    parameter), so a formation of 50 costs two problem builds at most; each has its own
    solver, so its result never depends on the others' calls.

    Args:
        graph: The formation graph.
        robot: Limits and hand-point offset (all robots alike).
        settings: MPC settings (``P``, ``S``, ``K`` of length 2), as given: a team built
            here gets :class:`~formation_mpc.mpc.MPCSettings`' own defaults (the paper's
            cost and first guess). A team scenario fills in its defaults first
            (``rate_weight`` :data:`~formation_mpc.scenarios.team.DEFAULT_TEAM_RATE_WEIGHT`,
            ``start_factor`` 1, ``escape`` with obstacles): give those here for the same
            controller.
        avoidance: Collision-avoidance settings, or ``None`` for none. Its
            ``n_obstacles`` must cover ``obstacles``; it is raised to cover the fillers of
            :attr:`planning_obstacles` as well.
        obstacles: Circular obstacles ``(m, 3)`` as ``x, y, radius``. With ``avoidance``,
            the plans keep clear of them and of fillers in the gaps between them too narrow
            for a plan to pass (:attr:`planning_obstacles`); the safety filter, of them.
        compile: Compile the problems to C (see :class:`FormationMPC`).
        avoidance_order: Whom a follower keeps clear of (see :meth:`keeps_clear_of`):
            ``"priority"`` (default), the followers ahead of it in the graph's order (its
            refs always are), so that of two robots only the later one reacts to the
            other and no two robots react to each other's plans; ``"mutual"``, the nearest
            others, whoever they are.
        safety: Pass each follower's first command through a
            :class:`~formation_mpc.control.safety.SafetyFilter` (default), when there is
            ``avoidance`` or an obstacle: every robot then keeps ``avoidance.safety_radius``
            from every other one (whatever ``avoidance_order`` says) and half of it from
            every obstacle's edge over the step, where that can be done (see
            :mod:`formation_mpc.control.safety` for what is guaranteed). The filter acts
            only when a command would come within that distance (plus its margin).
        workers: Processes that :meth:`step` runs the followers in, each owning a fixed
            share of them: ``1``, this one; ``k > 1``, this one and ``k - 1`` worker
            processes, which step their shares while this one steps its own (started at
            the first step, stopped by :meth:`close`); ``None`` (default), one per usable
            core (at most two) from :data:`PARALLEL_MIN_FOLLOWERS` followers on, else
            ``1``. The results are the same to the last bit whichever it is. With
            workers, the state of the followers they own lives in them: those
            :attr:`controllers` are not stepped by :meth:`step` (:meth:`step_follower`
            still uses them).
        followers: Build controllers for these followers only (default: all), for a
            process that steps some of them (:meth:`step_part`).

    Raises:
        ConfigurationError: On an unknown ``avoidance_order``, fewer obstacle slots in
            ``avoidance`` than obstacles, ``workers`` below 1, an unknown follower, or
            ``settings.input_delay`` above 0.
    """

    name = "team-mpc"

    def __init__(
        self,
        graph: FormationGraph,
        robot: RobotSpec,
        settings: MPCSettings,
        avoidance: Avoidance | None = None,
        obstacles: NDArray[np.float64] | None = None,
        compile: bool = True,
        avoidance_order: str = "priority",
        safety: bool = True,
        workers: int | None = None,
        followers: Collection[str] | None = None,
    ) -> None:
        check_kinds(
            ("graph", graph, FormationGraph),
            ("robot", robot, RobotSpec),
            ("settings", settings, MPCSettings),
        )
        if avoidance_order not in AVOIDANCE_ORDERS:
            raise ConfigurationError(
                "avoidance_order", f"one of {', '.join(AVOIDANCE_ORDERS)}, got {avoidance_order!r}"
            )
        self.avoidance_order = avoidance_order
        if settings.input_delay:
            raise ConfigurationError(
                "settings.input_delay",
                "not supported for a team (the safety filter may change a command after its "
                f"controller sent it); allowed: 0, got {settings.input_delay}",
            )
        self.graph = graph
        self.robot = robot
        self.settings = settings
        self.obstacles = (
            np.zeros((0, 3)) if obstacles is None else np.asarray(obstacles, float).reshape(-1, 3)
        )
        if avoidance is not None and avoidance.n_obstacles < len(self.obstacles):
            raise ConfigurationError(
                "avoidance.n_obstacles",
                f"{avoidance.n_obstacles} slot(s) for {len(self.obstacles)} obstacle(s); "
                f"give at least {len(self.obstacles)}",
            )
        #: What the followers' plans keep clear of: :attr:`obstacles`, and fillers in the
        #: gaps between them that no plan can pass (:func:`~formation_mpc.control.gaps.
        #: bridge_gaps`, for a passage of the safety radius plus twice the plans' margin).
        self.planning_obstacles = self.obstacles
        if avoidance is not None and len(self.obstacles):
            passage = avoidance.safety_radius + 2.0 * avoidance.margin
            self.planning_obstacles = bridge_gaps(self.obstacles, passage)
            if avoidance.n_obstacles < len(self.planning_obstacles):
                avoidance = dataclasses.replace(avoidance, n_obstacles=len(self.planning_obstacles))
        self.avoidance = avoidance
        #: The last check on every command (``None``: no avoidance, no obstacles, or off).
        self.safety: SafetyFilter | None = None
        if safety and (avoidance is not None or len(self.obstacles)):
            radius = 0.0 if avoidance is None else avoidance.safety_radius
            self.safety = SafetyFilter(robot, radius, settings.step, self.obstacles)
        self.names = graph.names
        self._index = {n: i for i, n in enumerate(self.names)}
        if followers is not None and set(followers) - set(self.names):
            unknown = sorted(set(followers) - set(self.names))
            raise ConfigurationError("followers", f"not in the graph: {', '.join(unknown)}")
        #: The followers this team has controllers for, in :attr:`names` order.
        self.followers = tuple(n for n in self.names if followers is None or n in followers)
        if workers is not None and (
            isinstance(workers, bool) or not isinstance(workers, int) or workers < 1
        ):
            raise ConfigurationError("workers", f"a whole number >= 1, got {workers!r}")
        if workers is None:
            many = len(self.followers) >= PARALLEL_MIN_FOLLOWERS
            workers = min(2, _usable_cores()) if many else 1
        self.workers = workers  # may be changed before the first step, or after close()
        self._config: dict[str, Any] = {
            "graph": graph,
            "robot": robot,
            "settings": settings,
            "avoidance": avoidance,
            "obstacles": self.obstacles,
            "compile": compile,
            "avoidance_order": avoidance_order,
            "safety": safety,
        }
        self._parallel: ParallelTeam | None = None
        # Whom each follower may keep clear of, as rows of the poses (see keeps_clear_of).
        order = graph.order  # the leader outwards: refs before their followers
        self._candidates: dict[str, NDArray[np.intp]] = {
            n: np.array(
                [
                    self._index[m]
                    for m in (
                        order[: order.index(n)] if avoidance_order == "priority" else self.names
                    )
                    if m != n
                ],
                dtype=np.intp,
            )
            for n in self.names
        }
        # The same for all followers at once: the candidates of every follower in one order
        # (the graph's, or the rows'), and per follower which of them are its own (those
        # before it in the graph's order; or all but itself).
        cols = [self._index[m] for m in order] if avoidance_order == "priority" else None
        self._clear_cols = np.arange(len(self.names)) if cols is None else np.array(cols)
        self._clear_limit = np.array(
            [order.index(n) if cols is not None else len(self.names) for n in self.names]
        )
        shared: dict[str, MPCProblem] = {}
        steps: dict[str, dict[Any, Any]] = {}
        # Each l-l follower holds its slot's side of its refs' line, wherever it starts.
        sides = slot_sides(graph, robot.d)
        self.controllers: dict[str, FormationMPC] = {}
        for lk in graph.links:
            if lk.follower not in self.followers:
                continue
            model = (LPsiModel if lk.kind == "l-psi" else DistanceDistanceModel)(
                robot.d, lk.desired
            )
            if lk.kind not in shared:
                shared[lk.kind] = MPCProblem(
                    model, robot, settings, compile=compile, avoidance=avoidance
                )
            prob = shared[lk.kind]
            # Each follower has a solver of its own (a QP solver may keep state between
            # calls), with the fused step of its kind shared (see control.solvers).
            solver = follower_solver(prob, steps.setdefault(lk.kind, {}))
            self.controllers[lk.follower] = FormationMPC(
                model, robot, settings, solver=solver, problem=prob, side=sides.get(lk.follower, 0)
            )
        self.problems = dict(shared)
        self._links = {lk.follower: lk for lk in graph.links}
        self.N = settings.n_intervals
        self.dt = settings.horizon / self.N

    def reset(self) -> None:
        """Every follower's first guess becomes zero input again (in the workers too)."""
        for c in self.controllers.values():
            c.reset()
        if self._parallel is not None and self._parallel.pool.closed:
            self._parallel = None  # the workers failed or were interrupted: start anew
        if self._parallel is not None:
            self._parallel.reset()

    @property
    def workers(self) -> int:
        """Processes the team steps in: this one and ``workers - 1`` worker processes.

        Set to more than there are followers, it is the number of followers (a process
        with no follower would have nothing to step). Changing it takes effect from the
        next :meth:`start` (the first :meth:`step` after :meth:`close`).
        """
        return self._workers

    @workers.setter
    def workers(self, value: int) -> None:
        if int(value) != value or value < 1:
            raise ConfigurationError("workers", f"at least 1, got {value}")
        self._workers = min(int(value), max(1, len(self.followers)))

    def start(self) -> None:
        """Start the worker processes now, if :attr:`workers` asks for them and none run.

        Otherwise the first :meth:`step` starts them (it then takes a second or more).
        """
        if self.workers > 1 and self._parallel is None:
            factory = functools.partial(_team_part, self._config)
            self._parallel = ParallelTeam(factory, self.names, split(self.names, self.workers))

    def close(self) -> None:
        """Stop the worker processes, if any; the team is then as after :meth:`reset`.

        A later :meth:`step` starts new ones. Also on leaving a ``with`` block, and when the
        team is garbage-collected.
        """
        parallel, self._parallel = self._parallel, None
        if parallel is not None:
            parallel.close()
        self.reset()

    @property
    def worker_pids(self) -> list[int]:
        """Process ids of the running workers (none before the first step, or with one)."""
        return [] if self._parallel is None else self._parallel.pool.pids

    def __enter__(self) -> TeamMPC:
        """The team itself."""
        return self

    def __exit__(self, *exc: object) -> None:
        """:meth:`close`."""
        self.close()

    def published_plans(self) -> dict[str, NDArray[np.float64]]:
        """What each follower tells the robots that follow or avoid it, ``(N, 2)``.

        Its plan of the previous step, shifted by one interval, with the final interval
        filled by the feed-forward law ``G^-1 (F u_ref + K z)`` at its predicted terminal
        state (see :attr:`FormationMPC.published`). Its own warm start fills that interval
        with the paper's terminal law instead, which is zero at zero error: announced to
        others, it would predict a robot that stops at the end of every horizon.
        """
        if self._parallel is not None and self._parallel.published:
            return dict(self._parallel.published)
        return {n: c.published[:, 0, :] for n, c in self.controllers.items()}

    def step(
        self,
        t: float,
        poses: NDArray[np.float64],
        leader: LeaderPreview,
        order: list[str] | None = None,
        plans: Mapping[str, NDArray[np.float64]] | None = None,
    ) -> tuple[NDArray[np.float64], TeamStepInfo]:
        """One synchronous step of every follower.

        Args:
            t: Current time (s).
            poses: Measured poses of the followers, ``(n, 3)`` in :attr:`names` order.
            leader: What the followers know of the virtual leader (its exact path, say).
            order: Solving order (a permutation of the names); it does not change the result.
            plans: The plans the followers have of each other, ``(N, 2)`` by name (default
                :meth:`published_plans`: every plan arrived).

        Returns:
            Commands ``(n, 2)`` in :attr:`names` order, and diagnostics.

        Raises:
            ConfigurationError: ``t`` is not a finite time, ``poses`` is not one pose per
                follower (``(n, 3)``), ``order`` is not a permutation of :attr:`names`, or
                ``plans`` holds a plan of the wrong shape or of a robot not in the team, or
                lacks one that a follower follows.
            LeaderError: ``leader.sample`` raised, or returned the wrong number of samples.
        """
        t0 = time.perf_counter()
        t = measured_time(t)
        poses = measured_poses(poses, len(self.names))
        index = self._index
        names = list(self.names) if order is None else list(order)
        if sorted(names) != sorted(self.names):
            raise ConfigurationError(
                "order",
                f"must name every follower once ({', '.join(self.names)}), got {names!r}",
            )
        if plans is None:
            plans = self.published_plans()  # all published before anyone solves
        else:
            plans = self._checked_plans(plans, self.followers)
        leader_track = sample_leader(leader, t + np.arange(2 * self.N + 1) * self.dt / 2)
        info = TeamStepInfo()
        if self.workers > 1:
            self.start()
            assert self._parallel is not None
            local = functools.partial(self._step_share, self._parallel.parts[0])
            commands, info.per_robot = self._parallel.step(
                t, poses, leader_track, plans, names, local
            )
        else:
            shared = SharedStep(t, poses, plans, self.names, self.dt)
            sent, infos = self._step_some(names, leader_track, shared)
            commands = np.zeros((len(self.names), 2))
            for name, command, step_info in zip(names, sent, infos, strict=True):
                commands[index[name]] = command
                info.per_robot[name] = step_info
        info.solve_ms = (time.perf_counter() - t0) * 1e3
        return commands, info

    def step_part(
        self,
        t: float,
        poses: NDArray[np.float64],
        leader_track: LeaderTrack,
        plans: NDArray[np.float64],
        arrived: Sequence[bool] | None = None,
    ) -> tuple[NDArray[np.float64], list[StepInfo], NDArray[np.float64]]:
        """:meth:`step` of :attr:`followers` only: a worker's share of a team step.

        Args:
            t: Current time (s).
            poses: Measured poses of every follower, ``(n, 3)`` in :attr:`names` order.
            leader_track: The virtual leader at ``t + k dt / 2``, ``k = 0 .. 2N``.
            plans: Every follower's plan as received, ``(n, N, 2)`` in :attr:`names` order.
            arrived: Which of them arrived (``None``: all).

        Returns:
            The commands ``(m, 2)``, the diagnostics and the new published plans
            ``(m, N, 2)`` of :attr:`followers`, in that order.
        """
        received = {n: plans[j] for j, n in enumerate(self.names) if arrived is None or arrived[j]}
        return self._step_share(
            self.followers, t, np.asarray(poses, dtype=float), leader_track, received
        )

    def _step_share(
        self,
        names: Sequence[str],
        t: float,
        poses: NDArray[np.float64],
        leader_track: LeaderTrack,
        plans: Mapping[str, NDArray[np.float64]],
    ) -> PartStep:
        """These followers' commands, diagnostics and published plans (as :meth:`step_part`)."""
        shared = SharedStep(t, poses, plans, self.names, self.dt)
        commands, infos = self._step_some(names, leader_track, shared)
        published = [self.controllers[n].published[:, 0, :] for n in names]
        return commands, infos, np.array(published).reshape(-1, self.N, 2)

    def step_follower(
        self,
        name: str,
        t: float,
        poses: NDArray[np.float64],
        leader_track: LeaderTrack,
        plans: Mapping[str, NDArray[np.float64]],
    ) -> tuple[NDArray[np.float64], StepInfo]:
        """One follower's part of :meth:`step`, from the plans the others published.

        :meth:`step` runs the same code for every follower with :meth:`published_plans`; a
        process that runs one follower (a node of :mod:`formation_mpc.runtime`) calls it with
        the plans it received.

        Args:
            name: The follower.
            t: Current time (s).
            poses: Measured poses of every follower, ``(n, 3)`` in :attr:`names` order.
            leader_track: The virtual leader at ``t + k dt / 2``, ``k = 0 .. 2N``.
            plans: Published plans ``(N, 2)`` of (at least) the followers ``name`` follows,
                keeps clear of, and, with the safety filter, those within its reach.

        Returns:
            The command ``(2,)`` (after the safety filter) and the follower's diagnostics.
        """
        if name not in self.controllers:
            raise ConfigurationError(
                "name", f"{name!r} is not a follower this team steps ({', '.join(self.followers)})"
            )
        poses = measured_poses(poses, len(self.names))
        plans = self._checked_plans(plans, [name])
        shared = SharedStep(measured_time(t), poses, plans, self.names, self.dt)
        commands, infos = self._step_some([name], leader_track, shared)
        return commands[0], infos[0]

    def _checked_plans(
        self, plans: Mapping[str, ArrayLike], stepped: Sequence[str]
    ) -> dict[str, NDArray[np.float64]]:
        """The plans a caller gave, each ``(N, 2)`` of a follower; those ``stepped`` follow.

        Raises:
            ConfigurationError: A plan of a robot not in the team, of the wrong shape or
                not numbers, or no plan of a robot that one of ``stepped`` follows.
        """
        if not isinstance(plans, Mapping):
            raise ConfigurationError(
                "plans", f"must map follower names to plans, got a {type(plans).__name__}"
            )
        out: dict[str, NDArray[np.float64]] = {}
        for name, plan in plans.items():
            if name not in self._index:
                raise ConfigurationError(
                    "plans", f"{name!r} is not a follower of the team ({', '.join(self.names)})"
                )
            try:
                arr = np.asarray(plan, dtype=float)
            except (TypeError, ValueError) as exc:
                raise ConfigurationError(f"plans[{name!r}]", f"must be numbers: {exc}") from None
            if arr.shape != (self.N, 2):
                raise ConfigurationError(
                    f"plans[{name!r}]",
                    f"expected shape ({self.N}, 2) (N intervals of [v, w]), got {arr.shape}",
                )
            out[name] = arr
        for name in stepped:
            for ref in self._links[name].refs:
                if ref != LEADER and ref not in out:
                    raise ConfigurationError("plans", f"no plan of {ref!r}, which {name!r} follows")
        return out

    def _step_some(
        self, names: Sequence[str], leader_track: LeaderTrack, shared: SharedStep
    ) -> tuple[NDArray[np.float64], list[StepInfo]]:
        """These followers' commands ``(m, 2)`` after the filter, and their diagnostics.

        Each solves its problem on the numbers the step's followers share (the followers of
        a link kind in one call, :func:`~formation_mpc.mpc.batch.step_many`, which gives
        what their steps one by one give); then the safety filter checks every command
        (against the plans published before the step, so the order changes nothing).
        """
        rows = [self._index[n] for n in names]
        shared.measure(rows)
        dist = shared.distance_rows(rows)
        clear = self._keeps_clear_of_many(rows, dist)
        poses = shared.poses
        solved = step_many(
            [self.controllers[n] for n in names],
            [poses[r][None, :] for r in rows],
            [self._track_of(n, leader_track, shared) for n in names],
            [shared.centres(nearest) if nearest else None for nearest in clear],
            self.planning_obstacles,
        )
        commands = np.array([u[0] for u, _ in solved]).reshape(-1, 2)
        infos = [i for _, i in solved]
        return self._filtered(names, commands, shared, infos, dist), infos

    def _track_of(self, name: str, leader_track: LeaderTrack, shared: SharedStep) -> LeaderTrack:
        """What ``name``'s problem takes as its reference: its refs' tracks side by side."""
        refs = [leader_track if r == LEADER else shared.track(r) for r in self._links[name].refs]
        if len(refs) == 1:
            return refs[0]
        return LeaderTrack(
            times=refs[0].times,
            poses=np.hstack([r.poses for r in refs]),
            inputs=np.hstack([r.inputs for r in refs]),
        )

    def _filtered(
        self,
        names: Sequence[str],
        commands: NDArray[np.float64],
        shared: SharedStep,
        infos: Sequence[StepInfo],
        dist: NDArray[np.float64],
    ) -> NDArray[np.float64]:
        """The followers' commands after the safety filter, against the published plans.

        Where the filter changes a command, its outcome goes into the follower's
        ``extra["safety"]``, and the command becomes the first interval of the plan its
        controller remembers as applied (the input-rate penalty of the next step starts
        from what the robot was sent). The commands that pass unchanged are found for all
        at once (:meth:`SafetyFilter.passes`); the others go through
        :meth:`SafetyFilter.filter` one by one.

        Args:
            names: The followers.
            commands: Their MPC commands ``(m, 2)``.
            shared: The step's poses and published plans (of the followers within reach;
                one without a plan there is taken to stand still at its measured pose).
            infos: Their diagnostics of this step.
            dist: Distances from each of them to every follower, ``(m, n)``.
        """
        sf = self.safety
        if sf is None:
            return commands
        rows = [self._index[n] for n in names]
        within = dist <= sf.reach()
        within[np.arange(len(rows)), rows] = False
        hit_rows, hit_cols = np.nonzero(within)
        ends = np.searchsorted(hit_rows, np.arange(len(rows) + 1)).tolist()
        cols = hit_cols.tolist()
        near = [cols[a:b] for a, b in itertools.pairwise(ends)]
        poses = shared.poses[rows]
        arcs = shared.arcs(sf)
        sent = self.robot.saturate(commands)
        for k in np.nonzero(~sf.passes(poses, commands, arcs, near))[0].tolist():
            others = [self.names[j] for j in near[k]]
            predicted = arcs[:, near[k]] if others else None
            sent[k], outcome = sf.filter(poses[k], commands[k], predicted, others)
            if outcome is not None:
                infos[k].extra["safety"] = outcome
                self.controllers[names[k]].last_plan[0] = sent[k]
        return sent

    def keeps_clear_of(self, name: str, poses: NDArray[np.float64]) -> list[str]:
        """The followers whose plans ``name`` keeps clear of at these poses, nearest first.

        With ``avoidance_order="priority"`` the candidates are the followers ahead of
        ``name`` in :attr:`FormationGraph.order` (by depth from the leader, a follower after
        the robots it follows, in the listed order within a depth); with ``"mutual"`` all
        others. Of those, the ``avoidance.n_neighbors`` nearest (centre to centre).

        Args:
            name: A follower.
            poses: Measured poses of the followers, ``(n, 3)`` in :attr:`names` order.
        """
        poses = np.asarray(poses, dtype=float).reshape(len(self.names), 3)
        return self._keeps_clear_of(name, SharedStep(0.0, poses, {}, self.names, self.dt))

    def _keeps_clear_of_many(
        self, rows: Sequence[int], dist: NDArray[np.float64]
    ) -> list[list[str]]:
        """:meth:`keeps_clear_of` of the followers in these rows, from their distances.

        ``dist``: from each of them to every follower, ``(len(rows), n)``.
        """
        av = self.avoidance
        if av is None or av.n_neighbors == 0 or not rows:
            return [[] for _ in rows]
        cols = self._clear_cols
        dist = dist[:, cols]
        at = np.asarray(rows)
        if self.avoidance_order == "priority":
            valid = np.arange(len(cols))[None, :] < self._clear_limit[at][:, None]
        else:
            valid = cols[None, :] != at[:, None]
        names = self.names
        return [
            [names[j] for j in cols[best].tolist()]
            for best in nearest_rows_of_many(dist, valid, av.n_neighbors)
        ]

    def _keeps_clear_of(self, name: str, shared: SharedStep) -> list[str]:
        """:meth:`keeps_clear_of` at the step's poses."""
        av = self.avoidance
        if av is None or av.n_neighbors == 0:
            return []
        rows = self._candidates[name]
        if not len(rows):
            return []
        dist = shared.distances(self._index[name])[rows]
        return [self.names[rows[j]] for j in nearest_rows(dist, av.n_neighbors)]
