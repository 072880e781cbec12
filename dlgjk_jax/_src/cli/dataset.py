"""`dlgjk dataset`: every DL-Train grid state of an arm pair labelled by exact GJK (or, for
URDF robots, a sample), in chunks that survive interruption, on one process or a
`jax.distributed` job."""

from __future__ import annotations

import json

from ..learning.dataset import build_dataset, load_dataset
from ..learning.sampled import build_sampled_dataset
from ..tools.plotting import plot_collision_maps
from .arg_types import non_negative, positive
from .options import pairs_arg, robot_from_args


def add_parser(sub, parents) -> None:
    """`dlgjk dataset` and its flags (`parents()`: fresh parent parsers)."""
    data = sub.add_parser(
        "dataset", parents=parents(), help="label every grid state of an arm pair (or a sample)"
    )
    data.add_argument("--pair", help="arm pair, e.g. LF-RF, or 'all' (default: the first)")
    data.add_argument("--out", default="datasets", help="output folder")
    data.add_argument("--space-col", action="store_true", help="the full four-joint grid")
    data.add_argument("--chunk-size", type=positive, default=65536, help="states per chunk")
    data.add_argument("--dtype", choices=["float32", "float16"], default="float32")
    data.add_argument(
        "--check-samples",
        type=non_negative,
        default=100_000,
        help="Space-Col states on which the DL-Train reduction is verified",
    )
    data.add_argument("--restart", action="store_true", help="discard a partial run")
    data.add_argument("--plot", action="store_true", help="write collision maps (PNG)")
    data.add_argument(
        "--distributed",
        action="store_true",
        help="share the chunks among the processes of a jax.distributed job: call "
        "jax.distributed.initialize() (Slurm, Open MPI... detected; see docs/distributed.md)",
    )
    data.add_argument(
        "--coordinator", metavar="HOST:PORT", help="process 0's address (implies --distributed)"
    )
    data.add_argument(
        "--num-processes", type=positive, help="processes of the job (implies --distributed)"
    )
    data.add_argument(
        "--process-id",
        type=non_negative,
        help="this process's index, 0 to N-1 (implies --distributed)",
    )
    data.add_argument("--samples", type=positive, default=1_000_000, help="URDF: sampled states")
    data.add_argument("--seed", type=int, default=0, help="URDF: sampling seed")
    data.set_defaults(func=run)


def run(args) -> int:
    """Build the datasets of the asked pairs; print what was built (text or JSON)."""

    _init_distributed(args)
    robot = robot_from_args(args)
    pairs = pairs_arg(robot, args.pair)
    if not robot.has_motor_grid:  # URDF robot: uniform samples, not a motor grid
        return _sampled(robot, pairs, args)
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
        if _process_index() == 0:  # under jax.distributed process 0 reports
            summaries.append(_summary(robot, path, args))
    if args.json:
        print(json.dumps(summaries, indent=2))
    return 0


def _sampled(robot, pairs, args) -> int:
    """The sampled datasets of a robot without a motor grid (one process)."""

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


def _summary(robot, path, args) -> dict:
    """One built grid dataset's figures (and its collision maps with `--plot`), printed
    as text unless `--json`."""

    ds = load_dataset(path, robot)
    meta = ds.metadata
    keys = ("pair", "states", "wall_time_s", "states_per_s", "devices", "collision_fraction")
    summary = {"path": str(path), "kind": ds.grid.kind, "shape": list(ds.grid.shape)}
    summary.update({k: meta[k] for k in keys}, reduction_check=meta["reduction_check"])
    if args.plot and ds.grid.kind == "dl-train":
        png = path.with_suffix(".png")
        plot_collision_maps(ds, path=png)
        summary["plot"] = str(png)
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
    return summary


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

    try:
        jax.distributed.initialize(**{k: v for k, v in explicit.items() if v is not None})
    except (RuntimeError, ValueError) as err:  # a bad address, a missing count, too late
        first = (str(err).strip().splitlines() or [type(err).__name__])[0]
        raise ValueError(
            f"--distributed/--coordinator: cannot join the jax.distributed job: {first}"
        ) from err


def _process_index() -> int:
    import jax

    return jax.process_index()


def _process_count() -> int:
    import jax

    return jax.process_count()
