"""The MAVLink wire without the sockets: what a message looks like once it has crossed.

Packing a MAVLink message rounds every ``float`` field to IEEE single precision
(integer fields are already integers) and writes the sender's system and
component id into its header. :func:`across_the_wire` does exactly that to a
message object, so ``rta sim`` hands the daemon's core the same numbers that
``rta loopback`` does, without paying for packing and parsing.
"""

import numpy as np
from pymavlink.dialects.v20 import common as mavlink2

__all__ = ["across_the_wire"]


def across_the_wire(
    msg: mavlink2.MAVLink_message, source_system: int, source_component: int
) -> mavlink2.MAVLink_message:
    """Round the float fields of ``msg`` to float32 and stamp its sender, in place."""
    msg._header = mavlink2.MAVLink_header(
        msg.get_msgId(), srcSystem=source_system, srcComponent=source_component
    )
    for name, kind in zip(msg.fieldnames, msg.fieldtypes, strict=True):
        if kind == "float":
            value = getattr(msg, name)
            if isinstance(value, list | tuple):
                setattr(msg, name, [float(v) for v in np.asarray(value, dtype=np.float32)])
            else:
                setattr(msg, name, float(np.float32(value)))
    return msg
