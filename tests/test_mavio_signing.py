"""MAVLink 2 signing: key files, accept/reject policy, replays and pymavlink's timestamp defect.

The defect (pymavlink 2.4.50, ``MAVLink.check_signature``): the frame's timestamp is
stored for its stream *before* the signature is verified. The CRC does not cover the
signature block, so a frame with a forged or corrupted far-future timestamp passes the
CRC, reaches the check, poisons the stream's timestamp and fails; every later genuine
frame then has an "old" timestamp and is refused. ``SecureMAVLink`` verifies first.
``test_stock_check_signature_locks_the_sender_out`` shows the defect in the stock
method; ``test_genuine_sender_survives_forged_and_corrupted_traffic`` passes only with
the fix (with the stock method the genuine frames after the burst are refused).
"""

import os
import socket
import time

import pytest
from pymavlink.dialects.v20 import common as mavlink2

from mavio import MavEndpoint, SecureMAVLink, SigningError, load_signing_key, signing_timestamp
from mavio.signing import MAVLINK_EPOCH_UNIX_S
from tests.support.datagrams import deliver

KEY = bytes(range(32))
OTHER_KEY = bytes(range(1, 33))
FAR_FUTURE = 10 * 365 * 86400 * 100_000  # ten years in signing units (10 us)
DEADLINE_S = 1.0


def packer(key=KEY, sysid=1, compid=1, link_id=0):
    """A sender that only packs frames (the genuine autopilot, or an attacker)."""
    return SecureMAVLink(None, sysid, compid, signing_key=key, link_id=link_id)


def heartbeat_frame(mav):
    msg = mav.heartbeat_encode(
        mavlink2.MAV_TYPE_FIXED_WING, mavlink2.MAV_AUTOPILOT_GENERIC, 0, 0, 0
    )
    return mav.encode_frame(msg)


def frame_timestamp(frame):
    return int.from_bytes(frame[-12:-6], "little")


def with_timestamp(frame, timestamp):
    """The frame with its timestamp bytes replaced (its CRC stays valid, its signature not)."""
    return frame[:-12] + timestamp.to_bytes(6, "little") + frame[-6:]


@pytest.fixture
def receiver():
    ep = MavEndpoint("udpin:127.0.0.1:0", 1, 191, signing_key=KEY)
    yield ep
    ep.close()


@pytest.fixture
def raw():
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        yield s


# ---- key files ------------------------------------------------------------------------------


def write_key(path, data, mode=0o600):
    path.write_bytes(data)
    os.chmod(path, mode)
    return path


def test_key_file_is_loaded(tmp_path):
    assert load_signing_key(write_key(tmp_path / "k", KEY)) == KEY
    assert load_signing_key(str(write_key(tmp_path / "k2", KEY, 0o400))) == KEY


@pytest.mark.parametrize("length", [0, 31, 33, 64])
def test_key_file_of_wrong_length_is_refused(tmp_path, length):
    path = write_key(tmp_path / "short.key", b"k" * length)
    with pytest.raises(SigningError, match=f"{path}.*expected exactly 32") as info:
        load_signing_key(path)
    assert isinstance(info.value, ValueError)


@pytest.mark.parametrize("mode", [0o640, 0o604, 0o620, 0o666])
def test_key_file_accessible_by_others_is_refused(tmp_path, mode):
    path = write_key(tmp_path / "open.key", KEY, mode)
    with pytest.raises(SigningError, match=f"{path}.*group or others .mode {mode:#o}"):
        load_signing_key(path)


def test_missing_key_file_is_refused(tmp_path):
    path = tmp_path / "absent.key"
    with pytest.raises(SigningError, match=f"{path}.*does not exist"):
        load_signing_key(path)


def test_key_path_that_is_a_directory_is_refused(tmp_path):
    os.chmod(tmp_path, 0o700)
    with pytest.raises(SigningError, match="not a regular file"):
        load_signing_key(tmp_path)


def test_endpoint_refuses_a_key_of_wrong_length():
    with pytest.raises(SigningError, match="32 bytes"):
        MavEndpoint("udpin:127.0.0.1:0", 1, 1, signing_key=b"short")


# ---- outgoing -------------------------------------------------------------------------------


def test_outgoing_timestamps_follow_the_wall_clock_and_strictly_increase():
    mav = packer()
    mav.signing.timestamp = 0  # a stale start must not leak onto the wire
    t0 = signing_timestamp()
    stamps = [frame_timestamp(heartbeat_frame(mav)) for _ in range(50)]
    assert all(b > a for a, b in zip(stamps, stamps[1:], strict=False))
    assert t0 <= stamps[0] <= signing_timestamp() + 100
    assert signing_timestamp(MAVLINK_EPOCH_UNIX_S + 1.5) == 150_000


def test_our_signed_frames_verify_with_stock_pymavlink():
    stock = mavlink2.MAVLink(None)
    stock.signing.secret_key = KEY
    msg = stock.decode(bytearray(heartbeat_frame(packer(link_id=7))))
    assert msg.get_type() == "HEARTBEAT" and msg._signed and msg._link_id == 7


# ---- incoming policy ------------------------------------------------------------------------


