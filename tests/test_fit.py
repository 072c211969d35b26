"""Tests of twin.sma.fit: generic LM (3.5-3.9), exact Jacobians, NNLS + re-seeding, real-data
generalisation on the Flexinol curves."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

from twin.errors import InvalidInput, InvalidParameter
from twin.sma.data import IsobaricCurve, read_isobaric
from twin.sma.fit import (
    DEFAULT_TWINNED_MPA,
    HELD_OUT_SLOPE_MPA_K,
    LOOP_MARGIN,
    NeuronRanges,
    curve_errors,
    default_margin_pa,
    finite_difference_jacobian,
    fit_three_phase,
    input_schedule,
    interpolation_baseline,
    jacobian_error,
    levenberg_marquardt,
    neuron_strains,
    neuron_strains_with_sensitivity,
    predict_strain,
    sample_neurons,
    slope_range_from_curves,
    transition_temperatures,
)
from twin.sma.hrnn import ThreePhaseNeurons

DATA = Path(__file__).resolve().parents[1] / "twin" / "data" / "flexinol"
MAT: dict[str, Any] = {"chi_m_per_pa": 1e-6, "chi_a_per_k": 5.0}


def _curves() -> list[IsobaricCurve]:
    return [read_isobaric(DATA / f"isobaric_{s}MPa.txt") for s in (50, 100, 200)]


def _thin(c: IsobaricCurve, every: int) -> IsobaricCurve:
    return IsobaricCurve(c.path, c.temperature_k[::every], c.strain[::every], c.stress_pa[::every])


# -- generic Levenberg-Marquardt -----------------------------------------------------------------


def _exp_problem():
    t = np.linspace(0.0, 2.0, 40)
    a, b = 2.5, -1.3
    y = a * np.exp(b * t)

    def res(x):
        return x[0] * np.exp(x[1] * t) - y

    def jac(x):
        e = np.exp(x[1] * t)
        return np.column_stack([e, x[0] * t * e])

    return res, jac, np.array([a, b])


def test_lm_recovers_exponential_parameters_with_exact_and_fd_jacobians():
    res, jac, truth = _exp_problem()
    for j in (jac, None):
        out = levenberg_marquardt(res, np.array([1.0, 0.0]), j, max_epochs=200)
        np.testing.assert_allclose(out.x, truth, rtol=1e-6)
        assert out.cost < 1e-12
        assert np.all(np.diff(out.cost_history) < 0)  # only cost-lowering steps are taken


def test_lm_early_stopping_returns_the_validation_best():
    # training pulls x to 1, validation prefers 0.5: the early-stopped x sits near 0.5
    def res(x):
        return np.array([x[0] - 1.0])

    def val(x):
        return np.array([x[0] - 0.5])

    out = levenberg_marquardt(
        res,
        np.array([0.0]),
        validation=val,
        mu=10.0,
        mu_factor=1.5,
        patience=2,
        scaling=False,
        max_epochs=100,
    )
    assert out.stopped_early
    hist = out.validation_history
    assert out.validation_cost == pytest.approx(hist.min())
    assert out.best_epoch == int(np.argmin(hist))
    assert abs(out.x[0] - 0.5) < abs(1.0 - 0.5)


def test_lm_keeps_box_bounds():
    res, jac, _ = _exp_problem()
    out = levenberg_marquardt(
        res, np.array([1.0, 0.0]), jac, lower=np.array([0.0, -1.0]), upper=np.array([2.0, 1.0])
    )
    assert out.x[0] <= 2.0 and out.x[1] >= -1.0


def test_jacobian_error_catches_a_wrong_jacobian():
    res, jac, truth = _exp_problem()
    assert jacobian_error(res, jac, truth + 0.1) < 1e-6
    assert jacobian_error(res, lambda x: 1.1 * jac(x), truth + 0.1) > 0.05


# -- the three-phase forward model and its Jacobian ----------------------------------------------


def _small_setup(n: int = 5, seed: int = 1):
    c = _thin(_curves()[1], 10)
    rng = np.random.default_rng(seed)
    ranges = NeuronRanges()
    params = ranges.to_params(sample_neurons(rng, n, ranges))
    return c, input_schedule(c, 0.5), params


def test_sensitivity_forward_matches_the_twin_hrnn():
    c, sched, p = _small_setup()
    eps, _ = neuron_strains_with_sensitivity(p, sched, **MAT)
    nz = ThreePhaseNeurons(p[0], p[1], p[2], p[3], np.ones(p.shape[1]), **MAT)
    np.testing.assert_allclose(eps, neuron_strains(nz, sched), atol=1e-14)


@pytest.mark.parametrize("rule", ["thesis", "rate_independent"])
def test_sensitivity_forward_matches_the_twin_hrnn_for_each_update_rule(rule):
    c, sched, p = _small_setup()
    eps, _ = neuron_strains_with_sensitivity(p, sched, **MAT, update_rule=rule)
    nz = ThreePhaseNeurons(p[0], p[1], p[2], p[3], np.ones(p.shape[1]), **MAT, update_rule=rule)
    np.testing.assert_allclose(eps, neuron_strains(nz, sched), atol=1e-14)


@pytest.mark.parametrize("rule", ["thesis", "rate_independent"])
@pytest.mark.parametrize("j", range(4))
def test_analytic_neuron_jacobian_matches_finite_differences(j, rule):
    _, sched, p = _small_setup()
    scale = np.array([1.0, 1e6, 1e6, 1e6])[j]
    _, deps = neuron_strains_with_sensitivity(p, sched, **MAT, update_rule=rule)

    def f(x):
        q = p.copy()
        q[j] = x * scale
        return neuron_strains_with_sensitivity(q, sched, **MAT, update_rule=rule)[0].ravel()

    j_fd = finite_difference_jacobian(f, p[j] / scale, rel_step=1e-6)
    n = p.shape[1]
    j_an = np.zeros_like(j_fd)
    d = deps[j] * scale  # (K, n): neuron i depends only on its own parameter
    for i in range(n):
        col = np.zeros_like(d)
        col[:, i] = d[:, i]
        j_an[:, i] = col.ravel()
    err = np.max(np.abs(j_an - j_fd)) / np.max(np.abs(j_fd))
    assert err < 1e-5


def test_schedule_limits_temperature_steps_and_reads_every_sample():
    c = _curves()[0]
    s = input_schedule(c, 0.1)
    assert np.max(np.abs(np.diff(s.temperature_k))) <= 0.1 + 1e-9
    np.testing.assert_allclose(s.temperature_k[s.output_index], c.temperature_k)


def test_neuron_ranges_constraints_hold_for_every_draw():
    rng = np.random.default_rng(0)
    ranges = NeuronRanges(margin_pa=LOOP_MARGIN / 1e-6)
    p = ranges.to_params(sample_neurons(rng, 500, ranges))
    assert np.all(p[0] >= ranges.min_temperature_f_c + 273.15)
    assert np.all(p[2] >= ranges.margin_pa) and np.all(p[3] - p[2] >= ranges.margin_pa)
    with pytest.raises(InvalidParameter, match="lo <= hi"):
        NeuronRanges(slope_mpa_k=(5.0, 1.0))


# -- fitting -----------------------------------------------------------------------------------


def test_fit_reproduces_a_teacher_network():
    c = _thin(_curves()[1], 4)
    teacher = ThreePhaseNeurons(
        temperature_f_k=np.array([330.0, 340.0, 345.0]),
        slope_pa_k=np.array([8e6, 8e6, 10e6]),
        sigma_twinned_pa=np.array([30e6, 35e6, 30e6]),
        width_pa=np.array([150e6, 170e6, 200e6]),
        weight=np.sqrt([0.3, 0.3, 0.2]),
        fixed_austenite_weight=np.sqrt(0.2),
        update_rule="rate_independent",
    )
    strain = predict_strain(teacher, c, 0.5)
    target = IsobaricCurve("", c.temperature_k, strain, c.stress_pa)
    fit = fit_three_phase([target], n_neurons=80, rounds=8, max_step_k=0.5, seed=3)
    rmse = fit.errors[target.label]["rmse_strain"]
    assert rmse < 0.05 * float(np.std(strain))
    assert fit.history[fit.best_round]["validation_rmse"] < fit.history[0]["validation_rmse"]


def test_normalisation_modes_and_the_eps_t_pitfall():
    c = [_thin(x, 3) for x in _curves()[1:2]]
    kw: dict[str, Any] = {"n_neurons": 60, "rounds": 4, "max_step_k": 0.5, "seed": 0}
    fixed = fit_three_phase(c, normalisation="fixed_austenite", **kw)
    thesis = fit_three_phase(c, normalisation="thesis", **kw)
    w2f = float(np.sum(fixed.neurons.weight**2))
    assert w2f <= 1.0 + 1e-9
    assert float(fixed.neurons.fixed_austenite_weight) ** 2 == pytest.approx(1.0 - w2f, abs=1e-9)
    assert float(np.sum(thesis.neurons.weight**2)) == pytest.approx(1.0, abs=1e-3)
    # (3.10) with eps_T = 0.053 cannot fit a wire that recovers ~4.3 %: several times worse
    assert thesis.train_rmse > 3 * fixed.train_rmse


def test_refinement_lowers_the_training_cost():
    c = [_thin(_curves()[1], 5)]
    fit = fit_three_phase(
        c, n_neurons=20, rounds=2, max_step_k=0.5, refine=True, refine_epochs=3, seed=2
    )
    assert fit.lm is not None and fit.lm.epochs >= 1
    assert fit.lm.cost_history[-1] < fit.lm.cost_history[0]
    p = fit.neurons
    m = default_margin_pa("rate_independent", 1e-6)  # 10 MPa
    assert np.all(p.sigma_twinned_pa >= m - 1e-3)  # loop margins kept by the bounds
    assert np.all(p.width_pa - p.sigma_twinned_pa >= m - 1e-3)


def test_refinement_keeps_the_austenite_weight_non_negative():
    # unconstrained, LM drove sum w^2 to 1.07 here and the weights scaled back afterwards fitted
    # 1.5-1.8e-3 instead of 4.3-4.9e-4 (measured with these settings, the defaults until
    # 2026-12-16: the thesis update and the wide slope box)
    c = [_thin(x, 3) for x in _curves()[:2]]
    fit = fit_three_phase(
        c,
        n_neurons=100,
        rounds=6,
        max_step_k=0.5,
        refine=True,
        seed=0,
        update_rule="thesis",
        ranges=NeuronRanges(margin_pa=LOOP_MARGIN / 1e-6),
    )
    assert fit.lm is not None
    n = fit.lm.x.size // 5
    assert float(np.sum(fit.lm.x[:n] ** 2)) <= 1.0 + 1e-3
    assert max(e["rmse_strain"] for e in fit.errors.values()) < 6e-4


def test_interpolation_baseline_is_exact_for_strain_linear_in_stress():
    t = np.r_[np.linspace(300, 410, 50), np.linspace(410, 300, 50)]
    shape = np.r_[np.linspace(1, 0, 50), np.linspace(0, 1, 50) ** 2]

    def curve(s_mpa):
        return IsobaricCurve("", t, shape * (0.04 + 1e-5 * s_mpa), np.full(100, s_mpa * 1e6))

    a, b, mid = curve(50), curve(200), curve(100)
    pred, mode = interpolation_baseline(mid, [a, b])
    assert mode == "interpolation"
    np.testing.assert_allclose(pred, mid.strain, atol=1e-12)
    _, mode = interpolation_baseline(curve(300), [a, b])
    assert mode == "extrapolation"


def _synthetic_loop(stress_mpa: float, slope_mpa_k: float) -> IsobaricCurve:
    """A smooth heating/cooling loop whose every level moves 1 / slope K per MPa."""
    t_c = np.r_[np.linspace(30, 140, 400), np.linspace(140, 30, 400)]
    shift = stress_mpa / slope_mpa_k
    heat = 0.04 / (1 + np.exp((t_c[:400] - 70 - shift) / 3))
    cool = 0.03 / (1 + np.exp((t_c[400:] - 50 - shift) / 3))  # recovers less: own reference
    return IsobaricCurve("", t_c + 273.15, np.r_[heat, cool], np.full(800, stress_mpa * 1e6))


def test_transition_temperatures_read_each_branch_level():
    c = _synthetic_loop(0.0, 10.0)
    levels = transition_temperatures(c, (0.9, 0.5, 0.1))
    # heating 0.04 S(-(T - 70)/3) crosses q at T = 70 + 3 ln(1/q - 1); cooling around 50 C
    expect = 3.0 * np.log(1.0 / np.array([0.9, 0.5, 0.1]) - 1.0)
    np.testing.assert_allclose(levels["heating"] - 273.15, 70 + expect, atol=0.3)
    np.testing.assert_allclose(levels["cooling"] - 273.15, 50 + expect, atol=0.3)


def test_slope_range_recovers_the_stress_shift_of_synthetic_loops():
    lo, hi = slope_range_from_curves([_synthetic_loop(s, 12.0) for s in (50.0, 100.0, 200.0)])
    assert lo == pytest.approx(12.0, rel=0.05) and hi == pytest.approx(12.0, rel=0.05)
    lo, hi = slope_range_from_curves([_synthetic_loop(s, 12.0) for s in (50, 200)], pad=0.1)
    assert lo == pytest.approx(0.9 * 12.0, rel=0.05) and hi == pytest.approx(1.1 * 12.0, rel=0.05)
    with pytest.raises(InvalidInput, match="two or more stresses"):
        slope_range_from_curves([_synthetic_loop(50.0, 12.0)])


def test_flexinol_transitions_shift_within_the_held_out_slope_range():
    # the measured shifts (0.055-0.15 K/MPa) are what HELD_OUT_SLOPE_MPA_K is drawn around
    lo, hi = slope_range_from_curves(_curves())
    assert 6.0 < lo < HELD_OUT_SLOPE_MPA_K[0] < hi < HELD_OUT_SLOPE_MPA_K[1]


def _holdout_rows(ranges: NeuronRanges | None) -> dict[str, dict[str, Any]]:
    """Fit on two real curves, predict the third, each way round (small, seeded fits)."""
    curves = _curves()
    rows = {}
    for h in range(3):
        fitted = [c for i, c in enumerate(curves) if i != h]
        held = curves[h]
        fit = fit_three_phase(
            fitted, n_neurons=200, rounds=12, seed=0, max_step_k=0.2, ranges=ranges
        )
        base, mode = interpolation_baseline(held, fitted)
        rows[held.label] = {
            "held": curve_errors(predict_strain(fit.neurons, held, 0.2), held)["rmse_strain"],
            "baseline": curve_errors(base, held)["rmse_strain"],
            "mode": mode,
            "fitted": [e["rmse_strain"] for e in fit.errors.values()],
        }
    return rows


@pytest.fixture(scope="module")
def holdouts():
    """The default fit settings (rate-independent update, a_f 8-20 MPa/K, chi_m 1e-6 /Pa)."""
    return _holdout_rows(None)


@pytest.fixture(scope="module")
def holdouts_wide_box():
    """The same with the wide slope box a_f 3-20 MPa/K (the default before 2026-12-16)."""
    return _holdout_rows(
        NeuronRanges(
            twinned_mpa=DEFAULT_TWINNED_MPA,
            margin_pa=default_margin_pa("rate_independent", 1e-6),
        )
    )


@pytest.mark.parametrize("label", ["50MPa", "100MPa", "200MPa"])
def test_held_out_real_curve_beats_stress_interpolation(holdouts, label):
    row = holdouts[label]
    assert row["mode"] == ("interpolation" if label == "100MPa" else "extrapolation")
    assert row["held"] < row["baseline"] / 3
    assert max(row["fitted"]) < 8.5e-4


# measured (seeds 0-2, these settings): 50 MPa 1.65-1.79e-3, 100 MPa 6.9-7.05e-4,
# 200 MPa 1.17-1.19e-3; fitted curves <= 8.1e-4. Wide box: 1.51-1.86e-3, 8.4-10.2e-4, 2.7-2.8e-3.
HELD_OUT_BARS = {"50MPa": 1.95e-3, "100MPa": 7.6e-4, "200MPa": 1.3e-3}


@pytest.mark.parametrize("label", ["50MPa", "100MPa", "200MPa"])
def test_default_fit_generalises_within_measured_bars(holdouts, label):
    assert holdouts[label]["held"] < HELD_OUT_BARS[label]


def test_bounded_slopes_beat_the_wide_box_where_stress_shifts_matter(holdouts, holdouts_wide_box):
    # the 200 MPa extrapolation more than halves (measured 2.3-2.4x), 100 MPa interpolation
    # improves by 16-31 %
    assert holdouts["200MPa"]["held"] < holdouts_wide_box["200MPa"]["held"] / 1.6
    assert holdouts["100MPa"]["held"] < 0.9 * holdouts_wide_box["100MPa"]["held"]


@pytest.mark.slow
def test_full_default_fit_reproduces_every_curve_within_6e_4_when_refined():
    curves = _curves()
    fit = fit_three_phase(curves, n_neurons=300, seed=0, refine=True)
    for c in curves:
        assert fit.errors[c.label]["rmse_strain"] < 6e-4
