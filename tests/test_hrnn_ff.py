"""The HRNN feed-forward controller (thesis 4.3): the algorithm on its own model as the plant,
the dead zone, real-time bounds, its wiring into the command line."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from controllers.hrnn_ff import (
    RESIDUAL_FEEDFORWARD,
    FeedForwardSettings,
    HrnnFeedForwardController,
    PlaneFeedForward,
)
from controllers.pid import PidGains
from controllers.registry import make_controller
from twin.app.cli import main
from twin.errors import InvalidParameter
from twin.measurement import Reference, TipMeasurement
from twin.params import load_params
from twin.sma.identify import PairModel, save_pair_model
from twin.sma.material import load_material
from twin.sma.pcb import PairGeometry
from twin.thermal.twolag import TwoLagThermal

PARAMS = load_params()
TS = 0.02


@pytest.fixture(scope="module")
def wire_model() -> PairModel:
    """The default wire as both tendons of the xz pair: the model is the plant (thesis 4.4).

    With the thesis' update (3.12), as identified plane models have: the controller's
    semi-implicit pair stepper refuses the rate-independent one."""
    wire = load_material().replace(update_rule="thesis").stacked(2)
    return PairModel("xz", wire, PairGeometry.from_params(PARAMS))


def _close_on_model(model: PairModel, ff: PlaneFeedForward, theta_ref_deg, seconds: float):  # type: ignore[no-untyped-def]
    """Drive the model itself (the plant) with the controller's duties through 2.22."""
    ambient = PARAMS.thermal.ambient_temperature_k
    plant = model.stepper()
    plant.install(ambient, ambient)
    thermal = TwoLagThermal(PARAMS.thermal, 2)
    theta, duty = [], []
    for k in range(round(seconds / TS)):
        u = ff.update(k * TS, math.radians(theta_ref_deg(k * TS)))
        duty.append(u)
        theta.append(plant.theta_rad)
        thermal.step_duty(u, TS)
        plant.advance(*(float(v) for v in thermal.temperature_k))
    return np.arange(len(theta)) * TS, np.degrees(theta), np.array(duty)


def test_step_on_its_own_model_meets_the_thesis_figures(wire_model):
    """Thesis 4.4.1 (model as plant): rise about 7.5 s, no overshoot, within the 0.5 deg dead
    zone, xz- barely used; equations.md's re-implementation: t90 = 5.0 s, |e| <= 0.44 deg."""
    ff = PlaneFeedForward(wire_model, PARAMS.thermal)
    t, theta, duty = _close_on_model(wire_model, ff, lambda t: 50.0, 50.0)
    t90 = t[np.argmax(theta >= 45.0)]
    assert t90 <= 7.5
    assert theta.max() <= 50.0 + 1.0
    assert np.max(np.abs(theta[t > 40.0] - 50.0)) <= 0.5 + 0.05
    assert duty[:, 1].max() <= 0.05  # the passive tendon is barely (here: never) heated


def test_a_reference_inside_the_dead_zone_holds_the_temperatures(wire_model):
    ff = PlaneFeedForward(wire_model, PARAMS.thermal)
    assert np.all(ff.update(0.0, math.radians(0.4)) == 0.0)  # straight, cold: hold = 0
    ff.thermal.reset(np.array([320.0, 300.0]))
    ff.observer.install(320.0, 300.0)
    u = ff.update(0.0, ff.observer.theta_rad + math.radians(0.3))  # same instant: no cooling
    rise = np.array([320.0, 300.0]) - PARAMS.thermal.ambient_temperature_k
    np.testing.assert_allclose(u, rise / 78.0, rtol=1e-3)  # u = T-hat / c (4.5)


