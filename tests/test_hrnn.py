"""Tests of twin.sma.hrnn: the two- and three-phase HRNN (thesis 3.3-3.26)."""

from __future__ import annotations

import json
import warnings
import zipfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from twin.errors import DataFileError, InvalidInput, InvalidParameter
from twin.params import TwinParams
from twin.sma.hrnn import (
    HRNN_SCHEMA_VERSION,
    UPDATE_RULES,
    ThreePhaseHRNN,
    ThreePhaseNeurons,
    TwoPhaseHRNN,
    load_hrnn,
    save_hrnn,
)

C0 = 273.15
FAST = settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def random_neurons(seed: int, n: int = 30, batch: tuple[int, ...] = ()) -> ThreePhaseNeurons:
    """Neurons drawn from the section 3.8.3 ranges (T_f in 20-45 C)."""
    rng = np.random.default_rng(seed)
    shape = batch + (n,)
    return ThreePhaseNeurons(
        temperature_f_k=C0 + rng.uniform(20.0, 45.0, shape),
        slope_pa_k=rng.uniform(3e6, 2e7, shape),
        sigma_twinned_pa=rng.uniform(2e7, 5e7, shape),
        width_pa=rng.uniform(5e7, 3e8, shape),
        weight=rng.uniform(0.1, 1.0, shape) / np.sqrt(n),
    )


# ------------------------------------------------------------------------------------------
# three-phase fractions and bounds
# ------------------------------------------------------------------------------------------

stress_seq = st.lists(st.floats(-1e10, 1e10), min_size=1, max_size=40)
temp_seq = st.lists(st.floats(1.0, 2000.0), min_size=1, max_size=40)


@FAST
@given(
    seed=st.integers(0, 10_000),
    stresses=stress_seq,
    temps=temp_seq,
    rep=st.sampled_from(["series", "parallel"]),
)
def test_phase_fractions_stay_in_unit_interval_and_sum_to_one(seed, stresses, temps, rep):
    h = ThreePhaseHRNN(random_neurons(seed, batch=(2,)), rep)
    h.reset(300.0)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for s, t in zip(stresses, temps, strict=False):
            h.update(np.array([s, -s]), np.array([t, 0.5 * t]))
            x_m, x_a, x_t = h.fractions()
            for x in (x_m, x_a, x_t):
                assert np.all(x >= 0.0) and np.all(x <= 1.0)
            np.testing.assert_allclose(x_m + x_a + x_t, 1.0, atol=1e-12)
            m, a, tw = h.mean_fractions()
            np.testing.assert_allclose(m + a + tw, 1.0, atol=1e-12)


@FAST
@given(
    seed=st.integers(0, 10_000),
    stresses=stress_seq,
    temps=temp_seq,
    probe=st.floats(-1e9, 1e9),
    probe_strain=st.floats(-0.2, 0.2),
)
def test_outputs_are_bounded_for_bounded_inputs(seed, stresses, temps, probe, probe_strain):
    nz = random_neurons(seed)
    w2 = float(np.sum(nz.weight**2))
    for rep in ("series", "parallel"):
        h = ThreePhaseHRNN(nz, rep)  # type: ignore[arg-type]
        h.reset(310.0)
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            for s, t in zip(stresses, temps, strict=False):
                h.update(s, t)
                eps = h.strain(probe)
                sig = h.stress(probe_strain)
                assert np.isfinite(eps) and np.isfinite(sig)
                # (3.19): |eps_i| <= |sigma| / E_M + eps_T for every neuron
                bound = w2 * (abs(probe) / nz.e_martensite_pa + nz.transformation_strain)
                assert abs(eps) <= bound * (1 + 1e-12)
                # (3.25): |sigma_i| <= E_A (|eps| + eps_T)
                assert abs(sig) <= w2 * nz.e_austenite_pa * (
                    abs(probe_strain) + nz.transformation_strain
                ) * (1 + 1e-12)


def test_non_finite_input_is_refused():
    h = ThreePhaseHRNN(ThreePhaseNeurons.equivalent())
    with pytest.raises(InvalidInput, match="temperature_k"):
        h.update(0.0, float("nan"))
    with pytest.raises(InvalidInput, match="stress_pa"):
        h.update(float("inf"), 300.0)
    with pytest.raises(InvalidInput, match="shape"):
        h.update(np.zeros(3), 300.0)


def test_invalid_neuron_parameters_name_the_field():
    good = ThreePhaseNeurons.equivalent().to_arrays()
    with pytest.raises(InvalidParameter, match="width_pa"):
        ThreePhaseNeurons(**{**good, "width_pa": np.array([-1.0])})
    with pytest.raises(InvalidParameter, match="slope_pa_k: shape"):
        ThreePhaseNeurons(**{**good, "slope_pa_k": np.array([1.0, 2.0])})
    with pytest.raises(InvalidParameter, match="chi_m_per_pa"):
        ThreePhaseNeurons(**{**good, "chi_m_per_pa": 0.0})


# ------------------------------------------------------------------------------------------
# the Table 2.1 equivalent neuron
# ------------------------------------------------------------------------------------------


