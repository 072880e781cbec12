"""argparse types of the `dlgjk` flags: counts, numbers and durations, each refused
with a one-line message that says what it expects."""

from __future__ import annotations

import argparse
import math

from ..tools.viewer import MAX_PORT


def integer_at_least(text: str, minimum: int) -> int:
    """An argparse value: an integer >= minimum."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if value < minimum:
        raise argparse.ArgumentTypeError(f"{value} must be >= {minimum}")
    return value


def positive(text: str) -> int:
    """An argparse type: an integer > 0 (a count of states, queries, epochs...)."""
    return integer_at_least(text, 1)


def non_negative(text: str) -> int:
    """An argparse type: an integer >= 0 (0: skip that check)."""
    return integer_at_least(text, 0)


def _float(text: str) -> float:
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None


def positive_number(text: str) -> float:
    """An argparse type: a finite number > 0 (a learning rate, a loss weight)."""
    value = _float(text)
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"{value} is not a finite number > 0")
    return value


def seconds(text: str) -> float:
    """An argparse type: a duration in seconds, a finite number >= 0."""
    value = _float(text)
    if not 0 <= value < float("inf"):
        raise argparse.ArgumentTypeError(f"{value} is not a duration >= 0 s")
    return value


def rate(text: str) -> float:
    """An argparse type: a probability in (0, 1]."""
    value = _float(text)
    if not 0 < value <= 1:
        raise argparse.ArgumentTypeError(f"{value} is not in (0, 1]")
    return value


def port(text: str) -> int:
    """An argparse type: a TCP port, 1 to 65535, or 0 for a free one the system picks."""
    value = integer_at_least(text, 0)
    if value > MAX_PORT:
        raise argparse.ArgumentTypeError(f"{value} is not a port (0 to {MAX_PORT}; 0: a free one)")
    return value
