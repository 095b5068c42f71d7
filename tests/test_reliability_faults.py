"""Link and process faults between the real processes (issue 5, item 4).

Every flight here goes through :class:`~tests.support.relay.UdpRelay` on 127.0.0.1,
which forwards the daemon's and the autopilot's datagrams with seeded loss, delay,
reordering, and switches that cut a direction or some message types during a window
of vehicle time. For each case the test checks what the daemon emitted (setpoints
as the relay saw them, STATUSTEXT, its final counters), what the autopilot did (its
result: missed steps, failsafe events) and the collision flag; every setpoint in the
daemon's ``.tlog`` must be finite and inside the limits.

Flights are in lockstep wherever the fault does not need the clock (reordering,
drop-outs, cuts, an autopilot restart), so their outcome does not depend on how
busy the machine is. Delay, heavy loss and a daemon restart need real time: there
delays are given on the aircraft's clock (a run at ``--speed S`` waits ``delay / S``
on the wall clock, so the aircraft sees the delay asked for), and failsafe counts,
which then depend on the machine keeping pace, are recorded rather than asserted.
``RTA_FAULT_SPEED`` (default 5) sets ``S`` for the seed scenarios, which fly their
first 30 s (every encounter of the seed is over by 25 s); ``RTA_FAULT_FULL=1`` flies
their whole 50 s. With ``RTA_FAULT_SPEED=1 RTA_FAULT_FULL=1`` they fly with a real
50 ms delay.

Daemon killed and restarted mid-flight, and setpoints from a wrong component, are
also in ``tests/test_faults.py``; here the restart is flown on a seed encounter to
see its collision flag.
"""

import os
import time
from dataclasses import dataclass, field
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import common as mavlink2

from fixedwing.mission import Mission, load_mission
from rta.loopback import free_udp_port
from tests.support.procs import LoopbackPair, check_setpoints, read_json, read_tlog, with_sim
from tests.support.relay import TO_AUTOPILOT, TO_DAEMON, UdpRelay
from tests.support.report import record

pytestmark = [pytest.mark.loopback, pytest.mark.slow]

CONFIGS = Path(__file__).resolve().parent.parent / "configs"
SEEDS = sorted(CONFIGS.glob("seed-*-170.yaml"))
CROSSING = CONFIGS / "seed-crossing-170.yaml"
#: The crossing intruder is closest at about 23 s: 32 s of flight see the encounter through.
SHORT_S = 32.0
SEED_SPEED = float(os.environ.get("RTA_FAULT_SPEED", "5"))
SEED_FULL = os.environ.get("RTA_FAULT_FULL", "") == "1"
SEED_SHORT_S = 30.0
SPEED = 5.0
OWN_STATE_IDS = frozenset(
    {
        mavlink2.MAVLINK_MSG_ID_ATTITUDE,
        mavlink2.MAVLINK_MSG_ID_LOCAL_POSITION_NED,
        mavlink2.MAVLINK_MSG_ID_VFR_HUD,
    }
)
ADSB_ID = frozenset({mavlink2.MAVLINK_MSG_ID_ADSB_VEHICLE})


@dataclass
class Flown:
    """What one flight through the relay left behind."""

    mission: Mission
    result: dict
    daemon: dict
    link: dict
    relay: dict
    statustexts: list
    setpoints: list = field(repr=False)
    tlog_problems: list = field(default_factory=list)
    logs: str = field(default="", repr=False)
    extra: dict = field(default_factory=dict)

    def report(self, case: str) -> dict:
        keys = (
            "collision", "min_separation_m", "duration_s", "rta_missed_steps", "failsafe_events",
            "setpoints", "setpoints_accepted", "setpoints_rejected", "infeasible_steps",
        )  # fmt: skip
        data = {
            "result": {k: self.result.get(k) for k in keys},
            "daemon": self.daemon,
            "daemon_link": self.link,
            "relay": self.relay,
            "statustexts": sorted({text for _, text in self.statustexts}),
            **self.extra,
        }
        record(case, data)
        return data


