"""Reader for VICON Nexus and VICON Tracker CSV exports.

Layout. A file is a series of blocks separated by blank lines (lines of commas count as blank).
Each block is::

    Segments                            block name (or Joints, Trajectories, Devices, Objects,
    100                                 Model Outputs), then the rate [Hz]
    ,,Hand:Hand,,,,,                    group names, each on the first column of its group
    Frame,Sub Frame,RX,RY,RZ,TX,TY,TZ   component labels
    ,,deg,deg,deg,mm,mm,mm              units
    1,0,12.5,-3.1,...                   data rows; an empty cell is an occlusion gap

Rows may be padded with commas; CR LF line ends and a UTF-8 byte-order mark are accepted, and a
file that is not UTF-8 is read as Latin-1 (reported as a finding), and a tab-separated one as if
its tabs were commas (:mod:`mirrorkit.io.csvtext`, a finding too). The file is read from disk a
chunk at a time, never whole: once for its encoding, once for its blocks, and twice over the rows
of the selected block, whose numbers are parsed by numpy a chunk of rows at a time (bounded
buffers, whatever the file's length); only a chunk where that fails is parsed cell by cell, to name
the first bad cell. Columns are found by
their labels inside each group, never by position, and every column that is used must carry a
known unit (lengths ``mm``, ``cm``, ``m``; angles ``deg``, ``rad``; an empty
length unit is taken as VICON's default ``mm`` and reported as a finding).

What each block yields:

- ``Segments`` (Nexus): one pose stream per group, ``vicon/segment``: RX, RY, RZ are the helical
  (rotation) vector, TX, TY, TZ the translation. The helical vector is converted exactly; near 180°
  it jumps to the opposite axis, which is the same rotation (q or −q): hemisphere continuity is
  repaired by :mod:`mirrorkit.prepare.clean`, not here.
- ``Joints`` (Nexus): a group with RX..RZ and TX..TZ is a pose stream, ``vicon/joint`` (relative to
  its parent segment); a group with angles only is listed as ``vicon/joint-angles`` so the user sees
  it, but it cannot be selected: joint angles are not a pose.
- ``Objects`` (Tracker): one pose stream per object, ``vicon/object``, from its ``Global Angle
  (Quaternion)`` (RX, RY, RZ, RW = x, y, z, w) and ``Global Translation`` (TX, TY, TZ) groups, in
  either order; ``Global Angle`` without a suffix is a helical vector as in Nexus. Euler variants
  (``Global Angle (Euler XYZ)`` ...) are listed but refused when selected, as their axis conventions
  are not stated in the file. ``Local ...`` groups are ignored. An all-zero pose is Tracker's mark
  for a lost object and is invalid.
- ``Trajectories``: one ``vicon/marker`` entry per marker (X, Y, Z). With ``Selection.markers``
  (three or more, with or without the ``Subject:`` prefix) a rigid body is fitted per frame by
  :func:`mirrorkit.prepare.rigid.fit_rigid_body`: body frame from the reference shape of the markers over
  the frames where all are visible, origin at their centroid; a frame with at least three visible
  markers is fitted with those it shows, a frame with fewer (or whose visible markers are
  collinear) is invalid. ``Selection.subject`` settles a short marker name that several subjects
  share. A large RMS fit residual (markers not moving rigidly) is reported as a finding.
- ``Devices`` (analog, force plates, often at a multiple of the frame rate with sub frames) and
  ``Model Outputs`` are not pose-like: they are skipped, but their rows are walked past.

Time. ``t_ns = round((frame - 1) / rate · 1e9)`` in exact integer arithmetic (the rate is read as a
fraction), so a file whose frames start at 1000 keeps its offset. Where sub frames are non-zero,
the block's rate is the sub-frame rate (as Nexus writes Devices): ``ticks = (frame - 1) · n_sub +
sub``. Frames are kept in file order, backwards or not; :mod:`mirrorkit.prepare.clean` sorts them.

Values. Positions in metres, quaternions (w, x, y, z) as the file holds them (unnormalised). An
empty, NaN or infinite cell makes that sample invalid, and p, q of every invalid sample are zeros.
"""

from __future__ import annotations

import math
import re
from collections import Counter
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field, replace
from fractions import Fraction
from pathlib import Path

import numpy as np

from mirrorkit.core import quat
from mirrorkit.core.errors import InputError, SelectionError
from mirrorkit.core.stream import (
    T_NS_LIMIT,
    BoolArray,
    Finding,
    FloatArray,
    IntArray,
    LogContents,
    PoseStream,
    Selection,
    Source,
    StreamInfo,
    first_out_of_range,
)
from mirrorkit.io.csvtext import CHUNK_CELLS, Cursor, Mark, TextFile
from mirrorkit.io.selection import capped, choose, part_matcher, split_name
from mirrorkit.prepare.clean import MAX_PLAUSIBLE_M
from mirrorkit.prepare.rigid import RigidFitError, fit_findings, fit_rigid_body

