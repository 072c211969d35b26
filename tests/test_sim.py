"""The twin loop: determinism, scatter, stability, bad input, agreement with the PCB scheme."""

import math
import os
from pathlib import Path

import mujoco
import numpy as np
import pytest
from reference_models import (
    PythonSeriesUpdate,
    ReferenceLoop,
    independent_loop,
    reference_structure_compliance,
    trajectory_row,
)

from twin.errors import InvalidInput
from twin.model.physics import tendon_jacobian
from twin.params import TwinParams
from twin.sim.catheter import Twin
from twin.sma.coupling import STRESS_TOLERANCE_PA, install_prestrain, structure_compliance
from twin.sma.hrnn import ThreePhaseHRNN, ThreePhaseNeurons
from twin.sma.material import load_material

PARAMS = TwinParams()


def small_material(n: int = 40, seed: int = 1) -> ThreePhaseNeurons:
    """A thesis-like material (equations.md 2: T_f in [25, 45] C), small for fast tests."""
    r = np.random.default_rng(seed)
    return ThreePhaseNeurons(
        temperature_f_k=273.15 + r.uniform(25, 45, n),
        slope_pa_k=np.full(n, 3.5e6),
        sigma_twinned_pa=r.uniform(20e6, 40e6, n),
        width_pa=r.uniform(50e6, 70e6, n),
        weight=np.full(n, 1 / np.sqrt(n)),
    )


@pytest.fixture(scope="module")
def material():
    return small_material()


def run_periods(tw: Twin, duty, seconds: float) -> list:
    rows = []
    for _ in range(int(round(seconds / tw.control_period_s))):
        tw.step(np.asarray(duty, dtype=float))
        s = tw.state()
        rows.append(np.concatenate([s.tip_m, s.stress_pa, s.temperature_k]))
    return rows


def test_straight_pose_after_installation_holds_the_pretension(material):
    tw = Twin(PARAMS.replace(loop={"scatter": False}), material, seed=0)
    np.testing.assert_allclose(tw.stress_pa, PARAMS.tendon.pretension_pa, rtol=0.15)
    assert math.degrees(tw.bend()[0]) < 0.05
    np.testing.assert_allclose(tw.strain(), PARAMS.tendon.prestrain, atol=1e-5)


def test_same_seed_gives_bit_identical_logs(material):
    a = run_periods(Twin(PARAMS, material, seed=3), [0.8, 0, 0.3, 0], 3.0)
    b = run_periods(Twin(PARAMS, material, seed=3), [0.8, 0, 0.3, 0], 3.0)
    assert np.array_equal(np.array(a), np.array(b))


def test_different_seed_changes_the_scatter(material):
    a, b = Twin(PARAMS, material, seed=1), Twin(PARAMS, material, seed=2)
    assert not np.array_equal(a.prestrain, b.prestrain)
    assert not np.array_equal(a.hrnn.neurons.temperature_f_k, b.hrnn.neurons.temperature_f_k)
    off = Twin(PARAMS.replace(loop={"scatter": False}), material, seed=1)
    assert np.all(off.prestrain == PARAMS.tendon.prestrain)


def test_heating_one_tendon_bends_towards_it(material):
    tw = Twin(PARAMS, material, seed=0)
    run_periods(tw, [1.0, 0, 0, 0], 20.0)
    theta, phi = tw.bend()
    assert math.degrees(theta) > 40
    assert math.degrees(phi) == pytest.approx(90.0, abs=2.0)  # xz+ bends towards +x
    tw.reset(0)
    run_periods(tw, [0, 0, 1.0, 0], 20.0)
    theta, phi = tw.bend()
    assert math.degrees(theta) > 40 and abs(math.degrees(phi)) < 2.0


def test_full_duty_on_every_tendon_for_60_s_is_stable(material):
    tw = Twin(PARAMS, material, seed=0)
    rows = np.array(run_periods(tw, [1.0, 1.0, 1.0, 1.0], 60.0))
    assert np.all(np.isfinite(rows))
    stresses = rows[:, 3:7]
    assert np.all(stresses >= 0) and np.all(stresses < 1e9)


def test_random_duty_sequences_are_stable_and_bounded(material):
    rng = np.random.default_rng(7)
    tw = Twin(PARAMS, material, seed=0)
    for _ in range(30):
        rows = np.array(run_periods(tw, rng.uniform(0, 1, 4), 0.5))
        assert np.all(np.isfinite(rows))
        assert np.all(rows[:, 3:7] >= 0) and np.all(rows[:, 3:7] < 1e9)


