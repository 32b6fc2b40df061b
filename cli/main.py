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

from mirrorkit.errors import ConfigError, Interrupted, MirrorkitError
from mirrorkit.limit_profiles import CARTESIAN_PROFILES, FRANKA_CARTESIAN_LIMITS
from mirrorkit.signals import stop_on_signals

from . import many
from .progress import progress_bar

if TYPE_CHECKING:
    from mirrorkit.config import VerifyConfig
    from mirrorkit.pipeline import UpsampleRun
    from mirrorkit.upsampling import UpsampleParams, UpsampleStats, UpsampleSummary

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


class KeyOption(click.Option):
    """An option that sets a config key (``config_key``: table, key): its help is made, when shown,
    from :data:`mirrorkit.config.KEYS` and the key's default (never written twice), so that
    building the command line imports nothing heavy."""

    def __init__(self, *decls: Any, config_key: tuple[str, str], help_extra: str = "", **attrs: Any) -> None:
        super().__init__(*decls, **attrs)
        self.config_key = config_key
        self.help_extra = help_extra

    def get_help_record(self, ctx: click.Context) -> tuple[str, str] | None:
        if self.help is None and not self.hidden:
            from mirrorkit.config import option_help

            self.help = option_help(*self.config_key, self.help_extra)
        return super().get_help_record(ctx)


def _key(*decls: str, key: str, extra: str = "", **attrs: Any) -> Callable[[F], F]:
    """An option of the config key ``key`` (``table.key``)."""
    table, _, name = key.partition(".")
    return click.option(*decls, cls=KeyOption, config_key=(table, name), help_extra=extra, **attrs)


#: The options that moved to the config file and ``--set`` (issue 20): their spelling → the key they
#: set. They work for one release, hidden from the help, each with one deprecation line on stderr.
MOVED = {
    "--rate": "upsample.rate_hz",
    "--alpha-max": "upsample.alpha_max_rad_s2",
    "--a-max": "upsample.a_max_m_s2",
    "--method": "upsample.method",
    "--no-sync": "upsample.sync",
    "--max-gap": "upsample.max_gap_s",
    "--ee-frame": "robot.ee_frame",
    "--srdf": "robot.srdf",
    "--payload-mass": "robot.payload_mass_kg",
    "--payload-com": "robot.payload_com_m",
    "--payload-inertia": "robot.payload_inertia_kg_m2",
    "--mirror": "retarget.mirror",
    "--anchor": "retarget.anchor",
    "--3d-rate": "render.rate_3d_hz",
}


def _key_value(option: str, value: Any) -> Any:
    """The config value of a moved option's value (``--no-sync`` is ``sync = false``)."""
    if option == "--no-sync":
        return False
    if option in ("--payload-com", "--payload-inertia"):
        return _numbers(value, option)
    return str(value) if isinstance(value, Path) else value


def _warn_moved(ctx: click.Context, param: click.Parameter, value: Any) -> Any:
    """One line on stderr when a moved option is given, naming its ``--set`` replacement."""
    from click.core import ParameterSource

    if param.name and ctx.get_parameter_source(param.name) is ParameterSource.COMMANDLINE:
        option = param.opts[0]
        given = "--no-mirror" if option == "--mirror" and value is False else option
        key = MOVED[option]
        from mirrorkit.config import value_text

        shown = value_text(_key_value(option, value))
        table, _, name = key.partition(".")
        click.echo(
            f"mirrorkit: warning: {given} is deprecated and will be removed in the next release; use "
            f"--set {key}={shown} (or [{table}] {name} in the --config file)",
            err=True,
        )
    return value


def _moved(*decls: str, **attrs: Any) -> Callable[[F], F]:
    """A moved option (:data:`MOVED`): hidden, still working, with a deprecation line."""
    return click.option(*decls, hidden=True, callback=_warn_moved, **attrs)


#: ``--force`` and ``--quiet``, in each command's Outputs group.
OUTPUT_HANDLING = (
    click.option("--force", is_flag=True, help="Overwrite existing outputs."),
    click.option("--quiet", "-q", is_flag=True, help="No progress bar or summary on stderr."),
)


def _path_or_flag(option: str, name: str, help_text: str) -> many.Decorator:
    """An output of one log (``--html OUT.html``) that is a flag in a batch (``--html``: per log in
    --out-dir, :func:`many.per_log_flag`)."""
    return click.option(
        option, name, is_flag=False, flag_value=many.PER_LOG, type=click.Path(path_type=Path), help=help_text
    )


