"""Frozen, validated parameters of the catheter twin, with units and sources.

One source of truth: the MJCF builder, the thermal model, the SMA tendons, the renderer and the plots
read the same :class:`TwinParams` object. Defaults are the thesis catheter (Veeramani 2009, Table 2.1,
see docs/decisions.md and the model README); every field's metadata carries its unit, allowed range and
source. Parameters load from and save to TOML (default file ``twin/data/params.toml``, package data).

Example:
    >>> p = load_params()                      # the default file
    >>> p = p.replace(sim={"n_segments": 30})  # a validated copy
    >>> save_params(p, "my.toml")
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Self, TypeVar, get_type_hints

import tomli_w

from twin.errors import InvalidParameter, UnknownName

__all__ = [
    "TENDON_NAMES",
    "CAMERA_NAMES",
    "TubeParams",
    "TendonParams",
    "SleeveParams",
    "SmaParams",
    "ThermalParams",
    "CameraParams",
    "RigParams",
    "ORIENTATIONS",
    "SimParams",
    "LoopParams",
    "TwinParams",
    "KELVIN_OFFSET",
    "DEFAULT_PARAMS_FILE",
    "PACKAGE_DATA_DIR",
    "load_params",
    "save_params",
    "tendon_index",
]

KELVIN_OFFSET = 273.15
"""0 C in kelvin: temperatures are kelvin inside, Celsius at the edges (architecture.md)."""

TENDON_NAMES: tuple[str, str, str, str] = ("xz+", "xz-", "yz+", "yz-")
"""Tendon order everywhere in the project (architecture.md): index 0..3."""

CAMERA_NAMES: tuple[str, str] = ("cam_xz", "cam_yz")

PACKAGE_DATA_DIR = Path(__file__).resolve().parent / "data"
"""The package data: default parameters, tendon materials, the Flexinol curves."""
DEFAULT_PARAMS_FILE = PACKAGE_DATA_DIR / "params.toml"
"""The default parameters (package data, so an installed twin finds them from any folder)."""


def tendon_index(name: str) -> int:
    """Index 0..3 of a tendon name, or :class:`UnknownName` naming the allowed ones."""
    try:
        return TENDON_NAMES.index(name)
    except ValueError:
        raise UnknownName(
            f"unknown tendon {name!r}; expected one of {', '.join(TENDON_NAMES)}"
        ) from None


def _p(
    default: Any,
    unit: str,
    lo: float | None,
    hi: float | None,
    source: str,
    *,
    lo_open: bool = False,
) -> Any:
    """A parameter field: default, unit, closed range [lo, hi] (lo open if ``lo_open``), source."""
    meta = {"unit": unit, "lo": lo, "hi": hi, "lo_open": lo_open, "source": source}
    if isinstance(default, list | tuple):
        return field(default_factory=lambda: tuple(default), metadata=meta)
    return field(default=default, metadata=meta)


T = TypeVar("T", bound="_Section")


class _Section:
    """Validation and (de)serialisation shared by every parameter section."""

    def __post_init__(self) -> None:
        hints = get_type_hints(type(self))
        for f in dataclasses.fields(self):  # type: ignore[arg-type]
            value = getattr(self, f.name)
            where = f"{type(self).section_name}.{f.name}"
            _check_value(where, value, hints[f.name], f.metadata)
        self._check_consistency()

    section_name = "section"

    def _check_consistency(self) -> None:
        """Cross-field checks; sections override."""

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {}
        for f in dataclasses.fields(self):  # type: ignore[arg-type]
            v = getattr(self, f.name)
            if isinstance(v, _Section):
                out[f.name] = v.to_dict()
            elif isinstance(v, tuple) and v and isinstance(v[0], _Section):
                out[f.name] = [c.to_dict() for c in v]
            elif isinstance(v, tuple):
                out[f.name] = list(v)
            else:
                out[f.name] = v
        return out

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], where: str | None = None) -> Self:
        where = where or cls.section_name
        if not isinstance(data, Mapping):
            raise InvalidParameter(f"{where}: expected a table, got {type(data).__name__}")
        names = {f.name for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
        unknown = sorted(set(data) - names)
        if unknown:
            raise InvalidParameter(
                f"{where}: unknown key(s) {', '.join(unknown)}; allowed: {', '.join(sorted(names))}"
            )
        kwargs: dict[str, Any] = {}
        hints = get_type_hints(cls)
        for key, value in data.items():
            hint = hints[key]
            if isinstance(hint, type) and issubclass(hint, _Section):
                kwargs[key] = hint.from_dict(value, f"{where}.{key}")
            elif key == "cameras":
                if not isinstance(value, list):
                    raise InvalidParameter(f"{where}.cameras: expected a list of tables")
                kwargs[key] = tuple(
                    CameraParams.from_dict(c, f"{where}.cameras[{i}]") for i, c in enumerate(value)
                )
            elif isinstance(value, list):
                kwargs[key] = tuple(value)
            else:
                kwargs[key] = value
        return cls(**kwargs)

    def replace(self, **changes: Any) -> Self:
        """A validated copy; a section given as a dict updates only the keys it names."""
        merged: dict[str, Any] = {}
        for key, value in changes.items():
            current = getattr(self, key, None)
            if isinstance(current, _Section) and isinstance(value, Mapping):
                merged[key] = current.replace(**value)
            else:
                merged[key] = value
        names = {f.name for f in dataclasses.fields(self)}  # type: ignore[arg-type]
        unknown = sorted(set(merged) - names)
        if unknown:
            raise InvalidParameter(
                f"{self.section_name}: unknown key(s) {', '.join(unknown)}; "
                f"allowed: {', '.join(sorted(names))}"
            )
        return dataclasses.replace(self, **merged)  # type: ignore[type-var]


def _check_value(where: str, value: Any, hint: Any, meta: Mapping[str, Any]) -> None:
    """Type and range check of one field; raises :class:`InvalidParameter`."""
    if isinstance(hint, type) and issubclass(hint, _Section):
        if not isinstance(value, hint):
            raise InvalidParameter(f"{where}: expected {hint.__name__}, got {value!r}")
        return
    text = str(hint)
    if hint is bool:
        if not isinstance(value, bool):
            raise InvalidParameter(f"{where} = {value!r}: expected true or false")
        return
    if hint is str:
        if not isinstance(value, str):
            raise InvalidParameter(f"{where} = {value!r}: expected a string")
        allowed = meta.get("choices")
        if allowed and value not in allowed:
            raise InvalidParameter(f"{where} = {value!r}: expected one of {', '.join(allowed)}")
        return
    if hint is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise InvalidParameter(f"{where} = {value!r}: expected an integer")
        _check_range(where, value, meta)
        return
    if hint is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise InvalidParameter(f"{where} = {value!r}: expected a number")
        _check_range(where, float(value), meta)
        return
    if text.startswith("tuple[float"):
        n = text.count("float")
        if not isinstance(value, tuple) or ("..." not in text and len(value) != n):
            raise InvalidParameter(f"{where} = {value!r}: expected a list of {n} numbers")
        for i, v in enumerate(value):
            if isinstance(v, bool) or not isinstance(v, int | float):
                raise InvalidParameter(f"{where}[{i}] = {v!r}: expected a number")
            _check_range(f"{where}[{i}]", float(v), meta)
        return
    if text.startswith("tuple[twin.params.CameraParams"):
        if not isinstance(value, tuple) or not all(isinstance(c, CameraParams) for c in value):
            raise InvalidParameter(f"{where}: expected a list of camera tables")
        return
    raise InvalidParameter(f"{where}: unsupported type {hint!r}")  # pragma: no cover


def _check_range(where: str, value: float, meta: Mapping[str, Any]) -> None:
    lo, hi, lo_open = meta.get("lo"), meta.get("hi"), meta.get("lo_open", False)
    unit = meta.get("unit", "")
    ok = math.isfinite(value)
    if ok and lo is not None:
        ok = value > lo if lo_open else value >= lo
    if ok and hi is not None:
        ok = value <= hi
    if not ok:
        left = "(" if lo_open else "["
        rng = f"{left}{'-inf' if lo is None else lo}, {'inf' if hi is None else hi}]"
        raise InvalidParameter(f"{where} = {value!r} {unit}: allowed range {rng}".rstrip())


@dataclass(frozen=True)
class TubeParams(_Section):
    """The central superelastic nitinol tube (Table 2.1)."""

    section_name = "tube"
    length_m: float = _p(0.132, "m", 0.0, 1.0, "Table 2.1: L = 0.132 m", lo_open=True)
    outer_diameter_m: float = _p(0.508e-3, "m", 0.0, 0.01, "Table 2.1: 0.508 mm OD", lo_open=True)
    inner_diameter_m: float = _p(0.305e-3, "m", 0.0, 0.01, "Table 2.1: 0.305 mm ID")
    youngs_modulus_pa: float = _p(70e9, "Pa", 0.0, 1e12, "Table 2.1: E = 70 GPa", lo_open=True)
    density_kg_m3: float = _p(
        6450.0, "kg/m^3", 0.0, 30000.0, "nitinol data sheet (6.45 g/cm^3)", lo_open=True
    )

    def _check_consistency(self) -> None:
        if self.inner_diameter_m >= self.outer_diameter_m:
            raise InvalidParameter(
                f"tube.inner_diameter_m = {self.inner_diameter_m!r} m: must be below "
                f"tube.outer_diameter_m = {self.outer_diameter_m!r} m"
            )

    @property
    def second_moment_m4(self) -> float:
        """Area moment of the hollow section, I = pi (D^4 - d^4) / 64 [m^4] (2.844e-15)."""
        return math.pi * (self.outer_diameter_m**4 - self.inner_diameter_m**4) / 64.0

    @property
    def area_m2(self) -> float:
        """Cross-section area of the tube wall [m^2]."""
        return math.pi * (self.outer_diameter_m**2 - self.inner_diameter_m**2) / 4.0

    @property
    def bending_stiffness_nm2(self) -> float:
        """EI [N m^2] (1.99e-4)."""
        return self.youngs_modulus_pa * self.second_moment_m4

    @property
    def mass_per_length_kg_m(self) -> float:
        return self.density_kg_m3 * self.area_m2


TENDON_ROUTINGS = ("sites", "fixed")
"""How the MJCF tendons follow the chain: ``sites``, spatial tendons through two sites per link
(mujoco-modeling.md 3a); ``fixed``, MuJoCo fixed tendons whose length is -a times each bending
joint's angle, thesis 2.9 exactly (docs/decisions.md)."""


