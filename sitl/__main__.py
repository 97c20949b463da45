"""``python -m sitl``: placeholder until the simulator lands."""

raise SystemExit("sitl: not built yet")
