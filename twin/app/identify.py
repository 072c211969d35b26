"""Identification experiments on the twin (or a recorded rig run) and the fit (thesis 3.8.3).

The thesis' experiment (Fig 3.45): quasi-static PWM staircases on each tendon of a plane, one
tendon after the other, from the neutral pose; its test (Fig 3.46): a different, continuous input.
Here both are open-loop duty tables run through the same loop and backend as every other run, the
tip measured by the chosen sensor (the cameras by default), the temperatures those of the thermal
observer on the written duties. :func:`plane_record` turns any run log of that layout into a
:class:`twin.sma.identify.PlaneRecord`, so a hardware log is identified the same way.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from twin.app.plane_models import PACKAGED_MODEL_DIR, load_plane_models, model_file
from twin.errors import DataFileError, InvalidInput
from twin.io.replay import load_recorded_log
from twin.kinematics import plane_angles
from twin.params import KELVIN_OFFSET, TENDON_NAMES, TwinParams
from twin.run.scenarios import Scenario, duty_table_scenario
from twin.sma.identify import PLANES, PairModel, PlaneRecord, identify_plane
from twin.sma.material import load_material
from twin.sma.pcb import PairGeometry

__all__ = [
    "PLANE_TENDONS",
    "IdentificationPlan",
    "staircase_table",
    "continuous_table",
    "plane_record",
    "run_identification",
    "PACKAGED_MODEL_DIR",
    "load_plane_models",
    "model_file",
]

PLANE_TENDONS = {"xz": (0, 1), "yz": (2, 3)}
"""Tendon indices (+, -) of each plane, in ``TENDON_NAMES`` order."""
SAMPLE_PERIOD_S = 1.0
"""Samples per second for the fit: the thesis' quasi-static series scheme runs at 1 sample/s."""


