"""Problems a run can have although it completed, read from its record.

A run that reaches its end is ``completed`` even when the optimizer's plan was seldom the one
applied, two robots came closer than the safety radius, or a follower spent a long stretch
pinned at a command limit. :func:`run_warnings` lists such problems, each as a mapping with a
``kind``, a one-line ``message`` and the details it rests on (times in s, distances in m), so
they reach ``metrics.json``, the figure's title and the summary line instead of staying in a
column of ``trajectory.csv``.

The thresholds and why they are where they are:

* :data:`FALLBACK_SHARE` (5 %): a fallback now and then (a solver that runs out of iterations
  at a sharp turn of the leader) is harmless, since the previous plan is still a good one for
  a step; once more than one step in twenty is not the optimizer's own plan, the run shows
  the fallbacks' behaviour rather than the MPC's.
* Safety radius and obstacles: any breach, however short, is a warning; the distance is
  measured on the true poses.
* :data:`SATURATION_HOLD` (5 s) after :data:`SATURATION_AFTER` (5 s): while the followers
  approach their slots, commands at the limits are expected (the paper's figures show them in
  the first seconds); a follower held at ``v_max`` or ``|w| = w_max`` for 5 s in a row after
  that cannot keep up with its slot (25 control steps at the paper's 0.2 s), so the formation
  asks more than the robot can do. Standing still at ``v = v_min = 0`` is not counted: a
  robot whose leader stops stands still too.
* :data:`TERMINAL_SHARE` (50 %): the terminal region is the MPC's stability argument; a run
  whose plans end in it for fewer than half of the steps is not covered by that argument for
  most of its time.
* Settling: a follower whose errors do not stay inside the thresholds (see
  :mod:`formation_mpc.results.criteria`) for the last 10 s. Where the feasibility check
  warned, the formation is judged by its recovery (below) rather than by settling, but a
  follower off at the end is still named here: a run that ends soon after a warned span
  cannot tell whether it would have come back, and one that does not must not pass
  unseen.
* Chatter: a robot with more than :data:`CHATTER_LIMIT` (1) step a minute in a sustained
  bang-bang oscillation of its commands (:mod:`formation_mpc.results.chatter`; a smooth run
  scores 0, and the teams' defaults are tuned to keep every shipped scenario at 0): a real
  drive cannot follow such commands.
* Recovery: where the feasibility check warns that the formation cannot be held, a run whose
  formation is not back inside the thresholds within
  :data:`~formation_mpc.results.criteria.RECOVERY_WITHIN` (15 s) of a warned span's end
  (:mod:`formation_mpc.results.recovery`).
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

import numpy as np
from numpy.typing import NDArray

from formation_mpc.core.errors import ConfigurationError
from formation_mpc.results.chatter import chatter_per_minute
from formation_mpc.results.criteria import RECOVERY_WITHIN, THRESHOLDS
from formation_mpc.results.record import SimResult

__all__ = [
    "CHATTER_LIMIT",
    "FALLBACK_SHARE",
    "SATURATION_AFTER",
    "SATURATION_HOLD",
    "TERMINAL_SHARE",
    "closest_approach",
    "closest_pair",
    "fallback_counts",
    "nearest_obstacle",
    "rate_text",
    "run_warnings",
    "warning_line",
]

#: Share of steps a fallback may produce before it is a warning.
FALLBACK_SHARE = 0.05
#: Time (s) from the start during which commands at their limits are expected.
SATURATION_AFTER = 5.0
#: Longest run (s) of commands at a limit, after :data:`SATURATION_AFTER`, that is no warning.
SATURATION_HOLD = 5.0
#: Smallest share of steps whose plan must end in the terminal region.
TERMINAL_SHARE = 0.5
#: Most steps a minute in a sustained oscillation of a robot's commands that is no warning.
CHATTER_LIMIT = 1.0

#: Tolerance (relative to the limit, at least 1e-9) within which a command is at its limit.
_AT_LIMIT = 1e-6


def run_warnings(result: SimResult) -> list[dict[str, Any]]:
    """The problems of a run, in the order of the checks above (an empty list: none).

    Args:
        result: The run's record.

    Returns:
        One mapping per problem: ``kind`` (``fallbacks``, ``safety_radius``, ``obstacle``,
        ``saturation``, ``chatter``, ``terminal_region``, ``not_settled``, ``not_recovered``),
        ``message`` and the details of its kind (``time``, ``robots``, ``distance``,
        ``share``, ...), all plain JSON values.
    """
    out: list[dict[str, Any]] = []
    checks = (
        _fallbacks,
        _safety,
        _obstacle,
        _saturation,
        _chatter,
        _terminal,
        _settling,
        _recovery,
    )
    for check in checks:
        out.extend(check(result))
    return out


def warning_line(warnings: list[dict[str, Any]], *, limit: int = 3) -> str:
    """The warnings in one line: ``warnings: a; b; c (+2 more)``, or ``""`` when none."""
    if not warnings:
        return ""
    text = "; ".join(w["message"] for w in warnings[:limit])
    more = len(warnings) - limit
    return "warnings: " + text + (f" (+{more} more)" if more > 0 else "")


def closest_pair(poses: NDArray[np.float64], names: list[str]) -> tuple[list[str], float]:
    """The two robots whose centres are nearest each other, and their distance (m)."""
    c = np.asarray(poses, dtype=float)[:, :2]
    d = np.linalg.norm(c[:, None, :] - c[None, :, :], axis=-1)
    d[np.diag_indices(len(c))] = np.inf
    a, b = np.unravel_index(int(np.argmin(d)), d.shape)
    i, j = sorted((int(a), int(b)))
    return [names[i], names[j]], float(d[i, j])


# ---------------------------------------------------------------------------- the checks
def _column(result: SimResult, key: str) -> NDArray[np.float64]:
    """A numeric diagnostic column (NaN where a cell is empty or not a number)."""
    vals = result.diagnostics.get(key, [])
    out = np.full(len(vals), np.nan)
    for k, v in enumerate(vals):
        try:
            out[k] = float(v)
        except (TypeError, ValueError):
            continue
    return out


def _time(result: SimResult, k: int) -> float:
    return float(result.times[k]) if k < len(result.times) else float(k * result.step)


def fallback_counts(cells: Iterable[str]) -> tuple[dict[str, int], dict[str, int]]:
    """How often each fallback gave a command, and how often each robot's came from one.

    Each cell is a step's ``fallback`` column: a fallback's name (a paper model), or one
    ``robot:fallback`` per robot (a team, ``,``-separated); empty, ``0`` or ``nan``: none.
    The robots' counts are empty for a paper model's cells.
    """
    kinds: dict[str, int] = {}
    robots: dict[str, int] = {}
    for cell in cells:
        if not cell or cell in ("0", "nan"):
            continue
        for item in str(cell).split(","):
            robot, _, kind = item.rpartition(":")
            if not kind:
                continue
            kinds[kind] = kinds.get(kind, 0) + 1
            if robot:
                robots[robot] = robots.get(robot, 0) + 1
    return kinds, robots


def _fallbacks(result: SimResult) -> list[dict[str, Any]]:
    cells = [str(x) for x in result.diagnostics.get("fallback", [])]
    if not cells:
        return []
    used = [k for k, x in enumerate(cells) if x and x not in ("0", "nan")]
    share = len(used) / len(cells)
    if share <= FALLBACK_SHARE:
        return []
    kinds, _ = fallback_counts(cells[k] for k in used)
    top = max(kinds, key=lambda s: kinds[s])
    return [
        {
            "kind": "fallbacks",
            "message": f"fallback at {len(used)} of {len(cells)} steps ({share:.0%}, mostly {top})",
            "steps": len(used),
            "of": len(cells),
            "share": share,
            "fallbacks": kinds,
            "time": _time(result, used[0]),
        }
    ]


def closest_approach(result: SimResult) -> dict[str, Any] | None:
    """The run's closest two robots and closest centre to an obstacle's edge, broken or not.

    ``{"robots": {"distance", "time", "pair", "safety_radius"}, "obstacle": {"distance",
    "time", "robot", "obstacle", "clearance"}}`` from the ``min_separation`` and
    ``min_clearance`` columns (sampled at the steps), each ``None`` where the run has no
    such column (one robot, no obstacle); ``None`` when it has neither (a paper model).
    """
    sep, clear = _column(result, "min_separation"), _column(result, "min_clearance")
    sep = np.where(np.isfinite(sep), sep, np.nan)
    clear = np.where(np.isfinite(clear), clear, np.nan)
    out: dict[str, Any] = {"robots": None, "obstacle": None}
    if sep.size and not np.all(np.isnan(sep)):
        k = int(np.nanargmin(sep))
        out["robots"] = {
            "distance": float(sep[k]),
            "time": round(_time(result, k), 9),
            "pair": _pair_at(result, k, float(sep[k])),
            "safety_radius": result.safety_radius,
        }
    if clear.size and not np.all(np.isnan(clear)) and result.obstacles:
        k = int(np.nanargmin(clear))
        robot, o = _nearest_obstacle(result, min(k, len(result.follower_poses) - 1))
        out["obstacle"] = {
            "distance": float(clear[k]),
            "time": round(_time(result, k), 9),
            "robot": robot,
            "obstacle": o,
            "clearance": result.obstacle_clearance,
        }
    return out if out["robots"] or out["obstacle"] else None


def _pair_at(result: SimResult, k: int, distance: float) -> list[str] | None:
    """The two robots ``distance`` apart at sample ``k`` (the closest pair), or None."""
    if len(result.follower_names) < 2 or k >= len(result.follower_poses):
        return None
    pair, dist = closest_pair(*_robot_poses(result, k))
    return pair if np.isclose(dist, distance, rtol=1e-6, atol=1e-9) else None


def nearest_obstacle(
    poses: NDArray[np.float64], names: list[str], obstacles: Any
) -> tuple[str, int, float]:
    """The robot and the obstacle (index) whose centre and edge are nearest, and that gap (m).

    ``obstacles`` as ``(m, 3)`` circles ``x, y, radius`` (at least one); negative: inside.
    """
    c = np.asarray(poses, dtype=float)[:, :2]
    obst = np.asarray(obstacles, dtype=float).reshape(-1, 3)
    gap = np.linalg.norm(c[:, None, :] - obst[None, :, :2], axis=-1) - obst[None, :, 2]
    f, o = np.unravel_index(int(np.argmin(gap)), gap.shape)
    return names[int(f)], int(o), float(gap[f, o])


def _nearest_obstacle(result: SimResult, k: int) -> tuple[str, int]:
    """The robot and the obstacle whose centre and edge are nearest at sample ``k``."""
    robot, o, _ = nearest_obstacle(*_robot_poses(result, k), result.obstacles)
    return robot, o


def _robot_poses(result: SimResult, k: int) -> tuple[NDArray[np.float64], list[str]]:
    """Every robot's pose at sample ``k``: the followers (the leader is virtual)."""
    return np.asarray(result.follower_poses[k], dtype=float), list(result.follower_names)


