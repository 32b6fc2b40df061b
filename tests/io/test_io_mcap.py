"""MCAP reader: ROS 2 CDR and Foxglove JSON round trips, the chunk fast path against mcap's own
iterator and mcap_ros2's decoder, the nav2 recording, and a failure ladder in which every bad input
names the file, the place and a fix."""

from __future__ import annotations

import json
import sys
import tempfile
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
from conftest import FIXTURES, assert_stream, random_poses, realdata
from hypothesis import given, settings
from hypothesis import strategies as st

from mirrorkit.core.errors import InputError, MirrorkitError, SelectionError
from mirrorkit.core.stream import Selection
from mirrorkit.io import mcap as mcap_reader
from mirrorkit.io import read_log, rosmsg

sys.path.insert(0, str(FIXTURES))
import writers_ros

TYPES = ("PoseStamped", "PoseWithCovarianceStamped", "TransformStamped", "Odometry", "TFMessage")
T0_NS = 1_700_000_000_987_654_321


# --- round trips -----------------------------------------------------------------------------------


@pytest.mark.parametrize("compression", ["none", "zstd", "lz4"])
@pytest.mark.parametrize("msgtype", TYPES)
def test_ros2_round_trip(tmp_path: Path, msgtype: str, compression: str) -> None:
    t, p, q = random_poses(t0_ns=T0_NS)
    path = writers_ros.write_mcap_ros2(
        tmp_path / "a.mcap",
        "/pose",
        msgtype,
        t,
        p,
        q,
        compression=compression,
        extra_topics=[("/chatter", "String")],
    )
    tf = msgtype == "TFMessage"
    contents = read_log(path, Selection(frame="hand") if tf else Selection())
    assert_stream(contents, t, p, q)
    assert contents.stream.valid.all()
    src = contents.stream.source
    assert (contents.format, src.format, src.frame) == ("mcap", "mcap", "world")
    assert src.name == ("world->hand" if tf else "/pose")
    full = writers_ros.full_type(msgtype)
    expected = [("world->hand", full, 40), ("world->elbow", full, 40)] if tf else [("/pose", full, 40)]
    assert [(s.name, s.type, s.samples) for s in contents.streams] == expected


@pytest.mark.parametrize("schema", writers_ros.FOXGLOVE_SCHEMAS)
def test_foxglove_json_round_trip(tmp_path: Path, schema: str) -> None:
    t, p, q = random_poses(t0_ns=T0_NS)
    path = writers_ros.write_mcap_foxglove_json(tmp_path / "f.mcap", "/hand", schema, t, p, q)
    selection = Selection(frame="hand") if schema == "foxglove.FrameTransforms" else Selection()
    contents = read_log(path, selection)
    assert_stream(contents, t, p, q)
    src = contents.stream.source
    assert (src.name, src.frame) == ("/hand" if schema == "foxglove.PoseInFrame" else "world->hand", "world")
    samples = {s.name: (s.type, s.samples) for s in contents.streams}
    assert samples[src.name] == (schema, 40)


def test_foxglove_null_and_nan_are_invalid_missing_fields_take_defaults(tmp_path: Path) -> None:
    t, p, q = random_poses(t0_ns=T0_NS, n=3)
    path = writers_ros.write_mcap_foxglove_json(tmp_path / "f.mcap", "/hand", "foxglove.PoseInFrame", t, p, q)
    from mcap.reader import make_reader
    from mcap.writer import Writer

    with path.open("rb") as f:
        rows = [(ch, m) for _, ch, m in make_reader(f).iter_messages()]
    messages = [json.loads(m.data) for _, m in rows]
    messages[0]["pose"]["position"]["x"] = None
    messages[1]["pose"]["orientation"]["w"] = float("nan")
    del messages[2]["pose"]["orientation"]["w"], messages[2]["pose"]["position"]["z"]
    edited = tmp_path / "edited.mcap"
    with edited.open("wb") as f:
        writer = Writer(f)
        writer.start()
        schema = writer.register_schema("foxglove.PoseInFrame", "jsonschema", b"{}")
        channel = writer.register_channel("/hand", "json", schema)
        for (_, m), msg in zip(rows, messages, strict=True):
            writer.add_message(channel, m.log_time, json.dumps(msg).encode(), m.publish_time)
        writer.finish()
    contents = read_log(edited)
    s = contents.stream
    assert s.valid.tolist() == [False, False, True]
    assert (s.q[2, 0], s.p[2, 2]) == (1.0, 0.0)
    assert [(f.code, f.count) for f in contents.findings] == [("non_finite_pose", 2)]


