"""The recording of a minute of 1 kHz pipeline: seconds to render it (beyond the pipeline itself)
and megabytes of ``.rrd``, against the targets of 3 s and 40 MB at the default 3D rate; and
``mirrorkit render`` as a whole command on 1, 20 and 120 minutes of a 100 Hz log, streamed: wall
clock and peak RSS, at most 600 MiB on 2 hours (issue 10)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from benchutil import best_of, report
from motion import occlusions, reach_and_grasp
from test_bench_pipeline import _long_log
from test_bench_streaming import DEMO, MIRRORKIT, _run
from writers_vicon import write_nexus_segments_csv

from mirrorkit import pipeline
from mirrorkit.config import CheckParams, RobotSpec, VerifyConfig
from mirrorkit.core.stream import Selection
from mirrorkit.motion.ik import IKParams
from mirrorkit.motion.retarget import Calibration
from mirrorkit.reporting.recording import render_recording
from mirrorkit.reporting.rerun_layout import DEFAULT_RATE_3D_HZ
from mirrorkit.robot.dynamics import ImpedanceParams
from mirrorkit.upsampling.params import UpsampleParams

SECONDS = 60.0
PERIOD_S = 9.0  # the fixtures' reach, grasp and return, repeated: it starts and ends at rest
BUDGET_S = 3.0
BUDGET_MB = 40.0
#: Peak RSS of ``mirrorkit render`` of a 2-hour 100 Hz log (issue 10) [MiB].
BUDGET_RSS_MIB = 600


def minute_log(path: Path) -> Path:
    """A 100 Hz VICON Nexus log of ``SECONDS`` of reaching and grasping, as the fixtures are made."""
    _, p, q = reach_and_grasp(100, duration_s=PERIOD_S, seed=21)
    reps = int(np.ceil(SECONDS / PERIOD_S))
    n = int(round(SECONDS * 100))
    p, q = np.tile(p, (reps, 1))[:n], np.tile(q, (reps, 1))[:n]
    valid = occlusions(np.arange(n, dtype=np.int64) * 10_000_000, [(20.0, 20.3), (41.5, 41.6)])
    return write_nexus_segments_csv(path, None, p, q, valid, subject="Hand", segment="Hand")


def test_render_a_minute(tmp_path: Path) -> None:
    config = VerifyConfig(
        UpsampleParams(omega_max_rad_s=1.0, v_max_m_s=0.5, alpha_max_rad_s2=10, a_max_m_s2=5),
        Calibration(mirror=True, scale=0.5),
        RobotSpec(),
        {},
        IKParams(),
        ImpedanceParams(),
        CheckParams(),
    )
    log = minute_log(tmp_path / "minute.csv")
    run = pipeline.verify(log, Selection(subject="Hand"), config, keep_stage1=True)
    out = tmp_path / "minute.rrd"
    render_recording(run, out, force=True)  # import rerun and warm up outside the timing

    seconds = best_of(lambda: render_recording(run, out, force=True), repeat=3)
    stats = render_recording(run, out, force=True)
    size_mb = out.stat().st_size / 1e6
    sparse = render_recording(run, tmp_path / "sparse.rrd", rate_3d_hz=25.0)
    full = render_recording(run, tmp_path / "full.rrd", rate_3d_hz=1000.0)
    report(
        "render",
        seconds=seconds,
        size_mb=size_mb,
        mb_at_25_hz=sparse.size_bytes / 1e6,
        mb_at_1000_hz=full.size_bytes / 1e6,
        samples=str(len(run.trajectory)),
        rows=str(stats.rows),
        rate_3d_hz=DEFAULT_RATE_3D_HZ,
    )
    assert len(run.trajectory) >= SECONDS * 1000 - 10
    assert seconds <= BUDGET_S
    assert size_mb <= BUDGET_MB


@pytest.mark.parametrize("minutes", [1, 20, 120])
def test_render_streamed_in_bounded_memory(tmp_path: Path, minutes: int) -> None:
    """``mirrorkit render`` of ``minutes`` of a 100 Hz Nexus log (fresh process, start-up included,
    numba's cache warm): the peak RSS does not grow with the log (the reader's transient aside)."""
    log = _long_log(tmp_path / f"log_{minutes}.csv", float(minutes))
    out = tmp_path / "long.rrd"
    args = [MIRRORKIT, "render", str(log), "--config", DEMO, "-o", str(out), "--force", "--quiet"]
    wall, rss = _run(args, ok=(0, 1))  # 1: a check failed, the recording is written
    size_mb = out.stat().st_size / 1e6
    out.unlink()
    _, info_rss = _run([MIRRORKIT, "info", str(log)])
    report(
        f"render {minutes} min",
        wall_s=wall,
        realtime_factor=60.0 * minutes / wall,
        peak_rss_mib=float(rss),
        info_peak_rss_mib=float(info_rss),
        size_mb=size_mb,
    )
    assert rss <= BUDGET_RSS_MIB