@pytest.mark.parametrize(
    ("duty", "match"),
    [
        ([1.2, 0, 0, 0], r"duty of tendon xz\+ = 1.2: must be in \[0, 1\]"),
        ([0, math.nan, 0, 0], "duty of tendon xz- = nan"),
        ([0, 0, -0.1, 0], "duty of tendon yz\\+ = -0.1"),
        ([0, 0, 0], "expected 4 values"),
    ],
)
def test_bad_duty_is_rejected_before_stepping(material, duty, match):
    tw = Twin(PARAMS, material, seed=0)
    t0 = tw.time_s
    with pytest.raises(InvalidInput, match=match):
        tw.step(np.asarray(duty, dtype=float))
    assert tw.time_s == t0


def test_current_outside_range_is_rejected(material):
    tw = Twin(PARAMS, material, seed=0)
    with pytest.raises(InvalidInput, match="current of tendon xz\\+ = 0.5 A"):
        tw.step(current_a=np.array([0.5, 0, 0, 0]))


def test_slack_tendon_carries_no_compression(material):
    tw = Twin(PARAMS, material, seed=0)
    run_periods(tw, [1.0, 0, 0, 0], 10.0)
    assert tw.stress_pa[1] >= 0.0
    assert tw.data.ten_length[1] > tw._straight_length_m[1]  # the antagonist is stretched


def test_install_prestrain_reaches_target_with_pretension(material):
    h = ThreePhaseHRNN(material.stacked(4))
    target = np.array([0.042, 0.0425, 0.043, 0.0428])
    install_prestrain(h, target, np.full(4, 297.0), 10e6)
    c, x = h.linearisation()
    stress = (target - x) / c
    assert np.all(stress > 0) and np.all(stress <= 10e6 * 1.01)
    np.testing.assert_allclose(stress, 10e6, rtol=0.5)


@pytest.mark.parametrize(("active", "passive", "plane_sign"), [(0, 1, "xz"), (2, 3, "yz")])
def test_steady_bend_agrees_with_quasi_static_pcb_scheme(material, active, passive, plane_sign):
    """A slow heat/cool cycle of one tendon, antagonist passive: MuJoCo loop vs (3.62-3.71)."""
    from twin.sma.hrnn import ThreePhaseState
    from twin.sma.pcb import AntagonisticPair

    params = PARAMS.replace(loop={"scatter": False}, rig={"orientation": "none"})
    tw = Twin(params, material, seed=0)
    pair = AntagonisticPair(material, material, params)
    t_amb = params.thermal.ambient_temperature_k
    pair.reset(t_amb, t_amb)
    st = tw.hrnn.state
    for h, i in ((pair.plus, active), (pair.minus, passive)):
        h.set_state(ThreePhaseState(st.f_m[i], st.f_a[i], st.sigma_neuron_pa[i]))
    pair.solution = pair._solve()
    n = int(80.0 / tw.control_period_s)  # 80 s ramps up and down
    theta_twin, theta_pcb = [], []
    for k in range(2 * n + int(40 / tw.control_period_s)):
        u = min(k / n, max(0.0, 2.0 - k / n)) * 0.95
        duty = np.zeros(4)
        duty[active] = u
        tw.step(duty)
        if k % 25 == 0:
            temps = tw.thermal.temperature_k
            sol = pair.advance(float(temps[active]), float(temps[passive]))
            theta_xz, theta_yz = np.array(tw.bend()[0]) * np.array(
                [math.sin(tw.bend()[1]), math.cos(tw.bend()[1])]
            )
            theta_twin.append(theta_xz if plane_sign == "xz" else theta_yz)
            theta_pcb.append(sol.theta_rad)
    theta_twin_deg, theta_pcb_deg = np.degrees(theta_twin), np.degrees(theta_pcb)
    assert np.max(theta_pcb_deg) > 30  # the cycle bends the tube substantially
    np.testing.assert_allclose(theta_twin_deg, theta_pcb_deg, atol=1.5)


# --------------------------------------------------------------------------------------------
# The optimised loop against the loop as first written (issue 4: speed without other changes)
# --------------------------------------------------------------------------------------------


LOOP_STATE_TOLERANCE = {
    # absolute: the compiled load-line solve rounds tanh and its sums in the last bits
    # (twin/sma/load_line_kernel.py); measured over LOOP_SCENARIOS: qpos 1e-12 rad, qvel 1.2e-10
    # rad/s, stress 1.4e-4 Pa, f_M+ 3.6e-11, f_A 1e-16, stiffness 4.7e-9 N/m, rest length 2e-14 m,
    # temperatures equal. A planted error in a kernel is orders above these.
    "qpos": 1e-10,
    "qvel": 1e-8,
    "ctrl": 1e-9,
    "stress_pa": 1e-2,
    "temperature_k": 0.0,
    "f_m": 1e-9,
    "f_a": 1e-14,
    "tendon_stiffness": 1e-6,
    "tendon_lengthspring": 1e-12,
}


