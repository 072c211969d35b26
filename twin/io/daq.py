"""The NI-DAQmx backend: four PWM outputs to the tendon drivers, optional thermocouples, a watchdog.

The thesis drives the tendons from an NI PCI-6024E (sections 2.1, 2.7, 4.2): PWM through transistor
drivers. A PCI-6024E has two counters, so two tendons get hardware PWM on counter outputs and the
other two software-timed PWM on digital lines; :class:`ChannelMap` (a TOML file) says which tendon
is on which channel. Optional K-type thermocouple inputs with cold-junction compensation; the
device's hardware watchdog where it has one (M-series and later; not the 6024E), and a software
watchdog in any case: no write within five control periods drives every output low and latches a
fault. Outputs are low when configured, on deactivation and on close.

The ``nidaqmx`` package is the ``hil`` extra (``pip install 'catheter-twin[hil]'``); without it, or
without the NI-DAQmx driver or the device, :meth:`DaqBackend.configure` raises
:class:`twin.errors.HardwareError` naming what is missing. The module object is injected
(``daqmx=``), so the set-up and the PWM logic are tested against a recording fake.

Channel map (TOML)::

    device = "Dev1"
    pwm_frequency_hz = 1000.0     # counter outputs
    software_pwm_hz = 50.0        # digital lines (one period per 20 ms control period)
    watchdog_timeout_s = 0.1      # omit on devices without a watchdog (PCI-6024E)

    [pwm]                         # one entry per tendon: a counter or a digital line
    "xz+" = "ctr0"
    "xz-" = "ctr1"
    "yz+" = "port0/line0"
    "yz-" = "port0/line1"

    [thermocouples]               # optional: all four tendons
    type = "K"
    cjc = "built-in"              # or a constant cold-junction temperature in C, e.g. 25.0
    "xz+" = "ai0"
    "xz-" = "ai1"
    "yz+" = "ai2"
    "yz-" = "ai3"
"""

from __future__ import annotations

import math
import re
import threading
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from twin.errors import HardwareError, InvalidInput
from twin.io.clock import Clock, MonotonicClock
from twin.io.protocol import BaseBackend, Sample
from twin.params import KELVIN_OFFSET, TENDON_NAMES

__all__ = [
    "PwmChannel",
    "ThermocoupleInputs",
    "ChannelMap",
    "load_channel_map",
    "parse_channel_map",
    "DaqBackend",
    "MIN_COUNTER_DUTY",
]

MIN_COUNTER_DUTY = 1e-3
"""Counter pulses need 0 < duty < 1: below this the counter is stopped (idle low) instead."""
_COUNTER = re.compile(r"^ctr\d+$")
_LINE = re.compile(r"^port\d+/line\d+$")
_AI = re.compile(r"^ai\d+$")
WATCHDOG_PERIODS = 5


@dataclass(frozen=True)
class PwmChannel:
    """One tendon's output: ``kind`` is ``counter`` (hardware PWM) or ``line`` (software PWM)."""

    tendon: str
    kind: str
    channel: str


@dataclass(frozen=True)
class ThermocoupleInputs:
    """Thermocouple inputs in tendon order, their type and cold-junction source."""

    channels: tuple[str, ...]
    type: str = "K"
    cjc: str | float = "built-in"


@dataclass(frozen=True)
class ChannelMap:
    """Where each tendon is wired (see the module docstring for the file)."""

    device: str
    pwm: tuple[PwmChannel, ...]
    pwm_frequency_hz: float = 1000.0
    software_pwm_hz: float = 50.0
    watchdog_timeout_s: float | None = None
    thermocouples: ThermocoupleInputs | None = None

    def physical(self, channel: str) -> str:
        """``Dev1/ctr0`` from ``ctr0``."""
        return f"{self.device}/{channel}"


def _positive(data: dict[str, Any], key: str, default: float, where: str) -> float:
    value = data.get(key, default)
    if not isinstance(value, int | float) or not math.isfinite(value) or value <= 0:
        raise InvalidInput(f"{where}: {key} = {value!r}: must be a positive number")
    return float(value)


