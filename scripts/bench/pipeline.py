"""The pieces of one daemon setpoint, one ADS-B report and one ``rta sim`` step, timed.

Profiles say which functions the time is spent in; these interleaved micro-timings put
microseconds on the same pieces, so that each suggestion in the report has a measured
cost (and a re-run after an optimisation shows what it saved). Messages are packed
and decoded for real, so they carry their sender like received ones.
"""

import gc
import socket
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
from pymavlink.dialects.v20 import common as mavlink2

from bench.scenario import STATE, U_DES, YAW_RATE_DES, bench_mission, make_traffic
from bench.stats import round_robin, summarize
from fixedwing.geodesy import GeodeticOrigin
from mavio.codec import Decoder
from mavio.framing import scan_datagram
from mavio.signing import SecureMAVLink
from mavio.tlog import TlogWriter
from mavio.udp import RECEIVE_BUFFER_BYTES
from rta.daemon.core import RTACore
from rta.sim.wire import across_the_wire
from sim_autopilot import telemetry
from sim_autopilot.flight import Flight

__all__ = ["measure_pipeline"]


def _received(packer: mavlink2.MAVLink, msg: mavlink2.MAVLink_message):
    frame = bytes(msg.pack(packer))
    return frame, packer.decode(bytearray(frame))


