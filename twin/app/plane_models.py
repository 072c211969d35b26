"""The identified plane models an HRNN controller runs on: where they live and how they load.

The app's composition (:func:`twin.app.compose.build_controller`) and the identification
(:mod:`twin.app.identify`, which makes them with ``catheter-twin identify``) both use this, so
neither imports the other.
"""

from __future__ import annotations

import math
from pathlib import Path

from twin.errors import DataFileError
from twin.params import PACKAGE_DATA_DIR, TwinParams
from twin.sma.identify import PLANES, PairModel
from twin.sma.pcb import PairGeometry

__all__ = ["PACKAGED_MODEL_DIR", "model_file", "load_plane_models"]


PACKAGED_MODEL_DIR = PACKAGE_DATA_DIR / "identified"
"""The models shipped with the package: ``catheter-twin identify`` on the default twin (seed 0),
through the cameras (their metadata says how they were made)."""


def model_file(model_dir: Path, plane: str) -> Path:
    """Where a folder keeps the model of ``plane``: ``hrnn_<plane>.npz``."""
    return Path(model_dir) / f"hrnn_{plane}.npz"


def load_plane_models(params: TwinParams, model_dir: Path | None = None) -> dict[str, PairModel]:
    """Both planes' identified models from ``model_dir`` (default: the packaged ones).

    Raises:
        DataFileError: a model is missing, not an identified pair, of the other plane, or made
            for another tube (its geometry differs from ``params``): one line naming the command
            that makes it.
    """
    from twin.sma.identify import load_pair_model

    folder = PACKAGED_MODEL_DIR if model_dir is None else Path(model_dir)
    expected = PairGeometry.from_params(params)
    models = {}
    for plane in PLANES:
        path = model_file(folder, plane)
        make = f"make it with: catheter-twin identify --plane {plane} --out {path}"
        if not path.is_file():
            raise DataFileError(f"no identified model {path}; {make}")
        model = load_pair_model(path, plane)
        g = model.geometry
        same = all(
            math.isclose(getattr(g, k), getattr(expected, k), rel_tol=1e-9)
            for k in ("stiffness_pa", "length_m", "offset_m", "prestrain")
        )
        if not same:
            raise DataFileError(
                f"{path} was identified for another tube ({g}, these parameters give "
                f"{expected}); {make}"
            )
        models[plane] = model
    return models
