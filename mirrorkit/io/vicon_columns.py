"""The numbers of a VICON CSV block: its rows parsed a chunk at a time, the frame and time columns,
and a listed stream's columns read as poses (helical axis, quaternion, translation) or markers."""

from __future__ import annotations

from collections.abc import Iterator, Sequence

import numpy as np

from mirrorkit.core import quat
from mirrorkit.core.errors import InputError, SelectionError
from mirrorkit.core.stream import (
    T_NS_LIMIT,
    BoolArray,
    Finding,
    FloatArray,
    IntArray,
    PoseStream,
    Selection,
    Source,
    first_out_of_range,
)
from mirrorkit.io.csvtext import CHUNK_CELLS
from mirrorkit.io.selection import capped, split_name
from mirrorkit.io.vicon_layout import (
    ANGLE_UNITS,
    HELICAL,
    LENGTH_UNITS,
    MAX_PADDED_CELLS,
    NON_FINITE,
    NUMBER,
    POSITION,
    QUATERNION,
    ROW_BLOCK,
    TRANSLATION,
    Block,
    File,
    Stream,
    count,
    listing,
    show,
)
from mirrorkit.prepare.clean import MAX_PLAUSIBLE_M
from mirrorkit.prepare.rigid import RigidFitError, fit_findings, fit_rigid_body


def block_table(f: File, block: Block) -> FloatArray:
    """The block's data rows as floats, shape (N, n_cols); empty cells are NaN. Parsed once.

    A read takes the numbers of one block (the columns of a stream, or of the markers fitted
    together, are in one block).
    """
    if block.line not in f.tables:
        if f.tables:
            raise RuntimeError("a VICON read takes the numbers of one block only")
        f.tables[block.line] = _parse_table(f, block)
    return f.tables[block.line]


def _row_chunks(f: File, block: Block, step: int) -> Iterator[tuple[int, list[str]]]:
    """The block's data rows ``step`` at a time (the last chunk may be shorter), read from the file
    anew, with the line index of each chunk's first row."""
    a = block.start
    for rows in f.text.rows(block.mark, block.start, block.stop, step):
        yield a, rows
        a += len(rows)


def _parse_table(f: File, block: Block) -> FloatArray:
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
                f"the {block.name} block has {count(short, 'row')} that end before its last column; "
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
                f"NaN or infinite values in {count(len(non_finite), 'row')} of the {block.name} block "
                f"(first at line {non_finite[0] + 1}); those samples are invalid",
                count=len(non_finite),
            )
        )
    return table


def _table_slowly(f: File, block: Block, first: int, rows: list[str], width: int) -> FloatArray:
    """Parse cell by cell the rows from line index ``first``, to name the first bad cell (or accept
    what the fast path did not)."""
    out = np.full((len(rows), width), np.nan)
    for k, row in enumerate(rows):
        for c, cell in enumerate(row.split(",")):
            text = cell.strip()
            if not text:
                continue
            try:
                if not (NUMBER.fullmatch(text) or text.lower() in NON_FINITE):
                    raise ValueError(text)  # Python's float() takes 1_000 and non-ASCII digits too
                out[k, c] = float(text)
            except ValueError:
                raise InputError(
                    f"not a number: {show(text)}",
                    path=f.path,
                    where=f"line {first + k + 1}, column {c + 1} ({_column_name(block, c)})",
                    hint="data cells hold numbers or nothing (an occlusion gap)",
                ) from None
    return out.reshape(-1)


def _column_name(block: Block, col: int) -> str:
    """``"Hand:Hand TY"``: the group on or left of ``col`` and the column's label."""
    label = block.labels[col] if col < len(block.labels) and block.labels[col] else "unlabelled"
    group = next((g for g in reversed(block.groups_row[: col + 1]) if g), "")
    return f"{group} {label}" if group and col >= 2 else label


def _non_finite_rows(first: int, rows: list[str], n_cols: int) -> list[int]:
    """The line indices of the rows (from line index ``first``) that hold a NaN or infinite cell."""
    return [
        first + k
        for k, row in enumerate(rows)
        if any(c.strip().lower() in NON_FINITE for c in row.split(",")[:n_cols])
    ]


