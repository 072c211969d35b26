"""``catheter-twin sweep``, engine-independent: the sweep folder, the worker function, resume and
the results table.

A sweep folder::

    DIR/sweep.json        the checked spec (canonical JSON, file hashes) and its expanded cases
    DIR/sweep.toml        a copy of the spec as written
    DIR/cases/<id>/       one run folder per case (run_on_twin, as catheter-twin run writes it)
                          plus case.json (its table row) and, for a failed case, error.txt
    DIR/results.parquet   one row per finished case; results.csv the same table
    DIR/plots/            each metric's distribution (twin.records.sweep_plots)

:func:`run_case` is the worker: it runs one case into its folder and writes ``case.json`` last, so
a case counts as done only when ``case.json`` says ``ok`` and ``summary.json`` is complete. A rerun
on the same folder (:func:`run_sweep`) skips the done cases and redoes the rest from an empty
folder: cases a killed sweep left half-written, and failed ones. A spec that differs from the
recorded one is refused. The engines that call :func:`run_case` (a process pool, Ray) are in
:mod:`twin.app.sweep_engines`.
"""

from __future__ import annotations

import contextlib
import csv
import dataclasses
import json
import os
import shutil
import sys
import time
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from twin.app.sweep_spec import Case, SweepSpec
from twin.app.sweep_worker import (
    _ECHO_KEYS,
    CASE_FILE,
    CASES_DIR,
    ROW_HEAD,
    TIMING_COLUMNS,
    Job,
    _write_json,
    failed_row,
    metrics_of,
    run_case,
    worker_environment,
)
from twin.errors import InvalidInput
from twin.run.progress import resolve_progress

__all__ = [
    "SWEEP_FILE",
    "CASES_DIR",
    "CASE_FILE",
    "RESULTS_PARQUET",
    "RESULTS_CSV",
    "PLOTS_DIR",
    "TIMING_COLUMNS",
    "Job",
    "SweepOutcome",
    "SweepFolderError",
    "worker_environment",
    "run_case",
    "failed_row",
    "metrics_of",
    "finished_row",
    "open_sweep",
    "table_columns",
    "write_table",
    "read_rows",
    "run_sweep",
]

SWEEP_FILE = "sweep.json"
SPEC_COPY = "sweep.toml"
RESULTS_PARQUET = "results.parquet"
RESULTS_CSV = "results.csv"
PLOTS_DIR = "plots"
LOCK_FILE = ".sweep.lock"
FORMAT = 1
"""Version of ``sweep.json``."""


class SweepFolderError(InvalidInput):
    """``--out`` cannot hold this sweep (another sweep's folder, a non-empty folder, busy)."""


def finished_row(out_dir: Path, case: Case) -> dict[str, Any] | None:
    """The row of ``case`` when its folder holds a finished run (``case.json`` ok, for this case,
    and a complete ``summary.json``); None when it must be run (again)."""
    folder = out_dir / CASES_DIR / case.id
    try:
        row = json.loads((folder / CASE_FILE).read_text(encoding="utf-8"))
        summary = json.loads((folder / "summary.json").read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    if not (isinstance(row, dict) and isinstance(summary, dict)):
        return None
    if row.get("status") != "ok" or row.get("case_id") != case.id:
        return None
    return row if summary.get("complete") is True else None


def _flat(data: Any, prefix: str = "") -> dict[str, Any]:
    if isinstance(data, dict):
        out: dict[str, Any] = {}
        for k, v in data.items():
            out.update(_flat(v, f"{prefix}{k}."))
        return out or {prefix.rstrip("."): {}}
    return {prefix.rstrip("."): data}


def _differences(recorded: Mapping[str, Any], now: Mapping[str, Any]) -> list[str]:
    a, b = _flat(dict(recorded)), _flat(dict(now))
    return sorted(k for k in set(a) | set(b) if a.get(k, "<absent>") != b.get(k, "<absent>"))


def open_sweep(spec: SweepSpec, out_dir: Path) -> list[Case]:
    """The cases of ``spec`` in ``out_dir``: a new folder records the spec and its cases; an
    existing sweep folder must hold the same spec (its recorded cases are then used).

    Raises:
        SweepFolderError: ``out_dir`` holds another spec, or is a non-empty folder that is not a
            sweep folder.
    """
    record = out_dir / SWEEP_FILE
    canonical = json.loads(json.dumps(spec.canonical))
    if record.is_file():
        try:
            stored = json.loads(record.read_text(encoding="utf-8"))
            recorded_spec, recorded_cases = stored["spec"], stored["cases"]
        except (OSError, ValueError, KeyError, TypeError) as exc:
            raise SweepFolderError(f"{record}: not a readable sweep record ({exc})") from None
        if recorded_spec != canonical:
            keys = ", ".join(_differences(recorded_spec, canonical)[:6])
            raise SweepFolderError(
                f"{out_dir} holds a sweep of another spec (differs in: {keys}); rerun it with "
                f"the spec in {out_dir / SPEC_COPY}, or choose a new --out"
            )
        return [Case(c["index"], c["id"], c["options"]) for c in recorded_cases]
    if out_dir.exists() and (not out_dir.is_dir() or any(out_dir.iterdir())):
        raise SweepFolderError(
            f"output folder {out_dir} exists, is not empty and holds no {SWEEP_FILE}; choose another"
        )
    if not spec.cases:  # a spec from parse_spec alone: expand and check it here
        from twin.app.sweep_cases import check_cases

        spec = dataclasses.replace(spec, cases=tuple(check_cases(spec)))
    cases = list(spec.cases)
    try:
        (out_dir / CASES_DIR).mkdir(parents=True, exist_ok=True)
        with contextlib.suppress(OSError):
            shutil.copyfile(spec.path, out_dir / SPEC_COPY)
        stored = {
            "format": FORMAT,
            "spec": canonical,
            "cases": [{"index": c.index, "id": c.id, "options": c.options} for c in cases],
        }
        _write_json(record, stored)
    except OSError as exc:
        raise SweepFolderError(f"cannot write the sweep folder {out_dir}: {exc.strerror}") from None
    return cases


@contextlib.contextmanager
def _locked(out_dir: Path) -> Iterator[None]:
    """One sweep at a time per folder (an advisory lock, released when the process ends)."""
    try:
        import fcntl
    except ImportError:  # not POSIX: no lock
        yield
        return
    with open(out_dir / LOCK_FILE, "a+") as handle:
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            raise SweepFolderError(f"{out_dir} is being swept by another process") from None
        try:
            yield
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)


