"""Reader of MCAP files: ROS 2 CDR pose channels and Foxglove JSON poses and transforms.

Channels read:

- ``message_encoding == "cdr"`` with a ``ros2msg``/``ros2idl`` schema of one of
  :data:`mirrorkit.io.rosmsg.SUPPORTED_TYPES` (decoded from their bytes with numpy; mcap_ros2's
  decoder is the fallback for other layouts),
- ``message_encoding == "json"`` with schema ``foxglove.PoseInFrame`` (a pose topic),
  ``foxglove.FrameTransform`` or ``foxglove.FrameTransforms`` (``parent->child`` pairs, like TF).

Counts come from the summary's statistics, else from the message indexes (no chunk is inflated to
count). Messages are cut out of the chunks with the message indexes and numpy; a file without chunk
or message indexes (or without a summary) is read once, record by record. Order: log time, as
``mcap`` and rosbags give it. Every length a damaged file claims is checked against its size before
anything is read; every chunk is inflated within the bounds of :mod:`mirrorkit.io.bounds` and
checked against its CRC.
"""

from __future__ import annotations

import contextlib
import dataclasses
import io
import struct
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any, cast

import numpy as np
from mcap.data_stream import ReadDataStream
from mcap.exceptions import McapError
from mcap.reader import SeekingReader
from mcap.records import Channel, Chunk, ChunkIndex, Message, Schema
from mcap.stream_reader import StreamReader, breakup_chunk
from mcap.summary import Summary
from mcap_ros2._vendor.rosidl_adapter.parser import InvalidSpecification

from mirrorkit.core.errors import InputError
from mirrorkit.core.stream import T_NS_LIMIT, IntArray, LogContents, Selection
from mirrorkit.io import bounds, damage, rosmsg, rostopics
from mirrorkit.io.trajectory_csv import declared_rate
from mirrorkit.io.trajectory_writers import MCAP_TOPIC

FOXGLOVE_KINDS = {
    "foxglove.PoseInFrame": "pose",
    "foxglove.FrameTransform": "tf",
    "foxglove.FrameTransforms": "tf",
}
_ROS2_SCHEMAS = ("ros2msg", "ros2idl")
_OP_MESSAGE = 0x05
_OP_CHUNK = 0x06
_OP_MESSAGE_INDEX = 0x07
_RECORD_HEAD = 9  # opcode u8 + length u64
_MAGIC = b"\x89MCAP0\r\n"
_MAGIC_BYTES = len(_MAGIC)
_FOOTER_AND_MAGIC = _RECORD_HEAD + 8 + 8 + 4 + _MAGIC_BYTES  # footer: summary start, offset start, crc
_MESSAGE_HEAD = _RECORD_HEAD + 2 + 4 + 8 + 8  # + channel_id u16, sequence u32, log_time, publish_time u64
_DAMAGE: tuple[type[BaseException], ...] = (McapError, *damage.DAMAGE)
try:
    import zstandard

    _DAMAGE = (*_DAMAGE, zstandard.ZstdError)
except ImportError:  # pragma: no cover - mcap reads zstd chunks only with it
    zstandard = None  # type: ignore[assignment]
# mcap_ros2 on a schema it cannot parse (its vendored rosidl parser raises NameError for bad names).
_SCHEMA_DAMAGE: tuple[type[BaseException], ...] = (*_DAMAGE, InvalidSpecification, NameError, TypeError)
# mcap_ros2's decoder on bytes that do not fit the schema.
_DECODE_DAMAGE: tuple[type[BaseException], ...] = (*_DAMAGE, TypeError, AttributeError, NotImplementedError)
_DAMAGE_HINT = (
    "copy the file again if it was cut short; `mcap recover IN -o OUT` rescues the messages of a damaged file"
)


@dataclass
class _Group:
    """The channels of one topic with one schema and encoding (an MCAP topic may have several)."""

    topic: rosmsg.Topic
    channels: list[Channel]
    schema: Schema | None
    encoding: str
    cached: tuple[IntArray, rosmsg.Raw] | None = field(default=None)


