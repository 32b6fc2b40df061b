"""Writing results: atomically, all outputs of a run together, never over an existing file without
``force``, never over or into an input, never over anything but a regular file (:class:`Outputs`).

Files (docs/formats.md; their bytes are made by :mod:`mirrorkit.io.trajectory_writers`):
- CSV: header ``t_ns,x,y,z,qw,qx,qy,qz,vx,vy,vz,wx,wy,wz``, one row per output sample.
- NPZ: arrays ``t_ns, p, q, v, w`` and ``meta`` (the parameters, as a JSON string).
- MCAP: ROS 2 ``geometry_msgs/msg/PoseStamped`` (CDR) on ``/mirrorkit/pose``.

:func:`open_trajectory` writes a trajectory piece by piece (a log streamed in chunks);
:func:`write_trajectory` writes one that is whole in memory. Both give the same bytes.
"""

from __future__ import annotations

import contextlib
import errno
import itertools
import os
import stat
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from mirrorkit.core import signals
from mirrorkit.core.errors import OutputError, UsageError
from mirrorkit.io.trajectory_writers import (
    CSV_HEADER,
    MCAP_FRAME,
    MCAP_TOPIC,
    TrajectoryLike,
    TrajectoryWriter,
    open_writer,
    pose_stamped_cdr,
)

__all__ = [
    "CSV_HEADER",
    "MCAP_FRAME",
    "MCAP_TOPIC",
    "TRAJECTORY_SUFFIXES",
    "Outputs",
    "TrajectoryLike",
    "TrajectoryWriter",
    "atomic_output",
    "check_output",
    "check_trajectory_output",
    "open_trajectory",
    "pose_stamped_cdr",
    "write_text",
    "write_trajectory",
]

TRAJECTORY_SUFFIXES = (".csv", ".npz", ".mcap")


# Link-free filesystems (FAT, some network mounts) refuse hard links with one of these.
_NO_LINKS = frozenset({errno.EPERM, errno.ENOTSUP, errno.EOPNOTSUPP, errno.EMLINK, errno.ENOSYS, errno.EXDEV})
_HINTS = {
    errno.ENOSPC: "the disk is full; free some space or write elsewhere",
    errno.EDQUOT: "the disk quota is used up; free some space or write elsewhere",
    errno.EFBIG: "the file is larger than this filesystem or the file-size limit (ulimit -f) allows",
    errno.EROFS: "the filesystem is read-only; write elsewhere",
    errno.EACCES: "no permission to write there; choose a folder you can write to",
    errno.EPERM: "no permission to write there; choose a folder you can write to",
    errno.ENAMETOOLONG: "choose a shorter name",
    errno.ENOTDIR: "a part of the path is not a folder",
    errno.ELOOP: "the path has a loop of symbolic links",
}
_names = itertools.count()


def _os_error(exc: OSError, path: Path) -> OutputError:
    """An OS error met while writing ``path``, as one line naming the cause (e.g. ENOSPC)."""
    code = errno.errorcode.get(exc.errno or 0, str(exc.errno))
    return OutputError(
        f"cannot write: {exc.strerror or exc} ({code})",
        path=path,
        hint=_HINTS.get(exc.errno or 0, "choose another place to write"),
    )


def _either(suffixes: Sequence[str]) -> str:
    """``".csv, .npz or .mcap"``."""
    return " or ".join(filter(None, (", ".join(suffixes[:-1]), suffixes[-1])))


def _kind(mode: int) -> str:
    kinds = (
        (stat.S_ISDIR, "a folder"),
        (stat.S_ISLNK, "a symbolic link"),
        (stat.S_ISFIFO, "a FIFO"),
        (stat.S_ISCHR, "a character device"),
        (stat.S_ISBLK, "a block device"),
        (stat.S_ISSOCK, "a socket"),
    )
    return next((name for test, name in kinds if test(mode)), "not a regular file")


@dataclass(frozen=True)
class _Input:
    """An input that no output may be (a file) or be inside (a folder)."""

    path: str
    key: tuple[int, int]  # (st_dev, st_ino)
    folder: bool


def _protected(inputs: Iterable[str | Path | None]) -> list[_Input]:
    """The inputs as (device, inode) keys; a file of a ROS 2 bag protects its whole bag folder."""
    out = []
    for given in inputs:
        if given is None:
            continue
        p = Path(given)
        for candidate in (p, p.parent):
            try:
                st = os.stat(candidate)
            except OSError:
                break
            folder = stat.S_ISDIR(st.st_mode)
            if candidate == p or (folder and (candidate / "metadata.yaml").is_file()):
                out.append(_Input(str(candidate), (st.st_dev, st.st_ino), folder))
            if folder:
                break
    return out


