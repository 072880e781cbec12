"""`dlgjk bench paper`: the paper's experiments (section 5, Tables 3 to 8, Fig. 18)
measured in one run per arm pair, with baselines beside them on the same states."""

from __future__ import annotations

import dataclasses
import functools
import time
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from ..checking.colliders import sphere_bounds
from ..checking.exact import bucket_sizes, check_state, exact_check, free_tolerance
from ..checking.paths import demo_path
from ..learning.cascade import DLGJK, first_level_logit
from ..learning.dataset import dataset_path, load_dataset
from ..learning.grids import dl_train_grid, nearest_grid_index
from ..learning.model_file import load_model, model_path
from ..learning.reduction import pair_joints, reduced_coordinates
from ..robots.types import Robot
from .coal_peer import coal_seconds_per_state, coal_shapes
from .dlnet import grid_inference, grid_inputs
from .result import BenchResult
from .timing import best_of, latency_us


def _lookup_table(model, dataset):
    """Certified label table of the DL-Train grid: free iff the stored distance (less its
    error bound) exceeds the model's margin delta, so that a configuration rounded to its
    nearest grid point is free too (the argument of `threshold.py`)."""
    return dataset.free(margin=model.metadata["margin_m"]).reshape(-1)


def _lookup_at_risk(grid, table, reduced: np.ndarray) -> np.ndarray:
    """(N,) bool: nearest grid state of each (N, 3) reduced configuration not free."""
    lower = np.array([a.lower for a in grid.axes])
    step = np.array([a.step for a in grid.axes])
    top = np.array([a.count - 1 for a in grid.axes], float)
    idx = nearest_grid_index(np.asarray(reduced, np.float64), lower, step, top).astype(np.int64)
    return ~table[np.ravel_multi_index(tuple(idx.T), grid.shape)]


@dataclasses.dataclass(frozen=True)
class PaperResult(BenchResult):
    """`bench_paper`'s figures: per arm pair the paper's Tables 3-8 and the baselines, and Fig.
    18's GJK calls (`fig18`, with `plot` where drawn)."""

    robot: str
    device: str
    n_devices: int
    pairs: dict[str, Any]
    fig18: dict[str, Any]

    def text(self) -> str:
        return _text(self.to_json())


def bench_paper(
    robot: Robot,
    *,
    pairs=None,
    states: int | None = None,
    data_dir=None,
    chunk: int = 1 << 20,
    coal_states: int = 2000,
    single_states: int = 300,
    seed: int = 0,
    progress: bool = True,
) -> PaperResult:
    """The paper's experiments (section 5), measured in one run per arm pair.

    For each pair, on the DL-Train grid (all 13,162,421 states of `four_arm`, or a
    uniform sample of `states` of them), side by side on the same states:
      - Tables 3/4: T_DL and T_GJK, seconds per state: DLNet over the whole grid
        (batched, `dlnet.evaluate`) and `exact_check` for the pair (batched), and the
        latency of one jitted call for a single state (first level; `check_state`).
      - Tables 5-8: T1 = T_DL, T2 = T_DL + T_GJK, P (the states sent to GJK), the
        expectation E(T) = T1 (1 - P) + T2 P (paper Table 6) and its reduction
        against T_GJK; the measured time of `DLGJK.check` over the same states, the
        measured speed-up over global GJK (`exact_check`) and the expected one
        1 / (P + T_DL / T_GJK).
      - Baselines: GJK on every collider pair without broadphase (`check_state`
        vmapped, on the first chunk), a bounding-sphere first level in front of
        `exact_check`, a certified lookup table of the grid's labels as the first
        level (needs the pair's dataset in `data_dir`), and coal as the exact second
        level (per-state time from `coal_states` at-risk states).
    Verdicts of every two-level variant are compared with `exact_check`'s.
    """
    rng = np.random.default_rng(seed)
    pairs = list(robot.select_pairs(pairs))
    shapes = coal_shapes(robot)
    out: dict[str, Any] = {
        "robot": robot.name,
        "device": str(jax.devices()[0]),
        "n_devices": jax.device_count(),
        "pairs": {},
    }
    for pair in pairs:
        out["pairs"]["-".join(pair)] = _paper_pair(
            robot, pair, rng, states=states, data_dir=data_dir, chunk=chunk,
            coal_states=coal_states, single_states=single_states, shapes=shapes,
            progress=progress,
        )  # fmt: skip
    out["fig18"] = _fig18(robot)
    return PaperResult.from_figures(out)