FORMAT_NEXUS = "vicon-nexus-csv"
FORMAT_TRACKER = "vicon-tracker-csv"

BLOCK_NAMES = ("Segments", "Joints", "Trajectories", "Devices", "Objects", "Model Outputs")

LENGTH_UNITS = {"mm": 1e-3, "cm": 1e-2, "m": 1.0}
ANGLE_UNITS = {"deg": math.pi / 180.0, "rad": 1.0}

_HELICAL = ("RX", "RY", "RZ")
_QUATERNION = ("RX", "RY", "RZ", "RW")
_TRANSLATION = ("TX", "TY", "TZ")
_POSITION = ("X", "Y", "Z")
_OBJECT_GROUP = re.compile(r"^(Global|Local) (Angle|Translation)(?: \(([^)]*)\))? (.+)$")
_NON_FINITE = frozenset({"nan", "+nan", "-nan", "inf", "+inf", "-inf", "infinity", "+infinity", "-infinity"})
_LISTED_MARKERS = 12
_NUMBER = re.compile(r"[+-]?(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][+-]?[0-9]+)?", re.ASCII)
#: A table may hold this many cells more than twice its bytes (rows cut short are padded) [cells].
MAX_PADDED_CELLS = 1_000_000
#: Element-wise conversions run over this many rows at a time (the same numbers, small temporaries).
_ROW_BLOCK = 65_536


@dataclass(frozen=True)
class _Block:
    """One block's header; ``start``/``stop`` index its data rows in the file's lines (0-based),
    ``mark`` is where the chunk of the file that holds line ``start`` begins."""

    name: str
    line: int
    rate: Fraction
    groups_row: list[str]
    labels: list[str]
    units: list[str]
    start: int
    stop: int
    mark: Mark

    @property
    def n_cols(self) -> int:
        return max((i + 1 for i, lab in enumerate(self.labels) if lab), default=0)


@dataclass(frozen=True)
class _Stream:
    """A listed stream: where its columns are and how to read them."""

    name: str
    kind: str
    block: _Block
    columns: dict[str, int]
    angle: str = ""
    repeated: str = ""  # the name the file gives it, when several streams share it (then name ends #k)

    @property
    def info(self) -> StreamInfo:
        return StreamInfo(self.name, f"vicon/{self.kind}", self.block.stop - self.block.start)


@dataclass
class _File:
    """The file's text (read a chunk at a time) and what the reader noticed so far."""

    path: Path
    text: TextFile
    findings: list[Finding] = field(default_factory=list)
    tables: dict[int, FloatArray] = field(default_factory=dict)


def read(path: Path, selection: Selection) -> LogContents:
    """Read the selected pose stream of a VICON Nexus or Tracker CSV export.

    Args:
        path: The CSV file.
        selection: ``subject`` names a segment or object (``Subject:Segment``, or either part if
            unambiguous); ``markers`` names three or more markers of a ``Trajectories`` block for a
            rigid-body fit. With neither, the file must hold exactly one pose stream.

    Returns:
        Every listed stream and the selected one; ``t_ns`` (N,) [ns], ``p`` (N, 3) [m], ``q`` (N, 4)
        (w, x, y, z).

    Raises:
        InputError: the file is not a readable VICON export (the message names the line or column).
        SelectionError: nothing, or more than one stream, matches the selection.
    """
    for option, value in (("--topic", selection.topic), ("--frame", selection.frame)):
        if value is not None:
            raise SelectionError(
                f"{option} does not apply to a VICON CSV file",
                path=path,
                hint="choose a stream with --subject NAME or --markers A,B,C",
            )
    f = _File(path, TextFile(path))
    if f.text.latin1:
        f.findings.append(Finding("encoding", "the file is not UTF-8 text; it was read as Latin-1"))
    tabs = f.text.finding()
    if tabs is not None:
        f.findings.append(tabs)
    blocks = _scan_blocks(f)
    streams = _distinct(f, [s for b in blocks for s in _streams_of(f, b)])
    if not streams and blocks and all(b.name in {"Devices", "Model Outputs"} for b in blocks):
        raise _analog_only(f, blocks)
    fmt = FORMAT_TRACKER if any(b.name == "Objects" for b in blocks) else FORMAT_NEXUS
    if selection.markers:
        stream = _read_markers(f, streams, selection, fmt)
    else:
        stream = _read_pose(f, _choose_pose(f, streams, selection), fmt)
    return LogContents(
        format=fmt, streams=tuple(s.info for s in streams), stream=stream, findings=tuple(f.findings)
    )


