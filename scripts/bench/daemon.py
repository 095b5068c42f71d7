"""Measurements 2 and 3: ``rta daemon`` latency and ADS-B ingestion over UDP loopback.

Each condition is one fresh daemon, started exactly as a user starts it::

    python -m rta daemon --config MISSION --log-dir TMP

with a mission file written by :func:`rta.loopback.write_mission` (the link on a free
loopback port), and one probe process (:mod:`bench.probe`) that plays the autopilot
and measures. The daemon's own view is read from its final log line on SIGTERM
(``RTA daemon stopped: {...}; link {...}``) and from its intervention log (which says
whether the QP was solved). The baselines, measured in the same run with the same
probe and message load, are a raw UDP echo and a MAVLink null echo (decode
everything, answer each ATTITUDE_TARGET, no filter).
"""

import ast
import json
import re
import signal
import subprocess
import sys
import tempfile
from collections import Counter
from pathlib import Path

from bench.machine import SCRIPT
from bench.scenario import bench_mission
from rta.loopback import daemon_command, free_udp_port, write_mission

__all__ = [
    "LATENCY_CONDITIONS",
    "QUICK_LATENCY_CONDITIONS",
    "INGEST_RATES",
    "QUICK_INGEST_RATES",
    "run_condition",
    "measure_latency",
    "measure_ingestion",
    "parse_stop_line",
]

#: ``rta daemon --busy-poll`` of the spare-CPU rows: longer than a 50 Hz setpoint period,
#: so the daemon never waits in the kernel (a CPU kept busy).
SPARE_CPU_BUSY_POLL_S = 0.025
#: (name, peer, setpoint Hz, far tracks at 1 Hz each, the daemon's ``--busy-poll`` s)
LATENCY_CONDITIONS = (
    ("echo-raw", "raw", 100.0, 200, 0.0),
    ("echo-mavlink", "mavlink", 100.0, 200, 0.0),
    ("daemon 50 Hz, 0 tracks", "daemon", 50.0, 0, 0.0),
    ("daemon 100 Hz, 0 tracks", "daemon", 100.0, 0, 0.0),
    ("daemon 50 Hz, 200 tracks", "daemon", 50.0, 200, 0.0),
    ("daemon 100 Hz, 200 tracks", "daemon", 100.0, 200, 0.0),
    ("daemon 50 Hz, 200 tracks, --busy-poll 0.025", "daemon", 50.0, 200, SPARE_CPU_BUSY_POLL_S),
    ("daemon 100 Hz, 200 tracks, --busy-poll 0.025", "daemon", 100.0, 200, SPARE_CPU_BUSY_POLL_S),
)
QUICK_LATENCY_CONDITIONS = (
    ("echo-mavlink", "mavlink", 100.0, 200, 0.0),
    ("daemon 100 Hz, 0 tracks", "daemon", 100.0, 0, 0.0),
    ("daemon 100 Hz, 200 tracks", "daemon", 100.0, 200, 0.0),
)
INGEST_RATES = (500, 1000, 2000, 4000, 8000, 12000, 16000)
QUICK_INGEST_RATES = (1000, 4000)
INGEST_TRACKS = 1000
INGEST_MAX_TRACKS = 2048
THREATS = 3
LATENCY_TARGET_US = 2000.0

_STOP_LINE = re.compile(r"RTA daemon stopped: (\{.*\}); link (\{.*\})")
_STOP_GRACE_S = 5.0


def parse_stop_line(stderr: str) -> dict | None:
    """The daemon's counters and link counters from its last ``stopped`` log line."""
    found = None
    for line in stderr.splitlines():
        m = _STOP_LINE.search(line)
        if m:
            found = m
    if found is None:
        return None
    return {
        "core": ast.literal_eval(found.group(1)),
        "link": ast.literal_eval(found.group(2)),
    }


