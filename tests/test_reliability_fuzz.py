"""Hostile input at both processes' ports while a lockstep flight goes on (issue 5, item 3).

A seeded fuzzer (:mod:`tests.support.fuzz`) throws random bytes, truncated, corrupted
and foreign frames, impossible values with the autopilot's ids, hostile ADS-B (and
10,000 distinct far-away ICAO addresses), floods, times from the far future and past
and setpoints with wrong sources and targets at the autopilot's and the daemon's
ports for a bounded time, while the fuzz mission's intruders keep crossing the path.
Afterwards both processes are alive, their memory has not grown beyond a bound, the
traffic table is within ``rta.max_tracks``, every rejection is counted by reason,
every SET_ATTITUDE_TARGET the daemon sent was finite and inside the limits, and the
aircraft collided with nothing.

``RTA_FUZZ_S`` (default 25) sets the fuzz budget in seconds, ``RTA_FUZZ_SEED`` the seed.
"""

import os
import signal
import time

import pytest

from tests.support.fuzz import Fuzzer
from tests.support.inject import Injector, packer
from tests.support.missions import fuzz_mission
from tests.support.procs import (
    LoopbackPair,
    check_setpoints,
    read_json,
    read_tlog,
    rss_kb,
    udp_drops,
)
from tests.support.report import record

pytestmark = [pytest.mark.loopback, pytest.mark.slow]

FUZZ_S = float(os.environ.get("RTA_FUZZ_S", "25"))
SEED = int(os.environ.get("RTA_FUZZ_SEED", "5"))
#: RSS may grow by this much while fuzzed (allocator arenas, counters); a leak grows without end.
RSS_GROWTH_LIMIT_KB = 40_000
MAX_LOG_LINES = 3000
LINK_REJECTIONS = (
    "rx_bad_data",
    "rx_bad_crc",
    "rx_truncated",
    "rx_unknown_msgid",
    "rx_signed_unverified",
)
DAEMON_REJECTIONS = (
    "spoofed_source",
    "clock_ahead",
    "clock_behind",
    "bad_origin",
    "own_attitude_non_finite",
    "own_attitude_out_of_range",
    "own_position_non_finite",
    "own_position_out_of_range",
    "own_airspeed_non_finite",
    "own_airspeed_out_of_range",
    "setpoint_non_finite",
    "setpoint_thrust_out_of_range",
    "setpoint_without_rates",
    "adsb_lat_lon_out_of_range",
    "adsb_altitude_out_of_range",
    "adsb_invalid_flags",
    "adsb_bad_icao",
    "adsb_too_old",
    "adsb_table_full",
    # kept, at zero velocity in that plane: the position of such a report is good
    "adsb_heading_out_of_range",
    "adsb_speed_out_of_range",
    "adsb_vertical_speed_out_of_range",
)
AUTOPILOT_REJECTIONS = (
    "wrong_source",
    "wrong_target",
    "unsupported_type_mask",
    "non_finite",
    "thrust_out_of_range",
    "from_the_future",
    "stale",
)


def test_fuzz_both_ports_during_a_lockstep_flight(tmp_path):
    mission = fuzz_mission()
    with LoopbackPair(mission, tmp_path, lockstep=True) as pair:
        pair.start()
        with Injector(pair.port, pair.daemon_port()) as inj:
            poke = packer(77, 1).encode_frame(packer(77, 1).heartbeat_encode(6, 8, 0, 0, 0))
            inj.wait_telemetry(30.0, poke=poke)
            while inj.vehicle_time_ms < 2000:
                inj.drain(0.05)
            procs = {"daemon": pair.daemon, "autopilot": pair.autopilot}
            rss_before = {name: rss_kb(p.pid) for name, p in procs.items()}
            t0_ms = inj.vehicle_time_ms
            started = time.monotonic()
            fuzzer = Fuzzer(inj, SEED)
            rounds = fuzzer.run(FUZZ_S)
            fuzz_wall_s = time.monotonic() - started
            inj.drain(0.2)
            t1_ms = inj.vehicle_time_ms
            for name, p in procs.items():
                assert p.alive, f"the {name} died under fuzz:\n{p.log_text()[-3000:]}"
            rss_after = {name: rss_kb(p.pid) for name, p in procs.items()}
            kernel_drops = {name: udp_drops(p.pid) for name, p in procs.items()}
        code = pair.autopilot.stop()  # mid-flight: it writes what it flew, and says it stopped
        assert code == 128 + signal.SIGTERM, pair.autopilot.log_text()[-3000:]
        result = read_json(pair.result_path)
        stats = pair.stop_daemon()
        setpoints = read_tlog(pair.tlog(), {"SET_ATTITUDE_TARGET"})
        daemon_log = pair.daemon.log_text()
        autopilot_log = pair.autopilot.log_text()
    problems = check_setpoints(setpoints, mission)
    observed = {
        "seed": SEED,
        "fuzz_wall_s": round(fuzz_wall_s, 1),
        "rounds": rounds,
        "vehicle_time_fuzzed_s": [t0_ms / 1000, t1_ms / 1000],
        "sent_by_case": dict(fuzzer.sent),
        "injector_send_errors": inj.send_errors,
        "kernel_udp_drops": kernel_drops,
        "rss_kb_before": rss_before,
        "rss_kb_after": rss_after,
        "daemon_core": stats.core,
        "daemon_link": stats.link,
        "autopilot_link": result["link"],
        "autopilot_setpoints_rejected": result["setpoints_rejected"],
        "daemon_setpoints_checked": len(setpoints),
        "setpoint_problems": problems[:20],
        "result": {
            k: result[k]
            for k in (
                "collision",
                "min_separation_m",
                "duration_s",
                "rta_missed_steps",
                "failsafe_events",
                "setpoints",
                "setpoints_accepted",
                "infeasible_steps",
            )
        },  # fmt: skip
    }
    observed["log_lines"] = {
        "daemon": daemon_log.count("\n"),
        "autopilot": autopilot_log.count("\n"),
    }
    record("fuzz", observed)
    print(observed)
    for counters, names in (
        (stats.link, LINK_REJECTIONS),
        (result["link"], LINK_REJECTIONS),
        (stats.core, DAEMON_REJECTIONS),
        (result["setpoints_rejected"], AUTOPILOT_REJECTIONS),
    ):
        missing = [name for name in names if counters.get(name, 0) == 0]
        assert not missing, f"rejections not counted: {missing} in {counters}"
    for name, lines in observed["log_lines"].items():
        # rate-limited: a few lines per reason per interval, not one per rejected message
        assert lines < MAX_LOG_LINES, f"the {name} wrote {lines} log lines under fuzz"
    assert not problems, problems[:20]
    assert len(setpoints) > 0
    assert "Traceback" not in daemon_log and "Traceback" not in autopilot_log
    assert result["collision"] is False, observed["result"]
    for name in rss_before:
        growth = rss_after[name] - rss_before[name]
        assert growth < RSS_GROWTH_LIMIT_KB, f"{name} RSS grew by {growth} kB under fuzz"
    assert stats.core["tracks_peak"] <= mission.rta.max_tracks
