"""The robot arm: a Pinocchio model reduced to the joints that move the tool, its home and its limits.

:func:`load_robot` builds a :class:`Robot` from a built-in name (``"panda"``, ``"xarm7"``, ``"ur5"``,
found in the installed ``example-robot-data`` distribution through its metadata) or from any URDF
file. Joints that do not move the tool frame (the Panda's fingers, another branch of the tree) are
locked at the home configuration (``pinocchio.buildReducedModel``), so the model is the serial chain
from the base to the tool. The base frame is the URDF's root link.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from collections import Counter
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import pinocchio as pin

from mirrorkit.core.errors import ModelError, NotWithinLimits
from mirrorkit.core.native_stderr import native_stderr
from mirrorkit.kernels import kinematics as _kinematics_kernel
from mirrorkit.kernels.kinematics import KinematicChain
from mirrorkit.robot.files import BUILTIN_ROBOTS, Located, is_regular_file, locate
from mirrorkit.robot.limits import JointLimits, limits_of
from mirrorkit.robot.payload import Payload, attach
from mirrorkit.robot.urdf import RobotXml, check_srdf_states, read_robot_xml, urdfdom_complaint

FloatArray = npt.NDArray[np.float64]


#: The fewest joints an arm may have: the IK follows a 6-D pose, and its Jacobian J·Jᵀ (6 × 6) is
#: singular everywhere with fewer.
MIN_JOINTS = 6

#: The position limits a continuous joint is given [rad]: 100 turns each way, no limit a
#: mirrored hand reaches, and finite for the brake's arithmetic and the checks.
CONTINUOUS_LIMIT_RAD = 200 * np.pi


# Named SRDF states tried, in this order, when no home is given.
_HOME_STATES = ("default", "home", "ready", "neutral")
#: Without a home given or named in an SRDF, the home is the best conditioned of this many
#: configurations within the joint limits (:func:`conditioned_home`).
HOME_CANDIDATES = 512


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
        continuous_joints: The URDF's continuous joints among the arm's: in ``model`` as revolute
            joints of one unwrapped angle, within ±:data:`CONTINUOUS_LIMIT_RAD` (:func:`_revolute_text`).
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
    continuous_joints: tuple[str, ...] = ()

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
            **({"continuous_joints": list(self.continuous_joints)} if self.continuous_joints else {}),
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
        payload: What the tool carries (:mod:`mirrorkit.robot.payload`), added to the last link.

    Raises:
        ModelError: Unknown name, unreadable URDF/SRDF, missing frame or state (listing the ones that
            exist), unsupported joint type, home outside the limits.
        ConfigError: Bad limits profile or overrides.
    """
    where = locate(name_or_urdf, ee_frame, srdf, home, limits_profile)
    full, urdf = _parse_urdf(where.urdf_path)
    states = _srdf_states(full, where.srdf_path)
    name = where.name or full.name
    ee_id, ee_frame = _tool_frame(full, where.ee_frame, where.urdf_path, name)
    model, q_home, home_name = _reduce(full, ee_id, states, where)
    joint_limits = limits_of(model, where.profile, limits or {}, where.urdf_path)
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
        continuous_joints=tuple(j for j in continuous_joints(urdf) if j in model.names),
    )


def _home_from(where: Located, home_name: str | None, states: Mapping[str, FloatArray]) -> str:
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


def _parse_urdf(urdf_path: Path) -> tuple[Any, RobotXml]:
    """The full Pinocchio model of a URDF file, and the file as checked (:mod:`mirrorkit.robot.urdf`).

    Raises:
        ModelError: the URDF does not parse, with what urdfdom printed about it; or urdfdom read it
            but complained (it went on without an element: the element and its line).
    """
    urdf = read_robot_xml(urdf_path, "URDF")
    continuous = continuous_joints(urdf)
    try:
        with native_stderr() as noise:  # urdfdom prints its complaints before it raises
            if continuous:
                model = pin.buildModelFromXML(_revolute_text(urdf.text))
            else:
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


def continuous_joints(urdf: RobotXml) -> tuple[str, ...]:
    """The joints of a URDF of type ``continuous`` (a revolute joint without position limits)."""
    return tuple(
        e.attrs.get("name", "")
        for e in urdf.elements
        if e.tag == "joint" and e.attrs.get("type") == "continuous"
    )


def _revolute_text(text: str) -> str:
    """The URDF with every continuous joint a revolute one whose position limits are
    ±:data:`CONTINUOUS_LIMIT_RAD` (its velocity and effort limits kept).

    Pinocchio models a continuous joint by (cos θ, sin θ) (nq 2, nv 1); the compiled kernels, the
    IK and the limits take one angle per joint. The angle θ, unwrapped as the joint turns, is that
    joint's configuration read as a revolute joint's: the same kinematics and dynamics for any θ
    (``cos``, ``sin`` of θ + 2πk are those of θ), nq = nv = n, and a home, an SRDF state or
    ``--home`` give it one value, as they do a continuous joint.
    """
    root = ET.fromstring(text)
    for joint in root.findall("joint"):
        if joint.get("type") == "continuous":
            joint.set("type", "revolute")
            limit = joint.find("limit")
            if limit is None:
                limit = ET.SubElement(joint, "limit")
            limit.set("lower", repr(-CONTINUOUS_LIMIT_RAD))
            limit.set("upper", repr(CONTINUOUS_LIMIT_RAD))
    return ET.tostring(root, encoding="unicode")


def _srdf_states(full: Any, srdf_path: Path | None) -> dict[str, FloatArray]:
    """The named configurations of the SRDF (none without one), loaded into ``full``.

    Raises:
        ModelError: no such SRDF file, or it does not parse.
    """
    if srdf_path is not None:
        if not is_regular_file(srdf_path, "SRDF"):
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
    full: Any, ee_id: int, states: dict[str, FloatArray], where: Located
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
                hint="the arm's joints must be revolute, continuous or prismatic "
                "(not spherical, planar or floating)",
            )
    q_home = np.array(home_full[[full.joints[j].idx_q for j in sorted(arm)]], dtype=np.float64)
    return model, q_home, home_name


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