def _frames(f: File, block: Block, table: FloatArray) -> IntArray:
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


def _integer_column(f: File, block: Block, table: FloatArray, label: str) -> IntArray:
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


def _require(f: File, stream: Stream, labels: Sequence[str]) -> None:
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


def _columns(f: File, stream: Stream, labels: Sequence[str], units: dict[str, float] | None) -> FloatArray:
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
                f"unknown unit {show(unit)} for {stream.name} {lab}"
                if unit
                else f"{stream.name} {lab} has no unit",
                path=f.path,
                where=f"line {block.line + 4}, column {c + 1}",
                hint=f"known units: {known}",
            )
    return block_table(f, block)[:, cols] * scale


def _assumed_mm(f: File, stream: Stream) -> None:
    code = "assumed_unit"
    if not any(x.code == code for x in f.findings):
        f.findings.append(
            Finding(code, f"{stream.name} has no length unit; read as millimetres (VICON's default)")
        )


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
        for a in range(0, r.shape[0], ROW_BLOCK):  # row by row maths: blocks keep temporaries small
            q[a : a + ROW_BLOCK] = quat.from_rotvec(r[a : a + ROW_BLOCK])
    return q


def _finite_rows(a: FloatArray) -> BoolArray:
    return np.logical_and.reduce(np.isfinite(a), axis=1)


def _helical_columns(f: File, stream: Stream) -> FloatArray:
    """The stream's orientation from its helical-vector columns, (N, 4) (w, x, y, z); NaN where a
    component is not finite."""
    r = _columns(f, stream, HELICAL, ANGLE_UNITS)
    q = helical_to_quat(np.where(np.isfinite(r), r, 0.0))
    q[~_finite_rows(r)] = np.nan
    return q


def read_pose(f: File, stream: Stream, fmt: str) -> PoseStream:
    block = stream.block
    if stream.angle in {"quaternion", "helical"}:
        _require(f, stream, (QUATERNION if stream.angle == "quaternion" else HELICAL) + TRANSLATION)
    if stream.angle == "quaternion":
        xyzw = _columns(f, stream, QUATERNION, None)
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
    p = _columns(f, stream, TRANSLATION, LENGTH_UNITS)
    valid = _finite_rows(p) & _finite_rows(q)
    if stream.kind == "object":
        lost = valid & ~p.any(axis=1) & ~(q[:, 1:] if stream.angle == "helical" else q).any(axis=1)
        if lost.any():
            f.findings.append(
                Finding(
                    "tracking_lost",
                    f"{stream.name} has an all-zero pose (Tracker's mark for a lost object) in "
                    f"{count(int(lost.sum()), 'frame')}; those samples are invalid",
                    count=int(lost.sum()),
                )
            )
            valid &= ~lost
    return _stream(f, block, stream.name, p, q, valid, fmt)


def read_markers(f: File, streams: Sequence[Stream], selection: Selection, fmt: str) -> PoseStream:
    chosen = _resolve_markers(f, streams, selection)
    block = chosen[0].block
    names = [m.name for m in chosen]
    points = np.stack([_columns(f, m, POSITION, LENGTH_UNITS) for m in chosen], axis=1)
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
    f: File, block: Block, name: str, p: FloatArray, q: FloatArray, valid: BoolArray, fmt: str
) -> PoseStream:
    t_ns = _frames(f, block, block_table(f, block))
    f.tables.clear()  # every column is read: the table goes before the poses are masked
    p, q = np.ascontiguousarray(p), np.ascontiguousarray(q)  # the reader's own arrays: masked in place
    p[~valid] = 0.0
    q[~valid] = 0.0
    source = Source(path=str(f.path), format=fmt, name=name, declared_rate_hz=float(block.rate))
    return PoseStream(t_ns=t_ns, p=p, q=q, valid=valid, source=source)


def _resolve_markers(f: File, streams: Sequence[Stream], selection: Selection) -> list[Stream]:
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
            hint=f"name three or more of: {listing(markers)}",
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
                hint=f"the markers are: {listing(markers)}" if not found else "name it as Subject:Marker",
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
