"""The robot arm: a Pinocchio model reduced to the joints that move the tool, its home and its limits.

:func:`load_robot` builds a :class:`Robot` from a built-in name (``"panda"``, ``"xarm7"``, ``"ur5"``,
found in the installed ``example-robot-data`` distribution through its metadata) or from any URDF
file. Joints that do not move the tool frame (the Panda's fingers, another branch of the tree) are
locked at the home configuration (``pinocchio.buildReducedModel``), so the model is the serial chain
from the base to the tool. The base frame is the URDF's root link.
"""

from __future__ import annotations

import importlib.metadata
from collections import Counter
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import pinocchio as pin

from mirrorkit import _kinematics_kernel
from mirrorkit._kinematics_kernel import KinematicChain
from mirrorkit._stderr import native_stderr
from mirrorkit.config import KEYS
from mirrorkit.errors import ConfigError, ModelError, NotWithinLimits
from mirrorkit.limit_profiles import FRANKA_JOINT_LIMITS, JOINT_PROFILES
from mirrorkit.payload import Payload, attach
from mirrorkit.robot_xml import RobotXml, check_srdf_states, read_robot_xml, urdfdom_complaint

FloatArray = npt.NDArray[np.float64]

ERD_DISTRIBUTION = "example-robot-data"

# A URDF has no acceleration or jerk limits; these are MoveIt's defaults for a joint without them
# (trajectory_processing/ruckig_traj_smoothing.cpp): 10 rad/s², 1000 rad/s³. Override them in the
# [limits] table with the arm's own figures.
URDF_DEFAULT_DDQ_MAX = 10.0
URDF_DEFAULT_DDDQ_MAX = 1000.0

#: The fewest joints an arm may have: the IK follows a 6-D pose, and its Jacobian J·Jᵀ (6 × 6) is
#: singular everywhere with fewer.
MIN_JOINTS = 6

LIMIT_KEYS = ("q_min", "q_max", "dq_max", "ddq_max", "dddq_max", "tau_max", "dtau_max")

# Named SRDF states tried, in this order, when no home is given.
_HOME_STATES = ("default", "home", "ready", "neutral")
#: Without a home given or named in an SRDF, the home is the best conditioned of this many
#: configurations within the joint limits (:func:`conditioned_home`).
HOME_CANDIDATES = 512


@dataclass(frozen=True)
class _Builtin:
    urdf: str
    srdf: str | None
    ee_frame: str
    home: str | tuple[float, ...]
    profile: str


# Paths relative to the distribution's share/example-robot-data directory.
BUILTIN_ROBOTS: dict[str, _Builtin] = {
    # SRDF "default" = libfranka's ready pose (0, −π/4, 0, −3π/4, 0, π/2, π/4); tool frame
    # panda_hand_tcp, 0.1034 m along the hand's z axis, is in this URDF.
    "panda": _Builtin(
        "robots/panda_description/urdf/panda.urdf",
        "robots/panda_description/srdf/panda.srdf",
        "panda_hand_tcp",
        "default",
        "franka",
    ),
    # The SRDF's "home" (all zeros) has joints 1, 3, 5, 7 coaxial: singular. This bent pose has
    # the tool pointing down 0.33 m in front of the base, condition number 9.
    "xarm7": _Builtin(
        "robots/xarm_description/urdf/xarm7.urdf",
        "robots/xarm_description/srdf/xarm7.srdf",
        "link_eef",
        (0.0, -0.5, 0.0, 0.9, 0.0, 1.4, 0.0),
        "urdf",
    ),
    # The SRDF names no state and all zeros is stretched out (singular); this is the common UR
    # "home": upper arm up, forearm forward, tool pointing down.
    "ur5": _Builtin(
        "robots/ur_description/urdf/ur5_robot.urdf",
        "robots/ur_description/srdf/ur5.srdf",
        "tool0",
        (0.0, -np.pi / 2, np.pi / 2, -np.pi / 2, -np.pi / 2, 0.0),
        "urdf",
    ),
}


def example_robot_data_file(relative: str) -> Path:
    """A file of the installed ``example-robot-data`` distribution, found through its metadata.

    Args:
        relative: Path below ``share/example-robot-data``, e.g. ``"robots/ur_description/srdf/ur5.srdf"``.

    Raises:
        ModelError: The distribution is not installed or does not hold the file.
    """
    try:
        dist = importlib.metadata.distribution(ERD_DISTRIBUTION)
    except importlib.metadata.PackageNotFoundError as exc:
        raise ModelError(
            f"the {ERD_DISTRIBUTION} distribution is not installed",
            hint=f"pip install {ERD_DISTRIBUTION}, or pass a URDF file",
        ) from exc
    suffix = f"share/{ERD_DISTRIBUTION}/{relative}"
    for entry in dist.files or ():
        if entry.as_posix().endswith(suffix):
            return Path(str(dist.locate_file(entry)))
    raise ModelError(f"{ERD_DISTRIBUTION} {dist.version} has no file {suffix}", hint="reinstall it")