def parse_channel_map(data: dict[str, Any], where: str = "channel map") -> ChannelMap:
    """A :class:`ChannelMap` from parsed TOML; every problem is one InvalidInput naming it."""
    known = {
        "device",
        "pwm",
        "pwm_frequency_hz",
        "software_pwm_hz",
        "watchdog_timeout_s",
        "thermocouples",
    }
    unknown = sorted(set(data) - known)
    if unknown:
        raise InvalidInput(f"{where}: unknown keys {unknown}; expected {sorted(known)}")
    device = data.get("device")
    if not isinstance(device, str) or not device:
        raise InvalidInput(f'{where}: device = {device!r}: name the NI device, e.g. "Dev1"')
    table = data.get("pwm")
    if not isinstance(table, dict):
        raise InvalidInput(f"{where}: a [pwm] table with {', '.join(TENDON_NAMES)} is required")
    extra = sorted(set(table) - set(TENDON_NAMES))
    if extra:
        raise InvalidInput(f"{where}: [pwm] has unknown tendons {extra}; expected {TENDON_NAMES}")
    missing = [t for t in TENDON_NAMES if t not in table]
    if missing:
        raise InvalidInput(f"{where}: [pwm] is missing tendon(s) {', '.join(missing)}")
    channels = []
    for tendon in TENDON_NAMES:
        ch = table[tendon]
        if not isinstance(ch, str) or not (_COUNTER.match(ch) or _LINE.match(ch)):
            raise InvalidInput(
                f"{where}: [pwm] {tendon} = {ch!r}: expected a counter (ctr0) or a line "
                "(port0/line0)"
            )
        channels.append(PwmChannel(tendon, "counter" if _COUNTER.match(ch) else "line", ch))
    used = [c.channel for c in channels]
    dupes = sorted({c for c in used if used.count(c) > 1})
    if dupes:
        raise InvalidInput(f"{where}: channel(s) {', '.join(dupes)} used by more than one tendon")
    watchdog = data.get("watchdog_timeout_s")
    if watchdog is not None:
        watchdog = _positive(data, "watchdog_timeout_s", 0.1, where)
    thermo = None
    if "thermocouples" in data:
        tc = data["thermocouples"]
        if not isinstance(tc, dict):
            raise InvalidInput(f"{where}: [thermocouples] must be a table")
        tc_missing = [t for t in TENDON_NAMES if t not in tc]
        if tc_missing:
            raise InvalidInput(f"{where}: [thermocouples] is missing {', '.join(tc_missing)}")
        ai = [tc[t] for t in TENDON_NAMES]
        bad = [a for a in ai if not (isinstance(a, str) and _AI.match(a))]
        if bad:
            raise InvalidInput(f"{where}: [thermocouples] channels {bad}: expected ai0, ai1, ...")
        if len(set(ai)) != len(ai):
            raise InvalidInput(f"{where}: [thermocouples] uses a channel twice: {ai}")
        kind = tc.get("type", "K")
        if kind not in ("J", "K", "T", "E", "N", "R", "S", "B"):
            raise InvalidInput(
                f"{where}: thermocouple type {kind!r}: expected one of J K T E N R S B"
            )
        cjc = tc.get("cjc", "built-in")
        if not (cjc == "built-in" or (isinstance(cjc, int | float) and math.isfinite(cjc))):
            raise InvalidInput(f'{where}: cjc = {cjc!r}: "built-in" or a temperature in C')
        thermo = ThermocoupleInputs(tuple(ai), kind, cjc)
    return ChannelMap(
        device=device,
        pwm=tuple(channels),
        pwm_frequency_hz=_positive(data, "pwm_frequency_hz", 1000.0, where),
        software_pwm_hz=_positive(data, "software_pwm_hz", 50.0, where),
        watchdog_timeout_s=watchdog,
        thermocouples=thermo,
    )


def load_channel_map(path: str | Path) -> ChannelMap:
    """Read a channel map TOML file (see the module docstring)."""
    p = Path(path)
    try:
        data = tomllib.loads(p.read_text(encoding="utf-8"))
    except OSError as exc:
        raise InvalidInput(f"cannot read channel map {p}: {exc.strerror}") from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise InvalidInput(f"channel map {p}: not valid TOML ({exc})") from None
    return parse_channel_map(data, str(p))


