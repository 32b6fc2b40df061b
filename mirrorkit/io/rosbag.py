"""Reader of ROS 1 bags (v2.0) and ROS 2 bags (sqlite3 or mcap storage), with rosbags.

The file is read through rosbags' own readers (``rosbags.rosbag1.Reader``, ``rosbags.rosbag2.Reader``)
rather than ``AnyReader``: AnyReader takes the ROS version from the file suffix (``.bag``), and it
builds a typestore from, and checks the hash of, every type in the bag, so one odd type on an unused
topic would stop the read. The supported pose types are decoded from their bytes with numpy
(:func:`mirrorkit.io.rosmsg.decode_raw`); rosbags' deserializer, with the bag's own message
definitions, is the fallback for other layouts.

A ROS 2 bag is a directory with ``metadata.yaml``; a ``.db3`` (or ``.mcap``) storage file given
directly is read through its directory when ``metadata.yaml`` is beside it, else on its own.
"""

from __future__ import annotations

import functools
import itertools
import os
import stat
import struct
import tempfile
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import IO, Any, cast

import apsw
import numpy as np
import numpy.typing as npt
from mcap.exceptions import McapError
from mcap.records import Chunk
from mcap.stream_reader import StreamReader
from rosbags.interfaces import Connection, MessageDefinitionFormat
from rosbags.rosbag1 import Reader as Reader1
from rosbags.rosbag1 import ReaderError as ReaderError1
from rosbags.rosbag2 import Reader as Reader2
from rosbags.rosbag2 import ReaderError as ReaderError2
from rosbags.rosbag2 import storage_mcap
from rosbags.serde import SerdeError
from rosbags.typesys import Stores, TypesysError, get_types_from_msg, get_typestore

from mirrorkit.core.errors import InputError
from mirrorkit.core.stream import IntArray, LogContents, Selection
from mirrorkit.io import bounds, damage, rosmsg, rostopics
from mirrorkit.io.mcap import Clamped

_ROS1_MAGIC = b"#ROSBAG V"
_ROS1_LINE = b"#ROSBAG V2.0\n"
_ROS1_HEADER_BYTES = len(_ROS1_LINE) + 4096  # the bag header record is padded to 4 KiB
_SQLITE_MAGIC = b"SQLite format 3\x00"
_MCAP_MAGIC = b"\x89MCAP0\r\n"
# What rosbags lets escape from a damaged file besides its ReaderError (seen with truncated bags).
_DAMAGE: tuple[type[BaseException], ...] = (
    ReaderError1,
    ReaderError2,
    *damage.DAMAGE,
    TypeError,  # NULL fields of a damaged sqlite3 database
    MemoryError,  # rosbags' mcap storage reads a record by the (damaged) length it claims
    AssertionError,
    apsw.Error,  # sqlite3 storage
)
_MCAP_DAMAGE: tuple[type[BaseException], ...] = (McapError, *damage.DAMAGE)
_HINT_ROS1 = "copy the bag again if it was cut short; `rosbag reindex` rebuilds the index of an unclosed bag"
_HINT_ROS2 = "copy the bag again if it was cut short; `ros2 bag reindex` rebuilds a lost metadata.yaml"
_TFMESSAGE_MSG = "geometry_msgs/TransformStamped[] transforms\n"


