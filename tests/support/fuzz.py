"""A seeded, time-bounded fuzzer of the autopilot's and the daemon's MAVLink ports.

:meth:`Fuzzer.run` cycles through :data:`CASES` until its wall-clock budget is
spent, each round throwing one batch of each case at both processes (or the one the
case is meant for). Everything it sends is counted by case in :attr:`Fuzzer.sent`.
It sends no well-formed setpoint with the RTA's ids for the current step and no
plausible own-state telemetry with the autopilot's ids and the current time: without
signing those are obeyed and believed by design, and are left to the signing tests.
One case comes close on purpose: an ATTITUDE_TARGET with absurd but finite rates for
the current step, which the daemon must answer with a command inside the limits
(the autopilot then flies that filtered command).
"""

import math
import random
import time
from collections import Counter
from collections.abc import Callable

from pymavlink.dialects.v20 import common as mavlink2

from tests.support.inject import Injector, flip_bytes, packer, truncate

__all__ = ["CASES", "HOSTILE_SETPOINTS", "Fuzzer"]

NAN = float("nan")
INF = float("inf")
_UINT32_MAX = 2**32 - 1
_ADSB_ALL_VALID = 0x1FF
_FAR_AWAY_DEG = 1.5  # phantom tracks this far (>150 km) from the aircraft
_FLOOD_BURST = 400
#: ``(type_mask, roll rate, pitch rate, yaw rate, thrust)`` of rate setpoints that the
#: daemon must refuse, except the last: finite but absurd, it is answered with a command
#: inside the limits.
HOSTILE_SETPOINTS = (
    (128, NAN, 0, 0, 0.5),
    (128, 0, INF, 0, 0.5),
    (128, 0, 0, NAN, 0.5),
    (128, 0, 0, 0, NAN),
    (128, 0, 0, 0, 2.0),
    (128, 0, 0, 0, -1.0),
    (7, 0, 0, 0, 0.5),  # attitude only: not a rate setpoint
    (128, 1e30, -1e30, 3e38, 1.0),
)


