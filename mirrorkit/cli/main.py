"""The ``mirrorkit`` command: parse options, call one pipeline function, print, map errors to exit
codes. Heavy packages load inside the commands, so ``mirrorkit --help`` is instant.

Exit codes (docs/cli.md): 0 ok · 1 a check failed · 2 usage error · 3 bad input · 4 internal error ·
128 + signum when stopped by SIGINT (130), SIGTERM (143) or SIGHUP (129), leaving no partial file.
"""

from __future__ import annotations

import json
import sys
import traceback
import warnings
from collections.abc import Callable, Mapping
from functools import wraps
from pathlib import Path
from typing import TYPE_CHECKING, Any, TypeVar

import click
import cloup
from cloup import option_group

from mirrorkit.core.errors import ConfigError, Interrupted, MirrorkitError
from mirrorkit.core.signals import stop_on_signals

from . import many
from .options import (
    MOVED,
    OUTPUT_HANDLING,
    Command,
    config_options,
    key_value,
    limit_options,
    make_selection,
    moved,
    parse_settings,
    path_or_flag,
    robot_options,
    select_options,
    upsample_overrides,
    verify_config,
)
from .progress import progress_bar

if TYPE_CHECKING:
    from mirrorkit.config import VerifyConfig
    from mirrorkit.results import UpsampleRun
    from mirrorkit.upsampling.params import UpsampleParams
    from mirrorkit.upsampling.trajectory import UpsampleStats, UpsampleSummary

F = TypeVar("F", bound=Callable[..., Any])

EXIT_INTERNAL = 4


def _fail(message: str, code: int) -> None:
    click.echo(f"mirrorkit: error: {message}", err=True)
    sys.exit(code)


def _as_option(exc: MirrorkitError) -> MirrorkitError:
    """A parameter error about a value given as an option names the option (``--scale must be
    ...``), not the config key behind it (``scale must be ...``)."""
    from click.core import ParameterSource

    ctx = click.get_current_context(silent=True)
    if not isinstance(exc, ConfigError) or exc.path is not None or ctx is None:
        return exc
    key = exc.where or exc.what.split(" ", 1)[0]
    for param in ctx.command.params:
        if param.name == key and param.opts and ctx.get_parameter_source(key) is ParameterSource.COMMANDLINE:
            what = exc.what[len(key) :] if exc.what.startswith(key + " ") else f" {exc.what}"
            what = " " + what[3:] if what.startswith(" = ") else what  # --rotation-scale 0.5 needs ...
            return ConfigError(param.opts[0] + what, hint=exc.hint)
    return exc


def handle_errors(func: F) -> F:
    """Turn mirrorkit's errors into one line on stderr and their exit code; stop signals into
    128 + signum after clean-up; bugs into exit 4."""

    @wraps(func)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        debug = click.get_current_context().find_root().params.get("debug", False)
        try:
            with stop_on_signals(), warnings.catch_warnings():
                # Overflow in numpy on absurd values (1e308) is caught by the checks of the values
                # themselves; its RuntimeWarning is not a message for the user.
                warnings.simplefilter("ignore", RuntimeWarning)
                return func(*args, **kwargs)
        except MirrorkitError as exc:
            if debug:
                traceback.print_exc()
            _fail(_as_option(exc).one_line(), exc.exit_code)
        except Interrupted as exc:
            _fail(f"interrupted by {exc.name}; no partial output is left", exc.exit_code)
        except KeyboardInterrupt:
            _fail("interrupted; no partial output is left", 130)
        except (click.exceptions.Exit, click.ClickException):
            raise
        except Exception as exc:  # noqa: BLE001 - the last line of defence: report a bug, no traceback
            if debug:
                traceback.print_exc()
            _fail(
                f"internal error: {type(exc).__name__}: {exc}; this is a bug in mirrorkit, "
                "run again with --debug for the traceback and report it",
                EXIT_INTERNAL,
            )
        return None

    return wrapper  # type: ignore[return-value]


@cloup.group(context_settings={"help_option_names": ["-h", "--help"], "max_content_width": 100})
@click.option("--debug", is_flag=True, help="Show tracebacks of errors.")
@click.version_option(package_name="mirrorkit")
def cli(debug: bool) -> None:
    """Smooth, velocity-limited 1 kHz robot commands from low-rate hand-tracking logs.

    Reads VICON Nexus/Tracker and OptiTrack Motive CSV, ROS 1 and ROS 2 bags and MCAP files; up-samples
    them with the filtered-SLERP method of Weitschat, Dietrich and Vogel.
    """


