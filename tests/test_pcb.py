"""Tests of twin.sma.pcb: the quasi-static antagonistic tendon pair (3.49-3.71)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import brentq

from twin.errors import InvalidInput
from twin.params import TwinParams
from twin.sma.hrnn import ThreePhaseNeurons
from twin.sma.pcb import (
    AntagonisticPair,
    PairGeometry,
    prestrained_fraction,
    simulate_cycle,
    simulate_load_line,
    simulate_pair,
    solve_element_pair,
    solve_series_pair,
)

C0 = 273.15
GEOM = PairGeometry.from_params(TwinParams())
K, EPS_P = GEOM.stiffness_pa, GEOM.prestrain
ROOT = Path(__file__).resolve().parents[1]

# equations.md 2, "Steady antagonistic PCB angle" (independent numpy re-implementation), deg
TABLE_T_C = [24, 34, 44, 54, 64, 74, 84, 94]
TABLE_EQUIVALENT = [0, 3.1, 12.0, 31.9, 51.7, 70.8, 78.5, 83.9]
TABLE_200 = [0, 2.4, 6.7, 21.3, 37.8, 54.2, 70.3, 77.8]


def material_200(seed: int = 0) -> ThreePhaseNeurons:
    """equations.md 2: 200 Table-2.1-like neurons with T_f spread over [25, 45] C."""
    rng = np.random.default_rng(seed)
    n = 200
    return ThreePhaseNeurons(
        temperature_f_k=C0 + rng.uniform(25.0, 45.0, n),
        slope_pa_k=np.full(n, 3.5e6),
        sigma_twinned_pa=np.full(n, 40e6),
        width_pa=np.full(n, 60e6),
        weight=np.full(n, 1.0 / np.sqrt(n)),
    )


def heat_cool_k(step_c: float = 1.0) -> np.ndarray:
    heat = np.arange(24.0, 95.0 + 1e-9, step_c)
    return C0 + np.concatenate([heat, heat[::-1]])


def cycle(nz: ThreePhaseNeurons, **kw):
    t_plus = heat_cool_k()
    return t_plus, simulate_pair(nz, nz, t_plus, np.full_like(t_plus, C0 + 24.0), GEOM, **kw)


@pytest.fixture(scope="module")
def cycle_200():
    return cycle(material_200())


@pytest.fixture(scope="module")
def cycle_equivalent():
    return cycle(ThreePhaseNeurons.equivalent())


def table_samples(t_plus: np.ndarray, theta_deg: np.ndarray) -> np.ndarray:
    n_heat = t_plus.size // 2
    return np.array([theta_deg[np.argmin(np.abs(t_plus[:n_heat] - C0 - t))] for t in TABLE_T_C])


# ------------------------------------------------------------------------------------------
# the solves against a brute-force root of the tube constraint
# ------------------------------------------------------------------------------------------


def brute_force(kp, ep, km, em):
    """Root of g(delta) = sigma+(eps_p - delta) - sigma-(eps_p + delta) - K delta by brentq."""

    def sig(k, e0, eps):
        return float(np.sum(np.asarray(k) * np.maximum(0.0, eps - np.asarray(e0))))

    def g(d):
        return sig(kp, ep, EPS_P - d) - sig(km, em, EPS_P + d) - K * d

    d = brentq(g, -1.0, 1.0, xtol=1e-16, rtol=1e-14, maxiter=500)
    return sig(kp, ep, EPS_P - d), sig(km, em, EPS_P + d), d


compliance = st.floats(1.0 / 70e9, 1.0 / 5e9)
natural = st.floats(0.0, 0.06)


@settings(max_examples=200, deadline=None)
@given(cp=compliance, xp=natural, cm=compliance, xm=natural)
def test_series_solve_with_slack_matches_brute_force_root(cp, xp, cm, xm):
    sp, sm = solve_series_pair(cp, xp, cm, xm, K, EPS_P)
    bp, bm, _ = brute_force([1 / cp], [xp], [1 / cm], [xm])
    assert float(sp) >= 0 and float(sm) >= 0
    assert float(sp) == pytest.approx(bp, rel=1e-7, abs=1.0)
    assert float(sm) == pytest.approx(bm, rel=1e-7, abs=1.0)


@settings(max_examples=200, deadline=None)
@given(cp=compliance, xp=natural, cm=compliance, xm=natural)
def test_series_solution_satisfies_tube_constraint_and_tendon_laws(cp, xp, cm, xm):
    sp, sm = (float(v) for v in solve_series_pair(cp, xp, cm, xm, K, EPS_P))
    delta = (sp - sm) / K  # (2.43)
    for s, c, x, eps in ((sp, cp, xp, EPS_P - delta), (sm, cm, xm, EPS_P + delta)):
        if s > 0:
            assert eps == pytest.approx(c * s + x, abs=1e-12)  # taut: on its law (3.62)
        else:
            assert eps <= x + 1e-12  # slack: shorter than its natural length


def test_slack_is_re_solved_not_clipped():
    # xz+ partly recovered (X+ = 0.035), xz- fully detwinned (X- = eps_T): the 2x2 gives sigma- < 0
    cp, xp, cm, xm = 1 / 70e9, 0.035, 1 / 30e9, 0.053
    sp, sm = (float(v) for v in solve_series_pair(cp, xp, cm, xm, K, EPS_P))
    inv_k = 1 / K
    a11, a22 = cp + inv_k, cm + inv_k
    det = a11 * a22 - inv_k**2
    sp_2x2 = ((EPS_P - xp) * a22 + inv_k * (EPS_P - xm)) / det
    sm_2x2 = (a11 * (EPS_P - xm) + inv_k * (EPS_P - xp)) / det
    assert sm_2x2 < 0  # the case the thesis clips
    assert sm == 0.0
    assert sp == pytest.approx((EPS_P - xp) / a11, rel=1e-12)  # sigma+ = B1 / A11
    assert abs(sp - sp_2x2) > 1e6  # clipping would leave the wrong sigma+


def test_literal_elastic_lines_reproduce_equations_md_checks():
    # equations.md 2: xz+ sigma = E_A eps, xz- sigma = E_M (eps - eps_T): eps+ = 0.0128,
    # sigma+ = 899 MPa, theta = 187 deg; with xz- absent (slack): sigma = 401 MPa, 232 deg
    sp, sm = (float(v) for v in solve_series_pair(1 / 70e9, 0.0, 1 / 30e9, 0.053, K, EPS_P))
    theta = float(GEOM.theta_rad(sp, sm))
    assert sp == pytest.approx(899e6, rel=0.002)
    assert EPS_P - (sp - sm) / K == pytest.approx(0.0128, abs=1e-4)
    assert np.degrees(theta) == pytest.approx(187.0, abs=0.5)
    sp, sm = (float(v) for v in solve_series_pair(1 / 70e9, 0.0, 1 / 30e9, 1.0, K, EPS_P))
    assert sm == 0.0
    assert sp == pytest.approx(401e6, rel=0.002)
    assert np.degrees(float(GEOM.theta_rad(sp, sm))) == pytest.approx(232.0, abs=0.5)


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 10_000), n=st.integers(1, 30))
def test_element_solve_matches_brute_force_root(seed, n):
    rng = np.random.default_rng(seed)
    kp, km = rng.uniform(1e8, 7e10, n) / n, rng.uniform(1e8, 7e10, n) / n
    ep, em = rng.uniform(0, 0.06, n), rng.uniform(0, 0.06, n)
    sp, sm, d = solve_element_pair(kp, ep, km, em, K, EPS_P)
    bp, bm, bd = brute_force(kp, ep, km, em)
    assert sp == pytest.approx(bp, rel=1e-7, abs=1.0)
    assert sm == pytest.approx(bm, rel=1e-7, abs=1.0)
    assert d == pytest.approx(bd, abs=1e-12)


@settings(max_examples=100, deadline=None)
@given(cp=compliance, xp=natural, cm=compliance, xm=natural)
def test_one_element_solve_equals_series_solve(cp, xp, cm, xm):
    sp, sm = solve_series_pair(cp, xp, cm, xm, K, EPS_P)
    ep_, em_, _ = solve_element_pair([1 / cp], [xp], [1 / cm], [xm], K, EPS_P)
    assert ep_ == pytest.approx(float(sp), rel=1e-9, abs=1e-3)
    assert em_ == pytest.approx(float(sm), rel=1e-9, abs=1e-3)


# ------------------------------------------------------------------------------------------
# the heat/cool cycle of equations.md 2
# ------------------------------------------------------------------------------------------


def test_prestrained_install_is_taut_at_zero_stress():
    nz = material_200()
    f = prestrained_fraction(nz, EPS_P)
    assert f == pytest.approx(EPS_P / 0.053)
    pair = AntagonisticPair(nz, nz, GEOM)
    sol = pair.reset(C0 + 24, C0 + 24)
    assert sol.theta_rad == 0.0
    assert sol.strain_plus == pytest.approx(EPS_P)


def test_heating_xz_plus_gives_monotone_angle_into_70_to_90_deg_with_residual(cycle_200):
    t_plus, tr = cycle_200
    th = tr.theta_deg
    n_heat = t_plus.size // 2
    assert th[0] == pytest.approx(0.0, abs=1e-9)
    assert np.all(np.diff(th[:n_heat]) >= -1e-6), "angle must rise monotonically while heating"
    assert 70.0 <= th[n_heat - 1] <= 90.0
    cool = np.diff(th[n_heat:])
    # just after the reversal the hottest neurons still relax (a decaying rise below 0.2 deg)
    assert np.all(cool[:5] < 0.2)
    assert np.all(cool[5:] <= 1e-6), "angle must fall monotonically while cooling"
    assert 5.0 < th[-1] < 30.0  # residual after cooling back to 24 C (table: 16.7 deg)


def test_200_neuron_cycle_matches_equations_md_table(cycle_200):
    t_plus, tr = cycle_200
    got = table_samples(t_plus, tr.theta_deg)
    np.testing.assert_allclose(got, TABLE_200, atol=1.5)


def test_equivalent_neuron_cycle_matches_equations_md_table(cycle_equivalent):
    t_plus, tr = cycle_equivalent
    got = table_samples(t_plus, tr.theta_deg)
    np.testing.assert_allclose(got, TABLE_EQUIVALENT, atol=1.0)
    assert tr.theta_deg[-1] == pytest.approx(16.8, abs=3.0)


def test_antagonist_goes_slack_and_never_carries_compression(cycle_200):
    t_plus, tr = cycle_200
    n_heat = t_plus.size // 2
    assert np.all(tr.sigma_plus_pa >= 0) and np.all(tr.sigma_minus_pa >= 0)
    # heating: xz- is stretched and resists; after cooling it stays detwinned (longer) and slack
    assert np.all(tr.sigma_minus_pa[5:n_heat] > 0)
    slack = tr.sigma_minus_pa[n_heat:] == 0.0
    assert slack[-1] and tr.theta_deg[-1] > 5.0
    # while slack, the angle is carried by xz+ against the tube alone: theta = L sigma+ / (K a)
    i = n_heat + int(np.argmax(slack))
    assert tr.theta_rad[i] == pytest.approx(
        GEOM.length_m * tr.sigma_plus_pa[i] / (K * GEOM.offset_m), rel=1e-9
    )
    # the slack tendon is shorter than its natural length (zero-stress strain), never stretched
    assert tr.strain_minus[-1] > EPS_P


def test_heating_the_other_tendon_mirrors_the_angle():
    nz = material_200(3)
    t = heat_cool_k(2.0)
    cold = np.full_like(t, C0 + 24.0)
    plus = simulate_cycle(nz, nz, t, cold, GEOM)
    minus = simulate_cycle(nz, nz, cold, t, GEOM)
    np.testing.assert_allclose(minus, -plus, atol=1e-12)


def test_series_and_parallel_agree_at_quasi_static_rates(cycle_equivalent, cycle_200):
    for (t_plus, series), nz, tol_mid in (
        (cycle_equivalent, ThreePhaseNeurons.equivalent(), 0.5),
        (cycle_200, material_200(), 20.0),
    ):
        parallel = simulate_pair(
            nz, nz, t_plus, np.full_like(t_plus, C0 + 24.0), GEOM, representation="parallel"
        )
        n_heat = t_plus.size // 2
        diff = np.abs(parallel.theta_deg - series.theta_deg)
        assert diff[n_heat - 1] < 1.0  # the fully transformed end agrees
        assert diff[-1] < 1.0  # and so does the residual
        assert np.max(diff) < tol_mid  # 200 neurons: series (Reuss) vs parallel (Voigt) mid-range
        assert np.all(parallel.sigma_minus_pa >= 0)


def test_sub_stepping_prevents_the_sigma_k_minus_1_chatter():
    nz = ThreePhaseNeurons.equivalent()
    t = heat_cool_k(1.0)
    cold = np.full_like(t, C0 + 24.0)
    safe = simulate_cycle(nz, nz, t, cold, GEOM)  # 0.05 K sub-steps
    assert np.max(np.abs(np.degrees(np.diff(safe)))) < 5.0
    raw = simulate_cycle(nz, nz, t, cold, GEOM, max_temperature_step_k=1.0)
    assert np.max(np.abs(np.degrees(np.diff(raw)))) > 90.0  # equations.md 2: up to 187 deg


def test_advance_equals_explicit_fine_samples():
    nz = material_200(1)
    coarse = C0 + np.array([24.0, 30.0, 50.0, 40.0])
    fine = C0 + np.concatenate(
        [np.linspace(24, 30, 121), np.linspace(30, 50, 401)[1:], np.linspace(50, 40, 201)[1:]]
    )
    a = simulate_cycle(nz, nz, coarse, np.full(4, C0 + 24.0), GEOM)
    b = simulate_cycle(nz, nz, fine, np.full_like(fine, C0 + 24.0), GEOM)
    np.testing.assert_allclose(a, b[[0, 120, 520, 720]], atol=1e-10)


def test_state_copy_replays_identically():
    nz = material_200(2)
    pair = AntagonisticPair(nz, nz, GEOM)
    pair.reset(C0 + 24, C0 + 24)
    pair.advance(C0 + 60, C0 + 24)
    saved = pair.state
    first = pair.advance(C0 + 70, C0 + 26)
    pair.advance(C0 + 24, C0 + 24)
    pair.set_state(saved)
    again = pair.advance(C0 + 70, C0 + 26)
    assert again == first


def test_install_states_equals_reset_with_the_same_states():
    nz = material_200(4)
    ref = AntagonisticPair(nz, nz, GEOM)
    ref.reset(C0 + 24, C0 + 24)
    t = C0 + np.array([24.0, 40.0, 60.0])
    a = simulate_cycle(nz, nz, t, np.full(3, C0 + 24), GEOM)
    b = simulate_cycle(
        nz, nz, t, np.full(3, C0 + 24), GEOM, initial_states=(ref.plus.state, ref.minus.state)
    )
    np.testing.assert_array_equal(a, b)
    ref.plus.reset(C0 + 24, state="detwinned")  # a different installation changes the answer
    c = simulate_cycle(
        nz, nz, t, np.full(3, C0 + 24), GEOM, initial_states=(ref.plus.state, ref.minus.state)
    )
    assert abs(c[-1] - a[-1]) > 1e-3


def test_bad_inputs_are_refused():
    nz = ThreePhaseNeurons.equivalent()
    with pytest.raises(InvalidInput, match="shapes"):
        simulate_cycle(nz, nz, [300.0, 301.0], [300.0], GEOM)
    pair = AntagonisticPair(nz, nz, GEOM)
    with pytest.raises(InvalidInput, match="reset"):
        pair.advance(300.0, 300.0)
    pair.reset(300.0, 300.0)
    with pytest.raises(InvalidInput, match="temperature_plus_k"):
        pair.step(float("nan"), 300.0)
    with pytest.raises(InvalidInput, match="one network"):
        AntagonisticPair(nz.stacked(2), nz, GEOM)


MATERIAL = ROOT / "twin" / "data" / "materials" / "flexinol_thesis.npz"


@pytest.mark.slow  # about 25 s: the rate-independent pair's implicit steps
@pytest.mark.skipif(not MATERIAL.exists(), reason="default material not generated yet")
def test_default_material_cycle_stays_in_the_thesis_range():
    from twin.sma.hrnn import load_hrnn

    nz, _ = load_hrnn(MATERIAL)
    if nz.batch_shape:
        nz = ThreePhaseNeurons(
            **{k: (v[0] if np.ndim(v) else v) for k, v in nz.to_arrays().items()}
        )
    t_plus, tr = cycle(nz)
    th = tr.theta_deg
    assert np.all(np.isfinite(th))
    assert np.all(tr.sigma_minus_pa >= 0) and np.all(tr.sigma_plus_pa >= 0)
    assert 20.0 < th[t_plus.size // 2 - 1] < 120.0


# -- one tendon on the load line (2.17) and the rate-independent pair ---------------------------


def test_load_line_of_the_equivalent_neuron_is_the_thesis_plateau():
    """The neuron equivalent to Table 2.1 unloads on sigma_M(T) = 3.5 MPa/K (T - 30.7 C); the
    single-tendon load line sigma = K (eps_p - eps) crosses it there (section 2.5), so heated from
    24 C the tendon's equilibrium is sigma_M(T): 102.5 / 190 / 225 MPa at 60 / 85 / 95 C. The
    rate-independent update lands within 0.8 MPa; the thesis' (3.12) drifts 7 MPa above."""
    t = C0 + np.arange(24.0, 95.0 + 1e-9, 0.5)
    plateau = 3.5 * (np.array([60.0, 85.0, 95.0]) - (25.0 + 20.0 / 3.5))
    at = [int(np.argmin(np.abs(t - C0 - c))) for c in (60.0, 85.0, 95.0)]
    ri = simulate_load_line(ThreePhaseNeurons.equivalent(update_rule="rate_independent"), t, GEOM)
    np.testing.assert_allclose(ri.sigma_plus_pa[at] / 1e6, plateau, atol=0.8)
    thesis = simulate_load_line(ThreePhaseNeurons.equivalent(), t, GEOM)
    assert np.all(thesis.sigma_plus_pa[at] / 1e6 - plateau > 5.0)
    # theta = L (eps_p - eps) / a and the slack antagonist's columns
    np.testing.assert_allclose(
        ri.theta_rad, GEOM.length_m * (EPS_P - ri.strain_plus) / GEOM.offset_m, rtol=1e-12
    )
    assert np.all(ri.sigma_minus_pa == 0.0)


