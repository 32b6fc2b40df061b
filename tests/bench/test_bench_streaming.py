"""Logs of any length and many logs (issue 10), whole commands with start-up, side by side with the
code before it (``BASELINE``, unpacked from git into a temporary folder and run with this venv):

- ``upsample`` of a 20-minute 100 Hz log to CSV, NPZ and MCAP: real-time factors, new and baseline;
- peak RSS of ``upsample`` of a 2-hour log to every format (streamed: bounded, whatever the length);
- 8 five-minute logs through ``verify-limits`` with ``--jobs 2`` against one command after the other
  (and against ``--jobs 1``);
- the first ``verify-limits`` of a 1-minute log with a fresh numba cache: compiled cold, and after
  the set-up's warm-up (``python -m mirrorkit.cli.warmup``).

Run with ``make bench`` (or ``pytest -q -s tests/bench/test_bench_streaming.py``).
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tarfile
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
from benchutil import report
from test_bench_pipeline import _long_log

ROOT = Path(__file__).resolve().parents[2]
BIN = Path(sys.executable).parent
MIRRORKIT = str(BIN / "mirrorkit")
#: The commit before issue 10's writers and streaming (override with MIRRORKIT_BASELINE).
BASELINE = os.environ.get("MIRRORKIT_BASELINE", "bb541e7")
DEMO = str(ROOT / "fixtures" / "demo.toml")


#: Runs a command and prints its peak RSS [KiB]: a small parent, so that the RSS the child had
#: before exec (a copy of this pytest process) does not count (Linux keeps that high-water mark).
_MEASURE = (
    "import resource, subprocess, sys\n"
    "code = subprocess.run(sys.argv[1:], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL).returncode\n"
    "print(code, resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss)\n"
)


def _run(args: list[str], env: dict[str, str] | None = None, ok: tuple[int, ...] = (0,)) -> tuple[float, int]:
    """Wall clock [s] and peak RSS [MiB] of one command (a child process of its own), which must
    exit with one of the ``ok`` codes."""
    began = time.perf_counter()
    done = subprocess.run([sys.executable, "-c", _MEASURE, *args], env=env, capture_output=True, text=True)
    wall = time.perf_counter() - began
    code, rss_kib = (int(x) for x in done.stdout.split())
    assert code in ok, (args, done.stderr)
    return wall, rss_kib // 1024


def _best(args: list[str], repeat: int = 3, ok: tuple[int, ...] = (0,)) -> float:
    return min(_run(args, ok=ok)[0] for _ in range(repeat))


@pytest.fixture(scope="module")
def baseline(tmp_path_factory: pytest.TempPathFactory) -> Iterator[list[str]]:
    """The command line of the baseline: its sources unpacked, run by this interpreter."""
    d = tmp_path_factory.mktemp("baseline")
    archive = d / "src.tar"
    done = subprocess.run(["git", "-C", str(ROOT), "archive", "-o", str(archive), BASELINE], check=False)
    if done.returncode:
        pytest.skip(f"baseline {BASELINE} not in this repository's git history")
    with tarfile.open(archive) as tar:
        tar.extractall(d / "src", filter="data")
    runner = d / "run.py"
    runner.write_text(
        f"import sys\nsys.path.insert(0, {str(d / 'src')!r})\nfrom cli.main import main\nmain()\n"
    )
    yield [sys.executable, str(runner)]


@pytest.fixture(scope="module")
def logs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    d = tmp_path_factory.mktemp("logs")
    return {"20min": _long_log(d / "twenty.csv", 20.0), "2h": _long_log(d / "two_hours.csv", 120.0), "dir": d}


@pytest.mark.parametrize("fmt", ["csv", "npz", "mcap"])
def test_upsample_twenty_minutes(logs: dict[str, Path], baseline: list[str], fmt: str) -> None:
    out = logs["dir"] / f"out.{fmt}"
    new = [MIRRORKIT, "upsample", str(logs["20min"]), "-o", str(out), "--force", "--quiet"]
    old = [
        *baseline,
        "upsample",
        str(logs["20min"]),
        "-o",
        str(logs["dir"] / f"old.{fmt}"),
        "--force",
        "--quiet",
    ]
    _run(new), _run(old)  # warm numba's caches (both trees)
    t_new, t_old = _best(new), _best(old)
    if fmt == "csv":
        assert out.read_bytes() == (logs["dir"] / "old.csv").read_bytes()  # the same bytes as before
    report(
        f"upsample 20 min -> {fmt}",
        wall_s=t_new,
        realtime_factor=1200.0 / t_new,
        baseline_wall_s=t_old,
        baseline_realtime_factor=1200.0 / t_old,
        speedup=t_old / t_new,
    )
    assert t_new < t_old
    assert 1200.0 / t_new >= {"csv": 300.0, "npz": 800.0, "mcap": 300.0}[fmt]  # issue 10's targets


@pytest.mark.parametrize("fmt", ["csv", "npz", "mcap"])
def test_upsample_two_hours_in_bounded_memory(logs: dict[str, Path], fmt: str) -> None:
    out = logs["dir"] / f"long.{fmt}"
    wall, rss = _run([MIRRORKIT, "upsample", str(logs["2h"]), "-o", str(out), "--force", "--quiet"])
    _, info_rss = _run([MIRRORKIT, "info", str(logs["2h"])])
    out.unlink()
    report(
        f"upsample 2 h -> {fmt}",
        wall_s=wall,
        realtime_factor=7200.0 / wall,
        peak_rss_mib=float(rss),
        info_peak_rss_mib=float(info_rss),
    )
    assert rss <= 400


def test_verify_limits_twenty_minutes(logs: dict[str, Path], baseline: list[str]) -> None:
    """verify-limits with --joints-out of a 20-minute log, streamed on two cores, beside the baseline
    (whole-log, one core)."""
    demo = str(ROOT / "fixtures" / "demo.toml")
    d = logs["dir"]
    common = ["--config", demo, "--force", "--quiet", "--no-advice"]
    new = [
        MIRRORKIT,
        "verify-limits",
        str(logs["20min"]),
        "--joints-out",
        str(d / "j.csv"),
        "--report",
        str(d / "r.json"),
        *common,
    ]
    old = [
        *baseline,
        "verify-limits",
        str(logs["20min"]),
        "--joints-out",
        str(d / "jo.csv"),
        "--config",
        demo,
        "--force",
        "--quiet",
    ]
    _run(new, ok=(0, 1)), _run(old, ok=(0, 1))  # warm numba's caches (both trees)
    (t_new, rss_new), (t_old, rss_old) = _run(new, ok=(0, 1)), _run(old, ok=(0, 1))
    report(
        "verify-limits 20 min --joints-out",
        wall_s=t_new,
        realtime_factor=1200.0 / t_new,
        peak_rss_mib=float(rss_new),
        baseline_wall_s=t_old,
        baseline_realtime_factor=1200.0 / t_old,
        baseline_peak_rss_mib=float(rss_old),
        speedup=t_old / t_new,
    )
    assert rss_new < rss_old


def test_verify_limits_two_hours_in_bounded_memory(logs: dict[str, Path]) -> None:
    d = logs["dir"]
    args = [MIRRORKIT, "verify-limits", str(logs["2h"]), "--joints-out", str(d / "long_joints.csv")]
    args += ["--report", str(d / "long.json"), "--config", str(ROOT / "fixtures" / "demo.toml")]
    wall, rss = _run([*args, "--force", "--quiet", "--no-advice"], ok=(0, 1))
    (d / "long_joints.csv").unlink()
    report(
        "verify-limits 2 h --joints-out", wall_s=wall, realtime_factor=7200.0 / wall, peak_rss_mib=float(rss)
    )
    assert rss <= 400


def _cpu(args: list[str], ok: tuple[int, ...] = (0, 1)) -> tuple[float, float]:
    """Wall clock and CPU time (user + system, of the command and its children) [s] of one run."""
    before = os.times()
    wall, _ = _run(args, ok=ok)
    after = os.times()
    return wall, (after.children_user - before.children_user) + (
        after.children_system - before.children_system
    )


def test_eight_logs_two_jobs(tmp_path: Path) -> None:
    """8 five-minute logs: ``--jobs 2`` against the same logs in sequence, as the issue measured
    them (one ``verify-limits`` command after the other), and against ``--jobs 1`` (one batch
    worker, whose verify already runs its IK and its dynamics on two threads)."""
    logs = tmp_path / "logs"
    logs.mkdir()
    for k in range(8):
        _long_log(logs / f"take{k}.csv", 5.0)
    args = [MIRRORKIT, "verify-limits", str(logs), "--config", DEMO, "--quiet", "--force"]
    _run([*args, "--out-dir", str(tmp_path / "warm"), "--jobs", "1"], ok=(0, 1))
    # The files a batch writes for each log (a report and its Markdown), one command each.
    one = [
        [
            MIRRORKIT,
            "verify-limits",
            str(log),
            "--config",
            DEMO,
            "--quiet",
            "--force",
            "--report",
            str(tmp_path / f"{log.stem}.json"),
            "--markdown",
            str(tmp_path / f"{log.stem}.md"),
        ]
        for log in sorted(logs.glob("*.csv"))
    ]
    loop = min(sum(_run(a, ok=(0, 1))[0] for a in one) for _ in range(2))
    seq, seq_cpu = min(_cpu([*args, "--out-dir", str(tmp_path / "seq"), "--jobs", "1"]) for _ in range(2))
    par, par_cpu = min(_cpu([*args, "--out-dir", str(tmp_path / "par"), "--jobs", "2"]) for _ in range(2))
    report(
        "verify-limits 8 x 5 min",
        commands_in_sequence_s=loop,
        jobs1_s=seq,
        jobs1_cpu_s=seq_cpu,
        jobs2_s=par,
        jobs2_cpu_s=par_cpu,
        ratio_to_sequence=par / loop,
        ratio_to_jobs1=par / seq,
    )
    assert par <= 0.6 * loop


def test_first_verify_limits_with_a_fresh_cache(tmp_path: Path) -> None:
    log = _long_log(tmp_path / "minute.csv", 1.0)
    args = [MIRRORKIT, "verify-limits", str(log), "--config", DEMO, "--quiet", "--force"]
    args += ["--report", str(tmp_path / "r.json"), "--joints-out", str(tmp_path / "j.csv")]
    cold_env = {**os.environ, "NUMBA_CACHE_DIR": tempfile.mkdtemp(dir=tmp_path)}
    cold, _ = _run(args, env=cold_env, ok=(0, 1))
    warm_env = {**os.environ, "NUMBA_CACHE_DIR": tempfile.mkdtemp(dir=tmp_path)}
    setup, _ = _run([sys.executable, "-m", "mirrorkit.cli.warmup"], env=warm_env)
    first, _ = _run(args, env=warm_env, ok=(0, 1))
    shutil.rmtree(cold_env["NUMBA_CACHE_DIR"])
    report("first verify-limits, 1 min", cold_s=cold, setup_warmup_s=setup, after_setup_s=first)
    assert first <= 10.0
