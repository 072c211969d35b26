"""Run folders: scenarios, the HDF5 log, summary.json, interrupted runs, bad input."""

import json
import os
import stat

import numpy as np
import pytest
from test_sim import small_material

from twin.app.cli import main
from twin.app.compose import run_on_twin
from twin.errors import InvalidInput, UnknownName
from twin.params import TwinParams
from twin.records.log import LOG_COLUMNS, RunRecorder, check_writable, read_log
from twin.records.metrics import pulse_metrics
from twin.run.scenarios import make_scenario
from twin.run.tables import read_duty_csv


def write_csv(path, rows, header="t_s,xz+,xz-,yz+,yz-"):
    path.write_text(header + "\n" + "\n".join(rows) + "\n")
    return path


def test_open_loop_run_writes_log_summary_and_plots(tmp_path):
    csv = write_csv(tmp_path / "in.csv", ["0,0.5,0,0,0", "1.0,0,0,0.5,0", "2.0,0,0,0,0"])
    out = tmp_path / "run"
    summary = run_on_twin(
        make_scenario("open-loop", input_path=csv), TwinParams(), out, neurons=small_material()
    )
    assert summary["complete"] is True
    assert summary["duration_s"] == pytest.approx(2.0, abs=0.021)
    log, attrs = read_log(out / "log.h5")
    assert set(LOG_COLUMNS) <= set(log)
    assert log["t_s"].shape[0] == summary["rows"] == 101
    # row k holds the duty decided at t_k: 0.5 over [0, 1) s, then yz+
    np.testing.assert_allclose(log["duty"][0:50, 0], 0.5)
    assert log["duty"][50, 0] == 0.0 and log["duty"][50, 2] == 0.5
    assert "<mujoco" in attrs["model_xml"] and "tube" in json.loads(attrs["params_json"])
    written = json.loads((out / "summary.json").read_text())
    assert written["complete"] is True
    # the rig's orientation to gravity, for every comparison with the thesis (no gravity there)
    assert written["orientation"] == "tip-up" and written["gravity_m_s2"] == [0.0, 0.0, -9.81]
    for png in ("bend_temperature_current.png", "stress_strain.png"):
        assert (out / png).stat().st_size > 10_000


def test_interrupted_run_leaves_readable_log_and_incomplete_summary(tmp_path):
    out = tmp_path / "run"
    check_writable(out)
    with pytest.raises(KeyboardInterrupt):
        with RunRecorder(out, {"scenario": "x"}, flush_rows=10) as rec:
            for k in range(25):
                rec.append({"t_s": 0.02 * k, "duty": np.full(4, 0.1)})
            raise KeyboardInterrupt
    log, _ = read_log(out / "log.h5")
    assert log["t_s"].shape == (25,)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["complete"] is False and summary["error"] == "interrupted"


@pytest.mark.parametrize(
    ("rows", "header", "match"),
    [
        (["0,0.5,0,0,0"], "t,xz+,xz-,yz+,yz-", ":1: header must be"),
        (["0,0.5,0,0,x"], None, ":2: non-numeric"),
        (["0,0.5,0,0,nan"], None, ":2: NaN"),
        (["0,1.5,0,0,0"], None, r":2: duties must be in \[0, 1\]"),
        (["1,0,0,0,0", "0.5,0,0,0,0"], None, ":3: time 0.5 does not increase"),
        (["0,0.5,0,0"], None, ":2: expected 5 columns"),
    ],
)
def test_malformed_input_csv_names_file_and_line(tmp_path, rows, header, match):
    path = write_csv(tmp_path / "in.csv", rows, header or "t_s,xz+,xz-,yz+,yz-")
    with pytest.raises(InvalidInput, match=match):
        read_duty_csv(path)


def test_unknown_scenario_lists_known_ones():
    with pytest.raises(UnknownName, match="expected one of arc, pulse-slow"):
        make_scenario("pulse-medium")


def test_pulse_current_outside_thesis_range_is_rejected():
    with pytest.raises(InvalidInput, match="outside the thesis range 0.2-0.32 A"):
        make_scenario("pulse-slow", current_a=0.4)


def test_cli_bad_input_exits_2_and_writes_nothing(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["run", "pulse-fast", "--current", "0.5", "--out", str(out)]) == 2
    assert "error" in capsys.readouterr().err
    assert not out.exists()
    bad = write_csv(tmp_path / "bad.csv", ["0,2,0,0,0"])
    assert main(["run", "open-loop", "--input", str(bad), "--out", str(out)]) == 2
    assert not out.exists()


@pytest.mark.skipif(os.geteuid() == 0, reason="root can write anywhere")
def test_unwritable_output_folder_is_rejected(tmp_path):  # pragma: no cover - CI runs as root
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(stat.S_IRUSR | stat.S_IXUSR)
    with pytest.raises(InvalidInput, match="cannot write"):
        check_writable(ro / "run")


