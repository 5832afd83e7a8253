"""formation-mpc: leader-following formation control of unicycle robots by MPC."""

from __future__ import annotations

__version__ = "0.1.0"
