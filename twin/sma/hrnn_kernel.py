"""The arithmetic of one three-phase HRNN update, compiled (numba): the Twin's hot loop.

:meth:`twin.sma.hrnn.ThreePhaseHRNN.advance_unchecked` and ``advance_slope_unchecked`` call
:func:`activate`, numpy's ``tanh`` and :func:`transform` per update instead of some twenty numpy
calls on arrays of a few hundred neurons, whose fixed cost per call was most of the update
(docs/decisions.md 2026-12-20). The operations are the numpy ones, one neuron at a time and in
the same order (IEEE multiply and add, no fused multiply-add: numba compiles without fast-math),
so the results are the same bit for bit (``tests/test_hrnn.py`` holds it against the numpy form
kept in ``tests/reference_models.py``). The ``tanh`` stays numpy's: its SIMD form rounds a quarter
of its results differently from the C library's that numba would call.

Per neuron, at stress s and temperature T (thesis 3.12, 3.13, 3.17, 3.18):

* sigma_f = sigma_M+/- + a_f (T - T_f) f_A(k-1);  z_f/2 = chi_m (s - sigma_f) / 2;
  z_r/2 = z_f/2 + chi_m Delta sigma / 2;  z_a/2 = chi_a (T - T_f) / 2;
* S(z) = (1 + tanh(z/2)) / 2 for S_f, f_A(k) and S_r;
* ``thesis`` rule: f_M+(k) = S_f + f_M+(k-1) (S_r - S_f), clipped to [0, 1];
  ``rate_independent``: f_M+(k) = min(max(f_M+(k-1), S_f), S_r);
* with ``keep_slope``: d f_M+(k) / d s, from S' = chi_m (1 - tanh^2) / 4.

:func:`fraction_means` (the logged phase means, every control period) sums neuron by neuron, so
it is not bit for bit numpy's ``einsum`` (SIMD lanes) but within a few ulps of it.
"""

from __future__ import annotations

import math

import numba
import numpy as np

__all__ = ["activate", "fraction_means", "transform", "SATURATED"]

SATURATED = 22.0
"""|z/2| from which tanh(z/2) is +-1 in float64 (numpy's reaches it at 18.99 on this stack).
:mod:`twin.sma.load_line_kernel` compiles it in: numba's cache of that file does not see a change
made here (clear ``__pycache__`` after changing it)."""


@numba.njit(cache=True, nogil=True)
def activate(  # noqa: PLR0913 (the network's arrays, passed without a wrapper object)
    stress: np.ndarray,
    temperature: np.ndarray,
    f_a: np.ndarray,
    t_f: np.ndarray,
    a_f: np.ndarray,
    sigma_twinned: np.ndarray,
    half_chi_width: np.ndarray,
    half_chi_m: float,
    half_chi_a: float,
    z_f: np.ndarray,
    z_a: np.ndarray,
    z_r: np.ndarray,
    unsaturated: np.ndarray,
    where: np.ndarray,
) -> int:
    """tanh(z_f/2), tanh(z_a/2), tanh(z_r/2) at ``stress`` and ``temperature`` (3.12, 3.13, 3.17,
    3.18) where they are +-1, and the other half-activations gathered for numpy's ``tanh``.

    The neuron arrays are (tendons, neurons); ``stress`` is (tendons or 1, neurons or 1) and
    ``temperature`` (tendons or 1, 1): a length-1 axis broadcasts, as in numpy. A half-activation
    with |z/2| >= ``SATURATED`` gets tanh = +-1 here (what numpy's gives: 1 - tanh(22) is 1e-19,
    far below half an ulp of 1); the others go to ``unsaturated[:m]``, their places to
    ``where[:m]`` (:func:`transform` puts their tanh back). Returns m.
    """
    n_batch, n = f_a.shape
    s_rows, s_cols = stress.shape
    t_rows = temperature.shape[0]
    m = 0
    for b in range(n_batch):
        t = temperature[min(b, t_rows - 1), 0]
        sb = min(b, s_rows - 1)
        for k in range(n):
            dt = t - t_f[b, k]
            zf = dt * a_f[b, k]
            z_a[b, k] = dt * half_chi_a
            zf = zf * f_a[b, k]
            zf = zf + sigma_twinned[b, k]
            zf = stress[sb, min(k, s_cols - 1)] - zf
            zf = zf * half_chi_m
            z_f[b, k] = zf
            z_r[b, k] = zf + half_chi_width[b, k]
        for j in range(3):
            z = z_f if j == 0 else (z_a if j == 1 else z_r)
            for k in range(n):
                v = z[b, k]
                if v >= SATURATED:
                    z[b, k] = 1.0
                elif v <= -SATURATED:
                    z[b, k] = -1.0
                else:
                    unsaturated[m] = v
                    where[m] = (j * n_batch + b) * n + k
                    m += 1
    return m