def select_options(func: F) -> F:
    """The SELECT options (docs/cli.md), shared by every command that reads a log."""
    return option_group(
        "Input selection",
        click.option("--topic", help="Bag or MCAP topic."),
        click.option("--frame", help="TF child frame (with /tf or /tf_static)."),
        click.option("--parent", help="TF parent frame, with --frame."),
        click.option(
            "--subject",
            help="VICON subject or segment, OptiTrack rigid body (Subject:Segment or either part).",
        ),
        click.option(
            "--markers", help="Comma-separated VICON or OptiTrack markers to fit a rigid body to (3 or more)."
        ),
        click.option(
            "--time",
            "time_source",
            type=click.Choice(["header", "log"]),
            default="header",
            show_default=True,
            help="Stamps from message headers (log time where zero) or the bag's log time.",
        ),
    )(func)


def config_options(func: F) -> F:
    """``--config`` and ``--set``: every parameter, by file or one at a time."""
    return option_group(
        "Config",
        click.option(
            "--config", "config_path", type=click.Path(path_type=Path), help="TOML file of parameters."
        ),
        click.option(
            "--set",
            "settings",
            metavar="TABLE.KEY=VALUE",
            multiple=True,
            help="Set one config key, value in TOML syntax (repeatable): --set upsample.max_gap_s=0.2, "
            "--set ik.torque_limits=true. Over --config; an option of the key's own wins over it. "
            "Keys: docs/cli.md, Config keys.",
        ),
    )(func)


#: The tables each command reads from ``--set`` (and the file: the others are checked, not used).
_SET_TABLES = {
    "upsample": ("upsample",),
    "verify-limits": ("upsample", "limits", "retarget", "robot", "ik", "dynamics", "checks"),
    "render": ("upsample", "limits", "retarget", "robot", "ik", "dynamics", "checks", "render"),
}


def _parse_settings(command: str, items: tuple[str, ...]) -> dict[str, dict[str, Any]]:
    """``--set`` as ``{table: {key: value}}``; a bad one is a usage error (exit 2, one line) naming
    the key (and, for an unknown one, the close ones)."""
    if not items:
        return {}
    from mirrorkit.config import parse_set
    from mirrorkit.errors import UsageError

    try:
        return parse_set(items, _SET_TABLES[command])
    except ConfigError as exc:
        raise UsageError(exc.what, where=f"--set {exc.where}", hint=exc.hint) from None


def limit_options(func: F) -> F:
    """The up-sampler's options (docs/cli.md); None means "from --set, the config file or the default"."""
    franka = FRANKA_CARTESIAN_LIMITS
    return option_group(
        "Limits",
        click.option(
            "--limits",
            "limits_profile",
            type=click.Choice(list(CARTESIAN_PROFILES)),
            help=f"libfranka's published limits: Cartesian {franka['v_max_m_s']:g} m/s, "
            f"{franka['a_max_m_s2']:g} m/s^2, {franka['omega_max_rad_s']:g} rad/s, "
            f"{franka['alpha_max_rad_s2']:g} rad/s^2 (and, for verify-limits, its joint limits).",
        ),
        _key("--omega-max", "omega_max_rad_s", type=float, key="upsample.omega_max_rad_s"),
        _key("--v-max", "v_max_m_s", type=float, key="upsample.v_max_m_s"),
        _key("--max-duration", "max_duration_s", type=float, key="upsample.max_duration_s"),
        _moved("--rate", "rate_hz", type=int),
        _moved("--alpha-max", "alpha_max_rad_s2", type=float),
        _moved("--a-max", "a_max_m_s2", type=float),
        _moved("--method", type=click.Choice(["filtered-slerp", "slerp", "filter"])),
        _moved("--no-sync", "no_sync", is_flag=True),
        _moved("--max-gap", "max_gap_s", type=float),
    )(func)


def robot_options(func: F) -> F:
    """Options of the robot and the retargeting (verify-limits, render)."""
    func = option_group(
        "Retargeting",
        _key("--scale", type=float, key="retarget.scale"),
        _key("--up", type=click.Choice(["z", "y"]), key="retarget.up"),
        _key("--place", type=click.Choice(["none", "auto"]), key="retarget.place"),
        _key(
            "--orientation", type=click.Choice(["full", "scaled", "yaw", "off"]), key="retarget.orientation"
        ),
        _key(
            "--rotation-scale",
            type=float,
            key="retarget.rotation_scale",
            extra=", with scaled or yaw (alone it implies --orientation scaled)",
        ),
        _key("--time-scale", type=float, key="retarget.time_scale"),
        _moved("--mirror/--no-mirror", default=None),
        _moved("--anchor", type=click.Choice(["first", "center"])),
    )(func)
    return option_group(
        "Robot",
        _key("--robot", key="robot.name"),
        _key("--home", key="robot.home", extra=", here comma-separated"),
        _moved("--ee-frame"),
        _moved("--srdf", type=click.Path(path_type=Path)),
        _moved("--payload-mass", "payload_mass_kg", type=float),
        _moved("--payload-com", "payload_com_m"),
        _moved("--payload-inertia", "payload_inertia_kg_m2"),
    )(func)


