"""``CatheterEnv``: a Gymnasium environment over THE control loop on the twin (docs/envs.md).

One :meth:`CatheterEnv.step` is one control period Ts of :class:`twin.run.loop.ControlLoop` on
the in-process twin (:class:`twin.io.twin_backend.TwinBackend`, composed by
:func:`twin.app.compose.twin_backend`): the agent's four duties enter as the loop's drive
(:class:`twin.run.loop.ActionDrive`), pass the safety guard of the parameters, are written, and
the next sample is measured by the tip sensor (``truth``, or ``camera``: the two rendered views
through the OpenCV tracker) while the thermal observer estimates the temperatures. Nothing here
simulates anything: the env is the loop and the backend every run uses, one period at a time.

Spaces (float32; angles in rad, temperatures in C):

* action: ``Box(0, 1, (4,))``, the PWM duties of tendons xz+, xz-, yz+, yz-. An action outside
  [0, 1], NaN, or of another shape is refused (:class:`twin.errors.InvalidInput`), as every duty
  of the project is; wrap the env in ``gymnasium.wrappers.ClipAction`` to clip instead.
* observation: ``Box((9,))``, :data:`OBSERVATION_NAMES`: the measured bend as plane angles
  ``(theta_xz, theta_yz) = (theta sin phi, theta cos phi)`` [rad] (thesis 2.33/2.34; the tip's
  direction in x, y: xz+ drives the first, yz+ the second), the target's plane angles [rad], the
  four temperatures the guard sees [C] (the observer's estimate, or the thermocouples with
  ``thermocouples=True``), and 1.0 when the measurement is valid (0.0: the tracker lost the tip;
  the bend entries then hold the last valid measurement, zero before the first).

Reward (of the observation after the step; :func:`reward`):
``r = -|b - b*| - w_T sum_i max(0, T_i - T_soft) + bonus [|b - b*| <= tol]``, b and b* the
measured and target plane angles, |.| the Euclidean norm [rad], T_i the observation's
temperatures [C].

Episodes: :meth:`reset` seeds the env's generator (``seed``), draws the catheter's manufacturing
scatter seed and the target from it (theta uniform in ``theta_range_deg``, phi uniform in
[-180, 180) deg; ``options={"target": (theta_rad, phi_rad)}`` and
``options={"scatter_seed": n}`` fix them), and restarts the loop on a straight, cold catheter.
``terminated`` is True when the loop stops on a latched fault (with ``terminate_on_overheat``, the
guard's over-temperature cut latches, as on the rig); ``truncated`` comes from the time limit of
the registration (``max_episode_steps``, :data:`MAX_EPISODE_STEPS`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from numpy.typing import NDArray

from twin.app.compose import DEFAULT_CAMERA_RATE_HZ, twin_backend
from twin.errors import InvalidInput
from twin.io.safety import SafetyGuard
from twin.params import CAMERA_NAMES, KELVIN_OFFSET, TENDON_NAMES, TwinParams, load_params
from twin.run.faults import FaultLimits, FaultMonitor
from twin.run.loop import ActionDrive, ControlLoop, Observed
from twin.run.sensors import make_sensor
from twin.thermal.observer import ThermalObserver
from twin.thermal.thermocouple import ThermocoupleSpec

__all__ = [
    "CatheterEnv",
    "OBSERVATION_NAMES",
    "MAX_EPISODE_STEPS",
    "SENSORS",
    "reward",
]

OBSERVATION_NAMES = (
    "theta_xz_rad",
    "theta_yz_rad",
    "target_theta_xz_rad",
    "target_theta_yz_rad",
    *(f"temperature_{name}_c" for name in TENDON_NAMES),
    "measurement_valid",
)
"""The observation's entries, in order."""

MAX_EPISODE_STEPS = 500
"""The registered time limit: 500 control periods of 20 ms = 10 s (the thesis' PI settles a
60 deg step in a few seconds; the wires' fast thermal mode is 3 s)."""

SENSORS = ("truth", "camera")
ANGLE_BOUND_RAD = math.pi
"""Bound of every plane-angle entry: theta <= pi for any tip the tracker can report."""
TEMPERATURE_BOUNDS_C = (-50.0, 250.0)
"""Bounds of the temperature entries [C], far outside what a wire reaches (ambient + 78 K at
full duty); a reading outside them is clipped, a NaN one (a failed thermocouple, which the fault
monitor latches) shows as the upper bound."""


