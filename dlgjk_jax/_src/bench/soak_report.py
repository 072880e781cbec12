"""The text and the plot of a `soak.soak_guard` result (`dlgjk bench guard --soak`)."""

from __future__ import annotations

import os
from typing import TYPE_CHECKING

import numpy as np

from ..files import atomic_path
from ..tools.plotting import pyplot

if TYPE_CHECKING:  # the record renders itself with `text` below: no import at run time
    from .soak_result import SoakResult

RSS_BOUND_MB = 10.0
"""Bound on resident memory growth after the warm-up (MB, 10^6 bytes): the soak checks
it (`soak.soak_guard`), the plot draws it."""


def text(res: dict) -> str:
    """Human-readable lines of `soak_guard`'s figures."""
    lat = res["latency"]
    lines = [
        f"dlgjk bench guard --soak {res['seconds']:g} -- robot {res['robot']}, "
        f"{res['rate_hz']:g} Hz ({res['period_ms']:g} ms period, absolute deadlines), "
        f"after {res['warmup_s']:g} s warm-up",
        f"  scheduling: {res['scheduling']}; waits by {res['wait']}; gc frozen after "
        f"warm-up: {'yes' if res['gc_frozen'] else 'no'}",
        "  environment: "
        + (", ".join(f"{k}={v}" for k, v in res["environment"].items() if v) or "default"),
        f"  commands sent {res['commands_sent']:,} in {res['wall_s']:.1f} s "
        f"({res['achieved_hz']:.2f} Hz); allowed {res['allowed_fraction']:.1%}; exact "
        f"fallback {res['exact_fallback_fraction']:.1%}",
        f"  {'latency (us)':<30} {'p50':>8} {'p99':>8} {'p99.9':>8} {'max':>8}",
    ]
    for label, r in (
        ("all commands", lat),
        ("first level only", res["latency_first_level_only"]),
        ("exact fallback", res["latency_exact_fallback"]),
    ):
        lines.append(
            f"  {label:<30} {r['p50_us']:>8.0f} {r['p99_us']:>8.0f} {r['p999_us']:>8.0f} "
            f"{r['max_us']:>8.0f}"
        )
    lines += _window_lines(res)
    lines.append(
        f"  RSS {res['rss_start_mb']:.1f} MB after warm-up -> {res['rss_end_mb']:.1f} MB at "
        f"the end (largest growth {res['rss_max_growth_mb']:+.2f} MB); gc passes "
        f"{res['gc_passes']}, {res['gc_seconds'] * 1e3:.1f} ms, longest "
        f"{res['gc_longest_us']:.0f} us"
    )
    lines.append(
        f"  host steal {res['host_steal_s']:.2f} s (all CPUs); loop thread: "
        f"{res['involuntary_switches']} involuntary context switches, page faults "
        f"{res['minor_page_faults']} minor, {res['major_page_faults']} major"
    )
    lines += _miss_lines(res)
    lines.append(
        f"  verdicts: 1 command in {res['verdict_every']}, {res['verdicts_checked']:,} "
        f"checked by exact_check ({res['verdicts_colliding']:,} colliding, "
        f"{res['verdicts_near_contact']:,} free within 5 mm); false alarms "
        f"{res['false_alarms']}"
    )
    for name, b in res["bounds"].items():
        value = f"{b['value']:+.2f}" if isinstance(b["value"], float) else f"{b['value']}"
        lines.append(f"  {'PASS' if b['pass'] else 'FAIL'}  {name} = {value} (bound {b['bound']})")
    if res.get("plot") is not None:
        lines.append(f"  plot: {res['plot']}")
    return "\n".join(lines)


def _window_lines(res: dict) -> list[str]:
    """The start-lateness row and the per-window table of a soak's text."""
    lines = []
    s = res["start_lateness_us"]
    lines.append(
        f"  {'start lateness (wake-up)':<30} {s['p50_us']:>8.0f} {s['p99_us']:>8.0f} "
        f"{'':>8} {s['max_us']:>8.0f}"
    )
    lines.append(
        f"  {'window (s)':<16} {'commands':>8} {'missed':>7} {'p50':>7} {'p99':>7} "
        f"{'p99.9':>7} {'max':>7} {'RSS MB':>8}"
    )
    for w in res["windows"]:
        lines.append(
            f"  {w['from_s']:>6.0f} - {w['to_s']:<7.0f} {w['commands']:>8,} {w['missed']:>7} "
            f"{w['p50_us']:>7.0f} {w['p99_us']:>7.0f} {w['p999_us']:>7.0f} {w['max_us']:>7.0f} "
            f"{w['rss_mb']:>8.1f}"
        )
    return lines


