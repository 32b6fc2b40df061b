"""The figures of ``verify-limits --plots`` for a 20-minute log (1.2 million command samples):
≤ 2 s beyond the run (issue 14), measured side by side with the run itself in one warm process;
and the command's wall clock with and without ``--plots`` (which adds importing matplotlib).

The figures' cost hardly grows with the log: every signal is reduced to a min/max envelope of
``plots.ENVELOPE_COLUMNS`` columns before matplotlib sees it, so a 20-minute log draws about as
fast as a 10-second one (both are reported).
"""

from __future__ import annotations

import time
from pathlib import Path

import pytest
from benchutil import best_of, report
from test_bench_pipeline import MIRRORKIT, _long_log, _wall

from mirrorkit import pipeline
from mirrorkit.config import CheckParams, RobotSpec, VerifyConfig, build, load_config
from mirrorkit.core.stream import Selection
from mirrorkit.motion.ik import IKParams
from mirrorkit.motion.retarget import Calibration
from mirrorkit.reporting import plots
from mirrorkit.reporting.report import build_report
from mirrorkit.robot.dynamics import ImpedanceParams
from mirrorkit.upsampling.params import UpsampleParams

ROOT = Path(__file__).resolve().parents[2]


def _config() -> VerifyConfig:
    cfg = load_config(ROOT / "fixtures" / "demo.toml")
    return VerifyConfig(
        build(UpsampleParams, "upsample", cfg, {}),
        build(Calibration, "retarget", cfg, {}),
        build(RobotSpec, "robot", cfg, {}),
        {},
        IKParams(),
        ImpedanceParams(),
        CheckParams(),
    )


@pytest.mark.parametrize("minutes", [20.0])
def test_figures_of_a_twenty_minute_log(tmp_path: Path, minutes: float) -> None:
    config = _config()
    short = pipeline.verify(ROOT / "fixtures" / "hand_nexus.csv", Selection(subject="Hand"), config)
    t0 = time.perf_counter()
    plots.verify_figures(short, build_report(short))  # the first figures: imports matplotlib
    first_s = time.perf_counter() - t0
    short_s = best_of(lambda: plots.verify_figures(short, build_report(short)))

    log = _long_log(tmp_path / "long.csv", minutes)
    t0 = time.perf_counter()
    run = pipeline.verify(log, Selection(), config)
    run_s = time.perf_counter() - t0
    rep = build_report(run)
    figures_s = best_of(lambda: plots.verify_figures(run, rep))
    size = sum(len(svg) for _, _, svg in plots.verify_figures(run, rep))
    report(
        f"figures of a {minutes:g}-minute log",
        samples=str(len(run.joints)),
        run_s=run_s,
        figures_s=figures_s,
        figures_over_run=figures_s / run_s,
        figures_10s_log_s=short_s,
        first_figures_s=first_s,
        svg_bytes=str(size),
    )
    assert figures_s <= 2.0


def test_the_command_with_and_without_plots(tmp_path: Path) -> None:
    args = [MIRRORKIT, "verify-limits", str(ROOT / "fixtures" / "hand_nexus.csv"), "--subject", "Hand"]
    args += ["--config", str(ROOT / "fixtures" / "demo.toml"), "--quiet", "--force"]
    args += ["--report", str(tmp_path / "r.json")]
    _wall(args, repeat=1)  # warm the numba caches
    _wall([*args, "--plots", str(tmp_path / "figures")], repeat=1)
    without = _wall(args)
    with_plots = _wall([*args, "--plots", str(tmp_path / "figures")])
    report(
        "verify-limits of a 10 s log, with --plots",
        without_s=without,
        with_s=with_plots,
        extra_s=with_plots - without,
    )
