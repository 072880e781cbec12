"""The `dlgjk` commands: one function per command, each taking the parsed arguments
(`cli.build_parser`) and returning the exit code."""

from __future__ import annotations

import dataclasses
import json
import pathlib
import sys
import time

import numpy as np

from .robot_options import require_grid_robot, robot_from_args


def _timed(fn, repeats: int = 3):
    """(result, first call s, best steady-state s)."""
    start = time.perf_counter()
    out = fn()
    first = time.perf_counter() - start
    best = np.inf
    for _ in range(repeats):
        start = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - start)
    return out, first, best


def cmd_demo(args) -> int:
    """The main job: an 800-state working path checked by global GJK and by DLGJK,
    for LF-RF alone and for the whole robot (paper section 5.3, Fig. 18)."""
    from .. import exact_check
    from ..checking.paths import demo_path
    from ..learning.cascade import DLGJK

    robot = robot_from_args(args)
    if robot.name != "four_arm" or robot.dh is None:
        raise ValueError(
            f"the demo's working path is four_arm's; for robot {robot.name!r} check a "
            f"path of your own: dlgjk check PATH.csv --robot {args.robot}"
        )
    path = demo_path(robot).astype(np.float32)
    checker = DLGJK.pretrained(robot)
    front = [("LF", "RF")]
    rows = []
    for label, pairs in (("LF-RF", front), ("four-arm", list(robot.pairs))):
        idx = [robot.pairs.index(tuple(p)) for p in pairs]
        exact, e_first, e_time = _timed(lambda p=pairs: exact_check(robot, path, pairs=p))
        two, d_first, d_time = _timed(lambda: checker.check(path))
        pair_states = len(path) * len(pairs)
        calls = int(two.gjk_states[idx].sum())
        agree = bool(np.array_equal(two.pair_collision[:, idx], exact.pair_collision))
        hits = np.flatnonzero(exact.collision)
        rows.append(
            {
                "system": label,
                "pair_states": pair_states,
                "gjk_calls_global": pair_states,
                "gjk_calls_dlgjk": calls,
                "gjk_call_reduction": 1 - calls / pair_states,
                "global_gjk_s": e_time,
                "dlgjk_s": d_time,
                "first_call_s": {"global_gjk": e_first, "dlgjk": d_first},
                "colliding_states": int(exact.collision.sum()),
                "first_colliding_index": int(hits[0]) if len(hits) else None,
                "verdicts_equal": agree,
            }
        )
    if args.json:
        print(json.dumps({"robot": robot.name, "states": len(path), "systems": rows}, indent=2))
        return 0 if all(r["verdicts_equal"] for r in rows) else 1
    print(
        f"robot {robot.name}: {len(path)}-state working path (LF and RF swing through "
        f"their shared workspace), checked by global GJK and by DLGJK (shipped models)"
    )
    head = f"  {'system':<9} {'pair-states':>11} {'GJK calls':>10} {'DLGJK calls':>12} "
    head += f"{'reduction':>9} {'global GJK':>11} {'DLGJK':>9} {'colliding':>9}  verdicts"
    print(head)
    for r in rows:
        print(
            f"  {r['system']:<9} {r['pair_states']:>11} {r['gjk_calls_global']:>10} "
            f"{r['gjk_calls_dlgjk']:>12} {r['gjk_call_reduction']:>9.1%} "
            f"{r['global_gjk_s'] * 1000:>8.1f} ms {r['dlgjk_s'] * 1000:>6.1f} ms "
            f"{r['colliding_states']:>9}  {'equal' if r['verdicts_equal'] else 'DIFFER'}"
        )
    print(
        "  (times: best of 3 steady-state runs after a first call that compiles; "
        "paper Fig. 18: 800 -> 156 and 2400 -> 496 GJK calls)"
    )
    return 0 if all(r["verdicts_equal"] for r in rows) else 1


