"""The sweep spec: a TOML file of fixed options, grid axes and Monte Carlo seeds, checked whole
and expanded into cases.

A spec (docs/sweep.md has the full reference)::

    name = "pi-vs-pid"                     # optional: the plots' title
    [base]                                 # options every case shares
    scenario = "step"
    sensor = "truth"
    duration_s = 6.0
    [grid]                                 # axes: the cases are their cartesian product
    controller = ["pi", "pid"]
    theta_deg = [30.0, 60.0]
    [monte_carlo]
    seeds = 4                              # tendon-scatter seeds 0..3 at every grid point
    [monte_carlo.uniform]                  # optional: drawn once per seed replicate
    phi_deg = [0.0, 90.0]

:func:`read_spec` (and :func:`twin.app.sweep_cases.load_spec`, which adds the cases) reads and
checks everything before anything is written (unknown keys, wrong types, empty axes, NaN,
unknown names, values out of range, missing files: one :class:`SweepSpecError` naming the file
and the key); :mod:`twin.app.sweep_cases` turns it into :class:`Case` objects.
"""

from __future__ import annotations

import hashlib
import json
import math
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from twin.app.checks import MAX_DURATION_S, MAX_SEED
from twin.app.compose import (
    DEFAULT_CONTROLLER,
    DEFAULT_SENSOR,
    GAIN_NAMES,
)
from twin.errors import InvalidInput
from twin.run.scenarios import SCENARIOS, scenario_names
from twin.run.sensors import sensor_names
from twin.sma.material import DEFAULT_MATERIAL, material_names

__all__ = [
    "SweepSpecError",
    "SweepSpec",
    "Case",
    "CASE_KEYS",
    "BASE_ONLY_KEYS",
    "EXAMPLES_DIR",
    "example_names",
    "resolve_spec",
    "read_spec",
    "parse_spec",
    "spec_error",
    "gain_keys",
    "PATH_KEYS",
]

EXAMPLES_DIR = Path(__file__).resolve().parents[1] / "data" / "sweeps"
"""Example specs shipped in the package (``catheter-twin sweep NAME`` runs one by name)."""

PATH_KEYS = ("input_path", "waypoints_path", "points_path")
"""Scenario options that name a file (relative to the spec's folder)."""


class SweepSpecError(InvalidInput):
    """A sweep spec that cannot be run: the message names the file and the key."""


@dataclass(frozen=True)
class _Key:
    kind: str  # "str", "float", "bool", "path", "folder"
    help: str
    drawable: bool = False  # may be drawn in [monte_carlo.uniform]


CASE_KEYS: dict[str, _Key] = {
    "scenario": _Key("str", "a registered loop scenario (catheter-twin run --help)"),
    "controller": _Key(
        "str", f"closed loop: a registered controller (default {DEFAULT_CONTROLLER})"
    ),
    "sensor": _Key("str", f"closed loop: the tip sensor (default {DEFAULT_SENSOR})"),
    "camera_rate_hz": _Key("float", "camera sensor: frames per second, (0, 60]", True),
    "realism": _Key("bool", "camera sensor: webcam noise, blur and gain"),
    "theta_deg": _Key("float", "scenario option (--theta)", True),
    "phi_deg": _Key("float", "scenario option (--phi)", True),
    "current_a": _Key("float", "scenario option (--current)", True),
    "duration_s": _Key("float", f"simulated time, (0, {MAX_DURATION_S:g}] s", True),
    "input_path": _Key("path", "open-loop duty CSV (--input)"),
    "waypoints_path": _Key("path", "waypoints CSV (--file)"),
    "points_path": _Key("path", "ablation-path points CSV (--points)"),
    "kp": _Key("float", "PID-family controllers: proportional gain [1/rad]", True),
    "ki": _Key("float", "PID-family controllers: integral gain [1/(rad s)]", True),
    "kd": _Key("float", "PID-family controllers: derivative gain [s/rad]", True),
    "material": _Key("str", f"tendon material: a name or a .npz path (default {DEFAULT_MATERIAL})"),
    "scatter": _Key("bool", "seeded manufacturing scatter of the four tendons (default true)"),
    "hrnn_models": _Key("folder", "hrnn-* controllers: folder of hrnn_xz.npz, hrnn_yz.npz"),
}
"""Options a case is made of: allowed in ``[base]`` and as ``[grid]`` axes. Also: ``gains``
(a table of kp/ki/kd; an axis is a list of tables) and ``params.<section>.<field>`` overrides of
the parameter file."""

