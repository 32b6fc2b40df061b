"""The compiled CSV formatter against the slow obvious one (Python's ``%.12g``), byte for byte."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mirrorkit.io import csv_format
from mirrorkit.io.csv_format import csv_rows


def reference(t_ns: np.ndarray, values: np.ndarray) -> bytes:
    """What the writers of mirrorkit printed before the compiled formatter (one f-string per value)."""
    return "".join(
        f"{t}," + ",".join(f"{x:.12g}" for x in row) + "\n"
        for t, row in zip(t_ns.tolist(), values.tolist(), strict=True)
    ).encode()


EDGES = [
    0.0,
    -0.0,
    1e-300,
    -1e-300,
    1e300,
    5e-324,  # the smallest subnormal
    2.2250738585072014e-308,  # the smallest normal
    1.7976931348623157e308,  # the largest double
    math.nan,
    math.inf,
    -math.inf,
    1.0,
    3.0,
    -2.0,
    1e11,
    1e12,
    999999999999.0,
    123456789012.0,
    1234567890123.0,
    2.0**53,
    123456789012345678.0,
    0.1,
    0.2,
    0.3,
    1 / 3,
    2 / 3,
    1e-4,
    1e-5,
    9.99999999999e-5,
    0.000123456789012345,
    1.5e-5,
    1e16,
    1e280,
    1e-280,
    9.999999999995,  # near a rounding tie (not exact in binary)
    9.9999999999995,
    0.5,
    2.5,
    123456789012.5,  # exact ties: round half to even
    123456789013.5,
    999999999999.5,  # a tie that carries into the next power of ten
    1000000000000.5,
    4503599627370495.5,
]


def _check(values: np.ndarray, t_ns: np.ndarray | None = None) -> None:
    v = np.asarray(values, dtype=np.float64).reshape(len(values), -1)
    t = 1_700_000_000_000_000_000 + np.arange(v.shape[0], dtype=np.int64) * 1_000_000
    t = t if t_ns is None else t_ns
    assert csv_rows(t, v) == reference(t, v)


def test_edge_values_print_as_python_does() -> None:
    _check(np.array(EDGES))
    _check(-np.array(EDGES))


def test_random_bit_patterns_print_as_python_does() -> None:
    # Every exponent and mantissa, NaN and infinity included.
    bits = np.random.default_rng(1).integers(0, 2**63, size=30_000, dtype=np.int64)
    values = np.concatenate([bits, -bits]).view(np.float64).reshape(-1, 6)
    _check(values)


def test_measurement_like_values_print_as_python_does() -> None:
    rng = np.random.default_rng(2)
    values = np.column_stack(
        [
            rng.normal(size=20_000),
            rng.normal(size=20_000) * 1e-6,
            np.round(rng.normal(size=20_000) * 1e3, 3),  # millimetres with three decimals
            rng.integers(-1000, 1000, size=20_000).astype(float),
            rng.uniform(0.9999999, 1.0000001, size=20_000),
        ]
    )
    _check(values)


def test_ties_and_near_ties_at_every_scale() -> None:
    # n + 0.5 units of the 12th digit, exactly representable for small exponents, and its neighbours.
    base = np.array([123456789012.5, 100000000000.5, 999999999999.5, 314159265358.5])
    scaled = np.concatenate([base * 10.0**k for k in range(-20, 21)])
    _check(np.concatenate([scaled, np.nextafter(scaled, np.inf), np.nextafter(scaled, -np.inf)]))


def test_the_whole_int64_range_of_stamps() -> None:
    t = np.array([np.iinfo(np.int64).min, -1, 0, 1, 9, 10, 99, np.iinfo(np.int64).max], dtype=np.int64)
    _check(np.zeros((t.size, 2)), t)


@settings(max_examples=300, deadline=None)
@given(st.lists(st.floats(allow_nan=True, allow_infinity=True), min_size=1, max_size=40))
def test_any_float(xs: list[float]) -> None:
    _check(np.array(xs))


def test_blocks_join_seamlessly(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(csv_format, "ROWS_PER_BLOCK", 7)
    _check(np.random.default_rng(3).normal(size=(100, 3)))


def test_empty_and_misshapen_input() -> None:
    assert csv_rows(np.zeros(0, np.int64), np.zeros((0, 13))) == b""
    with pytest.raises(ValueError, match="shape"):
        csv_rows(np.zeros(3, np.int64), np.zeros((2, 13)))