def loop_log(tw: Twin) -> dict[str, np.ndarray]:
    """Everything the loop leaves behind after a step."""
    return {
        "qpos": tw.data.qpos.copy(),
        "qvel": tw.data.qvel.copy(),
        "ctrl": tw.data.ctrl.copy(),
        "stress_pa": tw.stress_pa.copy(),
        "temperature_k": tw.thermal.temperature_k.copy(),
        "f_m": tw.hrnn.f_m.ravel().copy(),
        "f_a": tw.hrnn.f_a.ravel().copy(),
        "tendon_stiffness": tw.model.tendon_stiffness.copy(),
        "tendon_lengthspring": tw.model.tendon_lengthspring.ravel().copy(),
    }


def assert_same_loop_state(a: Twin, b: Twin, when: str = "") -> None:
    """The two loops' states equal to the last bits (:data:`LOOP_STATE_TOLERANCE`)."""
    got, want = loop_log(a), loop_log(b)
    for key, tol in LOOP_STATE_TOLERANCE.items():
        err = float(np.max(np.abs(got[key] - want[key]))) if got[key].size else 0.0
        assert err <= tol, f"{when}{key} off by {err:.3g} (tolerance {tol:g})"


def pulse_inputs(period_s: float, seconds: float, cycle_s: float = 10.0, current_a: float = 0.28):
    """Constant-current square pulses on xz+ (50 % on, like ``pulse-fast``), one per period."""
    n = int(round(seconds / period_s))
    on = [(k * period_s) % cycle_s < 0.5 * cycle_s for k in range(n)]
    return [("current_a", np.array([current_a if o else 0.0, 0.0, 0.0, 0.0])) for o in on]


def random_duty_inputs(period_s: float, seconds: float, seed: int = 11, hold: int = 25):
    """Random duties on all four tendons, a new draw every ``hold`` periods."""
    rng = np.random.default_rng(seed)
    u = rng.uniform(0, 1, 4)
    out = []
    for k in range(int(round(seconds / period_s))):
        if k % hold == 0:
            u = rng.uniform(0, 1, 4)
        out.append(("duty", u.copy()))
    return out


LOOP_SCENARIOS = {
    "pulse": lambda period: pulse_inputs(period, 8.0, cycle_s=4.0),
    "random": lambda period: random_duty_inputs(period, 6.0),
    # all four heated against the axially rigid chain: the bisection branch
    "full": lambda period: [("duty", np.ones(4))] * int(round(3.0 / period)),
}


@pytest.mark.parametrize("scenario", sorted(LOOP_SCENARIOS))
def test_optimised_loop_matches_the_first_loop_to_the_last_bits(scenario):
    """The default material and scatter: every state the loop touches, after every period."""
    fast, slow = Twin(PARAMS, seed=0), Twin(PARAMS, seed=0)
    ref = ReferenceLoop(slow)
    ref.reset(0)
    assert_same_loop_state(fast, slow, "start: ")
    for k, (kind, u) in enumerate(LOOP_SCENARIOS[scenario](fast.control_period_s)):
        fast.step(**{kind: u})
        ref.step(**{kind: u})
        assert_same_loop_state(fast, slow, f"period {k}: ")
    assert fast.time_s == slow.data.time


def test_optimised_motor_coupling_matches_the_first_loop_to_the_last_bits(material):
    params = PARAMS.replace(loop={"coupling": "motor"})
    fast, slow = Twin(params, material, seed=2), Twin(params, material, seed=2)
    ref = ReferenceLoop(slow)
    ref.reset(2)
    for kind, u in random_duty_inputs(fast.control_period_s, 1.0, seed=3, hold=10):
        fast.step(**{kind: u})
        ref.step(**{kind: u})
        assert_same_loop_state(fast, slow)


def test_loop_between_steps_sees_changes_made_to_the_network_and_springs(material):
    """The cached linearisation lives within one step: a change made between steps is used."""
    fast, slow = Twin(PARAMS, material, seed=0), Twin(PARAMS, material, seed=0)
    ref = ReferenceLoop(slow)
    ref.reset(0)
    for tw in (fast, slow):
        tw.hrnn.f_m[...] *= 0.5  # half the detwinned martensite gone, written in place
        tw.model.tendon_lengthspring[:, 0] = 1e-3
    fast.step(np.array([0.5, 0.0, 0.0, 0.0]))
    ref.step(np.array([0.5, 0.0, 0.0, 0.0]))
    assert_same_loop_state(fast, slow)


