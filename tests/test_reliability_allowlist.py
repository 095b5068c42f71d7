"""Sender allow-lists without signing, through the real processes (issue 5, item 2).

While a lockstep seed flight goes on, an injector sends the autopilot well-formed
hard-over setpoints from every identity but the RTA's (another component, another
system, the autopilot's own ids, a ground station), and sends the daemon own-state
telemetry, setpoints, an origin and traffic from every identity but the autopilot's,
plus the position of another aircraft as GLOBAL_POSITION_INT (traffic is learnt
from ADSB_VEHICLE only). Each is ignored and counted exactly once, the daemon
logs them at most once per reason every few seconds, and the flight is the same as
without them. Without signing nothing stops a sender that forges the right ids:
that is what the signing tests are for.
"""

import re
import time
from collections import Counter
from pathlib import Path

import pytest

from fixedwing.mission import load_mission
from tests.support.inject import Injector, packer
from tests.support.procs import LoopbackPair, check_setpoints, read_tlog
from tests.support.report import record

pytestmark = [pytest.mark.loopback, pytest.mark.slow]

CONFIGS = Path(__file__).resolve().parent.parent / "configs"
ROUND_S = 0.02
NOT_THE_RTA = ((1, 190), (2, 191), (1, 1), (255, 190))
NOT_THE_AUTOPILOT = ((1, 2), (2, 1), (255, 190))
REPORT_PERIOD_S = 2.0  # rta.daemon.core: one log line per reason every 2 s


def test_setpoints_telemetry_and_traffic_from_the_wrong_senders_change_nothing(tmp_path):
    mission = load_mission(CONFIGS / "seed-oncoming-170.yaml")
    to_autopilot: Counter[str] = Counter()
    to_daemon: Counter[str] = Counter()
    strangers_rta = [packer(*ids) for ids in NOT_THE_RTA]
    strangers_ap = [packer(*ids) for ids in NOT_THE_AUTOPILOT]
    with LoopbackPair(mission, tmp_path) as pair:
        pair.start()
        with Injector(pair.port, pair.daemon_port()) as inj:
            gcs = packer(255, 190)
            hello = gcs.encode_frame(gcs.heartbeat_encode(6, 8, 0, 0, 4))
            inj.wait_telemetry(30.0, poke=hello)  # a ground station's heartbeat: now a peer
            started = time.monotonic()
            end = started + 120.0
            while inj.vehicle_time_ms < (mission.sim.duration_s - 1.0) * 1000:
                assert pair.autopilot.alive and time.monotonic() < end, "the flight stopped"
                t = inj.vehicle_time_ms
                lat, lon, alt = inj.geodetic
                for mav in strangers_rta:
                    sp = mav.set_attitude_target_encode(t, 1, 1, 128, [1, 0, 0, 0], 1.2, 0.5, 0, 1)
                    inj.to_autopilot(mav.encode_frame(sp))
                    to_autopilot["wrong_source"] += 1
                for mav in strangers_ap:
                    for msg in (
                        mav.attitude_encode(t, 0.8, 0.3, 0.0, 0, 0, 0),
                        mav.local_position_ned_encode(t, 500.0, 0, -1000.0, 0, 0, 0),
                        mav.vfr_hud_encode(95.0, 95.0, 0, 0, 0, 0),
                        mav.attitude_target_encode(t, 128, [1, 0, 0, 0], 1.2, 0.5, 0, 1.0),
                        mav.gps_global_origin_encode(lat + 100_000, lon, alt, 0),
                        mav.global_position_int_encode(t, lat, lon, alt, 1000, 0, 0, 0, 0),
                    ):
                        inj.to_daemon(mav.encode_frame(msg))
                        to_daemon["spoofed_source"] += 1
                    if mav.srcSystem != mission.mavlink.system_id:  # ADS-B of another vehicle
                        adsb = mav.adsb_vehicle_encode(
                            0xBAD000 + mav.srcSystem, lat, lon, 1, alt, 0, 0, 0, b"SPOOF", 1, 0,
                            0x1FF, 1200,
                        )  # fmt: skip
                        inj.to_daemon(mav.encode_frame(adsb))
                        to_daemon["spoofed_source"] += 1
                next_round = time.monotonic() + ROUND_S
                while (left := next_round - time.monotonic()) > 0:
                    inj.drain(left)
            wall_s = time.monotonic() - started
        result = pair.wait_flight(60.0)
        stats = pair.stop_daemon()
        daemon_log = pair.daemon.log_text()
        autopilot_log = pair.autopilot.log_text()
        setpoints = read_tlog(pair.tlog(), {"SET_ATTITUDE_TARGET"})
    spoof_lines = len(
        re.findall(r"ignored(?:: the autopilot is [^(]*\([^)]*\))? \(\d+ so far\)", daemon_log)
    )
    observed = {
        "sent_to_autopilot": dict(to_autopilot),
        "sent_to_daemon": dict(to_daemon),
        "autopilot_setpoints_rejected": result["setpoints_rejected"],
        "daemon_core": stats.core,
        "daemon_spoof_log_lines": spoof_lines,
        "autopilot_log_lines_about_wrong_source": autopilot_log.count("wrong_source"),
        "wall_s": round(wall_s, 1),
        "result": {k: result[k] for k in ("collision", "min_separation_m", "rta_missed_steps",
                                          "failsafe_events", "setpoints", "setpoints_accepted")},
    }  # fmt: skip
    record("allowlist", observed)
    assert to_autopilot["wrong_source"] > 100, "too few rounds to mean anything"
    assert result["collision"] is False
    assert result["rta_missed_steps"] == 0 and result["failsafe_events"] == 0
    assert result["setpoints_rejected"] == dict(to_autopilot)
    assert stats.core["spoofed_source"] == to_daemon["spoofed_source"]
    assert stats.core["tracks_peak"] == 1, "only the scenario's intruder is a track"
    assert stats.core.get("bad_own_state", 0) == 0 and stats.core.get("clock_resets", 0) == 0
    # counted every time, logged at most once per reason per report period (and one to start)
    assert 1 <= spoof_lines <= wall_s / REPORT_PERIOD_S + 2
    assert not check_setpoints(setpoints, mission)
