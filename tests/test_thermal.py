"""Tests of twin.thermal: the identified model (2.22) and the physical sleeve model (2.15-2.21)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import quad

from twin.errors import InvalidInput
from twin.params import TwinParams
from twin.thermal import (
    SleeveThermal,
    TwoLagThermal,
    duty_for_rise,
    rise_time_63_s,
    tendon_resistance_ohm,
)

P = TwinParams()
TH = P.thermal
AMB = TH.ambient_temperature_k


def _analytic_step(j: float, t: np.ndarray) -> np.ndarray:
    """Inverse Laplace transform of (2.22) for a step j, written from the thesis' numbers."""
    return j * (518.0 * (1 - np.exp(-t / 3.0)) + 222.0 * (1 - np.exp(-t / 20.0)))


# ---------------------------------------------------------------------------- identified model


def test_full_duty_settles_at_plus_78_k_on_every_tendon() -> None:
    th = TwoLagThermal(TH)
    for _ in range(3000):  # 300 s at the control period of the rig, 0.1 s
        th.step_duty(1.0, 0.1)
    np.testing.assert_allclose(th.temperature_k - AMB, 78.0, atol=1e-4)


def test_partial_duty_settles_proportionally_and_duty_for_rise_inverts_it() -> None:
    th = TwoLagThermal(TH)
    rise = np.array([10.0, 30.0, 50.0, 70.0])
    th.step_duty(duty_for_rise(rise, TH), 1e4)
    np.testing.assert_allclose(th.rise_k, rise, rtol=1e-10)


@settings(max_examples=40, deadline=None)
@given(
    dt=st.floats(1e-4, 40.0),
    n=st.integers(1, 50),
    i=st.floats(0.0, 0.32),
)
def test_zoh_stepping_equals_the_analytic_step_response_at_any_dt(
    dt: float, n: int, i: float
) -> None:
    th = TwoLagThermal(TH)
    got = np.array([th.step_current(i, dt)[2] for _ in range(n)]) - AMB
    want = _analytic_step(i * i, dt * np.arange(1, n + 1))
    np.testing.assert_allclose(got, want, rtol=1e-11, atol=1e-11)


@settings(max_examples=30, deadline=None)
@given(
    dt=st.floats(1e-3, 10.0),
    j=st.lists(st.floats(0.0, 0.1), min_size=4, max_size=4),
)
def test_two_half_steps_equal_one_full_step(dt: float, j: list[float]) -> None:
    a, b = TwoLagThermal(TH), TwoLagThermal(TH)
    a.set_state([[5.0, 2.0], [0.0, 0.0], [30.0, 10.0], [1.0, 40.0]])
    b.set_state(a.get_state())
    a.step(j, dt)
    b.step(j, dt / 2)
    b.step(j, dt / 2)
    np.testing.assert_allclose(a.modes, b.modes, rtol=1e-12, atol=1e-12)


def test_pulses_of_0p30_a_at_0p1_hz_peak_near_350_k_by_the_sixth_cycle() -> None:
    th = TwoLagThermal(TH)
    peaks = []
    for _ in range(6):
        for _ in range(50):  # 5 s on at 0.30 A, in 0.1 s steps
            th.step_current(0.30, 0.1)
        peaks.append(th.temperature_k[0])
        th.step_current(0.0, 5.0)
    assert np.all(np.diff(peaks) > 0), peaks  # climbing from 297 K
    assert 340.0 <= peaks[5] <= 360.0, peaks
    # the analytic value of the sixth peak (superposition of steps), not a hard-coded number
    t6 = 55.0
    edges = [10.0 * k for k in range(6)]
    want = AMB + sum(
        _analytic_step(0.09, np.array([t6 - e]))[0]
        - (_analytic_step(0.09, np.array([t6 - e - 5.0]))[0] if t6 - e - 5.0 > 0 else 0.0)
        for e in edges
    )
    assert peaks[5] == pytest.approx(want, rel=1e-10)


def test_free_response_is_what_stepping_with_no_current_gives() -> None:
    th = TwoLagThermal(TH)
    th.step_current([0.3, 0.2, 0.1, 0.0], 7.0)
    times = np.array([0.0, 0.5, 3.0, 12.0, 60.0])
    predicted = th.free_response(times)
    assert predicted.shape == (5, 4)
    np.testing.assert_allclose(predicted[0], th.temperature_k)
    before = th.get_state()
    np.testing.assert_array_equal(th.modes, before)  # free_response does not move the state
    t_prev = 0.0
    for k, t in enumerate(times):
        th.step(0.0, t - t_prev)
        t_prev = t
        np.testing.assert_allclose(th.temperature_k, predicted[k], rtol=1e-12)


def test_reset_to_a_temperature_is_a_steady_state() -> None:
    th = TwoLagThermal(TH)
    th.reset([320.0, 300.0, 350.0, AMB])
    rise = th.rise_k.copy()
    th.step(rise / th.steady_gain_k_a2, 100.0)
    np.testing.assert_allclose(th.rise_k, rise, rtol=1e-12)
    th.reset()
    np.testing.assert_array_equal(th.temperature_k, AMB)