@dataclass(frozen=True, eq=False)
class JointLimits:
    """Per-joint limits, each (n,).

    Attributes:
        q_min, q_max: Position limits [rad] (or [m] for a prismatic joint).
        dq_max: Velocity limits [rad/s].
        tau_max: Torque limits [N·m].
        ddq_max: Acceleration limits [rad/s²] (``urdf``: ``URDF_DEFAULT_DDQ_MAX``).
        dddq_max: Jerk limits [rad/s³] (``urdf``: ``URDF_DEFAULT_DDDQ_MAX``).
        dtau_max: Torque-rate limits [N·m/s], if the profile has them.
        profile: Where they come from: ``"urdf"`` or ``"franka"`` (libfranka's table), ``+overrides``.
    """

    q_min: FloatArray
    q_max: FloatArray
    dq_max: FloatArray
    tau_max: FloatArray
    ddq_max: FloatArray | None = None
    dddq_max: FloatArray | None = None
    dtau_max: FloatArray | None = None
    profile: str = "urdf"

    def __post_init__(self) -> None:
        n = self.q_min.shape[0]
        for key in LIMIT_KEYS:
            value = getattr(self, key)
            if value is None:
                continue
            if value.shape != (n,) or not np.all(np.isfinite(value)):
                raise ConfigError(f"limit {key} must be {n} finite numbers, got {value.tolist()}")
            if key not in ("q_min", "q_max") and np.any(value <= 0.0):
                raise ConfigError(f"limit {key} must be positive, got {value.tolist()}")
        if np.any(self.q_min >= self.q_max):
            raise ConfigError(
                f"q_min must be below q_max, got {self.q_min.tolist()} and {self.q_max.tolist()}"
            )

    @classmethod
    def from_model(cls, model: Any) -> JointLimits:
        """The URDF's limits from a Pinocchio model (position, velocity, effort), with the default
        acceleration and jerk limits."""
        n = int(model.nq)
        return cls(
            q_min=np.array(model.lowerPositionLimit, dtype=np.float64),
            q_max=np.array(model.upperPositionLimit, dtype=np.float64),
            dq_max=np.array(model.velocityLimit, dtype=np.float64),
            tau_max=np.array(model.upperEffortLimit, dtype=np.float64),
            ddq_max=np.full(n, URDF_DEFAULT_DDQ_MAX),
            dddq_max=np.full(n, URDF_DEFAULT_DDDQ_MAX),
        )

    def with_overrides(self, overrides: Mapping[str, float | Sequence[float]]) -> JointLimits:
        """These limits with some replaced: each value one number for every joint, or one per joint.

        Raises:
            ConfigError: An unknown key, or a value of the wrong length or sign.
        """
        n = self.q_min.shape[0]
        changes: dict[str, Any] = {}
        for key, value in overrides.items():
            if key not in LIMIT_KEYS:
                raise ConfigError(f"unknown limit {key!r}", hint=f"use one of {', '.join(LIMIT_KEYS)}")
            arr = np.array(value, dtype=np.float64).reshape(-1)
            if arr.shape[0] == 1:
                arr = np.full(n, arr[0])
            if arr.shape[0] != n:
                raise ConfigError(f"[limits] {key} needs 1 or {n} values (one per joint), got {arr.shape[0]}")
            changes[key] = arr
        if not changes:
            return self
        return replace(self, profile=f"{self.profile}+overrides", **changes)

    def to_json(self) -> dict[str, Any]:
        """Plain lists for the report (absent limits as null)."""
        out: dict[str, Any] = {"profile": self.profile}
        for key in LIMIT_KEYS:
            value = getattr(self, key)
            out[key] = None if value is None else [float(x) for x in value]
        return out


