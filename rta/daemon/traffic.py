"""The traffic table: ADS-B reports turned into predicted local tracks.

Each accepted ADSB_VEHICLE becomes (or refreshes) one track per ICAO address:
position from lat/lon/altitude (WGS-84, the autopilot's NED origin), velocity from
heading, horizontal and vertical speed (vertical positive up on the wire, so
``v_d = -ver_velocity``), stamped with the vehicle time at which it was received
minus its ``tslc`` (time since last contact). Tracks are predicted to any instant
with constant velocity and dropped after ``rta.track_timeout_s`` without a report.

Reports of the own aircraft (``vehicle.icao``: an ADS-B receiver hears the aircraft's
own transponder) are counted as ``own_aircraft`` and not kept: that track would sit
inside the aircraft's own collision sphere. Rejected and counted by reason: reports
without valid coordinates or altitude, NaN-free but impossible positions (latitude
beyond 90 deg, altitude outside [-1 km, 50 km]), a report from the far past, and a new
track when the table is full and the newcomer is farther away than every track held
(a flood of far-away addresses cannot push out a nearby intruder). Reports without
valid heading or speed are kept as tracks with zero velocity in that plane (horizontally,
from the second report on, the displacement since the track's previous report:
``velocity_from_track``) and counted as ``no_velocity`` (horizontal) or
``no_vertical_velocity`` (neither the vertical nor the horizontal velocity flag: PX4's one
flag covers both, see :meth:`TrafficTable._velocity_of`); so are reports whose
heading or speed is impossible (heading >= 360 deg, speeds faster than any aircraft),
counted as ``heading_out_of_range``, ``speed_out_of_range`` or
``vertical_speed_out_of_range``: their position is still good.

A report whose ``altitude_type`` is not geometric (GNSS) is a barometric (QNH) altitude,
which can differ from the geometric one by tens of metres (about 8 m per hPa of error in
the pressure reference, plus the temperature's departure from the standard atmosphere);
nothing on the link gives the correction, so it is used as it is and counted as
``pressure_altitude``.

Two aircraft may report one address (a transponder left at its factory address, or
a forged report): a report further from the address's track than any aircraft could
have gone since (:meth:`TrafficTable._fits`: 1 km of report error, 5 g of manoeuvre,
and the fastest speed in a plane whose velocity the track lacks) is not taken as that
aircraft moving. It becomes the address's second position (key with
:data:`SECOND_POSITION` set, named ``icao-A1B2C3-2``), counted as ``two_positions``;
each later report refreshes whichever of the two it fits. A report that fits neither
replaces the one of the two farther from the aircraft, or is refused as
``third_position`` if it is the farthest itself: the nearest positions are the ones
that can be dangerous. Before, the last report won, and a far report after each true
one kept a real intruder out of the filter.

Storage is a fixed set of NumPy arrays of ``rta.max_tracks`` rows, so memory is
bounded. The live tracks are kept in the first rows (a track that goes is replaced
by the last one), so a snapshot and the expiry work on the tracks held, not on the
table's capacity, and prediction is vectorised over them.
"""

import logging
import math
from collections import Counter

import numpy as np
from pymavlink.dialects.v20 import common as mavlink2

from fixedwing.geodesy import GeodeticOrigin
from fixedwing.plausible import (
    ADSB_ALTITUDE_RANGE_M,
    ADSB_MAX_HORIZONTAL_MPS,
    ADSB_MAX_VERTICAL_MPS,
)
from rta.filter.nearby import SECOND_POSITION, TrafficSnapshot, track_name

__all__ = ["TrafficTable", "lacking"]

log = logging.getLogger("rta.daemon")

#: Largest position error of one report (m): beyond it plus manoeuvres, another aircraft.
_REPORT_ERROR_M = 1000.0
#: Largest acceleration of a tracked aircraft away from its reported velocity (m/s^2).
_MAX_ACCELERATION_MPS2 = 50.0

#: Shortest time between two reports of a track for a velocity from their positions (s).
_MIN_BASELINE_S = 0.5

_NEEDED = mavlink2.ADSB_FLAGS_VALID_COORDS | mavlink2.ADSB_FLAGS_VALID_ALTITUDE
_HORIZONTAL = mavlink2.ADSB_FLAGS_VALID_HEADING | mavlink2.ADSB_FLAGS_VALID_VELOCITY


