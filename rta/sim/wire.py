"""The MAVLink wire without the sockets: what a message looks like once it has crossed.

Packing a MAVLink message rounds every ``float`` field to IEEE single precision
(integer fields are already integers) and writes the sender's system and
component id into its header. :func:`across_the_wire` does exactly that to a
message object, so ``rta sim`` hands the daemon's core the same numbers that
``rta loopback`` does, without paying for packing and parsing.
"""

from array import array
from functools import cache

from pymavlink.dialects.v20 import common as mavlink2

__all__ = ["across_the_wire"]


@cache
def _float_fields(message_type: type) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """Names of the scalar and of the array ``float`` fields of a message type."""
    # array_lengths follows the wire order (ordered_fieldnames), fieldtypes the declared one
    lengths = dict(zip(message_type.ordered_fieldnames, message_type.array_lengths, strict=True))
    scalars, arrays = [], []
    for name, kind in zip(message_type.fieldnames, message_type.fieldtypes, strict=True):
        if kind == "float":
            (arrays if lengths[name] else scalars).append(name)
    return tuple(scalars), tuple(arrays)


def across_the_wire(
    msg: mavlink2.MAVLink_message, source_system: int, source_component: int
) -> mavlink2.MAVLink_message:
    """Round the float fields of ``msg`` to float32 and stamp its sender, in place."""
    msg._header = mavlink2.MAVLink_header(
        msg.get_msgId(), srcSystem=source_system, srcComponent=source_component
    )
    scalars, arrays = _float_fields(type(msg))
    rounded = array("f", [getattr(msg, name) for name in scalars])
    for name, value in zip(scalars, rounded, strict=True):
        setattr(msg, name, value)
    for name in arrays:
        setattr(msg, name, array("f", getattr(msg, name)).tolist())
    return msg
