"""The run folder: ``log.h5`` (written incrementally), ``summary.json`` and the plots.

HDF5 layout (architecture.md): root datasets with one row per control period, named with their
units; the model XML and the resolved parameters are root attributes, so any run can be replayed.
Rows are buffered and flushed every ``flush_interval_s`` of wall time (or ``flush_rows`` rows,
whichever comes first), so an interrupted run (Ctrl-C, an exception, SIGTERM) leaves a readable
log of everything simulated up to the last flush and the rows still in the buffer, and a
``summary.json`` with ``"complete": false``; a hard kill loses at most the last second. (A flush
costs ~8 ms whatever its size: every 50 rows it was a third of a 100x-real-time loop.)
"""

from __future__ import annotations

import json
import math
import os
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from twin.errors import InvalidInput

__all__ = [
    "LOG_COLUMNS",
    "COLUMN_META",
    "RunRecorder",
    "check_writable",
    "jsonable",
    "read_log",
    "write_summary",
]

LOG_COLUMNS: dict[str, tuple[int, ...]] = {
    "t_s": (),
    "duty": (4,),
    "current_a": (4,),
    "temperature_c": (4,),
    "temperature_estimate_c": (4,),
    "temperature_measured_c": (4,),
    "stress_pa": (4,),
    "strain": (4,),
    "tendon_length_m": (4,),
    "fraction_detwinned": (4,),
    "fraction_austenite": (4,),
    "tip_true_m": (3,),
    "tip_measured_m": (3,),
    "theta_deg": (),
    "phi_deg": (),
    "theta_measured_deg": (),
    "phi_measured_deg": (),
    "theta_measured_rad": (),
    "phi_measured_rad": (),
    "measurement_t_s": (),
    "theta_ref_deg": (),
    "phi_ref_deg": (),
    "theta_ref_rad": (),
    "phi_ref_rad": (),
    "measurement_valid": (),
    "safety_flags": (),
    "backend_flags": (),
    "frame_index": (),
    "loop_lateness_ms": (),
}
"""Every dataset of ``log.h5`` and its per-row shape.

Per row ``k`` (the sample time ``t_s``): the true state of the twin (``current_a``,
``temperature_c``, ``stress_pa``, ``strain``, ``tendon_length_m``, ``fraction_*``, ``tip_true_m``,
``theta_deg``, ``phi_deg``; NaN on hardware), what the loop saw (the measurement ``*_measured_*``,
``measurement_t_s``, ``measurement_valid``; ``temperature_estimate_c`` of the thermal observer and
``temperature_measured_c`` when the backend reports temperatures) and what it decided (``duty``,
written and held until the next row; the reference ``*_ref_*``; ``safety_flags``). The radian columns
repeat the degree ones exactly, so a replay feeds a controller the very numbers it saw;
``frame_index`` numbers the camera frames (PNG names of ``--save-frames``), -1 between frames;
``loop_lateness_ms`` is how late the real-time loop woke for that sample (NaN off line).
"""

