"""One implicit series-HRNN update solved on the structure's load line, compiled (numba).

The Twin's hot loop (:class:`twin.sma.coupling.ImplicitSeriesUpdate`) solves, per tendon, sigma =
g(sigma) = max(0, (eps - s (sigma - sigma0) - X(sigma)) / C(sigma)): the network advanced at sigma
from its present state (thesis 3.12/3.13 with the thresholds 3.17/3.18), its linearisation eps = C
sigma + X (3.19, 3.23), the structure's give s (``structure_compliance``). This module is that
solve in one call: the predictor sigma0, then per tendon safeguarded Newton steps inside the
bracket the residual's signs have shown, with bisection where Newton leaves the bracket or the
bracket does not halve in two moves (docs/decisions.md 2026-12-19), each tendon re-evaluated only
while it is off the tolerance.

Numerically it is the arithmetic of :mod:`twin.sma.hrnn_kernel` and of the numpy sums it replaces,
with two differences, each within a few ulps: ``tanh`` is the C library's (numpy's SIMD ``tanh``
rounds a quarter of its results differently), and the weighted sums run neuron by neuron (numpy's
``einsum`` sums in SIMD lanes). The Python form it replaced is kept as the reference
(``tests/reference_models.py``, ``PythonSeriesUpdate``); docs/decisions.md 2026-12-20.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from twin.sma.hrnn_kernel import SATURATED

__all__ = ["load_line_compliance", "solve_load_line"]


@numba.njit(cache=True, nogil=True, inline="always")
def _tanh(v: float) -> float:
    if v >= SATURATED:
        return 1.0
    if v <= -SATURATED:
        return -1.0
    return math.tanh(v)


@numba.njit(cache=True, nogil=True)
def _evaluate(  # noqa: PLR0913 (the network's arrays, passed without a wrapper object)
    b: int,
    stress: float,
    temperature: float,
    before: np.ndarray,
    state: np.ndarray,
    t_f: np.ndarray,
    a_f: np.ndarray,
    sigma_twinned: np.ndarray,
    half_chi_width: np.ndarray,
    w2: np.ndarray,
    half_chi_m: float,
    half_chi_a: float,
    quarter_chi_m: float,
    rate_independent: bool,
) -> tuple[float, float, float, float]:
    """Tendon ``b`` advanced from ``before`` at (``stress``, ``temperature``) into ``state``
    (f_A, f_M+, x_A, f_M+', f_A f_M+'); returns the weighted sums (f_M+, x_A, f_M+', f_A f_M+')."""
    s_fm = 0.0
    s_xa = 0.0
    s_dfm = 0.0
    s_dfa = 0.0
    for k in range(t_f.shape[1]):
        dt = temperature - t_f[b, k]
        zf = dt * a_f[b, k]
        za = dt * half_chi_a
        zf = zf * before[0, b, k]
        zf = zf + sigma_twinned[b, k]
        zf = stress - zf
        zf = zf * half_chi_m
        zr = zf + half_chi_width[b, k]
        tf = _tanh(zf)
        ta = _tanh(za)
        tr = _tanh(zr)
        prev = before[1, b, k]
        fa = (ta + 1.0) * 0.5
        d_f = (1.0 - tf * tf) * quarter_chi_m
        d_r = (1.0 - tr * tr) * quarter_chi_m
        if rate_independent:  # f_M+(k) = min(max(f_M+(k-1), S_f), S_r)
            s_f = (tf + 1.0) * 0.5
            s_r = (tr + 1.0) * 0.5
            new = s_f if s_f > prev or math.isnan(s_f) else prev
            new = s_r if s_r < new or math.isnan(s_r) else new
            d_f = d_f * (1.0 if s_f > prev else 0.0) + d_r * (1.0 if prev > s_r else 0.0)
        else:  # 3.12, clipped to [0, 1]
            new = ((tr - tf) * prev + tf + 1.0) * 0.5
            new = 1.0 if new > 1.0 else new
            new = 0.0 if new < 0.0 else new
            d_f = d_f + (d_r - d_f) * prev
        xa = fa - new * fa
        state[0, b, k] = fa
        state[1, b, k] = new
        state[2, b, k] = xa
        state[3, b, k] = d_f
        state[4, b, k] = d_f * fa
        w = w2[b, k]
        s_fm += w * new
        s_xa += w * xa
        s_dfm += w * d_f
        s_dfa += w * (d_f * fa)
    return s_fm, s_xa, s_dfm, s_dfa


@numba.njit(cache=True, nogil=True)
def solve_load_line(  # noqa: PLR0913, PLR0915 (one solve, its arrays and its bracket)
    strain: np.ndarray,
    temperature: np.ndarray,
    sigma0: np.ndarray,
    compliance: np.ndarray,
    before: np.ndarray,
    state: np.ndarray,
    t_f: np.ndarray,
    a_f: np.ndarray,
    sigma_twinned: np.ndarray,
    half_chi_width: np.ndarray,
    w2: np.ndarray,
    c_const: np.ndarray,
    wd2: np.ndarray,
    dinv: float,
    eps_t: float,
    half_chi_m: float,
    half_chi_a: float,
    quarter_chi_m: float,
    rate_independent: bool,
    tolerance_pa: float,
    max_rounds: int,
    sigma_out: np.ndarray,
    g_out: np.ndarray,
    c_out: np.ndarray,
    x_out: np.ndarray,
) -> tuple[int, int, float]:
    """Solve every tendon's load line from the state ``before`` ((f_A, f_M+) x tendons x neurons,
    left untouched); the network's new state goes to ``state`` (the five rows of
    :class:`twin.sma.hrnn.ThreePhaseHRNN`), the stress used to ``sigma_out``, g at the new state (the
    next predictor) to ``g_out`` and its linearisation (C, X) to ``c_out``, ``x_out``.

    Returns (network evaluations, single-tendon evaluations, the largest |r| left) [-, -, Pa]: the
    predictor counts once and every tendon; a corrector round once and the tendons it moves.
    """
    n = strain.shape[0]
    r = np.empty(n)
    slope = np.empty(n)
    for b in range(n):
        sigma_out[b] = sigma0[b]
    evaluations = 0
    tendon_evaluations = 0
    lo = np.zeros(n)
    hi = np.full(n, np.inf)
    lo_seen = np.zeros(n, dtype=np.bool_)
    width_1 = np.full(n, np.inf)
    width_2 = np.full(n, np.inf)
    moved = np.ones(n, dtype=np.bool_)
    worst = 0.0
    for round_ in range(max_rounds + 1):
        evaluations += 1
        for b in range(n):
            if not moved[b]:
                continue
            tendon_evaluations += 1
            s_b = sigma_out[b]
            s_fm, s_xa, s_dfm, s_dfa = _evaluate(
                b, s_b, temperature[b], before, state, t_f, a_f, sigma_twinned,
                half_chi_width, w2, half_chi_m, half_chi_a, quarter_chi_m, rate_independent,
            )  # fmt: skip
            c = c_const[b] + dinv * s_xa
            x = eps_t * (s_fm + wd2[b])
            dc = -dinv * s_dfa
            dx = eps_t * s_dfm
            s = compliance[b]
            g = max((strain[b] - s * (s_b - sigma0[b]) - x) / c, 0.0)
            slope[b] = 1.0 + (s + dx + g * dc) / c if g > 0.0 else 1.0
            r[b] = s_b - g
            g_out[b] = g
            c_out[b] = c
            x_out[b] = x
        worst = 0.0
        for b in range(n):
            worst = max(worst, abs(r[b]))
        if not worst > tolerance_pa or round_ == max_rounds:
            break
        for b in range(n):  # the next round's stresses, per tendon off the tolerance
            r_b = r[b]
            moved[b] = abs(r_b) > tolerance_pa
            if not moved[b]:
                continue
            s_b = sigma_out[b]
            if r_b < 0.0:
                lo[b] = max(lo[b], s_b)
                lo_seen[b] = True
            else:
                hi[b] = min(hi[b], s_b)
            step = s_b - r_b / slope[b]
            if lo_seen[b] and hi[b] < np.inf:
                # bisect where Newton leaves the bracket or the bracket did not halve in two
                # moves (at a kink of the clamps one side's slope misleads: Brent's rule)
                width = hi[b] - lo[b]
                if not lo[b] < step < hi[b] or width > 0.5 * width_2[b]:
                    step = 0.5 * (lo[b] + hi[b])
                width_2[b] = width_1[b]
                width_1[b] = width
            elif step <= 0.0:  # above the root, nothing seen below: g(sigma) in [0, sigma)
                step = s_b - r_b
            sigma_out[b] = step
    return evaluations, tendon_evaluations, worst


@numba.njit(cache=True, nogil=True)
def load_line_compliance(
    jacobian: np.ndarray,
    dof_stiffness: np.ndarray,
    tendon_stiffness: np.ndarray,
    area_over_length_m: float,
    out: np.ndarray,
) -> np.ndarray:
    """The load line's slope s per tendon [1/Pa] into ``out`` (returned): the quasi-static strain
    a tendon gives per unit of its own stress through the chain and the other tendons' springs.

    s_i = (A / L) J_i (D + sum_{j != i} k_j J_j^T J_j)^-1 J_i^T, by Woodbury from P = J D^-1 J^T
    (n x n): M = P - P K^1/2 (I + K^1/2 P K^1/2)^-1 K^1/2 P, the inner matrix factored by Cholesky
    (symmetric positive definite: I plus a Gram matrix), then tendon i's own spring taken out by
    Sherman-Morrison, m_ii / (1 - k_i m_ii). ``jacobian`` d l / d q (n, nv) [m/rad],
    ``dof_stiffness`` (nv,) [N m/rad], ``tendon_stiffness`` (n,) [N/m], zero for a slack wire.
    """
    n, nv = jacobian.shape
    p = np.zeros((n, n))
    for i in range(n):
        for j in range(i, n):
            acc = 0.0
            for d in range(nv):
                acc += jacobian[i, d] * jacobian[j, d] / dof_stiffness[d]
            p[i, j] = acc
            p[j, i] = acc
    kh = np.empty(n)
    for i in range(n):
        kh[i] = math.sqrt(tendon_stiffness[i])
    chol = np.zeros((n, n))  # I + K^1/2 P K^1/2 = chol chol^T
    for i in range(n):
        for j in range(i + 1):
            acc = kh[i] * p[i, j] * kh[j] + (1.0 if i == j else 0.0)
            for m in range(j):
                acc -= chol[i, m] * chol[j, m]
            chol[i, j] = math.sqrt(acc) if i == j else acc / chol[j, j]
    y = np.empty(n)
    for i in range(n):
        # m_ii = p_ii - v^T (I + K^1/2 P K^1/2)^-1 v with v = K^1/2 P e_i: one forward solve
        quad = 0.0
        for a in range(n):
            acc = kh[a] * p[a, i]
            for m in range(a):
                acc -= chol[a, m] * y[m]
            y[a] = acc / chol[a, a]
            quad += y[a] * y[a]
        m_ii = p[i, i] - quad
        out[i] = m_ii / (1.0 - tendon_stiffness[i] * m_ii) * area_over_length_m
    return out
