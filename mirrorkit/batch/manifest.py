"""A batch's manifest: one CSV row per log, with the log's own selection and settings (docs/cli.md);
or the same as TOML, one ``[[logs]]`` table per log.

The header names the columns: ``log`` (required), the SELECT options (:data:`SELECT_COLUMNS`) and
the settings a user varies between recordings (:data:`SETTING_COLUMNS`), each the long option's
name with ``_`` for ``-``. An empty cell takes the command line's value; paths (``log``,
``config``, a URDF ``robot``) are relative to the manifest's folder. Every cell is checked here,
before any log runs: a bad one is a :class:`~mirrorkit.core.errors.UsageError` (exit 2) naming the
manifest, its row (the file's line, the header being row 1) and the column.
"""

from __future__ import annotations

import csv
import math
import os
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mirrorkit.config import KEYS, check_value, load_config
from mirrorkit.core.errors import ConfigError, UsageError
from mirrorkit.robot.files import BUILTIN_ROBOTS

#: The selection columns, as :class:`mirrorkit.core.stream.Selection`'s fields.
SELECT_COLUMNS = ("topic", "frame", "parent", "subject", "markers", "time")
#: The per-log settings: ``config`` (a TOML file), the retargeting options and ``robot``.
SETTING_COLUMNS = (
    "config",
    "scale",
    "mirror",
    "up",
    "orientation",
    "rotation_scale",
    "time_scale",
    "place",
    "robot",
)
COLUMNS = ("log", *SELECT_COLUMNS, *SETTING_COLUMNS)
#: Settings that are numbers, checked against their ``[retarget]`` range (mirrorkit.config.KEYS).
_NUMBERS = ("scale", "rotation_scale", "time_scale")
#: Settings that are one of a few words, as their ``[retarget]`` key.
_CHOICES = ("up", "orientation", "place")
_TIME_SOURCES = ("header", "log")
_TRUE = ("true", "yes", "1", "on")
_FALSE = ("false", "no", "0", "off")
#: The fewest markers of a rigid-body fit (``--markers``).
MIN_MARKERS = 3


@dataclass(frozen=True)
class Entry:
    """One row of a manifest.

    Attributes:
        row: The row (the file's line; the header is row 1).
        log: The log's path (relative to the manifest's folder in the file, resolved here).
        selection: The selection fields given (:class:`mirrorkit.core.stream.Selection`'s names).
        settings: The settings given: ``config`` (a path), ``scale``, ``rotation_scale``,
            ``time_scale`` (floats), ``mirror`` (bool), ``up``, ``orientation``, ``place``
            (words), ``robot`` (a built-in name or a URDF path).
    """

    row: int
    log: str
    selection: dict[str, Any] = field(default_factory=dict)
    settings: dict[str, Any] = field(default_factory=dict)

    def options(self, columns: Sequence[str] = COLUMNS[1:]) -> tuple[str, ...]:
        """The row's cells of ``columns`` as command-line options (``--topic groundtruth --scale
        0.5``), in that order: the summary names the settings, and the advice's command lines carry
        them all."""
        out: list[str] = []
        for column in columns:
            value = self.selection.get(column, self.settings.get(column))
            if value is None:
                continue
            flag = "--" + column.replace("_", "-")
            if isinstance(value, bool):
                out += [flag] if value else ["--no-mirror"]
            elif isinstance(value, tuple):
                out += [flag, ",".join(value)]
            elif isinstance(value, float):
                out += [flag, f"{value:g}"]
            else:
                out += [flag, str(value)]
        return tuple(out)


@dataclass(frozen=True)
class Manifest:
    """A manifest read and checked: its file and its rows, in order.

    Attributes:
        toml: The TOML form (``[[logs]]`` tables, keys for columns) rather than CSV: its errors
            name ``logs N, key K`` (the Nth table) instead of ``row N, column K``.
    """

    path: Path
    entries: tuple[Entry, ...]
    toml: bool = False

    def error(self, entry: Entry | int, column: str | None, what: str, hint: str | None = None) -> UsageError:
        """The usage error of a cell: ``M.csv:row 3, column scale: <what>; <hint>``."""
        row = entry.row if isinstance(entry, Entry) else entry
        words = ("logs", "key") if self.toml else ("row", "column")
        where = f"{words[0]} {row}" + (f", {words[1]} {column}" if column else "")
        return UsageError(what, path=self.path, where=where, hint=hint)