@dataclass(frozen=True)
class TendonParams(_Section):
    """The four Flexinol SMA tendons and their routing (Table 2.1, section 2.1)."""

    section_name = "tendon"
    diameter_m: float = _p(0.127e-3, "m", 0.0, 1e-3, "Table 2.1: 0.127 mm Flexinol", lo_open=True)
    offset_m: float = _p(1.2e-3, "m", 0.0, 0.01, "Table 2.1 / Fig 2.14: a = 1.2 mm", lo_open=True)
    prestrain: float = _p(0.0425, "1", 0.0, 0.08, "Table 2.1: eps_p = 0.0425")
    max_tension_n: float = _p(
        5.0, "N", 0.0, 100.0, "stress ceiling ~400 MPa x A = 1.267e-8 m^2", lo_open=True
    )
    routing: str = field(
        default="fixed",
        metadata={"choices": TENDON_ROUTINGS, "unit": ""},
    )
    site_gap_factor: float = _p(
        2.0,
        "1",
        1.0,
        10.0,
        "mujoco-modeling.md 3a: site gap d = factor * a * tan(theta_max / (2 N)); "
        "sites lock below factor 1",
    )
    theta_max_deg: float = _p(
        120.0, "deg", 1.0, 270.0, "design spec: 90 deg bending, with margin", lo_open=False
    )
    pretension_pa: float = _p(
        10e6, "Pa", 0.0, 200e6, "assumption: wires installed taut (thesis gives only eps_p)"
    )

    @property
    def area_m2(self) -> float:
        """Wire cross-section A = pi d^2 / 4 [m^2] (1.267e-8)."""
        return math.pi * self.diameter_m**2 / 4.0


