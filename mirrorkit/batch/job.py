"""One job, run in whatever process it lands in: :func:`run_job` always returns a :class:`Row`
(a log that cannot be read gives a row with its error line). :func:`verify_to_files` is verify-limits
of one log and its outputs, the single command's and a batch job's.

The report and its figures (numba, ~0.2 s) and the advice (pinocchio and numba, ~0.3 s) are
imported by the jobs that use them: a batch of ``info`` or ``upsample`` starts without them."""

from __future__ import annotations

import contextlib
import json
import os
import shlex
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

from mirrorkit import pipeline
from mirrorkit.batch.discovery import log_identity, options_digest
from mirrorkit.batch.jobs import EXIT_INTERNAL, Job, Row, limit_text, row_from_report
from mirrorkit.core.errors import MirrorkitError
from mirrorkit.core.memory import map_large_blocks
from mirrorkit.core.stream import Selection
from mirrorkit.io import outputs as io_outputs
from mirrorkit.io import selection_for
from mirrorkit.io.joints_out import open_joints
from mirrorkit.io.outputs import Outputs, atomic_output, check_output
from mirrorkit.reporting.foxglove import open_foxglove
from mirrorkit.reporting.recording import check_rate_3d


def run_job(job: Job) -> Row:
    """Run one log and write its outputs; a deliberate error becomes the row's error line. Of the
    selection, each log gets the fields its format reads (:func:`mirrorkit.io.selection_for`).

    Runs anywhere: here, in a worker process, or on a Dask worker (it needs only the paths).
    """
    map_large_blocks()  # in whatever process the job lands (docs/performance.md)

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
        # --skip-existing reuses it for these options and this content of the log only
        saved = {**row.to_json(), "options": digest, "log_identity": identity}
        try:
            io_outputs.write_text(job.outputs["row"], json.dumps(saved, sort_keys=True) + "\n", force=True)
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
    check_output(path, force=job.force, inputs=(job.log,))


def _info(job: Job) -> Row:
    inspection = pipeline.inspect(job.log, job.selection, outliers=True)
    info = inspection.to_json()
    if "info" in job.outputs:
        io_outputs.write_text(
            job.outputs["info"], json.dumps(info, indent=2, sort_keys=True) + "\n", force=job.force
        )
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
    run = pipeline.upsample_to_file(
        job.log, job.selection, job.params, job.outputs["output"], force=job.force
    )
    info = run.inspection.to_json()
    st, par = run.result.stats, job.params
    w_max, v_max = par.omega_max_rad_s, par.v_max_m_s
    worst = (
        limit_text("max |w|", st.max_omega_rad_s, w_max, "rad/s"),
        limit_text("max |v|", st.max_v_m_s, v_max, "m/s"),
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

    The run streams (:func:`mirrorkit.pipeline.verify_streamed`: memory bounded whatever the
    log's length, the joint motion written as it comes); the figures draw what it kept of the
    signals, decimated as it went (the same figures as the run's arrays in memory would give).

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
    # numba: see the module's docstring
    from mirrorkit.reporting import plots
    from mirrorkit.reporting.report import build_report, report_html, report_json, report_markdown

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
        with contextlib.ExitStack() as stack:
            joints = None
            if "joints" in out:
                names = pipeline.load_arm(config).joint_names
                joints = stack.enter_context(open_joints(out["joints"], names, outputs=outs))
            foxglove = None
            if "foxglove" in out:
                foxglove = stack.enter_context(open_foxglove(out["foxglove"], outs))
            run = pipeline.verify_streamed(
                log,
                selection,
                config,
                joints_out=joints,
                recording=foxglove,
                keep_poses=advice_argv is not None,  # the advice runs the log again
                figures=drawn,
                progress=progress,
            )
        advice = None
        if not run.passed and advice_argv is not None:
            from mirrorkit.advice import advise  # pinocchio and numba: see the module's docstring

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
    from mirrorkit.reporting.report import build_report  # numba: see the module's docstring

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


def bug_row(job: Job, exc: BaseException) -> Row:
    return Row(
        job.log,
        job.key,
        "error",
        EXIT_INTERNAL,
        error=f"{job.log}: internal error: {type(exc).__name__}: {exc}; this is a bug in mirrorkit, "
        "run the log alone with --debug for the traceback and report it",
    )