def read(path: Path, selection: Selection) -> LogContents:
    """Read the selected pose stream of a ROS 1 or ROS 2 bag.

    Poses are in metres, quaternions (w, x, y, z) converted from ROS (x, y, z, w); times are header
    stamps [ns] (log time where a stamp is zero, or everywhere with ``selection.time == "log"``).

    Args:
        path: A ROS 1 bag file, a ROS 2 bag directory, or its ``.db3`` storage file.
        selection: ``topic`` and/or ``frame``/``parent`` (TF); none when the bag holds one stream.

    Raises:
        InputError: unreadable, corrupt or truncated bag, or an empty topic.
        SelectionError: no stream or several match the selection.
    """
    with _located(path) as (target, ros1):
        fmt = "ros1-bag" if ros1 else "ros2-bag"
        unwalked = None if ros1 else _bound_mcap_storage(target, path)
        try:
            reader: Reader1 | Reader2 = Reader1(target) if ros1 else Reader2(target)
            reader.open()
        except _DAMAGE as exc:
            where, what = _ros1_damage(path) if ros1 else (None, None)
            text = damage.message(exc).replace(str(target), str(path))  # not the name of a temporary link
            raise InputError(
                what or f"cannot open the {'ROS 1' if ros1 else 'ROS 2'} bag: {text}",
                path=path,
                where=where,
                hint=_HINT_ROS1 if ros1 else _HINT_ROS2,
            ) from None
        if unwalked is not None:  # rosbags read what mirrorkit could not check: refused all the same
            reader.close()
            raise unwalked
        if isinstance(reader, Reader1):
            _bound_chunks(reader, path)
        try:
            groups: dict[tuple[str, str], list[Connection]] = {}
            for conn in reader.connections:
                if not isinstance(conn.topic, str) or not isinstance(conn.msgtype, str):
                    raise InputError(
                        "the bag lists a topic without a name or type",
                        path=path,
                        where=f"connection {conn.id}",
                        hint=_HINT_ROS1 if ros1 else _HINT_ROS2,
                    )
                groups.setdefault((conn.topic, rosmsg.normalize_type(conn.msgtype)), []).append(conn)
            topics = {
                key: rosmsg.Topic(
                    key[0], key[1], sum(max(c.msgcount, 0) for c in conns), rosmsg.ros_kind(key[1])
                )
                for key, conns in groups.items()
            }

            def load(topic: rosmsg.Topic) -> rosmsg.Decoded:
                return _load(reader, path, topic, groups[(topic.name, topic.type)], ros1)

            return rostopics.contents(path, fmt, list(topics.values()), load, selection)
        finally:
            reader.close()


@contextmanager
def _located(path: Path) -> Iterator[tuple[Path, bool]]:
    """The path rosbags should open and whether it is ROS 1, after checking the magic bytes.

    rosbags picks the ROS 2 storage by file suffix; a storage file with another name is opened
    through a temporary symlink with the right suffix.
    """
    if path.is_dir():
        if not (path / "metadata.yaml").is_file():
            raise InputError(
                "is a directory without metadata.yaml", path=path, hint="pass a ROS 2 bag directory"
            )
        _refuse_special_files(path)
        yield path, False
        return
    try:
        with path.open("rb") as f:
            head = f.read(16)
    except OSError as exc:
        raise InputError(f"cannot read: {exc.strerror}", path=path, hint="check the path") from None
    if head.startswith(_ROS1_MAGIC):
        if not head.startswith(_ROS1_LINE):
            version = head[len(_ROS1_MAGIC) :].split(b"\n")[0].decode("ascii", errors="replace")
            raise InputError(
                f"ROS bag version {version} is not supported",
                path=path,
                where="byte 0",
                hint="migrate it to v2.0 with `rosbag fix`",
            )
        yield path, True
        return
    suffix = ".db3" if head.startswith(_SQLITE_MAGIC) else ".mcap" if head.startswith(_MCAP_MAGIC) else None
    if suffix is None:
        raise InputError(
            "not a ROS bag (no ROS 1, SQLite or MCAP magic)",
            path=path,
            where="byte 0",
            hint="pass a ROS 1 or ROS 2 bag",
        )
    meta = path.parent / "metadata.yaml"
    if meta.is_file() and path.name in meta.read_text(encoding="utf-8", errors="replace"):
        yield path.parent, False
        return
    if path.suffix == suffix:
        yield path, False
        return
    with tempfile.TemporaryDirectory(prefix="mirrorkit-") as tmp:
        link = Path(tmp) / f"storage{suffix}"
        link.symlink_to(path.resolve())
        yield link, False


def _bound_chunks(reader: Reader1, path: Path) -> None:
    """Make every chunk of the bag inflate within :mod:`mirrorkit.io.bounds`: at most the size its
    header declares, that size claimed first (rosbags' own decompressors inflate whatever is there)."""
    chunks = getattr(reader, "chunks", None)
    bio = getattr(reader, "bio", None)
    if not isinstance(chunks, dict) or bio is None:
        return
    inflation = bounds.Inflation(path, path.stat().st_size)
    for pos, chunk in list(chunks.items()):
        compression, size = _chunk_header(bio, path, pos)
        chunks[pos] = chunk._replace(
            decompressor=functools.partial(
                inflation.inflate, pos, compression, declared=size, where=f"chunk at byte {pos}"
            )
        )