#: The up-sampler's options, under their ``[upsample]`` keys (``--no-sync`` is ``sync = false``).
UPSAMPLE_KEYS = (
    "rate_hz",
    "omega_max_rad_s",
    "v_max_m_s",
    "alpha_max_rad_s2",
    "a_max_m_s2",
    "method",
    "max_gap_s",
    "max_duration_s",
)
#: The retargeting options, under their ``[retarget]`` keys.
RETARGET_KEYS = ("mirror", "scale", "up", "anchor", "place", "orientation", "rotation_scale", "time_scale")


def _given(values: dict[str, Any]) -> dict[str, Any]:
    """The options the user gave (Click leaves the others None)."""
    return {k: v for k, v in values.items() if v is not None}


def _upsample_overrides(
    kwargs: dict[str, Any], sets: Mapping[str, Mapping[str, Any]]
) -> tuple[dict[str, Any], str | None]:
    """Pop the up-sampler's options from a command's kwargs: those given over ``--set``'s
    ``[upsample]`` keys (option > --set), and the ``--limits`` profile."""
    given = _given({k: kwargs.pop(k) for k in UPSAMPLE_KEYS})
    if kwargs.pop("no_sync"):
        given["sync"] = False
    return {**sets.get("upsample", {}), **given}, kwargs.pop("limits_profile")


def make_selection(kwargs: dict[str, Any]) -> Any:
    """Pop the SELECT options from a command's kwargs into a :class:`mirrorkit.stream.Selection`."""
    from mirrorkit.stream import Selection

    markers = kwargs.pop("markers")
    return Selection(
        topic=kwargs.pop("topic"),
        frame=kwargs.pop("frame"),
        parent=kwargs.pop("parent"),
        subject=kwargs.pop("subject"),
        markers=tuple(m.strip() for m in markers.split(",") if m.strip()) if markers else (),
        time=kwargs.pop("time_source"),
    )


@cloup.group(context_settings={"help_option_names": ["-h", "--help"], "max_content_width": 100})
@click.option("--debug", is_flag=True, help="Show tracebacks of errors.")
@click.version_option(package_name="mirrorkit")
def cli(debug: bool) -> None:
    """Smooth, velocity-limited 1 kHz robot commands from low-rate hand-tracking logs.

    Reads VICON Nexus/Tracker and OptiTrack Motive CSV, ROS 1 and ROS 2 bags and MCAP files; up-samples
    them with the filtered-SLERP method of Weitschat, Dietrich and Vogel.
    """


@cli.command()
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
        inspection = pipeline.inspect(logs[0], selection)
    except MirrorkitError as exc:
        if as_json:
            click.echo(json.dumps({"error": exc.to_json()}, indent=2))
        raise
    if as_json:
        click.echo(json.dumps(inspection.to_json(), indent=2))
    else:
        click.echo(format_info(inspection.to_json()))


def _numbers(text: str | None, option: str) -> tuple[float, ...] | None:
    """Comma-separated numbers of an option, or None when it was not given."""
    if text is None:
        return None
    try:
        return tuple(float(x) for x in text.split(","))
    except ValueError:
        raise click.BadParameter(f"not a list of numbers: {text}", param_hint=option) from None


def _verify_config(
    kwargs: dict[str, Any], config_path: Path | None, sets: Mapping[str, Mapping[str, Any]]
) -> Callable[[Mapping[str, Any]], VerifyConfig]:
    """Pop the options of verify-limits and render from a command's kwargs; return the parameters
    in force (:func:`mirrorkit.config.load_verify`) for a log's own settings (a manifest row's:
    ``config``, the retargeting keys, ``robot``; ``{}`` for none), which override the options.
    Per key: a manifest row's > an option given > ``--set`` > the config file > ``--limits`` > the
    default."""
    from mirrorkit.config import load_verify

    upsample, profile = _upsample_overrides(kwargs, sets)
    home = kwargs.pop("home")
    if home is not None and "," in home:
        home = _numbers(home, "--home")
    srdf = kwargs.pop("srdf")
    robot = {
        "name": kwargs.pop("robot"),
        "ee_frame": kwargs.pop("ee_frame"),
        "srdf": None if srdf is None else str(srdf),
        "home": home,
        "payload_mass_kg": kwargs.pop("payload_mass_kg"),
        "payload_com_m": _numbers(kwargs.pop("payload_com_m"), "--payload-com"),
        "payload_inertia_kg_m2": _numbers(kwargs.pop("payload_inertia_kg_m2"), "--payload-inertia"),
    }
    retarget = {key: kwargs.pop(key) for key in RETARGET_KEYS}

    def config_for(settings: Mapping[str, Any]) -> VerifyConfig:
        own = {key: settings[key] for key in RETARGET_KEYS if key in settings}
        overrides = {
            **{table: values for table, values in sets.items() if table != "render"},
            "upsample": upsample,
            "robot": {
                **sets.get("robot", {}),
                **_given({**robot, "name": settings.get("robot", robot["name"])}),
            },
            "retarget": {**sets.get("retarget", {}), **_given({**retarget, **own})},
        }
        return load_verify(settings.get("config", config_path), overrides, profile=profile)

    return config_for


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