# Recorded with ReferenceLoop (the loop as first written, commit 784d0ce, at the present physics
# step and present-length strain; re-recorded 2026-12-16 for the load-line calibrated,
# rate-independent material, 2026-12-17 for the coupling solved on the structure's load line
# to 0.05 MPa and 2026-12-19 for its safeguarded Newton solve: tip within 0.013 mm and stresses
# within 0.02 MPa of the Illinois recording; 2026-12-20 for the fixed tendons of thesis 2.9)
# on the default material, seed 0: tip [m]
# and stresses [Pa] at t = 5, 10, 15, 20 s.
RECORDED_PULSE = [
    (
        0.04183166935007007,
        -5.5163424806867465e-05,
        0.12276208783333857,
        102158873.09279993,
        39828647.691290416,
        9501800.346528541,
        9583605.632329972,
    ),
    (
        0.03298491337665384,
        -5.5952380437683596e-05,
        0.1263692070440985,
        48286129.607657336,
        123335.11839442943,
        9501814.816183085,
        9583591.162209619,
    ),
    (
        0.0483479281372723,
        -5.4429777782702044e-05,
        0.11942654281619998,
        113333431.6841126,
        40399456.958621494,
        9501786.74092109,
        9583619.238375422,
    ),
    (
        0.04005411358861612,
        -5.53400607103816e-05,
        0.12356833318080128,
        60945769.776566565,
        1779001.3526108328,
        9501803.502071721,
        9583602.47668521,
    ),
]
RECORDED_RANDOM = [
    (
        0.010842577115073726,
        -0.004491905707511554,
        0.13130581587712242,
        76191396.51671672,
        60650395.703907564,
        57557599.38516784,
        63995958.69440755,
    ),
    (
        0.001070600945108818,
        -0.0004250216243143489,
        0.13199333483159667,
        89838518.81476383,
        88503307.77774434,
        78620491.48809886,
        79029306.1436533,
    ),
    (
        -0.0005263978683101207,
        -0.0005107833438255468,
        0.13199729834082802,
        101256522.93321736,
        102009298.89902717,
        99134413.57087864,
        99864575.8762364,
    ),
    (
        -0.0005261415936918931,
        0.005423051137241409,
        0.13185082270141898,
        101256259.7323078,
        102008810.99631436,
        120660712.56978393,
        112914714.47765535,
    ),
]


@pytest.mark.parametrize(
    ("inputs", "recorded"),
    [
        (lambda period: pulse_inputs(period, 20.0), RECORDED_PULSE),
        (lambda period: random_duty_inputs(period, 20.0), RECORDED_RANDOM),
    ],
    ids=["pulse-0.28A", "random-duty"],
)
def test_loop_reproduces_its_recorded_trajectories(inputs, recorded):
    """20 s on the default material; 1e-9 relative (of each quantity's scale): other machines
    may round tanh differently, this one reproduces the recording exactly. Recorded with
    :class:`reference_models.ReferenceLoop` (the loop as first written, at the present physics
    step and with the present-length strain: re-recorded 2026-12-16 when h became 2.5 ms)."""
    tw = Twin(PARAMS, seed=0)
    rows = []
    for k, (kind, u) in enumerate(inputs(tw.control_period_s)):
        tw.step(**{kind: u})
        if (k + 1) % 250 == 0:
            rows.append(np.concatenate([tw.tip(), tw.stress_pa]))
    got, want = np.array(rows), np.array(recorded)
    np.testing.assert_allclose(got[:, :3], want[:, :3], rtol=0, atol=1e-9 * 0.13)
    np.testing.assert_allclose(got[:, 3:], want[:, 3:], rtol=0, atol=1e-9 * 1e8)


TRAJECTORY_FILE = Path(__file__).parent / "golden" / "loop_trajectory.npz"
TRAJECTORY_TOLERANCE = {
    # absolute, per quantity: other machines may round tanh / expm in the last bits; a planted
    # error in a kernel (a sigmoid, a threshold, a thermal pole) is many orders above these
    "qpos_rad": 1e-9,
    "temperature_k": 1e-9,
    "stress_pa": 1.0,
    "strain": 1e-12,
    "mean_detwinned": 1e-9,
    "mean_austenite": 1e-9,
    "f_detwinned": 1e-9,
}


def trajectory_inputs(period_s: float):  # type: ignore[no-untyped-def]
    """6 s of random duties on all four tendons, 4 s of full duty on xz+ alone (a large bend, its
    wire transforming), then 2 s of full duty on all four (the bisection branch)."""
    one = ("duty", np.array([1.0, 0.0, 0.0, 0.0]))
    every = ("duty", np.ones(4))
    return (
        random_duty_inputs(period_s, 6.0)
        + [one] * round(4.0 / period_s)
        + [every] * round(2.0 / period_s)
    )


def record_trajectory(step, tw, inputs) -> dict[str, np.ndarray]:  # type: ignore[no-untyped-def]
    rows = []
    for kind, u in inputs:
        step(**{kind: u})
        rows.append(trajectory_row(tw))
    return {key: np.array([row[key] for row in rows]) for key in rows[0]}


