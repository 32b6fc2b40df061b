"""Text of CSV exports: the delimiter (commas, or tabs as some exporters write them) and a fast
parser of rows of numbers.

The readers of CSV exports (VICON, OptiTrack, mirrorkit's own) parse comma-separated lines. A file
whose first non-blank lines hold tabs and no comma is tab-separated: its tabs become commas, and the
reader says so in a finding. Semicolons (a spreadsheet saved in a locale with decimal commas) are
refused with a message that names them, as their numbers cannot be read safely.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from mirrorkit.errors import InputError, Place
from mirrorkit.stream import Finding, FloatArray

#: How many non-blank lines the delimiter is judged on.
PROBE_LINES = 8
#: :func:`parse_numbers` parses about this many cells at a time (bounded buffers) [cells].
CHUNK_CELLS = 1 << 19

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


def parse_numbers(rows: Sequence[str], width: int) -> FloatArray | None:
    """Comma-separated rows of numbers (empty cells are NaN), shape (len(rows), width), parsed by
    numpy :data:`CHUNK_CELLS` cells at a time (the text is never copied whole); None when a row has
    another number of cells or a cell is not a number (the caller then walks the rows to name the
    bad cell).
    """
    if not rows or any(r.count(",") != width - 1 for r in rows):
        return None
    table = np.empty((len(rows), width))
    step = max(1, CHUNK_CELLS // width)
    for a in range(0, len(rows), step):
        chunk = rows[a : a + step]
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
    return table
