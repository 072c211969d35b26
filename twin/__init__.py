"""catheter-twin: a MuJoCo digital twin of an SMA-actuated robotic catheter."""

from twin.errors import (
    DataFileError,
    InvalidInput,
    InvalidParameter,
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
]
