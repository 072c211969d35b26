"""One sweep case, as a worker runs it: its job, its run folder, its table row.

:func:`run_case` runs one case into ``DIR/cases/<id>/`` (the run folder ``catheter-twin run``
writes, through :func:`twin.app.compose.run_scenario`) and writes ``case.json`` (its table row)
last, so a case counts as done only when ``case.json`` says ``ok`` and ``summary.json`` is
complete; a failed case leaves its row and ``error.txt``. The engines of
:mod:`twin.app.sweep_engines` call it in other processes; :mod:`twin.app.sweep` keeps the folder,
resume and the table. :func:`worker_environment` is what every worker process starts with.
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import time
import traceback
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from twin.app.compose import GAIN_NAMES, run_scenario
from twin.app.sweep_cases import case_params, scenario_options
from twin.app.sweep_spec import Case, SweepSpec
from twin.records.log import jsonable

__all__ = [
    "CASES_DIR",
    "CASE_FILE",
    "ERROR_FILE",
    "ROW_HEAD",
    "TIMING_COLUMNS",
    "Job",
    "worker_environment",
    "run_case",
    "failed_row",
    "metrics_of",
]

CASES_DIR = "cases"
CASE_FILE = "case.json"
ERROR_FILE = "error.txt"

ROW_HEAD = ("case_id", "index", "status", "error", "case_wall_time_s")
"""The first columns of the results table; the case's options and its metrics follow."""

TIMING_COLUMNS = ("case_wall_time_s", "wall_time_s", "real_time_factor", "controller_time_ms_p99")
"""Columns that measure the machine, not the catheter: they differ between two runs of a case."""

_HEADER_KEYS = frozenset(
    {
        "scenario",
        "description",
        "controller",
        "sensor",
        "camera_rate_hz",
        "backend",
        "thermocouples",
        "seed",
        "complete",
        "versions",
        "rows",
        "replay_of",
    }
)
"""summary.json keys that describe the run rather than measure it (the table has its options)."""

_ECHO_KEYS = frozenset(
    {"theta_ref_deg", "phi_ref_deg", "phi_rate_deg_s", "frequency_hz", "current_a", "points"}
)
"""Scenario options the summary repeats (the table keeps them; they are no outcome to plot)."""

_FORCED_ENV = {"LP_NUM_THREADS": "1", "OMP_NUM_THREADS": "1"}
_DEFAULT_ENV = {"MUJOCO_GL": "egl"}


def worker_environment(environ: Mapping[str, str] | None = None) -> dict[str, str]:
    """The variables every worker starts with: one llvmpipe / OpenMP thread per worker (Mesa
    spreads a render over every core, which N workers would oversubscribe) and ``MUJOCO_GL=egl``
    unless the user chose another backend."""
    env = os.environ if environ is None else environ
    out = dict(_FORCED_ENV)
    for key, value in _DEFAULT_ENV.items():
        out[key] = env.get(key) or value
    return out


@dataclass(frozen=True)
class Job:
    """What a worker needs for one case (picklable: it crosses process and machine borders)."""

    spec: SweepSpec
    case: Case
    out_dir: str

    @property
    def folder(self) -> Path:
        return Path(self.out_dir) / CASES_DIR / self.case.id


# ------------------------------------------------------------------------------------ worker


def _write_json(path: Path, data: Mapping[str, Any]) -> None:
    """Write JSON atomically (a temporary file, then rename): never a half-written file."""
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(jsonable(data), indent=2), encoding="utf-8")
    os.replace(tmp, path)


def metrics_of(summary: Mapping[str, Any]) -> dict[str, Any]:
    """The table's metric columns from a run's ``summary.json``: every number and flag of the
    summary except its header; per-tendon tables (``max_temperature_c``, ``energy_j``) and the
    safety events flattened as ``key.name``, plus ``peak_temperature_c`` (the hottest tendon)
    and ``energy_j_total``. Lists and strings are left out."""
    out: dict[str, Any] = {}

    def put(key: str, value: Any) -> None:
        if isinstance(value, bool | int | float) or value is None:
            out[key] = value
        elif isinstance(value, Mapping):
            for k, v in value.items():
                put(f"{key}.{k}", v)

    for key, value in summary.items():
        if key not in _HEADER_KEYS:
            put(key, value)
    temps = _numbers_in(summary.get("max_temperature_c"))
    if temps and "peak_temperature_c" not in out:
        out["peak_temperature_c"] = max(temps)
    energy = _numbers_in(summary.get("energy_j"))
    if energy:
        out["energy_j_total"] = sum(energy)
    return out


