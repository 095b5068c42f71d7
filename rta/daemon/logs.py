"""The daemon's JSON-lines log of interventions: one line per filtered setpoint that changed.

Each line holds the vehicle time, the status, the infeasible and violated flags,
``u_des`` and ``u`` (``[A_T, P, Q]``, m/s^2 and rad/s), the solver time, ``R*`` and
the binding barriers with their ``h``. Lines are flushed as written, so a killed
daemon leaves a complete log up to its last step.
"""

import json
from pathlib import Path

from rta.filter.safety_filter import FilterResult

__all__ = ["InterventionLog"]


class InterventionLog:
    """Append interventions to ``path`` as JSON lines."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._file = self.path.open("a", encoding="utf-8")
        self.lines = 0

    def write(self, time_boot_ms: int, result: FilterResult) -> None:
        """One intervention."""
        record = {
            "t_s": time_boot_ms / 1000.0,
            "status": result.status,
            "infeasible": result.infeasible,
            "violated": result.violated,
            "u_des": [round(float(v), 6) for v in result.u_des],
            "u": [round(float(v), 6) for v in result.u],
            "solve_time_us": round(result.solve_time_s * 1e6, 1),
            "yaw_rate_ref_radps": result.yaw_rate_ref_radps,
            "active": [{"name": r.name, "h": float(r.h)} for r in result.active_rows],
            "dropped_objects": result.dropped,
        }
        self._file.write(json.dumps(record) + "\n")
        self._file.flush()
        self.lines += 1

    def close(self) -> None:
        """Close the file."""
        self._file.close()