def test_zero_timestamps_use_log_time(tmp_path: Path) -> None:
    t, p, q = random_poses(t0_ns=T0_NS)
    stamps = np.where(np.arange(40) % 2 == 0, 0, t)
    path = writers_ros.write_mcap_ros2(tmp_path / "z.mcap", "/pose", "Odometry", stamps, p, q, log_t_ns=t + 7)
    contents = read_log(path)
    np.testing.assert_array_equal(contents.stream.t_ns, np.where(stamps == 0, t + 7, t))
    assert [(f.code, f.count) for f in contents.findings] == [("stamps_from_log_time", 20)]
    np.testing.assert_array_equal(read_log(path, Selection(time="log")).stream.t_ns, t + 7)


def test_foxglove_frame_transform_pairs(tmp_path: Path) -> None:
    t, p, q = random_poses(t0_ns=T0_NS)
    path = writers_ros.write_mcap_foxglove_json(
        tmp_path / "f.mcap", "/tf", "foxglove.FrameTransforms", t, p, q, child_frame_id="wrist"
    )
    with pytest.raises(SelectionError) as err:
        read_log(path)
    assert err.value.candidates == ("world->wrist", "world->elbow")
    elbow = read_log(path, Selection(topic="tf", frame="elbow", parent="world")).stream
    np.testing.assert_array_equal(elbow.p, p + np.array([1.0, 0.0, 0.0]))


# --- the chunk fast path against mcap and mcap_ros2 --------------------------------------------------


