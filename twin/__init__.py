"""catheter-twin: a MuJoCo digital twin of an SMA-actuated robotic catheter.

The package is layered (docs/architecture.md): ``twin.model`` (parameters -> MJCF), ``twin.thermal``,
``twin.sma`` (HRNN tendons and their coupling), ``twin.sim`` (the simulated catheter),
``twin.vision`` (rendering, the tracker, calibration), ``twin.io`` (the backend protocol, the
backends, the safety guard), ``twin.run`` (the one control loop, scenarios, sensors),
``twin.records`` (log, metrics, plots, video) and ``twin.app`` (the command line). This module
re-exports the shared vocabulary: the parameters and the errors.

Importing it has no side effects: nothing is rendered, no backend is chosen, no environment
variable is set.

Example:
    >>> import twin
    >>> params = twin.load_params()
    >>> params.tube.length_m
    0.132
"""

from twin.errors import (
    DataFileError,
    FaultError,
    HardwareError,
    InvalidInput,
    InvalidParameter,
    LinkError,
    ModelError,
    PhysicsError,
    TwinError,
    UnknownName,
)
from twin.params import TENDON_NAMES, TwinParams, load_params, save_params

__version__ = "0.1.0"

__all__ = [
    "__version__",
    "TENDON_NAMES",
    "TwinParams",
    "load_params",
    "save_params",
    "TwinError",
    "InvalidParameter",
    "InvalidInput",
    "ModelError",
    "PhysicsError",
    "DataFileError",
    "UnknownName",
    "HardwareError",
    "LinkError",
    "FaultError",
]