_TENDONS = "xz+, xz-, yz+, yz-"
_XYZ = "x, y, z (base frame)"
COLUMN_META: dict[str, dict[str, str]] = {
    "t_s": {"unit": "s", "meaning": "sample time"},
    "duty": {"unit": "1", "columns": _TENDONS, "meaning": "PWM duty written at t_s, held"},
    "current_a": {"unit": "A", "columns": _TENDONS, "meaning": "true rms current (twin)"},
    "temperature_c": {"unit": "C", "columns": _TENDONS, "meaning": "true temperature (twin)"},
    "temperature_estimate_c": {"unit": "C", "columns": _TENDONS, "meaning": "thermal observer"},
    "temperature_measured_c": {"unit": "C", "columns": _TENDONS, "meaning": "thermocouples"},
    "stress_pa": {"unit": "Pa", "columns": _TENDONS, "meaning": "tendon stress (twin)"},
    "strain": {"unit": "1 (fraction)", "columns": _TENDONS, "meaning": "tendon strain (twin)"},
    "tendon_length_m": {"unit": "m", "columns": _TENDONS, "meaning": "MuJoCo tendon length"},
    "fraction_detwinned": {"unit": "1", "columns": _TENDONS, "meaning": "HRNN x_M+ (twin)"},
    "fraction_austenite": {"unit": "1", "columns": _TENDONS, "meaning": "HRNN x_A (twin)"},
    "tip_true_m": {"unit": "m", "columns": _XYZ, "meaning": "true tip (twin)"},
    "tip_measured_m": {"unit": "m", "columns": _XYZ, "meaning": "measured tip (held)"},
    "theta_deg": {"unit": "deg", "meaning": "true bend"},
    "phi_deg": {"unit": "deg", "meaning": "true bending-plane orientation"},
    "theta_measured_deg": {"unit": "deg", "meaning": "measured bend"},
    "phi_measured_deg": {"unit": "deg", "meaning": "measured orientation"},
    "theta_measured_rad": {"unit": "rad", "meaning": "measured bend, exact"},
    "phi_measured_rad": {"unit": "rad", "meaning": "measured orientation, exact"},
    "measurement_t_s": {"unit": "s", "meaning": "time of the measurement used"},
    "theta_ref_deg": {"unit": "deg", "meaning": "reference bend"},
    "phi_ref_deg": {"unit": "deg", "meaning": "reference orientation"},
    "theta_ref_rad": {"unit": "rad", "meaning": "reference bend, exact"},
    "phi_ref_rad": {"unit": "rad", "meaning": "reference orientation, exact"},
    "measurement_valid": {"unit": "bool", "meaning": "the measurement was valid"},
    "safety_flags": {"unit": "bits", "meaning": "SafetyFlag word (bits: attribute 'bits')"},
    "backend_flags": {"unit": "bits", "meaning": "backend status bits (0 = nominal)"},
    "frame_index": {"unit": "1", "meaning": "camera frame number, -1 between frames"},
    "loop_lateness_ms": {"unit": "ms", "meaning": "real-time wake-up lateness (NaN off line)"},
}
"""Attributes of every dataset of ``log.h5``: unit, column names, meaning (true-state columns are
NaN on hardware)."""

_INT_COLUMNS = {
    "measurement_valid": np.int8,
    "safety_flags": np.int32,
    "backend_flags": np.int32,
    "frame_index": np.int32,
}
_INT_DEFAULTS = {"frame_index": -1}


def check_writable(out_dir: Path) -> None:
    """Fail before anything runs if ``out_dir`` cannot hold a run (exists and is not empty, or
    cannot be created or written)."""
    if out_dir.exists() and (not out_dir.is_dir() or any(out_dir.iterdir())):
        raise InvalidInput(f"output folder {out_dir} exists and is not empty; choose another")
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
        probe = out_dir / ".write-test"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as exc:
        raise InvalidInput(f"cannot write to output folder {out_dir}: {exc.strerror}") from exc


