"""An MCAP writer for one channel of fixed-size messages, serialised in bulk.

The ``mcap`` package's :class:`mcap.writer.Writer` handles one message per Python call (about 5 µs
each); a 1 kHz trajectory has millions. This writer takes the messages of a whole block as one
(N, size) byte array and builds each chunk's message records and its message index with numpy:
one schema, one channel, chunks of :data:`MESSAGES_PER_CHUNK` messages (zstd), message and chunk
indexes, statistics and summary offsets, as the MCAP specification describes. The small records
(header, schema, channel, chunk, metadata, summary) are serialised by ``mcap.records``. Its
standing reason: ``upsample -o X.mcap`` of a real 15-minute log takes 2.2× as long with the
Writer (``tests/bench/test_bench_copies.py``, docs/performance.md).

The bytes depend only on the messages and their order, not on how they were split into blocks, so
a log written in chunks gives the same file as in one piece.

``mcap`` and ``zstandard`` (~10 ms) are imported when a file is written: every ``upsample``
imports this module, through the trajectory writers, and most write no MCAP.
"""

from __future__ import annotations

import zlib
from typing import BinaryIO

import numpy as np
import numpy.typing as npt

from mirrorkit.core.errors import OutputError

#: ``std_msgs/Header`` and ``builtin_interfaces/Time`` as a ``ros2msg`` schema appends them to a
#: message with a header (``geometry_msgs/msg/PoseStamped``, ``sensor_msgs/msg/JointState``).
HEADER_DEFINITIONS = """================================================================================
MSG: std_msgs/Header
builtin_interfaces/Time stamp
string frame_id
================================================================================
MSG: builtin_interfaces/Time
int32 sec
uint32 nanosec
"""

#: ROS 2 ``builtin_interfaces/Time.sec`` is int32 and MCAP log times are unsigned: a ROS 2 message
#: holds a time in [0, 2^31 s) [ns].
ROS_TIME_LIMIT_NS = 2**31 * 1_000_000_000


def check_ros_time(t_ns: npt.NDArray[np.int64]) -> None:
    """Refuse times an MCAP file of ROS 2 messages cannot hold (instead of wrapping them).

    Raises:
        OutputError: naming the first sample outside (without a path: the caller's output).
    """
    bad = np.flatnonzero((t_ns < 0) | (t_ns >= ROS_TIME_LIMIT_NS))
    if bad.size:
        raise OutputError(
            f"an MCAP file of ROS 2 messages holds times from 0 to 2^31 s, and sample {int(bad[0])} is at "
            f"{int(t_ns[bad[0]]) * 1e-9:.10g} s",
            hint="write .csv or .npz instead",
        )


#: Messages per MCAP chunk (about 1 MB uncompressed for a PoseStamped, as the mcap writer's default).
MESSAGES_PER_CHUNK = 8192
_MAGIC = b"\x89MCAP0\r\n"
_CHANNEL_ID = 1
_SCHEMA_ID = 1
_OP_MESSAGE = 0x05
_OP_MESSAGE_INDEX = 0x07
# Message record: opcode, record length, channel id, sequence, log time, publish time, then data.
_MESSAGE_HEAD = 1 + 8 + 2 + 4 + 8 + 8


