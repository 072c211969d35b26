"""The MJCF catheter: committed files, structure, and its statics against the analytic arc."""

import json
import math
import warnings
from pathlib import Path

import mujoco
import numpy as np
import pytest

from twin import kinematics as K
from twin.app.commands.model import structural_counts
from twin.errors import InvalidParameter, ModelError, PhysicsError
from twin.model.builder import (
    catheter_xml,
    chain_layout,
    compile_scene,
    scene_xml,
)
from twin.model.physics import step
from twin.model.statics import arc_check, settle, tension_for_angle
from twin.params import TwinParams, load_params

PARAMS = load_params()
MODEL_DIR = Path(__file__).resolve().parents[1] / "models" / "catheter"
CATHETER_XML = MODEL_DIR / "catheter.xml"
SCENE_XML = MODEL_DIR / "scene.xml"
L = PARAMS.tube.length_m
A = PARAMS.tendon.offset_m


def _model_arrays(model: mujoco.MjModel) -> dict[str, np.ndarray]:
    """Every numeric array of a compiled model (what the simulator sees)."""
    out = {}
    for name in dir(model):
        if name.startswith("_"):
            continue
        value = getattr(model, name, None)
        if isinstance(value, np.ndarray) and value.dtype != object:
            out[name] = value
    return out


@pytest.mark.parametrize(
    ("path", "make"),
    [(CATHETER_XML, catheter_xml), (SCENE_XML, scene_xml)],
    ids=["catheter", "scene"],
)
def test_committed_xml_compiles_to_the_builder_model(path, make, tmp_path):
    """The committed files and the builder's output compile to the same model (every array equal).

    Compared as compiled models, not as text: MuJoCo releases write the same model differently
    (4.1 moves ``mass="0"`` into the default class), which is no change for a user.
    """
    committed = _model_arrays(mujoco.MjModel.from_xml_path(str(path)))
    (tmp_path / CATHETER_XML.name).write_text(catheter_xml(PARAMS))  # the scene includes it
    (tmp_path / path.name).write_text(make(PARAMS))
    built = _model_arrays(mujoco.MjModel.from_xml_path(str(tmp_path / path.name)))
    assert committed.keys() == built.keys()
    differ = [k for k in built if not np.array_equal(committed[k], built[k], equal_nan=True)]
    assert not differ, f"{path.name} differs in {differ}: run `catheter-twin model build`"


def test_the_model_comparison_sees_a_changed_parameter():
    changed = PARAMS.replace(tube=PARAMS.tube.replace(length_m=PARAMS.tube.length_m * 1.01))
    a = _model_arrays(mujoco.MjModel.from_xml_string(catheter_xml(PARAMS)))
    b = _model_arrays(mujoco.MjModel.from_xml_string(catheter_xml(changed)))
    assert any(not np.array_equal(a[k], b[k], equal_nan=True) for k in a)


GOLDEN_COUNTS = {
    "nbody": 23,
    "njnt": 40,
    "nq": 40,
    "ntendon": 4,
    "nu": 4,
    "nsite": 3,  # base, tip, tip_marker: fixed tendons need no routing sites
    "ncam": 2,
}


def test_golden_structural_counts():
    counts = structural_counts(compile_scene(path=SCENE_XML))
    assert {k: counts[k] for k in GOLDEN_COUNTS} == GOLDEN_COUNTS


def test_names_of_tendons_cameras_and_sites():
    m = compile_scene(path=SCENE_XML)
    assert [m.tendon(i).name for i in range(m.ntendon)] == ["xz+", "xz-", "yz+", "yz-"]
    assert [m.actuator(i).name for i in range(m.nu)] == ["xz+", "xz-", "yz+", "yz-"]
    assert {m.camera(i).name for i in range(m.ncam)} == {"cam_xz", "cam_yz"}
    for name in ("base", "tip", "tip_marker"):
        m.site(name)


@pytest.mark.parametrize("path", sorted(MODEL_DIR.glob("scene*.xml")) + [CATHETER_XML])
def test_every_scene_loads_and_steps_without_warnings(path: Path):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        m = compile_scene(path=path)
    d = mujoco.MjData(m)
    step(m, d, 500)


def test_scene_from_file_equals_scene_in_memory():
    a = compile_scene(path=SCENE_XML)
    b = compile_scene(PARAMS)
    assert structural_counts(a) == structural_counts(b)
    # MjSpec.to_xml writes 6 significant digits
    np.testing.assert_allclose(a.jnt_stiffness, b.jnt_stiffness, rtol=1e-5)
    np.testing.assert_allclose(a.body_mass, b.body_mass, rtol=1e-5)