def fly(
    tmp_path: Path,
    mission: Mission,
    lockstep: bool = False,
    speed: float | None = SPEED,
    faults: dict | None = None,
    during=None,
    seed: int = 5,
) -> Flown:
    """Fly ``mission`` through a relay; ``during(relay, pair)`` runs while it flies."""
    port = free_udp_port()
    speed = None if lockstep else speed
    pace = 1.0 if lockstep else 1.0 / speed
    with UdpRelay(port, seed=seed) as relay:
        for direction, values in (faults or {}).items():
            for key, value in values.items():
                setattr(relay.faults[direction], key, value)
        with LoopbackPair(
            mission,
            tmp_path,
            lockstep=lockstep,
            speed=speed,
            daemon_target_port=relay.front_port,
            autopilot_port=port,
        ) as pair:
            pair.start()
            extra = during(relay, pair) if during is not None else None
            result = pair.wait_flight(60.0 + 3.0 * mission.sim.duration_s * pace)
            stats = pair.stop_daemon()
            logs = "\n".join(p.log_text() for p in pair.daemons + pair.autopilots)
            setpoints = [
                msg
                for i in range(len(pair.daemons))
                for msg in read_tlog(pair.tlog(i), {"SET_ATTITUDE_TARGET"})
            ]
    flown = Flown(
        pair.mission,
        result,
        stats.core,
        stats.link,
        {d: dict(c) for d, c in relay.counters.items()},
        list(relay.statustexts),
        list(relay.setpoints),
        check_setpoints(setpoints, mission),
        logs,
        extra or {},
    )
    assert not flown.tlog_problems, flown.tlog_problems[:10]
    assert "Traceback" not in logs, logs[-3000:]
    return flown


def both_ways(**values) -> dict:
    return {TO_AUTOPILOT: dict(values), TO_DAEMON: dict(values)}


# --------------------------------------------------------------------------------------
# Loss, delay, reordering


@pytest.mark.parametrize("path", SEEDS, ids=lambda p: p.stem)
def test_seed_scenarios_end_without_collision_with_5_percent_loss_and_50_ms_delay(tmp_path, path):
    """The acceptance case of issue 5: real time, 5 % loss and 50 ms each way."""
    mission = load_mission(path)
    if not SEED_FULL:
        mission = with_sim(mission, duration_s=SEED_SHORT_S)
    delay_s = 0.050 / SEED_SPEED
    flown = fly(tmp_path, mission, speed=SEED_SPEED, faults=both_ways(loss=0.05, delay_s=delay_s))
    flown.report(f"loss5_delay50_{path.stem}_x{SEED_SPEED:g}_{mission.sim.duration_s:g}s")
    assert flown.result["collision"] is False
    # answers arrive 2 x 50 ms late (so rarely on their own step) and 10 % are lost
    assert flown.result["setpoints_accepted"] > 0.8 * flown.result["setpoints"]
    lost = flown.relay[TO_AUTOPILOT].get("dropped_loss", 0)
    assert 0.03 < lost / flown.relay[TO_AUTOPILOT]["received"] < 0.07


def test_30_percent_loss_costs_half_the_answers_but_no_collision(tmp_path):
    """Real time x5: an answer is missing when the setpoint or the answer is lost."""
    mission = with_sim(load_mission(CROSSING), duration_s=SHORT_S)
    flown = fly(tmp_path, mission, faults=both_ways(loss=0.30))
    flown.report("loss30_seed-crossing")
    result = flown.result
    assert result["collision"] is False
    # 0.7 x 0.7 of the answers get through; the last one is flown until the next
    assert 0.3 * result["setpoints"] < result["setpoints_accepted"] < 0.65 * result["setpoints"]
    assert result["rta_missed_steps"] > 0.35 * result["setpoints"]


