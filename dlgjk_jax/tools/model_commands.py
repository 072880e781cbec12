"""The `dlgjk` commands of learned models: `train` and `verify` (each takes the parsed
arguments, `cli.build_parser`, and returns the exit code)."""

from __future__ import annotations

import contextlib
import dataclasses
import json
import pathlib
import sys

from ..files import exclusive_lock
from .robot_options import pairs_arg, require_grid_robot, robot_from_args


def _dataset_for(robot, pair, args):
    from ..learning.dataset import build_dataset, dataset_path, load_dataset

    path = dataset_path(args.data, robot, pair)
    if not path.exists():
        print(f"{path} not found: building it (dlgjk dataset --pair {'-'.join(pair)})")
        build_dataset(robot, pair, args.data, progress=not args.no_progress)
    return load_dataset(path, robot)


def cmd_train(args) -> int:
    from ..learning.dlnet import TrainConfig
    from ..learning.sampled import SAMPLED_CONFIG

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
    from ..learning.model_file import fit_pair_model, save_model, verify_model

    reports, failed = [], False
    for pair in pairs:
        data = _dataset_for(robot, pair, args)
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
        report = _model_report(out, model, check)
        report["final_loss"] = model.metadata["loss_curve"][-1]
        report["training_s"] = model.metadata["training"]["seconds"]
        reports.append(report)
        if not args.json:
            print(_format_model(report))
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
    from ..learning.model_file import save_model
    from ..learning.sampled import TAIL_SCALES, fit_sampled_model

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


def _model_report(path, model, check) -> dict:
    meta = model.metadata
    return {
        "model": str(path),
        "pair": meta["pair"],
        "mode": meta["mode"],
        "margin_m": meta["margin_m"],
        **meta["threshold"],
        "k_min_bisection": meta["k_min_bisection"],
        "verification": check._asdict(),
    }


def _format_model(r: dict) -> str:
    v = r["verification"]
    return "\n".join(
        [
            f"{r['pair']} ({r['mode']} mode, margin {r['margin_m'] * 1000:.2f} mm): "
            f"{r.get('model', '')}",
            f"  K_min {r['k_min']:.6f} (bisection {r['k_min_bisection']:.6f}); K {r['k']:.6f}",
            f"  float32 rounding slack {v['rounding_slack']:.4f} in logit (K above K_min by "
            f"{r['logit_k'] - r['logit_k_min']:.4f}: "
            f"{'covered' if v['rounding_slack_ok'] else 'NOT covered'})",
            f"  GJK-call rate P {r['p']:.2%}; floor P_unsafe {r['p_unsafe']:.2%}",
            f"  grid: {v['grid_states']:,} states, {v['grid_false_free']} false 'free'",
            f"  off grid: {v['uniform_states']:,} uniform "
            f"({v['uniform_false_free']} false 'free'), {v['near_contact_states']:,} near "
            f"contact ({v['near_contact_false_free']} false 'free')",
        ]
    )


def cmd_verify(args) -> int:
    from ..learning.model_file import load_model, model_path, verify_model

    robot = robot_from_args(args)
    require_grid_robot(
        robot,
        "verify re-checks certified grid models; a URDF robot's models are sampled, "
        "and dlgjk train checks their statistical bound on held-out states",
    )
    pairs = pairs_arg(robot, args.pair)
    reports, ok = [], True
    for pair in pairs:
        path = args.model or model_path(robot, pair)
        model = load_model(path, robot, pair)
        check = verify_model(robot, model, _dataset_for(robot, pair, args), samples=args.samples)
        report = _model_report(path, model, check)
        reports.append(report)
        ok &= check.ok
        if not args.json:
            print(_format_model(report))
            print("  OK" if check.ok else "  FAILED: false 'free' verdicts, or K below its slack")
    if args.json:
        print(json.dumps(reports, indent=2))
    return 0 if ok else 1
