"""Tip targeting with mink: agreement with the closed-form constant-curvature inverse, two segments
with an approach direction, unreachable targets, the ik command and the ablation-path scenario."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from controllers.ik import CatheterIK
from twin import kinematics
from twin.app.cli import main
from twin.app.compose import run_on_twin
from twin.app.targeting import ablation_path_scenario, default_ablation_points, make_ik
from twin.errors import InvalidInput
from twin.model.builder import build_catheter_spec, segment_joint_counts
from twin.params import load_params
from twin.run.scenarios import make_scenario

PARAMS = load_params()
L = PARAMS.tube.length_m


@pytest.fixture(scope="module")
def ik() -> CatheterIK:
    return make_ik(PARAMS)


@pytest.fixture(scope="module")
def ik2() -> CatheterIK:
    return make_ik(PARAMS, segments=2)


def test_ik_agrees_with_the_closed_form_inverse_over_200_random_targets(ik):
    rng = np.random.default_rng(7)
    worst_tip, worst_theta, worst_phi = 0.0, 0.0, 0.0
    for _ in range(200):
        theta = math.radians(rng.uniform(1.0, 89.0))
        phi = rng.uniform(-math.pi, math.pi)
        target = ik.tip_for(((theta, phi),))  # a tip the chain reaches: reachable by construction
        result = ik.solve(target)
        assert result.reachable, result.reason
        cf_theta, cf_phi = kinematics.tip_to_bend(target, L)
        # the closed form maps the IK's angles back to (nearly) the same tip on the ideal arc
        cf_tip = kinematics.tip_position(result.theta_rad, result.phi_rad, L)
        worst_tip = max(worst_tip, float(np.linalg.norm(cf_tip - target)))
        worst_theta = max(worst_theta, abs(math.degrees(result.theta_rad - cf_theta)))
        worst_phi = max(
            worst_phi, abs(math.degrees(math.remainder(result.phi_rad - cf_phi, 2 * math.pi)))
        )
        assert result.residual_m < 1e-6
    assert worst_tip < 0.5e-3, worst_tip
    assert worst_theta < 0.2 and worst_phi < 0.2, (worst_theta, worst_phi)


def test_the_segment_count_comes_from_the_model(ik, ik2):
    assert ik.n_segments == 1 and ik.segment_joints == (PARAMS.sim.n_segments,)
    assert ik2.n_segments == 2 and ik2.segment_joints == segment_joint_counts(20, 2) == (10, 10)
    assert ik2.theta_max_rad == pytest.approx((math.radians(45), math.radians(45)))
    m2 = build_catheter_spec(PARAMS, segments=2).compile()
    assert [m2.tendon(i).name for i in range(m2.ntendon)][:4] == [
        "xz+.1",
        "xz-.1",
        "yz+.1",
        "yz-.1",
    ]
    assert m2.ntendon == 8 and m2.nu == 8 and m2.site("segment_1_end").id >= 0


def test_two_segments_reach_a_target_with_an_approach_one_segment_cannot(ik, ik2):
    import mujoco

    bends = ((math.radians(30), math.radians(20)), (math.radians(40), math.radians(-160)))
    data = mujoco.MjData(ik2.model)
    data.qpos[:] = ik2.qpos_for(bends)
    mujoco.mj_kinematics(ik2.model, data)
    target = data.site("tip").xpos.copy()
    approach = data.site("tip").xmat.reshape(3, 3)[:, 2].copy()
    two = ik2.solve(target, approach=approach)
    assert two.reachable and two.residual_m < 1e-5
    assert math.degrees(two.approach_error_rad) < 0.1
    assert np.allclose(np.degrees(two.bends_rad), np.degrees(bends), atol=0.1)
    one = ik.solve(target, approach=approach)
    assert not one.reachable
    assert one.residual_m > 1e-3 or math.degrees(one.approach_error_rad) > 10.0
    # even without the approach the S-shaped tip is off the one-segment surface
    assert ik.solve(target).residual_m > 1e-3


@pytest.mark.parametrize(
    ("target", "reason"),
    [
        ([0.0, 0.0, 0.2], "farther than the tube reaches"),
        ([0.0, 0.01, -0.05], "behind the base"),
        ([0.07, 0.07, 0.02], "beyond theta_max"),
        ([0.05, 0.0, 0.10], "off the reachable surface"),
    ],
)
def test_unreachable_targets_give_the_nearest_reachable_point(ik, target, reason):
    result = ik.solve(target)
    assert not result.reachable and reason in result.reason
    assert result.theta_rad <= math.radians(90.0) + 1e-9
    # the answer is a real configuration: its tip is where forward kinematics puts it
    np.testing.assert_allclose(result.tip_m, ik.tip_for(result.bends_rad), atol=1e-9)
    assert result.residual_m == pytest.approx(float(np.linalg.norm(result.tip_m - target)))


@pytest.mark.parametrize("bad", [[np.nan, 0, 0.1], [0, 0], [0, 0, np.inf]])
def test_bad_targets_raise_a_clear_error(ik, bad):
    with pytest.raises(InvalidInput, match="3 finite numbers"):
        ik.solve(bad)
    with pytest.raises(InvalidInput, match="approach"):
        ik.solve([0.0, 0.0, 0.13], approach=[0, 0, 0])


def test_ik_cli_exit_codes(capsys, ik):
    target = ik.tip_for(((math.radians(40), math.radians(-60)),))
    assert main(["ik", "--target", *map(str, target), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["reachable"] and out["theta_deg"] == pytest.approx(40.0, abs=0.05)
    assert out["phi_deg"] == pytest.approx(-60.0, abs=0.05) and out["residual_mm"] < 1e-3
    assert set(out) >= {"reachable", "theta_deg", "phi_deg", "tip_m", "residual_mm", "seconds"}
    assert main(["ik", "--target", "0", "0.01", "-0.05", "--json"]) == 3
    out = json.loads(capsys.readouterr().out)
    assert not out["reachable"] and "behind the base" in out["reason"] and len(out["tip_m"]) == 3
    assert main(["ik", "--target", "nan", "0", "0.1"]) == 2
    assert "finite" in capsys.readouterr().err


def test_default_path_is_a_circle_in_a_plane_in_front_of_the_catheter():
    pts = default_ablation_points(PARAMS)
    assert pts.shape == (8, 3)
    assert np.ptp(pts[:, 2]) < 1e-5 and pts[0, 2] > 0.1  # one plane z = const (10 um), in front
    radii = np.hypot(pts[:, 0], pts[:, 1])
    assert np.ptp(radii) < 1e-5 and radii[0] > 0.03


@pytest.mark.parametrize(
    ("rows", "match"),
    [
        (["x_m,y_m,z_m", "0.01,0.0,nan"], "NaN or infinite"),
        (["x_m,y_m", "0.01,0.0"], "header must be"),
        (["x_m,y_m,z_m,dwell_s", "0.01,0.0,0.13,-1"], "dwell_s"),
        (["x_m,y_m,z_m", "0.0,0.01,-0.05"], "point 1 .* not reachable: behind the base"),
    ],
)
def test_bad_points_files_are_refused_in_one_line(tmp_path, rows, match, capsys):
    path = tmp_path / "p.csv"
    path.write_text("\n".join(rows) + "\n")
    with pytest.raises(InvalidInput, match=match):
        ablation_path_scenario(PARAMS, path)
    out = tmp_path / "run"
    args = ["run", "ablation-path", "--points", str(path), "--sensor", "truth", "--out", str(out)]
    assert main(args) == 2
    assert len(capsys.readouterr().err.strip().splitlines()) == 1 and not out.exists()


def test_ablation_path_through_the_controller_reaches_its_points(tmp_path, ik):
    pts = np.array([ik.tip_for(((math.radians(30), math.radians(a)),)) for a in (0.0, 60.0)])
    path = tmp_path / "p.csv"
    path.write_text(
        "x_m,y_m,z_m,dwell_s\n"
        + "\n".join(f"{x},{y},{z},{d}" for (x, y, z), d in zip(pts, (20, 15), strict=True))
    )
    scenario = make_scenario("ablation-path", params=PARAMS, points_path=path)
    assert scenario.duration_s == 35.0 and len(scenario.targets_m) == 2
    summary = run_on_twin(scenario, PARAMS, tmp_path / "run", "pi", sensor="truth")
    assert summary["points_total"] == 2 and summary["points_reached"] == 2, summary
    assert summary["path_max_error_mm"] < 1.0
    assert (tmp_path / "run" / "tip_path.png").stat().st_size > 10_000


@pytest.mark.slow
@pytest.mark.render
@pytest.mark.xfail(
    strict=False,
    reason="the camera PID loop depends on the plant's last bits: it passed on an AVX-512 machine "
    "with MuJoCo 4.1.0 and passes on an AVX2-only CPU with MuJoCo 4.2.0 and the Newton load-line "
    "solve; with the regula falsi solve there point 6 ended 2.10 mm off, the other seven 0.09-0.20 "
    "mm (docs/decisions.md 2026-12-19, issue 12)",
)
def test_default_ablation_path_through_the_cameras_reaches_every_point_within_1_mm(tmp_path):
    # the issue-12 bar: the best controller (pid, docs/controllers.md) through the cameras
    scenario = make_scenario("ablation-path", params=PARAMS)
    summary = run_on_twin(scenario, PARAMS, tmp_path / "run", "pid", sensor="camera", video=False)
    assert summary["points_total"] == 8 and summary["points_reached"] == 8, summary[
        "point_errors_mm"
    ]
    assert summary["path_max_error_mm"] < 1.0
    assert max(summary["max_temperature_c"].values()) < PARAMS.thermal.temperature_limit_c
