"""Many logs at once: one log → one job → its own outputs and one summary row (docs/cluster.md).

- :func:`find_logs` turns the LOG arguments (files and folders) into logs, each with a *key*, the
  predictable base name of its outputs in ``--out-dir``.
- :func:`run_job` runs one job in whatever process it lands in (it is a plain, picklable function
  of a picklable :class:`Job`) and always returns a :class:`Row`: a log that cannot be read gives a
  row with its error line, never an exception, so one bad log neither stops nor hides the others.
- :func:`run_batch` runs the jobs here, in worker processes (``--jobs``) that each load the robot
  model and the compiled kernels once, or on a Dask distributed cluster (``--scheduler``); the rows
  come back in the order of the logs, whatever order the jobs finish in.
- :func:`write_summary` writes ``summary.csv``, ``summary.md``, ``summary.json`` and
  ``summary.html``, and for verify-limits ``summary.svg``: the worst margin per check, one row per
  log, failing logs first (:func:`mirrorkit.plots.summary_figure`).

The exit code of a batch is the worst of its rows (:func:`exit_code`).
"""

from __future__ import annotations

import contextlib
import csv
import errno
import hashlib
import io
import json
import math
import os
import shlex
import stat
import struct
import time
from collections import Counter
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

from mirrorkit.errors import ConfigError, InputError, MirrorkitError, OutputError
from mirrorkit.stream import Selection

COMMANDS = ("info", "upsample", "verify-limits", "render")
#: The summary's columns, in order (``seconds`` is the only one that changes between runs).
COLUMNS = (
    "log",
    "key",
    "verdict",
    "part",
    "exit_code",
    "stream",
    "selection",
    "settings",
    "failing_checks",
    "worst_margins",
    "duration_s",
    "rate_hz",
    "seconds",
    "error",
)
SUMMARY_FILES = ("summary.csv", "summary.md", "summary.json", "summary.html", "summary.svg")
#: The figure of a verify-limits batch, beside the summaries (linked from summary.md, inline in
#: summary.html), and its caption.
SUMMARY_FIGURE = "summary.svg"
FIGURE_CAPTION = "Worst margin per check, one row per log, failing logs first"
ROW_SUFFIX = ".summary.json"
EXIT_INTERNAL = 4
#: How long to wait for a Dask scheduler to answer [s].
SCHEDULER_TIMEOUT_S = 10.0


@dataclass(frozen=True)
class Job:
    """One log to process.

    Attributes:
        command: One of :data:`COMMANDS`.
        log: The log file or ROS 2 bag folder.
        key: The base name of its outputs.
        selection: Which stream.
        params: :class:`mirrorkit.upsampling.UpsampleParams` (upsample), a
            :class:`mirrorkit.config.VerifyConfig` (verify-limits, render) or None (info).
        outputs: Output role → file: ``output`` (upsample, render), ``report``, ``markdown``,
            ``joints`` (verify-limits), ``info`` (info), ``row`` (the summary row of this log).
        force: Overwrite existing outputs.
        options: Further command options: ``rate_3d_hz`` (render); ``advice`` (verify-limits: search
            settings that pass when the log fails) and ``argv``, the log's own command line, which
            the advice's suggestions extend.
        settings: The log's own settings from a manifest, as options (``--scale 0.5``), for its row.
    """

    command: str
    log: str
    key: str
    selection: Selection
    params: Any
    outputs: dict[str, str] = field(default_factory=dict)
    force: bool = False
    options: dict[str, Any] = field(default_factory=dict)
    settings: tuple[str, ...] = ()


@dataclass(frozen=True)
class Row:
    """A log's line in the summary.

    Attributes:
        log: The log, as found.
        key: Its outputs' base name.
        verdict: ``passed`` / ``failed`` (checks), ``ok`` (info, upsample), ``error``.
        exit_code: The log's exit code: 0 ok, 1 a check failed, 3 bad input, 4 a bug.
        stream: The stream read (``groundtruth``, ``Hand:Hand``), if the log was read.
        selection: The options that selected it, those of the log's format (``--topic
            groundtruth``); empty: automatic, the log's only stream.
        settings: The log's own settings (a manifest's cells, ``--scale 0.5``), empty for none.
        failing_checks: Ids of the failing checks.
        worst_margins: The checks (or limits) closest to or furthest beyond their limits, in words.
        duration_s: The log's duration [s], if it was read.
        rate_hz: Its estimated rate [Hz], if known.
        seconds: How long the job took [s] (the one column that changes between runs).
        error: The error line (``<file>[:<where>]: <what>; <hint>``), if any.
        part: The part of the log the verdict is on, when not all of it (``on the first 0.5 s
            of 5.8 s``, ``max_duration_s``), else empty.
    """

    log: str
    key: str
    verdict: str
    exit_code: int
    stream: str = ""
    selection: str = ""
    settings: str = ""
    failing_checks: tuple[str, ...] = ()
    worst_margins: tuple[str, ...] = ()
    duration_s: float | None = None
    rate_hz: float | None = None
    seconds: float = 0.0
    error: str = ""
    part: str = ""

    def to_json(self) -> dict[str, Any]:
        out = asdict(self)
        out["failing_checks"] = list(self.failing_checks)
        out["worst_margins"] = list(self.worst_margins)
        return out

    @classmethod
    def from_json(cls, data: dict[str, Any]) -> Row:
        return cls(
            **{
                **data,
                "failing_checks": tuple(data["failing_checks"]),
                "worst_margins": tuple(data["worst_margins"]),
            }
        )


# ---------------------------------------------------------------------------------------------
# Finding the logs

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
    from mirrorkit.io import detect_format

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


