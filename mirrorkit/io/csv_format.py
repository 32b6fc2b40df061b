"""CSV rows as bytes, fast: an int64 time column and float columns printed like Python's ``%.12g``;
:class:`CsvTable` writes them under a header, piece by piece (the trajectory and joints CSV).

The bytes are exactly those of ``f"{t},{x1:.12g},...,{xk:.12g}\\n"`` for every row (the writers
of mirrorkit have always produced them; ``tests/test_csv_format.py`` checks the two agree). Three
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
"""

from __future__ import annotations

import math
from fractions import Fraction
from typing import BinaryIO

import numba as nb
import numpy as np
import numpy.typing as npt

#: Significant digits (the ``12`` of ``%.12g``).
DIGITS = 12
#: Rows formatted per kernel call by :func:`csv_rows` (bounds the transient buffers).
ROWS_PER_BLOCK = 65536
#: Powers 10^s with |s| up to this are in the table (the kernel handles 10^-280 ≤ |x| < 10^280).
_POW_RANGE = 300
_MAX_ABS, _MIN_ABS = 1e280, 1e-280
# Per-value status of the digit kernel.
_OK, _ZERO, _PYTHON, _NAN, _INF = 0, 1, 2, 3, 4
# Longest text of one value: sign, 12 digits, point, "e+308" (or "0.000" before the digits).
_MAX_VALUE_BYTES = 1 + DIGITS + 1 + 5 + 1
_MAX_INT_BYTES = 21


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
#: "000102...99": the two digits of 0..99.
_PAIRS = np.frombuffer("".join(f"{i:02d}" for i in range(100)).encode(), dtype=np.uint8)

_jit = nb.njit(cache=True, nogil=True)
_inline = nb.njit(cache=True, nogil=True)

_LOG10_2 = math.log10(2.0)
_SPLIT = 134217729.0  # 2^27 + 1 (Dekker)


@_inline
def _two_prod(a: float, b: float) -> tuple[float, float]:
    """p + err = a·b exactly (Dekker's product; no FMA needed)."""
    p = a * b
    t = _SPLIT * a
    ah = t - (t - a)
    al = a - ah
    t = _SPLIT * b
    bh = t - (t - b)
    bl = b - bh
    err = ((ah * bh - p) + ah * bl + al * bh) + al * bl
    return p, err


@_inline
def _scaled(
    a: float, e: int, pow_hi: npt.NDArray[np.float64], pow_lo: npt.NDArray[np.float64]
) -> tuple[float, float]:
    """a·10^(11−e) as a double-double (hi, lo)."""
    i = 11 - e + _POW_RANGE
    p, err = _two_prod(a, pow_hi[i])
    return p, err + a * pow_lo[i]


@_jit
def _digits(
    values: npt.NDArray[np.float64],
    pow_hi: npt.NDArray[np.float64],
    pow_lo: npt.NDArray[np.float64],
    n_out: npt.NDArray[np.int64],
    e_out: npt.NDArray[np.int64],
    status: npt.NDArray[np.int8],
) -> int:
    """Digits and exponent of every value (step 1); returns how many need Python (status _PYTHON)."""
    flat = values.ravel()
    undecided = 0
    for j in range(flat.shape[0]):
        x = flat[j]
        a = abs(x)
        if x != x:
            status[j] = _NAN
            continue
        if a == np.inf:
            status[j] = _INF
            continue
        if a == 0.0:
            status[j] = _ZERO
            continue
        if a >= _MAX_ABS or a < _MIN_ABS:
            status[j] = _PYTHON
            undecided += 1
            continue
        # The decimal exponent from the binary one (a = m·2^b, 0.5 ≤ m < 1), then corrected by one
        # where that guess is off: the scaled value must lie in [1e11, 1e12).
        e = int(math.floor((math.frexp(a)[1] - 1) * _LOG10_2))
        hi, lo = _scaled(a, e, pow_hi, pow_lo)
        while hi >= 1e12:
            e += 1
            hi, lo = _scaled(a, e, pow_hi, pow_lo)
        while hi < 1e11 or (hi == 1e11 and lo < 0.0):
            e -= 1
            hi, lo = _scaled(a, e, pow_hi, pow_lo)
        fl = np.floor(hi)
        frac = (hi - fl) + lo
        if frac < 0.0:
            fl -= 1.0
            frac += 1.0
        elif frac >= 1.0:
            fl += 1.0
            frac -= 1.0
        if abs(frac - 0.5) <= 1e-9:
            status[j] = _PYTHON
            undecided += 1
            continue
        n = int(fl) + (1 if frac > 0.5 else 0)
        if n == 1_000_000_000_000:  # 9.99999999999|5 rounds up to the next power of ten
            n = 100_000_000_000
            e += 1
        n_out[j] = n
        e_out[j] = e
        status[j] = _OK
    return undecided


