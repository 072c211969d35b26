"""Tests of ``catheter-twin hrnn fit|eval|calibrate``, run in-process through twin.app.cli.main."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from twin.app.cli import main
from twin.sma.hrnn import load_hrnn

DATA = Path(__file__).resolve().parents[1] / "twin" / "data" / "flexinol"
FILES = [str(DATA / f"isobaric_{s}MPa.txt") for s in (50, 100, 200)]


def _small_file(tmp_path: Path, every: int = 5) -> Path:
    lines = (DATA / "isobaric_100MPa.txt").read_text().splitlines()
    p = tmp_path / "small.txt"
    p.write_text("\n".join([lines[0], *lines[1::every]]) + "\n")
    return p


def test_eval_json_reports_every_file(capsys):
    assert main(["hrnn", "eval", "--model", "flexinol", "--data", *FILES, "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert [f["path"] for f in out["files"]] == FILES
    for f in out["files"]:
        assert f["n"] == 499
        assert 0 < f["rmse_strain"] < 9.5e-4  # 5.2-9.1e-4 (models/materials/README.md)
        assert f["max_abs_error_strain"] >= f["rmse_strain"]


def test_fit_writes_a_model_that_eval_reads(tmp_path, capsys):
    data = _small_file(tmp_path)
    model = tmp_path / "m.npz"
    rc = main(
        [
            "hrnn",
            "fit",
            "--data",
            str(data),
            "--out",
            str(model),
            "--neurons",
            "40",
            "--rounds",
            "3",
            "--seed",
            "1",
            "--json",
        ]
    )
    assert rc == 0 and model.exists()
    fit = json.loads(capsys.readouterr().out)
    assert fit["n_neurons"] >= 1
    assert main(["hrnn", "eval", "--model", str(model), "--data", str(data), "--json"]) == 0
    ev = json.loads(capsys.readouterr().out)
    assert ev["files"][0]["rmse_strain"] == pytest.approx(fit["files"][0]["rmse_strain"])
    assert [p.name for p in tmp_path.iterdir() if p.name.endswith(".tmp")] == []


def test_calibrate_writes_the_thesis_load_line_stresses(tmp_path, capsys):
    out = tmp_path / "cal.npz"
    raw = str(Path(__file__).resolve().parents[1] / "twin" / "data" / "materials" / "flexinol.npz")
    assert main(["hrnn", "calibrate", "--model", raw, "--out", str(out), "--json"]) == 0
    rep = json.loads(capsys.readouterr().out)
    assert rep["load_line_stress_at_low_temperature_mpa"] == pytest.approx(190.0, abs=0.05)
    assert rep["load_line_stress_at_high_temperature_mpa"] == pytest.approx(225.0, abs=0.05)
    cal, _ = load_hrnn(out)
    assert float(cal.slope_pa_k[0]) == pytest.approx(rep["calibration"]["slope_pa_k"])


BAD = {
    "header": ("Temp Strain Stress\n" + "30 0.04 100\n" * 20, ":1: header"),
    "text": (
        "Temperature Strain Stress\n" + "30 0.04 100\n" * 5 + "30 abc 100\n" + "30 0.04 100\n" * 10,
        ":7: Strain 'abc' is not a number",
    ),
    "nan": (
        "Temperature Strain Stress\n" + "30 0.04 100\n" * 12 + "nan 0.04 100\n",
        ":14: Temperature is 'nan'",
    ),
    "short": ("Temperature Strain Stress\n" + "30 0.04 100\n" * 3, "3 data rows"),
    "columns": (
        "Temperature Strain Stress\n" + "30 0.04 100\n" * 11 + "30 0.04\n",
        ":13: 2 values",
    ),
}


@pytest.mark.parametrize("kind", sorted(BAD))
def test_bad_data_file_is_one_line_error_exit_2_and_writes_nothing(tmp_path, capsys, kind):
    text, message = BAD[kind]
    bad = tmp_path / f"{kind}.txt"
    bad.write_text(text)
    model = tmp_path / "never.npz"
    rc = main(["hrnn", "fit", "--data", FILES[0], str(bad), "--out", str(model), "--json"])
    cap = capsys.readouterr()
    assert rc == 2
    assert cap.out == ""
    lines = cap.err.strip().splitlines()
    assert len(lines) == 1 and str(bad) in lines[0] and message in lines[0]
    assert list(tmp_path.iterdir()) == [bad]
    rc = main(["hrnn", "eval", "--model", "flexinol", "--data", str(bad), "--json"])
    cap = capsys.readouterr()
    assert rc == 2 and cap.out == "" and message in cap.err


def test_unknown_model_and_missing_file_are_errors(tmp_path, capsys):
    assert main(["hrnn", "eval", "--model", "nope", "--data", FILES[0]]) == 2
    assert "unknown material 'nope'" in capsys.readouterr().err
    missing = tmp_path / "missing.txt"
    assert main(["hrnn", "eval", "--model", "flexinol", "--data", str(missing)]) == 2
    assert str(missing) in capsys.readouterr().err
