"""`dlgjk train`: a pair's DLNet trained on its dataset (grid robots) or on sampled states
(URDF robots), its threshold K selected, the model verified and written."""

from __future__ import annotations

import contextlib
import dataclasses
import json
import pathlib
import sys

from ..files import exclusive_lock
from ..learning.dlnet import TrainConfig
from ..learning.model_file import save_model
from ..learning.model_fit import fit_pair_model, verify_model
from ..learning.sampled import SAMPLED_CONFIG, SAMPLED_STATES, TAIL_SCALES, fit_sampled_model
from .arg_types import non_negative, positive, positive_number, rate
from .model_report import dataset_for, format_model, model_report
from .options import pairs_arg, robot_from_args


def add_parser(sub, parents) -> None:
    """`dlgjk train` and its flags (`parents()`: fresh parent parsers)."""

    train = sub.add_parser(
        "train", parents=parents(), help="train a pair's DLNet and select its threshold K"
    )
    train.add_argument("--pair", help="arm pair, or 'all' (default: the first)")
    train.add_argument("--data", default="datasets", help="folder of DL-Train datasets")
    train.add_argument("--out-dir", default="models", help="where the .dlnet file goes")
    train.add_argument("--mode", choices=["certified", "paper"], default="certified")
    sampled = ",".join(map(str, SAMPLED_CONFIG.hidden))
    train.add_argument("--hidden", help=f"hidden layer sizes (default 12,24,6; URDF {sampled})")
    train.add_argument("--epochs", type=positive, help=f"default 30 (URDF {SAMPLED_CONFIG.epochs})")
    train.add_argument("--batch-size", type=positive, help="default 1024")
    train.add_argument("--lr", type=positive_number, help="SGD learning rate (default 0.05)")
    train.add_argument(
        "--unsafe-weight", type=positive_number, help="loss weight of not-free states"
    )
    train.add_argument(
        "--hard-rounds", type=int, help="hard-example rounds (not-free states called free)"
    )
    train.add_argument(
        "--hard-weight", type=positive_number, help="weight of hard examples (default 30)"
    )
    train.add_argument("--seed", type=int, help="training seed (default 0)")
    train.add_argument(
        "--samples",
        type=non_negative,
        default=100_000,
        help="off-grid states checked by verification",
    )
    train.add_argument(
        "--max-false-free-rate",
        type=rate,
        help="URDF: exit 3 when the held-out 95%% bound on the false-'free' rate exceeds it "
        "(any held-out false 'free' always exits 3)",
    )
    for kind, n in SAMPLED_STATES.items():
        train.add_argument(
            f"--{kind}-states", type=positive, default=n, help=f"URDF (default {n:,})"
        )
    train.set_defaults(func=run)


def run(args) -> int:

    robot = robot_from_args(args)
    pairs = pairs_arg(robot, args.pair)
    sampled = not robot.has_motor_grid  # URDF robot: sampled training, statistical bound
    base = SAMPLED_CONFIG if sampled else TrainConfig()  # the one set of defaults each
    given = {
        "hidden": args.hidden and tuple(int(h) for h in args.hidden.split(",")),
        "epochs": args.epochs,
        "batch_size": args.batch_size,
        "learning_rate": args.lr,
        "unsafe_weight": args.unsafe_weight,
        "hard_rounds": args.hard_rounds,
        "hard_weight": args.hard_weight,
        "seed": args.seed,
    }
    cfg = dataclasses.replace(base, **{k: v for k, v in given.items() if v is not None})
    with contextlib.ExitStack() as locks:  # one trainer per model file, or a clear refusal
        for pair in pairs:
            locks.enter_context(exclusive_lock(_model_out(robot, pair, args), "model file"))
        if sampled:
            return _train_sampled(robot, pairs, cfg, args)
        return _train_grid(robot, pairs, cfg, args)


def _model_out(robot, pair, args) -> pathlib.Path:
    return pathlib.Path(args.out_dir) / f"{robot.name}_{'-'.join(pair)}.dlnet"