def _mcap_reference(path: Path, topic: str) -> tuple[rosmsg.Poses, rosmsg.Poses]:
    """(numpy fast path, mcap_ros2 decoder) of every message of ``topic``."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    with path.open("rb") as f:
        rows = list(
            make_reader(f, decoder_factories=[DecoderFactory()]).iter_decoded_messages(topics=[topic])
        )
    msgtype = rows[0].schema.name
    slow = rosmsg.poses_from_objects(msgtype, [r.decoded_message for r in rows])
    fast = rosmsg.decode_raw(msgtype, rosmsg.Raw.join([r.message.data for r in rows]), cdr=True)
    return fast, slow


def _assert_same_poses(a: rosmsg.Poses, b: rosmsg.Poses) -> None:
    assert a.frames == b.frames
    for name in ("msg_index", "stamp_ns", "p", "q_wxyz", "parent", "child"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)


@pytest.mark.parametrize("msgtype", TYPES)
def test_fast_path_matches_mcap_ros2(tmp_path: Path, msgtype: str) -> None:
    t, p, q = random_poses(t0_ns=T0_NS, n=25, seed=4)
    path = writers_ros.write_mcap_ros2(
        tmp_path / "a.mcap", "/pose", msgtype, t, p, q, frame_id="a_long_frame_name"
    )
    _assert_same_poses(*_mcap_reference(path, "/pose"))


@pytest.mark.parametrize("topic", ["/odom", "/tf", "/tf_static", "/amcl_pose"])
def test_fast_path_matches_mcap_ros2_on_nav2(topic: str) -> None:
    _assert_same_poses(*_mcap_reference(realdata("nav2_turtlebot.mcap"), topic))


def test_generic_decoder_when_the_layout_is_not_standard(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    t, p, q = random_poses(t0_ns=T0_NS)
    path = writers_ros.write_mcap_ros2(tmp_path / "a.mcap", "/pose", "TFMessage", t, p, q)

    def refuse(*args: object, **kwargs: object) -> rosmsg.Poses:
        raise rosmsg.LayoutError("pretend an unknown layout")

    converted = []

    def spy(msgtype: str, messages: object) -> rosmsg.Poses:
        converted.append(msgtype)
        return original(msgtype, messages)

    original = rosmsg.poses_from_objects
    monkeypatch.setattr(rosmsg, "decode_raw", refuse)
    monkeypatch.setattr(rosmsg, "poses_from_objects", spy)
    assert_stream(read_log(path, Selection(frame="hand")), t, p, q)
    assert converted == ["tf2_msgs/msg/TFMessage"]


def test_chunk_path_matches_mcap_iteration(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    t, p, q = random_poses(t0_ns=T0_NS, n=3000)
    path = writers_ros.write_mcap_ros2(
        tmp_path / "a.mcap",
        "/pose",
        "Odometry",
        t,
        p,
        q,
        compression="zstd",
        extra_topics=[("/other", "PoseStamped")],
    )
    with monkeypatch.context() as m:  # the chunk path alone: mcap's message iterator is never asked
        m.setattr(mcap_reader.SeekingReader, "iter_messages", lambda *a, **k: pytest.fail("iterated"))
        fast = read_log(path, Selection(topic="/pose"))
    monkeypatch.setattr(mcap_reader._Log, "_from_chunks", lambda self, ids: None)
    slow = read_log(path, Selection(topic="/pose"))
    assert_stream(fast, slow.stream.t_ns, slow.stream.p, slow.stream.q)
    assert_stream(fast, t, p, q)
    assert fast.streams == slow.streams


@pytest.mark.parametrize(
    "options",
    [
        {"use_chunking": False},
        {"index_types": 0},
        {"use_statistics": False},
        {
            "use_chunking": False,
            "index_types": 0,
            "repeat_channels": False,
            "repeat_schemas": False,
            "use_statistics": False,
            "use_summary_offsets": False,
        },
    ],
    ids=["unchunked", "no-indexes", "no-statistics", "no-summary"],
)
def test_files_without_indexes_or_summary(tmp_path: Path, options: dict[str, object]) -> None:
    from mcap.reader import make_reader
    from mcap.writer import IndexType

    if "index_types" in options:
        options = {**options, "index_types": IndexType.NONE}
    t, p, q = random_poses(t0_ns=T0_NS)
    path = writers_ros.write_mcap_foxglove_json(
        tmp_path / "f.mcap",
        "/hand",
        "foxglove.PoseInFrame",
        t,
        p,
        q,
        extra_topics=[("/x", "foxglove.FrameTransform")],
        **options,
    )
    if len(options) == 6:
        with path.open("rb") as f:
            assert make_reader(f).get_summary() is None
    contents = read_log(path, Selection(topic="/hand"))
    assert_stream(contents, t, p, q)
    assert [(s.name, s.samples) for s in contents.streams] == [("/hand", 40), ("world->hand", 40)]


# --- the nav2 recording -----------------------------------------------------------------------------


def _nav2_counts(path: Path) -> tuple[dict[str, int], Counter[str]]:
    """Messages per topic from the summary, and transforms per TF pair by mcap_ros2, independently."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    with path.open("rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        assert summary is not None and summary.statistics is not None
        counts = {c.topic: summary.statistics.channel_message_counts[i] for i, c in summary.channels.items()}
        pairs: Counter[str] = Counter()
        for _, _, _, msg in reader.iter_decoded_messages(topics=["/tf", "/tf_static"]):
            pairs.update(f"{tr.header.frame_id}->{tr.child_frame_id}" for tr in msg.transforms)
    return counts, pairs


