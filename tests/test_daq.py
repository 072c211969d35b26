"""The NI-DAQmx backend against a recording fake of the nidaqmx API (tests/fake_nidaqmx.py).

These are NOT hardware tests: they check the set-up, the PWM logic, the watchdog and the errors
the backend asks of the driver; ``test_on_a_real_device`` (marked ``hardware``) runs only where
NI-DAQmx and a device named by CATHETER_TWIN_DAQ_MAP exist.
"""

from __future__ import annotations

import os

import fake_nidaqmx
import numpy as np
import pytest
from step_clock import StepClock

from twin.errors import HardwareError, InvalidInput
from twin.io.daq import MIN_COUNTER_DUTY, DaqBackend, load_channel_map, parse_channel_map

PCI_6024E = {
    "device": "Dev1",
    "pwm_frequency_hz": 1000.0,
    "software_pwm_hz": 50.0,
    "pwm": {"xz+": "ctr0", "xz-": "ctr1", "yz+": "port0/line0", "yz-": "port0/line1"},
}


def _backend(data=PCI_6024E, **kwargs):
    daq = fake_nidaqmx.module()
    return DaqBackend(parse_channel_map(dict(data)), daqmx=daq, **kwargs), daq


def test_counters_and_lines_are_set_up_low_and_idle():
    backend, _ = _backend()
    backend.configure()
    adds = [c for c in fake_nidaqmx.calls if c[0] == "add"]
    assert [(c[2], c[3]) for c in adds] == [
        ("co", "Dev1/ctr0"),
        ("co", "Dev1/ctr1"),
        ("do", "Dev1/port0/line0"),
        ("do", "Dev1/port0/line1"),
    ]
    assert all(c[4]["idle_state"] is fake_nidaqmx.Level.LOW for c in adds if c[2] == "co")
    assert all(c[4]["freq"] == 1000.0 for c in adds if c[2] == "co")
    assert not any(c[0] == "start" for c in fake_nidaqmx.calls)  # counters idle low
    assert ("write", 2, [False, False]) in fake_nidaqmx.calls  # lines written low
    backend.close()


def test_pwm_duties_reach_the_counters_and_zero_stops_them():
    backend, _ = _backend()
    with backend:
        backend.write([0.4, 0.0, 0.0, 0.0])
        ctr0 = backend._counters[0]
        assert ctr0.started and ctr0.written[-1].duty_cycle == pytest.approx(0.4)
        assert ctr0.written[-1].freq == 1000.0
        assert not backend._counters[1].started
        backend.write([1.0, 0.0, 0.0, 0.0])  # a counter cannot do 100 %: just below
        assert ctr0.written[-1].duty_cycle == pytest.approx(1 - MIN_COUNTER_DUTY)
        backend.write([0.0, 0.0, 0.0, 0.0])
        assert not ctr0.started
        backend.write([0.0, 0.7, 0.0, 0.0])
    # leaving the block zeroes: every counter stopped, the lines low, every task closed
    assert not any(t.started for t in backend._counters.values())
    closes = [c for c in fake_nidaqmx.calls if c[0] == "close"]
    assert len(closes) == 3


def test_software_pwm_on_lines_holds_the_duty_fraction_of_each_period():
    clock = StepClock()
    backend, _ = _backend(clock=clock)
    backend.configure()
    backend.activate()
    backend._software.stop()  # drive the PWM loop by hand on the step clock
    writes: list[tuple[float, list[bool]]] = []
    pwm = backend._software
    pwm.write_lines = lambda values: writes.append((clock.t, list(values)))
    pwm.set(np.array([0.25, 0.5]))
    pwm.stop_event.set()  # one period only: _run checks the event after the period
    pwm.stop_event.clear()
    t0 = clock.t
    pwm.stop_event.wait = lambda timeout: (clock.sleep(timeout), pwm.stop_event.set())[1]
    pwm._run()
    assert writes[0] == (t0, [True, True])
    assert writes[1][0] == pytest.approx(t0 + 0.25 * 0.02) and writes[1][1] == [False, True]
    assert writes[2][0] == pytest.approx(t0 + 0.5 * 0.02) and writes[2][1] == [False, False]
    assert writes[-1][1] == [False, False]
    backend._software = None
    backend.close()


def test_hardware_watchdog_where_supported_and_the_software_watchdog_always():
    data = {**PCI_6024E, "watchdog_timeout_s": 0.1}
    clock = StepClock()
    backend, _ = _backend(data, clock=clock)
    with backend:
        assert ("watchdog", "Dev1", 0.1) in fake_nidaqmx.calls
        states = [c for c in fake_nidaqmx.calls if c[0] == "watchdog_states"][0][1]
        assert [s[0] for s in states] == ["Dev1/port0/line0", "Dev1/port0/line1"]
        backend.write([0.5, 0.0, 0.5, 0.0])
        assert fake_nidaqmx.calls[-1] == ("watchdog_reset",)
        clock.sleep(0.05)
        assert not backend.check_watchdog()
        clock.sleep(0.06)  # 0.11 s > 5 Ts without a write
        assert backend.check_watchdog() and "software watchdog" in backend.fault
        assert not backend._counters[0].started
        backend.write([0.9, 0.0, 0.0, 0.0])  # latched: still low
        assert not backend._counters[0].started
    fake_nidaqmx.watchdog_supported = False
    backend, _ = _backend(data)
    fake_nidaqmx.watchdog_supported = False
    with backend:
        assert "watchdog unavailable" in backend.watchdog_note


