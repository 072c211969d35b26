"""A recorded run as an IO backend: play ``log.h5`` (and its saved frames) back through the loop.

:class:`ReplayBackend` answers, row by row, what the run's backend answered: the sample time, the
tip measurement the controller saw (``deliver="tip"``, exact: the log keeps the radians and the
measurement time) or the camera frames saved with ``--save-frames`` (``deliver="frames"``: the
tracker runs again on the very images), the measured temperatures when there were any, and the
recorded true state for the new log. It records every duty written, so a replay of the same
controller on the same measurements can be checked against the recorded outputs
(``catheter-twin replay``); another controller shows what it would have commanded.

A replay is open loop with respect to the plant: the recorded catheter does not react to the new
duties. It tests trackers and controllers on recorded data, not the plant.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from twin.errors import DataFileError, InvalidInput, InvalidParameter
from twin.io.protocol import BaseBackend, Sample
from twin.measurement import TipMeasurement
from twin.params import CAMERA_NAMES, KELVIN_OFFSET, TwinParams
from twin.records.video import frame_png_path

__all__ = ["ReplayBackend", "RecordedLog", "load_recorded_log", "TRUTH_COLUMNS"]

TRUTH_COLUMNS = (
    "current_a",
    "temperature_c",
    "stress_pa",
    "strain",
    "tendon_length_m",
    "fraction_detwinned",
    "fraction_austenite",
    "tip_true_m",
    "theta_deg",
    "phi_deg",
)
"""The recorded true-state columns a replay passes on to the new log."""

_NEEDED = ("t_s", "duty", "measurement_valid")


class RecordedLog:
    """The datasets and attributes of a run's ``log.h5``, checked for what a replay needs.

    Attributes:
        path: The log file.
        data: Dataset name -> array (one row per control period).
        attrs: The log's attributes (model XML, parameters, scenario, seed, ...).
    """

    def __init__(self, path: Path, data: dict[str, np.ndarray], attrs: dict[str, Any]) -> None:
        self.path = Path(path)
        self.data = data
        self.attrs = attrs
        missing = [name for name in _NEEDED if name not in data]
        if missing:
            raise DataFileError(f"{path}: not a run log (missing {', '.join(missing)})")
        self.rows = int(len(data["t_s"]))
        if self.rows < 2:
            raise DataFileError(f"{path}: {self.rows} row(s); a replay needs at least two")

    @property
    def params(self) -> TwinParams:
        """The resolved parameters of the recorded run."""
        try:
            return TwinParams.from_dict(
                json.loads(str(self.attrs["params_json"])), where=str(self.path)
            )
        except (KeyError, json.JSONDecodeError) as exc:
            raise DataFileError(f"{self.path}: no readable params_json attribute ({exc})") from None

    @property
    def frames_dir(self) -> Path:
        """Where ``--save-frames`` put the run's PNG views."""
        return self.path.parent / "frames"

    def has(self, name: str) -> bool:
        """Whether the log holds dataset ``name`` with at least one finite value."""
        values = self.data.get(name)
        return values is not None and bool(np.any(np.isfinite(values)))


def load_recorded_log(path: str | Path) -> RecordedLog:
    """Read a run's ``log.h5``; a missing, unreadable or foreign file raises DataFileError."""
    import h5py

    p = Path(path)
    try:
        with h5py.File(p, "r") as f:
            data = {k: f[k][()] for k in f.keys() if isinstance(f[k], h5py.Dataset)}
            attrs = dict(f.attrs)
    except (OSError, KeyError) as exc:
        raise DataFileError(f"cannot read run log {p}: {exc}") from None
    return RecordedLog(p, data, attrs)


