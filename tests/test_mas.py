"""Tests of twin.sma.mas: the Seelecke-Muller-Achenbach model (2.10-2.14, equations.md 1.2)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from twin.errors import InvalidInput, InvalidParameter
from twin.params import SmaParams, TwinParams
from twin.sma.mas import (
    PLATEAU_STRAIN_RATE_PER_S,
    MasMaterial,
    barriers,
    free_energy,
    grain_offsets,
    loop_plateaus,
    measured_plateaus,
    simulate_heated_wire,
    simulate_strain,
    simulate_stress,
    strain_from_stress,
    stress_from_strain,
    transition_rates,
)
from twin.thermal.sleeve import SleeveThermal, tendon_resistance_ohm

MAT = MasMaterial.from_params(SmaParams())
RAW = dataclasses.replace(MAT, plateau_strain_rate_per_s=None)  # wells vanish at sigma_M, sigma_A
C0 = 273.15
# the isothermal loop's plateaus (issue 13: within 0.3 MPa of the thesis' 190 / 225 MPa)
PLATEAU_TOL_PA = 0.3e6
# a stress-driven loop has no plateau: the switch at x = 1/2 is read at a stress that ramps
SWITCH_TOL_PA = 2.5e6


def _strain_loop(temp_c: float, eps_max: float = 0.06):
    t = np.linspace(0.0, 12.0, 241)
    eps = (t, np.interp(t, [0.0, 6.0, 12.0], [0.0, eps_max, 0.0]))
    return simulate_strain(t, eps, C0 + temp_c, MAT)


def test_material_from_params_has_the_thesis_transformation_stresses() -> None:
    assert MAT.sigma_m_pa(C0 + 85) == pytest.approx(190e6)
    assert MAT.sigma_m_pa(C0 + 95) == pytest.approx(225e6)
    assert MAT.sigma_a_pa(C0 + 85) - MAT.sigma_m_pa(C0 + 85) == pytest.approx(60e6)
    assert MAT.sigma_m_pa(C0 + 30.7) == pytest.approx(0.0, abs=0.5e6)  # equations.md 2


@pytest.mark.parametrize("temp_c", [30.0, 85.0, 95.0])
def test_free_energy_is_c1_at_the_break_strains(temp_c: float) -> None:
    tk = C0 + temp_c
    s_m, s_a = MAT.break_stresses_pa(tk)
    e_a = s_a / MAT.youngs_modulus_austenite_pa
    e_m = s_m / MAT.youngs_modulus_martensite_pa + MAT.transformation_strain
    h = 1e-7
    for e0, sigma in ((e_a, s_a), (e_m, s_m)):
        for sign in (1.0, -1.0):  # psi is even: the M- side mirrors the M+ side
            e = sign * e0
            left, mid, right = free_energy(np.array([e - h, e, e + h]), tk, MAT)
            # one-sided slopes equal the stress of the break: no jump in psi (a jump of
            # 1e-3 J/m^3 would shift a slope by 1e4 Pa) and no kink (curvature error ~4e3 Pa)
            assert (mid - left) / h == pytest.approx(sign * sigma, abs=1e4)
            assert (right - mid) / h == pytest.approx(sign * sigma, abs=1e4)


def test_barriers_vanish_exactly_where_the_wells_disappear() -> None:
    tk = C0 + 85.0
    sm, sa = (float(s) for s in MAT.break_stresses_pa(tk))
    d = 1e5
    p_a, a_p, m_a, a_m = barriers(np.array([sa - d, sa + d]), tk, MAT)
    # zero up to rounding (the two parabolas meet at the clipped strain): 1e-6 J/m^3 is a
    # factor exp(-1e-8) on the rate, while the barrier 0.1 MPa inside is ~5 J/m^3
    assert a_p[0] > 1.0 and a_p[1] < 1e-6  # A -> M+ unhindered above s_A
    p_a, a_p, m_a, a_m = barriers(np.array([sm - d, sm + d]), tk, MAT)
    assert p_a[0] < 1e-6 and p_a[1] > 1.0  # M+ -> A unhindered below s_M
    # without the activation offsets the wells vanish at the thesis' stresses themselves
    assert RAW.break_stresses_pa(tk) == (MAT.sigma_m_pa(tk), MAT.sigma_a_pa(tk))
    # symmetry: the M- side at -sigma is the M+ side at +sigma
    s = np.linspace(-400e6, 400e6, 81)
    b_pos, b_neg = barriers(s, tk, MAT), barriers(-s, tk, MAT)
    np.testing.assert_allclose(b_pos[0], b_neg[2])
    np.testing.assert_allclose(b_pos[1], b_neg[3])


@settings(max_examples=60, deadline=None)
@given(
    sigma=st.floats(-3e9, 3e9),
    temp_k=st.floats(290.0, 500.0),
    offset=st.floats(-40e6, 40e6),
)
def test_rates_are_finite_bounded_and_never_overflow(
    sigma: float, temp_k: float, offset: float
) -> None:
    with np.errstate(over="raise", invalid="raise", divide="raise"):
        rates = transition_rates(sigma, temp_k, MAT, offset)
        dgs = barriers(sigma, temp_k, MAT, offset)
    for r, dg in zip(rates, dgs, strict=True):
        assert np.isfinite(r) and 0.0 <= r <= 1.0 / MAT.relaxation_time_s
        assert dg >= 0.0


@pytest.mark.parametrize(("temp_c", "sigma_m"), [(85.0, 190e6), (95.0, 225e6)])
def test_isothermal_strain_loop_has_the_thesis_plateau_stresses(
    temp_c: float, sigma_m: float
) -> None:
    run = _strain_loop(temp_c)
    upper, lower = loop_plateaus(run, 0.02, 0.04)
    assert lower == pytest.approx(sigma_m, abs=PLATEAU_TOL_PA)  # thesis 2.5: 190 / 225 MPa
    assert upper == pytest.approx(sigma_m + 60e6, abs=PLATEAU_TOL_PA)
    assert upper - lower == pytest.approx(60e6, abs=PLATEAU_TOL_PA)  # Delta
    assert measured_plateaus(MAT, C0 + temp_c) == (upper, lower)  # the same loop
    # elastic austenite below the plateau, and all the strain recovered at the end
    early = (run.strain > 0.0) & (run.strain < 0.003) & (run.t_s < 6.0)
    np.testing.assert_allclose(run.stress_pa[early] / run.strain[early], 70e9, rtol=1e-3)
    assert run.x_plus[-1, 0] < 1e-3 and abs(run.stress_pa[-1]) < 1e6
    xa = run.x_austenite
    assert np.all((run.x_plus >= 0) & (run.x_minus >= 0) & (xa >= -1e-9))


@pytest.mark.parametrize("temp_c", [85.0, 95.0])
def test_without_the_activation_offsets_each_branch_switches_a_megapascal_early(
    temp_c: float,
) -> None:
    """The construction whose wells vanish at sigma_M, sigma_A (the model before the
    calibration): 191.1 / 226.1 MPa reverse, 57.8 MPa wide. The 0.3 MPa test above fails it."""
    upper, lower = measured_plateaus(RAW, C0 + temp_c)
    sm = float(MAT.sigma_m_pa(C0 + temp_c))
    assert lower - sm == pytest.approx(1.08e6, abs=0.05e6)
    assert sm + 60e6 - upper == pytest.approx(1.1e6, abs=0.05e6)
    assert abs(lower - sm) > PLATEAU_TOL_PA and abs(upper - lower - 60e6) > PLATEAU_TOL_PA


@pytest.mark.parametrize("temp_c", [30.0, 85.0, 95.0])
def test_activation_offsets_put_the_plateau_rate_at_the_imposed_strain_rate(temp_c: float) -> None:
    """At sigma_M the wire leaves M+ half-transformed as fast as a 0.01 /s unloading asks
    (p_+A / 2 = eps_dot / (eps_T + sigma (1/E_M - 1/E_A))), at sigma_A it leaves A as fast."""
    tk = C0 + temp_c
    rate = MAT.plateau_strain_rate_per_s
    assert rate == PLATEAU_STRAIN_RATE_PER_S == 0.01
    compliance_step = 1 / MAT.youngs_modulus_martensite_pa - 1 / MAT.youngs_modulus_austenite_pa
    for sigma, which in ((float(MAT.sigma_m_pa(tk)), 0), (float(MAT.sigma_a_pa(tk)), 1)):
        p = transition_rates(sigma, tk, MAT)[which]
        want = rate / (MAT.transformation_strain + max(sigma, 0.0) * compliance_step)
        assert float(p) / 2 == pytest.approx(want, rel=1e-6)
    s_m, s_a = MAT.break_stresses_pa(tk)
    assert 0.5e6 < MAT.sigma_m_pa(tk) - s_m < 1.5e6 and 0.5e6 < s_a - MAT.sigma_a_pa(tk) < 1.5e6


def test_plateaus_depend_on_the_loading_rate_only_logarithmically() -> None:
    """A tenth and ten times the calibration rate: each branch moves by ~0.2-0.25 MPa, inwards
    when slower (more time to be thermally activated across a higher barrier)."""
    up0, lo0 = measured_plateaus(MAT, C0 + 85.0)
    up_slow, lo_slow = measured_plateaus(MAT, C0 + 85.0, strain_rate_per_s=0.001)
    up_fast, lo_fast = measured_plateaus(MAT, C0 + 85.0, strain_rate_per_s=0.1)
    assert lo_slow > lo0 > lo_fast and up_slow < up0 < up_fast
    for value, base in ((lo_slow, lo0), (lo_fast, lo0), (up_slow, up0), (up_fast, up0)):
        assert 0.1e6 < abs(value - base) < 0.3e6


def test_a_plateau_rate_the_attempt_rate_cannot_keep_pace_with_is_refused() -> None:
    for bad in (0.0, -0.01, 2.65, float("nan"), float("inf")):
        with pytest.raises(
            InvalidParameter, match="plateau_strain_rate_per_s = .* must be None or"
        ):
            dataclasses.replace(MAT, plateau_strain_rate_per_s=bad)
    assert dataclasses.replace(MAT, plateau_strain_rate_per_s=1.0).plateau_strain_rate_per_s == 1.0


def test_plateaus_rise_at_the_thesis_rate_of_3p5_mpa_per_kelvin() -> None:
    lo85 = loop_plateaus(_strain_loop(85.0), 0.02, 0.04)[1]
    lo95 = loop_plateaus(_strain_loop(95.0), 0.02, 0.04)[1]
    assert (lo95 - lo85) / 10.0 == pytest.approx(3.5e6, rel=0.02)


def test_isothermal_stress_loop_jumps_by_the_transformation_strain() -> None:
    t = np.linspace(0.0, 12.0, 241)
    sig = (t, np.interp(t, [0.0, 6.0, 12.0], [0.0, 320e6, 0.0]))
    run = simulate_stress(t, sig, C0 + 85.0, MAT)
    xp, half = run.x_plus[:, 0], 120
    s_up = np.interp(0.5, xp[: half + 1], run.stress_pa[: half + 1])
    s_dn = np.interp(0.5, xp[half:][::-1], run.stress_pa[half:][::-1])
    assert s_up == pytest.approx(250e6, abs=SWITCH_TOL_PA)
    assert s_dn == pytest.approx(190e6, abs=SWITCH_TOL_PA)
    top = run.strain[half]
    assert top == pytest.approx(320e6 / 30e9 + 0.053, rel=1e-4)  # all M+ at the top


def test_heating_under_load_recovers_where_sigma_m_reaches_the_load() -> None:
    load = 150e6
    t = np.linspace(0.0, 200.0, 401)
    temps = np.interp(t, [0.0, 10.0, 100.0, 190.0, 200.0], [297.15, 297.15, 368.15, 297.15, 297.15])
    run = simulate_stress(t, load, (t, temps), MAT, x0=(0.9, 0.1))
    xp = run.x_plus[:, 0]
    assert xp[10] > 0.999  # the load detwins the 90/10 martensite into M+ at room temperature
    peak = int(np.argmax(temps))
    t_heat = np.interp(0.5, 1.0 - xp[: peak + 1], temps[: peak + 1])
    t_cool = np.interp(0.5, xp[peak:], temps[peak:])
    slope = MAT.stress_slope_pa_k
    want_heat = MAT.reference_temperature_k + (load - MAT.sigma_m_ref_pa) / slope  # 73.6 C
    want_cool = want_heat - MAT.hysteresis_width_pa / slope  # 56.4 C
    assert t_heat == pytest.approx(want_heat, abs=1.0)
    assert t_cool == pytest.approx(want_cool, abs=1.0)
    # strain recovered on heating and taken up again on cooling
    assert run.strain[peak] == pytest.approx(load / 70e9, rel=1e-3)
    assert run.strain[-1] == pytest.approx(load / 30e9 + 0.053, rel=1e-3)


def test_polycrystal_spreads_the_transformation_over_the_grain_stresses() -> None:
    t = np.linspace(0.0, 12.0, 121)
    sig = (t, np.interp(t, [0.0, 6.0, 12.0], [0.0, 320e6, 0.0]))
    offsets = grain_offsets(21, 40e6)
    poly = simulate_stress(t, sig, C0 + 85.0, MAT, offsets_pa=offsets)
    single = simulate_stress(t, sig, C0 + 85.0, MAT)
    k = int(np.argmin(np.abs(poly.stress_pa[:61] - 230e6)))  # 20 MPa below sigma_A, loading
    frac = poly.x_plus[k].mean()
    assert 0.2 < frac < 0.5  # 5 to 9 of the 21 grains (sigma_A - 40 ... - 20 MPa) switched
    assert single.x_plus[k, 0] < 1e-3
    assert poly.x_plus.shape == (121, 21)
    # one grain without offset is the single crystal
    one = simulate_stress(t, sig, C0 + 85.0, MAT, offsets_pa=[0.0])
    np.testing.assert_allclose(one.strain, single.strain)


def test_constitutive_law_round_trips() -> None:
    xp, xm = np.array([0.0, 0.3, 0.9]), np.array([0.0, 0.1, 0.1])
    s = np.array([100e6, -50e6, 200e6])
    eps = strain_from_stress(s, xp, xm, MAT)
    np.testing.assert_allclose(stress_from_strain(eps, xp, xm, MAT), s)
    assert eps[2] == pytest.approx(200e6 / 30e9 + 0.053 * 0.8)  # (2.14), all martensite


def test_bad_inputs_are_rejected() -> None:
    t = np.linspace(0.0, 1.0, 5)
    with pytest.raises(InvalidInput, match=r"temperature = 250.0 K.*above"):
        simulate_stress(t, 0.0, 250.0, MAT)
    with pytest.raises(InvalidInput, match="initial phase fractions"):
        simulate_stress(t, 0.0, 300.0, MAT, x0=(0.8, 0.5))
    with pytest.raises(InvalidInput, match="increasing"):
        simulate_strain(t[::-1], 0.0, 300.0, MAT)
    with pytest.raises(InvalidInput, match="strain"):
        simulate_strain(t, float("nan"), 300.0, MAT)


def _recovery_time_s(run) -> float:
    """63 % time of the strain recovery of a heated wire (from the start of heating)."""
    eps = run.strain
    frac = (eps[0] - eps) / (eps[0] - eps[-1])
    return float(np.interp(1 - np.exp(-1), frac, run.t_s))


def test_heated_bare_wire_recovers_its_strain_and_latent_heat_slows_it() -> None:
    params = TwinParams()
    load = 0.2 * 9.81 / params.tendon.area_m2  # Fig 2.16: 200 g on the wire, 155 MPa
    t = np.linspace(0.0, 10.0, 201)
    bare = SleeveThermal(params, n_tendons=1, bare_wire=True, convection_w_m2k=110.0)
    run = simulate_heated_wire(t, 0.25, load, bare, MAT)
    assert run.x_austenite[-1, 0] > 0.999  # fully recovered
    assert run.strain[0] - run.strain[-1] == pytest.approx(
        MAT.transformation_strain + load / 30e9 - load / 70e9, rel=1e-3
    )
    # the wire crosses sigma_M(T) = load at 75 C while it transforms
    k = int(np.argmin(np.abs(run.x_plus[:, 0] - 0.5)))
    want = MAT.reference_temperature_k + (load - MAT.sigma_m_ref_pa) / MAT.stress_slope_pa_k
    assert run.temperature_k[k] == pytest.approx(want, abs=1.5)
    # M -> A absorbs heat (+H dx/dt with dx/dt < 0): without latent heat it recovers sooner
    no_latent = params.replace(sma={"latent_heat_j_m3": 0.0})
    bare0 = SleeveThermal(no_latent, n_tendons=1, bare_wire=True, convection_w_m2k=110.0)
    run0 = simulate_heated_wire(t, 0.25, load, bare0, MAT)
    assert _recovery_time_s(run0) < _recovery_time_s(run) - 0.1


def test_sleeved_wire_at_0p25_a_stays_below_the_recovery_temperature() -> None:
    params = TwinParams()
    load = 0.2 * 9.81 / params.tendon.area_m2
    t = np.linspace(0.0, 60.0, 61)
    sleeve = SleeveThermal(params, n_tendons=1)
    run = simulate_heated_wire(t, 0.25, load, sleeve, MAT)
    r_m = float(tendon_resistance_ohm(params, 1.0, 0.0))
    steady = sleeve.ambient_temperature_k + 0.25**2 * r_m * sleeve.steady_gain_k_w  # 340 K
    want = MAT.reference_temperature_k + (load - MAT.sigma_m_ref_pa) / MAT.stress_slope_pa_k
    assert steady < want
    assert run.temperature_k[-1] == pytest.approx(steady, abs=1.0)
    assert run.x_plus[-1, 0] > 0.999  # no recovery at all


@settings(max_examples=12, deadline=None)
@given(
    sigma=st.floats(-400e6, 400e6),
    temp_c=st.floats(20.0, 120.0),
    xp0=st.floats(0.0, 1.0),
    share=st.floats(0.0, 1.0),
)
def test_phase_fractions_stay_in_the_simplex(
    sigma: float, temp_c: float, xp0: float, share: float
) -> None:
    t = np.linspace(0.0, 0.5, 11)
    x0 = (xp0, (1.0 - xp0) * share)
    run = simulate_stress(t, sigma, C0 + temp_c, MAT, x0=x0)
    xa = run.x_austenite
    assert np.all(run.x_plus >= 0) and np.all(run.x_minus >= 0)
    assert np.all(xa >= -1e-6) and np.all(xa <= 1.0 + 1e-12)
