"""CSV rows as bytes, fast: an int64 time column and float columns printed like Python's ``%.12g``;
:class:`CsvTable` writes them under a header, piece by piece (the trajectory and joints CSV).

The bytes are exactly those of ``f"{t},{x1:.12g},...,{xk:.12g}\\n"`` for every row (the writers
of mirrorkit have always produced them; ``tests/io/test_csv_format.py`` checks the two agree). Three
steps per chunk of rows:

1. a compiled kernel finds, for every value, the 12 significant digits ``n`` (10^11 ≤ n < 10^12)
   and the decimal exponent ``e`` with |x| ≈ n·10^(e−11), by multiplying |x| with 10^(11−e) held
   as a double-double (hi + lo, ~106 bits, from a table of exact powers made with Python integers).
   The product is then known to about 10^-19 absolute, so rounding it to an integer is the correct
   rounding of the exact binary value unless it lies within 10^-9 of a tie;
2. the few values the kernel cannot decide that way (those near a tie, and magnitudes beyond
   10^±280 where the table would leave the double range) take their digits from Python's own
   correctly rounded ``%.11e``;
3. a second kernel renders the digits in ``%g``'s layout: fixed notation for −4 ≤ e < 12, else
   ``d.ddde±XX``; trailing zeros and a bare point removed; ``-0``, ``nan``, ``inf`` as Python.

The kernels of steps 1 and 3 are in :mod:`mirrorkit.kernels.csv_rows` (numba). Their standing reason:
``upsample -o X.csv`` of a real 15-minute log takes 2.2× as long with Python's own ``%.12g``
(``tests/bench/test_bench_copies.py``, docs/performance.md).
"""

from __future__ import annotations

from fractions import Fraction
from functools import cache
from typing import Any, BinaryIO

import numpy as np
import numpy.typing as npt

from mirrorkit.kernels.csv_layout import DIGITS, MAX_INT_BYTES, MAX_VALUE_BYTES, OK, POW_RANGE, PYTHON

#: Rows formatted per kernel call by :func:`csv_rows` (bounds the transient buffers).
ROWS_PER_BLOCK = 65536
_POW_RANGE = POW_RANGE


def _pow10_table() -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """10^s for s in [−_POW_RANGE, _POW_RANGE] as double-doubles: hi = fl(10^s), lo = fl(10^s − hi)."""
    hi = np.empty(2 * _POW_RANGE + 1)
    lo = np.empty(2 * _POW_RANGE + 1)
    for i, s in enumerate(range(-_POW_RANGE, _POW_RANGE + 1)):
        exact = Fraction(10) ** s
        h = float(exact)
        hi[i], lo[i] = h, float(exact - Fraction(h))
    return hi, lo


_POW_HI, _POW_LO = _pow10_table()


@cache
def _kernel() -> Any:
    """The compiled steps' numba module, imported on first use."""
    from mirrorkit.kernels import csv_rows as _csv_kernel  # numba (~0.2 s): not with io's import (info)

    return _csv_kernel


def _python_digits(x: float) -> tuple[int, int]:
    """(n, e) of a finite nonzero x from Python's correctly rounded ``%.11e``."""
    mantissa, exponent = f"{abs(x):.{DIGITS - 1}e}".split("e")
    return int(mantissa.replace(".", "")), int(exponent)


def csv_rows(t_ns: npt.NDArray[np.int64], values: npt.NDArray[np.float64]) -> bytes:
    """The CSV rows ``t,x1,...,xk`` (``%.12g``), one per sample, each ending in a newline.

    Args:
        t_ns: Times (M,) int64 [ns], printed as exact integers.
        values: Float columns (M, k).

    Returns:
        The bytes of the M rows (ASCII).
    """
    t = np.ascontiguousarray(t_ns, dtype=np.int64)
    v = np.ascontiguousarray(values, dtype=np.float64)
    if v.ndim != 2 or v.shape[0] != t.shape[0]:
        raise ValueError(f"values must have shape (M, k) with M = {t.shape[0]}, got {v.shape}")
    parts = []
    for start in range(0, t.shape[0], ROWS_PER_BLOCK):
        parts.append(_block(t[start : start + ROWS_PER_BLOCK], v[start : start + ROWS_PER_BLOCK]))
    return b"".join(parts)


def _block(t: npt.NDArray[np.int64], v: npt.NDArray[np.float64]) -> bytes:
    count = v.size
    n = np.empty(count, dtype=np.int64)
    e = np.empty(count, dtype=np.int64)
    status = np.empty(count, dtype=np.int8)
    k_ = _kernel()
    if k_.digits(v, _POW_HI, _POW_LO, n, e, status):
        flat = v.ravel()
        for j in np.flatnonzero(status == PYTHON):
            n[j], e[j] = _python_digits(float(flat[j]))
            status[j] = OK
    rows, k = v.shape
    buf = np.empty(rows * (MAX_INT_BYTES + 1 + k * (MAX_VALUE_BYTES + 1)), dtype=np.uint8)
    used = k_.render(t, v, n, e, status, buf)
    return buf[:used].tobytes()


class CsvTable:
    """A CSV file of a time column and float columns, written piece by piece: the header line, then
    the rows of :func:`csv_rows`. The bytes depend on the rows only, not on how they were cut into
    pieces.

    Args:
        f: A file open for binary writing.
        header: The header line, without its newline (ASCII).
    """

    def __init__(self, f: BinaryIO, header: str) -> None:
        self._f = f
        f.write(header.encode("ascii") + b"\n")

    def write(self, t_ns: npt.NDArray[np.int64], *columns: npt.NDArray[np.float64]) -> None:
        """The rows of the samples ``t_ns`` (M,): the columns (M,) or (M, k) side by side."""
        if t_ns.shape[0]:
            self._f.write(csv_rows(t_ns, np.column_stack(columns)))

    def finish(self) -> None:
        """Nothing more to write: every row is written as it comes."""
