"""The URDF's tf tree (:func:`link_frames`): one parent → child transform per joint, named as the URDF
names its links, for ``/tf`` and ``/tf_static``."""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt
import pinocchio as pin

from mirrorkit.core import quat
from mirrorkit.core.errors import ModelError
from mirrorkit.robot.model import Robot
from mirrorkit.robot.urdf import read_robot_xml

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True)
class LinkFrames:
    """The URDF's link frames as ROS's tf tree holds them: one transform per URDF joint, from its
    parent link's frame to its child link's, named as the URDF names the links.

    The joints of the arm move theirs: ``T(q) = A · motion(axis, q) · B``, where ``A`` is the joint's
    origin seen from its parent link and ``B`` the child link's frame seen from the joint (identity
    in a URDF); every other joint (fixed, or locked at home by :func:`_reduce`) is static.

    Attributes:
        root: The root link (the base frame).
        static: (parent, child, p (3,) [m], q (4,) (w, x, y, z)) of each joint that does not move.
        parents, children: The links of each joint of the arm, base to tool.
        a_p, a_q, axis, prismatic, b_p, b_q: ``A`` and ``B`` (n, 3) [m] and (n, 4), the unit axes
            (n, 3) in the joint's frame, and which joints slide.
    """

    root: str
    static: tuple[tuple[str, str, FloatArray, FloatArray], ...]
    parents: tuple[str, ...]
    children: tuple[str, ...]
    a_p: FloatArray
    a_q: FloatArray
    axis: FloatArray
    prismatic: npt.NDArray[np.bool_]
    b_p: FloatArray
    b_q: FloatArray

    def moving(self, q: npt.ArrayLike) -> tuple[FloatArray, FloatArray]:
        """The transforms of the arm's joints at configurations q (M, n) [rad or m].

        Returns:
            Translations (M, n, 3) [m] and rotations (M, n, 4) (w, x, y, z), parent → child link.
        """
        Q = np.asarray(q, dtype=np.float64)
        if Q.ndim != 2 or Q.shape[1] != self.axis.shape[0]:
            raise ValueError(f"q has shape {Q.shape}, expected (M, {self.axis.shape[0]})")
        angle = np.where(self.prismatic, 0.0, Q)[..., None]
        turn = np.concatenate([np.cos(0.5 * angle), np.sin(0.5 * angle) * self.axis], axis=-1)
        slide = np.where(self.prismatic, Q, 0.0)[..., None] * self.axis
        r_a_turn = quat.multiply(self.a_q, turn)
        p = self.a_p + quat.rotate(self.a_q, slide) + quat.rotate(r_a_turn, self.b_p)
        return p, quat.canonical(quat.multiply(r_a_turn, self.b_q))


def link_frames(robot: Robot) -> LinkFrames:
    """The tf tree of ``robot``'s URDF (:class:`LinkFrames`), from its reduced model.

    Raises:
        ModelError: the URDF names a link that is not in the model.
    """
    model = robot.model
    root = ET.fromstring(read_robot_xml(robot.urdf_path, "URDF").text)
    joints = [(j.get("name", ""), _link_of(j, "parent"), _link_of(j, "child")) for j in root.findall("joint")]

    def body(link: str) -> int:
        for name in (link, f"{link} [link]"):  # (_unclash)
            if model.existFrame(name, pin.FrameType.BODY):
                return int(model.getFrameId(name, pin.FrameType.BODY))
        raise ModelError(f"link {link!r} of the URDF is not in the model", path=robot.urdf_path)

    children = {child for _, _, child in joints}
    roots = [link.get("name", "") for link in root.findall("link") if link.get("name") not in children]
    data = model.createData()
    pin.framesForwardKinematics(model, data, robot.q_home)
    arm = {name: i for i, name in enumerate(robot.joint_names)}
    static = []
    parents, kids = [""] * len(arm), [""] * len(arm)
    a, b = [pin.SE3.Identity()] * len(arm), [pin.SE3.Identity()] * len(arm)
    for name, parent, child in joints:
        f_parent, f_child = body(parent), body(child)
        if name in arm:
            i = arm[name]
            parents[i], kids[i] = parent, child
            a[i] = model.frames[f_parent].placement.inverse() * model.jointPlacements[i + 1]
            b[i] = model.frames[f_child].placement
        else:
            rel = data.oMf[f_parent].inverse() * data.oMf[f_child]
            static.append((parent, child, np.array(rel.translation), _wxyz(rel.rotation)))
    return LinkFrames(
        root=roots[0] if roots else "",
        static=tuple(static),
        parents=tuple(parents),
        children=tuple(kids),
        a_p=np.array([m.translation for m in a]),
        a_q=np.array([_wxyz(m.rotation) for m in a]),
        axis=np.array(robot.chain.axis),
        prismatic=np.array(robot.chain.prismatic),
        b_p=np.array([m.translation for m in b]),
        b_q=np.array([_wxyz(m.rotation) for m in b]),
    )


def _link_of(joint: Any, tag: str) -> str:
    """The ``link`` of a URDF joint's ``<parent>`` or ``<child>``."""
    element = joint.find(tag)
    return "" if element is None else str(element.get("link", ""))


def _wxyz(R: Any) -> FloatArray:
    """The unit quaternion (w, x, y, z), w ≥ 0, of a rotation matrix."""
    x, y, z, w = pin.Quaternion(np.asarray(R)).coeffs()
    return np.array([w, x, y, z]) * (1.0 if w >= 0 else -1.0)