def test_hinge_stiffness_is_ei_over_segment_and_damping_proportional():
    lay = chain_layout(PARAMS)
    m = compile_scene(PARAMS)
    ei = PARAMS.tube.bending_stiffness_nm2
    np.testing.assert_allclose(m.jnt_stiffness, ei / (L / PARAMS.sim.n_segments))
    np.testing.assert_allclose(
        m.dof_damping, PARAMS.sim.damping_time_constant_s * ei / lay.segment_m
    )
    assert sum(lay.link_lengths_m) == pytest.approx(L)
    assert lay.link_lengths_m[0] == pytest.approx(lay.segment_m / 2)


def test_total_mass_is_the_assembly_mass():
    m = compile_scene(PARAMS)
    mu = chain_layout(PARAMS).mass_per_length_kg_m
    assert m.body_mass.sum() == pytest.approx(mu * L, rel=1e-9)


@pytest.fixture(scope="module")
def arc_results():
    return arc_check(PARAMS, angles_deg=(15.0, 45.0, 90.0))


def test_tendon_tension_settles_to_the_analytic_arc(arc_results):
    for r in arc_results:
        bound = 0.1 if r.theta_target_deg <= 45 else 0.3
        assert r.tip_error_percent_l < bound, r


def test_fixed_tendons_bend_to_the_analytic_angle_and_sites_within_half_a_percent():
    """Thesis 2.9 (l = l_0 - a theta) is what a fixed tendon is: the moment a P on every joint
    settles each to the same angle, theta to the target (measured 90.000 deg at 90 deg); spatial
    tendons through two sites per link over-bend by their chords (measured 90.30 deg), and their
    tip is 0.26 % L off the arc where the fixed tendons' is 0.046 % L (docs/decisions.md
    2026-12-20)."""
    fixed = arc_check(PARAMS.replace(tendon={"routing": "fixed"}), (90.0,), ("xz+",))[0]
    sites = arc_check(PARAMS.replace(tendon={"routing": "sites"}), (90.0,), ("xz+",))[0]
    assert fixed.theta_deg == pytest.approx(90.0, abs=0.01)
    assert fixed.tip_error_percent_l < 0.06
    assert 90.1 < sites.theta_deg < 90.45
    assert fixed.tip_error_percent_l < sites.tip_error_percent_l / 3


def test_an_unknown_tendon_routing_is_refused_naming_the_choices():
    with pytest.raises(InvalidParameter, match="tendon.routing = 'bogus': expected one of sites"):
        PARAMS.replace(tendon={"routing": "bogus"})


def test_a_fixed_tendon_is_minus_a_times_its_planes_joint_angles():
    m = compile_scene(PARAMS.replace(tendon={"routing": "fixed"}))
    d = mujoco.MjData(m)
    rng = np.random.default_rng(3)
    d.qpos[:] = rng.uniform(-0.1, 0.1, m.nq)
    mujoco.mj_forward(m, d)
    names = [m.joint(j).name for j in range(m.njnt)]
    xz = sum(d.qpos[m.jnt_qposadr[j]] for j, n in enumerate(names) if n.startswith("bend_xz"))
    yz = sum(d.qpos[m.jnt_qposadr[j]] for j, n in enumerate(names) if n.startswith("bend_yz"))
    np.testing.assert_allclose(d.ten_length, [-A * xz, A * xz, -A * yz, A * yz], atol=1e-15)


def test_bending_direction_follows_thesis_convention(arc_results):
    by = {(r.tendon, r.theta_target_deg): r for r in arc_results}
    assert by[("xz+", 45.0)].tip_m[0] > 0.03  # xz+ bends towards +x: theta_xz > 0
    assert by[("xz-", 45.0)].tip_m[0] < -0.03
    assert by[("yz+", 45.0)].tip_m[1] > 0.03
    assert by[("yz-", 45.0)].tip_m[1] < -0.03


def test_pulled_tendon_shortens_by_a_theta_and_antagonist_lengthens(arc_results):
    index = {"xz+": 0, "xz-": 1, "yz+": 2, "yz-": 3}
    antagonist = {"xz+": "xz-", "xz-": "xz+", "yz+": "yz-", "yz-": "yz+"}
    for r in arc_results:
        theta = math.radians(r.theta_deg)
        dl = np.asarray(r.tendon_length_change_m)
        i, j = index[r.tendon], index[antagonist[r.tendon]]
        assert dl[i] == pytest.approx(-A * theta, rel=5e-3)
        assert dl[j] == pytest.approx(A * theta, rel=5e-3)
        others = [k for k in range(4) if k not in (i, j)]
        assert np.all(np.abs(dl[others]) < 0.01 * A * theta)