def _switch_stresses(h: ThreePhaseHRNN, t_k: float, step_pa: float = 1e6) -> tuple[float, float]:
    """Stress at which f_M+ crosses 1/2 on isothermal loading from austenite, then unloading.

    With steps of 1 / chi_m the accumulated switching probability sum S reaches ln 2 right at the
    threshold (continuum estimate ln(1 + e^z) = ln 2 chi_m step gives z = 0)."""
    h.reset(t_k, state="austenite")
    h.update(0.0, t_k)
    s = 0.0
    while h.f_m[0] < 0.5:
        s += step_pa
        h.update(s, t_k)
    up = s
    while h.f_m[0] > 0.5:
        s -= step_pa
        h.update(s, t_k)
    return up, s


@settings(max_examples=25, deadline=None)
@given(t_c=st.floats(28.0, 95.0))
def test_equivalent_neuron_reproduces_table_2_1_transformation_stresses(t_c):
    sma = TwinParams().sma
    sigma_m = sma.sigma_m_at_85c_pa + sma.stress_slope_pa_k * (t_c - 85.0)  # sigma_M(T), (2.13)
    sigma_a = sigma_m + sma.hysteresis_width_pa
    h = ThreePhaseHRNN(ThreePhaseNeurons.equivalent(temperature_f_k=C0 + 25.0))
    up, down = _switch_stresses(h, C0 + t_c)
    assert up == pytest.approx(sigma_a, abs=3e6)
    assert down == pytest.approx(sigma_m, abs=3e6)


def test_detwinned_martensite_below_t_f_keeps_its_strain_at_zero_stress():
    # sigma_M+/- = 40 MPa < Delta sigma = 60 MPa: detwinning is irreversible at low T (eq.md 1.5)
    h = ThreePhaseHRNN(ThreePhaseNeurons.equivalent())
    h.reset(C0 + 20.0, state="detwinned")
    for _ in range(1000):
        h.update(0.0, C0 + 20.0)
    assert h.f_m[0] > 0.999
    h.reset(C0 + 20.0, state="twinned")
    s = 0.0
    while h.f_m[0] < 0.5:
        s += 0.5e6
        h.update(s, C0 + 20.0)
    assert s == pytest.approx(40e6, abs=3e6)  # detwinning at sigma_M+/-


# ------------------------------------------------------------------------------------------
# no chatter on slow temperature ramps
# ------------------------------------------------------------------------------------------


def _reverse_sigmoid(nz: ThreePhaseNeurons, stress_pa: float, t_k: float, f_a: np.ndarray):
    """S_r = S(chi_m (sigma - sigma_r)), sigma_r = sigma_M+/- + a_f (T - T_f) f_A(k-1) - Delta
    sigma (3.12, 3.17, 3.18 with 3.20-3.22): the share of f_M+ a neuron keeps in one update."""
    sigma_r = nz.sigma_twinned_pa + nz.slope_pa_k * (t_k - nz.temperature_f_k) * f_a - nz.width_pa
    return 0.5 * (1.0 + np.tanh(0.5 * nz.chi_m_per_pa * (stress_pa - sigma_r)))


@settings(max_examples=15, deadline=None)
@given(
    seed=st.integers(0, 10_000),
    stress=st.floats(0.0, 3e8),
    rule=st.sampled_from(["thesis", "rate_independent"]),
)
@example(seed=67, stress=0.0, rule="thesis")  # found by hypothesis: a trace of M+ at zero stress
@example(seed=228, stress=0.0, rule="thesis")  # found by hypothesis: 39 % M+ left at the peak
def test_slow_temperature_ramp_gives_monotone_strain_on_each_branch(seed, stress, rule):
    nz = random_neurons(seed, n=40).replace(update_rule=rule)
    h = ThreePhaseHRNN(nz)
    h.reset(C0 + 20.0, stress, state="detwinned")
    heat = np.arange(C0 + 20.0, C0 + 110.0, 0.1)
    strains = []
    kept = np.ones(40)  # product over cooling of the share of f_M+ each neuron keeps
    for i, t in enumerate(np.concatenate([heat, heat[::-1]])):
        if i == heat.size:
            f_m_peak = h.f_m.copy()
        if i >= heat.size:
            s_r = _reverse_sigmoid(nz, stress, t, h.f_a)
            kept = kept * s_r if rule == "thesis" else np.minimum(kept, s_r)
        h.update(stress, t)
        strains.append(float(h.strain(stress)))
    e = np.array(strains)
    for name, d in (("heating", np.diff(e[: heat.size])), ("cooling", np.diff(e[heat.size :]))):
        signs = np.sign(d[np.abs(d) > 1e-10])
        # A neuron near its threshold may still relax in the heating direction just after the
        # reversal (a monotone transient); chatter would alternate the sign of the steps.
        changes = int(np.count_nonzero(signs[1:] != signs[:-1]))
        assert changes <= 1, f"{name} branch changes direction {changes} times"
    assert e[heat.size - 1] < e[0]  # heating recovers strain
    # Cooling gives back no less than heating left, except the M+ a neuron whose reverse sigmoid
    # was not yet saturated still converts: the thesis rule (3.12) keeps f_M+ S_r per update (a
    # relay only as chi_m -> inf; heating that stops near a neuron's reverse threshold leaves it
    # draining on the way down), the rate-independent one keeps min(f_M+, S_r). A neuron whose
    # S_r stayed at 1 must lose nothing.
    w2 = nz.weight**2
    if rule == "thesis":
        allowed = np.sum(w2 * nz.transformation_strain * f_m_peak * (1.0 - kept))
    else:
        allowed = np.sum(w2 * nz.transformation_strain * np.maximum(f_m_peak - kept, 0.0))
    assert e[heat.size - 1] - e[-1] <= allowed * (1.0 + 1e-9) + 1e-12


