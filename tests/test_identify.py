"""HRNN identification of a plane (thesis 3.8.3): the fast pair stepper, the exact Jacobian, a
known pair recovered, model files, and the experiment through the loop and the command line."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from twin.app.cli import main
from twin.app.identify import (
    IdentificationPlan,
    continuous_table,
    load_plane_models,
    plane_record,
    staircase_table,
)
from twin.errors import DataFileError, InvalidInput
from twin.params import load_params
from twin.sma.fit import finite_difference_jacobian
from twin.sma.hrnn import save_hrnn
from twin.sma.identify import (
    PairModel,
    PlaneRecord,
    _squared_weights,
    _tangent_run,
    _with_squared_weights,
    draw_pair_neurons,
    identify_plane,
    load_pair_model,
    save_pair_model,
    simulate_record,
)
from twin.sma.material import load_material
from twin.sma.pcb import AntagonisticPair, PairGeometry, SeriesPairStepper
from twin.thermal.twolag import TwoLagThermal

PARAMS = load_params()
GEOMETRY = PairGeometry.from_params(PARAMS)
WIRE = load_material()


def _temperatures(plane_table: tuple[np.ndarray, np.ndarray], dt_s: float = 1.0) -> np.ndarray:
    """The (+, -) tendon temperatures [K] of an xz duty table through 2.22, every ``dt_s``."""
    times, duties = plane_table
    thermal = TwoLagThermal(PARAMS.thermal, 2)
    out = []
    for t in np.arange(0.0, times[-1], dt_s):
        i = int(np.searchsorted(times, t, side="right")) - 1
        out.append(thermal.temperature_k.copy())
        thermal.step_duty(duties[i, :2], dt_s)
    return np.array(out)


def _record(neurons, temps: np.ndarray, source: str) -> PlaneRecord:  # type: ignore[no-untyped-def]
    t = np.arange(len(temps), dtype=float)
    dummy = PlaneRecord(t, temps[:, 0], temps[:, 1], np.zeros(len(t)), source)
    theta = np.asarray(simulate_record(neurons, GEOMETRY, dummy))
    return PlaneRecord(t, temps[:, 0], temps[:, 1], theta, source)


PLAN = IdentificationPlan()


@pytest.fixture(scope="module")
def known_pair():
    """A pair the identification should find: drawn neurons, random weights (not the fit's draw)."""
    rng = np.random.default_rng(5)
    nz = draw_pair_neurons(WIRE, 40, rng)
    v = _squared_weights(nz) * rng.uniform(0.3, 1.7, 2 * 42)
    return _with_squared_weights(nz, v)


def test_the_fast_stepper_is_the_antagonistic_pair(known_pair):
    rows = [
        {
            k: np.asarray(getattr(known_pair, k))[i]
            for k in (
                "temperature_f_k",
                "slope_pa_k",
                "sigma_twinned_pa",
                "width_pa",
                "weight",
                "fixed_detwinned_weight",
                "fixed_austenite_weight",
            )
        }
        for i in (0, 1)
    ]
    one = [known_pair.replace(**r) for r in rows]
    slow = AntagonisticPair(one[0], one[1], GEOMETRY)
    slow.reset(297.0, 297.0)
    fast = SeriesPairStepper(known_pair, GEOMETRY)
    fast.install(297.0, 297.0)
    temps = _temperatures(staircase_table("xz", PLAN))[::3]
    for tp, tm in temps:
        a = slow.advance(float(tp), float(tm)).theta_rad
        b = fast.advance(float(tp), float(tm))
        assert abs(a - b) < 1e-9
    assert math.degrees(max(abs(slow.solution.theta_rad), 0.0)) >= 0.0


def test_the_forward_sensitivities_are_the_jacobian(known_pair):
    temps = _temperatures(staircase_table("xz", PLAN))[:150:2]
    rec = _record(known_pair, temps, "jacobian")
    base = draw_pair_neurons(WIRE, 8, np.random.default_rng(1))
    v = _squared_weights(base) * np.random.default_rng(2).uniform(0.5, 1.5, 20)
    theta, jac = _tangent_run(base, GEOMETRY, rec, v)
    forward = np.degrees(np.asarray(simulate_record(_with_squared_weights(base, v), GEOMETRY, rec)))
    np.testing.assert_allclose(theta, forward, atol=1e-6)

    def residual(x: np.ndarray) -> np.ndarray:
        out = simulate_record(_with_squared_weights(base, x), GEOMETRY, rec)
        return np.degrees(np.asarray(out))

    fd = finite_difference_jacobian(residual, v)
    assert np.linalg.norm(jac - fd) / np.linalg.norm(fd) < 1e-3


def test_identification_finds_a_known_pair_and_predicts_an_unseen_input(known_pair):
    train = _record(known_pair, _temperatures(staircase_table("xz", PLAN), 2.0), "staircases")
    test = _record(known_pair, _temperatures(continuous_table("xz", PLAN), 2.0), "raised cosine")
    start = draw_pair_neurons(WIRE, 40, np.random.default_rng(0))  # identify_plane's seed-0 draw
    start_deg = np.degrees(np.asarray(simulate_record(start, GEOMETRY, train)))
    start_rmse = float(np.sqrt(np.mean((start_deg - np.degrees(train.theta_rad)) ** 2)))
    model = identify_plane(train, test, WIRE, GEOMETRY, plane="xz", n_neurons=40, epochs=8)
    m = model.metadata
    assert np.ptp(np.degrees(train.theta_rad)) > 60.0  # the staircases bend both ways
    assert m["train_rmse_deg"] < 0.5 * start_rmse
    assert m["train_rmse_deg"] < 3.0 and m["test_rmse_deg"] < 4.0, m
    assert model.neurons.shape == (2, 40) and m["test_source"] == "raised cosine"


def test_model_files_round_trip_and_say_what_is_wrong(tmp_path, known_pair):
    model = PairModel("xz", known_pair, GEOMETRY, {"train_rmse_deg": 1.5})
    save_pair_model(tmp_path / "m.npz", model)
    back = load_pair_model(tmp_path / "m.npz", "xz")
    assert back.metadata["train_rmse_deg"] == 1.5 and back.geometry == GEOMETRY
    np.testing.assert_array_equal(back.neurons.weight, known_pair.weight)
    with pytest.raises(DataFileError, match="plane 'xz', not 'yz'.*identify --plane yz"):
        load_pair_model(tmp_path / "m.npz", "yz")
    save_hrnn(tmp_path / "material.npz", WIRE, {"note": "a material, not a pair"})
    with pytest.raises(DataFileError, match="not an identified pair model.*catheter-twin identify"):
        load_pair_model(tmp_path / "material.npz", "xz")
    with pytest.raises(DataFileError, match="no identified model.*identify --plane"):
        load_plane_models(PARAMS, tmp_path / "nowhere")
    other = PARAMS.replace(tube=PARAMS.tube.replace(length_m=0.1))
    for plane in ("xz", "yz"):
        save_pair_model(tmp_path / f"hrnn_{plane}.npz", PairModel(plane, known_pair, GEOMETRY))
    with pytest.raises(DataFileError, match="another tube"):
        load_plane_models(other, tmp_path)


def test_the_packaged_models_load_for_the_default_parameters():
    models = load_plane_models(PARAMS)
    for plane, model in models.items():
        m = model.metadata
        assert model.plane == plane and m["sensor"] == "camera"
        assert m["test_rmse_deg"] is not None and m["test_rmse_deg"] < 5.0


@pytest.mark.parametrize(
    "kw", [{"theta_rad": [0.0] * 5}, {"t_s": [1.0] * 12}, {"theta_rad": [math.nan] * 12}]
)
def test_bad_records_are_refused(kw):
    base = {
        "t_s": np.arange(12.0),
        "temperature_plus_k": np.full(12, 300.0),
        "temperature_minus_k": np.full(12, 300.0),
        "theta_rad": np.zeros(12),
    }
    base.update({k: np.asarray(v) for k, v in kw.items()})
    with pytest.raises(InvalidInput):
        PlaneRecord(**base)


def test_identify_runs_the_experiments_through_the_loop_and_prints_json(tmp_path, capsys):
    """The whole command on the twin, cut short (truth sensor, 2 s holds, a small fit)."""
    out = tmp_path / "xz.npz"
    args = ["identify", "--plane", "xz", "--sensor", "truth", "--hold", "2", "--neurons", "12"]
    args += ["--step-duty", "0.25", "--rest", "5", "--test-period", "20"]
    args += ["--epochs", "2", "--work", str(tmp_path / "runs"), "--out", str(out), "--json"]
    assert main(args) == 0
    report = json.loads(capsys.readouterr().out)
    assert {"plane", "n_neurons", "train_rmse_deg", "test_rmse_deg", "fit_seconds"} <= set(report)
    assert report["plane"] == "xz" and report["n_neurons"] == 12
    rec = plane_record(tmp_path / "runs" / "train" / "log.h5", "xz")
    assert np.max(np.degrees(rec.theta_rad)) > 30.0 and np.min(np.degrees(rec.theta_rad)) < -30.0
    assert load_pair_model(out, "xz").metadata["train_samples"] == len(rec)
    # the same command on the recorded logs (a hardware run has this layout)
    again = ["identify", "--plane", "xz", "--neurons", "12", "--epochs", "2", "--json"]
    again += ["--from-log", str(tmp_path / "runs" / "train" / "log.h5")]
    again += ["--test-log", str(tmp_path / "runs" / "test" / "log.h5"), "--out", str(out)]
    assert main(again) == 0
    assert json.loads(capsys.readouterr().out)["test_rmse_deg"] is not None