@pytest.mark.parametrize(
    ("orientation", "gravity"),
    [
        ("tip-up", [0.0, 0.0, -9.81]),
        ("tip-down", [0.0, 0.0, 9.81]),
        ("horizontal-x", [-9.81, 0.0, 0.0]),
        ("horizontal-y", [0.0, -9.81, 0.0]),
        ("none", [0.0, 0.0, 0.0]),
    ],
)
def test_each_orientation_builds_its_gravity_into_the_model(orientation, gravity):
    p = PARAMS.replace(rig={"orientation": orientation})
    np.testing.assert_array_equal(compile_scene(p).opt.gravity, gravity)
    # the text of the MJCF says it too (the default, MuJoCo's own, is left out of the file)
    m = mujoco.MjModel.from_xml_string(catheter_xml(p))
    np.testing.assert_array_equal(m.opt.gravity, gravity)


def test_orientation_none_is_the_thesis_arc_and_tip_up_bends_further():
    """At the tension of the analytic 45 deg arc (2.8): 45.0 deg without gravity (fixed tendons,
    2.9 exactly), 47.2 deg with the tube pointing up (its weight adds to the moment)."""
    none = arc_check(PARAMS, (45.0,), ("xz+",))[0]
    assert none.orientation == "none"
    assert none.theta_deg == pytest.approx(45.0, abs=0.01)
    up = arc_check(PARAMS, (45.0,), ("xz+",), orientation=PARAMS.rig.orientation)[0]
    assert up.orientation == "tip-up"
    assert up.theta_deg == pytest.approx(47.24, abs=0.05)
    assert up.tension_n == none.tension_n


def test_two_equal_tensions_bend_to_phi_45():
    p = PARAMS.replace(rig={"orientation": "none"})
    m = compile_scene(p)
    d = mujoco.MjData(m)
    tension = tension_for_angle(p, math.radians(30))
    settle(m, d, np.array([tension, 0.0, tension, 0.0]))
    theta, phi = K.tip_to_bend(d.site("tip").xpos, L)
    assert math.degrees(phi) == pytest.approx(45.0, abs=0.01)
    assert math.degrees(theta) == pytest.approx(30 * math.sqrt(2), rel=3e-3)


def test_gravity_sag_of_horizontal_tube_matches_beam_formula():
    g = 9.81
    p = PARAMS.replace(rig={"orientation": "horizontal-x", "gravity_m_s2": g})
    m = compile_scene(p)
    d = mujoco.MjData(m)
    settle(m, d, np.zeros(4), tol_rad_s=1e-10)
    q = chain_layout(p).mass_per_length_kg_m * g
    expected = q * L**4 / (8 * p.tube.bending_stiffness_nm2)
    sag = -d.site("tip").xpos[0]
    assert sag == pytest.approx(expected, rel=0.05)


@pytest.mark.parametrize(
    "tensions", [[5, 0, 0, 0], [0, 5, 0, 0], [0, 0, 5, 0], [0, 0, 0, 5], [5, 0, 5, 0], [5, 5, 0, 0]]
)
def test_largest_sma_tension_is_stable_for_10_s(tensions):
    m = compile_scene(PARAMS)
    d = mujoco.MjData(m)
    d.ctrl[:] = tensions
    step(m, d, int(round(10.0 / m.opt.timestep)))
    assert np.all(np.isfinite(d.qpos))


def test_mujoco_warning_while_stepping_raises_physics_error_with_time():
    m = compile_scene(PARAMS)
    d = mujoco.MjData(m)
    step(m, d, 10)
    d.qvel[0] = np.inf
    with pytest.raises(PhysicsError, match=r"BADQVEL in the step from t = 0\.025000 s"):
        step(m, d, 1)


def test_site_gap_too_large_for_segment_is_a_model_error():
    p = TwinParams().replace(
        sim={"n_segments": 200}, tendon={"site_gap_factor": 10.0, "offset_m": 0.01}
    )
    with pytest.raises(ModelError, match="site gap"):
        chain_layout(p)


def test_malformed_scene_file_is_a_model_error(tmp_path):
    bad = tmp_path / "scene.xml"
    bad.write_text("<mujoco><worldbody><body></mujoco>")
    with pytest.raises(ModelError, match="cannot compile"):
        compile_scene(path=bad)


def test_a_tip_ball_larger_than_the_last_link_still_compiles():
    p = PARAMS.replace(rig={"tip_marker_diameter_m": 6e-3})
    m = compile_scene(p)
    assert m.geom("tip_marker").size[0] == pytest.approx(3e-3)


def test_the_arc_check_summary_states_its_orientation(tmp_path):
    from twin.run.arc import run_arc

    summary = run_arc(PARAMS, tmp_path)  # PARAMS are tip-up; the analytic arc has no weight
    assert summary["orientation"] == "none" and summary["gravity_m_s2"] == [0.0, 0.0, 0.0]
    assert json.loads((tmp_path / "summary.json").read_text())["orientation"] == "none"
