"""Tests of twin.sma.mas_activation: where the MAS wells vanish for plateaus at sigma_M, sigma_A."""

from __future__ import annotations

import numpy as np
import pytest

from twin.params import SmaParams
from twin.sma.mas import MasMaterial, barriers
from twin.sma.mas_activation import BOLTZMANN_J_K, activation_offsets_pa

MAT = MasMaterial.from_params(SmaParams())
KW = {
    "youngs_modulus_austenite_pa": MAT.youngs_modulus_austenite_pa,
    "youngs_modulus_martensite_pa": MAT.youngs_modulus_martensite_pa,
    "transformation_strain": MAT.transformation_strain,
    "relaxation_time_s": MAT.relaxation_time_s,
    "layer_volume_m3": MAT.layer_volume_m3,
}


def test_one_grain_in_floats_equals_the_array_path() -> None:
    sm = np.array([150e6, 190e6, 225e6])
    d_m, d_a = activation_offsets_pa(sm, sm + 60e6, 358.15, 0.01, **KW)
    for k, s in enumerate(sm):
        one_m, one_a = activation_offsets_pa(float(s), float(s) + 60e6, 358.15, 0.01, **KW)
        assert one_m.shape == () and one_m == d_m[k] and one_a == d_a[k]
    assert np.all((d_m > 1.0e6) & (d_m < 1.2e6) & (d_a > 1.0e6) & (d_a < 1.2e6))


def test_the_barriers_near_a_break_stress_are_the_quadratics_it_solves() -> None:
    """dG_+A = (sigma - s_M)^2 (1/|k| + 1/E_M) / 2 and dG_A+ = (s_A - sigma)^2 (1/|k| + 1/E_A) / 2
    of the five-parabola landscape, and at sigma_M / sigma_A they are the barrier of the plateau."""
    tk = 273.15 + 85.0
    s_m, s_a = (float(s) for s in MAT.break_stresses_pa(tk))
    e_a, e_m, e_t = 70e9, 30e9, 0.053
    inv_k = (s_m / e_m + e_t - s_a / e_a) / (s_a - s_m)
    u = np.array([0.2e6, 1.0e6, 3.0e6])
    p_a = barriers(s_m + u, tk, MAT)[0]
    a_p = barriers(s_a - u, tk, MAT)[1]
    np.testing.assert_allclose(p_a, u**2 * (inv_k + 1 / e_m) / 2, rtol=1e-6)
    np.testing.assert_allclose(a_p, u**2 * (inv_k + 1 / e_a) / 2, rtol=1e-6)
    # at the thesis' stresses the barrier is the one at which p / 2 keeps pace with 0.01 /s
    thermal = BOLTZMANN_J_K * tk / MAT.layer_volume_m3
    for sigma, dg in ((190e6, barriers(190e6, tk, MAT)[0]), (250e6, barriers(250e6, tk, MAT)[1])):
        per_fraction = e_t + sigma * (1 / e_m - 1 / e_a)
        want = thermal * np.log(per_fraction / (2 * MAT.relaxation_time_s * 0.01))
        assert float(dg) == pytest.approx(want, rel=1e-6)


def test_slower_loading_needs_a_higher_barrier_so_the_wells_vanish_further_out() -> None:
    slow = activation_offsets_pa(190e6, 250e6, 358.15, 0.001, **KW)
    fast = activation_offsets_pa(190e6, 250e6, 358.15, 0.1, **KW)
    assert slow[0] > fast[0] and slow[1] > fast[1]
