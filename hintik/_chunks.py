"""Row blocks for memory-bound batched work.

At large B the loop's biggest array, the guard's point-to-segment table
(:func:`hintik.robot.planner.project`), outgrows the CPU's caches, and an op on it costs
its memory traffic. Working on blocks of rows whose arrays fit in the cache
is faster (2x on the projection at B = 4096 here; ``benchmarks/`` measures it), and
rows are independent, so a block's results equal the whole batch's.
"""

from __future__ import annotations

#: [bytes] the size of one array of a block (about half an L2 cache of current CPUs)
BLOCK_BYTES = 1 << 20


def row_blocks(batch: int, row_bytes: int, block_bytes: int | None = None) -> list[slice]:
    """Slices of ``batch`` rows, each about ``block_bytes`` of arrays of ``row_bytes`` a row.

    One slice (the whole batch) when it fits, and on devices other than the CPU the
    caller passes ``block_bytes = 0`` to mean "never split".
    """
    size = BLOCK_BYTES if block_bytes is None else block_bytes
    if size <= 0:
        return [slice(0, batch)]
    rows = max(64, size // max(1, row_bytes))
    if rows >= batch:
        return [slice(0, batch)]
    return [slice(a, min(a + rows, batch)) for a in range(0, batch, rows)]
