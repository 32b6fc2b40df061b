"""Reader for OptiTrack Motive CSV exports (format versions 1.2x, Motive 2 and 3).

Layout::

    Format Version,1.23,Take Name,...,Export Frame Rate,120.000000,...,Rotation Type,Quaternion,
        Length Units,Meters,Coordinate Space,Global          settings, as name,value pairs
    (blank line)
    ,Type,Rigid Body,Rigid Body,...,Marker,...              what each column belongs to
    ,Name,Hand,Hand,...,Hand:Marker1,...                    its asset
    ,ID,1,1,...                                             (quoted in Motive 2; a Parent row may follow)
    ,,Rotation,Rotation,Rotation,Rotation,Position,...,Mean Marker Error
    Frame,Time (Seconds),X,Y,Z,W,X,Y,Z,,...                 component labels
    0,0.000000,0.01,...                                     data rows; an empty cell is an occlusion

Columns are found by type, name, kind and label, never by position. What the file yields:

- ``Rigid Body`` and ``Bone`` (a skeleton segment): a pose stream each, ``optitrack/rigid-body``
  and ``optitrack/bone``, selected with ``--subject NAME`` (exact, or either part of
  ``Skeleton:Bone``). Rotation as the settings say: ``Quaternion`` (X, Y, Z, W = x, y, z, w), or
  Euler angles in degrees for the orders ``XYZ`` ... ``ZYX``, read as intrinsic rotations in that
  order (``XYZ``: R = Rx·Ry·Rz, the angle of each axis in its own column) and reported as a finding,
  as Motive does not state the convention in the file.
- ``Marker``, ``Rigid Body Marker`` and ``Bone Marker``: positions, ``optitrack/marker``; three or
  more with ``--markers A,B,C`` are fitted as a rigid body (:func:`mirrorkit.prepare.rigid.fit_rigid_body`),
  as for a VICON Nexus export.
- Lengths in the unit of the settings (``Meters``, ``Centimeters``, ``Millimeters``; metres, with a
  finding, when the file does not say).
- Time: ``t_ns = round(frame / rate · 1e9)`` in exact integer arithmetic from the frame numbers and
  the ``Export Frame Rate``; without that setting, the ``Time (Seconds)`` column.
- Motive's global frame is Y-up: every read says so in a finding (``--up y`` maps it onto a Z-up
  robot).

Occluded samples (an empty cell in any column used) are invalid, with p and q zeros.
"""

from __future__ import annotations

import csv
from dataclasses import dataclass
from fractions import Fraction
from pathlib import Path

import numpy as np

from mirrorkit.core import quat
from mirrorkit.core.errors import InputError, Place, SelectionError
from mirrorkit.core.stream import (
    BoolArray,
    Finding,
    FloatArray,
    IntArray,
    LogContents,
    PoseStream,
    Selection,
    Source,
    StreamInfo,
)
from mirrorkit.io.csvtext import CHUNK_CELLS, Cursor, Mark, TextFile, parse_numbers
from mirrorkit.io.selection import capped, choose, part_matcher, split_name
from mirrorkit.io.vicon_columns import helical_to_quat
from mirrorkit.io.vicon_layout import show as _show
from mirrorkit.prepare.rigid import RigidFitError, fit_findings, fit_rigid_body

FORMAT = "optitrack-motive-csv"

LENGTH_UNITS = {"meters": 1.0, "centimeters": 1e-2, "millimeters": 1e-3}
EULER_ORDERS = ("XYZ", "XZY", "YXZ", "YZX", "ZXY", "ZYX")
POSE_TYPES = {"rigid body": "rigid-body", "bone": "bone"}
MARKER_TYPES = {"marker", "rigid body marker", "bone marker"}
#: Markers that Motive solves from an asset (where the asset puts them), not measured.
_SOLVED = {"rigid body marker", "bone marker"}

_HEADER_ROWS = ("Type", "Name", "ID", "Parent")
_LISTED = 12


@dataclass(frozen=True)
class _Asset:
    """One asset (rigid body, bone or marker): its columns by ``(kind, label)``,
    e.g. ``("rotation", "W")``.
    """

    name: str
    type: str
    columns: dict[tuple[str, str], int]

    @property
    def kind(self) -> str:
        return POSE_TYPES.get(self.type.lower(), "marker")


