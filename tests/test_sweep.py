"""catheter-twin sweep: the spec, the cases, the table, resume after SIGKILL, failures, engines.

The sweeps here run short truth-sensor steps (8 s simulated, no per-case plots unless a test
looks at them), so the whole file takes about a minute on 2 cores.
"""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from twin.app.cli import main
from twin.app.sweep import (
    CASE_FILE,
    CASES_DIR,
    RESULTS_CSV,
    RESULTS_PARQUET,
    SWEEP_FILE,
    TIMING_COLUMNS,
    Job,
    read_rows,
    run_sweep,
    worker_environment,
)
from twin.app.sweep_cases import expand, load_spec
from twin.app.sweep_engines import local_jobs
from twin.app.sweep_spec import example_names

SHORT = """
[base]
scenario = "step"
sensor = "truth"
duration_s = 8.0
theta_deg = 40.0
plots = false
"""


def write_spec(folder: Path, text: str, name: str = "spec.toml") -> Path:
    path = folder / name
    path.write_text(text, encoding="utf-8")
    return path


def sweep(*args: str) -> int:
    return main(["sweep", *map(str, args)])


# ------------------------------------------------------------------------ spec and expansion


def test_grid_times_seeds_gives_one_case_each_with_stable_ids(tmp_path):
    spec_path = write_spec(
        tmp_path,
        SHORT + '[grid]\ncontroller = ["pi", "pid"]\nphi_deg = [0, 45]\n[monte_carlo]\nseeds = 3\n',
    )
    spec = load_spec(spec_path)
    cases = list(spec.cases)
    assert len(cases) == 2 * 2 * 3
    assert [c.index for c in cases] == list(range(12))
    assert len({c.id for c in cases}) == 12
    # the last axis varies fastest, the seeds innermost; ints given for floats become floats
    assert [
        (c.options["controller"], c.options["phi_deg"], c.options["seed"]) for c in cases[:4]
    ] == [
        ("pi", 0.0, 0),
        ("pi", 0.0, 1),
        ("pi", 0.0, 2),
        ("pi", 45.0, 0),
    ]
    assert [c.id for c in load_spec(spec_path).cases] == [c.id for c in cases]
    # a PID-family case holds its effective gains: the preset when none is given
    assert cases[0].options["kp"] == pytest.approx(34.873)
    assert cases[-1].options["kd"] == pytest.approx(0.22493)


def test_options_a_scenario_does_not_read_are_dropped_and_duplicates_merge(tmp_path):
    spec = load_spec(
        write_spec(
            tmp_path,
            '[base]\nsensor = "truth"\nduration_s = 4.0\n'
            '[grid]\nscenario = ["step", "circle"]\nphi_deg = [0.0, 45.0]\n',
        )
    )
    # step reads phi (2 cases), circle does not (its 2 grid points are one run)
    assert [(c.options["scenario"], c.options.get("phi_deg")) for c in spec.cases] == [
        ("step", 0.0),
        ("step", 45.0),
        ("circle", None),
    ]


def test_gains_axis_and_uniform_draws(tmp_path):
    spec = load_spec(
        write_spec(
            tmp_path,
            SHORT.replace("theta_deg = 40.0\n", "")
            + "[grid]\ngains = [{kp = 20.0}, {kp = 30.0, ki = 5.0}]\n"
            "[monte_carlo]\nseeds = {start = 7, count = 2}\n"
            "[monte_carlo.uniform]\ntheta_deg = [20.0, 60.0]\n",
        )
    )
    cases = spec.cases
    assert [(c.options["kp"], c.options["ki"], c.options["seed"]) for c in cases] == [
        (20.0, 9.741, 7),
        (20.0, 9.741, 8),
        (30.0, 5.0, 7),
        (30.0, 5.0, 8),
    ]
    draws = [c.options["theta_deg"] for c in cases]
    assert all(20.0 <= t <= 60.0 for t in draws)
    assert draws[0] != draws[1] and draws[:2] == draws[2:]  # paired: same draws per grid point