# ------------------------------------------------------------------------------------------
# series vs parallel
# ------------------------------------------------------------------------------------------


@FAST
@given(
    seed=st.integers(0, 10_000),
    stresses=st.lists(st.floats(0, 4e8), min_size=1, max_size=20),
    temps=st.lists(st.floats(280.0, 380.0), min_size=1, max_size=20),
    probe=st.floats(0, 4e8),
)
def test_parallel_output_inverts_series_output_for_one_neuron(seed, stresses, temps, probe):
    nz = random_neurons(seed, n=1).replace(weight=np.ones(1))
    h = ThreePhaseHRNN(nz, "parallel")
    h.reset(300.0)
    for s, t in zip(stresses, temps, strict=False):
        h.update(s, t)
    eps = h.strain(probe)
    assert float(h.stress(eps)) == pytest.approx(probe, rel=1e-9, abs=1e-3)


@FAST
@given(
    seed=st.integers(0, 10_000),
    stresses=st.lists(st.floats(0, 4e8), min_size=1, max_size=20),
    temps=st.lists(st.floats(280.0, 380.0), min_size=1, max_size=20),
    probe=st.floats(0, 4e8),
    probe_strain=st.floats(-0.01, 0.08),
)
def test_outputs_match_per_neuron_formulas(seed, stresses, temps, probe, probe_strain):
    nz = random_neurons(seed, n=12).replace(fixed_detwinned_weight=0.3, fixed_austenite_weight=0.2)
    h = ThreePhaseHRNN(nz)
    h.reset(300.0)
    for s, t in zip(stresses, temps, strict=False):
        h.update(s, t)
    x_m, x_a, x_t = h.fractions()
    ea, em, et, w2 = nz.e_austenite_pa, nz.e_martensite_pa, nz.transformation_strain, nz.weight**2
    eps_i = (probe / em + et) * x_m + probe / ea * x_a + probe / em * x_t  # (3.19)
    eps = np.sum(w2 * eps_i) + 0.09 * (probe / em + et) + 0.04 * probe / ea
    assert float(h.strain(probe)) == pytest.approx(eps, rel=1e-12)
    c, x = h.linearisation()
    assert float(c * probe + x) == pytest.approx(eps, rel=1e-12)
    e_eff = 1.0 / (x_m / em + x_a / ea + x_t / em)  # (3.25)
    sig = np.sum(w2 * e_eff * (probe_strain - et * x_m)) + 0.09 * em * (probe_strain - et)
    sig += 0.04 * ea * probe_strain
    assert float(h.stress(probe_strain)) == pytest.approx(sig, rel=1e-9, abs=1e-3)


@pytest.mark.parametrize("t_c", [45.0, 70.0, 90.0])
def test_series_and_parallel_give_the_same_plateaus_for_one_neuron(t_c):
    """Stress-controlled series and strain-controlled parallel loops of the equivalent neuron
    transform at the same stresses sigma_A(T) (loading) and sigma_M(T) (unloading)."""
    nz = ThreePhaseNeurons.equivalent()
    t = C0 + t_c
    sigma_m = 190e6 + 3.5e6 * (t_c - 85.0)
    parallel = ThreePhaseHRNN(nz, "parallel")
    parallel.reset(t, state="austenite")
    strains = np.concatenate([np.linspace(0, 0.07, 3000), np.linspace(0.07, 0.0, 3000)])
    sig = []
    for e in strains:
        parallel.update(None, t)  # sigma_i(k-1), (3.24)
        sig.append(float(parallel.stress(e)))
    sig_a = np.array(sig)
    load = (strains > 0.015) & (strains < 0.045)
    load_up, load_down = load.copy(), load.copy()
    load_up[3000:] = False
    load_down[:3000] = False
    # Discrete-time plateau: each step must transform r = d eps / eps_T, which happens where
    # S(chi_m (sigma - sigma_f)) = r / (1 - f), i.e. logit(2 r) / chi_m from sigma_f at f = 1/2.
    r = (strains[1] - strains[0]) / nz.transformation_strain
    shift = np.log(2 * r / (1 - 2 * r)) / nz.chi_m_per_pa
    assert np.median(sig_a[load_up]) == pytest.approx(sigma_m + 60e6 + shift, abs=1.5e6)
    assert np.median(sig_a[load_down]) == pytest.approx(sigma_m - shift, abs=1.5e6)
    series = ThreePhaseHRNN(nz, "series")
    up, down = _switch_stresses(series, t)
    assert up == pytest.approx(sigma_m + 60e6, abs=1.5e6)
    assert down == pytest.approx(sigma_m, abs=1.5e6)