# ------------------------------------------------------------------------------------- table


def table_columns(rows: Sequence[Mapping[str, Any]]) -> dict[str, list[Any]]:
    """Rows (as :func:`run_case` returns them) -> columns: :data:`ROW_HEAD`, every option, every
    metric (a metric named like an option is the summary echoing it, and is dropped); a value a
    row lacks is None."""
    names: dict[str, None] = dict.fromkeys(ROW_HEAD)
    for row in rows:
        names.update(dict.fromkeys(row.get("options", {})))
    options = set(names)
    for row in rows:
        names.update(dict.fromkeys(k for k in row.get("metrics", {}) if k not in options))
    columns: dict[str, list[Any]] = {n: [] for n in names}
    for row in rows:
        flat = {**row.get("metrics", {}), **row.get("options", {})}
        flat.update({k: row.get(k) for k in ROW_HEAD})
        for n in names:
            columns[n].append(flat.get(n))
    return columns


def _arrow_table(columns: Mapping[str, list[Any]]) -> Any:
    import pyarrow as pa

    arrays = {}
    for name, values in columns.items():
        try:
            arrays[name] = pa.array(values)
        except (pa.ArrowInvalid, pa.ArrowTypeError):  # mixed types: kept as text
            arrays[name] = pa.array([None if v is None else str(v) for v in values])
    return pa.table(arrays)


def write_table(out_dir: Path, rows: Sequence[Mapping[str, Any]]) -> tuple[Path, Path]:
    """``results.parquet`` and ``results.csv`` (same columns, rows by case index)."""
    import pyarrow.parquet as pq

    columns = table_columns(sorted(rows, key=lambda r: r["index"]))
    parquet, text = out_dir / RESULTS_PARQUET, out_dir / RESULTS_CSV
    tmp = parquet.with_name(parquet.name + ".tmp")
    pq.write_table(_arrow_table(columns), tmp)
    os.replace(tmp, parquet)
    tmp = text.with_name(text.name + ".tmp")
    with open(tmp, "w", newline="", encoding="utf-8") as f:
        writer = csv.writer(f)
        writer.writerow(columns)
        for values in zip(*columns.values(), strict=True):
            writer.writerow(["" if v is None else v for v in values])
    os.replace(tmp, text)
    return parquet, text


def read_rows(out_dir: Path) -> list[dict[str, Any]]:
    """The rows of ``results.parquet`` as dicts (for tests and notebooks)."""
    import pyarrow.parquet as pq

    return pq.read_table(out_dir / RESULTS_PARQUET).to_pylist()


# ---------------------------------------------------------------------------------- progress