def test_answers_lost_before_take_off_delay_it_but_do_not_stall_it(tmp_path):
    """Lockstep; every answer is lost until the boot clock reaches 1 s.

    Before take-off the autopilot repeats its first step until an answer arrives. Its
    boot clock runs meanwhile, so the daemon does not take the repeats for a stopped
    clock and hold (with the clock standing at 0 it held after ``rta.stale_after_s``,
    the repeats went unanswered and take-off waited out the whole ``--wait-rta``,
    30 s). The flight then starts where the clock stands, with every step answered.
    """
    mission = with_sim(load_mission(CROSSING), duration_s=4.0)
    answers = frozenset({mavlink2.MAVLINK_MSG_ID_SET_ATTITUDE_TARGET})

    def during(relay: UdpRelay, pair: LoopbackPair) -> None:
        relay.schedule(1.0, TO_AUTOPILOT, drop_msgids=frozenset())

    flown = fly(
        tmp_path,
        mission,
        lockstep=True,
        faults={TO_AUTOPILOT: {"drop_msgids": answers}},
        during=during,
    )
    assert "RTA answered: taking off" in flown.logs
    assert "no answer from the RTA" not in flown.logs
    assert flown.relay[TO_AUTOPILOT]["dropped_cut"] >= 3
    assert flown.daemon.get("held_clock_stopped", 0) == 0
    result = flown.result
    assert result["rta_missed_steps"] == 0 and result["failsafe_events"] == 0
    assert result["setpoints_accepted"] >= result["setpoints"]
    # the daemon answered the repeats as the clock moved (the relay lost those answers)
    assert len({echo_ms for _, echo_ms in flown.setpoints if echo_ms < 1000}) >= 3


def test_lockstep_with_5_percent_loss_waits_out_each_lost_answer_and_goes_on(tmp_path):
    mission = with_sim(load_mission(CROSSING), duration_s=30.0, lockstep_timeout_s=0.03)
    flown = fly(tmp_path, mission, lockstep=True, faults=both_ways(loss=0.05))
    flown.report("lockstep_loss5_seed-crossing")
    result = flown.result
    assert result["collision"] is False and result["failsafe_events"] == 0
    assert result["rta_missed_steps"] > 0.03 * result["setpoints"]  # each lost answer


def test_reordered_datagrams_change_nothing_that_matters(tmp_path):
    """Lockstep; a fifth of the datagrams each way held back 10 ms, overtaken by the next.

    A held ATTITUDE is overtaken by the next step's only if the daemon's answer and the
    autopilot's next step take less than the hold: 10 ms is several lockstep cycles
    even on a machine where one takes 2 ms (on one such machine a 2 ms hold was never
    overtaken).
    """
    mission = with_sim(load_mission(CROSSING), duration_s=SHORT_S)
    flown = fly(
        tmp_path, mission, lockstep=True, faults=both_ways(reorder=0.2, reorder_hold_s=0.010)
    )
    flown.report("reorder20_seed-crossing")
    assert flown.result["collision"] is False
    assert flown.result["failsafe_events"] == 0 and flown.result["rta_missed_steps"] == 0
    assert flown.daemon.get("own_out_of_order", 0) > 0, "late own state must not win"
    assert flown.daemon.get("clock_resets", 0) == 0
    assert flown.relay[TO_DAEMON]["held_back"] > 500


def test_a_position_streamed_at_2_hz_is_carried_to_each_setpoints_time(tmp_path):
    """Lockstep, seed crossing at 170 m/s; only one LOCAL_POSITION_NED in 24 reaches the
    daemon (about 2 Hz against 50 Hz setpoints, as from an autopilot streaming its
    position at a low rate). The position is then up to 0.46 s (78 m) old at a setpoint,
    still inside ``rta.stale_after_s``. Carried along its velocity, it keeps the aircraft
    on its 100 m barrier (without that: 96.0 m on this flight; with every position:
    100.0 m)."""
    mission = with_sim(load_mission(CROSSING), duration_s=SHORT_S)
    position = mavlink2.MAVLINK_MSG_ID_LOCAL_POSITION_NED
    faults = {TO_DAEMON: {"keep_one_in": {position: 24}}}
    flown = fly(tmp_path, mission, lockstep=True, faults=faults)
    flown.report("position_2hz_seed-crossing")
    assert flown.relay[TO_DAEMON]["dropped_decimated"] >= 0.9 * flown.result["setpoints"]
    assert flown.result["collision"] is False
    assert flown.result["failsafe_events"] == 0 and flown.result["rta_missed_steps"] == 0
    assert flown.daemon.get("held_stale_state", 0) == 0
    assert flown.result["min_separation_m"] == pytest.approx(100.0, abs=0.1)