# ------------------------------------------------------------------------------------------
# fixed neurons, state copy
# ------------------------------------------------------------------------------------------


def test_fixed_neurons_never_transform():
    nz = random_neurons(3, n=5).replace(
        weight=np.zeros(5), fixed_detwinned_weight=0.6, fixed_austenite_weight=0.8
    )
    h = ThreePhaseHRNN(nz)
    h.reset(300.0)
    rng = np.random.default_rng(0)
    for _ in range(50):
        h.update(rng.uniform(0, 5e8), rng.uniform(280, 400))
        assert float(h.strain(1e8)) == pytest.approx(
            0.36 * (1e8 / 30e9 + 0.053) + 0.64 * 1e8 / 70e9, rel=1e-12
        )
    m, a, t = h.mean_fractions()
    assert (float(m), float(a), float(t)) == pytest.approx((0.36, 0.64, 0.0))


@FAST
@given(seed=st.integers(0, 10_000), batch=st.sampled_from([(), (2,), (4,)]), fixed=st.booleans())
def test_mean_fractions_are_the_weighted_phase_means(seed, batch, fixed):
    """The compiled means against (3.14)-(3.16) weighted by w^2 in numpy, fixed neurons included."""
    nz = random_neurons(seed, n=17, batch=batch)
    if fixed:
        nz = nz.replace(fixed_detwinned_weight=0.3, fixed_austenite_weight=0.2)
    h = ThreePhaseHRNN(nz)
    h.reset(300.0, 1e8, state="detwinned")
    rng = np.random.default_rng(seed)
    for _ in range(5):
        h.update(rng.uniform(0, 3e8, batch or None), rng.uniform(290, 380, batch or None))
    x_m, x_a, x_t = h.fractions()
    w2 = nz.weight**2
    wd2, wa2 = nz.fixed_detwinned_weight**2, nz.fixed_austenite_weight**2
    total = w2.sum(-1) + wd2 + wa2
    want = (
        ((w2 * x_m).sum(-1) + wd2) / total,
        ((w2 * x_a).sum(-1) + wa2) / total,
        (w2 * x_t).sum(-1) / total,
    )
    for got, expected in zip(h.mean_fractions(), want, strict=True):
        assert np.shape(got) == batch
        np.testing.assert_allclose(got, expected, rtol=1e-13, atol=1e-15)


def test_copied_state_evolves_identically_and_independently():
    h = ThreePhaseHRNN(random_neurons(5, batch=(4,)))
    h.reset(300.0)
    for k in range(30):
        h.update(np.full(4, 1e8), 300.0 + k)
    c = h.copy()
    saved = h.state
    h.update(np.full(4, 2e8), 350.0)
    c.update(np.full(4, 2e8), 350.0)
    np.testing.assert_array_equal(h.f_m, c.f_m)
    h.update(np.full(4, 0.0), 380.0)
    assert not np.array_equal(h.f_m, c.f_m)
    h.set_state(saved)
    h.update(np.full(4, 2e8), 350.0)
    np.testing.assert_array_equal(h.f_m, c.f_m)


def test_stacked_neurons_give_identical_tendons():
    nz = random_neurons(1, n=20)
    h1 = ThreePhaseHRNN(nz)
    h4 = ThreePhaseHRNN(nz.stacked(4))
    h1.reset(300.0)
    h4.reset(300.0)
    for k in range(20):
        h1.update(1e8, 300.0 + 3 * k)
        h4.update(1e8, 300.0 + 3 * k)
    np.testing.assert_allclose(h4.strain(1e8), float(h1.strain(1e8)), rtol=1e-14)


# ------------------------------------------------------------------------------------------
# two-phase network (3.3)-(3.4): Preisach properties in the sharp-sigmoid limit
# ------------------------------------------------------------------------------------------

GRID = 0.01


def preisach_net(seed: int) -> TwoPhaseHRNN:
    rng = np.random.default_rng(seed)
    alpha = GRID * rng.integers(1, 100, 60)
    beta = alpha - GRID * rng.integers(1, 60, 60)
    return TwoPhaseHRNN(alpha, beta, rng.uniform(0.2, 1.0, 60), chi=1e4)


def grid_inputs(ks):
    """Inputs halfway between grid thresholds, so every sigmoid is saturated (|z| >= 50)."""
    return [GRID * (k + 0.5) for k in ks]


ks = st.lists(st.integers(-20, 120), min_size=0, max_size=25)