def _bound_mcap_storage(target: Path, path: Path) -> InputError | None:
    """Check every compressed chunk of a ROS 2 bag's MCAP storage against :mod:`mirrorkit.io.bounds`
    before rosbags reads it (its decompressors inflate whatever a chunk holds, several chunks at once
    where their times overlap): each inflates to the size its header declares, at most
    ``MAX_CHUNK_BYTES``, and a file's chunks together within its bound; and its records match the
    chunk's CRC-32 where one is recorded. Each chunk is inflated once here, one at a time, and let go.

    Args:
        target: What rosbags opens: the bag folder (its MCAP files are checked) or a storage file.
        path: The path given (named in errors for a storage file given on its own).

    Returns:
        None, or the error to raise when the records of a storage file cannot be walked, if
        rosbags opens the bag all the same (else rosbags' own error for the damage is the one shown).

    Raises:
        InputError: a chunk beyond its bound or damaged, naming the file and the chunk's byte.
    """
    files = sorted(p for p in target.iterdir() if p.is_file()) if target.is_dir() else [target]
    for storage in files:
        name = storage if target.is_dir() else path
        with storage.open("rb") as bio:
            if bio.read(len(_MCAP_MAGIC)) != _MCAP_MAGIC:
                continue  # sqlite3 storage, metadata, or a storage compressed as a whole file
            size = os.fstat(bio.fileno()).st_size
            inflation = bounds.Inflation(name, size)
            bio.seek(0)
            try:
                # Clamped: a corrupt length inside a record (a chunk's records) must not allocate it.
                clamped = cast(IO[bytes], Clamped(bio, size))
                for record in StreamReader(clamped, emit_chunks=True, record_size_limit=size).records:
                    if isinstance(record, Chunk):
                        # opcode, length, times, size, CRC, compression, records' length, records
                        at = bio.tell() - (9 + 40 + len(record.compression.encode()) + len(record.data))
                        size_declared, where = record.uncompressed_size, f"chunk at byte {at}"
                        data = inflation.inflate(at, record.compression, record.data, size_declared, where)
                        crc = record.uncompressed_crc
                        if not bounds.crc_matches(data, crc):
                            raise InputError(
                                f"the chunk's bytes do not match its CRC-32 (0x{crc:08x}): they are damaged",
                                path=name,
                                where=where,
                                hint=_HINT_ROS2,
                            )
                        del data
            except _MCAP_DAMAGE as exc:
                return damage.error(
                    "cannot read the MCAP storage's records", exc, path=name, where=None, hint=_HINT_ROS2
                )
    return None


def _bounded_decompressor(compression: str) -> Callable[[bytes, int], bytes]:
    """rosbags' MCAP decompressor of ``compression`` (called with a chunk's bytes and the size its
    header declares), bounded as :func:`_bound_mcap_storage` checks: never beyond that size nor
    ``MAX_CHUNK_BYTES``, whatever the chunk holds (a bag whose storage rosbags unpacks first, as
    ``compression_mode: file`` has it, is not checked before)."""

    def inflate(data: bytes, size: int) -> bytes:
        out = bounds.decompress(compression, data, size) if 0 <= size <= bounds.MAX_CHUNK_BYTES else None
        if out is None:
            raise ReaderError2(
                f"a {compression} chunk inflates to more than the {size:,} bytes its header declares "
                f"or the {bounds.MAX_CHUNK_BYTES >> 20} MiB a chunk may"
            )
        return out

    return inflate


storage_mcap.DECOMPRESSORS.update(lz4=_bounded_decompressor("lz4"), zstd=_bounded_decompressor("zstd"))


def _chunk_header(bio: Any, path: Path, pos: int) -> tuple[str, int]:
    """(compression, declared uncompressed size) of the chunk record at byte ``pos``."""
    bio.seek(pos)
    raw = bio.read(4)
    (length,) = struct.unpack("<I", raw) if len(raw) == 4 else (-1,)
    head = bio.read(length) if 0 < length <= _ROS1_HEADER_BYTES else b""
    fields, at = {}, 0
    while at + 4 <= len(head):
        (n,) = struct.unpack_from("<I", head, at)
        name, _, value = head[at + 4 : at + 4 + n].partition(b"=")
        fields[name] = value
        at += 4 + n
    size = fields.get(b"size", b"")
    if len(size) != 4 or b"compression" not in fields:
        raise InputError(
            "a chunk header without its compression or size",
            path=path,
            where=f"byte {pos}",
            hint=_HINT_ROS1,
        )
    return fields[b"compression"].decode("ascii", errors="replace"), struct.unpack("<I", size)[0]


