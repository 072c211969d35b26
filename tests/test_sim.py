"""The twin loop: determinism, scatter, stability, bad input, agreement with the PCB scheme."""

import math

import numpy as np
import pytest

from twin.errors import InvalidInput
from twin.params import TwinParams
from twin.sim import Twin, install_prestrain
from twin.sma.hrnn import ThreePhaseHRNN, ThreePhaseNeurons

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

    params = PARAMS.replace(loop={"scatter": False}, sim={"gravity_m_s2": (0.0, 0.0, 0.0)})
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