BAD_SPECS = [
    ("colour = 1\n" + SHORT, "colour: unknown key"),
    (SHORT + "speed = 2.0\n", "base.speed: unknown key"),
    (
        SHORT.replace("duration_s = 8.0", 'duration_s = "long"'),
        "base.duration_s: expected a number",
    ),
    (SHORT + "[grid]\ncontroller = []\n", "grid.controller: empty axis"),
    (SHORT + '[grid]\ncontroller = "pi"\n', "grid.controller: an axis is a list"),
    (SHORT.replace('"step"', '"stpe"'), "base.scenario: unknown scenario 'stpe'"),
    (SHORT.replace('"step"', '"arc"'), "base.scenario: arc is a check"),
    (SHORT + '[grid]\ncontroller = ["pi", "pdi"]\n', "grid.controller[1]: unknown controller"),
    (SHORT.replace("theta_deg = 40.0", "theta_deg = nan"), "base.theta_deg: nan is not a finite"),
    (SHORT + "[grid]\nphi_deg = [10.0, 10]\n", "grid.phi_deg: 10.0 appears twice"),
    (SHORT + "[grid]\nseed = [1, 2]\n", "grid.seed: a setting of the whole sweep"),
    (SHORT + "current_a = 0.3\n", "base.current_a: no case reads it"),
    (SHORT + "camera_rate_hz = 10.0\n", "base.camera_rate_hz: no case reads it"),
    (SHORT.replace("theta_deg = 40.0", "theta_deg = 120.0"), "base.theta_deg = 120.0: --theta"),
    (SHORT + "params.thermal.temperature_limit_c = -5.0\n", "params.thermal.temperature_limit_c"),
    (SHORT + 'material = "unobtainium"\n', "base.material: unknown material"),
    (SHORT + "[monte_carlo]\nseeds = 0\n", "monte_carlo.seeds: 0: at least 1 seed"),
    (SHORT + "kp = -1.0\n", "base.kp: -1.0: a gain must be >= 0"),
    (SHORT + "[grid]\ngains = [{kq = 1.0}]\n", "grid.gains[0]: unknown gain 'kq'"),
    (SHORT + "[grid]\ntheta_deg = [30.0]\n", "grid.theta_deg: theta_deg is also given in [base]"),
    ('[base]\nsensor = "truth"\n', "base.scenario: missing"),
    (SHORT + "[base.x\n", "not valid TOML"),
]


@pytest.mark.parametrize(("text", "message"), BAD_SPECS, ids=[m for _, m in BAD_SPECS])
def test_a_bad_spec_is_one_line_with_file_and_key_exit_2_nothing_written(
    tmp_path, capsys, text, message
):
    spec = write_spec(tmp_path, text)
    out = tmp_path / "out"
    assert sweep(spec, "--out", out) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    assert str(spec) in err and message in err, err
    assert not out.exists()


def test_packaged_examples_parse_and_list_by_name(capsys):
    names = example_names()
    assert {"pi-vs-pid", "pi-gains", "camera-monte-carlo"} <= set(names)
    for name in names:
        assert len(load_spec(name).cases) >= 8
    assert sweep("pi-vs-pid", "--out", "unused", "--dry-run") == 0
    listed = capsys.readouterr().out.splitlines()
    assert len(listed) == 16 and "controller=pid" in listed[-1]


def test_ray_engine_without_ray_is_one_line_exit_2(tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "ray", None)  # import ray -> ImportError
    out = tmp_path / "out"
    assert sweep(write_spec(tmp_path, SHORT), "--out", out, "--engine", "ray") == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "pip install 'catheter-twin[ray]'" in err
    assert not out.exists()


# ----------------------------------------------------------------------------- real sweeps