def _safety(result: SimResult) -> list[dict[str, Any]]:
    radius = result.safety_radius
    sep = _column(result, "min_separation")
    if radius is None or not sep.size:
        return []
    breach = np.nonzero(np.isfinite(sep) & (sep < radius))[0]
    if not breach.size:
        return []
    first = int(breach[0])
    worst = int(breach[np.argmin(sep[breach])])
    entry: dict[str, Any] = {
        "kind": "safety_radius",
        "time": _time(result, first),
        "distance": float(sep[first]),
        "min_distance": float(sep[worst]),
        "min_time": _time(result, worst),
        "safety_radius": float(radius),
        "steps": len(breach),
    }
    where = ""
    if (pair := _pair_at(result, first, float(sep[first]))) is not None:
        entry["robots"] = pair
        where = f"{pair[0]}-{pair[1]} "
    closest = ""
    if entry["min_distance"] < entry["distance"] - 5e-4:
        closest = f"; closest {entry['min_distance']:.3f} m at {entry['min_time']:.1f} s"
    entry["message"] = (
        f"safety radius {radius:.3g} m breached at {entry['time']:.1f} s "
        f"({where}{entry['distance']:.3f} m{closest})"
    )
    return [entry]


def _obstacle(result: SimResult) -> list[dict[str, Any]]:
    """An obstacle entered, or its clearance broken.

    A robot counts as a disc of half the safety radius (the plans and the safety filter keep
    that clearance from an obstacle's edge), so a centre nearer an edge than that is the
    obstacles' analogue of two robots within the safety radius. Without a safety radius, a
    centre inside an obstacle.
    """
    clear = _column(result, "min_clearance")
    required = result.obstacle_clearance
    broken = np.nonzero(np.isfinite(clear) & (clear < required))[0]
    if not broken.size:
        return []
    inside = broken[clear[broken] < 0]
    first = int(inside[0]) if inside.size else int(broken[0])
    entry: dict[str, Any] = {
        "kind": "obstacle",
        "time": _time(result, first),
        "distance": float(clear[first]),
        "min_distance": float(np.min(clear[broken])),
        "clearance": required,
        "steps": len(broken),
    }
    robot = ""
    if result.obstacles and first < len(result.follower_poses):
        robot, entry["obstacle"] = _nearest_obstacle(result, first)
        entry["robots"] = [robot]
    o_name = f"obstacle {entry['obstacle']}" if "obstacle" in entry else "an obstacle"
    if inside.size:
        where = f"{robot} in {o_name}, " if robot else ""
        entry["message"] = (
            f"obstacle entered at {entry['time']:.1f} s "
            f"({where}{-entry['min_distance']:.3f} m deep)"
        )
    else:
        who, edge = (f"{robot} ", f"{o_name}'s edge") if robot else ("", "an edge")
        closest = ""
        if entry["min_distance"] < entry["distance"] - 5e-4:
            closest = f"; closest {entry['min_distance']:.3f} m"
        entry["message"] = (
            f"obstacle clearance {required:.3g} m broken at {entry['time']:.1f} s "
            f"({who}{entry['distance']:.3f} m from {edge}{closest})"
        )
    return [entry]


