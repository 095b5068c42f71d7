"""MavEndpoint transports on 127.0.0.1: UDP in/out and multi-peer, TCP, serial (pty), URLs."""

import os
import socket
import time

import pytest
from pymavlink.dialects.v20 import common as mavlink2

from mavio import EndpointError, MavEndpoint, UrlError, parse_url
from mavio.udp import PeerTable

DEADLINE_S = 1.0


def receive(ep, n=1, deadline_s=DEADLINE_S):
    """Poll until ``n`` messages arrived or the deadline passed."""
    got = []
    end = time.monotonic() + deadline_s
    while len(got) < n and time.monotonic() < end:
        got += ep.poll(timeout_s=0.02)
    return got


def heartbeat(ep, type_=mavlink2.MAV_TYPE_FIXED_WING):
    return ep.mav.heartbeat_encode(type_, mavlink2.MAV_AUTOPILOT_GENERIC, 0, 0, 0)


@pytest.fixture
def endpoints():
    opened = []

    def make(url, sysid=1, compid=1, **kwargs):
        ep = MavEndpoint(url, sysid, compid, **kwargs)
        opened.append(ep)
        return ep

    yield make
    for ep in opened:
        ep.close()


def test_udpin_udpout_round_trip_both_ways(endpoints):
    server = endpoints("udpin:127.0.0.1:0", 1, 1)
    port = server.local_address[1]
    client = endpoints(f"udpout:127.0.0.1:{port}", 1, 191)
    assert client.peers == [("127.0.0.1", port)]  # can send before hearing anything
    assert server.peers == []

    client.send(heartbeat(client, mavlink2.MAV_TYPE_ONBOARD_CONTROLLER))
    (msg,) = receive(server)
    assert msg.get_type() == "HEARTBEAT"
    assert (msg.get_srcSystem(), msg.get_srcComponent()) == (1, 191)
    assert msg.type == mavlink2.MAV_TYPE_ONBOARD_CONTROLLER
    assert server.peers == [("127.0.0.1", client.local_address[1])]

    server.send(server.mav.attitude_encode(1234, 0.1, -0.2, 0.3, 0.0, 0.0, 0.0))
    (reply,) = receive(client)
    assert reply.get_type() == "ATTITUDE"
    assert reply.time_boot_ms == 1234
    assert reply.roll == pytest.approx(0.1)
    assert server.counters["tx_messages"] == 1
    assert client.counters["tx_messages"] == 1
    assert client.counters["rx_messages"] == server.counters["rx_messages"] == 1


def test_udpout_to_a_loopback_address_listens_on_loopback_only(endpoints):
    """A link to a local autopilot must not take datagrams from other hosts (a black-box
    audit found the socket bound to every interface, 0.0.0.0, as pymavlink binds it)."""
    server = endpoints("udpin:127.0.0.1:0", 1, 1)
    client = endpoints(f"udpout:127.0.0.1:{server.local_address[1]}", 1, 191)
    assert client.local_address[0] == "127.0.0.1"


def test_mav_send_helpers_go_through_the_endpoint(endpoints):
    server = endpoints("udpin:127.0.0.1:0")
    client = endpoints(f"udpout:127.0.0.1:{server.local_address[1]}", 1, 191)
    client.mav.statustext_send(mavlink2.MAV_SEVERITY_INFO, b"hello")
    (msg,) = receive(server)
    assert msg.get_type() == "STATUSTEXT" and msg.text == "hello"
    assert client.counters["tx_messages"] == 1


def test_a_forwarded_frame_arrives_as_it_was_sent_signature_included(endpoints):
    """A router passes frames on unchanged: the receiver sees the first sender's ids,
    sequence number and signature, and verifies the signature with the shared key."""
    key = bytes(range(32))
    router_in = endpoints("udpin:127.0.0.1:0", 1, 191, signing_key=key)
    autopilot = endpoints(f"udpout:127.0.0.1:{router_in.local_address[1]}", 1, 1, signing_key=key)
    controller = endpoints("udpin:127.0.0.1:0", 1, 196, signing_key=key)
    router_out = endpoints(
        f"udpout:127.0.0.1:{controller.local_address[1]}", 1, 191, signing_key=key
    )
    for _ in range(3):
        autopilot.send(autopilot.mav.attitude_encode(1234, 0.1, -0.2, 0.3, 0.0, 0.0, 0.0))
    received = receive(router_in, n=3)
    assert len(received) == 3
    for msg in received:
        router_out.forward(msg)
    forwarded = receive(controller, n=3)
    assert [bytes(m.get_msgbuf()) for m in forwarded] == [bytes(m.get_msgbuf()) for m in received]
    assert [(m.get_srcSystem(), m.get_srcComponent()) for m in forwarded] == [(1, 1)] * 3
    assert [m.get_seq() for m in forwarded] == [0, 1, 2]
    assert controller.counters["rx_messages"] == 3 and controller.counters["rx_bad_signature"] == 0
    assert router_out.counters["tx_messages"] == 3


