"""Composition: a scenario, a controller name and a sensor name become one run on a backend.

The only module family where the simulator side meets ``controllers``: here a controller name
becomes an object (``controllers.registry``), a sensor name a configured backend (the twin renders
for ``camera`` and hands out its true tip for ``truth``), and :func:`twin.run.experiment.
run_experiment` runs the one loop. The same function runs a replay (:func:`replay_run`).

Example:
    >>> from twin.run.scenarios import make_scenario
    >>> summary = run_on_twin(make_scenario("step", theta_deg=40.0), load_params(), Path("out"),
    ...                       controller="pi", sensor="truth")
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from twin.errors import InvalidInput
from twin.io.replay import ReplayBackend, load_recorded_log
from twin.io.twin_backend import TwinBackend
from twin.params import TwinParams, load_params
from twin.run.experiment import run_experiment
from twin.run.scenarios import Scenario, make_scenario
from twin.run.sensors import make_sensor, sensor_entry
from twin.sma.hrnn import ThreePhaseNeurons
from twin.thermal.thermocouple import ThermocoupleSpec

__all__ = [
    "DEFAULT_CAMERA_RATE_HZ",
    "DEFAULT_CONTROLLER",
    "DEFAULT_SENSOR",
    "build_controller",
    "GAIN_NAMES",
    "controller_gains",
    "hrnn_models_option",
    "is_hrnn_controller",
    "run_params",
    "twin_backend",
    "run_on_twin",
    "run_scenario",
    "replay_run",
]

DEFAULT_CAMERA_RATE_HZ = 5.0
"""The thesis' vision rate; docs/decisions.md has the cost measurement behind the default."""

DEFAULT_CONTROLLER = "pi"
"""The controller of a closed-loop run that names none."""

DEFAULT_SENSOR = "camera"
"""The tip sensor of a closed-loop run that names none (the thesis rig: two cameras)."""

GAIN_NAMES = ("kp", "ki", "kd")
"""PID gains, SI per plane angle: kp [1/rad], ki [1/(rad s)], kd [s/rad] (controllers.pid)."""


HRNN_MODELS_HELP = (
    "hrnn-* controllers: folder with hrnn_xz.npz, hrnn_yz.npz (catheter-twin identify); "
    "default: the packaged models"
)


def is_hrnn_controller(name: str) -> bool:
    """The controllers that run the identified plane models (``hrnn-ff``, ``hrnn-ff+pi``)."""
    return name.startswith("hrnn-")


def hrnn_models_option(controller: str | None, folder: str | None) -> Path | None:
    """``--hrnn-models``: the folder for an hrnn-* ``controller``; refused with any other one
    (None: not known yet, e.g. a replay's recorded controller)."""
    if folder is None:
        return None
    if controller is not None and not is_hrnn_controller(controller):
        raise InvalidInput("--hrnn-models goes with an hrnn-* controller (hrnn-ff, hrnn-ff+pi)")
    return Path(folder)


def controller_gains(name: str) -> dict[str, float] | None:
    """The preset gains of a PID-family controller (``pi``, ``pid``, ``pid-thesis``) as
    ``{"kp", "ki", "kd"}`` (SI, see :data:`GAIN_NAMES`); None for a controller that takes no
    gains (``off``, ``hrnn-*``).

    Raises:
        UnknownName: ``name`` is not a registered controller.
    """
    from controllers.pid import PidController
    from controllers.registry import controller_names, make_controller

    if is_hrnn_controller(name) and name in controller_names():
        return None  # built only with the identified models; takes no gains
    ctrl = make_controller(name)
    if not isinstance(ctrl, PidController):
        return None
    preset = ctrl.planes[0].gains
    return {"kp": preset.kp, "ki": preset.ki, "kd": preset.kd}


