"""A team's followers stepped in worker processes and in this one, at once: the parent's side.

The followers are split into fixed parts. This process steps the first part itself; each
other part belongs to a worker (:mod:`formation_mpc.control.workers`) that holds a team with
controllers for its followers, built once there. A step sends every worker the same inputs
(the measured poses, the leader's track and the plans received, stacked into one array),
steps this process's own part while the workers step theirs, then collects their replies.
Every part is stepped as one process would step it (:meth:`TeamMPC.step_part` on the same
numbers, the same code), so how the followers are split cannot change a result.

A reply carries the part's commands, its new published plans (kept here for the next step)
and its diagnostics packed field by field (:func:`pack_infos`): the arrays of all the
part's followers stacked into one array per field, the scalars in one list per field. That
pickles in a fraction of the time of the diagnostics one object at a time, and unpacks into
the same values.
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Callable, Mapping, Sequence
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from formation_mpc.control.workers import WorkerPool
from formation_mpc.leaders.base import LeaderTrack
from formation_mpc.mpc.controller import StepInfo

__all__ = [
    "LocalStep",
    "PackedInfos",
    "ParallelTeam",
    "PartServer",
    "PartStep",
    "pack_infos",
    "split",
    "stack_plans",
    "unpack_infos",
]

#: A part's step: its commands ``(m, 2)``, diagnostics and new published plans ``(m, N, 2)``.
PartStep = tuple[NDArray[np.float64], list[StepInfo], NDArray[np.float64]]

#: Steps a part in this process, from the step's time, poses, leader track and plans by name.
LocalStep = Callable[
    [float, NDArray[np.float64], LeaderTrack, Mapping[str, NDArray[np.float64]]], PartStep
]


def split(names: Sequence[str], k: int) -> list[tuple[str, ...]]:
    """``names`` dealt round-robin into ``k`` non-empty parts (fewer if there are fewer names)."""
    k = max(1, min(k, len(names)))
    return [tuple(names[i::k]) for i in range(k)]


def stack_plans(
    plans: Mapping[str, NDArray[np.float64]], names: Sequence[str]
) -> tuple[NDArray[np.float64], list[bool] | None]:
    """The plans of ``names`` as one array ``(n, N, 2)``, and which arrived (``None``: all).

    A robot without a plan gets a row of zeros, marked absent.
    """
    have = [n in plans for n in names]
    present = [np.asarray(plans[n], dtype=float) for n in names if n in plans]
    missing = None if all(have) else have
    if not present:
        return np.zeros((len(names), 0, 2)), missing
    zero = np.zeros_like(present[0])
    rows = iter(present)
    return np.stack([next(rows) if h else zero for h in have]), missing


@dataclasses.dataclass(frozen=True)
class PackedInfos:
    """Diagnostics of several followers, field by field (:func:`pack_infos`).

    Attributes:
        count: How many followers.
        arrays: Fields whose values are arrays of one shape and type: stacked, ``(count,
            ...)``.
        records: Fields whose values are dataclass instances of one type (or ``None``): the
            type, and per follower its fields' values in order (or ``None``).
        values: The other fields: one value per follower.
    """

    count: int
    arrays: dict[str, NDArray[Any]]
    records: dict[str, tuple[type, list[tuple[Any, ...] | None]]]
    values: dict[str, list[Any]]


def _record_type(values: Sequence[Any]) -> type | None:
    """The one dataclass type of the values that are not ``None``, if it can be rebuilt.

    ``None`` if there is none, or if its instances may not be rebuilt from their fields
    (some field is not an argument of its constructor, or it has a ``__post_init__``).
    """
    kinds = {type(v) for v in values if v is not None}
    if len(kinds) != 1:
        return None
    (kind,) = kinds
    if not dataclasses.is_dataclass(kind) or hasattr(kind, "__post_init__"):
        return None
    return kind if all(f.init for f in dataclasses.fields(kind)) else None


def pack_infos(infos: Sequence[StepInfo]) -> PackedInfos:
    """Followers' diagnostics as a few stacked arrays and lists, for a worker's reply.

    :func:`unpack_infos` gives the same values back (to the last bit).
    """
    arrays: dict[str, NDArray[Any]] = {}
    records: dict[str, tuple[type, list[tuple[Any, ...] | None]]] = {}
    values: dict[str, list[Any]] = {}
    for f in dataclasses.fields(StepInfo):
        if not f.init:  # set by the constructor
            continue
        vals = [getattr(i, f.name) for i in infos]
        first = vals[0] if vals else None
        if isinstance(first, np.ndarray) and all(
            isinstance(v, np.ndarray) and v.shape == first.shape and v.dtype == first.dtype
            for v in vals
        ):
            arrays[f.name] = np.stack(vals)
            continue
        kind = _record_type(vals)
        if kind is not None:
            names = [g.name for g in dataclasses.fields(kind)]
            rows = [None if v is None else tuple(getattr(v, g) for g in names) for v in vals]
            records[f.name] = (kind, rows)
            continue
        values[f.name] = vals
    return PackedInfos(len(infos), arrays, records, values)


def unpack_infos(packed: PackedInfos) -> list[StepInfo]:
    """The diagnostics that :func:`pack_infos` packed, in their order."""
    columns: dict[str, Any] = {**packed.values, **packed.arrays}
    for name, (kind, rows) in packed.records.items():
        names = [g.name for g in dataclasses.fields(kind)]
        columns[name] = [
            None if r is None else kind(**dict(zip(names, r, strict=True))) for r in rows
        ]
    return [
        StepInfo(**{name: col[k] for name, col in columns.items()}) for k in range(packed.count)
    ]


class _Part(Protocol):
    """What a worker's object steps: a team with controllers for its part."""

    def step_part(
        self,
        t: float,
        poses: NDArray[np.float64],
        leader_track: LeaderTrack,
        plans: NDArray[np.float64],
        arrived: Sequence[bool] | None = None,
    ) -> PartStep: ...

    def reset(self) -> None: ...