@settings(max_examples=60, deadline=None)
@given(
    seed=st.integers(0, 1000),
    prefix=ks,
    a=st.integers(-20, 120),
    b=st.integers(-20, 120),
    inner=st.lists(st.floats(0.0, 1.0), max_size=20),
)
def test_two_phase_return_point_memory(seed, prefix, a, b, inner):
    net = preisach_net(seed)
    net.run(grid_inputs(prefix))
    net.update(grid_inputs([b])[0])
    y_a = float(net.update(grid_inputs([a])[0]))
    lo, hi = min(a, b), max(a, b)
    path = [round(lo + f * (hi - lo)) for f in inner]
    net.run(grid_inputs(path))
    assert float(net.update(grid_inputs([a])[0])) == pytest.approx(y_a, abs=1e-12)


@settings(max_examples=60, deadline=None)
@given(
    seed=st.integers(0, 1000),
    h1=ks,
    h2=ks,
    lo=st.integers(-20, 40),
    hi=st.integers(60, 120),
    tail=ks,
)
def test_two_phase_wiping_out(seed, h1, h2, lo, hi, tail):
    outs = []
    for h in (h1, h2):
        net = preisach_net(seed)
        net.run(grid_inputs([min(max(k, lo), hi) for k in h]))
        net.run(grid_inputs([hi, lo]))  # a max then a min dominating the history wipe it out
        outs.append(net.run(grid_inputs(tail + [lo])))
    np.testing.assert_allclose(outs[0], outs[1], atol=1e-12)


def test_two_phase_output_is_weighted_sum_of_switched_neurons():
    net = TwoPhaseHRNN([0.3, 0.6], [0.1, 0.4], [0.5, 2.0], chi=1e4)
    assert float(net.update(0.35)) == pytest.approx(0.25)
    assert float(net.update(0.65)) == pytest.approx(4.25)
    assert float(net.update(0.45)) == pytest.approx(4.25)
    assert float(net.update(0.35)) == pytest.approx(0.25)
    assert float(net.update(0.05)) == pytest.approx(0.0)


def test_two_phase_rejects_beta_above_alpha():
    with pytest.raises(InvalidParameter, match="beta"):
        TwoPhaseHRNN([0.3], [0.4], [1.0])


# ------------------------------------------------------------------------------------------
# the rate-independent update
# ------------------------------------------------------------------------------------------


# ------------------------------------------------------------------------------------------
# the stress slope of an update (the coupling's Newton solve)
# ------------------------------------------------------------------------------------------


@FAST
@given(
    seed=st.integers(0, 10_000),
    rule=st.sampled_from(UPDATE_RULES),
    prefix=st.lists(st.tuples(st.floats(0.0, 3e8), st.floats(C0 + 10, C0 + 90)), max_size=6),
    stress_pa=st.floats(0.0, 3e8),
    temp_k=st.floats(C0 + 10, C0 + 90),
)
@example(seed=336, rule="thesis", prefix=[(0.0, 317.0)], stress_pa=0.0, temp_k=355.0)
def test_the_kept_stress_slope_is_the_derivative_of_the_linearisation(
    seed, rule, prefix, stress_pa, temp_k
):
    """(dC, dX)/d sigma from :meth:`linearisation_slope` against central differences of the
    same update from the same state, on smooth stretches (a rate-independent kink, where f_M+
    starts to move, has two one-sided slopes: the test takes the difference on one side)."""
    net = ThreePhaseHRNN(random_neurons(seed, n=20, batch=(2,)).replace(update_rule=rule))
    net.reset(C0 + 24.0, state="detwinned", detwinned_fraction=0.5)
    for s, t in prefix:
        net.update(s, t)
    before = net.state
    net.update(stress_pa, temp_k, keep_slope=True)
    kept = net.f_m.copy(), net.f_a.copy()
    dc, dx = net.linearisation_slope()
    plain = net.copy()
    plain.set_state(before)
    plain.update(stress_pa, temp_k)
    assert np.array_equal(plain.f_m, kept[0]) and np.array_equal(plain.f_a, kept[1])
    h = 1e3  # [Pa]: chi_m h = 0.02 at most
    lin = []
    for s in (stress_pa - h, stress_pa, stress_pa + h):
        net.set_state(before)
        net.update(s, temp_k)
        lin.append(net.linearisation())
    nz = net.neurons
    sum_w2 = np.sum(nz.weight**2, axis=-1)
    dinv = abs(1.0 / nz.e_austenite_pa - 1.0 / nz.e_martensite_pa)
    for k, got in enumerate((dc, dx)):
        left = (lin[1][k] - lin[0][k]) / h
        right = (lin[2][k] - lin[1][k]) / h
        scale = np.maximum(np.abs(left) + np.abs(right), 1e-30 if k == 0 else 1e-18)
        smooth = np.abs(left - right) <= 0.05 * scale  # no kink within h
        central = 0.5 * (left + right)
        rounding = 4.0 * np.spacing(np.abs(lin[1][k])) / h  # of the differences themselves
        # Deep in a sigmoid's tail tanh(z/2) is -1 + a few ulps, so 1 - tanh^2 (the slope) and
        # S itself keep only a few bits: compared where the slope is above a millionth of a
        # transforming network's (seed 336, the thesis rule at 355 K and zero stress: 15 %)
        floor = 1e-6 * (dinv if k == 0 else nz.transformation_strain) * sum_w2 * nz.chi_m_per_pa
        checked = smooth & (central > floor)
        np.testing.assert_allclose(got[checked], central[checked], rtol=0.02, atol=rounding.max())
        assert np.all(got >= 0.0)  # more stress, more detwinned: C and X only grow