def cmd_bench(args) -> int:
    from .bench import bench_gjk, format_gjk

    if args.what == "urdf":
        from .bench import bench_urdf, format_urdf

        if args.robot == "four_arm" and not args.arms:  # the default: a URDF robot is needed
            args.robot = "example:baxter"
        robot = robot_from_args(args)
        if robot.dh is not None:
            raise ValueError(f"robot {robot.name!r} has no URDF for Pinocchio to read")
        res = bench_urdf(robot, states=args.states or 65_536, package_dirs=args.package_dir)
        print(json.dumps(res, indent=2) if args.json else format_urdf(res))
        return (
            1 if res["verdict_mismatches"] or res["false_free"] or res["original_false_free"] else 0
        )
    robot = robot_from_args(args)
    if args.what == "gjk":
        res = bench_gjk(
            robot,
            pair=robot.pairs[robot.pair_index(args.pair)] if args.pair else robot.pairs[0],
            queries=args.queries,
            states=args.states or 131_072,
        )
        print(json.dumps(res, indent=2) if args.json else format_gjk(res))
        return 0
    require_grid_robot(
        robot,
        f"bench {args.what} times the shipped certified models (use bench gjk or bench urdf)",
    )
    if args.what == "dlnet":
        from .bench import bench_dlnet, format_dlnet

        res = bench_dlnet(robot)
        print(json.dumps(res, indent=2) if args.json else format_dlnet(res))
        return 0
    if args.what == "guard":
        from .bench import bench_guard, format_guard

        res = bench_guard(robot, commands=args.commands)
        print(json.dumps(res, indent=2) if args.json else format_guard(res))
        return 0
    from .bench_paper import bench_paper, format_paper

    res = bench_paper(
        robot,
        pairs=_pairs_arg(robot, args.pair or "all"),
        states=args.states,
        data_dir=args.data,
        progress=not args.no_progress,
    )
    if args.plot:
        from .plotting import plot_fig18

        res["fig18"]["plot"] = str(plot_fig18(res["fig18"], robot, args.plot))
    if not args.json:
        del res["fig18"]["at_risk"]
    print(json.dumps(res, indent=2) if args.json else format_paper(res))
    bad = sum(r["verdict_mismatches"] for r in res["pairs"].values())
    return 1 if bad else 0


def cmd_figure(args) -> int:
    from .plotting import save_home_figure

    robot = robot_from_args(args)
    out = pathlib.Path(args.out or f"{robot.name}_home.png")
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise OSError(f"--out {out}: cannot create its folder: {err}") from err
    save_home_figure(robot, str(out))
    print(json.dumps({"figure": str(out)}) if args.json else f"wrote {out}")
    return 0


def cmd_robot(args) -> int:
    """List a robot's collision links (URDF: every one, with chain, joint and arm)."""
    from ..robots.link_survey import survey_links

    if args.file:
        if args.robot != "four_arm":
            raise ValueError(f"give the robot once: {args.file} or --robot {args.robot}")
        args.robot = args.file
    if str(args.robot).lower().endswith(".urdf") or args.robot.startswith("example:"):
        from .robot_options import parse_arms

        arms = parse_arms(args.arms)
        path = args.robot
        if args.robot.startswith("example:"):
            from ..robots.examples import EXAMPLE_ROBOTS, example_urdf

            name = args.robot.split(":", 1)[1]
            path = example_urdf(name)
            arms = arms or EXAMPLE_ROBOTS[name].arms
        rows = [r._asdict() for r in survey_links(path, arms)]
    else:
        robot = robot_from_args(args)
        rows = [_collider_row(robot, c) for c in robot.colliders]
        path = robot.source
    if args.json:
        print(json.dumps({"robot": str(path), "links": rows}, indent=2))
        return 0
    kind = "collider(s)" if rows and rows[0]["geometry"] == ["hull"] else "collision link(s)"
    print(f"{path}: {len(rows)} {kind}")
    print(f"  {'link':<28} {'arm':<10} {'joint':<36} geometry / chain from the root")
    for r in rows:
        arm = r["arm"] or (f"NONE<{r['below']}" if r["below"] else "none")
        chain = " > ".join(r["chain"]) if r["chain"] else ""
        print(
            f"  {r['link']:<28} {arm:<10} {r['joint'] or '(root)':<36} "
            f"{','.join(r['geometry'])}  {chain}"
        )
    left_out = [r["link"] for r in rows if r["below"]]
    if left_out:
        print(
            f"  NONE<ARM: {len(left_out)} collision link(s) that move with an arm and that "
            f"no arm claims: not checked"
        )
    return 0


def _collider_row(robot, collider) -> dict:
    """A `dlgjk robot` row for a collider of a loaded robot (TOML robots: D-H links)."""
    chain, k = [], collider.link
    while k >= 0:
        chain.append(robot.links[k].name)
        k = robot.links[k].parent
    link = robot.links[collider.link]
    joint = robot.joint_names[link.joint] if link.joint >= 0 else None
    return {
        "link": f"{link.name}: {collider.name}",
        "chain": list(reversed(chain)),
        "joint": joint,
        "geometry": ["hull"],
        "arm": collider.arm,
        "below": None,
    }