@dataclass
class _File:
    path: Path
    text: TextFile  # read a chunk at a time
    settings: dict[str, str]
    assets: list[_Asset]
    labels_line: int  # 0-based index of the "Frame,Time (Seconds),..." line
    data: Mark  # where the chunk of the file that holds the first data row begins
    width: int
    findings: list[Finding]


def read(path: Path, selection: Selection) -> LogContents:
    """Read the selected pose stream of an OptiTrack Motive CSV export.

    Args:
        path: The CSV file.
        selection: ``subject`` names a rigid body or bone; ``markers`` three or more markers for a
            rigid-body fit. With neither, the file must hold exactly one rigid body or bone.

    Returns:
        Every asset as a stream and the selected one; ``t_ns`` (N,) [ns], ``p`` (N, 3) [m], ``q``
        (N, 4) (w, x, y, z).

    Raises:
        InputError: not a readable Motive export (the message names the line or column).
        SelectionError: nothing, or more than one stream, matches the selection.
    """
    for option, value in (("--topic", selection.topic), ("--frame", selection.frame)):
        if value is not None:
            raise SelectionError(
                f"{option} does not apply to an OptiTrack Motive CSV file",
                path=path,
                hint="choose a rigid body with --subject NAME, or markers with --markers A,B,C",
            )
    f = _scan(path)
    table = _table(f)
    streams = tuple(StreamInfo(a.name, f"optitrack/{a.kind}", table.shape[0]) for a in f.assets)
    if selection.markers:
        name, p, q, valid = _fit_markers(f, table, selection)
    else:
        asset = _choose_pose(f, selection)
        name = asset.name
        p, q, valid = _pose(f, asset, table)
    f.findings.append(
        Finding(
            "y_up",
            "OptiTrack Motive's global frame is Y-up; verify-limits and render take --up y so that "
            "the robot's up is the tracker's Y axis (upsample keeps the tracker's frame)",
        )
    )
    t_ns = _times(f, table)
    p = np.where(valid[:, None], p, 0.0)
    q = np.where(valid[:, None], q, 0.0)
    rate = _rate(f)
    source = Source(
        path=str(path), format=FORMAT, name=name, declared_rate_hz=None if rate is None else float(rate)
    )
    stream = PoseStream(t_ns=t_ns, p=p, q=q, valid=valid, source=source)
    return LogContents(format=FORMAT, streams=streams, stream=stream, findings=tuple(f.findings))


# --- header ----------------------------------------------------------------------------------------


def _split(line: str) -> list[str]:
    """The cells of a header line (IDs are quoted in Motive 2 and 3)."""
    return [c.strip() for c in next(csv.reader([line]))] if line else []


def _scan(path: Path) -> _File:
    text = TextFile(path)
    findings = [x for x in (text.finding(),) if x is not None]
    if text.latin1:
        findings.append(Finding("encoding", "the file is not UTF-8 text; it was read as Latin-1"))
    lines = Cursor(text)
    first = _split(lines.next() or "")
    if not first or first[0] != "Format Version":
        raise InputError(
            "expected the settings row (Format Version,...)",
            path=path,
            where=Place(line=1),
            hint="an OptiTrack Motive CSV export starts with its settings",
        )
    settings = {first[i]: first[i + 1] for i in range(0, len(first) - 1, 2) if first[i]}
    rows: dict[str, list[str]] = {}
    line = lines.next()
    while line is not None and not line.strip(" ,"):
        line = lines.next()
    while line is not None:
        cells = _split(line)
        if len(cells) >= 2 and not cells[0] and cells[1] in _HEADER_ROWS:
            rows[cells[1]] = cells
            line = lines.next()
            continue
        break
    i = lines.index - (line is not None)  # the index of ``line``, the first after the header rows
    after = lines.next() if line is not None else None
    for at, row in ((i, line), (i + 1, after)):
        if row is not None and row.startswith("Frame,") and not any(_split(row)[2:]):
            # A whole export of a take with no asset chosen: frames and times, nothing else.
            raise InputError(
                "the export holds no rigid body, bone or marker: only frame numbers and times",
                path=path,
                where=Place(line=at + 1),
                hint="export the take again from Motive with its rigid bodies or markers selected",
            )
    for needed in ("Type", "Name"):
        if needed not in rows:
            raise InputError(
                f"the header has no {needed} row",
                path=path,
                where=Place(line=min(i, _end(text)) + 1),
                hint="export again from Motive (File > Export Tracking Data, CSV); is the file cut short?",
            )
    if line is None or after is None or not line.startswith(",,") or not after.startswith("Frame,"):
        raise InputError(
            "expected the row of kinds (,,Rotation,...) and the row of labels (Frame,Time (Seconds),...)",
            path=path,
            where=Place(line=min(i, _end(text)) + 1),
            hint="export again from Motive; is the file cut short?",
        )
    kinds, labels = _split(line), _split(after)
    width = len(labels)
    assets = _assets(path, rows, kinds, labels, i)
    return _File(path, text, settings, assets, i + 1, lines.mark, width, findings)


