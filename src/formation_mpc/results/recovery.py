"""How a team comes back after the stretches where its formation cannot be held.

Where the feasibility check (:mod:`formation_mpc.formations.feasibility`) finds that a slot
needs more than a robot can do (faster than ``v_max``, a turn sharper than ``w_max``, driving
backwards), no controller holds the formation there, and settling is the wrong test: the
formation is judged instead by how soon it is back after each such *warned span*.

:func:`recovery` takes the run's formation errors and the merged warned spans
(:func:`~formation_mpc.formations.feasibility.warned_spans`). For each span it finds when
the formation is *back*: the first sample time, at or after the span's end, from which every
formation error stays inside the settling thresholds
(:data:`~formation_mpc.results.criteria.THRESHOLDS`) for
:data:`~formation_mpc.results.criteria.SETTLE_HOLD` seconds, or up to the start of the next
span if that comes first (the formation may leave the thresholds again as soon as that
begins). The run's end does not cut the hold short: a formation that enters the band in the
last instants is not back, as it has not settled. The span is *recovered* when the formation
is back at most :data:`~formation_mpc.results.criteria.RECOVERY_WITHIN` seconds after the
span's end, and *not recovered* when it is back later, or never where the run went on long
enough to see it.

The run cannot tell, and the span is not judged (``recovered`` ``None``, with the
``reason``), when:

- ``"to the end"``: the span lasts to the run's end;
- ``"approach"``: the span ends before the formation is first inside the thresholds, while
  the robots are still closing on their slots from the start (a warning in the first
  seconds of a run whose starts are off the pattern); the run is then judged by its
  settling, as one without warnings is (a formation never inside at all is judged as not
  back, where the run went on long enough);
- ``"too short"``: the formation is not back, and the next span starts less than
  ``RECOVERY_WITHIN`` after it, or the run ends less than ``RECOVERY_WITHIN +
  SETTLE_HOLD`` after it (too soon to see a hold begin in time).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from formation_mpc.formations.feasibility import merge_spans
from formation_mpc.results.criteria import RECOVERY_WITHIN, SETTLE_HOLD

__all__ = ["clip_spans", "recovery", "recovery_summary"]


def clip_spans(spans: Sequence[Sequence[float]], end: float) -> list[list[float]]:
    """The spans that begin before ``end`` (s), each cut off there.

    A run's spans, when it stopped before the time the feasibility check covered (a
    shorter duration, a failed run). A span that would begin at ``end`` itself is dropped.
    """
    return [[float(a), min(float(b), end)] for a, b in spans if float(a) < end - 1e-9]


def _back_at(
    times: NDArray[np.float64],
    inside: NDArray[np.bool_],
    start: float,
    stop: float,
    hold: float,
    last: bool,
) -> float | None:
    """First sample time from ``start`` on from which ``inside`` holds for ``hold`` s.

    Before a next span starting at ``stop`` the hold may be cut short there (the samples
    from ``stop`` on are not looked at); when ``last``, ``stop`` is the run's end, and the
    whole hold must fit before it.
    """
    before = times <= stop + 1e-9 if last else times < stop - 1e-9
    idx = np.flatnonzero((times >= start - 1e-9) & before)
    if not idx.size:
        return None
    tw = times[idx]
    # samples outside before each position of the window, and where each hold ends in it
    out = np.concatenate([[0], np.cumsum(~inside[idx])])
    ends = np.searchsorted(tw, tw + hold + 1e-9, side="right")
    ok = out[ends] - out[:-1] == 0
    if last:
        ok &= tw + hold <= stop + 1e-9  # the whole hold must fit into the run
    first = np.flatnonzero(ok)
    return round(float(tw[first[0]]), 9) if first.size else None


def _ordered(spans: Sequence[Sequence[float]], start: float) -> list[tuple[float, float]]:
    """The spans in order of time, overlapping ones merged, those over before ``start`` gone."""
    return merge_spans([(s[0], s[1]) for s in spans if s[1] >= start])


def _unjudged(
    back: float | None, end: float, stop: float, last: bool, within: float, hold: float
) -> str:
    """Why the run cannot tell whether the span ending at ``end`` recovered (``""``: it can)."""
    if back is not None:
        return ""
    room = within + hold if last else within
    return "too short" if stop - end < room - 1e-9 else ""


def recovery(
    times: NDArray[np.float64],
    errors: NDArray[np.float64],
    thresholds: NDArray[np.float64],
    spans: Sequence[Sequence[float]],
    within: float = RECOVERY_WITHIN,
    hold: float = SETTLE_HOLD,
) -> list[dict[str, Any]]:
    """Per warned span, when the formation is back inside the thresholds (see the module notes).

    Args:
        times: ``(K + 1,)`` sample times (s).
        errors: ``(K + 1, nz)`` formation errors.
        thresholds: ``(nz,)`` settling thresholds of the states.
        spans: The warned spans ``(start, end)`` (s); they are put in order of time and
            overlapping ones merged, and those over before the first sample are left out.
        within: Longest time (s) after a span's end to be back.
        hold: How long (s) the errors must stay inside to count as back.

    Returns:
        One entry per span: ``span`` ``[start, end]``, ``back_at`` (s, or ``None`` when the
        formation is not back before the next span or the run's end), ``after`` (s after
        the span's end, or ``None``), ``recovered`` (``True``, ``False``, or ``None`` where
        the run cannot tell) and, where it cannot, ``reason`` (see the module notes).
    """
    t = np.asarray(times, dtype=float)
    e = np.asarray(errors, dtype=float)
    inside = np.all(np.abs(e) < np.asarray(thresholds, dtype=float)[None, :], axis=1)
    first_in = float(t[np.argmax(inside)]) if inside.any() else math.inf
    out: list[dict[str, Any]] = []
    ordered = _ordered(spans, float(t[0]) if len(t) else 0.0)
    for i, (a, b) in enumerate(ordered):
        entry: dict[str, Any] = {"span": [round(a, 9), round(b, 9)], "back_at": None, "after": None}
        if len(t) == 0 or b >= t[-1] - 1e-9:
            out.append({**entry, "recovered": None, "reason": "to the end"})
            continue
        if math.isfinite(first_in) and b < first_in:
            out.append({**entry, "recovered": None, "reason": "approach"})
            continue
        last = i + 1 == len(ordered) or ordered[i + 1][0] >= t[-1] - 1e-9
        stop = float(t[-1]) if last else ordered[i + 1][0]
        back = _back_at(t, inside, b, stop, hold, last)
        if back is not None:
            entry["back_at"] = back
            entry["after"] = round(max(back - b, 0.0), 9)  # back >= b to the sample
        why = _unjudged(back, b, stop, last, within, hold)
        if why:
            out.append({**entry, "recovered": None, "reason": why})
        else:
            out.append({**entry, "recovered": back is not None and back - b <= within + 1e-9})
    return out


def recovery_summary(entries: list[dict[str, Any]]) -> dict[str, Any]:
    """``metrics.json``'s ``recovery`` entry: the spans, and whether every judged one recovered.

    ``judged``: how many spans the run can tell of; ``recovered`` is ``None`` when it can
    tell of none; ``worst_after``: the latest return of a judged span (s after its end),
    ``None`` when one never came back (or none is judged).
    """
    judged = [x for x in entries if x["recovered"] is not None]
    never = any(x["after"] is None for x in judged)
    return {
        "within_s": RECOVERY_WITHIN,
        "spans": entries,
        "judged": len(judged),
        "recovered": all(x["recovered"] for x in judged) if judged else None,
        "worst_after": None if never else max((x["after"] for x in judged), default=None),
    }
