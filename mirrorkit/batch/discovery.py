"""The logs of a batch: found in folders (each with its *key*, the base name of its outputs) or
listed by a manifest, and which of them ``--skip-existing`` may pass over (the log's identity and the
options' digest)."""

from __future__ import annotations

import errno
import hashlib
import json
import os
import stat
import sys
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from mirrorkit.batch.jobs import ROW_SUFFIX, Job, Row
from mirrorkit.core.errors import InputError
from mirrorkit.io import detect_format

#: The longest key [bytes, UTF-8]: with the longest name a job adds (``.summary.json``) and the
#: ``-N`` of a repeated key, every output's name stays well within NAME_MAX (255 bytes on Linux's
#: filesystems), and so does its temporary name (cut to fit, mirrorkit.io.outputs).
KEY_MAX_BYTES = 200


#: Hex digits of the SHA-256 of the whole key that end a key cut to :data:`KEY_MAX_BYTES`.
KEY_HASH_DIGITS = 10


#: Suffixes of files that look like logs by name: one that mirrorkit cannot identify in a searched
#: folder is named among the files passed over, not dropped without a word.
LOG_SUFFIXES = (".csv", ".tsv", ".bag", ".db3", ".mcap", ".npz")


#: How many of the files passed over an error line or the Markdown summary names.
PASSED_OVER_SHOWN = 20


#: A folder search looks at this many entries at most (a LOG of ``/`` would walk every file of the
#: machine, ``/proc`` included).
MAX_SEARCHED = 20_000


@dataclass(frozen=True)
class Found:
    """What the LOG arguments name.

    Attributes:
        logs: ``(log, key)`` of each log, in a stable order.
        passed_over: ``(file, why)`` of each file in a searched folder that looks like a log by name
            (:data:`LOG_SUFFIXES`) but is none (empty, of no known format, a broken link), and of
            each folder that cannot be listed.
    """

    logs: list[tuple[str, str]]
    passed_over: list[tuple[str, str]] = field(default_factory=list)


def find_logs(arguments: Sequence[str | Path], *, exclude: Path | None = None) -> Found:
    """The logs named by LOG arguments, each with its key, in a stable order.

    A file is a log as given (it fails in its job if it cannot be read). A folder with
    ``metadata.yaml`` is one ROS 2 bag. Any other folder is searched, recursively and in name order,
    for files and bag folders of a known format (by content, :func:`mirrorkit.io.detect_format`);
    hidden entries, other files and ``exclude`` (the output folder) are passed over, and those
    named like logs are listed in :attr:`Found.passed_over`. Links are followed, but each real folder
    is searched once and each real file found once (by device and inode), and a link to a folder
    that holds the one searched (a loop) is not followed.

    The key of a log is its path relative to the folder it was found in (its file name when given
    as a file), without the suffix, ``/`` replaced by ``__``; where two logs would share a key, both
    keep their suffix (``.`` → ``_``). A key longer than :data:`KEY_MAX_BYTES` is cut and ends in
    ``-`` and the first :data:`KEY_HASH_DIGITS` hex digits of the SHA-256 of the whole key. A key
    still taken gets ``-2``, ``-3``, … in order.

    Raises:
        InputError: an argument does not exist, a folder cannot be listed, or holds no log.
    """
    found: list[tuple[Path, Path]] = []  # (log, the folder it was found in or its own parent)
    passed_over: list[tuple[str, str]] = []
    excluded = _real(exclude) if exclude is not None else None
    for arg in arguments:
        p = Path(arg)
        if not p.exists():
            raise InputError("no such file or folder", path=p, hint="check the path")
        if p.is_file() or (p / "metadata.yaml").is_file():
            found.append((p, p.parent))
            continue
        skipped: list[tuple[str, str]] = []
        inside = _search(p, excluded, skipped)
        passed_over += skipped
        if not inside:
            listed = f" (passed over {_passed_over_text(skipped)})" if skipped else ""
            raise InputError(
                f"no log in this folder{listed}",
                path=p,
                hint="mirrorkit reads VICON CSV, ROS 1 and ROS 2 bags and MCAP files",
            )
        found += [(log, p) for log in inside]
    logs = list(zip((str(log) for log, _ in found), _keys(found), strict=True))
    return Found(logs, passed_over)


def _passed_over_text(passed_over: Sequence[tuple[str, str]]) -> str:
    """``a/zero.csv: file is empty, a/x.csv: not a known log format`` (and ``N more``)."""
    shown = [f"{path}: {why}" for path, why in passed_over[:PASSED_OVER_SHOWN]]
    more = len(passed_over) - len(shown)
    return ", ".join(shown) + (f" and {more} more" if more else "")