def _end(text: TextFile) -> int:
    """The number of lines that hold text (a missing row is after them)."""
    n, last, _ = text.extent()
    return n - (last == "")


def _assets(
    path: Path, rows: dict[str, list[str]], kinds: list[str], labels: list[str], line: int
) -> list[_Asset]:
    """Group the columns by asset (type and name), in file order."""
    types, names = rows["Type"], rows["Name"]
    order: dict[tuple[str, str], dict[tuple[str, str], int]] = {}
    for c in range(2, len(labels)):
        kind = kinds[c] if c < len(kinds) else ""
        if not kind or not labels[c]:  # Mean Marker Error, Marker Quality: no component label
            continue
        key = (types[c] if c < len(types) else "", names[c] if c < len(names) else "")
        if not key[0] or not key[1]:
            raise InputError(
                f"column {c + 1} ({kind} {labels[c]}) has no {'type' if not key[0] else 'name'}",
                path=path,
                where=Place(line=line + 2, column=c + 1),
                hint="the Type and Name rows name the asset of every column",
            )
        cols = order.setdefault(key, {})
        component = (kind.lower(), labels[c].upper())
        if component in cols:
            raise InputError(
                f"{key[1]} has two {kind} {labels[c]} columns",
                path=path,
                where=Place(line=line + 2, column=c + 1),
                hint="each component appears once per asset",
            )
        cols[component] = c
    measured = {name for type_, name in order if type_.lower() == "marker"}
    # Motive names a rigid body's (solved) markers as the measured ones: told apart in the listing.
    return [
        _Asset(
            f"{name} [{kind.lower()}]" if name in measured and kind.lower() in _SOLVED else name, kind, cols
        )
        for (kind, name), cols in order.items()
    ]


def _rate(f: _File) -> Fraction | None:
    """The Export Frame Rate [Hz] (else the Capture Frame Rate), or None when the file has neither."""
    for key in ("Export Frame Rate", "Capture Frame Rate"):
        text = f.settings.get(key)
        if text is None:
            continue
        try:
            rate = Fraction(text)
        except (ValueError, ZeroDivisionError):
            rate = Fraction(0)
        if not 0 < rate <= 10**6:
            raise InputError(
                f"{key} must be a positive number (up to 1 MHz), got {_show(text)}",
                path=f.path,
                where=Place(line=1),
                hint="the settings row names the frame rate in Hz",
            )
        return rate
    return None


def _length_scale(f: _File) -> float:
    unit = f.settings.get("Length Units")
    if unit is None:
        f.findings.append(Finding("assumed_unit", "the file names no Length Units; read as metres"))
        return 1.0
    if unit.lower() not in LENGTH_UNITS:
        raise InputError(
            f"unknown Length Units {_show(unit)}",
            path=f.path,
            where=Place(line=1),
            hint="known units: Meters, Centimeters, Millimeters",
        )
    return LENGTH_UNITS[unit.lower()]


# --- numbers ---------------------------------------------------------------------------------------


