"""The soak flight: a long lockstep flight with hundreds of ADS-B tracks (issue 5, item 5).

:func:`run_soak` flies :func:`~tests.support.missions.soak_mission` (by default 30
simulated minutes, 500 ADS-B aircraft of which 6 are real intruders, the traffic
table bounded at 256 tracks) with both processes on loopback in lockstep, samples
both processes' RSS every few seconds, and returns what a reader needs to judge it:
the result, the daemon's final counters, the RSS samples and their growth after a
warm-up, the setpoint check of the daemon's ``.tlog`` and whether either log holds
a traceback. ``scripts/soak.py`` runs it from the command line and
``tests/test_reliability_soak.py`` asserts on it.
"""

import time
from collections.abc import Callable
from pathlib import Path

from tests.support.missions import soak_mission
from tests.support.procs import LoopbackPair, check_setpoints, read_tlog, rss_kb, udp_drops

__all__ = ["WARM_UP_FRACTION", "run_soak"]

#: RSS growth is measured from the sample at this fraction of the flight (imports,
#: first solver set-up and the table filling up are over by then) to the last one.
WARM_UP_FRACTION = 0.1


def _growth(samples: list[dict], key: str) -> dict:
    values = [s[key] for s in samples if s.get(key) is not None]
    if len(values) < 2:
        return {"first_kb": None, "warm_kb": None, "last_kb": None, "growth_kb": None}
    warm = values[min(len(values) - 1, int(len(values) * WARM_UP_FRACTION))]
    return {
        "first_kb": values[0],
        "warm_kb": warm,
        "max_kb": max(values),
        "last_kb": values[-1],
        "growth_kb": values[-1] - warm,
    }


def run_soak(
    work_dir: Path,
    duration_s: float = 1800.0,
    tracks: int = 500,
    intruders: int = 6,
    max_tracks: int = 256,
    sample_s: float = 5.0,
    timeout_s: float = 3 * 3600.0,
    progress: Callable[[str], None] | None = None,
) -> dict:
    """Fly the soak mission; returns the observations (see the module docstring)."""
    mission = soak_mission(duration_s, tracks, intruders, max_tracks)
    samples: list[dict] = []
    kernel_drops: dict[str, int] = {}
    started = time.monotonic()
    with LoopbackPair(mission, work_dir, lockstep=True) as pair:
        pair.start()
        procs = {"daemon": pair.daemon, "autopilot": pair.autopilot}
        next_sample = started
        while pair.autopilot.alive:
            now = time.monotonic()
            if now - started > timeout_s:
                raise AssertionError(f"the soak flight did not end within {timeout_s:.0f} s")
            if now >= next_sample:
                sample = {"wall_s": round(now - started, 1)}
                for name, proc in procs.items():
                    try:
                        sample[f"{name}_rss_kb"] = rss_kb(proc.pid) if proc.alive else None
                        kernel_drops[name] = udp_drops(proc.pid)
                    except (OSError, AssertionError):  # the process ended between the checks
                        sample[f"{name}_rss_kb"] = None
                samples.append(sample)
                next_sample += sample_s
                if progress is not None and len(samples) % 12 == 1:
                    progress(f"{sample}")
            time.sleep(min(0.5, sample_s))
        wall_s = time.monotonic() - started
        result = pair.wait_flight(60.0)
        daemon_alive = pair.daemon.alive
        stats = pair.stop_daemon()
        logs = {name: proc.log_text() for name, proc in procs.items()}
        tlog = pair.tlog()
        setpoints = read_tlog(tlog, {"SET_ATTITUDE_TARGET"})
        problems = check_setpoints(setpoints, mission)
    return {
        "mission": {
            "name": mission.name,
            "duration_s": duration_s,
            "tracks": tracks,
            "intruders": intruders,
            "max_tracks": max_tracks,
            "adsb_hz": mission.sim.adsb_hz,
        },
        "wall_s": round(wall_s, 1),
        "real_time_factor": round(duration_s / wall_s, 2),
        "daemon_alive_at_end": daemon_alive,
        "result": {
            k: result.get(k)
            for k in (
                "collision",
                "min_separation_m",
                "duration_s",
                "rta_missed_steps",
                "failsafe_events",
                "setpoints",
                "setpoints_accepted",
                "setpoints_rejected",
                "infeasible_steps",
                "intervention_s",
            )
        },
        "intruders_min_separation_m": {
            name: value["min_separation_m"]
            for name, value in result["per_object"].items()
            if name.startswith("icao-B")
        },
        "daemon": stats.core,
        "daemon_link": stats.link,
        "autopilot_link": result["link"],
        "rss": {name: _growth(samples, f"{name}_rss_kb") for name in ("daemon", "autopilot")},
        "samples": samples,
        "kernel_udp_drops": kernel_drops,
        "tlog_bytes": tlog.stat().st_size,
        "setpoints_checked": len(setpoints),
        "setpoint_problems": problems[:20],
        "tracebacks": {name: text.count("Traceback") for name, text in logs.items()},
        "log_lines": {name: text.count("\n") for name, text in logs.items()},
    }