@_inline
def _put_int(buf: npt.NDArray[np.uint8], pos: int, v: int) -> int:
    """Write the decimal integer v at buf[pos:]; returns the position after it."""
    if v < 0:
        buf[pos] = 45  # '-'
        pos += 1
        u = np.uint64(-(v + 1)) + np.uint64(1)  # |v|, also for the most negative int64
    else:
        u = np.uint64(v)
    width = 1
    p10 = np.uint64(10)
    while width < 20 and u >= p10:
        width += 1
        p10 *= np.uint64(10)
    for c in range(width - 1, -1, -1):
        buf[pos + c] = 48 + u % np.uint64(10)
        u //= np.uint64(10)
    return pos + width


@_inline
def _put_value(buf: npt.NDArray[np.uint8], pos: int, negative: bool, n: int, e: int, status: int) -> int:
    """Write one value in ``%.12g`` layout at buf[pos:] (step 3); returns the position after it."""
    if status == _NAN:
        buf[pos], buf[pos + 1], buf[pos + 2] = 110, 97, 110  # nan
        return pos + 3
    if negative:
        buf[pos] = 45
        pos += 1
    if status == _INF:
        buf[pos], buf[pos + 1], buf[pos + 2] = 105, 110, 102  # inf
        return pos + 3
    if status == _ZERO:
        buf[pos] = 48
        return pos + 1
    kept = DIGITS  # significant digits left after removing trailing zeros
    while n % 10 == 0:
        n //= 10
        kept -= 1
    if -4 <= e < DIGITS:
        if e < 0:  # 0.000ddd
            buf[pos], buf[pos + 1] = 48, 46
            pos += 2
            for _ in range(-e - 1):
                buf[pos] = 48
                pos += 1
            _put_digits(buf, pos, n, kept)
            return pos + kept
        if kept <= e + 1:  # an integer: ddd000
            _put_digits(buf, pos, n, kept)
            for c in range(kept, e + 1):
                buf[pos + c] = 48
            return pos + e + 1
        # ddd.ddd: write the digits one place to the right, then move the integer part back.
        _put_digits(buf, pos + 1, n, kept)
        for c in range(e + 1):
            buf[pos + c] = buf[pos + c + 1]
        buf[pos + e + 1] = 46
        return pos + kept + 1
    # d.ddde±XX
    _put_digits(buf, pos + 1, n, kept)
    buf[pos] = buf[pos + 1]
    if kept > 1:
        buf[pos + 1] = 46
        pos += kept + 1
    else:
        pos += 1
    buf[pos] = 101  # 'e'
    buf[pos + 1] = 45 if e < 0 else 43
    ae = -e if e < 0 else e
    if ae < 100:
        buf[pos + 2] = 48 + ae // 10
        buf[pos + 3] = 48 + ae % 10
        return pos + 4
    buf[pos + 2] = 48 + ae // 100
    buf[pos + 3] = 48 + (ae // 10) % 10
    buf[pos + 4] = 48 + ae % 10
    return pos + 5


@_inline
def _put_digits(buf: npt.NDArray[np.uint8], pos: int, n: int, width: int) -> None:
    """Write the ``width`` decimal digits of n (0 ≤ n < 10^width ≤ 10^12) at buf[pos:]."""
    c = width
    while c >= 2:  # two digits at a time from a table
        r = n % 100
        n //= 100
        c -= 2
        buf[pos + c] = _PAIRS[2 * r]
        buf[pos + c + 1] = _PAIRS[2 * r + 1]
    if c:
        buf[pos] = 48 + n


@_jit
def _render(
    t_ns: npt.NDArray[np.int64],
    values: npt.NDArray[np.float64],
    n: npt.NDArray[np.int64],
    e: npt.NDArray[np.int64],
    status: npt.NDArray[np.int8],
    buf: npt.NDArray[np.uint8],
) -> int:
    """Write the rows ``t,x1,..,xk\n`` into buf; returns the number of bytes written."""
    rows, k = values.shape
    flat = values.reshape(rows * k)
    pos = 0
    for i in range(rows):
        pos = _put_int(buf, pos, t_ns[i])
        for j in range(i * k, i * k + k):
            buf[pos] = 44  # ','
            pos = _put_value(buf, pos + 1, np.signbit(flat[j]), n[j], e[j], status[j])
        buf[pos] = 10  # '\n'
        pos += 1
    return pos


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
    if _digits(v, _POW_HI, _POW_LO, n, e, status):
        flat = v.ravel()
        for j in np.flatnonzero(status == _PYTHON):
            n[j], e[j] = _python_digits(float(flat[j]))
            status[j] = _OK
    rows, k = v.shape
    buf = np.empty(rows * (_MAX_INT_BYTES + 1 + k * (_MAX_VALUE_BYTES + 1)), dtype=np.uint8)
    used = _render(t, v, n, e, status, buf)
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
