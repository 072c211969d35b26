"""Tests of twin.sma.material: the default tendon material, its calibration to the thesis wire."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from twin.errors import InvalidParameter, UnknownName
from twin.sma.data import read_isobaric
from twin.sma.fit import curve_errors, predict_strain
from twin.sma.hrnn import ThreePhaseHRNN, ThreePhaseNeurons
from twin.sma.material import (
    Calibration,
    antagonistic_check,
    calibrate,
    load_line_stresses,
    load_material,
    load_material_with_metadata,
    material_names,
    resolve_material,
    transformation_temperatures,
)

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "twin" / "data" / "flexinol"
K = 273.15


@pytest.fixture(scope="module")
def thesis():
    return load_material_with_metadata()


@pytest.fixture(scope="module")
def raw():
    return load_material_with_metadata("flexinol")


def test_default_material_loads_by_name_and_path(thesis):
    nz, meta = thesis
    assert isinstance(load_material(), ThreePhaseNeurons)
    assert {"flexinol", "flexinol_thesis"} <= set(material_names())
    path = resolve_material("flexinol_thesis")
    assert load_material(path).n_neurons == nz.n_neurons
    assert meta["calibration"]["slope_pa_k"] == pytest.approx(float(nz.slope_pa_k[0]))
    assert nz.update_rule == "rate_independent"
    with pytest.raises(UnknownName, match="flexinol_thesis"):
        load_material("no_such_wire")


def test_materials_are_package_data_and_load_by_name():
    for name in ("flexinol", "flexinol_thesis"):
        path = resolve_material(name)
        assert path.parent == ROOT / "twin" / "data" / "materials", path
    assert not list((ROOT / "models" / "materials").glob("*.npz")), "one copy: twin/data/materials"


@pytest.mark.parametrize("stress, bar", [(50, 9.5e-4), (100, 5.5e-4), (200, 7.2e-4)])
def test_raw_fit_reproduces_each_measured_curve(raw, stress, bar):
    """The default fit settings (chosen for stresses not fitted, models/materials/README.md):
    measured 9.07 / 5.18 / 6.83e-4."""
    nz, meta = raw
    c = read_isobaric(DATA / f"isobaric_{stress}MPa.txt")
    err = curve_errors(predict_strain(nz, c), c)
    assert err["rmse_strain"] < bar
    assert err["rmse_strain"] == pytest.approx(meta["errors"][c.label]["rmse_strain"], rel=1e-6)


def test_calibrated_material_meets_the_thesis_transformation_stresses(thesis):
    """Section 2.5: where the single-tendon load line crosses the unloading curves, 190 MPa at
    85 C and 225 MPa at 95 C, from an independent heating at finer steps than the calibration's."""
    nz, _ = thesis
    sigma = load_line_stresses(nz, (85.0 + K, 95.0 + K), step_k=0.25)
    np.testing.assert_allclose(sigma / 1e6, [190.0, 225.0], atol=0.5)
    low_load = transformation_temperatures(nz, 50e6, (0.95,))["heating"][0.95]
    assert 75.0 < low_load - K < 95.0  # fully austenitic at about 85 C at low load
    np.testing.assert_allclose(nz.slope_pa_k, nz.slope_pa_k[0])
    assert 3.0e6 < float(nz.slope_pa_k[0]) < 4.5e6  # the thesis' 3.5 MPa/K, solved: 3.9
    np.testing.assert_allclose(nz.width_pa, 60e6)  # Delta = 60 MPa (Table 2.1)
    assert np.all(nz.temperature_f_k >= 298.15 - 1e-9)  # no austenite at 24 C


def test_the_old_onset_calibration_misses_the_load_line_by_the_review_numbers():
    """The onset (5 % recovered) reading of sigma_M that this calibration replaced gave 141.5 /
    173.6 MPa on the load line (issue 13): the load-line check sees that difference."""
    old = calibrate(load_material("flexinol"), Calibration(0.0, 3.5e6, width_pa=None))
    sigma = load_line_stresses(old, (85.0 + K, 95.0 + K))
    assert np.all(sigma / 1e6 < [185.0, 220.0])


@pytest.mark.slow  # about 50 s: two heatings of the pair with its implicit steps
def test_calibrated_material_bends_the_pair_like_the_thesis(thesis):
    """PCB pair (section 2.8): about 90 deg at most, residual about 10 deg (band 5-20); 95 C and
    the 100 % duty steady state 102 C (issue 13: 80-100 deg there)."""
    out = antagonistic_check(thesis[0], step_k=1.0)
    assert 75.0 <= out["theta_at_peak_deg"] <= 90.0
    assert 5.0 <= out["residual_deg"] <= 20.0
    full = antagonistic_check(thesis[0], peak_c=102.0, step_k=1.0)
    assert 80.0 <= full["theta_at_peak_deg"] <= 100.0