@dataclass(frozen=True, eq=False)
class Robot:
    """A serial arm ready for kinematics and dynamics.

    Attributes:
        name: Built-in name or the URDF's robot name.
        model: The reduced ``pinocchio.Model`` (n joints, nq = nv = n).
        ee_frame: Name of the tool frame.
        ee_frame_id: Its Pinocchio frame id in ``model``.
        joint_names: The n joint names, base to tool.
        q_home: (n,) home configuration [rad].
        home_name: The SRDF state it came from, or ``None`` when given as numbers.
        home_from: How the home was chosen, in words (the SRDF state and file, the values given,
            or the search of :func:`conditioned_home`), for the report.
        limits: The joint limits in force.
        urdf_path: The URDF file.
        srdf_path: The SRDF file, if any.
        source: Where the model comes from, the same on every machine: ``example-robot-data <version>:
            <path in the package>`` for a built-in robot, else the URDF path as given.
        package_dirs: Directories that resolve ``package://`` mesh URIs (for rendering).
        chain: The chain as arrays for the compiled kernels (:class:`KinematicChain`).
        massless_links: The links moved by a joint of the arm whose body (the link and the links
            fixed to it) has no mass, base to tool (the report's robot section lists them).
        payload: What the tool carries (in ``model`` and ``chain`` already), or None.
    """

    name: str
    model: Any
    ee_frame: str
    ee_frame_id: int
    joint_names: tuple[str, ...]
    q_home: FloatArray
    home_name: str | None
    limits: JointLimits
    urdf_path: Path
    srdf_path: Path | None
    source: str
    package_dirs: tuple[Path, ...]
    chain: KinematicChain = field(repr=False)
    massless_links: tuple[str, ...] = ()
    home_from: str = ""
    payload: Payload | None = None

    @property
    def nq(self) -> int:
        """Number of joints n."""
        return int(self.model.nq)

    def new_data(self) -> Any:
        """A fresh ``pinocchio.Data`` for ``model`` (one per thread)."""
        return self.model.createData()

    @cached_property
    def model_pool(self) -> Any:
        """A ``pinocchio.ModelPool`` of two model/data pairs, for the batched algorithms."""
        return pin.ModelPool(self.model, 2)

    def home_pose(self) -> tuple[FloatArray, FloatArray]:
        """Tool pose at home: position (3,) [m] and quaternion (4,) (w, x, y, z), base frame."""
        p, q = forward_kinematics(self, self.q_home[None, :])
        return p[0], q[0]

    def reach_sphere(self) -> tuple[FloatArray, float]:
        """Where the arm can reach at most: the shoulder (the origin of the second joint, at home,
        base frame [m]) and the length of the chain from there to the tool [m] (an upper bound)."""
        data = self.new_data()
        pin.forwardKinematics(self.model, data, self.q_home)
        shoulder = min(2, self.model.njoints - 1)
        links = sum(
            float(np.linalg.norm(self.model.jointPlacements[j].translation))
            for j in range(shoulder + 1, self.model.njoints)
        )
        tool = float(np.linalg.norm(self.model.frames[self.ee_frame_id].placement.translation))
        return np.array(data.oMi[shoulder].translation, dtype=np.float64), links + tool

    def to_json(self) -> dict[str, Any]:
        """What the report says about the robot."""
        return {
            "name": self.name,
            "source": self.source,
            "ee_frame": self.ee_frame,
            "joints": list(self.joint_names),
            "home": [float(x) for x in self.q_home],
            "home_name": self.home_name,
            "home_from": self.home_from,
            "limits": self.limits.to_json(),
            "massless_links": list(self.massless_links),
            "payload": None if self.payload is None else self.payload.to_json(),
        }


def condition_number(robot: Robot, q: npt.ArrayLike) -> float:
    """σ_max/σ_min of the tool Jacobian (6 × n) at one configuration q (n,) [rad]."""
    n = robot.nq
    R, p, J = np.empty((3, 3)), np.empty(3), np.empty((6, n))
    work = np.empty((n, 3)), np.empty((n, 3))
    _kinematics_kernel.fk_jacobian(robot.chain, np.ascontiguousarray(q, dtype=np.float64), R, p, J, *work)
    return float(np.linalg.cond(J))


def with_conditioned_home(robot: Robot, digits: int = 6) -> Robot:
    """``robot`` with the home of :func:`conditioned_home` instead of its own, rounded to ``digits``
    significant digits (as a ``--home`` option would give it)."""
    q, _ = conditioned_home(robot.chain, robot.limits)
    q = np.array([float(f"{x:.{digits}g}") for x in q])
    how = f"chosen: the best conditioned of {HOME_CANDIDATES} configurations within the joint limits"
    return replace(robot, q_home=q, home_name=None, home_from=how)


def forward_kinematics(robot: Robot, q: npt.ArrayLike) -> tuple[FloatArray, FloatArray]:
    """Tool poses in the base frame for configurations q (M, n) [rad].

    Returns:
        Positions (M, 3) [m] and quaternions (M, 4) (w, x, y, z), w ≥ 0.
    """
    Q = np.ascontiguousarray(q, dtype=np.float64).reshape(-1, robot.nq)
    P = np.empty((Q.shape[0], 3))
    W = np.empty((Q.shape[0], 4))
    _kinematics_kernel.fk_batch(robot.chain, Q, P, W)
    return P, W