def test_copy_is_independent_of_the_original() -> None:
    th = TwoLagThermal(TH)
    th.step_duty(0.5, 2.0)
    twin = th.copy()
    twin.step_duty(1.0, 10.0)
    assert np.all(twin.temperature_k > th.temperature_k)
    th.modes = twin.modes
    np.testing.assert_array_equal(th.temperature_k, twin.temperature_k)


@pytest.mark.parametrize(
    ("duty", "match"),
    [
        ([0.0, 1.2, 0.0, 0.0], r"xz-.*1\.2.*\[0, 1\]"),
        ([0.0, 0.0, math.nan, 0.0], r"yz\+.*nan"),
        ([0.0, 0.0, 0.0, -0.1], r"yz-.*-0\.1"),
        ([0.5, 0.5], r"4 values"),
    ],
)
def test_bad_duty_is_rejected_naming_tendon_and_value(duty: list[float], match: str) -> None:
    th = TwoLagThermal(TH)
    with pytest.raises(InvalidInput, match=match):
        th.step_duty(duty, 0.02)
    np.testing.assert_array_equal(th.modes, 0.0)  # nothing applied


def test_bad_current_and_time_step_are_rejected() -> None:
    th = TwoLagThermal(TH)
    with pytest.raises(InvalidInput, match=r"xz\+.*0\.5 A"):
        th.step_current([0.5, 0.0, 0.0, 0.0], 0.02)
    with pytest.raises(InvalidInput, match=r"current.*yz-.*inf"):
        th.step_current([0.0, 0.0, 0.0, math.inf], 0.02)
    with pytest.raises(InvalidInput, match="dt_s"):
        th.step_current(0.1, -1.0)
    with pytest.raises(InvalidInput, match=r"shape \(4, 2\)"):
        th.set_state(np.zeros((4, 3)))


# ---------------------------------------------------------------------------- physical model


def test_resistance_follows_the_phase_fractions() -> None:
    area = math.pi * (0.127e-3) ** 2 / 4
    r_a = 8.492e-7 * 0.132 / area
    r_m = 6.997e-7 * 0.132 / area
    assert tendon_resistance_ohm(P) == pytest.approx(r_a)  # 8.85 ohm
    assert tendon_resistance_ohm(P, 0.9, 0.1) == pytest.approx(r_m)  # 7.29 ohm
    assert tendon_resistance_ohm(P, 0.25, 0.25) == pytest.approx(0.5 * (r_a + r_m))


def test_sleeve_steady_gain_is_conduction_and_convection_in_series() -> None:
    sl = P.sleeve
    ri, ro, length = sl.inner_radius_m, sl.outer_radius_m, P.tube.length_m
    r_cond = math.log(ro / ri) / (2 * math.pi * sl.conductivity_w_mk * length)
    r_conv = 1 / (sl.convection_w_m2k * 2 * math.pi * ro * length)
    model = SleeveThermal(P)
    assert model.steady_gain_k_w == pytest.approx(r_cond + r_conv, rel=1e-12)
    assert model.steady_gain_k_w == pytest.approx(95.0, abs=1.0)  # equations.md 2
    # the identified model's gain in K/W (austenite, 8.85 ohm) is within 15 % of it (84 K/W)
    ident = TwoLagThermal(TH).steady_gain_k_a2 / float(tendon_resistance_ohm(P))
    assert ident == pytest.approx(model.steady_gain_k_w, rel=0.15)


def test_sleeve_time_constants_vs_the_identified_model() -> None:
    model = SleeveThermal(P)
    t = np.linspace(0.0, 120.0, 24001)
    t63_sleeve = rise_time_63_s(t, model.step_response_k(1.0, t), model.steady_gain_k_w)
    t63_ident = rise_time_63_s(t, _analytic_step(1.0, t), 740.0)
    slow, fast = model.time_constants_s
    # total heat capacity through the convective resistance bounds the slow mode from above
    upper = (model.wire_capacity_j_k + model.sleeve_capacity_j_k) * model.steady_gain_k_w
    assert 0.8 * upper < slow < upper
    assert fast < 0.1  # the thin sleeve equilibrates with the wire within a tenth of a second
    assert t63_sleeve == pytest.approx(7.2, abs=0.3)  # equations.md 2
    # the identified model's own 63 % time: 518 (1 - e^(-t/3)) + 222 (1 - e^(-t/20)) = 0.632 * 740
    rest = 518 * (1 - math.exp(-t63_ident / 3)) + 222 * (1 - math.exp(-t63_ident / 20))
    assert rest == pytest.approx((1 - math.exp(-1)) * 740, rel=1e-6)
    assert t63_ident == pytest.approx(4.96, abs=0.01)
    assert 1.0 < t63_sleeve / t63_ident < 2.0


