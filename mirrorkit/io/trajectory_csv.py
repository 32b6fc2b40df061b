"""Reading back what ``mirrorkit upsample`` wrote: a CSV (recognised by its header) or an NPZ.

Such a file is already a 1 kHz command: ``verify-limits`` and ``render`` take it as it is, without
up-sampling again. Its timing reads right: a stretch at rest (the first samples, the settled tail)
repeats one pose and is *held*, not a gap (:mod:`mirrorkit.prepare.rate`).
"""

from __future__ import annotations

import json
import lzma
import math
import re
import zipfile
import zlib
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from mirrorkit.core.errors import InputError, Place
from mirrorkit.core.stream import T_NS_LIMIT, LogContents, PoseStream, Selection, Source, StreamInfo
from mirrorkit.io import bounds
from mirrorkit.io.csvtext import comma_separated
from mirrorkit.io.outputs import CSV_HEADER

FORMAT = "mirrorkit-csv"
FORMAT_NPZ = "mirrorkit-npz"
#: The arrays of an NPZ written by ``mirrorkit upsample``, and their widths.
NPZ_ARRAYS = {"t_ns": 1, "p": 3, "q": 4, "v": 3, "w": 3}
_INTEGER = re.compile(r"[+-]?[0-9]{1,19}", re.ASCII)


@dataclass(frozen=True)
class TrajectoryTable:
    """The columns of a mirrorkit CSV: t_ns (M,) int64 [ns], p (M,3) [m], q (M,4) wxyz, v [m/s],
    w [rad/s] (world frame)."""

    t_ns: npt.NDArray[np.int64]
    p: npt.NDArray[np.float64]
    q: npt.NDArray[np.float64]
    v: npt.NDArray[np.float64]
    w: npt.NDArray[np.float64]

    @classmethod
    def from_columns(cls, t_ns: npt.NDArray[np.int64], values: npt.NDArray[np.float64]) -> TrajectoryTable:
        """The table of the 13 float columns (M, 13) in the order of :data:`CSV_HEADER`."""
        return cls(
            t_ns=t_ns,
            p=np.ascontiguousarray(values[:, 0:3]),
            q=np.ascontiguousarray(values[:, 3:7]),
            v=np.ascontiguousarray(values[:, 7:10]),
            w=np.ascontiguousarray(values[:, 10:13]),
        )


def read_table(path: Path) -> TrajectoryTable:
    """Parse the whole file; every row must have the 14 columns of :data:`CSV_HEADER`.

    Raises:
        InputError: wrong header, a malformed row, non-finite values, or stamps not increasing.
    """
    with path.open("r", encoding="utf-8-sig", errors="replace") as f:
        lines, _ = comma_separated(f.read().splitlines(), path)
    header = lines[0].strip() if lines else ""
    if header != CSV_HEADER:
        raise InputError(
            "not a mirrorkit trajectory CSV header",
            path=path,
            where=Place(line=1),
            hint=f"expected {CSV_HEADER}",
        )
    lines = lines[1:]
    if not lines:
        raise InputError("no data rows after the header", path=path, where=Place(line=2))
    t_ns = _stamps(path, lines)
    try:
        values = np.loadtxt(lines, delimiter=",", usecols=range(1, 14), ndmin=2, dtype=np.float64)
    except ValueError as exc:
        row = _first_bad_row(lines)
        raise InputError(
            f"malformed row ({exc})".replace("\n", " "),
            path=path,
            where=Place(line=row + 2),
            hint="each row needs 14 numbers: " + CSV_HEADER,
        ) from None
    _check(path, t_ns, values, lambda row: Place(line=row + 2))
    return TrajectoryTable.from_columns(t_ns, values)


#: A command's quaternion may differ from unit norm by this much (``upsample`` writes 12 digits; a
#: hand-made command rounded to 4 digits still passes). Beyond it the row is damaged, and taking it
#: as it is would make a turn of thousands of rad/s out of one sample.
QUATERNION_NORM_TOLERANCE = 1e-3


#: The steps between a command's samples: those of ``--rate`` 100 kHz and 1 Hz [ns]. A step outside
#: them is not one mirrorkit wrote, and would make the simulation of the arm take memory or time
#: beyond bounds (a lag search of 1 s over 1 ns steps, a rollout over 100 s steps).
MIN_STEP_NS = 10_000
MAX_STEP_NS = 1_000_000_000


