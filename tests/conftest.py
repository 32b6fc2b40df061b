"""Shared test helpers: paths to fixtures and to the real recordings in ../shared/realdata."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from mirrorkit.core.stream import LogContents

ROOT = Path(__file__).resolve().parent.parent
FIXTURES = ROOT / "fixtures"
REALDATA = ROOT.parent / "shared" / "realdata"


def realdata(name: str) -> Path:
    """Path to a real recording; skips the test with a reason when shared/realdata is absent."""
    path = REALDATA / name
    if not path.exists():
        pytest.skip(f"{path} not present (shared/realdata is laid beside the project in CI)")
    return path


def pytest_addoption(parser: pytest.Parser) -> None:
    parser.addoption("--update-golden", action="store_true", help="rewrite fixtures/golden and show the diff")


def random_poses(
    n: int = 40, seed: int = 0, t0_ns: int = 1_700_000_000_123_456_789
) -> tuple[np.ndarray, ...]:
    """Irregular stamps [ns] from ``t0_ns``, positions [m] and unit quaternions (w, x, y, z)."""
    rng = np.random.default_rng(seed)
    t = t0_ns + np.cumsum(rng.integers(5_000_000, 15_000_000, n)).astype(np.int64)
    p = rng.uniform(-2.0, 2.0, (n, 3))
    q = rng.normal(size=(n, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    return t, p, q


def assert_stream(contents: LogContents, t: np.ndarray, p: np.ndarray, q: np.ndarray) -> None:
    """The selected stream holds exactly these stamps, positions and quaternions."""
    s = contents.stream
    np.testing.assert_array_equal(s.t_ns, t)
    np.testing.assert_array_equal(s.p, p)
    np.testing.assert_array_equal(s.q, q)