def read(path: Path, selection: Selection) -> LogContents:
    """Read the selected pose stream of an MCAP file.

    Poses are in metres, quaternions (w, x, y, z) converted from ROS and Foxglove (x, y, z, w); times
    are header stamps (Foxglove ``timestamp``) [ns], log time where a stamp is zero or everywhere
    with ``selection.time == "log"``.

    Args:
        path: The MCAP file.
        selection: ``topic`` and/or ``frame``/``parent`` (TF, FrameTransform).

    Raises:
        InputError: not an MCAP file, truncated or corrupt, or an empty topic.
        SelectionError: no stream or several match the selection.
    """
    with _opened(path) as f:
        size = path.stat().st_size
        if size < _MAGIC_BYTES + _FOOTER_AND_MAGIC:
            raise InputError(
                f"the file is cut short: {size} bytes cannot hold an MCAP header and footer",
                path=path,
                where=f"byte {size}",
                hint=_DAMAGE_HINT,
            )
        f.seek(size - _MAGIC_BYTES)
        if f.read(_MAGIC_BYTES) != _MAGIC:
            raise InputError(
                "the file is cut short or damaged: it does not end with the MCAP magic",
                path=path,
                where=f"byte {size}",
                hint=_DAMAGE_HINT,
            )
        try:
            f.seek(0)
            reader = SeekingReader(f, record_size_limit=size)
            summary = reader.get_summary()
        except _DAMAGE as exc:
            raise InputError(
                f"no valid MCAP footer at the end, the file is cut short or corrupt ({damage.message(exc)})",
                path=path,
                where=f"byte {size - _FOOTER_AND_MAGIC}",
                hint=_DAMAGE_HINT,
            ) from None
        log = _Log(path, f, reader, summary)
        groups = {g.topic: g for g in log.groups()}
        contents = rostopics.contents(path, "mcap", list(groups), lambda t: log.decode(groups[t]), selection)
        return _as_command(contents, reader, summary)


#: The format of an MCAP written by ``mirrorkit upsample``: a command, taken as it is (as its
#: CSV and NPZ are).
FORMAT_COMMAND = "mirrorkit-mcap"


def _as_command(contents: LogContents, reader: SeekingReader, summary: Summary | None) -> LogContents:
    """``contents`` as a command already up-sampled when the file is ``mirrorkit upsample``'s (its
    ``mirrorkit`` metadata, the pose on its topic, selected), declaring the rate it was written at;
    else as it is."""
    names = {m.name for m in summary.metadata_indexes} if summary is not None else set()
    if "mirrorkit" not in names or contents.stream.source.name != MCAP_TOPIC:
        return contents
    meta: Any = {}
    for record in reader.iter_metadata():
        if record.name == "mirrorkit":
            try:
                meta = bounds.loads_json(record.metadata.get("parameters", "{}"))
            except ValueError:  # not JSON, or nested too deeply: no declared rate
                meta = {}
    source = dataclasses.replace(
        contents.stream.source, format=FORMAT_COMMAND, declared_rate_hz=declared_rate(meta)
    )
    stream = dataclasses.replace(contents.stream, source=source)
    return dataclasses.replace(contents, format=FORMAT_COMMAND, stream=stream)


@contextlib.contextmanager
def _opened(path: Path) -> Iterator[IO[bytes]]:
    try:
        f = path.open("rb")
    except OSError as exc:
        raise InputError(f"cannot read: {exc.strerror}", path=path, hint="check the path") from None
    with f:
        yield cast(IO[bytes], Clamped(f, path.stat().st_size))


class Clamped(io.BufferedIOBase):
    """A read-only file whose ``read(n)`` never asks for more than the bytes left.

    ``mcap`` reads a record by the length it claims; a corrupt length would make it allocate up to
    that many bytes first.
    """

    def __init__(self, f: IO[bytes], size: int) -> None:
        super().__init__()
        self._f = f
        self._size = size

    def read(self, n: int | None = -1) -> bytes:
        left = max(self._size - self._f.tell(), 0)
        return self._f.read(left if n is None or n < 0 else min(n, left))

    def seek(self, offset: int, whence: int = io.SEEK_SET) -> int:
        return self._f.seek(offset, whence)

    def tell(self) -> int:
        return self._f.tell()

    def readable(self) -> bool:
        return True

    def seekable(self) -> bool:
        return True


def _classify(channel: Channel, schema: Schema | None) -> tuple[str, str | None, str]:
    """(type name, kind, note) of a channel."""
    name = schema.name if schema is not None else ""
    if channel.message_encoding == "cdr" and schema is not None and schema.encoding in _ROS2_SCHEMAS:
        kind = rosmsg.ros_kind(name)
        return rosmsg.normalize_type(name) if kind else name, kind, ""
    if channel.message_encoding == "json" and name in FOXGLOVE_KINDS:
        return name, FOXGLOVE_KINDS[name], ""
    if name in FOXGLOVE_KINDS or rosmsg.ros_kind(name):
        return name, None, f"{channel.message_encoding} encoding is not supported"
    return name or "no schema", None, ""


