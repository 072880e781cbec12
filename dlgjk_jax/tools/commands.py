"""The `dlgjk` commands: one function per command, each taking the parsed arguments
(`cli.build_parser`) and returning the exit code."""

from __future__ import annotations

import json
import pathlib
import shlex
import time

import numpy as np

from .robot_options import pairs_arg, robot_from_args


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
    from ..checking.paths import demo_path, has_demo_path
    from ..learning.cascade import DLGJK

    robot = robot_from_args(args)
    if not has_demo_path(robot):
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
        calls = int(two.gjk_calls[idx].sum())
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
    """List a robot's collision links (URDF: every one, with chain, joint and arm; and
    without `--arms`, arms suggested from the kinematic tree)."""
    from ..robots.link_survey import suggest_arms, survey_links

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
        suggestion = None if arms else suggest_arms(path)
    else:
        robot = robot_from_args(args)
        rows = [_collider_row(robot, c) for c in robot.colliders]
        path, suggestion = robot.source, None
    if args.json:
        out = {"robot": str(path), "links": rows}
        if suggestion is not None:
            out["suggested_arms"] = suggestion.option()
        print(json.dumps(out, indent=2))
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
    if suggestion is not None:
        print(_arms_hint(args.robot, suggestion))
    return 0


def _arms_hint(robot: str, suggestion) -> str:
    """`dlgjk robot`'s line for a URDF given without `--arms`."""
    head = "  no --arms: no link is in an arm, so no pair would be checked."
    if suggestion.branch is None:
        return f"{head} The tree does not branch into moving subtrees: give --arms NAME=PATTERN,..."
    return (
        f"{head} The tree branches at {suggestion.branch!r} into "
        f"{', '.join(suggestion.roots)}; try: dlgjk robot {shlex.quote(str(robot))} "
        f"--arms {shlex.quote(suggestion.option())}"
    )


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

    _init_distributed(args)
    robot = robot_from_args(args)
    pairs = pairs_arg(robot, args.pair)
    if not robot.has_motor_grid:  # URDF robot: uniform samples, not a motor grid
        from ..learning.sampled import build_sampled_dataset

        if _process_count() > 1:
            raise ValueError(
                f"robot {robot.name!r} has no motor grid: its sampled dataset is built by "
                "one process (drop --distributed)"
            )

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
        if _process_index() != 0:  # under jax.distributed process 0 reports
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


def _init_distributed(args) -> None:
    """`--distributed`, `--coordinator`, `--num-processes`, `--process-id`: join a
    `jax.distributed` job (before any JAX computation); what is not given is detected
    from the cluster's environment (Slurm, Open MPI, ...)."""
    explicit = {
        "coordinator_address": args.coordinator,
        "num_processes": args.num_processes,
        "process_id": args.process_id,
    }
    if not args.distributed and all(v is None for v in explicit.values()):
        return
    if None not in (args.num_processes, args.process_id) and args.process_id >= args.num_processes:
        raise ValueError(
            f"--process-id {args.process_id} must be below --num-processes {args.num_processes}"
        )
    import jax

    jax.distributed.initialize(**{k: v for k, v in explicit.items() if v is not None})


def _process_index() -> int:
    import jax

    return jax.process_index()


def _process_count() -> int:
    import jax

    return jax.process_count()