def _paper_pair(robot, pair, rng, *, states, data_dir, chunk, coal_states, single_states,
                shapes, progress) -> dict:  # fmt: skip
    """One arm pair of `bench_paper`: set-up, the timed loop, then the row of figures."""

    model = load_model(model_path(robot, pair), robot, pair)
    checker = DLGJK(robot, [model], pairs=[pair])
    grid = dl_train_grid(robot, pair)
    table = None
    if data_dir is not None:
        path = dataset_path(data_dir, robot, pair)
        if path.exists():
            table = _lookup_table(model, load_dataset(path, robot))

    # Table 3 (DLNet): inference over the whole grid, batched.
    t_dl_grid, logits = grid_inference(model, grid_inputs(model, grid))
    p_grid = float(np.mean(~(logits > model.logit_k)))
    del logits

    flat = (
        np.arange(grid.size)
        if not states
        else np.sort(rng.choice(grid.size, min(states, grid.size), replace=False))
    )
    loop = _paper_loop(robot, pair, grid, flat, checker, table, rng, chunk=chunk,
                       coal_states=coal_states, progress=progress)  # fmt: skip
    row = _paper_row(robot, pair, model, grid, loop, rng, t_dl_grid=t_dl_grid, p_grid=p_grid,
                     sample=bool(states), single_states=single_states)  # fmt: skip
    if table is not None:
        t, calls, mismatch, n = loop["t"], loop["calls"], loop["mismatch"], loop["n"]
        row["baselines"]["lookup_first_level"] = {
            "seconds": t["lookup"],
            "p": calls["lookup"] / n,
            "speedup": t["global"] / t["lookup"],
            "verdict_mismatches": mismatch["lookup"],
            "table_bytes": int(table.size),
        }
    if shapes is not None:
        risky_q = np.array(loop["risky_sample"][:coal_states])
        uniform_q = grid.configurations(robot, rng.choice(grid.size, coal_states), np.float32)
        t_coal_risky = coal_seconds_per_state(robot, pair, risky_q, shapes)
        row["baselines"]["coal_second_level"] = {
            "states": len(risky_q),
            "s_per_at_risk_state": t_coal_risky,
            "s_per_state": coal_seconds_per_state(robot, pair, uniform_q, shapes),
            "dlgjk_coal_s_per_state": row["t_dl_batched_s"] + row["p"] * t_coal_risky,
            "dlgjk_gjk_s_per_state": loop["t"]["dlgjk"] / loop["n"],
        }
    return row