def test_output_folder_that_is_a_file_or_not_empty_is_rejected(tmp_path):
    (tmp_path / "f").write_text("x")
    with pytest.raises(InvalidInput, match="exists and is not empty"):
        check_writable(tmp_path / "f")
    with pytest.raises(InvalidInput, match="exists and is not empty"):
        check_writable(tmp_path)


def test_pulse_metrics_on_an_analytic_first_order_rise():
    t = np.arange(0, 200, 0.02)
    on = t < 100
    tau = 5.0
    rise = np.where(on, 1 - np.exp(-t / tau), np.exp(-(t - 100) / tau))
    theta = np.where(on, 60 * rise, 10 + 50 * rise)  # cools to a 10 deg residual
    temperature = np.column_stack([297 + 50 * rise] * 4)
    m = pulse_metrics(t, theta, temperature, period_s=200.0)
    assert m["heating_time_constant_s"] == pytest.approx(tau * 1.0, rel=0.01)
    assert m["temperature_time_constant_s"] == pytest.approx(tau, rel=0.01)
    assert m["peak_bend_deg"] == pytest.approx(60, rel=1e-3)
    assert m["residual_bend_deg"] == pytest.approx(10, abs=0.01)
    assert m["peak_temperature_k_per_cycle"] == [pytest.approx(347, abs=0.01)]


def test_same_seed_gives_bit_identical_log_arrays(tmp_path):
    csv = write_csv(tmp_path / "in.csv", ["0,0.7,0,0.2,0", "1.5,0,0.4,0,0.9", "3.0,0,0,0,0"])
    logs = []
    for k in range(2):
        run_on_twin(
            make_scenario("open-loop", input_path=csv),
            TwinParams(),
            tmp_path / f"run{k}",
            seed=5,
            neurons=small_material(),
        )
        logs.append(read_log(tmp_path / f"run{k}" / "log.h5")[0])
    for name in LOG_COLUMNS:
        assert np.array_equal(logs[0][name], logs[1][name], equal_nan=True), name


def test_open_loop_duty_table_passes_the_safety_guard(tmp_path):
    # both tendons of the xz pair at once: the guard keeps the larger duty and flags the step
    csv = write_csv(tmp_path / "in.csv", ["0,0.8,0.3,0,0", "1.0,0,0,0,0"])
    summary = run_on_twin(
        make_scenario("open-loop", input_path=csv),
        TwinParams(),
        tmp_path / "run",
        neurons=small_material(),
    )
    log, _ = read_log(tmp_path / "run" / "log.h5")
    assert np.all(log["duty"][1:50, 1] == 0.0) and np.all(log["duty"][1:50, 0] == 0.8)
    assert np.all(log["safety_flags"][1:50] & 4)
    assert summary["safety_events"]["events"]


def test_log_datasets_carry_units_columns_and_flag_bits(tmp_path):
    from twin.records.log import COLUMN_META

    csv = write_csv(tmp_path / "in.csv", ["0,0.5,0,0,0", "0.5,0,0,0,0"])
    run_on_twin(
        make_scenario("open-loop", input_path=csv),
        TwinParams(),
        tmp_path / "run",
        neurons=small_material(),
    )
    import h5py

    with h5py.File(tmp_path / "run" / "log.h5", "r") as f:
        assert set(COLUMN_META) == set(LOG_COLUMNS)
        for name in LOG_COLUMNS:
            assert f[name].attrs["unit"], name
        assert f["strain"].attrs["unit"] == "1 (fraction)"
        assert f["duty"].attrs["columns"] == "xz+, xz-, yz+, yz-"
        bits = json.loads(f["safety_flags"].attrs["bits"])
        assert bits["OVER_TEMP_XZP"] == 256 and bits["FAULT"] == 4096
        assert bool(f.attrs["complete"]) is True
        assert "mujoco" in json.loads(f.attrs["versions_json"])


class _HalfDutyActingAt:
    """xz+ at half duty, running ``action`` inside its ``period``-th update."""

    name = "acting"

    def __init__(self, period: int, action) -> None:  # type: ignore[no-untyped-def]
        self.period, self.action = period, action

    def reset(self) -> None:
        self.k = 0

    def update(self, t_s, measurement, reference):  # type: ignore[no-untyped-def]
        self.k += 1
        if self.k == self.period:
            self.action()
        return np.array([0.5, 0.0, 0.0, 0.0])


def _closed_loop_step_10_s(out, controller):  # type: ignore[no-untyped-def]
    """10 s of the step scenario on the twin (truth sensor, the small material) into ``out``."""
    from twin.run.scenarios import step_scenario

    return run_on_twin(
        step_scenario(duration_s=10.0),
        TwinParams(),
        out,
        controller,
        sensor="truth",
        neurons=small_material(),
    )


