"""The virtual rig: the twin in its own process, paced to the wall clock, behind a socket.

``catheter-twin rig serve`` runs :class:`VirtualRig`: the simulated catheter advances one control
period every Ts of wall time under the latest duty written (not when asked: a rig does not wait for
its controller), renders both cameras at the camera rate in a thread of their own (so a render never
delays a step or an answer), optionally reads simulated thermocouples, and answers the protocol of
:mod:`twin.io.rig_protocol`. Its watchdog zeroes the duties and latches a fault when no write
arrives within five control periods, as a rig's power stage should. It listens on loopback only.
"""

from __future__ import annotations

import math
import os
import threading
from typing import Any

import mujoco
import numpy as np
import zmq

from twin.errors import InvalidInput, InvalidParameter
from twin.io.clock import Clock, MonotonicClock
from twin.io.rig_protocol import INJECTIONS, decode, encode, pack_image
from twin.io.twin_backend import truth_row
from twin.params import CAMERA_NAMES, TwinParams
from twin.sim.catheter import Twin
from twin.thermal.thermocouple import SimulatedThermocouples, ThermocoupleSpec

__all__ = ["VirtualRig", "WATCHDOG_PERIODS", "RIG_NAME"]

WATCHDOG_PERIODS = 5
"""No write for this many control periods: the rig zeroes its duties and latches a fault."""
RIG_NAME = "catheter-twin virtual rig"
LOOPBACK = ("127.0.0.1", "localhost", "::1")


class _CameraThread:
    """Renders the newest pose handed to it, in its own thread with its own GL context."""

    def __init__(self, model: mujoco.MjModel, camera_rate_hz: float, seed: int) -> None:
        self.model = model
        self.camera_rate_hz = camera_rate_hz
        self.seed = seed
        self._pose: tuple[float, np.ndarray] | None = None
        self._wake = threading.Condition()
        self._lock = threading.Lock()
        self.latest: tuple[int, float, dict[str, np.ndarray]] | None = None
        self.skipped = 0
        self.error = ""
        self._stop = False
        self._thread = threading.Thread(target=self._run, name="rig-cameras", daemon=True)
        self._thread.start()

    def request(self, t_s: float, qpos: np.ndarray) -> None:
        with self._wake:
            if self._pose is not None:
                self.skipped += 1  # still rendering the last one: that frame is dropped
            self._pose = (t_s, qpos.copy())
            self._wake.notify()

    def _run(self) -> None:
        try:
            from twin.vision.render import StereoRenderer

            renderer = StereoRenderer(self.model, seed=self.seed)
            data = mujoco.MjData(self.model)
        except Exception as exc:  # no GL here: the rig answers without frames and says why
            self.error = f"{type(exc).__name__}: {exc}"
            return
        index = 0
        while True:
            with self._wake:
                while self._pose is None and not self._stop:
                    self._wake.wait()
                if self._stop:
                    break
                t_s, qpos = self._pose  # type: ignore[misc]
            data.qpos[:] = qpos
            mujoco.mj_forward(self.model, data)
            frames = renderer.render(data)
            with self._lock:
                self.latest = (index, t_s, frames)
            index += 1
            with self._wake:
                self._pose = None
        renderer.close()

    def newest(self) -> tuple[int, float, dict[str, np.ndarray]] | None:
        with self._lock:
            return self.latest

    def close(self) -> None:
        with self._wake:
            self._stop = True
            self._wake.notify()
        self._thread.join(timeout=2.0)


