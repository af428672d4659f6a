"""Where reading a tensor's values on the host costs nothing: the one switch that the CPU-only
shortcuts of a step ask.

On the CPU a step may read values (a row count, the most landmarks in view) to work on fewer
rows or columns, with the same numbers to the bit; on a GPU the same read would wait for the
device, so there the code keeps the whole batch. :func:`host_reads_are_free` is that test, and
:func:`whole_batch_paths` turns the shortcuts off for a block, so that a CPU run takes the GPU's
code path: :func:`~failsafe_nav.tools.host_reads.count_host_reads` counts under it (what it counts
is then what a GPU step reads), and the tests compare the two paths to the bit. Free of torch
(a tensor is only asked for its ``device``), so any room may import it.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator

_whole_batch_blocks = 0  # how many whole_batch_paths blocks are open (they may nest)


def host_reads_are_free(tensor) -> bool:
    """True where ``tensor`` lives on the CPU and no :func:`whole_batch_paths` block is open."""
    return tensor.device.type == "cpu" and _whole_batch_blocks == 0


@contextlib.contextmanager
def whole_batch_paths() -> Iterator[None]:
    """Inside the block every step takes the path it takes on a GPU, on any device."""
    global _whole_batch_blocks
    _whole_batch_blocks += 1
    try:
        yield
    finally:
        _whole_batch_blocks -= 1
