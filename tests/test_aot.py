"""The kernels built ahead of time (``mirrorkit/kernels/aot.py``), the up-sampler's and the CSV
formatter's: the same bits as the jitted kernels, loaded without numba, found only for their own
sources, and guarded against wrong types.

The modules are built once here, into a folder of their own (``MIRRORKIT_AOT_DIR``), whatever the
set-up built into the package.
"""

from __future__ import annotations

import itertools
import os
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from conftest import FIXTURES, ROOT
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from reference_upsample import random_log
from test_upsample_properties import params_strategy

from mirrorkit import pipeline
from mirrorkit.core.stream import PoseStream, Selection
from mirrorkit.io import csv_format
from mirrorkit.kernels import aot as _aot
from mirrorkit.kernels import csv_rows as csv_jit
from mirrorkit.kernels import upsample as jit
from mirrorkit.upsampling import upsampler as U

FIELDS = ("t_ns", "p", "q", "v", "w", "p_slerp", "q_slerp")


@pytest.fixture(scope="module")
def folder(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Path]:
    """Both kernels built into a folder of their own (``MIRRORKIT_AOT_DIR``) for this module."""
    folder = tmp_path_factory.mktemp("aot")
    mp = pytest.MonkeyPatch()
    mp.setenv("MIRRORKIT_AOT_DIR", str(folder))
    mp.delenv("MIRRORKIT_AOT", raising=False)
    for spec in _aot.SPECS:
        path = _aot.build(spec)
        assert path is not None and path.parent == folder and path.name.startswith(_aot.module_name(spec))
    yield folder
    mp.undo()


@pytest.fixture(scope="module")
def built(folder: Path) -> _aot.UpsampleKernel:
    kernel = _aot.load()
    assert kernel is not None
    return kernel


@pytest.fixture(scope="module")
def built_csv(folder: Path) -> _aot.CsvKernel:
    kernel = _aot.load_csv()
    assert kernel is not None
    return kernel


def _run(kernel: Any, stream: PoseStream, params: U.UpsampleParams, cuts: list[int] | None = None) -> Any:
    """The up-sampler's output and counters with the given kernel, fed in pieces at ``cuts``."""
    real = U._kernel
    U._kernel = lambda: kernel  # type: ignore[assignment]
    try:
        ups = U.Upsampler(params, keep_stage1=True)
        bounds = [0, *sorted(set(cuts or [])), len(stream)]
        parts = [ups.feed(stream.take(slice(a, b))) for a, b in itertools.pairwise(bounds) if b > a]
        traj = U.Trajectory.concatenate([*parts, ups.finish()])
        counters = (
            ups.settled,
            ups.guard_clamps,
            ups.guard_max_excess,
            ups.accel_limited_ticks,
            ups.outliers_rejected,
            ups.jumps_followed,
            [(f.code, f.t_ns) for f in ups.findings],
        )
        return traj, counters
    finally:
        U._kernel = real  # type: ignore[assignment]


def _same_bits(a: Any, b: Any) -> None:
    for name in FIELDS:
        x, y = getattr(a, name), getattr(b, name)
        assert (x is None) == (y is None), name
        if x is not None:
            assert x.shape == y.shape and x.dtype == y.dtype, name
            assert x.tobytes() == y.tobytes(), name


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2**32 - 1), params=params_strategy, cuts=st.lists(st.integers(1, 400), max_size=4))
def test_random_logs_give_the_bits_of_the_jitted_kernel(
    built: _aot.UpsampleKernel, seed: int, params: U.UpsampleParams, cuts: list[int]
) -> None:
    stream = random_log(np.random.default_rng(seed))
    (a, ca), (b, cb) = _run(built, stream, params, cuts), _run(jit, stream, params, cuts)
    _same_bits(a, b)
    assert ca == cb


@pytest.mark.parametrize(
    ("name", "subject"),
    [
        ("hand_nexus.csv", "Hand"),
        ("hand_motive.csv", "Hand"),
        ("hand_tracker.csv", None),
        ("hand_odom.mcap", None),
    ],
)
def test_the_fixture_logs_give_the_bits_of_the_jitted_kernel(
    built: _aot.UpsampleKernel, name: str, subject: str | None
) -> None:
    stream = pipeline.inspect(FIXTURES / name, Selection(subject=subject)).stream
    for params in (U.UpsampleParams(), U.UpsampleParams(alpha_max_rad_s2=3.0, a_max_m_s2=1.0, sync=True)):
        (a, ca), (b, cb) = _run(built, stream, params), _run(jit, stream, params)
        _same_bits(a, b)
        assert ca == cb