BASE_ONLY_KEYS: dict[str, _Key] = {
    "seed": _Key("int", f"the tendon-scatter seed when there is no [monte_carlo], 0..{MAX_SEED}"),
    "params_file": _Key("path", "parameter TOML (default: the packaged one)"),
    "video": _Key("bool", "write cameras.mp4 for camera cases (default false)"),
    "save_frames": _Key("bool", "write each camera frame as PNGs (default false)"),
    "plots": _Key("bool", "write each case's run plots (default true)"),
}
"""Options of the whole sweep, only in ``[base]``."""

_TOP_KEYS = ("name", "description", "base", "grid", "monte_carlo")
_MC_KEYS = ("seeds", "uniform", "draw_seed")


@dataclass(frozen=True)
class Case:
    """One run of a sweep.

    Attributes:
        index: Position in the sweep (0-based, expansion order).
        id: ``<index>-<hash>``: the folder name under ``cases/``, stable for the same options.
        options: The effective options (spec keys -> JSON values): what the run reads, with the
            defaults filled in; gains as ``kp``/``ki``/``kd``, overrides as ``params.s.f``.
    """

    index: int
    id: str
    options: dict[str, Any]


@dataclass(frozen=True)
class SweepSpec:
    """A checked spec.

    Attributes:
        path: The spec file.
        name: Title of the plots (default: the file's stem).
        base: Fixed case options (gains flattened, overrides as ``params.s.f``).
        grid: Axis name -> its values, in file order.
        seeds: The scatter seeds of each grid point.
        uniform: Key -> (low, high) drawn per seed replicate.
        draw_seed: Seed of the uniform draws.
        settings: The base-only options (``params_file``, ``video``, ``save_frames``, ``plots``).
        canonical: The spec as plain JSON (what a sweep folder records and compares), with the
            SHA-256 of every file it names.
        cases: Its cases (:func:`twin.app.sweep_cases.check_cases`), filled in by
            :func:`twin.app.sweep_cases.load_spec`.
    """

    path: Path
    name: str
    base: dict[str, Any]
    grid: dict[str, list[Any]]
    seeds: list[int]
    uniform: dict[str, tuple[float, float]]
    draw_seed: int
    settings: dict[str, Any]
    canonical: dict[str, Any] = field(repr=False)
    cases: tuple[Case, ...] = field(default=(), repr=False)

    @property
    def folder(self) -> Path:
        """The folder relative paths in the spec are read from."""
        return self.path.resolve().parent

    def resolve(self, value: str) -> Path:
        """A path option of the spec, relative to :attr:`folder`."""
        p = Path(value).expanduser()
        return p if p.is_absolute() else self.folder / p


# ----------------------------------------------------------------------------------- reading


def example_names() -> list[str]:
    """The packaged example specs, by name (``pi-vs-pid``, ...)."""
    return sorted(p.stem for p in EXAMPLES_DIR.glob("*.toml"))


def resolve_spec(name_or_path: str | Path) -> Path:
    """A spec file: an existing path as given, else the packaged example of that name."""
    path = Path(name_or_path)
    if path.exists() or path.suffix or path.parent != Path("."):
        return path
    example = EXAMPLES_DIR / f"{path.name}.toml"
    return example if example.is_file() else path


