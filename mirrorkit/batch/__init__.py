"""Many logs: finding them (folders, a manifest), one job per log, run here, in worker processes or on Dask,
and the batch summary.

Internal: the public API is `mirrorkit` itself (docs/api.md); modules here may change between releases.
"""

from mirrorkit.batch.cluster import check_scheduler
from mirrorkit.batch.discovery import (
    KEY_MAX_BYTES,
    Found,
    find_logs,
    listed_logs,
    log_identity,
    options_digest,
    outputs_for,
    skip_done,
)
from mirrorkit.batch.job import run_job, selection_options, verify_to_files
from mirrorkit.batch.jobs import COMMANDS, Job, Row, row_from_report
from mirrorkit.batch.runner import default_jobs, run_batch
from mirrorkit.batch.summary import (
    SUMMARY_FILES,
    check_summary,
    exit_code,
    prepare_out_dir,
    summary_csv,
    summary_json,
    summary_markdown,
    write_summary,
)

__all__ = [
    "COMMANDS",
    "KEY_MAX_BYTES",
    "SUMMARY_FILES",
    "Found",
    "Job",
    "Row",
    "check_scheduler",
    "check_summary",
    "default_jobs",
    "exit_code",
    "find_logs",
    "listed_logs",
    "log_identity",
    "options_digest",
    "outputs_for",
    "prepare_out_dir",
    "row_from_report",
    "run_batch",
    "run_job",
    "selection_options",
    "skip_done",
    "summary_csv",
    "summary_json",
    "summary_markdown",
    "verify_to_files",
    "write_summary",
]