@pytest.mark.parametrize("suffix", [".npz", ".csv"])
def test_upsample_without_numba_writes_the_jitted_bytes(folder: Path, tmp_path: Path, suffix: str) -> None:
    """A whole ``upsample`` command in a fresh process: numba never imported, and the file's bytes
    those of the jitted kernels (``MIRRORKIT_AOT=0``)."""
    log = FIXTURES / "hand_nexus.csv"
    child = (
        "import sys\nfrom mirrorkit.cli.main import cli\n"
        "try:\n    cli.main(sys.argv[1:], prog_name='mirrorkit')\n"
        "except SystemExit as e:\n    assert not e.code, e.code\n"
        "print('numba' in sys.modules, 'llvmlite' in sys.modules)\n"
    )
    outputs = {}
    for mode in ("1", "0"):
        env = {**os.environ, "MIRRORKIT_AOT": mode}
        out = tmp_path / f"out{mode}{suffix}"
        done = subprocess.run(
            [
                sys.executable,
                "-c",
                child,
                "upsample",
                str(log),
                "--subject",
                "Hand",
                "-o",
                str(out),
                "--quiet",
            ],
            env=env,
            cwd=tmp_path,
            capture_output=True,
            text=True,
            timeout=300,
            check=False,
        )
        assert done.returncode == 0, done.stderr
        outputs[mode] = (out.read_bytes(), done.stdout.split())
    assert outputs["1"][1] == ["False", "False"]  # the built kernels: no numba, no llvmlite
    assert outputs["0"][1] == ["True", "True"]
    assert outputs["1"][0] == outputs["0"][0]


def test_a_build_for_other_sources_is_not_loaded(
    built: _aot.UpsampleKernel, monkeypatch: pytest.MonkeyPatch
) -> None:
    assert _aot.load() is not None and _aot.load_csv() is not None
    monkeypatch.setattr(_aot, "fingerprint", lambda spec: "0123456789ab")  # the kernels' text changed
    assert _aot.load() is None and _aot.load_csv() is None
    monkeypatch.undo()
    assert _aot.load() is not None
    monkeypatch.setenv("MIRRORKIT_AOT", "0")
    assert _aot.load() is None and _aot.load_csv() is None


@pytest.mark.parametrize("spec", _aot.SPECS, ids=lambda spec: spec.name)
def test_the_fingerprint_follows_the_sources(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, spec: _aot.Spec
) -> None:
    for name in spec.sources:
        (tmp_path / name).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / name).write_bytes((ROOT / "mirrorkit" / "kernels" / name).read_bytes())
    monkeypatch.setattr(_aot, "_PACKAGE", tmp_path)
    same = _aot.fingerprint(spec)
    for name in spec.sources:
        text = (tmp_path / name).read_bytes()
        (tmp_path / name).write_bytes(text + b"\n# edited\n")
        assert _aot.fingerprint(spec) != same
        (tmp_path / name).write_bytes(text)
    assert _aot.fingerprint(spec) == same
    monkeypatch.undo()
    assert _aot.fingerprint(spec) == same
    assert len({_aot.module_name(s) for s in _aot.SPECS}) == len(_aot.SPECS)


