"""Framing and decoding of hostile input: truncation, garbage, resynchronisation, fuzz."""

import collections
import random
import socket
import time

import pytest
from pymavlink.dialects.v20 import common as mavlink2

from mavio import MavEndpoint, SecureMAVLink
from mavio.codec import Decoder
from mavio.framing import MAX_FRAME_LEN, StreamFramer, scan_datagram
from tests.support.datagrams import deliver

KEY = bytes(range(32))


def frames(n=3, key=None, sysid=1):
    mav = SecureMAVLink(None, sysid, 1, signing_key=key)
    out = [
        mav.encode_frame(mav.attitude_encode(i, 0.1 * i + 0.05, 0, 0, 0, 0, 0)) for i in range(n)
    ]
    out.append(mav.encode_frame(mav.statustext_encode(mavlink2.MAV_SEVERITY_INFO, b"x" * 50)))
    return out


def decoder(key=None):
    counters = collections.Counter()
    return Decoder(SecureMAVLink(None, 1, 191, signing_key=key), counters), counters


@pytest.fixture
def endpoint():
    ep = MavEndpoint("udpin:127.0.0.1:0", 1, 191)
    yield ep
    ep.close()


@pytest.fixture
def raw():
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        yield s


def test_truncated_datagram_then_a_valid_one(endpoint, raw):
    good = frames(2)
    got = deliver(endpoint, raw, [good[0][:-3], good[1]])
    assert [m.time_boot_ms for m in got] == [1]
    assert endpoint.counters["rx_truncated"] == 1
    assert endpoint.counters["rx_messages"] == 1


def test_a_datagram_never_completes_the_frame_of_the_previous_one(endpoint, raw):
    (frame, *_) = frames(1)
    got = deliver(endpoint, raw, [frame[:15], frame[15:]])
    assert got == []
    assert endpoint.counters["rx_truncated"] == 1
    assert endpoint.counters["rx_bad_data"] == 1  # the tail has no start marker


def test_several_frames_in_one_datagram_and_a_truncated_tail(endpoint, raw):
    good = frames(3)
    got = deliver(endpoint, raw, [good[0] + good[1] + good[2][:9]])
    assert [m.time_boot_ms for m in got] == [0, 1]
    assert endpoint.counters["rx_truncated"] == 1


def test_bad_crc_garbage_unknown_ids_and_mavlink1():
    dec, counters = decoder()
    good = frames(2)
    bad_crc = bytearray(good[0])
    bad_crc[12] ^= 0x01
    unknown = bytearray(good[1])
    unknown[7:10] = (60000).to_bytes(3, "little")  # not in the common dialect
    flags = bytearray(good[1])
    flags[2] = 0x02  # an incompat flag nobody defined
    mav1 = SecureMAVLink(None, 9, 1)
    v1 = mav1.encode_frame(mav1.heartbeat_encode(1, 0, 0, 0, 0), force_mavlink1=True)
    assert dec.datagram(bytes(bad_crc)) == []
    assert dec.datagram(b"\x00\x01\x02 not mavlink") == []
    assert dec.datagram(bytes(unknown)) == []
    assert dec.datagram(bytes(flags)) == []
    (m1,) = dec.datagram(v1)
    assert m1.get_type() == "HEARTBEAT" and m1.get_srcSystem() == 9
    assert counters["rx_bad_crc"] == 1
    assert counters["rx_bad_data"] == 2
    assert counters["rx_unknown_msgid"] == 1
    assert counters["rx_messages"] == 1


def test_payload_longer_than_the_message_is_refused():
    # HEARTBEAT (id 0) is 9 bytes long at most: claim 20 and append a matching CRC
    header = bytes([0xFD, 20, 0, 0, 0, 1, 1, 0, 0, 0])
    crc = mavlink2.x25crc(header[1:] + bytes(20))
    crc.accumulate(bytes([mavlink2.MAVLink_heartbeat_message.crc_extra]))
    too_long = header + bytes(20) + crc.crc.to_bytes(2, "little")
    result, rejects = scan_datagram(too_long)
    assert result == [] and [r.reason for r in rejects] == ["bad_data"]
    assert "at most 9" in rejects[0].detail