def _longest_run(mask: NDArray[np.bool_]) -> tuple[int, int]:
    """``(start, length)`` of the longest run of True in ``mask`` (length 0: none)."""
    best, start, cur = (0, 0), 0, 0
    for k, flag in enumerate(mask):
        if flag:
            if cur == 0:
                start = k
            cur += 1
            if cur > best[1]:
                best = (start, cur)
        else:
            cur = 0
    return best


def _saturation(result: SimResult) -> list[dict[str, Any]]:
    cmds = np.asarray(result.commands, dtype=float)
    lim = result.limits
    if not len(cmds) or not {"v_max", "w_max"} <= set(lim):
        return []
    late = np.asarray(result.times[: len(cmds)], dtype=float) >= SATURATION_AFTER
    bounds = {"v": float(lim["v_max"]), "w": abs(float(lim["w_max"]))}
    out = []
    for f, name in enumerate(result.follower_names):
        for col, (which, bound) in enumerate(bounds.items()):
            u = np.abs(cmds[:, f, col]) if which == "w" else cmds[:, f, col]
            at = late & (u >= bound - max(_AT_LIMIT * abs(bound), 1e-9))
            start, length = _longest_run(at)
            held = length * float(result.step)
            if held <= SATURATION_HOLD:
                continue
            label = "v" if which == "v" else "|w|"
            out.append(
                {
                    "kind": "saturation",
                    "message": f"{name} {label} at its limit for {held:.1f} s "
                    f"from {_time(result, start):.1f} s",
                    "robots": [name],
                    "command": which,
                    "limit": bound,
                    "time": _time(result, start),
                    "duration": held,
                }
            )
    return out