def test_a_build_that_cannot_be_made_says_so_and_returns_none(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    blocker = tmp_path / "a_file"
    blocker.write_text("")
    monkeypatch.setenv("MIRRORKIT_AOT_DIR", str(blocker / "aot"))  # a folder inside a file
    for spec in _aot.SPECS:
        assert _aot.build(spec) is None
        assert f"{spec.what} was not built ahead of time" in capsys.readouterr().err
    assert _aot.load() is None and _aot.load_csv() is None


def _arguments(n: int = 5) -> tuple[Any, ...]:
    ups = U.Upsampler(U.UpsampleParams())
    ups._start(0, np.zeros(3), np.array([1.0, 0.0, 0.0, 0.0]))
    t = np.arange(1, n + 1, dtype=np.int64) * 10_000_000
    p = np.column_stack([np.linspace(0, 0.05, n), np.zeros(n), np.zeros(n)])
    q = np.tile([1.0, 0.0, 0.0, 0.0], (n, 1))
    inputs = (t, p, q, np.ones(n, dtype=np.bool_), np.full(n, 0.01))
    return inputs, ups._par, ups._state, ups._outputs(100), np.zeros(n, dtype=np.int64)


def test_arguments_of_the_wrong_type_are_refused_before_the_compiled_code(built: _aot.UpsampleKernel) -> None:
    inputs, par, state, out, status = _arguments()
    with pytest.raises(ValueError, match="kernel argument p"):
        built.advance(
            (inputs[0], inputs[1].astype(np.float32), *inputs[2:]), 100, False, par, state, tuple(out), status
        )
    with pytest.raises(ValueError, match="kernel argument state"):
        built.advance(inputs, 100, False, par, state.view(jit.STATE), tuple(out), status)
    with pytest.raises(ValueError, match="kernel argument status"):
        built.advance(inputs, 100, False, par, state, tuple(out), status[:-1])
    with pytest.raises(ValueError, match="rows for 101 ticks"):
        built.advance(inputs, 101, False, par, state, tuple(out), status)
    with pytest.raises(ValueError, match=r"out\.q"):
        bad = list(out)
        bad[2] = np.zeros((4, 100)).T  # (100, 4), but in Fortran order
        built.advance(inputs, 100, False, par, state, tuple(bad), status)


def test_strided_inputs_are_copied_and_give_the_same_bits(built: _aot.UpsampleKernel) -> None:
    results = []
    for strided in (False, True):
        inputs, par, state, out, status = _arguments()
        if strided:
            wide = np.zeros((len(inputs[1]), 6))
            wide[:, ::2] = inputs[1]
            inputs = (inputs[0], wide[:, ::2], *inputs[2:])
            assert not inputs[1].flags.c_contiguous
        n, rested = built.advance(inputs, 100, False, par, state, tuple(out), status)
        results.append((n, rested, [a.tobytes() for a in out], status.tobytes(), state.tobytes()))
    assert results[0] == results[1]
    assert results[0][0] == 100


def _special_values(rng: np.random.Generator, n: int) -> np.ndarray:
    """Values of every kind the formatter meets: ordinary, tiny and huge magnitudes, subnormals,
    ties of the 12th digit, ±0, nan, ±inf, and integers."""
    parts = [
        rng.normal(size=n) * 10.0 ** rng.integers(-12, 12, n),
        10.0 ** rng.uniform(-320, 308, n) * rng.choice([-1.0, 1.0], n),
        np.round(rng.uniform(-1e6, 1e6, n), 6),
        (rng.integers(0, 10**12, n) + 0.5) * 10.0 ** rng.integers(-15, 5, n),
        np.array([0.0, -0.0, np.nan, np.inf, -np.inf, 5e-324, 1.7976931348623157e308, 1e280, 1e-280]),
        rng.integers(-(10**15), 10**15, n).astype(np.float64),
    ]
    return np.concatenate(parts)


@pytest.mark.parametrize("seed", range(4))
def test_csv_rows_give_the_bytes_of_the_jitted_kernel(
    built_csv: _aot.CsvKernel, monkeypatch: pytest.MonkeyPatch, seed: int
) -> None:
    rng = np.random.default_rng(seed)
    values = _special_values(rng, 3000)
    k = 7
    values = values[: values.size // k * k].reshape(-1, k)
    t = rng.integers(-(2**63), 2**63 - 1, values.shape[0], dtype=np.int64)
    t[:3] = [-(2**63), 0, 2**63 - 1]
    rows = {}
    for name, kernel in (("aot", built_csv), ("jit", csv_jit)):
        monkeypatch.setattr(csv_format, "_kernel", lambda kernel=kernel: kernel)
        rows[name] = csv_format.csv_rows(t, values)
    assert rows["aot"] == rows["jit"]
    expected = "".join(
        f"{ti}," + ",".join(f"{x:.12g}" for x in row) + "\n" for ti, row in zip(t, values, strict=True)
    )
    assert rows["aot"] == expected.encode()


def test_the_csv_kernel_refuses_arguments_of_the_wrong_type(built_csv: _aot.CsvKernel) -> None:
    v = np.ones((3, 2))
    n, e, status = np.zeros(6, dtype=np.int64), np.zeros(6, dtype=np.int64), np.zeros(6, dtype=np.int8)
    with pytest.raises(ValueError, match="kernel argument values"):
        built_csv.digits(v.astype(np.float32), csv_format._POW_HI, csv_format._POW_LO, n, e, status)
    with pytest.raises(ValueError, match="kernel argument status"):
        built_csv.digits(v, csv_format._POW_HI, csv_format._POW_LO, n, e, status[:5])
    assert built_csv.digits(v, csv_format._POW_HI, csv_format._POW_LO, n, e, status) == 0
    t = np.arange(3, dtype=np.int64)
    with pytest.raises(ValueError, match="kernel argument buf"):
        built_csv.render(t, v, n, e, status, np.zeros(10, dtype=np.uint8))
    with pytest.raises(ValueError, match="kernel argument t_ns"):
        built_csv.render(t[:2], v, n, e, status, np.zeros(1000, dtype=np.uint8))
    buf = np.zeros(1000, dtype=np.uint8)
    used = built_csv.render(t, v, n, e, status, buf)
    assert buf[:used].tobytes() == b"0,1,1\n1,1,1\n2,1,1\n"


def _damaged(data: bytes, how: str) -> bytes:
    if how == "truncated":
        return data[:1000]
    if how == "not ELF":
        return b"hello\n"
    flipped = bytearray(data)
    for at in np.random.default_rng(1).choice(np.arange(4096, len(data)), 200, replace=False):
        flipped[at] ^= 0xFF
    return bytes(flipped)


@pytest.mark.parametrize("how", ["truncated", "not ELF", "flipped bytes", "no recorded hash"])
def test_a_damaged_build_is_not_loaded_and_the_jitted_kernel_serves(
    folder: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, how: str
) -> None:
    """Before, a truncated build died of SIGBUS, one not ELF or with flipped bytes exited 4 (or
    SIGSEGV): what is loaded is now checked against the hash recorded when it was built."""
    damaged = tmp_path / "aot"
    damaged.mkdir()
    for spec in _aot.SPECS:
        for file in (_aot.path(spec), _aot.hash_path(spec)):
            (damaged / file.name).write_bytes(file.read_bytes())
    monkeypatch.setenv("MIRRORKIT_AOT_DIR", str(damaged))
    assert _aot.verified(_aot.UPSAMPLE) is True
    if how == "no recorded hash":
        _aot.hash_path(_aot.UPSAMPLE).unlink()
    else:
        so = _aot.path(_aot.UPSAMPLE)
        so.write_bytes(_damaged(so.read_bytes(), how))
    assert _aot.verified(_aot.UPSAMPLE) is False
    out = tmp_path / "x.csv"
    done = subprocess.run(
        [sys.executable, "-c", "from mirrorkit.cli.main import main; main()", "upsample",
         str(FIXTURES / "hand_nexus.csv"), "--subject", "Hand", "-o", str(out), "-q"],
        capture_output=True, text=True, timeout=300, env={**os.environ, "MIRRORKIT_AOT_DIR": str(damaged)},
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    (line,) = done.stderr.strip().splitlines()
    assert line.startswith("mirrorkit: note: the ahead-of-time build of the up-sampler's kernel"), line
    assert "does not have the SHA-256 recorded when it was built" in line
    monkeypatch.setenv("MIRRORKIT_AOT", "0")
    jitted = tmp_path / "j.csv"
    done = subprocess.run(
        [sys.executable, "-c", "from mirrorkit.cli.main import main; main()", "upsample",
         str(FIXTURES / "hand_nexus.csv"), "--subject", "Hand", "-o", str(jitted), "-q"],
        capture_output=True, text=True, timeout=300, env={**os.environ, "MIRRORKIT_AOT": "0"},
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert out.read_bytes() == jitted.read_bytes()
    monkeypatch.delenv("MIRRORKIT_AOT")
    if how == "no recorded hash":  # `python -m mirrorkit.kernels.aot` builds it again, and it is loaded
        scratch = tmp_path / "tmp"  # and leaves nothing in the temporary folder (temp.c, temp.o before)
        scratch.mkdir()
        env = {**os.environ, "TMPDIR": str(scratch)}
        subprocess.run(
            [sys.executable, "-m", "mirrorkit.kernels.aot"],
            check=True,
            timeout=600,
            env=env,
            capture_output=True,
        )
        assert _aot.verified(_aot.UPSAMPLE) is True and _aot.load() is not None
        assert list(scratch.iterdir()) == []
