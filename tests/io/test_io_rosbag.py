"""ROS 1 and ROS 2 bag reader: round trips through the fixture writers for every type and storage,
the numpy fast path against rosbags' own deserializer, the real recordings, and a failure ladder in
which every bad input names the file, the place and a fix."""

from __future__ import annotations

import shutil
import sys
import tempfile
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from conftest import FIXTURES, assert_stream, random_poses, realdata
from hypothesis import given, settings
from hypothesis import strategies as st

from mirrorkit.core.errors import ConfigError, InputError, MirrorkitError, SelectionError
from mirrorkit.core.stream import Selection
from mirrorkit.io import read_log, rosbag, rosmsg

sys.path.insert(0, str(FIXTURES))
import writers_ros

TYPES = ("PoseStamped", "PoseWithCovarianceStamped", "TransformStamped", "Odometry", "TFMessage")
FORMATS = ("ros1", "ros2-sqlite3", "ros2-mcap")
T0_NS = 1_700_000_000_123_456_789


def _write(fmt: str, tmp_path: Path, msgtype: str, *args: Any, **kwargs: Any) -> Path:
    """Write a bag of ``fmt`` into tmp_path with the ROS writers."""
    if fmt == "ros1":
        return writers_ros.write_ros1_bag(tmp_path / "log.bag", "/pose", msgtype, *args, **kwargs)
    storage = fmt.split("-")[1]
    return writers_ros.write_ros2_bag(tmp_path / "bag", "/pose", msgtype, *args, storage=storage, **kwargs)


def _selection(msgtype: str) -> Selection:
    return Selection(frame="hand") if msgtype == "TFMessage" else Selection()


def _fmt_name(fmt: str) -> str:
    return "ros1-bag" if fmt == "ros1" else "ros2-bag"


# --- round trips -----------------------------------------------------------------------------------


@pytest.mark.parametrize("fmt", FORMATS)
@pytest.mark.parametrize("msgtype", TYPES)
def test_round_trip(tmp_path: Path, fmt: str, msgtype: str) -> None:
    t, p, q = random_poses(t0_ns=T0_NS)
    path = _write(fmt, tmp_path, msgtype, t, p, q, extra_topics=[("/chatter", "String")])
    contents = read_log(path, _selection(msgtype))
    assert_stream(contents, t, p, q)
    src = contents.stream.source
    assert contents.format == src.format == _fmt_name(fmt)
    assert src.path == str(path)
    full = writers_ros.full_type(msgtype)
    if msgtype == "TFMessage":
        assert (src.name, src.frame) == ("world->hand", "world")
        assert [(s.name, s.type, s.samples) for s in contents.streams] == [
            ("world->hand", full, 40),
            ("world->elbow", full, 40),
        ]
    else:
        assert (src.name, src.frame) == ("/pose", "world")
        assert [(s.name, s.type, s.samples) for s in contents.streams] == [("/pose", full, 40)]
    assert contents.findings == ()


@pytest.mark.parametrize("compression", ["bz2", "lz4"])
def test_ros1_compressed_chunks(tmp_path: Path, compression: str) -> None:
    t, p, q = random_poses(t0_ns=T0_NS)
    path = writers_ros.write_ros1_bag(
        tmp_path / "c.bag", "/pose", "PoseStamped", t, p, q, compression=compression
    )
    assert_stream(read_log(path), t, p, q)


@pytest.mark.parametrize("storage", ["sqlite3", "mcap"])
@pytest.mark.parametrize("compression", ["message", "file"])
def test_ros2_zstd_compressed(tmp_path: Path, storage: str, compression: str) -> None:
    t, p, q = random_poses(t0_ns=T0_NS)
    path = writers_ros.write_ros2_bag(
        tmp_path / "bag", "/pose", "Odometry", t, p, q, storage=storage, compression=compression
    )
    assert_stream(read_log(path), t, p, q)


