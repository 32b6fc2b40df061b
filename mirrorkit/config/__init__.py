"""Parameters: one TOML file holds them all; ``--set TABLE.KEY=VALUE`` and options override it.

:func:`load_upsample` (``mirrorkit upsample``) and :func:`load_verify` (``verify-limits``,
``render``) own the precedence, key by key: the overrides > the config file > a profile
(``--limits franka``) > the dataclass's default. The command line passes as overrides the options
the user gave over the ``--set`` values (:func:`mirrorkit.config.text.parse_set`): an option >
``--set`` > the file.

The file has one table per stage, whose keys are the fields of that stage's parameter dataclass::

    [upsample]            # mirrorkit.upsampling.params.UpsampleParams
    omega_max_rad_s = 2.0
    v_max_m_s = 1.0

    [robot]               # robot name/URDF, ee_frame, home, limits overrides (verify-limits)

Unknown tables or keys are errors (a typo must not silently fall back to a default). Every key has a
type, a range, a unit and a meaning in one place (:data:`KEYS`; its default is its dataclass
field's, :func:`default`), from which the check, the options' help and the table of docs/cli.md
(:mod:`mirrorkit.config.text`) are made; a value outside it is an error naming the key, whichever
command reads the file and whether the value comes from the file, ``--set``, an option or
:func:`mirrorkit.load_config`.

The IK's and the dynamics' parameters (:class:`mirrorkit.motion.ik.IKParams`,
:class:`mirrorkit.robot.dynamics.ImpedanceParams`) are imported where the verify tables are read:
their modules load pinocchio and numba (~0.45 s), which ``upsample`` and ``info`` do without.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, TypeVar

import numpy as np

from mirrorkit.core.errors import ConfigError
from mirrorkit.core.limit_profiles import (
    CARTESIAN_PROFILES,
    JOINT_PROFILES,
    LIMIT_RANGES,
    SINGULARITY_FAIL,
    SINGULARITY_WARN,
)
from mirrorkit.motion import retarget
from mirrorkit.robot.payload import Payload
from mirrorkit.upsampling.params import METHODS, UpsampleParams

if TYPE_CHECKING:
    from mirrorkit.motion.ik import IKParams
    from mirrorkit.motion.retarget import Calibration
    from mirrorkit.robot.dynamics import ImpedanceParams

T = TypeVar("T")

SECTIONS = ("upsample", "retarget", "robot", "limits", "ik", "dynamics", "checks", "render")


@dataclass(frozen=True)
class Key:
    """The type and range of one config key.

    Attributes:
        kind: ``"number"`` (finite, int or float), ``"integer"``, ``"bool"``, ``"text"``, ``"texts"``
            (a list of texts),
            ``"numbers"`` (a list of numbers), ``"number|numbers"`` (one for every joint or one per
            joint), ``"text|numbers"``, or ``"choice"``.
        low, high: The range of each number (inclusive).
        unit: For messages and docs.
        optional: The key may be left out (its default is "none").
        length: The length a list must have, or 0 for any (1 to :data:`MAX_LIST`).
        choices: The values of a ``"choice"``.
        inf: ``inf`` is allowed too (it switches the limit off).
        help: What the key sets, a phrase for the options' help and docs/cli.md.
        unset: What a default of None means (``"the whole log"``).
    """

    kind: str
    low: float = -math.inf
    high: float = math.inf
    unit: str = ""
    optional: bool = False
    length: int = 0
    choices: tuple[str, ...] = ()
    inf: bool = False
    help: str = ""
    unset: str = "none"

    def describe(self) -> str:
        """The type and range in words, e.g. ``a number from 1e-06 to 1000 [m/s]``."""
        if self.kind == "choice":
            text = "one of " + ", ".join(self.choices)
        else:
            text = " or ".join(_WORDS[k].format(n=self.length or "") for k in self.kind.split("|"))
            text = text.replace("  ", " ")
            if any(k in {"number", "integer", "numbers"} for k in self.kind.split("|")):
                text += f" from {self.low:g} to {self.high:g}" + (" or inf" if self.inf else "")
                text += f" [{self.unit}]" if self.unit else ""
        return text + (" (or left out)" if self.optional else "")


_WORDS = {
    "number": "a number",
    "integer": "a whole number",
    "bool": "true or false",
    "text": "a name",
    "numbers": "a list of {n} numbers",
    "texts": "a list of names",
}


#: Longest list a key may hold (joints of an arm).
MAX_LIST = 64
#: The longest text value [characters]: a name or a path (PATH_MAX is 4,096 bytes; a longer one
#: cannot be opened, a shorter one in practice).
MAX_TEXT = 1024

_POS = 1e-6  # the smallest limit or gain that makes sense, in any of the units below


def _n(low: float, high: float, unit: str = "", **kw: Any) -> Key:
    return Key("number", low, high, unit, **kw)


_LIMIT_HELP = {
    "q_min": "lower position limits",
    "q_max": "upper position limits",
    "dq_max": "joint velocity limits",
    "ddq_max": "joint acceleration limits",
    "dddq_max": "joint jerk limits",
    "tau_max": "joint torque limits",
    "dtau_max": "joint torque-rate limits",
}

#: Every key of every table: its type, range, unit and meaning: the one home of each tunable (its
#: default is the field's of the table's dataclass, :func:`default`). The config check, the help of
#: the options that set a key and the table of docs/cli.md ("Config keys") are made from it. Ranges
#: are wide (they catch nonsense: NaN, a negative limit, a unit slip by 10⁶, work without end), not
#: tuning advice.
KEYS: dict[str, dict[str, Key]] = {
    "upsample": {
        "rate_hz": Key("integer", 1, 100_000, "Hz", help="output rate; must divide 1e9"),
        "omega_max_rad_s": _n(_POS, 1e3, "rad/s", help="angular speed limit of the command"),
        "v_max_m_s": _n(_POS, 1e3, "m/s", help="linear speed limit of the command"),
        "alpha_max_rad_s2": _n(_POS, 1e6, "rad/s^2", optional=True, help="angular acceleration limit"),
        "a_max_m_s2": _n(_POS, 1e6, "m/s^2", optional=True, help="linear acceleration limit"),
        "method": Key(
            "choice",
            choices=METHODS,
            help="both stages, SLERP only, or the filter on the raw targets",
        ),
        "sync": Key("bool", help="position and orientation arrive together"),
        "K": _n(_POS, 1e6, "1/s", help="filter stiffness (docs/algorithm.md)"),
        "tau": _n(_POS, 1e3, "s", help="filter time scale"),
        "D": _n(_POS, 1e6, help="filter damping, at least sqrt(4 K tau)"),
        "outlier_speed_m_s": _n(_POS, 1e6, "m/s", inf=True, help="a faster jump is rejected as an outlier"),
        "outlier_rate_rad_s": _n(_POS, 1e6, "rad/s", inf=True, help="the same for the rotation"),
        "initial_period_s": _n(_POS, 10.0, "s", help="sample period assumed before the first interval"),
        "max_gap_s": _n(1e-3, 1e6, "s", help="longest stretch without data that is filled (Bounds)"),
        "max_duration_s": _n(
            1e-3,
            1e9,
            "s",
            optional=True,
            unset="the whole log",
            help="up-sample only the first this many seconds",
        ),
        "max_samples": Key("integer", 1, 1e9, help="most output samples of one run (Bounds)"),
    },
    "retarget": {
        "mode": Key(
            "choice", choices=retarget.MODES, help="displacements from the start, or poses as they are"
        ),
        "q_base_tracker": Key("numbers", -1.0, 1.0, length=4, help="tracker-to-base rotation (w, x, y, z)"),
        "p_base_tracker": Key("numbers", -1e3, 1e3, "m", length=3, help="tracker origin in the base frame"),
        "scale": _n(*retarget.SCALE_RANGE, help="factor on the hand's displacements"),
        "mirror": Key("bool", help="mirror the motion (operator facing the robot)"),
        "facing_axis": Key("numbers", -1e3, 1e3, length=3, help="direction from the robot to the operator"),
        "q_hand_tool": Key("numbers", -1.0, 1.0, length=4, help="tool orientation in the hand frame"),
        "p_hand_tool": Key("numbers", -1e3, 1e3, "m", length=3, help="tool origin in the hand frame"),
        "up": Key("choice", choices=retarget.UP_AXES, help="the tracker's vertical axis"),
        "anchor": Key(
            "choice", choices=retarget.ANCHORS, help="hand position put at home: first sample or centre"
        ),
        "anchor_offset": Key(
            "numbers",
            -retarget.ANCHOR_OFFSET_MAX_M,
            retarget.ANCHOR_OFFSET_MAX_M,
            "m",
            length=3,
            help="where the anchor sits from the tool's home, base frame",
        ),
        "place": Key(
            "choice",
            choices=retarget.PLACEMENTS,
            help="auto: the offset and turn where the arm is best conditioned",
        ),
        "orientation": Key(
            "choice",
            choices=retarget.ORIENTATIONS,
            help="hand rotation: all, scaled, about the vertical, none",
        ),
        "rotation_scale": _n(*retarget.ROTATION_SCALE_RANGE, help="factor on the rotation angle"),
        "time_scale": _n(*retarget.TIME_SCALE_RANGE, help="replay the log this many times slower"),
    },
    "robot": {
        "name": Key("text", help="the arm: panda, xarm7, ur5, or a URDF file"),
        "ee_frame": Key("text", optional=True, unset="the built-in robot's", help="tool frame of the URDF"),
        "srdf": Key(
            "text",
            optional=True,
            unset="the built-in robot's, or beside the URDF",
            help="SRDF file with the named home state",
        ),
        "home": Key(
            "text|numbers",
            -1e3,
            1e3,
            "rad",
            optional=True,
            unset="the SRDF's, else the best conditioned",
            help="an SRDF state name or one value per joint",
        ),
        "limits_profile": Key(
            "choice",
            choices=JOINT_PROFILES,
            optional=True,
            unset="franka for the Panda, else urdf",
            help="joint limits: URDF or libfranka",
        ),
        "payload_mass_kg": _n(_POS, 1e3, "kg", optional=True, help="mass the tool carries"),
        "payload_com_m": Key(
            "numbers", -10.0, 10.0, "m", optional=True, length=3, help="its centre of mass, tool frame"
        ),
        "payload_inertia_kg_m2": Key(
            "numbers",
            -1e3,
            1e3,
            "kg*m^2",
            optional=True,
            length=9,
            help="its inertia about the centre of mass, column-major",
        ),
        "mesh_dirs": Key(
            "texts",
            optional=True,
            unset="none: the URDF's folder and package only",
            help="more folders the recording may take URDF meshes from",
        ),
    },
    "limits": {
        key: Key("number|numbers", low, high, unit, help=_LIMIT_HELP[key])
        for key, (low, high, unit) in LIMIT_RANGES.items()
    },
    "ik": {
        "iterations": Key("integer", 1, 50, help="Gauss-Newton steps per sample"),
        "rotation_weight_m_per_rad": _n(_POS, 1e3, "m/rad", help="weight of the orientation error"),
        "damping_max_m": _n(1e-9, 10.0, "m", help="damping at a singularity"),
        "singular_region_m": _n(1e-9, 10.0, "m", help="singular value below which damping starts"),
        "null_gain_per_s": _n(0.0, 1e4, "1/s", help="gain of the null-space pull toward home"),
        "limit_gain_per_s": _n(0.0, 1e4, "1/s", help="gain of the push out of the limit margin"),
        "limit_margin_rad": _n(0.0, 1.0, "rad", help="margin inside each position limit"),
        "static_iterations": Key("integer", 1, 10_000, help="iterations of the first sample's static solve"),
        "static_step_rad": _n(_POS, 10.0, "rad", help="largest joint step of that solve"),
        "tolerance_m": _n(0.0, 1e-3, "m", help="error below which a sample has converged"),
        "tracking_frequency_rad_s": _n(_POS, 1e4, "rad/s", help="the catch-up loop's frequency"),
        "null_acceleration_rad_s2": _n(
            _POS, 1e6, "rad/s^2", help="largest acceleration of the null-space pull"
        ),
        "tracking_acceleration_max": _n(_POS, 1e6, "m/s^2", help="largest acceleration the catch-up asks"),
        "residual_tol_mm": _n(_POS, 1e6, "mm", help="residual above which a sample is not reached"),
        "residual_tol_deg": _n(_POS, 180.0, "deg", help="the same for the orientation"),
        "torque_limits": Key("bool", help="the joint motion keeps the torque limits too"),
    },
    "dynamics": {
        "stiffness": Key(
            "numbers",
            _POS,
            1e9,
            "N*m/rad",
            optional=True,
            unset="from natural_frequency_rad_s",
            help="impedance stiffness per joint",
        ),
        "damping": Key(
            "numbers",
            0.0,
            1e9,
            "N*m*s/rad",
            optional=True,
            unset="from damping_ratio",
            help="impedance damping per joint",
        ),
        "natural_frequency_rad_s": _n(1e-3, 1e4, "rad/s", help="natural frequency of the default gains"),
        "damping_ratio": _n(1e-3, 100.0, help="damping ratio of the default damping"),
        "feedforward": Key("bool", help="add the motion's inverse-dynamics torque"),
        "substeps": Key(
            "integer",
            1,
            100,
            optional=True,
            unset="the fewest that are stable",
            help="integration substeps per sample",
        ),
        "max_lag_s": _n(1e-3, 60.0, "s", help="longest time lag searched for"),
    },
    "checks": {
        "joint_margin_rad": _n(0.0, 1.0, "rad", help="a joint closer to a limit fails joint_position"),
        "ik_residual_mm": _n(_POS, 1e6, "mm", help="largest IK residual that passes"),
        "ik_residual_deg": _n(_POS, 180.0, "deg", help="the same for the orientation"),
        "tracking_error_mm": _n(_POS, 1e6, "mm", help="largest tracking error of the simulated arm"),
        "tracking_error_deg": _n(_POS, 180.0, "deg", help="the same for the orientation"),
        "singularity_warn": _n(1.0, 1e12, help="condition number that warns"),
        "singularity_fail": _n(1.0, 1e12, help="condition number that fails"),
    },
    "render": {
        "rate_3d_hz": _n(0.01, 1e6, "Hz", help="rate of the 3D transforms (plots keep every sample)"),
    },
}


#: The tables whose defaults are the fields of a dataclass (:func:`default`); ``[limits]`` has the
#: robot's (its URDF, or libfranka's for the Panda).
def _table_class(table: str) -> type | None:
    if table == "upsample":
        return UpsampleParams
    if table == "ik":
        from mirrorkit.motion.ik import IKParams  # pinocchio and numba: see the module's docstring

        return IKParams
    if table == "dynamics":
        from mirrorkit.robot.dynamics import ImpedanceParams  # pinocchio: see the module's docstring

        return ImpedanceParams
    return {"retarget": retarget.Calibration, "robot": RobotSpec, "checks": CheckParams}.get(table)


#: The default of ``[render] rate_3d_hz`` (mirrorkit.reporting.rerun_layout.DEFAULT_RATE_3D_HZ; a test
#: holds them equal, so that ``--help`` need not load the recording's module).
RATE_3D_DEFAULT_HZ = 100.0


def default(table: str, key: str) -> Any:
    """The default of a key: its dataclass field's (None: "not set", see :attr:`Key.unset`), or None
    for ``[limits]`` (the robot's)."""
    if table == "render":
        return RATE_3D_DEFAULT_HZ
    cls = _table_class(table)
    if cls is None:
        return None
    field = {f.name: f for f in dataclasses.fields(cls)}[key]
    return field.default


def load_config(path: str | Path | None) -> dict[str, dict[str, Any]]:
    """Read a TOML config file into ``{section: {key: value}}`` (empty without a file); every key
    of every table is checked against :data:`KEYS`, whichever command reads it.

    Raises:
        ConfigError: unreadable file, TOML syntax error, an unknown section or key, or a value of
            the wrong type or out of range (the message names the key).
    """
    if path is None:
        return {}
    p = Path(path)
    try:
        if p.exists() and not p.is_file():
            raise ConfigError("config is not a regular file", path=p, hint="pass a .toml file")
        data = tomllib.loads(p.read_text(encoding="utf-8-sig"))
    except OSError as exc:
        raise ConfigError(f"cannot read config: {exc.strerror}", path=p, hint="check the path") from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise ConfigError(f"not valid TOML: {exc}", path=p, hint="check the syntax") from None
    except RecursionError:
        raise ConfigError("not valid TOML: nested too deeply", path=p, hint="check the syntax") from None
    for key, value in data.items():
        if key not in SECTIONS or not isinstance(value, dict):
            raise ConfigError(
                f"unknown section [{key}]" if key not in SECTIONS else f"{key} must be a [table]",
                path=p,
                hint="sections are " + ", ".join(f"[{s}]" for s in SECTIONS),
            )
        for name, item in value.items():
            check_value(key, name, item, path=p)
    return data


def check_value(section: str, key: str, value: Any, *, path: str | Path | None = None) -> Any:
    """Check one value against :data:`KEYS` (None means "left out"); lists come back as tuples.

    Raises:
        ConfigError: unknown key, wrong type, non-finite or out of range.
    """
    keys = KEYS[section]
    where = f"[{section}] {key}" if path is not None else key
    if key not in keys:
        raise ConfigError(
            f"unknown key {key!r} in [{section}]", path=path, hint="known keys: " + ", ".join(sorted(keys))
        )
    spec = keys[key]
    if value is None:
        if spec.optional:
            return None
        raise ConfigError(f"{where} must be given", path=path, hint=f"it is {spec.describe()}")
    kinds = spec.kind.split("|")
    for kind in kinds:
        ok, out = _as(kind, value, spec)
        if ok:
            return out
    shown = repr(value)
    if len(shown) > 80:
        shown = f"{shown[:60]}... ({len(shown):,} characters)"
    raise ConfigError(f"{where} must be {spec.describe()}, got {shown}", path=path)


def _number_ok(x: Any, spec: Key, integer: bool) -> bool:
    if isinstance(x, bool) or not isinstance(x, (int, float)) or (integer and not isinstance(x, int)):
        return False
    if spec.inf and x == math.inf:
        return True
    return math.isfinite(x) and spec.low <= x <= spec.high


def _as(kind: str, value: Any, spec: Key) -> tuple[bool, Any]:
    if kind in {"number", "integer"}:
        return _number_ok(value, spec, kind == "integer"), value
    if kind == "bool":
        return isinstance(value, bool), value
    if kind == "text":  # a name or a path: one a file system can hold (no NUL or control character)
        return isinstance(value, str) and 0 < len(value) <= MAX_TEXT and value.isprintable(), value
    if kind == "choice":
        return value in spec.choices, value
    if kind == "texts":
        ok = isinstance(value, (list, tuple)) and 1 <= len(value) <= MAX_LIST
        return ok and all(_as("text", x, spec)[0] for x in value), tuple(value) if ok else value
    if kind == "numbers":
        if not isinstance(value, (list, tuple)) or not 1 <= len(value) <= MAX_LIST:
            return False, value
        if spec.length and len(value) != spec.length:
            return False, value
        return all(_number_ok(x, spec, False) for x in value), tuple(value)
    raise AssertionError(f"unknown kind {kind}")


def section(
    name: str, config: dict[str, dict[str, Any]], overrides: dict[str, Any], *, path: str | Path | None = None
) -> dict[str, Any]:
    """The values of one table, the non-None ``overrides`` on top, each checked against :data:`KEYS`
    (an error names the file only for a value that comes from it).

    Raises:
        ConfigError: as :func:`check_value`.
    """
    given = {k: v for k, v in overrides.items() if v is not None}
    values = {**config.get(name, {}), **given}
    return {k: check_value(name, k, v, path=None if k in given else path) for k, v in values.items()}


def build(
    cls: type[T],
    section_name: str,
    config: dict[str, dict[str, Any]],
    overrides: dict[str, Any],
    *,
    path: str | Path | None = None,
    base: dict[str, Any] | None = None,
) -> T:
    """Make ``cls`` (a dataclass) from ``base`` (a profile), the config's ``section_name``, then the
    non-None ``overrides``, each overriding the one before.

    Raises:
        ConfigError: a key that ``cls`` does not have, a value out of :data:`KEYS`, or values ``cls``
            rejects.
    """
    known = {f.name for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
    for key in config.get(section_name, {}):
        if key not in known:
            raise ConfigError(
                f"unknown key {key!r} in [{section_name}]",
                path=path,
                hint="known keys: " + ", ".join(sorted(known)),
            )
    values = {**(base or {}), **section(section_name, config, overrides, path=path)}
    prefix = f"[{section_name}] " if path is not None else ""
    try:
        return cls(**values)
    except ConfigError as exc:
        raise ConfigError(prefix + exc.what, path=path, where=exc.place, hint=exc.hint) from None
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{prefix}{exc}", path=path) from None


# ---------------------------------------------------------------------------------------------
# The parameters of the commands


@dataclass(frozen=True)
class RobotSpec:
    """Which arm, and how (the ``[robot]`` table; limit overrides are the ``[limits]`` table).

    Attributes:
        name: ``"panda"``, ``"xarm7"``, ``"ur5"`` or a URDF file.
        ee_frame: Tool frame (default per built-in robot).
        srdf: SRDF file with named states.
        home: SRDF state name or one value per joint [rad].
        limits_profile: ``"urdf"`` or ``"franka"`` (default ``franka`` for the Panda).
        payload_mass_kg, payload_com_m, payload_inertia_kg_m2: What the tool carries, as libfranka's
            ``setLoad`` takes it but in the tool frame (:class:`mirrorkit.robot.payload.Payload`): mass
            [kg], centre of mass (3,) [m], inertia about it (9,), column-major [kg·m²]; no mass,
            no payload.
        mesh_dirs: Folders the URDF's meshes may come from too, for ``render`` (besides the URDF's
            folder and package: docs/reliability.md); a relative one from the working directory.
    """

    name: str = "panda"
    ee_frame: str | None = None
    srdf: str | None = None
    home: str | tuple[float, ...] | None = None
    limits_profile: str | None = None
    payload_mass_kg: float | None = None
    payload_com_m: tuple[float, ...] | None = None
    payload_inertia_kg_m2: tuple[float, ...] | None = None
    mesh_dirs: tuple[str, ...] | None = None

    def __post_init__(self) -> None:
        self.payload  # noqa: B018 -- checks the payload's values now, where the config is named

    @property
    def payload(self) -> Payload | None:
        """The payload of these keys, or None."""
        return Payload.from_values(self.payload_mass_kg, self.payload_com_m, self.payload_inertia_kg_m2)


@dataclass(frozen=True)
class CheckParams:
    """Thresholds of the checks that have no robot limit (the ``[checks]`` table).

    Attributes:
        joint_margin_rad: A joint closer than this to a position limit fails ``joint_position`` [rad].
        ik_residual_mm, ik_residual_deg: Largest IK residual that passes [mm], [deg].
        tracking_error_mm, tracking_error_deg: Largest tracking error of the simulated arm [mm], [deg].
        singularity_warn, singularity_fail: Condition number of the Jacobian (MoveIt Servo: 17, 30).
    """

    joint_margin_rad: float = 0.01
    ik_residual_mm: float = 1.0
    ik_residual_deg: float = 1.0
    tracking_error_mm: float = 10.0
    tracking_error_deg: float = 5.0
    singularity_warn: float = SINGULARITY_WARN
    singularity_fail: float = SINGULARITY_FAIL


@dataclass(frozen=True)
class VerifyConfig:
    """Every parameter of ``verify-limits`` (and ``render``).

    ``part_asked``: ``max_duration_s`` was given as an option (``--max-duration``), not only by the
    config file: then a check of the log's first part is what the user asked for, and
    ``input_coverage`` counts against that part; else against the whole log.
    """

    upsample: UpsampleParams
    calibration: Calibration
    robot: RobotSpec
    limit_overrides: dict[str, Any]
    ik: IKParams
    impedance: ImpedanceParams
    checks: CheckParams
    part_asked: bool = False

    def to_json(self) -> dict[str, Any]:
        return jsonable(
            {
                "upsample": dataclasses.asdict(self.upsample),
                "retarget": dataclasses.asdict(self.calibration),
                # mesh_dirs only where given: it changes no number of the report.
                "robot": {
                    k: v
                    for k, v in dataclasses.asdict(self.robot).items()
                    if v is not None or k != "mesh_dirs"
                },
                "limits": self.limit_overrides,
                "ik": dataclasses.asdict(self.ik),
                "dynamics": dataclasses.asdict(self.impedance),
                "checks": dataclasses.asdict(self.checks),
            }
        )


def jsonable(value: Any) -> Any:
    """Tuples → lists, numpy scalars → Python numbers, inf/NaN → strings: plain JSON."""
    if isinstance(value, dict):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return jsonable(value.tolist())
    if isinstance(value, (np.bool_, bool)):
        return bool(value)
    if isinstance(value, (np.integer, int)):
        return int(value)
    if isinstance(value, (np.floating, float)):
        v = float(value)
        return v if np.isfinite(v) else str(v)
    return value


#: The tables :func:`load_verify` takes overrides for, in the order it builds them (so that of
#: two bad values the same one is named first, whichever way the parameters are given).
VERIFY_TABLES = ("upsample", "limits", "retarget", "robot", "ik", "dynamics", "checks")

Overrides = Mapping[str, Any]


def load_upsample(
    path: str | Path | None, overrides: Overrides | None = None, *, profile: str | None = None
) -> UpsampleParams:
    """The up-sampler's parameters (``mirrorkit upsample``): per key, ``overrides`` > the config
    file's ``[upsample]`` table > ``profile`` > the default. Every table of the file is checked,
    whichever command reads it.

    Args:
        path: The TOML file, or None.
        overrides: ``{key: value}`` of ``[upsample]`` keys, the options the user gave (a None
            value counts as not given).
        profile: A Cartesian profile (:data:`mirrorkit.core.limit_profiles.CARTESIAN_PROFILES`), or None.

    Raises:
        ConfigError: as :func:`load_config`; an override out of :data:`KEYS`, an unknown profile,
            or values :class:`~mirrorkit.upsampling.params.UpsampleParams` rejects.
    """
    return _upsample_params(load_config(path), path, overrides or {}, profile)


def _upsample_params(
    config: dict[str, dict[str, Any]], path: str | Path | None, overrides: Overrides, profile: str | None
) -> UpsampleParams:
    if profile is not None and profile not in CARTESIAN_PROFILES:
        raise ConfigError(
            f"unknown profile {profile!r}", hint="known profiles: " + ", ".join(CARTESIAN_PROFILES)
        )
    base = dict(CARTESIAN_PROFILES[profile]) if profile is not None else None
    return build(UpsampleParams, "upsample", config, dict(overrides), path=path, base=base)


def load_verify(
    path: str | Path | None,
    overrides: Mapping[str, Overrides] | None = None,
    *,
    profile: str | None = None,
) -> VerifyConfig:
    """Every parameter of ``verify-limits`` and ``render``: per key, ``overrides`` > the config
    file > ``profile`` > the default.

    Args:
        path: The TOML file, or None.
        overrides: ``{table: {key: value}}`` for the tables of :data:`VERIFY_TABLES`, the options
            the user gave (a None value counts as not given).
        profile: ``--limits``: a Cartesian profile for the up-sampler, and the same name as the
            arm's ``limits_profile`` (over the file's).

    A ``rotation_scale`` override without an ``orientation`` one implies the file's orientation,
    or ``"scaled"``.

    Raises:
        ConfigError: as :func:`load_upsample`, for every table.
        ValueError: ``overrides`` names a table that is not in :data:`VERIFY_TABLES`.
    """
    # pinocchio and numba: see the module's docstring
    from mirrorkit.motion.ik import IKParams
    from mirrorkit.robot.dynamics import ImpedanceParams

    given = dict(overrides or {})
    unknown = sorted(set(given) - set(VERIFY_TABLES))
    if unknown:
        raise ValueError(f"overrides for unknown tables {unknown}; the tables are {VERIFY_TABLES}")
    config = load_config(path)
    params = _upsample_params(config, path, given.get("upsample", {}), profile)
    limits = section("limits", config, dict(given.get("limits", {})), path=path)
    calibration = dict(given.get("retarget", {}))
    if calibration.get("rotation_scale") is not None and calibration.get("orientation") is None:
        calibration["orientation"] = config.get("retarget", {}).get("orientation", "scaled")
    robot = {**given.get("robot", {}), **({} if profile is None else {"limits_profile": profile})}
    return VerifyConfig(
        upsample=params,
        calibration=build(retarget.Calibration, "retarget", config, calibration, path=path),
        robot=build(RobotSpec, "robot", config, robot, path=path),
        limit_overrides=dict(limits),
        ik=build(IKParams, "ik", config, dict(given.get("ik", {})), path=path),
        impedance=build(ImpedanceParams, "dynamics", config, dict(given.get("dynamics", {})), path=path),
        checks=build(CheckParams, "checks", config, dict(given.get("checks", {})), path=path),
        part_asked=given.get("upsample", {}).get("max_duration_s") is not None,
    )
