"""``python -m sitl``: see :mod:`sitl.cli`."""

from sitl.cli import main

raise SystemExit(main())