@dataclass(frozen=True)
class SleeveParams(_Section):
    """The Teflon sleeve around each tendon (Table 2.1, section 2.6)."""

    section_name = "sleeve"
    thickness_m: float = _p(0.25e-3, "m", 0.0, 0.01, "Table 2.1: 0.25 mm", lo_open=True)
    density_kg_m3: float = _p(2140.0, "kg/m^3", 0.0, 30000.0, "Table 2.1 (PTFE)", lo_open=True)
    specific_heat_j_kgk: float = _p(1010.0, "J/kgK", 0.0, 1e5, "Table 2.1 (PTFE)", lo_open=True)
    conductivity_w_mk: float = _p(0.2, "W/mK", 0.0, 1e3, "Table 2.1 (PTFE)", lo_open=True)
    convection_w_m2k: float = _p(45.0, "W/m^2K", 0.0, 1e4, "Table 2.1: h = 45", lo_open=True)
    inner_radius_m: float = _p(
        0.0635e-3, "m", 0.0, 0.01, "Table 2.1: r_i = wire radius", lo_open=True
    )

    @property
    def outer_radius_m(self) -> float:
        return self.inner_radius_m + self.thickness_m


@dataclass(frozen=True)
class SmaParams(_Section):
    """SMA material constants (Table 2.1, section 2.5; equations.md 1.2)."""

    section_name = "sma"
    density_kg_m3: float = _p(6500.0, "kg/m^3", 0.0, 30000.0, "Table 2.1", lo_open=True)
    specific_heat_j_kgk: float = _p(500.0, "J/kgK", 0.0, 1e5, "Table 2.1", lo_open=True)
    resistivity_martensite_ohm_m: float = _p(
        6.997e-7, "ohm m", 0.0, 1e-3, "Table 2.1: lambda_M", lo_open=True
    )
    resistivity_austenite_ohm_m: float = _p(
        8.492e-7, "ohm m", 0.0, 1e-3, "Table 2.1: lambda_A", lo_open=True
    )
    youngs_modulus_austenite_pa: float = _p(70e9, "Pa", 0.0, 1e12, "Table 2.1: E_A", lo_open=True)
    youngs_modulus_martensite_pa: float = _p(30e9, "Pa", 0.0, 1e12, "Table 2.1: E_M", lo_open=True)
    transformation_strain: float = _p(0.053, "1", 0.0, 0.2, "Table 2.1: eps_T", lo_open=True)
    relaxation_time_s: float = _p(0.01, "s", 0.0, 10.0, "Table 2.1: tau (MAS)", lo_open=True)
    sigma_m_at_85c_pa: float = _p(190e6, "Pa", 0.0, 2e9, "section 2.5: sigma_M(85 C)")
    sigma_m_at_95c_pa: float = _p(225e6, "Pa", 0.0, 2e9, "section 2.5: sigma_M(95 C)")
    hysteresis_width_pa: float = _p(60e6, "Pa", 0.0, 2e9, "section 2.5: Delta", lo_open=True)
    latent_heat_j_m3: float = _p(
        1.57e8, "J/m^3", 0.0, 1e10, "Dynalloy: 5.78 cal/g x 6500 kg/m^3 (equations.md 1.2)"
    )
    layer_volume_m3: float = _p(
        5e-23,
        "m^3",
        0.0,
        1.0,
        "MAS codes (equations.md 0: Table 2.1 value unphysical)",
        lo_open=True,
    )

    def _check_consistency(self) -> None:
        if self.sigma_m_at_95c_pa <= self.sigma_m_at_85c_pa:
            raise InvalidParameter(
                f"sma.sigma_m_at_95c_pa = {self.sigma_m_at_95c_pa!r} Pa: must exceed "
                f"sma.sigma_m_at_85c_pa = {self.sigma_m_at_85c_pa!r} Pa (stress rises with T)"
            )

    @property
    def stress_slope_pa_k(self) -> float:
        """d sigma_M / dT [Pa/K] (3.5 MPa/K)."""
        return (self.sigma_m_at_95c_pa - self.sigma_m_at_85c_pa) / 10.0


