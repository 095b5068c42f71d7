"""Raw UDP datagrams into a MavEndpoint on 127.0.0.1, for the transport's tests."""

import time

from mavio import MavEndpoint

DELIVERY_DEADLINE_S = 2.0


def deliver(ep: MavEndpoint, raw, datagrams: list[bytes]) -> list:
    """Send datagrams from a raw socket; poll until all arrived; return accepted messages."""
    before = ep.counters["rx_datagrams"]
    for d in datagrams:
        raw.sendto(d, ep.local_address)
    got = []
    end = time.monotonic() + DELIVERY_DEADLINE_S
    while ep.counters["rx_datagrams"] < before + len(datagrams) and time.monotonic() < end:
        got += ep.poll(timeout_s=0.02)
    assert ep.counters["rx_datagrams"] == before + len(datagrams), "datagrams lost on loopback"
    return got