class _Progress:
    """Cases done: a bar on a terminal, a plain line per case (at most ~100) elsewhere."""

    def __init__(self, total: int, skipped: int, mode: str | bool | None) -> None:
        self.mode = resolve_progress(mode)  # type: ignore[arg-type]
        self.total, self.done, self.failed = total, 0, 0
        self.t0 = time.perf_counter()
        self.bar = None
        if self.mode == "bar":
            from tqdm import tqdm

            self.bar = tqdm(total=total, unit="case", desc="sweep")
        elif self.mode == "lines" and skipped:
            print(f"sweep: {skipped} case(s) already done, {total} to run", file=sys.stderr)

    def update(self, row: Mapping[str, Any]) -> None:
        self.done += 1
        self.failed += row["status"] != "ok"
        if self.bar is not None:
            self.bar.update(1)
            self.bar.set_postfix(failed=self.failed)
            return
        step = max(1, -(-self.total // 100))  # at most ~100 lines
        if self.mode == "lines" and (self.done % step == 0 or self.done == self.total):
            wall = time.perf_counter() - self.t0
            left = wall / self.done * (self.total - self.done)
            print(
                f"sweep: {self.done}/{self.total} cases ({100 * self.done / self.total:.0f} %), "
                f"{self.failed} failed, {wall:.1f} s wall, ~{left:.0f} s left "
                f"(last: {row['case_id']} {row['status']})",
                file=sys.stderr,
                flush=True,
            )

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


# --------------------------------------------------------------------------------- the sweep


@dataclass
class SweepOutcome:
    """What :func:`run_sweep` did."""

    out_dir: Path
    cases: int
    ran: int
    skipped: int
    failed: int
    wall_s: float
    results: list[Path] = field(default_factory=list)
    plots: list[Path] = field(default_factory=list)

    def to_dict(self) -> dict[str, Any]:
        return {
            "out": str(self.out_dir),
            "cases": self.cases,
            "ran": self.ran,
            "skipped": self.skipped,
            "failed": self.failed,
            "wall_s": self.wall_s,
            "results": [str(p) for p in self.results],
            "plots": [str(p) for p in self.plots],
        }


def plot_results(spec: SweepSpec, out_dir: Path, rows: Sequence[Mapping[str, Any]]) -> list[Path]:
    """Each metric's distribution into ``DIR/plots/`` (grouped by controller when it is swept)."""
    from twin.records.sweep_plots import plot_distributions

    columns = table_columns(sorted(rows, key=lambda r: r["index"]))
    metrics = [k for r in rows for k in r.get("metrics", {}) if k not in _ECHO_KEYS]
    group = "controller" if "controller" in spec.grid else None
    for old in (out_dir / PLOTS_DIR).glob("*.png"):  # a rerun's metrics may differ
        old.unlink()
    return plot_distributions(
        columns, list(dict.fromkeys(metrics)), out_dir / PLOTS_DIR, title=spec.name, group_by=group
    )


def run_sweep(
    spec: SweepSpec,
    out_dir: Path,
    *,
    engine: str = "local",
    workers: int | None = None,
    address: str | None = None,
    progress: bool | str | None = None,
    plots: bool = True,
) -> SweepOutcome:
    """Run every case of ``spec`` not yet done in ``out_dir``, then write the table and plots.

    Args:
        spec: A checked spec (:func:`twin.app.sweep_cases.load_spec`).
        out_dir: The sweep folder (new, empty, or a sweep of the same spec to resume).
        engine: ``local`` (a process pool) or ``ray`` (:mod:`twin.app.sweep_engines`).
        workers: Runs at once (default: local one per core, Ray the cluster's CPUs).
        address: Ray: a running cluster (default: start a local one).
        progress: A bar on a terminal, plain lines elsewhere (None), off (False).
        plots: Write ``DIR/plots/``.

    The table is written on every way out (an interrupt too, with the cases finished so far).

    Raises:
        SweepFolderError: ``out_dir`` holds another sweep or is busy.
        InvalidInput: an unknown engine, Ray missing.
    """
    from twin.app.sweep_engines import check_engine, run_jobs

    t0 = time.perf_counter()
    out_dir = Path(out_dir)
    check_engine(engine, workers, address)
    cases = open_sweep(spec, out_dir)
    rows: dict[int, dict[str, Any]] = {}
    with _locked(out_dir):
        todo = []
        for case in cases:
            row = finished_row(out_dir, case)
            if row is None:
                todo.append(case)
            else:
                rows[case.index] = row
        for case in todo:  # half-written or failed: redone from an empty folder
            shutil.rmtree(out_dir / CASES_DIR / case.id, ignore_errors=True)
        skipped = len(rows)
        bar = _Progress(len(todo), skipped, progress)
        # each job carries the spec (not every case), with absolute paths: a Ray worker on
        # another node has another working folder
        light = dataclasses.replace(spec, path=spec.path.resolve(), cases=())
        jobs = [Job(light, case, str(out_dir.resolve())) for case in todo]
        stream = iter(run_jobs(jobs, engine=engine, workers=workers, address=address))
        try:
            for row in stream:
                rows[row["index"]] = row
                bar.update(row)
        finally:
            close = getattr(stream, "close", None)  # a generator: stops the engine's workers
            if close is not None:
                close()
            bar.close()
            finished = [rows[i] for i in sorted(rows)]
            results = list(write_table(out_dir, finished)) if finished else []
        figures = plot_results(spec, out_dir, finished) if plots and finished else []
    failed = sum(r["status"] != "ok" for r in finished)
    return SweepOutcome(
        out_dir=out_dir,
        cases=len(cases),
        ran=len(finished) - skipped,
        skipped=skipped,
        failed=failed,
        wall_s=time.perf_counter() - t0,
        results=results,
        plots=figures,
    )