@cli.command()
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

    overrides, profile = _upsample_overrides(kwargs, _parse_settings("upsample", kwargs.pop("settings")))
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
    from mirrorkit import _jit_cache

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


@cli.command("verify-limits")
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
        help="Write the JSON report here (- : stdout).",
    ),
    click.option(
        "--json", "json_report", is_flag=True, help="Print the JSON report to stdout (as --report -)."
    ),
    click.option(
        "--markdown", "markdown_path", type=click.Path(path_type=Path), help="Write a Markdown report here."
    ),
    _path_or_flag(
        "--html",
        "html_path",
        "Write the report as one self-contained HTML file, figures inline; in a batch a flag: "
        "DIR/<log>.report.html.",
    ),
    _path_or_flag(
        "--plots",
        "plots_dir",
        "Write SVG figures into this folder (made if missing), linked from --markdown; in a batch a "
        "flag: DIR/<log>.figures/.",
    ),
    _path_or_flag(
        "--joints-out",
        "joints_path",
        "Write the joint trajectory: OUT.csv, or OUT.mcap (sensor_msgs/JointState on /joint_states); "
        "in a batch a flag: DIR/<log>.joints.csv.",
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
      mirrorkit verify-limits logs/ --out-dir out/ --html --set ik.torque_limits=true

    LOG is a tracker log (retargeted to the robot and up-sampled first) or a CSV written by
    `mirrorkit upsample` (taken as the command as it is). Several logs (or folders of logs) give a
    summary, and with --out-dir DIR/<log>.report.json and .report.md for each.
    """
    from mirrorkit import plots
    from mirrorkit.batch import verify_to_files
    from mirrorkit.report import summary_text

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
    config_for = _verify_config(kwargs, config_path, _parse_settings("verify-limits", kwargs.pop("settings")))
    config = config_for({})
    selection = make_selection(kwargs)
    if many.is_batch(logs, out_dir, scheduler, manifest):
        many.refuse(
            **{
                "--report": report_path,
                "--json": json_report or None,
                "--markdown": markdown_path,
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
        "figures": plots_dir,
    }
    if plots_dir is not None:
        plots.require("--plots")
    if html_path is not None:
        plots.require("--html")
    # One transaction: every output of the run appears at its end, or none does.
    from mirrorkit import _jit_cache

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
        from mirrorkit.report import report_json

        click.echo(report_json(report), nl=False)
    if not quiet:
        click.echo(summary_text(report, outputs), err=True)
    if not passed:
        sys.exit(1)


@cli.command()
@many.logs_argument
@select_options
@robot_options
@limit_options
@config_options
@option_group(
    "Outputs",
    click.option("-o", "--output", type=click.Path(path_type=Path), help="OUT.rrd"),
    *OUTPUT_HANDLING,
    _moved("--3d-rate", "rate_3d_hz", type=float),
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
    from mirrorkit.recording import check_rate_3d
    from mirrorkit.report import checked_part

    sets = _parse_settings("render", kwargs.pop("settings"))
    render_set = sets.get("render", {})
    config_for = _verify_config(kwargs, config_path, sets)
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
        from mirrorkit import _jit_cache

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
    "force",
    "quiet",
    "no_advice",
)


@cli.command()
@click.option(
    "--no-aot", is_flag=True, help="Only numba's cache; skip the ahead-of-time build of upsample's kernels."
)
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

    compile_kernels(aot=not no_aot)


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
                argv += _set_tokens({MOVED[param.opts[0]]: _key_value(param.opts[0], value)})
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
    from mirrorkit.config import value_text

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
    from mirrorkit._memory import map_large_blocks

    map_large_blocks()
    cli(args=debug_first(sys.argv[1:]), prog_name="mirrorkit")
