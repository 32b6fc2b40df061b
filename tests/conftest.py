"""Shared test helpers: paths to fixtures and to the real recordings in ../shared/realdata.

The test folders mirror the package (``tests/upsampling/`` tests ``mirrorkit/upsampling/``, CLI tests
in ``tests/cli/``); a test module's names are unique across them, and a helper one test module shares
with another is imported by module name (``from test_cli import run``): every test folder is on
``sys.path``, put there here, before any test module is collected.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

from mirrorkit.core.stream import LogContents

ROOT = Path(__file__).resolve().parent.parent
for _folder in sorted(p for p in Path(__file__).resolve().parent.iterdir() if p.is_dir()):
    if not _folder.name.startswith((".", "_")) and str(_folder) not in sys.path:
        sys.path.append(str(_folder))
FIXTURES = ROOT / "fixtures"
REALDATA = ROOT.parent / "shared" / "realdata"


def realdata(name: str) -> Path:
    """Path to a real recording; skips the test with a reason when shared/realdata is absent."""
    path = REALDATA / name
    if not path.exists():
        pytest.skip(f"{path} not present (shared/realdata is laid beside the project in CI)")
    return path


def pytest_configure(config: pytest.Config) -> None:
    config.addinivalue_line(
        "markers",
        "slow: a test of 3 s or more on 2 cores (worker pools, Dask, real recordings at full length, "
        "the start-up compile); `pytest -m 'not slow'` is the quick run, `make test` runs them all",
    )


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