@cli.command(cls=Command)
@many.logs_argument
@select_options
@option_group(
    "Outputs", click.option("--json", "as_json", is_flag=True, help="Print one JSON object instead of text.")
)
@many.many_options()
@handle_errors
def info(
    logs: tuple[Path, ...],
    as_json: bool,
    out_dir: Path | None,
    jobs: int | None,
    scheduler: str | None,
    skip_existing: bool,
    manifest: Path | None,
    **kwargs: Any,
) -> None:
    """Show the streams of LOG and the timing, gaps and findings of the selected one.

    \b
    Example:
      mirrorkit info fixtures/hand_nexus.csv --subject Hand

    With --json, a failure prints {"error": {...}} on stdout (the fields of the error line) as well.
    With several logs (or --out-dir): a summary of each (and DIR/<log>.info.json); with --json, the
    summary as JSON (that of DIR/summary.json).
    """
    from mirrorkit import pipeline

    from .text import format_info

    selection = make_selection(kwargs)
    if many.is_batch(logs, out_dir, scheduler, manifest):
        many.run(
            "info", logs, selection=selection, params=None, out_dir=out_dir, jobs=jobs, scheduler=scheduler,
            skip_existing=skip_existing, force=False, quiet=False, as_json=as_json, manifest=manifest,
        )  # fmt: skip
        return
    many.refuse_batch_options()
    try:
        inspection = pipeline.inspect(logs[0], selection, outliers=True)
    except MirrorkitError as exc:
        if as_json:
            click.echo(json.dumps({"error": exc.to_json()}, indent=2))
        raise
    if as_json:
        click.echo(json.dumps(inspection.to_json(), indent=2))
    else:
        click.echo(format_info(inspection.to_json()))


def _delay_text(st: UpsampleStats, params: UpsampleParams) -> str:
    """The delay line; a delay at the end of the search is a lower bound, and says why."""
    if not st.delay_at_limit:
        return f"delay {1000 * st.delay_s:.1f} ms"
    shares = [
        (st.input_above_v_max, f"v_max {params.v_max_m_s:g} m/s"),
        (st.input_above_omega_max, f"omega_max {params.omega_max_rad_s:g} rad/s"),
    ]
    share, limit = max(shares, key=lambda x: x[0])
    why = f"input above {limit} for {100 * share:.0f} % of the log" if share > 0 else "it lags the input"
    return f"delay ≥ {1000 * st.delay_s:.0f} ms (the command falls behind: {why})"


def _print_upsample_summary(run: UpsampleRun[UpsampleSummary], params: UpsampleParams) -> None:
    st = run.result.stats
    rate = st.input_rate_hz
    lines = [
        f"input: {run.inspection.stream.source.name}, {st.samples_in} samples"
        + (f" at {rate:.2f} Hz" if rate else ""),
        f"output: {st.samples_out} samples at {params.rate_hz} Hz ({params.method})",
        f"max |w| {st.max_omega_rad_s:.4f} rad/s (limit {params.omega_max_rad_s:g}), "
        f"max |v| {st.max_v_m_s:.4f} m/s (limit {params.v_max_m_s:g})",
        f"max angular acceleration {st.max_alpha_rad_s2:.3f} rad/s^2"
        + (f" (limit {params.alpha_max_rad_s2:g})" if params.alpha_max_rad_s2 else "")
        + f", max linear acceleration {st.max_a_m_s2:.3f} m/s^2"
        + (f" (limit {params.a_max_m_s2:g})" if params.a_max_m_s2 else ""),
        _delay_text(st, params),
    ]
    findings = run.findings
    lines.append(f"findings: {len(findings)}" if findings else "findings: none")
    lines += [f"  {f.code}: {f.message}" for f in findings]
    click.echo("\n".join(lines), err=True)


