"""Text of CSV exports: the file's lines read a chunk at a time, the delimiter (commas, or tabs as
some exporters write them) and a fast parser of rows of numbers.

The readers of CSV exports (VICON, OptiTrack, mirrorkit's own) parse comma-separated lines. A file
whose first non-blank lines hold tabs and no comma is tab-separated: its tabs become commas, and the
reader says so in a finding. Semicolons (a spreadsheet saved in a locale with decimal commas) are
refused with a message that names them, as their numbers cannot be read safely.

:class:`TextFile` gives the VICON and OptiTrack readers the lines of an export without holding its
text: each pass reads the file :data:`CHUNK_BYTES` at a time from disk, so the reader's memory beyond
the numbers it keeps does not grow with the file (a 2-hour export is 55 MB of text, and its list of
lines was 1.7 times that).
"""

from __future__ import annotations

import codecs
import os
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from mirrorkit.core.errors import InputError, Place
from mirrorkit.core.stream import Finding, FloatArray

#: How many non-blank lines the delimiter is judged on.
PROBE_LINES = 8
#: :func:`parse_numbers` parses about this many cells at a time (bounded buffers) [cells].
CHUNK_CELLS = 1 << 19
#: :class:`TextFile` reads about this many bytes at a time (a longer line is read whole) [bytes].
CHUNK_BYTES = 1 << 20

_NAMES = {",": "commas", "\t": "tabs", ";": "semicolons"}


def sniff_delimiter(lines: Sequence[str]) -> str:
    """``","``, ``"\\t"`` or ``";"``: the cell delimiter of the first non-blank lines.

    A comma anywhere in them makes the file comma-separated (a tab may stand inside a name);
    without one, tabs before semicolons.
    """
    probe = [line for line in lines[: 4 * PROBE_LINES] if line.strip(" \t,;")][:PROBE_LINES]
    counts = {d: sum(line.count(d) for line in probe) for d in _NAMES}
    if counts[","] or not (counts["\t"] or counts[";"]):
        return ","
    return "\t" if counts["\t"] >= counts[";"] else ";"


def comma_separated(lines: list[str], path: str | Path) -> tuple[list[str], Finding | None]:
    """The lines with their cells separated by commas (``lines`` itself, changed in place), and a
    finding when they were not.

    Raises:
        InputError: the cells are separated by semicolons.
    """
    delimiter = sniff_delimiter(lines)
    if delimiter == ",":
        return lines, None
    if delimiter == ";":
        raise InputError(
            "the cells are separated by semicolons, not commas",
            path=path,
            where=Place(line=1),
            hint="export the file again with commas as the delimiter and points as decimal marks",
        )
    for i, line in enumerate(lines):  # in place: one copy of the text at a time
        lines[i] = line.replace("\t", ",")
    return lines, Finding("tab_delimited", "the cells are separated by tabs, not commas; read as such")


@dataclass(frozen=True)
class Mark:
    """Where a chunk of a :class:`TextFile` starts: its byte offset, and the index of its first
    line (0-based)."""

    offset: int = 0
    line: int = 0