def load_robot(
    name_or_urdf: str | Path = "panda",
    ee_frame: str | None = None,
    srdf: str | Path | None = None,
    home: str | Sequence[float] | None = None,
    limits_profile: str | None = None,
    limits: Mapping[str, float | Sequence[float]] | None = None,
    payload: Payload | None = None,
) -> Robot:
    """Load an arm.

    Args:
        name_or_urdf: ``"panda"`` (default), ``"xarm7"``, ``"ur5"``, or a URDF file.
        ee_frame: The tool frame; required for a URDF file, defaults per built-in robot
            (``panda_hand_tcp``, ``link_eef``, ``tool0``).
        srdf: SRDF file with named states (built-in robots bring theirs).
        home: An SRDF state name, or one value per arm joint [rad]. Default: the built-in robot's home;
            for a URDF file the SRDF state ``default``, ``home``, ``ready`` or ``neutral`` (first found;
            without ``srdf``, the SRDF beside the URDF: ``NAME.srdf`` in its folder or in
            ``../srdf/``), else the best conditioned configuration within the joint limits
            (:func:`conditioned_home`).
        limits_profile: ``"urdf"`` or ``"franka"`` (libfranka's joint limits, adds acceleration, jerk and
            torque rate; 7 joints only). Default ``"franka"`` for the Panda, ``"urdf"`` otherwise.
        limits: Overrides, e.g. ``{"dq_max": 1.0, "tau_max": [87, 87, 87, 87, 12, 12, 12]}``.
        payload: What the tool carries (:mod:`mirrorkit.payload`), added to the last link.

    Raises:
        ModelError: Unknown name, unreadable URDF/SRDF, missing frame or state (listing the ones that
            exist), unsupported joint type, home outside the limits.
        ConfigError: Bad limits profile or overrides.
    """
    where = _locate(name_or_urdf, ee_frame, srdf, home, limits_profile)
    full, urdf = _parse_urdf(where.urdf_path)
    states = _srdf_states(full, where.srdf_path)
    name = where.name or full.name
    ee_id, ee_frame = _tool_frame(full, where.ee_frame, where.urdf_path, name)
    model, q_home, home_name = _reduce(full, ee_id, states, where)
    joint_limits = _joint_limits(model, where.profile, limits or {}, where.urdf_path)
    ee_frame_id = _frame_id(model, full.frames[ee_id].name, where.urdf_path, name)
    if payload is not None:
        attach(model, ee_frame_id, payload)
    chain = _chain(model, ee_frame_id, where.urdf_path)
    home_from = _home_from(where, home_name, states)
    if where.home is None and home_name is None:
        # No home given or named: not the neutral configuration (all zeros, often a stretched,
        # singular arm) but the best conditioned one within the limits.
        q_home, cond = conditioned_home(chain, joint_limits)
        home_from = (
            f"chosen: the best conditioned of {HOME_CANDIDATES} configurations within the joint "
            f"limits (condition number {cond:.3g}), as no home was given"
            + (" and the SRDF names no default, home, ready or neutral state" if states else " nor an SRDF")
        )
    _check_home(model, q_home, joint_limits, where.urdf_path)
    _check_inertia(model, q_home, where.urdf_path)
    massless = _massless_links(model, urdf)
    return Robot(
        name=name,
        model=model,
        ee_frame=ee_frame,
        ee_frame_id=ee_frame_id,
        joint_names=tuple(model.names[1:]),
        q_home=q_home,
        home_name=home_name,
        limits=joint_limits,
        urdf_path=where.urdf_path,
        srdf_path=where.srdf_path,
        source=where.source,
        package_dirs=where.package_dirs,
        chain=chain,
        massless_links=massless,
        home_from=home_from,
        payload=payload,
    )


def _home_from(where: _Located, home_name: str | None, states: Mapping[str, FloatArray]) -> str:
    """How the home came about, in words (a home :func:`conditioned_home` chose says so itself)."""
    if home_name is not None:
        assert where.srdf_path is not None
        how = "named in" if isinstance(where.home, str) else "the first of default, home, ready, neutral in"
        beside = " (found beside the URDF)" if where.srdf_beside else ""
        return f"the SRDF state {home_name!r}, {how} {where.srdf_path.name}{beside}"
    if where.name and where.home is BUILTIN_ROBOTS[where.name].home:
        return f"mirrorkit's home of the {where.name}"
    return "the joint values given"


def conditioned_home(chain: KinematicChain, limits: JointLimits) -> tuple[FloatArray, float]:
    """A home within the joint limits where the arm is well conditioned and can move every way.

    The best of :data:`HOME_CANDIDATES` configurations (the middle of each joint's range, then
    uniform draws over the middle half of each range, from a fixed seed: the same home on every
    machine): the one whose tool Jacobian (6 × n) has the smallest condition number σ_max/σ_min,
    among those that put the tool between 35 % and 75 % of the chain's length from the shoulder
    (the second joint), so that the hand's motion around home has room in every direction. A range
    wider than ±π (a continuous joint) is taken as ±π.

    Returns:
        The home (n,) [rad or m] and its condition number.
    """
    lo = np.maximum(limits.q_min, -np.pi)
    hi = np.minimum(limits.q_max, np.pi)
    mid, half = (lo + hi) / 2, (hi - lo) / 4
    n = mid.shape[0]
    rng = np.random.default_rng(0)
    candidates = np.vstack([mid, mid + half * rng.uniform(-1.0, 1.0, (HOME_CANDIDATES - 1, n))])
    R, p, J = np.empty((3, 3)), np.empty(3), np.empty((6, n))
    origins, axes = np.empty((n, 3)), np.empty((n, 3))
    length = float(np.sum(np.linalg.norm(chain.joint_p[2:], axis=1)) + np.linalg.norm(chain.tool_p))
    best, best_cond, fallback, fallback_cond = mid, np.inf, mid, np.inf
    for q in candidates:
        _kinematics_kernel.fk_jacobian(chain, np.ascontiguousarray(q), R, p, J, origins, axes)
        cond = float(np.linalg.cond(J))
        shoulder = origins[min(1, n - 1)]
        reach = float(np.linalg.norm(p - shoulder)) / length if length > 0 else 0.5
        if cond < fallback_cond:
            fallback, fallback_cond = q, cond
        if 0.35 <= reach <= 0.75 and cond < best_cond:
            best, best_cond = q, cond
    if not np.isfinite(best_cond):
        best, best_cond = fallback, fallback_cond
    return np.array(best, dtype=np.float64), best_cond