def test_the_residual_feed_forwards_dead_zone_holds_its_last_command(wire_model):
    """hrnn-ff+pi's dead zone (RESIDUAL_FEEDFORWARD) is bumpless: entering it with T-hat still
    below T_ff keeps the command u = T_ff / c, where the thesis' hold u = T-hat / c steps it down
    by the lag; both run the same look-ahead until then (docs/decisions.md 2026-12-22)."""
    assert RESIDUAL_FEEDFORWARD.dead_zone_hold == "command"
    bumpless = PlaneFeedForward(wire_model, PARAMS.thermal, RESIDUAL_FEEDFORWARD)
    thesis = PlaneFeedForward(
        wire_model,
        PARAMS.thermal,
        dataclasses.replace(RESIDUAL_FEEDFORWARD, dead_zone_hold="temperature"),
    )
    last = np.zeros(2)
    for k in range(round(40.0 / TS)):  # the feed-forward alone, its observer as the angle
        u_bumpless = bumpless.update(k * TS, math.radians(30.0))
        u_thesis = thesis.update(k * TS, math.radians(30.0))
        if bumpless.in_dead_zone:
            break
        np.testing.assert_array_equal(u_bumpless, u_thesis)
        last = u_bumpless
    assert bumpless.in_dead_zone and thesis.in_dead_zone and last[0] > 0.0
    np.testing.assert_array_equal(u_bumpless, last)  # the command from before the dead zone
    before = u_bumpless
    rise = thesis.thermal.temperature_k - PARAMS.thermal.ambient_temperature_k
    np.testing.assert_allclose(u_thesis, rise / 78.0)  # the thesis' hold, T-hat / c
    assert u_thesis[0] < u_bumpless[0] - 1e-3  # ... which is a step down: T-hat lags T_ff
    for j in range(1, 50):  # held while the reference stays inside the dead zone
        np.testing.assert_array_equal(bumpless.update((k + j) * TS, math.radians(30.0)), before)
    with pytest.raises(InvalidParameter, match="dead_zone_hold"):
        FeedForwardSettings(dead_zone_hold="duty")


def test_without_the_lag_term_the_command_is_the_static_t_ff_over_c(wire_model):
    """K_temp = 0 (hrnn-ff+pi's RESIDUAL_FEEDFORWARD): u = T_ff / c (4.5) while the estimate
    lags; Table 4.1's K_temp = 0.04 adds 0.04 (T_ff - T-hat) on top (4.7)."""
    assert RESIDUAL_FEEDFORWARD.k_temp_per_k == 0.0
    static = PlaneFeedForward(wire_model, PARAMS.thermal, RESIDUAL_FEEDFORWARD)
    lagged = PlaneFeedForward(  # Table 4.1's K_temp, the same look-ahead budget
        wire_model, PARAMS.thermal, dataclasses.replace(RESIDUAL_FEEDFORWARD, k_temp_per_k=0.04)
    )
    ambient, c = PARAMS.thermal.ambient_temperature_k, 78.0
    for k in range(200):
        u_static = static.update(k * TS, math.radians(40.0))
        u_lagged = lagged.update(k * TS, math.radians(40.0))
        t_ff = static.feedforward_k.get(0)
        if t_ff is not None and static.search is None:
            break
    assert t_ff is not None and lagged.feedforward_k.get(0) == t_ff
    np.testing.assert_allclose(u_static, [(t_ff - ambient) / c, 0.0], rtol=1e-12)
    t_hat = float(lagged.thermal.temperature_k[0])
    assert t_hat < t_ff - 5.0  # still heating: the lag term is large
    np.testing.assert_allclose(u_lagged[0], min(1.0, u_static[0] + 0.04 * (t_ff - t_hat)))
    with pytest.raises(InvalidParameter, match="k_temp_per_k"):
        FeedForwardSettings(k_temp_per_k=-0.01)
    with pytest.raises(InvalidParameter, match="k_temp_per_k"):
        FeedForwardSettings(k_temp_per_k=float("nan"))


def test_the_look_ahead_never_exceeds_its_budget_per_period(wire_model):
    """Every period's look-ahead work is bounded, even where a hot passive tendon cools several
    kelvin per look-ahead step (an increment's sub-steps then spill into the next period)."""
    settings = FeedForwardSettings(search_steps_per_period=10)
    ff = PlaneFeedForward(wire_model, PARAMS.thermal, settings)
    calls = [0]
    step = ff._lookahead.step

    def counted(tp: float, tm: float) -> float:
        calls[0] += 1
        return step(tp, tm)

    ff._lookahead.step = counted  # type: ignore[method-assign]
    per_period, found = [], []
    reference = [50.0] * 250 + [5.0] * 300  # heat xz+, then hand over to xz- with xz+ hot
    for k, r in enumerate(reference):
        calls[0] = 0
        ff.update(k * TS, math.radians(r))
        per_period.append(calls[0])
        found.append(dict(ff.feedforward_k))
    assert max(per_period) <= 10
    assert sum(per_period) > 1000  # the look-ahead did run, over many periods
    assert any(0 in f for f in found[:250]) and any(1 in f for f in found[250:])


