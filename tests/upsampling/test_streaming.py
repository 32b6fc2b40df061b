"""Streamed up-sampling: the output written piece by piece is byte for byte the whole-log output,
for every format and any chunk size, and its statistics are those of :func:`upsample`."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from conftest import FIXTURES

from mirrorkit import pipeline
from mirrorkit.core.errors import UsageError
from mirrorkit.core.stream import PoseStream, Selection, Source
from mirrorkit.io.outputs import write_trajectory
from mirrorkit.upsampling.params import UpsampleParams
from mirrorkit.upsampling.streamed import StreamedUpsample
from mirrorkit.upsampling.trajectory import Trajectory
from mirrorkit.upsampling.upsampler import upsample

LOG = FIXTURES / "hand_nexus.csv"
SELECT = Selection(subject="Hand")
PARAMS = UpsampleParams(alpha_max_rad_s2=25.0, a_max_m_s2=13.0)


@pytest.fixture(scope="module")
def whole(tmp_path_factory: pytest.TempPathFactory) -> dict[str, bytes]:
    """The files written from the whole log in memory (upsample_log + write_trajectory)."""
    run = pipeline.upsample_log(LOG, SELECT, PARAMS)
    d = tmp_path_factory.mktemp("whole")
    out = {}
    for suffix in (".csv", ".npz", ".mcap"):
        write_trajectory(d / f"a{suffix}", run.result.trajectory, run.meta(PARAMS))
        out[suffix] = (d / f"a{suffix}").read_bytes()
    return out


def _one_second() -> int:
    rate = pipeline.inspect(LOG, SELECT).rate.rate_hz
    assert rate is not None
    return round(rate)


@pytest.mark.parametrize("suffix", [".csv", ".npz", ".mcap"])
@pytest.mark.parametrize("chunk", ["1 s", 997, None])
@pytest.mark.parametrize("keep", [None, 0, 50_000])  # kept (the default bound), run again, let go midway
def test_streamed_file_is_the_whole_log_file(
    tmp_path: Path, whole: dict[str, bytes], suffix: str, chunk: str | int | None, keep: int | None
) -> None:
    chunk_samples = _one_second() if chunk == "1 s" else chunk
    assert chunk_samples is None or isinstance(chunk_samples, int)
    out = tmp_path / f"s{suffix}"
    pipeline.upsample_to_file(LOG, SELECT, PARAMS, out, chunk_samples=chunk_samples, keep_bytes=keep)
    assert out.read_bytes() == whole[suffix]


def _gappy_stream() -> PoseStream:
    """A moving pose at 50 Hz with a 3 s gap and a rejected outlier: long output blocks, findings."""
    t = np.concatenate([np.arange(200), np.arange(350, 600)]).astype(np.int64) * 20_000_000
    angle = 0.01 * np.arange(t.size)
    p = np.column_stack([0.1 * np.sin(angle), 0.05 * np.cos(angle), 0.02 * angle])
    q = np.column_stack([np.cos(angle / 2), np.zeros(t.size), np.zeros(t.size), np.sin(angle / 2)])
    p[100] += 2.0  # an outlier
    return PoseStream.from_arrays(t, p, q, Source("mem", "test", "hand"))


@pytest.mark.parametrize("chunk_samples,max_ticks", [(1, 7), (13, 1000), (None, 64)])
@pytest.mark.parametrize("keep_bytes", [0, 10**9, 100_000])
def test_streamed_statistics_and_pieces_are_those_of_upsample(
    chunk_samples: int | None, max_ticks: int, keep_bytes: int
) -> None:
    stream = _gappy_stream()
    ref = upsample(stream, PARAMS)
    streamed = StreamedUpsample(stream, PARAMS, chunk_samples=chunk_samples, max_ticks=max_ticks)
    samples = streamed.measure(keep_bytes=keep_bytes)
    assert (streamed._kept is not None) == (keep_bytes == 10**9)  # kept whole, or not at all
    pieces: list[Trajectory] = []
    summary = streamed.run(pieces.append)
    assert samples == len(ref.trajectory)
    assert max(len(p) for p in pieces[:-1]) <= max_ticks  # the last is the tail, a few seconds at most
    joined = Trajectory.concatenate(pieces)
    for name in ("t_ns", "p", "q", "v", "w"):
        np.testing.assert_array_equal(getattr(joined, name), getattr(ref.trajectory, name))
    assert summary.stats == ref.stats
    assert summary.stats.outliers_rejected == 1 and summary.stats.delay_s > 0
    assert summary.findings == ref.findings


def test_unknown_output_type_is_refused_before_any_work(tmp_path: Path) -> None:
    with pytest.raises(UsageError, match="unknown output type"):
        pipeline.upsample_to_file(tmp_path / "missing-log.csv", SELECT, PARAMS, tmp_path / "a.txt")