class _Log:
    """An open MCAP file: its channels and the raw messages of a group of them."""

    def __init__(self, path: Path, f: IO[bytes], reader: SeekingReader, summary: Summary | None) -> None:
        self.path = path
        self.f = f
        self.reader = reader
        self.summary = summary
        self.size = path.stat().st_size
        self.inflation = bounds.Inflation(path, self.size)
        self.scanned: dict[int, tuple[list[int], list[bytes]]] | None = None
        self.channels: dict[int, Channel] = {}
        self.schemas: dict[int, Schema] = {}
        if summary is not None:
            self.channels, self.schemas = dict(summary.channels), dict(summary.schemas)
        else:
            self._scan()

    def _scan(self) -> None:
        """Read every message once, record by record (no summary, or no usable index); chunks are
        inflated within the file's bounds, not by ``mcap``'s iterator, which inflates what they claim."""
        scanned: dict[int, tuple[list[int], list[bytes]]] = {}
        count = 0

        def take(record: object) -> None:
            nonlocal count
            if isinstance(record, Schema):
                self.schemas.setdefault(record.id, record)
            elif isinstance(record, Channel):
                self.channels.setdefault(record.id, record)
            elif isinstance(record, Message):
                log, data = scanned.setdefault(record.channel_id, ([], []))
                log.append(record.log_time)
                data.append(record.data)
                count += 1

        try:
            self.f.seek(0)
            for record in StreamReader(self.f, emit_chunks=True, record_size_limit=self.size).records:
                if isinstance(record, Chunk):
                    at = self.f.tell()  # after the chunk: a name for it
                    inner = dataclasses.replace(record, compression="", data=self._inflate(record, at))
                    for r in breakup_chunk(inner):
                        take(r)
                else:
                    take(record)
        except _DAMAGE as exc:
            raise damage.error(
                f"cannot read message {count}",
                exc,
                path=self.path,
                where=f"message {count}",
                hint=_DAMAGE_HINT,
            ) from None
        unknown = set(scanned) - set(self.channels)
        if unknown:
            raise InputError(
                f"a message of channel {min(unknown)}, which the file never defines",
                path=self.path,
                where=f"channel {min(unknown)}",
                hint=_DAMAGE_HINT,
            )
        self.scanned = scanned

    def _count(self, channel: Channel) -> int | None:
        if self.scanned is not None:
            return len(self.scanned.get(channel.id, ((), ()))[0])
        stats = self.summary.statistics if self.summary is not None else None
        if stats is not None:
            return stats.channel_message_counts.get(channel.id, 0)
        return self._indexed_count(channel)

    def _indexed_count(self, channel: Channel) -> int | None:
        """The channel's messages counted in its message indexes (a file without statistics),
        without inflating a chunk; None without such indexes."""
        indexes = self.summary.chunk_indexes if self.summary is not None else []
        if not indexes or not all(c.message_index_offsets for c in indexes):
            return None
        total = 0
        for chunk_index in indexes:
            offset = chunk_index.message_index_offsets.get(channel.id)
            if offset is None:
                continue
            self.f.seek(offset)
            head = self.f.read(_RECORD_HEAD + 6)
            if len(head) < _RECORD_HEAD + 6 or head[0] != _OP_MESSAGE_INDEX:
                return None
            (nbytes,) = struct.unpack_from("<I", head, _RECORD_HEAD + 2)
            total += nbytes // 16
        return total

    def groups(self) -> list[_Group]:
        grouped: dict[tuple[str, str, str], list[Channel]] = {}
        for channel in sorted(self.channels.values(), key=lambda c: c.id):
            schema = self.schemas.get(channel.schema_id)
            name, _, _ = _classify(channel, schema)
            grouped.setdefault((channel.topic, name, channel.message_encoding), []).append(channel)
        out = []
        for (topic, name, encoding), channels in grouped.items():
            schema = self.schemas.get(channels[0].schema_id)
            _, kind, note = _classify(channels[0], schema)
            counts = [self._count(c) for c in channels]
            group = _Group(rosmsg.Topic(topic, name, 0, kind, note), channels, schema, encoding)
            if any(c is None for c in counts):  # no statistics: count by reading
                group.cached = self.messages(group) if kind else None
                total = len(group.cached[1]) if group.cached else 0
            else:
                total = sum(c for c in counts if c is not None)
            group.topic = rosmsg.Topic(topic, name, total, kind, note)
            out.append(group)
        return out

    def messages(self, group: _Group) -> tuple[IntArray, rosmsg.Raw]:
        """Log times and bytes of every message of the group's channels, in log-time order."""
        if group.cached is not None:
            return group.cached
        ids = {c.id for c in group.channels}
        if self.scanned is None:
            fast = self._from_chunks(ids)
            if fast is not None:
                return fast
            self._scan()
        assert self.scanned is not None
        log = [t for i in sorted(ids) for t in self.scanned.get(i, ([], []))[0]]
        data = [d for i in sorted(ids) for d in self.scanned.get(i, ([], []))[1]]
        log_ns = np.array(log, dtype=np.uint64)
        if np.any(log_ns > np.iinfo(np.int64).max):
            raise InputError(
                "log time beyond the year 2262", path=self.path, where=group.topic.name, hint=_DAMAGE_HINT
            )
        order = np.argsort(log_ns, kind="stable")
        return log_ns.astype(np.int64)[order], rosmsg.Raw.join([data[i] for i in order.tolist()])

    def _from_chunks(self, ids: set[int]) -> tuple[IntArray, rosmsg.Raw] | None:
        """The messages cut out of each chunk at the offsets of its message indexes, with numpy.

        ``mcap``'s iterator builds a record object per message (~8 µs); this reads each chunk and
        its message indexes once. None when the file has no chunk or message indexes (the caller
        scans instead).
        """
        assert self.summary is not None
        if not self.summary.chunk_indexes:
            return None
        pieces: list[bytes] = []
        entries: list[IntArray] = []  # (log_time, piece number, offset in piece) per message
        for chunk_index in self.summary.chunk_indexes:
            if not chunk_index.message_index_offsets:
                return None
            offsets = [o for i, o in chunk_index.message_index_offsets.items() if i in ids]
            if not offsets:
                continue
            try:
                data = self._chunk(chunk_index)
                for offset in offsets:
                    pairs = self._message_index(offset)
                    entries.append(
                        np.column_stack([pairs[:, 0], np.full(pairs.shape[0], len(pieces)), pairs[:, 1]])
                    )
            except _DAMAGE as exc:
                raise damage.error(
                    "cannot read chunk",
                    exc,
                    path=self.path,
                    where=f"byte {chunk_index.chunk_start_offset}",
                    hint=_DAMAGE_HINT,
                ) from None
            pieces.append(data)
        if not entries:
            empty = np.zeros(0, dtype=np.int64)
            return empty, rosmsg.Raw(b"", empty, empty)
        index = np.concatenate(entries)
        index = index[np.lexsort((index[:, 2], index[:, 1], index[:, 0]))]  # log time, then file order
        sizes = np.array([len(p) for p in pieces], dtype=np.int64)
        at, piece_size = index[:, 2], sizes[index[:, 1]]
        if np.any(at < 0) or np.any(at + _MESSAGE_HEAD > piece_size) or np.any(index[:, 0] < 0):
            return None  # an index that points outside its chunk: let mcap's iterator judge the file
        base = (np.cumsum(sizes) - sizes)[index[:, 1]]
        return self._cut(b"".join(pieces), base + at, base + piece_size, index[:, 0], ids)

    def _chunk(self, chunk_index: ChunkIndex) -> bytes:
        """The uncompressed records of a chunk; every length is checked against the file's size,
        what it inflates to against :mod:`mirrorkit.io.bounds`, and its CRC."""
        if chunk_index.chunk_start_offset + chunk_index.chunk_length > self.size:
            raise McapError("chunk beyond the end of the file")
        self.f.seek(chunk_index.chunk_start_offset)
        blob = self.f.read(chunk_index.chunk_length)
        if len(blob) < _RECORD_HEAD or blob[0] != _OP_CHUNK:
            raise McapError("no chunk where the chunk index points")
        chunk = Chunk.read(ReadDataStream(io.BytesIO(blob[_RECORD_HEAD:])))
        if chunk.uncompressed_size != chunk_index.uncompressed_size:
            raise McapError("chunk and chunk index disagree on its size")
        return self._inflate(chunk, chunk_index.chunk_start_offset)

    def _inflate(self, chunk: Chunk, at: int) -> bytes:
        """The records of ``chunk`` (at byte ``at``), inflated within the file's bounds and checked
        against the chunk's CRC.

        Raises:
            InputError: a bound exceeded, or the CRC does not match (the chunk is damaged).
        """
        if chunk.compression not in ("", "zstd", "lz4"):
            raise McapError(f"unsupported chunk compression {chunk.compression!r}")
        where = f"chunk at byte {at}"
        data = self.inflation.inflate(at, chunk.compression, chunk.data, chunk.uncompressed_size, where)
        if not bounds.crc_matches(data, chunk.uncompressed_crc):
            raise InputError(
                f"the chunk's bytes do not match its CRC-32 (0x{chunk.uncompressed_crc:08x}): "
                "they are damaged",
                path=self.path,
                where=where,
                hint=_DAMAGE_HINT,
            )
        return data

    def _message_index(self, offset: int) -> IntArray:
        """(log_time, offset) pairs of a MessageIndex record, shape (K, 2)."""
        self.f.seek(offset)
        head = self.f.read(_RECORD_HEAD + 6)
        if len(head) < _RECORD_HEAD + 6 or head[0] != _OP_MESSAGE_INDEX:
            raise McapError(f"no message index at byte {offset}")
        (nbytes,) = struct.unpack_from("<I", head, _RECORD_HEAD + 2)
        if offset + _RECORD_HEAD + 6 + nbytes > self.size:
            raise McapError(f"message index beyond the end of the file at byte {offset}")
        body = self.f.read(nbytes)
        if len(body) != nbytes or nbytes % 16:
            raise McapError(f"truncated message index at byte {offset}")
        return np.frombuffer(body, dtype="<u8").reshape(-1, 2).astype(np.int64)

    def _cut(
        self, buf: bytes, record: IntArray, limit: IntArray, log_ns: IntArray, ids: set[int]
    ) -> tuple[IntArray, rosmsg.Raw] | None:
        """Check the Message record at each offset ``record`` (its header inside ``limit``) and return
        the data ranges; None when one is not a message of the channels as the index claims."""
        u8 = np.frombuffer(buf, dtype=np.uint8)
        length = _le(u8, record + 1, 8)
        channel = _le(u8, record + _RECORD_HEAD, 2)
        end = record + _RECORD_HEAD + length
        if (
            np.any(u8[record] != _OP_MESSAGE)
            or np.any(length < _MESSAGE_HEAD - _RECORD_HEAD)
            or np.any(end > limit)
        ):
            return None
        if not np.isin(channel, list(ids)).all():
            return None
        if np.any(_le(u8, record + _RECORD_HEAD + 6, 8) != log_ns):
            return None
        return log_ns.copy(), rosmsg.Raw(buf, record + _MESSAGE_HEAD, end)

    def decode(self, group: _Group) -> rosmsg.Decoded:
        log_ns, raw = self.messages(group)
        topic = group.topic
        if group.encoding == "json":
            return rosmsg.Decoded(log_ns, _foxglove_poses(self.path, topic, raw))
        return rosmsg.Decoded(
            log_ns,
            rosmsg.decode_topic(topic, raw, cdr=True, deserialize=self._deserializer(group), path=self.path),
        )

    def _deserializer(self, group: _Group) -> Callable[[int, bytes], Any]:
        """mcap_ros2's decoder for the group's schema, built on first use."""
        decoders: list[Callable[[bytes], Any]] = []

        def fail(where: str, what: str, exc: BaseException, hint: str) -> InputError:
            return damage.error(what, exc, path=self.path, where=where, hint=hint)

        def deserialize(i: int, data: bytes) -> object:
            if not decoders:
                decoders.append(self._decoder(group, fail))
            try:
                return decoders[0](data)
            except _DECODE_DAMAGE as exc:
                raise fail(
                    f"{group.topic.name} message {i}",
                    f"cannot decode {group.topic.type}",
                    exc,
                    "the message bytes do not match the channel's schema; is the file corrupt?",
                ) from None

        return deserialize

    def _decoder(self, group: _Group, fail: Callable[[str, str, BaseException, str], InputError]) -> Any:
        from mcap_ros2.decoder import DecoderFactory  # mcap_ros2: the fallback, for other layouts only

        try:
            with contextlib.redirect_stderr(io.StringIO()):  # the schema parser prints its complaints
                decoder = DecoderFactory().decoder_for("cdr", group.schema)
        except _SCHEMA_DAMAGE as exc:
            raise fail(
                group.topic.name, f"cannot parse the schema of {group.topic.type}", exc, _DAMAGE_HINT
            ) from None
        if decoder is None:
            encoding = group.schema.encoding if group.schema is not None else "none"
            raise InputError(
                f"no ROS 2 decoder for schema encoding {encoding}",
                path=self.path,
                where=group.topic.name,
                hint="mcap_ros2 decodes ros2msg schemas only",
            )
        return decoder


