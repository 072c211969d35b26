"""Tests of controllers.decoupling: plane errors (4.1-4.4) and the antagonistic split (2.8.1)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from controllers.decoupling import (
    angle_difference,
    duty_to_planes,
    measurement_planes,
    plane_errors,
    planes_to_duty,
    reference_planes,
    split_pair,
    wrap_to_pi,
)
from twin.errors import InvalidInput
from twin.measurement import Reference, TipMeasurement

finite = st.floats(-5.0, 5.0, allow_nan=False)
angles = st.floats(-10.0, 10.0, allow_nan=False)


def meas(theta: float, phi: float) -> TipMeasurement:
    return TipMeasurement(t_s=0.0, valid=True, theta_rad=theta, phi_rad=phi)


def test_plane_errors_follow_4_3_and_4_4():
    ref = Reference(theta_rad=math.radians(60), phi_rad=math.radians(45))
    m = meas(math.radians(50), math.radians(30))
    e_xz, e_yz = plane_errors(ref, m)
    assert e_xz == pytest.approx(
        math.radians(60) * math.sin(math.radians(45)) - math.radians(50) * 0.5
    )
    assert e_yz == pytest.approx(
        math.radians(60) * math.cos(math.radians(45))
        - math.radians(50) * math.cos(math.radians(30))
    )


def test_pure_xz_bend_projects_onto_xz_only():
    # phi = 90 deg bends towards +x (the xz+ tendon), architecture.md base frame
    xz, yz = reference_planes(Reference(theta_rad=0.7, phi_rad=math.pi / 2))
    assert xz == pytest.approx(0.7)
    assert yz == pytest.approx(0.0, abs=1e-15)


@given(phi_a=angles, phi_b=angles)
def test_straight_tube_has_no_plane_angle_whatever_its_phi(phi_a, phi_b):
    assert measurement_planes(meas(0.0, phi_a)) == (0.0, 0.0)
    ref = Reference(theta_rad=0.4, phi_rad=phi_b)
    assert plane_errors(ref, meas(0.0, phi_a)) == pytest.approx(reference_planes(ref))


@given(theta=st.floats(0.0, 2.0), phi=angles, k=st.integers(-3, 3))
def test_plane_errors_are_blind_to_phi_wrap_around(theta, phi, k):
    ref = Reference(theta_rad=theta, phi_rad=phi)
    e = plane_errors(ref, meas(theta, phi + 2.0 * math.pi * k))
    assert e == pytest.approx((0.0, 0.0), abs=1e-9)


def test_plane_errors_across_the_pi_seam_are_small():
    # phi = 179 deg measured vs 181 deg (= -179) requested: a 2 deg orientation error, not 358
    ref = Reference(theta_rad=1.0, phi_rad=math.radians(181))
    e_xz, e_yz = plane_errors(ref, meas(1.0, math.radians(179.0)))
    assert math.hypot(e_xz, e_yz) == pytest.approx(2.0 * math.sin(math.radians(1.0)))


def test_invalid_measurement_cannot_be_projected():
    with pytest.raises(InvalidInput, match="invalid"):
        measurement_planes(TipMeasurement.invalid(1.0, "no tip"))


@given(u=finite)
def test_split_never_drives_both_tendons_and_keeps_the_command(u):
    plus, minus = split_pair(u)
    assert plus >= 0.0 and minus >= 0.0
    assert plus == 0.0 or minus == 0.0
    assert plus - minus == u


def test_split_sends_negative_command_to_minus_tendon_as_magnitude():
    assert split_pair(-0.3) == (0.0, 0.3)
    assert split_pair(0.3) == (0.3, 0.0)
    assert split_pair(0.0) == (0.0, 0.0)


@given(u_xz=finite, u_yz=finite)
def test_planes_to_duty_is_saturated_split_in_tendon_order(u_xz, u_yz):
    d = planes_to_duty(u_xz, u_yz)
    assert d.shape == (4,)
    assert np.all((d >= 0.0) & (d <= 1.0))
    assert d[0] * d[1] == 0.0 and d[2] * d[3] == 0.0
    assert duty_to_planes(d) == pytest.approx((np.clip(u_xz, -1, 1), np.clip(u_yz, -1, 1)))
    # the float form is split_pair's rule, clipped
    np.testing.assert_array_equal(
        d, np.clip(np.concatenate([split_pair(u_xz), split_pair(u_yz)]), 0, 1)
    )
    raw = planes_to_duty(u_xz, u_yz, saturate=False)
    np.testing.assert_array_equal(raw, np.concatenate([split_pair(u_xz), split_pair(u_yz)]))


def test_planes_to_duty_order_is_xzp_xzm_yzp_yzm():
    np.testing.assert_array_equal(planes_to_duty(0.2, -0.4), [0.2, 0.0, 0.0, 0.4])
    np.testing.assert_array_equal(planes_to_duty(-1.5, 2.0), [0.0, 1.0, 1.0, 0.0])
    np.testing.assert_array_equal(planes_to_duty(-1.5, 2.0, saturate=False), [0.0, 1.5, 2.0, 0.0])


def test_nan_plane_command_is_refused():
    with pytest.raises(InvalidInput, match="finite"):
        planes_to_duty(float("nan"), 0.0)
    with pytest.raises(InvalidInput, match="finite"):
        planes_to_duty(0.0, float("-inf"))


@given(a=angles)
def test_wrap_to_pi_range_and_identity(a):
    w = float(wrap_to_pi(a))
    assert -math.pi < w <= math.pi
    assert math.sin(w) == pytest.approx(math.sin(a), abs=1e-9)
    assert math.cos(w) == pytest.approx(math.cos(a), abs=1e-9)


def test_angle_difference_takes_the_short_way_round():
    assert float(angle_difference(math.radians(179), math.radians(-179))) == pytest.approx(
        math.radians(-2)
    )
    assert float(wrap_to_pi(-math.pi)) == pytest.approx(math.pi)


@given(theta=st.floats(0.0, 3.0), phi=st.floats(-7.0, 7.0))
def test_the_float_plane_projection_is_the_kinematics_one(theta, phi):
    """The controllers' scalar projection against the foundation's vectorised one (2.33/2.34)."""
    from twin.kinematics import plane_angles

    xz, yz = plane_angles(theta, phi)
    want = (
        pytest.approx(float(xz), rel=1e-15, abs=1e-300),
        pytest.approx(float(yz), rel=1e-15, abs=1e-300),
    )
    assert reference_planes(Reference(theta, phi)) == want
    m = TipMeasurement(t_s=0.0, valid=True, tip_m=(0.0, 0.0, 0.1), theta_rad=theta, phi_rad=phi)
    assert measurement_planes(m) == want
