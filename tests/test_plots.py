"""The run plots: what a reader sees must be there, and nothing that is not.

The figures are inspected before they are saved (``run_figures`` / ``tracking_figures``), on a
synthetic closed-loop step log and on an open-loop log without a tip sensor.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from matplotlib.lines import Line2D

from twin.params import TENDON_NAMES
from twin.records.plots import (
    PHI_UNDEFINED_BELOW_THETA_DEG,
    mask_phi,
    plot_run,
    plot_tracking,
    run_figures,
    tracking_figures,
)

LENGTH_M = 0.132


def step_log(*, sensor: bool = True, n: int = 1501, ts: float = 0.02) -> dict[str, np.ndarray]:
    """A 30 s closed-loop step to theta 60, phi 45 deg (reference from t = 1 s), with a 60 deg
    transient and a small steady-state wobble; the last row is the shutdown's zero duty."""
    t = np.arange(n) * ts
    on = t >= 1.0
    theta_ref = np.where(on, 60.0, 0.0)
    phi_ref = np.full(n, 45.0)
    theta = np.where(on, 60.0 * (1 - np.exp(-(t - 1.0) / 1.5)), 0.0) + 0.2 * np.sin(t)
    theta = np.abs(theta)
    phi = 45.0 + 20.0 * np.exp(-t / 2) + 0.3 * np.cos(2 * t)
    nan = np.full(n, np.nan)
    duty = np.zeros((n, 4))
    duty[:, 0] = duty[:, 2] = np.clip(1.0 - t / 30, 0.0, 1.0)
    duty[-1] = 0.0
    rng = np.random.default_rng(0)
    temperature = np.array([24.0, 25.0, 23.0, 24.5]) + np.outer(
        np.minimum(t, 10.0), [5.0, 0.1, 4.0, 0.2]
    )
    log = {
        "t_s": t,
        "theta_deg": theta,
        "phi_deg": phi,
        "theta_ref_deg": theta_ref,
        "phi_ref_deg": phi_ref,
        "theta_measured_deg": theta + 0.1 if sensor else nan,
        "phi_measured_deg": phi + 0.1 if sensor else nan,
        "duty": duty,
        "current_a": 0.32 * duty,
        "temperature_c": temperature,
        "temperature_estimate_c": temperature,
        "temperature_measured_c": np.full((n, 4), np.nan),
        "strain": 0.04 + 0.005 * rng.random((n, 4)),
        "stress_pa": 1e8 * rng.random((n, 4)),
        "tip_true_m": np.column_stack([0.01 * np.sin(t), 0.01 * np.cos(t), 0.12 + 0 * t]),
        "tip_measured_m": (
            np.column_stack([0.01 * np.sin(t), 0.01 * np.cos(t), 0.12 + 0 * t])
            if sensor
            else np.full((n, 3), np.nan)
        ),
    }
    return log


def open_loop_log() -> dict[str, np.ndarray]:
    log = step_log(sensor=False)
    log["theta_ref_deg"] = np.full(len(log["t_s"]), np.nan)
    log["phi_ref_deg"] = np.full(len(log["t_s"]), np.nan)
    return log


def lines_by_label(ax: Any) -> dict[str, Line2D]:
    return {line.get_label(): line for line in ax.get_lines()}


def all_figures(log: dict[str, np.ndarray], **kw: Any) -> dict[str, Any]:
    figures = run_figures(log, "t", temperature_limit_c=90.0)
    if np.any(np.isfinite(log["theta_ref_deg"])):
        figures.update(tracking_figures(log, "t", LENGTH_M, **kw))
    return figures


@pytest.mark.parametrize("make", [step_log, open_loop_log], ids=["closed-loop", "open-loop"])
def test_no_legend_entry_is_an_invisible_all_nan_line(make):  # type: ignore[no-untyped-def]
    for name, fig in all_figures(make()).items():
        for ax in fig.axes:
            for line in ax.get_lines():
                y = np.asarray(line.get_ydata(), dtype=float)
                assert np.isfinite(y).any(), f"{name}: all-NaN line {line.get_label()!r} drawn"
            handles, labels = ax.get_legend_handles_labels()
            legend = ax.get_legend()
            assert (legend is not None) == bool(handles), f"{name}: legend without entries"
            if legend is not None:
                assert [t.get_text() for t in legend.get_texts()] == labels


def test_open_loop_plot_has_no_measured_series():  # type: ignore[no-untyped-def]
    fig = run_figures(open_loop_log(), "open loop")["bend_temperature_current.png"]
    assert set(lines_by_label(fig.axes[0])) == {"theta (true)"}


def test_phi_is_masked_where_theta_is_below_one_degree():  # type: ignore[no-untyped-def]
    log = step_log()
    fig = tracking_figures(log, "step", LENGTH_M)["tracking.png"]
    phi_ax = fig.axes[1]
    lines = lines_by_label(phi_ax)
    for label, theta in (
        ("true", log["theta_deg"]),
        ("measured (held)", log["theta_measured_deg"]),
        ("reference", log["theta_ref_deg"]),
    ):
        y = np.asarray(lines[label].get_ydata(), dtype=float)
        small = theta < PHI_UNDEFINED_BELOW_THETA_DEG
        assert small.any() and (~small).any()
        assert np.isnan(y[small]).all(), label
        assert np.isfinite(y[~small]).all(), label
    phi_error = np.asarray(lines_by_label(fig.axes[2])["phi error"].get_ydata(), dtype=float)
    assert np.isnan(phi_error[log["theta_ref_deg"] < 1]).all()
    np.testing.assert_array_equal(
        mask_phi([10.0, 20.0, 30.0, 40.0], [0.5, 1.0, -2.0, np.nan]), [np.nan, 20.0, 30.0, np.nan]
    )