def test_an_interrupted_closed_loop_run_keeps_its_plots_and_partial_metrics(tmp_path):
    def interrupt() -> None:
        raise KeyboardInterrupt

    out = tmp_path / "run"
    with pytest.raises(KeyboardInterrupt):
        _closed_loop_step_10_s(out, _HalfDutyActingAt(100, interrupt))
    summary = json.loads((out / "summary.json").read_text())
    assert summary["complete"] is False and summary["error"] == "interrupted"
    assert summary["partial_metrics"] and summary["duration_s"] == pytest.approx(1.96, abs=1e-9)
    assert (out / "bend_temperature_current.png").stat().st_size > 10_000
    log, attrs = read_log(out / "log.h5")
    assert len(log["t_s"]) == 99 and not bool(attrs["complete"])  # the 100th never decided


def test_every_run_type_writes_one_summary_schema(tmp_path):
    from twin.run.scenarios import step_scenario

    p = TwinParams()
    runs = {
        "pulse": run_on_twin(
            make_scenario("pulse-fast", duration_s=2.0), p, tmp_path / "a", neurons=small_material()
        ),
        "duty": run_on_twin(
            make_scenario(
                "open-loop", input_path=write_csv(tmp_path / "d.csv", ["0,0.3,0,0,0", "1,0,0,0,0"])
            ),
            p,
            tmp_path / "b",
            neurons=small_material(),
        ),
        "step": run_on_twin(
            step_scenario(duration_s=2.0),
            p,
            tmp_path / "c",
            "pi",
            sensor="truth",
            neurons=small_material(),
        ),
    }
    for name, s in runs.items():
        assert set(s["max_temperature_c"]) == {"xz+", "xz-", "yz+", "yz-"}, name
        assert {"guard", "events", "flagged_steps", "steps"} <= set(s["safety_events"]), name
        assert s["duration_s"] == round(s["duration_s"], 6), name
    assert runs["pulse"]["safety_events"]["guard"] == "off"
    assert "peak_temperature_c" in runs["pulse"] and "peak_temperature_k" not in runs["pulse"]
    assert set(runs["step"]["energy_j"]) == {"xz+", "xz-", "yz+", "yz-"}
    # 2 s of a 60 deg step never settles: no steady-state error is claimed
    assert runs["step"]["settled"] is False
    assert runs["step"]["steady_state_error_theta_deg"] is None


@pytest.mark.filterwarnings("ignore::pytest.PytestUnraisableExceptionWarning")  # the dropped raise
def test_a_sigterm_a_finalizer_swallowed_still_ends_the_run_at_the_next_period(tmp_path):
    """A signal handler runs wherever the main thread is; inside a finalizer (a ``__del__``, a
    weak-reference callback) its Terminated is printed as "Exception ignored" and dropped. CI saw
    ``hil`` drive the rig to its end after a SIGTERM that way. The request is kept, and the loop
    raises it one period later (twin/run/interrupts.py)."""
    import signal

    from twin.run.interrupts import Terminated

    class SignalledInAFinalizer:
        def __del__(self) -> None:
            os.kill(os.getpid(), signal.SIGTERM)
            for _ in range(10_000):  # the handler runs here, and its raise is dropped
                pass

    out = tmp_path / "run"
    controller = _HalfDutyActingAt(100, SignalledInAFinalizer)  # made and finalized at once
    with pytest.raises(Terminated):
        _closed_loop_step_10_s(out, controller)
    assert controller.k == 100  # not one more decision
    summary = json.loads((out / "summary.json").read_text())
    assert summary["complete"] is False and summary["error"] == "terminated"
    log, _ = read_log(out / "log.h5")
    assert len(log["t_s"]) == 100


@pytest.mark.filterwarnings("ignore::pytest.PytestUnraisableExceptionWarning")  # the dropped raise
def test_a_sigterm_lost_outside_the_loop_survives_a_nested_block_and_is_raised_on_the_way_out():
    """``reproduce`` wraps every run's block in its own: a request dropped between two runs must
    not be cleared when the next run's block opens, and with no period to raise it, it is raised
    where the outer block ends."""
    import signal

    from twin.run.interrupts import Terminated, sigterm_as_interrupt

    class SignalledInAFinalizer:
        def __del__(self) -> None:
            os.kill(os.getpid(), signal.SIGTERM)
            for _ in range(10_000):
                pass

    inner_ran = after_inner = False
    with pytest.raises(Terminated):
        with sigterm_as_interrupt():
            SignalledInAFinalizer()  # between two runs: no loop is running
            with sigterm_as_interrupt():  # the next run's block: opens with the request kept
                inner_ran = True
            after_inner = True
    assert inner_ran and not after_inner  # raised where that block ended, not carried on