def _check(
    path: Path, t_ns: npt.NDArray[np.int64], values: npt.NDArray[np.float64], where: Callable[[int], Place]
) -> None:
    """Refuse non-finite values, stamps that do not increase and quaternions that are not unit;
    ``where(row)`` names a row."""
    if not np.isfinite(values).all():
        row = int(np.argmax(~np.isfinite(values).all(axis=1)))
        raise InputError("non-finite value", path=path, where=where(row), hint="re-run mirrorkit upsample")
    step = np.diff(t_ns)
    if np.any(step <= 0):
        row = int(np.argmax(step <= 0)) + 1
        raise InputError("t_ns not increasing", path=path, where=where(row), hint="re-run mirrorkit upsample")
    off_grid = (step < MIN_STEP_NS) | (step > MAX_STEP_NS)
    if np.any(off_grid):
        row = int(np.argmax(off_grid))
        raise InputError(
            f"t_ns steps by {int(step[row]):,} ns, outside the {MIN_STEP_NS:,} ns to {MAX_STEP_NS:,} ns "
            "of a command mirrorkit upsample writes (--rate 1 Hz to 100 kHz)",
            path=path,
            where=where(row + 1),
            hint="re-run mirrorkit upsample on the original log",
        )
    norm = np.linalg.norm(values[:, 3:7], axis=1)
    off = np.abs(norm - 1.0) > QUATERNION_NORM_TOLERANCE
    if np.any(off):
        row = int(np.argmax(off))
        raise InputError(
            f"the quaternion (qw, qx, qy, qz) has norm {norm[row]:.6g}, not 1: a command holds unit "
            f"quaternions, so the file is damaged",
            path=path,
            where=where(row),
            hint="re-run mirrorkit upsample on the original log",
        )


def read_npz_table(path: Path) -> tuple[TrajectoryTable, dict[str, Any]]:
    """The arrays of an NPZ written by ``mirrorkit upsample`` and its ``meta`` (parameters).

    Raises:
        InputError: not a readable NPZ, an array missing or of the wrong shape or type, non-finite
            values, or stamps not increasing.
    """
    hint = "pass an .npz written by mirrorkit upsample (arrays t_ns, p, q, v, w)"
    try:
        _check_members(path, hint)
        with np.load(path, allow_pickle=False) as z:
            missing = [name for name in NPZ_ARRAYS if name not in z.files]
            if missing:
                raise InputError(
                    f"an NPZ without the array{'s' if len(missing) > 1 else ''} {', '.join(missing)} "
                    f"(it holds: {', '.join(z.files) or 'none'})",
                    path=path,
                    hint=hint,
                )
            arrays = {name: z[name] for name in NPZ_ARRAYS}
            meta_text = str(z["meta"]) if "meta" in z.files else "{}"
    except (
        OSError,
        ValueError,
        zipfile.BadZipFile,
        zipfile.LargeZipFile,
        EOFError,
        NotImplementedError,
        zlib.error,  # a deflated member that does not inflate
        lzma.LZMAError,
    ) as exc:
        raise InputError(f"cannot read the NPZ: {exc}".replace("\n", " "), path=path, hint=hint) from None
    m = arrays["t_ns"].shape[0] if arrays["t_ns"].ndim == 1 else -1
    for name, width in NPZ_ARRAYS.items():
        a = arrays[name]
        shape_ok = a.shape == ((m,) if width == 1 else (m, width))
        kind_ok = a.dtype.kind in ("i" if name == "t_ns" else "f")
        if m < 0 or not shape_ok or not kind_ok:
            want = "(M,) int64" if width == 1 else f"(M, {width}) float64"
            raise InputError(
                f"array {name} has shape {a.shape} and type {a.dtype}, expected {want}",
                path=path,
                where=name,
                hint=hint,
            )
    if m == 0:
        raise InputError("the NPZ holds no samples", path=path, where="t_ns", hint=hint)
    t_ns = arrays["t_ns"].astype(np.int64)
    values = np.hstack([arrays[name].astype(np.float64) for name in ("p", "q", "v", "w")])
    _check(path, t_ns, values, lambda row: Place(sample=row))
    try:
        meta = bounds.loads_json(meta_text)
    except json.JSONDecodeError:
        meta = {}
    except ValueError as exc:
        raise InputError(f"its meta is not plain JSON: {exc}", path=path, where="meta", hint=hint) from None
    return TrajectoryTable.from_columns(t_ns, values), meta if isinstance(meta, dict) else {}


