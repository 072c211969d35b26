"""The run folder: its default name and the header every run writes.

A run folder holds ``log.h5`` (:mod:`twin.records.log`), ``summary.json``, plots and videos. The
header (:func:`run_header`) puts what replays the run into the log's attributes (the model XML, the
resolved parameters, the scenario, seed and options) and opens the summary with the same keys and
the rig's orientation to gravity (``orientation``, ``gravity_m_s2``: ``rig.orientation``).
"""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from twin.model.builder import build_scene_spec
from twin.params import TwinParams

__all__ = [
    "default_run_dir",
    "versions",
    "run_header",
]


def versions() -> dict[str, str]:
    """Versions that decide a run's numbers (written to every summary)."""
    import twin

    return {
        "catheter_twin": twin.__version__,
        "mujoco": mujoco.__version__,
        "numpy": np.__version__,
    }


def default_run_dir(name: str, root: Path = Path("runs")) -> Path:
    """``runs/<name>-<YYYYmmdd-HHMMSS>``, with ``-2``, ``-3``... when that folder already exists
    (two runs started in the same second do not collide)."""
    base = root / f"{name}-{time.strftime('%Y%m%d-%H%M%S')}"
    path, k = base, 1
    while path.exists():
        k += 1
        path = base.with_name(f"{base.name}-{k}")
    return path


def run_header(
    name: str,
    description: str,
    params: TwinParams,
    seed: int,
    options: dict[str, Any],
    **extra: Any,
) -> tuple[dict[str, Any], dict[str, Any]]:
    """The log attributes (what replays the run) and the summary's opening keys of one run.

    ``extra`` (controller, sensor, backend, ...) goes into both; None values only into the summary.
    """
    attrs = {
        "model_xml": build_scene_spec(params).to_xml(),
        "params_json": json.dumps(params.to_dict()),
        "scenario": name,
        "seed": seed,
        "options_json": json.dumps(options),
        "versions_json": json.dumps(versions()),
        **{k: v for k, v in extra.items() if v is not None},
    }
    summary: dict[str, Any] = {
        "scenario": name,
        "description": description,
        **extra,
        "seed": seed,
        # the rig's orientation to gravity: every comparison with the thesis (no gravity) says it
        "orientation": params.rig.orientation,
        "gravity_m_s2": list(params.rig.gravity_vector_m_s2),
        "complete": False,
        "duration_s": 0.0,
        "versions": versions(),
        **options,
    }
    return attrs, summary
