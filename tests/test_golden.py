"""Golden files for every fixture: ``info --json``, the up-sampled trajectory (decimated) with its
summary, and the ``verify-limits`` report (with ``fixtures/demo.toml``); and the fixtures'
reproducibility. Floats compare to 1e-6 relative (1e-9 absolute): the last bits of the kernels may
differ between CPUs.

``make golden`` (``pytest tests/test_golden.py --update-golden``) rewrites ``fixtures/golden/``
and prints the diff of what changed; review it before committing.
"""

from __future__ import annotations

import difflib
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from click.testing import CliRunner
from conftest import FIXTURES

from mirrorkit.cli.main import cli
from mirrorkit.core.stream import Selection
from mirrorkit.io import read_log

sys.path.insert(0, str(FIXTURES))
import generate

GOLDEN = FIXTURES / "golden"


def _selection(args: tuple[str, ...]) -> Selection:
    opts = dict(zip(args[::2], args[1::2], strict=True))
    markers = opts.get("--markers")
    return Selection(
        subject=opts.get("--subject"),
        frame=opts.get("--frame"),
        topic=opts.get("--topic"),
        markers=tuple(markers.split(",")) if markers else (),
    )


def _info(path: Path, select: tuple[str, ...]) -> dict[str, Any]:
    result = CliRunner().invoke(cli, ["info", str(path), *select, "--json"])
    assert result.exit_code == 0, result.output
    return json.loads(result.output)


def _check_golden(golden: Path, actual: Any, request: pytest.FixtureRequest) -> None:
    """Compare with the golden file, or (``--update-golden``) rewrite it and print the diff."""
    text = json.dumps(actual, indent=2, sort_keys=True) + "\n"
    if request.config.getoption("--update-golden"):
        old = golden.read_text() if golden.exists() else ""
        sys.stdout.writelines(
            difflib.unified_diff(old.splitlines(True), text.splitlines(True), str(golden), "new")
        )
        golden.write_text(text)
        return
    assert golden.exists(), f"{golden} missing: run make golden"
    _compare(json.loads(text), json.loads(golden.read_text()))


def _compare(actual: Any, expected: Any, where: str = "") -> None:
    """Equal, with floats to 1e-6 relative (rates and durations are rounded in the output)."""
    if isinstance(expected, float) or isinstance(actual, float):
        assert actual == pytest.approx(expected, rel=1e-6, abs=1e-9), where
    elif isinstance(expected, dict):
        assert sorted(actual) == sorted(expected), where
        for k in expected:
            _compare(actual[k], expected[k], f"{where}.{k}")
    elif isinstance(expected, list):
        assert len(actual) == len(expected), where
        for i, (a, e) in enumerate(zip(actual, expected, strict=True)):
            _compare(a, e, f"{where}[{i}]")
    else:
        assert actual == expected, where


@pytest.mark.parametrize("fx", generate.FIXTURES, ids=lambda f: f.name)
def test_info_matches_golden(fx: generate.Fixture, request: pytest.FixtureRequest) -> None:
    _check_golden(GOLDEN / f"{fx.name}.info.json", _info(FIXTURES / fx.name, fx.select), request)


DECIMATE = 100  # every 100th output sample (10 Hz of a 1 kHz trajectory) goes into the golden file


@pytest.mark.parametrize("fx", generate.FIXTURES, ids=lambda f: f.name)
def test_upsample_matches_golden(
    fx: generate.Fixture, tmp_path: Path, request: pytest.FixtureRequest
) -> None:
    out = tmp_path / "out.npz"
    result = CliRunner().invoke(
        cli, ["upsample", str(FIXTURES / fx.name), *fx.select, "-o", str(out), "--quiet"]
    )
    assert result.exit_code == 0, result.stderr
    with np.load(out) as z:
        meta = json.loads(str(z["meta"]))
        keep = slice(None, None, DECIMATE)
        actual = {
            "samples": int(z["t_ns"].size),
            "t_ns": z["t_ns"][keep].tolist(),
            "p": np.round(z["p"][keep], 12).tolist(),
            "q": np.round(z["q"][keep], 12).tolist(),
            "stats": meta["stats"],
        }
    _check_golden(GOLDEN / f"{fx.name}.upsample.json", actual, request)


@pytest.mark.parametrize("fx", generate.FIXTURES, ids=lambda f: f.name)
def test_verify_report_matches_golden(
    fx: generate.Fixture, tmp_path: Path, request: pytest.FixtureRequest
) -> None:
    out = tmp_path / "report.json"
    args = ["verify-limits", str(FIXTURES / fx.name), *fx.select, "--config", str(FIXTURES / "demo.toml")]
    result = CliRunner().invoke(cli, [*args, "--report", str(out), "--quiet"])
    assert result.exit_code in (0, 1), result.stderr
    report = json.loads(out.read_text())
    assert result.exit_code == (0 if report["passed"] else 1)
    _check_golden(GOLDEN / f"{fx.name}.report.json", report, request)


@pytest.mark.parametrize("fx", generate.FIXTURES, ids=lambda f: f.name)
def test_generator_reproduces_the_committed_fixture(fx: generate.Fixture, tmp_path: Path) -> None:
    fresh = tmp_path / fx.name
    fx.make(fresh)
    sel = _selection(fx.select)
    a, b = read_log(FIXTURES / fx.name, sel).stream, read_log(fresh, sel).stream
    np.testing.assert_array_equal(a.t_ns, b.t_ns)
    np.testing.assert_array_equal(a.valid, b.valid)
    # The binary fixtures keep float64 bits, and numpy's sin/cos may round the last bit differently
    # from one release to the next (2.4 moved 2 % of the positions by 1 ulp): the generator must
    # give the same values to far below any tolerance of the pipeline (1e-12 m, 1e-12 of a unit
    # quaternion), the same times and the same validity exactly.
    np.testing.assert_allclose(a.p, b.p, rtol=0, atol=1e-12)
    np.testing.assert_allclose(a.q, b.q, rtol=0, atol=1e-12)


def test_fixtures_are_small() -> None:
    for fx in generate.FIXTURES:
        path = FIXTURES / fx.name
        size = sum(f.stat().st_size for f in path.rglob("*")) if path.is_dir() else path.stat().st_size
        assert size < 200 * 1024, f"{path} is {size / 1024:.0f} KB"
