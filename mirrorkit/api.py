"""The public functions of mirrorkit, re-exported by :mod:`mirrorkit` (docs/api.md): a log's journey
in a few calls, for a notebook or a script, over the same pipeline the command line runs.

    >>> import mirrorkit
    >>> config = mirrorkit.load_config("fixtures/demo.toml")
    >>> log = mirrorkit.inspect("fixtures/hand_nexus.csv", mirrorkit.Selection(subject="Hand"))
    >>> result = mirrorkit.verify(log, config)
    >>> result.passed
    True

Files are written as the command line writes them: atomically, and an existing file only with
``force=True``. Errors are :class:`mirrorkit.MirrorkitError` subclasses whose ``one_line()`` is the
command line's message.

The report, its figures and the advice are imported when first used: they load numba (the report,
~0.2 s) and pinocchio (the advice, ~0.3 s), which :func:`inspect` does without.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from mirrorkit import pipeline
from mirrorkit.config import KEYS, VERIFY_TABLES, VerifyConfig, load_verify
from mirrorkit.core.stream import Selection
from mirrorkit.io.outputs import Outputs
from mirrorkit.reporting.recording import RecordingInfo, render_recording
from mirrorkit.results import Inspection, VerifyRun
from mirrorkit.upsampling import upsampler

if TYPE_CHECKING:
    from mirrorkit.core.stream import Finding
    from mirrorkit.upsampling.trajectory import UpsampleResult
    from mirrorkit.verification.checks import Check


def load_config(path: str | Path | None = None, **overrides: Any) -> VerifyConfig:
    """Every parameter of a run: the TOML file's (``--config``), then ``overrides`` over it.

    Args:
        path: A TOML config file (docs/cli.md, "Config keys"), or None for the defaults.
        **overrides: Config keys by name, whatever their table (``scale=0.47``,
            ``omega_max_rad_s=1.0``, ``name="panda"``); the key names are unique across tables.

    Raises:
        ConfigError: the file or a value is invalid (the message names the key and its range).
        TypeError: a keyword is not a config key.
    """
    tables: dict[str, dict[str, Any]] = {}
    for key, value in overrides.items():
        table = next((t for t in VERIFY_TABLES if key in KEYS.get(t, {})), None)
        if table is None:
            known = ", ".join(sorted(k for t in VERIFY_TABLES for k in KEYS.get(t, {})))
            raise TypeError(f"load_config() got an unknown config key {key!r}; the keys are: {known}")
        tables.setdefault(table, {})[key] = value
    return load_verify(path, tables)


def inspect(path: str | Path, selection: Selection | None = None) -> Inspection:
    """Read, clean and time one stream of a log (``mirrorkit info``).

    Args:
        path: A VICON, OptiTrack, ROS 1/2 bag, MCAP log, or a file written by ``mirrorkit upsample``.
        selection: Which stream (topic, frame, subject, markers); None when the log has one.

    Raises:
        InputError: the file cannot be read, or the selection is ambiguous (the message lists the
            candidates).
    """
    return pipeline.inspect(path, selection)


def _inspection(log: Inspection | str | Path, selection: Selection | None) -> Inspection:
    if isinstance(log, Inspection):
        if selection is not None:
            raise TypeError("a selection goes with a path; an Inspection has its stream selected already")
        return log
    return inspect(log, selection)


def upsample(
    log: Inspection | str | Path,
    config: VerifyConfig | None = None,
    selection: Selection | None = None,
) -> UpsampleResult:
    """The 1 kHz command of a log in the tracker's frame (``mirrorkit upsample``): the arrays
    (``.trajectory.t_ns``, ``.p``, ``.q`` (w, x, y, z), ``.v``, ``.w``) and their statistics
    (``.stats``: peak speeds and accelerations, delay).

    Args:
        log: What :func:`inspect` returned, or a log's path (then ``selection`` picks its stream).
        config: Its ``upsample`` parameters are used (rate, limits, method); None: the defaults.
    """
    inspection = _inspection(log, selection)
    return upsampler.upsample(inspection.stream, None if config is None else config.upsample)


def verify(
    log: Inspection | str | Path,
    config: VerifyConfig | None = None,
    selection: Selection | None = None,
    *,
    advice: bool = False,
) -> Result:
    """Check that the arm can follow the log (``mirrorkit verify-limits``): retarget, up-sample,
    inverse kinematics, dynamics, and every limit on every sample.

    Args:
        log: What :func:`inspect` returned, or a log's path (then ``selection`` picks its stream).
        config: What :func:`load_config` returned; None: the defaults (a Franka Panda).
        advice: On failure, also search for settings that pass (as ``verify-limits`` does by
            default; it runs the pipeline several times more).

    Raises:
        InputError, ConfigError, ModelError: as the command line (exit 3).
    """
    config = config if config is not None else load_verify(None)
    if isinstance(log, str | Path):
        inspection = pipeline.inspect(log, selection, orientation=config.calibration.uses_orientation)
    else:
        inspection = _inspection(log, selection)
    run = pipeline.verify_inspection(inspection, pipeline.load_arm(config), config, keep_stage1=True)
    found = None
    if advice and not run.passed:
        from mirrorkit.advice import advise  # pinocchio and numba: see the module's docstring

        found = advise(run, config, ["mirrorkit", "verify-limits", str(inspection.stream.source.path)])
    return Result(run, found)


@dataclass(frozen=True)
class Result:
    """What :func:`verify` found: the verdict, the checks, and the run's arrays.

    Attributes:
        run: Everything the pipeline computed (``.trajectory``, ``.joints``, ``.tau``, ``.robot``, …).
        advice: Settings that pass, when :func:`verify` searched for them (else None).
    """

    run: VerifyRun
    advice: Any = None
    _cache: dict[str, Any] = field(default_factory=dict, repr=False, compare=False)

    @property
    def passed(self) -> bool:
        """Every check passed."""
        return self.run.passed

    @property
    def checks(self) -> tuple[Check, ...]:
        """Every limit check: id, passed, worst value, limit, unit, time, joint, violations."""
        return self.run.checks

    @property
    def failed(self) -> tuple[Check, ...]:
        """The checks that failed."""
        return tuple(c for c in self.run.checks if not c.passed)

    @property
    def findings(self) -> tuple[Finding, ...]:
        """What reading, cleaning, fitting, up-sampling and the IK noticed."""
        return self.run.findings

    def to_json(self) -> dict[str, Any]:
        """The report (``mirrorkit.report/1``, docs/report.md) as a JSON-ready dict."""
        if "report" not in self._cache:
            from mirrorkit.reporting.report import build_report  # numba: see the module's docstring

            self._cache["report"] = build_report(self.run, self.advice)
        report: dict[str, Any] = self._cache["report"]
        return report

    def to_markdown(self) -> str:
        """The Markdown report (``--markdown``), without figures."""
        from mirrorkit.reporting.report import report_markdown  # numba: see the module's docstring

        return report_markdown(self.to_json())

    def figures(self) -> list[tuple[str, str, str]]:
        """The figures (``--plots``) as (file name, caption, SVG text); needs matplotlib."""
        from mirrorkit.reporting import plots  # numba and matplotlib: see the module's docstring

        plots.require("figures")
        return plots.verify_figures(self.run, self.to_json())

    def write_json(self, path: str | Path, *, force: bool = False) -> Path:
        """Write the JSON report (``--report``); returns the path."""
        from mirrorkit.reporting.report import report_json  # numba: see the module's docstring

        return self._write(path, "report", lambda: report_json(self.to_json()), force)

    def write_markdown(self, path: str | Path, *, force: bool = False) -> Path:
        """Write the Markdown report (``--markdown``); returns the path."""
        return self._write(path, "markdown", self.to_markdown, force)

    def write_html(self, path: str | Path, *, force: bool = False) -> Path:
        """Write the report as one self-contained HTML page with its figures (``--html``)."""
        from mirrorkit.reporting.report import report_html  # numba: see the module's docstring

        return self._write(path, "html", lambda: report_html(self.to_json(), self.figures()), force)

    def _write(self, path: str | Path, what: str, text: Any, force: bool) -> Path:
        target = Path(path)
        with Outputs(inputs=(self.run.inspection.stream.source.path,), force=force) as outs:
            outs.add(target, f"write_{what}()")
            outs.write_text(target, text())
        return target


def render(
    result: Result, path: str | Path, *, force: bool = False, rate_3d_hz: float | None = None
) -> RecordingInfo:
    """Write a rerun recording of a verified log (``mirrorkit render``): the arm, the tracker
    samples, the 1 kHz command, the plots and the checks (docs/render.md).

    Args:
        result: What :func:`verify` returned.
        path: The ``.rrd`` file.
        force: Replace an existing file.
        rate_3d_hz: Rate of the 3D transforms [Hz] (default 100).

    Returns:
        What was written: size, entities.
    """
    return render_recording(result.run, path, force=force, rate_3d_hz=rate_3d_hz)
