"""How numba hands the iterations of a parallel loop to its threads."""

from __future__ import annotations

from contextlib import contextmanager

import numba


@contextmanager
def dynamic_chunks(size: int):
    """Within the block, parallel loops go out in chunks of ``size`` iterations that
    threads take as they finish the last one (numba's TBB layer; the workqueue layer
    deals them out in turn). On a machine whose other processes slow one core, the other
    threads then take over its share instead of waiting for it.

    Args:
        size: iterations per chunk (>= 1).
    """
    before = numba.set_parallel_chunksize(int(size))
    try:
        yield
    finally:
        numba.set_parallel_chunksize(before)


def particle_chunk(n: int) -> int:
    """Chunk size for a loop over n particles: about eight chunks per thread, and at
    least 256 particles, below which taking a chunk costs more than it saves."""
    return max(256, -(-int(n) // (8 * numba.get_num_threads())))