class Fuzzer:
    """Hostile traffic for one loopback pair.

    Parameters
    ----------
    injector : Injector
        The socket and the two ports; it must know the vehicle time and position.
    seed : int
        Seed of every random choice.
    system_id, autopilot_component_id, rta_component_id : int
        The pair's identities (spoofed on purpose by some cases).
    """

    def __init__(
        self,
        injector: Injector,
        seed: int,
        system_id: int = 1,
        autopilot_component_id: int = 1,
        rta_component_id: int = 191,
    ) -> None:
        self.inj = injector
        self.rng = random.Random(seed)
        self.sent: Counter[str] = Counter()
        self.ids = (system_id, autopilot_component_id, rta_component_id)
        self.as_autopilot = packer(system_id, autopilot_component_id)
        self.as_rta = packer(system_id, rta_component_id)
        self.as_adsb = packer(system_id, 156)  # an ADS-B receiver on the vehicle
        self.as_stranger = packer(77, 1)
        self._icao = 0x100000
        self._v1 = mavlink2.MAVLink(None, system_id, autopilot_component_id)
        self._v1.WIRE_PROTOCOL_VERSION = "1.0"

    # -- plumbing --------------------------------------------------------------------------

    def _both(self, case: str, data: bytes) -> None:
        self.inj.to_autopilot(data)
        self.inj.to_daemon(data)
        self.sent[case] += 2

    def _daemon(self, case: str, data: bytes) -> None:
        self.inj.to_daemon(data)
        self.sent[case] += 1

    def _autopilot(self, case: str, data: bytes) -> None:
        self.inj.to_autopilot(data)
        self.sent[case] += 1

    @property
    def now_ms(self) -> int:
        return self.inj.vehicle_time_ms

    def _any_frame(self) -> bytes:
        """A valid frame of some message the processes care about."""
        t = self.now_ms
        mav = self.rng.choice([self.as_autopilot, self.as_stranger])
        msg = self.rng.choice(
            [
                mav.heartbeat_encode(1, 0, 0, 0, 0),
                mav.attitude_encode(t, 0.1, 0.0, 1.5, 0, 0, 0),
                mav.statustext_encode(4, b"fuzz"),
                self._adsb(mav, 0xF00000 + self.rng.randrange(100), far=True),
                mav.set_attitude_target_encode(t, 9, 9, 128, [1, 0, 0, 0], 0, 0, 0, 0.5),
            ]
        )
        return mav.encode_frame(msg)

    def _far_position(self) -> tuple[int, int]:
        lat, lon, _ = self.inj.geodetic
        bearing = self.rng.uniform(0, 2 * math.pi)
        dlat = _FAR_AWAY_DEG * math.cos(bearing) * self.rng.uniform(1.0, 2.0)
        dlon = _FAR_AWAY_DEG * math.sin(bearing) * self.rng.uniform(1.0, 2.0)
        return round(lat + dlat * 1e7), round(lon + dlon * 1e7)

    def _adsb(self, mav, icao: int, far: bool = True, **fields) -> mavlink2.MAVLink_message:
        lat, lon = self._far_position() if far else self.inj.geodetic[:2]
        values = dict(
            ICAO_address=icao,
            lat=lat,
            lon=lon,
            altitude_type=1,
            altitude=self.inj.geodetic[2],
            heading=9000,
            hor_velocity=10000,
            ver_velocity=0,
            callsign=b"FUZZ",
            emitter_type=1,
            tslc=0,
            flags=_ADSB_ALL_VALID,
            squawk=1200,
        )
        values.update(fields)
        return mav.adsb_vehicle_encode(**values)

    # -- the cases ---------------------------------------------------------------------------

    def random_bytes(self) -> None:
        """Datagrams of random bytes, some starting with a MAVLink start marker."""
        for _ in range(20):
            data = bytearray(self.rng.randbytes(self.rng.randrange(1, 600)))
            if self.rng.random() < 0.5:
                data[0] = self.rng.choice((0xFD, 0xFE))
            self._both("random_bytes", bytes(data))

    def truncated(self) -> None:
        """Valid frames cut short."""
        for _ in range(20):
            self._both("truncated", truncate(self._any_frame(), self.rng))

    def corrupted(self) -> None:
        """Valid frames with bytes flipped (header, payload or CRC), several frames glued."""
        for _ in range(20):
            frame = self._any_frame()
            self._both("corrupted", flip_bytes(frame, self.rng, self.rng.randrange(1, 4)))
        glued = self._any_frame() + flip_bytes(self._any_frame(), self.rng, 1) + self._any_frame()
        self._both("glued_frames", glued[: self.rng.randrange(len(glued) // 2, len(glued))])

    def foreign_frames(self) -> None:
        """MAVLink 1 frames, signed frames (a key nobody has), unknown message ids."""
        v1 = self._v1.heartbeat_encode(1, 0, 0, 0, 0).pack(self._v1)
        self._both("mavlink1", bytes(v1))
        signed = packer(1, 1, key=self.rng.randbytes(32))
        self._both(
            "signed_unverifiable", signed.encode_frame(signed.heartbeat_encode(1, 0, 0, 0, 0))
        )
        unknown = bytearray(self._any_frame())
        unknown[7:10] = (0xFFFF00 + self.rng.randrange(256)).to_bytes(3, "little")
        self._both("unknown_msgid", bytes(unknown))

    def hostile_state(self) -> None:
        """Own-state telemetry with the autopilot's ids and impossible values."""
        mav, t = self.as_autopilot, self.now_ms
        messages = [
            mav.attitude_encode(t, NAN, 0, 0, 0, 0, 0),
            mav.attitude_encode(t, 0, INF, 0, 0, 0, 0),
            mav.attitude_encode(t, 10.0, 0, 0, 0, 0, 0),
            mav.attitude_encode(t, 0, 2.0, 0, 0, 0, 0),
            mav.local_position_ned_encode(t, NAN, 0, 0, 0, 0, 0),
            mav.local_position_ned_encode(t, 0, 1e12, 0, 0, 0, 0),
            mav.local_position_ned_encode(t, 0, 0, -INF, 0, 0, 0),
            mav.vfr_hud_encode(NAN, 0, 0, 0, 0, 0),
            mav.vfr_hud_encode(INF, 0, 0, 0, 0, 0),
            mav.vfr_hud_encode(-5.0, -5.0, 0, 0, 0, 0),
            mav.vfr_hud_encode(1e6, 0, 0, 0, 0, 0),
            mav.gps_global_origin_encode(2_000_000_000, 0, 0, 0),  # latitude 200 deg
            mav.gps_global_origin_encode(0, 1_900_000_000, 0, 0),  # longitude 190 deg
            mav.home_position_encode(0, 0, 2_000_000_000, 0, 0, 0, [1, 0, 0, 0], 0, 0, 0),
        ]
        for msg in messages:
            self._daemon("hostile_state", mav.encode_frame(msg))

    def hostile_setpoints(self) -> None:
        """ATTITUDE_TARGET (to the daemon) that the daemon must refuse or filter into limits."""
        mav, t = self.as_autopilot, self.now_ms
        for mask, p, q, r, thrust in HOSTILE_SETPOINTS:
            msg = mav.attitude_target_encode(t, mask, [1, 0, 0, 0], p, q, r, thrust)
            self._daemon("hostile_setpoints", mav.encode_frame(msg))

    def hostile_adsb(self) -> None:
        """ADSB_VEHICLE with impossible fields, and one track at the aircraft's own position."""
        mav = self.as_adsb
        icao = 0xE00000 + self.rng.randrange(4096)
        bad = [
            dict(lat=2_000_000_000),  # latitude 200 deg
            dict(lon=1_900_000_000),  # longitude 190 deg
            dict(altitude=1_000_000_000),  # 1000 km
            dict(altitude=-2_000_000),
            dict(heading=40000),
            dict(hor_velocity=65535),  # 655 m/s
            dict(ver_velocity=-32767),  # 327 m/s down
            dict(flags=0),
            dict(flags=_ADSB_ALL_VALID & ~mavlink2.ADSB_FLAGS_VALID_COORDS),
            dict(ICAO_address=_UINT32_MAX),
            dict(tslc=255),
        ]
        for fields in bad:
            self._daemon("hostile_adsb", mav.encode_frame(self._adsb(mav, icao, **fields)))
        # a descent at 5 m/s (ver_velocity -500 cm/s) is plausible and kept
        self._daemon("adsb_descending", mav.encode_frame(self._adsb(mav, icao, ver_velocity=-500)))
        own = self._adsb(mav, 0xEEEEEE, far=False, hor_velocity=0, heading=0)
        self._daemon("adsb_at_own_position", mav.encode_frame(own))
        spoof = self._adsb(self.as_stranger, icao)
        self._daemon("adsb_other_system", self.as_stranger.encode_frame(spoof))

    def icao_flood(self) -> None:
        """Far-away tracks with new ICAO addresses (10,000 distinct over the run)."""
        for _ in range(250):
            self._icao = 0x100000 + (self._icao + 1 - 0x100000) % 10_000
            msg = self._adsb(self.as_adsb, self._icao)
            self._daemon("icao_flood", self.as_adsb.encode_frame(msg))

    def flood(self) -> None:
        """A burst of well-formed messages from strangers, as fast as the socket takes them."""
        frame = self.as_stranger.encode_frame(self.as_stranger.heartbeat_encode(6, 8, 0, 0, 0))
        status = self.as_stranger.encode_frame(self.as_stranger.statustext_encode(6, b"x" * 50))
        for i in range(_FLOOD_BURST):
            self._both("flood", frame if i % 2 else status)

    def time_travel(self) -> None:
        """The autopilot's ids with times from the far future and the far past."""
        mav, t = self.as_autopilot, self.now_ms
        for when in (min(t + 1_000_000, _UINT32_MAX), _UINT32_MAX, max(t - 1_000_000, 0), 0):
            for msg in (
                mav.attitude_encode(when, 0.5, 0.2, 0.0, 0, 0, 0),
                mav.local_position_ned_encode(when, 500.0, 0, -1000.0, 0, 0, 0),
                mav.attitude_target_encode(when, 128, [1, 0, 0, 0], 0.5, 0.3, 0, 1.0),
            ):
                self._daemon("time_travel", mav.encode_frame(msg))
            sp = self.as_rta.set_attitude_target_encode(
                when, 1, 1, 128, [1, 0, 0, 0], 1.0, 0.5, 0, 1.0
            )
            if when != t:  # an echo of the current step would be obeyed: not for this fuzz
                self._autopilot("time_travel_setpoint", self.as_rta.encode_frame(sp))

    def wrong_setpoints(self) -> None:
        """SET_ATTITUDE_TARGET the autopilot must refuse: wrong source, target, mask, values."""
        t, sysid, apid, rtaid = self.now_ms, *self.ids
        stale = max(t - 5000, 0)
        cases = [
            (packer(sysid, rtaid - 1), (t, sysid, apid, 128, 0.5, 1.0)),
            (packer(sysid + 2, rtaid), (t, sysid, apid, 128, 0.5, 1.0)),
            (self.as_autopilot, (t, sysid, apid, 128, 0.5, 1.0)),
            (self.as_rta, (t, sysid + 1, apid, 128, 0.5, 1.0)),
            (self.as_rta, (t, sysid, apid + 7, 128, 0.5, 1.0)),
            (self.as_rta, (t, sysid, apid, 0, 0.5, 1.0)),
            (self.as_rta, (t, sysid, apid, 128 | 1, 0.5, 1.0)),
            (self.as_rta, (t, sysid, apid, 128, NAN, 1.0)),
            (self.as_rta, (t, sysid, apid, 128, 0.5, INF)),
            (self.as_rta, (t, sysid, apid, 128, 0.5, 1.5)),
            (self.as_rta, (t, sysid, apid, 128, 0.5, -0.5)),
            (self.as_rta, (stale, sysid, apid, 128, 0.5, 1.0)),
        ]
        for mav, (when, target_sys, target_comp, mask, rate, thrust) in cases:
            if stale == t and mav is self.as_rta and target_sys == sysid and target_comp == apid:
                continue  # too early in the flight for a stale echo
            msg = mav.set_attitude_target_encode(
                when, target_sys, target_comp, mask, [1, 0, 0, 0], rate, rate, 0.0, thrust
            )
            self._autopilot("wrong_setpoints", mav.encode_frame(msg))

    def run(self, budget_s: float, between: Callable[[], None] | None = None) -> float:
        """Cycle through every case until ``budget_s`` of wall time is spent; returns rounds."""
        end = time.monotonic() + budget_s
        rounds = 0
        while time.monotonic() < end:
            for name in CASES:
                getattr(self, name)()
                self.inj.drain()
                if between is not None:
                    between()
                if time.monotonic() >= end:
                    break
            rounds += 1
            time.sleep(0.05)
        return rounds


CASES = (
    "random_bytes",
    "truncated",
    "corrupted",
    "foreign_frames",
    "hostile_state",
    "hostile_setpoints",
    "hostile_adsb",
    "icao_flood",
    "flood",
    "time_travel",
    "wrong_setpoints",
)