def test_sweep_writes_case_folders_table_and_grouped_plots_then_skips_them(tmp_path, capsys):
    spec = write_spec(
        tmp_path,
        SHORT.replace("plots = false", "plots = true")
        + '[grid]\ncontroller = ["pi", "pid"]\n[monte_carlo]\nseeds = [3]\n',
    )
    out = tmp_path / "sw"
    assert sweep(spec, "--out", out, "--workers", "2") == 0
    captured = capsys.readouterr()
    assert "2 cases: 2 run, 0 already done, 0 failed" in captured.out
    assert "sweep: 2/2 cases (100 %)" in captured.err  # plain lines: stderr is no terminal
    rows = read_rows(out)
    assert [r["index"] for r in rows] == [0, 1]
    assert {r["status"] for r in rows} == {"ok"} and {r["error"] for r in rows} == {""}
    assert [(r["controller"], r["seed"]) for r in rows] == [("pi", 3), ("pid", 3)]
    for key in ("rise_time_s", "settling_time_s", "overshoot_deg", "peak_temperature_c"):
        assert all(isinstance(r[key], float) for r in rows), key
    for key in (
        "energy_j_total",
        "case_wall_time_s",
        "theta_deg",
        "kp",
        "steady_state_error_theta_deg",
    ):
        assert key in rows[0]
    for r in rows:
        summary = json.loads((out / CASES_DIR / r["case_id"] / "summary.json").read_text())
        assert summary["rise_time_s"] == r["rise_time_s"] and summary["seed"] == r["seed"]
        assert (out / CASES_DIR / r["case_id"] / "tracking.png").is_file()
    csv_lines = (out / RESULTS_CSV).read_text().splitlines()
    assert len(csv_lines) == 3 and csv_lines[0].startswith("case_id,index,status,error")
    assert (out / "plots" / "rise_time_s.png").is_file() and (
        out / "plots" / "overview.png"
    ).is_file()
    mtimes = {p: p.stat().st_mtime_ns for p in (out / CASES_DIR).glob(f"*/{CASE_FILE}")}

    assert sweep(spec, "--out", out, "--json") == 0
    outcome = json.loads(capsys.readouterr().out)
    assert (outcome["ran"], outcome["skipped"]) == (0, 2)
    assert {p: p.stat().st_mtime_ns for p in mtimes} == mtimes


def test_a_changed_spec_is_refused_on_the_same_folder(tmp_path, capsys):
    spec = write_spec(tmp_path, SHORT)
    out = tmp_path / "sw"
    assert sweep(spec, "--out", out) == 0
    record = (out / SWEEP_FILE).read_text()
    spec.write_text(SHORT.replace("theta_deg = 40.0", "theta_deg = 45.0"))
    capsys.readouterr()
    assert sweep(spec, "--out", out) == 2
    err = capsys.readouterr().err
    assert "another spec" in err and "base.theta_deg" in err
    assert (out / SWEEP_FILE).read_text() == record


def test_a_failing_case_is_recorded_and_the_sweep_goes_on_exit_1(tmp_path, capsys):
    (tmp_path / "broken.npz").write_bytes(b"not a material")
    spec = write_spec(tmp_path, SHORT + '[grid]\nmaterial = ["flexinol_thesis", "broken.npz"]\n')
    out = tmp_path / "sw"
    assert sweep(spec, "--out", out) == 1
    assert "1 case(s) failed" in capsys.readouterr().err
    good, bad = read_rows(out)
    assert good["status"] == "ok" and isinstance(good["rise_time_s"], float)
    assert bad["status"] == "failed" and "broken.npz" in bad["error"] and "\n" not in bad["error"]
    assert bad["material"] == "broken.npz" and bad["rise_time_s"] is None
    assert "Traceback" in (out / CASES_DIR / bad["case_id"] / "error.txt").read_text()
    assert len((out / RESULTS_CSV).read_text().splitlines()) == 3