def _le(u8: np.ndarray, at: IntArray, nbytes: int) -> IntArray:
    """Little-endian unsigned integers of ``nbytes`` at each byte offset ``at``."""
    b = u8[at[:, None] + np.arange(nbytes)].astype(np.uint64)
    out = np.zeros(at.shape[0], dtype=np.uint64)
    for k in range(nbytes):
        out |= b[:, k] << np.uint64(8 * k)
    return out.astype(np.int64)


def _whole(value: Any, name: str, low: int, high: int) -> int:
    """A JSON integer within [low, high) (not a float, a string or a bool)."""
    if isinstance(value, bool) or not isinstance(value, int):
        raise ValueError(f"{name} must be a JSON integer, got {value!r}"[:120])
    if not low <= value < high:
        raise ValueError(f"{name} = {value} is outside {low}..{high - 1}")
    return value


def _stamp(value: Any) -> int:
    """A Foxglove ``Time`` {sec, nsec} [ns], within ±:data:`mirrorkit.core.stream.T_NS_LIMIT`."""
    if not isinstance(value, dict):
        raise ValueError(f"timestamp must be an object {{sec, nsec}}, got {value!r}"[:120])
    limit_s = T_NS_LIMIT // 1_000_000_000
    sec = _whole(value.get("sec", 0), "timestamp.sec", -limit_s, limit_s)
    return sec * 1_000_000_000 + _whole(value.get("nsec", 0), "timestamp.nsec", 0, 1_000_000_000)


