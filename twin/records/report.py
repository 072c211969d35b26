"""The reproduction report: ``report.md``, ``report.html`` and ``report.json`` of
``catheter-twin reproduce`` (:mod:`twin.app.reproduce` measures, this module writes).

Each row is one thesis figure (:mod:`twin.records.thesis_figures`): its section or figure, the
quantity, the thesis' value, the twin's value, the band, the verdict, the rig's orientation to
gravity the value was measured in, how it was measured, and the plot beside it. The Markdown has
the whole table first and a section per experiment with its figures linked; the HTML shows each
experiment's rows next to its figures (PNG files in the same folder, linked, not inlined).
"""

from __future__ import annotations

import html
import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from twin.records.log import jsonable
from twin.records.thesis_figures import Band, ThesisFigure

__all__ = [
    "ReportRow",
    "ReportSection",
    "Report",
    "format_value",
    "report_dict",
    "markdown_table",
    "write_report",
    "REPORT_FILES",
]

REPORT_FILES = ("report.md", "report.html", "report.json")
"""What :func:`write_report` writes into the report folder."""


@dataclass(frozen=True)
class ReportRow:
    """One thesis figure against the twin.

    Attributes:
        figure: The table entry (thesis value, band source, test).
        value: The twin's value in ``figure.unit``; None when nothing was measured.
        band: The band it was judged in (``max_from`` resolved).
        verdict: ``pass``, ``fail`` or ``error`` (:data:`twin.records.thesis_figures.VERDICTS`).
        gravity: The rig's orientation to gravity the value was measured in.
        setup: How it was measured (controller, sensor, current, ...).
        detail: Why there is no value, or the numbers behind a difference.
        plot: The PNG beside it (a file name in the report folder), or None.
    """

    figure: ThesisFigure
    value: float | None
    band: Band
    verdict: str
    gravity: str
    setup: str = ""
    detail: str = ""
    plot: str | None = None


@dataclass(frozen=True)
class ReportSection:
    """One experiment: what it ran, its figures, its run folders, its wall time and error."""

    name: str
    title: str
    description: str
    plots: Sequence[str] = ()
    runs: Sequence[str] = ()
    notes: Sequence[str] = ()
    wall_s: float = 0.0
    error: str | None = None


@dataclass(frozen=True)
class Report:
    """The whole report: a header of ``(label, value)`` lines, the rows, the sections."""

    title: str
    mode: str
    mode_note: str
    header: Sequence[tuple[str, str]]
    rows: Sequence[ReportRow]
    sections: Sequence[ReportSection]
    wall_s: float
    extra: Mapping[str, Any] = field(default_factory=dict)

    def counts(self) -> dict[str, int]:
        """Rows per verdict."""
        out = {"pass": 0, "fail": 0, "error": 0}
        for r in self.rows:
            out[r.verdict] = out.get(r.verdict, 0) + 1
        return out


def format_value(value: float | None, unit: str = "") -> str:
    """A twin value for the table: 4 significant digits, the unit, "n/a" without a value."""
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "n/a"
    if float(value).is_integer() and abs(value) < 1e6:
        text = f"{value:.0f}"
    else:  # two decimals from 100 up: 190.00 MPa, 346.92 K
        text = f"{value:.2f}" if abs(value) >= 100.0 else f"{value:.4g}"
    return f"{text} {unit}" if unit and unit != "1" else text


def _row_dict(row: ReportRow) -> dict[str, Any]:
    f = row.figure
    return {
        "id": f.id,
        "experiment": f.experiment,
        "thesis_ref": f.thesis_ref,
        "quantity": f.quantity,
        "unit": f.unit,
        "thesis": f.thesis,
        "thesis_value": f.thesis_value,
        "twin_value": row.value,
        "band": row.band.to_dict(),
        "band_text": row.band.text(f.unit),
        "band_source": f.band_source,
        "checked_by": f.checked_by,
        "verdict": row.verdict,
        "gravity": row.gravity,
        "setup": row.setup,
        "detail": row.detail,
        "note": f.note,
        "plot": row.plot,
    }


def report_dict(report: Report) -> dict[str, Any]:
    """The machine-readable report (``report.json``, ``--json``)."""
    return jsonable(
        {
            "title": report.title,
            "mode": report.mode,
            "mode_note": report.mode_note,
            "header": dict(report.header),
            "wall_time_s": report.wall_s,
            "counts": report.counts(),
            "rows": [_row_dict(r) for r in report.rows],
            "experiments": [
                {
                    "name": s.name,
                    "title": s.title,
                    "wall_time_s": s.wall_s,
                    "error": s.error,
                    "plots": list(s.plots),
                    "runs": list(s.runs),
                }
                for s in report.sections
            ],
            **dict(report.extra),
        }
    )