def test_stream_resynchronises_after_a_false_start_marker():
    good = frames(4)
    # a false marker that claims a 255-byte payload must not swallow the frames behind it
    data = b"\xfd\xff\x00\x00" + b"".join(good)
    framer = StreamFramer()
    found, _ = framer.feed(data)
    assert [f.data for f in found] == good
    assert framer.buffered == 0


def test_stream_split_byte_by_byte_keeps_a_bounded_buffer():
    good = frames(3, key=KEY)
    dec, counters = decoder(KEY)
    got = []
    for byte in b"\x11\x22" + b"".join(good):
        got += dec.stream("serial", bytes([byte]))
        assert dec.buffered_bytes < MAX_FRAME_LEN
    assert [m.get_type() for m in got] == ["ATTITUDE"] * 3 + ["STATUSTEXT"]
    assert counters["rx_bad_data"] == 2  # one per read that held garbage
    dec.forget("serial")
    assert dec.buffered_bytes == 0


def mutations(rng, genuine):
    """Hostile datagrams: random bytes, marker-rich noise, and mangled genuine frames."""
    kind = rng.randrange(6)
    frame = bytearray(rng.choice(genuine))
    if kind == 0:
        return rng.randbytes(rng.randrange(0, 600))
    if kind == 1:
        noise = bytearray(rng.randbytes(rng.randrange(1, 300)))
        for _ in range(rng.randrange(1, 8)):
            noise[rng.randrange(len(noise))] = rng.choice((0xFD, 0xFE))
        return bytes(noise)
    if kind == 2:  # bit flips
        for _ in range(rng.randrange(1, 4)):
            frame[rng.randrange(len(frame))] ^= 1 << rng.randrange(8)
        return bytes(frame)
    if kind == 3:  # truncation
        return bytes(frame[: rng.randrange(len(frame))])
    if kind == 4:  # splice of pieces
        other = rng.choice(genuine)
        return bytes(frame[: rng.randrange(len(frame))]) + other[rng.randrange(len(other)) :]
    return bytes(frame) * rng.randrange(1, 4)  # replays


def test_fuzz_decoder_never_raises_and_accepts_only_genuine_frames():
    rng = random.Random(20240601)
    keyed = frames(5, key=KEY)
    genuine = keyed + frames(2, key=bytes(32))
    genuine_set = set(genuine)
    dec, counters = decoder(KEY)
    stream_dec, stream_counters = decoder(KEY)
    end = time.monotonic() + 1.0
    n = 0
    while time.monotonic() < end and n < 20000:
        data = mutations(rng, genuine)
        for msg in dec.datagram(data) + stream_dec.stream("tcp", data):
            assert bytes(msg.get_msgbuf()) in genuine_set
            assert msg._signed
        assert stream_dec.buffered_bytes < MAX_FRAME_LEN
        n += 1
    assert n > 500
    rejected = sum(counters[k] for k in counters if k != "rx_messages")
    assert rejected > n // 2
    assert counters["rx_messages"] <= len(keyed)  # each genuine frame accepted at most once
    assert stream_counters["rx_messages"] <= len(keyed)
    assert {"rx_bad_crc", "rx_bad_data", "rx_truncated", "rx_replay", "rx_bad_signature"} <= set(
        counters
    )


def test_fuzz_over_udp_poll_never_raises(endpoint, raw):
    rng = random.Random(7)
    genuine = frames(5)
    for _ in range(10):  # in batches: a burst could overflow the socket's receive buffer
        deliver(endpoint, raw, [mutations(rng, genuine) for _ in range(30)])
    assert endpoint.counters["rx_datagrams"] == 300
    assert endpoint.counters["rx_bad_data"] + endpoint.counters["rx_bad_crc"] > 0


def test_stream_garbage_megabyte_keeps_the_buffer_bounded():
    rng = random.Random(3)
    dec, counters = decoder()
    for _ in range(64):
        chunk = bytearray(rng.randbytes(16384))
        for i in range(0, len(chunk), 97):
            chunk[i] = 0xFD
        dec.stream("serial", bytes(chunk))
        assert dec.buffered_bytes < MAX_FRAME_LEN
    assert counters["rx_messages"] == 0
    assert counters["rx_bad_data"] + counters["rx_unknown_msgid"] + counters["rx_bad_crc"] > 0
