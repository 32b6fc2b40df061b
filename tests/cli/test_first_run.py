"""The first run after a plain ``pip install`` (issue 19): a command whose numba kernels are not in
numba's cache says so on stderr, with an estimate, and its progress bar keeps moving while they
compile; a warm cache says nothing; the set-up's warm-up leaves no kernel cold."""

from __future__ import annotations

import io
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest
from conftest import FIXTURES

from mirrorkit.cli import progress
from mirrorkit.kernels import jit_cache as _jit_cache

NOTICE = "first run here: compiling the numba kernels once"


def _environment(cache: Path, **extra: str) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k not in ("NUMBA_CACHE_DIR", "PYTHONPATH")}
    env.update(NUMBA_CACHE_DIR=str(cache), **extra)
    return env


def test_an_empty_cache_is_cold_and_a_compiled_kernel_is_then_cached(tmp_path: Path) -> None:
    child = (
        "import json, numpy as np\n"
        "from mirrorkit.kernels import jit_cache as _jit_cache, envelope as k\n"
        "before = _jit_cache.is_cached('mirrorkit.kernels.envelope', 'envelope_indices')\n"
        "k.envelope_indices(np.zeros((4, 2)), 2)\n"
        "after = _jit_cache.is_cached('mirrorkit.kernels.envelope', 'envelope_indices')\n"
        "print(json.dumps([before, after]))\n"
    )
    run = [sys.executable, "-c", child]
    first = subprocess.run(
        run, env=_environment(tmp_path), cwd=tmp_path, capture_output=True, text=True, timeout=300
    )
    assert first.returncode == 0, first.stderr
    assert first.stdout.strip() == "[false, true]"
    again = subprocess.run(
        run, env=_environment(tmp_path), cwd=tmp_path, capture_output=True, text=True, timeout=300
    )
    assert again.stdout.strip() == "[true, true]", again.stderr


def test_a_garbage_index_counts_as_cold(tmp_path: Path) -> None:
    child = (
        "from mirrorkit.kernels import jit_cache as _jit_cache, envelope as k\n"
        "index = k.envelope_indices._cache._cache_file._index_path\n"
        "open(index, 'wb').write(b'not a pickle')\n"
        "print(_jit_cache.is_cached('mirrorkit.kernels.envelope', 'envelope_indices'))\n"
    )
    done = subprocess.run(
        [sys.executable, "-c", child],
        env=_environment(tmp_path),
        cwd=tmp_path,
        capture_output=True,
        text=True,
    )
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "False"


def test_the_set_up_warm_up_leaves_no_kernel_of_a_command_cold() -> None:
    """``make`` ran ``mirrorkit warmup``: the notice must not appear for a user of a ``make`` set-up."""
    kernels = _jit_cache.for_verify() + _jit_cache.for_upsample(csv=True)
    assert _jit_cache.cold(kernels) == []


@pytest.mark.slow
def test_the_first_run_says_it_compiles_and_the_second_is_silent(tmp_path: Path) -> None:
    """``upsample`` to NPZ compiles the up-sampler's kernel only (the smallest command that
    compiles), from an empty cache, then loads it."""
    env = _environment(tmp_path / "cache")
    log = FIXTURES / "hand_nexus.csv"

    def run(name: str) -> subprocess.CompletedProcess[str]:
        out = tmp_path / name
        return subprocess.run(
            [
                sys.executable,
                "-c",
                MAIN,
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
            timeout=600,
        )

    first = run("a.npz")
    assert first.returncode == 0, first.stderr
    lines = [line for line in first.stderr.splitlines() if NOTICE in line]
    assert len(lines) == 1, first.stderr
    assert "mirrorkit warmup" in lines[0] and " s)" in lines[0]
    second = run("b.npz")
    assert second.returncode == 0, second.stderr
    assert NOTICE not in second.stderr


MAIN = "from mirrorkit.cli.main import main; main()"


class _Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_the_bar_keeps_moving_while_kernels_compile_and_stops_saying_so_after(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    terminal = _Terminal()
    monkeypatch.setattr(sys, "stderr", terminal)
    monkeypatch.setattr(progress, "SHOW_AFTER_S", 0.0)
    monkeypatch.setattr(progress, "TICK_S", 0.05)
    compiled_at = time.monotonic() + 0.6
    monkeypatch.setattr(_jit_cache, "cold", lambda kernels: ["mirrorkit.kernels.ik"])
    monkeypatch.setattr(_jit_cache, "is_cached", lambda m, f: time.monotonic() > compiled_at)
    with progress.progress_bar(False, [("mirrorkit.kernels.ik", "solve_trajectory")]) as bar:
        bar("ik", 0.32)  # then nothing reports progress while the kernel compiles
        time.sleep(0.4)
        during = terminal.getvalue()
        time.sleep(0.6)
        bar("dynamics", 0.5)
        after = terminal.getvalue()[len(during) :]
    assert NOTICE in during.splitlines()[0]
    redraws = [part for part in during.split("\r") if "compiling kernels, first run" in part]
    assert len(redraws) >= 3, during  # redrawn by the clock, not by the one bar() call
    assert "32%" in redraws[-1]
    dynamics = [part for part in after.split("\r") if "dynamics" in part]
    assert dynamics and "compiling kernels" not in dynamics[-1]


def test_a_warm_cache_prints_nothing(monkeypatch: pytest.MonkeyPatch) -> None:
    terminal = _Terminal()
    monkeypatch.setattr(sys, "stderr", terminal)
    monkeypatch.setattr(_jit_cache, "cold", lambda kernels: [])
    with progress.progress_bar(True, [("mirrorkit.kernels.ik", "solve_trajectory")]):
        pass
    assert terminal.getvalue() == ""


def test_warmup_fills_numba_cache_only_and_no_aot_is_a_deprecated_no_op(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """``mirrorkit warmup`` builds numba's cache (no ahead-of-time build any more); the old
    ``--no-aot`` still works for one release, with one deprecation line, and changes nothing."""
    from click.testing import CliRunner

    from mirrorkit.cli import warmup
    from mirrorkit.cli.main import cli

    calls: list[tuple[object, ...]] = []
    monkeypatch.setattr(warmup, "main", lambda *args: calls.append(args))
    plain = CliRunner().invoke(cli, ["warmup"])
    old = CliRunner().invoke(cli, ["warmup", "--no-aot"])
    assert (plain.exit_code, old.exit_code) == (0, 0), (plain.output, old.output)
    assert calls == [(), ()]
    assert plain.stderr == ""
    assert old.stderr.splitlines() == [
        "mirrorkit: warning: --no-aot is deprecated and does nothing (there is no ahead-of-time build any "
        "more: warmup fills numba's cache only); it goes in the next release"
    ]
    assert "--no-aot" not in CliRunner().invoke(cli, ["warmup", "--help"]).output
