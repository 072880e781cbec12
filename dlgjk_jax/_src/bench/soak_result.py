"""The record of `dlgjk bench guard --soak`: `soak.soak_guard`'s figures."""

from __future__ import annotations

import dataclasses
from typing import Any

from .result import BenchResult, not_json
from .soak_report import text


@dataclasses.dataclass(frozen=True)
class SoakResult(BenchResult):
    """`soak_guard`'s figures (module docstring): deadlines, latencies overall, by path and
    per tenth of the run, memory, host steal, the verdicts against `exact_check`, and the
    bounds; `series` holds the per-command arrays of the measured run (`commands` (n,
    n_joints) float32, `allowed` (n,) bool, `latency_s` and `late_s` (n,) s,
    `exact_fallback` (n,) bool, `rss_bytes` once a second) for `soak_report.plot_soak`
    and for tests, outside the JSON; `plot` is the PNG's path where one was drawn."""

    robot: str
    seconds: float
    warmup_s: float
    period_ms: float
    rate_hz: float
    scheduling: str
    gc_frozen: bool
    wait: str
    environment: dict[str, Any]
    commands_sent: int
    wall_s: float
    achieved_hz: float
    missed_deadlines: int
    late_starts: int
    start_lateness_us: dict[str, Any]
    latency: dict[str, Any]
    latency_first_level_only: dict[str, Any]
    latency_exact_fallback: dict[str, Any]
    exact_fallback_fraction: float
    allowed_fraction: float
    windows: list[Any]
    rss_start_mb: float
    rss_end_mb: float
    rss_growth_mb: float
    rss_max_growth_mb: float
    host_steal_s: float
    involuntary_switches: int
    minor_page_faults: int
    major_page_faults: int
    missed_with_host_steal: int
    missed_late_start: int
    missed_long_call: int
    misses: list[Any]
    gc_passes: int
    gc_seconds: float
    gc_longest_us: float
    verdict_every: int
    verdicts_checked: int
    verdicts_colliding: int
    verdicts_near_contact: int
    verdict_mismatches: int
    false_free: int
    false_alarms: int
    bounds: dict[str, Any]
    passed: bool
    series: dict[str, Any] = not_json()
    plot: str | None = None

    def text(self) -> str:

        return text(self.to_json())