# --- text and blocks -------------------------------------------------------------------------------


def _blank(line: str) -> bool:
    return not line.strip(" \t,")


def _cells(line: str) -> list[str]:
    """The cells of a header row, without the padding of empty cells at its end."""
    return [c.strip() for c in line.rstrip(" \t,").split(",")]


def _count(n: int, noun: str) -> str:
    return f"{n} {noun}" + ("" if n == 1 else "s")


def _show(text: str, limit: int = 40) -> str:
    """A cell for a message: quoted, non-ASCII escaped, shortened."""
    return ascii(text[:limit] + ("..." if len(text) > limit else ""))


def _scan_blocks(f: _File) -> list[_Block]:
    blocks: list[_Block] = []
    names = ", ".join(BLOCK_NAMES)
    lines = Cursor(f.text)
    while (line := lines.next()) is not None:
        i = lines.index - 1
        if _blank(line):
            continue
        head, _, rest = line.partition(",")
        name = head.strip()
        if name not in BLOCK_NAMES or not _blank(rest):
            raise InputError(
                f"expected a block name ({names}), got {_show(line.rstrip(','))}",
                path=f.path,
                where=f"line {i + 1}",
                hint="blocks are separated by a blank line; is the file truncated or edited?",
            )
        header = [line]
        while len(header) < 5 and (line := lines.next()) is not None:
            header.append(line)
        if len(header) < 5 or _blank(header[1]) or _blank(header[3]):
            raise InputError(
                f"the {name} block has an incomplete header",
                path=f.path,
                where=f"line {i + 1}",
                hint="a block starts with its name, rate, group-name, label and unit rows",
            )
        rate_text = header[1].partition(",")[0].strip()
        try:
            rate = Fraction(rate_text)
        except (ValueError, ZeroDivisionError):
            rate = Fraction(0)
        if not 0 < rate <= 10**9:
            raise InputError(
                f"the {name} block's rate row must hold a positive number (up to 1 GHz), got "
                f"{_show(rate_text)}",
                path=f.path,
                where=f"line {i + 2}",
                hint="the row after the block name is the frame rate in Hz",
            )
        mark = lines.mark
        stop = lines.skip_filled()  # the data rows, up to a blank line (Devices: a row per sub frame)
        blocks.append(
            _Block(
                name=name,
                line=i + 1,
                rate=rate,
                groups_row=_cells(header[2]),
                labels=_cells(header[3]),
                units=_cells(header[4]),
                start=i + 5,
                stop=stop,
                mark=mark,
            )
        )
    return blocks


def _groups(f: _File, block: _Block) -> list[tuple[str, dict[str, int]]]:
    """The groups of a block: ``(name, {label: column})``."""
    n_cols = block.n_cols
    row = block.groups_row[:n_cols]
    starts = [j for j, name in enumerate(row) if name]
    out = []
    for k, j in enumerate(starts):
        end = starts[k + 1] if k + 1 < len(starts) else n_cols
        cols: dict[str, int] = {}
        for c in range(j, end):
            label = block.labels[c]
            if not label:
                continue
            if label in cols:
                raise InputError(
                    f"group {row[j]} has two columns labelled {label}",
                    path=f.path,
                    where=f"line {block.line + 3}, column {c + 1}",
                    hint="each component label appears once per group",
                )
            cols[label] = c
        out.append((row[j], cols))
    return out


def _streams_of(f: _File, block: _Block) -> list[_Stream]:
    if block.name in {"Devices", "Model Outputs"}:
        return []
    if block.name == "Objects":
        return _objects(f, block)
    out = []
    for name, cols in _groups(f, block):
        if block.name == "Trajectories":
            if all(label in cols for label in _POSITION):
                out.append(_Stream(name, "marker", block, cols))
            else:  # Nexus's "Trajectory Count" column, or another that is no marker
                what = f"column {name} of the Trajectories block has no X, Y, Z: not a marker"
                f.findings.append(Finding("not_a_marker", what))
        elif block.name == "Segments":
            out.append(_Stream(name, "segment", block, cols, angle="helical"))
        elif any(t in cols for t in _TRANSLATION):
            out.append(_Stream(name, "joint", block, cols, angle="helical"))
        else:
            out.append(_Stream(name, "joint-angles", block, cols))
    return out


