"""Inputs built by the hardening and fuzz tests: small logs written from scratch, and a runner of the
command line that reports what a user would see."""

from __future__ import annotations

import bz2
import json
import math
import struct
import zipfile
import zlib
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from click.testing import CliRunner

from mirrorkit.cli.main import cli

TRACKER_HEAD = (
    "Objects\n100\n,,Global Translation Hand:Hand,,,Global Angle (Quaternion) Hand:Hand,,,\n"
    "Frame,Sub Frame,TX,TY,TZ,RX,RY,RZ,RW\n,,mm,mm,mm,,,,\n"
)


def tracker_rows(frames: Sequence[int]) -> list[str]:
    """Tracker data rows: a hand moving slowly (mm, quaternion x, y, z, w) at the given frames."""
    rows = []
    for k, frame in enumerate(frames):
        a = 0.002 * k
        rows.append(
            f"{frame},0,{300 + 10 * math.sin(a):.6f},{-200 + 5 * k / 100:.6f},1000.000000,"
            f"0,0,{math.sin(a / 2):.9f},{math.cos(a / 2):.9f}"
        )
    return rows


def tracker_csv(path: Path, frames: Sequence[int] | None = None, rows: Sequence[str] | None = None) -> Path:
    """A VICON Tracker CSV of one object ``Hand:Hand`` at 100 Hz (default frames 1..200)."""
    body = list(rows) if rows is not None else tracker_rows(frames if frames is not None else range(1, 201))
    path.write_text(TRACKER_HEAD + "\n".join(body) + "\n")
    return path


def foxglove_mcap(path: Path, payloads: Sequence[bytes], log_ns: Sequence[int] | None = None) -> Path:
    """An MCAP file of ``foxglove.PoseInFrame`` JSON messages on ``/hand`` with the given payloads."""
    from mcap.writer import Writer

    times = (
        list(log_ns) if log_ns is not None else [1_000_000_000 + 10_000_000 * i for i in range(len(payloads))]
    )
    with path.open("wb") as f:
        writer = Writer(f)
        writer.start()
        schema = writer.register_schema("foxglove.PoseInFrame", "jsonschema", b"{}")
        channel = writer.register_channel("/hand", "json", schema)
        for t, data in zip(times, payloads, strict=True):
            writer.add_message(channel, t, data, t)
        writer.finish()
    return path


def pose_json(i: int, sec: object = None, nsec: object = 0) -> bytes:
    """A valid PoseInFrame message, sample ``i`` at 100 Hz, with ``timestamp.sec`` replaceable."""
    stamp = {
        "sec": 1 + i // 100 if sec is None else sec,
        "nsec": (i % 100) * 10_000_000 if sec is None else nsec,
    }
    return json.dumps(
        {
            "timestamp": stamp,
            "frame_id": "world",
            "pose": {
                "position": {"x": 0.3 + 0.001 * i, "y": 0.0, "z": 1.0},
                "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0},
            },
        }
    ).encode()


@dataclass(frozen=True)
class Outcome:
    """What the user sees: the exit code and the lines on stderr."""

    code: int
    stderr: str
    stdout: str

    @property
    def lines(self) -> list[str]:
        return [line for line in self.stderr.splitlines() if line.strip()]

    def error(self, code: int, *fragments: str) -> str:
        """Assert one ``mirrorkit: error:`` line with ``code`` and ``fragments``; return the line."""
        assert self.code == code, (self.code, self.stderr)
        assert len(self.lines) == 1, self.stderr
        line = self.lines[0]
        assert line.startswith("mirrorkit: error: "), line
        assert "Traceback" not in self.stderr
        for fragment in fragments:
            assert fragment in line, f"{fragment!r} not in {line!r}"
        return line


def mirrorkit(*args: str | Path) -> Outcome:
    """Run the command line in this process."""
    result = CliRunner().invoke(cli, [str(a) for a in args])
    if result.exception is not None and not isinstance(result.exception, SystemExit):
        raise result.exception
    return Outcome(result.exit_code, result.stderr, result.stdout)