def read_manifest(path: str | Path) -> Manifest:
    """Read and check a manifest (module docstring): CSV, or TOML when its name ends in ``.toml``
    (an array of tables ``[[logs]]``, each with the keys of :data:`COLUMNS`).

    Raises:
        UsageError: the file cannot be read or is no manifest (no ``log`` column, a column that is
            not in :data:`COLUMNS`, the same column twice), or a row is bad: its log missing or
            listed twice, a cell of the wrong type or out of range (exit 2, naming row and column).
    """
    p = Path(path)
    toml = p.suffix.lower() == ".toml"
    try:
        rows = _toml_rows(p) if toml else _csv_rows(p)
    except OSError as exc:
        raise UsageError(
            f"cannot read the manifest: {exc.strerror or exc}", path=p, hint="check --manifest"
        ) from None
    manifest = Manifest(p, (), toml)
    entries: list[Entry] = []
    seen: dict[str, int] = {}
    for row, values in rows:
        entry = _entry(manifest, row, {k: v for k, v in values.items() if v}, p.parent)
        real = os.path.realpath(entry.log)
        if real in seen:
            raise manifest.error(
                row, "log", f"{entry.log} is listed already in row {seen[real]}", "give each log one row"
            )
        seen[real] = row
        entries.append(entry)
    if not entries:
        raise UsageError("the manifest lists no log", path=p, hint="add a row per log under the header")
    return Manifest(p, tuple(entries), toml)


def _csv_rows(path: Path) -> list[tuple[int, dict[str, str]]]:
    """``(row, {column: cell})`` of each row of a CSV manifest (its line; blank lines left out),
    the header checked first (row 1)."""
    manifest = Manifest(path, ())
    try:
        with open(path, encoding="utf-8-sig", newline="") as f:
            reader = csv.reader(f)
            header = [c.strip() for c in next(reader, [])]
            rows = [(reader.line_num, cells) for cells in reader]
    except (UnicodeDecodeError, csv.Error) as exc:
        raise UsageError(
            f"not a CSV manifest ({exc})", path=path, hint="write it as UTF-8 CSV, a header row first"
        ) from None
    _check_header(manifest, header)
    out = []
    for line, cells in rows:
        if not any(c.strip() for c in cells):
            continue  # a blank line
        if len(cells) > len(header):
            raise manifest.error(line, None, f"{len(cells)} cells, the header names {len(header)} columns")
        out.append((line, {col: cells[i].strip() for i, col in enumerate(header) if i < len(cells)}))
    return out