def _chatter(result: SimResult) -> list[dict[str, Any]]:
    if not len(result.commands) or not {"v_max", "w_max"} <= set(result.limits):
        return []
    per_robot = chatter_per_minute(
        result.commands, result.times, result.limits, result.follower_names
    )
    over = sorted(
        ((rate, name) for name, rate in per_robot.items() if rate > CHATTER_LIMIT),
        key=lambda x: (-x[0], result.follower_names.index(x[1])),
    )
    if not over:
        return []
    shown = ", ".join(f"{name} {rate_text(rate)}" for rate, name in over[:4])
    more = f" and {len(over) - 4} more" if len(over) > 4 else ""
    return [
        {
            "kind": "chatter",
            "message": f"commands chatter (steps a minute, over {CHATTER_LIMIT:g}): {shown}{more}",
            "robots": [name for _, name in over],
            "per_minute": {name: rate for rate, name in over},
        }
    ]


def _terminal(result: SimResult) -> list[dict[str, Any]]:
    ok = _column(result, "terminal_ok")
    ok = ok[np.isfinite(ok)]
    if not ok.size:
        return []
    share = float(np.mean(ok != 0))
    if share >= TERMINAL_SHARE:
        return []
    return [
        {
            "kind": "terminal_region",
            "message": f"terminal region held at only {share:.0%} of steps",
            "share": share,
            "steps": int(np.sum(ok != 0)),
            "of": int(ok.size),
        }
    ]