def _interventions(log_dir: Path) -> dict:
    statuses: Counter[str] = Counter()
    solve_us = []
    for path in log_dir.glob("interventions-*.jsonl"):
        for line in path.read_text().splitlines():
            record = json.loads(line)
            statuses[record["status"]] += 1
            solve_us.append(record.get("solve_time_us", 0.0))
    solve_us.sort()
    return {
        "lines": sum(statuses.values()),
        "statuses": dict(statuses),
        "median_solve_us": solve_us[len(solve_us) // 2] if solve_us else None,
    }


def _stop(process: subprocess.Popen) -> int:
    if process.poll() is None:
        process.send_signal(signal.SIGTERM)
        try:
            process.wait(timeout=_STOP_GRACE_S)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait()
    return process.returncode


def run_condition(
    peer: str,
    rate_hz: float,
    tracks: int,
    duration_s: float,
    warmup_s: float,
    adsb_rate: float | None = None,
    max_tracks: int | None = None,
    work_dir: Path | None = None,
    profiler=None,
    busy_poll_s: float = 0.0,
) -> dict:
    """One peer (``daemon``, ``raw`` or ``mavlink`` echo) measured by one probe.

    Parameters
    ----------
    busy_poll_s : float
        The daemon's ``--busy-poll`` (0: as a user starts it, never spinning).
    profiler : callable, optional
        ``profiler(pid, seconds)`` is called with the peer's pid once the probe runs
        (py-spy attaching); returns a handle with ``.wait()``.
    """
    with tempfile.TemporaryDirectory(prefix="rta-bench-") as tmp_name:
        tmp = Path(work_dir or tmp_name)
        tmp.mkdir(parents=True, exist_ok=True)
        port = free_udp_port()
        mission = bench_mission("c3bf", max_tracks=max_tracks)
        link = mission.mavlink.model_copy(
            update={
                "autopilot_url": f"udpin:127.0.0.1:{port}",
                "rta_url": f"udpout:127.0.0.1:{port}",
            }
        )
        config = write_mission(
            mission.model_copy(update={"mavlink": link, "traffic": []}), tmp / "mission.yaml"
        )
        result_path = tmp / "probe.json"
        probe_cmd = [
            sys.executable,
            str(SCRIPT),
            "_probe",
            "--config",
            str(config),
            "--port",
            str(port),
            "--rate-hz",
            str(rate_hz),
            "--duration-s",
            str(duration_s),
            "--warmup-s",
            str(warmup_s),
            "--tracks",
            str(tracks),
            "--threats",
            str(THREATS),
            "--result",
            str(result_path),
        ]
        if adsb_rate is not None:
            probe_cmd += ["--adsb-rate", str(adsb_rate)]
        log_dir = tmp / "logs"
        log_dir.mkdir()
        if peer == "daemon":
            peer_cmd = daemon_command(config, log_dir, busy_poll_s)
        else:
            peer_cmd = [
                sys.executable,
                str(SCRIPT),
                "_echo",
                "--port",
                str(port),
                "--mode",
                peer,
                "--config",
                str(config),
            ]
        probe = subprocess.Popen(
            probe_cmd, stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True
        )
        peer_err = tmp / "peer.stderr"
        profile = None
        try:
            if probe.stdout.readline().strip() != "bound":
                raise RuntimeError(f"the probe did not start: {probe_cmd}")
            with peer_err.open("w") as err:
                process = subprocess.Popen(peer_cmd, stdout=subprocess.DEVNULL, stderr=err)
            try:
                probe.stdin.write(f"{process.pid}\n")
                probe.stdin.flush()
                if profiler is not None:
                    profile = profiler(process.pid, warmup_s + duration_s)
                code = probe.wait(timeout=60.0 + 2 * (warmup_s + duration_s))
                if profile is not None:
                    profile.wait()
            finally:
                peer_code = _stop(process)
        finally:
            if probe.poll() is None:
                probe.kill()
                probe.wait()
            probe.stdin.close()
            probe.stdout.close()
        stderr = peer_err.read_text()
        if code != 0 or not result_path.exists():
            raise RuntimeError(
                f"the probe failed with code {code}: {' '.join(probe_cmd)}; the peer "
                f"({' '.join(peer_cmd)}) exited with {peer_code}, its stderr ends:\n"
                f"{stderr[-1500:]}"
            )
        result = json.loads(result_path.read_text())
        result["peer"] = peer
        result["busy_poll_s"] = busy_poll_s if peer == "daemon" else 0.0
        result["peer_exit_code"] = peer_code
        if peer == "daemon":
            stopped = parse_stop_line(stderr)
            result["daemon"] = stopped
            result["interventions"] = _interventions(log_dir)
            if stopped is not None:
                rx = stopped["link"].get("rx_datagrams", 0)
                result["datagrams_lost"] = result["datagrams_sent"] - rx
            else:
                result["daemon_stderr_tail"] = stderr[-2000:]
        return result


def measure_latency(conditions, duration_s: float, warmup_s: float) -> dict:
    """Latency of every condition, the echo baselines first, in one run."""
    out = {}
    for name, peer, rate_hz, tracks, busy_poll_s in conditions:
        out[name] = run_condition(
            peer, rate_hz, tracks, duration_s, warmup_s, busy_poll_s=busy_poll_s
        )
    baseline = out.get("echo-mavlink") or out.get("echo-raw")
    for entry in out.values():
        lat = entry["latency_us"]
        base = baseline["latency_us"] if baseline else None
        entry["median_minus_mavlink_echo_us"] = (
            lat.get("median_us", 0.0) - base["median_us"] if base and lat.get("n") else None
        )
        entry["meets_target"] = bool(
            lat.get("n") and lat["p99_us"] <= LATENCY_TARGET_US and entry["dropped"] == 0
        )
    return {
        "duration_s": duration_s,
        "warmup_s": warmup_s,
        "threats": THREATS,
        "target_p99_us": LATENCY_TARGET_US,
        "conditions": out,
    }


def measure_ingestion(rates, duration_s: float, warmup_s: float) -> dict:
    """Ramp the ADS-B rate over :data:`INGEST_TRACKS` addresses with 100 Hz setpoints.

    The ramp stops after the first rate at which datagrams are lost.
    """
    steps = {}
    for rate in rates:
        r = run_condition(
            "daemon",
            100.0,
            INGEST_TRACKS,
            duration_s,
            warmup_s,
            adsb_rate=float(rate),
            max_tracks=INGEST_MAX_TRACKS,
        )
        lat = r["latency_us"]
        r["no_loss"] = r.get("datagrams_lost") == 0
        r["meets_latency"] = bool(
            lat.get("n") and lat["p99_us"] <= LATENCY_TARGET_US and r["dropped"] == 0
        )
        steps[str(rate)] = r
        if not r["no_loss"]:
            break
    first = next(iter(steps.values()))["latency_us"].get("median_us")
    for r in steps.values():
        median = r["latency_us"].get("median_us")
        r["median_vs_lowest_rate"] = median / first if median and first else None
    lossless = [int(k) for k, v in steps.items() if v["no_loss"]]
    sustained = [int(k) for k, v in steps.items() if v["no_loss"] and v["meets_latency"]]
    return {
        "tracks": INGEST_TRACKS,
        "max_tracks": INGEST_MAX_TRACKS,
        "setpoint_hz": 100.0,
        "duration_s": duration_s,
        "warmup_s": warmup_s,
        "steps": steps,
        "max_lossless_rate": max(lossless) if lossless else None,
        "max_sustained_rate": _largest_prefix(rates, steps),
        "max_rate_meeting_both": max(sustained) if sustained else None,
    }


def _largest_prefix(rates, steps) -> int | None:
    """The highest rate below which every step met both criteria (a ramp's answer)."""
    best = None
    for rate in rates:
        s = steps.get(str(rate))
        if s is None:
            break
        if not (s["no_loss"] and s["meets_latency"]):
            break
        best = rate
    return best
