"""Tests of the controllers package: protocol, import isolation, registry, a full closed loop."""

from __future__ import annotations

import ast
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import controllers
from controllers.controller import Controller, ControllerFlag, check_duty, controller_flags
from controllers.pid import THESIS_GAINS, TWIN_TUNED_GAINS, PidController, PidGains
from controllers.registry import controller_names, describe, make_controller, register
from twin.errors import InvalidInput, InvalidParameter, UnknownName
from twin.kinematics import bend_from_plane_angles
from twin.measurement import Reference, TipMeasurement

CONTROLLERS_DIR = Path(controllers.__file__).parent
ALLOWED_TWIN = {"twin.measurement", "twin.kinematics", "twin.params", "twin.errors"}
# the HRNN feed-forward controller runs the pure models (thesis 4.3): the networks, the pair
# scheme and the thermal model; never the simulator
ALLOWED_PURE_MODELS = {
    "hrnn_ff.py": {"twin.sma.identify", "twin.sma.pcb", "twin.thermal.twolag"},
}


def _imports(path: Path) -> set[str]:
    tree = ast.parse(path.read_text())
    names: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module:
            if node.module == "twin":  # "from twin import sim" imports the module twin.sim.catheter
                names.update(f"twin.{a.name}" for a in node.names)
            else:
                names.add(node.module)
    return names


def test_controllers_import_only_the_allowed_twin_modules():
    for path in sorted(CONTROLLERS_DIR.glob("*.py")):
        allowed = ALLOWED_TWIN | ALLOWED_PURE_MODELS.get(path.name, set())
        bad = {n for n in _imports(path) if n.startswith("twin.") and n not in allowed}
        assert not bad, f"{path.name} imports {sorted(bad)}; allowed: {sorted(allowed)}"