def _objects(f: _File, block: _Block) -> list[_Stream]:
    """Tracker objects: angle and translation groups of one object merged, in either order."""
    merged: dict[str, dict[str, int]] = {}
    angles: dict[str, str] = {}
    for group, cols in _groups(f, block):
        m = _OBJECT_GROUP.match(group)
        if m is None:
            name, angle = group, ("quaternion" if "RW" in cols else "helical")
        elif m.group(1) == "Local":
            continue
        else:
            name = m.group(4)
            kind = m.group(3) or "helical"
            angle = (
                ""
                if m.group(2) == "Translation"
                else ("quaternion" if kind.lower() == "quaternion" else kind)
            )
        into = merged.setdefault(name, {})
        for label, c in cols.items():
            if label in into:
                raise InputError(
                    f"object {name} has two columns labelled {label}",
                    path=f.path,
                    where=f"line {block.line + 3}, column {c + 1}",
                    hint="each component appears once per object",
                )
            into[label] = c
        if angle:
            angles[name] = angle
    return [_Stream(name, "object", block, cols, angle=angles.get(name, "")) for name, cols in merged.items()]


def _analog_only(f: _File, blocks: Sequence[_Block]) -> SelectionError:
    """The error for an export of analog channels (EMG, force plates) without any pose or marker."""
    devices = [name for b in blocks for name, _ in _groups(f, b)]
    shown = ", ".join(devices[:3]) + (f" and {len(devices) - 3} more" if len(devices) > 3 else "")
    kinds = " and ".join(dict.fromkeys(b.name for b in blocks))
    return SelectionError(
        f"the file holds only analog device data ({kinds}: {shown or 'no channels'}), no segments, "
        "objects or marker trajectories",
        path=f.path,
        where=f"line {blocks[0].line}",
        hint="export the trial's Trajectories (markers) or Segments from Nexus too",
    )


# --- selection -------------------------------------------------------------------------------------


def _distinct(f: _File, streams: list[_Stream]) -> list[_Stream]:
    """Streams that share a name (two blocks, a repeated group) are listed as ``NAME#1``, ``NAME#2``
    in file order, so that each can be selected."""
    counts = Counter(s.name for s in streams)
    seen: Counter[str] = Counter()
    out = []
    for s in streams:
        if counts[s.name] > 1:
            seen[s.name] += 1
            s = replace(s, name=f"{s.name}#{seen[s.name]}", repeated=s.name)
        out.append(s)
    for name in (n for n, c in counts.items() if c > 1):
        listed = [s for s in out if s.repeated == name]
        f.findings.append(
            Finding(
                "repeated_name",
                f"{len(listed)} streams are named {name} ({', '.join(_origin(s) for s in listed)}); "
                f"they are listed as {', '.join(s.name for s in listed)}",
                count=len(listed),
            )
        )
    return out


def _origin(stream: _Stream) -> str:
    return f"{stream.block.name} block at line {stream.block.line}"


def _choose_pose(f: _File, streams: Sequence[_Stream], selection: Selection) -> _Stream:
    poses = [s for s in streams if s.kind in {"segment", "joint", "object"}]
    markers = [s for s in streams if s.kind == "marker"]
    wanted = selection.subject
    if not poses and markers:
        seen, never = _with_data(f, markers)
        empty = f"; {_count(len(never), 'marker')} never seen: {_listing(never)}" if never else ""
        what = (
            f"the file holds marker trajectories only ({len(markers)} markers{empty}), "
            "no segment or object poses"
        )
        if len(seen) < 3:
            hint = (
                f"a rigid body needs three markers with data, and only {_count(len(seen), 'marker')} "
                f"{'has' if len(seen) == 1 else 'have'} any" + (f" ({_listing(seen)})" if seen else "")
            )
        else:
            hint = f"fit a rigid body with --markers A,B,C (three or more of: {_listing(seen)})"
        raise SelectionError(what, path=f.path, candidates=[m.name for m in seen], hint=hint)
    if wanted is not None and poses:
        twins = [s for s in poses if s.repeated and wanted in (s.repeated, *split_name(s.repeated))]
        if len({s.repeated for s in twins}) == 1 and not any(s.name == wanted for s in poses):
            raise SelectionError(
                f"--subject {wanted} names {len(twins)} streams called {twins[0].repeated} (the file repeats "
                f"it: {', '.join(_origin(s) for s in twins)})",
                path=f.path,
                candidates=[s.name for s in poses],
                hint="choose one with " + " or ".join(f"--subject '{s.name}'" for s in twins),
            )
        matcher = _subject_matcher(wanted, poses)
        if not any(matcher(s) for s in poses):
            other = [
                s
                for s in streams
                if s.kind in {"joint-angles", "marker"} and _subject_matcher(wanted, [s])(s)
            ]
            if other:
                what = "a joint with angles only" if other[0].kind == "joint-angles" else "a marker"
                raise SelectionError(
                    f"--subject {wanted} names {what} ({other[0].name}), not a pose",
                    path=f.path,
                    candidates=[s.name for s in poses],
                    hint=f"choose one of {capped([s.name for s in poses], f.path)}, or fit markers "
                    "with --markers",
                )
        return choose(
            poses, _name, path=f.path, kind="subjects", option="--subject", matches=matcher, wanted=wanted
        )
    return choose(poses, _name, path=f.path, kind="subjects", option="--subject")