def _miss_lines(res: dict) -> list[str]:
    """What the missed deadlines had in common, and the ten worst, for a soak's text."""
    lines: list[str] = []
    if res["misses"]:
        lines.append(
            f"  missed deadlines: {res['missed_late_start']} started late (lateness > "
            f"latency), {res['missed_long_call']} ran long; {res['missed_with_host_steal']} "
            "with host steal during them; the worst:"
        )
        lines.append(
            f"    {'t (s)':>8} {'latency us':>10} {'late us':>8} {'fallback':>8} "
            f"{'steal ticks':>11} {'invol. sw':>9} {'faults':>6}"
        )
        worst = sorted(res["misses"], key=lambda m: -(m["latency_us"] + m["late_us"]))
        for m in worst[:10]:
            lines.append(
                f"    {m['t_s']:>8.2f} {m['latency_us']:>10.0f} {m['late_us']:>8.0f} "
                f"{'yes' if m['exact_fallback'] else 'no':>8} {m['host_steal_ticks']:>11} "
                f"{m['involuntary_switches']:>9} {m['page_faults']:>6}"
            )
    return lines


def plot_soak(res: SoakResult, out_dir) -> "os.PathLike":
    """Latency of every command over the run (log scale, the exact-fallback commands
    marked, the deadline drawn, each missed deadline at its decision time since its
    release) and RSS growth over the run; written to
    `out_dir/guard_soak_latency.png`.

    Args:
      res: `soak_guard`'s result (with its `"series"`).
      out_dir: folder (created).

    Returns:
      The PNG path.
    """
    import pathlib

    plt = pyplot(to_file=True)

    s = res.series
    period = res.period_ms / 1e3
    lat = np.asarray(s["latency_s"]) * 1e3
    t = np.arange(len(lat)) * period
    risky = np.asarray(s["exact_fallback"], bool)
    fig, (ax, bx) = plt.subplots(
        2, 1, figsize=(10, 6), sharex=True, layout="constrained", height_ratios=(3, 1)
    )
    ax.scatter(t[~risky], lat[~risky], s=1, color="0.55", label="first level only")
    ax.scatter(t[risky], lat[risky], s=1, color="k", label="exact fallback")
    deadline = f"{res.period_ms:g} ms deadline"
    miss = (np.asarray(s["late_s"]) * 1e3 + lat) > res.period_ms
    ax.scatter(
        t[miss],
        (np.asarray(s["late_s"]) * 1e3 + lat)[miss],
        s=3,
        marker="x",
        color="r",
        label="missed: decision time after release",
    )
    ax.axhline(res.period_ms, color="r", ls="--", lw=1, label=deadline)
    ax.set_yscale("log")
    ax.set_ylabel("Guard.allow latency (ms)")  # misses: time since release
    ax.set_title(
        f"{res.robot}: {res.commands_sent:,} commands at {res.rate_hz:g} Hz, "
        f"{res.missed_deadlines} missed; {res.scheduling}"
    )
    ax.legend(loc="upper right", markerscale=6)
    rss = (np.asarray(s["rss_bytes"]) - s["rss_bytes"][0]) / 1e6
    bx.plot(np.arange(len(rss)) * s["rss_every"] * period, rss, color="k")
    bx.axhline(RSS_BOUND_MB, color="r", ls="--", lw=1)
    bx.set_ylim(min(rss.min(), 0) - 0.5, RSS_BOUND_MB * 1.1)
    bx.set_ylabel("RSS growth (MB)")
    bx.set_xlabel("time since warm-up (s)")
    out = pathlib.Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    path = out / "guard_soak_latency.png"
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110, format="png")
    plt.close(fig)
    return path
