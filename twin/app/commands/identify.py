"""``catheter-twin identify``: the HRNN model of one plane from measured bending (thesis 3.8.3).

The experiments and the fit are :mod:`twin.app.identify` and :mod:`twin.sma.identify`; this module
is the command line around them.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from twin.app.checks import check_seed
from twin.errors import InvalidInput
from twin.params import load_params
from twin.run.folder import default_run_dir

__all__ = ["register"]


def _identify(args: argparse.Namespace) -> int:
    from twin.app.identify import IdentificationPlan, run_identification
    from twin.records.log import jsonable
    from twin.sma.identify import save_pair_model

    check_seed(args.seed)
    if not 1 <= args.neurons <= 2000:
        raise InvalidInput(f"--neurons {args.neurons}: allowed 1-2000")
    if not 1 <= args.epochs <= 500:
        raise InvalidInput(f"--epochs {args.epochs}: allowed 1-500")
    if args.test_log and not args.from_log:
        raise InvalidInput("--test-log needs --from-log (the training log)")
    out = Path(args.out)
    if out.suffix != ".npz":
        raise InvalidInput(f"--out {out}: an .npz file expected")
    if not out.parent.exists():
        raise InvalidInput(f"--out {out}: folder {out.parent} does not exist")
    params = load_params(args.params)
    plan = IdentificationPlan(
        step_duty=args.step_duty,
        hold_s=args.hold,
        rest_s=args.rest,
        test_period_s=args.test_period,
    )
    logs = None
    if args.from_log:
        logs = {"train": Path(args.from_log)}
        if args.test_log:
            logs["test"] = Path(args.test_log)
        if args.validation_log:
            logs["validation"] = Path(args.validation_log)
    work = Path(args.work) if args.work else default_run_dir(f"identify-{args.plane}")
    start = time.perf_counter()
    model = run_identification(
        params,
        args.plane,
        work,
        sensor=args.sensor,
        seed=args.seed,
        plan=plan,
        n_neurons=args.neurons,
        epochs=args.epochs,
        fit_seed=args.fit_seed,
        from_logs=logs,
    )
    model.metadata["wall_seconds"] = time.perf_counter() - start
    save_pair_model(out, model)
    m = model.metadata
    report = {
        "plane": args.plane,
        "n_neurons": model.n_neurons,
        "train_rmse_deg": m["train_rmse_deg"],
        "test_rmse_deg": m["test_rmse_deg"],
        "fit_seconds": m["fit_seconds"],
        "epochs": m["epochs"],
        "train_samples": m["train_samples"],
        "test_samples": m["test_samples"],
        "model": str(out),
        "runs": None if logs else str(work),
    }
    if args.json:
        print(json.dumps(jsonable(report), allow_nan=False))
    else:
        test = report["test_rmse_deg"]
        print(
            f"identify {args.plane}: {model.n_neurons} neurons per tendon, train RMSE "
            f"{report['train_rmse_deg']:.2f} deg, test RMSE "
            f"{'n/a' if test is None else f'{test:.2f} deg'}, fit {m['fit_seconds']:.1f} s "
            f"-> {out}"
        )
    return 0


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser(
        "identify",
        help="identify a plane's HRNN pair from measured bending (thesis 3.8.3)",
        description=(
            "Run PWM staircases (training, validation) and a raised-cosine input (test) on the "
            "twin through the loop, or read such runs' logs (--from-log), and fit the two HRNNs "
            "of the plane with Levenberg-Marquardt through the series PCB scheme."
        ),
    )
    p.add_argument("--plane", choices=("xz", "yz"), required=True, help="the antagonistic plane")
    p.add_argument("--out", required=True, metavar="MODEL.npz", help="model file to write")
    p.add_argument("--from-log", default=None, metavar="LOG.h5", help="training run log")
    p.add_argument("--test-log", default=None, metavar="LOG.h5", help="test run log")
    p.add_argument(
        "--validation-log", default=None, metavar="LOG.h5", help="early-stopping run log"
    )
    p.add_argument(
        "--sensor", choices=("camera", "truth"), default="camera", help="tip sensor of the runs"
    )
    p.add_argument("--seed", type=int, default=0, help="the twin's tendon scatter seed")
    p.add_argument("--hold", type=float, default=6.0, help="time at each staircase level [s]")
    p.add_argument("--step-duty", type=float, default=0.1, help="staircase duty step")
    p.add_argument("--rest", type=float, default=20.0, help="rest at zero duty [s]")
    p.add_argument(
        "--test-period", type=float, default=60.0, help="period of the raised-cosine test [s]"
    )
    p.add_argument("--neurons", type=int, default=200, help="transforming neurons per tendon")
    p.add_argument("--epochs", type=int, default=18, help="Levenberg-Marquardt epochs (most)")
    p.add_argument("--fit-seed", type=int, default=0, help="seed of the neuron draws")
    p.add_argument("--params", default=None, help="parameter TOML (default: the packaged one)")
    p.add_argument(
        "--work", default=None, help="folder of the runs (default: runs/identify-<plane>-<time>)"
    )
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=_identify)
