"""THE loop over the IO seam: it closes through the tracker, the guard sees the observer's estimate
(or thermocouples), outputs go to zero on every exit, and a replay reproduces the recorded duties."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

from controllers.registry import make_controller
from twin.app.compose import replay_run, run_on_twin, twin_backend
from twin.errors import DataFileError, InvalidInput
from twin.io.protocol import BaseBackend, RecordingBackend, Sample
from twin.io.safety import OVER_TEMPERATURE_BITS, SafetyFlag, SafetyGuard
from twin.io.twin_backend import TwinBackend
from twin.measurement import TipMeasurement
from twin.params import load_params
from twin.records.log import read_log
from twin.run.loop import ActionDrive, ClosedLoopDrive, ControlLoop, OpenLoopDrive, run_loop
from twin.run.scenarios import Scenario, make_scenario, step_scenario
from twin.run.sensors import CameraTipSensor, make_sensor
from twin.thermal.observer import ThermalObserver
from twin.thermal.thermocouple import ThermocoupleSpec
from twin.vision.tracker import TipTracker

PARAMS = load_params()
TS = PARAMS.loop.control_period_s


class SpyController:
    """The PI, recording every measurement it is handed."""

    name = "spy"

    def __init__(self) -> None:
        self.inner = make_controller("pi")
        self.seen: list[TipMeasurement] = []

    def reset(self) -> None:
        self.inner.reset()
        self.seen = []

    def update(self, t_s: float, measurement: TipMeasurement, reference: Any) -> np.ndarray:
        self.seen.append(measurement)
        return self.inner.update(t_s, measurement, reference)


class FrameSpy(BaseBackend):
    """Wraps a backend; keeps every frame pair it delivers, and blanks the frames of ``blank``."""

    def __init__(self, inner: BaseBackend, blank: frozenset[int] = frozenset()) -> None:
        super().__init__()
        self.inner, self.blank = inner, blank
        self.delivered: dict[int, tuple[float, dict[str, np.ndarray]]] = {}
        self.reads = 0

    def _configure(self) -> None:
        self.inner.configure()

    def _activate(self) -> None:
        self.inner.activate()

    def _write(self, duty: np.ndarray) -> None:
        self.inner.write(duty)

    def _read(self) -> Sample:
        sample = self.inner.read()
        k, self.reads = self.reads, self.reads + 1
        if sample.frames:
            frames = sample.frames
            if sample.frame_index in self.blank:
                frames = {n: np.full_like(v, 255) for n, v in frames.items()}
                sample = Sample(
                    t_s=sample.t_s,
                    frames=frames,
                    frame_index=sample.frame_index,
                    truth=sample.truth,
                )
            self.delivered[k] = (sample.t_s, {n: v.copy() for n, v in frames.items()})
        return sample

    def _deactivate(self) -> None:
        self.inner.deactivate()

    def _close(self) -> None:
        self.inner.close()


def _camera_run(blank: frozenset[int] = frozenset(), seconds: float = 2.0):
    backend = TwinBackend(PARAMS, deliver="frames", camera_rate_hz=5.0, seed=0)
    calibration = backend.calibration()
    spy_backend = FrameSpy(backend, blank)
    spy = SpyController()
    rows: list[dict[str, Any]] = []

    class Rows:
        def append(self, row: dict[str, Any]) -> None:
            rows.append(row)

    run_loop(
        spy_backend,
        ClosedLoopDrive(spy, step_scenario(40.0, 30.0).reference_at),
        int(round(seconds / TS)),
        sensor=make_sensor("camera", calibration),
        observer=ThermalObserver(PARAMS),
        guard=SafetyGuard.from_params(PARAMS),
        recorder=Rows(),
    )
    return spy, spy_backend, calibration, rows


@pytest.mark.render
def test_the_loop_closes_through_the_tracker_at_the_camera_frames():
    spy, backend, calibration, rows = _camera_run()
    tracker = TipTracker(calibration)
    # 5 Hz of 50 Hz; the final sample (no decision after it) has one too
    assert sorted(backend.delivered) == list(range(0, len(spy.seen) + 1, 10))
    previous = None
    for k, m in enumerate(spy.seen):
        if k in backend.delivered:
            t, frames = backend.delivered[k]
            expected = tracker.measure(frames, t_s=t, previous=previous)
            previous = expected if expected.valid else None
            assert m == expected, k  # the tracker's own answer on that frame's images
            assert m.valid and m.t_s == t
        else:
            assert m is spy.seen[k - 1]  # held between frames: unchanged
    assert len({m.t_s for m in spy.seen}) == len(backend.delivered) - 1  # not the final one
    assert all(r["measurement_valid"] == 1 for r in rows[:-1])


@pytest.mark.render
def test_a_blank_frame_reaches_the_controller_invalid_and_is_flagged():
    spy, backend, _, rows = _camera_run(blank=frozenset({3}))
    blank_read = sorted(backend.delivered)[3]
    assert not spy.seen[blank_read].valid  # a blank image: no identity mark, no tip
    assert all(not m.valid for m in spy.seen[blank_read : blank_read + 10])
    assert spy.seen[blank_read + 10].valid  # the next frame brings the tip back
    flags = [r["safety_flags"] for r in rows]
    assert all(f & SafetyFlag.MEASUREMENT_INVALID for f in flags[blank_read : blank_read + 10])
    assert not flags[blank_read - 1] & SafetyFlag.MEASUREMENT_INVALID
    assert [r["measurement_valid"] for r in rows[blank_read : blank_read + 10]] == [0] * 10


def test_the_guard_cuts_full_duty_on_the_observers_estimate_without_any_plant():
    # a backend with no temperatures and no plant: only the observer can see the wire heat up
    params = PARAMS.replace(thermal={"temperature_limit_c": 40.0})
    backend = RecordingBackend(ts_s=TS)
    observer = ThermalObserver(params)
    result = run_loop(
        backend,
        OpenLoopDrive(lambda t: np.array([1.0, 0.0, 0.0, 0.0])),
        int(round(20.0 / TS)),
        sensor=None,
        observer=observer,
        guard=SafetyGuard.from_params(params),
    )
    writes = np.asarray(backend.writes)
    assert result.periods == 1000
    cut = int(np.argmax(writes[:, 0] == 0.0))
    assert 0 < cut < 1000, "full duty must be cut before 20 s"
    # the cut comes when the estimate reaches 40 C: the identified model (2.22) under full duty
    model = ThermalObserver(params)
    for _ in range(cut - 1):
        model.advance([1.0, 0, 0, 0], TS)
    assert model.temperature_k[0] - 273.15 < 40.0
    model.advance([1.0, 0, 0, 0], TS)
    assert model.temperature_k[0] - 273.15 >= 40.0
    assert np.all(writes[-1] == 0.0) and backend.calls[-2:] == ["deactivate", "close"]


def test_on_the_twin_the_cut_holds_the_true_peak_near_the_limit(tmp_path):
    params = PARAMS.replace(thermal={"temperature_limit_c": 40.0})
    duty = tmp_path / "full.csv"
    duty.write_text("t_s,xz+,xz-,yz+,yz-\n0,1,0,0,0\n30,1,0,0,0\n")
    summary = run_on_twin(make_scenario("open-loop", input_path=duty), params, tmp_path / "run")
    log, _ = read_log(tmp_path / "run" / "log.h5")
    flags = log["safety_flags"]
    over = (flags & OVER_TEMPERATURE_BITS[0]) != 0
    assert (
        over.any() and summary["safety_events"]["events"]["OVER_TEMP_XZP"] >= 2
    )  # cut, resume, cut
    first = int(np.argmax(over))
    assert log["duty"][first, 0] == 0.0 and log["duty"][first - 1, 0] == 1.0
    # the guard saw the estimate (no thermocouples) and it tracks the truth of the twin
    assert np.all(np.isnan(log["temperature_measured_c"]))
    assert (
        log["temperature_estimate_c"][first, 0]
        >= 40.0
        > log["temperature_estimate_c"][first - 1, 0]
    )
    assert np.max(np.abs(log["temperature_estimate_c"] - log["temperature_c"])) < 1e-6
    peak = float(np.max(log["temperature_c"][:, 0]))
    assert 40.0 <= peak < 40.5, peak  # one period of full duty past the limit, no more
    assert summary["max_temperature_c"]["xz+"] == pytest.approx(peak)


def test_thermocouples_replace_the_estimate_for_the_guard(tmp_path):
    params = PARAMS.replace(thermal={"temperature_limit_c": 40.0})
    duty = tmp_path / "full.csv"
    duty.write_text("t_s,xz+,xz-,yz+,yz-\n0,1,0,0,0\n15,1,0,0,0\n")
    spec = ThermocoupleSpec(time_constant_s=2.0, noise_std_k=0.0, resolution_k=0.25)
    run_on_twin(
        make_scenario("open-loop", input_path=duty), params, tmp_path / "run", thermocouples=spec
    )
    log, _ = read_log(tmp_path / "run" / "log.h5")
    measured = log["temperature_measured_c"][:, 0]
    assert np.all(np.isfinite(measured))
    assert np.allclose(measured / 0.25, np.round(measured / 0.25))  # converter resolution
    first = int(np.argmax(log["safety_flags"] & OVER_TEMPERATURE_BITS[0]))
    assert measured[first] >= 40.0 > measured[first - 1]  # cut on the reading...
    assert log["temperature_c"][first, 0] > 41.0  # ...which lags the wire by its 2 s probe


def test_outputs_go_to_zero_when_the_controller_raises():
    class Failing:
        name = "failing"

        def reset(self) -> None:
            self.k = 0

        def update(self, t_s: float, m: TipMeasurement, r: Any) -> np.ndarray:
            self.k += 1
            if self.k == 5:
                raise RuntimeError("controller bug")
            return np.array([0.5, 0.0, 0.5, 0.0])

    tip = TipMeasurement(t_s=0.0, valid=True, tip_m=(0.0, 0.0, 0.13))
    backend = RecordingBackend(lambda k, duty: Sample(t_s=k * TS, tip=tip))
    with pytest.raises(RuntimeError, match="controller bug"):
        run_loop(
            backend,
            ClosedLoopDrive(Failing(), lambda t: (0.5, 0.0)),
            100,
            sensor=make_sensor("truth"),
            observer=ThermalObserver(PARAMS),
            guard=SafetyGuard.from_params(PARAMS),
        )
    assert len(backend.writes) == 5 and np.all(backend.writes[-1] == 0.0)
    assert backend.calls[-2:] == ["deactivate", "close"]


def test_the_loop_stepped_one_period_at_a_time_records_the_rows_of_run_loop():
    def table(t: float) -> np.ndarray:
        return np.array([0.5 + 0.5 * math.sin(t), 0.0, 0.3, 0.0])

    def one_run(stepped: bool) -> tuple[list[dict[str, Any]], TwinBackend]:
        rows: list[dict[str, Any]] = []
        backend = TwinBackend(PARAMS, deliver="tip", seed=2)
        args: dict[str, Any] = dict(
            sensor=make_sensor("truth"),
            observer=ThermalObserver(PARAMS),
            guard=SafetyGuard.from_params(PARAMS),
            recorder=rows,
        )
        if not stepped:
            run_loop(backend, OpenLoopDrive(table), 40, **args)
            return rows, backend
        drive = ActionDrive()
        loop = ControlLoop(backend, drive, **args)
        observed = loop.start()
        for _ in range(40):
            assert observed is not None and loop.running
            drive.set(table(observed.t_s))
            observed = loop.step()
            assert loop.duty.tolist() == rows[-1]["duty"].tolist()  # what was written
        loop.finish()
        assert not loop.running and loop.result.periods == 40
        with pytest.raises(InvalidInput, match="after the loop stopped"):
            loop.step()
        return rows, backend

    (want, _), (got, backend) = one_run(False), one_run(True)
    assert len(got) == len(want) == 41
    for a, b in zip(got, want, strict=True):
        assert a.keys() == b.keys()
        for key in a:
            assert np.array_equal(a[key], b[key]), key
    assert backend.state == "created" and np.all(backend.last_duty == 0.0)


def test_a_stepped_loop_zeroes_the_outputs_when_closed_mid_run():
    backend = RecordingBackend(ts_s=TS)
    drive = ActionDrive()
    with ControlLoop(
        backend, drive, sensor=None, observer=ThermalObserver(PARAMS), guard=None
    ) as loop:
        loop.start()
        drive.set(np.array([1.0, 0.0, 0.0, 0.0]))
        loop.step()
        assert backend.writes[-1].tolist() == [1.0, 0.0, 0.0, 0.0]
    assert backend.writes[-1].tolist() == [0.0] * 4 and backend.calls[-2:] == [
        "deactivate",
        "close",
    ]


def test_a_current_table_is_driven_as_the_duty_of_the_same_mean_square_current():
    i_max = PARAMS.thermal.max_current_a
    drive = OpenLoopDrive(lambda t: np.array([0.28, 0.0, 0.0, 0.0]), "current", i_max)
    duty = drive.command(0.0, TipMeasurement.invalid(0.0, "no tip"))
    assert duty[0] == pytest.approx((0.28 / i_max) ** 2) and np.all(duty[1:] == 0)


def test_twin_backend_samples_what_the_rig_would_give():
    backend = TwinBackend(PARAMS, deliver="tip", seed=0)
    with backend:
        s0 = backend.read()
        backend.write([0.5, 0.0, 0.0, 0.0])
        s1 = backend.read()
    assert s0.t_s == 0.0 and s1.t_s == pytest.approx(TS)
    assert s0.temperatures_k is None and s0.frames == {}
    assert s1.tip is not None and s1.tip.valid
    assert s1.truth is not None and s1.truth["temperature_c"][0] > s0.truth["temperature_c"][0]
    assert backend.state == "created"  # closed on exit; its last write was zero
    assert np.all(backend.last_duty == 0.0)


def _recorded_run(tmp_path, sensor: str, save_frames: bool = False) -> Any:
    out = tmp_path / f"rec-{sensor}"
    run_on_twin(
        step_scenario(40.0, 30.0, duration_s=3.0),
        PARAMS,
        out,
        "pi",
        sensor=sensor,
        video=False,
        save_frames=save_frames,
    )
    return out / "log.h5"


def test_a_replay_reproduces_the_recorded_controller_outputs_exactly(tmp_path):
    log_path = _recorded_run(tmp_path, "truth")
    summary = replay_run(log_path, tmp_path / "replay")
    assert summary["duty_identical"] and summary["duty_max_abs_difference"] == 0.0
    assert summary["replayed_periods"] == 150 and summary["controller"] == "pi"
    new, _ = read_log(tmp_path / "replay" / "log.h5")
    old, _ = read_log(log_path)
    assert np.array_equal(new["duty"], old["duty"])
    assert np.array_equal(new["theta_deg"], old["theta_deg"])  # the recorded truth, passed on
    other = replay_run(log_path, tmp_path / "other", controller="pid-thesis")
    assert not other["duty_identical"] and other["duty_max_abs_difference"] > 0.01


@pytest.mark.render
def test_a_replay_of_saved_frames_tracks_them_again_and_reproduces_the_outputs(tmp_path):
    log_path = _recorded_run(tmp_path, "camera", save_frames=True)
    summary = replay_run(log_path, tmp_path / "replay", sensor="camera")
    assert summary["duty_identical"], summary["duty_max_abs_difference"]
    new, _ = read_log(tmp_path / "replay" / "log.h5")
    old, _ = read_log(log_path)
    assert np.array_equal(new["tip_measured_m"], old["tip_measured_m"], equal_nan=True)


def test_replay_refuses_what_it_cannot_replay(tmp_path):
    with pytest.raises(DataFileError, match="cannot read run log"):
        replay_run(tmp_path / "missing.h5", tmp_path / "out")
    log_path = _recorded_run(tmp_path, "truth")
    with pytest.raises(DataFileError, match="frames were not saved|recorded no camera frames"):
        replay_run(log_path, tmp_path / "cam", sensor="camera")


def test_open_loop_scenarios_refuse_a_controller_and_closed_loop_ones_need_one(tmp_path):
    duty = tmp_path / "d.csv"
    duty.write_text("t_s,xz+,xz-,yz+,yz-\n0,0.2,0,0,0\n1,0,0,0,0\n")
    with pytest.raises(InvalidInput, match="takes no controller"):
        run_on_twin(make_scenario("open-loop", input_path=duty), PARAMS, tmp_path / "a", "pi")
    with pytest.raises(InvalidInput, match="needs a controller|name a controller"):
        run_on_twin(step_scenario(duration_s=1.0), PARAMS, tmp_path / "b", None, sensor="truth")


def test_the_sensor_decides_what_the_twin_backend_delivers():
    assert twin_backend(PARAMS, "camera").deliver == "frames"
    assert twin_backend(PARAMS, "truth").deliver == "tip"
    assert twin_backend(PARAMS, None).deliver == "none"
    with pytest.raises(InvalidInput, match="calibration"):
        make_sensor("camera")
    assert isinstance(make_sensor("camera", TwinBackend(PARAMS).calibration()), CameraTipSensor)


def test_a_scenario_is_one_registered_definition(tmp_path):
    from twin.app.cli import build_parser
    from twin.run import scenarios

    def hold(theta_deg: float = 10.0) -> Scenario:
        return Scenario(
            name="hold", duration_s=0.2, reference_at=lambda t: (math.radians(theta_deg), 0.0)
        )

    scenarios.register_scenario("hold", "closed-loop", "test", ("theta_deg",), build=hold)
    try:
        assert make_scenario("hold", theta_deg=20.0).reference_at(0.0)[0] == pytest.approx(
            math.radians(20.0)
        )
        with pytest.raises(InvalidInput, match="hold does not use --current"):
            make_scenario("hold", current_a=0.3)
        args = build_parser().parse_args(
            ["run", "hold", "--sensor", "truth", "--out", str(tmp_path / "r")]
        )
        assert args.func(args) == 0
        assert (tmp_path / "r" / "summary.json").exists()
    finally:
        del scenarios.SCENARIOS["hold"]


def test_thermocouples_lag_like_a_first_order_probe():
    from twin.thermal.thermocouple import SimulatedThermocouples

    spec = ThermocoupleSpec(time_constant_s=0.5, noise_std_k=0.0, resolution_k=0.0)
    tc = SimulatedThermocouples(spec, np.random.default_rng(0), 300.0)
    reading = tc.read(np.full(4, 310.0), 0.5)  # one time constant of a 10 K step
    assert reading == pytest.approx(np.full(4, 300.0 + 10.0 * (1 - math.exp(-1))))
    with pytest.raises(Exception, match="time_constant_s"):
        ThermocoupleSpec(time_constant_s=0.0)