def test_udpin_answers_every_peer(endpoints):
    server = endpoints("udpin:127.0.0.1:0")
    port = server.local_address[1]
    a = endpoints(f"udpout:127.0.0.1:{port}", 1, 191)
    b = endpoints(f"udpout:127.0.0.1:{port}", 2, 191)
    a.send(heartbeat(a))
    b.send(heartbeat(b))
    assert len(receive(server, n=2)) == 2
    assert sorted(port for _, port in server.peers) == sorted(
        [a.local_address[1], b.local_address[1]]
    )

    server.send(heartbeat(server))
    assert [m.get_type() for m in receive(a)] == ["HEARTBEAT"]
    assert [m.get_type() for m in receive(b)] == ["HEARTBEAT"]
    assert server.counters["tx_messages"] == 1


def test_udpin_without_peers_counts_tx_no_peer(endpoints):
    server = endpoints("udpin:127.0.0.1:0")
    server.send(heartbeat(server))
    assert server.counters["tx_no_peer"] == 1
    assert server.counters["tx_messages"] == 0


def test_peers_are_learned_only_from_accepted_messages(endpoints):
    server = endpoints("udpin:127.0.0.1:0")
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as raw:
        raw.sendto(b"\xfd\x09garbage that is not MAVLink", server.local_address)
        end = time.monotonic() + DEADLINE_S
        while server.counters["rx_datagrams"] < 1 and time.monotonic() < end:
            server.poll(0.02)
    assert server.counters["rx_datagrams"] == 1
    assert server.peers == []


def test_peer_table_is_bounded_and_forgets_silent_peers():
    now = [0.0]
    table = PeerTable(timeout_s=10.0, max_peers=3, clock=lambda: now[0])
    for i in range(3):
        assert table.heard(("10.0.0.1", 1000 + i)) is None
        now[0] += 1.0
    table.heard(("10.0.0.1", 1000))  # heard again: now the newest
    assert table.heard(("10.0.0.1", 2000)) == ("10.0.0.1", 1001)  # longest ago goes
    assert len(table) == 3
    now[0] = 12.5  # 1002 was heard at t=2 s, 1000 at t=3 s, 2000 at t=3 s
    assert table.current() == [("10.0.0.1", 1000), ("10.0.0.1", 2000)]
    now[0] = 100.0
    assert table.current() == []


def test_peer_timeout_must_be_positive():
    with pytest.raises(ValueError, match="peer_timeout_s"):
        MavEndpoint("udpin:127.0.0.1:0", 1, 1, peer_timeout_s=0.0)


def test_send_never_raises_on_network_errors(endpoints):
    ep = endpoints("udpout:255.255.255.255:14550")  # broadcast without SO_BROADCAST: EACCES
    ep.send(heartbeat(ep))
    assert ep.counters["tx_error"] == 1
    assert ep.counters["tx_messages"] == 0


def test_bind_error_names_the_url(endpoints):
    first = endpoints("udpin:127.0.0.1:0")
    url = f"udpin:127.0.0.1:{first.local_address[1]}"
    with pytest.raises(EndpointError, match=f"{url}: cannot bind") as info:
        MavEndpoint(url, 1, 1)
    assert isinstance(info.value, OSError)


@pytest.mark.parametrize(
    "url",
    ["", "udpin:14550", "udp:127.0.0.1", "udpout:127.0.0.1:0", "udpin:127.0.0.1:70000",
     "tcp:localhost:port", "http://x:1", "bogus:1.2.3.4:5", "/dev/ttyUSB0,fast", "udpin::1"],
)  # fmt: skip
def test_invalid_url_is_named_with_the_accepted_forms(url):
    with pytest.raises(UrlError, match="invalid MAVLink URL") as info:
        MavEndpoint(url, 1, 1)
    assert isinstance(info.value, ValueError)
    assert repr(url) in str(info.value)
    for form in ("udpin:HOST:PORT", "udpout:HOST:PORT", "tcp:HOST:PORT", "tcpin:HOST:PORT"):
        assert form in str(info.value)


