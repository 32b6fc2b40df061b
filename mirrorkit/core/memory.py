"""Freed memory goes back to the system: glibc's malloc told to map large blocks on their own.

glibc serves a block of at least its *mmap threshold* with pages of its own, returned to the system
when the block is freed, and smaller blocks from its heap, where freed memory stays counted in the
process's RSS. The threshold starts at 128 KiB and rises (up to 32 MiB) each time such a block is
freed, so after the first whole-log array of a long log is freed, the next ones (temporaries of the
reader, the cleaning, the statistics) come from the heap and their memory stays. A threshold set
once does not move. Measured on ``verify-limits`` of a 2-hour log (docs/performance.md).
"""

from __future__ import annotations

import ctypes
import sys

#: Blocks from this size up are mapped on their own [bytes]: a whole-log array, not a piece's.
MMAP_THRESHOLD = 1 << 20
_M_MMAP_THRESHOLD = -3  # mallopt's parameter number (malloc.h)


def map_large_blocks() -> None:
    """Fix glibc's mmap threshold at :data:`MMAP_THRESHOLD` for this process (elsewhere: nothing)."""
    if not sys.platform.startswith("linux"):
        return
    try:
        mallopt = ctypes.CDLL(None).mallopt
    except (OSError, AttributeError):  # not glibc
        return
    mallopt(_M_MMAP_THRESHOLD, MMAP_THRESHOLD)