def _with_data(f: _File, markers: Sequence[_Stream]) -> tuple[list[_Stream], list[_Stream]]:
    """The markers with a position in some row, and those without any (never seen)."""
    seen: list[_Stream] = []
    never: list[_Stream] = []
    for m in markers:
        table = _table(f, m.block)
        cols = [m.columns[label] for label in _POSITION]
        (seen if bool(np.isfinite(table[:, cols]).all(axis=1).any()) else never).append(m)
    return seen, never


def _name(stream: _Stream) -> str:
    return stream.name


def _subject_matcher(wanted: str, candidates: Sequence[_Stream]) -> Callable[[_Stream], bool]:
    """Exact ``Subject:Segment`` first, then the segment part, then the subject part."""
    matches = part_matcher(wanted, [s.name for s in candidates])
    return lambda s: matches(s.name)


def _listing(streams: Sequence[_Stream]) -> str:
    names = [s.name for s in streams[:_LISTED_MARKERS]]
    more = len(streams) - len(names)
    return ", ".join(names) + (f" and {more} more" if more > 0 else "")


def _resolve_markers(f: _File, streams: Sequence[_Stream], selection: Selection) -> list[_Stream]:
    markers = [s for s in streams if s.kind == "marker"]
    if not markers:
        poses = [s.name for s in streams if s.kind in {"segment", "joint", "object"}]
        raise SelectionError(
            "--markers needs a Trajectories block, and the file has none",
            path=f.path,
            candidates=poses,
            hint=f"choose a pose with --subject ({capped(poses, f.path) if poses else 'none found'})",
        )
    if len(selection.markers) < 3 or len(set(selection.markers)) != len(selection.markers):
        raise SelectionError(
            f"--markers needs three or more different markers, got {','.join(selection.markers)}",
            path=f.path,
            candidates=[m.name for m in markers],
            hint=f"name three or more of: {_listing(markers)}",
        )
    chosen = []
    for wanted in selection.markers:
        exact = [m for m in markers if m.name == wanted]
        found = exact or [m for m in markers if ":" not in wanted and split_name(m.name)[1] == wanted]
        if len(found) > 1 and selection.subject:
            found = [m for m in found if split_name(m.name)[0] == selection.subject] or found
        if len(found) != 1:
            what = (
                "matches several markers: " + ", ".join(m.name for m in found) if found else "is not a marker"
            )
            raise SelectionError(
                f"--markers {wanted} {what}",
                path=f.path,
                where=f"line {markers[0].block.line + 2}",
                candidates=[m.name for m in markers],
                hint=f"the markers are: {_listing(markers)}" if not found else "name it as Subject:Marker",
            )
        chosen.append(found[0])
    if len({m.block.line for m in chosen}) != 1:
        raise SelectionError(
            "--markers names markers of different Trajectories blocks",
            path=f.path,
            candidates=[m.name for m in markers],
            hint="choose markers recorded together",
        )
    if len({m.name for m in chosen}) != len(chosen):
        raise SelectionError(
            f"--markers names the same marker twice: {','.join(m.name for m in chosen)}",
            path=f.path,
            candidates=[m.name for m in markers],
            hint="name three or more different markers",
        )
    return chosen


# --- numbers ---------------------------------------------------------------------------------------


def _table(f: _File, block: _Block) -> FloatArray:
    """The block's data rows as floats, shape (N, n_cols); empty cells are NaN. Parsed once.

    A read takes the numbers of one block (the columns of a stream, or of the markers fitted
    together, are in one block).
    """
    if block.line not in f.tables:
        if f.tables:
            raise RuntimeError("a VICON read takes the numbers of one block only")
        f.tables[block.line] = _parse_table(f, block)
    return f.tables[block.line]


def _row_chunks(f: _File, block: _Block, step: int) -> Iterator[tuple[int, list[str]]]:
    """The block's data rows ``step`` at a time (the last chunk may be shorter), read from the file
    anew, with the line index of each chunk's first row."""
    a = block.start
    for rows in f.text.rows(block.mark, block.start, block.stop, step):
        yield a, rows
        a += len(rows)