def test_many_chunks_and_interleaved_topics(tmp_path: Path) -> None:
    """Several 64 KiB chunks, with a second pose topic interleaved: each topic gets its own samples."""
    t, p, q = random_poses(t0_ns=T0_NS, n=2000)
    path = writers_ros.write_ros1_bag(
        tmp_path / "big.bag", "/pose", "Odometry", t, p, q, extra_topics=[("/other", "PoseStamped")]
    )
    assert_stream(read_log(path, Selection(topic="/pose")), t, p, q)
    other = read_log(path, Selection(topic="/other")).stream
    np.testing.assert_array_equal(other.p, p + np.array([1.0, 0.0, 0.0]))


def test_tf_static_listed_but_not_chosen_automatically(tmp_path: Path) -> None:
    t, p, q = random_poses(t0_ns=T0_NS)
    path = _write("ros2-sqlite3", tmp_path, "TFMessage", t, p, q, tf_distractor=False, tf_static=True)
    contents = read_log(path)
    assert contents.stream.source.name == "world->hand"
    assert_stream(contents, t, p, q)
    assert [(s.name, s.samples) for s in contents.streams] == [("world->hand", 40), ("world->camera", 1)]
    static = read_log(path, Selection(topic="/tf_static"))
    assert (static.stream.source.name, len(static.stream)) == ("world->camera", 1)
    assert read_log(path, Selection(frame="camera")).stream.source.name == "world->camera"


@pytest.mark.parametrize("fmt", FORMATS)
def test_tf_pairs_need_a_frame(tmp_path: Path, fmt: str) -> None:
    t, p, q = random_poses(t0_ns=T0_NS)
    path = _write(fmt, tmp_path, "TFMessage", t, p, q, tf_static=True)
    with pytest.raises(SelectionError) as err:
        read_log(path)
    assert err.value.candidates == ("world->hand", "world->elbow")  # the static pair is not offered
    assert "2 pose streams found: world->hand, world->elbow; choose one with --frame" in str(err.value)
    elbow = read_log(path, Selection(topic="/pose", frame="elbow", parent="world")).stream
    np.testing.assert_array_equal(elbow.p, p + np.array([1.0, 0.0, 0.0]))


def test_tf_selection_errors(tmp_path: Path) -> None:
    t, p, q = random_poses(t0_ns=T0_NS)
    path = _write("ros1", tmp_path, "TFMessage", t, p, q, extra_topics=[("/hand", "PoseStamped")])
    with pytest.raises(SelectionError, match=r"--frame hand \(parent map\) matches none of the TF frames: "):
        read_log(path, Selection(frame="hand", parent="map"))
    with pytest.raises(SelectionError, match="--frame/--parent select TF transforms, but topic /hand holds"):
        read_log(path, Selection(topic="/hand", frame="hand"))
    assert read_log(path, Selection(frame="/hand")).stream.source.name == "world->hand"  # tf1-style slash


@pytest.mark.parametrize("wanted", ["pose", "/pose"])
def test_topic_with_or_without_leading_slash(tmp_path: Path, wanted: str) -> None:
    t, p, q = random_poses(t0_ns=T0_NS)
    path = writers_ros.write_ros1_bag(
        tmp_path / "s.bag", "pose", "PoseStamped", t, p, q, extra_topics=[("o", "Odometry")]
    )
    contents = read_log(path, Selection(topic=wanted))
    assert contents.stream.source.name == "pose"
    assert_stream(contents, t, p, q)


def test_header_stamps_zero_use_log_time(tmp_path: Path) -> None:
    t, p, q = random_poses(t0_ns=T0_NS)
    stamps = t.copy()
    stamps[:5] = 0
    path = _write("ros2-sqlite3", tmp_path, "PoseStamped", stamps, p, q, log_t_ns=t + 1000)
    contents = read_log(path)
    np.testing.assert_array_equal(contents.stream.t_ns[:5], t[:5] + 1000)
    np.testing.assert_array_equal(contents.stream.t_ns[5:], t[5:])
    (finding,) = contents.findings
    assert (finding.code, finding.count, finding.t_ns) == ("stamps_from_log_time", 5, int(t[0] + 1000))
    logged = read_log(path, Selection(time="log"))
    np.testing.assert_array_equal(logged.stream.t_ns, t + 1000)
    assert logged.findings == ()


