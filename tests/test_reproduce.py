"""``catheter-twin reproduce`` (issue 13.5): the thesis-figure table, the verdicts, the report files
and the command's exit codes.

The fast cases run the report on stand-in experiments (their values made up from the table's own
bands) and the cheap real experiments (arc, thermal, MAS, pulse-fast: a few seconds); the whole
quick mode (about 1.5 minutes on 2 cores) is ``slow``.
"""

from __future__ import annotations

import ast
import html
import json
import math
from pathlib import Path

import pytest

import twin.app.reproduce as rp
from twin.app.cli import main
from twin.params import load_params
from twin.records.report import REPORT_FILES, format_value
from twin.records.report_plots import Line, Panel, panels_figure, save_figure
from twin.records.thesis_figures import Band, load_thesis_figures

ROOT = Path(__file__).resolve().parents[1]
FIGURES = load_thesis_figures()
PARAMS = load_params()


def _inside(band: Band) -> float:
    lo, hi = band.lo, band.hi
    if lo is not None and hi is not None:
        return 0.5 * (lo + hi)
    if hi is not None:
        return hi - 1.0
    assert lo is not None
    return lo + 1.0


def _outside(band: Band) -> float:
    return band.hi + 1.0 if band.hi is not None else band.lo - 1.0  # type: ignore[operator]


def _fakes(values, raising=()):  # type: ignore[no-untyped-def]
    """Stand-ins for the experiments: each returns ``values[id]`` for its figures and one plot."""

    def make(name):  # type: ignore[no-untyped-def]
        def run(ctx: rp.Context) -> rp.Measured:
            if name in raising:
                raise RuntimeError(f"{name} broke")
            m = rp.Measured(gravity="tip-up (fake)", setup=f"fake {name}")
            for f in FIGURES:
                if f.experiment == name:
                    m.values[f.id] = values[f.id]
            fig = panels_figure(name, [Panel("y", [Line([0, 1], [0, 1], "x")])])
            m.plots.append(save_figure(fig, ctx.out_dir / f"{name}.png").name)
            return m

        return run

    return tuple(
        rp.Experiment(e.name, e.title, e.description, make(e.name)) for e in rp.EXPERIMENTS
    )


# ---------------------------------------------------------------------------------- the table


def test_band_verdicts_fail_values_outside_and_missing_values() -> None:
    band = Band(5.0, 20.0)
    assert [band.verdict(v) for v in (4.99, 5.0, 11.0, 20.0, 20.01)] == [
        "fail",
        "pass",
        "pass",
        "pass",
        "fail",
    ]
    assert band.verdict(None) == "fail" and band.verdict(math.nan) == "fail"
    strict = Band(None, 0.1, strict=True)
    assert strict.verdict(0.0999) == "pass" and strict.verdict(0.1) == "fail"
    assert Band(1.0, None, strict=True).verdict(1.0) == "fail"
    assert Band(0.0, 0.0).verdict(0.0) == "pass" and Band(0.0, 0.0).verdict(1e-9) == "fail"
    assert band.text("deg") == "5 - 20 deg" and strict.text("mm") == "< 0.1 mm"
    assert Band(1.0, None, strict=True).text("deg") == "> 1 deg"


@pytest.mark.parametrize("fig", FIGURES, ids=lambda f: f.id)
def test_every_band_passes_a_value_inside_and_fails_one_outside(fig) -> None:  # type: ignore[no-untyped-def]
    band = fig.band(PARAMS)
    assert band.verdict(_inside(band)) == "pass"
    assert band.verdict(_outside(band)) == "fail"


def test_the_table_covers_every_experiment_and_only_those() -> None:
    assert [f.experiment for f in FIGURES if f.experiment not in rp.experiment_names()] == []
    assert set(rp.experiment_names()) == {f.experiment for f in FIGURES}
    assert len({f.id for f in FIGURES}) == len(FIGURES)
    limit = next(f for f in FIGURES if f.max_from).band(PARAMS).hi
    assert limit == PARAMS.thermal.temperature_limit_c


def _numbers_of(path: Path, function: str) -> list[float]:
    """Numeric literals of a test function (its decorators included) and of the module-level
    constants it names."""
    tree = ast.parse(path.read_text())
    found = [n for n in tree.body if isinstance(n, ast.FunctionDef) and n.name == function]
    assert found, f"{path.name} has no {function}"
    names = {n.id for n in ast.walk(found[0]) if isinstance(n, ast.Name)}
    constants = [
        n
        for n in tree.body
        if isinstance(n, ast.Assign)
        and any(isinstance(t, ast.Name) and t.id in names for t in n.targets)
    ]
    return [
        float(n.value)
        for scope in [found[0], *constants]
        for n in ast.walk(scope)
        if isinstance(n, ast.Constant)
        and isinstance(n.value, int | float)
        and not isinstance(n.value, bool)
    ]