def thesis_rule_material():  # type: ignore[no-untyped-def]
    """The default material with the thesis' update (3.12): the dense comparison of two
    implementations needs a loop in which last-bit differences stay last-bit. Under the
    rate-independent update a neuron caught in its sigmoid's flank turns the strain-controlled
    predictor into an iteration of gain ~4 (its transformation compliance over the elastic one), so
    rounding differences grow up to the coupling's 0.05 MPa tolerance (measured: 0.031 MPa, mean
    detwinned fraction 3.4e-5, joint angles 8e-6 rad over these 12 s); that comparison is
    :func:`test_the_rate_independent_twin_stays_near_the_reference_kernels`."""
    return load_material().replace(update_rule="thesis")


def _recorded_trajectory() -> dict[str, np.ndarray]:
    if os.environ.get("CATHETER_TWIN_REGEN_GOLDEN") == "1":  # from the reference, never the Twin
        loop = independent_loop(PARAMS, seed=0, neurons=thesis_rule_material())
        got = record_trajectory(loop.step, loop.tw, trajectory_inputs(loop.tw.control_period_s))
        np.savez_compressed(TRAJECTORY_FILE, **got)
    with np.load(TRAJECTORY_FILE) as data:
        return {key: data[key] for key in data.files}


def _trajectory_problems(got: dict[str, np.ndarray], want: dict[str, np.ndarray]) -> list[str]:
    problems = []
    for key, tol in TRAJECTORY_TOLERANCE.items():
        if got[key].shape != want[key].shape:
            problems.append(f"{key}: shape {got[key].shape} != recorded {want[key].shape}")
            continue
        err = np.abs(got[key] - want[key]).reshape(len(want[key]), -1).max(axis=1)
        if np.any(err > tol):
            k = int(np.argmax(err > tol))
            problems.append(f"{key}: first off at period {k} by {err[k]:.3g} (tolerance {tol:g})")
    return problems


def test_the_twin_follows_the_dense_recorded_reference_trajectory_every_period():
    """Every control period of 10 s (joint angles, temperatures, stresses, strains, phase
    fractions) against a recording made by the independent kernels of ``reference_models``."""
    want = _recorded_trajectory()
    tw = Twin(PARAMS, thesis_rule_material(), seed=0)
    got = record_trajectory(tw.step, tw, trajectory_inputs(tw.control_period_s))
    # the recording exercises the transformation: hot wires, detwinned fraction recovered, a bend
    assert want["temperature_k"].max() > 345.0
    assert np.ptp(want["mean_detwinned"], axis=0).max() > 0.15
    assert np.abs(want["qpos_rad"]).sum(axis=1).max() > 0.5
    problems = _trajectory_problems(got, want)
    assert not problems, problems


def test_the_independent_reference_reproduces_its_recording():
    """The recording is the reference kernels' (so the test above compares two implementations)."""
    loop = independent_loop(PARAMS, seed=0, neurons=thesis_rule_material())
    got = record_trajectory(loop.step, loop.tw, trajectory_inputs(loop.tw.control_period_s))
    assert not _trajectory_problems(got, _recorded_trajectory())


def test_the_rate_independent_twin_stays_near_the_reference_kernels():
    """The default material (rate-independent update) on the Twin and on the reference kernels,
    the same 12 s: equal within the coupling tolerance's reach (see thesis_rule_material), the
    bend within 0.03 deg (measured 0.006; the physics step's bar is 0.3 deg, docs/decisions.md)."""
    loop = independent_loop(PARAMS, seed=0)
    tw = Twin(PARAMS, seed=0)
    assert tw.hrnn.neurons.update_rule == "rate_independent"
    inputs = trajectory_inputs(tw.control_period_s)
    ref = record_trajectory(loop.step, loop.tw, inputs)
    got = record_trajectory(tw.step, tw, inputs)
    # the planar bends: the sums of the xz and of the yz hinge angles
    names = [tw.model.joint(j).name for j in range(tw.model.njnt)]
    planes = [
        [tw.model.jnt_qposadr[j] for j, n in enumerate(names) if p in n] for p in ("xz", "yz")
    ]
    bend = [np.degrees(np.stack([r["qpos_rad"][:, q].sum(1) for q in planes])) for r in (got, ref)]
    # measured 0.006 deg, 0.031 MPa, 3.4e-5 (2 MPa of tolerance left 0.30 deg, 1.45 MPa, 1.2e-3)
    assert np.max(np.abs(bend[0] - bend[1])) < 0.03
    assert np.max(np.abs(got["stress_pa"] - ref["stress_pa"])) < 2 * STRESS_TOLERANCE_PA
    assert np.max(np.abs(got["mean_detwinned"] - ref["mean_detwinned"])) < 3e-4
    np.testing.assert_array_equal(got["temperature_k"], ref["temperature_k"])