@FAST
@given(
    seed=st.integers(0, 10_000),
    rule=st.sampled_from(UPDATE_RULES),
    fixed=st.booleans(),
    steps=st.lists(
        st.tuples(st.integers(0, 2), st.floats(0.0, 3e8), st.floats(C0 + 10, C0 + 90)),
        min_size=1,
        max_size=8,
    ),
)
def test_a_tendon_view_advances_its_tendon_bit_for_bit_as_a_whole_update(seed, rule, fixed, steps):
    """Advancing tendon i through :meth:`ThreePhaseHRNN.tendon_views` gives tendon i exactly the
    state, linearisation and slope that advancing the whole network at the same inputs gives
    it, and leaves the other tendons alone (the coupling's corrector relies on both)."""
    neurons = random_neurons(seed, n=25, batch=(3,)).replace(update_rule=rule)
    if fixed:
        neurons = neurons.replace(
            fixed_detwinned_weight=np.array([0.1, 0.0, 0.2]), fixed_austenite_weight=np.array(0.15)
        )
    whole, split = ThreePhaseHRNN(neurons), ThreePhaseHRNN(neurons)
    for net in (whole, split):
        net.reset(C0 + 24.0, state="detwinned", detwinned_fraction=0.6)
    views = split.tendon_views()
    assert [v.batch_shape for v in views] == [(), (), ()]
    stress, temp = np.full(3, 5e7), np.full(3, C0 + 24.0)
    for i, s, t in steps:
        stress[i], temp[i] = s, t
        others = [k for k in range(3) if k != i]
        kept = split.f_m[others].copy(), split.f_a[others].copy()
        whole.advance_slope_unchecked(stress[:, None], temp[:, None])
        views[i].advance_slope_unchecked(s, temp[i : i + 1])
        # tendon i as the whole update left it; the others as they were
        assert np.array_equal(split.f_m[i], whole.f_m[i])
        assert np.array_equal(split.f_a[i], whole.f_a[i])
        assert np.array_equal(split.f_m[others], kept[0])
        assert np.array_equal(split.f_a[others], kept[1])
        for got, want in zip(
            (*views[i].linearisation_unchecked(), *views[i].linearisation_slope_unchecked()),
            (*whole.linearisation_unchecked(), *whole.linearisation_slope_unchecked()),
            strict=True,
        ):
            assert np.asarray(got).shape == () and got == want[i]
        # bring the other tendons level again (the next step may pick any)
        whole.set_state(split.state)


@FAST
@given(
    seed=st.integers(0, 10_000),
    rule=st.sampled_from(UPDATE_RULES),
    batch=st.sampled_from([(), (1,), (4,)]),
    per_neuron=st.booleans(),
    steps=st.lists(
        st.tuples(st.floats(-1e9, 1e10), st.floats(1.0, 2000.0), st.booleans()),
        min_size=1,
        max_size=10,
    ),
)
@example(seed=0, rule="thesis", batch=(4,), per_neuron=False, steps=[(3e8, C0 + 90, True)])
@example(
    seed=3,
    rule="rate_independent",
    batch=(4,),
    per_neuron=False,
    steps=[(1.5e8, C0 + 60, False), (1.5e8, C0 + 60, True), (2e7, C0 + 30, True)] * 2,
)
def test_the_compiled_update_is_the_numpy_update_bit_for_bit(seed, rule, batch, per_neuron, steps):
    """twin.sma.hrnn_kernel against the numpy ufunc form it replaced (reference_models): the
    same f_M+, f_A and stress slope, bit for bit, for one network and a batch, per-tendon or
    per-neuron stresses (the parallel representation's layout), inputs deep in saturation and
    in the sigmoids' flanks."""
    from reference_models import numpy_advance

    neurons = random_neurons(seed, n=40, batch=batch).replace(update_rule=rule)
    compiled, reference = ThreePhaseHRNN(neurons), ThreePhaseHRNN(neurons)
    for net in (compiled, reference):
        net.reset(C0 + 24.0, state="detwinned", detwinned_fraction=0.4)
    rng = np.random.default_rng(seed)
    layout = batch + ((40,) if per_neuron else (1,))
    # one spread for the whole run, so that a repeated step repeats its input exactly (the
    # rate-independent clamps' equality cases)
    s_spread, t_spread = rng.uniform(0.5, 1.5, layout), rng.uniform(0.95, 1.05, batch + (1,))
    for stress, temp, keep in steps:
        s, t = stress * s_spread, temp * t_spread
        if keep:
            compiled.advance_slope_unchecked(s, t)
        else:
            compiled.advance_unchecked(s, t)
        numpy_advance(reference, s, t, keep)
        assert np.array_equal(compiled.f_m, reference.f_m)
        assert np.array_equal(compiled.f_a, reference.f_a)
        if keep:
            assert np.array_equal(compiled._d_f_m, reference._d_f_m)
            # C, X and their stress slopes from the one weighted sum the update prepared
            c, x, dc, dx = compiled.linearisation_with_slope_unchecked()
            want_c, want_x = reference.linearisation_unchecked()
            w2, d_fm = neurons.weight**2, reference._d_f_m
            want_dx = neurons.transformation_strain * np.einsum("...i,...i->...", w2, d_fm)
            inv = 1.0 / neurons.e_austenite_pa - 1.0 / neurons.e_martensite_pa
            want_dc = -inv * np.einsum("...i,...i->...", w2, d_fm * reference.f_a)
            for got, want in ((c, want_c), (x, want_x), (dc, want_dc), (dx, want_dx)):
                assert np.array_equal(got, want)


