"""What `dlgjk train` and `dlgjk verify` share: the dataset of a pair (built when missing),
and a model's report, as a dict for `--json` and as text."""

from __future__ import annotations

from ..learning.dataset import build_dataset, dataset_path, load_dataset


def dataset_for(robot, pair, args):
    """The DL-Train dataset of `pair` in `--data`, built first when the folder lacks it."""

    path = dataset_path(args.data, robot, pair)
    if not path.exists():
        print(f"{path} not found: building it (dlgjk dataset --pair {'-'.join(pair)})")
        build_dataset(robot, pair, args.data, progress=not args.no_progress)
    return load_dataset(path, robot)


def model_report(path, model, check) -> dict:
    """A model's figures for `--json`: its file, pair, mode, margin (m), threshold fields
    (K_min, K, P, P_unsafe, the rounding slack) and `verify_model`'s report `check`."""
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


def format_model(r: dict) -> str:
    """`model_report`'s figures as text (margin in mm, rates in %)."""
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