@dataclass(frozen=True)
class _Located:
    """Where an arm's files are and what it defaults to: a built-in robot's, or a URDF file's.

    Attributes:
        name: The built-in robot's name; empty for a URDF file (its robot name is used).
        ee_frame: The tool frame asked for, or the built-in robot's; None: not given.
        home: As :func:`load_robot`'s ``home``, the built-in robot's by default.
        srdf_beside: The SRDF was not given but found beside the URDF.
        profile: The limits profile (checked).
        package_dirs: Where the URDF's ``package://`` mesh URIs resolve.
        source: Where the model came from, for the report.
    """

    name: str
    urdf_path: Path
    srdf_path: Path | None
    ee_frame: str | None
    home: str | Sequence[float] | None
    profile: str
    package_dirs: tuple[Path, ...]
    source: str
    srdf_beside: bool = False


def _locate(
    name_or_urdf: str | Path,
    ee_frame: str | None,
    srdf: str | Path | None,
    home: str | Sequence[float] | None,
    limits_profile: str | None,
) -> _Located:
    """The files and defaults of a built-in robot name or a URDF path (the options win).

    Raises:
        ModelError: neither a built-in robot nor a URDF file.
        ConfigError: an unknown limits profile.
    """
    builtin = BUILTIN_ROBOTS.get(str(name_or_urdf)) if isinstance(name_or_urdf, str) else None
    if builtin is not None:
        urdf_path = example_robot_data_file(builtin.urdf)
        where = _Located(
            name=str(name_or_urdf),
            urdf_path=urdf_path,
            srdf_path=Path(srdf) if srdf is not None else _optional_erd_file(builtin.srdf),
            ee_frame=builtin.ee_frame if ee_frame is None else ee_frame,
            home=builtin.home if home is None else home,
            profile=builtin.profile if limits_profile is None else limits_profile,
            # .../share resolves the URDF's package://example-robot-data/... mesh URIs.
            package_dirs=(urdf_path.parents[3],),
            source=f"{ERD_DISTRIBUTION} {importlib.metadata.version(ERD_DISTRIBUTION)}:{builtin.urdf}",
        )
    else:
        urdf_path = Path(name_or_urdf)
        if not _is_file(urdf_path, "URDF"):
            raise ModelError(
                f"no robot named {str(name_or_urdf)!r} and no such URDF file",
                candidates=tuple(BUILTIN_ROBOTS),
                hint=f"use one of {', '.join(BUILTIN_ROBOTS)} or the path of a .urdf file",
            )
        numbers = home is not None and not isinstance(home, str)
        beside = _srdf_beside(urdf_path) if srdf is None and not numbers else None
        where = _Located(
            name="",
            urdf_path=urdf_path,
            srdf_path=Path(srdf) if srdf is not None else beside,
            ee_frame=ee_frame,
            home=home,
            profile="urdf" if limits_profile is None else limits_profile,
            package_dirs=(urdf_path.parent,),
            source=str(name_or_urdf),
            srdf_beside=beside is not None,
        )
    if where.profile not in JOINT_PROFILES:
        raise ConfigError(
            f"unknown limits profile {where.profile!r}", hint=f"use one of {', '.join(JOINT_PROFILES)}"
        )
    return where


def _srdf_beside(urdf_path: Path) -> Path | None:
    """The SRDF of a URDF that none was given for: ``NAME.srdf`` beside it, or in ``../srdf/``
    (the layout of ROS description packages and example-robot-data), or None."""
    for candidate in (
        urdf_path.with_suffix(".srdf"),
        urdf_path.parent.parent / "srdf" / f"{urdf_path.stem}.srdf",
    ):
        if candidate.is_file():
            return candidate
    return None


def _parse_urdf(urdf_path: Path) -> tuple[Any, RobotXml]:
    """The full Pinocchio model of a URDF file, and the file as checked (:mod:`mirrorkit.robot_xml`).

    Raises:
        ModelError: the URDF does not parse, with what urdfdom printed about it; or urdfdom read it
            but complained (it went on without an element: the element and its line).
    """
    urdf = read_robot_xml(urdf_path, "URDF")
    try:
        with native_stderr() as noise:  # urdfdom prints its complaints before it raises
            model = pin.buildModelFromUrdf(str(urdf_path))
    except (RuntimeError, ValueError) as exc:
        detail = " ".join(line.strip() for line in noise if line.strip())
        raise ModelError(
            f"cannot parse the URDF: {exc}" + (f" ({detail})" if detail else ""),
            path=urdf_path,
            hint="check the URDF's XML",
        ) from None
    complaint = urdfdom_complaint(urdf, noise)
    if complaint is not None:
        raise complaint
    return model, urdf


def _is_file(path: Path, what: str) -> bool:
    """Whether ``path`` is a file; a name the file system cannot take (ENAMETOOLONG) is a ModelError."""
    try:
        return path.is_file()
    except OSError as exc:
        hint = "give a shorter path (a link, or a nearer folder)"
        raise ModelError(f"cannot look up the {what}: {exc.strerror}", hint=hint) from None