def cmd_dataset(args) -> int:
    from ..learning.dataset import build_dataset, load_dataset

    if args.distributed:
        import jax

        jax.distributed.initialize()
    robot = robot_from_args(args)
    pairs = _pairs_arg(robot, args.pair)
    if robot.dh is None:  # URDF robot: uniform samples, not a motor grid
        from ..learning.sampled import build_sampled_dataset

        out = [
            build_sampled_dataset(
                robot, pair, args.samples, args.out, seed=args.seed, progress=not args.no_progress
            )
            for pair in pairs
        ]
        print(
            json.dumps(out, indent=2)
            if args.json
            else "\n".join(
                f"{o['path']}: {o['states']:,} sampled states of {o['pair']}, "
                f"{o['collision_fraction']:.1%} colliding, {o['states_per_s']:,.0f} states/s"
                for o in out
            )
        )
        return 0
    summaries = []
    for pair in pairs:
        path = build_dataset(
            robot,
            pair,
            args.out,
            space_col=args.space_col,
            chunk_size=args.chunk_size,
            distance_dtype=args.dtype,
            check_samples=args.check_samples,
            restart=args.restart,
            progress=not args.no_progress,
        )
        if not path.exists():  # not process 0 under jax.distributed
            continue
        ds = load_dataset(path, robot)
        meta = ds.metadata
        summary = {
            "path": str(path),
            "pair": meta["pair"],
            "kind": ds.grid.kind,
            "shape": list(ds.grid.shape),
            "states": meta["states"],
            "wall_time_s": meta["wall_time_s"],
            "states_per_s": meta["states_per_s"],
            "devices": meta["devices"],
            "collision_fraction": meta["collision_fraction"],
            "reduction_check": meta["reduction_check"],
        }
        if args.plot:
            from .plotting import plot_collision_maps

            if ds.grid.kind == "dl-train":
                png = path.with_suffix(".png")
                plot_collision_maps(ds, path=png)
                summary["plot"] = str(png)
        summaries.append(summary)
        if not args.json:
            red = meta["reduction_check"]
            print(
                f"{path}: {meta['states']:,} states {tuple(ds.grid.shape)} in "
                f"{meta['wall_time_s']:.1f} s = {meta['states_per_s']:,.0f} states/s on "
                f"{meta['devices']} device(s); {meta['collision_fraction']:.2%} colliding"
            )
            if red:
                print(
                    f"  reduction check: {red['samples']:,} Space-Col states, max |distance "
                    f"difference| {red['max_abs_diff_m']:.2e} m (tolerance {red['atol_m']:.0e} m)"
                )
            if "plot" in summary:
                print(f"  collision maps: {summary['plot']}")
    if args.json:
        print(json.dumps(summaries, indent=2))
    return 0


def _pairs_arg(robot, pair: str | None) -> list[tuple[str, str]]:
    """`--pair`: one arm pair such as "LF-RF", "all" (the robot's pairs, its order), or
    None (the robot's first pair)."""
    if pair is None:
        return [robot.pairs[0]]
    return list(robot.pairs) if pair == "all" else [robot.pairs[robot.pair_index(pair)]]


def _dataset_for(robot, pair, args):
    from ..learning.dataset import build_dataset, dataset_path, load_dataset

    path = dataset_path(args.data, robot, pair)
    if not path.exists():
        print(f"{path} not found: building it (dlgjk dataset --pair {'-'.join(pair)})")
        build_dataset(robot, pair, args.data, progress=not args.no_progress)
    return load_dataset(path, robot)


def cmd_train(args) -> int:
    from ..learning.dlnet import TrainConfig
    from ..learning.model_file import fit_pair_model, save_model, verify_model
    from ..learning.sampled import SAMPLED_CONFIG

    robot = robot_from_args(args)
    pairs = _pairs_arg(robot, args.pair)
    sampled = robot.dh is None  # URDF robot: sampled training, statistical bound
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
    if sampled:
        return _train_sampled(robot, pairs, cfg, args)
    reports, failed = [], False
    for pair in pairs:
        data = _dataset_for(robot, pair, args)
        model = fit_pair_model(robot, data, cfg, mode=args.mode, progress=not args.no_progress)
        check = verify_model(robot, model, data, samples=args.samples)
        name = "-".join(pair)
        if not check.ok and (args.mode == "certified" or check.grid_false_free):
            print(
                f"verification FAILED for {name}: {check.false_free} false 'free' "
                f"verdicts ({json.dumps(check._asdict())}); no model written",
                file=sys.stderr,
            )
            return 1
        out = pathlib.Path(args.out_dir) / f"{robot.name}_{name}.dlnet"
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
        out = pathlib.Path(args.out_dir) / f"{robot.name}_{'-'.join(pair)}.dlnet"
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
    pairs = _pairs_arg(robot, args.pair)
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
            print("  OK" if check.ok else "  FAILED: false 'free' verdicts found")
    if args.json:
        print(json.dumps(reports, indent=2))
    return 0 if ok else 1


