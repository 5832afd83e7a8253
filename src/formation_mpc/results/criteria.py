"""The criteria a run is judged by: settling thresholds and how long they must hold."""

from __future__ import annotations

__all__ = ["RECOVERY_WITHIN", "SETTLE_HOLD", "SETTLING_RULE", "THRESHOLDS", "WARNED_MERGE"]

#: Settling thresholds: |l~| < 0.02 m, |psi~| < 0.05 rad.
THRESHOLDS = (0.02, 0.05)

#: How long (s) the errors must have stayed inside the thresholds to count as settled (half
#: the run, for a run shorter than twice this).
SETTLE_HOLD = 10.0

#: Where the feasibility check warns, how soon (s) after each warned span the formation must
#: be back inside the thresholds (:mod:`formation_mpc.results.recovery`).
RECOVERY_WITHIN = 15.0

#: Warned spans less than this apart (s) are judged as one (a gap of a few samples between
#: two robots' spans is no time to recover in).
WARNED_MERGE = 1.0

#: The one definition of settling, as the tables state it.
SETTLING_RULE = (
    f"Settling time: the first instant after which every formation error stays below "
    f"{THRESHOLDS[0]} m / {THRESHOLDS[1]} rad to the end of the run, for at least "
    f"{SETTLE_HOLD:g} s (half the run, if it is shorter than {2 * SETTLE_HOLD:g} s)."
)