@dataclass(frozen=True)
class ThermalParams(_Section):
    """The identified two-lag thermal model (2.22) and the PWM map (4.5/4.6)."""

    section_name = "thermal"
    gain_fast_k_a2: float = _p(518.0, "K/A^2", 0.0, 1e5, "(2.22): g1 = 518", lo_open=True)
    gain_slow_k_a2: float = _p(222.0, "K/A^2", 0.0, 1e5, "(2.22): g2 = 222")
    time_constant_fast_s: float = _p(3.0, "s", 0.0, 1e4, "(2.22): tau1 = 3 s", lo_open=True)
    time_constant_slow_s: float = _p(20.0, "s", 0.0, 1e4, "(2.22): tau2 = 20 s", lo_open=True)
    full_duty_rise_k: float = _p(
        78.0, "K", 0.0, 1000.0, "(4.5/4.6): c = 78 K at 100 % duty", lo_open=True
    )
    ambient_temperature_k: float = _p(297.0, "K", 200.0, 400.0, "section 2.5: T0 = 297 K")
    temperature_limit_c: float = _p(
        90.0, "C", 0.0, 200.0, "safety: below the sleeve's and the solder's limits"
    )

    @property
    def max_current_a(self) -> float:
        """i_max such that 100 % duty settles at ``full_duty_rise_k`` (0.325 A)."""
        return math.sqrt(self.full_duty_rise_k / (self.gain_fast_k_a2 + self.gain_slow_k_a2))


