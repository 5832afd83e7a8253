"""``python -m formation_mpc``: the command line (see :mod:`formation_mpc.cli`)."""

from formation_mpc._entry import main

raise SystemExit(main())