class RunRecorder:
    """Writes one run: ``with RunRecorder(...) as rec: rec.append(row) ...; rec.finish(summary)``.

    Leaving the block without :meth:`finish` (an exception, Ctrl-C) flushes the rows, closes the log
    and writes ``summary.json`` with ``complete: false`` and the error.
    """

    def __init__(
        self,
        out_dir: Path,
        attributes: Mapping[str, str],
        *,
        flush_rows: int = 5000,
        chunk_rows: int = 500,
        flush_interval_s: float = 1.0,
    ) -> None:
        self.out_dir = Path(out_dir)
        self.path = self.out_dir / "log.h5"
        self._file = h5py.File(self.path, "w")
        for key, value in attributes.items():
            self._file.attrs[key] = value
        self._datasets = {}
        for name, shape in LOG_COLUMNS.items():
            self._datasets[name] = self._file.create_dataset(
                name,
                shape=(0, *shape),
                maxshape=(None, *shape),
                chunks=(chunk_rows, *shape),
                dtype=_INT_COLUMNS.get(name, np.float64),
            )
            for key, value in COLUMN_META.get(name, {}).items():
                self._datasets[name].attrs[key] = value
        self._buffer: dict[str, list[Any]] = {name: [] for name in LOG_COLUMNS}
        # what a missing column holds (shared: a flush copies the rows into the file)
        self._missing = {
            name: np.full(shape, _INT_DEFAULTS.get(name, 0))
            if name in _INT_COLUMNS
            else np.full(shape, np.nan)
            for name, shape in LOG_COLUMNS.items()
        }
        self._flush_rows = flush_rows
        self._flush_interval_s = flush_interval_s
        self._flushed_at = time.monotonic()
        self.rows = 0
        self.finished = False
        self.summary: dict[str, Any] = {}

    def append(self, row: Mapping[str, Any]) -> None:
        """Add one control period; missing columns are NaN (0 for the integer columns, -1 for
        ``frame_index``)."""
        missing = self._missing
        for name, values in self._buffer.items():
            value = row.get(name)
            values.append(missing[name] if value is None else value)
        if (
            len(self._buffer["t_s"]) >= self._flush_rows
            or time.monotonic() - self._flushed_at >= self._flush_interval_s
        ):
            self.flush()

    def flush(self) -> None:
        self._flushed_at = time.monotonic()
        n = len(self._buffer["t_s"])
        if n == 0:
            return
        for name, values in self._buffer.items():
            ds = self._datasets[name]
            ds.resize(self.rows + n, axis=0)
            ds[self.rows : self.rows + n] = np.asarray(values)
            values.clear()
        self.rows += n
        self._file.flush()

    def arrays(self) -> dict[str, np.ndarray]:
        """Everything logged so far (flushes first)."""
        self.flush()
        return {name: ds[()] for name, ds in self._datasets.items()}

    def set_dataset_attributes(self, name: str, **attributes: str) -> None:
        """More attributes on one dataset (e.g. the meaning of each safety flag bit)."""
        for key, value in attributes.items():
            self._datasets[name].attrs[key] = value

    def finish(self, summary: Mapping[str, Any]) -> None:
        """Close the log and write ``summary.json`` with ``complete: true``."""
        self.summary = {**summary, "complete": True, "rows": self.rows + len(self._buffer["t_s"])}
        self._close()
        self.finished = True

    def _close(self) -> None:
        if self._file.id.valid:
            self.flush()
            self._file.attrs["complete"] = bool(self.summary.get("complete", False))
            self._file.close()
        write_summary(self.out_dir, self.summary or {"complete": False})

    def abort(self, summary: Mapping[str, Any], error: str) -> None:
        self.summary = {**summary, "complete": False, "error": error}
        self._close()

    def __enter__(self) -> RunRecorder:
        return self

    def __exit__(self, exc_type: Any, exc: Any, tb: Any) -> None:
        if not self.finished:
            if exc_type is not None and issubclass(exc_type, KeyboardInterrupt):
                reason = "terminated" if exc_type.__name__ == "Terminated" else "interrupted"
            else:
                reason = repr(exc)
            self.abort(self.summary, reason)


def jsonable(value: Any) -> Any:
    """``value`` with numpy types made plain and NaN/inf made None (valid JSON, as summary.json)."""
    return _jsonable(value)


def _jsonable(value: Any) -> Any:
    if isinstance(value, Mapping):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple | np.ndarray):
        return [_jsonable(v) for v in value]
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def write_summary(out_dir: Path, summary: Mapping[str, Any]) -> Path:
    """Write ``summary.json`` atomically (temporary file, then rename)."""
    path = Path(out_dir) / "summary.json"
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(_jsonable(summary), indent=2), encoding="utf-8")
    os.replace(tmp, path)
    return path


def read_log(path: Path) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """The datasets and attributes of a ``log.h5``."""
    with h5py.File(path, "r") as f:
        return {k: f[k][()] for k in f.keys()}, dict(f.attrs)
