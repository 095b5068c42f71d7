"""MAVLink 2 signing end to end, through the real processes (issue 5, items 1 and 2).

With ``mavlink.signing_key_file`` set (relative to the mission file's folder; both
processes run in an empty working folder, so nothing else could resolve it), a
lockstep seed flight goes on while an injector with its own socket throws at the
autopilot's and the daemon's ports: unsigned frames, frames signed with a wrong key,
replays of genuine frames (taken from the daemon's ``.tlog``), forged frames with a
far-future timestamp (pymavlink 2.4.50 stores the timestamp before it checks the
signature, so one of these locks the genuine sender out), genuine frames whose
timestamp bytes were corrupted (the CRC does not cover them), truncated and
byte-flipped genuine frames, and correctly signed frames from the wrong ids. Every
one is refused and counted exactly once under its reason, and the flight is the
same as without them: no missed step, no failsafe, no collision.

A key file that is too open or of the wrong length stops both command lines with
exit code 2 and a message that names the file and the problem; two processes with
different keys never hear each other.
"""

import os
import random
import re
import subprocess
import sys
import time
from collections import Counter
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import common as mavlink2

from fixedwing.mission import load_mission
from tests.support.inject import (
    Injector,
    TlogTail,
    far_future,
    flip_bytes,
    packer,
    source_of,
    truncate,
    with_timestamp,
)
from tests.support.procs import LoopbackPair, check_setpoints, read_tlog, with_sim
from tests.support.report import record

pytestmark = pytest.mark.loopback

ROOT = Path(__file__).resolve().parent.parent
CONFIGS = ROOT / "configs"
STOCK_SIGNING = ROOT / "tests" / "support" / "stock_signing"
KEY = bytes(range(100, 132))
WRONG_KEY = bytes(range(1, 33))
SEED = 55
ROUND_S = 0.02


def write_key(path: Path, data: bytes = KEY, mode: int = 0o600) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(data)
    path.chmod(mode)
    return path


def payload_flip(frame: bytes, rng: random.Random) -> bytes:
    """One payload byte changed: the CRC no longer holds."""
    return flip_bytes(frame[: 10 + frame[1]], rng, 1, start=10) + frame[10 + frame[1] :]


class Attack:
    """One injector's rounds against a signed pair, with what it sent counted by reason."""

    def __init__(self, inj: Injector, tlog: TlogTail) -> None:
        self.inj = inj
        self.tlog = tlog
        self.rng = random.Random(SEED)
        self.to_autopilot: Counter[str] = Counter()
        self.to_daemon: Counter[str] = Counter()
        self.last = {}  # latest genuine frame by (system, component, message id)
        self.vehicle_time_s = 0.0
        self.unsigned_rta = packer(1, 191)
        self.wrong_rta = packer(1, 191, key=WRONG_KEY)
        self.unsigned_ap = packer(1, 1)
        self.wrong_ap = packer(1, 1, key=WRONG_KEY)
        self.keyed_strangers = (packer(1, 190, key=KEY), packer(2, 1, key=KEY))

    def learn(self) -> None:
        for frame in self.tlog.read():
            self.last[source_of(frame)] = frame

    def genuine(self, sysid: int, compid: int, msgid: int) -> bytes | None:
        return self.last.get((sysid, compid, msgid))

    def _ap(self, reason: str, data: bytes) -> None:
        self.inj.to_autopilot(data)
        self.to_autopilot[reason] += 1

    def _dm(self, reason: str, data: bytes) -> None:
        self.inj.to_daemon(data)
        self.to_daemon[reason] += 1

    def round(self) -> None:
        self.learn()
        setpoint = self.genuine(1, 191, mavlink2.MAVLINK_MSG_ID_SET_ATTITUDE_TARGET)
        target = self.genuine(1, 1, mavlink2.MAVLINK_MSG_ID_ATTITUDE_TARGET)
        if setpoint is None or target is None:
            return
        t_ms = int.from_bytes(target[10:14], "little")
        self.vehicle_time_s = t_ms / 1000.0
        # what a hijacker wants the autopilot to fly: hard over, full thrust, this step
        sp = (t_ms, 1, 1, 128, [1, 0, 0, 0], 1.2, 0.5, 0.0, 1.0)
        for mav, reason in (
            (self.unsigned_rta, "rx_unsigned"),
            (self.wrong_rta, "rx_bad_signature"),
        ):
            self._ap(reason, mav.encode_frame(mav.set_attitude_target_encode(*sp)))
        self.wrong_rta.signing.timestamp = far_future()
        forged = self.wrong_rta.encode_frame(self.wrong_rta.set_attitude_target_encode(*sp))
        self._ap("rx_bad_signature", forged)  # far-future forged timestamp
        self._ap("rx_bad_signature", with_timestamp(setpoint, far_future()))  # corrupted
        self._ap("rx_replay", setpoint)
        self._ap("rx_truncated", truncate(setpoint, self.rng))
        self._ap("rx_bad_crc", payload_flip(setpoint, self.rng))
        stranger = self.keyed_strangers[0]
        self._ap("wrong_source", stranger.encode_frame(stranger.set_attitude_target_encode(*sp)))

        # the daemon: a state that would pull the aircraft off its path, traffic on it
        lies = (
            mavlink2.MAVLink_attitude_message(t_ms, 0.8, 0.3, 0.0, 0, 0, 0),
            mavlink2.MAVLink_adsb_vehicle_message(
                0xBADBAD,
                130_213_000,
                775_670_000,
                1,
                1_900_000,
                0,
                0,
                0,
                b"EVIL",
                1,
                0,
                0x1FF,
                1200,
            ),
        )
        for lie in lies:
            self._dm("rx_unsigned", self.unsigned_ap.encode_frame(lie))
            self._dm("rx_bad_signature", self.wrong_ap.encode_frame(lie))
        self.wrong_ap.signing.timestamp = far_future()
        self._dm("rx_bad_signature", self.wrong_ap.encode_frame(lies[0]))
        for msgid in (
            mavlink2.MAVLINK_MSG_ID_ATTITUDE,
            mavlink2.MAVLINK_MSG_ID_ATTITUDE_TARGET,
            mavlink2.MAVLINK_MSG_ID_ADSB_VEHICLE,
        ):
            frame = self.genuine(1, 1, msgid)
            if frame is None:
                continue
            self._dm("rx_replay", frame)
            self._dm("rx_bad_signature", with_timestamp(frame, far_future()))
            self._dm("rx_truncated", truncate(frame, self.rng))
            self._dm("rx_bad_crc", payload_flip(frame, self.rng))
        stranger = self.keyed_strangers[1]
        for lie in lies:
            self._dm("spoofed_source", stranger.encode_frame(lie))