def test_nav2_odom_amcl_and_tf() -> None:
    path = realdata("nav2_turtlebot.mcap")
    counts, pairs = _nav2_counts(path)
    odom = read_log(path, Selection(topic="/odom"))
    s = odom.stream
    assert len(s) == counts["/odom"] == 2639
    assert (s.source.name, s.source.frame) == ("/odom", "odom")
    assert len(s) / ((s.t_ns[-1] - s.t_ns[0]) / 1e9) == pytest.approx(28.0, rel=0.05)
    amcl = read_log(path, Selection(topic="amcl_pose")).stream
    assert (len(amcl), amcl.source.frame) == (counts["/amcl_pose"], "map")
    listed = {x.name: x.samples for x in odom.streams}
    assert listed == {"/odom": 2639, "/amcl_pose": 135, **pairs}
    assert read_log(path, Selection(frame="odom")).stream.source.name == "map->odom"
    assert len(read_log(path, Selection(frame="left_wheel", parent="base_link")).stream) == 1862


def test_nav2_needs_a_selection_static_pairs_not_offered() -> None:
    path = realdata("nav2_turtlebot.mcap")
    with pytest.raises(SelectionError) as err:
        read_log(path)
    assert err.value.candidates == (
        "/odom",
        "odom->base_link",
        "map->odom",
        "base_link->left_wheel",
        "base_link->right_wheel",
        "/amcl_pose",
    )
    assert str(err.value).endswith("; choose one with --topic or --frame")


def test_nav2_static_transform_uses_log_time() -> None:
    contents = read_log(realdata("nav2_turtlebot.mcap"), Selection(frame="base_footprint"))
    assert (contents.stream.source.name, len(contents.stream)) == ("base_link->base_footprint", 1)
    assert [f.code for f in contents.findings] == ["stamps_from_log_time"]


# --- failure ladder ---------------------------------------------------------------------------------


@pytest.fixture
def small_mcap(tmp_path: Path) -> Path:
    t, p, q = random_poses(t0_ns=T0_NS, n=400)
    return writers_ros.write_mcap_ros2(
        tmp_path / "small.mcap", "/pose", "PoseStamped", t, p, q, compression="zstd"
    )


_HINT = (
    "copy the file again if it was cut short; `mcap recover IN -o OUT` rescues the messages of a damaged file"
)


@pytest.mark.parametrize("fraction", [0.1, 0.5, 0.9, 0.999])
def test_truncated(small_mcap: Path, tmp_path: Path, fraction: float) -> None:
    n = int(small_mcap.stat().st_size * fraction)
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(small_mcap.read_bytes()[:n])
    with pytest.raises(InputError) as err:
        read_log(cut)
    assert str(err.value) == (
        f"{cut}:byte {n}: the file is cut short or damaged: it does not end with the MCAP magic; {_HINT}"
    )


def test_magic_and_header_only(small_mcap: Path, tmp_path: Path) -> None:
    from mcap.reader import make_reader

    with small_mcap.open("rb") as f:
        make_reader(f).get_header()
        head = f.tell()
    cut = tmp_path / "head.mcap"
    cut.write_bytes(small_mcap.read_bytes()[:head])
    with pytest.raises(InputError) as err:
        read_log(cut)
    assert str(err.value) == (
        f"{cut}:byte {head}: the file is cut short or damaged: it does not end with the MCAP magic; {_HINT}"
    )
    cut.write_bytes(small_mcap.read_bytes()[:20])
    with pytest.raises(InputError) as err:
        read_log(cut)
    assert str(err.value) == (
        f"{cut}:byte 20: the file is cut short: 20 bytes cannot hold an MCAP header and footer; {_HINT}"
    )