@dataclass(frozen=True)
class CameraParams(_Section):
    """One fixed camera of the rig, looking at ``target_m`` from ``position_m``."""

    section_name = "camera"
    name: str = field(default="cam_xz", metadata={"choices": CAMERA_NAMES, "unit": ""})
    position_m: tuple[float, float, float] = _p(
        (0.0, -0.2771, 0.230),
        "m",
        -10.0,
        10.0,
        "rig layout: 0.32 m from the target, 30 deg above it, so the white body never hides the "
        "tip ball; frames theta <= 90 deg everywhere",
    )
    target_m: tuple[float, float, float] = _p(
        (0.0, 0.0, 0.070), "m", -10.0, 10.0, "workspace centre (base frame)"
    )
    fovy_deg: float = _p(
        26.0, "deg", 1.0, 170.0, "webcam-like vertical field of view; frames the workspace"
    )
    width_px: int = _p(640, "px", 16, 8192, "thesis webcams: 640x480")
    height_px: int = _p(480, "px", 16, 8192, "thesis webcams: 640x480")


def _default_cameras() -> tuple[CameraParams, ...]:
    return (
        CameraParams(name="cam_xz", position_m=(0.0, -0.2771, 0.230)),
        CameraParams(name="cam_yz", position_m=(0.2771, 0.0, 0.230)),
    )


ORIENTATIONS: dict[str, tuple[tuple[float, float, float], str]] = {
    "tip-up": ((0.0, 0.0, -1.0), "tube vertical, tip up (the base frame's +z points up)"),
    "tip-down": ((0.0, 0.0, 1.0), "tube vertical, hanging from its clamp (+z points down)"),
    "horizontal-x": ((-1.0, 0.0, 0.0), "tube horizontal, +x up (its weight bends it towards xz-)"),
    "horizontal-y": ((0.0, -1.0, 0.0), "tube horizontal, +y up (its weight bends it towards yz-)"),
    "none": ((0.0, 0.0, 0.0), "no gravity, as in the thesis' models (2.8, 2.36-2.39)"),
}
"""The rig's orientation to gravity: name -> (direction of gravity in the base frame, what it
means). The base frame has z along the straight tube (away from the clamp), x towards the ``xz+``
tendon, y towards ``yz+``."""


def _orientation_vector(orientation: str, magnitude_m_s2: float) -> tuple[float, float, float]:
    """Gravity [m/s^2] in the base frame: exact zeros where the direction has none (no -0.0)."""
    direction = ORIENTATIONS[orientation][0]
    gx, gy, gz = (magnitude_m_s2 * c if c else 0.0 for c in direction)
    return (gx, gy, gz)