@cli.command(cls=Command)
@many.logs_argument
@select_options
@limit_options
@config_options
@option_group(
    "Outputs",
    click.option("-o", "--output", type=click.Path(path_type=Path), help="OUT.csv, OUT.npz or OUT.mcap."),
    *OUTPUT_HANDLING,
)
@many.many_options(
    click.option(
        "--format",
        "fmt",
        type=click.Choice(["csv", "npz", "mcap"]),
        default="csv",
        show_default=True,
        help="With --out-dir: the type of DIR/<log>.<format>.",
    )
)
@handle_errors
def upsample(
    logs: tuple[Path, ...],
    output: Path | None,
    fmt: str,
    force: bool,
    quiet: bool,
    config_path: Path | None,
    out_dir: Path | None,
    jobs: int | None,
    scheduler: str | None,
    skip_existing: bool,
    manifest: Path | None,
    **kwargs: Any,
) -> None:
    """Up-sample LOG to a smooth, velocity-limited command (filtered SLERP) and write it to OUT.

    \b
    Example:
      mirrorkit upsample fixtures/hand_nexus.csv --subject Hand -o hand_1khz.csv --omega-max 2

    Several logs (or folders of logs) go to --out-dir DIR, as DIR/<log>.<format>.
    """
    from mirrorkit import pipeline
    from mirrorkit.config import load_upsample

    overrides, profile = upsample_overrides(kwargs, parse_settings("upsample", kwargs.pop("settings")))
    params = load_upsample(config_path, overrides, profile=profile)
    selection = make_selection(kwargs)
    if many.is_batch(logs, out_dir, scheduler, manifest):
        many.refuse(**{"-o/--output": output})
        if out_dir is None:
            raise click.UsageError("several logs need --out-dir DIR (each is written to DIR/<log>.<format>)")

        def params_for(settings: Mapping[str, Any]) -> Any:  # a log's own config file; no retargeting
            return load_upsample(settings.get("config", config_path), overrides, profile=profile)

        many.run(
            "upsample", logs, selection=selection, params=params, out_dir=out_dir, jobs=jobs,
            scheduler=scheduler, skip_existing=skip_existing, force=force, quiet=quiet, fmt=fmt,
            manifest=manifest, params_for=params_for,
        )  # fmt: skip
        return
    many.refuse_batch_options(
        fmt="--format names the type of DIR/<log>.<format> with --out-dir; with -o the suffix of OUT "
        "names it (-o OUT.npz)"
    )
    if output is None:
        raise click.UsageError("Missing option '-o' / '--output'.")
    log = logs[0]
    from mirrorkit.kernels import jit_cache as _jit_cache

    kernels = _jit_cache.for_upsample(csv=output.suffix.lower() == ".csv")
    with progress_bar(quiet, kernels) as bar:
        run = pipeline.upsample_to_file(log, selection, params, output, force=force, progress=bar)
    if not quiet:
        _print_upsample_summary(run, params)
        click.echo(f"wrote {output}", err=True)


def _warn_joints(ctx: click.Context, param: click.Parameter, value: bool) -> bool:
    """``--joints`` (a batch's DIR/<log>.joints.csv) is ``--joints-out`` given as a flag now."""
    if value:
        click.echo(
            "mirrorkit: warning: --joints is deprecated and will be removed in the next release; use "
            "--joints-out (as a flag in a batch: DIR/<log>.joints.csv)",
            err=True,
        )
    return value


def _inputs(log: Path, config_path: Path | None, config: VerifyConfig) -> tuple[str | Path | None, ...]:
    """Every file a verify run reads: no output may be one of them."""
    return (log, config_path, config.robot.name, config.robot.srdf)