def lacking(flags: int) -> str:
    """What a report refused as ``invalid_flags`` lacks, in words: ``"no altitude"``.

    For the operator: without its altitude (or its position) the aircraft is not avoided
    at all, and ``invalid_flags`` did not say which.
    """
    missing = [
        name
        for flag, name in (
            (mavlink2.ADSB_FLAGS_VALID_COORDS, "position"),
            (mavlink2.ADSB_FLAGS_VALID_ALTITUDE, "altitude"),
        )
        if not flags & flag
    ]
    return "no " + " or ".join(missing)


class TrafficTable:
    """Bounded table of ADS-B tracks in the local NED frame.

    Parameters
    ----------
    max_tracks : int
        Capacity (``rta.max_tracks``).
    timeout_s : float
        Drop a track not heard for this long (vehicle clock).
    own_icao : int or None
        The own aircraft's ICAO address (``vehicle.icao``), whose reports are refused.
    """

    def __init__(self, max_tracks: int, timeout_s: float, own_icao: int | None = None) -> None:
        self.max_tracks = max_tracks
        self.timeout_s = timeout_s
        self.own_icao = own_icao
        self.origin: GeodeticOrigin | None = None
        self.rejected: Counter[str] = Counter()
        self.accepted = 0
        self.peak = 0
        self.degraded: Counter[str] = Counter()
        # rows [0, len(self)) hold the live tracks; _rows maps an ICAO address to its row
        self._icao = np.zeros(max_tracks, dtype=np.int64)
        self._position = np.zeros((max_tracks, 3))
        self._velocity = np.zeros((max_tracks, 3))
        self._stamp = np.zeros(max_tracks)
        # how fast (m/s) a track may move beyond its velocity: the planes it lacks
        self._unknown_speed = np.zeros(max_tracks)
        self._rows: dict[int, int] = {}

    def __len__(self) -> int:
        return len(self._rows)

    def set_origin(self, origin: GeodeticOrigin | None) -> None:
        """Use a (new) NED origin; the tracks held are carried into its frame.

        An estimator that moves its origin in flight does not move the traffic: each
        track's position goes to the new frame through its geodetic coordinates, so
        the filter keeps protecting against it until its next report (dropping them
        left a known intruder out of the filter for up to a report period). Velocities
        keep their north-east-down components, as every report's are taken (relative
        to north where the aircraft is). None: no frame (an autopilot restarted, and
        with it the clock the tracks are stamped on): the tracks are dropped, and
        reports are refused as ``no_origin`` until the next origin.
        """
        if origin is None:
            self.clear()
        elif self.origin is not None and origin != self.origin:
            for row in range(len(self._rows)):
                geodetic = self.origin.to_geodetic(self._position[row])
                self._position[row] = origin.to_ned(*geodetic)
        self.origin = origin

    def clear(self) -> None:
        """Forget every track."""
        self._rows.clear()

    def offer(
        self, msg: mavlink2.MAVLink_message, t_s: float, own_position_ned_m: np.ndarray | None
    ) -> str | None:
        """Take one ADSB_VEHICLE received at vehicle time ``t_s``; returns the rejection reason.

        ``t_s`` is not finite before the autopilot's first time-stamped message: the
        report is refused as ``no_clock`` (a stamp of minus infinity made the address's
        next report a third position and the track expire at once).
        """
        reason = self._check(msg)
        if reason is None and self.origin is None:
            reason = "no_origin"
        if reason is None and not math.isfinite(t_s):
            reason = "no_clock"  # nothing to stamp it with: no time-stamped message yet
        if reason is not None:
            self.rejected[reason] += 1
            return reason
        stamp = t_s - float(msg.tslc)
        if stamp < t_s - self.timeout_s:
            self.rejected["too_old"] += 1
            return "too_old"
        position = self.origin.to_ned(msg.lat / 1e7, msg.lon / 1e7, msg.altitude / 1000.0)
        velocity, unknown_speed, no_horizontal = self._velocity_of(msg)
        if msg.altitude_type != mavlink2.ADSB_ALTITUDE_TYPE_GEOMETRIC:
            self.degraded["pressure_altitude"] += 1
        key = self._key_of(msg.ICAO_address, position, stamp, own_position_ned_m)
        if key is None:
            self.rejected["third_position"] += 1
            return "third_position"
        row = self._rows.get(key)
        if row is None:
            row = self._new_row(position, own_position_ned_m, t_s)
            if row is None:
                self.rejected["table_full"] += 1
                return "table_full"
            self._rows[key] = row
            self._icao[row] = key
            self.peak = max(self.peak, len(self._rows))
            if key & SECOND_POSITION:
                self.degraded["two_positions"] += 1
            log.debug("new ADS-B track %s (%d tracks)", track_name(key), len(self._rows))
        elif no_horizontal:
            self._horizontal_from_track(row, position, stamp, velocity)
        self._position[row] = position
        self._velocity[row] = velocity
        self._stamp[row] = stamp
        self._unknown_speed[row] = unknown_speed
        self.accepted += 1
        return None

    def _key_of(
        self, icao: int, position: np.ndarray, stamp: float, own_position: np.ndarray | None
    ) -> int | None:
        """The track a report of ``icao`` at ``position`` (m, NED) and ``stamp`` is for.

        The address's first or second position if the report fits it, else a new one;
        with both held, the one farther from ``own_position`` (the older one if that
        is unknown), or None when the report itself is the farthest (module docstring).
        """
        second_key = icao | SECOND_POSITION
        first, second = self._rows.get(icao), self._rows.get(second_key)
        if first is not None and self._fits(first, position, stamp):
            return icao
        if second is not None and self._fits(second, position, stamp):
            return second_key
        if first is None:
            return icao
        if second is None:
            return second_key
        if own_position is None:  # replace the older position
            return icao if self._stamp[first] <= self._stamp[second] else second_key
        own = own_position.tolist()
        first_m, second_m = (math.dist(self._position[r].tolist(), own) for r in (first, second))
        if math.dist(position.tolist(), own) >= max(first_m, second_m):
            return None
        return icao if first_m >= second_m else second_key

    def _fits(self, row: int, position: np.ndarray, stamp: float) -> bool:
        """Whether a report at ``position`` and ``stamp`` can be the track of ``row``.

        On floats: this runs for every report of a held address.
        """
        dt = stamp - float(self._stamp[row])
        held = zip(self._position[row].tolist(), self._velocity[row].tolist(), strict=True)
        predicted = [p + dt * v for p, v in held]
        unknown = float(self._unknown_speed[row]) * abs(dt)
        allowed = _REPORT_ERROR_M + unknown + 0.5 * _MAX_ACCELERATION_MPS2 * dt * dt
        return math.dist(position.tolist(), predicted) <= allowed

    def _check(self, msg: mavlink2.MAVLink_message) -> str | None:
        if msg.flags & _NEEDED != _NEEDED:
            return "invalid_flags"
        if msg.ICAO_address > 0xFFFFFF:
            return "bad_icao"
        if msg.ICAO_address == self.own_icao:
            return "own_aircraft"
        if abs(msg.lat) > 900_000_000 or abs(msg.lon) > 1_800_000_000:
            return "lat_lon_out_of_range"
        altitude = msg.altitude / 1000.0
        if not ADSB_ALTITUDE_RANGE_M[0] <= altitude <= ADSB_ALTITUDE_RANGE_M[1]:
            return "altitude_out_of_range"
        return None

    def _horizontal_from_track(
        self, row: int, position: np.ndarray, stamp: float, velocity: np.ndarray
    ) -> None:
        """Fill ``velocity``'s north and east (m/s) from the track's last report, if usable.

        A report without a horizontal velocity used to leave the track standing still
        between reports, and an intruder whose receiver gave positions only came
        within 26.7 m of the 30 m radius (a PX4-like client's audit). The displacement
        since the track's previous report, at least :data:`_MIN_BASELINE_S` earlier and
        within the time-out, gives it (ADS-B positions are precise to metres: at 1 s,
        to metres per second); counted as ``velocity_from_track``. The vertical speed is
        not estimated so: barometric altitudes come in 25 ft steps, 7.6 m/s at 1 s.
        """
        dt = stamp - float(self._stamp[row])
        if not _MIN_BASELINE_S <= dt <= self.timeout_s:
            return
        north, east = ((position[:2] - self._position[row, :2]) / dt).tolist()
        if math.hypot(north, east) > ADSB_MAX_HORIZONTAL_MPS:
            return  # a jump no aircraft makes: better standing still than flung
        velocity[0], velocity[1] = north, east
        self.degraded["velocity_from_track"] += 1

    def _velocity_of(self, msg: mavlink2.MAVLink_message) -> tuple[np.ndarray, float, bool]:
        """The report's NED velocity, how fast it may be wrong (m/s), no horizontal velocity.

        The velocity is zero in a plane the report gives none for, or an impossible one
        (a heading of 360 deg or more, a speed faster than any aircraft: a receiver's
        "unknown" value); the speed beyond it is the fastest speed in those planes (0
        when the report gives both). The position of such a report is still good:
        refusing it whole left a real intruder out of the filter. The third value says
        the horizontal velocity is missing or impossible
        (:meth:`_horizontal_from_track` may give one).

        The vertical speed counts as given when either ``VERTICAL_VELOCITY_VALID`` or
        ``VALID_VELOCITY`` is set. PX4 has one velocity flag for both planes and never
        sets the vertical one; taking its climb as 0 put an intruder climbing through the
        aircraft's altitude at 0.09 m (a PX4-like client's audit). Taken without its own
        flag, it is counted as ``vertical_velocity_unflagged``, and the test that tells
        two aircraft apart still allows any climb for it.
        """
        velocity = np.zeros(3)
        unknown_speed = 0.0
        speed = msg.hor_velocity / 100.0
        problem = None
        if msg.flags & _HORIZONTAL != _HORIZONTAL:
            problem = "no_velocity"
        elif msg.heading >= 36000:
            problem = "heading_out_of_range"
        elif speed > ADSB_MAX_HORIZONTAL_MPS:
            problem = "speed_out_of_range"
        no_horizontal = problem is not None
        if problem is None:
            heading = math.radians(msg.heading / 100.0)
            velocity[0] = speed * math.cos(heading)
            velocity[1] = speed * math.sin(heading)
        else:
            self.degraded[problem] += 1
            unknown_speed += ADSB_MAX_HORIZONTAL_MPS
        climb = msg.ver_velocity / 100.0
        problem = None
        flagged = bool(msg.flags & mavlink2.ADSB_FLAGS_VERTICAL_VELOCITY_VALID)
        if not flagged and not msg.flags & mavlink2.ADSB_FLAGS_VALID_VELOCITY:
            problem = "no_vertical_velocity"
        elif abs(climb) > ADSB_MAX_VERTICAL_MPS:
            problem = "vertical_speed_out_of_range"
        if problem is None:
            velocity[2] = -climb
        else:
            self.degraded[problem] += 1
        if not flagged and problem is None:
            # PX4's one velocity flag covers both planes (it never sets the vertical one)
            self.degraded["vertical_velocity_unflagged"] += 1
        if problem is not None or not flagged:
            # for telling two aircraft apart, an unflagged climb may be wrong: allow any
            unknown_speed += ADSB_MAX_VERTICAL_MPS
        return velocity, unknown_speed, no_horizontal

    def _new_row(
        self, position: np.ndarray, own_position: np.ndarray | None, t_s: float
    ) -> int | None:
        """The row for a new track: the next free one, else the farthest track's if nearer."""
        if len(self._rows) < self.max_tracks:
            return len(self._rows)
        self.expire(t_s)
        if len(self._rows) < self.max_tracks:
            return len(self._rows)
        if own_position is None:
            return None
        distances = np.linalg.norm(self._position - own_position, axis=1)
        farthest = int(np.argmax(distances))
        if distances[farthest] <= np.linalg.norm(position - own_position):
            return None
        del self._rows[int(self._icao[farthest])]
        self.rejected["evicted_far_track"] += 1
        return farthest

    def expire(self, t_s: float) -> int:
        """Drop tracks not heard for ``timeout_s`` at vehicle time ``t_s``; returns how many."""
        live = len(self._rows)
        stale = np.flatnonzero(t_s - self._stamp[:live] > self.timeout_s)
        for row in stale[::-1].tolist():  # from the last row: a moved row is never stale
            self._drop(int(self._icao[row]))
        return len(stale)

    def _drop(self, key: int) -> None:
        """Forget the track ``key``; the last row's track takes its row."""
        row = self._rows.pop(key)
        last = len(self._rows)
        if row != last:
            self._move(last, row)

    def _move(self, source: int, target: int) -> None:
        """Put the track of row ``source`` into row ``target``."""
        icao = int(self._icao[source])
        self._icao[target] = icao
        self._position[target] = self._position[source]
        self._velocity[target] = self._velocity[source]
        self._stamp[target] = self._stamp[source]
        self._unknown_speed[target] = self._unknown_speed[source]
        self._rows[icao] = target

    def snapshot(self, t_s: float) -> TrafficSnapshot:
        """Every live track predicted to vehicle time ``t_s`` with constant velocity."""
        live = len(self._rows)
        if not live:
            return TrafficSnapshot.empty()
        stamp = self._stamp[:live]
        fresh = t_s - stamp <= self.timeout_s
        if fresh.all():
            rows = slice(0, live)
        else:
            rows = np.flatnonzero(fresh)
        dt = (t_s - stamp[rows])[:, None]
        return TrafficSnapshot(
            self._icao[rows].copy(),
            self._position[rows] + dt * self._velocity[rows],
            self._velocity[rows].copy(),
        )
