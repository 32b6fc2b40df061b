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

from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import replace
from fractions import Fraction
from pathlib import Path

import numpy as np

from mirrorkit.core.errors import InputError, SelectionError
from mirrorkit.core.stream import (
    Finding,
    LogContents,
    Selection,
)
from mirrorkit.io.csvtext import Cursor, TextFile
from mirrorkit.io.selection import capped, choose, part_matcher, split_name
from mirrorkit.io.vicon_columns import block_table, read_markers, read_pose
from mirrorkit.io.vicon_layout import (
    BLOCK_NAMES,
    FORMAT_NEXUS,
    FORMAT_TRACKER,
    OBJECT_GROUP,
    POSITION,
    TRANSLATION,
    Block,
    File,
    Stream,
    blank,
    cells,
    count,
    listing,
    show,
)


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
    f = File(path, TextFile(path))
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
        stream = read_markers(f, streams, selection, fmt)
    else:
        stream = read_pose(f, _choose_pose(f, streams, selection), fmt)
    return LogContents(
        format=fmt, streams=tuple(s.info for s in streams), stream=stream, findings=tuple(f.findings)
    )


# --- text and blocks -------------------------------------------------------------------------------


def _scan_blocks(f: File) -> list[Block]:
    blocks: list[Block] = []
    names = ", ".join(BLOCK_NAMES)
    lines = Cursor(f.text)
    while (line := lines.next()) is not None:
        i = lines.index - 1
        if blank(line):
            continue
        head, _, rest = line.partition(",")
        name = head.strip()
        if name not in BLOCK_NAMES or not blank(rest):
            raise InputError(
                f"expected a block name ({names}), got {show(line.rstrip(','))}",
                path=f.path,
                where=f"line {i + 1}",
                hint="blocks are separated by a blank line; is the file truncated or edited?",
            )
        header = [line]
        while len(header) < 5 and (line := lines.next()) is not None:
            header.append(line)
        if len(header) < 5 or blank(header[1]) or blank(header[3]):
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
                f"{show(rate_text)}",
                path=f.path,
                where=f"line {i + 2}",
                hint="the row after the block name is the frame rate in Hz",
            )
        mark = lines.mark
        stop = lines.skip_filled()  # the data rows, up to a blank line (Devices: a row per sub frame)
        blocks.append(
            Block(
                name=name,
                line=i + 1,
                rate=rate,
                groups_row=cells(header[2]),
                labels=cells(header[3]),
                units=cells(header[4]),
                start=i + 5,
                stop=stop,
                mark=mark,
            )
        )
    return blocks


def _groups(f: File, block: Block) -> list[tuple[str, dict[str, int]]]:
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


def _streams_of(f: File, block: Block) -> list[Stream]:
    if block.name in {"Devices", "Model Outputs"}:
        return []
    if block.name == "Objects":
        return _objects(f, block)
    out = []
    for name, cols in _groups(f, block):
        if block.name == "Trajectories":
            if all(label in cols for label in POSITION):
                out.append(Stream(name, "marker", block, cols))
            else:  # Nexus's "Trajectory Count" column, or another that is no marker
                what = f"column {name} of the Trajectories block has no X, Y, Z: not a marker"
                f.findings.append(Finding("not_a_marker", what))
        elif block.name == "Segments":
            out.append(Stream(name, "segment", block, cols, angle="helical"))
        elif any(t in cols for t in TRANSLATION):
            out.append(Stream(name, "joint", block, cols, angle="helical"))
        else:
            out.append(Stream(name, "joint-angles", block, cols))
    return out


def _objects(f: File, block: Block) -> list[Stream]:
    """Tracker objects: angle and translation groups of one object merged, in either order."""
    merged: dict[str, dict[str, int]] = {}
    angles: dict[str, str] = {}
    for group, cols in _groups(f, block):
        m = OBJECT_GROUP.match(group)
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
    return [Stream(name, "object", block, cols, angle=angles.get(name, "")) for name, cols in merged.items()]


def _analog_only(f: File, blocks: Sequence[Block]) -> SelectionError:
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


def _distinct(f: File, streams: list[Stream]) -> list[Stream]:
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


def _origin(stream: Stream) -> str:
    return f"{stream.block.name} block at line {stream.block.line}"


def _choose_pose(f: File, streams: Sequence[Stream], selection: Selection) -> Stream:
    poses = [s for s in streams if s.kind in {"segment", "joint", "object"}]
    markers = [s for s in streams if s.kind == "marker"]
    wanted = selection.subject
    if not poses and markers:
        seen, never = _with_data(f, markers)
        empty = f"; {count(len(never), 'marker')} never seen: {listing(never)}" if never else ""
        what = (
            f"the file holds marker trajectories only ({len(markers)} markers{empty}), "
            "no segment or object poses"
        )
        if len(seen) < 3:
            hint = (
                f"a rigid body needs three markers with data, and only {count(len(seen), 'marker')} "
                f"{'has' if len(seen) == 1 else 'have'} any" + (f" ({listing(seen)})" if seen else "")
            )
        else:
            hint = f"fit a rigid body with --markers A,B,C (three or more of: {listing(seen)})"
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


def _with_data(f: File, markers: Sequence[Stream]) -> tuple[list[Stream], list[Stream]]:
    """The markers with a position in some row, and those without any (never seen)."""
    seen: list[Stream] = []
    never: list[Stream] = []
    for m in markers:
        table = block_table(f, m.block)
        cols = [m.columns[label] for label in POSITION]
        (seen if bool(np.isfinite(table[:, cols]).all(axis=1).any()) else never).append(m)
    return seen, never


def _name(stream: Stream) -> str:
    return stream.name


def _subject_matcher(wanted: str, candidates: Sequence[Stream]) -> Callable[[Stream], bool]:
    """Exact ``Subject:Segment`` first, then the segment part, then the subject part."""
    matches = part_matcher(wanted, [s.name for s in candidates])
    return lambda s: matches(s.name)


# --- numbers ---------------------------------------------------------------------------------------


# --- poses -----------------------------------------------------------------------------------------