def attacked_signed_flight(tmp_path: Path, env: dict | None = None):
    """The seed crossing flight, signed, under :class:`Attack` until a second before its end."""
    write_key(tmp_path / "keys" / "rta.key")
    mission = load_mission(CONFIGS / "seed-crossing-170.yaml")
    with LoopbackPair(mission, tmp_path, signing_key_file="keys/rta.key", env=env) as pair:
        pair.start()
        with Injector(pair.port, pair.daemon_port()) as inj:
            attack = Attack(inj, TlogTail(pair.tlog()))
            end = time.monotonic() + 120.0
            # stop a second before the flight ends: everything sent is then read by both. The
            # daemon's tlog reaches the disk only every 0.5 s (many steps in lockstep); the
            # autopilot's own telemetry, which reaches us once the keyed stranger is its
            # peer, says where the flight is now
            while (
                max(attack.vehicle_time_s, inj.vehicle_time_ms / 1000.0)
                < mission.sim.duration_s - 1.0
                and pair.autopilot.alive
            ):
                assert time.monotonic() < end, "the signed flight did not end in 120 s"
                attack.round()
                next_round = time.monotonic() + ROUND_S
                while (left := next_round - time.monotonic()) > 0:
                    inj.drain(left)
        result = pair.wait_flight(60.0)
        stats = pair.stop_daemon()
        setpoints = read_tlog(pair.tlog(), {"SET_ATTITUDE_TARGET"})
    return mission, attack, result, stats, setpoints


def summary(attack: Attack, result: dict, stats) -> dict:
    return {
        "sent_to_autopilot": dict(attack.to_autopilot),
        "sent_to_daemon": dict(attack.to_daemon),
        "autopilot_link": result["link"],
        "autopilot_setpoints_rejected": result["setpoints_rejected"],
        "daemon_link": stats.link,
        "daemon_core": stats.core,
        "result": {k: result[k] for k in ("collision", "min_separation_m", "rta_missed_steps",
                                          "failsafe_events", "setpoints", "setpoints_accepted")},
    }  # fmt: skip