def leftovers(folder: Path) -> list[str]:
    """Temporary files mirrorkit may have left in ``folder``."""
    return sorted(
        p.name for p in folder.iterdir() if p.name.startswith(".") and (".tmp" in p.name or ".bak" in p.name)
    )


def chain_urdf(
    path: Path, joints: int = 6, *, limit: str = 'effort="10" velocity="1"', mass: str = "1"
) -> Path:
    """A URDF of a serial arm: ``joints`` revolute joints about alternating axes, links 0.2 m long,
    a fixed tool frame ``tool`` at the end."""
    axes = ("0 0 1", "0 1 0", "1 0 0")
    parts = ['<robot name="chain">', '  <link name="l0"/>']
    for j in range(1, joints + 1):
        parts += [
            f'  <link name="l{j}"><inertial><mass value="{mass}"/><origin xyz="0 0 0.1"/>'
            f'<inertia ixx="{mass}" ixy="0" ixz="0" iyy="{mass}" iyz="0" izz="{mass}"/></inertial></link>',
            f'  <joint name="j{j}" type="revolute"><parent link="l{j - 1}"/><child link="l{j}"/>'
            f'<origin xyz="0 0 {0.2 if j > 1 else 0.1}"/><axis xyz="{axes[j % 3]}"/>'
            f'<limit lower="-3" upper="3" {limit}/></joint>',
        ]
    parts += [
        '  <link name="tool"/>',
        f'  <joint name="jt" type="fixed"><parent link="l{joints}"/><child link="tool"/>'
        '<origin xyz="0 0 0.1"/></joint>',
        "</robot>",
    ]
    path.write_text("\n".join(parts) + "\n")
    return path


# --- files that inflate: compression bombs and their kin (issue 24) ----------------------------------

#: Zero bytes are fed to a compressor this many at a time (a bomb is never whole in memory here).
_PIECE = 1 << 20


def _compressor(kind: str) -> tuple[Callable[[bytes], bytes], Callable[[], bytes]]:
    """(compress, flush) of a streaming compressor: ``zstd``, ``lz4`` (frame), ``bz2`` or ``""``."""
    if kind == "zstd":
        import zstandard

        z = zstandard.ZstdCompressor(level=1).compressobj()
        return z.compress, z.flush
    if kind == "lz4":
        import lz4.frame

        c = lz4.frame.LZ4FrameCompressor()
        head = [c.begin()]

        def compress(data: bytes) -> bytes:
            return (head.pop() if head else b"") + c.compress(data)

        return compress, lambda: (head.pop() if head else b"") + c.flush()
    if kind == "bz2":
        b = bz2.BZ2Compressor(1)
        return b.compress, b.flush
    return lambda data: data, lambda: b""


def _zeros(count: int) -> Iterator[bytes]:
    while count > 0:
        yield bytes(min(count, _PIECE))
        count -= _PIECE


@dataclass(frozen=True)
class McapPlan:
    """An MCAP file of Foxglove ``PoseInFrame`` JSON written record by record, hostile where asked.

    Attributes:
        channels: Pose channels (``/hand``, or ``/hand0``.. when several), one schema.
        messages: Messages per channel (100 Hz).
        chunks: Chunks the messages are spread over.
        compression: ``zstd``, ``lz4`` or ``""``.
        padding: Zero bytes of a message on ``/padding`` at the end of each chunk.
        declare: The uncompressed size each chunk and its index claim (None: the truth).
        statistics: Write a Statistics record (message counts) in the summary.
        tamper: Change a digit of one message after its chunk's CRC was computed.
        indexes: Write message and chunk indexes (without them a reader walks the records).
        ros2: ROS 2 ``geometry_msgs/msg/PoseStamped`` in CDR under the ``ros2`` profile (a ROS 2
            bag's storage, :func:`ros2_bag`) instead of Foxglove JSON.
    """

    channels: int = 1
    messages: int = 200
    chunks: int = 1
    compression: str = "zstd"
    padding: int = 0
    declare: int | None = None
    statistics: bool = True
    tamper: bool = False
    indexes: bool = True
    ros2: bool = False