def build_controller(
    controller: Any,
    params: TwinParams | None = None,
    hrnn_models: Path | None = None,
    gains: Mapping[str, float] | None = None,
) -> Any:
    """A controller object from a registry name, or the object itself.

    The HRNN feed-forward controllers (``hrnn-*``) get the identified plane models
    (:func:`twin.app.plane_models.load_plane_models`: ``hrnn_models`` or the packaged ones) and the
    thermal parameters of ``params``. ``gains`` (any of ``kp``, ``ki``, ``kd``, SI) replace the
    preset gains of a PID-family controller, both planes; the ones not named keep the preset.

    Raises:
        InvalidInput: ``gains`` for a controller that takes none, or an unknown gain name.
        InvalidParameter: a gain that is negative or not finite.
    """
    if isinstance(controller, str):
        from controllers.registry import make_controller

        if gains:
            from controllers.pid import PidGains

            unknown = sorted(set(gains) - set(GAIN_NAMES))
            if unknown:
                raise InvalidInput(
                    f"unknown gain(s) {', '.join(unknown)}; expected {', '.join(GAIN_NAMES)}"
                )
            preset = controller_gains(controller)
            if preset is None:
                raise InvalidInput(f"controller {controller!r} takes no PID gains")
            merged = {**preset, **gains}
            return make_controller(controller, gains=PidGains(**merged, provenance="given"))
        if is_hrnn_controller(controller):
            from twin.app.plane_models import load_plane_models

            p = params if params is not None else load_params()
            models = load_plane_models(p, hrnn_models)
            return make_controller(controller, models=models, thermal=p.thermal)
        return make_controller(controller)
    return controller


def run_params(
    path: str | Path | None = None,
    *,
    scatter: bool = True,
    overrides: Mapping[str, Mapping[str, Any]] | None = None,
) -> TwinParams:
    """The parameters of a run: the file ``path`` (default: the packaged one), the tendon scatter
    off when ``scatter`` is False (``--no-scatter``), then ``overrides`` (section -> {field: value},
    e.g. ``{"thermal": {"temperature_limit_c": 60.0}}``), validated like the file.

    Raises:
        InvalidParameter: an unreadable file, an unknown section or field, a value out of range.
    """
    params = load_params(path)
    if not scatter:
        params = params.replace(loop={"scatter": False})
    if overrides:
        params = params.replace(**{k: dict(v) for k, v in overrides.items()})
    return params


def twin_backend(
    params: TwinParams,
    sensor: str | None,
    *,
    seed: int = 0,
    camera_rate_hz: float = DEFAULT_CAMERA_RATE_HZ,
    realism: bool = False,
    thermocouples: ThermocoupleSpec | None = None,
    neurons: ThreePhaseNeurons | None = None,
) -> TwinBackend:
    """The in-process twin configured for ``sensor`` (None: no tip sensing, an open-loop run)."""
    deliver = "none" if sensor is None else sensor_entry(sensor).needs
    webcam = None
    if realism:
        from twin.vision.render import WebcamRealism

        webcam = WebcamRealism.typical()
    return TwinBackend(
        params,
        deliver=deliver,
        neurons=neurons,
        seed=seed,
        camera_rate_hz=camera_rate_hz,
        realism=webcam,
        thermocouples=thermocouples,
    )