def test_load_line_refuses_bad_histories():
    with pytest.raises(InvalidInput, match="temperatures_k"):
        simulate_load_line(ThreePhaseNeurons.equivalent(), [C0 + 24.0, float("nan")], GEOM)


def test_rate_independent_pair_is_redone_implicitly_where_the_sigma_k_minus_1_step_overshoots():
    """The default (rate-independent) wire: with only the semi-implicit step a cluster of neurons
    recovering at once overshoots, both wires detwin for good and the pair goes slack (measured:
    27 -> 0 deg at 35.5 C); the implicit re-solve keeps the bend, and its stresses are the ones
    each tendon's own law gives at the strains of the tube constraint."""
    from twin.sma.material import load_material

    nz = load_material()
    temps = C0 + np.arange(24.0, 60.0 + 1e-9, 0.5)
    kept, naive = AntagonisticPair(nz, nz, GEOM), AntagonisticPair(nz, nz, GEOM)
    naive._keeps_extremes = False  # the thesis' semi-implicit scheme alone
    for pair in (kept, naive):
        pair.reset(C0 + 24.0, C0 + 24.0)
    for t in temps[1:]:
        sol = kept.advance(t, C0 + 24.0)
        naive.advance(t, C0 + 24.0)
    assert np.degrees(sol.theta_rad) > 30.0
    assert abs(np.degrees(naive.solution.theta_rad)) < 5.0
    for h, sigma, strain in (
        (kept.plus, sol.sigma_plus_pa, sol.strain_plus),
        (kept.minus, sol.sigma_minus_pa, sol.strain_minus),
    ):
        c, x = h.linearisation()
        assert sigma == pytest.approx(max(0.0, float((strain - x) / c)), abs=0.6e6)
    assert sol.sigma_plus_pa - sol.sigma_minus_pa == pytest.approx(
        K * (EPS_P - sol.strain_plus), rel=1e-5
    )


@pytest.mark.slow  # about 25 s: the rate-independent pair's implicit steps
def test_rate_independent_pair_of_200_neurons_stays_near_the_reference_table():
    """equations.md 2's 200-neuron pair (computed with (3.12)) under the rate-independent update:
    within 5 deg at every tabulated temperature (measured: at most 4.6 deg, at 74 C)."""
    nz = material_200().replace(update_rule="rate_independent")
    t_plus, traj = cycle(nz)
    idx = [int(np.argmin(np.abs(t_plus[: t_plus.size // 2] - C0 - c))) for c in TABLE_T_C]
    np.testing.assert_allclose(traj.theta_deg[idx], TABLE_200, atol=5.0)
