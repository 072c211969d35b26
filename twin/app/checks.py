"""Command-line values checked before anything runs: one line naming the option and the range."""

from __future__ import annotations

import math

from twin.errors import InvalidInput

__all__ = ["check_seed", "check_duration", "MAX_SEED", "MAX_DURATION_S"]

MAX_SEED = 2**32 - 1
"""Seeds are unsigned 32-bit: what HDF5 attributes and every generator hold exactly."""
MAX_DURATION_S = 3600.0
"""Longest run one command makes: an hour is 180 000 log rows (about 60 MB of log.h5)."""


def check_seed(seed: int) -> int:
    if not (0 <= seed <= MAX_SEED):
        raise InvalidInput(f"--seed {seed}: allowed 0..{MAX_SEED}")
    return seed


def check_duration(duration_s: float | None, option: str = "--duration") -> float | None:
    if duration_s is None:
        return None
    if not (math.isfinite(duration_s) and 0 < duration_s <= MAX_DURATION_S):
        raise InvalidInput(
            f"{option} {duration_s!r}: allowed (0, {MAX_DURATION_S:g}] s (longer: split the run)"
        )
    return duration_s