def test_thermocouples_read_in_kelvin_with_cold_junction_compensation():
    data = {
        **PCI_6024E,
        "thermocouples": {
            "type": "K",
            "cjc": "built-in",
            "xz+": "ai0",
            "xz-": "ai1",
            "yz+": "ai2",
            "yz-": "ai3",
        },
    }
    backend, _ = _backend(data)
    with backend:
        sample = backend.read()
    np.testing.assert_allclose(sample.temperatures_k, np.array([24.0, 25.0, 26.0, 27.0]) + 273.15)
    ai = [c for c in fake_nidaqmx.calls if c[0] == "add" and c[2] == "ai"]
    assert len(ai) == 4
    assert ai[0][4]["thermocouple_type"] is fake_nidaqmx.ThermocoupleType.K
    assert ai[0][4]["cjc_source"] is fake_nidaqmx.CJCSource.BUILT_IN


def test_missing_driver_device_or_refused_channel_names_the_problem():
    backend, _ = _backend()
    fake_nidaqmx.devices = ["Dev2"]
    with pytest.raises(HardwareError, match="'Dev1' not found; devices present: Dev2"):
        backend.configure()
    backend, _ = _backend()
    fake_nidaqmx.refuse_channel = "Dev1/ctr1"
    with pytest.raises(HardwareError, match="refused the channel map.*ctr1"):
        backend.configure()
    assert all(c[0] != "start" for c in fake_nidaqmx.calls)  # nothing energised


def test_without_the_nidaqmx_package_the_error_names_the_extra(monkeypatch):
    import builtins

    real_import = builtins.__import__

    def no_nidaqmx(name, *args, **kwargs):
        if name == "nidaqmx":
            raise ImportError("No module named 'nidaqmx'")
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_nidaqmx)
    backend = DaqBackend(parse_channel_map(dict(PCI_6024E)))
    with pytest.raises(HardwareError, match=r"catheter-twin\[hil\]"):
        backend.configure()


@pytest.mark.parametrize(
    ("change", "match"),
    [
        ({"pwm": {"xz+": "ctr0", "xz-": "ctr1", "yz+": "port0/line0"}}, "missing tendon.*yz-"),
        (
            {"pwm": {"xz+": "ctr0", "xz-": "ctr0", "yz+": "port0/line0", "yz-": "port0/line1"}},
            "ctr0 used by more than one tendon",
        ),
        ({"pwm": {**PCI_6024E["pwm"], "yz-": "ao0"}}, "expected a counter"),
        ({"device": ""}, "device"),
        ({"pwm_frequency_hz": -5}, "pwm_frequency_hz"),
        ({"colour": "red"}, "unknown keys"),
    ],
)
def test_bad_channel_maps_are_refused_in_one_line(tmp_path, change, match):
    with pytest.raises(InvalidInput, match=match):
        parse_channel_map({**PCI_6024E, **change})


def test_channel_map_file_errors_name_the_file(tmp_path):
    bad = tmp_path / "map.toml"
    bad.write_text("device = [\n")
    with pytest.raises(InvalidInput, match="not valid TOML"):
        load_channel_map(bad)
    with pytest.raises(InvalidInput, match="cannot read channel map"):
        load_channel_map(tmp_path / "missing.toml")


def test_hil_cli_with_a_bad_channel_map_exits_2_before_anything_runs(tmp_path, capsys):
    from twin.app.cli import main

    m = tmp_path / "map.toml"
    m.write_text(
        'device = "Dev1"\n[pwm]\n"xz+" = "ctr0"\n"xz-" = "ctr0"\n"yz+" = "port0/line0"\n'
        '"yz-" = "port0/line1"\n'
    )
    out = tmp_path / "run"
    code = main(
        [
            "hil",
            "step",
            "--io",
            "nidaqmx",
            "--channels",
            str(m),
            "--camera",
            "opencv:0,1",
            "--out",
            str(out),
        ]
    )
    assert code == 2 and "more than one tendon" in capsys.readouterr().err
    assert not out.exists()


@pytest.mark.hardware
def test_on_a_real_device():
    path = os.environ.get("CATHETER_TWIN_DAQ_MAP")
    if not path:
        pytest.skip("no device: set CATHETER_TWIN_DAQ_MAP to a channel map of a connected device")
    backend = DaqBackend(load_channel_map(path))
    with backend:
        backend.write([0.1, 0.0, 0.0, 0.0])
        backend.read()
    assert np.all(backend.last_duty == 0)