def test_importing_every_controller_module_loads_no_simulator():
    # ik.py is the one module allowed to read a MuJoCo model (mink IK; its own contract line)
    mods = [
        f"controllers.{p.stem}"
        for p in CONTROLLERS_DIR.glob("*.py")
        if p.stem not in ("__init__", "ik")
    ]
    mods.insert(0, "controllers")
    code = (
        "import importlib, sys\n"
        f"for m in {mods!r}: importlib.import_module(m)\n"
        "bad = [m for m in sys.modules if m == 'twin.sim.catheter' or m.startswith('twin.sim.catheter.')"
        " or m.startswith('twin.vision') or m == 'mujoco']\n"
        "print(','.join(bad))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == ""


def test_all_names_in_dunder_all_import():
    for name in controllers.__all__:
        assert hasattr(controllers, name), name


@pytest.mark.parametrize("name", ["off", "pid-thesis", "pi", "pid"])
def test_registered_controllers_satisfy_the_protocol(name):
    ctrl = make_controller(name)
    assert isinstance(ctrl, Controller)
    assert ctrl.name == name
    duty = ctrl.update(
        0.0,
        TipMeasurement(t_s=0.0, valid=True, theta_rad=0.2, phi_rad=0.3),
        Reference(0.8, 1.0),
    )
    assert duty.shape == (4,) and np.all((duty >= 0) & (duty <= 1))
    assert duty[0] * duty[1] == 0 and duty[2] * duty[3] == 0


def test_registry_presets_use_their_gains():
    pi = make_controller("pi")
    assert isinstance(pi, PidController)
    assert pi.planes[0].gains == TWIN_TUNED_GAINS["pi"]
    assert pi.planes[0].gains.kd == 0.0
    thesis = make_controller("pid-thesis")
    assert isinstance(thesis, PidController)
    assert thesis.planes[1].gains.kp * math.pi / 180 == pytest.approx(0.1143)
    custom = make_controller("pid", gains=PidGains(kp=1.0), derivative_filter_s=0.0)
    assert isinstance(custom, PidController)
    assert custom.planes[0].gains.kp == 1.0 and custom.planes[0].derivative_filter_s == 0.0


def test_the_thesis_pid_is_4_8_as_written_and_winds_up_where_the_lab_pid_does_not():
    """``pid-thesis`` integrates every error while the duty saturates ((4.8) has no anti-windup),
    so after a long saturated rise its command stays high when the error turns; the same gains
    with conditional integration come off saturation at once (Fig 4.10's overshoot)."""
    thesis = make_controller("pid-thesis")
    plane = thesis.planes[0]
    assert plane.anti_windup == "none" and plane.derivative_filter_s == 0.0
    guarded = make_controller("pid-thesis", anti_windup="conditional")
    reference = Reference(math.radians(50.0), math.pi / 2)  # the xz plane
    for k in range(150):  # 3 s saturated below the target, 20 deg of error
        m = TipMeasurement(
            t_s=0.02 * k, valid=True, theta_rad=math.radians(30.0), phi_rad=math.pi / 2
        )
        thesis.update(m.t_s, m, reference)
        guarded.update(m.t_s, m, reference)
    assert thesis.planes[0].integral == pytest.approx(
        THESIS_GAINS.ki * 0.02 * 150 * math.radians(20.0), rel=1e-9
    )
    assert guarded.planes[0].integral < 0.1 * thesis.planes[0].integral
    # the target now 2 deg below the tip (the measurement unchanged: no derivative)
    past = Reference(math.radians(28.0), math.pi / 2)
    m = TipMeasurement(t_s=3.0, valid=True, theta_rad=math.radians(30.0), phi_rad=math.pi / 2)
    assert thesis.update(3.0, m, past)[0] > 0.9  # still heating xz+ past the target
    assert guarded.update(3.0, m, past)[0] == 0.0


def test_unknown_controller_names_the_known_ones():
    with pytest.raises(UnknownName, match="pid-thesis"):
        make_controller("lqr")


def test_register_refuses_a_taken_name_and_lists_new_ones():
    with pytest.raises(InvalidParameter, match="already registered"):
        register("pi", lambda: controllers.ZeroController(), "dup")
    register("test-off", lambda: controllers.ZeroController(), "test entry", replace=True)
    assert "test-off" in controller_names() and describe()["test-off"] == "test entry"


def test_check_duty_rejects_wrong_shape():
    with pytest.raises(InvalidInput, match="shape"):
        check_duty([0.1, 0.2])
    np.testing.assert_array_equal(check_duty([0, 0, 0, 1]), [0.0, 0.0, 0.0, 1.0])


def test_controller_flags_reads_the_word_or_zero():
    assert controller_flags(object()) == 0
    ctrl = make_controller("pi")
    ctrl.update(0.0, TipMeasurement.invalid(0.0, "no tip"), Reference(0.5, 0.5))
    assert controller_flags(ctrl) & ControllerFlag.HOLD_INVALID


class TwoPlaneThermalPlant:
    """Four first-order thermal tendons (2.22 fast lag), angle linear in the pair's difference."""

    def __init__(self, rad_per_duty: float = 1.6, tau_s: float = 4.0, ts_s: float = 0.02):
        self.a = math.exp(-ts_s / tau_s)
        self.k = rad_per_duty
        self.x = np.zeros(4)

    def step(self, duty: np.ndarray) -> tuple[float, float]:
        self.x = self.a * self.x + (1 - self.a) * duty
        return self.k * (self.x[0] - self.x[1]), self.k * (self.x[2] - self.x[3])


@pytest.mark.parametrize("name", ["pi", "pid"])
def test_closed_loop_step_theta_60_phi_45_settles_without_steady_state_error(name):
    ctrl = make_controller(name)
    plant = TwoPlaneThermalPlant()
    ref = Reference(math.radians(60), math.radians(45))
    xz = yz = 0.0
    both_on = 0
    for k in range(3000):  # 60 s
        th, ph = bend_from_plane_angles(xz, yz)
        m = TipMeasurement(t_s=k * 0.02, valid=True, theta_rad=float(th), phi_rad=float(ph))
        duty = ctrl.update(k * 0.02, m, ref)
        both_on += int(duty[0] > 0 and duty[1] > 0) + int(duty[2] > 0 and duty[3] > 0)
        xz, yz = plant.step(duty)
    th, ph = bend_from_plane_angles(xz, yz)
    assert both_on == 0
    assert abs(math.degrees(float(th)) - 60.0) < 0.05
    assert abs(math.degrees(float(ph)) - 45.0) < 0.05