@dataclass(frozen=True)
class RigParams(_Section):
    """The camera rig: cameras, backdrop, lights, catheter assembly visuals (section 2.9), and how
    the catheter is mounted with respect to gravity (``orientation``)."""

    section_name = "rig"
    cameras: tuple[CameraParams, ...] = field(
        default_factory=_default_cameras, metadata={"unit": ""}
    )
    backdrop_distance_m: float = _p(
        0.15, "m", 0.0, 5.0, "white backdrop behind the catheter, per camera", lo_open=True
    )
    body_outer_diameter_m: float = _p(
        3.0e-3, "m", 0.0, 3.5e-3, "design spec: assembly OD < 3.5 mm", lo_open=True
    )
    tip_marker_diameter_m: float = _p(
        3.4e-3, "m", 0.0, 0.01, "black tip marker (section 2.9: black tip)", lo_open=True
    )
    light_intensity: float = _p(0.45, "1", 0.0, 1.0, "even lighting of white body on white")
    orientation: str = field(
        default="tip-up",
        metadata={
            "choices": tuple(ORIENTATIONS),
            "unit": "",
            "source": "assumption: the tube mounted pointing up (the thesis' models have no "
            "gravity: 'none'); twin.params.ORIENTATIONS",
        },
    )
    gravity_m_s2: float = _p(
        9.81,
        "m/s^2",
        0.0,
        100.0,
        "standard gravity; its direction follows rig.orientation",
        lo_open=True,
    )

    def _check_consistency(self) -> None:
        names = [c.name for c in self.cameras]
        if sorted(names) != sorted(CAMERA_NAMES):
            raise InvalidParameter(
                f"rig.cameras: names {names} must be exactly {', '.join(CAMERA_NAMES)}"
            )

    @property
    def gravity_vector_m_s2(self) -> tuple[float, float, float]:
        """Gravity [m/s^2] in the base frame, from ``orientation`` (the MJCF's ``gravity``)."""
        return _orientation_vector(self.orientation, self.gravity_m_s2)

    @property
    def orientation_description(self) -> str:
        """One line for reports: the orientation, what it means, and its gravity vector."""
        gx, gy, gz = self.gravity_vector_m_s2
        return (
            f"{self.orientation}: {ORIENTATIONS[self.orientation][1]}; "
            f"gravity ({gx:g}, {gy:g}, {gz:g}) m/s^2 in the base frame"
        )

    def camera(self, name: str) -> CameraParams:
        for c in self.cameras:
            if c.name == name:
                return c
        raise UnknownName(f"unknown camera {name!r}; expected one of {', '.join(CAMERA_NAMES)}")


INTEGRATORS = ("discrete", "implicitfast", "implicit", "euler")


@dataclass(frozen=True)
class SimParams(_Section):
    """Discretisation and integration of the tube (mujoco-modeling.md 3, 5)."""

    section_name = "sim"
    n_segments: int = _p(20, "1", 2, 200, "docs/decisions.md: accuracy/speed table")
    timestep_s: float = _p(
        2.5e-3, "s", 0.0, 0.02, "docs/decisions.md 2026-12-16: physics step", lo_open=True
    )
    integrator: str = field(default="discrete", metadata={"choices": INTEGRATORS, "unit": ""})
    damping_time_constant_s: float = _p(
        0.01, "s", 0.0, 1.0, "stiffness-proportional damping b = tau k (zeta_1 ~ 0.5)"
    )


@dataclass(frozen=True)
class LoopParams(_Section):
    """The SMA plugin loop: rates and the seeded manufacturing scatter of the four tendons."""

    section_name = "loop"
    control_period_s: float = _p(
        0.02, "s", 0.0, 1.0, "thesis section 4.5: Ts = 0.02 s", lo_open=True
    )
    hrnn_update_steps: int = _p(
        2, "1", 1, 100, "docs/decisions.md 2026-12-16: the HRNN every 5 ms (2 x 2.5 ms)"
    )
    max_temperature_step_k: float = _p(
        0.05, "K", 0.0, 1.0, "equations.md 2: chatter above ~0.1 K per neuron update", lo_open=True
    )
    coupling: str = field(default="spring", metadata={"choices": ("spring", "motor"), "unit": ""})
    scatter: bool = _p(True, "", None, None, "architecture.md: tendons not identical by default")
    scatter_temperature_std_k: float = _p(
        2.0, "K", 0.0, 20.0, "assumption: batch-to-batch Af scatter of a few kelvin"
    )
    scatter_prestrain_std: float = _p(
        0.0005, "1", 0.0, 0.01, "assumption: installation scatter of eps_p"
    )


@dataclass(frozen=True)
class TwinParams(_Section):
    """All parameters of the twin, one section per concept."""

    section_name = "params"
    tube: TubeParams = field(default_factory=TubeParams)
    tendon: TendonParams = field(default_factory=TendonParams)
    sleeve: SleeveParams = field(default_factory=SleeveParams)
    sma: SmaParams = field(default_factory=SmaParams)
    thermal: ThermalParams = field(default_factory=ThermalParams)
    rig: RigParams = field(default_factory=RigParams)
    sim: SimParams = field(default_factory=SimParams)
    loop: LoopParams = field(default_factory=LoopParams)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], where: str | None = None) -> Self:
        return super().from_dict(_upgrade_legacy_gravity(data, where or cls.section_name), where)

    @property
    def tube_tendon_stiffness_pa(self) -> float:
        """K_tube = E I / (a^2 A) [Pa] (2.42), 10.9 GPa."""
        return self.tube.bending_stiffness_nm2 / (self.tendon.offset_m**2 * self.tendon.area_m2)