def test_default_material_keeps_its_state_at_room_temperature(thesis):
    """The rate-independent update with 10 MPa margins: 10 minutes of updates at the loop's
    200 Hz at 24 C and zero stress move nothing after the first (its one-time loss <= S(-10))."""
    h = ThreePhaseHRNN(thesis[0])
    h.reset(297.15, 0.0, state="detwinned", detwinned_fraction=0.8)
    h.update(0.0, 297.15)
    f0 = h.mean_fractions()[0]
    assert f0 > 0.8 * (1.0 - 1e-4)
    for _ in range(120_000):
        h.update(0.0, 297.15)
    assert h.mean_fractions()[0] == f0


def _neurons(n: int, seed: int) -> ThreePhaseNeurons:
    rng = np.random.default_rng(seed)
    af = rng.uniform(4e6, 15e6, n)
    s0 = rng.uniform(30e6, 45e6, n)
    return ThreePhaseNeurons(
        temperature_f_k=rng.uniform(320, 360, n),
        slope_pa_k=af,
        sigma_twinned_pa=s0,
        width_pa=s0 + rng.uniform(100e6, 200e6, n),
        weight=np.sqrt(rng.uniform(0.001, 0.01, n)),
    )


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 10_000), st.floats(-20.0, 20.0))
def test_calibration_keeps_hysteresis_and_moves_pivot_thresholds(seed, offset):
    nz = _neurons(12, seed)
    cal = Calibration(
        offset,
        3.5e6,
        margin_pa=0.0,
        min_reverse_temperature_k=1.0,
        weight_sum=None,
        min_temperature_f_k=0.0,
        width_pa=None,
    )
    out = calibrate(nz, cal)
    np.testing.assert_allclose(out.slope_pa_k, 3.5e6)
    np.testing.assert_allclose(out.width_pa / out.slope_pa_k, nz.width_pa / nz.slope_pa_k)
    fwd = nz.temperature_f_k + (200e6 - nz.sigma_twinned_pa) / nz.slope_pa_k
    fwd_new = out.temperature_f_k + (200e6 - out.sigma_twinned_pa) / out.slope_pa_k
    np.testing.assert_allclose(fwd_new, fwd - offset, atol=1e-9)
    np.testing.assert_allclose(out.weight, nz.weight)


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 10_000))
def test_calibration_margins_and_weight_sum(seed):
    nz = _neurons(12, seed)
    out = calibrate(nz, Calibration(0.0, 3.5e6))
    m = 25e6
    assert np.all(out.sigma_twinned_pa >= m - 1e-6)
    assert np.all(out.width_pa - out.sigma_twinned_pa >= m - 1e-6)
    # stable at 24 C and zero stress: sigma_r <= -m there
    sig_r = (
        out.sigma_twinned_pa
        - out.width_pa
        + out.slope_pa_k * np.maximum(297.15 - out.temperature_f_k, 0.0)
    )
    assert np.all(sig_r <= -m + 1e-3)
    assert float(np.sum(out.weight**2)) == pytest.approx(1.0)
    assert float(out.fixed_austenite_weight) == pytest.approx(0.0)


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 10_000), st.floats(40e6, 120e6), st.floats(290.0, 310.0))
def test_calibration_sets_every_width_and_floors_t_f(seed, width, tf_min):
    out = calibrate(
        _neurons(12, seed), Calibration(5.0, 3.5e6, width_pa=width, min_temperature_f_k=tf_min)
    )
    np.testing.assert_allclose(out.width_pa, max(width, 2 * 25e6))
    assert np.all(out.temperature_f_k >= tf_min)


def test_calibration_rejects_bad_values():
    with pytest.raises(InvalidParameter, match="slope_pa_k"):
        Calibration(0.0, -1.0)
    with pytest.raises(InvalidParameter, match="weight_sum"):
        Calibration(0.0, 3.5e6, weight_sum=1.5)
    with pytest.raises(InvalidParameter, match="width_pa"):
        Calibration(0.0, 3.5e6, width_pa=-1.0)
    with pytest.raises(InvalidParameter, match="min_temperature_f_k"):
        Calibration(0.0, 3.5e6, min_temperature_f_k=float("nan"))
    with pytest.raises(InvalidParameter, match="T_f"):
        calibrate(
            _neurons(3, 0),
            Calibration(1e4, 3.5e6, min_reverse_temperature_k=1.0, min_temperature_f_k=0.0),
        )
