"""Batch padding: the one policy for every jitted batch function of the package.

A jitted function compiles once per input shape, so batches are padded to a few fixed
sizes: the smallest `64 * 4**k` at or above the batch, capped at the caller's chunk.
Within a chunk of 16,384 that is five sizes (64, 256, 1,024, 4,096, 16,384), so each
kernel compiles at most five times and never again in steady state. Bigger batches
are streamed in full chunks, the last one padded.

Latency-bound callers that check a handful of items at a time (a planner asking
about one motion) may pad to `TINY` instead (`latency_chunk`): one more compiled
size, used only by them.
"""

from __future__ import annotations

SMALLEST = 64
"""The smallest padded batch."""
GROWTH = 4
"""Ratio between consecutive padded sizes."""
TINY = 8
"""The padded batch of `latency_chunk` for at most this many items."""


def padded_size(n: int, chunk: int) -> int:
    """The padded length of a batch of `n` items (n >= 0) under a chunk of `chunk`.

    Returns:
      `chunk` if n >= chunk, else the smallest `SMALLEST * GROWTH**k` >= n, capped at
      `chunk`.
    """
    size = SMALLEST
    while size < n:
        size *= GROWTH
    return min(size, chunk)


def padded_sizes(chunk: int) -> list[int]:
    """Every size `padded_size` can return under `chunk`, ascending (for warm-up)."""
    sizes, size = [], SMALLEST
    while size < chunk:
        sizes.append(size)
        size *= GROWTH
    return sizes + [chunk]


def padded_chunks(n: int, chunk: int) -> list[tuple[int, int, int]]:
    """How a batch of `n` items is cut and padded: `(start, stop, padded length)` per
    chunk. Every chunk of a batch longer than `chunk` is padded to `chunk` (one
    compilation for the stream); a shorter batch to `padded_size(n, chunk)`. An empty
    batch gives one empty chunk, so callers always get a result of the right shape."""
    if not (isinstance(chunk, int) and chunk >= 1):
        raise ValueError(f"chunk size must be a positive integer, got {chunk!r}")
    if n <= chunk:
        return [(0, n, padded_size(n, chunk))]
    return [(start, min(start + chunk, n), chunk) for start in range(0, n, chunk)]


def latency_chunk(n: int, chunk: int) -> int:
    """The chunk a latency-bound caller passes for a batch of `n` items: `TINY` when
    n <= TINY (padding one item to 64 costs 64 items of work), else `chunk`."""
    return min(TINY, chunk) if n <= TINY else chunk