def _real(path: Path) -> str | None:
    try:
        return os.path.realpath(path)
    except (OSError, ValueError):
        return None


def _search(root: Path, exclude: str | None, passed_over: list[tuple[str, str]]) -> list[Path]:
    """The logs in ``root`` and its sub-folders, in name order, depth first (an explicit stack, so
    that no depth of folders reaches Python's recursion limit); see :func:`find_logs`."""
    logs: list[Path] = []
    seen: set[tuple[int, int]] = set()  # (device, inode) of the folders searched and logs found
    st = os.stat(root)
    seen.add((st.st_dev, st.st_ino))
    entries = _entries(root, passed_over, top=True)
    stack = [(iter(entries), os.path.realpath(root))]
    searched = 0
    while stack:
        entry = next(stack[-1][0], None)
        if entry is None:
            stack.pop()
            continue
        searched += 1
        if searched > MAX_SEARCHED:
            raise InputError(
                f"more than {MAX_SEARCHED:,} files and folders to search",
                path=root,
                hint="give the folder that holds the logs, or the logs themselves",
            )
        if entry.name.startswith(".") or (exclude is not None and _real(entry) == exclude):
            continue
        looks_like_log = entry.suffix.lower() in LOG_SUFFIXES
        try:
            st = os.stat(entry)
        except OSError as exc:
            if looks_like_log:
                broken = entry.is_symlink() and exc.errno == errno.ENOENT
                passed_over.append((str(entry), "a broken symbolic link" if broken else str(exc.strerror)))
            continue
        key = (st.st_dev, st.st_ino)
        if key in seen:
            continue  # found already, through another link
        if stat.S_ISDIR(st.st_mode):
            real = os.path.realpath(entry)
            if Path(stack[-1][1]).is_relative_to(real):
                continue  # a link to a folder that holds this one: a loop
            seen.add(key)
            if _is_file(entry / "metadata.yaml"):
                logs.append(entry)
            else:
                stack.append((iter(_entries(entry, passed_over)), real))
            continue
        if st.st_size == 0:  # an empty file, or one of /proc: never opened (some block a reader)
            if looks_like_log:
                passed_over.append((str(entry), "file is empty"))
            continue
        try:
            detect_format(entry)
        except InputError as exc:
            if looks_like_log:
                passed_over.append((str(entry), exc.what))
            continue
        seen.add(key)
        logs.append(entry)
    return logs


def _is_file(path: Path) -> bool:
    """Whether ``path`` is a file; False where it cannot be looked at (a folder of /proc)."""
    try:
        return path.is_file()
    except OSError:
        return False


def _entries(folder: Path, passed_over: list[tuple[str, str]], *, top: bool = False) -> list[Path]:
    """The entries of ``folder`` in name order; one that cannot be listed is an error at the top
    (the folder given) and is passed over, named, below it."""
    try:
        return sorted(folder.iterdir())
    except OSError as exc:
        if top:
            raise InputError(
                f"cannot list the folder: {exc.strerror}", path=folder, hint="check its permissions"
            ) from None
        passed_over.append((str(folder), f"cannot list the folder: {exc.strerror}"))
        return []


def _bounded(key: str) -> str:
    """``key``, or where longer than :data:`KEY_MAX_BYTES`, its head and a hash of the whole."""
    if len(os.fsencode(key)) <= KEY_MAX_BYTES:
        return key
    digest = hashlib.sha256(os.fsencode(key)).hexdigest()[:KEY_HASH_DIGITS]
    room = KEY_MAX_BYTES - 1 - KEY_HASH_DIGITS
    head = key[:room]
    while len(os.fsencode(head)) > room:  # a character of several bytes at the cut
        head = head[:-1]
    return f"{head}-{digest}"


def _keys(found: list[tuple[Path, Path]]) -> list[str]:
    def key(log: Path, root: Path, keep_suffix: bool) -> str:
        rel = log.relative_to(root) if log.is_relative_to(root) else Path(log.name)
        name = rel.as_posix() if keep_suffix or log.is_dir() else rel.with_suffix("").as_posix()
        return name.replace("/", "__").replace(".", "_") if keep_suffix else name.replace("/", "__")

    plain = [key(log, root, False) for log, root in found]
    counts = Counter(plain)
    pairs = zip(found, plain, strict=True)
    keys = [_bounded(key(log, root, True) if counts[k] > 1 else k) for (log, root), k in pairs]
    out: list[str] = []
    taken: set[str] = set()
    for k in keys:
        unique, n = k, 1
        while unique in taken:
            n += 1
            unique = f"{k}-{n}"
        out.append(unique)
        taken.add(unique)
    return out