def _refuse_special_files(folder: Path) -> None:
    """Refuse a bag folder holding a FIFO, a device or a socket: sqlite3 would wait on it for ever
    (and retries the open through any signal)."""
    try:
        entries = sorted(folder.iterdir())
    except OSError as exc:
        hint = "check its permissions"
        raise InputError(f"cannot list the bag: {exc.strerror}", path=folder, hint=hint) from None
    for entry in entries:
        try:
            mode = entry.stat().st_mode
        except OSError:
            continue  # a broken link: rosbags names it if the bag needs it
        if not (stat.S_ISREG(mode) or stat.S_ISDIR(mode)):
            kind = "a FIFO" if stat.S_ISFIFO(mode) else "a device or socket"
            raise InputError(
                f"the bag holds {entry.name}, {kind}, not a regular file",
                path=folder,
                hint="a bag's storage files must be regular files; copy the bag",
            )


def _ros1_damage(path: Path) -> tuple[str | None, str | None]:
    """(where, what) for a ROS 1 bag rosbags cannot open, when its header tells why: cut inside the
    header, no index (the recorder was not closed), an index beyond the end (the file was cut), or
    no header at all."""
    try:
        with path.open("rb") as f:
            head = f.read(_ROS1_HEADER_BYTES)
        size = path.stat().st_size
        if size < _ROS1_HEADER_BYTES:
            return f"byte {size}", "the bag is cut short inside its 4 KiB header"
        start = len(_ROS1_LINE)  # the bag header record: its length, then name=value fields
        (length,) = struct.unpack_from("<I", head, start)
        fields, at = head[start + 4 : start + 4 + length], 0
        while at + 4 <= len(fields):
            (n,) = struct.unpack_from("<I", fields, at)
            name, _, value = fields[at + 4 : at + 4 + n].partition(b"=")
            at += 4 + n
            if name == b"index_pos" and len(value) == 8:
                (index_pos,) = struct.unpack("<Q", value)
                if index_pos == 0:
                    return f"byte {start}", "the bag has no index: the recording was not closed"
                if index_pos >= size:
                    return f"byte {size}", f"the bag is cut short: its index starts at byte {index_pos}"
                return None, None  # the header is fine: rosbags' own words say more
        return f"byte {start}", "the bag header is unreadable: not a ROS bag, or a damaged one"
    except (OSError, struct.error):
        return None, None


def _load(
    reader: Reader1 | Reader2, path: Path, topic: rosmsg.Topic, conns: list[Connection], ros1: bool
) -> rosmsg.Decoded:
    """Every message of ``topic`` in log-time order: log times and decoded poses."""
    found = _ros1_chunks(reader, conns) if isinstance(reader, Reader1) else None
    if found is not None:
        log_ns, raw = found
    else:
        log_ns, raw = _messages(reader, path, topic, conns)
    deserialize = _deserializer(path, topic, conns[0], ros1)
    poses = rosmsg.decode_topic(topic, raw, cdr=not ros1, deserialize=deserialize, path=path)
    return rosmsg.Decoded(log_ns, poses)


def _messages(
    reader: Reader1 | Reader2, path: Path, topic: rosmsg.Topic, conns: list[Connection]
) -> tuple[IntArray, rosmsg.Raw]:
    """The messages through rosbags' public iteration (a few µs per message)."""
    log: list[int] = []
    raws: list[bytes] = []
    try:
        for _, t, data in reader.messages(connections=conns):
            log.append(t)
            raws.append(data)
        log_ns = np.array(log, dtype=np.int64)  # a damaged database may hold anything here
        raw = rosmsg.Raw.join(raws)
    except _DAMAGE as exc:
        raise damage.error(
            f"cannot read message {len(raws)}",
            exc,
            path=path,
            where=f"{topic.name} message {len(raws)}",
            hint=_HINT_ROS1 if isinstance(reader, Reader1) else _HINT_ROS2,
        ) from None
    return log_ns, raw


# A ROS 1 message record header holds exactly the fields op (8 bytes with its length), conn (13)
# and time (17), in any order: 38 bytes, and the op field starts at one of these offsets.
_MSG_HEADER_BYTES = 38
_OP_FIELD_AT = (8, 21, 25, 38)
_OP_MSGDATA = np.frombuffer(b"op=\x02", dtype=np.uint8)


