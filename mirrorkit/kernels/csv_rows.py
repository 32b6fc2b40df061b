"""The compiled steps of :mod:`mirrorkit.io.csv_format` (numba): the digits and exponent of every
value (step 1) and the rows in ``%g``'s layout (step 3); see that module for the method.

Imported on first use.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np
import numpy.typing as npt

from mirrorkit.kernels import numba_cache as _numba_cache  # noqa: F401  (a damaged cache entry is compiled again)
from mirrorkit.kernels.csv_layout import DIGITS
from mirrorkit.kernels.csv_layout import INF as _INF
from mirrorkit.kernels.csv_layout import LOG10_2 as _LOG10_2
from mirrorkit.kernels.csv_layout import MAX_ABS as _MAX_ABS
from mirrorkit.kernels.csv_layout import MIN_ABS as _MIN_ABS
from mirrorkit.kernels.csv_layout import NAN as _NAN
from mirrorkit.kernels.csv_layout import OK as _OK
from mirrorkit.kernels.csv_layout import PAIRS as _PAIRS
from mirrorkit.kernels.csv_layout import POW_RANGE as _POW_RANGE
from mirrorkit.kernels.csv_layout import PYTHON as _PYTHON
from mirrorkit.kernels.csv_layout import SPLIT as _SPLIT
from mirrorkit.kernels.csv_layout import ZERO as _ZERO

_jit = nb.njit(cache=True, nogil=True)
_inline = nb.njit(cache=True, nogil=True)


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
def digits(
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
def render(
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
