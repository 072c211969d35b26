"""The cases of a sweep spec: the grid's product times the seeds, each reduced to the options
its run reads, checked by building each distinct scenario and parameter set once.

Each :class:`twin.app.sweep_spec.Case` holds the *effective* options of one run: an option the
case's scenario, controller or sensor does not read is dropped (so runs that are then identical
merge into one case), and the defaults are filled in. Its id is the case's index and a hash of
those options, stable for the same spec.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import itertools
import json
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from twin.app.compose import (
    DEFAULT_CAMERA_RATE_HZ,
    DEFAULT_CONTROLLER,
    DEFAULT_SENSOR,
    GAIN_NAMES,
    controller_gains,
    is_hrnn_controller,
    run_params,
)
from twin.app.sweep_spec import (
    PATH_KEYS,
    Case,
    SweepSpec,
    SweepSpecError,
    gain_keys,
    read_spec,
    spec_error,
)
from twin.errors import TwinError
from twin.run.scenarios import SCENARIO_OPTIONS, SCENARIOS, make_scenario
from twin.run.sensors import sensor_entry
from twin.sma.material import DEFAULT_MATERIAL

__all__ = [
    "load_spec",
    "effective_options",
    "case_id",
    "expand",
    "case_params",
    "scenario_options",
    "check_cases",
]


# --------------------------------------------------------------------------------- expansion


_CLOSED_LOOP_KEYS = ("controller", "sensor", "camera_rate_hz", "realism", "hrnn_models")
_CAMERA_KEYS = ("camera_rate_hz", "realism")


def effective_options(raw: Mapping[str, Any]) -> tuple[dict[str, Any], set[str]]:
    """The options one run reads from ``raw`` (defaults filled in) and the raw keys it read.

    An open-loop scenario reads no controller, sensor or gains; the truth sensor no camera
    options; a controller without PID gains no ``kp``/``ki``/``kd``; only ``hrnn-*`` controllers
    read ``hrnn_models``; each scenario reads its own options (``duration_s`` always). A
    PID-family controller's case holds all three gains: the given ones, else its preset.
    """
    name = raw["scenario"]
    entry = SCENARIOS[name]
    read = {"scenario"}
    out: dict[str, Any] = {"scenario": name}
    for key in SCENARIO_OPTIONS:
        if key in raw and (key in entry.options or key == "duration_s"):
            out[key] = raw[key]
            read.add(key)
    if entry.kind == "closed-loop":
        ctrl = raw.get("controller", DEFAULT_CONTROLLER)
        sensor = raw.get("sensor", DEFAULT_SENSOR)
        out.update(controller=ctrl, sensor=sensor)
        read |= {"controller", "sensor"}
        if sensor_entry(sensor).needs == "frames":
            out["camera_rate_hz"] = raw.get("camera_rate_hz", DEFAULT_CAMERA_RATE_HZ)
            out["realism"] = raw.get("realism", False)
            read |= set(_CAMERA_KEYS)
        preset = _preset_gains(ctrl)
        if preset is not None:  # the effective gains: given ones over the controller's preset
            for g in GAIN_NAMES:
                out[g] = raw.get(g, preset[g])
                read |= {g} & set(raw)
        if is_hrnn_controller(ctrl) and "hrnn_models" in raw:
            out["hrnn_models"] = raw["hrnn_models"]
            read.add("hrnn_models")
    out["material"] = raw.get("material", DEFAULT_MATERIAL)
    out["scatter"] = raw.get("scatter", True)
    read |= {"material", "scatter"}
    for key in sorted(k for k in raw if k.startswith("params.")):
        out[key] = raw[key]
        read.add(key)
    out["seed"] = raw["seed"]
    return out, read


@functools.cache
def _preset_gains(controller: str) -> Mapping[str, float] | None:
    return controller_gains(controller)


def case_id(index: int, options: Mapping[str, Any], width: int = 4) -> str:
    """``<index>-<8 hex of SHA-256 of the options' canonical JSON>``."""
    text = json.dumps(options, sort_keys=True, separators=(",", ":"))
    return f"{index:0{width}d}-{hashlib.sha256(text.encode()).hexdigest()[:8]}"


def _draws(spec: SweepSpec) -> list[dict[str, float]]:
    """The uniform draws of each seed replicate: the same at every grid point (paired design)."""
    out = []
    for k in range(len(spec.seeds)):
        rng = np.random.default_rng([spec.draw_seed, k])
        out.append(
            {k: round(float(rng.uniform(lo, hi)), 6) for k, (lo, hi) in spec.uniform.items()}
        )
    return out


def _raw_cases(spec: SweepSpec) -> list[dict[str, Any]]:
    """Every grid point x seed replicate, before the unread options are dropped."""
    axes = list(spec.grid.items())
    draws = _draws(spec)
    raws = []
    for point in itertools.product(*(values for _, values in axes)):
        for k, seed in enumerate(spec.seeds):
            raw = dict(spec.base)
            for (key, _), value in zip(axes, point, strict=True):
                if key == "gains":
                    raw.update(value)
                else:
                    raw[key] = value
            raw.update(draws[k])
            raw["seed"] = seed
            raws.append(raw)
    return raws