def _md(text: str) -> str:
    return str(text).replace("|", "\\|").replace("\n", " ")


def _twin_cell(row: ReportRow) -> str:
    text = format_value(row.value, row.figure.unit)
    return f"{text} ({row.detail})" if row.detail else text


_VERDICT_MD = {"pass": "pass", "fail": "**FAIL**", "error": "**ERROR**"}


def markdown_table(rows: Sequence[ReportRow], *, with_plot: bool = True) -> str:
    """The rows as a Markdown table (thesis ref, quantity, thesis, twin, band, verdict, gravity,
    setup, plot)."""
    head = ["#", "thesis", "quantity", "thesis value", "twin", "band", "verdict", "gravity"]
    head += ["setup"] + (["plot"] if with_plot else [])
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for k, r in enumerate(rows, 1):
        f = r.figure
        band = r.band.text(f.unit) + ("" if f.band_source == "test" else f" ({f.band_source})")
        cells = [
            str(k),
            f.thesis_ref,
            f.quantity,
            f.thesis,
            _twin_cell(r),
            band,
            _VERDICT_MD.get(r.verdict, r.verdict),
            r.gravity,
            r.setup,
        ]
        if with_plot:
            cells.append(f"[{r.plot}]({r.plot})" if r.plot else "")
        lines.append("| " + " | ".join(_md(c) for c in cells) + " |")
    return "\n".join(lines)


def _markdown(report: Report) -> str:
    c = report.counts()
    out = [f"# {report.title}", ""]
    out.append(
        f"**{c['pass']} pass, {c['fail']} fail, {c['error']} error** of {len(report.rows)} rows; "
        f"mode **{report.mode}**, {report.wall_s:.0f} s."
    )
    out += ["", report.mode_note, ""]
    out += [f"- {label}: {value}" for label, value in report.header]
    out += [
        "",
        "Bands come from the test named in `report.json` (`checked_by`) unless the band column "
        "says otherwise: `thesis-facts` (the project's thesis facts, no test), `issue-13` (a goal "
        "of issue 13, no test yet), `bench` (a goal of `catheter-twin bench`). Every twin value is "
        "measured by this run.",
        "",
        "## All rows",
        "",
        markdown_table(report.rows),
        "",
    ]
    for s in report.sections:
        out += [f"## {s.title}", "", s.description, ""]
        if s.error:
            out += [f"**The experiment raised:** `{_md(s.error)}`", ""]
        rows = [r for r in report.rows if r.figure.experiment == s.name]
        notes = [f"- {r.figure.id}: {r.figure.note}" for r in rows if r.figure.note]
        notes += [f"- {n}" for n in s.notes]
        if notes:
            out += ["Notes:", "", *notes, ""]
        out += [f"![{p}]({p})" for p in s.plots]
        if s.plots:
            out.append("")
        runs = ", ".join(f"`{r}`" for r in s.runs)
        out += [f"Wall time {s.wall_s:.1f} s." + (f" Run folders: {runs}." if runs else ""), ""]
    return "\n".join(out)


_CSS = """
body { font-family: sans-serif; margin: 1.5em; max-width: 1500px; }
table { border-collapse: collapse; font-size: 0.85em; }
th, td { border: 1px solid #ccc; padding: 3px 6px; vertical-align: top; }
th { background: #eee; }
td.pass { background: #dff0d8; } td.fail { background: #f2dede; font-weight: bold; }
td.error { background: #ddd; font-weight: bold; }
.experiment { display: flex; flex-wrap: wrap; gap: 1em; align-items: flex-start; }
.experiment .rows { flex: 1 1 600px; } .experiment .plots { flex: 1 1 500px; }
.plots img { max-width: 100%; border: 1px solid #ddd; margin-bottom: 0.5em; }
.note { color: #555; font-size: 0.85em; }
"""


def _h(text: Any) -> str:
    return html.escape(str(text))