def _srdf_states(full: Any, srdf_path: Path | None) -> dict[str, FloatArray]:
    """The named configurations of the SRDF (none without one), loaded into ``full``.

    Raises:
        ModelError: no such SRDF file, or it does not parse.
    """
    if srdf_path is not None:
        if not _is_file(srdf_path, "SRDF"):
            raise ModelError("no such SRDF file", path=srdf_path, hint="check the SRDF path ([robot] srdf)")
        # The values a state gives a joint: one angle for a continuous joint (cos, sin in q), else nq.
        joints = {
            full.names[j]: 1 if (full.joints[j].nq, full.joints[j].nv) == (2, 1) else int(full.joints[j].nq)
            for j in range(1, full.njoints)
        }
        check_srdf_states(read_robot_xml(srdf_path, "SRDF"), joints)
        try:
            with native_stderr():
                pin.loadReferenceConfigurations(full, str(srdf_path), False)
        except (RuntimeError, ValueError) as exc:
            raise ModelError(
                f"cannot read the SRDF: {exc}", path=srdf_path, hint="check the SRDF's XML"
            ) from None
    return {entry.key(): np.array(entry.data()) for entry in full.referenceConfigurations}


def _tool_frame(full: Any, ee_frame: str | None, urdf_path: Path, name: str) -> tuple[int, str]:
    """The id and name of the tool frame in the full model, which a joint must move. Renames links
    that clash with a joint's frame (:func:`_unclash`).

    Raises:
        ModelError: no tool frame given (listing the frames), no such frame, or one fixed to the base.
    """
    if ee_frame is None:
        frames = [f.name for f in full.frames if f.name != "universe"]
        raise ModelError(
            "no tool frame given for this URDF",
            candidates=frames,
            path=urdf_path,
            hint=f"pass ee_frame (--set robot.ee_frame=NAME), one of: {', '.join(frames)}",
        )
    ee_id = _frame_id(full, ee_frame, urdf_path, name)
    _unclash(full)
    if full.frames[ee_id].parentJoint == 0:
        raise ModelError(f"frame {ee_frame!r} is fixed to the base: no joint moves it", path=urdf_path)
    return ee_id, ee_frame


def _reduce(
    full: Any, ee_id: int, states: dict[str, FloatArray], where: _Located
) -> tuple[Any, FloatArray, str | None]:
    """The model of the joints that move the tool (the others locked at home), the home of those
    joints [rad] and the SRDF state it came from.

    Raises:
        ModelError: a home that does not fit (as :func:`_home_configuration`), or a moving joint
            that is not revolute or prismatic.
    """
    arm = set(full.supports[full.frames[ee_id].parentJoint]) - {0}
    locked = [j for j in range(1, full.njoints) if j not in arm]
    home_full, home_name = _home_configuration(
        full, states, where.home, sorted(arm), where.urdf_path, where.srdf_path
    )
    model = pin.buildReducedModel(full, locked, home_full) if locked else full
    for j in range(1, model.njoints):
        if model.joints[j].nq != 1 or model.joints[j].nv != 1:
            raise ModelError(
                f"joint {model.names[j]!r} ({model.joints[j].shortname()}) is not supported",
                path=where.urdf_path,
                hint="the arm's joints must be revolute or prismatic (not continuous, spherical or floating)",
            )
    q_home = np.array(home_full[[full.joints[j].idx_q for j in sorted(arm)]], dtype=np.float64)
    return model, q_home, home_name


def _joint_limits(
    model: Any, profile: str, overrides: Mapping[str, float | Sequence[float]], urdf_path: Path
) -> JointLimits:
    """The limits of the profile (libfranka's or the URDF's), with the overrides applied.

    Raises:
        ConfigError: the franka profile for an arm of other than 7 joints, or a bad override.
        ModelError: a limit the URDF lacks and no override gives (:func:`_urdf_limits`).
    """
    if profile == "franka":
        if model.nq != 7:
            raise ConfigError(f"the franka limits profile is for 7 joints, this arm has {model.nq}")
        limits = JointLimits(
            **{k: np.array(v, dtype=np.float64) for k, v in FRANKA_JOINT_LIMITS.items()}, profile="franka"
        )
    else:
        limits = _urdf_limits(model, urdf_path, overrides)
    return limits.with_overrides(overrides)


def _check_home(model: Any, q_home: FloatArray, limits: JointLimits, urdf_path: Path) -> None:
    """Refuse a home outside the joint limits.

    Raises:
        ModelError: naming the joints outside.
    """
    outside = (q_home < limits.q_min) | (q_home > limits.q_max)
    if np.any(outside):
        bad = [model.names[int(j) + 1] for j in np.flatnonzero(outside)]
        j = int(np.flatnonzero(outside)[0])
        raise NotWithinLimits(
            f"home configuration outside the joint limits at {', '.join(bad)}",
            joint=bad[0],
            value=q_home[j],
            lower=limits.q_min[j],
            upper=limits.q_max[j],
            path=urdf_path,
            hint="give a home within q_min..q_max",
        )


