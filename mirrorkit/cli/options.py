"""The options the commands share, in their help groups (input selection, robot, limits,
retargeting, config, outputs): each option that sets a config key takes its help, unit and default
from :data:`mirrorkit.config.KEYS`; the moved ones still work with a deprecation line; the advanced
ones are left to ``--help-all`` (:class:`Command`); ``--set``; and the options given → the selection
and the parameters of a run."""

from __future__ import annotations

from collections.abc import Callable, Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any, TypeVar

import click
import cloup
from cloup import option_group

from mirrorkit.core.errors import ConfigError
from mirrorkit.core.limit_profiles import CARTESIAN_PROFILES, FRANKA_CARTESIAN_LIMITS

from . import many

if TYPE_CHECKING:
    from mirrorkit.config import VerifyConfig


F = TypeVar("F", bound=Callable[..., Any])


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
            from mirrorkit.config.text import option_help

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


def key_value(option: str, value: Any) -> Any:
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
        from mirrorkit.config.text import value_text

        shown = value_text(key_value(option, value))
        table, _, name = key.partition(".")
        click.echo(
            f"mirrorkit: warning: {given} is deprecated and will be removed in the next release; use "
            f"--set {key}={shown} (or [{table}] {name} in the --config file)",
            err=True,
        )
    return value


def moved(*decls: str, **attrs: Any) -> Callable[[F], F]:
    """A moved option (:data:`MOVED`): hidden, still working, with a deprecation line."""
    return click.option(*decls, hidden=True, callback=_warn_moved, **attrs)


#: The options that ``--help`` leaves to ``--help-all`` (issue 20: a short help, fewer than 25
#: options), by parameter name, in the order the short help's last line names them. They work as
#: ever, without a deprecation line; info's own ``--json`` (``as_json``, its only output) stays.
ADVANCED = (
    "limits_profile",  # --limits
    "omega_max_rad_s",  # --omega-max
    "v_max_m_s",  # --v-max
    "max_duration_s",  # --max-duration
    "home",  # --home
    "rotation_scale",  # --rotation-scale
    "parent",  # --parent
    "time_source",  # --time
    "markdown_path",  # --markdown
    "json_report",  # --json of verify-limits (as --report -)
    "foxglove_path",  # --foxglove
    "scheduler",  # --scheduler
    "skip_existing",  # --skip-existing
)


def _help_all(ctx: click.Context, param: click.Parameter, value: bool) -> None:
    """``--help-all``: the help with every group and every option (but the moved ones), exit 0."""
    if not value or ctx.resilient_parsing:
        return
    command = ctx.command
    assert isinstance(command, Command)
    command.show_advanced(True)
    try:
        click.echo(ctx.get_help(), color=ctx.color)
    finally:
        command.show_advanced(False)
    ctx.exit()


class Command(cloup.Command):
    """A command whose ``--help`` shows the common options and ends with one line naming the
    others (:data:`ADVANCED`, hidden there; a group left with none disappears), and whose eager
    ``--help-all`` prints the help with all of them."""

    def __init__(self, *args: Any, params: list[click.Parameter] | None = None, **attrs: Any) -> None:
        help_all = click.Option(
            ["--help-all"],
            is_flag=True,
            expose_value=False,
            is_eager=True,
            callback=_help_all,
            help="Show all the options and exit.",
        )
        super().__init__(*args, params=[*(params or []), help_all], **attrs)
        self.advanced = sorted(
            (p for p in self.params if isinstance(p, click.Option) and p.name in ADVANCED),
            key=lambda p: ADVANCED.index(p.name or ""),
        )
        self.show_advanced(False)

    def show_advanced(self, shown: bool) -> None:
        """Show the advanced options in the help (``--help-all``) or hide them (``--help``)."""
        for option in self.advanced:
            option.hidden = not shown
        for group in self.option_groups:
            if any(option in self.advanced for option in group):
                group.hidden = all(option.hidden for option in group)

    def format_epilog(self, ctx: click.Context, formatter: click.HelpFormatter) -> None:
        super().format_epilog(ctx, formatter)
        hidden = [option.opts[0] for option in self.advanced if option.hidden]
        if hidden:
            named = ", ".join(hidden[:2]) + (", …" if len(hidden) > 2 else "")
            formatter.write_paragraph()
            formatter.write_text(f"{len(hidden)} more options ({named}): mirrorkit {self.name} --help-all")


