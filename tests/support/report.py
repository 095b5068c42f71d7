"""Observations of a reliability run, kept for ``docs/reliability.md`` when asked.

With ``RTA_RELIABILITY_REPORT=DIR`` in the environment, :func:`record` writes each
case's numbers to ``DIR/<case>.json``; without it, it does nothing.
"""

import json
import os
from pathlib import Path

__all__ = ["record"]


def record(case: str, data: dict) -> None:
    """Write ``data`` as ``<case>.json`` into ``$RTA_RELIABILITY_REPORT`` (if set)."""
    folder = os.environ.get("RTA_RELIABILITY_REPORT")
    if not folder:
        return
    path = Path(folder)
    path.mkdir(parents=True, exist_ok=True)
    (path / f"{case}.json").write_text(json.dumps(data, indent=2, default=str) + "\n")