def require_pose_arm(robot: Robot) -> None:
    """Refuse an arm that cannot follow a 6-D pose: fewer than :data:`MIN_JOINTS` joints move its
    tool (the IK's J·Jᵀ is singular everywhere then, and every condition number infinite).

    Raises:
        ModelError: naming the URDF, the joints and the fix.
    """
    if robot.nq < MIN_JOINTS:
        raise ModelError(
            f"{robot.nq} joint{' moves' if robot.nq == 1 else 's move'} the frame {robot.ee_frame!r} "
            f"({', '.join(robot.joint_names)}); following a pose (position and orientation) needs at "
            f"least {MIN_JOINTS}",
            path=robot.urdf_path,
            hint="choose a tool frame at the end of a chain of 6 or more joints, or another robot",
        )


def _frame_id(model: Any, frame: str, urdf_path: Path, name: str) -> int:
    """The id of the frame named ``frame``; a link's frame wins over a joint's of the same name.

    Raises:
        ModelError: no such frame, or several that are not told apart by that rule.
    """
    found = [i for i, f in enumerate(model.frames) if f.name == frame]
    if len(found) > 1:
        found = [i for i in found if model.frames[i].type == pin.FrameType.BODY] or found
    if len(found) == 1:
        return found[0]
    frames = [f.name for f in model.frames if f.name != "universe"]
    if not found:
        raise ModelError(
            f"no frame {frame!r} in robot {name!r}",
            candidates=frames,
            path=urdf_path,
            hint=f"choose one of: {', '.join(frames)}",
        )
    kinds = ", ".join(str(model.frames[i].type).rsplit(".", 1)[-1] for i in found)
    raise ModelError(
        f"{len(found)} frames are named {frame!r} ({kinds})",
        path=urdf_path,
        hint="rename one of them in the URDF",
    )


def _unclash(model: Any) -> None:
    """Rename links that share their name with another frame (a joint) to ``NAME [link]``:
    ``buildReducedModel`` finds frames by name and fails on such a pair. Frame ids do not change."""
    counts = Counter(f.name for f in model.frames)
    for i, frame in enumerate(model.frames):
        if counts[frame.name] > 1 and frame.type == pin.FrameType.BODY:
            frame.name = f"{frame.name} [link]"
            model.frames[i] = frame


def _check_inertia(model: Any, q_home: FloatArray, urdf_path: Path) -> None:
    """Refuse an arm whose mass matrix at home is not positive definite (links without inertia).

    Raises:
        ModelError: naming the URDF and the fix.
    """
    mass = pin.crba(model, model.createData(), q_home)
    mass = 0.5 * (mass + mass.T) + np.diag(np.array(model.armature, dtype=np.float64))
    try:
        np.linalg.cholesky(mass)
    except np.linalg.LinAlgError:
        raise ModelError(
            "the arm's mass matrix is singular at home: a moving link carries no mass or inertia",
            path=urdf_path,
            hint="give every link that a joint moves an <inertial> with mass > 0 in the URDF",
        ) from None


def _massless_links(model: Any, urdf: RobotXml) -> tuple[str, ...]:
    """The child links (URDF names) of the arm's joints whose body carries no mass: no
    ``<inertial>``, or a mass of 0, in the link and in every link fixed to it."""
    child = {
        urdf.elements[j].attrs.get("name"): urdf.elements[c].attrs.get("link", "")
        for j in range(len(urdf.elements))
        if urdf.elements[j].tag == "joint" and urdf.elements[j].parent == 0
        for c in urdf.within(j)
        if urdf.elements[c].tag == "child"
    }
    return tuple(
        child.get(model.names[j], model.names[j])
        for j in range(1, model.njoints)
        if not float(model.inertias[j].mass) > 0.0
    )


def _urdf_limits(model: Any, urdf_path: Path, overrides: Mapping[str, Any]) -> JointLimits:
    """The URDF's limits, where ``overrides`` does not replace them; a missing or zero limit is an
    error naming the joint, the URDF and the fix.

    Raises:
        ModelError: a limit the URDF leaves out (±inf, 0) and no override gives.
    """
    values = {
        "q_min": np.array(model.lowerPositionLimit, dtype=np.float64),
        "q_max": np.array(model.upperPositionLimit, dtype=np.float64),
        "dq_max": np.array(model.velocityLimit, dtype=np.float64),
        "tau_max": np.array(model.upperEffortLimit, dtype=np.float64),
    }
    attribute = {"q_min": "lower", "q_max": "upper", "dq_max": "velocity", "tau_max": "effort"}
    placeholders = False
    for key, value in values.items():
        positive = key in ("dq_max", "tau_max")
        # What the config accepts for the limit is what an arm can have: a velocity limit of 1e300
        # is no limit (and the brake's arithmetic would not end), as a missing one is.
        ceiling = KEYS["limits"][key].high
        bad = np.flatnonzero(
            ~np.isfinite(value) | ((value <= 0.0) if positive else False) | (np.abs(value) > ceiling)
        )
        if bad.size and key not in overrides:
            joint = model.names[int(bad[0]) + 1]
            bound = f" (at most {ceiling:g} {KEYS['limits'][key].unit})" if np.isfinite(value[bad[0]]) else ""
            raise ModelError(
                f"joint {joint!r} has no usable {attribute[key]} limit ({value[bad[0]]:g}){bound}",
                path=urdf_path,
                where=f"joint {joint}",
                hint=f'give it its real <limit {attribute[key]}="..."/>'
                + (" > 0" if positive else "")
                + f" in the URDF, or set [limits] {key} in the config",
            )
        if bad.size:  # a placeholder the override replaces
            values[key][bad] = {"q_min": -1.0, "q_max": 1.0}.get(key, 1.0)
            placeholders = True
    if not placeholders:
        return JointLimits.from_model(model)
    q_min, q_max = values["q_min"], values["q_max"]
    q_min = np.where(q_min < q_max, q_min, q_max - 1.0)
    n = q_min.shape[0]
    return JointLimits(
        q_min=q_min,
        q_max=q_max,
        dq_max=values["dq_max"],
        tau_max=values["tau_max"],
        ddq_max=np.full(n, URDF_DEFAULT_DDQ_MAX),
        dddq_max=np.full(n, URDF_DEFAULT_DDDQ_MAX),
    )