# --------------------------------------------------------------------------------------
# ADS-B drop-outs


def drop_between(msgids, t0_s: float, t1_s: float | None):
    """A ``during`` that drops ``msgids`` towards the daemon from ``t0_s`` to ``t1_s`` (or on)."""

    def during(relay: UdpRelay, pair: LoopbackPair) -> dict:
        relay.schedule(t0_s, TO_DAEMON, drop_msgids=frozenset(msgids))
        if t1_s is not None:
            relay.schedule(t1_s, TO_DAEMON, drop_msgids=frozenset())
        return {"window_s": [t0_s, t1_s]}

    return during


def test_a_3_s_adsb_dropout_is_bridged_by_prediction(tmp_path):
    """Shorter than rta.track_timeout_s (5 s): the track is predicted on, the filter acts."""
    mission = with_sim(load_mission(CROSSING), duration_s=SHORT_S)
    flown = fly(tmp_path, mission, lockstep=True, during=drop_between(ADSB_ID, 14.0, 17.0))
    flown.report("adsb_dropout_3s_seed-crossing")
    assert flown.result["collision"] is False
    assert flown.result["failsafe_events"] == 0 and flown.result["rta_missed_steps"] == 0
    assert flown.daemon.get("tracks_expired", 0) == 0
    assert flown.relay[TO_DAEMON]["dropped_cut"] >= 5  # 2 Hz for 3 s


def test_an_adsb_dropout_longer_than_the_track_timeout_loses_the_intruder(tmp_path):
    """From 15 s to the end: after rta.track_timeout_s the track expires, and is reported.

    The daemon then filters without the intruder (nothing else tells it the aircraft
    is there): the result's collision flag records what that costs on this geometry.
    """
    mission = with_sim(load_mission(CROSSING), duration_s=SHORT_S)
    flown = fly(tmp_path, mission, lockstep=True, during=drop_between(ADSB_ID, 15.0, None))
    flown.report("adsb_dropout_to_end_seed-crossing")
    assert flown.daemon["tracks_expired"] == 1
    assert "ADS-B track(s) not heard for" in flown.logs
    assert flown.result["failsafe_events"] == 0 and flown.result["rta_missed_steps"] == 0


# --------------------------------------------------------------------------------------
# Telemetry stopped


def test_stopped_telemetry_silences_the_daemon_and_it_says_why(tmp_path):
    """Lockstep; own state cut from 5 to 7 s, then everything cut from 12 to 14 s.

    With ATTITUDE_TARGET still arriving but no own state, the daemon holds (stale
    state) and reports it; with nothing arriving it answers nothing and reports the
    silence. The autopilot flies its own setpoints after offboard_timeout_s (one
    failsafe per cut) and takes the RTA back once it answers again.
    """
    mission = with_sim(load_mission(CROSSING), duration_s=30.0, lockstep_timeout_s=0.2)
    stale_s = mission.rta.stale_after_s
    windows = {"own_state": (5.0, 7.0), "everything": (12.0, 14.0)}

    def during(relay: UdpRelay, pair: LoopbackPair) -> dict:
        t0, t1 = windows["own_state"]
        relay.schedule(t0, TO_DAEMON, drop_msgids=OWN_STATE_IDS)
        relay.schedule(t1, TO_DAEMON, drop_msgids=frozenset())
        t0, t1 = windows["everything"]
        relay.schedule(t0, TO_DAEMON, cut=True)
        relay.schedule(t1, TO_DAEMON, cut=False)
        return {"windows_s": windows}

    flown = fly(tmp_path, mission, lockstep=True, during=during)
    t0, t1 = windows["own_state"]
    quiet_own = [s for s in flown.setpoints if t0 + stale_s + 0.05 <= s[1] / 1000.0 < t1]
    t0, t1 = windows["everything"]
    quiet_all = [s for s in flown.setpoints if t0 + 0.05 <= s[1] / 1000.0 < t1]
    flown.extra.update(setpoints_in_own_state_cut=len(quiet_own), setpoints_in_cut=len(quiet_all))
    flown.report("telemetry_cut_seed-crossing")
    assert not quiet_own, f"setpoints answered on a stale state: {quiet_own[:5]}"
    assert not quiet_all, f"setpoints sent with no telemetry: {quiet_all[:5]}"
    assert flown.daemon["held_stale_state"] > 0
    texts = " | ".join(text for _, text in flown.statustexts)
    assert "RTA holding: own state" in texts and "old" in texts, texts
    assert "RTA holding: no autopilot telemetry for" in texts, texts
    assert "not answering setpoints" in flown.logs
    assert flown.result["failsafe_events"] == 2
    assert flown.result["collision"] is False
    assert flown.result["setpoints_accepted"] > 0.8 * flown.result["setpoints"]


