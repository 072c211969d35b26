"""The run loop's side of the virtual rig: :class:`RigBackend`, an IO backend over the socket.

It is what the loop would use for any remote rig: ``configure()`` connects, checks the protocol
version and resets the rig to a fresh catheter; ``write()`` sends the duties; ``read()`` asks for the
newest sample (new camera frames only, temperatures when the rig has thermocouples). Every request
must be answered within ``timeout_s`` (default five control periods): a dead or stalled rig raises
:class:`twin.errors.LinkError`, which the loop latches as a fault with every output zeroed. Sample
times are the loop's own clock since activation, as on hardware; the rig's time goes to the log
only through the truth it reports.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import zmq
from numpy.typing import NDArray

from twin.errors import InvalidInput, LinkError
from twin.io.clock import Clock, MonotonicClock
from twin.io.protocol import BaseBackend, Sample
from twin.io.rig_protocol import decode, encode, parse_address, unpack_image
from twin.measurement import TipMeasurement

__all__ = ["RigBackend", "CONNECT_TIMEOUT_S", "LINK_TIMEOUT_PERIODS"]

LINK_TIMEOUT_PERIODS = 5
"""A request unanswered for this many control periods is a lost link (the rig's watchdog zeroes
its duties after the same silence)."""

CONNECT_TIMEOUT_S = 3.0
"""How long ``configure()`` waits for the rig's hello (a rig that is not there: a clear error)."""


class RigBackend(BaseBackend):
    """The virtual rig (``catheter-twin rig serve``) as an IO backend.

    Args:
        address: ``HOST:PORT`` of the rig (loopback).
        seed: Seed of the fresh catheter the rig starts each run with.
        timeout_s: Longest wait for any answer during a run [s] (default: 5 Ts once connected,
            the rig watchdog's own limit: a frame-carrying answer takes 4-12 ms on a quiet
            2-core machine and more under load, docs/decisions.md).
        clock: The loop's clock (sample times are seconds since :meth:`activate`).
        length_m: Tube length [m], to turn a tip the rig reports into (theta, phi).

    Attributes:
        info: The rig's hello (control period, camera rate, what it delivers).
        status: The rig's last status (fault, watchdog trips, overruns).
    """

    def __init__(
        self,
        address: str,
        *,
        seed: int = 0,
        timeout_s: float | None = None,
        clock: Clock | None = None,
        length_m: float = 0.132,
    ) -> None:
        super().__init__()
        self.host, self.port = parse_address(address)
        self.address = f"{self.host}:{self.port}"
        self.seed = int(seed)
        self.timeout_s = timeout_s
        self.clock = clock or MonotonicClock()
        self.length_m = float(length_m)
        self.info: dict[str, Any] = {}
        self.status: dict[str, Any] = {}
        self._socket: Any = None
        self._frame_index = -1
        self._t0 = 0.0

    @property
    def control_period_s(self) -> float:
        return float(self.info.get("control_period_s", 0.02))

    # -- the link ---------------------------------------------------------------------------------
    def _open(self, timeout_s: float) -> None:
        context: Any = zmq.Context.instance()
        sock = context.socket(zmq.REQ)
        sock.setsockopt(zmq.LINGER, 0)
        sock.setsockopt(zmq.REQ_RELAXED, 1)  # a timed-out request may be followed by another
        sock.setsockopt(zmq.REQ_CORRELATE, 1)
        sock.setsockopt(zmq.RCVTIMEO, int(timeout_s * 1e3))
        sock.setsockopt(zmq.SNDTIMEO, int(timeout_s * 1e3))
        sock.connect(f"tcp://{self.address}")
        self._socket = sock

    def _set_timeout(self, timeout_s: float) -> None:
        self._socket.setsockopt(zmq.RCVTIMEO, max(int(timeout_s * 1e3), 1))
        self._socket.setsockopt(zmq.SNDTIMEO, max(int(timeout_s * 1e3), 1))

    def request(self, op: str, **fields: Any) -> dict[str, Any]:
        """One request and its reply; LinkError when none comes in time or the rig refuses."""
        if self._socket is None:
            raise LinkError(f"rig {self.address}: not connected")
        try:
            self._socket.send(encode({"op": op, **fields}))
            reply = decode(self._socket.recv())
        except zmq.Again:
            raise LinkError(f"rig {self.address} did not answer {op!r} in time") from None
        except zmq.ZMQError as exc:
            raise LinkError(f"rig {self.address}: {exc}") from None
        if not reply.get("ok"):
            raise LinkError(f"rig {self.address} refused {op!r}: {reply.get('error', '?')}")
        return reply

    # -- hooks ------------------------------------------------------------------------------------
    def _configure(self) -> None:
        self._open(CONNECT_TIMEOUT_S)
        try:
            self.info = self.request("hello")
        except LinkError as exc:
            self._close()
            raise InvalidInput(f"no catheter-twin rig answers at {self.address} ({exc})") from None
        self.request("reset", seed=self.seed)
        self._set_timeout(self.timeout_s or LINK_TIMEOUT_PERIODS * self.control_period_s)
        self._frame_index = -1

    def _activate(self) -> None:
        self._t0 = self.clock.now()

    def _write(self, duty: NDArray[np.float64]) -> None:
        self.request("write", duty=[float(v) for v in duty])

    def _read(self) -> Sample:
        reply = self.request("read", frames_after=self._frame_index)
        t = self.clock.now() - self._t0 if self.state == "active" else 0.0
        self.status = dict(reply.get("status") or {})
        rig_t = float(reply.get("t_s", 0.0))
        frames: dict[str, NDArray[Any]] = {}
        index = int(reply.get("frame_index", -1))
        if reply.get("frames"):
            frames = {name: unpack_image(img) for name, img in reply["frames"].items()}
            self._frame_index = index
        else:
            index = -1
        tip = None
        if reply.get("tip") is not None:
            from twin.kinematics import tip_to_bend

            xyz = np.asarray(reply["tip"], dtype=float)
            theta, phi = tip_to_bend(xyz, self.length_m)
            tip = TipMeasurement(
                t_s=t,
                valid=True,
                tip_m=(float(xyz[0]), float(xyz[1]), float(xyz[2])),
                theta_rad=float(theta),
                phi_rad=float(phi),
            )
        temps = None
        temps_t = None
        if reply.get("temperatures_k") is not None:
            temps = np.asarray(reply["temperatures_k"], dtype=float)
            if reply.get("temperatures_t_s") is not None:
                temps_t = t - (rig_t - float(reply["temperatures_t_s"]))
        truth = {k: np.asarray(v, dtype=float) for k, v in (reply.get("truth") or {}).items()}
        flags = 1 if self.status.get("fault") else 0
        return Sample(
            t_s=t,
            temperatures_k=temps,
            tip=tip,
            frames=frames,
            flags=flags,
            truth=truth,
            frame_index=index,
            temperatures_t_s=temps_t,
        )

    def deactivate(self) -> None:
        """Zero the rig's duties; on a dead link the rig's own watchdog does it (noted, not raised:
        the fault that killed the link is what the caller must see)."""
        try:
            super().deactivate()
        except LinkError as exc:
            self.zero_write_error = str(exc)
            self.state = "configured"

    zero_write_error = ""
    """Why the zero write of the shutdown failed ("" when it went through)."""

    def _close(self) -> None:
        if self._socket is not None:
            self._socket.close(0)
            self._socket = None
