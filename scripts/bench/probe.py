"""The latency probe (plays the autopilot) and the null-echo peers it is compared with.

The probe is a separate process with its own clock. It listens like the mock autopilot
(``udpin``, a :class:`mavio.MavEndpoint`, system 1 component 1) and, once the peer has
been heard, sends per setpoint what the autopilot sends per control step (ATTITUDE,
LOCAL_POSITION_NED, GLOBAL_POSITION_INT, VFR_HUD, then ATTITUDE_TARGET), a HEARTBEAT
and GPS_GLOBAL_ORIGIN every second, ADS-B reports of a few intruders on collision
courses (so the daemon really solves its QP) and, optionally, a stream of ADS-B
reports of far-away aircraft spread evenly in time. It timestamps each ATTITUDE_TARGET
just before sending it and the answer (SET_ATTITUDE_TARGET echoing ``time_boot_ms``)
just after :meth:`MavEndpoint.poll` returns it, with :func:`time.perf_counter_ns`.

ADS-B reports are packed once and sent as raw datagrams from a second socket (the
daemon's ``udpout`` socket accepts datagrams from any sender, as pymavlink does), so a
flood of thousands per second costs the probe microseconds, not its timing accuracy.

Peers for the baseline (:func:`echo_main`): ``raw`` sends every ATTITUDE_TARGET
datagram straight back (the loopback and wake-up floor); ``mavlink`` decodes
everything with a :class:`MavEndpoint` and answers each ATTITUDE_TARGET with a
SET_ATTITUDE_TARGET, like the daemon but without filtering or logging.
"""

import argparse
import json
import os
import resource
import select
import signal
import socket
import sys
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from pymavlink.dialects.v20 import common as mavlink2

from bench.scenario import STATE, U_DES, YAW_RATE_DES, make_traffic
from fixedwing.geodesy import GeodeticOrigin
from fixedwing.mission import load_mission
from mavio import MavEndpoint
from sim_autopilot import telemetry

__all__ = ["probe_main", "echo_main", "udp_rcvbuf_errors", "cpu_seconds"]

_NS = 1_000_000_000
_ADSB_BATCH_NS = 1_000_000
_BOOT_OFFSET_MS = 1000
_ATTITUDE_TARGET_ID = mavlink2.MAVLINK_MSG_ID_ATTITUDE_TARGET
_ANSWER_TYPES = ("SET_ATTITUDE_TARGET", "ATTITUDE_TARGET")


def udp_rcvbuf_errors() -> int | None:
    """System-wide UDP receive-buffer drops (``/proc/net/snmp``), or None."""
    try:
        lines = [ln.split() for ln in Path("/proc/net/snmp").read_text().splitlines()]
    except OSError:
        return None
    udp = [ln for ln in lines if ln and ln[0] == "Udp:"]
    if len(udp) < 2 or "RcvbufErrors" not in udp[0]:
        return None
    return int(udp[1][udp[0].index("RcvbufErrors")])


def cpu_seconds(pid: int | None) -> float | None:
    """User + system CPU time of a process (s) from ``/proc/PID/stat``, or None."""
    if pid is None:
        return None
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except (OSError, IndexError):
        return None
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="bench.py _probe", description=__doc__)
    p.add_argument("--config", required=True)
    p.add_argument("--port", type=int, required=True)
    p.add_argument("--rate-hz", type=float, default=100.0)
    p.add_argument("--duration-s", type=float, default=10.0)
    p.add_argument("--warmup-s", type=float, default=1.5)
    p.add_argument("--tracks", type=int, default=0, help="far-away ADS-B aircraft")
    p.add_argument("--adsb-rate", type=float, help="msgs/s over all far tracks (default 1 Hz each)")
    p.add_argument("--threats", type=int, default=3, help="intruders on collision courses")
    p.add_argument("--threat-hz", type=float, default=2.0)
    p.add_argument("--grace-s", type=float, default=0.5)
    p.add_argument("--ready-timeout-s", type=float, default=30.0)
    p.add_argument("--result", required=True)
    return p