@pytest.mark.parametrize(
    ("kernel", "planted"),
    [
        ("sigmoid", lambda h: setattr(h, "_half_chi_m", h._half_chi_m * (1 + 1e-6))),
        ("threshold", lambda h: setattr(h, "_s0", h._s0 + 1e3)),
    ],
)
def test_a_planted_kernel_error_leaves_the_recorded_trajectory(kernel, planted):
    tw = Twin(PARAMS, seed=0)
    planted(tw.hrnn)
    tw._implicit.refresh()
    got = record_trajectory(tw.step, tw, trajectory_inputs(tw.control_period_s)[:200])
    want = {k: v[:200] for k, v in _recorded_trajectory().items()}
    assert _trajectory_problems(got, want), kernel


def test_a_planted_thermal_pole_error_leaves_the_recorded_trajectory():
    tw = Twin(PARAMS, seed=0)
    tw.thermal._taus = tw.thermal._taus * (1 + 1e-6)
    tw.thermal._zoh_cache.clear()
    got = record_trajectory(tw.step, tw, trajectory_inputs(tw.control_period_s)[:200])
    want = {k: v[:200] for k, v in _recorded_trajectory().items()}
    assert any("temperature_k" in p for p in _trajectory_problems(got, want))


def test_loop_network_survives_deepcopy_and_pickle(material):
    """The network keeps views of one state buffer; copies must get their own, bound anew."""
    import copy
    import pickle

    tw = Twin(PARAMS, material, seed=0)
    for clone in (copy.deepcopy(tw.hrnn), pickle.loads(pickle.dumps(tw.hrnn))):
        c_ref, x_ref = tw.hrnn.linearisation()
        clone.update(np.full(4, 50e6), np.full(4, 330.0))
        assert np.array_equal(tw.hrnn.linearisation()[1], x_ref)  # the original is untouched
        assert not np.array_equal(clone.linearisation()[1], x_ref)  # the clone moved
        assert np.shares_memory(clone.f_m, clone._state)  # its views are of its own buffer
        assert not np.shares_memory(clone.f_m, tw.hrnn._state)


def test_step_still_reports_a_bad_physics_state(material):
    """The cheap check in step() must hand a bad state to check_state (MuJoCo resets quietly)."""
    from twin.errors import PhysicsError

    tw = Twin(PARAMS, material, seed=0)
    tw.data.qvel[3] = math.nan
    with pytest.raises(PhysicsError, match="MuJoCo warning|non-finite"):
        tw.step(np.zeros(4))


def _mujoco_tendon_state(tw: Twin) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """MuJoCo's own tendon lengths, the tension of its tendon springs there (k (l - l_rest)
    outside the dead band [0, l_rest], none inside) and the tip, at the twin's present positions:
    ``mj_forward`` on a scratch copy."""
    import mujoco

    model = tw.model
    scratch = mujoco.MjData(model)
    mujoco.mj_copyData(scratch, model, tw.data)
    mujoco.mj_forward(model, scratch)
    length = scratch.ten_length.copy()
    rest = model.tendon_lengthspring[:, 1]
    tension = np.where(length > rest, model.tendon_stiffness * (length - rest), 0.0)
    return length, tension, scratch.site_xpos[model.site("tip").id].copy()


@pytest.mark.parametrize("timestep_s", [0.001, 0.005])
def test_strain_and_stress_are_those_at_the_present_positions(timestep_s):
    """The logged strain is the present tendon length's (not the step's start, one step stale)
    and the logged stress the tension MuJoCo applies there, divided by the wire area, every
    period of a bend and its release (issue: the log's stress was the HRNN predictor)."""
    p = PARAMS.replace(sim={"timestep_s": timestep_s}, loop={"hrnn_update_steps": 1})
    tw = Twin(p, seed=0)
    area = p.tendon.area_m2
    worst_length = worst_stress = 0.0
    moved = 0.0
    for k in range(150):
        tw.step(np.array([1.0, 0.0, 0.6, 0.0]) if k < 100 else np.zeros(4))
        state = tw.state()
        length, force, tip = _mujoco_tendon_state(tw)
        worst_length = max(worst_length, float(np.max(np.abs(state.tendon_length_m - length))))
        expected = tw.prestrain + (length - tw._straight_length_m) / p.tube.length_m
        np.testing.assert_allclose(state.strain, expected, rtol=0, atol=1e-9)
        worst_stress = max(worst_stress, float(np.max(np.abs(state.stress_pa - force / area))))
        c, x = tw.hrnn.linearisation()  # the network's own stress at that strain (3.19, 3.23)
        # 10 Pa: the present length's 1e-9 strain over the wire's compliance C ~ 3e-11 /Pa
        np.testing.assert_allclose(state.stress_pa, np.maximum((expected - x) / c, 0.0), atol=10.0)
        moved = max(moved, float(np.max(np.abs(length - tw.data.ten_length))))
        np.testing.assert_allclose(state.tip_m, tip, rtol=0, atol=1e-12)
    assert worst_length < 1e-9 * p.tube.length_m  # 1e-9 strain; one step's motion is ~1e-5
    assert moved > 100 * 1e-9 * p.tube.length_m  # the stale length would fail the bar above
    assert worst_stress < 10.0, worst_stress  # Pa, of stresses near 1e8 (the length's 1e-9)


