"""``info`` reports the outliers that ``upsample`` rejects (single-frame 180° flips among them):
:func:`mirrorkit.upsampling.outliers.gate_outliers` against the up-sampler's own gate, on random logs and on
a VICON Tracker file read by both commands."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from conftest import FIXTURES
from reference_upsample import random_log

from mirrorkit.cli.main import cli
from mirrorkit.core import quat
from mirrorkit.core.stream import PoseStream
from mirrorkit.upsampling.outliers import gate_outliers
from mirrorkit.upsampling.params import UpsampleParams
from mirrorkit.upsampling.upsampler import upsample

sys.path.insert(0, str(FIXTURES))
from writers_vicon import write_tracker_csv


def _flipped_motion(n: int, flips: list[int], rate_hz: float = 100.0) -> tuple[np.ndarray, ...]:
    """A slow turn and reach, with the orientation turned 180° (about x) on single frames ``flips``."""
    t = np.linspace(0, 1, n)
    p = np.column_stack([0.2 * t, 0.1 * np.sin(3 * t), 1.0 + 0 * t])
    q = quat.from_rotvec(np.column_stack([0 * t, 0 * t, 0.8 * t]))
    q[flips] = quat.multiply(q[flips], [0.0, 1.0, 0.0, 0.0])
    t_ns = (np.arange(n) * (1e9 / rate_hz)).astype(np.int64) + 5_000_000_000
    return t_ns, p, q


@pytest.mark.parametrize("seed", range(40))
def test_the_gate_of_info_is_the_up_samplers(seed: int) -> None:
    """Random logs (steps up to 3 rad and 0.3 m a sample, holds, invalid samples, sign flips): the
    samples ``info`` calls outliers are those the up-sampler rejects, at the same times."""
    rng = np.random.default_rng(seed)
    stream = random_log(rng, n=int(rng.integers(5, 300)))
    par = UpsampleParams(
        outlier_speed_m_s=float(rng.choice([1.0, 10.0, np.inf])),
        outlier_rate_rad_s=float(rng.choice([5.0, 50.0, np.inf])),
        max_gap_s=1e6,
    )
    found = gate_outliers(stream, par)
    rejected = upsample(stream, par).rejected_t_ns
    assert [f.t_ns for f in found] == rejected.tolist()
    assert all(f.code == "outlier" and "would be rejected as an outlier" in f.message for f in found)


def test_single_frame_flips_are_outliers_of_both() -> None:
    """A flip on one frame is an outlier; one held two frames is a jump that stays (the second
    frame agrees with the first), followed by both, and so is the way back."""
    single, held = [40, 90, 230], [150, 151]
    t, p, q = _flipped_motion(300, single + held)
    stream = PoseStream.from_arrays(t, p, q, random_log(np.random.default_rng(0)).source)
    found = gate_outliers(stream, UpsampleParams())
    assert [f.t_ns for f in found] == t[[40, 90, 150, 152, 230]].tolist()
    assert all("3.14 rad" in f.message for f in found)
    assert upsample(stream).rejected_t_ns.tolist() == [f.t_ns for f in found]


def test_info_reports_the_flips_that_upsample_rejects(tmp_path: Path) -> None:
    flips = [25, 26, 120, 200]
    _, p, q = _flipped_motion(260, flips)
    log = write_tracker_csv(tmp_path / "flips.csv", None, p, q)
    runner = CliRunner()
    result = runner.invoke(cli, ["info", str(log), "--json"])
    assert result.exit_code == 0, result.stderr
    (outlier,) = [f for f in json.loads(result.stdout)["findings"] if f["code"] == "outlier"]
    assert outlier["count"] == len(flips)
    assert outlier["message"].startswith("4 times; the first: a target 0.00135 m and 3.14 rad")
    text = runner.invoke(cli, ["info", str(log)])
    assert text.exit_code == 0 and "outlier" in text.stdout
    out = tmp_path / "up.csv"
    result = runner.invoke(cli, ["upsample", str(log), "-o", str(out)])
    assert result.exit_code == 0, result.stderr
    assert "outlier" in result.stderr and "4 times" in result.stderr
    # A clean log says nothing of outliers.
    _, p, q = _flipped_motion(260, [])
    clean = write_tracker_csv(tmp_path / "clean.csv", None, p, q)
    result = runner.invoke(cli, ["info", str(clean), "--json"])
    assert not [f for f in json.loads(result.stdout)["findings"] if f["code"] == "outlier"]