class _SoftwarePwm:
    """Software-timed PWM on digital lines, and the software watchdog of every output."""

    def __init__(self, write_lines: Any, n_lines: int, frequency_hz: float, clock: Clock) -> None:
        self.write_lines = write_lines
        self.duty = np.zeros(n_lines)
        self.period_s = 1.0 / frequency_hz
        self.clock = clock
        self.lock = threading.Lock()
        self.stop_event = threading.Event()
        self.thread: threading.Thread | None = None

    def start(self) -> None:
        self.stop_event.clear()
        self.thread = threading.Thread(target=self._run, name="daq-software-pwm", daemon=True)
        self.thread.start()

    def set(self, duty: NDArray[np.float64]) -> None:
        with self.lock:
            self.duty = duty.copy()

    def _run(self) -> None:
        while not self.stop_event.is_set():
            t0 = self.clock.now()
            with self.lock:
                duty = self.duty.copy()
            on = duty > 0
            if np.any(on):
                self.write_lines([bool(v) for v in on])
                for off_at in sorted(set(duty[on].tolist())):
                    self.clock.sleep(t0 + off_at * self.period_s - self.clock.now())
                    self.write_lines([bool(d > off_at) for d in duty])
            else:
                self.write_lines([False] * len(duty))
            self.stop_event.wait(max(t0 + self.period_s - self.clock.now(), 0.0))
        self.write_lines([False] * len(self.duty))

    def stop(self) -> None:
        self.stop_event.set()
        if self.thread is not None:
            self.thread.join(timeout=1.0)
            self.thread = None


