"""A live reference source for tele-operation: set-points streamed as JSON lines.

The thesis rig took its references from memory (paths) or from a joystick (tele-operation,
section 4.2). Scenarios cover the first (:mod:`twin.run.scenarios`, from code or a waypoint file);
:class:`LiveReference` is the second: a joystick bridge or a UI sends one JSON object per line,
``{"theta_deg": 40, "phi_deg": 30}``, on a loopback TCP socket or on stdin. The newest valid
set-point is the reference; a line that is not valid JSON, lacks a field or leaves the workspace
(theta in [0, 90] deg, phi in [-180, 180] deg) is counted and ignored. When no valid line arrived
for ``stale_s`` the reference is stale: the last set-point is held and the loop flags
``REFERENCE_STALE`` in the log.
"""

from __future__ import annotations

import json
import math
import socket
import sys
import threading
from typing import IO

from twin.errors import InvalidInput
from twin.io.clock import Clock, MonotonicClock
from twin.run.tables import THETA_REACHABLE_DEG

__all__ = ["LiveReference", "parse_live_source"]


class LiveReference:
    """The newest set-point of a JSON-lines stream.

    Args:
        stale_s: Age after which the reference is stale [s].
        initial_deg: (theta, phi) [deg] until the first line arrives (straight: (0, 0)).
        clock: Wall clock for the age.

    Attributes:
        accepted, rejected: Lines taken and lines ignored.
        last_error: Why the last rejected line was rejected.
    """

    def __init__(
        self,
        stale_s: float = 1.0,
        initial_deg: tuple[float, float] = (0.0, 0.0),
        clock: Clock | None = None,
    ) -> None:
        if not (math.isfinite(stale_s) and stale_s > 0):
            raise InvalidInput(f"stale_s = {stale_s!r}: must be > 0")
        self.stale_s = float(stale_s)
        self.clock = clock or MonotonicClock()
        self._lock = threading.Lock()
        self._reference = (math.radians(initial_deg[0]), math.radians(initial_deg[1]))
        self._t_last = self.clock.now()
        self.accepted = 0
        self.rejected = 0
        self.last_error = ""
        self._threads: list[threading.Thread] = []
        self._server: socket.socket | None = None
        self._closing = threading.Event()

    def feed_line(self, line: str) -> bool:
        """Take one line; True when it became the reference."""
        text = line.strip()
        if not text:
            return False
        try:
            message = json.loads(text)
            theta = float(message["theta_deg"])
            phi = float(message["phi_deg"])
        except (ValueError, TypeError, KeyError) as exc:
            return self._reject(f"not a set-point ({type(exc).__name__}): {text[:60]!r}")
        if not (math.isfinite(theta) and 0.0 <= theta <= THETA_REACHABLE_DEG):
            return self._reject(f"theta_deg {theta!r} outside [0, {THETA_REACHABLE_DEG}]")
        if not (math.isfinite(phi) and -180.0 <= phi <= 180.0):
            return self._reject(f"phi_deg {phi!r} outside [-180, 180]")
        with self._lock:
            self._reference = (math.radians(theta), math.radians(phi))
            self._t_last = self.clock.now()
            self.accepted += 1
        return True

    def _reject(self, reason: str) -> bool:
        with self._lock:
            self.rejected += 1
            self.last_error = reason
        return False

    def reference_at(self, t_s: float) -> tuple[float, float]:
        """The newest set-point (theta, phi) [rad] (held when stale)."""
        with self._lock:
            return self._reference

    def stale(self) -> bool:
        """No valid line for ``stale_s``."""
        with self._lock:
            return self.clock.now() - self._t_last > self.stale_s

    # -- sources ----------------------------------------------------------------------------------
    def _pump(self, stream: IO[str]) -> None:
        for line in stream:
            if self._closing.is_set():
                break
            self.feed_line(line)

    def listen_stdin(self, stream: IO[str] | None = None) -> None:
        """Read set-points from stdin (or ``stream``) in a background thread."""
        thread = threading.Thread(
            target=self._pump, args=(stream or sys.stdin,), name="live-stdin", daemon=True
        )
        thread.start()
        self._threads.append(thread)

    def listen_tcp(self, port: int = 0, host: str = "127.0.0.1") -> int:
        """Accept set-point connections on loopback ``port`` (0: any); returns the port."""
        if host not in ("127.0.0.1", "localhost", "::1"):
            raise InvalidInput(f"live references listen on loopback only, not {host!r}")
        server = socket.create_server((host, port))
        server.settimeout(0.2)
        self._server = server

        def accept() -> None:
            while not self._closing.is_set():
                try:
                    conn, _ = server.accept()
                except TimeoutError:
                    continue
                except OSError:
                    break
                with conn, conn.makefile("r", encoding="utf-8", errors="replace") as stream:
                    self._pump(stream)

        thread = threading.Thread(target=accept, name="live-tcp", daemon=True)
        thread.start()
        self._threads.append(thread)
        return int(server.getsockname()[1])

    def close(self) -> None:
        self._closing.set()
        if self._server is not None:
            self._server.close()
            self._server = None


def parse_live_source(spec: str) -> tuple[str, int]:
    """``tcp:PORT`` or ``stdin`` -> (kind, port)."""
    if spec == "stdin":
        return "stdin", 0
    kind, _, port = spec.partition(":")
    if kind == "tcp" and port.isdigit() and 0 <= int(port) < 65536:
        return "tcp", int(port)
    raise InvalidInput(f"live source {spec!r}: expected tcp:PORT or stdin")