# ---------------------------------------------------------------------------------------------
# One job


def run_job(job: Job) -> Row:
    """Run one log and write its outputs; a deliberate error becomes the row's error line. Of the
    selection, each log gets the fields its format reads (:func:`mirrorkit.io.selection_for`).

    Runs anywhere: here, in a worker process, or on a Dask worker (it needs only the paths).
    """
    from mirrorkit._memory import map_large_blocks

    map_large_blocks()  # in whatever process the job lands (docs/performance.md)
    from mirrorkit.io import selection_for

    began = time.perf_counter()
    digest, identity = options_digest(job), log_identity(job.log)
    used = job.selection
    try:
        for role, path in job.outputs.items():
            if role not in ("row", "figures"):
                _check_output(path, job)
        # --subject picks in the VICON and OptiTrack files, --topic/--frame in the bags and MCAP.
        used = selection_for(job.log, job.selection)
        row = _RUNNERS[job.command](replace(job, selection=used))
    except MirrorkitError as exc:
        row = Row(job.log, job.key, "error", exc.exit_code, error=exc.one_line())
    except OSError as exc:
        row = Row(job.log, job.key, "error", 3, error=f"{exc.filename or job.log}: {exc.strerror or exc}")
    row = replace(
        row,
        selection=shlex.join(selection_options(used)),
        settings=shlex.join(job.settings),
        seconds=round(time.perf_counter() - began, 3),
    )
    if "row" in job.outputs and row.exit_code in (0, 1):
        from mirrorkit.io.outputs import write_text

        # --skip-existing reuses it for these options and this content of the log only
        saved = {**row.to_json(), "options": digest, "log_identity": identity}
        try:
            write_text(job.outputs["row"], json.dumps(saved, sort_keys=True) + "\n", force=True)
        except MirrorkitError as exc:  # a full disk, say: this log's error, not the batch's end
            row = replace(row, verdict="error", exit_code=exc.exit_code, error=exc.one_line())
    return row


def selection_options(selection: Selection) -> tuple[str, ...]:
    """The SELECT options of ``selection`` as typed (``--topic groundtruth``, ``--time log``);
    none for the automatic selection."""
    out: list[str] = []
    for name in ("topic", "frame", "parent", "subject"):
        value = getattr(selection, name)
        if value is not None:
            out += [f"--{name}", value]
    if selection.markers:
        out += ["--markers", ",".join(selection.markers)]
    if selection.time != "header":
        out += ["--time", selection.time]
    return tuple(out)


def _check_output(path: str, job: Job) -> None:
    from mirrorkit.io.outputs import check_output

    check_output(path, force=job.force, inputs=(job.log,))


def _info(job: Job) -> Row:
    from mirrorkit import pipeline
    from mirrorkit.io.outputs import write_text

    inspection = pipeline.inspect(job.log, job.selection, outliers=True)
    info = inspection.to_json()
    if "info" in job.outputs:
        write_text(job.outputs["info"], json.dumps(info, indent=2, sort_keys=True) + "\n", force=job.force)
    return Row(
        job.log,
        job.key,
        "ok",
        0,
        stream=info["selected"],
        duration_s=info["duration_s"],
        rate_hz=info["rate_hz"],
    )


def _upsample(job: Job) -> Row:
    from mirrorkit import pipeline

    run = pipeline.upsample_to_file(
        job.log, job.selection, job.params, job.outputs["output"], force=job.force
    )
    info = run.inspection.to_json()
    st, par = run.result.stats, job.params
    w_max, v_max = par.omega_max_rad_s, par.v_max_m_s
    worst = (
        _limit_text("max |w|", st.max_omega_rad_s, w_max, "rad/s"),
        _limit_text("max |v|", st.max_v_m_s, v_max, "m/s"),
    )
    return Row(
        job.log,
        job.key,
        "ok",
        0,
        stream=info["selected"],
        worst_margins=worst,
        duration_s=info["duration_s"],
        rate_hz=info["rate_hz"],
    )


#: The outputs of one verify-limits run, by role, and the option each is named after in an error.
VERIFY_OUTPUTS = {
    "report": "--report",
    "markdown": "--markdown",
    "html": "--html",
    "joints": "--joints-out",
    "foxglove": "--foxglove",
    "figures": "--plots",
}