def read_spec(path: str | Path) -> SweepSpec:
    """Read and check the sweep spec at ``path`` (or a packaged example's name, see
    :func:`example_names`): its keys and values; its cases are expanded and built by
    :func:`twin.app.sweep_cases.load_spec`.

    Raises:
        SweepSpecError: an unreadable file, invalid TOML, or any invalid key or value.
    """
    path = resolve_spec(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise SweepSpecError(
            f"cannot read sweep spec {path}: {exc.strerror} (packaged examples: "
            f"{', '.join(example_names())})"
        ) from None
    except UnicodeDecodeError:
        raise SweepSpecError(f"{path}: not a UTF-8 text file (a TOML sweep spec)") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise SweepSpecError(f"{path}: not valid TOML: {exc}") from None
    return parse_spec(data, path)


def spec_error(path: Path, key: str, what: str) -> SweepSpecError:
    """The error for ``key`` of the spec file ``path``: ``<file>: <key>: <what>``."""
    return SweepSpecError(f"{path}: {key}: {what}")


def _flatten_params(path: Path, where: str, value: Any) -> dict[str, Any]:
    """``params = {thermal = {temperature_limit_c = v}}`` -> ``{"params.thermal.temperature_limit_c": v}``."""
    if not isinstance(value, dict) or not value:
        raise spec_error(
            path, where, "expected a table of parameter sections, e.g. params.thermal.x"
        )
    out = {}
    for section, fields in value.items():
        if not isinstance(fields, dict) or not fields:
            raise spec_error(
                path, f"{where}.{section}", "expected a table of fields of that section"
            )
        for name, v in fields.items():
            out[f"params.{section}.{name}"] = v
    return out


def _scalar(path: Path, key: str, kind: str, value: Any) -> Any:
    """One value of ``kind``, normalised (ints given for floats become floats)."""
    if kind in ("str", "path", "folder"):
        if not isinstance(value, str) or not value.strip():
            raise spec_error(path, key, f"expected a non-empty string, got {value!r}")
        return value
    if kind == "bool":
        if not isinstance(value, bool):
            raise spec_error(path, key, f"expected true or false, got {value!r}")
        return value
    if kind == "int":
        if isinstance(value, bool) or not isinstance(value, int):
            raise spec_error(path, key, f"expected an integer, got {value!r}")
        return value
    if kind == "float":
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise spec_error(path, key, f"expected a number, got {value!r}")
        if not math.isfinite(value):
            raise spec_error(path, key, f"{value!r} is not a finite number")
        return float(value)
    if kind == "param":  # checked against the parameter set when the cases are built
        if isinstance(value, float) and not math.isfinite(value):
            raise spec_error(path, key, f"{value!r} is not a finite number")
        if isinstance(value, dict):
            raise spec_error(path, key, "expected a value, got a table")
        return float(value) if isinstance(value, int) and not isinstance(value, bool) else value
    raise AssertionError(kind)  # pragma: no cover


def _kind(key: str) -> str:
    if key.startswith("params."):
        return "param"
    return CASE_KEYS[key].kind


def _gains_table(path: Path, key: str, value: Any) -> dict[str, float]:
    if not isinstance(value, dict) or not value:
        raise spec_error(path, key, "expected a table of gains, e.g. {kp = 30.0, ki = 8.0}")
    unknown = sorted(set(value) - set(GAIN_NAMES))
    if unknown:
        raise spec_error(
            path, key, f"unknown gain {unknown[0]!r}; expected {', '.join(GAIN_NAMES)}"
        )
    return {g: _gain(path, f"{key}.{g}", value[g]) for g in GAIN_NAMES if g in value}


def _gain(path: Path, key: str, value: Any) -> float:
    v = _scalar(path, key, "float", value)
    if v < 0:
        raise spec_error(path, key, f"{v!r}: a gain must be >= 0")
    return float(v)


def _check_value(path: Path, key: str, name: str, value: Any) -> Any:
    """The value of case option ``name`` (at ``key`` in the file), typed and range-checked where
    the range is the sweep's own (the scenario's ranges are checked by building it)."""
    if name in GAIN_NAMES:
        return _gain(path, key, value)
    v = _scalar(path, key, _kind(name), value)
    if name == "camera_rate_hz" and not 0 < v <= 60:
        raise spec_error(path, key, f"{v!r} Hz: allowed (0, 60]")
    if name == "duration_s" and not 0 < v <= MAX_DURATION_S:
        raise spec_error(path, key, f"{v!r} s: allowed (0, {MAX_DURATION_S:g}]")
    if name == "scenario":
        if v not in SCENARIOS:
            raise spec_error(path, key, f"unknown scenario {v!r}; expected one of {_loop_names()}")
        if SCENARIOS[v].kind == "check":
            raise spec_error(
                path, key, f"{v} is a check, not a run; expected one of {_loop_names()}"
            )
    if name == "controller":
        from controllers.registry import controller_names

        if v not in controller_names():
            raise spec_error(
                path,
                key,
                f"unknown controller {v!r}; expected one of {', '.join(controller_names())}",
            )
    if name == "sensor" and v not in sensor_names():
        raise spec_error(
            path, key, f"unknown sensor {v!r}; expected one of {', '.join(sensor_names())}"
        )
    return v


def _loop_names() -> str:
    return ", ".join(n for n in scenario_names() if SCENARIOS[n].kind != "check")


def _case_table(path: Path, table: str, data: Any, axes: bool) -> dict[str, Any]:
    """``[base]`` (axes False) or ``[grid]`` (axes True): keys checked, values typed."""
    if not isinstance(data, dict):
        raise spec_error(path, table, "expected a table")
    out: dict[str, Any] = {}
    for key, value in data.items():
        where = f"{table}.{key}"
        items: list[tuple[str, Any]]
        if key == "params":
            items = list(_flatten_params(path, where, value).items())
        elif key == "gains":
            if any(g in data for g in GAIN_NAMES):
                raise spec_error(path, where, "give gains as a table or as kp/ki/kd keys, not both")
            items = [(key, value)]
        elif key in CASE_KEYS or (not axes and key in BASE_ONLY_KEYS):
            items = [(key, value)]
        elif axes and key in BASE_ONLY_KEYS:
            hint = " (sweep seeds with [monte_carlo] seeds = N)" if key == "seed" else ""
            raise spec_error(path, where, f"a setting of the whole sweep: put it in [base]{hint}")
        else:
            allowed = sorted(CASE_KEYS) + ["gains", "params.<section>.<field>"]
            if not axes:
                allowed += sorted(BASE_ONLY_KEYS)
            raise spec_error(path, where, f"unknown key; allowed: {', '.join(allowed)}")
        for k, v in items:
            w = f"{table}.{k}"
            if not axes:
                out[k] = _typed(path, w, k, v)
                continue
            if not isinstance(v, list):
                raise spec_error(path, w, f"an axis is a list of values, got {v!r}")
            if not v:
                raise spec_error(path, w, "empty axis: give at least one value")
            values = [_typed(path, f"{w}[{i}]", k, x) for i, x in enumerate(v)]
            seen = [json.dumps(x, sort_keys=True) for x in values]
            dup = next((x for i, x in enumerate(seen) if x in seen[:i]), None)
            if dup is not None:
                raise spec_error(path, w, f"{dup} appears twice")
            out[k] = values
    return out


def _typed(path: Path, where: str, key: str, value: Any) -> Any:
    if key == "gains":
        return _gains_table(path, where, value)
    if key in BASE_ONLY_KEYS:
        v = _scalar(path, where, BASE_ONLY_KEYS[key].kind, value)
        if key == "seed" and not 0 <= v <= MAX_SEED:
            raise spec_error(path, where, f"{v}: allowed 0..{MAX_SEED}")
        return v
    return _check_value(path, where, key, value)


def _seeds(path: Path, value: Any) -> list[int]:
    key = "monte_carlo.seeds"
    if isinstance(value, bool):
        raise spec_error(path, key, f"expected a count, a list or {{start, count}}, got {value!r}")
    if isinstance(value, int):
        if value < 1:
            raise spec_error(path, key, f"{value}: at least 1 seed")
        seeds = list(range(value))
    elif isinstance(value, list):
        if not value:
            raise spec_error(path, key, "empty list: give at least one seed")
        seeds = [_scalar(path, f"{key}[{i}]", "int", s) for i, s in enumerate(value)]
        if len(set(seeds)) != len(seeds):
            raise spec_error(path, key, "a seed appears twice")
    elif isinstance(value, dict):
        unknown = sorted(set(value) - {"start", "count"})
        if unknown or "count" not in value:
            raise spec_error(path, key, "a range is {start = S, count = N}")
        start = _scalar(path, f"{key}.start", "int", value.get("start", 0))
        count = _scalar(path, f"{key}.count", "int", value["count"])
        if count < 1:
            raise spec_error(path, f"{key}.count", f"{count}: at least 1 seed")
        seeds = list(range(start, start + count))
    else:
        raise spec_error(path, key, f"expected a count, a list or {{start, count}}, got {value!r}")
    bad = next((s for s in seeds if not 0 <= s <= MAX_SEED), None)
    if bad is not None:
        raise spec_error(path, key, f"seed {bad}: allowed 0..{MAX_SEED}")
    return seeds


def _uniform(path: Path, data: Any) -> dict[str, tuple[float, float]]:
    if not isinstance(data, dict) or not data:
        raise spec_error(path, "monte_carlo.uniform", "expected a table of key = [low, high]")
    items: list[tuple[str, Any]] = []
    for key, value in data.items():
        if key == "params":
            items += _flatten_params(path, "monte_carlo.uniform.params", value).items()
        elif key in CASE_KEYS and CASE_KEYS[key].drawable:
            items.append((key, value))
        else:
            drawable = [k for k, v in CASE_KEYS.items() if v.drawable]
            raise spec_error(
                path,
                f"monte_carlo.uniform.{key}",
                f"cannot be drawn; drawable: {', '.join(drawable)}, params.<section>.<field>",
            )
    out = {}
    for key, value in items:
        where = f"monte_carlo.uniform.{key}"
        if not (isinstance(value, list) and len(value) == 2):
            raise spec_error(path, where, f"expected [low, high], got {value!r}")
        lo, hi = (_scalar(path, where, "float", v) for v in value)
        if not lo < hi:
            raise spec_error(path, where, f"[{lo!r}, {hi!r}]: low must be below high")
        _check_value(path, where, key, lo)
        _check_value(path, where, key, hi)
        out[key] = (lo, hi)
    return out


def parse_spec(data: Mapping[str, Any], path: Path) -> SweepSpec:
    """Check the keys and types of a parsed spec (``path`` names the file in messages).

    Raises:
        SweepSpecError: the first problem found.
    """
    path = Path(path)
    unknown = sorted(set(data) - set(_TOP_KEYS))
    if unknown:
        raise spec_error(path, unknown[0], f"unknown key; allowed: {', '.join(_TOP_KEYS)}")
    for key in ("name", "description"):
        if key in data and not isinstance(data[key], str):
            raise spec_error(path, key, f"expected a string, got {data[key]!r}")
    base = _case_table(path, "base", data.get("base", {}), axes=False)
    grid = _case_table(path, "grid", data.get("grid", {}), axes=True)
    mc = data.get("monte_carlo", {})
    if not isinstance(mc, dict):
        raise spec_error(path, "monte_carlo", "expected a table")
    bad = sorted(set(mc) - set(_MC_KEYS))
    if bad:
        raise spec_error(
            path, f"monte_carlo.{bad[0]}", f"unknown key; allowed: {', '.join(_MC_KEYS)}"
        )
    if mc and "seeds" not in mc:
        raise spec_error(
            path, "monte_carlo.seeds", "missing: seeds = N, [s1, s2, ...] or {start, count}"
        )
    seeds = _seeds(path, mc["seeds"]) if "seeds" in mc else [base.get("seed", 0)]
    if "seeds" in mc and "seed" in base:
        raise spec_error(
            path, "base.seed", "give the seed in [base] or seeds in [monte_carlo], not both"
        )
    uniform = _uniform(path, mc["uniform"]) if "uniform" in mc else {}
    draw_seed = _scalar(path, "monte_carlo.draw_seed", "int", mc.get("draw_seed", 0))
    if not 0 <= draw_seed <= MAX_SEED:
        raise spec_error(path, "monte_carlo.draw_seed", f"{draw_seed}: allowed 0..{MAX_SEED}")
    if "draw_seed" in mc and not uniform:
        raise spec_error(
            path, "monte_carlo.draw_seed", "nothing is drawn: add [monte_carlo.uniform]"
        )
    if "gains" in base:  # a gains table -> kp/ki/kd keys
        base.update(base.pop("gains"))
    provided = {
        "base": set(base),
        "grid": {k for k in grid if k != "gains"} | gain_keys(grid),
        "monte_carlo.uniform": set(uniform),
    }
    for key in sorted(set().union(*provided.values())):
        places = [t for t, keys in provided.items() if key in keys]
        if len(places) > 1:
            where = "grid.gains" if places[1] == "grid" and "gains" in grid else places[1]
            where = where if where == "grid.gains" else f"{where}.{key}"
            raise spec_error(path, where, f"{key} is also given in [{places[0]}]; give it once")
    if "scenario" not in base and "scenario" not in grid:
        raise spec_error(path, "base.scenario", f"missing: name a scenario ({_loop_names()})")
    settings = {
        "params_file": base.pop("params_file", None),
        "video": base.pop("video", False),
        "save_frames": base.pop("save_frames", False),
        "plots": base.pop("plots", True),
    }
    base.pop("seed", None)
    files = _file_hashes(path, base, grid, settings)
    canonical = {
        "name": data.get("name", path.stem),
        "description": data.get("description", ""),
        "base": base,
        "grid": grid,
        "seeds": seeds,
        "uniform": {k: list(v) for k, v in uniform.items()},
        "draw_seed": draw_seed,
        "settings": settings,
        "files": files,
    }
    return SweepSpec(
        path=path,
        name=canonical["name"],
        base=base,
        grid=grid,
        seeds=seeds,
        uniform=uniform,
        draw_seed=draw_seed,
        settings=settings,
        canonical=canonical,
    )


def gain_keys(grid: Mapping[str, Any]) -> set[str]:
    """The gains the ``gains`` axis of ``grid`` names (any of its tables)."""
    return {g for table in grid.get("gains", []) for g in table}


def _sha256(p: Path) -> str:
    return hashlib.sha256(p.read_bytes()).hexdigest()


def _file_hashes(
    path: Path, base: dict[str, Any], grid: dict[str, list[Any]], settings: dict[str, Any]
) -> dict[str, str]:
    """``key=value`` -> SHA-256 of every file the spec names (missing files refused)."""
    folder = path.resolve().parent
    named: list[tuple[str, str, str]] = []  # (where, kind, value)
    for table, values in (("base", {k: [v] for k, v in base.items()}), ("grid", grid)):
        for key, vs in values.items():
            kind = (
                "material" if key == "material" else CASE_KEYS[key].kind if key in CASE_KEYS else ""
            )
            if kind in ("path", "folder", "material"):
                named += [(f"{table}.{key}", kind, v) for v in vs]
    if settings["params_file"] is not None:
        named.append(("base.params_file", "path", settings["params_file"]))
    out = {}
    for where, kind, value in named:
        p = Path(value).expanduser()
        p = p if p.is_absolute() else folder / p
        if kind == "material":
            if value in material_names():
                continue  # a packaged (or $CATHETER_TWIN_MATERIALS) material, by name
            if not p.is_file():
                raise spec_error(
                    path,
                    where,
                    f"unknown material {value!r}; expected a .npz path or one of "
                    f"{', '.join(material_names())}",
                )
            out[f"{where}={value}"] = _sha256(p)
        elif kind == "folder":
            if not p.is_dir():
                raise spec_error(path, where, f"folder {p} not found")
            for f in sorted(p.glob("*.npz")):
                out[f"{where}={value}/{f.name}"] = _sha256(f)
        else:
            if not p.is_file():
                raise spec_error(path, where, f"file {p} not found")
            out[f"{where}={value}"] = _sha256(p)
    return out