@dataclass(frozen=True)
class IdentificationPlan:
    """The experiment: staircase levels and holds (training), a slower one (validation), and a
    raised-cosine duty on each tendon (test).

    Attributes:
        step_duty: Staircase step (0 -> 1 -> 0 in these steps).
        hold_s: Time at each staircase level [s].
        rest_s: Rest at zero duty after each tendon's staircase [s].
        validation_offset: The validation staircase's levels are offset by this duty.
        test_period_s: Period of the raised-cosine test input [s] (two periods per tendon).
    """

    step_duty: float = 0.1
    hold_s: float = 6.0
    rest_s: float = 20.0
    validation_offset: float = 0.05
    test_period_s: float = 60.0

    def __post_init__(self) -> None:
        if not (0 < self.step_duty <= 0.5):
            raise InvalidInput(f"staircase step {self.step_duty!r}: allowed (0, 0.5]")
        for name in ("hold_s", "rest_s", "test_period_s"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise InvalidInput(f"{name} = {v!r}: must be a positive number of seconds")


STAIRCASE_TARGETS = (1.0, 0.0, 0.6, 0.3, 0.8, 0.0)
"""Duty turning points of each tendon's staircase: a full loop, then minor loops inside it
(without them a model identified on full loops alone missed a re-heating from 40 C by 13 deg)."""


def _levels(step: float, offset: float = 0.0) -> list[float]:
    """The staircase's duty levels: from 0 to each of :data:`STAIRCASE_TARGETS` in ``step``s on a
    grid shifted by ``offset`` (the validation run's levels fall between the training's)."""
    levels, here = [], 0.0
    for target in STAIRCASE_TARGETS:
        grid = np.round(offset + step * np.arange(-1, int(1.0 / step) + 2), 9)
        grid = grid[(grid > 0.0) & (grid < 1.0)]
        lo, hi = min(here, target) + 1e-6, max(here, target) - 1e-6
        inner = grid[(grid > lo) & (grid < hi)]
        levels += [*(inner if target > here else inner[::-1]), target]
        here = target
    return [float(v) for v in levels]


def staircase_table(
    plane: str, plan: IdentificationPlan, offset: float = 0.0
) -> tuple[np.ndarray, np.ndarray]:
    """(times [s], duties (rows, 4)): the + tendon's staircase, a rest, then the - tendon's."""
    plus, minus = PLANE_TENDONS[plane]
    times, duties = [], []
    t = 0.0
    for tendon in (plus, minus):
        for level in [0.0, *_levels(plan.step_duty, offset)]:
            row = np.zeros(4)
            row[tendon] = level
            times.append(t)
            duties.append(row)
            t += plan.hold_s if level > 0 else plan.rest_s
    times.append(t)
    duties.append(np.zeros(4))
    return np.array(times), np.array(duties)


def continuous_table(plane: str, plan: IdentificationPlan) -> tuple[np.ndarray, np.ndarray]:
    """The test input: duty 0.5 (1 - cos(2 pi t / P)) for two periods on each tendon in turn,
    sampled every 0.2 s (a continuous input unlike the staircases, Fig 3.46)."""
    plus, minus = PLANE_TENDONS[plane]
    dt = 0.2
    per = np.arange(0.0, 2 * plan.test_period_s, dt)
    wave = 0.5 * (1.0 - np.cos(2 * np.pi * per / plan.test_period_s))
    wave[len(per) // 2 :] *= 0.6  # the second period lower: a minor loop inside the first
    rest = np.zeros(int(round(plan.rest_s / dt)))
    times, rows = [], []
    t = 0.0
    for tendon in (plus, minus):
        for value in [*wave, *rest]:
            row = np.zeros(4)
            row[tendon] = value
            times.append(t)
            rows.append(row)
            t += dt
    times.append(t)
    rows.append(np.zeros(4))
    return np.array(times), np.array(rows)


def plane_record(
    log_path: Path, plane: str, sample_period_s: float = SAMPLE_PERIOD_S
) -> PlaneRecord:
    """The samples of a run log used for identification.

    One row per ``sample_period_s``: the first row at or after each multiple with a valid
    measurement taken at a new frame (or every valid row for a sensor without frames); theta of the
    plane from the measured (theta, phi); the two tendons' temperatures from the thermal observer
    (``temperature_estimate_c``), or measured ones where the log has them.
    """
    if plane not in PLANES:
        raise InvalidInput(f"plane {plane!r}; expected one of {', '.join(PLANES)}")
    log = load_recorded_log(log_path)
    d = log.data
    for name in ("theta_measured_rad", "phi_measured_rad", "measurement_valid"):
        if name not in d:
            raise DataFileError(f"{log_path}: no {name} column: not a measured run")
    temps_c = d["temperature_measured_c"] if log.has("temperature_measured_c") else None
    if temps_c is None:
        if not log.has("temperature_estimate_c"):
            raise DataFileError(f"{log_path}: neither measured nor estimated temperatures")
        temps_c = d["temperature_estimate_c"]
    t = np.asarray(d["t_s"], dtype=float)
    valid = np.asarray(d["measurement_valid"]).astype(bool)
    valid &= np.isfinite(d["theta_measured_rad"]) & np.isfinite(d["phi_measured_rad"])
    if "frame_index" in d and np.any(d["frame_index"] >= 0):
        valid &= np.asarray(d["frame_index"]) >= 0
    rows = []
    next_t = 0.0
    for i in np.flatnonzero(valid):
        if t[i] >= next_t - 1e-9:
            rows.append(i)
            next_t = math.floor(t[i] / sample_period_s + 1e-9) * sample_period_s + sample_period_s
    if len(rows) < 10:
        raise DataFileError(f"{log_path}: only {len(rows)} valid measured samples")
    idx = np.array(rows)
    xz, yz = plane_angles(d["theta_measured_rad"][idx], d["phi_measured_rad"][idx])
    plus, minus = PLANE_TENDONS[plane]
    return PlaneRecord(
        t_s=t[idx],
        temperature_plus_k=np.asarray(temps_c[idx, plus], dtype=float) + KELVIN_OFFSET,
        temperature_minus_k=np.asarray(temps_c[idx, minus], dtype=float) + KELVIN_OFFSET,
        theta_rad=np.asarray(xz if plane == "xz" else yz, dtype=float),
        source=str(log_path),
    )


def identification_scenarios(plane: str, plan: IdentificationPlan) -> dict[str, Scenario]:
    """The three open-loop runs: ``train`` (staircases), ``validation``, ``test``."""
    plus, minus = (TENDON_NAMES[i] for i in PLANE_TENDONS[plane])
    tables = {
        "train": staircase_table(plane, plan),
        "validation": staircase_table(plane, plan, plan.validation_offset),
        "test": continuous_table(plane, plan),
    }
    what = {
        "train": f"PWM staircases on {plus}, then {minus} (thesis Fig 3.45)",
        "validation": f"offset PWM staircases on {plus}, then {minus}",
        "test": f"raised-cosine duty on {plus}, then {minus} (thesis Fig 3.46)",
    }
    return {
        k: duty_table_scenario(times, duties, f"identify-{plane}-{k}", what[k])
        for k, (times, duties) in tables.items()
    }


def run_identification(
    params: TwinParams,
    plane: str,
    work_dir: Path,
    *,
    sensor: str = "camera",
    seed: int = 0,
    plan: IdentificationPlan | None = None,
    n_neurons: int = 200,
    epochs: int = 18,
    fit_seed: int = 0,
    from_logs: dict[str, Path] | None = None,
    progress: bool | None = None,
) -> PairModel:
    """Run (or read) the identification experiments and fit the plane.

    Args:
        params: Parameters of the twin (and the pair geometry).
        plane: ``xz`` or ``yz``.
        work_dir: Where the runs' folders go (``train``, ``validation``, ``test``).
        sensor: Tip sensor of the runs (``camera`` or ``truth``).
        seed: The twin's scatter seed (the plant the model is identified on).
        plan: The experiment.
        n_neurons, epochs, fit_seed: The fit.
        from_logs: Instead of running: ``{"train": LOG, "test": LOG, "validation": LOG}`` (test
            and validation optional), e.g. hardware runs.
    """
    from twin.app.compose import run_on_twin

    plan = plan or IdentificationPlan()
    logs: dict[str, Path] = {}
    if from_logs is not None:
        if "train" not in from_logs:
            raise InvalidInput("identification from logs needs a training log")
        logs = dict(from_logs)
    else:
        for name, scenario in identification_scenarios(plane, plan).items():
            out = Path(work_dir) / name
            run_on_twin(
                scenario,
                params,
                out,
                sensor=None,
                open_loop_sensor=sensor,
                video=False,
                seed=seed,
                progress=progress,
            )
            logs[name] = out / "log.h5"
    records = {name: plane_record(path, plane) for name, path in logs.items()}
    model = identify_plane(
        records["train"],
        records.get("test"),
        load_material(),
        PairGeometry.from_params(params),
        plane=plane,
        validation=records.get("validation"),
        n_neurons=n_neurons,
        epochs=epochs,
        seed=fit_seed,
    )
    extra: dict[str, Any] = {"sensor": sensor if from_logs is None else None, "twin_seed": seed}
    model.metadata.update(extra)
    return model