def test_random_bytes_behind_the_magic(tmp_path: Path) -> None:
    magic = b"\x89MCAP0\r\n"
    path = tmp_path / "noise.mcap"
    path.write_bytes(magic + np.random.default_rng(1).bytes(5000))
    with pytest.raises(InputError, match=r"noise\.mcap:byte 5008: the file is cut short or damaged"):
        read_log(path)
    path.write_bytes(magic + np.random.default_rng(1).bytes(5000) + magic)
    with pytest.raises(InputError) as err:
        read_log(path)
    assert str(err.value).startswith(
        f"{path}:byte 4979: no valid MCAP footer at the end, the file is cut short"
    )
    assert str(err.value).endswith(_HINT)


def test_corrupt_chunk_names_its_offset(small_mcap: Path, tmp_path: Path) -> None:
    from mcap.reader import make_reader

    with small_mcap.open("rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None
    chunk = summary.chunk_indexes[0]
    raw = bytearray(small_mcap.read_bytes())
    middle = chunk.chunk_start_offset + chunk.chunk_length // 2
    raw[middle : middle + 64] = bytes(64)
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(bytes(raw))
    with pytest.raises(InputError) as err:
        read_log(bad)
    assert err.value.where == f"byte {chunk.chunk_start_offset}"
    assert err.value.what.startswith("cannot read chunk: ")


def test_bad_json_names_the_message(tmp_path: Path) -> None:
    from mcap.writer import Writer

    path = tmp_path / "j.mcap"
    with path.open("wb") as f:
        writer = Writer(f)
        writer.start()
        schema = writer.register_schema("foxglove.FrameTransform", "jsonschema", b"{}")
        channel = writer.register_channel("/tf", "json", schema)
        writer.add_message(channel, 1, b'{"parent_frame_id": "a", "child_frame_id": "b"}', 1)
        writer.add_message(channel, 2, b'{"parent_frame_id": "a", "child', 2)
        writer.finish()
    with pytest.raises(InputError) as err:
        read_log(path)
    assert str(err.value).startswith(f"{path}:/tf message 1: not a foxglove.FrameTransform message: ")
    assert err.value.hint == "the JSON does not follow the Foxglove schema"


def test_unsupported_encoding_is_named(tmp_path: Path) -> None:
    from mcap.writer import Writer

    path = tmp_path / "pb.mcap"
    with path.open("wb") as f:
        writer = Writer(f)
        writer.start()
        schema = writer.register_schema("foxglove.PoseInFrame", "protobuf", b"\x00")
        channel = writer.register_channel("/hand", "protobuf", schema)
        writer.add_message(channel, 1, b"\x00", 1)
        writer.finish()
    with pytest.raises(SelectionError) as err:
        read_log(path)
    assert str(err.value).startswith(
        f"{path}: no pose topics found among: "
        "/hand (foxglove.PoseInFrame; protobuf encoding is not supported); mirrorkit reads "
    )
    with pytest.raises(SelectionError, match=r"holds foxglove\.PoseInFrame, not poses \(protobuf encoding"):
        read_log(path, Selection(topic="/hand"))


def test_missing_topic_and_ambiguity(tmp_path: Path) -> None:
    t, p, q = random_poses(t0_ns=T0_NS)
    path = writers_ros.write_mcap_ros2(
        tmp_path / "a.mcap", "/pose", "PoseStamped", t, p, q, extra_topics=[("/odom", "Odometry")]
    )
    with pytest.raises(SelectionError) as err:
        read_log(path, Selection(topic="/hand"))
    assert str(err.value) == (
        f"{path}: --topic /hand matches none of the pose topics: /pose, /odom; pass one of them to --topic"
    )
    with pytest.raises(SelectionError) as err:
        read_log(path)
    assert str(err.value) == f"{path}: 2 pose streams found: /pose, /odom; choose one with --topic"


def test_topic_with_zero_messages(tmp_path: Path) -> None:
    empty = np.zeros(0, dtype=np.int64)
    path = writers_ros.write_mcap_foxglove_json(
        tmp_path / "e.mcap", "/hand", "foxglove.PoseInFrame", empty, np.zeros((0, 3)), np.zeros((0, 4))
    )
    with pytest.raises(InputError) as err:
        read_log(path)
    assert str(err.value) == (
        f"{path}:/hand: topic /hand has no messages; choose a topic with poses (mirrorkit info lists them)"
    )


@pytest.fixture(scope="module")
def intact(tmp_path_factory: pytest.TempPathFactory) -> dict[str, tuple[bytes, Selection]]:
    d = tmp_path_factory.mktemp("intact")
    t, p, q = random_poses(t0_ns=T0_NS, n=30)
    ros2 = writers_ros.write_mcap_ros2(
        d / "a.mcap", "/tf", "TFMessage", t, p, q, tf_static=True, compression="zstd"
    )
    fox = writers_ros.write_mcap_foxglove_json(d / "f.mcap", "/tf", "foxglove.FrameTransforms", t, p, q)
    return {
        "ros2": (ros2.read_bytes(), Selection(frame="hand")),
        "fox": (fox.read_bytes(), Selection(frame="hand")),
    }


@settings(max_examples=80, deadline=None)
@given(data=st.data())
def test_damaged_files_raise_only_mirrorkit_errors(
    intact: dict[str, tuple[bytes, Selection]], data: st.DataObject
) -> None:
    """Cut anywhere or overwrite bytes anywhere: a clean result or a MirrorkitError, never another."""
    content, selection = intact[data.draw(st.sampled_from(sorted(intact)))]
    raw = bytearray(content)
    if data.draw(st.booleans()):
        raw = raw[: data.draw(st.integers(8, len(raw) - 1))]
    else:
        for at in data.draw(st.lists(st.integers(8, len(raw) - 1), min_size=1, max_size=30)):
            raw[at] = data.draw(st.integers(0, 255))
    with tempfile.TemporaryDirectory() as tmp:
        damaged = Path(tmp) / "damaged.mcap"
        damaged.write_bytes(bytes(raw))
        try:
            read_log(damaged, selection)
        except MirrorkitError as exc:
            assert str(exc).startswith(str(damaged))


def test_a_zstd_frame_claiming_exabytes_is_refused_not_allocated(tmp_path: Path) -> None:
    """A damaged zstd frame header (8-byte content size) claims far more than its chunk record:
    zstandard would allocate it (MemoryError, found by the test above); it is refused first."""
    n = 30
    t = 1_700_000_001_000_000_000 + np.arange(n, dtype=np.int64) * 10_000_000
    path = writers_ros.write_mcap_ros2(
        tmp_path / "a.mcap", "/tf", "TFMessage", t, np.zeros((n, 3)), np.tile([1.0, 0, 0, 0], (n, 1)),
        tf_static=True, compression="zstd",
    )  # fmt: skip
    raw = bytearray(path.read_bytes())
    at = raw.find(b"\x28\xb5\x2f\xfd")  # the zstd magic of the first chunk's frame
    raw[at + 4] = 0xE0  # frame header: single segment, an 8-byte content size (the next 8 bytes)
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(bytes(raw))
    with pytest.raises(
        InputError, match=r"a zstd chunk inflates to more than the [\d,]+ bytes its header declares"
    ):
        read_log(bad, Selection(frame="hand"))


# --- writers ----------------------------------------------------------------------------------------


def test_writers_are_deterministic(tmp_path: Path) -> None:
    t, p, q = random_poses(t0_ns=T0_NS)
    for name, write in [
        ("ros2", lambda path: writers_ros.write_mcap_ros2(path, "/tf", "TFMessage", t, p, q, tf_static=True)),
        (
            "fox",
            lambda path: writers_ros.write_mcap_foxglove_json(path, "/hand", "foxglove.PoseInFrame", t, p, q),
        ),
    ]:
        a = write(tmp_path / f"{name}_a.mcap").read_bytes()
        assert write(tmp_path / f"{name}_b.mcap").read_bytes() == a