def _html_rows(rows: Sequence[ReportRow]) -> str:
    head = ["thesis", "quantity", "thesis value", "twin", "band", "verdict", "gravity", "setup"]
    out = ["<table><tr>" + "".join(f"<th>{h}</th>" for h in head) + "</tr>"]
    for r in rows:
        f = r.figure
        band = r.band.text(f.unit)
        if f.band_source != "test":
            band += f" <span class='note'>({_h(f.band_source)})</span>"
        else:
            band = f"<span title='{_h(f.checked_by)}'>{_h(band)}</span>"
        cells = [
            _h(f.thesis_ref),
            _h(f.quantity) + (f"<div class='note'>{_h(f.note)}</div>" if f.note else ""),
            _h(f.thesis),
            _h(_twin_cell(r)),
            band,
            f"<td class='{_h(r.verdict)}'>{_h(r.verdict)}</td>",
            _h(r.gravity),
            _h(r.setup),
        ]
        out.append(
            "<tr>" + "".join(c if c.startswith("<td") else f"<td>{c}</td>" for c in cells) + "</tr>"
        )
    out.append("</table>")
    return "\n".join(out)


def _html(report: Report) -> str:
    c = report.counts()
    parts = [
        "<!DOCTYPE html>",
        "<html><head><meta charset='utf-8'>",
        f"<title>{_h(report.title)}</title><style>{_CSS}</style></head><body>",
        f"<h1>{_h(report.title)}</h1>",
        f"<p><b>{c['pass']} pass, {c['fail']} fail, {c['error']} error</b> of {len(report.rows)} "
        f"rows; mode <b>{_h(report.mode)}</b>, {report.wall_s:.0f} s.</p>",
        f"<p>{_h(report.mode_note)}</p>",
        "<ul>" + "".join(f"<li>{_h(k)}: {_h(v)}</li>" for k, v in report.header) + "</ul>",
        "<p class='note'>Bands come from the test named in report.json (checked_by; hover the "
        "band) unless marked: thesis-facts (no test), issue-13 (a goal, no test yet), bench (a "
        "goal of catheter-twin bench). Every twin value is measured by this run.</p>",
    ]
    parts.append(
        "<table><tr><th>experiment</th><th>rows</th><th>pass</th><th>fail</th><th>error</th>"
        "<th>wall time</th></tr>"
    )
    for s in report.sections:
        verdicts = [r.verdict for r in report.rows if r.figure.experiment == s.name]
        cells = [f"<a href='#{_h(s.name)}'>{_h(s.title)}</a>", str(len(verdicts))]
        for v in ("pass", "fail", "error"):
            n = verdicts.count(v)
            cells.append(f"<td class='{v if n and v != 'pass' else ''}'>{n}</td>")
        cells.append(f"{s.wall_s:.1f} s")
        parts.append(
            "<tr>" + "".join(c if c.startswith("<td") else f"<td>{c}</td>" for c in cells) + "</tr>"
        )
    parts.append("</table>")
    for s in report.sections:
        rows = [r for r in report.rows if r.figure.experiment == s.name]
        parts.append(f"<h2 id='{_h(s.name)}'>{_h(s.title)}</h2><p>{_h(s.description)}</p>")
        if s.error:
            parts.append(f"<p><b>The experiment raised:</b> <code>{_h(s.error)}</code></p>")
        parts.append("<div class='experiment'><div class='rows'>")
        parts.append(_html_rows(rows))
        if s.notes:
            parts.append("<ul class='note'>" + "".join(f"<li>{_h(n)}</li>" for n in s.notes))
            parts.append("</ul>")
        runs = ", ".join(f"<a href='{_h(r)}'>{_h(r)}</a>" for r in s.runs)
        parts.append(
            f"<p class='note'>Wall time {s.wall_s:.1f} s."
            + (f" Run folders: {runs}." if runs else "")
            + "</p></div><div class='plots'>"
        )
        parts += [f"<a href='{_h(p)}'><img src='{_h(p)}' alt='{_h(p)}'></a>" for p in s.plots]
        parts.append("</div></div>")
    parts.append("</body></html>")
    return "\n".join(parts)


def write_report(report: Report, out_dir: Path) -> dict[str, Path]:
    """Write :data:`REPORT_FILES` into ``out_dir`` (which holds the PNGs); returns their paths."""
    out_dir = Path(out_dir)
    paths = {name: out_dir / name for name in REPORT_FILES}
    paths["report.md"].write_text(_markdown(report) + "\n", encoding="utf-8")
    paths["report.html"].write_text(_html(report) + "\n", encoding="utf-8")
    paths["report.json"].write_text(
        json.dumps(report_dict(report), indent=1) + "\n", encoding="utf-8"
    )
    return paths