@cli.command("verify-limits", cls=Command)
@many.logs_argument
@select_options
@robot_options
@limit_options
@config_options
@option_group(
    "Outputs",
    click.option(
        "--report",
        "report_path",
        type=click.Path(path_type=Path),
        help="Write the JSON report here (- : stdout; also --json).",
    ),
    click.option(
        "--json", "json_report", is_flag=True, help="Print the JSON report to stdout (as --report -)."
    ),
    click.option(
        "--markdown", "markdown_path", type=click.Path(path_type=Path), help="Write a Markdown report here."
    ),
    path_or_flag(
        "--html",
        "html_path",
        "Write the report as one self-contained HTML file, figures inline; in a batch a flag: "
        "DIR/<log>.report.html.",
    ),
    path_or_flag(
        "--plots",
        "plots_dir",
        "Write SVG figures into this folder (made if missing), linked from --markdown; in a batch a "
        "flag: DIR/<log>.figures/.",
    ),
    path_or_flag(
        "--joints-out",
        "joints_path",
        "Write the joint trajectory: OUT.csv, or OUT.mcap (sensor_msgs/JointState on /joint_states); "
        "in a batch a flag: DIR/<log>.joints.csv.",
    ),
    click.option(
        "--foxglove",
        "foxglove_path",
        type=click.Path(path_type=Path),
        help="Write OUT.mcap for Foxglove's 3D panel: /robot_description, /tf, /tf_static, /joint_states, "
        "the command and the input.",
    ),
    click.option(
        "--no-advice", "no_advice", is_flag=True, help="On failure, do not search for settings that pass."
    ),
    *OUTPUT_HANDLING,
    click.option("--joints", "with_joints", is_flag=True, hidden=True, callback=_warn_joints),
)
@many.many_options()
@handle_errors
def verify_limits(
    logs: tuple[Path, ...],
    force: bool,
    quiet: bool,
    config_path: Path | None,
    report_path: Path | None,
    json_report: bool,
    markdown_path: Path | None,
    plots_dir: Path | None,
    html_path: Path | None,
    joints_path: Path | None,
    foxglove_path: Path | None,
    no_advice: bool,
    with_joints: bool,
    out_dir: Path | None,
    jobs: int | None,
    scheduler: str | None,
    skip_existing: bool,
    manifest: Path | None,
    **kwargs: Any,
) -> None:
    """Check that a robot arm can follow LOG within its limits; exit 1 when a check fails.

    \b
    Example:
      mirrorkit verify-limits fixtures/hand_nexus.csv --subject Hand --scale 0.47 --report r.json
      mirrorkit verify-limits logs/ --out-dir out/ --html --set robot.payload_mass_kg=1

    LOG is a tracker log (retargeted to the robot and up-sampled first) or a CSV written by
    `mirrorkit upsample` (taken as the command as it is). Several logs (or folders of logs) give a
    summary, and with --out-dir DIR/<log>.report.json and .report.md for each.
    """
    from mirrorkit.batch.job import verify_to_files
    from mirrorkit.reporting import plots
    from mirrorkit.reporting.report import summary_text

    if (
        joints_path is not None
        and str(joints_path) != many.PER_LOG
        and joints_path.suffix.lower()
        not in (
            ".csv",
            ".mcap",
        )
    ):
        raise click.BadParameter(
            f"{joints_path}: unknown suffix {joints_path.suffix or '(none)'}; use OUT.csv or OUT.mcap",
            param_hint="--joints-out",
        )
    if foxglove_path is not None and foxglove_path.suffix.lower() != ".mcap":
        raise click.BadParameter(
            f"{foxglove_path}: unknown suffix {foxglove_path.suffix or '(none)'}; use OUT.mcap",
            param_hint="--foxglove",
        )
    config_for = verify_config(kwargs, config_path, parse_settings("verify-limits", kwargs.pop("settings")))
    config = config_for({})
    selection = make_selection(kwargs)
    if many.is_batch(logs, out_dir, scheduler, manifest):
        many.refuse(
            **{
                "--report": report_path,
                "--json": json_report or None,
                "--markdown": markdown_path,
                "--foxglove": foxglove_path,
            }
        )
        joints = with_joints or many.per_log_flag(
            "--joints-out", joints_path, out_dir, "joint trajectory (DIR/<log>.joints.csv)"
        )
        html = many.per_log_flag("--html", html_path, out_dir, "HTML report (DIR/<log>.report.html)")
        figures = many.per_log_flag("--plots", plots_dir, out_dir, "figures (DIR/<log>.figures/)")
        if html:
            plots.require("--html")
        if figures:
            plots.require("--plots")
        ctx = click.get_current_context()
        drop = (*VERIFY_OUTPUT_OPTIONS, *many.BATCH_PARAMETERS, "logs", "with_joints")
        many.run(
            "verify-limits", logs, selection=selection, params=config, out_dir=out_dir, jobs=jobs,
            scheduler=scheduler, skip_existing=skip_existing, force=force, quiet=quiet, joints=joints,
            manifest=manifest, params_for=config_for, html=html, figures=figures,
            command_line=None if no_advice else lambda own: _command_line(ctx, drop=(*drop, *own)),
        )  # fmt: skip
        return
    html_path = many.single_path("--html", html_path, "OUT.html")
    plots_dir = many.single_path("--plots", plots_dir, "DIR")
    joints_path = many.single_path("--joints-out", joints_path, "OUT.csv")
    many.refuse_batch_options(
        with_joints="--joints writes DIR/<log>.joints.csv with --out-dir; "
        "for one log use --joints-out OUT.csv"
    )
    log = logs[0]
    to_stdout = json_report or (report_path is not None and str(report_path) == "-")
    outputs = {
        "report": None if to_stdout else report_path,
        "markdown": markdown_path,
        "html": html_path,
        "joints": joints_path,
        "foxglove": foxglove_path,
        "figures": plots_dir,
    }
    if plots_dir is not None:
        plots.require("--plots")
    if html_path is not None:
        plots.require("--html")
    # One transaction: every output of the run appears at its end, or none does.
    from mirrorkit.kernels import jit_cache as _jit_cache

    kernels = _jit_cache.for_verify()
    with progress_bar(quiet, kernels) as bar:
        argv = None if no_advice else _command_line(click.get_current_context(), drop=VERIFY_OUTPUT_OPTIONS)
        report, passed = verify_to_files(
            log,
            selection,
            config,
            outputs,
            advice_argv=argv,
            force=force,
            inputs=_inputs(log, config_path, config),
            progress=bar,
        )
    if to_stdout:
        from mirrorkit.reporting.report import report_json

        click.echo(report_json(report), nl=False)
    if not quiet:
        click.echo(summary_text(report, outputs), err=True)
    if not passed:
        sys.exit(1)


