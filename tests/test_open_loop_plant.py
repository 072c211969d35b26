"""The default plant reproduces the thesis' open-loop experiments (thesis-facts.md, issue 4 bands)."""

import numpy as np
import pytest

from twin.app.compose import run_on_twin
from twin.params import load_params
from twin.run.scenarios import make_scenario

CURRENTS_A = (0.20, 0.24, 0.28, 0.32)


@pytest.fixture(scope="module")
def pulse_slow(tmp_path_factory):
    params = load_params()
    out = {}
    for current in CURRENTS_A:
        folder = tmp_path_factory.mktemp(f"pulse-slow-{current}")
        out[current] = run_on_twin(
            make_scenario("pulse-slow", current_a=current), params, folder / "run", progress=False
        )
    return out


def test_residual_bend_after_cooling_is_5_to_20_deg(pulse_slow):
    assert 5.0 <= pulse_slow[0.28]["residual_bend_deg"] <= 20.0  # thesis: about 10 deg


def test_largest_current_peaks_at_75_to_100_deg(pulse_slow):
    assert 75.0 <= pulse_slow[0.32]["peak_bend_deg"] <= 100.0  # thesis: about 90 deg maximum


def test_peak_bend_increases_strictly_with_current(pulse_slow):
    peaks = [pulse_slow[c]["peak_bend_deg"] for c in CURRENTS_A]
    assert np.all(np.diff(peaks) > 1.0), peaks


def test_bend_and_temperature_time_constants_are_reported(pulse_slow):
    s = pulse_slow[0.28]
    # the identified thermal model (2.22) puts the temperature's 63 % time near 5 s
    assert s["temperature_time_constant_s"] == pytest.approx(4.95, abs=0.1)
    assert 3.0 < s["heating_time_constant_s"] < 22.0


def test_pulse_fast_sixth_cycle_peak_is_340_to_360_k(tmp_path):
    s = run_on_twin(make_scenario("pulse-fast"), load_params(), tmp_path / "run", progress=False)
    peaks = s["peak_temperature_c_per_cycle"]
    assert len(peaks) >= 8
    assert 340.0 <= peaks[5] + 273.15 <= 360.0  # thesis: about 350 K by the sixth cycle (in C here)
    assert np.all(np.diff(peaks[:6]) > 0)  # the slow mode charges up cycle by cycle


@pytest.mark.slow
def test_the_residual_bend_holds_for_ten_minutes_at_room_temperature(tmp_path):
    """Issue 13: xz+ at 75 % duty for 40 s, then 12 simulated minutes at zero duty. From 2 min
    after switch-off (the wire back at ambient within 0.04 K) the residual bend stays within
    0.01 deg for 10 minutes (measured: 16.888 deg, drift 1.4e-4 deg, the thermal tail), and the
    detwinned fractions do not move: the rate-independent update holds a held input."""
    table = tmp_path / "duty.csv"
    table.write_text("t_s,xz+,xz-,yz+,yz-\n0,0.75,0,0,0\n40,0,0,0,0\n")
    scenario = make_scenario("open-loop", input_path=table, duration_s=760.0)
    run_on_twin(scenario, load_params(), tmp_path / "run", progress=False)
    import h5py

    with h5py.File(tmp_path / "run" / "log.h5") as f:
        t, theta, fm = f["t_s"][:], f["theta_deg"][:], f["fraction_detwinned"][:]
    held = t >= 160.0
    assert 5.0 <= theta[held][0] <= 20.0
    assert np.ptp(theta[held]) < 0.01
    assert np.max(np.ptp(fm[held], axis=0)) < 1e-6