class DaqBackend(BaseBackend):
    """Four PWM outputs (and optional thermocouples) on an NI-DAQmx device.

    Args:
        channels: The channel map.
        daqmx: The ``nidaqmx`` module (default: imported; a fake in tests).
        camera: The camera source of the rig's webcams (``twin.io.cameras``), or None.
        clock: The loop's clock.
        control_period_s: Ts [s]: the software watchdog trips after five periods without a write.
    """

    def __init__(
        self,
        channels: ChannelMap,
        *,
        daqmx: Any = None,
        camera: Any = None,
        clock: Clock | None = None,
        control_period_s: float = 0.02,
    ) -> None:
        super().__init__()
        self.channels = channels
        self._daqmx = daqmx
        self.camera = camera
        self.clock = clock or MonotonicClock()
        self.control_period_s = float(control_period_s)
        self.info: dict[str, Any] = {"thermocouples": channels.thermocouples is not None}
        self.watchdog_note = ""
        self.fault = ""
        self._counters: dict[int, Any] = {}
        self._running: dict[int, bool] = {}
        self._lines_task: Any = None
        self._line_index: list[int] = []
        self._software: _SoftwarePwm | None = None
        self._thermo_task: Any = None
        self._watchdog: Any = None
        self._last_write = 0.0
        self._t0 = 0.0

    # -- driver access ----------------------------------------------------------------------------
    def _module(self) -> Any:
        if self._daqmx is None:
            try:
                import nidaqmx
            except ImportError:
                raise HardwareError(
                    "the nidaqmx package is not installed: pip install 'catheter-twin[hil]'"
                ) from None
            self._daqmx = nidaqmx
        return self._daqmx

    def _check_device(self, daqmx: Any) -> None:
        try:
            names = [d.name for d in daqmx.system.System.local().devices]
        except Exception as exc:  # DaqNotFoundError and friends: no driver on this machine
            raise HardwareError(
                f"NI-DAQmx driver not available ({type(exc).__name__}: {exc}); install NI-DAQmx"
            ) from None
        if self.channels.device not in names:
            raise HardwareError(
                f"NI device {self.channels.device!r} not found; devices present: "
                f"{', '.join(names) or 'none'}"
            )

    # -- hooks ------------------------------------------------------------------------------------
    def _configure(self) -> None:
        daqmx = self._module()
        self._check_device(daqmx)
        consts = daqmx.constants
        cm = self.channels
        try:
            for i, ch in enumerate(cm.pwm):
                if ch.kind != "counter":
                    continue
                task = daqmx.Task()
                task.co_channels.add_co_pulse_chan_freq(
                    cm.physical(ch.channel),
                    idle_state=consts.Level.LOW,
                    freq=cm.pwm_frequency_hz,
                    duty_cycle=0.5,
                )
                task.timing.cfg_implicit_timing(sample_mode=consts.AcquisitionType.CONTINUOUS)
                self._counters[i] = task
                self._running[i] = False  # not started: the output idles low
            self._line_index = [i for i, ch in enumerate(cm.pwm) if ch.kind == "line"]
            if self._line_index:
                task = daqmx.Task()
                for i in self._line_index:
                    task.do_channels.add_do_chan(cm.physical(cm.pwm[i].channel))
                task.write([False] * len(self._line_index))
                self._lines_task = task
            if cm.thermocouples is not None:
                tc = cm.thermocouples
                task = daqmx.Task()
                kind = getattr(consts.ThermocoupleType, tc.type)
                cjc: dict[str, Any] = (
                    {"cjc_source": consts.CJCSource.BUILT_IN}
                    if tc.cjc == "built-in"
                    else {
                        "cjc_source": consts.CJCSource.CONSTANT_USER_VALUE,
                        "cjc_val": float(tc.cjc),
                    }
                )
                for ai in tc.channels:
                    task.ai_channels.add_ai_thrmcpl_chan(
                        cm.physical(ai),
                        min_val=0.0,
                        max_val=150.0,
                        units=consts.TemperatureUnits.DEG_C,
                        thermocouple_type=kind,
                        **cjc,
                    )
                self._thermo_task = task
        except HardwareError:
            raise
        except Exception as exc:  # a DaqError naming the channel the device refused
            self._close()
            raise HardwareError(f"NI-DAQmx refused the channel map: {exc}") from None
        if self.camera is not None:
            self.camera.open()

    def _activate(self) -> None:
        daqmx = self._module()
        cm = self.channels
        if cm.watchdog_timeout_s is not None:
            try:
                wd = daqmx.system.WatchdogTask(cm.device, timeout=cm.watchdog_timeout_s)
                states = [
                    daqmx.system.watchdog.DOExpirationState(
                        physical_channel=cm.physical(cm.pwm[i].channel),
                        expiration_state=daqmx.constants.Level.LOW,
                    )
                    for i in self._line_index
                ]
                if states:
                    wd.cfg_watchdog_do_expir_states(states)
                wd.start()
                self._watchdog = wd
            except Exception as exc:  # the device has none: the software watchdog remains
                self.watchdog_note = f"hardware watchdog unavailable: {exc}"
        if self._lines_task is not None:
            lines_task = self._lines_task
            self._software = _SoftwarePwm(
                lambda values: lines_task.write(values),
                len(self._line_index),
                cm.software_pwm_hz,
                self.clock,
            )
            self._software.start()
        self._t0 = self._last_write = self.clock.now()

    def _write(self, duty: NDArray[np.float64]) -> None:
        daqmx = self._module()
        self._last_write = self.clock.now()
        if self.fault:
            duty = np.zeros(len(duty))
        for i, task in self._counters.items():
            d = float(duty[i])
            if d < MIN_COUNTER_DUTY:
                if self._running[i]:
                    task.stop()  # idle state: low
                    self._running[i] = False
                continue
            sample = daqmx.types.CtrFreq(
                freq=self.channels.pwm_frequency_hz, duty_cycle=min(d, 1.0 - MIN_COUNTER_DUTY)
            )
            task.write(sample)
            if not self._running[i]:
                task.start()
                self._running[i] = True
        if self._software is not None:
            self._software.set(np.asarray([duty[i] for i in self._line_index], dtype=float))
        if self._watchdog is not None:
            self._watchdog.reset_timer()

    def check_watchdog(self) -> bool:
        """The software watchdog: no write within five periods -> outputs low, fault latched."""
        silent = self.clock.now() - self._last_write
        if self.state == "active" and silent > WATCHDOG_PERIODS * self.control_period_s:
            if not self.fault:
                self.fault = f"software watchdog: no write for {silent:.3f} s; outputs low"
            self._write(np.zeros(len(self.channels.pwm)))
            return True
        return False

    def _read(self) -> Sample:
        self.check_watchdog()
        t = self.clock.now() - self._t0 if self.state == "active" else 0.0
        temps = None
        if self._thermo_task is not None:
            try:
                values = self._thermo_task.read()
            except Exception as exc:
                raise HardwareError(f"thermocouple read failed: {exc}") from None
            temps = np.asarray(values, dtype=float) + KELVIN_OFFSET
        frames: dict[str, Any] = {}
        if self.camera is not None:
            frames = self.camera.grab(t) or {}
        return Sample(t_s=t, temperatures_k=temps, frames=frames, flags=1 if self.fault else 0)

    def _deactivate(self) -> None:
        for i, task in self._counters.items():
            if self._running.get(i):
                task.stop()
                self._running[i] = False
        if self._software is not None:
            self._software.stop()
            self._software = None
        if self._watchdog is not None:
            try:
                self._watchdog.stop()
            finally:
                self._watchdog.close()
                self._watchdog = None

    def _close(self) -> None:
        for task in [*self._counters.values(), self._lines_task, self._thermo_task]:
            if task is not None:
                try:
                    task.close()
                except Exception:  # closing a task of a vanished device: nothing left to do
                    pass
        self._counters, self._running = {}, {}
        self._lines_task = self._thermo_task = None
        if self.camera is not None:
            self.camera.close()
