"""A recording fake of the part of the ``nidaqmx`` API that ``twin.io.daq`` uses.

NOT a hardware test aid: it checks that the backend asks the driver for the right channels, timing
and values, in the right order; it cannot show that a device does what it is asked.
"""

from __future__ import annotations

import enum
import types
from collections import namedtuple
from typing import Any

calls: list[tuple[Any, ...]] = []
"""Every call made through the fake, in order: (what, task id, details...)."""


class Level(enum.Enum):
    LOW = 0
    HIGH = 1


class AcquisitionType(enum.Enum):
    CONTINUOUS = 1


class TemperatureUnits(enum.Enum):
    DEG_C = 1


class ThermocoupleType(enum.Enum):
    J = 1
    K = 2
    T = 3
    E = 4
    N = 5
    R = 6
    S = 7
    B = 8


class CJCSource(enum.Enum):
    BUILT_IN = 1
    CONSTANT_USER_VALUE = 2


constants = types.SimpleNamespace(
    Level=Level,
    AcquisitionType=AcquisitionType,
    TemperatureUnits=TemperatureUnits,
    ThermocoupleType=ThermocoupleType,
    CJCSource=CJCSource,
)
CtrFreq = namedtuple("CtrFreq", ["freq", "duty_cycle"])
types_ns = types.SimpleNamespace(CtrFreq=CtrFreq)

devices = ["Dev1"]
"""Device names the fake system reports (tests change it)."""
watchdog_supported = True
refuse_channel: str | None = None
"""A physical channel name the fake driver refuses (as DaqError would)."""
thermocouple_values = [24.0, 25.0, 26.0, 27.0]
_next_id = 0


class DaqError(Exception):
    pass


class _Collection:
    def __init__(self, task: Task, kind: str) -> None:
        self.task, self.kind = task, kind

    def _add(self, name: str, **kwargs: Any) -> None:
        if refuse_channel is not None and name == refuse_channel:
            raise DaqError(f"Device cannot do that: {name} (-200220)")
        self.task.channels.append((self.kind, name, kwargs))
        calls.append(("add", self.task.id, self.kind, name, kwargs))

    def add_co_pulse_chan_freq(self, counter: str, **kwargs: Any) -> None:
        self._add(counter, **kwargs)

    def add_do_chan(self, lines: str, **kwargs: Any) -> None:
        self._add(lines, **kwargs)

    def add_ai_thrmcpl_chan(self, physical_channel: str, **kwargs: Any) -> None:
        self._add(physical_channel, **kwargs)


class _Timing:
    def __init__(self, task: Task) -> None:
        self.task = task

    def cfg_implicit_timing(self, **kwargs: Any) -> None:
        calls.append(("timing", self.task.id, kwargs))


class Task:
    def __init__(self) -> None:
        global _next_id
        self.id, _next_id = _next_id, _next_id + 1
        self.channels: list[tuple[str, str, dict[str, Any]]] = []
        self.co_channels = _Collection(self, "co")
        self.do_channels = _Collection(self, "do")
        self.ai_channels = _Collection(self, "ai")
        self.timing = _Timing(self)
        self.started = False
        self.closed = False
        self.written: list[Any] = []
        calls.append(("task", self.id))

    def start(self) -> None:
        self.started = True
        calls.append(("start", self.id))

    def stop(self) -> None:
        self.started = False
        calls.append(("stop", self.id))

    def write(self, value: Any) -> None:
        self.written.append(value)
        calls.append(("write", self.id, value))

    def read(self) -> list[float]:
        calls.append(("read", self.id))
        return list(thermocouple_values[: len(self.channels)])

    def close(self) -> None:
        self.closed = True
        calls.append(("close", self.id))


class WatchdogTask:
    def __init__(self, device_name: str, timeout: float = 10) -> None:
        if not watchdog_supported:
            raise DaqError(f"{device_name} has no watchdog timer (-200433)")
        self.device, self.timeout = device_name, timeout
        calls.append(("watchdog", device_name, timeout))

    def cfg_watchdog_do_expir_states(self, states: list[Any]) -> None:
        calls.append(
            ("watchdog_states", [(s.physical_channel, s.expiration_state) for s in states])
        )

    def start(self) -> None:
        calls.append(("watchdog_start",))

    def reset_timer(self) -> None:
        calls.append(("watchdog_reset",))

    def stop(self) -> None:
        calls.append(("watchdog_stop",))

    def close(self) -> None:
        calls.append(("watchdog_close",))


DOExpirationState = namedtuple("DOExpirationState", ["physical_channel", "expiration_state"])


class _System:
    @property
    def devices(self) -> list[Any]:
        return [types.SimpleNamespace(name=n) for n in devices]


system = types.SimpleNamespace(
    System=types.SimpleNamespace(local=lambda: _System()),
    WatchdogTask=WatchdogTask,
    watchdog=types.SimpleNamespace(DOExpirationState=DOExpirationState),
)


def module() -> types.SimpleNamespace:
    """The fake as the ``daqmx`` module object the backend takes (state reset)."""
    global devices, watchdog_supported, refuse_channel, _next_id
    calls.clear()
    devices, watchdog_supported, refuse_channel, _next_id = ["Dev1"], True, None, 0
    return types.SimpleNamespace(
        Task=Task, constants=constants, types=types_ns, system=system, DaqError=DaqError
    )