def test_tendon_views_need_one_tendon_axis():
    with pytest.raises(InvalidInput, match="tendon_views: needs one tendon axis"):
        ThreePhaseHRNN(random_neurons(1)).tendon_views()


def test_a_slope_not_kept_by_the_last_update_is_refused():
    net = ThreePhaseHRNN(random_neurons(1))
    with pytest.raises(InvalidInput, match="keep_slope"):
        net.linearisation_slope()
    net.update(5e7, C0 + 30.0, keep_slope=True)
    net.linearisation_slope()
    net.update(5e7, C0 + 30.0)
    with pytest.raises(InvalidInput, match="keep_slope"):
        net.linearisation_slope()


def _soft(rule: str, chi_m: float = 1e-7) -> ThreePhaseHRNN:
    return ThreePhaseHRNN(random_neurons(5, n=40).replace(chi_m_per_pa=chi_m, update_rule=rule))


@pytest.mark.parametrize("stress_mpa, temp_c", [(0.0, 24.0), (60.0, 24.0), (150.0, 70.0)])
def test_rate_independent_state_holds_at_a_held_input_where_the_thesis_rule_drifts(
    stress_mpa, temp_c
):
    """10 simulated minutes of updates at the loop's 200 Hz at one input change nothing (soft
    chi_m = 1e-7 /Pa, where (3.12) drifts towards its fixed point S_f / (1 - S_r + S_f)). The
    state is taken after two updates: the first still uses f_A(k-1) of the reset."""
    drift = {}
    for rule in UPDATE_RULES:
        net = _soft(rule)
        net.reset(C0 + 24.0, state="detwinned", detwinned_fraction=0.8)
        net.update(stress_mpa * 1e6, C0 + temp_c)
        net.update(stress_mpa * 1e6, C0 + temp_c)
        first = net.f_m.copy()
        for _ in range(120_000):  # 600 s at 200 Hz
            net.update(stress_mpa * 1e6, C0 + temp_c)
        drift[rule] = float(np.max(np.abs(net.f_m - first)))
    assert drift["rate_independent"] == 0.0
    assert drift["thesis"] > 1e-3


def test_rate_independent_result_does_not_depend_on_the_update_rate():
    """A heating-cooling cycle under a changing stress, sampled at 0.02 K and at 0.5 K per
    update: the same strain at the common samples (up to the one-update lag of f_A in the
    thresholds), while the thesis rule moves with the rate."""
    spread = {}
    for rule in UPDATE_RULES:
        outs = []
        for step_k in (0.02, 0.5):
            net = ThreePhaseHRNN(
                random_neurons(2, n=60).replace(chi_m_per_pa=2e-7, update_rule=rule)
            )
            net.reset(C0 + 24.0, state="detwinned")
            knots = [24.0, 110.0, 24.0, 90.0, 24.0]
            segments = list(zip(knots[:-1], knots[1:], strict=True))
            out = []
            for a, b in segments:
                n = int(round(abs(b - a) / step_k))
                for k in range(1, n + 1):
                    t = a + (b - a) * k / n
                    net.update(150e6 + 50e6 * np.sin(t / 10.0), C0 + t)
                out.append(float(net.strain(150e6 + 50e6 * np.sin(b / 10.0))))
            outs.append(out)
        spread[rule] = float(np.max(np.abs(np.subtract(*outs))))
    assert spread["rate_independent"] < 2e-4
    assert spread["thesis"] > 5 * spread["rate_independent"]


def test_the_two_rules_agree_in_the_relay_limit():
    net = {r: _soft(r, chi_m=1e-4) for r in UPDATE_RULES}
    for h in net.values():
        h.reset(C0 + 24.0, state="twinned")
    for t_c, s_mpa in [(24, 200), (24, 0), (120, 100), (40, 100), (24, 300), (150, 0)]:
        for h in net.values():
            h.update(s_mpa * 1e6, C0 + t_c)
        np.testing.assert_allclose(net["thesis"].f_m, net["rate_independent"].f_m, atol=1e-9)