# --------------------------------------------------------------------------------------
# Processes restarted


def test_a_restarted_autopilot_is_recognised_by_its_clock_and_served_again(tmp_path):
    """Lockstep; the autopilot killed at 6 s and started again: a new flight from t = 0."""
    mission = with_sim(load_mission(CROSSING), duration_s=30.0)
    second = tmp_path / "result-2.json"
    port = free_udp_port()
    with UdpRelay(port) as relay:
        with LoopbackPair(
            mission, tmp_path, daemon_target_port=relay.front_port, autopilot_port=port
        ) as pair:
            pair.start()
            relay.wait_vehicle_time(6.0, 60.0, "before the autopilot is killed")
            assert not pair.result_path.exists()
            pair.autopilot.kill()
            killed_at = relay.vehicle_time_s
            pair.start_autopilot(result_path=second)
            result = pair.wait_flight(120.0, result_path=second)
            stats = pair.stop_daemon()
            daemon_log = pair.daemon.log_text()
            setpoints = read_tlog(pair.tlog(), {"SET_ATTITUDE_TARGET"})
    observed = {
        "killed_at_s": killed_at,
        "result": {k: result[k] for k in ("collision", "min_separation_m", "rta_missed_steps",
                                          "failsafe_events", "setpoints", "setpoints_accepted")},
        "daemon": stats.core,
        "daemon_link": stats.link,
    }  # fmt: skip
    record("autopilot_restart_seed-crossing", observed)
    assert stats.core["clock_resets"] == 1
    assert "autopilot clock went back" in daemon_log
    assert result["collision"] is False
    assert result["rta_missed_steps"] == 0 and result["failsafe_events"] == 0
    assert result["setpoints_accepted"] >= result["setpoints"]
    assert not check_setpoints(setpoints, mission)
    assert read_json(second)["duration_s"] == pytest.approx(30.0)


def test_a_daemon_killed_and_restarted_before_the_encounter_still_avoids_it(tmp_path):
    """Real time x3; the daemon killed at 3 s and started again 2 s (simulated) later.

    In lockstep the autopilot would not wait for a silent RTA and fly past the
    encounter before the new daemon is up; in real time the outage is the 2 s plus
    the start-up of the new daemon (recorded: ``first_answer_after_restart_s``), more
    than ``sim.offboard_timeout_s``: one failsafe, then the new daemon takes over.
    """
    mission = with_sim(load_mission(CROSSING), duration_s=SHORT_S)
    speed = 3.0

    def during(relay: UdpRelay, pair: LoopbackPair) -> dict:
        relay.wait_vehicle_time(3.0, 60.0, "before the daemon is killed")
        pair.daemon.kill()
        killed_at = relay.vehicle_time_s
        relay.wait_vehicle_time(killed_at + 2.0, 60.0, "the outage")
        pair.start_daemon()
        end = time.monotonic() + 60.0
        while not relay.setpoints_between(killed_at + 0.1, 1e9):
            assert time.monotonic() < end, "the restarted daemon never answered"
            time.sleep(0.01)
        back_at = relay.setpoints_between(killed_at + 0.1, 1e9)[0][0]
        return {"killed_at_s": killed_at, "first_answer_after_restart_s": back_at}

    flown = fly(tmp_path, mission, speed=speed, during=during)
    data = flown.report("daemon_restart_seed-crossing")
    assert flown.result["collision"] is False
    assert flown.result["failsafe_events"] == 1
    assert data["first_answer_after_restart_s"] > data["killed_at_s"] + 2.0