@pytest.mark.parametrize("fig", [f for f in FIGURES if f.checked_by], ids=lambda f: f.id)
def test_the_test_a_band_names_still_asserts_its_numbers(fig) -> None:  # type: ignore[no-untyped-def]
    """A band the table says a test asserts must still be in that test: a changed test band
    fails here until twin/data/thesis_figures.toml follows it."""
    file, _, function = fig.checked_by.partition("::")
    numbers = _numbers_of(ROOT / file, function)
    for want in fig.band_numbers():
        assert any(math.isclose(want, n, rel_tol=1e-9, abs_tol=1e-12) for n in numbers), (
            f"{fig.checked_by} no longer uses {want:g}: update {fig.id} in "
            "twin/data/thesis_figures.toml"
        )


def test_the_docs_describe_every_row_and_experiment() -> None:
    doc = (ROOT / "docs" / "reproduce.md").read_text()
    assert [f.id for f in FIGURES if f"`{f.id}`" not in doc] == []
    assert [n for n in rp.experiment_names() if f"`{n}`" not in doc] == []


# --------------------------------------------------------------------------------- the report


def test_report_files_hold_every_row_with_its_verdict(tmp_path: Path) -> None:
    values = {f.id: _inside(f.band(PARAMS)) for f in FIGURES}
    failing = "pulse-slow.residual_bend_deg"
    values[failing] = 25.0  # outside 5-20 deg
    out = tmp_path / "report"
    outcome = rp.reproduce(out, quick=True, experiments=_fakes(values, raising=("mas",)))
    assert sorted(p.name for p in out.iterdir() if p.is_file() and p.suffix != ".png") == sorted(
        [*REPORT_FILES, "mas-error.txt"]
    )
    data = json.loads((out / "report.json").read_text())
    rows = {r["id"]: r for r in data["rows"]}
    assert list(rows) == [f.id for f in FIGURES]  # every row, in table order
    assert rows[failing]["verdict"] == "fail"
    mas = [f.id for f in FIGURES if f.experiment == "mas"]
    assert all(rows[i]["verdict"] == "error" for i in mas)
    others = set(rows) - {failing, *mas}
    assert {rows[i]["verdict"] for i in others} == {"pass"}
    assert data["counts"] == {"pass": len(others), "fail": 1, "error": len(mas)}
    assert outcome.report.counts() == data["counts"]
    assert (
        data["mode"] == "quick" and data["header"]["tip sensor of the closed-loop runs"] == "truth"
    )
    md = (out / "report.md").read_text()
    page = (out / "report.html").read_text()
    for f in FIGURES:
        assert f.quantity in md and html.escape(f.quantity) in page, f.id
        assert f.thesis_ref in md
    assert "RuntimeError: mas broke" in md and "**FAIL**" in md and "tip-up (fake)" in md
    for e in rp.EXPERIMENTS:
        if e.name != "mas":
            assert (out / f"{e.name}.png").is_file()
            assert f"src='{e.name}.png'" in page and f"![{e.name}.png]({e.name}.png)" in md
    assert rp.QUICK_NOTE in md


