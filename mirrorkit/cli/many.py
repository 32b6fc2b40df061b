"""Several LOGs, folders of logs, ``--out-dir``, ``--jobs``, ``--scheduler``, ``--skip-existing``: the
command line of :mod:`mirrorkit.batch.runner` (docs/cli.md, MANY; docs/cluster.md). Options → jobs → one batch
call → the summary printed and written; the exit code is the worst of the logs."""

from __future__ import annotations

import re
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar

import click
from click.core import ParameterSource
from cloup import option_group

from .progress import progress_bar

F = TypeVar("F", bound=Callable[..., Any])


def logs_argument(func: F) -> F:
    """LOG…: one or more log files, ROS 2 bag folders or folders to search for logs (none with
    ``--manifest``: its logs)."""
    return click.argument("logs", metavar="LOG...", nargs=-1, type=click.Path(path_type=Path))(func)


#: The parameters of :func:`many_options` (a log's own command line, the advice's, leaves them out).
BATCH_PARAMETERS = ("out_dir", "jobs", "scheduler", "skip_existing", "manifest")


#: A decorator that adds options to a command.
Decorator = Callable[[Callable[..., Any]], Callable[..., Any]]


def many_options(*extra: Decorator) -> Decorator:
    """The MANY options (docs/cli.md), declared here once: one "Batch" group in each command's
    help, with the command's own batch-only options ``extra`` (``--format``) after them."""
    return option_group(
        "Batch (several logs, a folder, --out-dir)",
        click.option(
            "--out-dir",
            type=click.Path(path_type=Path, file_okay=False),
            help="Write each log's outputs here, named after the log, and summary.{csv,md,json,html} "
            "(+ summary.svg, verify-limits).",
        ),
        click.option(
            "--jobs",
            "-j",
            type=click.IntRange(min=1),
            help="Worker processes for several logs (default: the number of cores).",
        ),
        click.option(
            "--scheduler",
            envvar="MIRRORKIT_SCHEDULER",
            help="Run the logs on this Dask scheduler, tcp://HOST:PORT (or MIRRORKIT_SCHEDULER); "
            "see docs/cluster.md.",
        ),
        click.option(
            "--skip-existing",
            is_flag=True,
            help="With --out-dir: pass over logs whose outputs are all there (resume a batch).",
        ),
        click.option(
            "--manifest",
            type=click.Path(path_type=Path, dir_okay=False),
            help="CSV of logs, one row each, with their own selection and settings (docs/cli.md); "
            "without LOGs, its logs.",
        ),
        *extra,
    )


#: A Dask scheduler's address: ``tcp://HOST:PORT`` (or tls://, ws://, wss://, ucx://, or no scheme:
#: tcp), HOST a name, an IPv4 address or an IPv6 address in brackets.
_ADDRESS = re.compile(r"(?:(?:tcp|tls|ws|wss|ucx)://)?(?:\[[0-9A-Fa-f:.]+\]|[^\s/:\[\]@]+):(\d{1,5})")


def _from_environment(name: str) -> bool:
    """Whether the option ``name`` of the current command came from its environment variable."""
    ctx = click.get_current_context(silent=True)
    return ctx is not None and ctx.get_parameter_source(name) is ParameterSource.ENVIRONMENT


def is_batch(
    logs: tuple[Path, ...], out_dir: Path | None, scheduler: str | None, manifest: Path | None = None
) -> bool:
    """A batch: several LOGs, a folder that is not one ROS 2 bag, ``--out-dir``, ``--scheduler`` or
    ``--manifest``.

    ``MIRRORKIT_SCHEDULER`` alone does not make one: it says where batches run, so one log with
    ``-o`` stays the single command whatever the variable holds.

    Raises:
        click.UsageError: no LOG and no ``--manifest``.
    """
    if not logs and manifest is None:
        raise click.UsageError("Missing argument 'LOG...' (or --manifest FILE).")
    if len(logs) != 1 or out_dir is not None or manifest is not None:
        return True
    if scheduler and not _from_environment("scheduler"):
        return True
    log = logs[0]
    return log.is_dir() and not (log / "metadata.yaml").is_file()


def scheduler_address(scheduler: str | None) -> str | None:
    """The Dask scheduler of a batch, checked before any work (usage error, exit 2, naming
    ``--scheduler`` or ``MIRRORKIT_SCHEDULER``, whichever gave it)."""
    if not scheduler:
        return None
    if _ADDRESS.fullmatch(scheduler) is None or not 0 < int(scheduler.rsplit(":", 1)[1]) < 65536:
        source = "MIRRORKIT_SCHEDULER" if _from_environment("scheduler") else "--scheduler"
        raise click.UsageError(
            f"{source}: {scheduler!r} is not a Dask scheduler address; give tcp://HOST:PORT "
            "(e.g. tcp://head:8786, tcp://[::1]:8786), see docs/cluster.md"
        )
    return scheduler


