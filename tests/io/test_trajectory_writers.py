"""The trajectory writers: today's CSV bytes, NPZ as numpy writes it, MCAP read back by the mcap
library, rosbags and mirrorkit's own reader; and the same bytes however the samples are cut."""

from __future__ import annotations

import io
import itertools
import json
import zipfile
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from mirrorkit.io import mcap_write
from mirrorkit.io.outputs import CSV_HEADER, MCAP_TOPIC, open_trajectory, write_trajectory


def _traj(n: int = 3000, seed: int = 0) -> SimpleNamespace:
    rng = np.random.default_rng(seed)
    q = rng.normal(size=(n, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    p = rng.normal(size=(n, 3))
    p[:5] = [[0.0, -0.0, 1e-300], [1e300, 3.0, -2.0], [123456789012.5, 0.1, 1e-5], [0, 0, 0], [1, 1, 1]]
    return SimpleNamespace(
        t_ns=1_700_000_000_123_456_789 + np.arange(n, dtype=np.int64) * 1_000_000,
        p=p,
        q=q,
        v=rng.normal(size=(n, 3)) * 1e-3,
        w=rng.normal(size=(n, 3)),
    )


def _piece(tr: SimpleNamespace, a: int, b: int) -> SimpleNamespace:
    return SimpleNamespace(**{k: getattr(tr, k)[a:b] for k in ("t_ns", "p", "q", "v", "w")})


def _old_csv(traj: SimpleNamespace) -> bytes:
    """The CSV as mirrorkit wrote it before the compiled formatter."""
    values = np.hstack([traj.p, traj.q, traj.v, traj.w])
    body = np.char.add(traj.t_ns.astype(str), ",")
    rows = [",".join(f"{x:.12g}" for x in row) for row in values]
    return (CSV_HEADER + "\n" + "".join(f"{a}{b}\n" for a, b in zip(body, rows, strict=True))).encode()


def test_csv_bytes_are_todays(tmp_path: Path) -> None:
    tr = _traj()
    write_trajectory(tmp_path / "a.csv", tr, {})
    assert (tmp_path / "a.csv").read_bytes() == _old_csv(tr)


@pytest.mark.parametrize("suffix", [".csv", ".npz", ".mcap"])
def test_pieces_of_any_size_give_the_same_bytes(tmp_path: Path, suffix: str) -> None:
    tr = _traj(20_000)
    meta = {"upsample": {"rate_hz": 1000}, "stats": {"delay_s": 0.05}}
    write_trajectory(tmp_path / f"whole{suffix}", tr, meta)
    cuts = [0, 1, 2, 997, 8191, 8192, 8193, 12_345, 19_999, 20_000]
    with open_trajectory(tmp_path / f"cut{suffix}", 20_000) as out:
        for a, b in itertools.pairwise(cuts):
            out.write(_piece(tr, a, b))
        out.finish(meta)
    assert (tmp_path / f"cut{suffix}").read_bytes() == (tmp_path / f"whole{suffix}").read_bytes()


def test_npz_members_are_what_numpy_savez_writes(tmp_path: Path) -> None:
    tr = _traj(5000)
    meta = {"a": [1, 2], "b": "é"}
    ours = tmp_path / "ours.npz"
    write_trajectory(ours, tr, meta)
    buf = io.BytesIO()
    meta_array = np.array(json.dumps(meta, sort_keys=True))
    np.savez(buf, t_ns=tr.t_ns, p=tr.p, q=tr.q, v=tr.v, w=tr.w, meta=meta_array)
    with zipfile.ZipFile(ours) as a, zipfile.ZipFile(buf) as b:
        assert a.testzip() is None  # every CRC holds
        assert a.namelist() == b.namelist()
        for name in a.namelist():
            assert a.read(name) == b.read(name), name
    with np.load(ours) as z:
        np.testing.assert_array_equal(z["p"], tr.p)
        assert json.loads(str(z["meta"])) == meta
    write_trajectory(tmp_path / "again.npz", tr, meta)
    assert (tmp_path / "again.npz").read_bytes() == ours.read_bytes()  # no clock in the file


def test_mcap_is_read_back_by_the_mcap_library(tmp_path: Path) -> None:
    from mcap.reader import make_reader
    from mcap.stream_reader import StreamReader
    from mcap_ros2.decoder import DecoderFactory

    tr = _traj(20_000)
    out = tmp_path / "a.mcap"
    write_trajectory(out, tr, {"k": 1})
    with out.open("rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        assert summary is not None and summary.statistics is not None
        assert summary.statistics.message_count == 20_000
        assert len(summary.chunk_indexes) == -(-20_000 // mcap_write.MESSAGES_PER_CHUNK)
        (channel,) = summary.channels.values()
        assert channel.topic == MCAP_TOPIC
        assert summary.schemas[channel.schema_id].name == "geometry_msgs/msg/PoseStamped"
        decoded = list(reader.iter_decoded_messages())
        (meta,) = list(reader.iter_metadata())
    assert json.loads(meta.metadata["parameters"]) == {"k": 1}
    assert len(decoded) == 20_000
    for i in (0, 1, 8191, 8192, 19_999):
        _, _, message, pose = decoded[i]
        assert message.log_time == message.publish_time == tr.t_ns[i]
        assert message.sequence == i
        assert pose.header.stamp.sec * 1_000_000_000 + pose.header.stamp.nanosec == tr.t_ns[i]
        o = pose.pose.orientation
        np.testing.assert_array_equal([o.w, o.x, o.y, o.z], tr.q[i])
    # A linear read, checking every chunk's CRC, meets every record in order.
    with out.open("rb") as f:
        records = list(StreamReader(f, skip_magic=False, validate_crcs=True).records)
    assert sum(type(r).__name__ == "Message" for r in records) == 20_000


def test_mcap_is_read_back_by_mirrorkit(tmp_path: Path) -> None:
    from mirrorkit.io import read_log

    tr = _traj(1000)
    out = tmp_path / "a.mcap"
    write_trajectory(out, tr, {})
    contents = read_log(out)
    np.testing.assert_array_equal(contents.stream.t_ns, tr.t_ns)
    np.testing.assert_array_equal(contents.stream.p, tr.p)
    np.testing.assert_array_equal(contents.stream.q, tr.q)


def test_a_writer_left_unfinished_leaves_no_file(tmp_path: Path) -> None:
    with pytest.raises(RuntimeError, match="without finish"), open_trajectory(tmp_path / "a.npz", 10) as out:
        out.write(_piece(_traj(10), 0, 10))
    with (
        pytest.raises(ValueError, match="5 samples written, 10 announced"),
        open_trajectory(tmp_path / "b.csv", 10) as out,
    ):
        out.write(_piece(_traj(10), 0, 5))
        out.finish({})
    assert list(tmp_path.iterdir()) == []