def _paper_loop(robot, pair, grid, flat, checker, table, rng, *, chunk, coal_states, progress):
    """The timed loop of `bench_paper` over the pair's states `flat`, in chunks: global
    GJK, DLGJK and the baseline first levels on the same states.

    Returns:
      dict: `t` seconds, `calls` GJK states and `mismatch` verdicts differing from
      global GJK per variant; `n` states, `colliding`, `no_broadphase_states`, and
      `risky_sample` (at-risk states for the coal baseline).
    """
    from tqdm.auto import tqdm

    sphere_kernel = jax.jit(
        jax.vmap(
            lambda q, p=(pair,): jnp.any(~(sphere_bounds(robot, p, q)[1] > free_tolerance(q.dtype)))
        )
    )
    # Compile every kernel the timed loop can meet, outside the timers.
    warm = grid.configurations(robot, flat[:chunk], np.float32)
    for size in bucket_sizes():
        exact_check(robot, warm[:size], pairs=[pair])
    checker.at_risk(warm)
    jax.block_until_ready(sphere_kernel(jnp.asarray(warm)))
    t = dict.fromkeys(("global", "dlgjk", "sphere", "lookup", "no_broadphase"), 0.0)
    calls = dict.fromkeys(("dlgjk", "sphere", "lookup"), 0)
    mismatch = dict.fromkeys(("dlgjk", "sphere", "lookup"), 0)
    out = {"t": t, "calls": calls, "mismatch": mismatch, "n": len(flat), "colliding": 0,
           "no_broadphase_states": 0, "risky_sample": []}  # fmt: skip
    chunks = range(0, len(flat), chunk)
    name = "-".join(pair)
    for start in tqdm(chunks, desc=f"bench paper {name}", disable=not progress, unit="chunk"):
        q = grid.configurations(robot, flat[start : start + chunk], np.float32)
        padded = np.concatenate([q, np.repeat(q[:1], len(warm) - len(q), 0)])
        t0 = time.perf_counter()
        ref = exact_check(robot, q, pairs=[pair])
        t["global"] += time.perf_counter() - t0
        out["colliding"] += int(ref.collision.sum())
        t0 = time.perf_counter()
        two = checker.check(q)
        t["dlgjk"] += time.perf_counter() - t0
        calls["dlgjk"] += int(two.gjk_calls[0])
        mismatch["dlgjk"] += int(np.sum(two.collision != ref.collision))
        risky = np.flatnonzero(two.at_risk[:, 0])
        if len(out["risky_sample"]) < coal_states:
            out["risky_sample"].extend(
                q[rng.choice(risky, min(len(risky), coal_states), replace=False)]
            )
        for key in ("sphere", "lookup") if table is not None else ("sphere",):
            t0 = time.perf_counter()  # a baseline first level, then exact_check
            if key == "sphere":
                flag = np.asarray(sphere_kernel(jnp.asarray(padded)))[: len(q)]
            else:
                flag = _lookup_at_risk(grid, table, reduced_coordinates(robot, pair, q))
            verdict = np.zeros(len(q), bool)
            if flag.any():
                verdict[flag] = exact_check(robot, q[flag], pairs=[pair]).collision
            t[key] += time.perf_counter() - t0
            calls[key] += int(flag.sum())
            mismatch[key] += int(np.sum(verdict != ref.collision))
        if start == 0:  # the paper's global GJK: every collider pair, no broadphase
            t["no_broadphase"], out["no_broadphase_states"] = _no_broadphase(robot, pair, q)
    return out


def _no_broadphase(robot, pair, q: np.ndarray) -> tuple[float, int]:
    """(seconds, states): the paper's global GJK, every collider pair of `pair` without
    the broadphase (`check_state`), on up to 65,536 of the states `q`."""

    nb = jax.jit(jax.vmap(lambda s, p=(pair,): check_state(robot, s, pairs=p).collision))
    part = jnp.asarray(q[: min(len(q), 65536)])
    jax.block_until_ready(nb(part))
    return best_of(lambda: nb(part), 1), int(part.shape[0])