def measure_pipeline(samples: int, warmup: int, gc_setpoints: int | None = None) -> dict:
    """Median cost of each piece, with how often it runs per setpoint / report / step.

    ``gc_setpoints`` setpoints (default 1,000 or 4,000 by budget) are then answered by
    the daemon core while the garbage collector's pauses are recorded.
    """
    mission = bench_mission("c3bf", duration_s=10_000.0)
    ids = mission.mavlink
    o = mission.origin
    origin = GeodeticOrigin(o.lat_deg, o.lon_deg, o.alt_m)
    packer = mavlink2.MAVLink(None, ids.system_id, ids.autopilot_component_id)
    thrust = mission.vehicle.thrust
    thrust_map = thrust.thrust_map()
    # The pieces repeat one message, so the vehicle clock stands still while they run;
    # on the wall clock the core would soon hold ("autopilot clock stopped") and the
    # filter's piece would time the hold. Its wall clock stands still too.
    core = RTACore(mission, clock=lambda: 0.0)
    rates = np.array([U_DES[1], U_DES[2], YAW_RATE_DES])
    state = [
        _received(packer, m)
        for m in telemetry.state_messages(packer, 1000, STATE, rates, thrust.trim, origin)
    ]
    origin_msg = _received(packer, telemetry.origin_messages(packer, origin, 0)[0])[1]
    target_frame, target = _received(
        packer, telemetry.attitude_target(packer, 1000, STATE, U_DES, YAW_RATE_DES, thrust_map)
    )
    traffic = make_traffic(203, 3, seed=7)
    adsb = [
        _received(packer, telemetry.adsb_vehicle(packer, int(i), "B", p, v, origin))
        for i, p, v in zip(
            traffic.icao, traffic.position_ned_m, traffic.velocity_ned_mps, strict=True
        )
    ]
    core.handle(origin_msg)
    for _, msg in state:
        core.handle(msg)
    for _, msg in adsb:
        core.handle(msg)
    if not core.handle(target):
        raise RuntimeError(f"the daemon core did not answer: {dict(core.counters)}")
    decoder = Decoder(SecureMAVLink(None, ids.system_id, ids.rta_component_id), _Counter())
    far_frame, far_msg = adsb[-1]
    sender = SecureMAVLink(_Null(), ids.system_id, ids.rta_component_id)
    answer = core.handle(target)[0]
    snapshot_t = target.time_boot_ms / 1000.0

    flight = Flight(mission)
    mav = mavlink2.MAVLink(None, ids.system_id, ids.autopilot_component_id)
    nominal = flight.nominal()
    applied = np.zeros(3)
    sim_options = _sim_message_options()
    step_msgs = telemetry.step_messages(
        mav, flight, nominal, applied, 1, origin, thrust_map, **sim_options
    )

    def fly() -> None:
        flight.fly(nominal.u, nominal)

    with tempfile.TemporaryDirectory(prefix="rta-bench-tlog-") as tmp:
        tlog = TlogWriter(Path(tmp) / "bench.tlog")
        parts: dict[str, tuple[Callable[[], object], float, str]] = {
            "decode one datagram (mavio Decoder, ATTITUDE)": (
                lambda: decoder.datagram(state[0][0]),
                5,
                "setpoint",
            ),
            "of which: mavio scan_datagram (framing + CRC)": (
                lambda: scan_datagram(state[0][0]),
                0,
                "setpoint",
            ),
            "of which: pymavlink MAVLink.decode (unpack + CRC again)": (
                lambda: decoder.mav.decode(bytearray(state[0][0])),
                0,
                "setpoint",
            ),
            "TlogWriter.write (buffered)": (lambda: tlog.write(target), 6, "setpoint"),
            "RTACore.handle(ATTITUDE) (own state)": (
                lambda: core.handle(state[0][1]),
                3,
                "setpoint",
            ),
            "TrafficTable.snapshot (203 tracks)": (
                lambda: core.traffic.snapshot(snapshot_t),
                1,
                "setpoint",
            ),
            "RTACore.handle(ATTITUDE_TARGET) (filter + answer)": (
                lambda: core.handle(target),
                1,
                "setpoint",
            ),
            "pack + write SET_ATTITUDE_TARGET (SecureMAVLink.send)": (
                lambda: sender.send(answer),
                1,
                "setpoint",
            ),
            "decode one datagram (ADSB_VEHICLE)": (lambda: decoder.datagram(far_frame), 1, "adsb"),
            "RTACore.handle(ADSB_VEHICLE) (checks, geodesy, store)": (
                lambda: core.handle(far_msg),
                1,
                "adsb",
            ),
            "GeodeticOrigin.to_ned (floats)": (
                lambda: origin.to_ned(far_msg.lat / 1e7, far_msg.lon / 1e7, far_msg.altitude / 1e3),
                1,
                "adsb",
            ),
            "TlogWriter.write (ADS-B record)": (lambda: tlog.write(far_msg), 1, "adsb"),
            "flight.nominal() (controller)": (flight.nominal, 1, "sim"),
            "telemetry.step_messages, as rta sim calls it": (
                lambda: telemetry.step_messages(
                    mav, flight, nominal, applied, 1, origin, thrust_map, **sim_options
                ),
                1,
                "sim",
            ),
            "across_the_wire (one message)": (
                lambda: across_the_wire(step_msgs[0], ids.system_id, ids.autopilot_component_id),
                len(step_msgs) + 1,
                "sim",
            ),
            "flight.fly (2 RK4 physics steps + metrics)": (fly, 1, "sim"),
            "GeodeticOrigin.to_geodetic (autopilot, per step)": (
                lambda: origin.to_geodetic(STATE[0:3]),
                1,
                "autopilot",
            ),
        }
        answered = core.counters["setpoints_answered"]
        times = round_robin({k: v[0] for k, v in parts.items()}, samples, warmup)
        tlog.close()
    if core.counters["setpoints_answered"] - answered != samples + warmup:
        raise RuntimeError(f"the daemon core did not answer every setpoint: {dict(core.counters)}")
    out = {}
    for name, (_, per, group) in parts.items():
        s = summarize(times[name])
        out[name] = {
            "median_us": s["median_us"],
            "p99_us": s["p99_us"],
            "calls_per_unit": per,
            "group": group,
        }
    return {
        "samples": samples,
        "parts": out,
        "udp_buffer": udp_buffer_capacity(len(far_frame)),
        "gc": _gc_pauses(
            core,
            state,
            target,
            adsb,
            gc_setpoints or (1000 if samples < 500 else 4000),
        ),
    }