def test_bad_out_is_refused_in_one_line_and_writes_nothing(tmp_path: Path, capsys) -> None:  # type: ignore[no-untyped-def]
    afile = tmp_path / "a_file"
    afile.write_text("keep me")
    assert main(["reproduce", "--quick", "--out", str(afile)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "existing file" in err[0] and str(afile) in err[0]
    assert afile.read_text() == "keep me" and sorted(tmp_path.iterdir()) == [afile]
    full = tmp_path / "full"
    full.mkdir()
    (full / "x").write_text("")
    assert main(["reproduce", "--out", str(full)]) == 2
    assert "not empty" in capsys.readouterr().err and sorted(full.iterdir()) == [full / "x"]
    new = tmp_path / "new"
    assert main(["reproduce", "--only", "nonsense", "--out", str(new)]) == 2
    assert "nonsense" in capsys.readouterr().err and not new.exists()
    bad = tmp_path / "bad.toml"
    bad.write_text("[thermal]\ntemperature_limit_c = -5.0\n")
    assert main(["reproduce", "--params", str(bad), "--out", str(new)]) == 2
    assert "temperature_limit_c" in capsys.readouterr().err and not new.exists()


def test_a_failing_verdict_still_exits_0(tmp_path: Path, monkeypatch, capsys) -> None:  # type: ignore[no-untyped-def]
    values = {f.id: _outside(f.band(PARAMS)) for f in FIGURES}
    monkeypatch.setattr(rp, "EXPERIMENTS", _fakes(values))
    assert main(["reproduce", "--quick", "--out", str(tmp_path / "r"), "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert {r["verdict"] for r in data["rows"]} == {"fail"}
    assert len(data["rows"]) == len(FIGURES)
    assert main(["reproduce", "--quick", "--out", str(tmp_path / "text")]) == 0
    printed = capsys.readouterr().out.splitlines()
    assert sum(line.lstrip().startswith("FAIL") for line in printed) == len(FIGURES)
    assert f"0 pass, {len(FIGURES)} fail, 0 error" in printed[-1]


def test_cheap_experiments_measure_every_row_of_theirs(tmp_path: Path, capsys) -> None:  # type: ignore[no-untyped-def]
    """The real arc, thermal, MAS and pulse-fast on the current model (values only: the default
    material may be re-calibrated, so no verdict is asserted here; the PCB pair of the default
    material runs in the slow quick-mode test)."""
    out = tmp_path / "r"
    names = ["arc", "thermal", "mas", "pulse-fast"]
    args = ["reproduce", "--quick", "--only", *names, "--orientation", "none"]
    assert main([*args, "--out", str(out), "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    want = [f.id for f in FIGURES if f.experiment in names]
    assert [r["id"] for r in data["rows"]] == want
    for r in data["rows"]:
        assert r["verdict"] in ("pass", "fail") and math.isfinite(r["twin_value"]), r
        assert r["gravity"].startswith("none"), r  # --orientation none; the rest has no gravity
        assert (out / r["plot"]).stat().st_size > 5000
    assert data["mode"] == "quick (only arc, thermal, mas, pulse-fast)"
    assert (out / "runs" / "pulse-fast" / "0.30A" / "log.h5").is_file()
    assert data["header"]["rig orientation (the MuJoCo runs)"].startswith("none")


@pytest.mark.parametrize(("ambient_c", "peak_c"), [(24.0, 95.0), (23.85, 101.85)])
def test_the_pair_curve_is_the_material_checks_experiment(ambient_c, peak_c) -> None:  # type: ignore[no-untyped-def]
    from twin.sma.hrnn import ThreePhaseNeurons
    from twin.sma.material import antagonistic_check

    nz = ThreePhaseNeurons.equivalent()  # one neuron: cheap, transforms like Table 2.1
    temps, theta, check = rp.pair_heating_curve(nz, ambient_c, peak_c)
    assert check == antagonistic_check(nz, ambient_c=ambient_c, peak_c=peak_c)
    assert temps[0] == pytest.approx(ambient_c) and max(temps) == pytest.approx(peak_c)
    assert check["theta_at_peak_deg"] > 30.0 and len(theta) == len(temps)


def test_twin_values_are_formatted_with_their_unit() -> None:
    assert format_value(None, "deg") == "n/a" and format_value(math.nan) == "n/a"
    assert format_value(189.997, "MPa") == "190.00 MPa" and format_value(0.0748, "%") == "0.0748 %"
    assert format_value(8.0, "points") == "8 points" and format_value(0.87941, "1") == "0.8794"


# ----------------------------------------------------------------------------- the quick mode


@pytest.mark.slow
@pytest.mark.long
def test_quick_mode_runs_every_experiment(tmp_path: Path) -> None:
    """Every experiment of the table in quick mode (its wall time is a speed figure, not a bar
    here: 176 s on an AVX-512 machine, longer without; docs/decisions.md 2026-12-19)."""
    out = tmp_path / "quick"
    outcome = rp.reproduce(out, quick=True)
    rows = outcome.report.rows
    assert [r.figure.id for r in rows] == [f.id for f in FIGURES]
    assert not [r.figure.id for r in rows if r.verdict == "error"]
    tip_up = [r for r in rows if r.figure.experiment in ("pulse-slow", "step", "circle")]
    assert all(r.gravity.startswith("tip-up") for r in tip_up)
    for name in ("pulse_slow.png", "step.png", "circle.png", "planar_step.png", "ik.png"):
        assert (out / name).stat().st_size > 10_000