def expand(spec: SweepSpec) -> list[Case]:
    """The cases of ``spec``: the grid's cartesian product (axes in file order, the last
    varying fastest) times the seeds, options a case does not read dropped, duplicates merged.

    Raises:
        SweepSpecError: an option that no case reads.
    """
    seen: dict[str, int] = {}
    options: list[dict[str, Any]] = []
    read_any: set[str] = set()
    for raw in _raw_cases(spec):
        eff, read = effective_options(raw)
        read_any |= read
        key = json.dumps(eff, sort_keys=True)
        if key not in seen:
            seen[key] = len(options)
            options.append(eff)
    given = [("base", k) for k in spec.base] + [("monte_carlo.uniform", k) for k in spec.uniform]
    given += [("grid", k) for k in spec.grid if k != "gains"]
    for table, key in given + [("grid.gains", g) for g in sorted(gain_keys(spec.grid))]:
        if key not in read_any:
            where = table if table == "grid.gains" else f"{table}.{key}"
            raise spec_error(spec.path, where, f"no case reads it ({_why_unread(key)})")
    width = max(4, len(str(len(options) - 1)))
    return [Case(i, case_id(i, o, width), o) for i, o in enumerate(options)]


def _why_unread(key: str) -> str:
    if key in GAIN_NAMES:
        return "no closed-loop case has a PID-family controller (pi, pid, pid-thesis)"
    if key in _CAMERA_KEYS:
        return "no closed-loop case uses the camera sensor"
    if key == "hrnn_models":
        return "no closed-loop case has an hrnn-* controller"
    if key in _CLOSED_LOOP_KEYS:
        return "no scenario of the sweep is closed-loop"
    flag = SCENARIO_OPTIONS.get(key, key)
    readers = [n for n, e in SCENARIOS.items() if key in e.options]
    return f"{flag} is read by {', '.join(readers) or 'no scenario'}, none of them in the sweep"


# ------------------------------------------------------------------------------ case checks


def case_params(spec: SweepSpec, options: Mapping[str, Any]) -> Any:
    """The :class:`twin.params.TwinParams` of a case: the spec's parameter file, its scatter
    switch and its ``params.*`` overrides."""
    overrides: dict[str, dict[str, Any]] = {}
    for key, value in options.items():
        if key.startswith("params."):
            _, section, name = key.split(".", 2)
            overrides.setdefault(section, {})[name] = value
    file = spec.settings["params_file"]
    return run_params(
        spec.resolve(file) if file is not None else None,
        scatter=bool(options.get("scatter", True)),
        overrides=overrides,
    )


def scenario_options(spec: SweepSpec, options: Mapping[str, Any]) -> dict[str, Any]:
    """The builder keywords of a case's scenario (paths resolved against the spec's folder)."""
    out: dict[str, Any] = {}
    for key in SCENARIO_OPTIONS:
        if key in options:
            out[key] = spec.resolve(options[key]) if key in PATH_KEYS else options[key]
    return out


def _origin(spec: SweepSpec, key: str) -> str:
    """Where in the file a case option comes from (``grid.theta_deg``, ``base.scenario``)."""
    if key in gain_keys(spec.grid):
        return "grid.gains"
    for table, keys in (("grid", spec.grid), ("monte_carlo.uniform", spec.uniform)):
        if key in keys:
            return f"{table}.{key}"
    return f"base.{key}"


def _mention(key: str) -> str:
    """How a builder's error names ``key``: its CLI flag, or the parameter's section.field."""
    if key.startswith("params."):
        return key.removeprefix("params.")
    return SCENARIO_OPTIONS.get(key, f"\0{key}")


def check_cases(spec: SweepSpec) -> list[Case]:
    """Expand ``spec`` and build each distinct scenario and parameter set once, so a value out
    of range fails here (one line with the key), not in the middle of a sweep.

    Raises:
        SweepSpecError: the first case that cannot be built.
    """
    cases = expand(spec)
    done: set[str] = set()

    def once(what: str, build: Callable[[], Any], keys: list[str], values: dict[str, Any]) -> None:
        token = json.dumps([what, values], sort_keys=True, default=str)
        if token in done:
            return
        done.add(token)
        try:
            build()
        except TwinError as exc:
            named = [k for k in keys if _mention(k) in str(exc)] or keys  # the culprit if named
            shown = ", ".join(f"{_origin(spec, k)} = {values[k]!r}" for k in named) or what
            raise SweepSpecError(f"{spec.path}: {shown}: {exc}") from None

    for case in cases:
        o = case.options
        pkeys = [k for k in o if k.startswith("params.")] + ["scatter"]

        def build_params(o: dict[str, Any] = o) -> Any:
            return case_params(spec, o)

        once("params", build_params, pkeys, {k: o[k] for k in pkeys})
        skeys = [k for k in SCENARIO_OPTIONS if k in o]
        needs = SCENARIOS[o["scenario"]].needs_params
        values = {k: o[k] for k in ["scenario", *skeys] + (pkeys if needs else [])}

        def build_scenario(o: dict[str, Any] = o, needs: bool = needs) -> Any:
            params = case_params(spec, o) if needs else None
            return make_scenario(o["scenario"], params=params, **scenario_options(spec, o))

        once("scenario", build_scenario, ["scenario", *skeys], values)
    return cases


def load_spec(path: str | Path) -> SweepSpec:
    """Read and check the sweep spec at ``path`` (or a packaged example's name) and expand its
    cases, each built once to check it (:func:`check_cases`): what a sweep runs.

    Raises:
        SweepSpecError: an unreadable file, invalid TOML, or any invalid key, value or case.
    """
    spec = read_spec(path)
    return dataclasses.replace(spec, cases=tuple(check_cases(spec)))