def _table(f: _File) -> FloatArray:
    """The data rows, (N, width), NaN for empty cells."""
    start = f.labels_line + 1  # 0-based index of the first data row
    first = start + 1  # its 1-based line number
    n, last, filled = f.text.extent(f.data)
    if n > start and last.strip():
        # Motive ends every row with a line break: without one the last number may be cut short.
        raise InputError(
            "the file ends inside a row (no line break after the last one): it was cut short",
            path=f.path,
            where=Place(line=n),
            hint="export it again, or delete the last line to read the rows before it",
        )
    stop = max(filled + 1, start)  # the blank lines at the end are not rows
    if stop == start:
        raise InputError(
            "the export has a header but no data rows",
            path=f.path,
            where=Place(line=first),
            hint="export a take with at least one frame",
        )
    declared = f.settings.get("Total Exported Frames", "")
    if declared.isdigit() and int(declared) != stop - start:
        f.findings.append(
            Finding(
                "frame_count",
                f"the settings declare {int(declared)} exported frames, the file holds {stop - start}",
                details={"declared": int(declared), "rows": stop - start},
            )
        )
    table = parse_numbers(f.text, f.data, start, stop, f.width)
    if table is not None:
        return table
    k = 0
    for chunk in f.text.rows(f.data, start, stop, max(1, CHUNK_CELLS // f.width)):
        for row in chunk:  # name the first bad row or cell
            cells = row.split(",")
            if len(cells) != f.width:
                raise InputError(
                    f"the row has {len(cells)} cells, the header {f.width}",
                    path=f.path,
                    where=Place(line=first + k),
                    hint="is the file cut short or edited? export it again from Motive",
                )
            for c, cell in enumerate(cells):
                text = cell.strip()
                if not text:
                    continue
                try:
                    float(text)
                except ValueError:
                    raise InputError(
                        f"not a number: {_show(text)}",
                        path=f.path,
                        where=Place(line=first + k, column=c + 1),
                        hint="data cells hold numbers or nothing (an occlusion)",
                    ) from None
            k += 1
    raise InputError(  # every cell parses on its own: a number numpy cannot read in bulk
        "the data rows cannot be read as numbers",
        path=f.path,
        where=Place(line=first),
        hint="data cells hold numbers or nothing (an occlusion)",
    )


def _times(f: _File, table: FloatArray) -> IntArray:
    """Sample times [ns] from the frame numbers and the rate, else from the Time (Seconds) column."""
    first = f.labels_line + 2
    rate = _rate(f)
    column = 0 if rate is not None else 1
    values = table[:, column]
    bad = ~np.isfinite(values)
    if rate is not None:
        bad |= (values != np.round(values)) | (np.abs(values) > 2**53)
    if bad.any():
        k = int(np.argmax(bad))
        raise InputError(
            "Frame must be a whole number" if rate is not None else "Time (Seconds) must be a number",
            path=f.path,
            where=Place(line=first + k, column=column + 1),
            hint="every data row starts with its frame number and time",
        )
    if rate is None:
        f.findings.append(
            Finding("time_column", "the file names no frame rate; times taken from the Time (Seconds) column")
        )
        return np.round(values * 1e9).astype(np.int64)
    num, den = rate.numerator, rate.denominator
    frames = values.astype(np.int64)
    if 2 * int(np.abs(frames).max()) * den * 10**9 + num >= 2**63:
        raise InputError(
            f"frame times at {float(rate):g} Hz overflow 64-bit nanoseconds",
            path=f.path,
            where=Place(line=1),
            hint="check the frame rate and the frame numbers",
        )
    # t = frame / rate [s]; in ns, rounded half up in integers: ⌊(2·frame·den·1e9 + num) / 2num⌋.
    return (2 * frames * den * 10**9 + num) // (2 * num)


def _finite_rows(a: FloatArray) -> BoolArray:
    return np.logical_and.reduce(np.isfinite(a), axis=1)


def _columns(f: _File, table: FloatArray, asset: _Asset, kind: str, labels: str) -> FloatArray:
    """The asset's ``kind`` columns ``labels`` (e.g. ``"rotation"``, ``"XYZW"``), (N, len(labels))."""
    missing = [lab for lab in labels if (kind, lab) not in asset.columns]
    if missing:
        have = ", ".join(f"{k.title()} {lab}" for k, lab in asset.columns) or "none"
        raise InputError(
            f"{asset.name} has no {kind.title()} {'/'.join(missing)} column (its columns: {have})",
            path=f.path,
            where=Place(line=f.labels_line + 1),
            hint=f"a {asset.type} needs {kind.title()} {','.join(labels)}",
        )
    return np.column_stack([table[:, asset.columns[(kind, lab)]] for lab in labels])


def _pose(f: _File, asset: _Asset, table: FloatArray) -> tuple[FloatArray, FloatArray, BoolArray]:
    rotation = f.settings.get("Rotation Type")
    if rotation is None:
        rotation = "Quaternion" if ("rotation", "W") in asset.columns else ""
    if rotation.lower() == "quaternion":
        xyzw = _columns(f, table, asset, "rotation", "XYZW")
        q = xyzw[:, [3, 0, 1, 2]]
    elif rotation.upper() in EULER_ORDERS:
        angles = np.radians(_columns(f, table, asset, "rotation", "XYZ"))
        q = _euler_to_quat(angles, rotation.upper())
        q[~_finite_rows(angles)] = np.nan
        f.findings.append(
            Finding(
                "euler_angles",
                f"orientations are Euler angles ({rotation.upper()}), read as intrinsic rotations in that "
                "order, in degrees; Motive does not state its convention in the file: export with "
                "Rotation Type Quaternion to be sure",
            )
        )
    else:
        raise InputError(
            f"unknown Rotation Type {_show(rotation)}" if rotation else "the file names no Rotation Type",
            path=f.path,
            where=Place(line=1),
            hint="export with Rotation Type Quaternion (or one of " + ", ".join(EULER_ORDERS) + ")",
        )
    p = _columns(f, table, asset, "position", "XYZ") * _length_scale(f)
    valid = _finite_rows(p) & _finite_rows(q)
    return p, q, valid


def _euler_to_quat(angles: FloatArray, order: str) -> FloatArray:
    """Intrinsic rotations about the axes of ``order`` (angles from the X, Y, Z columns [rad]) to
    quaternions (w, x, y, z): q = q_a ⊗ q_b ⊗ q_c for order ``abc``."""
    axes = {"X": 0, "Y": 1, "Z": 2}
    q = np.tile([1.0, 0.0, 0.0, 0.0], (angles.shape[0], 1))
    for axis in order:
        r = np.zeros((angles.shape[0], 3))
        r[:, axes[axis]] = np.where(np.isfinite(angles[:, axes[axis]]), angles[:, axes[axis]], 0.0)
        q = quat.multiply(q, helical_to_quat(r))
    return q


# --- selection -------------------------------------------------------------------------------------


def _listing(assets: list[_Asset]) -> str:
    names = [a.name for a in assets[:_LISTED]]
    more = len(assets) - len(names)
    return ", ".join(names) + (f" and {more} more" if more > 0 else "")


def _choose_pose(f: _File, selection: Selection) -> _Asset:
    poses = [a for a in f.assets if a.kind != "marker"]
    markers = [a for a in f.assets if a.kind == "marker"]
    if not poses and markers:
        raise SelectionError(
            f"the file holds markers only ({len(markers)} markers), no rigid bodies or bones",
            path=f.path,
            candidates=[m.name for m in markers],
            hint=f"fit a rigid body with --markers A,B,C (three or more of: {_listing(markers)})",
        )
    wanted = selection.subject
    if wanted is None:
        return choose(poses, _name, path=f.path, kind="rigid bodies", option="--subject")
    matches = part_matcher(wanted, [a.name for a in poses])
    return choose(
        poses,
        _name,
        path=f.path,
        kind="rigid bodies",
        option="--subject",
        matches=lambda a: matches(a.name),
        wanted=wanted,
    )


def _name(asset: _Asset) -> str:
    return asset.name


def _fit_markers(
    f: _File, table: FloatArray, selection: Selection
) -> tuple[str, FloatArray, FloatArray, BoolArray]:
    markers = [a for a in f.assets if a.kind == "marker"]
    if not markers:
        poses = [a.name for a in f.assets]
        raise SelectionError(
            "--markers needs marker columns, and the file has none",
            path=f.path,
            candidates=poses,
            hint=f"choose a rigid body with --subject ({capped(poses, f.path) if poses else 'none found'})",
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
                where=Place(line=f.labels_line - 2),
                candidates=[m.name for m in markers],
                hint=f"the markers are: {_listing(markers)}" if not found else "name it as Asset:Marker",
            )
        chosen.append(found[0])
    names = [m.name for m in chosen]
    scale = _length_scale(f)
    points = np.stack([_columns(f, table, m, "position", "XYZ") * scale for m in chosen], axis=1)
    try:
        fit = fit_rigid_body(points, names=names)
    except RigidFitError as exc:
        raise InputError(exc.what, path=f.path, where=Place(line=f.labels_line - 2), hint=exc.hint) from None
    f.findings.extend(fit_findings(fit, names))
    return ",".join(names), fit.p, fit.q, fit.valid