def verify_to_files(
    log: str | Path,
    selection: Selection,
    config: Any,
    outputs: Mapping[str, str | Path | None],
    *,
    advice_argv: Sequence[str] | None = None,
    force: bool = False,
    inputs: Iterable[str | Path | None] = (),
    options: Mapping[str, str] = VERIFY_OUTPUTS,
    progress: Any = None,
) -> tuple[dict[str, Any], bool]:
    """verify-limits of one log and its outputs (``mirrorkit verify-limits`` and a batch's job):
    the report (``report`` JSON, ``markdown``, ``html``), the figures (``figures``, a folder) and
    the joint motion (``joints``), all placed together at the end or none.

    Without figures the run streams (:func:`mirrorkit.pipeline.verify_streamed`: memory bounded
    whatever the log's length, the joint motion written as it comes); the figures draw the whole
    run's arrays (:func:`mirrorkit.pipeline.verify`, the log's 1 kHz arrays in memory).

    Args:
        outputs: Role (:data:`VERIFY_OUTPUTS`) → path, None or absent for none.
        advice_argv: On failure, search settings that pass (:func:`mirrorkit.advice.advise`),
            extending this command line; None: no advice.
        inputs: The files the run reads (no output may be one of them).
        options: The option that names each role, for errors.
        progress: Told ``(stage, fraction)``.

    Returns:
        The report and whether every check passed.

    Raises:
        MirrorkitError: as the pipeline and :class:`mirrorkit.io.outputs.Outputs`.
    """
    from mirrorkit import pipeline, plots
    from mirrorkit.io.outputs import Outputs
    from mirrorkit.report import build_report, report_html, report_json, report_markdown

    out = {role: Path(path) for role, path in outputs.items() if path is not None}
    figures_dir, markdown, html = out.get("figures"), out.get("markdown"), out.get("html")
    drawn = figures_dir is not None or html is not None
    with Outputs(inputs=(log, *inputs), force=force) as outs:
        for role, path in out.items():
            if role != "figures":
                outs.add(path, options[role])
        if figures_dir is not None:
            # Every figure is claimed before the work, as every other output.
            outs.add_folder(figures_dir, options["figures"])
            for name, _ in plots.FIGURES:
                outs.add(figures_dir / name, options["figures"])
        if drawn:
            run: Any = pipeline.verify(log, selection, config, progress=progress)
        else:
            with contextlib.ExitStack() as stack:
                joints = None
                if "joints" in out:
                    from mirrorkit.io.joints_out import open_joints

                    names = pipeline.load_arm(config).joint_names
                    joints = stack.enter_context(open_joints(out["joints"], names, outputs=outs))
                foxglove = None
                if "foxglove" in out:
                    from mirrorkit.io.foxglove import open_foxglove

                    foxglove = stack.enter_context(open_foxglove(out["foxglove"], outs))
                run = pipeline.verify_streamed(
                    log, selection, config, joints_out=joints, recording=foxglove, progress=progress
                )
        advice = None
        if not run.passed and advice_argv is not None:
            from mirrorkit.advice import advise

            if not run.inspection.poses:  # the streamed run let them go
                run = pipeline.with_poses(run, log, selection)
            advice = advise(run, config, advice_argv, progress=progress)
        report = build_report(run, advice)
        figures = plots.verify_figures(run, report) if drawn else []
        if "report" in out:
            outs.write_text(out["report"], report_json(report))
        links: list[tuple[str, str]] = []
        if figures_dir is not None:
            where = markdown.parent if markdown is not None else Path()
            for name, caption, svg in figures:
                outs.write_text(figures_dir / name, svg)
                links.append((caption, Path(os.path.relpath(figures_dir / name, where)).as_posix()))
        if markdown is not None:
            outs.write_text(markdown, report_markdown(report, links))
        if html is not None:
            outs.write_text(html, report_html(report, figures))
        if "joints" in out and drawn:
            from mirrorkit.io.joints_out import open_joints

            with open_joints(out["joints"], run.robot.joint_names, outputs=outs) as sink:
                sink.write(run.joints.t_ns, run.joints.q, run.joints.dq, run.tau)
        if "foxglove" in out and drawn:
            from mirrorkit.io.foxglove import open_foxglove

            with open_foxglove(out["foxglove"], outs) as foxglove:
                foxglove.open(run.robot, run.targets)
                foxglove.add(run.trajectory, run.joints, run.tau)
    return report, bool(run.passed)


#: The options that name a batch job's outputs, in its errors.
_BATCH_OUTPUTS = {**VERIFY_OUTPUTS, "joints": "--joints"}


def _verify(job: Job) -> Row:
    """verify-limits of one log (:func:`verify_to_files`), with the advice unless ``--no-advice``;
    every output of the log placed together at the end."""
    outputs = {role: path for role, path in job.outputs.items() if role in VERIFY_OUTPUTS}
    argv = job.options.get("argv") if job.options.get("advice") else None
    report, _ = verify_to_files(
        job.log, job.selection, job.params, outputs, advice_argv=argv, force=job.force, options=_BATCH_OUTPUTS
    )
    return row_from_report(job.log, job.key, report)


def _render(job: Job) -> Row:
    from mirrorkit import pipeline
    from mirrorkit.io.outputs import atomic_output
    from mirrorkit.recording import check_rate_3d
    from mirrorkit.report import build_report

    rate = check_rate_3d(job.options.get("rate_3d_hz"))
    with atomic_output(job.outputs["output"], force=job.force, inputs=(job.log,)) as tmp:
        run, _ = pipeline.render_streamed(job.log, job.selection, job.params, tmp, rate_3d_hz=rate)
    return row_from_report(job.log, job.key, build_report(run))


_RUNNERS: dict[str, Callable[[Job], Row]] = {
    "info": _info,
    "upsample": _upsample,
    "verify-limits": _verify,
    "render": _render,
}

#: How many of the checks closest to (or beyond) their limits a row names.
WORST_SHOWN = 3


def row_from_report(log: str, key: str, report: dict[str, Any]) -> Row:
    """A verify-limits row from its report: verdict, failing checks, the checks nearest their limits
    (not those the joint motion holds by construction: at their limit they are not near failing)."""
    checks = [
        c
        for c in report["checks"]
        if c["value"] is not None and c["limit"] is not None and not c.get("held_by_motion")
    ]
    checks.sort(key=lambda c: -_closeness(c))
    passed = bool(report["passed"])
    return Row(
        log,
        key,
        "passed" if passed else "failed",
        0 if passed else 1,
        stream=report["input"]["stream"],
        failing_checks=tuple(c["id"] for c in report["checks"] if not c["passed"]),
        worst_margins=tuple(_margin_text(c) for c in checks[:WORST_SHOWN]),
        duration_s=report["input"]["duration_s"],
        rate_hz=report["rate"]["rate_hz"],
        part=(report.get("part") or {}).get("text", ""),
    )


