"""Ground-truth metrics of one flight and the result file (DESIGN.md section 8).

The recorder is fed once per physics step (distances, path deviation) and once
per setpoint (inputs); it never trusts the RTA's own view. ``separation`` is the
centre distance for spheres; for cylinders it is the clearance plus the two radii,
so ``clearance = separation - (r_obs + r_uav)`` holds for every object.
"""

import json
import math
import os
from pathlib import Path

import numpy as np

from fixedwing.errors import ConfigError

__all__ = ["FlightRecorder", "check_distinct_paths", "check_output_path", "write_result"]

_INTERVENTION_TOL = 1e-6


class FlightRecorder:
    """Accumulates the metrics of one flight.

    Parameters
    ----------
    names : list of str
        Object names, in the order of the clearance vectors.
    radii_m : numpy.ndarray, shape (K,)
        True object radii (m).
    own_radius_m : float
        Own aircraft's radius (m).
    input_span : numpy.ndarray, shape (3,)
        Width of the input box, to judge when ``u`` differs from ``u_des``.
    """

    def __init__(
        self, names: list[str], radii_m: np.ndarray, own_radius_m: float, input_span: np.ndarray
    ) -> None:
        self.names = names
        self.pads_m = np.asarray(radii_m, dtype=float) + own_radius_m
        self.min_clearance_m = np.full(len(names), np.inf)
        self.input_span = np.maximum(np.asarray(input_span, dtype=float), 1e-12)
        self.max_deviation_m = 0.0
        self.deviation_sq_integral = 0.0
        self.time_s = 0.0
        self.control_effort = 0.0
        self.intervention_s = 0.0
        self.first_intervention_s: float | None = None
        self.infeasible_steps = 0
        self.rta_missed_steps = 0
        self.failsafe_events = 0
        self.setpoints = 0

    def distances(self, clearances_m: np.ndarray, deviation_m: float) -> None:
        """Keep the smallest clearances and the largest path deviation (m) of one state.

        Called for the state at t = 0 (the smallest distance may be the first one) and,
        through :meth:`physics_step`, after every step.
        """
        if len(clearances_m):
            np.minimum(self.min_clearance_m, clearances_m, out=self.min_clearance_m)
        self.max_deviation_m = max(self.max_deviation_m, deviation_m)

    def physics_step(
        self, t_s: float, dt_s: float, clearances_m: np.ndarray, deviation_m: float
    ) -> None:
        """Record the state after one physics step ending at ``t_s``."""
        self.distances(clearances_m, deviation_m)
        self.deviation_sq_integral += deviation_m * deviation_m * dt_s
        self.time_s = t_s

    def setpoint(self, t_s: float, period_s: float, u: np.ndarray, u_des: np.ndarray) -> None:
        """Record the command applied for one setpoint period starting at ``t_s``."""
        self.setpoints += 1
        difference = np.asarray(u, dtype=float) - np.asarray(u_des, dtype=float)
        self.control_effort += float(difference @ difference) * period_s
        if np.any(np.abs(difference) > _INTERVENTION_TOL * self.input_span):
            self.intervention_s += period_s
            if self.first_intervention_s is None:
                self.first_intervention_s = t_s

    def result(self, scenario: str, filter_name: str) -> dict:
        """The result document (DESIGN.md section 8, plus ``first_intervention_s``)."""
        clearance = self.min_clearance_m
        separation = clearance + self.pads_m
        per_object = {
            name: {
                "min_separation_m": _finite(separation[i]),
                "min_clearance_m": _finite(clearance[i]),
                "collision": bool(clearance[i] < 0.0),
            }
            for i, name in enumerate(self.names)
        }
        any_objects = bool(len(self.names))
        return {
            "scenario": scenario,
            "filter": filter_name,
            "duration_s": round(self.time_s, 9),
            "collision": bool(any_objects and np.min(clearance) < 0.0),
            "min_separation_m": _finite(np.min(separation)) if any_objects else None,
            "min_clearance_m": _finite(np.min(clearance)) if any_objects else None,
            "per_object": per_object,
            "max_path_deviation_m": self.max_deviation_m,
            "rms_path_deviation_m": math.sqrt(self.deviation_sq_integral / self.time_s)
            if self.time_s > 0
            else 0.0,
            "control_effort": self.control_effort,
            "intervention_s": round(self.intervention_s, 9),
            "first_intervention_s": None
            if self.first_intervention_s is None
            else round(self.first_intervention_s, 9),
            "infeasible_steps": self.infeasible_steps,
            "rta_missed_steps": self.rta_missed_steps,
            "failsafe_events": self.failsafe_events,
            "setpoints": self.setpoints,
        }


def _finite(value: float) -> float | None:
    value = float(value)
    return value if math.isfinite(value) else None


def check_output_path(path: str | Path, option: str) -> None:
    """Raise :class:`ConfigError` if no file can be written at ``path`` (given as ``option``).

    Checked before the flight, so that a run does not fly to the end to find it cannot
    write what it was asked for. Missing folders are made here. A symbolic link is
    followed: the file it points to is written. Anything else that is not a regular
    file (a device, a pipe, a socket) is refused: :func:`write_result` writes a new
    file beside the old one and renames it over it, which would replace the device
    itself. In the folder, the file written first (``P.tmp``) is created and removed.
    """
    if not str(path):
        raise ConfigError(f"{option}: expected a file name, found an empty one")
    target = _target(path)
    if target.is_symlink():  # still a link once followed: a loop of links
        raise ConfigError(f"{option} {path}: a loop of symbolic links, not a file")
    if target.is_dir():
        raise ConfigError(f"{option} {path}: is a directory, expected a file name")
    if target.exists() and not target.is_file():
        raise ConfigError(
            f"{option} {path}: not a regular file (a device, a pipe or a socket); "
            "results are written as files"
        )
    existing = next((folder for folder in target.parents if folder.exists()), Path("/"))
    if not existing.is_dir():
        raise ConfigError(f"{option} {path}: {existing} is a file, not a folder")
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ConfigError(
            f"{option} {path}: cannot make the folder {target.parent}: {exc.strerror or exc}"
        ) from exc
    tmp = target.with_suffix(target.suffix + ".tmp")
    existed = tmp.exists()
    try:
        with tmp.open("a"):
            pass
    except OSError as exc:
        raise ConfigError(f"{option} {path}: cannot write there: {exc.strerror or exc}") from exc
    if not existed:
        tmp.unlink(missing_ok=True)


def check_distinct_paths(paths: dict[str, str | Path | None]) -> None:
    """Raise :class:`ConfigError` if two of the named files are one (``--result`` = ``--plot``).

    ``paths`` maps an option to its file, ``None`` for an option not given; the input
    files belong in it too, so that a result cannot overwrite the mission it flew.
    """
    seen: dict[Path, str] = {}
    for option, path in paths.items():
        if path is None or not str(path):
            continue
        target = _target(path)
        if target in seen:
            raise ConfigError(
                f"{option} {path}: the same file as {seen[target]}; each needs its own"
            )
        seen[target] = option


def _target(path: str | Path) -> Path:
    """The file a path names, symbolic links followed (absolute)."""
    return Path(os.path.realpath(path))


def write_result(result: dict, path: str | Path) -> None:
    """Write the result as JSON (atomically: a reader never sees half a file).

    A symbolic link is followed, and the file it points to replaced.
    """
    target = _target(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    tmp = target.with_suffix(target.suffix + ".tmp")
    tmp.write_text(json.dumps(result, indent=2) + "\n", encoding="utf-8")
    tmp.replace(target)
