"""The virtual rig's wire protocol: ZeroMQ request/reply, msgpack messages, version 1.

One client (the run loop's :class:`twin.io.rig_client.RigBackend`) talks to one rig
(:class:`twin.io.rig_server.VirtualRig`) over a ZeroMQ REQ/REP pair on loopback. Every message is a
msgpack map with ``"v": 1``; a request names its ``"op"``, a reply says ``"ok"`` (and ``"error"``
when not). Images travel raw: ``{"shape": [h, w, 3], "dtype": "uint8", "data": <bytes>}``.

==========  ===============================================  =========================================
op          request fields                                   reply fields
==========  ===============================================  =========================================
hello       (none)                                           rig, protocol, control_period_s,
                                                             camera_rate_hz, deliver, thermocouples
reset       seed                                             t_s (a fresh catheter: straight, cold)
write       duty: [4 floats in 0..1]                         t_s
read        frames_after: last frame index the client has    t_s, frame_index, frames, tip,
                                                             temperatures_k, temperatures_t_s, truth,
                                                             status {fault, watchdog_trips, overruns}
heartbeat   (none)                                           t_s
inject      kind: frames_off | temperature_nan |             t_s (fault drills and tests)
            temperature_stale | clear
==========  ===============================================  =========================================

The rig zeroes its outputs and latches a fault when no ``write`` arrives within five control
periods (its watchdog); a ``reset`` clears it.
"""

from __future__ import annotations

from typing import Any

import msgpack
import numpy as np
from numpy.typing import NDArray

from twin.errors import InvalidInput, LinkError

__all__ = [
    "PROTOCOL_VERSION",
    "OPS",
    "INJECTIONS",
    "encode",
    "decode",
    "pack_image",
    "unpack_image",
    "parse_address",
]

PROTOCOL_VERSION = 1
OPS = ("hello", "reset", "write", "read", "heartbeat", "inject")
INJECTIONS = ("frames_off", "temperature_nan", "temperature_stale", "clear")


def encode(message: dict[str, Any]) -> bytes:
    """A message as msgpack bytes (the version added)."""
    return msgpack.packb({"v": PROTOCOL_VERSION, **message}, use_bin_type=True)


def decode(data: bytes) -> dict[str, Any]:
    """msgpack bytes -> a message; a foreign or other-version message raises LinkError."""
    try:
        message = msgpack.unpackb(data, raw=False)
    except (msgpack.ExtraData, msgpack.FormatError, msgpack.StackError, ValueError) as exc:
        raise LinkError(f"rig message is not msgpack: {exc}") from None
    if not isinstance(message, dict) or message.get("v") != PROTOCOL_VERSION:
        version = message.get("v") if isinstance(message, dict) else None
        raise LinkError(
            f"rig protocol version {version!r}; this catheter-twin speaks {PROTOCOL_VERSION}"
        )
    return message


def pack_image(image: NDArray[Any]) -> dict[str, Any]:
    arr = np.ascontiguousarray(image)
    return {"shape": list(arr.shape), "dtype": str(arr.dtype), "data": arr.tobytes()}


def unpack_image(packed: dict[str, Any]) -> NDArray[Any]:
    try:
        arr = np.frombuffer(packed["data"], dtype=np.dtype(packed["dtype"]))
        return arr.reshape(packed["shape"]).copy()
    except (KeyError, TypeError, ValueError) as exc:
        raise LinkError(f"malformed image from the rig: {exc}") from None


def parse_address(address: str) -> tuple[str, int]:
    """``HOST:PORT`` -> (host, port); the virtual rig only listens on loopback."""
    host, sep, port = address.rpartition(":")
    if not sep or not port.isdigit() or not (0 < int(port) < 65536):
        raise InvalidInput(f"rig address {address!r}: expected HOST:PORT, e.g. 127.0.0.1:5555")
    return host or "127.0.0.1", int(port)