def _optional_erd_file(relative: str | None) -> Path | None:
    return None if relative is None else example_robot_data_file(relative)


def _home_configuration(
    full: Any,
    states: dict[str, FloatArray],
    home: str | Sequence[float] | None,
    arm: list[int],
    urdf_path: Path,
    srdf_path: Path | None,
) -> tuple[FloatArray, str | None]:
    """Full-model configuration for the home, and the SRDF state name it came from (if one)."""
    if isinstance(home, str):
        if home not in states:
            raise ModelError(
                f"no state {home!r} in the SRDF" if srdf_path else f"no SRDF, so no state {home!r}",
                candidates=sorted(states),
                path=srdf_path or urdf_path,
                hint=f"use one of: {', '.join(sorted(states))}"
                if states
                else "pass --set robot.srdf=FILE, or the home as joint values (--home q1,q2,...)",
            )
        return states[home], home
    if home is None:
        for candidate in _HOME_STATES:
            if candidate in states:
                return states[candidate], candidate
        neutral = pin.neutral(full)
        return np.clip(neutral, full.lowerPositionLimit, full.upperPositionLimit), None
    values = np.asarray(home, dtype=np.float64).reshape(-1)
    if values.shape[0] == full.nq:
        return values, None
    if values.shape[0] != len(arm):
        raise ModelError(
            f"home needs {len(arm)} joint values (the arm's joints), got {values.shape[0]}",
            path=urdf_path,
        )
    q = pin.neutral(full)
    q = np.clip(q, full.lowerPositionLimit, full.upperPositionLimit)
    for j, value in zip(arm, values, strict=True):
        q[full.joints[j].idx_q] = value
    return q, None


def _chain(model: Any, ee_frame_id: int, urdf_path: Path) -> KinematicChain:
    """Extract the serial chain of a reduced model for the kernels."""
    n = model.nq
    data = model.createData()
    q0 = pin.neutral(model)
    pin.computeJointJacobians(model, data, q0)
    joint_R = np.empty((n, 3, 3))
    joint_p = np.empty((n, 3))
    axis = np.empty((n, 3))
    prismatic = np.zeros(n, dtype=np.bool_)
    for j in range(1, model.njoints):
        if model.parents[j] != j - 1:
            raise ModelError("the arm is not a serial chain", path=urdf_path)
        placement = model.jointPlacements[j]
        joint_R[j - 1] = placement.rotation
        joint_p[j - 1] = placement.translation
        # The motion subspace S of a 1-DoF joint in its own frame: (0, a) revolute, (a, 0) prismatic.
        J = np.reshape(pin.getJointJacobian(model, data, j, pin.LOCAL), (6, -1))  # (6,) when n = 1
        S = J[:, model.joints[j].idx_v]
        if np.linalg.norm(S[3:]) > 1e-9:
            if np.linalg.norm(S[:3]) > 1e-9:
                raise ModelError(f"joint {model.names[j]!r} is helical: not supported", path=urdf_path)
            axis[j - 1] = S[3:] / np.linalg.norm(S[3:])
        else:
            axis[j - 1] = S[:3] / np.linalg.norm(S[:3])
            prismatic[j - 1] = True
    frame = model.frames[ee_frame_id]
    if frame.parentJoint != n:
        raise ModelError(f"frame {frame.name!r} is not carried by the last joint", path=urdf_path)
    return KinematicChain(
        joint_R=np.ascontiguousarray(joint_R),
        joint_p=np.ascontiguousarray(joint_p),
        axis=np.ascontiguousarray(axis),
        prismatic=prismatic,
        tool_R=np.ascontiguousarray(frame.placement.rotation),
        tool_p=np.ascontiguousarray(frame.placement.translation),
        inertia6=np.ascontiguousarray([model.inertias[j].matrix() for j in range(1, model.njoints)]),
        armature=np.array(model.armature, dtype=np.float64),
        gravity=np.array(model.gravity.linear, dtype=np.float64),
    )