def test_twin_time_is_the_step_count_times_h_not_a_running_sum():
    """50 periods of 8 x 2.5 ms are 1.0 s exactly (MuJoCo's running sum gave 0.9999999999999...,
    and a duty table switching at 1.0 s switched a period late)."""
    tw = Twin(PARAMS.replace(loop={"scatter": False}), seed=0)
    for _ in range(50):
        tw.step(np.zeros(4))
    assert tw.time_s == 1.0 and tw.data.time == 1.0


def test_structure_compliance_is_the_chains_settled_give_to_one_tendons_tension():
    """:func:`structure_compliance` against MuJoCo itself: tendon 0's spring removed, a tension
    step on its motor, the chain settled (no gravity, the other three springs in place); the
    strain it gives way by per stress is s_0 within 2 %, and the other tendons' springs stiffen
    it (without them it gives way more)."""
    p = PARAMS.replace(loop={"scatter": False}, rig={"orientation": "none"})
    tw = Twin(p, seed=0)
    model, data = tw.model, tw.data
    area, length = p.tendon.area_m2, p.tube.length_m

    def settled_strain(tension_n: float, springs: np.ndarray) -> float:
        d = mujoco.MjData(model)
        mujoco.mj_copyData(d, model, data)
        saved = model.tendon_stiffness.copy()
        model.tendon_stiffness[:] = springs
        d.ctrl[:] = 0.0
        d.ctrl[0] = tension_n
        for _ in range(2000):
            mujoco.mj_step(model, d)
        mujoco.mj_forward(model, d)
        model.tendon_stiffness[:] = saved
        return float(d.ten_length[0]) / length

    jacobian = tendon_jacobian(model, data).copy()
    dof_stiffness = model.jnt_stiffness[model.dof_jntid]
    measured_s = []
    for springs in (model.tendon_stiffness.copy(), np.zeros(4)):
        springs[0] = 0.0
        s = structure_compliance(jacobian, dof_stiffness, springs, area, length)[0]
        measured_s.append(s)
        d_sigma = 20e6
        base = settled_strain(1.0, springs)
        pulled = settled_strain(1.0 + d_sigma * area, springs)
        measured = (base - pulled) / d_sigma
        assert measured == pytest.approx(s, rel=0.02), (measured, s)
    # the tendon's own spring is not part of its surroundings (taken out by Sherman-Morrison)
    with_own = structure_compliance(jacobian, dof_stiffness, model.tendon_stiffness, area, length)
    assert with_own[0] == pytest.approx(measured_s[0], rel=1e-9)
    assert measured_s[0] < 0.5 * measured_s[1]  # the antagonist's spring stiffens the chain


@pytest.mark.parametrize("routing", ["fixed", "sites"])
def test_the_compiled_compliance_is_the_numpy_woodbury_form(routing):
    """The compiled Cholesky form of :func:`structure_compliance` against the numpy Woodbury
    form with LAPACK's solve (``tests/reference_models.py``), on the chain's own Jacobian (bent,
    for the spatial tendons) and random springs, slack wires included: 1e-12 relative."""
    tw = Twin(PARAMS.replace(tendon={"routing": routing}), seed=0)
    for _ in range(100):  # bent: a spatial tendon's Jacobian moves with the pose
        tw.step(np.array([1.0, 0.0, 0.4, 0.0]))
    model, data = tw.model, tw.data
    jacobian = tendon_jacobian(model, data).copy()
    dof_stiffness = model.jnt_stiffness[model.dof_jntid]
    rng = np.random.default_rng(3)
    for _ in range(50):
        springs = rng.uniform(0.0, 3e3, 4) * (rng.random(4) < 0.7)
        got = structure_compliance(jacobian, dof_stiffness, springs, 1e-8, 0.132)
        want = reference_structure_compliance(jacobian, dof_stiffness, springs, 1e-8, 0.132)
        np.testing.assert_allclose(got, want, rtol=1e-12)
        assert np.all(got > 0.0)


def test_structure_compliance_refuses_misfitting_or_nonphysical_inputs():
    jacobian, stiffness = np.ones((4, 6)), np.ones(6)
    with pytest.raises(InvalidInput, match="do not fit"):
        structure_compliance(jacobian, np.ones(5), np.zeros(4), 1e-8, 0.132)
    with pytest.raises(InvalidInput, match="do not fit"):
        structure_compliance(jacobian, stiffness, np.zeros(3), 1e-8, 0.132)
    with pytest.raises(InvalidInput, match="joint stiffness must be > 0"):
        structure_compliance(jacobian, np.zeros(6), np.zeros(4), 1e-8, 0.132)
    with pytest.raises(InvalidInput, match="tendon stiffness >= 0"):
        structure_compliance(jacobian, stiffness, np.array([1.0, -1.0, 0.0, 0.0]), 1e-8, 0.132)


