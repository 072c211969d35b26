"""Tests of controllers.pid: (4.8), anti-windup, derivative on measurement, hold, tuning."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

from controllers.controller import ControllerFlag
from controllers.pid import (
    THESIS_GAINS,
    PidController,
    PidGains,
    PlanePid,
    temperature_feedforward,
)
from controllers.tuning import (
    Fopdt,
    TrackingTask,
    TuningCost,
    identify_fopdt,
    imc_gains,
    max_sensitivity,
    plane_plant,
    simulate_step,
    simulate_tracking,
    sine_reference,
    thermal_surrogate_plant,
    tune,
    ziegler_nichols,
)
from twin.errors import InvalidInput, InvalidParameter
from twin.measurement import Reference, TipMeasurement

TS = 0.02


def fopdt_plant(gain: float, tau_s: float, dead_s: float, ts_s: float = TS):
    """Exact zero-order-hold FOPDT: y(k+1) = a y(k) + K (1 - a) u(k - d), d = dead / ts."""
    a = math.exp(-ts_s / tau_s)
    d = round(dead_s / ts_s)

    def factory():
        y = 0.0
        queue = [0.0] * d

        def step(u: float) -> float:
            nonlocal y
            queue.append(u)
            y = a * y + gain * (1.0 - a) * queue.pop(0)
            return y

        return step

    return factory


def test_pid_difference_equation_matches_hand_computed_thesis_sequence():
    # (4.8), Ts = 0.02: u = Kp e + Ki Ts sum(e) + Kd (e(k) - e(k-1)) / Ts; constant r, no filter
    g = PidGains(kp=0.5, ki=2.0, kd=0.01)
    pid = PlanePid(g, ts_s=TS, derivative_filter_s=0.0, u_min=-100, u_max=100)
    r = 1.0
    ys = [0.0, 0.1, 0.3, 0.2, 0.6]
    # hand-computed: e = 1, .9, .7, .8, .4 ; sum = 1, 1.9, 2.6, 3.4, 3.8
    # u0 = .5 + .04*1 + 0           = 0.54   (first sample: no derivative)
    # u1 = .45 + .04*1.9 + .01*(-.1)/.02 = .45 + .076 - .05 = 0.476
    # u2 = .35 + .104 + .01*(-.2)/.02 = .35 + .104 - .1 = 0.354
    # u3 = .40 + .136 + .01*(.1)/.02 = .40 + .136 + .05 = 0.586
    # u4 = .20 + .152 + .01*(-.4)/.02 = .20 + .152 - .2 = 0.152
    expected = [0.54, 0.476, 0.354, 0.586, 0.152]
    got = [pid.update(r, y, k * TS) for k, y in enumerate(ys)]
    np.testing.assert_allclose(got, expected, atol=1e-12)


def test_thesis_gains_are_the_thesis_numbers_per_degree():
    per_deg = math.pi / 180.0
    assert THESIS_GAINS.kp * per_deg == pytest.approx(0.1143)
    assert THESIS_GAINS.ki * per_deg == pytest.approx(0.02)
    assert THESIS_GAINS.kd * per_deg == pytest.approx(0.05)


def test_derivative_filter_follows_first_order_lowpass_of_measurement():
    g = PidGains(kp=0.0, ki=0.0, kd=1.0)
    tf = 0.08
    pid = PlanePid(g, derivative_filter_s=tf, u_min=-1e9, u_max=1e9)
    pid.update(0.0, 0.0, 0.0)
    alpha = TS / (tf + TS)
    yf = 0.0
    for k in range(1, 6):
        yf_new = yf + alpha * (1.0 - yf)
        assert pid.update(0.0, 1.0, k * TS) == pytest.approx(-(yf_new - yf) / TS)
        yf = yf_new


def test_reference_step_gives_no_derivative_kick():
    g = PidGains(kp=0.3, ki=0.5, kd=2.0)
    pid = PlanePid(g, derivative_filter_s=0.0, u_min=-100, u_max=100)
    for k in range(5):
        pid.update(0.0, 0.2, k * TS)
    before = pid.update(0.0, 0.2, 5 * TS)
    after = pid.update(1.0, 0.2, 6 * TS)
    # only P and the integration step see the unit step; derivative on error would add kd/Ts = 100
    assert after - before == pytest.approx(g.kp * 1.0 + g.ki * TS * (1.0 - 0.2))


def test_repeated_camera_sample_does_not_spike_the_derivative():
    # camera at 5 Hz, loop at 50 Hz: the same sample for 10 control steps
    g = PidGains(kp=0.0, ki=0.0, kd=1.0)
    pid = PlanePid(g, derivative_filter_s=0.0, u_min=-1e9, u_max=1e9)
    pid.update(0.0, 0.0, 0.0)
    outs = [pid.update(0.0, 0.5, 0.2) for _ in range(10)]
    # slope over the sample interval 0.2 s, held while the sample repeats
    np.testing.assert_allclose(outs, -0.5 / 0.2)


@pytest.mark.parametrize("method", ["conditional", "back-calculation"])
def test_anti_windup_bounds_the_integrator_and_recovers_quickly(method):
    g = PidGains(kp=0.5, ki=5.0)
    pid = PlanePid(g, anti_windup=method)
    naive = PlanePid(g, anti_windup="none")
    for k in range(500):  # 10 s of an unreachable reference: error 1 rad, output saturated
        pid.update(1.0, 0.0, k * TS)
        naive.update(1.0, 0.0, k * TS)
    assert abs(pid.integral) <= 1.0 + 1e-9
    assert naive.integral > 20.0  # the guard really is needed
    # the reference drops below the measurement: a wound-up integrator would stay saturated
    steps_to_leave = []
    for ctrl in (pid, naive):
        for k in range(1000):
            if ctrl.update(0.0, 0.5, (500 + k) * TS) < 1.0:
                steps_to_leave.append(k)
                break
        else:
            steps_to_leave.append(1000)
    assert steps_to_leave[0] <= 5 < 50 < steps_to_leave[1]


def test_conditional_integration_flags_the_frozen_integrator_when_saturated():
    pid = PlanePid(PidGains(kp=10.0, ki=1.0))
    pid.update(1.0, 0.0, 0.0)
    pid.update(1.0, 0.0, TS)
    assert pid.flags & ControllerFlag.SATURATED
    assert pid.flags & ControllerFlag.INTEGRATOR_FROZEN


def test_invalid_measurement_holds_output_and_freezes_integrator():
    ctrl = PidController(PidGains(kp=0.5, ki=2.0), derivative_filter_s=0.0)
    ref = Reference(theta_rad=0.5, phi_rad=math.pi / 2)  # xz plane only
    m = TipMeasurement(t_s=0.0, valid=True, theta_rad=0.1, phi_rad=math.pi / 2)
    d1 = ctrl.update(0.0, m, ref)
    integ = ctrl.planes[0].integral
    for k in range(1, 20):
        d = ctrl.update(k * TS, TipMeasurement.invalid(k * TS, "no tip"), ref)
        np.testing.assert_array_equal(d, d1)
        assert ctrl.flags & ControllerFlag.HOLD_INVALID
    assert ctrl.planes[0].integral == integ


def test_before_any_valid_measurement_output_is_zero_and_flagged():
    ctrl = PidController(THESIS_GAINS)
    d = ctrl.update(0.0, TipMeasurement.invalid(0.0, "not measured yet"), Reference(1.0, 0.0))
    np.testing.assert_array_equal(d, np.zeros(4))
    assert ctrl.flags & ControllerFlag.NOT_MEASURED_YET


def test_bumpless_start_first_output_equals_initial_duty():
    start = np.array([0.3, 0.0, 0.0, 0.2])
    ctrl = PidController(PidGains(kp=1.0, ki=1.0, kd=0.5), initial_duty=start)
    m = TipMeasurement(t_s=0.0, valid=True, theta_rad=0.4, phi_rad=0.7)
    d = ctrl.update(0.0, m, Reference(0.9, -0.3))
    np.testing.assert_allclose(d, start, atol=1e-12)
    # and it integrates from there (not stuck)
    d2 = ctrl.update(
        TS, TipMeasurement(t_s=TS, valid=True, theta_rad=0.4, phi_rad=0.7), Reference(0.9, -0.3)
    )
    assert not np.allclose(d2, start)


def test_reset_clears_the_state():
    ctrl = PidController(PidGains(kp=1.0, ki=1.0))
    m = TipMeasurement(t_s=0.0, valid=True, theta_rad=0.1, phi_rad=1.0)
    first = ctrl.update(0.0, m, Reference(1.0, 1.0))
    for k in range(1, 30):
        ctrl.update(k * TS, m, Reference(1.0, 1.0))
    ctrl.reset()
    np.testing.assert_allclose(ctrl.update(0.0, m, Reference(1.0, 1.0)), first)


def test_bad_gains_and_options_raise_with_names():
    with pytest.raises(InvalidParameter, match="kp"):
        PidGains(kp=-1.0)
    with pytest.raises(InvalidParameter, match="anti_windup"):
        PlanePid(PidGains(1.0), anti_windup="clamp")
    with pytest.raises(InvalidParameter, match="ts_s"):
        PlanePid(PidGains(1.0), ts_s=0.0)


def test_temperature_feedforward_is_rise_over_c_with_sign():
    ff = temperature_feedforward(lambda a: 39.0 * a, full_duty_rise_k=78.0)
    assert ff(1.0) == pytest.approx(0.5)
    assert ff(-1.0) == pytest.approx(-0.5)
    assert ff(10.0) == 1.0
    pid = PlanePid(PidGains(kp=0.0), feedforward=ff)
    assert pid.update(1.0, 1.0, 0.0) == pytest.approx(0.5)


def test_pi_closed_loop_on_first_order_thermal_plant_has_zero_steady_state_error():
    # thermal-like plant: 1 rad per unit command, 5 s lag, 0.2 s delay; a PI, not hand-picked
    plant = fopdt_plant(1.0, 5.0, 0.2)
    res = simulate_step(plant, PidGains(kp=2.0, ki=0.8), reference_rad=0.6, duration_s=60.0)
    assert abs(res.final_error) < 1e-4
    assert abs(res.y[-1] - 0.6) < 1e-4
    # a pure P leaves the classic 1 / (1 + K Kp) offset: the integrator is what removes it
    p_only = simulate_step(plant, PidGains(kp=2.0), reference_rad=0.6, duration_s=60.0)
    assert p_only.final_error == pytest.approx(1.0 / 3.0, rel=1e-3)


def test_identify_fopdt_recovers_a_known_plant():
    model = identify_fopdt(fopdt_plant(2.0, 5.0, 1.0), step_command=0.5, duration_s=40.0)
    assert model.gain == pytest.approx(2.0, rel=0.01)
    assert model.time_constant_s == pytest.approx(5.0, rel=0.01)
    assert model.dead_time_s == pytest.approx(1.0, abs=0.03)


def test_ziegler_nichols_reaction_curve_rules():
    m = Fopdt(gain=2.0, time_constant_s=5.0, dead_time_s=1.0)
    pi = ziegler_nichols(m, "pi")
    assert (pi.kp, pi.ki, pi.kd) == pytest.approx((2.25, 2.25 * 0.3, 0.0))
    pid = ziegler_nichols(m, "pid")
    assert (pid.kp, pid.ki, pid.kd) == pytest.approx((3.0, 1.5, 1.5))


def test_tune_on_fopdt_improves_on_ziegler_nichols_and_settles():
    plant = fopdt_plant(2.0, 5.0, 1.0)
    res = tune(
        plant,
        "pi",
        step_command=0.3,
        reference_rad=0.5,
        identify_s=40.0,
        duration_s=40.0,
        max_evaluations=80,
    )
    assert res.model.gain == pytest.approx(2.0, rel=0.01)
    assert res.initial_gains.kp == pytest.approx(2.25, rel=0.03)
    assert res.cost < 0.5 * res.initial_cost  # ZN is known to be aggressive (quarter decay)
    assert res.max_sensitivity <= 1.7 + 0.02
    step = simulate_step(plant, res.gains, 0.5, duration_s=40.0)
    zn_step = simulate_step(plant, res.initial_gains, 0.5, duration_s=40.0)
    assert step.overshoot < 0.02 < 0.1 < zn_step.overshoot
    assert abs(step.final_error) < 1e-3


def test_tuned_pi_is_near_the_itae_optimal_pi_of_rovira_murrill_smith():
    # Known answer: ITAE-optimal PI for a set-point step on an FOPDT (Rovira, Murrill, Smith 1969):
    # K Kp = 0.586 (L/T)^-0.916, T/Ti = 1.03 - 0.165 L/T. Pure ITAE, no saturation.
    gain, tau, dead = 1.0, 5.0, 1.0
    plant = fopdt_plant(gain, tau, dead)
    res = tune(
        plant,
        "pi",
        step_command=1.0,
        reference_rad=1.0,
        identify_s=40.0,
        duration_s=40.0,
        cost=TuningCost(overshoot_weight=0.0, max_sensitivity=None),
        u_min=-1e6,
        u_max=1e6,
    )
    kp_ref = 0.586 * (dead / tau) ** -0.916 / gain
    ti_ref = tau / (1.03 - 0.165 * dead / tau)
    assert res.gains.kp == pytest.approx(kp_ref, rel=0.15)
    assert res.gains.kp / res.gains.ki == pytest.approx(ti_ref, rel=0.15)


@pytest.mark.slow
def test_surrogate_gains_reproduce_from_the_surrogate_plant():
    from controllers.pid import SURROGATE_GAINS

    for kind in ("pi", "pid"):
        res = tune(thermal_surrogate_plant(), kind)
        stored = SURROGATE_GAINS[kind]
        assert res.gains.kp == pytest.approx(stored.kp, rel=1e-3)
        assert res.gains.ki == pytest.approx(stored.ki, rel=1e-3)
        assert res.gains.kd == pytest.approx(stored.kd, rel=1e-3, abs=1e-9)


def test_max_sensitivity_matches_the_analytic_pure_delay_loop():
    # P on a pure delay K e^{-jwL}: |1 + L| is smallest (1 - K kp) where the phase is -pi.
    delay = Fopdt(gain=1.0, time_constant_s=1e-9, dead_time_s=1.0)
    assert max_sensitivity(delay, PidGains(kp=0.5), ts_s=1e-4) == pytest.approx(2.0, rel=1e-3)
    assert max_sensitivity(delay, PidGains(kp=0.2), ts_s=1e-4) == pytest.approx(1.25, rel=1e-3)
    # Ziegler-Nichols on L/T = 0.2 is far less robust than a mild PI
    m = Fopdt(gain=2.0, time_constant_s=5.0, dead_time_s=1.0)
    assert max_sensitivity(m, ziegler_nichols(m, "pi")) > 2.5
    assert max_sensitivity(m, PidGains(kp=0.3, ki=0.06)) < 1.3


def test_plane_plant_drives_one_plane_through_the_split_and_reads_its_angle():
    from twin.kinematics import bend_from_plane_angles

    gains = {"xz": 1.5, "yz": 0.5}  # different per plane so the wrong plane would be found
    a = math.exp(-TS / 2.0)
    seen = []

    def make():
        x = np.zeros(4)

        def step4(duty):
            nonlocal x
            seen.append(duty.copy())
            x = a * x + (1 - a) * duty
            th, ph = bend_from_plane_angles(
                gains["xz"] * (x[0] - x[1]), gains["yz"] * (x[2] - x[3])
            )
            return TipMeasurement(t_s=0.0, valid=True, theta_rad=float(th), phi_rad=float(ph))

        return step4

    for plane, idx in (("xz", 0), ("yz", 2)):
        seen.clear()
        model = identify_fopdt(plane_plant(make, plane), step_command=-0.4, duration_s=30.0)
        assert model.gain == pytest.approx(gains[plane], rel=0.01)
        assert model.time_constant_s == pytest.approx(2.0, rel=0.02)
        d = np.array(seen)
        assert np.all(d[:, idx + 1] == 0.4) and np.all(np.delete(d, idx + 1, axis=1) == 0)


def test_identify_fopdt_rejects_a_plant_that_does_not_move():
    with pytest.raises(InvalidInput, match="did not respond"):
        identify_fopdt(lambda: lambda u: 0.0, duration_s=1.0)


# ------------------------------------------------------------ tuning additions (controllers.tuning)


def test_max_sensitivity_of_an_unstable_loop_is_infinite():
    # P on K e^{-sL}/(1 + sT): the phase reaches -180 deg where |L| is still > 1 for a high kp
    m = Fopdt(gain=1.0, time_constant_s=1.0, dead_time_s=0.5)
    assert max_sensitivity(m, PidGains(kp=10.0), ts_s=1e-4) == math.inf
    assert math.isfinite(max_sensitivity(m, PidGains(kp=0.5), ts_s=1e-4))
    # an integrator far too fast: unstable although |S| on the axis may look small
    assert max_sensitivity(m, PidGains(kp=1.0, ki=100.0), ts_s=1e-4) == math.inf


def test_imc_gains_follow_the_lambda_rules_with_the_effective_delay():
    m = Fopdt(gain=2.0, time_constant_s=5.0, dead_time_s=0.3)
    lam, extra = 2.0, 0.1
    dead = 0.3 + 1.5 * TS + extra
    pi = imc_gains(m, "pi", lam, TS, extra)
    assert pi.kp == pytest.approx(5.0 / (2.0 * (lam + dead)))
    assert pi.kp / pi.ki == pytest.approx(5.0)
    pid = imc_gains(m, "pid", lam, TS, extra)
    assert pid.kp == pytest.approx((5.0 + dead / 2) / (2.0 * (lam + dead / 2)))
    assert pid.kd / pid.kp == pytest.approx(5.0 * dead / (10.0 + dead))
    # finite where Ziegler-Nichols is not useful: no dead time
    assert imc_gains(Fopdt(1.0, 10.0, 0.0), "pi").kp < 10.0
    with pytest.raises(InvalidParameter, match="closed_loop_time_s"):
        imc_gains(m, "pi", 0.0)


def test_sample_and_hold_updates_the_command_only_at_samples():
    plant = fopdt_plant(1.0, 2.0, 0.0)
    held = simulate_step(plant, PidGains(kp=0.5), 0.5, duration_s=4.0, sample_period_s=0.2)
    every = simulate_step(plant, PidGains(kp=0.5), 0.5, duration_s=4.0)
    # a P controller on a held sample: the command changes only every 10 periods
    changes = np.nonzero(np.diff(held.u))[0] + 1
    assert len(changes) > 5 and np.all(changes % 10 == 0)
    assert np.count_nonzero(np.diff(every.u)) > 100
    with pytest.raises(InvalidParameter, match="sample_period_s"):
        simulate_step(plant, PidGains(kp=0.5), 0.5, duration_s=1.0, sample_period_s=0.001)


def test_held_sample_gives_the_derivative_no_spikes_between_samples():
    plant = fopdt_plant(1.0, 2.0, 0.0)
    res = simulate_step(plant, PidGains(kp=0.2, kd=0.5), 0.5, duration_s=4.0, sample_period_s=0.2)
    assert np.all(np.nonzero(np.diff(res.u))[0] % 10 == 9)


def test_simulate_tracking_without_control_is_the_rms_of_the_reference():
    amplitude, period = 0.4, 10.0
    ref = sine_reference(amplitude, period)
    rms = simulate_tracking(fopdt_plant(1.0, 2.0, 0.0), PidGains(kp=0.0), ref, 2 * period)
    assert rms == pytest.approx(amplitude / math.sqrt(2), rel=1e-3)
    tracked = simulate_tracking(fopdt_plant(1.0, 2.0, 0.0), PidGains(kp=5.0, ki=5.0), ref, 20.0)
    assert tracked < 0.25 * rms


def test_tune_with_a_tracking_task_adds_its_cost():
    plant = fopdt_plant(1.0, 2.0, 0.1)
    task = TrackingTask(sine_reference(0.3, 10.0), 10.0, 0.3, weight=100.0)
    kwargs: dict[str, Any] = dict(
        identify_s=20.0, duration_s=10.0, max_evaluations=4, reference_rad=0.3
    )
    plain = tune(plant, "pi", initial_gains=PidGains(1.0, 0.5), **kwargs)
    both = tune(plant, "pi", initial_gains=PidGains(1.0, 0.5), tracking=task, **kwargs)
    rms = simulate_tracking(plant, PidGains(1.0, 0.5), task.reference, task.duration_s)
    assert both.initial_cost == pytest.approx(plain.initial_cost + 100.0 * rms / 0.3, rel=1e-9)
    with pytest.raises(InvalidParameter, match="not a 'pid'"):
        tune(plant, "pid", initial_gains=PidGains(1.0, 0.5), **kwargs)