def _key(path: str | Path) -> tuple[int, int] | None:
    try:
        st = os.stat(path)
    except OSError:
        return None
    return st.st_dev, st.st_ino


def _check_not_in_bag(folder: Path, target: Path) -> None:
    """Refuse an output whose folder, links resolved, is or lies inside a ROS 2 bag folder, input or
    not: a bag whose storage is a link to the input is the input too (and no bag is for writing)."""
    real = Path(os.path.realpath(folder))
    for d in (real, *real.parents):
        try:
            with open(d / "metadata.yaml", "rb") as f:
                head = f.read(4096)
        except OSError:
            continue
        if b"rosbag2_bagfile_information" in head:
            raise OutputError(
                f"output is inside the ROS 2 bag folder {d}",
                path=target,
                hint="write outputs outside the bag folder; mirrorkit never writes into a bag",
            )


def _check_not_input(target: Path, inputs: list[_Input]) -> None:
    """Refuse an output that is an input, or lies inside an input folder or any ROS 2 bag."""
    if inputs:
        _check_inputs(target, inputs)
    _check_not_in_bag(target.parent, target)


def _check_inputs(target: Path, inputs: list[_Input]) -> None:
    by_key = {i.key: i for i in inputs}
    hit = by_key.get(_key(target) or (-1, -1))
    if hit is not None:
        raise OutputError(
            f"output is the input {'folder' if hit.folder else 'file'} {hit.path}",
            path=target,
            hint="choose another output name; mirrorkit never writes to its inputs",
        )
    folder = Path(os.path.realpath(target.parent))
    for d in (folder, *folder.parents):
        hit = by_key.get(_key(d) or (-1, -1))
        if hit is not None and hit.folder:
            raise OutputError(
                f"output is inside the input folder {hit.path}",
                path=target,
                hint="write outputs outside the bag folder; mirrorkit never writes to its inputs",
            )


def _name_max(folder: Path) -> int:
    try:
        return int(os.pathconf(folder, "PC_NAME_MAX"))
    except (OSError, ValueError):
        return 255


def _check_target(target: Path, force: bool) -> bool:
    """Refuse what cannot or may not be written; True when a regular file will be replaced.

    Raises:
        OutputError: no such folder, name too long, not a regular file, or exists without ``force``.
    """
    if target.name in {"", ".", ".."}:
        raise OutputError("not a file name", path=target, hint="name an output file")
    folder = target.parent
    try:
        folder_st = os.stat(folder)
    except (FileNotFoundError, NotADirectoryError):
        raise OutputError("output folder does not exist", path=target, hint="create it first") from None
    except OSError as exc:
        raise _os_error(exc, target) from None
    if not stat.S_ISDIR(folder_st.st_mode):
        raise OutputError("output folder is not a folder", path=target, hint="choose a folder")
    size, limit = len(os.fsencode(target.name)), _name_max(folder)
    if size > limit:
        raise OutputError(
            f"file name of {size} bytes is longer than the {limit} this filesystem allows (ENAMETOOLONG)",
            path=target,
            hint="choose a shorter name",
        )
    try:
        st = os.lstat(target)
    except FileNotFoundError:
        return False
    except OSError as exc:
        raise _os_error(exc, target) from None
    if not stat.S_ISREG(st.st_mode):
        raise OutputError(
            f"output exists and is {_kind(st.st_mode)}, not a regular file",
            path=target,
            hint="mirrorkit replaces only regular files; choose another name",
        )
    if not force:
        raise OutputError("output exists", path=target, hint="pass --force to overwrite it")
    return True


def _sibling(target: Path, tag: str) -> Path:
    """A fresh hidden name beside ``target`` that fits NAME_MAX: ``.<name>.<pid>.<n>.<tag>``."""
    tail = f".{os.getpid()}.{next(_names)}.{tag}"
    room = _name_max(target.parent) - 1 - len(tail)
    stem = os.fsencode(target.name)[: max(room, 0)].decode(errors="ignore")
    return target.with_name(f".{stem}{tail}")


def _create(path: Path) -> None:
    """Create ``path`` empty; fail if anything of that name exists."""
    os.close(os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666))