def run_on_twin(
    scenario: Scenario,
    params: TwinParams,
    out_dir: Path,
    controller: Any | None = None,
    *,
    sensor: str | None = "camera",
    camera_rate_hz: float = DEFAULT_CAMERA_RATE_HZ,
    realism: bool = False,
    video: bool = True,
    save_frames: bool = False,
    seed: int = 0,
    progress: bool | None = None,
    neurons: ThreePhaseNeurons | None = None,
    thermocouples: ThermocoupleSpec | None = None,
    guard: Any | None = None,
    open_loop_sensor: str | None = None,
    hrnn_models: Path | None = None,
    plots: bool = True,
) -> dict[str, Any]:
    """Run ``scenario`` on the twin and write its run folder; returns the summary.

    Args:
        scenario: The experiment (:func:`twin.run.scenarios.make_scenario`).
        params: The parameters.
        out_dir: The run folder (new or empty).
        controller: A controller object or registry name (closed loop only).
        sensor: ``camera`` or ``truth`` (closed loop); open-loop scenarios use none.
        camera_rate_hz: Frames per second of both cameras.
        realism: Webcam noise, blur and gain.
        video: Write ``cameras.mp4`` (camera sensor).
        save_frames: Write each frame's views as PNGs into ``frames/`` (camera sensor).
        seed: Tendon scatter, webcam noise and thermocouple noise.
        progress: Progress bar (default: when stderr is a terminal).
        neurons: The tendon material (default: the calibrated Flexinol material).
        thermocouples: Simulated thermocouples: the guard then sees their readings.
        guard: A :class:`twin.io.safety.SafetyGuard` (default: from ``params``).
        open_loop_sensor: An open-loop scenario measured by this sensor all the same (the
            identification experiments); closed-loop runs use ``sensor``.
        hrnn_models: Folder of the identified plane models for ``hrnn-*`` controllers.
        plots: Write the run's PNG plots.
    """
    if not scenario.closed_loop:
        if controller is not None:
            raise InvalidInput(f"{scenario.name} is an open-loop scenario: it takes no controller")
        sensor = open_loop_sensor
    ctrl = build_controller(controller, params, hrnn_models) if scenario.closed_loop else None
    if scenario.closed_loop and ctrl is None:
        raise InvalidInput(f"{scenario.name} is a closed-loop scenario: name a controller")
    if sensor is not None and not (np.isfinite(camera_rate_hz) and 0 < camera_rate_hz <= 60):
        raise InvalidInput(f"--camera-rate {camera_rate_hz!r} Hz: allowed (0, 60]")
    backend = twin_backend(
        params,
        sensor,
        seed=seed,
        camera_rate_hz=camera_rate_hz,
        realism=realism,
        thermocouples=thermocouples,
        neurons=neurons,
    )
    frames = backend.deliver == "frames"
    tip_sensor = (
        None if sensor is None else make_sensor(sensor, backend.calibration() if frames else None)
    )
    extra: dict[str, Any] = {}
    if scenario.closed_loop or sensor is not None:
        extra = {"sensor": sensor, "camera_rate_hz": camera_rate_hz if frames else None}
    extra["backend"] = "twin"
    extra["thermocouples"] = thermocouples is not None
    return run_experiment(
        scenario,
        backend,
        params,
        out_dir,
        controller=ctrl,
        sensor=tip_sensor,
        seed=seed,
        control_period_s=backend.control_period_s,
        video_fps=camera_rate_hz if (video and frames) else None,
        save_frames=save_frames and frames,
        guard=guard,
        progress=progress,
        summary_extra=extra,
        plots=plots,
    )