def _frame(value: Any, name: str) -> str:
    if not isinstance(value, str):
        raise ValueError(f"{name} must be a JSON string, got {value!r}"[:120])
    return value


def _number(value: Any) -> float:
    if value is None:
        return float("nan")
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ValueError(f"a coordinate must be a JSON number, got {value!r}"[:120])
    return float(value)


def _xyz_qwxyz(position: Any, rotation: Any) -> tuple[float, ...]:
    """Foxglove Vector3/Quaternion objects → (x, y, z, qw, qx, qy, qz); absent fields take the
    schema defaults (0, and w = 1)."""
    p = [_number(position.get(k, 0.0)) for k in "xyz"]
    q = [_number(rotation.get(k, 1.0 if k == "w" else 0.0)) for k in "wxyz"]
    return (*p, *q)


def _foxglove_rows(schema: str, i: int, msg: Any) -> list[tuple[int, int, str, str | None, Sequence[float]]]:
    if schema == "foxglove.PoseInFrame":
        pose = msg["pose"]
        return [
            (
                i,
                _stamp(msg.get("timestamp", {})),
                _frame(msg.get("frame_id", ""), "frame_id"),
                None,
                _xyz_qwxyz(pose["position"], pose["orientation"]),
            )
        ]
    transforms = msg["transforms"] if schema == "foxglove.FrameTransforms" else [msg]
    return [
        (
            i,
            _stamp(tr.get("timestamp", {})),
            _frame(tr.get("parent_frame_id", ""), "parent_frame_id"),
            _frame(tr.get("child_frame_id", ""), "child_frame_id"),
            _xyz_qwxyz(tr.get("translation", {}), tr.get("rotation", {})),
        )
        for tr in transforms
    ]


def _foxglove_poses(path: Path, topic: rosmsg.Topic, raw: rosmsg.Raw) -> rosmsg.Poses:
    rows: list[tuple[int, int, str, str | None, Sequence[float]]] = []
    for i in range(len(raw)):
        try:
            rows.extend(_foxglove_rows(topic.type, i, bounds.loads_json(raw.payload(i))))
        except (ValueError, KeyError, TypeError, AttributeError) as exc:
            raise damage.error(
                f"not a {topic.type} message",
                exc,
                path=path,
                where=f"{topic.name} message {i}",
                hint="the JSON does not follow the Foxglove schema",
            ) from None
    return rosmsg.Poses.from_rows(rows)