def _closeness(check: dict[str, Any]) -> float:
    """How close a check's worst sample is to its limit: 1 at the limit, above 1 beyond it."""
    value, limit = float(check["value"]), float(check["limit"])
    if check["kind"] == "min":  # a distance that must stay at least the limit
        return limit / value if value > 0 else float("inf")
    return value / limit if limit > 0 else float("inf")


def _margin_text(check: dict[str, Any]) -> str:
    """A check's worst margin in the report's words (:func:`mirrorkit.report.margin_text`: the
    share of the limit left, how many times the limit beyond it, or how far above or below a
    minimum), with its limit and joint: ``joint_velocity margin 3.0 % (limit 2.61 rad/s,
    panda_joint4)``, ``torque_rate 4.75× the limit 1000 N·m/s (panda_joint2)``."""
    from mirrorkit.report import margin_text

    joint = f", {check['joint']}" if check.get("joint") else ""
    unit = f" {check['unit'].split()[0].replace('*', '·')}" if check["unit"] else ""  # N·m, as the report
    limit = f"{check['limit']:.4g}{unit}"
    if not math.isfinite(float(check["value"])):
        return f"{check['id']} at an exact singularity (rank lost){joint}"
    margin = margin_text(check)
    if margin == "0.0 %":  # within a twentieth of a percent of the limit
        return f"{check['id']} at the limit {limit}" + (f" ({joint[2:]})" if joint else "")
    if check["kind"] == "min" or margin.endswith("the limit"):  # below a minimum, beyond a limit
        return f"{check['id']} {margin} {limit}" + (f" ({joint[2:]})" if joint else "")
    return f"{check['id']} margin {margin} (limit {limit}{joint})"


def _limit_text(name: str, value: float, limit: float, unit: str) -> str:
    """An up-sampler's peak against its limit, as :func:`_margin_text` says it."""
    return _margin_text({"id": name, "value": value, "limit": limit, "unit": unit, "kind": "max"})


# ---------------------------------------------------------------------------------------------
# Many jobs


def default_jobs() -> int:
    """The number of cores this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        return max(1, os.cpu_count() or 1)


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
    import hashlib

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
    import hashlib
    import sys

    import numpy as np

    with np.printoptions(precision=17, floatmode="unique", threshold=sys.maxsize):
        text = repr(
            (job.command, job.selection, job.params, sorted(job.options.items()), sorted(job.outputs))
        )
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def run_batch(
    jobs: Sequence[Job],
    *,
    workers: int = 1,
    scheduler: str | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> list[Row]:
    """Run every job and return their rows in the order of ``jobs``.

    Args:
        workers: Worker processes (1: in this process, one log after the other).
        scheduler: A Dask scheduler's address (``tcp://HOST:PORT``): run the jobs there instead.
        progress: Told ``(logs done, logs in all)`` after each log.

    Raises:
        ConfigError: the Dask scheduler cannot be reached, or dask.distributed is not installed.
    """
    total = len(jobs)
    rows: list[Row | None] = [None] * total
    tell = progress or (lambda done, total: None)
    tell(0, total)

    def finished(i: int, row: Row) -> None:
        rows[i] = row
        tell(sum(r is not None for r in rows), total)

    if scheduler:
        _run_dask(jobs, scheduler, finished)
    elif workers <= 1 or total <= 1:
        for i, job in enumerate(jobs):
            finished(i, run_job(job))
    else:
        _run_pool(jobs, min(workers, total), finished)
    return [r for r in rows if r is not None]


def _bug_row(job: Job, exc: BaseException) -> Row:
    return Row(
        job.log,
        job.key,
        "error",
        EXIT_INTERNAL,
        error=f"{job.log}: internal error: {type(exc).__name__}: {exc}; this is a bug in mirrorkit, "
        "run the log alone with --debug for the traceback and report it",
    )


def _init_worker() -> None:
    """Load, once per worker process, what every job needs: the robot model's libraries and the
    compiled kernels (the up-sampler's built ahead of time, or from numba's cache). Stop signals:
    a terminal's Ctrl-C reaches the whole process group, but only the batch decides (it stops its
    workers with SIGTERM); SIGTERM and SIGHUP stop the job as they stop a single command, its
    temporary files removed (:func:`_worker_job`)."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    # Blocked since its spawn (_spawned_deaf_to_ctrl_c): a Ctrl-C meanwhile is dropped now.
    signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})
    for signum in (signal.SIGTERM, signal.SIGHUP):
        signal.signal(signum, _worker_signal)
    import mirrorkit.io.csv_format
    import mirrorkit.robot  # noqa: F401
    from mirrorkit.upsampling import _kernel

    _kernel()


_in_job = False  # in a worker process: a job is running
_stopping = False  # … and a stop signal came


def _worker_signal(signum: int, frame: object) -> None:
    """A worker's SIGTERM and SIGHUP: within a job, as in a single command (raise Interrupted, or
    wait for the end of a commit), once: a second signal (a hang-up reaches the whole process group,
    then the batch's SIGTERM follows) must not cut the clean-up short; between jobs, exit at once."""
    global _stopping
    from mirrorkit.signals import _on_signal

    if not _in_job:
        os._exit(128 + signum)
    if not _stopping:
        _stopping = True
        _on_signal(signum, frame)


def _worker_job(job: Job) -> Row:
    """:func:`run_job` in a worker process: a stop signal ends the job (every ``finally`` on the
    way out runs, so no temporary output is left) and then the worker, quietly."""
    from mirrorkit.errors import Interrupted

    global _in_job
    _in_job = True
    try:
        return run_job(job)
    except Interrupted as exc:
        os._exit(128 + exc.signum)
    finally:
        _in_job = False


