"""The summary of a batch: ``summary.csv``, ``.md``, ``.json``, ``.html`` and, for verify-limits,
``summary.svg`` (the worst margin per check, failing logs first); the batch's exit code."""

from __future__ import annotations

import csv
import errno
import io
import json
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any
from urllib.parse import quote

from mirrorkit.batch.discovery import PASSED_OVER_SHOWN
from mirrorkit.batch.jobs import COLUMNS, Row
from mirrorkit.core.errors import OutputError
from mirrorkit.io.outputs import Outputs, check_not_input, check_output
from mirrorkit.reporting.markdown_html import markdown_html

SUMMARY_FILES = ("summary.csv", "summary.md", "summary.json", "summary.html", "summary.svg")


#: The figure of a verify-limits batch, beside the summaries (linked from summary.md, inline in
#: summary.html), and its caption.
SUMMARY_FIGURE = "summary.svg"


FIGURE_CAPTION = "Worst margin per check, one row per log, failing logs first"


def exit_code(rows: Iterable[Row]) -> int:
    """The batch's exit code: the worst of its logs (4 a bug, 3 unreadable, 1 a check failed, 0)."""
    return max((r.exit_code for r in rows), default=0)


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
    from mirrorkit.reporting.plots import PIP_COMMAND  # numba (~0.2 s): not in a batch's start-up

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
    # numba (~0.2 s): imported when the summary is written, not with the batch
    from mirrorkit.reporting import plots
    from mirrorkit.reporting.summary_figure import summary_figure

    markdown = summary_markdown(rows, passed_over, reports=".report.md" if figure else None)
    page = summary_markdown(
        rows, passed_over, reports=(".report.html" if html_reports else ".report.md") if figure else None
    )
    svg = None
    if figure:
        if plots.available():
            svg = summary_figure(summary_reports(out_dir, rows), [r.key for r in rows])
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
