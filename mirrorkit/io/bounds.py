"""What a reader may take out of a file: the bytes its compressed chunks inflate to, and JSON nesting.

A compressed chunk of an MCAP file or a ROS 1 bag, or a member of an NPZ, may inflate to far more
than the file holds: zstd and bz2 turn kilobytes of a hostile file into gigabytes. A reader asks an
:class:`Inflation` of the file before it inflates anything, with the size the chunk declares, and
inflates with that size as the limit, so that memory follows what the file is allowed to hold, not
what it claims or hides. The bounds (docs/reliability.md):

- a chunk (or NPZ member) inflates to at most :data:`MAX_CHUNK_BYTES`;
- all the chunks of one file together to at most :data:`INFLATE_FLOOR_BYTES` plus
  :data:`INFLATE_RATIO` times the file's size, and never more than :data:`MAX_INFLATED_BYTES`.

Real logs stay far inside them: zstd packs ROS 2 messages 8 to 1 (the turtlebot MCAP of
shared/realdata), bz2 and lz4 ROS 1 messages 3 to 6.
"""

from __future__ import annotations

import bz2
import json
import re
import zlib
from pathlib import Path
from typing import Any

import numpy as np

from mirrorkit.core.errors import InputError

#: The most a single chunk or NPZ member may inflate to [bytes] (writers cut chunks of ~1 MiB).
MAX_CHUNK_BYTES = 256 << 20
#: The most the chunks of one file may inflate to, per byte of the file.
INFLATE_RATIO = 64
#: What any file may inflate to whatever its size [bytes], on top of the ratio.
INFLATE_FLOOR_BYTES = 64 << 20
#: The most the chunks of one file may inflate to, whatever its size [bytes].
MAX_INFLATED_BYTES = 2 << 30

_HINT = "a compression bomb or a damaged file (docs/reliability.md lists the bounds)"
_STORED = ("", "none")


def total_limit(file_bytes: int) -> int:
    """The most the chunks of a file of ``file_bytes`` bytes may inflate to, all together [bytes]."""
    return min(MAX_INFLATED_BYTES, INFLATE_FLOOR_BYTES + INFLATE_RATIO * file_bytes)


class Inflation:
    """The budget of bytes one read of ``path`` may inflate (each chunk counted once; a chunk
    stored without compression takes nothing from it: its bytes are the file's).

    Args:
        path: The file (named in the errors).
        file_bytes: Its size [bytes].
        unit: What its compressed parts are called in messages (``chunk``, ``member``).
    """

    def __init__(self, path: str | Path, file_bytes: int, unit: str = "chunk") -> None:
        self.path = path
        self.unit = unit
        self.file_bytes = file_bytes
        self.limit = total_limit(file_bytes)
        self._claimed: dict[object, int] = {}

    @property
    def used(self) -> int:
        """The bytes claimed so far."""
        return sum(self._claimed.values())

    def claim(self, key: object, declared: int, where: str) -> None:
        """Claim the ``declared`` bytes a chunk (named ``key``, counted once) inflates to.

        Raises:
            InputError: before anything is allocated, when the chunk or the file would exceed its bound.
        """
        if key in self._claimed:
            return
        if declared < 0 or declared > MAX_CHUNK_BYTES:
            raise InputError(
                f"a {self.unit} declares {declared:,} bytes inflated, beyond the {MAX_CHUNK_BYTES >> 20} MiB "
                f"a {self.unit} may inflate to",
                path=self.path,
                where=where,
                hint=_HINT,
            )
        if self.used + declared > self.limit:
            raise InputError(
                f"its {self.unit}s inflate to more than {self.limit:,} bytes, the most a file of "
                f"{self.file_bytes:,} bytes may ({INFLATE_RATIO}x its size + "
                f"{INFLATE_FLOOR_BYTES >> 20} MiB, at most {MAX_INFLATED_BYTES >> 30} GiB)",
                path=self.path,
                where=where,
                hint=_HINT,
            )
        self._claimed[key] = declared

    def inflate(self, key: object, compression: str, data: bytes, declared: int, where: str) -> bytes:
        """The ``declared`` bytes of a chunk compressed with ``compression`` (``zstd``, ``lz4``,
        ``bz2``; ``""`` or ``none``: as they are), claimed first and never more than declared.

        Raises:
            InputError: a bound exceeded, or the chunk inflates to other than ``declared`` bytes
                (it is not allocated beyond that).
        """
        if compression not in _STORED:
            self.claim(key, declared, where)
        out = decompress(compression, data, declared)
        if out is None or len(out) != declared:
            got = (
                f"more than the {declared:,}" if out is None else f"{len(out):,} bytes, not the {declared:,}"
            )
            raise InputError(
                f"a {compression or 'plain'} {self.unit} inflates to {got} bytes its header declares",
                path=self.path,
                where=where,
                hint=_HINT,
            )
        return out


