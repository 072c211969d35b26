"""``catheter-twin hrnn fit|eval|calibrate``: identify and check HRNN tendon materials.

Data files are isobaric curves in the Flexinol format (header ``Temperature Strain Stress``; C,
strain, MPa; :mod:`twin.sma.data`). Every file is read and checked before anything is fitted or
written: a malformed file is a one-line error naming the file and line, exit code 2, and no output
file appears (models are written to a temporary file and renamed into place).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from twin.errors import InvalidInput
from twin.sma.data import read_isobaric_files
from twin.sma.fit import curve_errors, fit_three_phase, predict_strain
from twin.sma.hrnn import UPDATE_RULES, ThreePhaseNeurons, load_hrnn, save_hrnn
from twin.sma.material import (
    ThesisTargets,
    calibrate,
    fit_calibration,
    load_material_with_metadata,
)

__all__ = ["register"]


def _check_out(path: str) -> None:
    if not path.endswith(".npz"):
        raise InvalidInput(f"--out {path!r}: must end in .npz")


def _file_report(neurons: ThreePhaseNeurons, curves: list[Any]) -> list[dict[str, Any]]:
    rows = []
    for c in curves:
        err = curve_errors(predict_strain(neurons, c), c)
        rows.append({"path": c.path, "n": c.n, **err})
    return rows


def _fit(args: argparse.Namespace) -> int:
    _check_out(args.out)
    curves = read_isobaric_files(args.data)
    result = fit_three_phase(
        curves,
        n_neurons=args.neurons,
        seed=args.seed,
        rounds=args.rounds,
        chi_m_per_pa=args.chi_m,
        refine=args.refine,
        update_rule=args.update_rule,
    )
    files = _file_report(result.neurons, curves)
    meta = {
        "kind": "three-phase stress-based HRNN fitted to isobaric curves",
        "data_files": [str(p) for p in args.data],
        "fit": result.settings,
        "n_neurons": result.neurons.n_neurons,
        "fit_seconds": result.seconds,
        "errors": {
            f["path"]: {k: f[k] for k in ("n", "rmse_strain", "max_abs_error_strain")}
            for f in files
        },
    }
    save_hrnn(args.out, result.neurons, meta)
    report = {
        "out": args.out,
        "n_neurons": result.neurons.n_neurons,
        "seconds": result.seconds,
        "validation_rmse_strain": result.validation_rmse,
        "files": files,
    }
    if args.json:
        print(json.dumps(report))
    else:
        print(f"wrote {args.out}: {result.neurons.n_neurons} neurons in {result.seconds:.1f} s")
        for f in files:
            print(
                f"  {f['path']}: RMSE {f['rmse_strain']:.2e}, max {f['max_abs_error_strain']:.2e}"
            )
    return 0


def _load_single(model: str) -> ThreePhaseNeurons:
    neurons, _ = load_material_with_metadata(model)
    if neurons.batch_shape != ():
        raise InvalidInput(
            f"--model {model!r}: holds {neurons.batch_shape[0]} tendon networks; "
            "eval needs one network (n,)"
        )
    return neurons


def _eval(args: argparse.Namespace) -> int:
    neurons = _load_single(args.model)
    curves = read_isobaric_files(args.data)
    files = _file_report(neurons, curves)
    if args.json:
        print(json.dumps({"model": args.model, "n_neurons": neurons.n_neurons, "files": files}))
    else:
        for f in files:
            print(
                f"{f['path']}: n {f['n']}, RMSE {f['rmse_strain']:.2e}, "
                f"max {f['max_abs_error_strain']:.2e}"
            )
    return 0


def _calibrate(args: argparse.Namespace) -> int:
    _check_out(args.out)
    neurons = _load_single(args.model)
    _, raw_meta = load_hrnn(args.model) if Path(args.model).is_file() else (None, {})
    cal, rep = fit_calibration(neurons, ThesisTargets())
    out = calibrate(neurons, cal)
    meta = {
        "kind": "three-phase HRNN calibrated to the thesis transformation stresses",
        "source_model": str(args.model),
        "source_metadata": {k: v for k, v in raw_meta.items() if k not in ("units",)},
        "calibration": cal.to_dict(),
        "calibration_report": rep,
    }
    save_hrnn(args.out, out, meta)
    report = {"out": args.out, "calibration": cal.to_dict(), **rep}
    print(json.dumps(report) if args.json else f"wrote {args.out}: {cal}")
    return 0


def register(subparsers: Any) -> None:
    """Add ``hrnn fit``, ``hrnn eval`` and ``hrnn calibrate``."""
    p = subparsers.add_parser("hrnn", help="fit and evaluate HRNN tendon materials")
    sub = p.add_subparsers(dest="hrnn_command", metavar="ACTION", required=True)

    f = sub.add_parser("fit", help="fit a three-phase HRNN to isobaric curves")
    f.add_argument(
        "--data",
        nargs="+",
        required=True,
        metavar="FILE",
        help="isobaric curves (Temperature Strain Stress; C, strain, MPa)",
    )
    f.add_argument("--out", required=True, metavar="MODEL.npz", help="fitted model file to write")
    f.add_argument("--neurons", type=int, default=300, help="neurons drawn (default 300)")
    f.add_argument("--seed", type=int, default=0, help="seed of the neuron draws")
    f.add_argument("--rounds", type=int, default=30, help="re-seeding rounds (default 30)")
    f.add_argument("--chi-m", type=float, default=1e-6, help="chi_m [1/Pa] (default 1e-6)")
    f.add_argument(
        "--update-rule",
        choices=UPDATE_RULES,
        default="rate_independent",
        help="f_M+ update: rate_independent (default: a held input holds the state at any "
        "update rate) or thesis (eq. 3.12)",
    )
    f.add_argument(
        "--refine", action="store_true", help="LM refinement of all neuron parameters (slower)"
    )
    f.add_argument("--json", action="store_true", help="print one JSON object")
    f.set_defaults(func=_fit)

    e = sub.add_parser("eval", help="RMSE of a model on isobaric curves")
    e.add_argument(
        "--model",
        required=True,
        metavar="MODEL.npz",
        help="model file or material name (flexinol_thesis, flexinol)",
    )
    e.add_argument(
        "--data",
        nargs="+",
        required=True,
        metavar="FILE",
        help="isobaric curves (Temperature Strain Stress; C, strain, MPa)",
    )
    e.add_argument("--json", action="store_true", help="print one JSON object")
    e.set_defaults(func=_eval)

    c = sub.add_parser("calibrate", help="map a fitted wire to the thesis' transformation stresses")
    c.add_argument("--model", required=True, metavar="MODEL.npz", help="fitted model (hrnn fit)")
    c.add_argument("--out", required=True, metavar="MODEL.npz", help="calibrated model to write")
    c.add_argument("--json", action="store_true", help="print one JSON object")
    c.set_defaults(func=_calibrate)