class _Probe:
    def __init__(self, args: argparse.Namespace) -> None:
        self.args = args
        mission = load_mission(args.config)
        ids = mission.mavlink
        self.system_id = ids.system_id
        self.link = MavEndpoint(
            f"udpin:127.0.0.1:{args.port}", ids.system_id, ids.autopilot_component_id
        )
        o = mission.origin
        self.origin = GeodeticOrigin(o.lat_deg, o.lon_deg, o.alt_m)
        thrust = mission.vehicle.thrust
        thrust_map = thrust.thrust_map()
        mav = self.link.mav
        self.state = telemetry.state_messages(
            mav, 0, STATE, np.array([U_DES[1], U_DES[2], YAW_RATE_DES]), thrust.trim, self.origin
        )
        self.target = telemetry.attitude_target(mav, 0, STATE, U_DES, YAW_RATE_DES, thrust_map)
        self.heartbeat = telemetry.heartbeat(mav, True)
        self.origin_msg = telemetry.origin_messages(mav, self.origin, 0)[0]
        packer = mavlink2.MAVLink(None, ids.system_id, ids.autopilot_component_id)
        traffic = make_traffic(args.threats + args.tracks, args.threats, seed=7)
        frames = [
            bytes(
                telemetry.adsb_vehicle(packer, int(icao), f"B{i:05d}", p, v, self.origin).pack(
                    packer
                )
            )
            for i, (icao, p, v) in enumerate(
                zip(traffic.icao, traffic.position_ned_m, traffic.velocity_ned_mps, strict=True)
            )
        ]
        self.threat_frames = frames[: args.threats]
        self.far_frames = frames[args.threats :]
        self.raw = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.raw_sent = 0

    def wait_for_peer(self) -> tuple[str, int]:
        deadline = time.monotonic() + self.args.ready_timeout_s
        while time.monotonic() < deadline:
            self.link.poll(0.1)
            if self.link.peers:
                return self.link.peers[0]
        raise SystemExit(f"probe: nobody spoke on port {self.args.port} within the time-out")

    def run(self, pid: int | None) -> dict:
        a = self.args
        peer = self.wait_for_peer()
        clock = time.perf_counter_ns
        period = int(_NS / a.rate_hz)
        threat_period = int(_NS / a.threat_hz)
        far_rate = a.adsb_rate if a.adsb_rate is not None else float(len(self.far_frames))
        if not self.far_frames:
            far_rate = 0.0
        t0 = clock() + 20_000_000
        boot0 = t0 - _BOOT_OFFSET_MS * 1_000_000
        window_start = t0 + int(a.warmup_s * _NS)
        end = window_start + int(a.duration_s * _NS)
        next_sp = next_hb = next_threat = t0
        far_sent = 0
        pending: dict[int, int] = {}
        measured: list[int] = []
        warm_answers = unknown = slips = 0
        last_ms = -1
        texts: list[str] = []
        window = {}
        sent_in_window = 0

        def receive(messages: Sequence[mavlink2.MAVLink_message], now: int) -> None:
            nonlocal warm_answers, unknown
            for msg in messages:
                kind = msg.get_type()
                if kind in _ANSWER_TYPES:
                    sent = pending.pop(msg.time_boot_ms, None)
                    if sent is None:
                        unknown += 1
                    elif sent >= window_start:
                        measured.append(now - sent)
                    else:
                        warm_answers += 1
                elif kind == "STATUSTEXT" and len(texts) < 20:
                    texts.append(msg.text)

        while True:
            now = clock()
            if now >= end:
                break
            if not window and now >= window_start:
                window = self._mark(pid)
            if now >= next_hb:
                self.link.send(self.heartbeat)
                self.link.send(self.origin_msg)
                next_hb += _NS
            if now >= next_threat:
                for frame in self.threat_frames:
                    self.raw.sendto(frame, peer)
                self.raw_sent += len(self.threat_frames)
                next_threat += threat_period
            if now >= next_sp:
                if now - next_sp > 1_000_000:
                    slips += 1
                t_ms = max((now - boot0) // 1_000_000, last_ms + 1)
                last_ms = t_ms
                for msg in self.state:
                    if hasattr(msg, "time_boot_ms"):
                        msg.time_boot_ms = t_ms
                    self.link.send(msg)
                self.target.time_boot_ms = t_ms
                stamp = clock()
                self.link.send(self.target)
                pending[t_ms] = stamp
                if stamp >= window_start:
                    sent_in_window += 1
                next_sp += period
            if far_rate:
                due = int((now - t0) * far_rate / _NS) - far_sent
                frames = self.far_frames
                for i in range(far_sent, far_sent + due):
                    self.raw.sendto(frames[i % len(frames)], peer)
                far_sent += max(due, 0)
            wake = min(next_sp, next_hb, next_threat, end)
            if far_rate:
                wake = min(wake, now + _ADSB_BATCH_NS)
            timeout = (wake - clock()) / _NS
            messages = self.link.poll(max(timeout, 0.0))
            if messages:
                receive(messages, clock())
        closed = self._mark(pid)
        deadline = clock() + int(a.grace_s * _NS)
        while pending and clock() < deadline:
            messages = self.link.poll(0.01)
            if messages:
                receive(messages, clock())
        dropped = sum(1 for sent in pending.values() if sent >= window_start)
        window_s = (closed["t_ns"] - window["t_ns"]) / _NS
        lat = np.array(measured, dtype=float) / 1e3
        return {
            "rate_hz": a.rate_hz,
            "tracks": a.tracks,
            "threats": a.threats,
            "adsb_rate": far_rate,
            "window_s": window_s,
            "setpoints_sent": sent_in_window,
            "answered": len(measured),
            "dropped": dropped,
            "unanswered_in_warmup": sum(1 for s in pending.values() if s < window_start),
            "answers_in_warmup": warm_answers,
            "unknown_answers": unknown,
            "schedule_slips": slips,
            "latency_us": _percentiles(lat),
            "far_adsb_sent": far_sent,
            "datagrams_sent": int(self.link.counters["tx_messages"]) + self.raw_sent + far_sent,
            "tx_no_peer": int(self.link.counters["tx_no_peer"]),
            "peer_cpu_fraction": _fraction(window, closed, "peer_cpu_s", window_s),
            "probe_cpu_fraction": _fraction(window, closed, "probe_cpu_s", window_s),
            "udp_rcvbuf_errors": _delta(window, closed, "rcvbuf_errors"),
            "statustext": texts,
        }

    def _mark(self, pid: int | None) -> dict:
        usage = resource.getrusage(resource.RUSAGE_SELF)
        return {
            "t_ns": time.perf_counter_ns(),
            "peer_cpu_s": cpu_seconds(pid),
            "probe_cpu_s": usage.ru_utime + usage.ru_stime,
            "rcvbuf_errors": udp_rcvbuf_errors(),
        }


def _delta(a: dict, b: dict, key: str) -> float | None:
    if a.get(key) is None or b.get(key) is None:
        return None
    return b[key] - a[key]


def _fraction(a: dict, b: dict, key: str, window_s: float) -> float | None:
    d = _delta(a, b, key)
    return None if d is None or window_s <= 0 else d / window_s


def _percentiles(lat_us: np.ndarray) -> dict:
    if lat_us.size == 0:
        return {"n": 0}
    return {
        "n": int(lat_us.size),
        "median_us": float(np.median(lat_us)),
        "p90_us": float(np.percentile(lat_us, 90)),
        "p99_us": float(np.percentile(lat_us, 99)),
        "p99_9_us": float(np.percentile(lat_us, 99.9)),
        "max_us": float(lat_us.max()),
        "mean_us": float(lat_us.mean()),
        "min_us": float(lat_us.min()),
        "over_2ms": int(np.count_nonzero(lat_us > 2000.0)),
    }


def probe_main(argv: Sequence[str]) -> int:
    """Entry point of ``bench.py _probe``: bind, print ``bound``, read the peer pid, run."""
    args = _parser().parse_args(argv)
    probe = _Probe(args)
    print("bound", flush=True)
    line = sys.stdin.readline().strip()
    pid = int(line) if line.isdigit() else None
    try:
        result = probe.run(pid)
    finally:
        probe.link.close()
        probe.raw.close()
    Path(args.result).write_text(json.dumps(result, indent=1))
    return 0


def echo_main(argv: Sequence[str]) -> int:
    """Entry point of ``bench.py _echo --port P --mode raw|mavlink --config FILE``."""
    p = argparse.ArgumentParser(prog="bench.py _echo")
    p.add_argument("--port", type=int, required=True)
    p.add_argument("--mode", choices=("raw", "mavlink"), required=True)
    p.add_argument("--config", required=True)
    args = p.parse_args(argv)
    ids = load_mission(args.config).mavlink
    stop = []
    signal.signal(signal.SIGTERM, lambda *_: stop.append(True))
    if args.mode == "raw":
        return _raw_echo(args.port, ids, stop)
    link = MavEndpoint(f"udpout:127.0.0.1:{args.port}", ids.system_id, ids.rta_component_id)
    heartbeat = link.mav.heartbeat_encode(
        mavlink2.MAV_TYPE_ONBOARD_CONTROLLER, mavlink2.MAV_AUTOPILOT_INVALID, 0, 0, 0
    )
    last_beat = 0.0
    while not stop:
        if time.monotonic() - last_beat >= 1.0:
            last_beat = time.monotonic()
            link.send(heartbeat)
        for msg in link.poll(0.05):
            if msg.get_type() == "ATTITUDE_TARGET":
                link.send(
                    link.mav.set_attitude_target_encode(
                        msg.time_boot_ms,
                        ids.system_id,
                        ids.autopilot_component_id,
                        128,
                        [1.0, 0.0, 0.0, 0.0],
                        msg.body_roll_rate,
                        msg.body_pitch_rate,
                        msg.body_yaw_rate,
                        msg.thrust,
                    )
                )
    link.close()
    return 0


def _raw_echo(port: int, ids, stop: list) -> int:
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    sock.setblocking(False)
    packer = mavlink2.MAVLink(None, ids.system_id, ids.rta_component_id)
    beat = bytes(
        packer.heartbeat_encode(
            mavlink2.MAV_TYPE_ONBOARD_CONTROLLER, mavlink2.MAV_AUTOPILOT_INVALID, 0, 0, 0
        ).pack(packer)
    )
    probe = ("127.0.0.1", port)
    last_beat = 0.0
    while not stop:
        if time.monotonic() - last_beat >= 1.0:
            last_beat = time.monotonic()
            sock.sendto(beat, probe)
        try:
            select.select([sock], [], [], 0.05)
        except InterruptedError:
            continue
        while True:
            try:
                data, address = sock.recvfrom(65535)
            except BlockingIOError:
                break
            if len(data) > 9 and data[0] == 0xFD:
                msgid = data[7] | (data[8] << 8) | (data[9] << 16)
                if msgid == _ATTITUDE_TARGET_ID:
                    sock.sendto(data, address)
    sock.close()
    return 0
