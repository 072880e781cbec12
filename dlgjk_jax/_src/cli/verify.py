"""`dlgjk verify`: a model re-checked over its whole grid and off the grid, judged by exact
GJK, trusting none of its stored figures."""

from __future__ import annotations

import json

from ..learning.model_file import load_model, model_path
from ..learning.model_fit import verify_model
from .arg_types import non_negative
from .model_report import dataset_for, format_model, model_report
from .options import grid_robot_from_args, pairs_arg


def add_parser(sub, parents) -> None:
    """`dlgjk verify` and its flags (`parents()`: fresh parent parsers)."""
    p = sub.add_parser(
        "verify", parents=parents(), help="re-check a model over the grid and off the grid"
    )
    p.add_argument("--pair", default="LF-RF", help="arm pair, or 'all'")
    p.add_argument("--model", help="model file (default: the shipped one)")
    p.add_argument("--data", default="datasets", help="folder of DL-Train datasets")
    p.add_argument("--samples", type=non_negative, default=100_000)
    p.set_defaults(func=run)


def run(args) -> int:

    robot = grid_robot_from_args(
        args,
        "verify re-checks certified grid models; a URDF robot's models are sampled, "
        "and dlgjk train checks their statistical bound on held-out states",
    )
    pairs = pairs_arg(robot, args.pair)
    reports, ok = [], True
    for pair in pairs:
        path = args.model or model_path(robot, pair)
        model = load_model(path, robot, pair)
        check = verify_model(robot, model, dataset_for(robot, pair, args), samples=args.samples)
        report = model_report(path, model, check)
        reports.append(report)
        ok &= check.ok
        if not args.json:
            print(format_model(report))
            print("  OK" if check.ok else "  FAILED: false 'free' verdicts, or K below its slack")
    if args.json:
        print(json.dumps(reports, indent=2))
    return 0 if ok else 1