def test_an_unknown_update_rule_is_refused():
    with pytest.raises(InvalidParameter, match="update_rule"):
        random_neurons(1).replace(update_rule="fast")


def test_files_without_an_update_rule_load_as_the_thesis_rule(tmp_path):
    nz = random_neurons(4, n=5).replace(update_rule="rate_independent")
    p = tmp_path / "net.npz"
    save_hrnn(p, nz, {})
    assert load_hrnn(p)[0].update_rule == "rate_independent"
    _rewrite(p, drop="update_rule")
    assert load_hrnn(p)[0].update_rule == "thesis"


# ------------------------------------------------------------------------------------------
# files
# ------------------------------------------------------------------------------------------


@pytest.fixture()
def saved(tmp_path: Path) -> tuple[Path, ThreePhaseNeurons]:
    nz = random_neurons(11, n=7, batch=(4,)).replace(
        fixed_detwinned_weight=np.array([0.1, 0.2, 0.3, 0.4]), chi_m_per_pa=2e-6
    )
    p = tmp_path / "net.npz"
    save_hrnn(p, nz, {"provenance": {"source": "unit test", "seed": 11}})
    return p, nz


def test_save_load_round_trip(saved):
    p, nz = saved
    back, meta = load_hrnn(p)
    for name, value in nz.to_arrays().items():
        np.testing.assert_array_equal(np.asarray(getattr(back, name)), np.asarray(value))
    assert meta["schema_version"] == HRNN_SCHEMA_VERSION
    assert meta["units"]["slope_pa_k"] == "Pa/K"
    assert meta["provenance"] == {"source": "unit test", "seed": 11}


def _rewrite(p: Path, drop: str | None = None, **replace: np.ndarray) -> None:
    with np.load(p) as f:
        data = {k: f[k] for k in f.files if k != drop}
    data.update(replace)
    with open(p, "wb") as fh:
        np.savez(fh, **data)


def test_load_missing_array_raises(saved):
    p, _ = saved
    _rewrite(p, drop="width_pa")
    with pytest.raises(DataFileError, match="missing array.*width_pa"):
        load_hrnn(p)


def test_load_wrong_shape_raises(saved):
    p, _ = saved
    _rewrite(p, weight=np.ones((4, 8)))
    with pytest.raises(DataFileError, match="weight: shape"):
        load_hrnn(p)


def test_load_wrong_schema_version_raises(saved):
    p, _ = saved
    with np.load(p) as f:
        meta = json.loads(str(f["metadata_json"]))
    meta["schema_version"] = HRNN_SCHEMA_VERSION + 1
    _rewrite(p, metadata_json=np.asarray(json.dumps(meta)))
    with pytest.raises(DataFileError, match="schema_version"):
        load_hrnn(p)


def test_load_not_an_npz_raises(tmp_path):
    p = tmp_path / "x.npz"
    p.write_text("T_f, a_f\n1, 2\n")
    with pytest.raises(DataFileError, match="not a readable"):
        load_hrnn(p)
    np.save(tmp_path / "y.npy", np.ones(3))
    with pytest.raises(DataFileError, match="single .npy"):
        load_hrnn(tmp_path / "y.npy")
    with pytest.raises(DataFileError, match="not found"):
        load_hrnn(tmp_path / "absent.npz")


def test_load_truncated_file_raises(saved):
    p, _ = saved
    raw = p.read_bytes()
    p.write_bytes(raw[: len(raw) // 2])
    with pytest.raises(DataFileError, match=str(p.name)):
        load_hrnn(p)


def test_load_corrupt_member_raises(saved, tmp_path):
    p, _ = saved
    q = tmp_path / "bad.npz"
    with zipfile.ZipFile(p) as zin, zipfile.ZipFile(q, "w") as zout:
        for item in zin.infolist():
            data = zin.read(item.filename)
            if item.filename.startswith("weight"):
                data = data[:40]
            zout.writestr(item, data)
    with pytest.raises(DataFileError, match="corrupt|truncated|invalid"):
        load_hrnn(q)


def test_save_rejects_reserved_metadata(tmp_path):
    with pytest.raises(InvalidInput, match="reserved"):
        save_hrnn(tmp_path / "a.npz", ThreePhaseNeurons.equivalent(), {"schema_version": 9})


def test_every_public_name_of_twin_sma_imports():
    import twin.sma
    import twin.sma.hrnn
    import twin.sma.pcb

    for mod in (twin.sma, twin.sma.hrnn, twin.sma.pcb):
        for name in mod.__all__:
            assert getattr(mod, name) is not None, f"{mod.__name__}.{name}"


def test_saved_files_get_the_mode_of_a_plain_open(tmp_path):
    """The atomic temp file is owner-only; the saved file must not stay so (shared models)."""
    import os
    import stat

    path = tmp_path / "m.npz"
    save_hrnn(path, ThreePhaseNeurons.equivalent(), {"note": "mode"})
    plain = tmp_path / "plain"
    plain.write_bytes(b"")
    assert stat.S_IMODE(os.stat(path).st_mode) == stat.S_IMODE(os.stat(plain).st_mode)