def listed_logs(logs: Sequence[str], root: Path) -> Found:
    """The logs a manifest lists (each a file or a ROS 2 bag folder), in its order, with their keys
    made as :func:`find_logs` makes them: relative to ``root`` (the manifest's folder) for a log
    inside it, else the log's name."""
    base = Path(os.path.realpath(root))
    found = [(Path(os.path.realpath(log)), base) for log in logs]
    return Found(list(zip(logs, _keys(found), strict=True)))


def outputs_for(
    command: str,
    out_dir: Path,
    key: str,
    *,
    fmt: str = "csv",
    joints: bool = False,
    html: bool = False,
    figures: bool = False,
) -> dict[str, str]:
    """The files a job writes in ``out_dir`` (docs/cluster.md): ``<key>.<fmt>`` (upsample), ``<key>.rrd``
    (render), ``<key>.report.json`` and ``<key>.report.md`` (+ ``<key>.joints.csv``,
    ``<key>.report.html``, the folder ``<key>.figures``) (verify-limits), ``<key>.info.json``
    (info), and always ``<key>.summary.json``, its summary row, written last."""
    base = out_dir / key
    files = {
        "info": {"info": f"{base}.info.json"},
        "upsample": {"output": f"{base}.{fmt}"},
        "render": {"output": f"{base}.rrd"},
        "verify-limits": {"report": f"{base}.report.json", "markdown": f"{base}.report.md"},
    }[command]
    if command == "verify-limits":
        wanted = {
            "joints": (joints, ".joints.csv"),
            "html": (html, ".report.html"),
            "figures": (figures, ".figures"),
        }
        files.update({role: f"{base}{suffix}" for role, (given, suffix) in wanted.items() if given})
    return {**files, "row": f"{base}{ROW_SUFFIX}"}


def skip_done(jobs: Sequence[Job]) -> tuple[list[Job], dict[int, Row]]:
    """``--skip-existing``: the jobs still to run, and the rows of those whose outputs and summary
    row all exist (read back from ``<key>.summary.json``), by index.

    Any other log runs again and may replace what it had written (its summary row is written last,
    so a log without one did not finish; a log with an output missing is redone whole).
    """
    todo, done = [], {}
    for i, job in enumerate(jobs):
        row_file = Path(job.outputs.get("row", ""))
        if "row" in job.outputs and all(Path(p).exists() for p in job.outputs.values()):
            try:
                data = json.loads(row_file.read_text(encoding="utf-8"))
                # Made with the same options (and config values) of the same log, or it runs again.
                same_log = data.pop("log_identity", None) == log_identity(job.log)
                if data.pop("options", None) == options_digest(job) and same_log:
                    done[i] = Row.from_json(data)
                    continue
            except (OSError, ValueError, KeyError, TypeError, AttributeError):
                pass  # an unreadable row: run the log again
        todo.append(replace(job, force=True) if "row" in job.outputs else job)
    return todo, done


#: Of each file of a log, :func:`log_identity` hashes this many bytes at its start and at its end.
IDENTITY_BYTES = 1 << 20


def log_identity(log: str | Path) -> str:
    """What identifies a log's content for ``--skip-existing``: of the file (or of every file of a
    bag folder) its name, size, modification time [ns] and the SHA-256 of its first and last
    :data:`IDENTITY_BYTES`, as 16 hex digits. Reading 2 MiB of a file of any size costs ~10 ms
    (a full hash of a 1 GB bag would take 2 s; docs/cluster.md); a replaced or rewritten log
    changes its size, time or ends. A log that cannot be read gets a fresh value (it runs again)."""
    h = hashlib.sha256()
    p = Path(log)
    try:
        files = sorted(f for f in p.iterdir() if f.is_file()) if p.is_dir() else [p]
        for f in files:
            st = f.stat()
            h.update(f"{f.name}\0{st.st_size}\0{st.st_mtime_ns}\0".encode())
            with f.open("rb") as handle:
                h.update(handle.read(IDENTITY_BYTES))
                if st.st_size > IDENTITY_BYTES:
                    handle.seek(max(st.st_size - IDENTITY_BYTES, IDENTITY_BYTES))
                    h.update(handle.read(IDENTITY_BYTES))
    except OSError:
        h.update(os.urandom(16))
    return h.hexdigest()[:16]


def options_digest(job: Job) -> str:
    """What a job's results depend on besides the log: the command, the selection, every parameter
    (the config's values, not its file name), the further options and which outputs it writes,
    as 16 hex digits of SHA-256 of their exact text (floats as Python prints them, arrays in full)."""
    with np.printoptions(precision=17, floatmode="unique", threshold=sys.maxsize):
        text = repr(
            (job.command, job.selection, job.params, sorted(job.options.items()), sorted(job.outputs))
        )
    return hashlib.sha256(text.encode()).hexdigest()[:16]
