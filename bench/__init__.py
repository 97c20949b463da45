"""Benchmarks and sweeps for the planner: not part of the planner.

- :mod:`bench.ortools_ref`: the OR-Tools min-max routing yardstick (optional
  ``bench`` extra; the planner never imports it).
- :mod:`bench.cells`: one grid cell (scenario x method x seed) -> one result row.
- :mod:`bench.sweep`: runs a grid serially or on Dask, journals finished cells
  to JSONL as they arrive, resumes an interrupted sweep.
- :mod:`bench.paper`: the paper's Sec. VII grids (Figs. 10, 11, 13, Table 3).
- :mod:`bench.scale`: 500 .. 10 000 targets, time and peak memory per phase.
- :mod:`bench.report`: CSV, PNG plots and ``docs/benchmarks.md``.
- :mod:`bench.files`: outputs replaced whole (temp file, rename).
- :mod:`bench.cli`: the command line, ``python -m bench WHAT`` (``paper``,
  ``acceptance``, ``scale``, ``report``, ``sweep``); ``gcs bench WHAT`` is
  the same command.

Unlike the planner, this package reads clocks and writes files. It imports
the planner and never ``gcs`` or ``sitl`` (import-linter contracts).
"""
