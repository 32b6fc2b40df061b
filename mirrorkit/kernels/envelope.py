"""The min/max envelope of a long signal, in one pass (numba).

See :func:`mirrorkit.reporting.plots.envelope`.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from mirrorkit.kernels import numba_cache as _numba_cache  # noqa: F401  (a damaged cache entry is compiled again)


@nb.njit(cache=True, nogil=True)
def envelope_indices(y: np.ndarray, k: int) -> np.ndarray:
    """For each block of ``k`` rows of ``y`` (M, n) (the last one shorter), the rows of each
    column's first minimum and first maximum, the earlier first; NaN ignored, an all-NaN block
    gives its first row twice.

    Returns:
        (2B, n) int64 row indices, B = ceil(M / k).
    """
    m, n = y.shape
    blocks = (m + k - 1) // k
    out = np.empty((2 * blocks, n), dtype=np.int64)
    lo = np.empty(n, dtype=np.int64)
    hi = np.empty(n, dtype=np.int64)
    for b in range(blocks):
        start = b * k
        stop = min(start + k, m)
        lo[:] = -1
        hi[:] = -1
        for i in range(start, stop):
            for j in range(n):
                v = y[i, j]
                if math.isnan(v):
                    continue
                if lo[j] < 0:
                    lo[j] = i
                    hi[j] = i
                elif v < y[lo[j], j]:
                    lo[j] = i
                elif v > y[hi[j], j]:
                    hi[j] = i
        for j in range(n):
            a = lo[j] if lo[j] >= 0 else start
            c = hi[j] if hi[j] >= 0 else start
            out[2 * b, j] = min(a, c)
            out[2 * b + 1, j] = max(a, c)
    return out
