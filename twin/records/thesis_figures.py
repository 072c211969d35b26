"""The thesis' figures the twin is compared with, their bands, and the verdict of a twin value.

One table holds them: ``twin/data/thesis_figures.toml`` (package data), one entry per row of
``catheter-twin reproduce``, each with its thesis section or figure, the thesis' value, the band the
twin is held to, where that band comes from (a test, the thesis facts, an issue goal, a bench goal)
and, for a test's band, the test that asserts it. The reproduction report
(:mod:`twin.app.reproduce`) reads the bands from here; ``tests/test_reproduce.py`` checks that the
named tests still assert them.

Example:
    >>> figures = load_thesis_figures()
    >>> fig = figure_by_id(figures, "pulse-slow.residual_bend_deg")
    >>> fig.band().verdict(11.2)
    'pass'
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from twin.errors import DataFileError, UnknownName
from twin.params import PACKAGE_DATA_DIR, TwinParams

__all__ = [
    "THESIS_FIGURES_FILE",
    "BAND_SOURCES",
    "VERDICTS",
    "Band",
    "ThesisFigure",
    "load_thesis_figures",
    "figure_by_id",
]

THESIS_FIGURES_FILE = PACKAGE_DATA_DIR / "thesis_figures.toml"
"""The packaged table of thesis figures and bands."""

BAND_SOURCES = ("test", "thesis-facts", "issue-13", "bench")
"""Where a band comes from: a test asserts it, the project's thesis facts set it, issue 13 asks it
(no test yet), or ``catheter-twin bench`` has it as a goal."""

VERDICTS = ("pass", "fail", "error")
"""A row's verdict: in its band, outside it (or not measured: a step that never settled), or the
experiment that measures it raised."""

_KEYS: dict[str, type] = {
    "id": str,
    "experiment": str,
    "thesis_ref": str,
    "quantity": str,
    "unit": str,
    "thesis": str,
    "thesis_value": float,
    "min": float,
    "max": float,
    "strict": bool,
    "max_from": str,
    "band_source": str,
    "checked_by": str,
    "test_numbers": list,
    "note": str,
}
_REQUIRED = ("id", "experiment", "thesis_ref", "quantity", "unit", "thesis", "band_source")


@dataclass(frozen=True)
class Band:
    """An interval a twin value must lie in: ``lo <= v <= hi`` (``lo < v < hi`` when ``strict``);
    a missing bound is open (None)."""

    lo: float | None = None
    hi: float | None = None
    strict: bool = False

    def contains(self, value: float | None) -> bool:
        """Whether ``value`` lies in the band; None and NaN (nothing measured) never do."""
        if value is None or not math.isfinite(value):
            return False
        if self.lo is not None and (value <= self.lo if self.strict else value < self.lo):
            return False
        return not (self.hi is not None and (value >= self.hi if self.strict else value > self.hi))

    def verdict(self, value: float | None) -> str:
        """``"pass"`` inside the band, ``"fail"`` outside or without a value."""
        return "pass" if self.contains(value) else "fail"

    def text(self, unit: str = "") -> str:
        """The band as the report prints it: ``5 - 20 deg``, ``<= 0.3 deg``, ``> 1 deg``, ``= 0 J``."""
        u = f" {unit}" if unit and unit != "1" else ""
        lo, hi = self.lo, self.hi
        if lo is not None and hi is not None:
            if lo == hi:
                return f"= {lo:g}{u}"
            return f"> {lo:g}, < {hi:g}{u}" if self.strict else f"{lo:g} - {hi:g}{u}"
        if hi is not None:
            return f"{'<' if self.strict else '<='} {hi:g}{u}"
        if lo is not None:
            return f"{'>' if self.strict else '>='} {lo:g}{u}"
        return "any"

    def to_dict(self) -> dict[str, Any]:
        return {"min": self.lo, "max": self.hi, "strict": self.strict}


@dataclass(frozen=True)
class ThesisFigure:
    """One row of the table (the keys of ``twin/data/thesis_figures.toml``, explained there)."""

    id: str
    experiment: str
    thesis_ref: str
    quantity: str
    unit: str
    thesis: str
    band_source: str
    thesis_value: float | None = None
    min: float | None = None
    max: float | None = None
    strict: bool = False
    max_from: str | None = None
    checked_by: str | None = None
    test_numbers: tuple[float, ...] | None = None
    note: str = ""

    def band(self, params: TwinParams | None = None) -> Band:
        """The band; a ``max_from`` bound is read from ``params`` (default: the packaged ones).

        Raises:
            DataFileError: ``max_from`` names no numeric parameter.
        """
        hi = self.max
        if self.max_from is not None:
            hi = _parameter(params, self.max_from)
        return Band(self.min, hi, self.strict)

    def band_numbers(self) -> tuple[float, ...]:
        """The numbers the named test must still use for this band: ``test_numbers`` when given,
        else the fixed bounds."""
        if self.test_numbers is not None:
            return self.test_numbers
        return tuple(v for v in (self.min, self.max) if v is not None)


def _parameter(params: TwinParams | None, dotted: str) -> float:
    from twin.params import load_params

    p = params if params is not None else load_params()
    section, _, name = dotted.partition(".")
    value = getattr(getattr(p, section, None), name, None)
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise DataFileError(f"thesis figures: max_from = {dotted!r} names no numeric parameter")
    return float(value)


def _figure(entry: Any, where: str) -> ThesisFigure:
    if not isinstance(entry, dict):
        raise DataFileError(f"{where}: each [[figure]] must be a table")
    unknown = sorted(set(entry) - set(_KEYS))
    if unknown:
        raise DataFileError(f"{where}: unknown key(s) {', '.join(unknown)}")
    missing = [k for k in _REQUIRED if k not in entry]
    if missing:
        raise DataFileError(f"{where}: missing key(s) {', '.join(missing)}")
    values: dict[str, Any] = {}
    for key, value in entry.items():
        want = _KEYS[key]
        if want is float and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
        if not isinstance(value, want) or (want is not bool and isinstance(value, bool)):
            raise DataFileError(f"{where}: {key} = {value!r} must be a {want.__name__}")
        if isinstance(value, float) and not math.isfinite(value):
            raise DataFileError(f"{where}: {key} = {value!r} must be finite")
        values[key] = value
    if "test_numbers" in values:
        nums = values["test_numbers"]
        if not all(isinstance(v, int | float) and not isinstance(v, bool) for v in nums):
            raise DataFileError(f"{where}: test_numbers must be numbers")
        values["test_numbers"] = tuple(float(v) for v in nums)
    if values["band_source"] not in BAND_SOURCES:
        raise DataFileError(
            f"{where}: band_source = {values['band_source']!r}; expected one of "
            f"{', '.join(BAND_SOURCES)}"
        )
    if values["band_source"] == "test" and "checked_by" not in values:
        raise DataFileError(f"{where}: a test's band names its test (checked_by)")
    if "max" in values and "max_from" in values:
        raise DataFileError(f"{where}: give max or max_from, not both")
    lo, hi = values.get("min"), values.get("max")
    if lo is None and hi is None and "max_from" not in values:
        raise DataFileError(f"{where}: a band needs min, max or max_from")
    if lo is not None and hi is not None and lo > hi:
        raise DataFileError(f"{where}: min {lo} > max {hi}")
    return ThesisFigure(**values)


def load_thesis_figures(path: str | Path | None = None) -> tuple[ThesisFigure, ...]:
    """The table (default: the packaged ``thesis_figures.toml``), in file order.

    Raises:
        DataFileError: an unreadable file, an unknown or missing key, a wrong type, a duplicate id,
            a band without bounds.
    """
    p = Path(path) if path is not None else THESIS_FIGURES_FILE
    try:
        data = tomllib.loads(p.read_text(encoding="utf-8"))
    except OSError as exc:
        raise DataFileError(f"cannot read {p}: {exc.strerror}") from exc
    except tomllib.TOMLDecodeError as exc:
        raise DataFileError(f"{p}: not valid TOML: {exc}") from exc
    entries = data.get("figure", [])
    if not isinstance(entries, list) or not entries or set(data) != {"figure"}:
        raise DataFileError(f"{p}: expected [[figure]] tables only")
    figures = tuple(_figure(e, f"{p} figure {k + 1}") for k, e in enumerate(entries))
    seen: set[str] = set()
    for f in figures:
        if f.id in seen:
            raise DataFileError(f"{p}: duplicate id {f.id!r}")
        seen.add(f.id)
    return figures


def figure_by_id(figures: Sequence[ThesisFigure], figure_id: str) -> ThesisFigure:
    """The figure called ``figure_id``."""
    for f in figures:
        if f.id == figure_id:
            return f
    raise UnknownName(f"no thesis figure {figure_id!r}")