def _place_new(tmp: Path, target: Path) -> None:
    """Move ``tmp`` to ``target`` only if ``target`` does not exist, atomically (a hard link, or on
    filesystems without them an exclusive create that claims the name first)."""
    try:
        os.link(tmp, target)
    except FileExistsError:
        raise _appeared(target) from None
    except OSError as exc:
        if exc.errno not in _NO_LINKS:
            raise
        try:
            _create(target)
        except FileExistsError:
            raise _appeared(target) from None
        os.replace(tmp, target)
        return
    os.unlink(tmp)


def _appeared(target: Path) -> OutputError:
    return OutputError(
        "output exists (another program wrote it while mirrorkit ran)",
        path=target,
        hint="pass --force to overwrite it, or choose another name",
    )


def _same_file(a: Path, b: Path) -> bool:
    if Path(os.path.realpath(a.parent), a.name) == Path(os.path.realpath(b.parent), b.name):
        return True
    ka = _key(a)
    return ka is not None and ka == _key(b)


@dataclass
class _Output:
    target: Path
    option: str
    tmp: Path
    written: bool = False


class Outputs:
    """The outputs of one run: checked before the work, written to temporary files beside their
    targets, and put in place together when the block ends without an exception.

    Example::

        with Outputs(inputs=(log, config), force=force) as outs:
            outs.add(report, "--report")            # refused now if it cannot or may not be written
            outs.add(joints, "--joints-out")
            run = pipeline.verify(...)              # the work
            outs.write_text(report, report_json(...))
            outs.write(joints, lambda tmp: write_joints(tmp, ...))
        # here both files exist, or (on any exception or stop signal) neither, and no temporary file

    Rules: an output is never an input nor inside an input folder (a ROS 2 bag; a file of a bag
    protects its folder), never replaces anything but a regular file, and replaces a file only with
    ``force``; two outputs may not share a path. Without ``force`` "refuse if it exists" holds
    atomically at the moment of placing (hard link, or an exclusive create on filesystems without
    them), so two runs racing for one name cannot both win. With ``force`` each replaced file is
    kept as a hard link until every output is in place, so a failure midway restores it. Temporary
    names are ``.<name>.<pid>.<n>.tmp``, cut to fit the filesystem's NAME_MAX.

    Args:
        inputs: Every file or folder the run reads (log, config, URDF, SRDF); None entries are skipped.
        force: Replace existing regular files.

    Raises:
        OutputError: (from :meth:`add`, the writers and :meth:`commit`) exit 3, naming the path and
            the cause (``ENOSPC``, ``EROFS``, ``ENAMETOOLONG`` ...).
        UsageError: two outputs share a path (exit 2).
    """

    def __init__(self, *, inputs: Iterable[str | Path | None] = (), force: bool = False) -> None:
        self.force = force
        self._inputs = _protected(inputs)
        self._outs: list[_Output] = []
        self._made: list[Path] = []  # folders this run created, removed again if it leaves nothing
        self._closed = False

    def __enter__(self) -> Outputs:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: Any) -> None:
        if exc_type is None:
            self.commit()
        else:
            self.discard()

    def add(self, path: str | Path, option: str = "output", *, suffixes: Sequence[str] = ()) -> Path:
        """Claim an output before the work: check it and create its (empty) temporary file.

        Args:
            path: The file to write.
            option: How the user named it (``"-o"``, ``"--report"``), for messages.
            suffixes: The suffixes allowed (lower case, with the dot), or any.

        Returns:
            ``path`` as a Path.
        """
        target = Path(path)
        if suffixes and target.suffix.lower() not in suffixes:
            raise UsageError(
                f"unknown output type {target.suffix or '(none)'}",
                path=target,
                hint=f"use a {_either(suffixes)} file",
            )
        for other in self._outs:
            if _same_file(other.target, target):
                raise UsageError(
                    f"{option} and {other.option} name the same file",
                    path=target,
                    hint="give each output its own path",
                )
        _check_not_input(target, self._inputs)
        _check_target(target, self.force)
        while True:
            tmp = _sibling(target, "tmp")
            try:
                _create(tmp)
                break
            except FileExistsError:
                continue
            except OSError as exc:
                raise _os_error(exc, target) from None
        self._outs.append(_Output(target, option, tmp))
        return target

    def add_folder(self, path: str | Path, option: str) -> Path:
        """Claim a folder for outputs (``--plots``) before the work: refused if it is or lies inside
        an input, or is something else than a folder; created now if missing (its parent must
        exist) and removed again if the run leaves no output. Add its files with :meth:`add`.

        Returns:
            ``path`` as a Path.
        """
        folder = Path(path)
        _check_not_input(folder, self._inputs)
        _check_not_input(folder / ".", self._inputs)  # inside an input folder, links resolved
        if os.path.lexists(folder) and not folder.is_dir():
            raise OutputError("not a folder", path=folder, hint=f"give {option} a folder")
        if folder.is_dir():
            return folder
        if not folder.parent.is_dir():
            raise OutputError("output folder does not exist", path=folder.parent, hint="create it first")
        try:
            folder.mkdir()
        except OSError as exc:
            raise _os_error(exc, folder) from None
        self._made.append(folder)
        return folder

    @contextlib.contextmanager
    def writing(self, path: str | Path) -> Iterator[Path]:
        """The temporary file to write an added output to (replace its content wholesale); an
        ``OSError`` inside the block becomes an :class:`OutputError` naming the output, and so does
        an :class:`OutputError` of a writer that names no file."""
        out = self._output(path)
        try:
            yield out.tmp
        except OSError as exc:
            raise _os_error(exc, out.target) from None
        except OutputError as exc:
            if exc.path is not None:
                raise
            raise OutputError(exc.what, path=out.target, where=exc.place, hint=exc.hint) from None
        out.written = True

    def write(self, path: str | Path, writer: Callable[[Path], object]) -> None:
        """Call ``writer(tmp)`` to write an added output."""
        with self.writing(path) as tmp:
            writer(tmp)

    def write_text(self, path: str | Path, text: str) -> None:
        """Write an added output as UTF-8 text."""
        self.write(path, lambda tmp: tmp.write_text(text, encoding="utf-8"))

    def write_trajectory(self, path: str | Path, traj: TrajectoryLike, meta: dict[str, Any]) -> None:
        """Write an added output as CSV, NPZ or MCAP, chosen by its suffix (docs/formats.md)."""
        with self.trajectory(path, len(traj.t_ns)) as out:
            out.write(traj)
            out.finish(meta)

    @contextlib.contextmanager
    def trajectory(self, path: str | Path, samples: int) -> Iterator[TrajectoryWriter]:
        """Write an added output as a trajectory of ``samples`` samples, piece by piece: ``write``
        each piece in order, then ``finish(meta)`` inside the block."""
        suffix = _trajectory_suffix(path)
        with self.writing(path) as tmp, tmp.open("wb") as f:
            writer = _Finished(open_writer(suffix, f, samples))
            yield writer
            if not writer.finished:
                raise RuntimeError("Outputs.trajectory: the block ended without finish(meta)")

    def commit(self) -> None:
        """Put every output in place, or none: on a failure midway the ones placed are undone."""
        if self._closed:
            return
        self._closed = True
        missing = [o.option for o in self._outs if not o.written]
        if missing:
            self._remove_temps()
            raise RuntimeError(f"outputs added but never written: {', '.join(missing)}")
        placed: list[tuple[_Output, Path | None]] = []
        with signals.held():
            try:
                for out in self._outs:
                    placed.append((out, self._place(out)))
            except BaseException:
                for out, backup in reversed(placed):
                    with contextlib.suppress(OSError):
                        if backup is not None:
                            os.replace(backup, out.target)
                        else:
                            os.unlink(out.target)
                self._remove_temps()
                raise
            for _, backup in placed:
                if backup is not None:
                    with contextlib.suppress(OSError):
                        os.unlink(backup)

    def discard(self) -> None:
        """Remove every temporary file; no output appears."""
        self._closed = True
        self._remove_temps()

    def _output(self, path: str | Path) -> _Output:
        target = Path(path)
        for out in self._outs:
            if out.target == target:
                return out
        raise RuntimeError(f"{target} was not added to the outputs")

    def _place(self, out: _Output) -> Path | None:
        """Rename one temporary file into place; the hard-linked old file, if one was replaced."""
        try:
            if not self.force and os.path.lexists(out.target):
                raise _appeared(out.target)
            replace = _check_target(out.target, self.force)
            if not replace:
                _place_new(out.tmp, out.target)
                return None
            backup = _sibling(out.target, "bak")
            try:
                os.link(out.target, backup)
            except OSError as exc:
                if exc.errno not in _NO_LINKS:
                    raise
                os.replace(out.tmp, out.target)  # no hard links: this one cannot be restored
                return None
            try:
                os.replace(out.tmp, out.target)
            except OSError:
                with contextlib.suppress(OSError):
                    os.unlink(backup)
                raise
            return backup
        except OSError as exc:
            raise _os_error(exc, out.target) from None

    def _remove_temps(self) -> None:
        for out in self._outs:
            with contextlib.suppress(FileNotFoundError):
                os.unlink(out.tmp)
        for folder in reversed(self._made):
            with contextlib.suppress(OSError):  # not empty: something else was put there meanwhile
                folder.rmdir()