def reward(
    bend_rad: Sequence[float] | NDArray[np.floating[Any]],
    target_rad: Sequence[float] | NDArray[np.floating[Any]],
    temperature_c: Sequence[float] | NDArray[np.floating[Any]],
    *,
    soft_limit_c: float,
    weight_per_k: float,
    tolerance_rad: float,
    bonus: float,
) -> tuple[float, float, float]:
    """The reward of one step and its parts.

    Args:
        bend_rad: Measured plane angles (theta_xz, theta_yz) [rad].
        target_rad: Target plane angles [rad].
        temperature_c: The four temperatures [C].
        soft_limit_c: Temperatures above it are charged [C].
        weight_per_k: Charge per kelvin above the soft limit, summed over the tendons [1/K].
        tolerance_rad: Bend error that earns the bonus [rad].
        bonus: Added while the error is within the tolerance.

    Returns:
        (reward, error_rad, temperature_penalty): reward = -error - penalty (+ bonus).
    """
    error = math.hypot(float(bend_rad[0]) - target_rad[0], float(bend_rad[1]) - target_rad[1])
    excess = 0.0
    for t in temperature_c:
        if t > soft_limit_c:
            excess += float(t) - soft_limit_c
    penalty = weight_per_k * excess
    value = -error - penalty + (bonus if error <= tolerance_rad else 0.0)
    return value, error, penalty


class _LastFrames:
    """The loop's frame sink: keeps the views of the last frame pair the backend delivered."""

    def __init__(self) -> None:
        self.frames: Mapping[str, NDArray[Any]] | None = None
        self.t_s: float | None = None

    def write(
        self,
        frames: Mapping[str, NDArray[Any]],
        *,
        t_s: float | None = None,
        measurement: Any = None,
    ) -> None:
        self.frames, self.t_s = frames, t_s