def test_resume_after_sigkill_reruns_only_unfinished_cases(tmp_path):
    spec = write_spec(tmp_path, SHORT + "[monte_carlo]\nseeds = 6\n")
    out = tmp_path / "sw"
    command = [sys.executable, "-m", "twin.app.cli", "sweep", str(spec), "--out", str(out)]
    proc = subprocess.Popen(
        [*command, "--workers", "1"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL
    )
    deadline = time.monotonic() + 120
    try:
        while len(list(out.glob(f"{CASES_DIR}/*/{CASE_FILE}"))) < 2:
            assert proc.poll() is None, "the sweep ended before it was killed"
            assert time.monotonic() < deadline
            time.sleep(0.05)
        proc.send_signal(signal.SIGKILL)
    finally:
        proc.wait(30)
    done = {p.parent.name: p.stat().st_mtime_ns for p in out.glob(f"{CASES_DIR}/*/{CASE_FILE}")}
    assert 2 <= len(done) < 6
    assert not (out / RESULTS_PARQUET).exists()
    time.sleep(1.0)  # a worker left running would write a case.json now
    assert {p.parent.name for p in out.glob(f"{CASES_DIR}/*/{CASE_FILE}")} == set(done)
    cases = load_spec(spec).cases
    todo = [c.id for c in cases if c.id not in done]
    half = out / CASES_DIR / todo[-1]  # a half-written case folder (as if killed mid-write)
    half.mkdir(exist_ok=True)
    (half / "log.h5").write_bytes(b"half")

    resumed = subprocess.run([*command, "--json"], capture_output=True, text=True, timeout=180)
    assert resumed.returncode == 0, resumed.stderr
    outcome = json.loads(resumed.stdout)
    assert (outcome["ran"], outcome["skipped"]) == (6 - len(done), len(done))
    assert {
        p.parent.name: p.stat().st_mtime_ns
        for p in out.glob(f"*/*/{CASE_FILE}")
        if p.parent.name in done
    } == done
    assert [r["status"] for r in read_rows(out)] == ["ok"] * 6
    assert json.loads((half / "summary.json").read_text())["complete"] is True


# ---------------------------------------------------------------------------------- engines


def report_environment(job: Job) -> dict:
    """A stand-in worker (module level, so a spawned process can import it)."""
    if job.case.index == 1:
        os._exit(3)  # a worker that dies: its case is failed, the others go on
    keys = ("LP_NUM_THREADS", "OMP_NUM_THREADS", "MUJOCO_GL")
    return {"index": job.case.index, "status": "ok", "env": {k: os.environ.get(k) for k in keys}}


def test_local_workers_start_with_the_worker_environment_and_survive_a_dead_worker(tmp_path):
    spec = load_spec(write_spec(tmp_path, SHORT + "[monte_carlo]\nseeds = 3\n"))
    jobs = [Job(spec, case, str(tmp_path / "sw")) for case in expand(spec)]
    rows = sorted(local_jobs(jobs, workers=1, fn=report_environment), key=lambda r: r["index"])
    assert [r["status"] for r in rows] == ["ok", "failed", "ok"]
    assert "worker process died" in rows[1]["error"]
    expected = worker_environment()
    assert expected["LP_NUM_THREADS"] == expected["OMP_NUM_THREADS"] == "1"
    assert rows[0]["env"] == rows[2]["env"] == expected


def _outcomes(rows: list[dict]) -> list[dict]:
    return [{k: v for k, v in r.items() if k not in TIMING_COLUMNS} for r in rows]


def test_local_and_ray_engines_give_identical_metrics_for_the_same_seeds(tmp_path, monkeypatch):
    pytest.importorskip("ray", reason="Ray is not installed (pip install 'catheter-twin[ray]')")
    text = SHORT + '[grid]\ncontroller = ["pi", "pid"]\n[monte_carlo]\nseeds = [5]\n'
    write_spec(tmp_path, text)
    monkeypatch.chdir(tmp_path)  # relative paths, as a user types them
    spec = load_spec("spec.toml")
    local = run_sweep(spec, Path("local"), engine="local", workers=2, progress=False)
    ray = run_sweep(spec, Path("ray"), engine="ray", workers=2, progress=False)
    assert local.failed == ray.failed == 0
    a, b = _outcomes(read_rows(tmp_path / "local")), _outcomes(read_rows(tmp_path / "ray"))
    assert len(a) == 2 and a == b
    assert all(math.isfinite(r["rise_time_s"]) for r in a)


def test_distribution_plots_put_each_controller_side_by_side():
    from twin.records.sweep_plots import distribution_figures

    columns = {
        "status": ["ok", "ok", "ok", "ok", "failed"],
        "controller": ["pi", "pi", "pid", "pid", "pid"],
        "rise_time_s": [1.0, 1.2, 0.9, None, None],
        "overshoot_deg": [0.0, 0.0, 0.0, 0.0, None],
        "settled": [True, True, True, False, None],
        "max_temperature_c.xz+": [60.0, 61.0, 59.0, 58.0, None],
    }
    metrics = ["rise_time_s", "overshoot_deg", "settled", "max_temperature_c.xz+"]
    figures = distribution_figures(columns, metrics, title="t", group_by="controller")
    assert set(figures) == {"rise_time_s.png", "overshoot_deg.png", "overview.png"}
    cases = figures["rise_time_s.png"].axes[0]
    labels = [t.get_text() for t in cases.get_xticklabels()]
    assert labels == ["pi\nn=2", "pid\nn=1 (+1 none)"]  # the failed case is not drawn
    low, high = figures["overshoot_deg.png"].axes[0].get_ylim()
    assert low < 0.0 < high  # one shared value sits inside the axis
