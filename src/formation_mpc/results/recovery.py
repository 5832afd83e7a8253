"""How a team comes back after the stretches where its formation cannot be held.

Where the feasibility check (:mod:`formation_mpc.formations.feasibility`) finds that a slot
needs more than a robot can do (faster than ``v_max``, a turn sharper than ``w_max``, driving
backwards), no controller holds the formation there, and settling is the wrong test: the
formation is judged instead by how soon it is back after each such *warned span*.

:func:`recovery` takes the run's formation errors and the merged warned spans
(:func:`~formation_mpc.formations.feasibility.warned_spans`). For each span it finds the
first sample time, at or after the span's end, from which every formation error stays inside
the settling thresholds (:data:`~formation_mpc.results.criteria.THRESHOLDS`) for
:data:`~formation_mpc.results.criteria.SETTLE_HOLD` seconds, or up to the start of the next
span (the formation may leave the thresholds again as soon as that begins), whichever comes
first. The span is *recovered* when that time is at most
:data:`~formation_mpc.results.criteria.RECOVERY_WITHIN` seconds after its end, and *not
recovered* when it is later or never comes. The run cannot tell, and the span is not judged
(``None``), when it lasts to the run's end, when the next span or the run's end comes less
than ``RECOVERY_WITHIN`` after it and the formation is not back by then, and when the
formation is back in time but the run ends before it has held there for ``SETTLE_HOLD``
(as a formation that enters the band in the last instants has not settled).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from formation_mpc.results.criteria import RECOVERY_WITHIN, SETTLE_HOLD

__all__ = ["clip_spans", "recovery", "recovery_summary"]


def clip_spans(spans: Sequence[Sequence[float]], end: float) -> list[list[float]]:
    """The spans that begin by ``end`` (s), each cut off there.

    A run's spans, when it stopped before the time the feasibility check covered (a
    shorter duration, a failed run).
    """
    return [[float(a), min(float(b), end)] for a, b in spans if float(a) <= end]


def _back_at(
    times: NDArray[np.float64],
    inside: NDArray[np.bool_],
    start: float,
    stop: float,
    hold: float,
    last: bool,
) -> float | None:
    """First sample time from ``start`` on from which ``inside`` holds ``hold`` s, or to ``stop``.

    ``stop`` is the next span's start (excluded) or, when ``last``, the run's end (included).
    """
    before = times <= stop + 1e-9 if last else times < stop - 1e-9
    idx = np.flatnonzero((times >= start - 1e-9) & before)
    for k in idx:
        seg = idx[(times[idx] >= times[k]) & (times[idx] <= times[k] + hold + 1e-9)]
        if inside[seg].all():
            return round(float(times[k]), 9)
    return None


def _judged(
    back: float | None,
    end: float,
    stop: float,
    run_end: float,
    last: bool,
    within: float,
    hold: float,
) -> bool | None:
    """Whether a span ending at ``end`` recovered: ``None`` where the run cannot tell."""
    if back is not None and back - end <= within + 1e-9:
        # back in time; at the run's end it must also have held there for ``hold`` s
        return None if last and back + hold > run_end + 1e-9 else True
    if back is None and stop - end < within - 1e-9:
        return None  # the next span, or the run's end, comes too soon to tell
    return False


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
        spans: The warned spans ``(start, end)`` (s), merged and in order of time.
        within: Longest time (s) after a span's end to be back.
        hold: How long (s) the errors must stay inside to count as back.

    Returns:
        One entry per span: ``span`` ``[start, end]``, ``back_at`` (s, or ``None`` when the
        errors do not come back before the next span or the run's end), ``after`` (s after
        the span's end, or ``None``) and ``recovered`` (``True``, ``False``, or ``None`` where
        the run cannot tell; see the module notes).
    """
    t = np.asarray(times, dtype=float)
    e = np.asarray(errors, dtype=float)
    inside = np.all(np.abs(e) < np.asarray(thresholds, dtype=float)[None, :], axis=1)
    out: list[dict[str, Any]] = []
    ordered = [(float(a), float(b)) for a, b in spans]
    for i, (a, b) in enumerate(ordered):
        entry: dict[str, Any] = {"span": [a, b], "back_at": None, "after": None}
        if len(t) == 0 or b >= t[-1] - 1e-9:
            entry["recovered"] = None
            out.append(entry)
            continue
        last = i + 1 == len(ordered) or ordered[i + 1][0] > t[-1]
        stop = float(t[-1]) if last else ordered[i + 1][0]
        back = _back_at(t, inside, b, stop, hold, last)
        if back is not None:
            entry["back_at"] = back
            entry["after"] = round(max(back - b, 0.0), 9)  # back >= b to the sample
        entry["recovered"] = _judged(back, b, stop, float(t[-1]), last, within, hold)
        out.append(entry)
    return out


def recovery_summary(entries: list[dict[str, Any]]) -> dict[str, Any]:
    """``metrics.json``'s ``recovery`` entry: the spans, and whether every judged one recovered.

    ``recovered`` is ``None`` when no span could be judged.
    """
    judged = [x["recovered"] for x in entries if x["recovered"] is not None]
    return {
        "within_s": RECOVERY_WITHIN,
        "spans": entries,
        "recovered": all(judged) if judged else None,
        "worst_after": max((x["after"] for x in entries if x["after"] is not None), default=None),
    }