def test_the_load_line_solve_meets_its_tolerance_in_a_few_newton_steps():
    """20 s of heating, cooling and antagonistic pulls: every implicit update ends within the
    0.05 MPa stress tolerance, in 2.5 network evaluations on average (measured 2.06, at most 7;
    the Illinois regula falsi it replaced needed 9.7: docs/decisions.md 2026-12-19). The
    residual is recomputed here from the network's own (numpy) linearisation of the state the
    compiled solve left, not taken from the solver."""
    tw = Twin(PARAMS, seed=0)
    implicit = tw._implicit
    solve = implicit.update
    counts: list[int] = []
    tendons: list[int] = []
    residuals: list[float] = []

    def solved(strain, temperature, sigma0, compliance):  # type: ignore[no-untyped-def]
        e0, t0 = implicit.evaluations, implicit.tendon_evaluations
        sigma, g, eps = solve(strain, temperature, sigma0, compliance)
        counts.append(implicit.evaluations - e0)
        tendons.append(implicit.tendon_evaluations - t0)
        c, x = tw.hrnn.linearisation()
        np.testing.assert_allclose(implicit.lin[0], c, rtol=1e-12)  # what the solver left
        np.testing.assert_allclose(implicit.lin[1], x, rtol=1e-12)
        g_state = np.maximum((strain - compliance * (sigma - sigma0) - x) / c, 0.0)
        np.testing.assert_allclose(g, g_state, rtol=1e-12, atol=1e-6)
        residuals.append(float(np.max(np.abs(sigma - g_state))))
        assert implicit.residual_pa == pytest.approx(residuals[-1], rel=1e-9, abs=1e-3)
        return sigma, g, eps

    implicit.update = solved
    updates0 = implicit.updates
    for k in range(1000):
        t = k * tw.control_period_s
        tw.step(np.array([0.75 * (t < 12), 0.3 * (5 < t < 15), 1.0 * (t > 14), 0.0]))
    assert len(counts) > 2000
    assert max(residuals) <= STRESS_TOLERANCE_PA
    assert np.mean(counts) < 3.0 and max(counts) <= 10, (np.mean(counts), max(counts))
    assert implicit.updates - updates0 == len(counts)
    # the corrector rounds touch one or two tendons, not four (measured 6.7 of 10.2 per update)
    assert np.mean(tendons) < 0.7 * 4 * np.mean(counts), (np.mean(tendons), np.mean(counts))


def test_the_compiled_load_line_solve_is_the_python_one_to_the_last_bits():
    """Every update of 10 s of the loop, solved by the compiled kernel and, from the same state,
    by the Python form it replaced (``reference_models.PythonSeriesUpdate``: numpy's tanh and
    einsum, re-evaluating only the tendons off the tolerance): the same stresses to 1e-3 Pa
    (measured 5e-7 Pa of ~1e8: the C library's tanh against numpy's), the same predictors,
    strains and states, and the same rounds (a comparison at the bracket's edge may flip with the
    last bit and take another path to the same root: measured 97.8 % equal)."""
    tw = Twin(PARAMS, seed=0)
    implicit = tw._implicit
    solve = implicit.update
    worst = {"sigma": 0.0, "g": 0.0, "eps": 0.0}
    same_rounds: list[bool] = []

    def both(strain, temperature, sigma0, compliance):  # type: ignore[no-untyped-def]
        reference = PythonSeriesUpdate(tw.hrnn.copy())
        e0 = implicit.evaluations
        got = solve(strain, temperature, sigma0, compliance)
        want = reference.update(strain, temperature, sigma0, compliance)
        for key, a, b in zip(worst, got, want, strict=True):
            worst[key] = max(worst[key], float(np.max(np.abs(a - b))))
        same_rounds.append(implicit.evaluations - e0 == reference.evaluations)
        np.testing.assert_allclose(tw.hrnn.f_m, reference.hrnn.f_m, rtol=0, atol=1e-9)
        np.testing.assert_allclose(tw.hrnn.f_a, reference.hrnn.f_a, rtol=0, atol=1e-12)
        return got

    implicit.update = both
    for k in range(500):
        t = k * tw.control_period_s
        tw.step(np.array([0.75 * (t < 6), 0.3 * (2 < t < 8), 1.0 * (t > 7), 0.0]))
    assert len(same_rounds) > 2000
    assert worst["sigma"] < 1e-3 and worst["g"] < 1e-2 and worst["eps"] < 1e-15, worst
    assert np.mean(same_rounds) > 0.95