def check_not_input(path: str | Path, inputs: Iterable[str | Path | None]) -> None:
    """Refuse ``path`` (an output, or a folder for outputs, which need not exist yet) that is an
    input or lies inside an input folder (a ROS 2 bag), as :meth:`Outputs.add` does.

    Raises:
        OutputError: see :class:`Outputs`.
    """
    _check_not_input(Path(path), _protected(inputs))
    if os.path.isdir(path):  # (False for a name the file system cannot take)
        _check_not_in_bag(Path(path), Path(path))


def check_output(path: str | Path, *, force: bool = False, inputs: Iterable[str | Path | None] = ()) -> None:
    """Refuse an output that :meth:`Outputs.add` would refuse, without claiming it (before the work
    of a job whose outputs are claimed later).

    Raises:
        OutputError: see :class:`Outputs`.
    """
    target = Path(path)
    _check_not_input(target, _protected(inputs))
    _check_target(target, force)


@contextlib.contextmanager
def atomic_output(
    path: str | Path, *, force: bool = False, inputs: Iterable[str | Path | None] = ()
) -> Iterator[Path]:
    """One output as an :class:`Outputs` of its own: yield the temporary path to write, put it in
    place when the block succeeds.

    Raises:
        OutputError, UsageError: see :class:`Outputs`.
    """
    with Outputs(inputs=inputs, force=force) as outs, outs.writing(outs.add(path)) as tmp:
        yield tmp