def _gc_pauses(core: RTACore, state, target, adsb, setpoints: int) -> dict:
    """Garbage-collector pauses while the daemon core answers ``setpoints`` setpoints.

    Each setpoint is the autopilot's step (3 own-state messages and an ATTITUDE_TARGET,
    times advancing 10 ms) plus 2 ADS-B reports, as at 100 Hz with 200 tracks. A
    ``gc.callbacks`` hook times every collection by generation.
    """
    pauses: dict[int, list[int]] = {0: [], 1: [], 2: []}
    started: list[int] = []

    def hook(phase: str, info: dict) -> None:
        if phase == "start":
            started.append(time.perf_counter_ns())
        elif started:
            pauses[info["generation"]].append(time.perf_counter_ns() - started.pop())

    messages = [m for _, m in state if hasattr(m, "time_boot_ms")] + [target]
    others = [m for _, m in state if not hasattr(m, "time_boot_ms")]
    answered = core.counters["setpoints_answered"]
    gc.collect()
    gc.callbacks.append(hook)
    clock = time.perf_counter_ns()
    try:
        for i in range(setpoints):
            t_ms = 1_010 + 10 * i  # the core's clock stands at 1,000 ms
            for msg in messages:
                msg.time_boot_ms = t_ms
            for msg in others + messages[:-1]:
                core.handle(msg)
            core.handle(adsb[(2 * i) % len(adsb)][1])
            core.handle(adsb[(2 * i + 1) % len(adsb)][1])
            core.handle(target)
    finally:
        gc.callbacks.remove(hook)
    elapsed_s = (time.perf_counter_ns() - clock) / 1e9
    start = time.perf_counter_ns()
    gc.collect()
    full_us = (time.perf_counter_ns() - start) / 1e3
    out = {
        "setpoints": setpoints,
        "answered": core.counters["setpoints_answered"] - answered,
        "elapsed_s": elapsed_s,
        "full_collect_us": full_us,
        "tracked_objects": len(gc.get_objects()),
    }
    for generation, ns in pauses.items():
        us = sorted(v / 1e3 for v in ns)
        out[f"gen{generation}"] = {
            "per_1000_setpoints": 1000.0 * len(us) / setpoints,
            "median_us": us[len(us) // 2] if us else None,
            "max_us": us[-1] if us else None,
        }
    return out


def udp_buffer_capacity(size: int, burst: int = 20_000) -> dict:
    """How many ``size``-byte datagrams the daemon's UDP socket holds before the kernel drops.

    The socket asks for the receive buffer the daemon's endpoint asks for
    (:data:`mavio.udp.RECEIVE_BUFFER_BYTES`; the kernel grants at most
    ``net.core.rmem_max``). Sends ``burst`` datagrams on loopback to it while nobody
    reads, then counts what arrived: the number of reports a daemon can fall behind by
    without losing any.
    """
    rx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        rx.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, RECEIVE_BUFFER_BYTES)
        rx.bind(("127.0.0.1", 0))
        rx.setblocking(False)
        address = rx.getsockname()
        payload = bytes(size)
        for _ in range(burst):
            tx.sendto(payload, address)
        held = 0
        while True:
            try:
                rx.recv(65535)
            except BlockingIOError:
                break
            held += 1
        return {
            "datagram_bytes": size,
            "datagrams_held": held,
            "rcvbuf_bytes": rx.getsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF),
        }
    finally:
        rx.close()
        tx.close()


def _sim_message_options() -> dict:
    """The options ``rta sim`` passes to ``step_messages`` (they changed during issue 4)."""
    import inspect

    params = inspect.signature(telemetry.step_messages).parameters
    return {"global_position": False} if "global_position" in params else {}


class _Counter(dict):
    def __missing__(self, key):
        return 0


class _Null:
    def write(self, buf: bytes) -> None:
        """Discard the frame (the socket write is timed in the latency runs)."""