def _pose_cdr(i: int) -> bytes:
    """A valid ROS 2 PoseStamped in CDR, sample ``i`` at 100 Hz."""
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_HUMBLE)
    t = ts.types
    msg = t["geometry_msgs/msg/PoseStamped"](
        header=t["std_msgs/msg/Header"](
            stamp=t["builtin_interfaces/msg/Time"](sec=1 + i // 100, nanosec=(i % 100) * 10_000_000),
            frame_id="world",
        ),
        pose=t["geometry_msgs/msg/Pose"](
            position=t["geometry_msgs/msg/Point"](x=0.3 + 0.001 * i, y=0.0, z=1.0),
            orientation=t["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0),
        ),
    )
    return bytes(ts.serialize_cdr(msg, "geometry_msgs/msg/PoseStamped"))


def ros2_bag(folder: Path, plan: McapPlan) -> Path:
    """A ROS 2 bag folder (``metadata.yaml`` + ``bag.mcap``) whose storage is ``plan`` with ROS 2
    messages."""
    from dataclasses import replace

    folder.mkdir()
    mcap_file(folder / "bag.mcap", replace(plan, ros2=True))
    (folder / "metadata.yaml").write_text(
        "rosbag2_bagfile_information:\n"
        "  version: 9\n  storage_identifier: mcap\n  relative_file_paths: [bag.mcap]\n"
        "  duration: {nanoseconds: 2000000000}\n  starting_time: {nanoseconds_since_epoch: 1000000000}\n"
        f"  message_count: {plan.messages}\n  compression_format: ''\n  compression_mode: ''\n"
        "  topics_with_message_count:\n"
        f"  - message_count: {plan.messages}\n"
        "    topic_metadata: {name: /hand, type: geometry_msgs/msg/PoseStamped, serialization_format: cdr,\n"
        "                     offered_qos_profiles: ''}\n"
        "  files: []\n  custom_data: null\n  ros_distro: rosbags\n"
    )
    return folder


def mcap_file(path: Path, plan: McapPlan) -> Path:
    """Write ``plan`` to ``path``; the padding is compressed as it is made, never whole in memory."""
    from mcap.data_stream import RecordBuilder
    from mcap.records import (
        Channel,
        ChunkIndex,
        DataEnd,
        Footer,
        Header,
        Message,
        MessageIndex,
        Schema,
        Statistics,
    )

    def record(*records: Any) -> bytes:
        b = RecordBuilder()
        for r in records:
            r.write(b)
        return b.end()

    topics = ["/hand"] if plan.channels == 1 else [f"/hand{c}" for c in range(plan.channels)]
    if plan.ros2:
        from rosbags.typesys import Stores, get_typestore

        msgdef = get_typestore(Stores.ROS2_HUMBLE).generate_msgdef("geometry_msgs/msg/PoseStamped")[0]
        schema = Schema(id=1, name="geometry_msgs/msg/PoseStamped", encoding="ros2msg", data=msgdef.encode())
    else:
        schema = Schema(id=1, name="foxglove.PoseInFrame", encoding="jsonschema", data=b"{}")
    encoding, payload = ("cdr", _pose_cdr) if plan.ros2 else ("json", pose_json)
    channels = [
        Channel(id=c + 1, topic=t, message_encoding=encoding, metadata={}, schema_id=1)
        for c, t in enumerate(topics)
    ]
    pad = Channel(id=len(topics) + 1, topic="/padding", message_encoding="raw", metadata={}, schema_id=0)
    summary_records: list[Any] = [schema, *channels, pad]
    chunk_indexes = []
    t_of = [1_000_000_000 + 10_000_000 * i for i in range(plan.messages)]
    with path.open("wb") as f:
        f.write(
            MAGIC_MCAP
            + record(
                Header(profile="ros2" if plan.ros2 else "", library="mirrorkit tests/hostile.py"),
                *summary_records,
            )
        )
        for k in range(plan.chunks):
            ids = [i for i in range(plan.messages) if i * plan.chunks // plan.messages == k]
            if not ids:  # more chunks than messages: this one would be empty
                continue
            body, index = bytearray(), {c.id: [] for c in channels}
            for i in ids:
                for c in channels:
                    index[c.id].append((t_of[i], len(body)))
                    body += record(
                        Message(
                            channel_id=c.id,
                            log_time=t_of[i],
                            data=payload(i),
                            publish_time=t_of[i],
                            sequence=i,
                        )
                    )
            pad_head = struct.pack(
                "<BQHIQQ", 0x05, 22 + plan.padding, pad.id, 0, t_of[ids[-1]], t_of[ids[-1]]
            )
            compress, flush = _compressor(plan.compression)
            crc = zlib.crc32(body)
            if plan.tamper:  # one digit of the first message's x (or, in CDR, a byte of its pose)
                found = body.find(b'"x": ')
                at = found + 5 if found >= 0 else len(body) // 2
                body[at] = ord("8") if body[at] == ord("9") else ord("9")
            data = [compress(bytes(body)), compress(pad_head)]
            crc = zlib.crc32(pad_head, crc)
            for piece in _zeros(plan.padding):
                crc = zlib.crc32(piece, crc)
                data.append(compress(piece))
            data.append(flush())
            blob = b"".join(data)
            size = len(body) + len(pad_head) + plan.padding
            declared = size if plan.declare is None else plan.declare
            comp = plan.compression.encode()
            fields = struct.pack("<QQQI", t_of[ids[0]], t_of[ids[-1]], declared, crc)
            fields += struct.pack("<I", len(comp)) + comp + struct.pack("<Q", len(blob))
            start = f.tell()
            f.write(struct.pack("<BQ", 0x06, len(fields) + len(blob)) + fields + blob)
            chunk_length = f.tell() - start
            if not plan.indexes:
                continue
            offsets = {}
            for c in channels:
                offsets[c.id] = f.tell()
                f.write(record(MessageIndex(channel_id=c.id, records=index[c.id])))
            chunk_indexes.append(
                ChunkIndex(
                    message_start_time=t_of[ids[0]],
                    message_end_time=t_of[ids[-1]],
                    chunk_start_offset=start,
                    chunk_length=chunk_length,
                    message_index_offsets=offsets,
                    message_index_length=f.tell() - start - chunk_length,
                    compression=plan.compression,
                    compressed_size=len(blob),
                    uncompressed_size=declared,
                )
            )
        f.write(record(DataEnd(data_section_crc=0)))
        summary_start = f.tell()
        if plan.statistics:
            counts = {c.id: plan.messages for c in channels} | {pad.id: plan.chunks}
            stats = Statistics(
                message_count=sum(counts.values()),
                schema_count=1,
                channel_count=len(channels) + 1,
                attachment_count=0,
                metadata_count=0,
                chunk_count=plan.chunks,
                message_start_time=t_of[0],
                message_end_time=t_of[-1],
                channel_message_counts=counts,
            )
            summary_records.append(stats)
        f.write(record(*summary_records, *chunk_indexes))
        f.write(
            record(Footer(summary_start=summary_start, summary_offset_start=0, summary_crc=0)) + MAGIC_MCAP
        )
    return path


MAGIC_MCAP = b"\x89MCAP0\r\n"


def _ros1_records(buf: bytes, at: int) -> Iterator[tuple[int, list[tuple[bytes, bytes]], bytes, int]]:
    """(start, header fields, data, end) of each ROS 1 bag record from byte ``at``."""
    while at < len(buf):
        (head_len,) = struct.unpack_from("<I", buf, at)
        head, fields, k = buf[at + 4 : at + 4 + head_len], [], 0
        while k < len(head):
            (n,) = struct.unpack_from("<I", head, k)
            name, _, value = head[k + 4 : k + 4 + n].partition(b"=")
            fields.append((name, value))
            k += 4 + n
        (data_len,) = struct.unpack_from("<I", buf, at + 4 + head_len)
        data_at = at + 8 + head_len
        yield at, fields, buf[data_at : data_at + data_len], data_at + data_len
        at = data_at + data_len


def _ros1_record(fields: list[tuple[bytes, bytes]], data: bytes) -> bytes:
    head = b"".join(struct.pack("<I", len(n) + 1 + len(v)) + n + b"=" + v for n, v in fields)
    return struct.pack("<I", len(head)) + head + struct.pack("<I", len(data)) + data


def ros1_bomb(
    path: Path,
    compression: str = "bz2",
    padding: int = 0,
    declare: int | None = None,
    seed: Path | None = None,
) -> Path:
    """The fixture bag (or ``seed``, an uncompressed ROS 1 bag) with every chunk compressed by
    ``compression`` and followed by ``padding`` zero bytes inside it; each chunk's ``size`` field
    claims ``declare`` bytes (None: the truth). The padding is compressed as it is made."""
    src = (seed or Path(__file__).resolve().parent.parent / "fixtures" / "hand_ros1.bag").read_bytes()
    line = src.index(b"\n") + 1
    out, moved, index_pos_at = bytearray(src[:line]), {}, None
    for start, fields, data, end in _ros1_records(src, line):
        moved[start] = len(out)
        op = dict(fields)[b"op"]
        if op == b"\x05":
            compress, flush = _compressor(compression)
            pieces = [compress(data), *(compress(z) for z in _zeros(padding)), flush()]
            size = len(data) + padding if declare is None else declare
            fields = [
                (b"op", op),
                (b"compression", (compression or "none").encode()),
                (b"size", struct.pack("<I", size)),
            ]
            out += _ros1_record(fields, b"".join(pieces))
            continue
        if op == b"\x03":
            index_pos_at = len(out)
        out += _ros1_record(fields, data) if op != b"\x03" else src[start:end]
    moved[len(src)] = len(out)
    assert index_pos_at is not None
    # Record positions moved: the bag header's index_pos and each chunk info's chunk_pos follow.
    for start, fields, _, end in list(_ros1_records(bytes(out), line)):
        for name, value in fields:
            if name in (b"index_pos", b"chunk_pos"):
                (old,) = struct.unpack("<Q", value)
                at = bytes(out).index(name + b"=" + value, start, end) + len(name) + 1
                out[at : at + 8] = struct.pack("<Q", moved[old])
    path.write_bytes(bytes(out))
    return path


def npz_member(
    path: Path, name: str = "t_ns", *, shape: tuple[int, ...] | None = None, inflate: int = 0
) -> Path:
    """An NPZ of ``mirrorkit upsample``'s arrays in which member ``name`` declares ``shape`` in its
    header (without the data), or holds ``inflate`` zero bytes (deflated as they are made)."""
    import numpy as np

    arrays = {
        "t_ns": np.arange(300, dtype=np.int64) * 1_000_000,
        "p": np.zeros((300, 3)),
        "v": np.zeros((300, 3)),
        "w": np.zeros((300, 3)),
    }
    arrays["q"] = np.tile([1.0, 0.0, 0.0, 0.0], (300, 1))
    with zipfile.ZipFile(path, "w", compression=zipfile.ZIP_DEFLATED) as z:
        for key, a in arrays.items():
            with z.open(f"{key}.npy", "w", force_zip64=True) as f:
                if key != name:
                    np.lib.format.write_array(f, a)
                    continue
                header = {"descr": np.lib.format.dtype_to_descr(a.dtype), "fortran_order": False}
                header["shape"] = shape if shape is not None else (inflate // a.dtype.itemsize,)
                np.lib.format.write_array_header_1_0(f, header)
                for piece in _zeros(inflate):
                    f.write(piece)
    return path


def ros1_nsec(path: Path, nsec: int, message: int = 3) -> Path:
    """The fixture bag with ``header.stamp.nsec`` of pose message ``message`` set to ``nsec``."""
    from rosbags.rosbag1 import Reader

    seed = Path(__file__).resolve().parent.parent / "fixtures" / "hand_ros1.bag"
    raw = bytearray(seed.read_bytes())
    with Reader(seed) as reader:
        conn = next(c for c in reader.connections if c.topic == "/vicon/hand/pose")
        entry = sorted(reader.indexes[conn.id])[message]
        at = reader.chunks[entry.chunk_pos].datapos + entry.offset  # the chunk is stored as it is
    (head_len,) = struct.unpack_from("<I", raw, at)
    data_at = at + 4 + head_len + 4
    raw[data_at + 8 : data_at + 12] = struct.pack("<I", nsec)  # after seq and sec
    path.write_bytes(bytes(raw))
    return path