class FixedSizeMcapWriter:
    """Write messages of one channel, all of ``message_size`` bytes, to a binary stream.

    Args:
        stream: The open file (written from its current position, which must be 0).
        schema_name, schema_encoding, schema_data: The one schema (e.g.
            ``"geometry_msgs/msg/PoseStamped"``, ``"ros2msg"``, the message definition).
        topic, message_encoding: The one channel (e.g. ``"/mirrorkit/pose"``, ``"cdr"``).
        message_size: Bytes per message.
        profile, library: The MCAP header's fields.

    Call :meth:`add` with consecutive blocks, :meth:`add_metadata` as needed, then :meth:`finish`.
    """

    def __init__(
        self,
        stream: BinaryIO,
        *,
        schema_name: str,
        schema_encoding: str,
        schema_data: bytes,
        topic: str,
        message_encoding: str,
        message_size: int,
        profile: str = "ros2",
        library: str = "mirrorkit",
    ) -> None:
        from mcap.data_stream import RecordBuilder
        from mcap.records import Channel, Header, Schema

        self._f = stream
        self._size = message_size
        self._schema = Schema(id=_SCHEMA_ID, name=schema_name, encoding=schema_encoding, data=schema_data)
        self._channel = Channel(
            id=_CHANNEL_ID, topic=topic, message_encoding=message_encoding, metadata={}, schema_id=_SCHEMA_ID
        )
        self._record_dtype = np.dtype(
            [
                ("opcode", "u1"),
                ("length", "<u8"),
                ("channel", "<u2"),
                ("sequence", "<u4"),
                ("log_time", "<u8"),
                ("publish_time", "<u8"),
                ("data", "u1", (message_size,)),
            ]
        )
        self._pending_t: list[npt.NDArray[np.int64]] = []
        self._pending_data: list[npt.NDArray[np.uint8]] = []
        self._pending = 0
        self._count = 0
        self._start_time: int | None = None
        self._end_time = 0
        self._chunk_indexes: list[object] = []
        self._metadata_indexes: list[object] = []
        self._offset = 0
        builder = RecordBuilder()
        Header(profile=profile, library=library).write(builder)
        self._schema.write(builder)
        self._channel.write(builder)
        self._write(_MAGIC + builder.end())

    def _write(self, data: bytes) -> None:
        self._f.write(data)
        self._offset += len(data)

    def add(self, log_time_ns: npt.NDArray[np.int64], payloads: npt.NDArray[np.uint8]) -> None:
        """Queue messages (their log and publish time are ``log_time_ns``); full chunks are written.

        Args:
            log_time_ns: (N,) int64 [ns], not decreasing.
            payloads: (N, message_size) uint8, one serialised message per row.
        """
        if payloads.shape != (log_time_ns.shape[0], self._size):
            raise ValueError(f"payloads must have shape ({log_time_ns.shape[0]}, {self._size})")
        start = 0
        if self._pending:  # complete the chunk begun by earlier blocks
            start = min(MESSAGES_PER_CHUNK - self._pending, log_time_ns.shape[0])
            self._pending_t.append(log_time_ns[:start].copy())
            self._pending_data.append(payloads[:start].copy())
            self._pending += start
            if self._pending < MESSAGES_PER_CHUNK:
                return
            self._chunk(np.concatenate(self._pending_t), np.concatenate(self._pending_data))
            self._pending_t, self._pending_data, self._pending = [], [], 0
        while log_time_ns.shape[0] - start >= MESSAGES_PER_CHUNK:
            stop = start + MESSAGES_PER_CHUNK
            self._chunk(log_time_ns[start:stop], payloads[start:stop])
            start = stop
        if start < log_time_ns.shape[0]:
            self._pending_t, self._pending_data = [log_time_ns[start:].copy()], [payloads[start:].copy()]
            self._pending = log_time_ns.shape[0] - start

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        """Write a Metadata record (indexed in the summary)."""
        from mcap.data_stream import RecordBuilder
        from mcap.records import Metadata, MetadataIndex

        builder = RecordBuilder()
        Metadata(name=name, metadata=data).write(builder)
        record = builder.end()
        self._metadata_indexes.append(MetadataIndex(offset=self._offset, length=len(record), name=name))
        self._write(record)

    def _chunk(self, t: npt.NDArray[np.int64], data: npt.NDArray[np.uint8]) -> None:
        """One chunk record of these messages, then its message index."""
        import zstandard
        from mcap.data_stream import RecordBuilder
        from mcap.records import Chunk, ChunkIndex

        n = t.shape[0]
        records = np.empty(n, dtype=self._record_dtype)
        records["opcode"] = _OP_MESSAGE
        records["length"] = _MESSAGE_HEAD - 9 + self._size
        records["channel"] = _CHANNEL_ID
        records["sequence"] = (self._count + np.arange(n)).astype(np.uint32)
        records["log_time"] = t
        records["publish_time"] = t
        records["data"] = data
        raw = records.tobytes()
        compressed = zstandard.compress(raw)
        first, last = int(t[0]), int(t[-1])
        chunk = Chunk(
            compression="zstd",
            data=compressed,
            message_start_time=first,
            message_end_time=last,
            uncompressed_crc=zlib.crc32(raw),
            uncompressed_size=len(raw),
        )
        builder = RecordBuilder()
        chunk.write(builder)
        chunk_bytes = builder.end()
        chunk_start = self._offset
        self._write(chunk_bytes)
        index = np.empty(n, dtype=[("time", "<u8"), ("offset", "<u8")])
        index["time"] = t
        index["offset"] = np.arange(n, dtype=np.uint64) * np.uint64(self._record_dtype.itemsize)
        head = np.zeros(1, dtype=[("opcode", "u1"), ("length", "<u8"), ("channel", "<u2"), ("bytes", "<u4")])
        head["opcode"] = _OP_MESSAGE_INDEX
        head["length"] = 2 + 4 + 16 * n
        head["channel"] = _CHANNEL_ID
        head["bytes"] = 16 * n
        index_start = self._offset
        message_index = head.tobytes() + index.tobytes()
        self._write(message_index)
        self._chunk_indexes.append(
            ChunkIndex(
                message_start_time=first,
                message_end_time=last,
                chunk_start_offset=chunk_start,
                chunk_length=len(chunk_bytes),
                message_index_offsets={_CHANNEL_ID: index_start},
                message_index_length=len(message_index),
                compression="zstd",
                compressed_size=len(compressed),
                uncompressed_size=len(raw),
            )
        )
        if self._start_time is None:
            self._start_time = first
        self._end_time = last
        self._count += n

    def finish(self) -> None:
        """Write the last chunk, the data end, the summary and the footer."""
        from mcap.data_stream import RecordBuilder
        from mcap.opcode import Opcode
        from mcap.records import DataEnd, Footer, Statistics, SummaryOffset

        if self._pending:
            self._chunk(np.concatenate(self._pending_t), np.concatenate(self._pending_data))
            self._pending_t, self._pending_data, self._pending = [], [], 0
        builder = RecordBuilder()
        DataEnd(data_section_crc=0).write(builder)
        self._write(builder.end())
        summary_start = self._offset
        summary = RecordBuilder()
        offsets = []

        def group(opcode: int, records: list[object]) -> None:
            start = summary.count
            for record in records:
                record.write(summary)  # type: ignore[attr-defined]
            offsets.append(
                SummaryOffset(
                    group_opcode=opcode, group_start=summary_start + start, group_length=summary.count - start
                )
            )

        statistics = Statistics(
            message_count=self._count,
            schema_count=1,
            channel_count=1,
            attachment_count=0,
            metadata_count=len(self._metadata_indexes),
            chunk_count=len(self._chunk_indexes),
            message_start_time=self._start_time or 0,
            message_end_time=self._end_time,
            channel_message_counts={_CHANNEL_ID: self._count},
        )
        group(Opcode.SCHEMA, [self._schema])
        group(Opcode.CHANNEL, [self._channel])
        group(Opcode.STATISTICS, [statistics])
        group(Opcode.CHUNK_INDEX, self._chunk_indexes)
        group(Opcode.METADATA_INDEX, self._metadata_indexes)
        offset_start = summary_start + summary.count
        for offset in offsets:
            offset.write(summary)
        summary_bytes = summary.end()
        footer_head = np.zeros(
            1, dtype=[("opcode", "u1"), ("length", "<u8"), ("start", "<u8"), ("offsets", "<u8")]
        )
        footer_head[0] = (Opcode.FOOTER, 20, summary_start, offset_start)
        crc = zlib.crc32(footer_head.tobytes(), zlib.crc32(summary_bytes))
        builder = RecordBuilder()
        Footer(summary_start=summary_start, summary_offset_start=offset_start, summary_crc=crc).write(builder)
        self._write(summary_bytes + builder.end() + _MAGIC)