def test_error_panel_is_zoomed_on_the_steady_state():  # type: ignore[no-untyped-def]
    fig = tracking_figures(step_log(), "step", LENGTH_M)["tracking.png"]
    ax = fig.axes[2]
    lo, hi = ax.get_ylim()
    largest = max(np.nanmax(np.abs(line.get_ydata())) for line in ax.get_lines())
    assert largest > 40  # the 60 deg transient is in the data ...
    assert -5 < lo <= -1 and 1 <= hi < 5  # ... but the axis shows the steady state, +-1 at least
    assert "zoomed" in ax.get_ylabel()


def test_rise_and_settling_are_marked_when_given():  # type: ignore[no-untyped-def]
    log = step_log()
    metrics = {"rise_time_s": 3.3, "settling_time_s": 9.7}
    fig = tracking_figures(log, "step", LENGTH_M, metrics=metrics)["tracking.png"]
    theta_ax = fig.axes[0]
    settle = lines_by_label(theta_ax)["settled: 9.70 s"]
    np.testing.assert_allclose(settle.get_xdata(), [9.7, 9.7])  # t_s[0] = 0
    spans = [p for p in theta_ax.patches if p.get_label().startswith("rise 10-90 %")]
    assert len(spans) == 1
    x0, x1 = spans[0].get_x(), spans[0].get_x() + spans[0].get_width()
    assert x1 - x0 == pytest.approx(3.3)
    assert log["theta_deg"][np.searchsorted(log["t_s"], x0)] >= 6.0 > log["theta_deg"][0]
    assert "settled: 9.70 s" in [t.get_text() for t in theta_ax.get_legend().get_texts()]
    never = tracking_figures(
        log, "step", LENGTH_M, metrics={"rise_time_s": 3.3, "settling_time_s": None}
    )["tracking.png"]
    assert "not settled" in [t.get_text() for t in never.axes[0].texts]
    plain = tracking_figures(log, "step", LENGTH_M)["tracking.png"]
    assert not plain.axes[0].patches and not plain.axes[0].texts


def test_temperature_limit_is_drawn_when_given():  # type: ignore[no-untyped-def]
    log = step_log()
    ax = run_figures(log, "t", temperature_limit_c=90.0)["bend_temperature_current.png"].axes[1]
    limit = lines_by_label(ax)["limit"]
    np.testing.assert_allclose(limit.get_ydata(), [90.0, 90.0])
    assert limit.get_linestyle() == "--" and limit.get_color() == "r"
    assert ax.get_ylim()[1] > 90.0
    assert "limit" in [t.get_text() for t in ax.get_legend().get_texts()]
    ax = run_figures(log, "t")["bend_temperature_current.png"].axes[1]
    assert "limit" not in lines_by_label(ax)


def test_hardware_log_draws_the_measured_temperatures():  # type: ignore[no-untyped-def]
    log = step_log()
    log["temperature_measured_c"] = log["temperature_c"] + 1.0
    log["temperature_c"] = np.full_like(log["temperature_c"], np.nan)
    ax = run_figures(log, "t")["bend_temperature_current.png"].axes[1]
    assert set(lines_by_label(ax)) == {f"{name} (measured)" for name in TENDON_NAMES}
    for key in ("temperature_measured_c", "temperature_estimate_c"):  # none at all: no legend
        log[key] = log["temperature_c"]
    ax = run_figures(log, "t")["bend_temperature_current.png"].axes[1]
    assert not ax.get_lines() and ax.get_legend() is None


def test_stress_strain_panels_share_one_colour_scale():  # type: ignore[no-untyped-def]
    log = step_log()
    fig = run_figures(log, "t")["stress_strain.png"]
    scatters = [c for ax in fig.axes[:4] for c in ax.collections]
    assert len(scatters) == 4
    limits = {(sc.norm.vmin, sc.norm.vmax) for sc in scatters}
    assert limits == {(np.min(log["temperature_c"]), np.max(log["temperature_c"]))}
    assert len(fig.axes) == 5  # four panels and one colorbar


def test_duty_is_drawn_as_held_steps_to_the_shutdown_zero():  # type: ignore[no-untyped-def]
    fig = tracking_figures(step_log(), "step", LENGTH_M)["tracking.png"]
    duty = lines_by_label(fig.axes[3])
    assert set(duty) == set(TENDON_NAMES)
    assert {line.get_drawstyle() for line in duty.values()} == {"steps-post"}


def test_plot_functions_write_the_pngs(tmp_path):  # type: ignore[no-untyped-def]
    log = step_log()
    paths = plot_run(log, tmp_path, "step", temperature_limit_c=90.0)
    paths += plot_tracking(log, tmp_path, "step", LENGTH_M, metrics={"rise_time_s": 3.3})
    names = sorted(p.name for p in paths)
    assert names == [
        "bend_temperature_current.png",
        "stress_strain.png",
        "tip_path.png",
        "tracking.png",
    ]
    for p in paths:
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