@cli.command(cls=Command)
@many.logs_argument
@select_options
@robot_options
@limit_options
@config_options
@option_group(
    "Outputs",
    click.option("-o", "--output", type=click.Path(path_type=Path), help="OUT.rrd"),
    *OUTPUT_HANDLING,
    moved("--3d-rate", "rate_3d_hz", type=float),
)
@many.many_options()
@handle_errors
def render(
    logs: tuple[Path, ...],
    output: Path | None,
    force: bool,
    quiet: bool,
    config_path: Path | None,
    rate_3d_hz: float | None,
    out_dir: Path | None,
    jobs: int | None,
    scheduler: str | None,
    skip_existing: bool,
    manifest: Path | None,
    **kwargs: Any,
) -> None:
    """Write a rerun recording of LOG: the hand, the 1 kHz command, the arm following it, and plots.

    \b
    Example:
      mirrorkit render fixtures/hand_nexus.csv --subject Hand --config fixtures/demo.toml -o demo.rrd

    Open it with `rerun OUT.rrd`. Several logs (or folders of logs) go to --out-dir DIR, as
    DIR/<log>.rrd.
    """
    from mirrorkit import pipeline
    from mirrorkit.config import load_config, section
    from mirrorkit.io.outputs import Outputs
    from mirrorkit.reporting.recording import check_rate_3d
    from mirrorkit.reporting.report import checked_part

    sets = parse_settings("render", kwargs.pop("settings"))
    render_set = sets.get("render", {})
    config_for = verify_config(kwargs, config_path, sets)
    config = config_for({})
    selection = make_selection(kwargs)
    # [render] rate_3d_hz: the option > --set > the file, for one log and for a batch alike.
    given_3d = render_set.get("rate_3d_hz") if rate_3d_hz is None else rate_3d_hz
    render_config = section("render", load_config(config_path), {"rate_3d_hz": given_3d}, path=config_path)
    if many.is_batch(logs, out_dir, scheduler, manifest):
        many.refuse(**{"-o/--output": output})
        if out_dir is None:
            raise click.UsageError("several logs need --out-dir DIR (each is written to DIR/<log>.rrd)")
        many.run(
            "render", logs, selection=selection, params=config, out_dir=out_dir, jobs=jobs,
            scheduler=scheduler, skip_existing=skip_existing, force=force, quiet=quiet,
            options={"rate_3d_hz": render_config.get("rate_3d_hz")}, manifest=manifest, params_for=config_for,
        )  # fmt: skip
        return
    many.refuse_batch_options()
    if output is None:
        raise click.UsageError("Missing option '-o' / '--output'.")
    log = logs[0]
    rate_3d = check_rate_3d(render_config.get("rate_3d_hz"))
    with Outputs(inputs=_inputs(log, config_path, config), force=force) as outs:
        outs.add(output, "-o", suffixes=(".rrd",))
        # Piece by piece, in bounded memory: each piece of the run is logged as it is computed.
        from mirrorkit.kernels import jit_cache as _jit_cache

        with progress_bar(quiet, _jit_cache.for_verify()) as bar, outs.writing(output) as tmp:
            run, stats = pipeline.render_streamed(
                log, selection, config, tmp, rate_3d_hz=rate_3d, progress=bar
            )
    if not quiet:
        failing = [c.id for c in run.checks if not c.passed]
        verdict = f"checks failed: {', '.join(failing)}" if failing else "checks passed"
        part = checked_part(run)
        verdict += "" if part is None else f" {part['text']}"
        click.echo(
            f"wrote {output} ({stats.size_bytes / 1e6:.1f} MB, {stats.entities} entities); "
            f"{verdict}; open it with: rerun {output}",
            err=True,
        )
    if not run.passed:
        sys.exit(1)  # as verify-limits: the recording is written, a check failed


