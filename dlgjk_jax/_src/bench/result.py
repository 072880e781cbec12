"""What every benchmark returns: a typed, frozen record of its figures.

Each benchmark's record is a dataclass deriving from `BenchResult`: its fields are the
figures (SI units or the unit in the name: `_s`, `_us`, `_m`, `_mb`, `_per_s`), a field
a run could not measure is None (JSON's null; the one "none" marker), `to_json()` gives
what `dlgjk bench ... --json` prints, and `text()` the table the command prints. A field
declared with `json=False` in its metadata (per-command arrays kept for plots and tests)
stays out of the JSON.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np


def not_json(default=None) -> Any:
    """A field kept out of `to_json()` (arrays for plots and tests)."""
    return dataclasses.field(default=default, metadata={"json": False}, repr=False)


def _plain(value):
    """JSON-ready values: NumPy scalars and arrays as Python numbers and lists, records
    and containers converted all the way down."""
    if isinstance(value, BenchResult):
        return value.to_json()
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    return value


@dataclasses.dataclass(frozen=True)
class BenchResult:
    """Base of the benchmarks' result records (see the module docstring)."""

    def to_json(self) -> dict:
        """The figures as a JSON-ready dict, field order kept (`json=False` fields left out)."""
        return {
            f.name: _plain(getattr(self, f.name))
            for f in dataclasses.fields(self)
            if f.metadata.get("json", True)
        }

    def text(self) -> str:
        """The figures as the command prints them."""
        raise NotImplementedError

    @classmethod
    def from_figures(cls, figures: dict):
        """The record of a dict of figures whose keys are its field names (a key the
        record lacks is a bug of the benchmark: `TypeError`)."""
        return cls(**figures)
