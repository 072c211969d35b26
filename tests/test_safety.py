"""Tests of twin.io.safety: clamp, NaN, pair exclusion, temperature cut, invalid measurement."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from twin.errors import InvalidInput, InvalidParameter
from twin.io.safety import OVER_TEMPERATURE_BITS, SafetyFlag, SafetyGuard
from twin.params import ThermalParams, TwinParams

C = 273.15
COOL = np.full(4, 25.0 + C)
duties = st.lists(
    st.one_of(st.floats(-3.0, 3.0), st.just(float("nan")), st.just(float("inf"))),
    min_size=4,
    max_size=4,
)


def test_default_limit_comes_from_thermal_params():
    guard = SafetyGuard.from_params(TwinParams())
    assert guard.temperature_limit_c == ThermalParams().temperature_limit_c == 90.0
    assert guard.temperature_limit_k == pytest.approx(363.15)
    hot = SafetyGuard.from_params(ThermalParams(temperature_limit_c=70.0))
    assert hot.temperature_limit_c == 70.0


def test_nominal_duty_passes_unchanged_with_no_flags():
    guard = SafetyGuard()
    d, flags = guard.apply([0.3, 0.0, 0.0, 0.7], 0.0, COOL)
    np.testing.assert_array_equal(d, [0.3, 0.0, 0.0, 0.7])
    assert flags == 0


@given(req=duties, valid=st.booleans())
def test_output_is_always_finite_in_range_and_one_tendon_per_pair(req, valid):
    guard = SafetyGuard()
    d, flags = guard.apply(req, 0.0, COOL, measurement_valid=valid)
    assert np.all(np.isfinite(d)) and np.all((d >= 0.0) & (d <= 1.0))
    assert d[0] * d[1] == 0.0 and d[2] * d[3] == 0.0
    assert isinstance(flags, int)


def test_clamp_and_nan_are_flagged_and_nan_tendon_gets_zero():
    guard = SafetyGuard()
    d, flags = guard.apply([1.7, 0.0, float("nan"), 0.0], 0.0, COOL)
    np.testing.assert_array_equal(d, [1.0, 0.0, 0.0, 0.0])
    assert flags & SafetyFlag.DUTY_CLAMPED and flags & SafetyFlag.DUTY_NAN
    d, flags = guard.apply([-0.2, 0.0, 0.0, 0.0], 0.02, COOL)
    np.testing.assert_array_equal(d, np.zeros(4))
    assert flags == SafetyFlag.DUTY_CLAMPED


def test_pair_conflict_keeps_the_larger_and_zeroes_the_other():
    guard = SafetyGuard()
    d, flags = guard.apply([0.2, 0.5, 0.6, 0.1], 0.0, COOL)
    np.testing.assert_array_equal(d, [0.0, 0.5, 0.6, 0.0])
    assert flags & SafetyFlag.PAIR_CONFLICT
    d, _ = guard.apply([0.4, 0.4, 0.0, 0.0], 0.02, COOL)
    np.testing.assert_array_equal(d, np.zeros(4))  # exact tie: neither


def test_temperature_cut_at_limit_and_resume_only_below_hysteresis():
    guard = SafetyGuard(temperature_limit_c=90.0, hysteresis_k=2.0)
    req = [0.8, 0.0, 0.5, 0.0]
    t = [25.0, 25.0, 25.0, 25.0]
    trace = []
    for k, temp in enumerate([85.0, 89.9, 90.0, 91.0, 89.0, 88.5, 88.0, 87.0, 89.9, 90.0]):
        t[0] = temp
        d, flags = guard.apply(req, k * 0.02, np.array(t) + C)
        trace.append((d[0], bool(flags & SafetyFlag.OVER_TEMP_XZP)))
        assert d[2] == 0.5  # the other tendon is untouched
        assert not flags & (SafetyFlag.OVER_TEMP_YZP | SafetyFlag.OVER_TEMP_XZM)
    on, off = (0.8, False), (0.0, True)
    assert trace == [on, on, off, off, off, off, on, on, on, off]
    assert guard.events["OVER_TEMP_XZP"] == 2
    assert guard.flagged_steps["OVER_TEMP_XZP"] == 5


def test_each_tendon_has_its_own_over_temperature_bit():
    guard = SafetyGuard()
    for i, bit in enumerate(OVER_TEMPERATURE_BITS):
        temps = COOL.copy()
        temps[i] = 95.0 + C
        guard.reset()
        d, flags = guard.apply(np.eye(4)[i] * 0.5, 0.0, temps)
        assert flags == bit and d[i] == 0.0


def test_nan_temperature_cuts_that_tendon_and_is_flagged():
    guard = SafetyGuard()
    temps = COOL.copy()
    temps[3] = np.nan
    d, flags = guard.apply([0.0, 0.0, 0.0, 0.6], 0.0, temps)
    assert d[3] == 0.0 and flags & SafetyFlag.TEMPERATURE_INVALID


def test_invalid_measurement_holds_last_safe_duty_then_zeroes_after_max_hold():
    guard = SafetyGuard(invalid_measurement="hold", max_hold_s=0.1)
    guard.apply([0.4, 0.0, 0.0, 0.2], 0.0, COOL)
    d, flags = guard.apply([1.0, 0.0, 1.0, 0.0], 0.02, COOL, measurement_valid=False)
    np.testing.assert_array_equal(d, [0.4, 0.0, 0.0, 0.2])
    assert flags == SafetyFlag.MEASUREMENT_INVALID
    d, flags = guard.apply([1.0, 0.0, 1.0, 0.0], 0.2, COOL, measurement_valid=False)
    np.testing.assert_array_equal(d, np.zeros(4))
    assert flags & SafetyFlag.HOLD_EXPIRED
    d, flags = guard.apply([0.1, 0.0, 0.0, 0.0], 0.22, COOL)  # valid again: request passes
    np.testing.assert_array_equal(d, [0.1, 0.0, 0.0, 0.0])
    assert flags == 0


def test_invalid_measurement_in_zero_mode_sends_zero():
    guard = SafetyGuard(invalid_measurement="zero")
    guard.apply([0.4, 0.0, 0.0, 0.2], 0.0, COOL)
    d, flags = guard.apply([0.4, 0.0, 0.0, 0.2], 0.02, COOL, measurement_valid=False)
    np.testing.assert_array_equal(d, np.zeros(4))
    assert flags == SafetyFlag.MEASUREMENT_INVALID


def test_held_duty_is_still_cut_by_the_temperature_limit():
    guard = SafetyGuard(max_hold_s=None)
    guard.apply([0.9, 0.0, 0.0, 0.0], 0.0, COOL)
    hot = COOL.copy()
    hot[0] = 92.0 + C
    d, flags = guard.apply([0.9, 0.0, 0.0, 0.0], 0.02, hot, measurement_valid=False)
    assert d[0] == 0.0 and flags & SafetyFlag.OVER_TEMP_XZP


def test_estop_latches_until_cleared():
    guard = SafetyGuard()
    guard.estop("operator")
    for k in range(3):
        d, flags = guard.apply([0.5, 0.0, 0.5, 0.0], k * 0.02, COOL)
        np.testing.assert_array_equal(d, np.zeros(4))
        assert flags & SafetyFlag.ESTOP
    assert guard.summary()["estop"] == "operator"
    guard.clear_estop()
    d, flags = guard.apply([0.5, 0.0, 0.5, 0.0], 0.1, COOL)
    assert flags == 0 and d[0] == 0.5


def test_slew_limit_bounds_the_duty_change_per_second():
    guard = SafetyGuard(max_slew_per_s=1.0)
    guard.apply(np.zeros(4), 0.0, COOL)
    d, flags = guard.apply([1.0, 0.0, 0.0, 0.0], 0.1, COOL)
    assert d[0] == pytest.approx(0.1) and flags & SafetyFlag.SLEW_LIMITED


def test_without_temperatures_no_cut_is_applied():
    guard = SafetyGuard()
    d, flags = guard.apply([0.5, 0.0, 0.0, 0.0], 0.0, None)
    assert d[0] == 0.5 and flags == 0


def test_summary_counts_onsets_and_steps_for_summary_json():
    guard = SafetyGuard()
    for k in range(4):
        guard.apply([2.0, 0.0, 0.0, 0.0], k * 0.02, COOL)
    guard.apply([0.5, 0.0, 0.0, 0.0], 0.08, COOL)
    guard.apply([2.0, 0.0, 0.0, 0.0], 0.10, COOL)
    s = guard.summary()
    assert s["events"] == {"DUTY_CLAMPED": 2}
    assert s["flagged_steps"] == {"DUTY_CLAMPED": 5}
    assert s["steps"] == 6


def test_flag_bits_are_distinct_single_bits_with_documented_values():
    values = [f.value for f in SafetyFlag if f.value]
    assert len(set(values)) == len(values)
    assert all(v & (v - 1) == 0 for v in values)
    assert SafetyFlag.DUTY_CLAMPED == 1 and SafetyFlag.OVER_TEMP_XZP == 256
    assert [int(b) for b in OVER_TEMPERATURE_BITS] == [256, 512, 1024, 2048]


def test_wrong_shapes_and_bad_options_raise():
    guard = SafetyGuard()
    with pytest.raises(InvalidInput, match="shape"):
        guard.apply([0.1, 0.2, 0.3], 0.0)
    with pytest.raises(InvalidInput, match="temperatures_k"):
        guard.apply(np.zeros(4), 0.0, [300.0])
    with pytest.raises(InvalidParameter, match="invalid_measurement"):
        SafetyGuard(invalid_measurement="keep")
    with pytest.raises(InvalidParameter, match="hysteresis_k"):
        SafetyGuard(hysteresis_k=-1.0)