#: Options left out of the command lines that the advice suggests: outputs and their handling.
VERIFY_OUTPUT_OPTIONS = (
    "report_path",
    "json_report",
    "markdown_path",
    "plots_dir",
    "html_path",
    "joints_path",
    "foxglove_path",
    "force",
    "quiet",
    "no_advice",
)


@cli.command()
@click.option("--no-aot", is_flag=True, hidden=True)  # deprecated: there is no ahead-of-time build any more
@handle_errors
def warmup(no_aot: bool) -> None:
    """Compile the numba kernels once, so that no later command waits for them.

    After a plain `pip install mirrorkit` the first verify-limits or render compiles them (about
    40 s); run this once instead, e.g. in a cluster image. `make` runs it at set-up.

    \b
    Example:
      mirrorkit warmup
    """
    from .warmup import main as compile_kernels

    if no_aot:
        click.echo(
            "mirrorkit: warning: --no-aot is deprecated and does nothing (there is no ahead-of-time build "
            "any more: warmup fills numba's cache only); it goes in the next release",
            err=True,
        )
    compile_kernels()


def _command_line(ctx: click.Context, drop: tuple[str, ...]) -> list[str]:
    """The command as it was invoked, as tokens (``mirrorkit verify-limits LOG --scale 0.5 ...``),
    without the parameters in ``drop``; every option with a value as two tokens."""
    from click.core import ParameterSource

    argv = ["mirrorkit", ctx.info_name or ""]
    for param in ctx.command.params:
        name = param.name or ""
        value = ctx.params.get(name)
        if name in drop or value is None:
            continue
        if isinstance(param, click.Argument):
            argv += [str(v) for v in value] if isinstance(value, tuple) else [str(value)]
        elif (
            isinstance(param, click.Option) and ctx.get_parameter_source(name) is ParameterSource.COMMANDLINE
        ):
            if name == "settings":
                argv += [token for item in value for token in ("--set", item)]
            elif param.opts[0] in MOVED:  # as its replacement, not the deprecated spelling
                argv += _set_tokens({MOVED[param.opts[0]]: key_value(param.opts[0], value)})
            elif param.is_flag:
                if value:
                    argv.append(param.opts[0])
                elif param.secondary_opts:
                    argv.append(param.secondary_opts[0])
            else:
                argv += [param.opts[0], _token(value)]
    return argv


def _set_tokens(settings: Mapping[str, Any]) -> list[str]:
    """``--set`` tokens of ``{"table.key": value}``."""
    from mirrorkit.config.text import value_text

    return [token for name, value in settings.items() for token in ("--set", f"{name}={value_text(value)}")]


def _token(value: Any) -> str:
    """A parameter value as typed: floats in their shortest form (``1``, not ``1.0``)."""
    if isinstance(value, float) and float(f"{value:g}") == value:
        return f"{value:g}"
    return str(value)


def debug_first(args: list[str]) -> list[str]:
    """``args`` with ``--debug`` moved before the command, where the group takes it, from wherever
    it was given (``mirrorkit verify-limits LOG --debug``); nothing after a ``--`` is touched."""
    end = args.index("--") if "--" in args else len(args)
    if "--debug" not in args[:end]:
        return args
    rest = [a for a in args[:end] if a != "--debug"] + args[end:]
    return ["--debug", *rest]


def main() -> None:
    """Console-script entry point."""
    from mirrorkit.core.memory import map_large_blocks

    map_large_blocks()
    cli(args=debug_first(sys.argv[1:]), prog_name="mirrorkit")