def _check_members(path: Path, hint: str) -> None:
    """Check what each member of the NPZ declares before anything is inflated or allocated: its
    size within :mod:`mirrorkit.io.bounds`, and for an array, that its header's shape and type
    take exactly the bytes the member holds.

    Raises:
        InputError: a member beyond the bounds, or an array header that does not fit its member.
        OSError, ValueError, zipfile.BadZipFile, EOFError, zlib.error, lzma.LZMAError: not a readable
            NPZ (the caller's message).
    """
    inflation = bounds.Inflation(path, path.stat().st_size, unit="member")
    with zipfile.ZipFile(path) as z:
        for info in z.infolist():
            where = info.filename.removesuffix(".npy")
            if info.compress_type != zipfile.ZIP_STORED:
                inflation.claim(info.filename, info.file_size, where)
            if not info.filename.endswith(".npy"):
                continue
            with z.open(info) as f:
                version = np.lib.format.read_magic(f)
                read_header = (
                    np.lib.format.read_array_header_1_0
                    if version == (1, 0)
                    else np.lib.format.read_array_header_2_0
                )
                shape, _, dtype = read_header(f)
                need = math.prod(shape) * dtype.itemsize
                held = info.file_size - f.tell()
            if not dtype.hasobject and need != held:
                raise InputError(
                    f"array {where} declares shape {shape} of {dtype} ({need:,} bytes) "
                    f"but holds {held:,} bytes",
                    path=path,
                    where=where,
                    hint=hint,
                )


def _stamps(path: Path, lines: list[str]) -> npt.NDArray[np.int64]:
    """The t_ns column: ASCII integers within ±:data:`mirrorkit.core.stream.T_NS_LIMIT`.

    Raises:
        InputError: naming the first line whose stamp is not such an integer.
    """
    out = np.empty(len(lines), dtype=np.int64)
    for i, line in enumerate(lines):
        cell = line.split(",", 1)[0].strip()
        if not _INTEGER.fullmatch(cell) or abs(value := int(cell)) >= T_NS_LIMIT:
            raise InputError(
                f"t_ns must be a whole number of nanoseconds within ±2^62, got {cell[:40]!r}",
                path=path,
                where=Place(line=i + 2),
                hint="re-run mirrorkit upsample",
            )
        out[i] = value
    return out


def _first_bad_row(lines: list[str]) -> int:
    for i, line in enumerate(lines):
        cells = line.split(",")
        try:
            if len(cells) != 14:
                return i
            int(cells[0])
            [float(c) for c in cells[1:]]
        except ValueError:
            return i
    return 0


def read(path: Path, selection: Selection) -> LogContents:
    """The trajectory of a CSV as a :class:`LogContents` (one stream, named ``trajectory``)."""
    return _contents(path, read_table(path), FORMAT, None)


def read_npz(path: Path, selection: Selection) -> LogContents:
    """The trajectory of an NPZ as a :class:`LogContents` (one stream, named ``trajectory``); the
    rate it was written at (``meta.upsample.rate_hz``) is its declared rate."""
    table, meta = read_npz_table(path)
    return _contents(path, table, FORMAT_NPZ, declared_rate(meta))


def declared_rate(meta: Any) -> float | None:
    """The rate a file written by ``mirrorkit upsample`` was written at, from its parameters
    (``meta["upsample"]["rate_hz"]``) [Hz], or None."""
    upsample = meta.get("upsample") if isinstance(meta, dict) else None
    rate = upsample.get("rate_hz") if isinstance(upsample, dict) else None
    return float(rate) if isinstance(rate, (int, float)) and not isinstance(rate, bool) else None


def _contents(path: Path, table: TrajectoryTable, fmt: str, declared_rate_hz: float | None) -> LogContents:
    info = StreamInfo("trajectory", "mirrorkit/trajectory", int(table.t_ns.size))
    source = Source(str(path), fmt, "trajectory", declared_rate_hz=declared_rate_hz)
    return LogContents(fmt, (info,), PoseStream.from_arrays(table.t_ns, table.p, table.q, source))