def _paper_row(robot, pair, model, grid, loop, rng, *, t_dl_grid, p_grid, sample,
               single_states) -> dict:  # fmt: skip
    """Tables 3 to 8 of one pair from the timed loop, plus single-state latencies."""

    t, calls, mismatch, n = loop["t"], loop["calls"], loop["mismatch"], loop["n"]
    t_dl = t_dl_grid / grid.size
    t_gjk = t["global"] / n
    p = calls["dlgjk"] / n
    expected_t = t_dl * (1 - p) + (t_dl + t_gjk) * p  # paper Eq. (13)
    expected_speedup = 1 / (p + t_dl / t_gjk)
    measured_speedup = t["global"] / t["dlgjk"]

    # Table 4, single states: one jitted call per state (dispatch included).
    single_q = grid.configurations(robot, rng.choice(grid.size, single_states), np.float32)
    first_one = jax.jit(functools.partial(first_level_logit, model, pair_joints(robot, pair)))
    exact_one = jax.jit(lambda s, p=(pair,): check_state(robot, s, pairs=p).collision)
    nb_states = loop["no_broadphase_states"]
    return {
        "states": n,
        "grid_states": grid.size,
        "sample": sample,
        "t_dl_batched_s": t_dl,
        "t_dl_grid_s": t_dl_grid,
        "t_gjk_batched_s": t_gjk,
        "t_dl_single_us": latency_us(first_one, single_q),
        "t_gjk_single_us": latency_us(exact_one, single_q),
        "t1_s": t_dl,
        "t2_s": t_dl + t_gjk,
        "p": p,
        "p_grid": p_grid,
        "p_unsafe": model.metadata["threshold"]["p_unsafe"],
        "colliding_fraction": loop["colliding"] / n,
        "expected_t_s": expected_t,
        "expected_reduction": 1 - expected_t / t_gjk,
        "global_gjk_s": t["global"],
        "dlgjk_s": t["dlgjk"],
        "measured_reduction": 1 - t["dlgjk"] / t["global"],
        "expected_speedup": expected_speedup,
        "measured_speedup": measured_speedup,
        "speedup_ratio": measured_speedup / expected_speedup,
        "gjk_calls": calls["dlgjk"],
        "verdict_mismatches": mismatch["dlgjk"],
        "baselines": {
            "no_broadphase_gjk": {
                "states": nb_states,
                "s_per_state": t["no_broadphase"] / max(nb_states, 1),
            },
            "sphere_first_level": {
                "seconds": t["sphere"],
                "p": calls["sphere"] / n,
                "speedup": t["global"] / t["sphere"],
                "verdict_mismatches": mismatch["sphere"],
            },
        },
    }


def _fig18(robot) -> dict:
    """Fig. 18: GJK calls on the demo's 800-state path, LF-RF and the whole robot."""

    path = demo_path(robot).astype(np.float32)
    two = DLGJK.pretrained(robot).check(path)
    front = robot.pair_index(("LF", "RF")) if ("LF", "RF") in robot.pairs else 0
    return {
        "states": len(path),
        "lf_rf": {"global": len(path), "dlgjk": int(two.gjk_calls[front])},
        "four_arm": {"global": len(path) * len(robot.pairs), "dlgjk": int(two.gjk_calls.sum())},
        "at_risk": two.at_risk.astype(int).tolist(),
    }


def _text(res: dict) -> str:
    """Paper-style tables of `bench_paper`'s result."""
    lines = [
        f"dlgjk bench paper -- robot {res['robot']}, {res['device']} x{res['n_devices']}",
        "",
        "Tables 3/4: single-check time of DLNet and GJK (global GJK = exact_check)",
        f"  {'pair':<6} {'states':>11} {'T_DL batched':>13} {'T_GJK batched':>14} "
        f"{'T_DL 1 state':>13} {'T_GJK 1 state':>14}",
    ]
    for name, r in res["pairs"].items():
        lines.append(
            f"  {name:<6} {r['states']:>11,} {r['t_dl_batched_s'] * 1e9:>10.1f} ns "
            f"{r['t_gjk_batched_s'] * 1e6:>11.2f} us {r['t_dl_single_us']:>10.0f} us "
            f"{r['t_gjk_single_us']:>11.0f} us"
        )
    lines += _expectation_lines(res) + _baseline_lines(res)
    f = res["fig18"]
    lines += [
        "",
        f"Fig. 18: GJK calls on the {f['states']}-state demo path (dlgjk demo)",
        f"  LF-RF     global GJK {f['lf_rf']['global']:>5}   DLGJK {f['lf_rf']['dlgjk']:>5}"
        "   (paper: 800 -> 156)",
        f"  four-arm  global GJK {f['four_arm']['global']:>5}   DLGJK {f['four_arm']['dlgjk']:>5}"
        "   (paper: 2400 -> 496)",
    ]
    return "\n".join(lines)


