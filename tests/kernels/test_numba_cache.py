"""One numba cache policy for every kernel (docs/performance.md, "The first run"): numba's own.

Each kernel is cached beside its module when the package folder is writable, in ``NUMBA_CACHE_DIR``
when that is set, and else in numba's user-wide cache (``$XDG_CACHE_HOME/numba``), whichever module
imports numba first (``verify-limits`` and ``render`` import the dynamics kernels first, ``upsample``
the up-sampler's). Each test runs fresh processes on one small kernel, so that it stays fast.
"""

from __future__ import annotations

import json
import os
import shutil
import stat
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import FIXTURES, ROOT

# The dynamics kernels import numba first here, as in verify-limits and render; then a small kernel
# of the joint limits and one of the up-sampler are called, and where their caches are and whether
# they were loaded from there is printed.
CHILD = """
import json, mirrorkit, mirrorkit.robot.dynamics
from mirrorkit.kernels import joint_limits as jl, upsample as uk
jl.reach(2.0, 10.0, 5000.0, 1e-3, 10.0)
uk._axis_angle(1.0, 0.0, 0.0, 0.0)
stats = [jl.reach.stats, uk._axis_angle.stats]
print(json.dumps({"package": mirrorkit.__file__, "cache": [s.cache_path for s in stats],
                  "hits": sum(len(s.cache_hits) for s in stats),
                  "misses": sum(len(s.cache_misses) for s in stats)}))
"""

MAIN = (sys.executable, "-c", "from mirrorkit.cli.main import main; main()")


def _run(env: dict[str, str], cwd: Path) -> dict[str, object]:
    """CHILD in a fresh process, in ``cwd`` (not the checkout, whose mirrorkit/ ``-c`` would import)."""
    import json

    done = subprocess.run(
        [sys.executable, "-c", CHILD],
        env=env,
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
    )
    assert done.returncode == 0, done.stderr
    return dict(json.loads(done.stdout.strip().splitlines()[-1]))


def _environment(tmp_path: Path, **extra: str) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k not in ("NUMBA_CACHE_DIR", "PYTHONPATH")}
    env.update(HOME=str(tmp_path / "home"), XDG_CACHE_HOME=str(tmp_path / "cache"), **extra)
    return env


def _read_only_install(tmp_path: Path) -> Path:
    """A copy of the package (``mirrorkit`` with ``mirrorkit.cli``) that nothing can be written into:
    read-only files and folders, and a plain file where each ``__pycache__`` folder would go, so that
    even root (who ignores the permissions) cannot make one."""
    site = tmp_path / "site"
    skip = shutil.ignore_patterns("__pycache__")
    shutil.copytree(ROOT / "mirrorkit", site / "mirrorkit", ignore=skip)
    for folder in [site / "mirrorkit", *(p for p in (site / "mirrorkit").rglob("*") if p.is_dir())]:
        (folder / "__pycache__").write_text("")
    for path in [*site.rglob("*"), site]:
        path.chmod(0o555 if path.is_dir() else 0o444)
    return site


def _writable_again(site: Path) -> None:
    for path in [site, *site.rglob("*")]:
        path.chmod(path.stat().st_mode | stat.S_IWUSR)


@pytest.mark.slow
def test_a_read_only_install_caches_in_the_user_cache_and_its_commands_work(tmp_path: Path) -> None:
    site = _read_only_install(tmp_path)
    before = sorted(str(p) for p in site.rglob("*"))
    try:
        env = _environment(tmp_path, PYTHONPATH=str(site))
        first = _run(env, tmp_path)
        second = _run(env, tmp_path)
        info = subprocess.run(
            [*MAIN, "info", str(FIXTURES / "hand_nexus.csv"), "--subject", "Hand"],
            env=env,
            cwd=tmp_path,
            capture_output=True,
            text=True,
            timeout=300,
            check=False,
        )
        after = sorted(str(p) for p in site.rglob("*"))
    finally:
        _writable_again(site)
    assert str(first["package"]).startswith(str(site))
    assert all(str(path).startswith(str(tmp_path / "cache" / "numba")) for path in first["cache"])
    assert first["misses"] == 2 and first["hits"] == 0  # compiled, and cached there
    assert second["hits"] == 2 and second["misses"] == 0  # loaded from there
    assert after == before  # nothing written into the install
    assert info.returncode == 0, info.stderr
    assert "Hand" in info.stdout


@pytest.mark.slow
def test_a_fresh_numba_cache_dir_is_filled_and_then_used(tmp_path: Path) -> None:
    fresh = tmp_path / "fresh"
    env = _environment(tmp_path, NUMBA_CACHE_DIR=str(fresh))
    first = _run(env, tmp_path)
    second = _run(env, tmp_path)
    assert str(first["package"]).startswith(str(ROOT / "mirrorkit"))
    assert all(str(path).startswith(str(fresh)) for path in first["cache"])
    assert first["misses"] == 2 and first["hits"] == 0
    assert second["hits"] == 2 and second["misses"] == 0
    assert any(fresh.rglob("*.nbi")) and not (tmp_path / "cache" / "numba").exists()


@pytest.mark.slow
def test_a_damaged_cache_entry_is_compiled_again_with_one_line(tmp_path: Path) -> None:
    """A cut index (``.nbi``) and a data file (``.nbc``) of garbage: UnpicklingError on every run
    before; now the entries are removed, compiled again with one line each, and cached anew."""
    fresh = tmp_path / "fresh"
    env = _environment(tmp_path, NUMBA_CACHE_DIR=str(fresh))
    assert _run(env, tmp_path)["misses"] == 2
    (index,) = fresh.rglob("joint_limits.reach-*.nbi")
    index.write_bytes(index.read_bytes()[:20])
    (data,) = fresh.rglob("upsample._axis_angle-*.nbc")
    data.write_bytes(b"garbage\n")
    done = subprocess.run(
        [sys.executable, "-c", CHILD], env=env, cwd=tmp_path, capture_output=True, text=True, timeout=300
    )
    assert done.returncode == 0, done.stderr
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 2 and "Traceback" not in done.stderr, done.stderr
    assert "mirrorkit: note: numba's cache of mirrorkit.kernels.joint_limits.reach is damaged" in lines[0]
    assert "mirrorkit.kernels.upsample._axis_angle is damaged (" in lines[1]
    assert json.loads(done.stdout.strip().splitlines()[-1])["misses"] == 2
    again = _run(env, tmp_path)
    assert again["hits"] == 2 and again["misses"] == 0
