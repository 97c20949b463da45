"""``gcs bench paper|acceptance|scale|sweep|report``: the ``bench`` package's command line.

The command is :mod:`bench.cli` (also ``python -m bench``); this module only
adds its parser to ``gcs``, importing it when ``gcs`` builds its parser. The
dependency runs one way: ``gcs`` may import ``bench`` here and nowhere else,
``bench`` never imports ``gcs`` (import-linter contracts in pyproject.toml).
``bench.cli`` reports its own errors, so ``gcs bench`` and ``python -m bench``
exit alike: 0 success, 1 the run failed, 2 bad usage.
"""

from __future__ import annotations

from typing import Any

__all__ = ["register"]


def register(sub: Any) -> None:
    from bench.cli import register as register_bench

    register_bench(sub)
