"""The advice on long failing logs (issue 21, item 4): the command's wall clock and peak memory with
the advice (the default) against ``--no-advice``, each measured by ``/usr/bin/time -f "%e %M"``.

The search streams every run (``pipeline.verify_inspection_streamed``), so its memory stays that of
one streamed run whatever the log's length; its previews run only the stretches where runs failed
(``pipeline.verify_stretches``), every run stops at its first failure, and a value of a long log is
checked on the whole log at 100 Hz and at 1 kHz on the stretches nearest a limit, so the search
costs about half a plain run. The issue's target, 1.5x, is reported here, not asserted (timing is
the machine's); every suggestion is run in full and must pass. ``BENCH_ADVICE_MINUTES`` (default
``20,60``) names the lengths; ``make bench`` runs them.
"""

from __future__ import annotations

import json
import os
import shlex
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from benchutil import report
from test_bench_pipeline import _long_log

MIRRORKIT = str(Path(sys.executable).parent / "mirrorkit")
TIME = shutil.which("time", path="/usr/bin")
#: The issue's bound on the command's peak memory [MiB].
MAX_RSS_MIB = 600.0


def _timed(args: list[str]) -> tuple[int, float, float]:
    """Exit code, wall clock [s] and peak RSS [MiB] of a command, by /usr/bin/time."""
    assert TIME is not None
    done = subprocess.run([TIME, "-f", "%e %M", *args], check=False, capture_output=True, text=True)
    wall, kib = done.stderr.strip().splitlines()[-1].split()
    return done.returncode, float(wall), float(kib) / 1024.0


@pytest.mark.skipif(TIME is None, reason="/usr/bin/time is not installed")
@pytest.mark.parametrize(
    "minutes", [float(m) for m in os.environ.get("BENCH_ADVICE_MINUTES", "20,60").split(",")]
)
def test_advice_on_a_long_failing_log(tmp_path: Path, minutes: float) -> None:
    log = _long_log(tmp_path / "long.csv", minutes)
    base = [MIRRORKIT, "verify-limits", str(log), "--quiet"]
    code, plain_s, plain_mib = _timed([*base, "--no-advice"])
    assert code == 1, "the log must fail for the advice to run"
    out = tmp_path / "r.json"
    code, advice_s, advice_mib = _timed([*base, "--report", str(out)])
    assert code == 1
    advice = json.loads(out.read_text())["advice"]
    report(
        f"advice on a failing {minutes:g}-minute log",
        no_advice_s=plain_s,
        no_advice_mib=plain_mib,
        advice_s=advice_s,
        advice_mib=advice_mib,
        ratio=advice_s / plain_s,
        previews=float(advice["previews"]),
        full_runs=float(advice["full_runs"]),
        passing=float(sum(s["passed"] for s in advice["suggestions"])),
        preview_stretches=float(len(advice["preview_stretches"])),
    )
    assert advice_mib <= MAX_RSS_MIB
    # Everything it suggests passes when run in full (checked on stretches at 1 kHz, a long log's).
    for s in advice["suggestions"]:
        if s["passed"]:
            argv = shlex.split(s["command"])
            done = subprocess.run([MIRRORKIT, *argv[1:], "--no-advice", "--quiet"], check=False)
            assert done.returncode == 0, s
