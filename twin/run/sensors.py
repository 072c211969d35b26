"""Tip sensors: how the loop turns a backend's :class:`~twin.io.protocol.Sample` into a measurement.

A controller sees only :class:`twin.measurement.TipMeasurement` objects, made here the same way on
the twin, on a replayed log and on the rig:

* ``camera``: the backend delivers images (rendered views on the twin, webcam frames on the rig, PNG
  frames of a replayed run); the OpenCV :class:`~twin.vision.tracker.TipTracker` measures each new
  pair, and the last measurement is held between frames, as the thesis' 5 Hz vision did
  (thesis-facts.md: sensing). A frame without a tip becomes an invalid measurement.
* ``truth``: the backend delivers a tip itself (the twin's true tip, an electromagnetic tracker, a
  replayed log's measurements); it is passed on as it is.

One registry (:data:`SENSORS`): adding a sensor is one :func:`register_sensor` call. Each entry says
what it needs the backend to deliver (``frames`` or ``tip``), so the composition layer can configure
the backend to match.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

from twin.errors import InvalidInput, UnknownName
from twin.io.protocol import Sample
from twin.measurement import TipMeasurement
from twin.vision.calibration import RigCalibration

__all__ = [
    "TipSensor",
    "SensorEntry",
    "SENSORS",
    "SENSOR_NEEDS",
    "register_sensor",
    "sensor_names",
    "make_sensor",
    "CameraTipSensor",
    "BackendTipSensor",
]

SENSOR_NEEDS = ("frames", "tip")
"""What a sensor can need from the backend: camera images, or a tip it measured itself."""


@runtime_checkable
class TipSensor(Protocol):
    """What the loop calls once per control period."""

    name: str

    def measure(self, sample: Sample) -> TipMeasurement:
        """The measurement the controller sees for ``sample`` (held or invalid, never NaN)."""
        ...


class CameraTipSensor:
    """The hardware tracker on the sample's frames, held between frames.

    Args:
        calibration: The rig calibration (exact from the model on the twin, from chessboard images
            on the rig).

    Attributes:
        frames: Frame pairs tracked so far; ``invalid_frames``: those without a valid tip.
    """

    name = "camera"

    def __init__(self, calibration: RigCalibration) -> None:
        from twin.vision.tracker import TipTracker

        self.tracker = TipTracker(calibration)
        self.last = TipMeasurement.invalid(0.0, "not measured yet")
        self.frames = 0
        self.invalid_frames = 0

    def measure(self, sample: Sample) -> TipMeasurement:
        """A new tracker measurement when the sample carries frames, else the held one."""
        if not sample.frames:
            return self.last
        previous = self.last if self.last.valid else None
        self.last = self.tracker.measure(sample.frames, t_s=sample.t_s, previous=previous)
        self.frames += 1
        self.invalid_frames += int(not self.last.valid)
        return self.last


class BackendTipSensor:
    """The backend's own tip measurement, passed on; the last one held when a sample has none."""

    name = "truth"

    def __init__(self) -> None:
        self.last = TipMeasurement.invalid(0.0, "not measured yet")

    def measure(self, sample: Sample) -> TipMeasurement:
        """``sample.tip`` when present, else the last one (invalid until the first)."""
        if sample.tip is not None:
            self.last = sample.tip
        return self.last


@dataclass(frozen=True)
class SensorEntry:
    """A registered sensor.

    Attributes:
        name: The CLI name (``--sensor``).
        needs: What the backend must deliver: ``frames`` or ``tip``.
        description: One line for ``--help`` and the summary.
        factory: calibration (None when ``needs`` is ``tip``) -> a fresh :class:`TipSensor`.
    """

    name: str
    needs: str
    description: str
    factory: Callable[[RigCalibration | None], TipSensor]


SENSORS: dict[str, SensorEntry] = {}
"""Every sensor by name."""


def register_sensor(
    name: str,
    needs: str,
    description: str,
    factory: Callable[[RigCalibration | None], TipSensor],
    *,
    replace: bool = False,
) -> SensorEntry:
    """Add a sensor to :data:`SENSORS`.

    Raises:
        InvalidInput: a taken name (unless ``replace``) or an unknown ``needs``.
    """
    if name in SENSORS and not replace:
        raise InvalidInput(f"sensor {name!r} is already registered")
    if needs not in SENSOR_NEEDS:
        raise InvalidInput(f"sensor {name!r}: needs {needs!r}; expected {', '.join(SENSOR_NEEDS)}")
    entry = SensorEntry(name, needs, description, factory)
    SENSORS[name] = entry
    return entry


def sensor_names() -> tuple[str, ...]:
    """Registered names, in registration order."""
    return tuple(SENSORS)


def sensor_entry(name: str) -> SensorEntry:
    """The entry called ``name``; unknown names list the known ones."""
    try:
        return SENSORS[name]
    except KeyError:
        raise UnknownName(
            f"unknown sensor {name!r}; expected one of {', '.join(sensor_names())}"
        ) from None


def make_sensor(name: str, calibration: RigCalibration | None = None) -> TipSensor:
    """A fresh sensor called ``name``.

    Raises:
        UnknownName: no such sensor.
        InvalidInput: a frame sensor without a calibration.
    """
    entry = sensor_entry(name)
    if entry.needs == "frames" and calibration is None:
        raise InvalidInput(f"sensor {name!r} tracks images: it needs a camera calibration")
    return entry.factory(calibration)


def _camera(calibration: RigCalibration | None) -> TipSensor:
    if calibration is None:  # make_sensor checks; kept for direct factory calls
        raise InvalidInput("the camera sensor needs a camera calibration")
    return CameraTipSensor(calibration)


register_sensor(
    "camera",
    "frames",
    "two orthogonal cameras -> the OpenCV tip tracker, held between frames",
    _camera,
)
register_sensor(
    "truth",
    "tip",
    "the backend's own tip (the twin's true tip; an EM tracker on a rig), every period",
    lambda calibration: BackendTipSensor(),
)
