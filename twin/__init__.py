"""catheter-twin: a MuJoCo digital twin of an SMA-actuated robotic catheter."""

import os

# Off-screen rendering needs EGL on a machine without a display; MuJoCo reads this once, when it is
# first imported, so it is set here before any submodule imports mujoco. A user's choice wins.
os.environ.setdefault("MUJOCO_GL", "egl")


from twin.errors import (  # noqa: E402
    DataFileError,
    InvalidInput,
    InvalidParameter,
    ModelError,
    PhysicsError,
    TwinError,
    UnknownName,
)
from twin.params import TENDON_NAMES  # noqa: E402, TwinParams, load_params, save_params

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