class TextFile:
    """The lines of a text file, as ``text.split("\n")`` of the whole file would give them, read from
    disk a chunk of whole lines at a time, each pass anew.

    The file is UTF-8 (a byte-order mark is dropped) or, when it is not, Latin-1, which decodes any
    byte; line ends are LF, CR LF or CR. Opening it reads it once to settle its encoding and its
    delimiter (:func:`sniff_delimiter`): a tab-separated file's tabs are read as commas.

    Raises:
        InputError: the file cannot be read; its cells are separated by semicolons.
    """

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.latin1 = False
        self.tabs = False
        self._stat: tuple[int, int] | None = None
        decoder = codecs.getincrementaldecoder("utf-8-sig")()
        try:
            for _, data, last in self._pieces(Mark()):
                decoder.decode(data, final=last)  # pieces end at a line break, never inside a character
        except UnicodeDecodeError:
            # Nexus on Windows may write names in the local code page; Latin-1 decodes any byte, and
            # garbage still fails at the line where it stands.
            self.latin1 = True
        probe: list[str] = []
        for _, lines in self.chunks():
            probe += lines[: 4 * PROBE_LINES - len(probe)]
            if len(probe) >= 4 * PROBE_LINES:
                break
        delimiter = sniff_delimiter(probe)
        if delimiter == ";":
            raise InputError(
                "the cells are separated by semicolons, not commas",
                path=self.path,
                where=Place(line=1),
                hint="export the file again with commas as the delimiter and points as decimal marks",
            )
        self.tabs = delimiter == "\t"

    def finding(self) -> Finding | None:
        """The finding of a tab-separated file."""
        if not self.tabs:
            return None
        return Finding("tab_delimited", "the cells are separated by tabs, not commas; read as such")

    def chunks(self, mark: Mark | None = None) -> Iterator[tuple[Mark, list[str]]]:
        """The lines from ``mark`` (the start of a chunk that an earlier pass gave) to the end, a
        chunk at a time: its mark, and its lines without line ends (tabs read as commas)."""
        mark = mark or Mark()
        line = mark.line
        for offset, data, last in self._pieces(mark):
            encoding = "latin-1" if self.latin1 else ("utf-8-sig" if offset == 0 else "utf-8")
            text = data.decode(encoding)
            del data
            if "\r" in text:
                text = text.replace("\r\n", "\n").replace("\r", "\n")
            if self.tabs:
                text = text.replace("\t", ",")
            lines = text.split("\n")
            del text
            if not last:
                lines.pop()  # the piece ends with its last line's break: the next line is in the next piece
            yield Mark(offset, line), lines
            line += len(lines)

    def rows(self, mark: Mark, start: int, stop: int, step: int) -> Iterator[list[str]]:
        """Lines ``start`` to ``stop`` (0-based, ``stop`` excluded) in lists of ``step`` (the last may
        be shorter), from ``mark``, the start of the chunk that holds line ``start``.

        Raises:
            InputError: the file ends before ``stop`` (it changed since the pass that gave ``mark``).
        """
        group: list[str] = []
        for at, lines in self.chunks(mark):
            lo, hi = max(start - at.line, 0), min(stop - at.line, len(lines))
            k = lo
            while k < hi:
                take = min(step - len(group), hi - k)
                group += lines[k : k + take]
                k += take
                if len(group) == step:
                    yield group
                    group = []
            if at.line + len(lines) >= stop:
                break
        else:
            self._changed()
        if group:
            yield group

    def extent(self, mark: Mark | None = None) -> tuple[int, str, int]:
        """From ``mark`` to the end: the number of lines in the file, its last line, and the index of
        the last line that holds more than whitespace (-1 when none from ``mark`` on does)."""
        n, last, filled = 0, "", -1
        for at, lines in self.chunks(mark):
            for j in range(len(lines) - 1, -1, -1):
                if lines[j].strip():
                    filled = at.line + j
                    break
            n, last = at.line + len(lines), lines[-1] if lines else last
        return n, last, filled

    def _pieces(self, mark: Mark) -> Iterator[tuple[int, bytes, bool]]:
        """The file's bytes from ``mark`` on, in pieces that end just after a line break (CR LF kept
        together), then the bytes after the last break (maybe none); with each, its byte offset and
        whether it is that last piece."""
        try:
            with self.path.open("rb") as fh:
                st = os.fstat(fh.fileno())
                if self._stat is None:
                    self._stat = (st.st_size, st.st_mtime_ns)
                elif (st.st_size, st.st_mtime_ns) != self._stat:
                    self._changed()
                fh.seek(mark.offset)
                offset, carry = mark.offset, b""
                while data := fh.read(CHUNK_BYTES):
                    buffer = carry + data if carry else data
                    del data
                    cut = buffer.rfind(b"\n") + 1
                    if not cut:  # CR line ends only: cut after a CR that is not the last byte read
                        cut = buffer.rfind(b"\r", 0, len(buffer) - 1) + 1
                    if not cut:  # a line longer than a chunk
                        carry = buffer
                        continue
                    carry = buffer[cut:]
                    yield offset, buffer[:cut], False
                    offset += cut
                    del buffer
                yield offset, carry, True
        except OSError as exc:
            raise InputError(f"cannot read: {exc.strerror}", path=self.path) from None

    def _changed(self) -> None:
        raise InputError(
            "the file changed while it was read",
            path=self.path,
            hint="read it again once it is written completely",
        )


class Cursor:
    """The lines of a :class:`TextFile` one after another, for a scan of the file from its start."""

    def __init__(self, text: TextFile) -> None:
        self._chunks = text.chunks()
        self._mark, self._k = Mark(), 0
        self._lines: list[str] = []

    @property
    def index(self) -> int:
        """The index (0-based) of the line :meth:`next` gives next; at the end, the number of lines."""
        return self._mark.line + self._k

    @property
    def mark(self) -> Mark:
        """The mark of the chunk that holds line :attr:`index` (for :meth:`TextFile.rows`)."""
        self._fill()
        return self._mark

    def next(self) -> str | None:
        """The next line, or None after the last."""
        if not self._fill():
            return None
        self._k += 1
        return self._lines[self._k - 1]

    def skip_filled(self) -> int:
        """Move past the lines that hold something besides spaces, tabs and commas: the index of the
        next line that does not (or the end)."""
        while self._fill():
            lines, k, n = self._lines, self._k, len(self._lines)
            while k < n and lines[k].strip(" \t,"):  # the reader's hot loop: no call per line
                k += 1
            self._k = k
            if k < n:
                break
        return self.index

    def _fill(self) -> bool:
        while self._k >= len(self._lines):
            chunk = next(self._chunks, None)
            if chunk is None:
                return False
            self._mark, self._lines = chunk
            self._k = 0
        return True


def parse_numbers(text: TextFile, mark: Mark, start: int, stop: int, width: int) -> FloatArray | None:
    """Lines ``start`` to ``stop`` of ``text`` (from ``mark``, as :meth:`TextFile.rows`) as
    comma-separated rows of numbers (empty cells are NaN), shape (stop - start, width), parsed by numpy
    :data:`CHUNK_CELLS` cells at a time (the text is never whole in memory); None when a row has
    another number of cells or a cell is not a number (the caller then walks the rows to name the
    bad cell).
    """
    if stop <= start:
        return None
    table = np.empty((stop - start, width))
    a = 0
    for chunk in text.rows(mark, start, stop, max(1, CHUNK_CELLS // width)):
        if any(r.count(",") != width - 1 for r in chunk):
            return None
        # Empty cells become "nan": sentinel commas make leading and trailing empty cells ",," too;
        # two passes, as str.replace does not overlap matches (",,," -> ",nan,,").
        body = ("," + ",".join(chunk) + ",").replace(",,", ",nan,").replace(",,", ",nan,")
        try:
            values = np.fromstring(body[1:-1], sep=",")
        except ValueError:
            return None
        if values.size != len(chunk) * width:
            return None
        table[a : a + len(chunk)] = values.reshape(len(chunk), width)
        a += len(chunk)
    return table