def test_url_forms_parse_as_pymavlink_reads_them():
    assert parse_url("udp:0.0.0.0:14550").kind == "udpin"
    assert parse_url("udpout:localhost:14550").port == 14550
    serial = parse_url("/dev/ttyUSB0,57600")
    assert (serial.kind, serial.device, serial.baud) == ("serial", "/dev/ttyUSB0", 57600)
    assert parse_url("/dev/ttyACM0").baud == 115200
    assert parse_url("tcpin:127.0.0.1:0").kind == "tcpin"


def test_closed_endpoint_refuses_poll_and_send(endpoints):
    ep = endpoints("udpin:127.0.0.1:0")
    ep.close()
    ep.close()
    with pytest.raises(ValueError, match="closed"):
        ep.poll()
    with pytest.raises(ValueError, match="closed"):
        ep.send(heartbeat(ep))


def test_tcp_round_trip_and_resynchronisation(endpoints):
    server = endpoints("tcpin:127.0.0.1:0")
    port = server.local_address[1]
    client = endpoints(f"tcp:127.0.0.1:{port}", 1, 191)
    client.send(heartbeat(client))
    (msg,) = receive(server)
    assert msg.get_srcComponent() == 191
    server.send(server.mav.attitude_encode(7, 0, 0, 0, 0, 0, 0))
    (reply,) = receive(client)
    assert reply.time_boot_ms == 7

    # a raw second client: a false start marker, then frames split byte by byte
    packer = MavEndpoint("udpin:127.0.0.1:0", 3, 1)
    try:
        frames = [packer.mav.encode_frame(heartbeat(packer)) for _ in range(3)]
    finally:
        packer.close()
    with socket.create_connection(("127.0.0.1", port), timeout=1.0) as raw:
        raw.sendall(b"\x00\xfd\xff\x00noise")
        for byte in b"".join(frames):
            raw.send(bytes([byte]))
        got = receive(server, n=3)
    assert [m.get_srcSystem() for m in got] == [3, 3, 3]
    assert server.counters["rx_bad_data"] >= 1
    assert server.buffered_bytes == 0