def test_bare_wire_heats_with_rho_c_r_over_2h_and_much_faster_than_sleeved() -> None:
    bare = SleeveThermal(P, bare_wire=True)
    r_w = P.tendon.diameter_m / 2
    tau = P.sma.density_kg_m3 * P.sma.specific_heat_j_kgk * r_w / (2 * P.sleeve.convection_w_m2k)
    assert bare.time_constants_s[0] == pytest.approx(tau, rel=1e-12)  # 2.29 s
    t = np.linspace(0.0, 60.0, 12001)
    t63_bare = rise_time_63_s(t, bare.step_response_k(1.0, t))
    t63_sleeve = rise_time_63_s(t, SleeveThermal(P).step_response_k(1.0, t))
    assert t63_bare == pytest.approx(tau, rel=1e-3)
    assert t63_sleeve / t63_bare > 2.5
    faster = SleeveThermal(P, bare_wire=True, convection_w_m2k=4 * P.sleeve.convection_w_m2k)
    assert faster.time_constants_s[0] == pytest.approx(tau / 4, rel=1e-12)


@pytest.mark.parametrize("bare", [False, True])
def test_exact_step_agrees_with_solve_ivp(bare: bool) -> None:
    a = SleeveThermal(P, bare_wire=bare)
    b = SleeveThermal(P, bare_wire=bare)
    currents = [0.3, 0.2, 0.1, 0.0]
    for _ in range(7):
        a.step_current(currents, 1.5)
    run = b.simulate(np.linspace(0.0, 10.5, 8), lambda t: np.array(currents))
    np.testing.assert_allclose(a.temperature_k, run.temperature_k[-1], rtol=1e-9)
    np.testing.assert_allclose(a.get_state(), b.get_state(), rtol=1e-8, atol=1e-9)


def _stored_in_profile(model: SleeveThermal, ts: float, to: float) -> float:
    """Heat [J] above ambient of wire + log-profile sleeve, by quadrature over the radius."""
    sl = P.sleeve
    ri, ro, length = sl.inner_radius_m, sl.outer_radius_m, P.tube.length_m
    lam = math.log(ro / ri)

    def g(r: float) -> float:
        return (to + (ts - to) * math.log(ro / r) / lam) * 2 * math.pi * r * length

    rho_c = sl.density_kg_m3 * sl.specific_heat_j_kgk
    sleeve = rho_c * quad(g, ri, ro, epsabs=0, epsrel=1e-13)[0]
    return model.wire_capacity_j_k * ts + sleeve


def _martensite(t: float) -> float:
    """Martensite 1 -> austenite around t = 15 s -> 60 % martensite again around t = 45 s."""
    return 0.5 * (1 - math.tanh((t - 15.0) / 3.0)) + 0.3 * (1 + math.tanh((t - 45.0) / 3.0))


def _rate(t: float) -> float:
    s1, s2 = math.tanh((t - 15.0) / 3.0), math.tanh((t - 45.0) / 3.0)
    return -0.5 / 3.0 * (1 - s1**2) + 0.3 / 3.0 * (1 - s2**2)


def test_energy_balances_with_joule_latent_and_ambient_losses() -> None:
    model = SleeveThermal(P, n_tendons=1)

    def current(t: float) -> np.ndarray:
        return np.array([0.3 * math.sin(math.pi * t / 20.0) ** 2])

    def phases(t: float) -> tuple[float, float, float, float]:
        return 0.9 * _martensite(t), 0.1 * _martensite(t), 0.9 * _rate(t), 0.1 * _rate(t)

    run = model.simulate(np.linspace(0.0, 60.0, 7), current, phases)
    ts = run.temperature_k[-1, 0] - AMB
    to = run.surface_temperature_k[-1, 0] - AMB
    stored = _stored_in_profile(model, ts, to)
    assert run.stored_j[-1, 0] == pytest.approx(stored, rel=1e-10)
    volume = P.tendon.area_m2 * P.tube.length_m
    latent = P.sma.latent_heat_j_m3 * volume * (_martensite(60.0) - _martensite(0.0))
    assert run.latent_j[-1, 0] == pytest.approx(latent, rel=1e-6)  # -0.1 J: net austenite
    residual = run.joule_j[-1, 0] + run.latent_j[-1, 0] - stored - run.ambient_j[-1, 0]
    assert abs(residual) < 1e-6 * run.joule_j[-1, 0]
    np.testing.assert_allclose(run.energy_residual_j, 0.0, atol=1e-6 * run.joule_j[-1, 0])


def test_latent_heat_warms_the_wire_while_martensite_forms() -> None:
    hot = SleeveThermal(P)
    plain = SleeveThermal(P)
    hot.step(0.05, 1.0, x_plus=0.5, martensite_rate_1_s=0.2)
    plain.step(0.05, 1.0, x_plus=0.5)
    assert np.all(hot.temperature_k > plain.temperature_k)
    heat = P.sma.latent_heat_j_m3 * P.tendon.area_m2 * P.tube.length_m * 0.2
    np.testing.assert_allclose(hot.heat_input_w(0.0, martensite_rate_1_s=0.2), heat)


def test_sleeve_model_rejects_bad_inputs() -> None:
    model = SleeveThermal(P)
    with pytest.raises(InvalidInput, match=r"yz\+.*nan"):
        model.step_duty([0.0, 0.0, math.nan, 0.0], 0.1)
    with pytest.raises(InvalidInput, match="convection"):
        SleeveThermal(P, convection_w_m2k=-1.0)
