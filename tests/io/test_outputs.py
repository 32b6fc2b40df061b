"""Writers: the file formats of docs/formats.md, atomic replacement, no overwrite without force."""

from __future__ import annotations

import json
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from mirrorkit.core.errors import OutputError, UsageError
from mirrorkit.io.outputs import CSV_HEADER, MCAP_TOPIC, atomic_output, write_trajectory
from mirrorkit.io.trajectory_csv import read_table


def _traj(n: int = 200, t0: int = 1_700_000_000_123_456_789) -> SimpleNamespace:
    rng = np.random.default_rng(0)
    q = rng.normal(size=(n, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    return SimpleNamespace(
        t_ns=t0 + np.arange(n, dtype=np.int64) * 1_000_000,
        p=rng.normal(size=(n, 3)),
        q=q,
        v=rng.normal(size=(n, 3)),
        w=rng.normal(size=(n, 3)),
    )


def test_csv_round_trip_keeps_exact_stamps(tmp_path: Path) -> None:
    tr = _traj()
    out = tmp_path / "a.csv"
    write_trajectory(out, tr, {})
    assert out.read_text().splitlines()[0] == CSV_HEADER
    back = read_table(out)
    np.testing.assert_array_equal(back.t_ns, tr.t_ns)
    for name in "pqvw":
        np.testing.assert_allclose(getattr(back, name), getattr(tr, name), rtol=1e-11, atol=1e-12)


def test_npz_holds_arrays_and_meta(tmp_path: Path) -> None:
    tr = _traj()
    out = tmp_path / "a.npz"
    write_trajectory(out, tr, {"omega_max_rad_s": 2.0})
    with np.load(out) as z:
        np.testing.assert_array_equal(z["t_ns"], tr.t_ns)
        np.testing.assert_array_equal(z["q"], tr.q)
        assert json.loads(str(z["meta"])) == {"omega_max_rad_s": 2.0}


def test_mcap_is_read_back_by_rosbags_as_pose_stamped(tmp_path: Path) -> None:
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    tr = _traj(50)
    out = tmp_path / "a.mcap"
    write_trajectory(out, tr, {})
    with AnyReader([out], default_typestore=get_typestore(Stores.ROS2_HUMBLE)) as reader:
        (conn,) = reader.connections
        assert (conn.topic, conn.msgtype) == (MCAP_TOPIC, "geometry_msgs/msg/PoseStamped")
        msgs = [reader.deserialize(raw, conn.msgtype) for _, _, raw in reader.messages()]
    assert len(msgs) == 50
    for i, m in enumerate(msgs):
        assert m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec == tr.t_ns[i]
        o = m.pose.orientation
        np.testing.assert_array_equal([m.pose.position.x, m.pose.position.y, m.pose.position.z], tr.p[i])
        np.testing.assert_array_equal([o.w, o.x, o.y, o.z], tr.q[i])


def test_existing_output_is_refused_without_force_and_left_intact(tmp_path: Path) -> None:
    out = tmp_path / "a.npz"
    out.write_bytes(b"precious")
    with pytest.raises(OutputError, match=r"a.npz: output exists; pass --force"):
        write_trajectory(out, _traj(), {})
    assert out.read_bytes() == b"precious"
    write_trajectory(out, _traj(), {}, force=True)
    assert out.read_bytes() != b"precious"


def test_failed_write_leaves_no_partial_file(tmp_path: Path) -> None:
    out = tmp_path / "a.csv"
    with pytest.raises(RuntimeError), atomic_output(out) as tmp:
        tmp.write_text("half")
        raise RuntimeError("disk full")
    assert list(tmp_path.iterdir()) == []


def test_input_is_never_written_even_with_force(tmp_path: Path) -> None:
    src = tmp_path / "log.csv"
    src.write_text("data")
    with pytest.raises(OutputError, match="output is the input file"):
        write_trajectory(src, _traj(), {}, force=True, inputs=(src,))
    assert src.read_text() == "data"


def test_unknown_suffix_is_refused(tmp_path: Path) -> None:
    with pytest.raises(UsageError, match=r"unknown output type \.txt; use a \.csv, \.npz or \.mcap file"):
        write_trajectory(tmp_path / "a.txt", _traj(), {})
