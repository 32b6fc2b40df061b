"""Soak of the advice's check on long logs (issue 21, item 4): random failing logs of 90 s, whose
commands are longer than ``advice.FULL_CHECK_MAX_SAMPLES``, so that a value is checked on the whole
log at 100 Hz and at 1 kHz on the stretches nearest a limit only; every command the advice prints
as passing is then run in full (``verify-limits --no-advice``) and must pass.

The logs are ``test_advice._random_log(seed)``: 1 to 3 reaches and 0 to 2 turns on a slow wander.
``MIRRORKIT_SOAK_ADVICE_LOGS`` sets the count (default 10; ``make soak``: 90).
"""

from __future__ import annotations

import json
import shlex
import time
from pathlib import Path

from benchutil import report
from click.testing import CliRunner
from soak import env_count
from test_advice import _random_log

from mirrorkit.cli.main import cli

LOGS = env_count("MIRRORKIT_SOAK_ADVICE_LOGS", 10)


def test_soak_advice_checked_on_stretches_passes_in_full(tmp_path: Path) -> None:
    runner = CliRunner()
    failing = suggested = on_stretches = 0
    wrong: list[tuple[int, str]] = []
    began = time.perf_counter()
    for seed in range(LOGS):
        log = _random_log(tmp_path / f"random{seed}.csv", seed)
        out = tmp_path / f"random{seed}.json"
        done = runner.invoke(cli, ["verify-limits", str(log), "--report", str(out), "--quiet"])
        assert done.exit_code in (0, 1), (seed, done.stderr)
        if done.exit_code == 0:
            continue
        failing += 1
        for s in json.loads(out.read_text())["advice"]["suggestions"]:
            if not s["passed"]:
                continue
            suggested += 1
            on_stretches += "stretch" in s["checked"]
            again = runner.invoke(
                cli, ["verify-limits", *shlex.split(s["command"])[2:], "--no-advice", "--quiet"]
            )
            if again.exit_code != 0:
                wrong.append((seed, s["command"]))
        log.unlink()
    report(
        f"advice checked on stretches, {LOGS} random 90 s logs",
        failing_logs=float(failing),
        suggestions=float(suggested),
        checked_on_stretches=float(on_stretches),
        failing_in_full=float(len(wrong)),
        wall_s=time.perf_counter() - began,
    )
    assert not wrong, wrong
    assert on_stretches == suggested > 0
