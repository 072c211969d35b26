"""``catheter-twin calibrate`` and ``catheter-twin track``: camera calibration and tip tracking.

The commands and their help text are :data:`CALIBRATE_DESCRIPTION` (plain text: it is what
``calibrate --help`` prints); the board-folder layout is in
:func:`twin.vision.calibration.calibrate_from_board_dir`.
"""

from __future__ import annotations

import argparse
import json
import math

from twin.app.cli import DescriptionAndDefaultsFormatter
from twin.errors import DataFileError, InvalidInput

__all__ = ["register", "CALIBRATE_DESCRIPTION"]

CALIBRATE_DESCRIPTION = """\
Camera calibration for the tip tracker, three ways:

  calibrate --from-model [SCENE.xml] --out CALIB.json
      the exact calibration of the scene's cameras (no SCENE: the scene built from the
      default parameters)
  calibrate --board-images DIR --out CALIB.json
      the lab procedure on a folder of chessboard views of both cameras
  calibrate --render-boards DIR [--from-model SCENE.xml]
      photograph a board in the twin and write such a folder (to rehearse the procedure)

Then: catheter-twin track --calib CALIB.json --xz A.png --yz B.png [--json]
"""


def _scene_spec(value: str | None):  # type: ignore[no-untyped-def]
    """The scene named on the command line, or the one built from the default parameters."""
    import mujoco

    from twin.errors import ModelError
    from twin.model.builder import build_scene_spec
    from twin.params import load_params

    if not value:
        return build_scene_spec(load_params())
    try:
        return mujoco.MjSpec.from_file(value)
    except ValueError as exc:  # MuJoCo reports unreadable and invalid XML as ValueError
        raise ModelError(f"cannot load scene {value}: {exc}") from exc


def _calibrate(args: argparse.Namespace) -> int:

    from twin.vision.boards import render_board_images
    from twin.vision.calibration import (
        calibrate_from_board_dir,
        calibration_from_model,
        save_calibration,
    )

    if args.render_boards:
        spec = _scene_spec(args.from_model)
        out = render_board_images(spec, args.render_boards, n_views=args.views, seed=args.seed)
        print(f"wrote board views to {out}")
        if not args.out:
            return 0
        args.board_images = args.board_images or str(out)
    if not args.out:
        raise InvalidInput("calibrate: --out CALIB.json is required")
    if args.board_images and args.from_model is not None and not args.render_boards:
        raise InvalidInput("calibrate: give --from-model or --board-images, not both")
    if args.board_images:
        calib = calibrate_from_board_dir(args.board_images)
    elif args.from_model is not None:
        model = _scene_spec(args.from_model or None).compile()
        calib = calibration_from_model(model, args.width, args.height)
    else:
        raise InvalidInput("calibrate: give --from-model [SCENE.xml] or --board-images DIR")
    save_calibration(calib, args.out)
    print(f"wrote {args.out} ({calib.source}: {', '.join(c.name for c in calib.cameras)})")
    return 0


def _track(args: argparse.Namespace) -> int:
    import cv2

    from twin.vision.calibration import load_calibration
    from twin.vision.tracker import TipTracker

    calib = load_calibration(args.calib)
    images = []
    for path in (args.xz, args.yz):
        img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
        if img is None:
            raise DataFileError(f"cannot read image {path}")
        images.append(img)
    m = TipTracker(calib).measure(images)
    report = {
        "valid": m.valid,
        "tip_m": list(m.tip_m),
        "theta_deg": math.degrees(m.theta_rad),
        "phi_deg": math.degrees(m.phi_rad),
        "reprojection_px": m.reprojection_px,
        "reason": m.reason,
    }
    if args.json:
        print(json.dumps(report))
    elif m.valid:
        x, y, z = (v * 1e3 for v in m.tip_m)
        print(
            f"tip ({x:.3f}, {y:.3f}, {z:.3f}) mm, theta {report['theta_deg']:.2f} deg, "
            f"phi {report['phi_deg']:.2f} deg, reprojection {m.reprojection_px:.3f} px"
        )
    else:
        print(f"invalid: {m.reason}")
    return 0 if m.valid else 1


def register(subparsers: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    cal = subparsers.add_parser(
        "calibrate",
        help="camera calibration: exact from the model, or from chessboard images",
        description=CALIBRATE_DESCRIPTION,
        formatter_class=DescriptionAndDefaultsFormatter,
    )
    cal.add_argument(
        "--from-model",
        nargs="?",
        const="",
        default=None,
        metavar="SCENE.xml",
        help="exact calibration of the scene cameras (default scene: built from the packaged parameters)",
    )
    cal.add_argument("--board-images", metavar="DIR", help="lab procedure on board views in DIR")
    cal.add_argument(
        "--render-boards", metavar="DIR", help="photograph a board in the twin into DIR"
    )
    cal.add_argument("--views", type=int, default=12, help="board views per camera (render)")
    cal.add_argument("--seed", type=int, default=0, help="seed of the board poses (render)")
    cal.add_argument(
        "--width",
        type=int,
        default=None,
        help="image width [px] (default: the model camera's, 640)",
    )
    cal.add_argument(
        "--height",
        type=int,
        default=None,
        help="image height [px] (default: the model camera's, 480)",
    )
    cal.add_argument("--out", metavar="CALIB.json", help="calibration file to write")
    cal.set_defaults(func=_calibrate)

    tr = subparsers.add_parser(
        "track",
        help="measure the tip from one image pair",
        description="Measure the tip ball from a cam_xz and a cam_yz image (exit 1 if invalid).",
    )
    tr.add_argument(
        "--calib", required=True, metavar="CALIB.json", help="calibration file (calibrate --out)"
    )
    tr.add_argument("--xz", required=True, metavar="A.png", help="the cam_xz image")
    tr.add_argument("--yz", required=True, metavar="B.png", help="the cam_yz image")
    tr.add_argument("--json", action="store_true", help="print one JSON object")
    tr.set_defaults(func=_track)
