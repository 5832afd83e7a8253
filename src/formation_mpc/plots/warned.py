"""The feasibility check's warned spans on a run's time panels.

Where the check finds that a slot needs more than a robot can do
(:attr:`~formation_mpc.results.record.SimResult.warned_spans`), no controller holds the
formation, and the run is judged on how soon it is back afterwards
(:mod:`formation_mpc.results.recovery`). Each span is shaded behind the data on every time
panel, so errors and commands there read as what they are; the shared legend names the
shading once.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from types import MappingProxyType
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from matplotlib.axes import Axes

__all__ = ["WARNED", "WARNED_LABEL", "draw_warned_spans"]

#: How a warned span is shaded (behind grid and data).
WARNED: Mapping[str, Any] = MappingProxyType(
    {"facecolor": "#EE7733", "alpha": 0.13, "edgecolor": "none", "zorder": 0.2}
)
#: Its entry in the shared legend.
WARNED_LABEL = "feasibility check: slots out of reach"


def draw_warned_spans(axes: Sequence[Axes], spans: Sequence[Sequence[float]]) -> None:
    """Shade each span ``[start, end]`` (s) on every panel of ``axes``.

    A span of a single sample (start = end) is widened to a visible sliver of the axis.
    """
    for span in spans:
        a, b = float(span[0]), float(span[1])
        for ax in axes:
            lo, hi = ax.get_xlim()
            ax.axvspan(a, max(b, a + 0.002 * (hi - lo)), gid="warned", **WARNED)
