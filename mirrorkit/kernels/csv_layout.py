"""The constants of the CSV formatter's kernel (:mod:`mirrorkit.kernels.csv_rows`), numpy only, so that
:mod:`mirrorkit.io.csv_format` reads them without importing numba (its Python step, the table of
powers, needs them before the kernel loads).
"""

from __future__ import annotations

import math

import numpy as np

#: Significant digits (the ``12`` of ``%.12g``).
DIGITS = 12
#: Powers 10^s with |s| up to this are in the table (the kernel handles 10^-280 ≤ |x| < 10^280).
POW_RANGE = 300
MAX_ABS, MIN_ABS = 1e280, 1e-280
# Per-value status of the digit kernel.
OK, ZERO, PYTHON, NAN, INF = 0, 1, 2, 3, 4
# Longest text of one value: sign, 12 digits, point, "e+308" (or "0.000" before the digits).
MAX_VALUE_BYTES = 1 + DIGITS + 1 + 5 + 1
MAX_INT_BYTES = 21
LOG10_2 = math.log10(2.0)
SPLIT = 134217729.0  # 2^27 + 1 (Dekker)
#: "000102...99": the two digits of 0..99.
PAIRS = np.frombuffer("".join(f"{i:02d}" for i in range(100)).encode(), dtype=np.uint8)
