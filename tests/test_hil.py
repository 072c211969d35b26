"""Hardware in the loop against the virtual rig in a real second process (loopback only).

Each fault test starts ``catheter-twin rig serve`` as its own process, runs the real-time loop in
this one, injects the fault (SIGKILL, SIGSTOP, the rig's drill hooks, a hot limit, a raising
controller), and checks: every duty zero within two control periods of the fault, the fault latched
and named, the log complete up to it and readable with a last duty of zero, a non-zero exit.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import zmq

from twin.app.hil import run_hil
from twin.errors import FaultError
from twin.io.rig_protocol import decode, encode
from twin.io.safety import SafetyFlag
from twin.params import load_params
from twin.records.log import read_log
from twin.run.scenarios import step_scenario

PARAMS = load_params()
TS = PARAMS.loop.control_period_s


class Rig:
    """A ``catheter-twin rig serve`` process."""

    def __init__(self, tmp: Path, *args: str) -> None:
        port_file = tmp / "port"
        self.proc = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "twin.app.cli",
                "rig",
                "serve",
                "--port",
                "0",
                "--port-file",
                str(port_file),
                *args,
            ],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
        )
        t0 = time.monotonic()
        while not (port_file.exists() and port_file.read_text().strip()):
            if self.proc.poll() is not None or time.monotonic() - t0 > 60:
                raise RuntimeError(f"rig did not start: {self.proc.stderr.read().decode()}")
            time.sleep(0.05)
        self.address = f"127.0.0.1:{int(port_file.read_text())}"

    def ask(self, op: str, **fields: Any) -> dict[str, Any]:
        """A request from a second client (drills, inspection)."""
        sock = zmq.Context.instance().socket(zmq.REQ)
        sock.setsockopt(zmq.LINGER, 0)
        sock.setsockopt(zmq.RCVTIMEO, 2000)
        sock.connect(f"tcp://{self.address}")
        try:
            sock.send(encode({"op": op, **fields}))
            return decode(sock.recv())
        finally:
            sock.close(0)

    def stop(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
        self.proc.wait(timeout=10)


@pytest.fixture()
def rig_factory(tmp_path):
    rigs: list[Rig] = []

    def make(*args: str) -> Rig:
        rig = Rig(tmp_path, *args)
        rigs.append(rig)
        return rig

    yield make
    for rig in rigs:
        if rig.proc.poll() is None:
            os.kill(rig.proc.pid, signal.SIGCONT)
        rig.stop()


def _hil_process(rig: Rig, out: Path, duration_s: float = 20.0) -> subprocess.Popen:
    """``catheter-twin hil step`` on ``rig`` in its own process (signals go to it, not to pytest)."""
    return subprocess.Popen(
        [
            sys.executable,
            "-m",
            "twin.app.cli",
            "hil",
            "step",
            "--rig",
            rig.address,
            "--sensor",
            "truth",
            "--duration",
            str(duration_s),
            "--out",
            str(out),
        ],
        stderr=subprocess.PIPE,
        stdout=subprocess.PIPE,
    )


def _wait_until_driving(rig: Rig, proc: subprocess.Popen, timeout_s: float = 20.0) -> None:
    """Block until the controller in ``proc`` drives the rig (a start-up can take seconds on a
    loaded machine: imports, model compile, connect)."""
    deadline = time.monotonic() + timeout_s
    while not np.any(np.asarray(rig.ask("read")["truth"]["current_a"]) > 0):
        assert proc.poll() is None, proc.communicate()[1]
        assert time.monotonic() < deadline, "the controller never drove the rig"
        time.sleep(0.05)


def _after(seconds: float, action) -> threading.Timer:
    timer = threading.Timer(seconds, action)
    timer.start()
    return timer


class _ActingAt:
    """The tuned PI, running ``action`` (on a thread of its own) at its ``period``-th update: a
    fault injected at a known point of the run however long the run took to start (a timer
    from the test's start fired before the first period on a loaded machine)."""

    def __init__(self, period: int, action) -> None:  # type: ignore[no-untyped-def]
        from controllers.registry import make_controller

        self.inner = make_controller("pi")
        self.name = self.inner.name
        self.period, self.action, self.updates = period, action, 0

    def reset(self) -> None:
        self.inner.reset()

    def update(self, t_s, measurement, reference):  # type: ignore[no-untyped-def]
        self.updates += 1
        if self.updates == self.period:
            threading.Thread(target=self.action, daemon=True).start()
        return self.inner.update(t_s, measurement, reference)

    def __getattr__(self, name: str) -> Any:  # flags and the rest: the PI's
        return getattr(self.inner, name)


def _run_to_fault(
    out: Path,
    rig: Rig,
    *,
    controller: Any = "pi",
    sensor: str = "truth",
    params=PARAMS,
    duration_s: float = 8.0,
) -> FaultError:
    with pytest.raises(FaultError) as info:
        run_hil(
            step_scenario(40.0, 30.0, duration_s=duration_s),
            params,
            out,
            controller,
            rig=rig.address,
            sensor=sensor,
            progress=False,
        )
    return info.value


def _lateness_s(log: dict[str, np.ndarray]) -> np.ndarray:
    """How late the pacer woke for each logged period [s] (0 where the row has none)."""
    return np.nan_to_num(np.asarray(log["loop_lateness_ms"], dtype=float)) * 1e-3


def _check_fault_log(
    out: Path, fault: FaultError, words: str, detect_periods: float = 2.0
) -> dict[str, np.ndarray]:
    assert words in fault.reason
    log, _ = read_log(out / "log.h5")  # readable
    summary = json.loads((out / "summary.json").read_text())
    assert summary["complete"] is False and words in summary["fault"]
    assert log["safety_flags"][-1] & SafetyFlag.FAULT
    assert np.all(log["duty"][-1] == 0.0)  # last logged duty zero
    t = log["t_s"]
    assert np.all(np.diff(t) > 0)
    # all duties zero within two control periods (a lost link: within the 5 Ts link timeout),
    # less the pacer's lateness on waking for the fault's period: an overrun of the period before
    # (a loaded machine) is the pacer's to account for, not the fault path's
    late_s = _lateness_s(log)[-1]
    assert t[-1] - t[-2] - late_s <= detect_periods * TS + 0.01, (t[-2], t[-1], late_s)
    assert fault.t_s <= t[-1] + 1e-9
    return log


def test_the_rig_killed_mid_run_latches_a_link_fault(tmp_path, rig_factory):
    rig = rig_factory("--deliver", "tip")
    kill = _ActingAt(100, lambda: rig.proc.send_signal(signal.SIGKILL))  # at t = 2 s
    fault = _run_to_fault(tmp_path / "run", rig, controller=kill)
    log = _check_fault_log(tmp_path / "run", fault, "link fault", detect_periods=7)
    assert 1.5 < log["t_s"][-1] < 3.0


def test_a_stalled_link_latches_and_the_rig_watchdog_zeroes_its_duties(tmp_path, rig_factory):
    rig = rig_factory("--deliver", "tip")
    stall = _ActingAt(100, lambda: rig.proc.send_signal(signal.SIGSTOP))
    fault = _run_to_fault(tmp_path / "run", rig, controller=stall)
    _check_fault_log(tmp_path / "run", fault, "did not answer", detect_periods=7)
    rig.proc.send_signal(signal.SIGCONT)
    # the rig resumes; whatever it handles first (a step, a request queued during the stall, or
    # this read) sees the silence of > 5 Ts while driving: zeroed and latched before it answers
    status = rig.ask("read")
    assert "watchdog" in status["status"]["fault"]
    time.sleep(0.1)
    assert np.all(np.asarray(rig.ask("read")["truth"]["current_a"]) == 0.0)


def test_a_write_queued_during_a_stall_is_refused_by_the_latched_watchdog():
    """The rig's watchdog is checked before a request is answered, not only before a step: a
    write that waited in the socket while the rig stood still cannot refresh the silence and
    drive the tendons again (the race behind a flaky CI run: on resume the rig answered the
    queued writes before its next step, and the latch never came)."""
    from step_clock import StepClock

    from twin.io.rig_server import VirtualRig

    clock = StepClock()
    rig = VirtualRig(PARAMS, deliver="none", clock=clock)
    ts = rig.ts
    assert rig._handle({"op": "write", "duty": [0.6, 0.0, 0.0, 0.0]})["fault"] == ""
    clock.sleep(4 * ts)  # within the watchdog's five periods: still driving
    assert rig._handle({"op": "write", "duty": [0.6, 0.0, 0.0, 0.0]})["fault"] == ""
    clock.sleep(6 * ts)  # the stall: six periods without a write, no step in between
    reply = rig._handle({"op": "write", "duty": [0.7, 0.0, 0.0, 0.0]})
    assert "watchdog" in reply["fault"] and rig.watchdog_trips == 1
    assert np.all(rig.duty == 0.0)
    clock.sleep(6 * ts)  # silent again, but nothing is driven: no second trip
    rig._handle({"op": "read"})
    assert rig.watchdog_trips == 1
    rig._handle({"op": "reset"})
    assert rig._handle({"op": "write", "duty": [0.2, 0.0, 0.0, 0.0]})["fault"] == ""
    assert rig.duty[0] == 0.2
    rig.close()


def test_a_rig_slower_than_real_time_still_answers_every_request():
    """A step that is due lets a waiting request through first: a rig whose steps take twice the
    control period (a slow machine) answers late but never goes silent (it used to step on and
    on while behind, and the client saw a dead link)."""
    from twin.io.rig_server import VirtualRig

    rig = VirtualRig(PARAMS, deliver="none")
    step = rig.twin.step

    def slow_step(duty):  # type: ignore[no-untyped-def]
        time.sleep(2 * rig.ts)
        return step(duty)

    rig.twin.step = slow_step  # type: ignore[method-assign]
    port = rig.bind()
    server = threading.Thread(target=rig.serve, kwargs={"duration_s": 40 * rig.ts}, daemon=True)
    server.start()
    sock = zmq.Context.instance().socket(zmq.REQ)
    sock.setsockopt(zmq.LINGER, 0)
    sock.setsockopt(zmq.RCVTIMEO, int(5 * rig.ts * 1e3))  # the client's link timeout
    sock.connect(f"tcp://127.0.0.1:{port}")
    latencies_s = []
    try:
        for _ in range(10):
            t0 = time.monotonic()
            sock.send(encode({"op": "read"}))
            assert decode(sock.recv())["ok"]
            latencies_s.append(time.monotonic() - t0)
            time.sleep(3 * rig.ts)  # the rig falls further behind between requests
    finally:
        sock.close(0)
        server.join(timeout=10)
    assert rig.steps > 0
    assert max(latencies_s) < 2 * rig.ts + 0.02  # at most the one step under way


@pytest.mark.render
def test_frames_that_stop_arriving_latch_a_camera_fault(tmp_path, rig_factory):
    rig = rig_factory()  # rendered cameras at 5 Hz
    frames_off = _ActingAt(150, lambda: rig.ask("inject", kind="frames_off"))
    fault = _run_to_fault(tmp_path / "run", rig, controller=frames_off, sensor="camera")
    log = _check_fault_log(tmp_path / "run", fault, "camera frames stopped")
    last_frame_t = log["t_s"][log["frame_index"] >= 0][-1]
    since_s = log["t_s"][-1] - last_frame_t
    assert 0.6 <= since_s <= 0.6 + 2 * TS + 0.01 + _lateness_s(log)[-1]  # 3 camera periods
    time.sleep(0.1)
    assert np.all(np.asarray(rig.ask("read")["truth"]["current_a"]) == 0.0)  # rig unpowered


@pytest.mark.parametrize(
    ("kind", "words"), [("temperature_nan", "NaN"), ("temperature_stale", "stale")]
)
def test_a_bad_temperature_reading_latches_a_fault(tmp_path, rig_factory, kind, words):
    rig = rig_factory("--deliver", "tip", "--thermocouples")
    bad_reading = _ActingAt(100, lambda: rig.ask("inject", kind=kind))
    fault = _run_to_fault(tmp_path / "run", rig, controller=bad_reading)
    _check_fault_log(tmp_path / "run", fault, words)


def test_an_overheating_tendon_latches_a_fault(tmp_path, rig_factory):
    rig = rig_factory("--deliver", "tip", "--thermocouples")
    hot = PARAMS.replace(thermal={"temperature_limit_c": 32.0})
    fault = _run_to_fault(tmp_path / "run", rig, params=hot)
    log = _check_fault_log(tmp_path / "run", fault, "over-temperature")
    assert np.nanmax(log["temperature_measured_c"]) >= 32.0


def test_a_raising_controller_latches_a_fault_and_zeroes_the_rig(tmp_path, rig_factory):
    rig = rig_factory("--deliver", "tip")

    class Broken:
        name = "broken"

        def reset(self) -> None:
            self.k = 0

        def update(self, t_s, measurement, reference):
            self.k += 1
            if self.k > 60:
                raise ZeroDivisionError("bug in the controller")
            return np.array([0.6, 0.0, 0.6, 0.0])

    fault = _run_to_fault(tmp_path / "run", rig, controller=Broken())
    _check_fault_log(tmp_path / "run", fault, "ZeroDivisionError")
    time.sleep(0.1)
    assert np.all(np.asarray(rig.ask("read")["truth"]["current_a"]) == 0.0)


def test_hil_cli_exit_codes_for_a_fault_and_for_no_rig(tmp_path, rig_factory):
    rig = rig_factory("--deliver", "tip")
    proc = _hil_process(rig, tmp_path / "run", duration_s=6.0)
    _wait_until_driving(rig, proc)
    time.sleep(1.0)
    rig.proc.send_signal(signal.SIGKILL)
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == 4 and b"fault" in err
    none = subprocess.run(
        [
            sys.executable,
            "-m",
            "twin.app.cli",
            "hil",
            "step",
            "--rig",
            "127.0.0.1:9",
            "--out",
            str(tmp_path / "none"),
        ],
        capture_output=True,
        timeout=30,
    )
    assert none.returncode == 2 and b"no catheter-twin rig answers" in none.stderr
    assert not (tmp_path / "none").exists()


@pytest.mark.slow
@pytest.mark.render
@pytest.mark.realtime
def test_real_time_step_through_the_cameras_meets_the_bars(tmp_path, rig_factory):
    rig = rig_factory()
    summary = run_hil(
        step_scenario(),
        PARAMS,
        tmp_path / "run",
        "pi",
        rig=rig.address,
        sensor="camera",
        progress=False,
    )
    keys = (
        "rise_time_s",
        "steady_state_error_theta_deg",
        "steady_state_error_phi_deg",
        "loop_jitter_ms_p99",
        "loop_jitter_ms_max",
        "deadline_miss_fraction",
        "skipped_periods",
        "rig_overruns",
        "scheduler",
        "max_temperature_c",
    )
    print({k: summary.get(k) for k in keys})
    assert summary["complete"] and summary["real_time"]
    assert summary["rise_time_s"] <= 5.0
    assert summary["steady_state_error_theta_deg"] <= 0.3
    assert summary["steady_state_error_phi_deg"] <= 0.2
    assert summary["loop_jitter_ms_p99"] <= 2.0
    assert summary["deadline_miss_fraction"] <= 0.01


def test_live_set_points_steer_the_rig_and_a_quiet_source_is_flagged_stale(tmp_path, rig_factory):
    import socket

    from twin.run.references import LiveReference
    from twin.run.scenarios import Scenario

    rig = rig_factory("--deliver", "tip")
    live = LiveReference(stale_s=0.5)
    port = live.listen_tcp(0)

    def joystick() -> None:
        with socket.create_connection(("127.0.0.1", port)) as conn:
            for k in range(10):  # 1 s of set-points at 10 Hz, then silence
                conn.sendall(f'{{"theta_deg": {20 + k}, "phi_deg": 30}}\n'.encode())
                time.sleep(0.1)

    scenario = Scenario(
        name="live", duration_s=3.0, reference_at=live.reference_at, reference_stale=live.stale
    )
    _after(0.5, joystick)
    try:
        summary = run_hil(
            scenario,
            PARAMS,
            tmp_path / "run",
            "pi",
            rig=rig.address,
            sensor="truth",
            progress=False,
        )
    finally:
        live.close()
    assert summary["complete"] and live.accepted == 10
    log, _ = read_log(tmp_path / "run" / "log.h5")
    assert np.nanmax(log["theta_ref_deg"]) == pytest.approx(29.0)
    stale = (log["safety_flags"] & SafetyFlag.REFERENCE_STALE) != 0
    assert stale[-5] and not stale[np.argmax(log["theta_ref_deg"] > 25)]


def test_sigterm_mid_run_zeroes_the_rig_and_exits_143(tmp_path, rig_factory):
    rig = rig_factory("--deliver", "tip")
    out = tmp_path / "run"
    proc = _hil_process(rig, out)
    _wait_until_driving(rig, proc)
    time.sleep(2.0)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == 143, err
    time.sleep(0.1)
    assert np.all(np.asarray(rig.ask("read")["truth"]["current_a"]) == 0.0)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["complete"] is False and summary["error"] == "terminated"
    log, _ = read_log(out / "log.h5")
    driving = np.flatnonzero(np.any(log["duty"] > 0, axis=1))
    # the log keeps every period up to the signal: 2 s of driving, at most one row lost to the stop
    assert log["t_s"][-1] - log["t_s"][driving[0]] >= 2.0 - TS
    assert len(log["t_s"]) >= 2.0 / TS * 0.5  # one row per period (half of them at the least)


def test_hil_replay_plays_a_recorded_run_in_real_time(tmp_path):
    from twin.app.cli import main

    assert (
        main(["run", "step", "--no-render", "--duration", "2", "--out", str(tmp_path / "rec")]) == 0
    )
    out = tmp_path / "rt"
    t0 = time.monotonic()
    code = main(
        [
            "hil",
            "--io",
            "replay",
            "--log",
            str(tmp_path / "rec" / "log.h5"),
            "--sensor",
            "truth",
            "--out",
            str(out),
            "--json",
        ]
    )
    assert code == 0 and time.monotonic() - t0 >= 2.0  # paced: 2 s of log take 2 s
    summary = json.loads((out / "summary.json").read_text())
    assert summary["complete"] and summary["backend"] == "replay"
    new, _ = read_log(out / "log.h5")
    old, _ = read_log(tmp_path / "rec" / "log.h5")
    assert np.array_equal(new["duty"], old["duty"])  # same controller, same measurements


def test_sigusr1_latches_the_estop_and_ends_the_run_with_a_fault(tmp_path, rig_factory):
    rig = rig_factory("--deliver", "tip")
    out = tmp_path / "run"
    proc = _hil_process(rig, out)
    _wait_until_driving(rig, proc)
    time.sleep(1.0)
    proc.send_signal(signal.SIGUSR1)
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == 4 and b"E-stop" in err
    log, _ = read_log(out / "log.h5")
    assert log["safety_flags"][-1] & SafetyFlag.ESTOP and np.all(log["duty"][-1] == 0)
    time.sleep(0.1)
    assert np.all(np.asarray(rig.ask("read")["truth"]["current_a"]) == 0.0)