def _toml_rows(path: Path) -> list[tuple[int, dict[str, str]]]:
    """``(n, {key: value as text})`` of each ``[[logs]]`` table of a TOML manifest (from 1); a
    list of markers becomes ``A,B,C``, a boolean ``true``/``false``."""
    manifest = Manifest(path, (), toml=True)
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except (UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise UsageError(f"not a TOML manifest ({exc})", path=path, hint="write [[logs]] tables") from None
    tables = data.get("logs")
    if set(data) != {"logs"} or not isinstance(tables, list):
        raise UsageError(
            "a TOML manifest holds an array of tables [[logs]] only",
            path=path,
            hint='write each log as a [[logs]] table with log = "PATH" and its keys',
        )
    out = []
    for n, table in enumerate(tables, start=1):
        if not isinstance(table, dict):
            raise manifest.error(n, None, "not a table")
        values = {}
        for key, value in table.items():
            if key not in COLUMNS:
                raise _unknown(manifest, n, key)
            if isinstance(value, bool):
                text = "true" if value else "false"
            elif isinstance(value, list) and key == "markers":
                text = ",".join(str(v) for v in value)
            elif isinstance(value, (str, int, float)):
                text = str(value)
            else:
                raise manifest.error(n, key, f"{value!r} is not a text, a number or true/false")
            values[key] = text.strip()
        if "log" not in values:
            raise manifest.error(n, "log", "no log named", "give the log's path, relative to the manifest")
        out.append((n, values))
    return out


def _unknown(manifest: Manifest, row: int, column: str) -> UsageError:
    word = "key" if manifest.toml else "column"
    return manifest.error(row, column, f"unknown {word} {column!r}", f"the {word}s are " + ", ".join(COLUMNS))


def _check_header(manifest: Manifest, header: list[str]) -> None:
    if len(header) == 1 and (";" in header[0] or "\t" in header[0]):
        raise manifest.error(
            1, None, f"one column {header[0]!r}", "separate the columns with commas (a CSV file, as exported)"
        )
    for i, column in enumerate(header):
        if column not in COLUMNS:
            raise _unknown(manifest, 1, column or f"{i + 1}")
        if column in header[:i]:
            raise manifest.error(1, column, "the column is named twice")
    if "log" not in header:
        raise manifest.error(1, None, "no 'log' column", "name the logs in a column 'log'")


def _under(root: Path, text: str) -> Path:
    """A path of the manifest, relative to its folder, without ``a/../`` where that names the same
    file (a link in the way keeps it as written)."""
    joined = root / text
    short = Path(os.path.normpath(joined))
    try:
        return short if os.path.samefile(short, joined) else joined
    except OSError:
        return joined


def _entry(manifest: Manifest, row: int, values: Mapping[str, str], root: Path) -> Entry:
    """One row's values, each checked and converted."""
    if "log" not in values:
        raise manifest.error(row, "log", "no log named", "give the log's path, relative to the manifest")
    log = _under(root, values["log"])
    if not log.exists():
        raise manifest.error(row, "log", f"unknown log {values['log']}: no such file or folder under {root}")
    if log.is_dir() and not (log / "metadata.yaml").is_file():
        raise manifest.error(
            row,
            "log",
            f"{values['log']} is a folder, not a ROS 2 bag",
            "give each of its logs a row of its own",
        )
    selection: dict[str, Any] = {}
    settings: dict[str, Any] = {}
    for column, text in values.items():
        if column in SELECT_COLUMNS:
            selection[column] = _select_value(manifest, row, column, text)
        elif column in SETTING_COLUMNS:
            settings[column] = _setting_value(manifest, row, column, text, root)
    return Entry(row, str(log), selection, settings)


def _select_value(manifest: Manifest, row: int, column: str, text: str) -> Any:
    if column == "markers":
        markers = tuple(m.strip() for m in text.split(",") if m.strip())
        if len(markers) < MIN_MARKERS:
            raise manifest.error(
                row,
                column,
                f"{len(markers)} markers ({text})",
                f"a rigid-body fit needs {MIN_MARKERS} or more",
            )
        return markers
    if column == "time" and text not in _TIME_SOURCES:
        raise manifest.error(row, column, f"{text!r} is not a time source", "give header or log")
    return text


def _setting_value(manifest: Manifest, row: int, column: str, text: str, root: Path) -> Any:
    if column == "config":
        path = _under(root, text)
        if not path.is_file():
            raise manifest.error(row, column, f"no such config file {text} under {root}")
        try:
            load_config(path)
        except ConfigError as exc:
            raise manifest.error(row, column, exc.one_line()) from None
        return str(path)
    if column == "robot":
        return _robot(manifest, row, text, root)
    if column == "mirror":
        if text.lower() not in _TRUE + _FALSE:
            raise manifest.error(row, column, f"{text!r} is not true or false", "give true or false")
        return text.lower() in _TRUE
    spec = KEYS["retarget"][column]
    if column in _CHOICES:
        if text not in spec.choices:
            raise manifest.error(row, column, f"{text!r} is not one of {', '.join(spec.choices)}")
        return text
    try:
        value = float(text)
    except ValueError:
        raise manifest.error(row, column, f"{text!r} is not a number") from None
    if not math.isfinite(value):
        raise manifest.error(row, column, f"{text!r} is not a finite number")
    try:
        return check_value("retarget", column, value)
    except ConfigError as exc:
        raise manifest.error(row, column, exc.what, exc.hint) from None


def _robot(manifest: Manifest, row: int, text: str, root: Path) -> str:
    """A built-in robot's name as it is, a URDF file relative to the manifest's folder."""
    if text in BUILTIN_ROBOTS:
        return text
    path = _under(root, text)
    if not path.is_file():
        raise manifest.error(
            row,
            "robot",
            f"{text!r} is neither a built-in robot ({', '.join(BUILTIN_ROBOTS)}) nor a file under {root}",
        )
    return str(path)