def _ros1_chunks(reader: Reader1, conns: list[Connection]) -> tuple[IntArray, rosmsg.Raw] | None:
    """The messages of ``conns`` cut from whole chunks with numpy, from rosbags' index of the bag.

    rosbags' iteration parses a record header per message in Python (~3 µs); this reads each chunk
    once and finds every message record at the offset the bag's index gives. It relies on the
    reader's parsed index (``indexes``, ``chunks``): None when those are not there or a record is
    not where the index says, and the caller iterates the slow way.
    """
    indexes = getattr(reader, "indexes", None)
    chunks = getattr(reader, "chunks", None)
    bio = getattr(reader, "bio", None)
    if not isinstance(indexes, dict) or not isinstance(chunks, dict) or bio is None:
        return None
    entries = [indexes.get(conn.id, []) for conn in conns]
    count = 3 * sum(len(e) for e in entries)
    flat = np.fromiter(itertools.chain.from_iterable(itertools.chain.from_iterable(entries)), np.int64, count)
    index = flat.reshape(-1, 3)  # (time, chunk_pos, offset) per message
    index = index[np.lexsort((index[:, 2], index[:, 1], index[:, 0]))]  # rosbags' merge order
    positions, which = np.unique(index[:, 1], return_inverse=True)
    pieces = []
    for pos in positions.tolist():
        chunk = chunks.get(pos)
        if chunk is None:
            return None
        try:
            bio.seek(chunk.datapos)
            pieces.append(chunk.decompressor(bio.read(chunk.datasize)))
        except _DAMAGE:
            return None  # rosbags' iteration will name the damage
    sizes = np.array([len(p) for p in pieces], dtype=np.int64)
    chunk_end = np.cumsum(sizes)
    buf = b"".join(pieces)
    record = (chunk_end - sizes)[which] + index[:, 2]
    limit = chunk_end[which]
    u8 = np.frombuffer(buf, dtype=np.uint8)
    if np.any(record + 4 + _MSG_HEADER_BYTES + 4 > limit):
        return None
    head_len = _u32(u8, record)
    if np.any(head_len != _MSG_HEADER_BYTES):
        return None
    is_msg = np.zeros(record.shape[0], dtype=np.bool_)
    for at in _OP_FIELD_AT:
        is_msg |= np.all(u8[(record + at)[:, None] + np.arange(4)] == _OP_MSGDATA, axis=1)
    start = record + 4 + _MSG_HEADER_BYTES + 4
    end = start + _u32(u8, start - 4)
    if not is_msg.all() or np.any(end > limit):
        return None
    return index[:, 0].copy(), rosmsg.Raw(buf, start, end)


def _u32(u8: npt.NDArray[np.uint8], at: IntArray) -> IntArray:
    """Little-endian uint32 at each byte offset ``at``."""
    b = u8[at[:, None] + np.arange(4)].astype(np.int64)
    return b[:, 0] | b[:, 1] << 8 | b[:, 2] << 16 | b[:, 3] << 24


def _deserializer(
    path: Path, topic: rosmsg.Topic, conn: Connection, ros1: bool
) -> Callable[[int, bytes], object]:
    """rosbags' deserializer for the connection's type, from the bag's own definition if it has one."""

    def fail(where: str, exc: Exception) -> InputError:
        return damage.error(
            f"cannot decode {topic.type}",
            exc,
            path=path,
            where=where,
            hint="the message bytes do not match the type's definition; is the bag corrupt?",
        )

    stores: list[Any] = []  # built on first use: the fast path rarely needs it

    def deserialize(i: int, raw: bytes) -> object:
        try:
            if not stores:
                stores.append(_typestore(conn, ros1))
            typestore = stores[0]
            if ros1:
                return typestore.deserialize_ros1(raw, conn.msgtype)
            return typestore.deserialize_cdr(raw, conn.msgtype)
        except (SerdeError, TypesysError, KeyError) as exc:
            raise fail(f"{topic.name} message {i}", exc) from None

    return deserialize


def _typestore(conn: Connection, ros1: bool) -> Any:
    if conn.msgdef.format == MessageDefinitionFormat.MSG:
        typestore = get_typestore(Stores.EMPTY)
        typestore.register(get_types_from_msg(conn.msgdef.data, conn.msgtype))
        return typestore
    typestore = get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE)
    if ros1:  # the ROS 1 store has no tf2_msgs
        typestore.register(get_types_from_msg(_TFMESSAGE_MSG, "tf2_msgs/msg/TFMessage"))
    return typestore
