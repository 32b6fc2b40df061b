"""Reading never limits the pipeline: ≥ 200,000 pose samples/s from a large VICON CSV, a bag and an
MCAP file, side by side with a plain csv-module / straightforward rosbags / the ``mcap`` package's
own reader baseline in the same run."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest
from benchutil import best_of, report

from mirrorkit.core.stream import Selection
from mirrorkit.io import read_log

N = 200_000


def _motion(n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(0)
    t = np.arange(n, dtype=np.int64) * 10_000_000 + 1_700_000_000_000_000_000
    p = np.cumsum(rng.normal(0, 1e-3, (n, 3)), axis=0)
    q = rng.normal(size=(n, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    return t, p, q


def _baseline_nexus(path: Path) -> np.ndarray:
    """The straightforward way: csv module, row by row, floats, helical vector → quaternion."""
    from scipy.spatial.transform import Rotation

    with path.open(newline="", encoding="utf-8-sig") as f:
        rows = list(csv.reader(f))
    start = next(i for i, r in enumerate(rows) if r and r[0] == "Segments") + 5
    out = []
    for r in rows[start:]:
        if not r or not r[0]:
            break
        vals = [float(x) if x else np.nan for x in r[2:8]]
        out.append(vals)
    a = np.array(out)
    q = Rotation.from_rotvec(np.deg2rad(a[:, :3])).as_quat()
    return np.hstack([a[:, 3:] / 1000.0, q])


def _baseline_bag(path: Path) -> np.ndarray:
    """The straightforward way: rosbags AnyReader, deserialize every message."""
    from rosbags.highlevel import AnyReader

    out = []
    with AnyReader([path]) as reader:
        for conn, _, raw in reader.messages():
            m = reader.deserialize(raw, conn.msgtype)
            pos, o = m.pose.position, m.pose.orientation
            out.append((m.header.stamp.sec, m.header.stamp.nanosec, pos.x, pos.y, pos.z, o.x, o.y, o.z, o.w))
    return np.array(out)


def _baseline_mcap(path: Path, decode: bool = True) -> np.ndarray:
    """The ``mcap`` package's own reader: every message in log-time order, decoded by mcap_ros2
    (``decode``), or only cut out of the chunks (``iter_messages``: the raw bytes, the floor of
    any reader that goes through it)."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    out = []
    with path.open("rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        if not decode:
            return np.array([m.log_time for _, _, m in reader.iter_messages(topics=["/hand"])])
        for _, _, message, m in reader.iter_decoded_messages(topics=["/hand"]):
            pos, o = m.pose.position, m.pose.orientation
            out.append((message.log_time, pos.x, pos.y, pos.z, o.x, o.y, o.z, o.w))
    return np.array(out)


@pytest.fixture(scope="module")
def nexus_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    import writers_vicon

    _, p, q = _motion(N)
    path = tmp_path_factory.mktemp("bench") / "big_nexus.csv"
    return writers_vicon.write_nexus_segments_csv(path, None, p, q, with_devices_block=False)


@pytest.fixture(scope="module")
def ros1_bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    import writers_ros

    t, p, q = _motion(N)
    path = tmp_path_factory.mktemp("bench") / "big.bag"
    return writers_ros.write_ros1_bag(path, "/hand", "PoseStamped", t, p, q)


@pytest.fixture(scope="module", params=["none", "zstd"])
def mcap_file(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory) -> Path:
    import writers_ros

    t, p, q = _motion(N)
    path = tmp_path_factory.mktemp("bench") / f"big_{request.param}.mcap"
    return writers_ros.write_mcap_ros2(
        path, "/hand", "PoseStamped", t, p, q, tf_distractor=False, compression=request.param
    )


@pytest.fixture(scope="module")
def ros2_bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    import writers_ros

    t, p, q = _motion(N)
    path = tmp_path_factory.mktemp("bench") / "big_ros2"
    return writers_ros.write_ros2_bag(path, "/hand", "PoseStamped", t, p, q, storage="sqlite3")


def test_bench_nexus_csv(nexus_file: Path) -> None:
    sel = Selection(subject="Hand")
    t_ours = best_of(lambda: read_log(nexus_file, sel))
    t_base = best_of(lambda: _baseline_nexus(nexus_file), repeat=1)
    rate = N / t_ours
    report(
        "read nexus csv",
        samples=N,
        mirrorkit_s=t_ours,
        baseline_csv_module_s=t_base,
        samples_per_s=rate,
        speedup=t_base / t_ours,
    )
    assert rate >= 200_000


@pytest.mark.parametrize("which", ["ros1", "ros2-sqlite3"])
def test_bench_bag(which: str, ros1_bag: Path, ros2_bag: Path) -> None:
    path = ros1_bag if which == "ros1" else ros2_bag
    t_ours = best_of(lambda: read_log(path, Selection()))
    t_base = best_of(lambda: _baseline_bag(path), repeat=1)
    rate = N / t_ours
    report(
        f"read {which} bag PoseStamped",
        samples=N,
        mirrorkit_s=t_ours,
        baseline_rosbags_deserialize_s=t_base,
        samples_per_s=rate,
        speedup=t_base / t_ours,
    )
    assert rate >= 200_000


def test_bench_mcap(mcap_file: Path) -> None:
    """The chunk reader of mirrorkit/io/mcap.py (message indexes + numpy) against mcap's iterators."""
    ours = read_log(mcap_file, Selection())
    base = _baseline_mcap(mcap_file)
    assert len(ours.stream) == base.shape[0] == N
    np.testing.assert_array_equal(ours.stream.p, base[:, 1:4])  # the same messages, the same order
    t_ours = best_of(lambda: read_log(mcap_file, Selection()))
    t_raw = best_of(lambda: _baseline_mcap(mcap_file, decode=False), repeat=1)
    t_base = best_of(lambda: _baseline_mcap(mcap_file), repeat=1)
    rate = N / t_ours
    report(
        f"read mcap ({mcap_file.stem.removeprefix('big_')}) PoseStamped",
        samples=N,
        mirrorkit_s=t_ours,
        baseline_mcap_iter_messages_s=t_raw,
        baseline_mcap_ros2_decoded_s=t_base,
        samples_per_s=rate,
        speedup_vs_decoded=t_base / t_ours,
        speedup_vs_raw=t_raw / t_ours,
    )
    assert rate >= 200_000
    assert t_ours < t_base