def refuse(**single_file_options: Any) -> None:
    """Options naming one output file make no sense for a batch (usage error, exit 2)."""
    given = [name for name, value in single_file_options.items() if value is not None]
    if given:
        raise click.UsageError(
            f"{', '.join(given)} name one file: with several logs use --out-dir DIR "
            "(each log's outputs are named after it there)"
        )


def refuse_batch_options(**hints: str) -> None:
    """Options of a batch given to the single command: a usage error (exit 2) naming the option
    and what to do, rather than an option silently ignored. ``hints`` maps the parameter names of
    further batch-only options of the command (``fmt``, ``with_joints``) to their message; an
    option counts when given on the command line."""
    ctx = click.get_current_context()
    messages = {
        "skip_existing": "--skip-existing needs --out-dir (it passes over the logs whose outputs are there)",
        "jobs": "--jobs runs the logs of a batch in worker processes: give several logs or --out-dir DIR, "
        "or leave --jobs out",
        **hints,
    }
    for name, message in messages.items():
        if ctx.get_parameter_source(name) is ParameterSource.COMMANDLINE:
            raise click.UsageError(message)


#: The parameter of the command behind a manifest column, where its name differs.
_PARAMETERS = {"time": "time_source", "config": "config_path"}
#: The settings of a manifest that a command uses (the others are ignored, and not in its rows):
#: info reads the log only, upsample does not retarget.
_USED_SETTINGS: dict[str, tuple[str, ...]] = {"info": (), "upsample": ("config",)}
#: What ``--html`` and ``--plots`` hold when given as flags (``flag_value``): per log, in --out-dir.
PER_LOG = "<per-log>"


def per_log_flag(option: str, value: Path | None, out_dir: Path | None, what: str) -> bool:
    """Whether a batch writes ``what`` per log: ``--html``/``--plots`` as a flag, with ``--out-dir``.

    Raises:
        click.UsageError: a path given to it in a batch, or no ``--out-dir``.
    """
    if value is None:
        return False
    if str(value) != PER_LOG:
        raise click.UsageError(
            f"{option} {value}: with several logs {option} is a flag, each log's {what} goes to "
            f"--out-dir DIR (give {option} after the LOGs or before another option)"
        )
    if out_dir is None:
        raise click.UsageError(f"{option} in a batch writes each log's {what} into --out-dir DIR: give it")
    return True


def single_path(option: str, value: Path | None, example: str) -> Path | None:
    """``--html``/``--plots`` of one log: the path it names (as a flag it names none: exit 2)."""
    if value is not None and str(value) == PER_LOG:
        raise click.UsageError(
            f"{option} names the output for one log ({option} {example}); as a flag it writes each "
            "log's into --out-dir DIR"
        )
    return value


def _manifest_jobs(
    manifest: Any,
    found: Any,
    given_logs: bool,
    selection: Any,
    params: Any,
    params_for: Callable[[Any], Any] | None,
) -> list[tuple[Any, Any, Any]]:
    """Per log: its selection, its parameters and its manifest entry
    (None for a log the manifest does not list), every row checked before anything runs.

    Raises:
        UsageError: a row whose log is not among the LOGs given, or whose settings are rejected
            (exit 2, naming the row and the column).
    """
    import dataclasses
    import os

    from mirrorkit.core.errors import ConfigError

    entries = {os.path.realpath(e.log): e for e in (manifest.entries if manifest is not None else ())}
    if given_logs:
        known = {os.path.realpath(log) for log, _ in found.logs}
        for real, entry in entries.items():
            if real not in known:
                raise manifest.error(
                    entry,
                    "log",
                    f"unknown log {entry.log}: not among the LOGs given",
                    "give it as a LOG too, or give no LOG to run the manifest's logs",
                )
    out: list[tuple[Any, Any, Any]] = []
    for log, _ in found.logs:
        entry = entries.get(os.path.realpath(log))
        if entry is None:
            out.append((selection, params, None))
            continue
        own = dataclasses.replace(selection, **entry.selection)
        try:
            log_params = params if params_for is None else params_for(entry.settings)
        except ConfigError as exc:
            column = next(
                (c for c in entry.settings if c in exc.what), "config" if "config" in entry.settings else None
            )
            raise manifest.error(entry, column, exc.one_line()) from None
        out.append((own, log_params, entry))
    return out