#: A batch gives its workers this long [s] to stop (and remove their temporary files) after a stop
#: signal before it kills them.
STOP_TIMEOUT_S = 10.0


def _run_pool(jobs: Sequence[Job], workers: int, finished: Callable[[int, Row], None]) -> None:
    """The jobs in worker processes. A worker that dies (killed, out of memory) breaks the pool:
    the logs it took down are run again, each alone in a fresh worker, and a log whose worker
    dies again gets an error row; the other logs go on. A stop signal stops the workers first."""
    lost = _pool_round(jobs, list(range(len(jobs))), workers, finished)
    for i in lost:
        _remove_orphans(jobs[i])
        again = _pool_round(jobs, [i], 1, finished)
        if again:
            _remove_orphans(jobs[i])
            finished(i, _lost_row(jobs[i]))


def _remove_orphans(job: Job) -> None:
    """Remove the temporary files that a killed worker left beside the job's outputs: the hidden
    ``.<name>.<pid>.<n>.<tag>`` of :class:`mirrorkit.io.outputs.Outputs`, where no process ``pid``
    lives any more (a file of a live process, another batch's, is left alone)."""
    import glob

    from mirrorkit.plots import FIGURES

    figures = job.outputs.get("figures")
    inside = [str(Path(figures) / name) for name, _ in FIGURES] if figures else []
    for output in [*job.outputs.values(), *inside]:
        target = Path(output)
        with contextlib.suppress(OSError):
            for leftover in target.parent.glob(f".{glob.escape(target.name)}.*"):
                pid = leftover.name[len(target.name) + 2 :].split(".")[0]
                if pid.isdigit() and not _alive(int(pid)):
                    leftover.unlink(missing_ok=True)


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OSError:  # another user's process
        return True
    return True


def _pool_round(
    jobs: Sequence[Job], todo: list[int], workers: int, finished: Callable[[int, Row], None]
) -> list[int]:
    """Run ``jobs[i]`` for i in ``todo``; the indices whose worker died (their rows not given)."""
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor, as_completed
    from concurrent.futures.process import BrokenProcessPool

    # Fresh worker processes (spawn), like Dask's: nothing of this process is inherited.
    context = multiprocessing.get_context("spawn")
    _resource_tracker_ignoring_hangups()
    pool = ProcessPoolExecutor(workers, mp_context=context, initializer=_init_worker)
    broken: list[int] = []
    try:
        futures = {}
        with _spawned_deaf_to_ctrl_c():
            for i in todo:
                try:
                    futures[pool.submit(_worker_job, jobs[i])] = i
                except BrokenProcessPool:  # a worker died already
                    broken.append(i)
        for future in as_completed(futures):
            i = futures[future]
            try:
                row = future.result()
            except BrokenProcessPool:
                broken.append(i)
                continue
            except Exception as exc:  # noqa: BLE001 - a bug in one log: its row says so
                row = _bug_row(jobs[i], exc)
            finished(i, row)
    except BaseException:  # a stop signal (Interrupted), or anything else: stop the workers first
        _stop(pool)
        raise
    pool.shutdown(wait=True)
    return sorted(broken)


@contextlib.contextmanager
def _spawned_deaf_to_ctrl_c() -> Iterator[None]:
    """SIGINT blocked while the pool spawns its workers (they start on submit): a worker inherits
    the mask, so a Ctrl-C to the process group before its initializer ignores SIGINT waits, and is
    then dropped, instead of a KeyboardInterrupt traceback from its start-up. The batch's own stop
    signals are held meanwhile (another thread may take the signal for the process), and raised
    when the block ends: a worker half spawned would otherwise wait for its start-up data and
    print an EOFError traceback."""
    import signal

    from mirrorkit.signals import held

    blocked = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        with held():
            yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, blocked)


def _stop(pool: Any) -> None:
    """Cancel what has not started and stop the workers: SIGTERM (each job removes its temporary
    files and its worker exits), then, after :data:`STOP_TIMEOUT_S`, SIGKILL. A second signal does
    not cut this short (it is raised once the workers are gone)."""
    from mirrorkit.signals import held

    with held():
        processes = list((getattr(pool, "_processes", None) or {}).values())
        pool.shutdown(wait=False, cancel_futures=True)
        for process in processes:
            if process.is_alive():
                process.terminate()
        deadline = time.monotonic() + STOP_TIMEOUT_S
        for process in processes:
            process.join(max(0.0, deadline - time.monotonic()))
        for process in processes:
            if process.is_alive():
                process.kill()
                process.join()


def _resource_tracker_ignoring_hangups() -> None:
    """Start multiprocessing's resource tracker (one process for the whole batch) with SIGHUP
    ignored: it ignores SIGINT and SIGTERM itself, but a hang-up of the terminal would kill it, and
    the batch would then print its tracebacks on the way out."""
    import signal
    from multiprocessing import resource_tracker

    if not hasattr(signal, "SIGHUP"):
        return
    previous = signal.signal(signal.SIGHUP, signal.SIG_IGN)
    try:
        resource_tracker.ensure_running()
    finally:
        signal.signal(signal.SIGHUP, previous)


def _lost_row(job: Job) -> Row:
    return Row(
        job.log,
        job.key,
        "error",
        EXIT_INTERNAL,
        error=f"{job.log}: the worker process running this log died twice (killed, or out of memory?); "
        "run the log alone to see why",
    )