class CatheterEnv(gym.Env[NDArray[np.float32], NDArray[np.float32]]):
    """Bend the catheter's tip to a target with the four tendon duties (module docstring).

    Args:
        render_mode: None (nothing rendered: the fast path) or ``"rgb_array"``: :meth:`render`
            answers both camera views side by side, (480, 1280, 3) uint8 RGB, cam_xz left.
        sensor: ``"truth"`` (the twin's true tip, every period) or ``"camera"`` (the rendered
            views through the tracker at ``camera_rate_hz``, held between frames).
        params: The parameters (default: :func:`twin.load_params`); the guard's limit, the
            observer and the plant come from them.
        camera_rate_hz: Frame rate of the camera sensor [Hz].
        thermocouples: Simulated thermocouples: the guard and the observation see their readings
            instead of the observer's estimate.
        theta_range_deg: Range of the sampled targets' bend theta [deg].
        temperature_soft_limit_c: Temperatures above it are charged [C]; default: the guard's
            limit ``thermal.temperature_limit_c`` minus 20 K (70 C by default).
        temperature_weight_per_k: w_T, charge per kelvin above the soft limit [1/K].
        tolerance_deg: Bend error within which the bonus is paid [deg].
        success_bonus: The bonus per step within the tolerance.
        terminate_on_overheat: The guard's over-temperature cut latches a fault and ends the
            episode (``terminated``); off, the guard cuts the tendon and the episode goes on.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 50}

    def __init__(
        self,
        render_mode: str | None = None,
        *,
        sensor: str = "truth",
        params: TwinParams | None = None,
        camera_rate_hz: float = DEFAULT_CAMERA_RATE_HZ,
        thermocouples: bool = False,
        theta_range_deg: tuple[float, float] = (5.0, 60.0),
        temperature_soft_limit_c: float | None = None,
        temperature_weight_per_k: float = 0.05,
        tolerance_deg: float = 2.0,
        success_bonus: float = 0.1,
        terminate_on_overheat: bool = False,
    ) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise InvalidInput(f"render_mode {render_mode!r}; expected None or 'rgb_array'")
        if sensor not in SENSORS:
            raise InvalidInput(f"sensor {sensor!r}; expected one of {', '.join(SENSORS)}")
        lo, hi = (float(v) for v in theta_range_deg)
        if not (0.0 <= lo <= hi <= 90.0):
            raise InvalidInput(f"theta_range_deg {theta_range_deg!r}: need 0 <= low <= high <= 90")
        if not (math.isfinite(camera_rate_hz) and 0 < camera_rate_hz <= 60):
            raise InvalidInput(f"camera_rate_hz {camera_rate_hz!r}: allowed (0, 60]")
        for name, value in (
            ("temperature_weight_per_k", temperature_weight_per_k),
            ("tolerance_deg", tolerance_deg),
            ("success_bonus", success_bonus),
        ):
            if not (math.isfinite(value) and value >= 0.0):
                raise InvalidInput(f"{name} = {value!r}: must be finite and >= 0")
        self.params = params if params is not None else load_params()
        self.render_mode = render_mode
        self.sensor_name = sensor
        self.camera_rate_hz = float(camera_rate_hz)
        self.theta_range_rad = (math.radians(lo), math.radians(hi))
        limit_c = self.params.thermal.temperature_limit_c
        self.soft_limit_c = (
            limit_c - 20.0 if temperature_soft_limit_c is None else float(temperature_soft_limit_c)
        )
        if not math.isfinite(self.soft_limit_c):
            raise InvalidInput(f"temperature_soft_limit_c = {temperature_soft_limit_c!r}")
        self.weight_per_k = float(temperature_weight_per_k)
        self.tolerance_rad = math.radians(tolerance_deg)
        self.bonus = float(success_bonus)
        self.terminate_on_overheat = bool(terminate_on_overheat)

        self.backend = twin_backend(
            self.params,
            sensor,
            camera_rate_hz=self.camera_rate_hz,
            thermocouples=ThermocoupleSpec() if thermocouples else None,
        )
        self.control_period_s = self.backend.control_period_s
        self.metadata = {**self.metadata, "render_fps": round(1.0 / self.control_period_s)}
        self.guard = SafetyGuard.from_params(self.params)
        self.observer = ThermalObserver(self.params)
        self.drive = ActionDrive("agent", self._reference_at)
        self._calibration = self.backend.calibration() if sensor == "camera" else None
        self._frames = _LastFrames()
        self._loop: ControlLoop | None = None
        self._renderer: Any = None
        self.target = (0.0, 0.0)  # (theta, phi) [rad]
        self._target_planes = [0.0, 0.0]
        self._last_bend = (0.0, 0.0)
        self.scatter_seed = 0

        self.action_space = spaces.Box(0.0, 1.0, (len(TENDON_NAMES),), dtype=np.float32)
        t_lo, t_hi = TEMPERATURE_BOUNDS_C
        low = np.array([-ANGLE_BOUND_RAD] * 4 + [t_lo] * 4 + [0.0], dtype=np.float32)
        high = np.array([ANGLE_BOUND_RAD] * 4 + [t_hi] * 4 + [1.0], dtype=np.float32)
        self.observation_space = spaces.Box(low, high, dtype=np.float32)
        self._low, self._high = low, high

    # -- the episode ------------------------------------------------------------------------------
    def _reference_at(self, t_s: float) -> tuple[float, float]:
        return self.target

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[NDArray[np.float32], dict[str, Any]]:
        """A new episode: straight, cold catheter, new scatter and target (module docstring).

        Options:
            target: (theta_rad, phi_rad), theta in [0, pi/2].
            scatter_seed: The manufacturing scatter seed (0..2^32-1) instead of a drawn one.
        """
        super().reset(seed=seed)
        options = dict(options or {})
        unknown = sorted(set(options) - {"target", "scatter_seed"})
        if unknown:
            raise InvalidInput(f"reset options {unknown}: expected target, scatter_seed")
        # always draw both, so the stream does not depend on the options
        scatter = int(self.np_random.integers(0, 2**32))
        theta = float(self.np_random.uniform(*self.theta_range_rad))
        phi = float(self.np_random.uniform(-math.pi, math.pi))
        if "target" in options:
            theta, phi = _checked_target(options["target"])
        if "scatter_seed" in options:
            scatter = _checked_seed(options["scatter_seed"])
        self.target = (theta, phi)
        self._target_planes = [theta * math.sin(phi), theta * math.cos(phi)]
        self.scatter_seed = scatter

        self._stop()
        self.backend.seed = scatter
        self.guard.reset()
        camera = self.sensor_name == "camera"
        monitor = FaultMonitor(
            FaultLimits(latch_over_temperature=self.terminate_on_overheat),
            camera_period_s=1.0 / self.camera_rate_hz if camera else None,
            expects_temperatures=self.backend.thermocouple_spec is not None,
        )
        self._frames = _LastFrames()
        self._last_bend = (0.0, 0.0)
        self._loop = ControlLoop(
            self.backend,
            self.drive,
            sensor=make_sensor(self.sensor_name, self._calibration),
            observer=self.observer,
            guard=self.guard,
            frame_sinks=(self._frames,) if camera and self.render_mode is not None else (),
            monitor=monitor,
        )
        observed = self._loop.start()
        if observed is None:  # without latch_faults the first read raises instead
            raise InvalidInput("the loop stopped on its first sample")
        obs = self._observation(observed)
        return obs, {"t_s": observed.t_s, "target": self.target, "scatter_seed": scatter}

    def step(self, action: Any) -> tuple[NDArray[np.float32], float, bool, bool, dict[str, Any]]:
        """One control period with the duties ``action`` (refused unless 4 values in [0, 1])."""
        loop = self._loop
        if loop is None or not loop.running:
            raise InvalidInput(
                "step() before reset() or after the episode ended (terminated): call reset()"
            )
        duty = _checked_action(action)
        self.drive.set(duty)
        observed = loop.step()
        obs = self._observation(observed)
        o = obs.tolist()
        value, error, penalty = reward(
            o[0:2],
            o[2:4],
            o[4:8],
            soft_limit_c=self.soft_limit_c,
            weight_per_k=self.weight_per_k,
            tolerance_rad=self.tolerance_rad,
            bonus=self.bonus,
        )
        fault = loop.fault
        info: dict[str, Any] = {
            "t_s": observed.t_s,
            "duty": loop.duty.copy(),
            "safety_flags": loop.flags,
            "error_rad": error,
            "temperature_penalty": penalty,
            "is_success": error <= self.tolerance_rad,
        }
        if fault is not None:
            info["fault"] = fault.reason
        return obs, value, fault is not None, False, info

    def _observation(self, observed: Observed) -> NDArray[np.float32]:
        m = observed.measurement
        valid = m is not None and m.valid
        if valid:
            theta, phi = m.theta_rad, m.phi_rad  # type: ignore[union-attr]
            self._last_bend = (theta * math.sin(phi), theta * math.cos(phi))
        t_lo, t_hi = TEMPERATURE_BOUNDS_C
        a = ANGLE_BOUND_RAD
        values = [min(max(v, -a), a) for v in self._last_bend]
        values += self._target_planes
        for t in observed.temperature_k.tolist():  # a NaN reading (a failed probe) shows hot
            values.append(min(max(t - KELVIN_OFFSET, t_lo), t_hi) if t == t else t_hi)
        values.append(1.0 if valid else 0.0)
        return np.array(values, dtype=np.float32)

    # -- rendering --------------------------------------------------------------------------------
    def render(self) -> NDArray[np.uint8] | None:  # type: ignore[override]
        """Both camera views of the present state side by side (RGB uint8, cam_xz left), or None
        without ``render_mode="rgb_array"``.

        With the camera sensor, a step that brought a frame pair answers those very images (what
        the tracker measured); otherwise the twin's present state is rendered by the rig's
        renderer (:class:`twin.vision.render.StereoRenderer`, clean views).
        """
        if self.render_mode != "rgb_array":
            return None
        loop = self._loop
        if loop is None or loop.observed is None:
            raise InvalidInput("render() before reset()")
        frames = self._frames.frames
        if frames is None or self._frames.t_s != loop.observed.t_s:
            frames = self._render_present()
        # the rig's images are BGR (OpenCV); Gymnasium's rgb_array is RGB
        return np.concatenate([frames[name][:, :, ::-1] for name in CAMERA_NAMES], axis=1)

    def _render_present(self) -> Mapping[str, NDArray[Any]]:
        twin = self.backend.twin
        if twin is None:  # configured by reset(); for mypy
            raise InvalidInput("render() before reset()")
        if self._renderer is None:
            from twin.vision.render import StereoRenderer

            self._renderer = StereoRenderer(twin.model, cameras=CAMERA_NAMES)
        return self._renderer.render(twin.data)

    # -- the end ----------------------------------------------------------------------------------
    def _stop(self) -> None:
        if self._loop is not None:
            self._loop.close()  # zero written, backend closed
            self._loop = None

    def close(self) -> None:
        """Zero the outputs and close the backend and the renderer (idempotent)."""
        self._stop()
        self.backend.close()
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None


def _checked_action(action: Any) -> NDArray[np.float64]:
    """Four duties in [0, 1], or :class:`InvalidInput` saying what was given."""
    try:
        duty = np.array(action, dtype=float)
    except (TypeError, ValueError):
        duty = np.full(0, np.nan)
    if duty.shape == (len(TENDON_NAMES),) and all(0.0 <= v <= 1.0 for v in duty.tolist()):
        return duty  # (NaN fails the comparison)
    shown = duty.tolist() if duty.size else repr(action)
    raise InvalidInput(
        f"action must be 4 duties in [0, 1] ({', '.join(TENDON_NAMES)}), got {shown} "
        f"(shape {duty.shape}); wrap the env in gymnasium.wrappers.ClipAction to clip"
    )


def _checked_target(target: Any) -> tuple[float, float]:
    try:
        theta, phi = (float(v) for v in target)
    except (TypeError, ValueError):
        raise InvalidInput(f"target {target!r}: expected (theta_rad, phi_rad)") from None
    if not (math.isfinite(theta) and math.isfinite(phi) and 0.0 <= theta <= math.pi / 2):
        raise InvalidInput(f"target {target!r}: theta in [0, pi/2] rad and a finite phi")
    return theta, phi


def _checked_seed(seed: Any) -> int:
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or not 0 <= seed < 2**32:
        raise InvalidInput(f"scatter_seed {seed!r}: an integer in 0..2^32-1")
    return int(seed)
