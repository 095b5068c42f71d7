"""One simulated flight: plant, nominal controller, world and metrics, stepped together.

Used by the MAVLink autopilot and, in one process, by ``rta sim``, so both fly the
same physics. Setpoints are held for one control period (``sim.telemetry_hz``), a
whole number of physics steps of ``sim.dt_s``.
"""

from pathlib import Path

import numpy as np

from fixedwing.mission import Mission
from fixedwing.path import WaypointPath
from sim_autopilot.controller import NominalCommand, VelocityTracker
from sim_autopilot.metrics import FlightRecorder
from sim_autopilot.plant import Plant
from sim_autopilot.world import World

__all__ = ["Flight"]


class Flight:
    """A flight from t = 0 to ``sim.duration_s``.

    Parameters
    ----------
    mission : Mission
        The mission file.
    keep_trace : bool
        Record the flight at every setpoint for :meth:`trace` (plots, analysis).
        Off, memory stays flat however long the flight: with hundreds of traffic
        aircraft the trace grows by megabytes a minute.
    """

    def __init__(self, mission: Mission, keep_trace: bool = True) -> None:
        self.mission = mission
        self.dt_s = mission.sim.dt_s
        self.period_steps = mission.sim.control_period_steps
        self.total_steps = round(mission.sim.duration_s / self.dt_s)
        self.plant = Plant(mission.vehicle)
        self.path = WaypointPath(
            np.array(mission.mission.waypoints_ned_m), mission.mission.speed_mps
        )
        self.controller = VelocityTracker(self.path, mission.vehicle.limits)
        self.world = World(mission)
        self.recorder = FlightRecorder(
            self.world.names,
            self.world.radii_m,
            mission.vehicle.radius_m,
            self.plant.u_max - self.plant.u_min,
        )
        start = self.plant.x[0:3]
        self.recorder.distances(self.world.clearances_m(0.0, start), self.path.distance_m(start))
        self.step_index = 0
        #: Where the boot clock stood at t = 0 (ms): the mock autopilot's clock runs while
        #: it waits for the RTA before take-off, as a real autopilot's does.
        self.boot_offset_ms = 0
        self.keep_trace = keep_trace
        self._trace: dict[str, list] = {k: [] for k in ("t_s", "x", "u", "u_des", "traffic_ned_m")}

    @property
    def t_s(self) -> float:
        """Simulated time (s)."""
        return self.step_index * self.dt_s

    @property
    def time_boot_ms(self) -> int:
        """The boot clock as MAVLink's ``time_boot_ms``: simulated time after the offset."""
        return self.boot_offset_ms + round(self.step_index * self.dt_s * 1000.0)

    @property
    def boot_time_s(self) -> float:
        """The boot clock (s): what the ``time_boot_ms`` of a message is compared with."""
        return self.boot_offset_ms / 1000.0 + self.t_s

    @property
    def done(self) -> bool:
        """The flight has reached ``sim.duration_s``."""
        return self.step_index >= self.total_steps

    @property
    def x(self) -> np.ndarray:
        """Own state ``[n, e, d, phi, theta, psi, V]``."""
        return self.plant.x

    def nominal(self) -> NominalCommand:
        """The nominal controller's setpoint at the current instant."""
        return self.controller.command(self.t_s, self.plant.x)

    def fly(self, u: np.ndarray, nominal: NominalCommand) -> np.ndarray:
        """Apply ``u`` for one control period; returns the input actually applied.

        ``u`` and the nominal command are both limited as the autopilot limits
        them before the effort and intervention metrics compare them.
        """
        applied = self.plant.limit(u)
        desired = self.plant.limit(nominal.u)
        steps = min(self.period_steps, self.total_steps - self.step_index)
        self.recorder.setpoint(self.t_s, steps * self.dt_s, applied, desired)
        if self.keep_trace:
            self._record_trace(applied, desired)
        for _ in range(steps):
            self.plant.step(applied, self.dt_s)
            self.step_index += 1
            t = self.t_s
            position = self.plant.x[0:3]
            self.recorder.physics_step(
                t, self.dt_s, self.world.clearances_m(t, position), self.path.distance_m(position)
            )
        return applied

    def result(self, filter_name: str) -> dict:
        """The result document of the flight so far; ``completed`` says if it is all of it.

        A flight stopped early (the autopilot's SIGINT or SIGTERM) still writes its
        result, with ``duration_s`` the time flown and ``completed`` false.
        """
        result = self.recorder.result(self.mission.name, filter_name)
        result["completed"] = self.done
        return result

    def _record_trace(self, applied: np.ndarray, desired: np.ndarray) -> None:
        self._trace["t_s"].append(self.t_s)
        self._trace["x"].append(self.plant.x.copy())
        self._trace["u"].append(applied)
        self._trace["u_des"].append(desired)
        self._trace["traffic_ned_m"].append(self.world.traffic_state(self.t_s)[1])

    def trace(self) -> dict[str, np.ndarray]:
        """The flight at every setpoint: times, states, inputs, traffic positions.

        Empty unless the flight was made with ``keep_trace=True``.
        """
        n_traffic = len(self.world.traffic)
        samples = len(self._trace["t_s"])
        return {
            "t_s": np.array(self._trace["t_s"]),
            "x": np.array(self._trace["x"]).reshape(-1, 7),
            "u": np.array(self._trace["u"]).reshape(-1, 3),
            "u_des": np.array(self._trace["u_des"]).reshape(-1, 3),
            "traffic_ned_m": np.array(self._trace["traffic_ned_m"]).reshape(samples, n_traffic, 3),
        }

    def save_trace(self, path: str | Path) -> None:
        """Write :meth:`trace` as a NumPy ``.npz`` archive."""
        np.savez_compressed(path, **self.trace())
