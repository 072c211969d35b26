"""The figures of the reproduction report (``catheter-twin reproduce``): stacked panels of lines
with the thesis' bands drawn on them.

The experiments (:mod:`twin.app.reproduce`) hand over arrays; nothing here runs a model. Like
:mod:`twin.records.plots`, figures are built with matplotlib's object API and rendered by Agg when
saved: pyplot and the process-wide backend are never touched.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from matplotlib.figure import Figure

__all__ = ["Line", "Panel", "panels_figure", "save_figure"]

_DPI = 100


@dataclass(frozen=True)
class Line:
    """One series: ``y`` against ``x``, with a legend label and a matplotlib format string."""

    x: Any
    y: Any
    label: str = ""
    style: str = "-"
    color: str | None = None


@dataclass(frozen=True)
class Panel:
    """One axis: its lines, shaded bands ``(lo, hi, label)`` (a None bound runs to the axis edge),
    horizontal lines ``(y, label)`` and vertical lines ``(x, label)``."""

    ylabel: str
    lines: Sequence[Line]
    xlabel: str = ""
    title: str = ""
    bands: Sequence[tuple[float | None, float | None, str]] = field(default_factory=tuple)
    hlines: Sequence[tuple[float, str]] = field(default_factory=tuple)
    vlines: Sequence[tuple[float, str]] = field(default_factory=tuple)


def _finite(v: Any) -> bool:
    return bool(np.any(np.isfinite(np.asarray(v, dtype=float))))


def panels_figure(title: str, panels: Sequence[Panel], *, columns: int = 1) -> Figure:
    """A figure of ``panels`` in ``columns`` columns, the thesis' bands shaded green."""
    from matplotlib.figure import Figure

    rows = -(-len(panels) // columns)
    fig = Figure(figsize=(6.4 * columns, 2.9 * rows + 0.6), layout="constrained")
    axes = np.atleast_1d(fig.subplots(rows, columns, squeeze=False)).ravel()
    for ax, panel in zip(axes, panels, strict=False):
        for line in panel.lines:
            if _finite(line.x) and _finite(line.y):
                kw: dict[str, Any] = {"label": line.label or None, "lw": 1.2, "ms": 3}
                if line.color is not None:
                    kw["color"] = line.color
                ax.plot(line.x, line.y, line.style, **kw)
        for lo, hi, label in panel.bands:
            if lo is not None and hi is not None:
                ax.axhspan(lo, hi, color="tab:green", alpha=0.15, label=label or None)
            elif lo is not None or hi is not None:
                edge = lo if lo is not None else hi
                ax.axhline(edge, color="tab:green", ls="--", lw=1.0, label=label or None)
        for y, label in panel.hlines:
            ax.axhline(y, color="0.3", ls=":", lw=1.0, label=label or None)
        for k, (x, label) in enumerate(panel.vlines):
            ax.axvline(x, color=f"C{k}", ls=":", lw=1.2, label=label or None)
        ax.set_ylabel(panel.ylabel)
        if panel.xlabel:
            ax.set_xlabel(panel.xlabel)
        if panel.title:
            ax.set_title(panel.title, fontsize=9)
        ax.grid(True, alpha=0.3)
        handles, _ = ax.get_legend_handles_labels()
        if handles:
            ax.legend(fontsize=7, loc="best")
    for ax in axes[len(panels) :]:
        ax.set_visible(False)
    fig.suptitle(title, fontsize=10)
    return fig


def save_figure(fig: Figure, path: Path) -> Path:
    """Write ``fig`` as a PNG; returns ``path``."""
    fig.savefig(path, dpi=_DPI)
    return Path(path)