def _run_dask(jobs: Sequence[Job], address: str, finished: Callable[[int, Row], None]) -> None:
    """The jobs on a Dask cluster, one task a log. A stop signal stops them as the local pool does
    (:func:`_stop_dask`); a log whose workers all died gets an error row, and what they left is
    removed (on the cluster: :func:`_dask_job` removes it before each attempt)."""
    try:
        from distributed import Client, as_completed
    except ImportError:
        raise ConfigError(
            "--scheduler needs dask.distributed, which is not installed",
            hint="pip install 'mirrorkit[cluster]' (docs/cluster.md)",
        ) from None
    check_scheduler(address, SCHEDULER_TIMEOUT_S)
    try:
        client = Client(address, timeout=SCHEDULER_TIMEOUT_S)
    except (OSError, TimeoutError) as exc:
        raise _unreachable(address, str(exc)) from None
    with client:
        # One log = one task, named after the log's key; the stop event is this batch's own.
        stop = f"mirrorkit-stop-{os.getpid()}-{time.time_ns()}"
        keys = [f"mirrorkit-{job.command}-{i}-{job.key}" for i, job in enumerate(jobs)]
        futures = client.map(_dask_job, list(jobs), stop=stop, key=keys, pure=False)
        index = {future.key: i for i, future in enumerate(futures)}
        try:
            for future in as_completed(futures):
                i = index[future.key]
                try:
                    row = future.result()
                except Exception as exc:  # noqa: BLE001 - a bug or lost workers in one log: its row says so
                    _remove_orphans_on_cluster(client, jobs[i])
                    row = _bug_row(jobs[i], exc)
                finished(i, row if row is not None else _lost_row(jobs[i]))
        except BaseException:  # a stop signal (Interrupted), or anything else: stop the tasks first
            _stop_dask(client, futures, stop)
            raise


def _remove_orphans_on_cluster(client: Any, job: Job) -> None:
    """:func:`_remove_orphans` where the job ran (the processes of its temporary files are the
    workers', on their machines), once every attempt of the log failed."""
    from distributed import KilledWorker

    with contextlib.suppress(TimeoutError, OSError, KilledWorker):
        client.submit(_remove_orphans, job, pure=False).result(timeout=STOP_TIMEOUT_S)


def _unreachable(address: str, why: str) -> ConfigError:
    return ConfigError(
        f"cannot reach the Dask scheduler at {address}: {why}",
        where="--scheduler",
        hint="start it (docs/cluster.md) or check --scheduler / MIRRORKIT_SCHEDULER",
    )


#: The most bytes a Dask scheduler's first message (its handshake, about 100) may have.
_HANDSHAKE_MAX_BYTES = 1 << 16


def check_scheduler(address: str, timeout_s: float = 10.0) -> None:
    """Refuse, within ``timeout_s`` [s], a ``tcp://`` address where no Dask scheduler answers:
    nothing listens, the peer accepts and stays silent, or what it sends first is not a Dask
    handshake (an HTTP server, garbage, a length of 10¹⁸ bytes, which Dask's client would try to
    allocate). A Dask server sends its handshake first: a frame of an 8-byte little-endian length,
    then the msgpack'd settings (``compression``, ``python``, ``pickle-protocol``). Other
    transports (``tls://``, ``ws://``, ``ucx://``) are left to Dask's client and its timeout.

    Raises:
        ConfigError: naming the address and what answered (exit 3).
    """
    import socket

    scheme, _, rest = address.rpartition("://")
    if scheme not in ("", "tcp"):
        return
    host, _, port = rest.rpartition(":")
    host = host.strip("[]")
    deadline = time.monotonic() + timeout_s

    def read(sock: socket.socket, n: int) -> bytes:
        data = b""
        while len(data) < n:
            sock.settimeout(max(deadline - time.monotonic(), 0.001))
            piece = sock.recv(n - len(data))
            if not piece:
                raise _unreachable(
                    address,
                    "what answers is not a Dask scheduler (it closed the connection, no Dask handshake)",
                )
            data += piece
        return data

    try:
        with socket.create_connection((host, int(port)), timeout=timeout_s) as sock:
            (length,) = struct.unpack("<Q", read(sock, 8))
            if not 0 < length <= _HANDSHAKE_MAX_BYTES:
                raise _unreachable(
                    address, f"what answers is not a Dask scheduler (a first frame of {length} bytes)"
                )
            if b"pickle-protocol" not in read(sock, length):
                raise _unreachable(address, "what answers is not a Dask scheduler (no Dask handshake)")
    except TimeoutError:
        raise _unreachable(address, f"no answer in {timeout_s:g} s") from None
    except OSError as exc:
        raise _unreachable(address, exc.strerror or str(exc)) from None


class _BatchStopped(BaseException):
    """Raised in a Dask task's thread when its batch stops (:func:`_dask_job`): like a stop signal
    in a single command, every ``finally`` on the way out runs, so no temporary output is left."""


def _dask_job(job: Job, stop: str) -> Row | None:
    """:func:`run_job` on a Dask worker, stopped when the batch sets the Dask event ``stop``
    (None then, or when it was set before the log began). First, what a killed worker left of this
    job's outputs is removed (an earlier attempt's temporary files, their process gone).

    A worker runs its tasks in threads, which nothing can signal: a watcher thread waits for the
    event and raises :class:`_BatchStopped` in the task's thread
    (``PyThreadState_SetAsyncExc``, taken at the next Python instruction: between the pieces of
    a log, after a compiled kernel returns)."""
    import ctypes
    import threading

    from distributed import Event

    event = Event(stop)
    if event.is_set():
        return None
    _remove_orphans(job)
    task = threading.get_ident()
    lock = threading.Lock()
    running = [True]

    def watch() -> None:
        while running[0]:
            with contextlib.suppress(TimeoutError, OSError):
                if event.wait(timeout=2.0):
                    break
        with lock:
            if running[0]:
                ctypes.pythonapi.PyThreadState_SetAsyncExc(
                    ctypes.c_ulong(task), ctypes.py_object(_BatchStopped)
                )

    threading.Thread(target=watch, name=f"mirrorkit-stop-{job.key}", daemon=True).start()
    try:
        return run_job(job)
    except _BatchStopped:
        return None
    finally:
        with lock:
            running[0] = False