MOTOR_UNITS_SI_LOOKALIKE = (1.0, np.pi)
"""With `--motor-units`, a path whose every prismatic value is within 1 (mm) and every
revolute value within pi (degrees) in magnitude is refused as an SI file read in the
wrong units (metres and radians read as mm and degrees shrink every motion to ~0)."""


def read_path_csv(robot, path, *, motor_units: bool = False) -> np.ndarray:
    """(T, n_joints) SI joint values from a CSV file.

    The header names every joint of the robot once (any order; other columns are
    ignored); each further line is one state with one cell per header column.

    Args:
      robot: the robot.
      path: the CSV file (UTF-8, a byte-order mark allowed).
      motor_units: prismatic joints in mm, revolute in degrees (else SI).

    Raises:
      ValueError: the file has no states, a column twice, a joint missing, a line
        with more or fewer cells than the header, a cell that is not a number, or
        (motor units) values that look like SI; the message names file and line.
    """
    import csv

    with open(path, newline="", encoding="utf-8-sig") as f:
        rows = list(csv.reader(f))
    while rows and not rows[-1]:  # trailing blank lines
        rows.pop()
    if not rows:
        raise ValueError(f"{path}: empty file")
    header = [h.strip() for h in rows[0]]
    twice = sorted({h for h in header if header.count(h) > 1})
    if twice:
        raise ValueError(f"{path}: line 1: column(s) {twice} appear more than once")
    missing = [n for n in robot.joint_names if n not in header]
    if missing:
        raise ValueError(f"{path}: header lacks joint columns {missing[:4]}...")
    if len(rows) == 1:
        raise ValueError(f"{path}: no states (a header and no rows): nothing to check")
    col = [header.index(n) for n in robot.joint_names]
    values = np.empty((len(rows) - 1, robot.n_joints))
    for r, row in enumerate(rows[1:], start=2):
        if len(row) != len(header):
            raise ValueError(
                f"{path}: line {r}: {len(row)} cells where the header has {len(header)}"
            )
        try:
            values[r - 2] = [float(row[c]) for c in col]
        except ValueError as err:
            raise ValueError(f"{path}: line {r}: not a number in every joint column") from err
    if motor_units:
        prismatic = robot.is_prismatic.reshape(-1)
        lin, ang = MOTOR_UNITS_SI_LOOKALIKE
        if np.all(np.abs(values[:, prismatic]) <= lin) and np.all(
            np.abs(values[:, ~prismatic]) <= ang
        ):
            raise ValueError(
                f"{path}: --motor-units, but every value looks like SI (lifts within "
                f"{lin:g} mm, angles within {ang:.4g} degrees): a metres-and-radians file "
                f"read as mm and degrees; drop --motor-units for SI files"
            )
        values = np.where(prismatic, values / 1000, np.radians(values))
    return values


def cmd_check(args) -> int:
    from ..checking.paths import check_path
    from ..learning.cascade import DLGJK

    robot = robot_from_args(args)
    q = read_path_csv(robot, args.path, motor_units=args.motor_units)
    from ..learning.model_file import model_path

    shipped = robot.dh is not None and all(model_path(robot, p).is_file() for p in robot.pairs)
    checker = DLGJK.pretrained(robot) if shipped and not args.exact else None
    if not shipped and not args.exact and not args.json:
        print(
            f"(robot {robot.name!r} has no shipped certified DLNet models: "
            "exact GJK on every state)"
        )
    res = check_path(
        robot,
        q,
        checker=checker,
        segments=args.segments,
        on_invalid=args.on_invalid,
        progress=not args.no_progress,
    )
    out = {
        "path": args.path,
        "states": len(q),
        "colliding_states": int(res.collision.sum()),
        "first_collision": res.first_collision,
        "gjk_calls": {"-".join(p): int(c) for p, c in zip(robot.pairs, res.gjk_calls, strict=True)},
        "collision": res.collision.astype(int).tolist(),
        "certified": res.certified,
        "checker": "dlgjk" if checker is not None else "exact",
    }
    if args.segments:
        out["uncertified_segments"] = res.uncertified
        out["segments_certified"] = int(res.segment_certified.sum())
    if args.json:
        print(json.dumps(out))
    else:
        print(
            f"{args.path}: {out['states']} states, {out['colliding_states']} colliding "
            f"(first at {out['first_collision']}); GJK calls {out['gjk_calls']}"
        )
        if args.segments:
            print(
                f"  segments certified free: {out['segments_certified']} of {len(q) - 1}; "
                f"uncertified: {res.uncertified[:10]}"
            )
    free = out["colliding_states"] == 0 and (not args.segments or not res.uncertified)
    return 0 if free else 3
