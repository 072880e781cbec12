"""`dlgjk demo`: the main job, four_arm's 800-state working path checked by global GJK
and by DLGJK, with the GJK calls the first level saves and both times."""

from __future__ import annotations

import json
import time

import numpy as np

from ..checking.exact import exact_check
from ..checking.paths import demo_path, has_demo_path
from ..learning.cascade import DLGJK
from .options import refuse_urdf_robot, robot_from_args


def add_parser(sub, parents) -> None:
    """`dlgjk demo` and its flags (`parents()`: fresh parent parsers)."""
    p = sub.add_parser("demo", parents=parents(), help="check a planned 800-state path of four_arm")
    p.set_defaults(func=run)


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


def run(args) -> int:
    """The main job: an 800-state working path checked by global GJK and by DLGJK,
    for LF-RF alone and for the whole robot (paper section 5.3, Fig. 18)."""

    refusal = (
        f"the demo's working path is four_arm's; for --robot {args.robot} check a path "
        f"of your own: dlgjk check PATH.csv --robot {args.robot}"
    )
    refuse_urdf_robot(args, refusal)  # before a long load
    robot = robot_from_args(args)
    if not has_demo_path(robot):
        raise ValueError(refusal)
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