def test_a_tcp_autopilot_that_is_not_up_yet_is_waited_for(endpoints, caplog):
    """Before, the daemon exited when it started before the autopilot's TCP server (an
    audit: the aircraft then flew head-on into an intruder without the RTA)."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]  # bound, not listening: connection refused
        with caplog.at_level("WARNING", logger="mavio"):
            client = endpoints(f"tcp:127.0.0.1:{port}", 1, 191)
    assert client.peers == []
    assert client.counters["reconnect_failed"] == 1
    assert f"tcp:127.0.0.1:{port}: cannot connect to 127.0.0.1:{port}" in caplog.text
    assert "trying again every 1 s" in caplog.text
    client._transport.reconnect_interval_s = 0.0  # retry at once instead of once a second
    server = endpoints(f"tcpin:127.0.0.1:{port}")
    end = time.monotonic() + DEADLINE_S
    with caplog.at_level("INFO", logger="mavio"):
        while not client.peers and time.monotonic() < end:
            client.poll(0.02)
    assert f"tcp:127.0.0.1:{port}: connected" in caplog.text
    client.send(heartbeat(client))
    assert [m.get_type() for m in receive(server)] == ["HEARTBEAT"]
    assert client.counters["reconnects"] == 0  # the first connection is not a reconnection


def test_a_tcp_host_that_does_not_resolve_is_refused_at_once():
    with pytest.raises(EndpointError, match="tcp:no-such-host.invalid:5760: cannot resolve"):
        MavEndpoint("tcp:no-such-host.invalid:5760", 1, 1)


def test_serial_port_round_trip_over_a_pty(endpoints):
    master, slave = os.openpty()
    try:
        ep = endpoints(f"{os.ttyname(slave)},57600", 1, 191)
        packer = MavEndpoint("udpin:127.0.0.1:0", 1, 1)
        try:
            frame = packer.mav.encode_frame(heartbeat(packer))
        finally:
            packer.close()
        os.write(master, b"\x55\xaa line noise \xfe" + frame[:7])
        assert receive(ep, deadline_s=0.05) == []
        os.write(master, frame[7:])
        (msg,) = receive(ep)
        assert msg.get_type() == "HEARTBEAT"

        ep.send(ep.mav.attitude_encode(5, 0, 0, 0, 0, 0, 0))
        decoder = mavlink2.MAVLink(None)
        decoder.robust_parsing = True
        out = []
        end = time.monotonic() + DEADLINE_S
        while not out and time.monotonic() < end:
            out = [m for m in decoder.parse_buffer(os.read(master, 1024)) or []]
        assert [m.get_type() for m in out] == ["ATTITUDE"]
    finally:
        os.close(master)
        os.close(slave)


def test_a_serial_device_that_is_not_there_yet_is_waited_for(endpoints, caplog, tmp_path):
    """A USB adapter enumerated after the daemon started: opened once it appears."""
    link = tmp_path / "ttyAUTOPILOT"
    with caplog.at_level("WARNING", logger="mavio"):
        ep = endpoints(f"{link},57600", 1, 191)
    assert ep.peers == [] and ep.counters["reconnect_failed"] == 1
    assert f"cannot open {link}: No such file or directory" in caplog.text
    master, slave = os.openpty()
    try:
        link.symlink_to(os.ttyname(slave))
        ep._transport.reconnect_interval_s = 0.0
        _assert_serial_round_trip(ep, master)
    finally:
        os.close(master)
        os.close(slave)


def test_a_serial_link_that_hangs_up_is_reopened(endpoints, tmp_path):
    """Before, a serial link that dropped (a USB adapter unplugged and plugged back)
    stayed closed: the daemon ran on, deaf, and no supervisor restarted it (an audit)."""
    link = tmp_path / "ttyAUTOPILOT"
    master, slave = os.openpty()
    link.symlink_to(os.ttyname(slave))
    ep = endpoints(f"{link},57600", 1, 191)
    ep._transport.reconnect_interval_s = 0.0
    _assert_serial_round_trip(ep, master)
    os.close(master)  # hang-up: the adapter is gone
    os.close(slave)
    link.unlink()
    end = time.monotonic() + DEADLINE_S
    while ep.counters["disconnects"] == 0 and time.monotonic() < end:
        ep.poll(0.02)
    assert ep.counters["disconnects"] == 1 and ep.peers == []
    master, slave = os.openpty()  # plugged back, under the same name
    try:
        link.symlink_to(os.ttyname(slave))
        _assert_serial_round_trip(ep, master)
        assert ep.counters["reconnects"] == 1
    finally:
        os.close(master)
        os.close(slave)


def _assert_serial_round_trip(ep, master: int) -> None:
    """A HEARTBEAT written to the pty's master arrives at ``ep``, within the deadline."""
    packer = MavEndpoint("udpin:127.0.0.1:0", 1, 1)
    try:
        frame = packer.mav.encode_frame(heartbeat(packer))
    finally:
        packer.close()
    end = time.monotonic() + DEADLINE_S
    while not ep.peers and time.monotonic() < end:
        ep.poll(0.02)
    assert ep.peers, "the device was opened"
    os.write(master, frame)
    assert [m.get_type() for m in receive(ep)] == ["HEARTBEAT"]


def test_a_device_that_is_not_a_serial_port_is_refused_at_once():
    with pytest.raises(EndpointError, match="/dev/null is not a usable serial port"):
        MavEndpoint("/dev/null", 1, 1)


def test_tcp_client_counts_a_drop_and_reconnects(endpoints):
    server = endpoints("tcpin:127.0.0.1:0")
    port = server.local_address[1]
    client = endpoints(f"tcp:127.0.0.1:{port}", 1, 191)
    client._transport.reconnect_interval_s = 0.0  # retry at once instead of once a second
    client.send(heartbeat(client))
    assert len(receive(server)) == 1
    server.close()
    end = time.monotonic() + DEADLINE_S
    while client.counters["disconnects"] == 0 and time.monotonic() < end:
        client.poll(0.02)
    assert client.counters["disconnects"] == 1
    assert client.peers == []
    client.send(heartbeat(client))
    assert client.counters["tx_no_peer"] == 1

    again = endpoints(f"tcpin:127.0.0.1:{port}")
    end = time.monotonic() + DEADLINE_S
    while not client.peers and time.monotonic() < end:
        client.poll(0.02)
    assert client.counters["reconnects"] == 1
    client.send(heartbeat(client))
    assert [m.get_type() for m in receive(again)] == ["HEARTBEAT"]