def _train_grid(robot, pairs, cfg, args) -> int:

    reports, failed = [], False
    for pair in pairs:
        data = dataset_for(robot, pair, args)
        model = fit_pair_model(robot, data, cfg, mode=args.mode, progress=not args.no_progress)
        check = verify_model(robot, model, data, samples=args.samples)
        name = "-".join(pair)
        if not check.ok and (args.mode == "certified" or check.grid_false_free):
            print(
                f"verification FAILED for {name}: {check.false_free} false 'free' "
                f"verdicts, rounding slack covered: {check.rounding_slack_ok} "
                f"({json.dumps(check._asdict())}); no model written",
                file=sys.stderr,
            )
            return 1
        out = _model_out(robot, pair, args)
        save_model(model, out)
        report = model_report(out, model, check)
        report["final_loss"] = model.metadata["loss_curve"][-1]
        report["training_s"] = model.metadata["training"]["seconds"]
        reports.append(report)
        if not args.json:
            print(format_model(report))
        if not check.ok:  # paper mode: free on the grid, not off it
            failed = True
            print(
                f"NOT CERTIFIED: {name} calls {check.false_free} colliding off-grid "
                f"state(s) free; {out} is for DLGJK(..., trust='grid-only') only",
                file=sys.stderr,
            )
    if args.json:
        print(json.dumps(reports, indent=2))
    return 1 if failed else 0


def _train_sampled(robot, pairs, cfg, args) -> int:

    reports, missed = [], []
    for pair in pairs:
        model = fit_sampled_model(
            robot,
            pair,
            train_states=args.train_states,
            calibrate_states=args.calibrate_states,
            holdout_states=args.holdout_states,
            cfg=cfg,
            seed=cfg.seed,
            progress=not args.no_progress,
        )
        meta = model.metadata
        problem = _sampled_problem(meta["statistical_bound"], args.max_false_free_rate)
        out = _model_out(robot, pair, args)
        if problem:  # a model that fails its own held-out check is not written,
            missed.append(f"{meta['pair']}: {problem}")
            out.unlink(missing_ok=True)  # and an older one in its place is removed
        else:
            save_model(model, out)
        report = {
            "model": None if problem else str(out),
            "pair": meta["pair"],
            "mode": "sampled",
            "inputs": meta["joints"],
            **meta["threshold"],
            **meta["statistical_bound"],
            "final_loss": meta["loss_curve"][-1],
            "training_s": meta["training"]["seconds"],
            "labelling_s": meta["samples"]["labelling_s"],
        }
        reports.append(report)
        if not args.json:
            b = meta["statistical_bound"]
            t = meta["threshold"]
            print(
                f"{meta['pair']} (sampled mode, {len(meta['joints'])} joint inputs): "
                f"{'NOT WRITTEN' if problem else out}\n"
                f"  K {t['k']:.9f} (logit {t['logit_k']:.4f}: largest unsafe logit "
                f"{t['logit_k_min']:.4f} + {TAIL_SCALES:g} x tail scale "
                f"{t['tail_scale_logit']:.4f}) from {args.calibrate_states:,} calibration states\n"
                f"  held out: {b['holdout_states']:,} states, {b['false_free']} false 'free'; "
                f"GJK-call rate P {t['p']:.2%}, floor P_unsafe {t['p_unsafe']:.2%}\n"
                f"  STATISTICAL bound (not certified): false-'free' rate < "
                f"{b['false_free_rate_upper']:.2e} at {b['confidence']:.0%} confidence"
            )
    if args.json:
        print(json.dumps(reports, indent=2))
    for line in missed:
        print(
            f"NOT SAFE TO USE, no model written: {line}; train again with more samples "
            f"(--train-states, --calibrate-states) or more hard-example rounds (--hard-rounds)",
            file=sys.stderr,
        )
    return 3 if missed else 0


def _sampled_problem(bound: dict, max_rate: float | None) -> str | None:
    """Why a sampled model's held-out check fails (None: it passes): any held-out
    false "free", or an upper bound above `max_rate`."""
    if bound["false_free"]:
        return (
            f"{bound['false_free']} of {bound['holdout_states']:,} held-out colliding "
            f"states called free"
        )
    if max_rate is not None and bound["false_free_rate_upper"] > max_rate:
        return (
            f"false-'free' rate bound {bound['false_free_rate_upper']:.2e} exceeds "
            f"--max-false-free-rate {max_rate:.2e} (it is 3 / held-out states: raise "
            f"--holdout-states)"
        )
    return None
