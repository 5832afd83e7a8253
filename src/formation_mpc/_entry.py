"""The ``formation-mpc`` program: the command line, with a Ctrl-C during its start handled.

Loading the command line imports CasADi, SciPy and the rest, which takes about a second; an
interrupt then used to end in a traceback. It now ends as an interrupted command does
before its first step (exit 130, nothing written).
"""

from __future__ import annotations

import sys

#: What a Ctrl-C before the command has started says.
STARTUP_INTERRUPTED = "interrupted: stopped while starting up; nothing written"


def main() -> int:
    """Load :mod:`formation_mpc.cli` and run it; 130 if interrupted while loading."""
    try:
        from formation_mpc.cli import main as cli_main
    except KeyboardInterrupt:
        print(STARTUP_INTERRUPTED, file=sys.stderr)
        return 130
    try:
        return cli_main()
    except KeyboardInterrupt:  # a third signal, past the command's own handling
        print("interrupted", file=sys.stderr)
        return 130