def _stop_dask(client: Any, futures: Sequence[Any], stop: str) -> None:
    """Stop a batch's tasks: set its stop event (each running task stops and removes its temporary
    files; a task not yet begun returns at once), wait up to :data:`STOP_TIMEOUT_S` for them, cancel
    what is left. A second signal does not cut this short."""
    from distributed import Event, wait

    from mirrorkit.signals import held

    with held():
        with contextlib.suppress(OSError, TimeoutError):
            Event(stop, client=client).set()
            wait(list(futures), timeout=STOP_TIMEOUT_S)
        client.cancel(list(futures))


def exit_code(rows: Iterable[Row]) -> int:
    """The batch's exit code: the worst of its logs (4 a bug, 3 unreadable, 1 a check failed, 0)."""
    return max((r.exit_code for r in rows), default=0)


# ---------------------------------------------------------------------------------------------
# The summary


def _cell(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, tuple):
        return "; ".join(value)
    if isinstance(value, float):
        return f"{value:.6g}"
    return str(value)


def summary_csv(rows: Sequence[Row]) -> str:
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(COLUMNS)
    for row in rows:
        writer.writerow([_cell(getattr(row, c)) for c in COLUMNS])
    return buf.getvalue()


def summary_json(rows: Sequence[Row], passed_over: Sequence[tuple[str, str]] = ()) -> str:
    """The summary as JSON: ``schema``, ``exit_code``, ``logs`` (the rows) and ``passed_over``
    (``{"file", "why"}`` of each file named like a log that is none, :attr:`Found.passed_over`)."""
    return (
        json.dumps(
            {
                "schema": "mirrorkit.summary/1",
                "exit_code": exit_code(rows),
                "logs": [r.to_json() for r in rows],
                "passed_over": [{"file": path, "why": why} for path, why in passed_over],
            },
            indent=2,
            sort_keys=True,
        )
        + "\n"
    )


#: What the worst margins say, under the summary's tally (report.md's margin column says the same).
MARGINS_NOTE = (
    " Margins as in each log's report: the share of the limit left, × the limit beyond it, or the"
    " distance above a minimum."
)


def selection_text(row: Row) -> str:
    r"""The Markdown of a row's selection: ``\`groundtruth\` (--topic groundtruth; --scale 0.5)``,
    the stream read and how it was chosen (``automatic``: the log's only stream), and the log's own
    settings."""
    how = "; ".join(
        part for part in (row.selection or ("automatic" if row.stream else ""), row.settings) if part
    )
    if not row.stream:
        return how or "—"
    return f"`{row.stream}`" + (f" ({how})" if how else "")


def summary_markdown(
    rows: Sequence[Row], passed_over: Sequence[tuple[str, str]] = (), *, reports: str | None = None
) -> str:
    """The summary as a Markdown table, one row per log, and the files passed over (the first
    :data:`PASSED_OVER_SHOWN`; summary.json has them all).

    Args:
        reports: The suffix of the logs' reports beside the summary (``.report.md``): a column links
            each log's; None: no such column.
    """
    from urllib.parse import quote

    counts: dict[str, int] = {}
    for r in rows:
        counts[r.verdict] = counts.get(r.verdict, 0) + 1
    tally = ", ".join(f"{n} {verdict}" for verdict, n in sorted(counts.items()))
    columns = ["log", "verdict", "selection", "failing checks", "worst margins", "duration", "rate", "time"]
    columns += ["error"] + (["report"] if reports else [])
    lines = [
        "# mirrorkit batch summary",
        "",
        f"{len(rows)} log{'' if len(rows) == 1 else 's'}: {tally}; exit code {exit_code(rows)}."
        + (MARGINS_NOTE if any(r.worst_margins for r in rows) else ""),
        "",
        "| " + " | ".join(columns) + " |",
        "|" + "---|" * len(columns),
    ]

    def esc(text: str) -> str:
        return text.replace("|", "\\|")

    for r in rows:
        duration = "—" if r.duration_s is None else f"{r.duration_s:.1f} s"
        rate = "—" if r.rate_hz is None else f"{r.rate_hz:.4g} Hz"
        report = ""
        if reports:
            has = r.verdict in ("passed", "failed")
            report = f" [{esc(r.key)}]({quote(r.key + reports)}) |" if has else " — |"
        lines.append(
            f"| `{esc(r.log)}` | {' '.join(filter(None, (r.verdict, r.part)))} | {esc(selection_text(r))} | "
            f"{esc(', '.join(r.failing_checks)) or '—'} | "
            f"{esc('; '.join(r.worst_margins)) or '—'} | {duration} | {rate} | {r.seconds:.1f} s | "
            f"{esc(r.error) or '—'} |{report}"
        )
    if passed_over:
        n = len(passed_over)
        files = f"{n} file{'' if n == 1 else 's'}"
        lines += ["", f"Passed over {files} named like a log that mirrorkit cannot read:", ""]
        lines += [f"- `{path}`: {why}" for path, why in passed_over[:PASSED_OVER_SHOWN]]
        if n > PASSED_OVER_SHOWN:
            lines.append(f"- and {n - PASSED_OVER_SHOWN} more (summary.json lists them all)")
    return "\n".join(lines) + "\n"