def run_scenario(
    name: str,
    params: TwinParams,
    out_dir: Path,
    *,
    scenario_options: Mapping[str, Any] | None = None,
    controller: Any | None = None,
    gains: Mapping[str, float] | None = None,
    sensor: str | None = None,
    camera_rate_hz: float | None = None,
    realism: bool = False,
    save_frames: bool = False,
    video: bool = True,
    seed: int = 0,
    hrnn_models: Path | None = None,
    neurons: ThreePhaseNeurons | None = None,
    progress: bool | None = None,
    plots: bool = True,
) -> dict[str, Any]:
    """The registered loop scenario ``name`` run on the twin as ``catheter-twin run`` runs it.

    Builds the scenario (:func:`twin.run.scenarios.make_scenario` with ``scenario_options``, the
    builder keywords such as ``theta_deg``; None values mean the scenario's default) and runs it
    with :func:`run_on_twin`. A closed-loop scenario gets the defaults of the command line
    (controller :data:`DEFAULT_CONTROLLER`, sensor :data:`DEFAULT_SENSOR` at
    :data:`DEFAULT_CAMERA_RATE_HZ`); an open-loop one runs without controller and sensor.

    Args:
        gains: PID gains replacing the controller's presets (:func:`build_controller`).
        neurons: The tendon material (:func:`twin.sma.material.load_material`), default the
            calibrated Flexinol one.
        Others: as :func:`run_on_twin`.

    Raises:
        UnknownName: an unknown scenario, controller or sensor.
        InvalidInput: a check scenario, an option the scenario does not read, a value out of range.
    """
    scenario = make_scenario(name, params=params, **dict(scenario_options or {}))
    if not scenario.closed_loop:
        return run_on_twin(
            scenario,
            params,
            out_dir,
            None,
            sensor=None,
            seed=seed,
            neurons=neurons,
            progress=progress,
            plots=plots,
        )
    ctrl = controller if controller is not None else DEFAULT_CONTROLLER
    if gains:
        ctrl = build_controller(ctrl, params, hrnn_models, gains)
    return run_on_twin(
        scenario,
        params,
        out_dir,
        ctrl,
        sensor=sensor or DEFAULT_SENSOR,
        camera_rate_hz=camera_rate_hz if camera_rate_hz is not None else DEFAULT_CAMERA_RATE_HZ,
        realism=realism,
        video=video,
        save_frames=save_frames,
        seed=seed,
        progress=progress,
        neurons=neurons,
        hrnn_models=hrnn_models,
        plots=plots,
    )


def replay_run(
    log_path: Path,
    out_dir: Path,
    *,
    controller: Any | None = None,
    sensor: str = "truth",
    progress: bool | None = None,
    hrnn_models: Path | None = None,
) -> dict[str, Any]:
    """Play a recorded closed-loop run back through the loop with ``controller``.

    Args:
        log_path: The recorded ``log.h5``.
        out_dir: The new run folder.
        controller: A controller object or registry name; default: the recorded one.
        sensor: ``truth`` feeds the recorded measurements exactly; ``camera`` runs the tracker
            again on the run's saved frames (``--save-frames``).
        progress: Progress bar.

    Returns:
        The new run's summary, with ``replay_of``, ``duty_max_abs_difference`` (against the
        recorded duties, row by row) and ``duty_identical``.
    """
    recorded = load_recorded_log(log_path)
    params = recorded.params
    name = controller if controller is not None else str(recorded.attrs.get("controller", ""))
    if not name:
        raise InvalidInput(f"{log_path}: no recorded controller; name one with --controller")
    ctrl = build_controller(name, params, hrnn_models)
    backend = ReplayBackend(recorded, deliver=sensor_entry(sensor).needs)
    calibration = None
    if backend.deliver == "frames":
        from twin.vision.calibration import calibration_from_params

        calibration = calibration_from_params(params)
    t = recorded.data["t_s"]
    scenario = Scenario(
        name="replay",
        duration_s=float(t[-1] - t[0]),
        reference_at=backend.recorded_reference_at(),
        description=f"replay of {log_path} ({recorded.attrs.get('scenario', '?')})",
    )
    summary = run_experiment(
        scenario,
        backend,
        params,
        out_dir,
        controller=ctrl,
        sensor=make_sensor(sensor, calibration),
        seed=int(recorded.attrs.get("seed", 0)),
        control_period_s=backend.control_period_s,
        progress=progress,
        summary_extra={"sensor": sensor, "backend": "replay", "replay_of": str(log_path)},
    )
    # one write per period, then the shutdown's zero (which the recorded last row holds too)
    written = np.asarray(backend.written)
    reference = recorded.data["duty"][: len(written)]
    diff = float(np.max(np.abs(written - reference))) if len(written) else 0.0
    summary.update(
        duty_max_abs_difference=diff,
        duty_identical=bool(len(written) and np.array_equal(written, reference)),
        replayed_periods=max(len(written) - 1, 0),
    )
    from twin.records.log import write_summary

    write_summary(out_dir, summary)
    return summary