def write_text(
    path: str | Path, text: str, *, force: bool = False, inputs: Iterable[str | Path | None] = ()
) -> None:
    """Write one text file atomically (see :class:`Outputs`)."""
    with Outputs(inputs=inputs, force=force) as outs:
        outs.write_text(outs.add(path), text)


def check_trajectory_output(
    path: str | Path, *, force: bool = False, inputs: Iterable[str | Path | None] = ()
) -> None:
    """:func:`check_output` for a trajectory file, which must also end in .csv, .npz or .mcap.

    Raises:
        OutputError: as :func:`check_output`, or an unknown suffix.
    """
    _trajectory_suffix(path)
    check_output(path, force=force, inputs=inputs)


def _trajectory_suffix(path: str | Path) -> str:
    suffix = Path(path).suffix.lower()
    if suffix not in TRAJECTORY_SUFFIXES:  # a usage error (exit 2), as --joints-out's
        raise UsageError(
            f"unknown output type {suffix or '(none)'}", path=path, hint="use a .csv, .npz or .mcap file"
        )
    return suffix


@contextlib.contextmanager
def open_trajectory(
    path: str | Path, samples: int, *, force: bool = False, inputs: Iterable[str | Path | None] = ()
) -> Iterator[TrajectoryWriter]:
    """Write a trajectory of ``samples`` samples as CSV, NPZ or MCAP (by the suffix of ``path``),
    piece by piece: ``write`` each piece in order, then ``finish(meta)`` inside the block. The file
    appears, atomically, when the block ends after ``finish`` (:meth:`Outputs.trajectory`).

    Raises:
        OutputError: unknown suffix, or see :class:`Outputs`.
    """
    with Outputs(inputs=inputs, force=force) as outs, outs.trajectory(outs.add(path), samples) as writer:
        yield writer


class _Finished:
    """A writer that remembers whether :meth:`finish` was called."""

    def __init__(self, writer: TrajectoryWriter) -> None:
        self._writer = writer
        self.finished = False

    def write(self, piece: TrajectoryLike) -> None:
        self._writer.write(piece)

    def finish(self, meta: dict[str, Any]) -> None:
        self._writer.finish(meta)
        self.finished = True


def write_trajectory(
    path: str | Path,
    traj: TrajectoryLike,
    meta: dict[str, Any],
    *,
    force: bool = False,
    inputs: Iterable[str | Path | None] = (),
) -> None:
    """Write ``traj`` as CSV, NPZ or MCAP, chosen by the suffix of ``path``.

    Raises:
        OutputError: unknown suffix, or as :func:`atomic_output`.
    """
    _trajectory_suffix(path)
    with open_trajectory(path, len(traj.t_ns), force=force, inputs=inputs) as out:
        out.write(traj)
        out.finish(meta)