def test_nan_is_invalid_and_zero_quaternion_is_read(tmp_path: Path) -> None:
    t, p, q = random_poses(t0_ns=T0_NS)
    p[3] = np.nan
    q[7] = 0.0
    contents = read_log(_write("ros1", tmp_path, "TransformStamped", t, p, q))
    s = contents.stream
    assert not s.valid[3] and s.valid[7] and s.valid.sum() == 39
    np.testing.assert_array_equal(s.q[7], [0.0, 0.0, 0.0, 0.0])
    assert [(f.code, f.count) for f in contents.findings] == [("non_finite_pose", 1)]


# --- the fast path against rosbags ------------------------------------------------------------------


def _reference(path: Path, topic: str) -> tuple[rosmsg.Poses, rosmsg.Poses]:
    """(numpy fast path, rosbags deserialization) of every message of ``topic``."""
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    with AnyReader([path], default_typestore=get_typestore(Stores.ROS2_HUMBLE)) as reader:
        conns = [c for c in reader.connections if c.topic == topic]
        raws = [raw for _, _, raw in reader.messages(connections=conns)]
        msgtype = conns[0].msgtype
        slow = rosmsg.poses_from_objects(msgtype, [reader.deserialize(raw, msgtype) for raw in raws])
        fast = rosmsg.decode_raw(msgtype, rosmsg.Raw.join(raws), cdr=reader.is2)
    return fast, slow


def _assert_same_poses(a: rosmsg.Poses, b: rosmsg.Poses) -> None:
    assert a.frames == b.frames
    for name in ("msg_index", "stamp_ns", "p", "q_wxyz", "parent", "child"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)


@pytest.mark.parametrize("fmt", FORMATS)
@pytest.mark.parametrize("msgtype", TYPES)
def test_fast_path_matches_rosbags(tmp_path: Path, fmt: str, msgtype: str) -> None:
    t, p, q = random_poses(t0_ns=T0_NS, n=25, seed=3)
    path = _write(fmt, tmp_path, msgtype, t, p, q, child_frame_id="a_longer_child_name")
    _assert_same_poses(*_reference(path, "/pose"))


@pytest.mark.parametrize(
    ("name", "topic"),
    [
        ("ROS_example.bag", "groundtruth"),
        ("ROS_example.bag", "S-PTAM"),
        ("tf_example.bag", "/tf"),
        ("tf_example.bag", "/tf_static"),
        ("tf_example_ros2", "/tf"),
        ("nav2_turtlebot.mcap", "/odom"),
        ("nav2_turtlebot.mcap", "/tf"),
        ("nav2_turtlebot.mcap", "/tf_static"),
        ("nav2_turtlebot.mcap", "/amcl_pose"),
    ],
)
def test_fast_path_matches_rosbags_on_real_data(name: str, topic: str) -> None:
    _assert_same_poses(*_reference(realdata(name), topic))


def test_big_endian_cdr_falls_back_to_rosbags(tmp_path: Path) -> None:
    t, p, q = random_poses(t0_ns=T0_NS)
    path = writers_ros.write_ros2_bag(tmp_path / "be", "/pose", "TFMessage", t, p, q, big_endian=True)
    with pytest.raises(rosmsg.LayoutError):
        _reference(path, "/pose")
    contents = read_log(path, Selection(frame="hand"))
    assert_stream(contents, t, p, q)
    assert [s.name for s in contents.streams] == ["world->hand", "world->elbow"]