def run(
    command: str,
    logs: tuple[Path, ...],
    *,
    selection: Any,
    params: Any,
    out_dir: Path | None,
    jobs: int | None,
    scheduler: str | None,
    skip_existing: bool,
    force: bool,
    quiet: bool,
    fmt: str = "csv",
    joints: bool = False,
    options: dict[str, Any] | None = None,
    as_json: bool = False,
    manifest: Path | None = None,
    params_for: Callable[[Any], Any] | None = None,
    command_line: Callable[[tuple[str, ...]], list[str]] | None = None,
    html: bool = False,
    figures: bool = False,
) -> None:
    """Run a batch and exit with its code (0 all ok, 1 a check failed, 3 a log unreadable, 4 a bug).
    The summary goes to stdout as a Markdown table, or with ``as_json`` (``info --json``) as the
    JSON of summary.json.

    Args:
        manifest: A manifest (:mod:`mirrorkit.batch.manifest`): its logs when ``logs`` is empty, and
            each listed log's own selection and settings.
        params_for: The parameters for a log's own settings (``{}``: the command line's); None:
            ``params`` for every log.
        command_line: verify-limits with the advice: the command line of one log, without the
            parameters named (those a manifest row sets), without the LOGs; None: no advice (nor
            without ``out_dir``: there is no report to hold it).
        html, figures: verify-limits: write ``DIR/<key>.report.html``, ``DIR/<key>.figures/``.
    """
    from mirrorkit import batch
    from mirrorkit.batch.manifest import SETTING_COLUMNS, read_manifest

    if skip_existing and out_dir is None:
        raise click.UsageError("--skip-existing needs --out-dir")
    scheduler = scheduler_address(scheduler)
    listed = read_manifest(manifest) if manifest is not None else None
    if logs or listed is None:
        found = batch.find_logs(logs, exclude=out_dir)
    else:
        found = batch.listed_logs([e.log for e in listed.entries], listed.path.parent)
    per_log = _manifest_jobs(listed, found, bool(logs), selection, params, params_for)
    todo = []
    for (log, key), (log_selection, log_params, entry) in zip(found.logs, per_log, strict=True):
        job_options = dict(options or {})
        own = () if entry is None else entry.options()
        settings = () if entry is None else entry.options(_USED_SETTINGS.get(command, SETTING_COLUMNS))
        if command_line is not None and out_dir is not None:  # the advice lands in the log's report
            drop = tuple(_PARAMETERS.get(c, c) for c in (*entry.selection, *entry.settings)) if entry else ()
            argv = command_line(drop)
            job_options.update(advice=True, argv=[*argv[:2], log, *argv[2:], *own])
        outputs = (
            {}
            if out_dir is None
            else batch.outputs_for(command, out_dir, key, fmt=fmt, joints=joints, html=html, figures=figures)
        )
        todo.append(
            batch.Job(
                command=command,
                log=log,
                key=key,
                selection=log_selection,
                params=log_params,
                outputs=outputs,
                force=force,
                options=job_options,
                settings=settings,
            )
        )
    if out_dir is not None:
        # Checked before anything is created: never inside an input (a bag folder).
        batch.prepare_out_dir(out_dir, [log for log, _ in found.logs], force=force or skip_existing)
    done: dict[int, batch.Row] = {}
    if skip_existing:
        remaining, done = batch.skip_done(todo)
    else:
        remaining = todo
    workers = jobs or batch.default_jobs()
    with progress_bar(quiet) as bar:
        rows = iter(
            batch.run_batch(
                remaining,
                workers=workers,
                scheduler=scheduler,
                progress=lambda n, total: bar(
                    f"{n + len(done)}/{len(todo)} logs", (n + len(done)) / len(todo)
                ),
            )
        )
    all_rows = [done[i] if i in done else next(rows) for i in range(len(todo))]
    if as_json:
        click.echo(batch.summary_json(all_rows, found.passed_over), nl=False)
    else:
        click.echo(batch.summary_markdown(all_rows, found.passed_over), nl=False)
    if out_dir is not None:
        written = batch.write_summary(
            out_dir,
            all_rows,
            figure=command == "verify-limits",
            force=force or skip_existing,
            passed_over=found.passed_over,
            html_reports=html,
        )
        if not quiet:
            skipped = f" ({len(done)} skipped: outputs there)" if done else ""
            click.echo(f"wrote {', '.join(str(p) for p in written)}{skipped}", err=True)
    code = batch.exit_code(all_rows)
    if code:
        sys.exit(code)
