"""Compiled forward kinematics of a serial arm (numba): the tool pose, the Jacobian, poses in batch.

Pure math over plain arrays, no Pinocchio inside: a 1 kHz trajectory calls the kinematics millions of
times, and a Python call per sample costs more than the whole computation. Used by the IK
(:mod:`mirrorkit.kernels.ik`), by :func:`mirrorkit.robot.model.forward_kinematics` and by the dynamics
(:mod:`mirrorkit.kernels.dynamics`). The chain is a :class:`KinematicChain` of arrays extracted once
from the Pinocchio model (:func:`mirrorkit.robot.model.load_robot`); numba takes it as one argument.

Pinocchio is the slow obvious reference: the tests check these kernels against ``framesForwardKinematics``
and ``computeFrameJacobian`` on random configurations.

Conventions: quaternions (w, x, y, z); Jacobians 6×n, rows (linear velocity of the tool point,
angular velocity), both in the base frame (Pinocchio's ``LOCAL_WORLD_ALIGNED``).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numba as nb
import numpy as np
import numpy.typing as npt

from mirrorkit.kernels import numba_cache as _numba_cache  # noqa: F401  (a damaged cache entry is compiled again)

FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]


class KinematicChain(NamedTuple):
    """The serial chain as arrays for the compiled kernels.

    Attributes:
        joint_R: (n, 3, 3) rotation of joint j's placement in the frame of joint j − 1 (Pinocchio's
            ``model.jointPlacements``; the universe for j = 0).
        joint_p: (n, 3) translation of each joint's placement [m].
        axis: (n, 3) unit joint axis in the joint's own frame.
        prismatic: (n,) True for a prismatic joint, False for a revolute one.
        tool_R: (3, 3) rotation of the tool frame in the last joint's frame.
        tool_p: (3,) translation of the tool frame [m].
        inertia6: (n, 6, 6) spatial inertia of each joint's body in its frame, (linear, angular) order
            ([kg], [kg·m], [kg·m²]).
        armature: (n,) rotor inertia added on each joint's axis [kg·m²].
        gravity: (3,) gravity in the base frame [m/s²].
    """

    joint_R: FloatArray
    joint_p: FloatArray
    axis: FloatArray
    prismatic: BoolArray
    tool_R: FloatArray
    tool_p: FloatArray
    inertia6: FloatArray
    armature: FloatArray
    gravity: FloatArray


@nb.njit(cache=True, nogil=True, inline="always")
def rodrigues(
    ax: float, ay: float, az: float, angle: float
) -> tuple[float, float, float, float, float, float, float, float, float]:
    """Entries (row-major) of the rotation by ``angle`` [rad] about the unit axis (ax, ay, az):
    Rodrigues, E = I + sin(angle)·[a]x + (1 − cos(angle))·[a]x²."""
    s = math.sin(angle)
    c1 = 1.0 - math.cos(angle)
    return (
        1.0 - c1 * (ay * ay + az * az),
        c1 * ax * ay - s * az,
        c1 * ax * az + s * ay,
        c1 * ax * ay + s * az,
        1.0 - c1 * (ax * ax + az * az),
        c1 * ay * az - s * ax,
        c1 * ax * az - s * ay,
        c1 * ay * az + s * ax,
        1.0 - c1 * (ax * ax + ay * ay),
    )


@nb.njit(cache=True, nogil=True)
def fk_jacobian(
    chain: KinematicChain,
    q: FloatArray,
    R: FloatArray,
    p: FloatArray,
    J: FloatArray,
    origins: FloatArray,
    axes_w: FloatArray,
) -> None:
    """Tool pose (R (3,3), p (3,)) and Jacobian J (6, n) at q (n,) [rad or m], written in place.

    ``origins`` and ``axes_w`` (n, 3) are workspace: joint origins and axes in the base frame.
    The running transform is kept in scalars (no allocation: this runs millions of times).
    """
    joint_R, joint_p, axis, prismatic = chain.joint_R, chain.joint_p, chain.axis, chain.prismatic
    tool_R, tool_p = chain.tool_R, chain.tool_p
    n = q.shape[0]
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = 1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0
    px, py, pz = 0.0, 0.0, 0.0
    for j in range(n):
        # T ← T · placement_j
        bx, by, bz = joint_p[j, 0], joint_p[j, 1], joint_p[j, 2]
        px, py, pz = (
            px + r00 * bx + r01 * by + r02 * bz,
            py + r10 * bx + r11 * by + r12 * bz,
            pz + r20 * bx + r21 * by + r22 * bz,
        )
        B = joint_R[j]
        r00, r01, r02, r10, r11, r12, r20, r21, r22 = (
            r00 * B[0, 0] + r01 * B[1, 0] + r02 * B[2, 0],
            r00 * B[0, 1] + r01 * B[1, 1] + r02 * B[2, 1],
            r00 * B[0, 2] + r01 * B[1, 2] + r02 * B[2, 2],
            r10 * B[0, 0] + r11 * B[1, 0] + r12 * B[2, 0],
            r10 * B[0, 1] + r11 * B[1, 1] + r12 * B[2, 1],
            r10 * B[0, 2] + r11 * B[1, 2] + r12 * B[2, 2],
            r20 * B[0, 0] + r21 * B[1, 0] + r22 * B[2, 0],
            r20 * B[0, 1] + r21 * B[1, 1] + r22 * B[2, 1],
            r20 * B[0, 2] + r21 * B[1, 2] + r22 * B[2, 2],
        )
        ax, ay, az = axis[j, 0], axis[j, 1], axis[j, 2]
        wx = r00 * ax + r01 * ay + r02 * az
        wy = r10 * ax + r11 * ay + r12 * az
        wz = r20 * ax + r21 * ay + r22 * az
        axes_w[j, 0], axes_w[j, 1], axes_w[j, 2] = wx, wy, wz
        if prismatic[j]:
            px, py, pz = px + wx * q[j], py + wy * q[j], pz + wz * q[j]
        else:
            # T ← T · exp(axis^ q)
            e00, e01, e02, e10, e11, e12, e20, e21, e22 = rodrigues(ax, ay, az, q[j])
            r00, r01, r02, r10, r11, r12, r20, r21, r22 = (
                r00 * e00 + r01 * e10 + r02 * e20,
                r00 * e01 + r01 * e11 + r02 * e21,
                r00 * e02 + r01 * e12 + r02 * e22,
                r10 * e00 + r11 * e10 + r12 * e20,
                r10 * e01 + r11 * e11 + r12 * e21,
                r10 * e02 + r11 * e12 + r12 * e22,
                r20 * e00 + r21 * e10 + r22 * e20,
                r20 * e01 + r21 * e11 + r22 * e21,
                r20 * e02 + r21 * e12 + r22 * e22,
            )
        origins[j, 0], origins[j, 1], origins[j, 2] = px, py, pz
    tx, ty, tz = tool_p[0], tool_p[1], tool_p[2]
    p[0] = px + r00 * tx + r01 * ty + r02 * tz
    p[1] = py + r10 * tx + r11 * ty + r12 * tz
    p[2] = pz + r20 * tx + r21 * ty + r22 * tz
    for c in range(3):
        R[0, c] = r00 * tool_R[0, c] + r01 * tool_R[1, c] + r02 * tool_R[2, c]
        R[1, c] = r10 * tool_R[0, c] + r11 * tool_R[1, c] + r12 * tool_R[2, c]
        R[2, c] = r20 * tool_R[0, c] + r21 * tool_R[1, c] + r22 * tool_R[2, c]
    for j in range(n):
        wx, wy, wz = axes_w[j, 0], axes_w[j, 1], axes_w[j, 2]
        if prismatic[j]:
            J[0, j], J[1, j], J[2, j] = wx, wy, wz
            J[3, j] = J[4, j] = J[5, j] = 0.0
        else:
            # v = ω × (p_tool − o_j)
            dx, dy, dz = p[0] - origins[j, 0], p[1] - origins[j, 1], p[2] - origins[j, 2]
            J[0, j] = wy * dz - wz * dy
            J[1, j] = wz * dx - wx * dz
            J[2, j] = wx * dy - wy * dx
            J[3, j], J[4, j], J[5, j] = wx, wy, wz


@nb.njit(cache=True, nogil=True)
def matrix_to_quat(R: FloatArray, out: FloatArray) -> None:
    """Unit quaternion (w, x, y, z) of rotation matrix R (3, 3), w ≥ 0, into out (4,) (Shepperd's method)."""
    tr = R[0, 0] + R[1, 1] + R[2, 2]
    if tr > R[0, 0] and tr > R[1, 1] and tr > R[2, 2]:
        s = 2.0 * math.sqrt(1.0 + tr)
        w, x, y, z = 0.25 * s, (R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s
    elif R[0, 0] >= R[1, 1] and R[0, 0] >= R[2, 2]:
        s = 2.0 * math.sqrt(1.0 + R[0, 0] - R[1, 1] - R[2, 2])
        w, x, y, z = (R[2, 1] - R[1, 2]) / s, 0.25 * s, (R[0, 1] + R[1, 0]) / s, (R[0, 2] + R[2, 0]) / s
    elif R[1, 1] >= R[2, 2]:
        s = 2.0 * math.sqrt(1.0 + R[1, 1] - R[0, 0] - R[2, 2])
        w, x, y, z = (R[0, 2] - R[2, 0]) / s, (R[0, 1] + R[1, 0]) / s, 0.25 * s, (R[1, 2] + R[2, 1]) / s
    else:
        s = 2.0 * math.sqrt(1.0 + R[2, 2] - R[0, 0] - R[1, 1])
        w, x, y, z = (R[1, 0] - R[0, 1]) / s, (R[0, 2] + R[2, 0]) / s, (R[1, 2] + R[2, 1]) / s, 0.25 * s
    if w < 0.0:
        w, x, y, z = -w, -x, -y, -z
    norm = math.sqrt(w * w + x * x + y * y + z * z)
    out[0], out[1], out[2], out[3] = w / norm, x / norm, y / norm, z / norm


@nb.njit(cache=True, nogil=True)
def matrices_to_quats(R: FloatArray, out: FloatArray) -> None:
    """Unit quaternions (w, x, y, z), w ≥ 0, of rotation matrices R (N, 3, 3) into out (N, 4)."""
    for k in range(R.shape[0]):
        matrix_to_quat(R[k], out[k])


@nb.njit(cache=True, nogil=True)
def fk_batch(chain: KinematicChain, Q: FloatArray, P_out: FloatArray, Q_out: FloatArray) -> None:
    """Tool poses at Q (M, n): positions P_out (M, 3) [m], quaternions Q_out (M, 4) (w, x, y, z)."""
    n = Q.shape[1]
    R = np.empty((3, 3))
    J = np.empty((6, n))
    origins = np.empty((n, 3))
    axes_w = np.empty((n, 3))
    for k in range(Q.shape[0]):
        fk_jacobian(chain, Q[k], R, P_out[k], J, origins, axes_w)
        matrix_to_quat(R, Q_out[k])