class ReplayBackend(BaseBackend):
    """Plays a recorded run back, one row per :meth:`read`.

    Args:
        log: The recorded run (:func:`load_recorded_log`).
        deliver: ``"tip"`` (the recorded measurements) or ``"frames"`` (the saved PNG frames).

    Attributes:
        written: Every duty written, in order (row k's decision at ``written[k]``).
    """

    def __init__(self, log: RecordedLog, deliver: str = "tip") -> None:
        super().__init__()
        if deliver not in ("tip", "frames"):
            raise InvalidParameter(f"deliver = {deliver!r}; expected tip or frames")
        d = log.data
        if deliver == "tip" and not ("measurement_t_s" in d and "theta_measured_rad" in d):
            raise DataFileError(
                f"{log.path}: the log has no exact measurements (measurement_t_s, "
                "theta_measured_rad): it was written by an older version"
            )
        if deliver == "frames":
            if "frame_index" not in d or not np.any(d["frame_index"] >= 0):
                raise DataFileError(f"{log.path}: the run recorded no camera frames")
            first = frame_png_path(log.frames_dir, CAMERA_NAMES[0], int(np.max(d["frame_index"])))
            if not first.exists():
                raise DataFileError(
                    f"{log.path}: frames were not saved ({first} missing; run with --save-frames)"
                )
        self.log = log
        self.deliver = deliver
        self.written: list[NDArray[np.float64]] = []
        self._row = 0

    @property
    def control_period_s(self) -> float:
        """The recorded sample spacing [s] (median of the time differences)."""
        return float(np.median(np.diff(self.log.data["t_s"])))

    def _configure(self) -> None:
        self._row = 0
        self.written = []

    def _write(self, duty: NDArray[np.float64]) -> None:
        self.written.append(duty.copy())

    def _read(self) -> Sample:
        k = self._row
        if k >= self.log.rows:
            raise InvalidInput(f"replay of {self.log.path} has no row {k} (it has {self.log.rows})")
        self._row += 1
        d = self.log.data
        t = float(d["t_s"][k])
        truth = {name: d[name][k] for name in TRUTH_COLUMNS if name in d}
        temps = None
        if "temperature_measured_c" in d and np.all(np.isfinite(d["temperature_measured_c"][k])):
            temps = d["temperature_measured_c"][k] + KELVIN_OFFSET
        frames: dict[str, NDArray[Any]] = {}
        frame_index = int(d["frame_index"][k]) if "frame_index" in d else -1
        tip = None
        if self.deliver == "frames":
            if frame_index >= 0:
                frames = self._frames(frame_index)
        else:
            tip = self._measurement(k)
        return Sample(
            t_s=t,
            temperatures_k=temps,
            tip=tip,
            frames=frames,
            frame_index=frame_index,
            truth=truth,
        )

    def _measurement(self, k: int) -> TipMeasurement:
        d = self.log.data
        t_m = float(d["measurement_t_s"][k])
        if not bool(d["measurement_valid"][k]):
            return TipMeasurement.invalid(t_m if math.isfinite(t_m) else 0.0, "recorded invalid")
        tip = d["tip_measured_m"][k]
        return TipMeasurement(
            t_s=t_m,
            valid=True,
            tip_m=(float(tip[0]), float(tip[1]), float(tip[2])),
            theta_rad=float(d["theta_measured_rad"][k]),
            phi_rad=float(d["phi_measured_rad"][k]),
        )

    def _frames(self, index: int) -> dict[str, NDArray[Any]]:
        import cv2

        out = {}
        for name in CAMERA_NAMES:
            path = frame_png_path(self.log.frames_dir, name, index)
            image = cv2.imread(str(path), cv2.IMREAD_COLOR)
            if image is None:
                raise DataFileError(f"cannot read replay frame {path}")
            out[name] = image
        return out

    def recorded_reference_at(self) -> Any:
        """t [s] -> the recorded (theta_ref_rad, phi_ref_rad) of the row at (or before) t."""
        d = self.log.data
        if "theta_ref_rad" not in d or not np.any(np.isfinite(d["theta_ref_rad"])):
            raise DataFileError(f"{self.log.path}: no recorded reference (an open-loop run?)")
        times, theta, phi = d["t_s"], d["theta_ref_rad"], d["phi_ref_rad"]

        def reference_at(t: float) -> tuple[float, float]:
            i = max(int(np.searchsorted(times, t + 1e-9, side="right")) - 1, 0)
            return float(theta[i]), float(phi[i])

        return reference_at