def _parse_table(f: _File, block: _Block) -> FloatArray:
    n_cols = width = block.n_cols
    start, stop = block.start, block.stop
    if start == stop:
        raise InputError(
            f"the {block.name} block has a header but no data rows",
            path=f.path,
            where=f"line {start + 1}",
            hint="export a trial with at least one frame",
        )
    # The rows are read from the file CHUNK_CELLS cells at a time, twice: once for their shape, once
    # for their numbers, so that the text is never whole in memory (a 2-hour export is 55 MB).
    step = max(1, CHUNK_CELLS // max(width, 1))
    # Padding of empty cells at the end of a row means nothing (and a row padded with millions of
    # commas must not widen the table): strip it, then a row still longer than the labels has a value
    # in a column without a label.
    short = size = 0
    for a, rows in _row_chunks(f, block, step):
        short += sum(1 for r in rows if r.count(",") + 1 < n_cols)
        rows = [r.rstrip(" \t,") for r in rows]
        long = next((k for k, r in enumerate(rows) if r.count(",") + 1 > n_cols), None)
        if long is not None:
            raise InputError(
                "a value stands in a column without a label",
                path=f.path,
                where=f"line {a + long + 1}, column {rows[long].count(',') + 1}",
                hint=f"the label row (line {block.line + 3}) names {n_cols} columns",
            )
        size += sum(map(len, rows))
    n_rows = stop - start
    cells = n_rows * width
    if cells > 2 * size + MAX_PADDED_CELLS:
        raise InputError(
            f"the {block.name} block's {n_rows} rows hold {size:,} bytes, far too few for the {width:,} "
            "columns its label row names",
            path=f.path,
            where=f"line {block.line + 3}",
            hint="the label row is damaged, or the rows are cut short",
        )
    if short:
        f.findings.append(
            Finding(
                "short_rows",
                f"the {block.name} block has {_count(short, 'row')} that end before its last column; "
                "the missing cells are read as empty",
                count=short,
            )
        )
    table = np.empty((n_rows, width))
    non_finite: list[int] = []
    for a, chunk in _row_chunks(f, block, step):
        b = a + len(chunk)
        rows = [r.rstrip(" \t,") for r in chunk]
        del chunk
        counts = [r.count(",") for r in rows]
        if min(counts) + 1 < width:
            rows = [
                r + "," * (width - 1 - c) if c + 1 < width else r for r, c in zip(rows, counts, strict=True)
            ]
        # Empty cells become "nan": wrap in sentinel commas so that leading and trailing empty
        # cells are ",," too; two passes because str.replace does not overlap matches (",,," ->
        # ",nan,,").
        body = "," + ",".join(rows) + ","
        literal = "n" in body or "N" in body
        body = body.replace(",,", ",nan,").replace(",,", ",nan,")
        try:
            values = np.fromstring(body[1:-1], sep=",")
        except ValueError:
            values = np.empty(0)
        del body
        if values.size != len(rows) * width:
            values = _table_slowly(f, block, a, rows, width)
        table[a - start : b - start] = values.reshape(len(rows), width)
        if literal:
            non_finite += _non_finite_rows(a, rows, n_cols)
    if non_finite:
        f.findings.append(
            Finding(
                "non_finite_cells",
                f"NaN or infinite values in {_count(len(non_finite), 'row')} of the {block.name} block "
                f"(first at line {non_finite[0] + 1}); those samples are invalid",
                count=len(non_finite),
            )
        )
    return table


def _table_slowly(f: _File, block: _Block, first: int, rows: list[str], width: int) -> FloatArray:
    """Parse cell by cell the rows from line index ``first``, to name the first bad cell (or accept
    what the fast path did not)."""
    out = np.full((len(rows), width), np.nan)
    for k, row in enumerate(rows):
        for c, cell in enumerate(row.split(",")):
            text = cell.strip()
            if not text:
                continue
            try:
                if not (_NUMBER.fullmatch(text) or text.lower() in _NON_FINITE):
                    raise ValueError(text)  # Python's float() takes 1_000 and non-ASCII digits too
                out[k, c] = float(text)
            except ValueError:
                raise InputError(
                    f"not a number: {_show(text)}",
                    path=f.path,
                    where=f"line {first + k + 1}, column {c + 1} ({_column_name(block, c)})",
                    hint="data cells hold numbers or nothing (an occlusion gap)",
                ) from None
    return out.reshape(-1)


def _column_name(block: _Block, col: int) -> str:
    """``"Hand:Hand TY"``: the group on or left of ``col`` and the column's label."""
    label = block.labels[col] if col < len(block.labels) and block.labels[col] else "unlabelled"
    group = next((g for g in reversed(block.groups_row[: col + 1]) if g), "")
    return f"{group} {label}" if group and col >= 2 else label


def _non_finite_rows(first: int, rows: list[str], n_cols: int) -> list[int]:
    """The line indices of the rows (from line index ``first``) that hold a NaN or infinite cell."""
    return [
        first + k
        for k, row in enumerate(rows)
        if any(c.strip().lower() in _NON_FINITE for c in row.split(",")[:n_cols])
    ]


def _frames(f: _File, block: _Block, table: FloatArray) -> IntArray:
    """Sample times from the Frame (and Sub Frame) columns [ns]."""
    ticks = _integer_column(f, block, table, "Frame") - 1
    sub = (
        _integer_column(f, block, table, "Sub Frame") if "Sub Frame" in block.labels else np.zeros_like(ticks)
    )
    n_sub = int(sub.max()) + 1 if sub.any() else 1
    num, den = block.rate.numerator, block.rate.denominator
    scale = den * 10**9
    # t = (ticks · n_sub + sub) / rate [s]; in ns, rounded half up in integers: ⌊(2·k·scale + num) / 2num⌋.
    bound = int(np.abs(ticks).max()) * n_sub + int(np.abs(sub).max())
    if 2 * bound * scale + num < 2**63:
        k = ticks * n_sub + sub
        t_ns = (2 * k * scale + num) // (2 * num)
        bad = first_out_of_range(t_ns)
    else:
        ticks_py = [int(t) * n_sub + int(u) for t, u in zip(ticks, sub, strict=True)]
        exact = [(2 * k * scale + num) // (2 * num) for k in ticks_py]
        bad = next((i for i, t in enumerate(exact) if abs(t) >= T_NS_LIMIT), None)
        t_ns = np.array(exact if bad is None else [], dtype=np.int64)
    if bad is not None:
        raise InputError(
            f"frame {int(ticks[bad]) + 1} at {float(block.rate):g} Hz is more than 2^62 ns (146 years) from "
            "frame 1, the range mirrorkit reads",
            path=f.path,
            where=f"line {block.start + bad + 1}",
            hint="check the rate row and the frame numbers",
        )
    return t_ns


def _integer_column(f: _File, block: _Block, table: FloatArray, label: str) -> IntArray:
    if label not in block.labels:
        raise InputError(
            f"the {block.name} block has no {label} column",
            path=f.path,
            where=f"line {block.line + 3}",
            hint="the label row starts with Frame,Sub Frame",
        )
    col = block.labels.index(label)
    values = table[:, col]
    bad = np.flatnonzero(~np.isfinite(values) | (values != np.round(values)) | (np.abs(values) > 2**53))
    if len(bad):
        raise InputError(
            f"{label} must be a whole number",
            path=f.path,
            where=f"line {block.start + bad[0] + 1}, column {col + 1}",
            hint="every data row starts with its frame number",
        )
    return values.astype(np.int64)


def _require(f: _File, stream: _Stream, labels: Sequence[str]) -> None:
    """Refuse a stream that lacks any of the component labels ``labels``."""
    missing = [lab for lab in labels if lab not in stream.columns]
    if missing:
        have = ",".join(stream.columns) or "none"
        raise InputError(
            f"{stream.name} has no {'/'.join(missing)} column (its columns: {have})",
            path=f.path,
            where=f"line {stream.block.line + 3}",
            hint=f"a {stream.block.name} group needs the columns {','.join(labels)}",
        )


def _columns(f: _File, stream: _Stream, labels: Sequence[str], units: dict[str, float] | None) -> FloatArray:
    """The stream's columns ``labels`` as (N, len(labels)), scaled to SI by the units row."""
    block = stream.block
    _require(f, stream, labels)
    cols = [stream.columns[lab] for lab in labels]
    scale = np.ones(len(cols))
    for i, (lab, c) in enumerate(zip(labels, cols, strict=True)):
        unit = block.units[c] if c < len(block.units) else ""
        if units is None:
            ok = not unit
        elif unit in units:
            scale[i] = units[unit]
            ok = True
        elif not unit and units is LENGTH_UNITS:
            scale[i] = LENGTH_UNITS["mm"]
            _assumed_mm(f, stream)
            ok = True
        else:
            ok = False
        if not ok:
            known = ", ".join(units) if units else "none (quaternion components have no unit)"
            raise InputError(
                f"unknown unit {_show(unit)} for {stream.name} {lab}"
                if unit
                else f"{stream.name} {lab} has no unit",
                path=f.path,
                where=f"line {block.line + 4}, column {c + 1}",
                hint=f"known units: {known}",
            )
    return _table(f, block)[:, cols] * scale


def _assumed_mm(f: _File, stream: _Stream) -> None:
    code = "assumed_unit"
    if not any(x.code == code for x in f.findings):
        f.findings.append(
            Finding(code, f"{stream.name} has no length unit; read as millimetres (VICON's default)")
        )


# --- poses -----------------------------------------------------------------------------------------


def helical_to_quat(r: FloatArray) -> FloatArray:
    """Helical (rotation) vectors to quaternions (w, x, y, z): the exponential map,
    :func:`mirrorkit.core.quat.from_rotvec`.

    Args:
        r: Shape (N, 3) [rad].

    Returns:
        Shape (N, 4), unit.
    """
    q = np.empty((r.shape[0], 4))
    with np.errstate(over="ignore", invalid="ignore"):  # 1e200 rad: inf, then NaN, an invalid sample
        for a in range(0, r.shape[0], _ROW_BLOCK):  # row by row maths: blocks keep temporaries small
            q[a : a + _ROW_BLOCK] = quat.from_rotvec(r[a : a + _ROW_BLOCK])
    return q


def _finite_rows(a: FloatArray) -> BoolArray:
    return np.logical_and.reduce(np.isfinite(a), axis=1)


def _helical_columns(f: _File, stream: _Stream) -> FloatArray:
    """The stream's orientation from its helical-vector columns, (N, 4) (w, x, y, z); NaN where a
    component is not finite."""
    r = _columns(f, stream, _HELICAL, ANGLE_UNITS)
    q = helical_to_quat(np.where(np.isfinite(r), r, 0.0))
    q[~_finite_rows(r)] = np.nan
    return q


def _read_pose(f: _File, stream: _Stream, fmt: str) -> PoseStream:
    block = stream.block
    if stream.angle in {"quaternion", "helical"}:
        _require(f, stream, (_QUATERNION if stream.angle == "quaternion" else _HELICAL) + _TRANSLATION)
    if stream.angle == "quaternion":
        xyzw = _columns(f, stream, _QUATERNION, None)
        q = xyzw[:, [3, 0, 1, 2]]
    elif stream.angle == "helical":
        q = _helical_columns(f, stream)
    elif stream.angle:
        raise InputError(
            f"object {stream.name} holds its orientation as Global Angle ({stream.angle}), which mirrorkit "
            "does not read",
            path=f.path,
            where=f"line {block.line + 2}",
            hint="export from VICON Tracker with the Global Angle (Quaternion) option",
        )
    else:
        raise InputError(
            f"object {stream.name} has no Global Angle group",
            path=f.path,
            where=f"line {block.line + 2}",
            hint="export from VICON Tracker with the Global Angle (Quaternion) option",
        )
    p = _columns(f, stream, _TRANSLATION, LENGTH_UNITS)
    valid = _finite_rows(p) & _finite_rows(q)
    if stream.kind == "object":
        lost = valid & ~p.any(axis=1) & ~(q[:, 1:] if stream.angle == "helical" else q).any(axis=1)
        if lost.any():
            f.findings.append(
                Finding(
                    "tracking_lost",
                    f"{stream.name} has an all-zero pose (Tracker's mark for a lost object) in "
                    f"{_count(int(lost.sum()), 'frame')}; those samples are invalid",
                    count=int(lost.sum()),
                )
            )
            valid &= ~lost
    return _stream(f, block, stream.name, p, q, valid, fmt)


def _read_markers(f: _File, streams: Sequence[_Stream], selection: Selection, fmt: str) -> PoseStream:
    chosen = _resolve_markers(f, streams, selection)
    block = chosen[0].block
    names = [m.name for m in chosen]
    points = np.stack([_columns(f, m, _POSITION, LENGTH_UNITS) for m in chosen], axis=1)
    far = np.abs(np.where(np.isfinite(points), points, 0.0)) > MAX_PLAUSIBLE_M
    if far.any():
        k, j, _ = (int(i) for i in np.argwhere(far)[0])
        raise InputError(
            f"marker {names[j]} is {float(np.abs(points[k, j]).max()):.4g} m from the origin, implausible",
            path=f.path,
            where=f"line {block.start + k + 1}",
            hint="the value is corrupt; check the file there",
        )
    try:
        fit = fit_rigid_body(points, names=names)
    except RigidFitError as exc:
        raise InputError(exc.what, path=f.path, where=f"line {block.line + 2}", hint=exc.hint) from None
    f.findings.extend(fit_findings(fit, names))
    return _stream(f, block, ",".join(names), fit.p, fit.q, fit.valid, fmt)


def _stream(
    f: _File, block: _Block, name: str, p: FloatArray, q: FloatArray, valid: BoolArray, fmt: str
) -> PoseStream:
    t_ns = _frames(f, block, _table(f, block))
    f.tables.clear()  # every column is read: the table goes before the poses are masked
    p, q = np.ascontiguousarray(p), np.ascontiguousarray(q)  # the reader's own arrays: masked in place
    p[~valid] = 0.0
    q[~valid] = 0.0
    source = Source(path=str(f.path), format=fmt, name=name, declared_rate_hz=float(block.rate))
    return PoseStream(t_ns=t_ns, p=p, q=q, valid=valid, source=source)
