"""Time tables from CSV files: duty tables (open loop) and waypoints (closed loop).

Every reader gives one clear :class:`~twin.errors.InvalidInput` naming the file and the line for an
unreadable file, a wrong header, a wrong column count, non-numeric or non-finite values, or times
that do not increase.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Callable
from pathlib import Path

import numpy as np

from twin.errors import InvalidInput
from twin.params import TENDON_NAMES

__all__ = [
    "read_time_table",
    "read_duty_csv",
    "read_waypoints_csv",
    "read_points_csv",
    "THETA_REACHABLE_DEG",
]

THETA_REACHABLE_DEG = 90.0
"""Largest bend a reference may ask for: the thesis' maximum bend (thesis-facts.md)."""


def _read_rows(
    path: Path,
    headers: list[list[str]],
    what: str,
    check_row: Callable[[list[float]], str | None],
) -> tuple[list[str], list[list[float]]]:
    """The header (one of ``headers``) and the numeric rows of a CSV file, checked line by line."""
    try:
        with open(path, newline="", encoding="utf-8") as f:
            rows = list(csv.reader(f))
    except OSError as exc:
        raise InvalidInput(f"cannot read {what} file {path}: {exc.strerror}") from exc
    except UnicodeDecodeError:
        raise InvalidInput(f"{path}: not a UTF-8 text file ({what} CSV expected)") from None
    header = [c.strip() for c in rows[0]] if rows else []
    if header not in headers:
        raise InvalidInput(f"{path}:1: header must be {' or '.join(', '.join(h) for h in headers)}")
    data: list[list[float]] = []
    for lineno, row in enumerate(rows[1:], start=2):
        if not row or all(not c.strip() for c in row):
            continue
        if len(row) != len(header):
            raise InvalidInput(f"{path}:{lineno}: expected {len(header)} columns, got {len(row)}")
        try:
            values = [float(c) for c in row]
        except ValueError:
            raise InvalidInput(f"{path}:{lineno}: non-numeric value in {row}") from None
        if not all(math.isfinite(v) for v in values):
            raise InvalidInput(f"{path}:{lineno}: NaN or infinite value in {row}")
        reason = check_row(values)
        if reason:
            raise InvalidInput(f"{path}:{lineno}: {reason}")
        data.append(values)
    if not data:
        raise InvalidInput(f"{path}: no data rows")
    return header, data


def read_time_table(
    path: Path,
    header: list[str],
    what: str,
    check_row: Callable[[list[float]], str | None] = lambda values: None,
) -> np.ndarray:
    """Rows of numbers under ``header`` with a strictly increasing first column (time [s]).

    Raises :class:`InvalidInput` naming the file and line for an unreadable file, a wrong header, a
    wrong column count, non-numeric or non-finite values, times that do not increase, or a row that
    ``check_row`` rejects (it returns the reason, or None).
    """
    previous: list[float] = []

    def check(values: list[float]) -> str | None:
        reason = check_row(values)
        if reason:
            return reason
        if previous and values[0] <= previous[0]:
            return f"time {values[0]} does not increase"
        previous[:] = values
        return None

    return np.asarray(_read_rows(path, [header], what, check)[1])


def read_duty_csv(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """Read ``t_s, xz+, xz-, yz+, yz-`` rows; returns (times (n,), duties (n, 4)).

    Duties outside [0, 1] are rejected (see :func:`read_time_table` for the other checks).
    """

    def check(values: list[float]) -> str | None:
        if values[0] < 0:
            return f"time {values[0]} s is negative (tables start at t = 0)"
        if any(not 0.0 <= v <= 1.0 for v in values[1:]):
            return f"duties must be in [0, 1], got {values[1:]}"
        return None

    table = read_time_table(path, ["t_s", *TENDON_NAMES], "input", check)
    if table[0, 0] != 0.0:
        raise InvalidInput(
            f"{path}:2: the first row is at t = {table[0, 0]} s; a duty table starts at t = 0 "
            "(add a row 0, 0, 0, 0, 0 for an idle start)"
        )
    return table[:, 0], table[:, 1:]


def read_waypoints_csv(path: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Rows ``t_s, theta_deg, phi_deg`` -> (t, theta_deg, phi_deg).

    theta must lie in [0, 90] deg, the reachable workspace (:data:`THETA_REACHABLE_DEG`), like
    ``--theta``: a row out of reach is refused with its line number rather than clipped, since a
    controller chasing a clipped reference reports errors against a path nobody asked for. See
    :func:`read_time_table` for the other checks.
    """

    def check(values: list[float]) -> str | None:
        if not 0.0 <= values[1] <= THETA_REACHABLE_DEG:
            return f"theta_deg {values[1]} is outside [0, {THETA_REACHABLE_DEG:g}] (the workspace)"
        return None

    arr = read_time_table(path, ["t_s", "theta_deg", "phi_deg"], "waypoints", check)
    if len(arr) < 2:
        raise InvalidInput(f"{path}: needs at least two waypoints")
    return arr[:, 0], arr[:, 1], arr[:, 2]


def read_points_csv(path: Path) -> tuple[np.ndarray, np.ndarray | None]:
    """Tip target rows ``x_m, y_m, z_m[, dwell_s]`` (base frame) -> (points (n, 3), dwell (n,)).

    Dwell times must be positive; None when the file has no dwell column (the caller's default).
    """

    def check(values: list[float]) -> str | None:
        if len(values) == 4 and values[3] <= 0:
            return f"dwell_s {values[3]} must be > 0"
        return None

    header, rows = _read_rows(
        path, [["x_m", "y_m", "z_m"], ["x_m", "y_m", "z_m", "dwell_s"]], "points", check
    )
    arr = np.asarray(rows)
    return arr[:, :3], (arr[:, 3] if len(header) == 4 else None)