#: What would let an ``--out-dir`` be created, by the errno of the failure.
_OUT_DIR_HINTS = {
    errno.ENOTDIR: "a part of the path is a file, not a folder; choose another --out-dir",
    errno.ENAMETOOLONG: "choose a shorter --out-dir",
    errno.EACCES: "no permission to create it there; choose another --out-dir",
    errno.EPERM: "no permission to create it there; choose another --out-dir",
    errno.EROFS: "the filesystem is read-only; choose another --out-dir",
    errno.ENOSPC: "the disk is full; free some space or choose another --out-dir",
}


def prepare_out_dir(out_dir: Path, logs: Iterable[str], *, force: bool) -> None:
    """Refuse an ``--out-dir`` that is an input or lies inside one (a ROS 2 bag folder), before
    anything is created; then create it (and its parents) and refuse a summary that exists
    (:func:`check_summary`).

    Raises:
        OutputError: as above, or the folder cannot be created (a file in the path, a name too
            long, no permission, a filesystem that holds no folders such as /proc).
    """
    from mirrorkit.io.outputs import check_not_input

    try:
        check_not_input(out_dir, logs)
    except OutputError as exc:
        raise OutputError(
            "--out-dir " + exc.what.removeprefix("output "),
            path=out_dir,
            hint="choose another --out-dir, outside it; mirrorkit never writes to its inputs",
        ) from None
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        code = errno.errorcode.get(exc.errno or 0, str(exc.errno))
        raise OutputError(
            f"cannot create the output folder: {exc.strerror or exc} ({code})",
            path=out_dir,
            hint=_OUT_DIR_HINTS.get(exc.errno or 0, "choose another --out-dir"),
        ) from None
    check_summary(out_dir, force=force)


def check_summary(out_dir: Path, *, force: bool) -> None:
    """Refuse (before any work) a summary that exists, unless ``force``.

    Raises:
        OutputError: no such folder, or a summary file exists and ``force`` is False.
    """
    from mirrorkit.io.outputs import check_output

    if not out_dir.is_dir():
        raise OutputError("output folder does not exist", path=out_dir, hint="create it first")
    for name in SUMMARY_FILES:
        check_output(out_dir / name, force=force)


def summary_reports(out_dir: Path, rows: Sequence[Row]) -> list[dict[str, Any] | None]:
    """The reports of a verify-limits batch's logs, read back from ``<key>.report.json`` in
    ``out_dir``, in the order of the rows; None for a log that gave an error (or whose report
    cannot be read)."""
    reports: list[dict[str, Any] | None] = []
    for row in rows:
        report = None
        if row.verdict in ("passed", "failed"):
            try:
                report = json.loads((out_dir / f"{row.key}.report.json").read_text(encoding="utf-8"))
            except (OSError, ValueError):
                report = None
        reports.append(report if isinstance(report, dict) else None)
    return reports


def figure_markdown(drawn: bool) -> str:
    """The figure's section of ``summary.md``: the link to :data:`SUMMARY_FIGURE` (a path relative
    to summary.md, beside it), or, when matplotlib is missing, what drawing it needs."""
    from mirrorkit.plots import PIP_COMMAND

    body = (
        f"![{FIGURE_CAPTION}]({SUMMARY_FIGURE})"
        if drawn
        else f"The figure needs matplotlib, which is not installed: `{PIP_COMMAND}`."
    )
    return f"\n## {FIGURE_CAPTION}\n\n{body}\n"


def write_summary(
    out_dir: Path,
    rows: Sequence[Row],
    *,
    figure: bool = False,
    force: bool = True,
    passed_over: Sequence[tuple[str, str]] = (),
    html_reports: bool = False,
) -> list[Path]:
    """Write ``summary.csv``, ``summary.md``, ``summary.json`` and ``summary.html`` in ``out_dir``,
    all together or none.

    Args:
        figure: A verify-limits batch: add the figure of the logs' reports (``<key>.report.json``),
            ``summary.svg``, linked from summary.md and inline in summary.html; without matplotlib
            summary.md says what it needs instead.
        force: Replace existing summaries; without it a summary that another batch placed since
            :func:`check_summary` is refused (OutputError), atomically, and left as it is.
        passed_over: The files named like logs that are none (:attr:`Found.passed_over`).
        html_reports: The logs' reports include ``<key>.report.html``, which summary.html links
            (summary.md links ``<key>.report.md``).

    Returns:
        The files written.
    """
    from mirrorkit import plots
    from mirrorkit.io.outputs import Outputs
    from mirrorkit.markdown_html import markdown_html

    markdown = summary_markdown(rows, passed_over, reports=".report.md" if figure else None)
    page = summary_markdown(
        rows, passed_over, reports=(".report.html" if html_reports else ".report.md") if figure else None
    )
    svg = None
    if figure:
        if plots.available():
            svg = plots.summary_figure(summary_reports(out_dir, rows), [r.key for r in rows])
        markdown += figure_markdown(svg is not None)
        page += figure_markdown(svg is not None)
    texts = {
        "summary.csv": summary_csv(rows),
        "summary.md": markdown,
        "summary.json": summary_json(rows, passed_over),
        "summary.html": markdown_html(
            page, "mirrorkit batch summary", {SUMMARY_FIGURE: svg} if svg is not None else None
        ),
    }
    if svg is not None:
        texts[SUMMARY_FIGURE] = svg
    with Outputs(force=force) as outs:
        for name, text in texts.items():
            outs.write_text(outs.add(out_dir / name), text)
    return [out_dir / name for name in texts]