@numba.njit(cache=True, nogil=True)
def transform(  # noqa: PLR0913
    t_f: np.ndarray,
    t_a: np.ndarray,
    t_r: np.ndarray,
    f_a: np.ndarray,
    f_m: np.ndarray,
    quarter_chi_m: float,
    rate_independent: bool,
    keep_slope: bool,
    x_a: np.ndarray,
    d_f_m: np.ndarray,
    d_f_m_f_a: np.ndarray,
    unsaturated: np.ndarray,
    where: np.ndarray,
    m: int,
) -> None:
    """The new (f_A, f_M+) in place from the activations' tanh (t_f, t_a, t_r), once the
    ``unsaturated[:m]`` that :func:`activate` gathered (now their tanh) are back in place; with
    ``keep_slope`` also d f_M+ / d stress into ``d_f_m``, its product with the new f_A into
    ``d_f_m_f_a`` and x_A = (1 - f_M+) f_A (3.15) into ``x_a``, as ``f_A - f_M+ f_A``."""
    n_batch, n = f_m.shape
    for i in range(m):
        code = where[i]
        j, rest = divmod(code, n_batch * n)
        b, k = divmod(rest, n)
        z = t_f if j == 0 else (t_a if j == 1 else t_r)
        z[b, k] = unsaturated[i]
    for b in range(n_batch):
        for k in range(n):
            tf = t_f[b, k]
            tr = t_r[b, k]
            prev = f_m[b, k]
            f_a[b, k] = (t_a[b, k] + 1.0) * 0.5
            d_f = 0.0
            d_r = 0.0
            if keep_slope:  # S' = chi_m (1 - tanh^2) / 4
                d_f = tf * tf
                d_r = tr * tr
                d_f = 1.0 - d_f
                d_r = 1.0 - d_r
                d_f = d_f * quarter_chi_m
                d_r = d_r * quarter_chi_m
            if rate_independent:
                s_f = (tf + 1.0) * 0.5
                s_r = (tr + 1.0) * 0.5
                new = s_f if s_f > prev or math.isnan(s_f) else prev  # np.maximum
                new = s_r if s_r < new or math.isnan(s_r) else new  # np.minimum
                f_m[b, k] = new
                if keep_slope:
                    d_f = d_f * (1.0 if s_f > prev else 0.0)
                    d_r = d_r * (1.0 if prev > s_r else 0.0)
                    d_f = d_f + d_r
            else:
                tr = tr - tf
                tr = tr * prev
                tr = tr + tf
                new = (tr + 1.0) * 0.5
                new = 1.0 if new > 1.0 else new  # np.minimum(f, 1) (NaN kept)
                new = 0.0 if new < 0.0 else new
                f_m[b, k] = new
                if keep_slope:
                    d_r = d_r - d_f
                    d_r = d_r * prev
                    d_f = d_f + d_r
            if keep_slope:
                a = f_a[b, k]
                d_f_m[b, k] = d_f
                d_f_m_f_a[b, k] = d_f * a
                x_a[b, k] = a - new * a


@numba.njit(cache=True, nogil=True)
def fraction_means(
    w2: np.ndarray,
    f_m: np.ndarray,
    f_a: np.ndarray,
    wd2: np.ndarray,
    wa2: np.ndarray,
    out: np.ndarray,
) -> np.ndarray:
    """The w^2-weighted means of (x_M+, x_A, x_M+/-) per network row into ``out`` (3, rows).

    x_M+ = f_M+, x_A = f_A - f_M+ f_A (3.14, 3.15), the fixed neurons' weights ``wd2`` (always
    M+) and ``wa2`` (always austenite) added; x_M+/- = sum w^2 - the other two sums (3.16). A
    network of zero weight gives the plain sums (total taken as 1). Sums run neuron by neuron.
    """
    for b in range(w2.shape[0]):
        s_w = 0.0
        s_m = 0.0
        s_a = 0.0
        for k in range(w2.shape[1]):
            w = w2[b, k]
            fm = f_m[b, k]
            fa = f_a[b, k]
            s_w += w
            s_m += w * fm
            s_a += w * (fa - fm * fa)
        total = s_w + wd2[b] + wa2[b]
        if not total > 0.0:
            total = 1.0
        out[0, b] = (s_m + wd2[b]) / total
        out[1, b] = (s_a + wa2[b]) / total
        out[2, b] = (s_w - s_m - s_a) / total
    return out