#: ``--force`` and ``--quiet``, in each command's Outputs group.
OUTPUT_HANDLING = (
    click.option("--force", is_flag=True, help="Overwrite existing outputs."),
    click.option("--quiet", "-q", is_flag=True, help="No progress bar or summary on stderr."),
)


def path_or_flag(option: str, name: str, help_text: str) -> many.Decorator:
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
            "--set robot.payload_mass_kg=1. Over --config; an option of the key's own wins over it. "
            "Keys: docs/cli.md, Config keys.",
        ),
    )(func)


#: The tables each command reads from ``--set`` (and the file: the others are checked, not used).
_SET_TABLES = {
    "upsample": ("upsample",),
    "verify-limits": ("upsample", "limits", "retarget", "robot", "ik", "dynamics", "checks"),
    "render": ("upsample", "limits", "retarget", "robot", "ik", "dynamics", "checks", "render"),
}


def parse_settings(command: str, items: tuple[str, ...]) -> dict[str, dict[str, Any]]:
    """``--set`` as ``{table: {key: value}}``; a bad one is a usage error (exit 2, one line) naming
    the key (and, for an unknown one, the close ones)."""
    if not items:
        return {}
    from mirrorkit.config.text import parse_set
    from mirrorkit.core.errors import UsageError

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
        moved("--rate", "rate_hz", type=int),
        moved("--alpha-max", "alpha_max_rad_s2", type=float),
        moved("--a-max", "a_max_m_s2", type=float),
        moved("--method", type=click.Choice(["filtered-slerp", "slerp", "filter"])),
        moved("--no-sync", "no_sync", is_flag=True),
        moved("--max-gap", "max_gap_s", type=float),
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
        moved("--mirror/--no-mirror", default=None),
        moved("--anchor", type=click.Choice(["first", "center"])),
    )(func)
    return option_group(
        "Robot",
        _key("--robot", key="robot.name"),
        _key("--home", key="robot.home", extra=", here comma-separated"),
        moved("--ee-frame"),
        moved("--srdf", type=click.Path(path_type=Path)),
        moved("--payload-mass", "payload_mass_kg", type=float),
        moved("--payload-com", "payload_com_m"),
        moved("--payload-inertia", "payload_inertia_kg_m2"),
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


def upsample_overrides(
    kwargs: dict[str, Any], sets: Mapping[str, Mapping[str, Any]]
) -> tuple[dict[str, Any], str | None]:
    """Pop the up-sampler's options from a command's kwargs: those given over ``--set``'s
    ``[upsample]`` keys (option > --set), and the ``--limits`` profile."""
    given = _given({k: kwargs.pop(k) for k in UPSAMPLE_KEYS})
    if kwargs.pop("no_sync"):
        given["sync"] = False
    return {**sets.get("upsample", {}), **given}, kwargs.pop("limits_profile")


def make_selection(kwargs: dict[str, Any]) -> Any:
    """Pop the SELECT options from a command's kwargs into a :class:`mirrorkit.core.stream.Selection`."""
    from mirrorkit.core.stream import Selection

    markers = kwargs.pop("markers")
    return Selection(
        topic=kwargs.pop("topic"),
        frame=kwargs.pop("frame"),
        parent=kwargs.pop("parent"),
        subject=kwargs.pop("subject"),
        markers=tuple(m.strip() for m in markers.split(",") if m.strip()) if markers else (),
        time=kwargs.pop("time_source"),
    )


def _numbers(text: str | None, option: str) -> tuple[float, ...] | None:
    """Comma-separated numbers of an option, or None when it was not given."""
    if text is None:
        return None
    try:
        return tuple(float(x) for x in text.split(","))
    except ValueError:
        raise click.BadParameter(f"not a list of numbers: {text}", param_hint=option) from None


def verify_config(
    kwargs: dict[str, Any], config_path: Path | None, sets: Mapping[str, Mapping[str, Any]]
) -> Callable[[Mapping[str, Any]], VerifyConfig]:
    """Pop the options of verify-limits and render from a command's kwargs; return the parameters
    in force (:func:`mirrorkit.config.load_verify`) for a log's own settings (a manifest row's:
    ``config``, the retargeting keys, ``robot``; ``{}`` for none), which override the options.
    Per key: a manifest row's > an option given > ``--set`` > the config file > ``--limits`` > the
    default."""
    from mirrorkit.config import load_verify

    upsample, profile = upsample_overrides(kwargs, sets)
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