def _numbers_in(table: Any) -> list[float]:
    """The numbers of a per-tendon table (none when it is not one)."""
    if not isinstance(table, Mapping):
        return []
    return [float(v) for v in table.values() if isinstance(v, int | float) and v == v]


def _row(job: Job, status: str, error: str, wall_s: float, metrics: dict[str, Any]) -> dict:
    """A table row as ``case.json`` holds it (NaN and infinities as null, like summary.json), so
    a row is the same whether it comes from a worker or from a resumed folder."""
    row = {
        "case_id": job.case.id,
        "index": job.case.index,
        "status": status,
        "error": error,
        "case_wall_time_s": wall_s,
        "options": job.case.options,
        "metrics": metrics,
    }
    return dict(json.loads(json.dumps(jsonable(row))))


def failed_row(job: Job, error: str, wall_s: float = float("nan")) -> dict[str, Any]:
    """Record ``job`` as failed with ``error`` (one line) in its folder; returns the row."""
    row = _row(job, "failed", " ".join(error.split()), wall_s, {})
    with contextlib.suppress(OSError):  # the folder may be unreachable: the row still counts
        job.folder.mkdir(parents=True, exist_ok=True)
        _write_json(job.folder / CASE_FILE, row)
    return row


def _material(spec: SweepSpec, value: str) -> Any:
    from twin.sma.material import DEFAULT_MATERIAL, load_material, material_names

    if value == DEFAULT_MATERIAL:
        return None  # the twin's own default: the same neurons catheter-twin run uses
    return load_material(value if value in material_names() else spec.resolve(value))


def run_case(job: Job) -> dict[str, Any]:
    """Run one case into ``DIR/cases/<id>/`` (emptied first) and write its ``case.json``.

    An exception in the run is caught and recorded (status ``failed``, its one-line message in
    the row, the traceback in ``error.txt``): a failed case never stops a sweep. Returns the
    table row (``case_id``, ``index``, ``status``, ``error``, ``case_wall_time_s``, ``options``,
    ``metrics``).
    """
    folder = job.folder
    if folder.exists():
        shutil.rmtree(folder)
    t0 = time.perf_counter()
    spec, o = job.spec, job.case.options
    try:
        gains = {g: o[g] for g in GAIN_NAMES if g in o}
        summary = run_scenario(
            o["scenario"],
            case_params(spec, o),
            folder,
            scenario_options=scenario_options(spec, o),
            controller=o.get("controller"),
            gains=gains or None,
            sensor=o.get("sensor"),
            camera_rate_hz=o.get("camera_rate_hz"),
            realism=bool(o.get("realism", False)),
            save_frames=bool(spec.settings["save_frames"]),
            video=bool(spec.settings["video"]),
            seed=int(o["seed"]),
            hrnn_models=spec.resolve(o["hrnn_models"]) if "hrnn_models" in o else None,
            neurons=_material(spec, o["material"]),
            progress=False,
            plots=bool(spec.settings["plots"]),
        )
        if summary.get("complete") is not True:
            raise RuntimeError(f"the run ended incomplete: {summary.get('error', 'no reason')}")
    except Exception as exc:  # recorded, never fatal to the sweep
        wall_s = time.perf_counter() - t0
        with contextlib.suppress(OSError):
            folder.mkdir(parents=True, exist_ok=True)
            (folder / ERROR_FILE).write_text(traceback.format_exc(), encoding="utf-8")
        return failed_row(job, f"{type(exc).__name__}: {exc}", wall_s)
    row = _row(job, "ok", "", time.perf_counter() - t0, metrics_of(summary))
    _write_json(folder / CASE_FILE, row)
    return row


# ----------------------------------------------------------------------------- sweep folder
