"""PNG plots of a sweep's results table: each metric's distribution over the cases.

The table comes in as columns (name -> one value per case, as ``twin.app.sweep.table_columns``
makes them; only rows whose ``status`` is ``ok`` are drawn). For each metric
(``<metric>.png``): on the left every case as a point (jittered sideways) over a box of the
quartiles, one box per group; on the right a histogram per group (outlines, so groups overlap
readably). Groups are the values of ``group_by`` (e.g. the controller, PI beside PID), else one
group of all cases. ``overview.png`` puts every metric's boxes on one page. Cases without a
finite value (a step that never settled) are counted in the panel, not drawn.

Figures use matplotlib's object API (rendered by Agg when saved), as :mod:`twin.records.plots`.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

__all__ = ["plottable_metrics", "distribution_figures", "plot_distributions", "SKIPPED_METRICS"]

SKIPPED_METRICS = frozenset({"duration_s", "wall_time_s", "rows"})
"""Metrics that are bookkeeping, not outcomes (the simulated and the loop's wall time)."""

_DPI = 110
_JITTER = 0.12
_SAME_RELATIVE = 1e-9
"""Values closer than this (relative) count as one value (a rise time of 2.3 s to rounding)."""
_MAX_OVERVIEW_POINTS = 300
"""The overview draws every case as a point up to this many cases, boxes only above."""


def _numbers(values: Sequence[Any]) -> np.ndarray:
    return np.array(
        [
            float(v) if isinstance(v, int | float) and not isinstance(v, bool) else math.nan
            for v in values
        ],
        dtype=float,
    )


def _ok(columns: Mapping[str, Sequence[Any]]) -> np.ndarray:
    status = columns.get("status")
    if status is None:
        return np.ones(len(next(iter(columns.values()), [])), dtype=bool)
    return np.array([s == "ok" for s in status], dtype=bool)


def plottable_metrics(columns: Mapping[str, Sequence[Any]], metrics: Sequence[str]) -> list[str]:
    """The metrics worth a plot: numeric (not flags), a finite value in some ok case, not a
    per-tendon or per-event detail (``key.name``) and not bookkeeping (:data:`SKIPPED_METRICS`)."""
    ok = _ok(columns)
    out = []
    for m in metrics:
        if "." in m or m in SKIPPED_METRICS or m not in columns:
            continue
        values = [v for v, good in zip(columns[m], ok, strict=True) if good]
        if any(isinstance(v, bool) for v in values):
            continue
        if np.any(np.isfinite(_numbers(values))):
            out.append(m)
    return out


def _groups(
    columns: Mapping[str, Sequence[Any]], group_by: str | None
) -> list[tuple[str, np.ndarray]]:
    ok = _ok(columns)
    if group_by is None or group_by not in columns:
        return [("all cases", ok)]
    labels = [str(v) for v in columns[group_by]]
    names = list(dict.fromkeys(lab for lab, good in zip(labels, ok, strict=True) if good))
    return [(n, ok & np.array([lab == n for lab in labels], dtype=bool)) for n in names]


def _colour(k: int) -> Any:
    from matplotlib import colormaps

    return colormaps["tab10"](k % 10)


def _boxes(ax: Axes, y: np.ndarray, groups: list[tuple[str, np.ndarray]], points: bool) -> None:
    """Quartile boxes and (optionally) every case as a jittered point, one column per group."""
    rng = np.random.default_rng(0)  # the same jitter on every redraw
    ticks, labels = [], []
    for k, (name, mask) in enumerate(groups):
        values = y[mask]
        finite = values[np.isfinite(values)]
        missing = len(values) - len(finite)
        ticks.append(k)
        labels.append(f"{name}\nn={len(finite)}" + (f" (+{missing} none)" if missing else ""))
        if len(finite) == 0:
            continue
        ax.boxplot(
            finite,
            positions=[k],
            widths=0.5,
            showfliers=False,
            medianprops={"color": _colour(k), "linewidth": 2},
            boxprops={"color": "0.35"},
            whiskerprops={"color": "0.35"},
            capprops={"color": "0.35"},
        )
        if points:
            x = k + rng.uniform(-_JITTER, _JITTER, len(finite))
            ax.plot(x, finite, "o", ms=4, alpha=0.75, color=_colour(k), mec="none")
        ax.annotate(
            f"{np.median(finite):.3g}",
            (k + 0.27, float(np.median(finite))),
            fontsize=8,
            va="center",
            color=_colour(k),
        )
    ax.set_xticks(ticks, labels, fontsize=8)
    ax.set_xlim(-0.6, len(groups) - 0.4)
    ax.grid(True, axis="y", alpha=0.3)
    ax.ticklabel_format(axis="y", useOffset=False)
    span = _constant_span(y[np.any([m for _, m in groups], axis=0)])
    if span is not None:
        ax.set_ylim(*span)


def _constant_span(values: np.ndarray) -> tuple[float, float] | None:
    """Limits around a value every case shares (to rounding), else None: a flat row of points
    in the middle of the panel instead of an axis of 1e-13 steps."""
    finite = values[np.isfinite(values)]
    if len(finite) == 0:
        return None
    lo, hi = float(np.min(finite)), float(np.max(finite))
    centre = 0.5 * (lo + hi)
    if hi - lo > _SAME_RELATIVE * max(abs(centre), 1e-12):
        return None
    pad = max(0.05 * abs(centre), 1e-3)
    return centre - pad, centre + pad


def _histogram(ax: Axes, y: np.ndarray, groups: list[tuple[str, np.ndarray]]) -> None:
    finite_all = y[np.isfinite(y) & np.any([m for _, m in groups], axis=0)]
    span = _constant_span(finite_all)
    lo, hi = span or (float(np.min(finite_all)), float(np.max(finite_all)))
    n_bins = int(np.clip(np.sqrt(len(finite_all)) * 2, 5, 30))
    bins = np.linspace(lo, hi, n_bins + 1).tolist()
    for k, (name, mask) in enumerate(groups):
        values = y[mask]
        values = values[np.isfinite(values)]
        if len(values):
            colour = _colour(k)
            ax.hist(values, bins=bins, histtype="stepfilled", alpha=0.25, color=colour)
            ax.hist(values, bins=bins, histtype="step", linewidth=1.8, color=colour, label=name)
    ax.set_ylabel("cases")
    ax.ticklabel_format(axis="x", useOffset=False)
    from matplotlib.ticker import MaxNLocator

    ax.yaxis.set_major_locator(MaxNLocator(integer=True))
    ax.grid(True, alpha=0.3)
    if len(groups) > 1:
        ax.legend(fontsize=8, frameon=False)


def _figure(**kwargs: Any) -> Figure:
    from matplotlib.figure import Figure

    return Figure(dpi=_DPI, layout="constrained", **kwargs)


def distribution_figures(
    columns: Mapping[str, Sequence[Any]],
    metrics: Sequence[str],
    *,
    title: str = "sweep",
    group_by: str | None = None,
) -> dict[str, Figure]:
    """File name -> figure: ``<metric>.png`` for each of :func:`plottable_metrics` and
    ``overview.png`` (none when no metric has a value)."""
    chosen = plottable_metrics(columns, metrics)
    groups = _groups(columns, group_by)
    by = f" by {group_by}" if group_by and len(groups) > 1 else ""
    figures: dict[str, Figure] = {}
    for m in chosen:
        y = _numbers(columns[m])
        fig = _figure(figsize=(9.0, 4.0))
        left, right = fig.subplots(1, 2, width_ratios=[max(1.2, 0.6 * len(groups)), 1.6])
        _boxes(left, y, groups, points=True)
        left.set_ylabel(m)
        left.set_title("each case (box: quartiles, label: median)", fontsize=9)
        _histogram(right, y, groups)
        right.set_xlabel(m)
        right.set_title("distribution", fontsize=9)
        fig.suptitle(f"{title}: {m}{by}")
        figures[f"{re.sub(r'[^A-Za-z0-9_+-]', '_', m)}.png"] = fig
    if chosen:
        ncols = min(4, len(chosen))
        nrows = math.ceil(len(chosen) / ncols)
        fig = _figure(figsize=(3.2 * ncols, 2.7 * nrows))
        axes = np.atleast_1d(fig.subplots(nrows, ncols, squeeze=False)).ravel()
        few = int(_ok(columns).sum()) <= _MAX_OVERVIEW_POINTS
        for ax, m in zip(axes, chosen, strict=False):
            _boxes(ax, _numbers(columns[m]), groups, points=few)
            ax.set_title(m, fontsize=9)
            ax.tick_params(labelsize=7)
        for ax in axes[len(chosen) :]:
            ax.set_visible(False)
        fig.suptitle(f"{title}: every metric{by} ({int(_ok(columns).sum())} ok cases)")
        figures["overview.png"] = fig
    return figures


def plot_distributions(
    columns: Mapping[str, Sequence[Any]],
    metrics: Sequence[str],
    out_dir: Path,
    *,
    title: str = "sweep",
    group_by: str | None = None,
) -> list[Path]:
    """Save :func:`distribution_figures` into ``out_dir``; returns the paths."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = []
    for name, fig in distribution_figures(columns, metrics, title=title, group_by=group_by).items():
        path = out_dir / name
        fig.savefig(path)
        paths.append(path)
    return paths