class PartServer:
    """A worker's object: its part of the team, answering in packed form.

    Args:
        team: The team with controllers for the worker's followers.
    """

    def __init__(self, team: _Part) -> None:
        self.team = team

    def step(
        self,
        t: float,
        poses: NDArray[np.float64],
        leader_track: LeaderTrack,
        plans: NDArray[np.float64],
        arrived: Sequence[bool] | None = None,
    ) -> tuple[NDArray[np.float64], PackedInfos, NDArray[np.float64]]:
        """The part's :meth:`TeamMPC.step_part`, its diagnostics packed (:func:`pack_infos`)."""
        commands, infos, published = self.team.step_part(t, poses, leader_track, plans, arrived)
        return commands, pack_infos(infos), published

    def reset(self) -> None:
        """The part's followers start again from zero input."""
        self.team.reset()


def _serve_part(factory: Callable[[Sequence[str]], _Part], part: Sequence[str]) -> PartServer:
    """A worker's :class:`PartServer` of ``factory(part)``."""
    return PartServer(factory(part))


class ParallelTeam:
    """The parent's handle on a team whose followers step here and in worker processes.

    Args:
        factory: Picklable; ``factory(part)`` builds, in a worker, the team that steps the
            followers of ``part`` (see :meth:`TeamMPC.step_part`).
        names: Every follower, in the team's row order.
        parts: The followers of each process: the first part is stepped here (see
            :meth:`step`), each other one in a worker of its own.
    """

    def __init__(
        self,
        factory: Callable[[Sequence[str]], _Part],
        names: Sequence[str],
        parts: Sequence[Sequence[str]],
    ) -> None:
        if len(parts) < 2:
            raise ValueError("a parallel team needs a part here and at least one worker's")
        self.names = tuple(names)
        self.parts = [tuple(p) for p in parts]
        self._rows = {n: i for i, n in enumerate(self.names)}
        self.pool = WorkerPool(functools.partial(_serve_part, factory), self.parts[1:])
        #: Each follower's latest published plan ``(N, 2)`` (empty before the first step).
        self.published: dict[str, NDArray[np.float64]] = {}

    def step(
        self,
        t: float,
        poses: NDArray[np.float64],
        leader_track: LeaderTrack,
        plans: Mapping[str, NDArray[np.float64]],
        order: Sequence[str],
        local: LocalStep,
    ) -> tuple[NDArray[np.float64], dict[str, StepInfo]]:
        """Every follower's command ``(n, 2)`` in row order, and diagnostics in ``order``.

        The workers step their parts while ``local(t, poses, leader_track, plans)`` steps
        the first part here.

        Raises:
            WorkerError: A worker died or did not answer in time (the workers are stopped).
            Exception: The first exception of a part's step, in the order of the parts,
                once every part has been stepped.
        """
        stacked, have = stack_plans(plans, self.names)
        self.pool.submit("step", [(t, poses, leader_track, stacked, have)] * self.pool.size)
        try:
            own = local(t, poses, leader_track, plans)
        except Exception:
            try:
                self.pool.collect()  # the workers' answers are due either way
            except Exception:  # the part stepped here failed first: its error is raised
                pass
            raise
        except BaseException:  # an interrupt: the workers' answers are lost
            self.pool.close()
            raise
        replies = [own, *((c, unpack_infos(i), p) for c, i, p in self.pool.collect())]
        commands = np.zeros((len(self.names), 2))
        infos: dict[str, StepInfo] = {}
        rows, published = self._rows, self.published
        for part, (cmds, part_infos, plans_out) in zip(self.parts, replies, strict=True):
            for name, cmd, info, plan in zip(part, cmds, part_infos, plans_out, strict=True):
                commands[rows[name]] = cmd
                infos[name] = info
                published[name] = plan
        return commands, {n: infos[n] for n in order}

    def reset(self) -> None:
        """Every worker's followers start again from zero input (this process's: the caller's)."""
        self.pool.call("reset", [()] * self.pool.size)
        self.published.clear()

    def close(self) -> None:
        """Stop the workers."""
        self.pool.close()