def _expectation_lines(res: dict) -> list[str]:
    """Tables 5-8 of `_text`: E(T) and the measured DLGJK time."""
    lines: list[str] = []
    lines += [
        "",
        "Tables 5-8: time expectation E(T) = T1 (1 - P) + T2 P and measured DLGJK time",
        f"  {'pair':<6} {'P':>7} {'T1':>9} {'T2':>9} {'E(T)':>9} {'E red.':>7} "
        f"{'global':>8} {'DLGJK':>8} {'meas. red.':>10} {'speed-up exp/meas':>18} {'ratio':>6}",
    ]
    for name, r in res["pairs"].items():
        lines.append(
            f"  {name:<6} {r['p']:>7.2%} {r['t1_s'] * 1e6:>6.3f} us {r['t2_s'] * 1e6:>6.2f} us "
            f"{r['expected_t_s'] * 1e6:>6.2f} us {r['expected_reduction']:>7.1%} "
            f"{r['global_gjk_s']:>6.1f} s {r['dlgjk_s']:>6.1f} s {r['measured_reduction']:>10.1%} "
            f"{r['expected_speedup']:>8.2f}x /{r['measured_speedup']:>6.2f}x "
            f"{r['speedup_ratio']:>6.2f}"
        )
    lines.append(
        "  (paper: P = 2.3 / 3.5 / 3.4 %, E(T) reduced by 97.7 %; here P cannot fall below "
        "P_unsafe, the at-risk share of the workspace: "
        + ", ".join(f"{n} {r['p_unsafe']:.1%}" for n, r in res["pairs"].items())
        + "; bound: measured speed-up >= 0.8 x expected)"
    )
    return lines


def _baseline_lines(res: dict) -> list[str]:
    """The baselines of `_text` on the same states."""
    lines: list[str] = []
    lines += [
        "",
        "Baselines on the same states (time over all states, speed-up vs global GJK)",
        f"  {'pair':<6} {'first level':<26} {'P':>7} {'time':>8} {'speed-up':>9} {'verdicts':>9}",
    ]
    for name, r in res["pairs"].items():
        b = r["baselines"]
        rows = [
            ("DLNet (DLGJK)", r["p"], r["dlgjk_s"], r["measured_speedup"], r["verdict_mismatches"])
        ]
        s = b["sphere_first_level"]
        rows.append(
            ("spheres + capsules", s["p"], s["seconds"], s["speedup"], s["verdict_mismatches"])
        )
        if "lookup_first_level" in b:
            lk = b["lookup_first_level"]
            rows.append(
                (
                    f"lookup table ({lk['table_bytes'] / 1e6:.0f} MB)",
                    lk["p"],
                    lk["seconds"],
                    lk["speedup"],
                    lk["verdict_mismatches"],
                )
            )
        for label, p, sec, sp, mm in rows:
            lines.append(
                f"  {name:<6} {label:<26} {p:>7.2%} {sec:>6.1f} s {sp:>8.2f}x "
                f"{'equal' if mm == 0 else f'{mm} DIFFER':>9}"
            )
        nb = b["no_broadphase_gjk"]
        lines.append(
            f"  {name:<6} GJK on every collider pair, no broadphase: "
            f"{nb['s_per_state'] * 1e6:.2f} us/state ({nb['states']:,} states) vs "
            f"exact_check {r['t_gjk_batched_s'] * 1e6:.2f} us/state"
        )
        if "coal_second_level" in b:
            c = b["coal_second_level"]
            lines.append(
                f"  {name:<6} coal as second level: {c['s_per_at_risk_state'] * 1e6:.1f} us per "
                f"at-risk state ({c['states']:,} sampled), {c['s_per_state'] * 1e6:.1f} us per "
                f"grid state; DLNet + coal {c['dlgjk_coal_s_per_state'] * 1e6:.2f} us/state vs "
                f"DLNet + exact_check {c['dlgjk_gjk_s_per_state'] * 1e6:.2f} us/state"
            )
    return lines