def _settling(result: SimResult) -> list[dict[str, Any]]:
    # imported here: metrics adds these warnings to its own output
    from formation_mpc.results.metrics import _follower_states, settling_time

    if len(result.times) == 0:
        return []
    try:
        groups = _follower_states(result)
    except ConfigurationError:
        return []
    stuck = []
    for f, idx in enumerate(groups):
        if not idx:
            continue
        thr = np.array(
            [THRESHOLDS[1] if result.angle_states[i] else THRESHOLDS[0] for i in idx], float
        )
        complete = result.status == "completed"
        if settling_time(result.times, result.errors[:, list(idx)], thr, complete=complete) is None:
            stuck.append(result.follower_names[f])
    if not stuck:
        return []
    shown = ", ".join(stuck[:4]) + (f" and {len(stuck) - 4} more" if len(stuck) > 4 else "")
    return [
        {
            "kind": "not_settled",
            "message": f"not settled: {shown}",
            "robots": stuck,
        }
    ]


def _which(late: int, judged: int) -> str:
    """``the one warned span judged``, ``2 of 3 warned spans judged``."""
    if judged == 1:
        return "the one warned span judged"
    return f"{late} of {judged} warned spans judged"


def rate_text(per_minute: float) -> str:
    """A chatter measure as messages write it: to 0.01, at least one decimal (``1.03``, ``4.5``)."""
    text = f"{per_minute:.2f}".rstrip("0")
    return text + "0" if text.endswith(".") else text


def _recovery(result: SimResult) -> list[dict[str, Any]]:
    # imported here, as for _settling
    from formation_mpc.results.metrics import run_recovery

    summary = run_recovery(result)
    if summary is None:
        return []
    late = [x for x in summary["spans"] if x["recovered"] is False]
    if not late:
        return []
    first = late[0]
    end = first["span"][1]
    how = (
        f"back {first['after']:.1f} s after it"
        if first["after"] is not None
        else "not back before the next span or the run's end"
    )
    total, judged = len(summary["spans"]), summary["judged"]
    return [
        {
            "kind": "not_recovered",
            "message": (
                f"not recovered within {RECOVERY_WITHIN:g} s after {_which(len(late), judged)}"
                f"{f' ({total} in all)' if total != judged else ''}; the first ends at "
                f"{end:.1f} s, {how}"
            ),
            "spans": [x["span"] for x in late],
        }
    ]