@pytest.mark.slow
def test_a_signed_flight_refuses_and_counts_every_forged_frame(tmp_path):
    mission, attack, result, stats, setpoints = attacked_signed_flight(tmp_path)
    record("signing", summary(attack, result, stats))
    assert attack.to_autopilot["rx_replay"] > 50, "too few rounds to mean anything"
    assert result["collision"] is False
    assert result["rta_missed_steps"] == 0, "a genuine answer was refused or lost"
    assert result["failsafe_events"] == 0
    assert result["setpoints_accepted"] >= result["setpoints"]
    for reason in ("rx_unsigned", "rx_bad_signature", "rx_replay", "rx_truncated", "rx_bad_crc"):
        assert result["link"].get(reason, 0) == attack.to_autopilot[reason], reason
        assert stats.link.get(reason, 0) == attack.to_daemon[reason], reason
    assert result["setpoints_rejected"] == {"wrong_source": attack.to_autopilot["wrong_source"]}
    assert stats.core["spoofed_source"] == attack.to_daemon["spoofed_source"]
    assert stats.core["tracks_peak"] == 1, "only the scenario's intruder may become a track"
    assert not check_setpoints(setpoints, mission)


@pytest.mark.slow
def test_the_same_attack_locks_the_daemon_out_of_a_stock_pymavlink_autopilot(tmp_path):
    """Control experiment: with pymavlink's own check (timestamp stored first) it fails.

    Shows that the test above would catch the defect: the first forged far-future
    frame poisons the RTA's stream, every genuine setpoint after it is refused, the
    autopilot falls back to its own setpoints and flies into the intruder.
    """
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(STOCK_SIGNING), str(ROOT)])}
    _, attack, result, stats, _ = attacked_signed_flight(tmp_path, env=env)
    record("signing_stock_pymavlink", summary(attack, result, stats))
    assert result["failsafe_events"] >= 1
    assert result["rta_missed_steps"] > 0.9 * result["setpoints"]
    assert result["setpoints_accepted"] < 0.1 * result["setpoints"]


def test_two_processes_with_different_keys_never_hear_each_other(tmp_path):
    (tmp_path / "ap").mkdir()
    write_key(tmp_path / "ap" / "rta.key")
    mission = with_sim(load_mission(CONFIGS / "seed-crossing-170.yaml"), duration_s=2.0)
    with LoopbackPair(mission, tmp_path / "ap", signing_key_file="rta.key", wait_rta_s=1.0) as ap:
        # the daemon gets its own copy of the mission with another key
        write_key(tmp_path / "rta.key", WRONG_KEY)
        other = LoopbackPair(mission, tmp_path, signing_key_file="rta.key", autopilot_port=ap.port)
        with other:
            other.start_daemon()
            ap.start_autopilot()
            result = ap.wait_flight(60.0)
            stats = other.stop_daemon()
    assert result["setpoints_accepted"] == 0 and result["failsafe_events"] == 0
    assert result["link"].get("rx_messages", 0) == 0
    assert result["link"]["rx_bad_signature"] > 0
    # the autopilot answers only peers it has accepted a message from: not this daemon
    assert stats.link.get("rx_datagrams", 0) == 0
    assert result["link"]["tx_no_peer"] > 0
    assert stats.core.get("setpoints_answered", 0) == 0
    record("signing_mismatched_keys", {"autopilot_link": result["link"], "daemon_link": stats.link})


BAD_KEYS = {
    "group-readable": (KEY, 0o640, r"accessible by group or others \(mode 0o640\)"),
    "31-bytes": (KEY[:31], 0o600, r"holds 31 bytes; expected exactly 32 raw bytes"),
    "33-bytes": (KEY + b"!", 0o600, r"holds 33 or more bytes; expected exactly 32"),
}


COMMANDS = {
    "rta-daemon": (["-m", "rta", "daemon"], ["--log-dir", "logs"]),
    "sim-autopilot": (["-m", "sim_autopilot"], []),
}


@pytest.mark.parametrize("case", sorted(BAD_KEYS))
@pytest.mark.parametrize("command", sorted(COMMANDS))
def test_a_bad_key_file_stops_both_command_lines_with_exit_code_2(tmp_path, command, case):
    data, mode, message = BAD_KEYS[case]
    key = write_key(tmp_path / "rta.key", data, mode)
    mission = load_mission(CONFIGS / "seed-crossing-170.yaml")
    pair = LoopbackPair(mission, tmp_path, signing_key_file="rta.key")
    before, after = COMMANDS[command]
    run = subprocess.run(
        [sys.executable, *before, "--config", str(pair.config), *after],
        cwd=pair.cwd,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert run.returncode == 2, run.stderr
    assert "Traceback" not in run.stderr
    assert str(key) in run.stderr, "the message names the key file (resolved from the mission)"
    assert re.search(message, run.stderr), run.stderr
