"""Messages as a socket delivers them, for tests that drive the daemon's core directly."""

from pymavlink.dialects.v20 import common as mavlink2

__all__ = ["over_the_wire"]


def over_the_wire(msg, system_id=1, component_id=1):
    """``msg`` packed by ``system_id/component_id`` and parsed back, as a socket delivers it."""
    frame = msg.pack(mavlink2.MAVLink(None, system_id, component_id))
    parsed = mavlink2.MAVLink(None).parse_buffer(frame)
    assert parsed is not None and len(parsed) == 1, f"{msg.get_type()} did not parse back"
    return parsed[0]