def test_right_key_is_accepted(receiver):
    sender = MavEndpoint(f"udpout:127.0.0.1:{receiver.local_address[1]}", 1, 1, signing_key=KEY)
    try:
        sender.send(sender.mav.heartbeat_encode(1, 0, 0, 0, 0))
        got = []
        end = time.monotonic() + DEADLINE_S
        while not got and time.monotonic() < end:
            got = receiver.poll(0.02)
    finally:
        sender.close()
    assert len(got) == 1 and got[0]._signed
    assert receiver.counters["rx_messages"] == 1


def test_wrong_key_is_rejected(receiver, raw):
    assert deliver(receiver, raw, [heartbeat_frame(packer(OTHER_KEY))]) == []
    assert receiver.counters["rx_bad_signature"] == 1
    assert receiver.peers == []


def test_unsigned_is_rejected_when_a_key_is_set(receiver, raw):
    plain = SecureMAVLink(None, 1, 1)
    v1 = plain.encode_frame(plain.heartbeat_encode(1, 0, 0, 0, 0), force_mavlink1=True)
    assert deliver(receiver, raw, [heartbeat_frame(plain), v1]) == []
    assert receiver.counters["rx_unsigned"] == 2
    assert receiver.counters["rx_messages"] == 0


def test_without_a_key_signed_and_unsigned_are_accepted(raw):
    with MavEndpoint("udpin:127.0.0.1:0", 1, 191) as open_ep:
        plain = SecureMAVLink(None, 1, 1)
        got = deliver(open_ep, raw, [heartbeat_frame(plain), heartbeat_frame(packer(OTHER_KEY))])
        assert len(got) == 2
        assert open_ep.counters["rx_signed_unverified"] == 1


def test_replayed_datagram_is_rejected(receiver, raw):
    sender = packer()
    captured = heartbeat_frame(sender)
    assert len(deliver(receiver, raw, [captured])) == 1
    assert deliver(receiver, raw, [captured]) == []
    assert receiver.counters["rx_replay"] == 1
    newer = heartbeat_frame(sender)
    assert len(deliver(receiver, raw, [newer, captured])) == 1
    assert receiver.counters["rx_replay"] == 2


def test_new_stream_more_than_a_minute_old_is_rejected(receiver, raw):
    stale = packer()
    stale.refresh_timestamp = lambda: None  # keep the clock we set
    stale.signing.timestamp = signing_timestamp(time.time() - 120.0)
    assert deliver(receiver, raw, [heartbeat_frame(stale)]) == []
    assert receiver.counters["rx_replay"] == 1


# ---- the pymavlink defect -------------------------------------------------------------------


def forged_and_corrupted(sender):
    """What an attacker or a bad link produces for the genuine sender's stream (1, 1, link 0)."""
    attacker = packer(OTHER_KEY)
    attacker.refresh_timestamp = lambda: None
    attacker.signing.timestamp = signing_timestamp() + FAR_FUTURE
    forged = heartbeat_frame(attacker)  # wrong key, far-future timestamp
    genuine = [heartbeat_frame(sender) for _ in range(4)]
    future_ts = [
        with_timestamp(f, frame_timestamp(f) + FAR_FUTURE + i) for i, f in enumerate(genuine)
    ]
    truncated = [f[:n] for f, n in zip(genuine, (5, 12, len(genuine[0]) - 1, 20), strict=True)]
    flipped = [bytes(f[:12]) + bytes([f[12] ^ 0xFF]) + bytes(f[13:]) for f in genuine]
    return [forged, *future_ts, *truncated, *flipped]


def test_genuine_sender_survives_forged_and_corrupted_traffic(receiver, raw):
    sender = packer()
    assert len(deliver(receiver, raw, [heartbeat_frame(sender)])) == 1
    assert deliver(receiver, raw, forged_and_corrupted(sender)) == []

    # With pymavlink's own check_signature the stream timestamp now lies ten years
    # ahead and these genuine frames are refused as replays (see the next test).
    got = deliver(receiver, raw, [heartbeat_frame(sender) for _ in range(3)])
    assert len(got) == 3, f"genuine sender locked out: {receiver.counters}"
    assert receiver.counters["rx_bad_signature"] == 5
    assert receiver.counters["rx_truncated"] == 4
    assert receiver.counters["rx_bad_crc"] == 4
    assert receiver.counters["rx_replay"] == 0
    assert len(receiver.mav.signing.stream_timestamps) == 1  # forgeries stored nothing


@pytest.mark.parametrize("check", ["stock", "fixed"])
def test_stock_check_signature_locks_the_sender_out(check):
    mav = SecureMAVLink(None, 1, 191, signing_key=KEY)
    if check == "stock":
        mav.check_signature = mavlink2.MAVLink.check_signature.__get__(mav)
    sender = packer()
    mav.decode(bytearray(heartbeat_frame(sender)))
    corrupted = heartbeat_frame(sender)
    corrupted = with_timestamp(corrupted, frame_timestamp(corrupted) + FAR_FUTURE)
    with pytest.raises(mavlink2.MAVError, match="Invalid signature"):
        mav.decode(bytearray(corrupted))
    genuine = bytearray(heartbeat_frame(sender))
    if check == "stock":
        with pytest.raises(mavlink2.MAVError, match="Invalid signature"):
            mav.decode(genuine)  # pymavlink fixed the defect if this fails: retire the override
    else:
        assert mav.decode(genuine).get_type() == "HEARTBEAT"