def _upgrade_legacy_gravity(data: Mapping[str, Any], where: str) -> Mapping[str, Any]:
    """Read the former ``sim.gravity_m_s2`` vector (files and logs written before
    ``rig.orientation``) as the orientation it names; a vector that names none is refused."""
    sim = data.get("sim") if isinstance(data, Mapping) else None
    if not isinstance(sim, Mapping) or "gravity_m_s2" not in sim:
        return data
    key = f"{where}.sim.gravity_m_s2"
    value = sim["gravity_m_s2"]
    if (
        not isinstance(value, list | tuple)
        or len(value) != 3
        or not all(isinstance(v, int | float) and not isinstance(v, bool) for v in value)
    ):
        raise InvalidParameter(f"{key} = {value!r}: expected a list of 3 numbers")
    vec = tuple(float(v) for v in value)
    magnitude = math.sqrt(sum(v * v for v in vec))
    if magnitude == 0.0:
        orientation, magnitude = "none", RigParams().gravity_m_s2
    else:
        unit = tuple(v / magnitude for v in vec)
        named = [n for n, (d, _) in ORIENTATIONS.items() if d == tuple(round(u, 12) for u in unit)]
        if not named:
            raise InvalidParameter(
                f"{key} = {list(vec)!r}: no longer a parameter, and this vector is none of the "
                f"orientations; set rig.orientation (one of {', '.join(ORIENTATIONS)}) and "
                "rig.gravity_m_s2 (the magnitude)"
            )
        orientation = named[0]
    rig = data.get("rig", {})
    rig = rig if isinstance(rig, Mapping) else {}
    for name, want in (("orientation", orientation), ("gravity_m_s2", magnitude)):
        if name in rig and rig[name] != want:
            raise InvalidParameter(
                f"{key} = {list(vec)!r} disagrees with {where}.rig.{name} = {rig[name]!r}; "
                "give only rig.orientation and rig.gravity_m_s2"
            )
    out = dict(data)
    out["sim"] = {k: v for k, v in sim.items() if k != "gravity_m_s2"}
    out["rig"] = {**rig, "orientation": orientation, "gravity_m_s2": magnitude}
    return out


def load_params(path: str | Path | None = None) -> TwinParams:
    """Parameters from a TOML file (the default file when ``path`` is None).

    Missing keys keep their defaults; unknown keys, wrong types and out-of-range values raise
    :class:`InvalidParameter` naming the field.
    """
    path = Path(path) if path is not None else DEFAULT_PARAMS_FILE
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise InvalidParameter(f"cannot read parameter file {path}: {exc.strerror}") from exc
    except UnicodeDecodeError:
        raise InvalidParameter(
            f"{path}: not a UTF-8 text file (TOML parameters expected)"
        ) from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise InvalidParameter(f"{path}: not valid TOML: {exc}") from exc
    data.pop("meta", None)
    try:
        return TwinParams.from_dict(data)
    except InvalidParameter as exc:
        raise InvalidParameter(f"{path}: {exc}") from exc
    except TypeError as exc:  # e.g. a table where a number belongs
        raise InvalidParameter(f"{path}: {exc}") from exc


def save_params(params: TwinParams, path: str | Path) -> None:
    """Write ``params`` as TOML, with a header naming the units' convention."""
    doc = {"meta": {"units": "SI (m, s, N, Pa, K) unless the key says otherwise"}}
    doc.update(params.to_dict())
    Path(path).write_text(tomli_w.dumps(doc), encoding="utf-8")


def params_sources() -> dict[str, dict[str, str]]:
    """For documentation: ``{section.field: {unit, source}}`` of every scalar parameter."""
    out: dict[str, dict[str, str]] = {}
    for f in dataclasses.fields(TwinParams):
        cls = get_type_hints(TwinParams)[f.name]
        for g in dataclasses.fields(cls):
            out[f"{f.name}.{g.name}"] = {
                "unit": str(g.metadata.get("unit", "")),
                "source": str(g.metadata.get("source", "")),
            }
    return out
