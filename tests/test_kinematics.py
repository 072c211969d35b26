"""Constant-curvature kinematics (thesis 2.23-2.34)."""

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from twin import kinematics as K

L = 0.132
A = 1.2e-3


def test_straight_tube_tip_is_on_the_axis():
    np.testing.assert_allclose(K.tip_position(0.0, 1.3, L), [0.0, 0.0, L], atol=1e-15)


def test_quarter_circle_tip_towards_plus_x_for_phi_90():
    tip = K.tip_position(math.pi / 2, math.pi / 2, L)
    r = L / (math.pi / 2)
    np.testing.assert_allclose(tip, [r, 0.0, r], atol=1e-12)


def test_tip_is_continuous_through_theta_zero():
    small = K.tip_position(1e-6, 0.0, L)
    np.testing.assert_allclose(small, [0.0, L * 0.5e-6, L], rtol=1e-9, atol=1e-15)


@given(st.floats(0.0, 3.0), st.floats(-math.pi + 1e-6, math.pi))
def test_inverse_recovers_theta_and_phi(theta, phi):
    th, ph = K.tip_to_bend(K.tip_position(theta, phi, L), L)
    assert th == pytest.approx(theta, abs=1e-9)
    if theta > 1e-6:
        assert math.remainder(ph - phi, 2 * math.pi) == pytest.approx(0.0, abs=1e-6)


@given(st.floats(0.0, 2.5), st.floats(-math.pi, math.pi))
def test_tip_rotation_z_axis_is_the_arc_tangent(theta, phi):
    eps = 1e-6
    p1 = K.point_at_arclength(theta, phi, L, L - eps)
    p2 = K.point_at_arclength(theta, phi, L, L)
    tangent = (p2 - p1) / np.linalg.norm(p2 - p1)
    np.testing.assert_allclose(K.tip_rotation(theta, phi)[:, 2], tangent, atol=1e-5)


def test_tendon_length_changes_follow_thesis_signs():
    dl = K.tendon_length_changes(0.5, math.pi / 2, A)
    np.testing.assert_allclose(dl, [-A * 0.5, A * 0.5, 0.0, 0.0], atol=1e-15)
    dl = K.tendon_length_changes(0.5, 0.0, A)
    np.testing.assert_allclose(dl, [0.0, 0.0, -A * 0.5, A * 0.5], atol=1e-15)


@given(st.floats(-2.0, 2.0), st.floats(-2.0, 2.0))
def test_plane_angles_round_trip(txz, tyz):
    th, ph = K.bend_from_plane_angles(txz, tyz)
    a, b = K.plane_angles(th, ph)
    assert a == pytest.approx(txz, abs=1e-12)
    assert b == pytest.approx(tyz, abs=1e-12)


def test_plane_angles_at_theta_zero_are_defined():
    th, ph = K.bend_from_plane_angles(0.0, 0.0)
    assert th == 0.0 and ph == 0.0


def test_vectorised_over_arrays():
    th = np.linspace(0, 1.5, 7)
    assert K.tip_position(th, 0.3, L).shape == (7, 3)
    assert K.tendon_length_changes(th, 0.3, A).shape == (7, 4)