@pytest.mark.parametrize("fmt", FORMATS)
@pytest.mark.parametrize("msgtype", TYPES)
def test_generic_fallback_reads_the_same(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, fmt: str, msgtype: str
) -> None:
    """With the fast path refusing, rosbags' deserializer (from the bag's own definitions) is used."""
    t, p, q = random_poses(t0_ns=T0_NS)
    path = _write(fmt, tmp_path, msgtype, t, p, q)
    converted = []

    def refuse(*args: object, **kwargs: object) -> rosmsg.Poses:
        raise rosmsg.LayoutError("pretend an unknown layout")

    def spy(msgtype: str, messages: Any) -> rosmsg.Poses:
        converted.append(msgtype)
        return original(msgtype, messages)

    original = rosmsg.poses_from_objects
    monkeypatch.setattr(rosmsg, "decode_raw", refuse)
    monkeypatch.setattr(rosmsg, "poses_from_objects", spy)
    assert_stream(read_log(path, _selection(msgtype)), t, p, q)
    assert converted == [writers_ros.full_type(msgtype)]


def test_ros1_chunk_path_matches_rosbags_iteration(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    t, p, q = random_poses(t0_ns=T0_NS, n=3000)
    path = writers_ros.write_ros1_bag(
        tmp_path / "b.bag",
        "/pose",
        "TFMessage",
        t,
        p,
        q,
        compression="lz4",
        extra_topics=[("/x", "Odometry")],
    )
    sel = Selection(frame="hand")
    with monkeypatch.context() as m:  # the chunk path alone: rosbags' iteration is never asked
        m.setattr(rosbag.Reader1, "messages", lambda *a, **k: pytest.fail("iterated message by message"))
        fast = read_log(path, sel)
    monkeypatch.setattr(rosbag, "_ros1_chunks", lambda reader, conns: None)
    slow = read_log(path, sel)
    assert_stream(fast, slow.stream.t_ns, slow.stream.p, slow.stream.q)
    assert fast.streams == slow.streams
    assert_stream(fast, t, p, q)


# --- real recordings --------------------------------------------------------------------------------


def _connection_counts(path: Path) -> dict[str, int]:
    """Message counts per topic straight from rosbags, independent of mirrorkit."""
    from rosbags.highlevel import AnyReader

    with AnyReader([path]) as reader:
        return {c.topic: c.msgcount for c in reader.connections}


def test_ros_example_groundtruth() -> None:
    path = realdata("ROS_example.bag")
    counts = _connection_counts(path)
    contents = read_log(path, Selection(topic="groundtruth"))
    s = contents.stream
    assert len(s) == counts["groundtruth"] == 12_765
    assert (s.t_ns[-1] - s.t_ns[0]) / 1e9 == pytest.approx(889.0, abs=0.5)
    assert np.all(np.diff(s.t_ns) > 0)
    assert (s.source.format, s.source.name, s.source.frame) == ("ros1-bag", "groundtruth", "groundtruth")
    assert [(x.name, x.type, x.samples) for x in contents.streams] == [
        (topic, "geometry_msgs/msg/PoseStamped", counts[topic])
        for topic in ("groundtruth", "ORB-SLAM", "S-PTAM")
    ]
    np.testing.assert_allclose(np.linalg.norm(s.q, axis=1), 1.0, atol=1e-6)


def test_ros_example_needs_a_topic() -> None:
    path = realdata("ROS_example.bag")
    with pytest.raises(SelectionError) as err:
        read_log(path)
    assert err.value.candidates == ("groundtruth", "ORB-SLAM", "S-PTAM")
    assert str(err.value) == (
        f"{path}: 3 pose streams found: groundtruth, ORB-SLAM, S-PTAM; choose one with --topic"
    )


@pytest.mark.parametrize("name", ["tf_example.bag", "tf_example_ros2", "tf_example_ros2/tf_example.db3"])
def test_tf_example_base_footprint(name: str) -> None:
    path = realdata(name)
    contents = read_log(path, Selection(frame="base_footprint"))
    s = contents.stream
    assert (s.source.name, s.source.frame, len(s)) == ("odom->base_footprint", "odom", 517)
    assert 1e9 / np.median(np.diff(s.t_ns)) == pytest.approx(10.0, rel=0.05)
    assert [(x.name, x.samples) for x in contents.streams] == [
        ("base_footprint->base_link", 1),
        ("odom->base_footprint", 517),
    ]
    counts = _connection_counts(realdata(name.split("/")[0]))
    assert counts["/tf"] == 517  # one transform per /tf message
    # Only one moving pair: chosen without being named; the static one is not.
    assert read_log(path).stream.source.name == "odom->base_footprint"


def test_ros1_and_ros2_tf_examples_agree() -> None:
    a = read_log(realdata("tf_example.bag"), Selection(frame="base_footprint")).stream
    b = read_log(realdata("tf_example_ros2"), Selection(frame="base_footprint")).stream
    np.testing.assert_array_equal(a.t_ns, b.t_ns)
    np.testing.assert_array_equal(a.p, b.p)
    np.testing.assert_array_equal(a.q, b.q)


# --- where the bag lives ----------------------------------------------------------------------------


def test_db3_beside_metadata_reads_the_directory(tmp_path: Path) -> None:
    t, p, q = random_poses(t0_ns=T0_NS)
    bag = _write("ros2-sqlite3", tmp_path, "PoseStamped", t, p, q)
    contents = read_log(bag / "bag.db3")
    assert_stream(contents, t, p, q)
    assert contents.stream.source.path == str(bag / "bag.db3")


@pytest.mark.parametrize("name", ["alone.db3", "renamed.sqlite"])
def test_db3_without_metadata_is_read_on_its_own(tmp_path: Path, name: str) -> None:
    t, p, q = random_poses(t0_ns=T0_NS)
    bag = _write("ros2-sqlite3", tmp_path, "PoseStamped", t, p, q)
    (tmp_path / "elsewhere").mkdir()
    lone = shutil.copy(bag / "bag.db3", tmp_path / "elsewhere" / name)
    assert_stream(read_log(Path(lone)), t, p, q)


def test_ros1_bag_with_any_file_name(tmp_path: Path) -> None:
    t, p, q = random_poses(t0_ns=T0_NS)
    bag = writers_ros.write_ros1_bag(tmp_path / "recording.bag.active", "/pose", "PoseStamped", t, p, q)
    assert_stream(read_log(bag), t, p, q)


# --- failure ladder ---------------------------------------------------------------------------------


@pytest.fixture
def small_bag(tmp_path: Path) -> Path:
    t, p, q = random_poses(t0_ns=T0_NS, n=400)
    return writers_ros.write_ros1_bag(tmp_path / "small.bag", "/pose", "PoseStamped", t, p, q)


def _cut(src: Path, dst: Path, n: int) -> Path:
    dst.write_bytes(src.read_bytes()[:n])
    return dst


def test_header_only(small_bag: Path, tmp_path: Path) -> None:
    bag = _cut(small_bag, tmp_path / "header.bag", len(rosbag._ROS1_LINE) + 4096)
    with pytest.raises(InputError) as err:
        read_log(bag)
    assert str(err.value).startswith(f"{bag}:byte 4109: the bag is cut short: its index starts at byte ")
    assert "rosbag reindex" in str(err.value)


@pytest.mark.parametrize("fraction", [0.001, 0.1, 0.5, 0.9])
def test_truncated_ros1_bag(small_bag: Path, tmp_path: Path, fraction: float) -> None:
    n = int(small_bag.stat().st_size * fraction)
    bag = _cut(small_bag, tmp_path / "cut.bag", n)
    with pytest.raises(InputError) as err:
        read_log(bag)
    assert err.value.path == str(bag)
    assert err.value.where == f"byte {n}"
    assert "cut short" in err.value.what
    assert err.value.hint is not None and "copy the bag again" in err.value.hint


def test_truncated_in_the_index(small_bag: Path, tmp_path: Path) -> None:
    bag = _cut(small_bag, tmp_path / "cut.bag", small_bag.stat().st_size - 10)
    with pytest.raises(InputError, match=r"cut\.bag: cannot open the ROS 1 bag: .*; copy the bag again"):
        read_log(bag)


def test_truncated_ros2_database(tmp_path: Path) -> None:
    t, p, q = random_poses(t0_ns=T0_NS, n=400)
    bag = _write("ros2-sqlite3", tmp_path, "PoseStamped", t, p, q)
    db = bag / "bag.db3"
    db.write_bytes(db.read_bytes()[: db.stat().st_size // 2])
    with pytest.raises(InputError) as err:
        read_log(bag)
    assert str(err.value) == (
        f"{bag}: cannot open the ROS 2 bag: Cannot open database {db}: database disk image is malformed; "
        "copy the bag again if it was cut short; `ros2 bag reindex` rebuilds a lost metadata.yaml"
    )


@pytest.mark.parametrize("fraction", [0.1, 0.5, 0.99])
def test_truncated_ros2_mcap_storage(tmp_path: Path, fraction: float) -> None:
    t, p, q = random_poses(t0_ns=T0_NS, n=400)
    bag = _write("ros2-mcap", tmp_path, "PoseStamped", t, p, q)
    storage = bag / "bag.mcap"
    storage.write_bytes(storage.read_bytes()[: int(storage.stat().st_size * fraction)])
    with pytest.raises(InputError) as err:
        read_log(bag)
    assert str(err.value) == (
        f"{bag}: cannot open the ROS 2 bag: File end magic is invalid; "
        "copy the bag again if it was cut short; `ros2 bag reindex` rebuilds a lost metadata.yaml"
    )


def test_random_bytes_behind_a_valid_magic(tmp_path: Path) -> None:
    noise = np.random.default_rng(0).bytes(20_000)
    bag = tmp_path / "noise.bag"
    bag.write_bytes(b"#ROSBAG V2.0\n" + noise)
    with pytest.raises(InputError) as err:
        read_log(bag)
    assert str(err.value) == (
        f"{bag}:byte 13: the bag header is unreadable: not a ROS bag, or a damaged one; "
        "copy the bag again if it was cut short; `rosbag reindex` rebuilds the index of an unclosed bag"
    )
    db = tmp_path / "noise.bin"
    db.write_bytes(b"SQLite format 3\x00" + noise)
    with pytest.raises(InputError) as err:
        read_log(db)
    assert str(err.value).startswith(f"{db}: cannot open the ROS 2 bag: Cannot open database {db}: ")
    assert "mirrorkit-" not in str(err.value)  # not the temporary link that gave it a .db3 name


def test_unsupported_bag_version(tmp_path: Path) -> None:
    bag = tmp_path / "old.bag"
    bag.write_bytes(b"#ROSBAG V1.2\n" + bytes(100))
    with pytest.raises(
        InputError, match=r"old\.bag:byte 0: ROS bag version 1\.2 is not supported; .*rosbag fix"
    ):
        rosbag.read(bag, Selection())


def test_not_a_bag(tmp_path: Path) -> None:
    path = tmp_path / "x.bag"
    path.write_bytes(b"hello, world, this is text\n")
    with pytest.raises(InputError, match=r"x\.bag:byte 0: not a ROS bag"):
        rosbag.read(path, Selection())
    with pytest.raises(InputError, match=r"directory without metadata\.yaml"):
        rosbag.read(tmp_path, Selection())


def test_topic_without_poses(tmp_path: Path) -> None:
    t, p, q = random_poses(t0_ns=T0_NS)
    bag = _write("ros1", tmp_path, "PoseStamped", t, p, q, extra_topics=[("/chatter", "String")])
    with pytest.raises(SelectionError) as err:
        read_log(bag, Selection(topic="/chatter"))
    assert str(err.value) == (
        f"{bag}:/chatter: topic /chatter holds std_msgs/msg/String, not poses; "
        "pass one of the pose topics: /pose"
    )


def test_no_pose_topic_at_all(tmp_path: Path) -> None:
    t, p, q = random_poses(t0_ns=T0_NS)
    bag = writers_ros.write_ros2_bag(tmp_path / "b", "/chatter", "String", t, p, q)
    with pytest.raises(SelectionError) as err:
        read_log(bag)
    assert str(err.value).startswith(f"{bag}: no pose topics found among: /chatter (std_msgs/msg/String); ")
    assert "geometry_msgs/msg/PoseStamped" in str(err.value)


def test_missing_topic_lists_candidates(tmp_path: Path) -> None:
    t, p, q = random_poses(t0_ns=T0_NS)
    bag = _write("ros1", tmp_path, "PoseStamped", t, p, q, extra_topics=[("/tf", "TFMessage")])
    with pytest.raises(SelectionError) as err:
        read_log(bag, Selection(topic="/vicon"))
    assert err.value.candidates == ("/pose", "/tf")
    assert str(err.value) == (
        f"{bag}: --topic /vicon matches none of the pose topics: /pose, /tf; pass one of them to --topic"
    )


def test_two_pose_topics_are_ambiguous(tmp_path: Path) -> None:
    t, p, q = random_poses(t0_ns=T0_NS)
    bag = _write("ros2-mcap", tmp_path, "PoseStamped", t, p, q, extra_topics=[("/odom", "Odometry")])
    with pytest.raises(SelectionError) as err:
        read_log(bag)
    assert err.value.candidates == ("/pose", "/odom")
    assert str(err.value) == f"{bag}: 2 pose streams found: /pose, /odom; choose one with --topic"


@pytest.mark.parametrize("fmt", FORMATS)
def test_topic_with_zero_messages(tmp_path: Path, fmt: str) -> None:
    empty = np.zeros(0, dtype=np.int64)
    bag = _write(fmt, tmp_path, "PoseStamped", empty, np.zeros((0, 3)), np.zeros((0, 4)))
    with pytest.raises(InputError) as err:
        read_log(bag)
    assert str(err.value) == (
        f"{bag}:/pose: topic /pose has no messages; choose a topic with poses (mirrorkit info lists them)"
    )


def test_empty_topic_is_passed_over_when_another_has_poses(tmp_path: Path) -> None:
    empty = np.zeros(0, dtype=np.int64)
    bag = writers_ros.write_ros1_bag(
        tmp_path / "e.bag", "/empty", "PoseStamped", empty, np.zeros((0, 3)), np.zeros((0, 4)), tf_static=True
    )
    # Only the static transform has samples: never taken without being named (issue 12).
    with pytest.raises(SelectionError) as err:
        read_log(bag)
    assert str(err.value) == (
        f"{bag}: only static transforms found: world->camera on /tf_static (1 sample); a static "
        "transform never moves; to take it anyway, name it with --topic /tf_static --frame camera"
    )
    contents = read_log(bag, Selection(topic="/tf_static", frame="camera"))
    assert contents.stream.source.name == "world->camera"


def test_ros1_tf_tfmessage_is_read_like_tf2(tmp_path: Path) -> None:
    # A turtlesim bag: /tf of the pre-tf2 type tf/tfMessage, /tf_static of tf2_msgs/TFMessage.
    t, p, q = random_poses(t0_ns=T0_NS)
    bag = writers_ros.write_ros1_bag(
        tmp_path / "turtle.bag", "/tf", "tfMessage", t, p, q, tf_distractor=False, tf_static=True
    )
    contents = read_log(bag)
    assert_stream(contents, t, p, q)
    assert contents.stream.source.name == "world->hand"
    assert {(s.name, s.type) for s in contents.streams} == {
        ("world->hand", "tf/msg/tfMessage"),
        ("world->camera", "tf2_msgs/msg/TFMessage"),
    }
    assert rosmsg.ros_kind("tf/tfMessage") == "tf"
    # The library fallback reads the type too (the bag's own definition, rosbags' deserializer).
    typestore = writers_ros._ros1_typestore()
    msg = writers_ros._to_object(
        typestore,
        "tf/msg/tfMessage",
        writers_ros._tf_message(writers_ros._Samples(t, p, q, None), 3, "world", "hand", False, True),
    )
    poses = rosmsg.poses_from_objects("tf/tfMessage", [msg])
    np.testing.assert_array_equal(poses.p[0], p[3])
    np.testing.assert_array_equal(poses.q_wxyz[0], q[3])


def test_only_static_transforms_and_unread_topics_are_named(tmp_path: Path) -> None:
    empty = np.zeros(0, dtype=np.int64)
    bag = writers_ros.write_ros1_bag(
        tmp_path / "s.bag",
        "/empty",
        "PoseStamped",
        empty,
        np.zeros((0, 3)),
        np.zeros((0, 4)),
        tf_static=True,
        extra_topics=[("/chatter", "String")],
    )
    with pytest.raises(SelectionError, match=r"not read: /chatter \(std_msgs/msg/String\); a static"):
        read_log(bag)


def test_vicon_options_and_bad_time_source(small_bag: Path) -> None:
    with pytest.raises(SelectionError, match="--subject selects VICON subjects"):
        read_log(small_bag, Selection(subject="Hand"))
    with pytest.raises(ConfigError, match="unknown time source 'wall'"):
        read_log(small_bag, Selection(time="wall"))


@pytest.fixture(scope="module")
def intact(tmp_path_factory: pytest.TempPathFactory) -> dict[str, tuple[bytes, str, Selection]]:
    """Bytes of small intact bags to damage: (content, suffix, selection)."""
    d = tmp_path_factory.mktemp("intact")
    ros1 = writers_ros.write_ros1_bag(
        d / "a.bag", "/tf", "TFMessage", *random_poses(t0_ns=T0_NS, n=30), tf_static=True
    )
    ros2 = (
        writers_ros.write_ros2_bag(d / "b", "/pose", "Odometry", *random_poses(t0_ns=T0_NS, n=30)) / "b.db3"
    )
    return {
        "ros1": (ros1.read_bytes(), ".bag", Selection(frame="hand")),
        "ros2": (ros2.read_bytes(), ".db3", Selection()),
    }


@settings(max_examples=80, deadline=None)
@given(data=st.data())
def test_damaged_bags_raise_only_mirrorkit_errors(
    intact: dict[str, tuple[bytes, str, Selection]], data: st.DataObject
) -> None:
    """Cut anywhere or overwrite bytes anywhere: a clean result or a MirrorkitError, never another."""
    content, suffix, selection = intact[data.draw(st.sampled_from(sorted(intact)))]
    raw = bytearray(content)
    if data.draw(st.booleans()):
        raw = raw[: data.draw(st.integers(16, len(raw) - 1))]
    else:
        for at in data.draw(st.lists(st.integers(16, len(raw) - 1), min_size=1, max_size=30)):
            raw[at] = data.draw(st.integers(0, 255))
    with tempfile.TemporaryDirectory() as tmp:
        damaged = Path(tmp) / f"damaged{suffix}"
        damaged.write_bytes(bytes(raw))
        try:
            read_log(damaged, selection)
        except MirrorkitError as exc:
            assert str(exc).startswith(str(damaged))


# --- writers ----------------------------------------------------------------------------------------


@pytest.mark.parametrize("fmt", FORMATS)
def test_writers_are_deterministic(tmp_path: Path, fmt: str) -> None:
    t, p, q = random_poses(t0_ns=T0_NS)
    written = []
    for name in ("a", "b"):
        (tmp_path / name).mkdir()
        path = _write(fmt, tmp_path / name, "TFMessage", t, p, q, tf_static=True)
        files = sorted(x for x in path.rglob("*") if x.is_file()) if path.is_dir() else [path]
        written.append([(x.name, x.read_bytes()) for x in files])
    assert written[0] == written[1]