class VirtualRig:
    """The twin behind the rig protocol, in real time.

    Args:
        params: All parameters.
        host: Loopback address to listen on.
        port: TCP port; 0 picks a free one (see :attr:`port` after :meth:`bind`).
        deliver: ``frames`` (rendered cameras), ``tip`` (the true tip, an EM sensor) or ``none``.
        camera_rate_hz: Frames per second of both cameras.
        thermocouples: A probe model to report temperatures, or None (the thesis rig has none).
        seed: Tendon scatter and noise seed (a ``reset`` may change it).
        clock: The wall clock (injected for tests).
    """

    def __init__(
        self,
        params: TwinParams,
        *,
        host: str = "127.0.0.1",
        port: int = 0,
        deliver: str = "frames",
        camera_rate_hz: float = 5.0,
        thermocouples: ThermocoupleSpec | None = None,
        seed: int = 0,
        clock: Clock | None = None,
    ) -> None:
        if host not in LOOPBACK:
            raise InvalidParameter(f"the virtual rig listens on loopback only, not {host!r}")
        if deliver not in ("frames", "tip", "none"):
            raise InvalidParameter(f"deliver = {deliver!r}; expected frames, tip or none")
        if not (math.isfinite(camera_rate_hz) and 0 < camera_rate_hz <= 60):
            raise InvalidParameter(f"camera rate {camera_rate_hz!r} Hz: allowed (0, 60]")
        self.params = params
        self.host, self.port = host, int(port)
        self.deliver = deliver
        self.camera_rate_hz = float(camera_rate_hz)
        self.thermocouple_spec = thermocouples
        self.seed = int(seed)
        self.clock = clock or MonotonicClock()
        self.twin = Twin(params, seed=self.seed)
        self.ts = self.twin.control_period_s
        self._context: Any = zmq.Context.instance()
        self._socket: Any = None
        self._cameras: _CameraThread | None = None
        self._injected: set[str] = set()
        self.overruns = 0
        self.watchdog_trips = 0
        self._reset_state()

    # -- state ------------------------------------------------------------------------------------
    def _reset_state(self) -> None:
        self.duty = np.zeros(4)
        self.fault = ""
        self.steps = 0
        self._last_write = self.clock.now()
        self._t0 = self.clock.now()
        self._next_frame_t = 0.0
        rng = np.random.default_rng([self.seed, 0x7C])
        self._thermo = (
            SimulatedThermocouples(self.thermocouple_spec, rng, self.twin.thermal.temperature_k)
            if self.thermocouple_spec is not None
            else None
        )
        self._temps = None if self._thermo is None else self.twin.thermal.temperature_k.copy()
        self._temps_t = 0.0

    @property
    def time_s(self) -> float:
        """Rig time: control periods stepped x Ts."""
        return self.steps * self.ts

    # -- serving ----------------------------------------------------------------------------------
    def bind(self) -> int:
        """Open the socket; returns the port."""
        self._socket = self._context.socket(zmq.REP)
        self._socket.setsockopt(zmq.LINGER, 0)
        if self.port == 0:
            self.port = self._socket.bind_to_random_port(f"tcp://{self.host}")
        else:
            try:
                self._socket.bind(f"tcp://{self.host}:{self.port}")
            except zmq.ZMQError as exc:
                raise InvalidInput(f"cannot listen on {self.host}:{self.port}: {exc}") from None
        if self.deliver == "frames":
            # Mesa's software rasteriser spreads a render over every core; on a rig sharing its
            # machine with the loop that delays the loop's wake-ups (docs/decisions.md), so the
            # rig's renderer gets one thread unless the user chose otherwise.
            os.environ.setdefault("LP_NUM_THREADS", "1")
            self._cameras = _CameraThread(self.twin.model, self.camera_rate_hz, self.seed)
        return self.port

    def serve(self, duration_s: float | None = None, on_ready: Any = None) -> None:
        """Run the rig until ``duration_s`` of rig time (None: until interrupted)."""
        if self._socket is None:
            self.bind()
        if on_ready is not None:
            on_ready(self.port)
        poller = zmq.Poller()
        poller.register(self._socket, zmq.POLLIN)
        self._t0 = self.clock.now()
        try:
            while duration_s is None or self.time_s < duration_s:
                wait_s = self._t0 + (self.steps + 1) * self.ts - self.clock.now()
                # a step that is due still lets a waiting request through first (a poll of 0 ms):
                # a rig slower than real time answers late, it never goes silent
                if poller.poll(max(int(wait_s * 1e3), 0)):
                    self._answer()
                    continue
                self._step_due()
        finally:
            self.close()

    def _step_due(self) -> None:
        now = self.clock.now()
        behind = (now - self._t0) / self.ts - self.steps
        if behind > WATCHDOG_PERIODS:  # fell far behind (the process was stopped): re-anchor
            self.overruns += 1
            self._t0 = now - self.steps * self.ts
        self._check_watchdog(now)
        self.twin.step(self.duty)
        self.steps += 1
        t = self.time_s
        if self._thermo is not None and "temperature_stale" not in self._injected:
            self._temps = self._thermo.read(self.twin.thermal.temperature_k, self.ts)
            self._temps_t = t
        if self._cameras is not None and t >= self._next_frame_t - 1e-9:
            period = 1.0 / self.camera_rate_hz
            self._next_frame_t = (math.floor(t / period + 1e-9) + 1.0) * period
            if "frames_off" not in self._injected:
                self._cameras.request(t, self.twin.data.qpos)

    def _check_watchdog(self, now: float) -> None:
        """No write for more than five periods while driving: zero the duties, latch the fault.

        Checked before every step and before every request is answered, so a request that was
        queued while the rig stood still (a stopped process, a stalled link) cannot refresh the
        silence before it is seen: a late write from a client that already gave the link up is
        refused by the latched fault instead of driving the tendons again.
        """
        silent_s = now - self._last_write
        if silent_s > WATCHDOG_PERIODS * self.ts and np.any(self.duty > 0):
            self.fault = f"watchdog: no write for {silent_s:.3f} s; duties zeroed"
            self.watchdog_trips += 1
            self.duty = np.zeros(4)

    def _answer(self) -> None:
        raw = self._socket.recv()
        try:
            request = decode(raw)
            reply = self._handle(request)
        except Exception as exc:  # a bad request gets an error reply; the rig keeps running
            reply = {"ok": False, "error": f"{type(exc).__name__}: {exc}"}
        self._socket.send(encode(reply))

    def _handle(self, request: dict[str, Any]) -> dict[str, Any]:
        self._check_watchdog(self.clock.now())
        op = request.get("op")
        if op == "hello":
            return {
                "ok": True,
                "rig": RIG_NAME,
                "protocol": 1,
                "control_period_s": self.ts,
                "camera_rate_hz": self.camera_rate_hz,
                "deliver": self.deliver,
                "thermocouples": self.thermocouple_spec is not None,
                "camera_error": self._cameras.error if self._cameras is not None else "",
            }
        if op == "reset":
            self.seed = int(request.get("seed", self.seed))
            self.twin.reset(self.seed)
            self._injected.clear()
            self._reset_state()
            return {"ok": True, "t_s": self.time_s}
        if op == "write":
            duty = np.asarray(request.get("duty"), dtype=float)
            if (
                duty.shape != (4,)
                or not np.all(np.isfinite(duty))
                or np.any((duty < 0) | (duty > 1))
            ):
                raise InvalidInput(f"duty must be 4 values in [0, 1], got {request.get('duty')!r}")
            self._last_write = self.clock.now()
            self.duty = np.zeros(4) if self.fault else duty
            return {"ok": True, "t_s": self.time_s, "fault": self.fault}
        if op == "read":
            return self._sample(int(request.get("frames_after", -1)))
        if op == "heartbeat":
            self._last_write = self.clock.now()
            return {"ok": True, "t_s": self.time_s}
        if op == "inject":
            kind = request.get("kind")
            if kind not in INJECTIONS:
                raise InvalidInput(f"inject kind {kind!r}; expected one of {', '.join(INJECTIONS)}")
            if kind == "clear":
                self._injected.clear()
            else:
                self._injected.add(str(kind))
            return {"ok": True, "t_s": self.time_s}
        raise InvalidInput(f"unknown op {op!r}")

    def _sample(self, frames_after: int) -> dict[str, Any]:
        state = self.twin.state()
        reply: dict[str, Any] = {
            "ok": True,
            "t_s": self.time_s,
            "frame_index": -1,
            "frames": {},
            "tip": None,
            "temperatures_k": None,
            "temperatures_t_s": None,
            "truth": {k: np.asarray(v, dtype=float).tolist() for k, v in truth_row(state).items()},
            "status": {
                "fault": self.fault,
                "watchdog_trips": self.watchdog_trips,
                "overruns": self.overruns,
            },
        }
        if self.deliver == "tip":
            reply["tip"] = [float(v) for v in state.tip_m]
        if self._cameras is not None:
            newest = self._cameras.newest()
            if newest is not None and newest[0] > frames_after:
                index, t_frame, frames = newest
                reply["frame_index"] = index
                reply["frame_t_s"] = t_frame
                reply["frames"] = {name: pack_image(frames[name]) for name in CAMERA_NAMES}
        if self._temps is not None:
            temps = self._temps.copy()
            if "temperature_nan" in self._injected:
                temps[0] = np.nan
            reply["temperatures_k"] = [float(v) for v in temps]
            reply["temperatures_t_s"] = self._temps_t
        return reply

    def close(self) -> None:
        if self._cameras is not None:
            self._cameras.close()
            self._cameras = None
        if self._socket is not None:
            self._socket.close(0)
            self._socket = None