def decompress(compression: str, data: bytes, limit: int) -> bytes | None:
    """At most ``limit`` bytes of ``data`` decompressed; None when it holds more (a zstd chunk is
    one frame: the frames after it, which zstd's own ``decompress`` inflates too, count as more).

    Raises:
        ValueError, RuntimeError, OSError, EOFError: a damaged stream (each library's own errors).
    """
    if compression in _STORED:
        return data if len(data) <= limit else None
    if compression == "zstd":
        import zstandard  # as lz4 below: only a compressed chunk needs it

        try:
            # Allocates at most ``limit`` (the frame's own content size is checked against it first).
            claimed = zstandard.frame_content_size(data)
            if claimed > limit:
                return None
            if claimed < 0:
                out = _zstd_bounded(data, limit)
            else:
                d = zstandard.ZstdDecompressor().decompressobj()
                out = d.decompress(data)
                if d.unused_data:  # more frames
                    return None
        except zstandard.ZstdError as exc:
            raise ValueError(f"damaged zstd frame ({exc})") from None
        return out if len(out) <= limit else None
    if compression == "lz4":
        import lz4.frame  # type: ignore[import-untyped]

        d = lz4.frame.LZ4FrameDecompressor()
        out = d.decompress(data, max_length=limit + 1)
        return out if len(out) <= limit else None
    if compression == "bz2":
        parts: list[bytes] = []
        rest, left = data, limit + 1
        while rest and left > 0:
            b = bz2.BZ2Decompressor()
            parts.append(b.decompress(rest, max_length=left))
            left -= len(parts[-1])
            if not b.eof:
                break
            rest = b.unused_data
        out = b"".join(parts)
        return out if len(out) <= limit else None
    raise ValueError(f"compression {compression!r} is not supported")


def _zstd_bounded(data: bytes, limit: int) -> bytes:
    """A zstd frame without a content size (and any frames after it), decompressed in pieces up to
    ``limit`` + 1 bytes."""
    import zstandard  # only a compressed chunk needs it

    reader = zstandard.ZstdDecompressor().stream_reader(data, read_across_frames=True)
    parts, total = [], 0
    while total <= limit:
        piece = reader.read(min(1 << 20, limit + 1 - total))
        if not piece:
            break
        parts.append(piece)
        total += len(piece)
    return b"".join(parts)


def crc_matches(data: bytes, crc: int) -> bool:
    """Whether ``data`` has the CRC-32 ``crc`` (0: none recorded, as MCAP writes when it skips it)."""
    return crc == 0 or zlib.crc32(data) == crc


#: JSON nested deeper than this is refused before it is parsed (the formats read need 4 levels;
#: Python's parser would recurse until RecursionError on 100,000).
MAX_JSON_DEPTH = 32
_JSON_STRING = re.compile(rb'"(?:[^"\\]|\\.)*"')
_OPEN = np.frombuffer(b"[{", dtype=np.uint8)
_CLOSE = np.frombuffer(b"]}", dtype=np.uint8)


def loads_json(payload: bytes | str) -> Any:
    """``json.loads`` with a nesting limit of :data:`MAX_JSON_DEPTH`.

    Raises:
        ValueError: not JSON, or nested too deeply.
    """
    raw = payload.encode("utf-8", errors="surrogatepass") if isinstance(payload, str) else payload
    bare = np.frombuffer(_JSON_STRING.sub(b'""', raw), dtype=np.uint8)
    step = np.isin(bare, _OPEN).astype(np.int64) - np.isin(bare, _CLOSE)
    if bare.size and int(np.cumsum(step).max()) > MAX_JSON_DEPTH:
        raise ValueError(f"JSON nested deeper than {MAX_JSON_DEPTH} levels")
    return json.loads(payload)
