"""Reading isobaric SMA heating/cooling curves in the Flexinol format.

The format (``twin/data/flexinol/README.md``): one
header line ``Temperature Strain Stress`` and whitespace-separated rows in degrees Celsius,
dimensionless strain and MPa. Each file is one heating and cooling under a nominally constant
tensile stress. Inside the twin the curve is held in SI units (K, Pa).

Every malformed file raises :class:`twin.errors.DataFileError` with the file and line number.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from twin.errors import DataFileError

__all__ = [
    "HEADER",
    "MIN_ROWS",
    "IsobaricCurve",
    "read_isobaric",
    "read_isobaric_files",
    "write_isobaric",
]

HEADER = ("Temperature", "Strain", "Stress")
"""The column names of the header line, in order (units C, 1, MPa)."""

MIN_ROWS = 10
"""Fewest data rows a curve may have: below this no fit or comparison means anything."""

_KELVIN = 273.15


@dataclass(frozen=True)
class IsobaricCurve:
    """One isobaric heating/cooling curve in SI units.

    Attributes:
        path: the file it was read from ("" when built in memory).
        temperature_k: wire temperature per sample [K], shape (n,).
        strain: measured strain per sample [1], zero in full austenite under load, shape (n,).
        stress_pa: measured tensile stress per sample [Pa], shape (n,).
    """

    path: str
    temperature_k: np.ndarray
    strain: np.ndarray
    stress_pa: np.ndarray

    def __post_init__(self) -> None:
        n = self.temperature_k.shape
        if self.strain.shape != n or self.stress_pa.shape != n or len(n) != 1:
            raise DataFileError(
                f"{self.path or 'curve'}: temperature, strain and stress must be 1-D of one "
                f"length; got shapes {self.temperature_k.shape}, {self.strain.shape}, "
                f"{self.stress_pa.shape}"
            )

    @property
    def n(self) -> int:
        """Number of samples."""
        return int(self.temperature_k.shape[0])

    @property
    def nominal_stress_pa(self) -> float:
        """The nominal (median measured) stress of the curve [Pa]."""
        return float(np.median(self.stress_pa))

    @property
    def temperature_c(self) -> np.ndarray:
        """Temperature in degrees Celsius (for plots and reports)."""
        return self.temperature_k - _KELVIN

    @property
    def label(self) -> str:
        """Short name, e.g. ``100MPa``."""
        return f"{self.nominal_stress_pa / 1e6:.0f}MPa"


def read_isobaric(path: str | Path) -> IsobaricCurve:
    """Read one curve in the Flexinol format.

    Args:
        path: file with the header ``Temperature Strain Stress`` and rows in C, strain, MPa.

    Returns:
        The curve in K, strain and Pa.

    Raises:
        DataFileError: missing or unreadable file, wrong header, a row without three numbers,
            a non-numeric or non-finite value, or fewer than :data:`MIN_ROWS` rows. The message
            names the file and the line.
    """
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise DataFileError(f"{p}: cannot read isobaric curve: {exc}") from exc
    lines = text.splitlines()
    if not lines:
        raise DataFileError(f"{p}:1: empty file; expected header {' '.join(HEADER)!r}")
    header = tuple(lines[0].split())
    if header != HEADER:
        raise DataFileError(
            f"{p}:1: header {lines[0].strip()!r}; expected {' '.join(HEADER)!r} (C, strain, MPa)"
        )
    rows: list[tuple[float, float, float]] = []
    for lineno, line in enumerate(lines[1:], start=2):
        fields = line.split()
        if not fields:
            continue  # blank lines (a trailing newline) carry nothing
        if len(fields) != 3:
            raise DataFileError(
                f"{p}:{lineno}: {len(fields)} values; expected 3 (Temperature Strain Stress)"
            )
        values = []
        for name, field in zip(HEADER, fields, strict=True):
            try:
                v = float(field)
            except ValueError:
                raise DataFileError(f"{p}:{lineno}: {name} {field!r} is not a number") from None
            if not math.isfinite(v):
                raise DataFileError(f"{p}:{lineno}: {name} is {field!r}; must be finite")
            values.append(v)
        rows.append((values[0], values[1], values[2]))
    if len(rows) < MIN_ROWS:
        raise DataFileError(
            f"{p}:{len(lines)}: {len(rows)} data rows; at least {MIN_ROWS} are needed"
        )
    arr = np.asarray(rows, dtype=float)
    return IsobaricCurve(
        path=str(p),
        temperature_k=arr[:, 0] + _KELVIN,
        strain=arr[:, 1].copy(),
        stress_pa=arr[:, 2] * 1e6,
    )


def read_isobaric_files(paths: Sequence[str | Path]) -> list[IsobaricCurve]:
    """Read several curves; the first malformed file raises (see :func:`read_isobaric`)."""
    if not paths:
        raise DataFileError("no isobaric data files given")
    return [read_isobaric(p) for p in paths]


def write_isobaric(path: str | Path, curve: IsobaricCurve) -> None:
    """Write a curve in the Flexinol format (C, strain, MPa), the inverse of :func:`read_isobaric`."""
    data = np.column_stack([curve.temperature_c, curve.strain, curve.stress_pa / 1e6])
    np.savetxt(path, data, header=" ".join(HEADER), comments="", fmt="%.17g")
