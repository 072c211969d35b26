"""The in-process twin as an IO backend: what the rig would give, from the simulated catheter.

:class:`TwinBackend` implements :class:`twin.io.protocol.BaseBackend` over :class:`twin.sim.catheter.Twin`
like a rig clock: the first :meth:`read` after :meth:`configure` is the sample at t = 0, and each
later :meth:`read` advances the twin one control period under the duty last written, then samples
it. A sample carries what the rig could report and nothing else:

* ``frames``: the two rendered camera views at the camera rate (empty between frames), when the
  backend renders (``deliver="frames"``); the tracker runs in the loop, not here, so the twin path
  and the rig path are the same code;
* ``tip``: the true tip (site ``tip_marker``) every period, when it plays a tip sensor
  (``deliver="tip"``, the ``truth`` sensor);
* ``temperatures_k``: simulated thermocouple readings (lag, noise, resolution), only when
  ``thermocouples`` is given; otherwise None, as on the thesis rig;
* ``truth``: the true state for the log (temperatures, stresses, strains, the tip), which the loop
  never shows the controller or the guard.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from twin.errors import InvalidInput, InvalidParameter
from twin.io.protocol import BaseBackend, Sample
from twin.measurement import TipMeasurement
from twin.params import KELVIN_OFFSET, TwinParams
from twin.sim.catheter import Twin, TwinState
from twin.sma.hrnn import ThreePhaseNeurons
from twin.thermal.thermocouple import SimulatedThermocouples, ThermocoupleSpec

if TYPE_CHECKING:
    from twin.vision.calibration import RigCalibration
    from twin.vision.render import WebcamRealism

__all__ = ["TwinBackend", "DELIVERIES", "truth_row"]

DELIVERIES = ("frames", "tip", "none")
"""What a twin backend's samples carry for the tip: camera frames, the true tip, or nothing."""


def truth_row(state: TwinState) -> dict[str, Any]:
    """The log columns of the twin's true state (architecture.md, "Run log")."""
    return {
        "current_a": state.current_a,
        "temperature_c": state.temperature_k - KELVIN_OFFSET,
        "stress_pa": state.stress_pa,
        "strain": state.strain,
        "tendon_length_m": state.tendon_length_m,
        "fraction_detwinned": state.fraction_detwinned,
        "fraction_austenite": state.fraction_austenite,
        "tip_true_m": state.tip_m,
        "theta_deg": math.degrees(state.theta_rad),
        "phi_deg": math.degrees(state.phi_rad),
    }


class TwinBackend(BaseBackend):
    """The simulated catheter behind the backend protocol.

    Args:
        params: All parameters.
        deliver: ``"frames"`` (rendered cameras), ``"tip"`` (the true tip) or ``"none"``.
        neurons: The tendon material (default: the calibrated Flexinol material).
        seed: Seed of the tendon scatter, the webcam noise and the thermocouple noise.
        camera_rate_hz: Frames per second of both cameras (``deliver="frames"``).
        realism: Webcam effects, or None for clean renders.
        thermocouples: A probe model to report measured temperatures, or None (no sensing).
        twin: An existing :class:`Twin` to reuse (reset on configure), e.g. across tuning runs.
    """

    def __init__(
        self,
        params: TwinParams,
        *,
        deliver: str = "tip",
        neurons: ThreePhaseNeurons | None = None,
        seed: int = 0,
        camera_rate_hz: float = 5.0,
        realism: WebcamRealism | None = None,
        thermocouples: ThermocoupleSpec | None = None,
        twin: Twin | None = None,
    ) -> None:
        super().__init__()
        if deliver not in DELIVERIES:
            raise InvalidParameter(
                f"deliver = {deliver!r}; expected one of {', '.join(DELIVERIES)}"
            )
        if deliver == "frames" and not (math.isfinite(camera_rate_hz) and 0 < camera_rate_hz):
            raise InvalidParameter(f"camera rate {camera_rate_hz!r} Hz: must be > 0")
        self.params = params
        self.deliver = deliver
        self.neurons = neurons
        self.seed = int(seed)
        self.camera_rate_hz = float(camera_rate_hz)
        self.realism = realism
        self.thermocouple_spec = thermocouples
        self.twin = twin
        self._renderer: Any = None
        self._thermocouples: SimulatedThermocouples | None = None
        self._duty = np.zeros(4)
        self._started = False
        self._frames = 0

    @property
    def control_period_s(self) -> float:
        """The period each :meth:`read` advances [s] (physics steps x timestep)."""
        if self.twin is None:
            substeps = max(1, round(self.params.loop.control_period_s / self.params.sim.timestep_s))
            return substeps * self.params.sim.timestep_s
        return self.twin.control_period_s

    def calibration(self) -> RigCalibration:
        """The exact camera calibration of the twin's rig (what the lab gets from its boards)."""
        from twin.vision.calibration import calibration_from_model, calibration_from_params

        if self.twin is None:
            return calibration_from_params(self.params)
        return calibration_from_model(self.twin.model)

    # -- hooks ----------------------------------------------------------------------------------
    def _configure(self) -> None:
        if self.twin is None:
            self.twin = Twin(self.params, self.neurons, seed=self.seed)
        else:
            self.twin.reset(self.seed)
        if self.deliver == "frames":
            from twin.vision.render import StereoRenderer

            self._renderer = StereoRenderer(
                self.twin.model,
                camera_rate_hz=self.camera_rate_hz,
                realism=self.realism,
                seed=self.seed,  # type: ignore[arg-type]
            )
        if self.thermocouple_spec is not None:
            rng = np.random.default_rng([self.seed, 0x7C])  # a stream of its own
            self._thermocouples = SimulatedThermocouples(
                self.thermocouple_spec, rng, self.twin.thermal.temperature_k
            )
        self._duty = np.zeros(4)
        self._started = False
        self._frames = 0

    def _write(self, duty: NDArray[np.float64]) -> None:
        self._duty = duty

    def _read(self) -> Sample:
        tw = self.twin
        if tw is None:  # BaseBackend.read refuses before configure; this is for mypy
            raise InvalidInput("TwinBackend.read() before configure()")
        if self._started:
            tw.step(self._duty)
        self._started = True
        t = tw.time_s
        frames: dict[str, NDArray[Any]] = {}
        frame_index = -1
        if self._renderer is not None:
            rendered = self._renderer.render_if_due(tw.data, t)
            if rendered is not None:
                frames, frame_index = dict(rendered), self._frames
                self._frames += 1
        state = tw.state()
        tip = None
        if self.deliver == "tip":
            tip = TipMeasurement(
                t_s=t,
                valid=True,
                tip_m=(float(state.tip_m[0]), float(state.tip_m[1]), float(state.tip_m[2])),
                theta_rad=state.theta_rad,
                phi_rad=state.phi_rad,
            )
        temperatures = None
        if self._thermocouples is not None:
            temperatures = self._thermocouples.read(
                state.temperature_k, self.control_period_s if t > 0 else 0.0
            )
        return Sample(
            t_s=t,
            temperatures_k=temperatures,
            tip=tip,
            frames=frames,
            frame_index=frame_index,
            truth=truth_row(state),
        )

    def _close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