def test_the_controller_needs_both_planes_and_names_the_command_without_models(wire_model):
    with pytest.raises(InvalidParameter, match="catheter-twin identify"):
        make_controller("hrnn-ff")
    with pytest.raises(InvalidParameter, match="yz"):
        HrnnFeedForwardController({"xz": wire_model}, PARAMS.thermal)


def test_missing_or_mismatched_model_files_give_one_line_naming_identify(
    tmp_path, capsys, wire_model
):
    out = tmp_path / "run"
    args = ["run", "planar-step", "--controller", "hrnn-ff", "--sensor", "truth"]
    assert main([*args, "--hrnn-models", str(tmp_path), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "catheter-twin identify --plane xz" in err[0]
    save_pair_model(tmp_path / "hrnn_xz.npz", wire_model)
    save_pair_model(tmp_path / "hrnn_yz.npz", wire_model)  # an xz model under the yz name
    assert main([*args, "--hrnn-models", str(tmp_path), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "plane 'xz', not 'yz'" in err[0] and "identify --plane yz" in err[0]
    assert not out.exists()


def test_hrnn_ff_plus_pi_corrects_the_residual_on_the_twin(tmp_path, wire_model):
    """On the MuJoCo twin (not the model): the PI on the residual brings the step in."""
    from twin.app.compose import run_on_twin
    from twin.run.scenarios import planar_step_scenario

    for plane in ("xz", "yz"):
        m = PairModel(plane, wire_model.neurons, wire_model.geometry)
        save_pair_model(tmp_path / f"hrnn_{plane}.npz", m)
    summary = run_on_twin(
        planar_step_scenario(duration_s=16.0),
        PARAMS,
        tmp_path / "run",
        "hrnn-ff+pi",
        sensor="truth",
        hrnn_models=tmp_path,
    )
    assert summary["controller"] == "hrnn-ff+pi" and summary["complete"]
    assert summary["rise_time_s"] <= 7.5
    assert summary["overshoot_deg"] <= 1.0


def test_hrnn_ff_uses_no_measurement(wire_model):
    models = {p: PairModel(p, wire_model.neurons, wire_model.geometry) for p in ("xz", "yz")}
    a = HrnnFeedForwardController(models, PARAMS.thermal)
    b = HrnnFeedForwardController(models, PARAMS.thermal)
    ref = Reference(math.radians(40.0), math.radians(90.0))
    for k in range(50):
        good = TipMeasurement.invalid(k * TS, "no tip")
        other = TipMeasurement.invalid(k * TS, "another reason")
        np.testing.assert_array_equal(a.update(k * TS, good, ref), b.update(k * TS, other, ref))


def test_hrnn_models_without_an_hrnn_controller_is_refused(tmp_path, capsys):
    out = tmp_path / "run"
    args = ["run", "planar-step", "--controller", "pi", "--hrnn-models", str(tmp_path)]
    assert main([*args, "--out", str(out)]) == 2
    assert "--hrnn-models goes with an hrnn-* controller" in capsys.readouterr().err
    assert not out.exists()


def _camera_runs(scenario, folder, names, **options):  # type: ignore[no-untyped-def]
    """``scenario`` through the cameras (no video) once per controller name: name -> summary."""
    from twin.app.compose import run_on_twin

    return {
        name: run_on_twin(
            scenario, PARAMS, folder / name, name, sensor="camera", video=False, **options
        )
        for name in names
    }


@pytest.fixture(scope="module")
def camera_planar_steps(tmp_path_factory):  # type: ignore[no-untyped-def]
    """The planar step through the cameras with the shipped models and with the thesis PID."""
    from twin.run.scenarios import planar_step_scenario

    folder = tmp_path_factory.mktemp("planar-steps")
    return _camera_runs(planar_step_scenario(), folder, ("hrnn-ff", "hrnn-ff+pi", "pid-thesis"))


@pytest.mark.slow
@pytest.mark.render
def test_camera_planar_step_with_the_packaged_models(camera_planar_steps):
    """Thesis Fig 4.5 on the twin through the cameras, with the shipped models: the feed-forward
    alone rises within 7.5 s, does not overshoot, settles within 0.5 deg (measured 3.24 s, 0.58
    deg, 0.38 deg on the fixed-tendon plant and its models; it settled 0.7 deg high on the
    spatial-tendon one, docs/decisions.md 2026-12-20) and never heats xz-; with the PI on the
    residual it meets the thesis' step bars."""
    ff, ffpi = camera_planar_steps["hrnn-ff"], camera_planar_steps["hrnn-ff+pi"]
    assert ff["rise_time_s"] <= 7.5
    assert ff["overshoot_deg"] <= 1.0
    assert ff["settled"] and ff["steady_state_error_theta_deg"] <= 0.5
    assert ff["energy_j"]["xz-"] == 0.0
    assert ffpi["rise_time_s"] <= 7.5
    assert ffpi["settled"] and ffpi["steady_state_error_theta_deg"] <= 0.5
    assert ffpi["energy_j"]["xz-"] <= 0.5


@pytest.mark.slow
@pytest.mark.render
def test_camera_planar_step_feed_forward_plus_pi_does_not_overshoot(camera_planar_steps):
    """The thesis' 1 deg overshoot bar for hrnn-ff+pi too (measured 0.07 deg). With the lag term
    of (4.7) kept beside the PI's P term the duty saturated at the last frame before arrival and
    the bend ran on 1.51 deg (docs/decisions.md 2026-12-19)."""
    assert camera_planar_steps["hrnn-ff+pi"]["overshoot_deg"] <= 1.0


@pytest.mark.slow
@pytest.mark.render
def test_camera_planar_step_feed_forward_keeps_xz_plus_cooler_than_the_pid(camera_planar_steps):
    """Thesis Figs 4.10-4.12 through the cameras: the thesis PID ((4.8) as written, its
    integrator winding up while the duty saturates) overshoots widely and heats xz+ well above
    the feed-forward's peak (measured 11.6 deg, 72.3 C against 0.58 deg, 66.7 C). With the lab's
    conditional integration the same gains overshot 0.10 deg and peaked at 66.5 C: the thesis'
    result is its integrator's (docs/decisions.md 2026-12-20)."""
    ff, pid = camera_planar_steps["hrnn-ff"], camera_planar_steps["pid-thesis"]
    assert pid["overshoot_deg"] > 5.0 > ff["overshoot_deg"]
    assert ff["max_temperature_c"]["xz+"] + 3.0 < pid["max_temperature_c"]["xz+"]


def _model_plane_plant(model: PairModel):  # type: ignore[no-untyped-def]
    """A plane plant for controllers.tuning: the model itself heated through 2.22."""
    from controllers.decoupling import split_pair

    ambient = PARAMS.thermal.ambient_temperature_k

    def factory():  # type: ignore[no-untyped-def]
        plant = model.stepper()
        plant.install(ambient, ambient)
        thermal = TwoLagThermal(PARAMS.thermal, 2)

        def step(u: float) -> float:
            plus, minus = split_pair(u)
            thermal.step_duty(np.clip([float(plus), float(minus)], 0.0, 1.0), TS)
            plant.advance(*(float(v) for v in thermal.temperature_k))
            return float(plant.theta_rad)

        return step

    return factory


def test_the_tuning_loop_is_the_deployed_hrnn_ff_plus_pi(wire_model):
    """controllers.tuning.feedforward_in_the_loop runs the residual PI exactly as the deployed
    hrnn-ff+pi does (the feed-forward inside the PI's saturation, T-hat on its own command), so
    gains tuned with it mean the same in the controller: same plant, same trajectory, bit for
    bit."""
    from controllers.tuning import feedforward_in_the_loop, simulate_step

    gains = PidGains(kp=20.0, ki=5.0)
    reference = math.radians(40.0)
    plant = _model_plane_plant(wire_model)
    factory, command = feedforward_in_the_loop(
        plant, PlaneFeedForward(wire_model, PARAMS.thermal, RESIDUAL_FEEDFORWARD), TS
    )
    tuned = simulate_step(factory, gains, reference, duration_s=12.0, ts_s=TS, feedforward=command)

    models = {p: PairModel(p, wire_model.neurons, wire_model.geometry) for p in ("xz", "yz")}
    ctrl = HrnnFeedForwardController(models, PARAMS.thermal, residual_gains=gains)
    step = plant()
    y = step(0.0)
    ys, us = [], []
    for k in range(len(tuned.t_s)):
        ys.append(y)
        m = TipMeasurement(k * TS, True, theta_rad=abs(y), phi_rad=math.copysign(math.pi / 2, y))
        duty = ctrl.update(k * TS, m, Reference(reference, math.pi / 2))
        assert max(duty[2], duty[3]) < 1e-12  # the yz plane rests (cos(pi/2) is 6e-17)
        us.append(duty[0] - duty[1])
        y = step(float(duty[0] - duty[1]))
    np.testing.assert_allclose(ys, tuned.y, rtol=0, atol=1e-12)
    np.testing.assert_allclose(us, tuned.u, rtol=0, atol=1e-12)
    assert tuned.y.max() > 0.9 * reference  # it did move the model


def test_the_feed_forward_of_hrnn_ff_plus_pi_is_a_function_of_the_reference_alone(wire_model):
    """With the PI on the residual the HRNN part stays a feed-forward: its T-hat integrates its
    own command (not the sum), so the PI's correction never feeds back into it. Were T-hat to
    follow the applied sum, the dead zone's hold u = T-hat / c would integrate the PI's output,
    a second integrator in series with the PI's (the step then settled 0.03-0.28 deg off instead
    of 0.01-0.07 on seeds 1-3 through the cameras; docs/decisions.md 2026-12-17)."""
    models = {p: PairModel(p, wire_model.neurons, wire_model.geometry) for p in ("xz", "yz")}
    with_pi = HrnnFeedForwardController(models, PARAMS.thermal, residual_gains=PidGains(30.0, 5.0))
    alone = HrnnFeedForwardController(models, PARAMS.thermal, RESIDUAL_FEEDFORWARD)
    ref = Reference(math.radians(40.0), math.pi / 2)
    differ = False
    for k in range(400):
        m = TipMeasurement(k * TS, True, theta_rad=math.radians(0.05 * k), phi_rad=math.pi / 2)
        u_pi = with_pi.update(k * TS, m, ref)
        u_ff = alone.update(k * TS, m, ref)
        differ |= not np.allclose(u_pi, u_ff)
        for a, b in zip(with_pi.planes, alone.planes, strict=True):
            np.testing.assert_array_equal(a.duty, b.duty)
            np.testing.assert_array_equal(a.thermal.temperature_k, b.thermal.temperature_k)
    assert differ  # the PI did act


@pytest.fixture(scope="module")
def camera_circles_seed_2(tmp_path_factory):  # type: ignore[no-untyped-def]
    """The thesis circle through the cameras, scatter seed 2 (seen by neither the tuning nor the
    identification), with hrnn-ff+pi and the tuned PI."""
    from twin.run.scenarios import make_scenario

    folder = tmp_path_factory.mktemp("circles")
    return _camera_runs(make_scenario("circle"), folder, ("hrnn-ff+pi", "pi"), plots=False, seed=2)


@pytest.mark.slow
@pytest.mark.render
def test_camera_circle_feed_forward_plus_pi_beats_the_tuned_pi_on_an_unseen_seed(
    camera_circles_seed_2,
):
    """Issue 11's bar on the circle: hrnn-ff+pi more accurate than the tuned PI in phi, with less
    energy and a lower peak temperature (measured: phi 1.11 vs 1.68 deg, 75.0 vs 97.3 J, 67.4 vs
    72.7 C; its real-time budget is the bench's business: hrnn_ff_ms_p99)."""
    ffpi, pi = camera_circles_seed_2["hrnn-ff+pi"], camera_circles_seed_2["pi"]
    assert ffpi["rms_error_phi_deg"] <= pi["rms_error_phi_deg"]
    assert sum(ffpi["energy_j"].values()) < sum(pi["energy_j"].values())
    assert max(ffpi["max_temperature_c"].values()) < max(pi["max_temperature_c"].values())


@pytest.mark.slow
@pytest.mark.render
def test_camera_circle_feed_forward_plus_pi_meets_the_theta_bar_on_an_unseen_seed(
    camera_circles_seed_2,
):
    """Issue 6's circle bar, RMS theta <= 1 deg, for hrnn-ff+pi (measured 0.940 deg). Not a
    comparison with the tuned PI on theta: the PI's RMS theta on this circle moves between 0.79
    and 1.16 deg with the load-line solve's numerics alone (its tolerance 5e2-5e4 Pa, Newton or
    regula falsi), where hrnn-ff+pi stays at 0.939-0.941 (docs/decisions.md 2026-12-19, "The
    load-line solve by Newton")."""
    assert camera_circles_seed_2["hrnn-ff+pi"]["rms_error_theta_deg"] <= 1.0


@pytest.fixture(scope="module")
def camera_steps_seed_3(tmp_path_factory):  # type: ignore[no-untyped-def]
    """The thesis step (60, 45) through the cameras, scatter seed 3 (seen by neither the tuning
    nor the identification), with hrnn-ff+pi and the tuned PI: name -> (summary, hold window of
    the log: true theta, measured theta, reference [deg])."""
    from twin.records.log import read_log
    from twin.run.scenarios import make_scenario

    folder = tmp_path_factory.mktemp("steps")
    names = ("hrnn-ff+pi", "pi")
    summaries = _camera_runs(make_scenario("step"), folder, names, plots=False, seed=3)
    runs = {}
    for name in names:
        log, _ = read_log(folder / name / "log.h5")
        hold = log["t_s"] >= log["t_s"][-1] - 10.0  # the summary's steady-state window
        window = tuple(log[k][hold] for k in ("theta_deg", "theta_measured_deg", "theta_ref_deg"))
        runs[name] = (summaries[name], window)
    return runs


def _mean_abs(a, b):  # type: ignore[no-untyped-def]
    return float(np.mean(np.abs(a - b)))


@pytest.mark.slow
@pytest.mark.render
def test_camera_step_feed_forward_plus_pi_holds_the_measured_tip_closer_than_the_tuned_pi(
    camera_steps_seed_3,
):
    """Issue 11's bar on the step, unseen seed 3: hrnn-ff+pi settles sooner than the tuned PI,
    with a lower peak temperature, and holds the angle the cameras measure, the only one feedback
    can act on, closer to the reference (measured: 5.6 vs 8.7 s, 69.2 vs 69.4 C; steady-state
    error of the measured theta 0.002-0.005 vs 0.020-0.023 deg over three draws, and smaller on
    all nine draws of seeds 1-3; docs/decisions.md 2026-12-22)."""
    (ffpi, (_, ffpi_measured, ref)), (pi, (_, pi_measured, _)) = (
        camera_steps_seed_3["hrnn-ff+pi"],
        camera_steps_seed_3["pi"],
    )
    assert ffpi["settling_time_s"] < pi["settling_time_s"]
    assert max(ffpi["max_temperature_c"].values()) < max(pi["max_temperature_c"].values())
    assert _mean_abs(ffpi_measured, ref) < _mean_abs(pi_measured, ref)


@pytest.mark.slow
@pytest.mark.render
def test_camera_step_true_error_of_feed_forward_plus_pi_exceeds_the_pis_by_less_than_the_tracker(
    camera_steps_seed_3,
):
    """The true steady-state theta error of hrnn-ff+pi exceeds the tuned PI's by less than the
    tracker's own error at that pose: the two end at the cameras' resolution (the tracker reads
    theta 0.002-0.016 deg high at the end of these runs). Measured on seed 3: 0.013 vs 0.015 deg,
    tracker 0.012 deg; the worst of the unseen seeds, 2: 0.032 vs 0.018, tracker 0.016. A residual
    integrator that hunts on the hysteresis (Ki doubled: 0.05-0.15 deg) fails it (docs/
    decisions.md 2026-12-22)."""
    (ffpi, (ffpi_true, ffpi_measured, _)), (pi, _) = (
        camera_steps_seed_3["hrnn-ff+pi"],
        camera_steps_seed_3["pi"],
    )
    tracker_error = _mean_abs(ffpi_measured, ffpi_true)
    excess = ffpi["steady_state_error_theta_deg"] - pi["steady_state_error_theta_deg"]
    assert excess < tracker_error
