"""TlogWriter files read back by pymavlink's mavutil and by mavlogdump.py."""

import struct
import subprocess
import sys
import time
from pathlib import Path

import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mavlink2

from mavio import SecureMAVLink, TlogWriter

KEY = bytes(range(32))
T0_UNIX_S = 1_700_000_000.25


def sent_messages():
    """Messages as an endpoint leaves them after sending: packed, one of them signed."""
    plain = SecureMAVLink(None, 1, 1)
    signed = SecureMAVLink(None, 1, 191, signing_key=KEY)
    out = []
    for i in range(3):
        msg = plain.heartbeat_encode(mavlink2.MAV_TYPE_FIXED_WING, 0, 0, 0, 0)
        plain.encode_frame(msg)
        out.append(msg)
        msg = plain.attitude_encode(10 * i, 0.1, 0.2, 0.3, 0, 0, 0)
        plain.encode_frame(msg)
        out.append(msg)
    msg = signed.set_attitude_target_encode(40, 1, 1, 128, [1, 0, 0, 0], 0.1, 0.2, 0.3, 0.6)
    signed.encode_frame(msg)
    out.append(msg)
    return out


def read_back(path, monkeypatch):
    monkeypatch.setenv("MAVLINK20", "1")  # mavutil switches to MAVLink 2 via the environment
    log = mavutil.mavlink_connection(str(path))
    try:
        got = []
        while (msg := log.recv_match()) is not None:
            got.append(msg)
        return got
    finally:
        log.close()


def test_tlog_is_read_back_by_mavutil(tmp_path, monkeypatch):
    path = tmp_path / "flight.tlog"
    messages = sent_messages()
    with TlogWriter(path) as log:
        for i, msg in enumerate(messages):
            log.write(msg, t_unix_s=T0_UNIX_S + 0.1 * i)
        assert log.records == len(messages)
    assert log.closed
    got = read_back(path, monkeypatch)
    assert [m.get_type() for m in got] == [m.get_type() for m in messages]
    assert [bytes(m.get_msgbuf()) for m in got] == [bytes(m.get_msgbuf()) for m in messages]
    for i, m in enumerate(got):
        assert m._timestamp == pytest.approx(T0_UNIX_S + 0.1 * i, abs=1e-6)
    assert got[-1].body_yaw_rate == pytest.approx(0.3)


def test_tlog_record_layout(tmp_path):
    msg = sent_messages()[0]
    path = tmp_path / "one.tlog"
    with TlogWriter(path) as log:
        log.write(msg, t_unix_s=1.5)
    data = path.read_bytes()
    assert struct.unpack(">Q", data[:8]) == (1_500_000,)
    assert data[8:] == bytes(msg.get_msgbuf())


class FakeClock:
    """A monotonic clock the test moves by hand (s)."""

    def __init__(self) -> None:
        self.now_s = 100.0

    def __call__(self) -> float:
        return self.now_s


def test_tlog_reaches_the_disk_within_the_flush_interval(tmp_path, monkeypatch):
    path = tmp_path / "live.tlog"
    clock = FakeClock()
    log = TlogWriter(path, flush_interval_s=0.5, clock=clock)
    try:
        messages = sent_messages()
        for msg in messages[:4]:
            log.write(msg)
        log.flush_if_due()
        assert path.read_bytes() == b"", "within the interval the records wait in the buffer"
        clock.now_s += 0.5
        log.flush_if_due()  # what the daemon does on every pass of its loop
        assert len(read_back(path, monkeypatch)) == 4  # as if the process were killed now
        log.write(messages[4])
        clock.now_s += 0.6
        log.write(messages[5])  # a write after the interval flushes too
        assert len(read_back(path, monkeypatch)) == 6
        log.write(messages[6])
    finally:
        log.close()
    assert len(read_back(path, monkeypatch)) == 7, "closing writes the rest"


def test_tlog_with_no_interval_flushes_every_record(tmp_path, monkeypatch):
    path = tmp_path / "unbuffered.tlog"
    log = TlogWriter(path, flush_interval_s=0.0, clock=FakeClock())
    try:
        for count, msg in enumerate(sent_messages()[:3], 1):
            log.write(msg)
            assert len(read_back(path, monkeypatch)) == count
    finally:
        log.close()


def test_tlog_is_dumped_by_mavlogdump(tmp_path):
    script = Path(sys.executable).with_name("mavlogdump.py")
    assert script.exists(), "pymavlink installs mavlogdump.py next to the interpreter"
    path = tmp_path / "dump.tlog"
    with TlogWriter(path) as log:
        for msg in sent_messages():
            log.write(msg, t_unix_s=time.time())
    result = subprocess.run(
        [sys.executable, str(script), str(path)],
        capture_output=True,
        text=True,
        timeout=30,
        check=True,
    )
    for name in ("HEARTBEAT", "ATTITUDE", "SET_ATTITUDE_TARGET"):
        assert name in result.stdout


def test_tlog_refuses_bad_input(tmp_path):
    log = TlogWriter(tmp_path / "x.tlog")
    never_packed = mavlink2.MAVLink_heartbeat_message(1, 0, 0, 0, 0, 3)
    with pytest.raises(ValueError, match="no frame bytes"):
        log.write(never_packed)
    msg = sent_messages()[0]
    with pytest.raises(ValueError, match="t_unix_s"):
        log.write(msg, t_unix_s=float("nan"))
    log.close()
    with pytest.raises(ValueError, match="closed"):
        log.write(msg)
    with pytest.raises(ValueError, match="flush_interval_s"):
        TlogWriter(tmp_path / "y.tlog", flush_interval_s=-1.0)
