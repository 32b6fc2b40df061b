"""Compiled dynamics of a serial arm (numba): Featherstone's articulated-body algorithm (ABA), the
recursive Newton–Euler algorithm (RNEA, and g(q), RNEA at rest), and the closed-loop rollout of
:func:`mirrorkit.robot.dynamics.rollout`.

A Python loop calling ``pinocchio.aba`` and ``computeGeneralizedGravity`` costs ~7 µs per step in call
overhead, the compiled loop ~2.5 µs. The tests hold these kernels against Pinocchio's to 1e-9. The
chain's arrays are those of :class:`mirrorkit.robot.model.KinematicChain` (see
:mod:`mirrorkit.kernels.kinematics`).

Spatial vectors are 6-vectors in Pinocchio's order, motion (v, ω) and force (f, n), in joint frames.
(R_i, p_i) places joint i's frame (after its motion) in its parent's frame; X_f = [[R, 0], [p̂R, R]]
carries forces to the parent, X_fᵀ carries motions to the child.
"""

from __future__ import annotations

from typing import NamedTuple

import numba as nb
import numpy as np
import numpy.typing as npt

from mirrorkit.kernels import numba_cache as _numba_cache  # noqa: F401  (a damaged cache entry is compiled again)
from mirrorkit.kernels.kinematics import KinematicChain, rodrigues

FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]
#: The workspace of :func:`_aba` (:func:`_aba_workspace`).
Workspace = tuple[
    FloatArray, FloatArray, FloatArray, FloatArray, FloatArray, FloatArray,
    FloatArray, FloatArray, FloatArray, FloatArray, FloatArray, FloatArray,
]  # fmt: skip


class Command(NamedTuple):
    """The joint command of :func:`rollout`, each (M, n): q_d [rad], dq_d [rad/s] and ddq_d, the
    acceleration of the step into each sample, (q̇_d,k − q̇_d,k−1)/h [rad/s²] (read only with the
    feed-forward)."""

    q_d: FloatArray
    dq_d: FloatArray
    ddq_d: FloatArray


class Gains(NamedTuple):
    """The impedance controller, each (n,): stiffness K [N·m/rad], damping D [N·m·s/rad], and the
    effort limits the torque saturates at [N·m]."""

    stiffness: FloatArray
    damping: FloatArray
    tau_max: FloatArray


class LoopState(NamedTuple):
    """Where a rollout stands, each (n,), read before the first sample and written after the last:
    the simulated q [rad], q̇ [rad/s] at the last sample and the command there (q_d, q̇_d)."""

    q: FloatArray
    v: FloatArray
    q_d: FloatArray
    dq_d: FloatArray


class RolloutRows(NamedTuple):
    """The rows :func:`rollout` writes, one per sample: q (M, n) [rad], dq (M, n) [rad/s], tau (M, n)
    the torque that drove the step into the sample (its first substep; at the first sample of a
    rollout, the torque holding the arm there) [N·m], and saturated (M,), whether a torque was
    clipped in that step."""

    q: FloatArray
    dq: FloatArray
    tau: FloatArray
    saturated: BoolArray


@nb.njit(cache=True, nogil=True, inline="always")
def _joint_transforms(
    chain: KinematicChain, q: FloatArray, R: FloatArray, p: FloatArray, S: FloatArray
) -> None:
    """R (n,3,3), p (n,3): each joint frame in its parent's at q; S (n,6): the motion subspaces."""
    joint_R, joint_p, axis, prismatic = chain.joint_R, chain.joint_p, chain.axis, chain.prismatic
    for i in range(q.shape[0]):
        ax, ay, az = axis[i, 0], axis[i, 1], axis[i, 2]
        if prismatic[i]:
            for r in range(3):
                R[i, r, 0], R[i, r, 1], R[i, r, 2] = joint_R[i, r, 0], joint_R[i, r, 1], joint_R[i, r, 2]
                p[i, r] = joint_p[i, r] + q[i] * (
                    joint_R[i, r, 0] * ax + joint_R[i, r, 1] * ay + joint_R[i, r, 2] * az
                )
            S[i, 0], S[i, 1], S[i, 2], S[i, 3], S[i, 4], S[i, 5] = ax, ay, az, 0.0, 0.0, 0.0
        else:
            e00, e01, e02, e10, e11, e12, e20, e21, e22 = rodrigues(ax, ay, az, q[i])
            for r in range(3):
                b0, b1, b2 = joint_R[i, r, 0], joint_R[i, r, 1], joint_R[i, r, 2]
                R[i, r, 0] = b0 * e00 + b1 * e10 + b2 * e20
                R[i, r, 1] = b0 * e01 + b1 * e11 + b2 * e21
                R[i, r, 2] = b0 * e02 + b1 * e12 + b2 * e22
                p[i, r] = joint_p[i, r]
            S[i, 0], S[i, 1], S[i, 2], S[i, 3], S[i, 4], S[i, 5] = 0.0, 0.0, 0.0, ax, ay, az


@nb.njit(cache=True, nogil=True, inline="always")
def _motion_to_child(R: FloatArray, p: FloatArray, m: FloatArray, out: FloatArray) -> None:
    """out = X⁻¹ m: (Rᵀ(v − p × ω), Rᵀω)."""
    wx, wy, wz = m[3], m[4], m[5]
    lx = m[0] - (p[1] * wz - p[2] * wy)
    ly = m[1] - (p[2] * wx - p[0] * wz)
    lz = m[2] - (p[0] * wy - p[1] * wx)
    for c in range(3):
        out[c] = R[0, c] * lx + R[1, c] * ly + R[2, c] * lz
        out[c + 3] = R[0, c] * wx + R[1, c] * wy + R[2, c] * wz


@nb.njit(cache=True, nogil=True, inline="always")
def _force_to_parent_add(R: FloatArray, p: FloatArray, f: FloatArray, out: FloatArray) -> None:
    """out += X_f f: (R f, R n + p × R f)."""
    for r in range(3):
        fr = R[r, 0] * f[0] + R[r, 1] * f[1] + R[r, 2] * f[2]
        out[r] += fr
        out[r + 3] += R[r, 0] * f[3] + R[r, 1] * f[4] + R[r, 2] * f[5]
    fx = R[0, 0] * f[0] + R[0, 1] * f[1] + R[0, 2] * f[2]
    fy = R[1, 0] * f[0] + R[1, 1] * f[1] + R[1, 2] * f[2]
    fz = R[2, 0] * f[0] + R[2, 1] * f[1] + R[2, 2] * f[2]
    out[3] += p[1] * fz - p[2] * fy
    out[4] += p[2] * fx - p[0] * fz
    out[5] += p[0] * fy - p[1] * fx


@nb.njit(cache=True, nogil=True, inline="always")
def _inertia_to_parent_add(
    R: FloatArray, p: FloatArray, inertia: FloatArray, T: FloatArray, out: FloatArray
) -> None:
    """out += X_f I X_fᵀ for a symmetric I (6, 6) = [[A, B], [Bᵀ, C]]; T (6, 6) is workspace.

    Rotate first, I' = diag(R, R) I diag(R, R)ᵀ, then shift by p (P = p̂, Pᵀ = −P):
    A'' = A', B'' = B' − A'P, C'' = C' + P B' − B'ᵀP − P A'P.
    """
    for r in range(6):  # T = I diag(R, R)ᵀ
        for blk in (0, 3):
            for c in range(3):
                T[r, blk + c] = (
                    inertia[r, blk] * R[c, 0] + inertia[r, blk + 1] * R[c, 1] + inertia[r, blk + 2] * R[c, 2]
                )
    for blk in (0, 3):  # T ← diag(R, R) T, in place column by column
        for c in range(6):
            t0, t1, t2 = T[blk, c], T[blk + 1, c], T[blk + 2, c]
            for r in range(3):
                T[blk + r, c] = R[r, 0] * t0 + R[r, 1] * t1 + R[r, 2] * t2
    px, py, pz = p[0], p[1], p[2]
    # B'' = B' − A'P: row r of M P is M[r, :] × p.
    for r in range(3):
        a0, a1, a2 = T[r, 0], T[r, 1], T[r, 2]
        T[r, 3] -= a1 * pz - a2 * py
        T[r, 4] -= a2 * px - a0 * pz
        T[r, 5] -= a0 * py - a1 * px
    # Now T[0:3, 3:6] = B'' = B' − A'P, so C'' = C' + P B'' − B'ᵀ P: P B'' = P B' − P A' P.
    for c in range(3):  # + P B'': column c is p × B''[:, c]
        b0, b1, b2 = T[0, 3 + c], T[1, 3 + c], T[2, 3 + c]
        T[3, 3 + c] += py * b2 - pz * b1
        T[4, 3 + c] += pz * b0 - px * b2
        T[5, 3 + c] += px * b1 - py * b0
    for r in range(3):  # − B'ᵀ P: row r is B'[:, r] × p; B'ᵀ is still in the lower-left block
        b0, b1, b2 = T[3 + r, 0], T[3 + r, 1], T[3 + r, 2]
        T[3 + r, 3] -= b1 * pz - b2 * py
        T[3 + r, 4] -= b2 * px - b0 * pz
        T[3 + r, 5] -= b0 * py - b1 * px
    for r in range(3):
        for c in range(3):
            out[r, c] += T[r, c]
            out[r, 3 + c] += T[r, 3 + c]
            out[3 + c, r] += T[r, 3 + c]
            out[3 + r, 3 + c] += T[3 + r, 3 + c]


@nb.njit(cache=True, nogil=True, inline="always")
def _gravity_torque(
    inertia6: FloatArray,
    gravity: FloatArray,
    R: FloatArray,
    p: FloatArray,
    S: FloatArray,
    g: FloatArray,
    A: FloatArray,
    F: FloatArray,
) -> None:
    """g(q) = RNEA(q, 0, 0) into g (n,): the base accelerates at −gravity; A, F (n, 6) workspace."""
    n = g.shape[0]
    for i in range(n):
        if i == 0:  # X⁻¹ (−g, 0) = (−R₀ᵀ g, 0)
            for c in range(3):
                A[0, c] = -(R[0, 0, c] * gravity[0] + R[0, 1, c] * gravity[1] + R[0, 2, c] * gravity[2])
                A[0, c + 3] = 0.0
        else:
            _motion_to_child(R[i], p[i], A[i - 1], A[i])
        for r in range(6):
            acc = 0.0
            for c in range(6):
                acc += inertia6[i, r, c] * A[i, c]
            F[i, r] = acc
    for i in range(n - 1, -1, -1):
        acc = 0.0
        for r in range(6):
            acc += S[i, r] * F[i, r]
        g[i] = acc
        if i > 0:
            _force_to_parent_add(R[i], p[i], F[i], F[i - 1])


@nb.njit(cache=True, nogil=True, inline="always")
def _velocity_product(V: FloatArray, S: FloatArray, vi: float, out: FloatArray) -> None:
    """out = V ×ₘ (S q̇_i): ((ω × s_v + v × s_ω), ω × s_ω)·q̇_i, V = (v, ω) a link's velocity."""
    vl0, vl1, vl2, w0, w1, w2 = V[0], V[1], V[2], V[3], V[4], V[5]
    s0, s1, s2, s3, s4, s5 = S[0] * vi, S[1] * vi, S[2] * vi, S[3] * vi, S[4] * vi, S[5] * vi
    out[0] = w1 * s2 - w2 * s1 + vl1 * s5 - vl2 * s4
    out[1] = w2 * s0 - w0 * s2 + vl2 * s3 - vl0 * s5
    out[2] = w0 * s1 - w1 * s0 + vl0 * s4 - vl1 * s3
    out[3] = w1 * s5 - w2 * s4
    out[4] = w2 * s3 - w0 * s5
    out[5] = w0 * s4 - w1 * s3


@nb.njit(cache=True, nogil=True, inline="always")
def _bias_force(inertia: FloatArray, V: FloatArray, tmp: FloatArray, out: FloatArray) -> None:
    """out = V ×* (I V): (ω × f, v × f + ω × n) with (f, n) = I V; tmp (6,) workspace."""
    for r in range(6):
        acc = 0.0
        for c in range(6):
            acc += inertia[r, c] * V[c]
        tmp[r] = acc
    vl0, vl1, vl2, w0, w1, w2 = V[0], V[1], V[2], V[3], V[4], V[5]
    f0, f1, f2, n0, n1, n2 = tmp[0], tmp[1], tmp[2], tmp[3], tmp[4], tmp[5]
    out[0] = w1 * f2 - w2 * f1
    out[1] = w2 * f0 - w0 * f2
    out[2] = w0 * f1 - w1 * f0
    out[3] = vl1 * f2 - vl2 * f1 + w1 * n2 - w2 * n1
    out[4] = vl2 * f0 - vl0 * f2 + w2 * n0 - w0 * n2
    out[5] = vl0 * f1 - vl1 * f0 + w0 * n1 - w1 * n0


@nb.njit(cache=True, nogil=True, inline="always")
def _rnea(
    inertia6: FloatArray,
    gravity: FloatArray,
    R: FloatArray,
    p: FloatArray,
    S: FloatArray,
    v: FloatArray,
    a: FloatArray,
    tau: FloatArray,
    Vl: FloatArray,
    Al: FloatArray,
    F: FloatArray,
    tmp: FloatArray,
) -> None:
    """τ = M(q)q̈ + C(q, q̇)q̇ + g(q) into tau (n,) (RNEA), given the joint transforms; Vl, Al, F
    (n, 6) and tmp (6,) workspace. The base accelerates at −gravity."""
    n = v.shape[0]
    for i in range(n):
        if i == 0:
            for c in range(3):
                Vl[0, c] = 0.0
                Vl[0, c + 3] = 0.0
                Al[0, c] = -(R[0, 0, c] * gravity[0] + R[0, 1, c] * gravity[1] + R[0, 2, c] * gravity[2])
                Al[0, c + 3] = 0.0
        else:
            _motion_to_child(R[i], p[i], Vl[i - 1], Vl[i])
            _motion_to_child(R[i], p[i], Al[i - 1], Al[i])
        for r in range(6):
            Vl[i, r] += S[i, r] * v[i]
        _velocity_product(Vl[i], S[i], v[i], tmp)
        for r in range(6):
            Al[i, r] += S[i, r] * a[i] + tmp[r]
        _bias_force(inertia6[i], Vl[i], tmp, F[i])
        for r in range(6):
            acc = 0.0
            for c in range(6):
                acc += inertia6[i, r, c] * Al[i, c]
            F[i, r] += acc
    for i in range(n - 1, -1, -1):
        acc = 0.0
        for r in range(6):
            acc += S[i, r] * F[i, r]
        tau[i] = acc
        if i > 0:
            _force_to_parent_add(R[i], p[i], F[i], F[i - 1])


@nb.njit(cache=True, nogil=True, inline="always")
def _aba(
    inertia6: FloatArray,
    armature: FloatArray,
    gravity: FloatArray,
    R: FloatArray,
    p: FloatArray,
    S: FloatArray,
    v: FloatArray,
    tau: FloatArray,
    ddq: FloatArray,
    W: Workspace,
) -> None:
    """q̈ = ABA(q, q̇, τ) into ddq (n,) (Featherstone's three passes), given the joint transforms.

    ``W`` is the workspace of :func:`_aba_workspace`.
    """
    V, C, PA, U, A, IA, Ia, T, tmp, base, d_inv, u = W
    n = v.shape[0]
    for i in range(n):
        if i == 0:
            for r in range(6):
                V[0, r] = S[0, r] * v[0]
        else:
            _motion_to_child(R[i], p[i], V[i - 1], V[i])
            for r in range(6):
                V[i, r] += S[i, r] * v[i]
        _velocity_product(V[i], S[i], v[i], C[i])
        _bias_force(inertia6[i], V[i], tmp, PA[i])
        for r in range(6):
            for c in range(6):
                IA[i, r, c] = inertia6[i, r, c]
    for i in range(n - 1, -1, -1):
        for r in range(6):
            acc = 0.0
            for c in range(6):
                acc += IA[i, r, c] * S[i, c]
            U[i, r] = acc
        d = armature[i]
        su = tau[i]
        for r in range(6):
            d += S[i, r] * U[i, r]
            su -= S[i, r] * PA[i, r]
        d_inv[i] = 1.0 / d
        u[i] = su
        if i > 0:
            # Ia = IA − U Uᵀ/D, pa = pA + Ia c + U u/D, carried to the parent.
            for r in range(6):
                for c in range(6):
                    Ia[r, c] = IA[i, r, c] - U[i, r] * U[i, c] * d_inv[i]
            for r in range(6):
                acc = PA[i, r] + U[i, r] * u[i] * d_inv[i]
                for c in range(6):
                    acc += Ia[r, c] * C[i, c]
                tmp[r] = acc
            _inertia_to_parent_add(R[i], p[i], Ia, T, IA[i - 1])
            _force_to_parent_add(R[i], p[i], tmp, PA[i - 1])
    base[0], base[1], base[2] = -gravity[0], -gravity[1], -gravity[2]
    for i in range(n):
        _motion_to_child(R[i], p[i], base if i == 0 else A[i - 1], A[i])
        acc = u[i]
        for r in range(6):
            A[i, r] += C[i, r]
            acc -= U[i, r] * A[i, r]
        ddq[i] = acc * d_inv[i]
        for r in range(6):
            A[i, r] += S[i, r] * ddq[i]


@nb.njit(cache=True, nogil=True)
def _aba_workspace(n: int) -> Workspace:
    """For :func:`_aba`: V, C, PA, U, A (n, 6); IA (n, 6, 6); Ia, T (6, 6); tmp, base (6,); d_inv, u (n,)."""
    return (
        np.empty((n, 6)),
        np.empty((n, 6)),
        np.empty((n, 6)),
        np.empty((n, 6)),
        np.empty((n, 6)),
        np.empty((n, 6, 6)),
        np.empty((6, 6)),
        np.empty((6, 6)),
        np.empty(6),
        np.zeros(6),
        np.empty(n),
        np.empty(n),
    )


@nb.njit(cache=True, nogil=True)
def forward_dynamics(
    chain: KinematicChain, q: FloatArray, v: FloatArray, tau: FloatArray, ddq: FloatArray
) -> None:
    """q̈ (n,) for one state, into ddq (for tests against Pinocchio's ``aba``)."""
    n = q.shape[0]
    R, p, S = np.empty((n, 3, 3)), np.empty((n, 3)), np.empty((n, 6))
    _joint_transforms(chain, q, R, p, S)
    _aba(chain.inertia6, chain.armature, chain.gravity, R, p, S, v, tau, ddq, _aba_workspace(n))


@nb.njit(cache=True, nogil=True)
def inverse_dynamics(
    chain: KinematicChain, q: FloatArray, v: FloatArray, a: FloatArray, tau: FloatArray
) -> None:
    """τ (n,) = RNEA(q, q̇, q̈) for one state, into tau (for tests against Pinocchio's ``rnea``)."""
    n = q.shape[0]
    R, p, S = np.empty((n, 3, 3)), np.empty((n, 3)), np.empty((n, 6))
    _joint_transforms(chain, q, R, p, S)
    Vl, Al, F = np.empty((n, 6)), np.empty((n, 6)), np.empty((n, 6))
    _rnea(chain.inertia6, chain.gravity, R, p, S, v, a, tau, Vl, Al, F, np.empty(6))


@nb.njit(cache=True, nogil=True)
def generalized_gravity(chain: KinematicChain, q: FloatArray, g: FloatArray) -> None:
    """g(q) (n,) for one configuration, into g (for tests against Pinocchio)."""
    n = q.shape[0]
    R, p, S = np.empty((n, 3, 3)), np.empty((n, 3)), np.empty((n, 6))
    _joint_transforms(chain, q, R, p, S)
    _gravity_torque(chain.inertia6, chain.gravity, R, p, S, g, np.empty((n, 6)), np.empty((n, 6)))


@nb.njit(cache=True, nogil=True, inline="always")
def _impedance_torque(
    gains: Gains,
    q_d: FloatArray,
    dq_d: FloatArray,
    ff: FloatArray,
    q: FloatArray,
    v: FloatArray,
    g: FloatArray,
    tau: FloatArray,
) -> bool:
    """tau (n,) = sat(K(q_d − q) + D(q̇_d − q̇) + g + τ_ff) at the effort limits; True if one saturates."""
    clipped = False
    for i in range(q.shape[0]):
        value = gains.stiffness[i] * (q_d[i] - q[i]) + gains.damping[i] * (dq_d[i] - v[i]) + g[i] + ff[i]
        if value > gains.tau_max[i]:
            value = gains.tau_max[i]
            clipped = True
        elif value < -gains.tau_max[i]:
            value = -gains.tau_max[i]
            clipped = True
        tau[i] = value
    return clipped


@nb.njit(cache=True, nogil=True)
def rollout(
    chain: KinematicChain,
    h: FloatArray,
    substeps: int,
    cmd: Command,
    feedforward: bool,
    gains: Gains,
    state: LoopState,
    out: RolloutRows,
) -> None:
    """Closed loop over the samples: impedance torque, ABA, semi-implicit Euler.

    At sample k, if h[k] > 0: integrate the step from sample k − 1 over ``substeps`` substeps of
    h[k] [s], sample k − 1's command held (zero-order hold): τ = sat(K(q_d − q) + D(q̇_d − q̇) + g(q)
    + τ_ff), q̇ ← q̇ + h q̈, q ← q + h q̇, with the feed-forward of that step, τ_ff =
    RNEA(q_d,k−1, q̇_d,k−1, q̈_d,k) − g(q_d,k−1) (0 without ``feedforward``). The command's own samples obey
    the same integrator (q̇_d,k = q̇_d,k−1 + h q̈_d,k, q_d,k = q_d,k−1 + h q̇_d,k), so on track and
    in one substep the arm lands on sample k exactly. Then record the state, the first substep's
    torque and whether a torque was clipped in ``out``. At h[k] = 0 (the first sample) the torque
    recorded is the one holding the command there: sat(K(q_d − q) + D(q̇_d − q̇) + g(q)).

    ``state`` is read before the first sample and written after the last, so that a trajectory run
    in chunks integrates exactly as in one piece.
    """
    inertia6, armature, gravity = chain.inertia6, chain.armature, chain.gravity
    Q, V, T, saturated = out
    m, n = Q.shape
    q = state.q.copy()
    v = state.v.copy()
    q_d, dq_d = state.q_d.copy(), state.dq_d.copy()
    ff = np.zeros(n)
    tau, tau_first = np.empty(n), np.empty(n)
    R, p, S = np.empty((n, 3, 3)), np.empty((n, 3)), np.empty((n, 6))
    g, a = np.empty(n), np.empty(n)
    A, F, Vl = np.empty((n, 6)), np.empty((n, 6)), np.empty((n, 6))
    no_gravity = np.zeros(3)  # RNEA without gravity: M(q)q̈ + C(q, q̇)q̇
    W = _aba_workspace(n)
    for k in range(m):
        if h[k] > 0.0:
            if feedforward:  # RNEA at sample k − 1's command with the step's acceleration, less g
                _joint_transforms(chain, q_d, R, p, S)
                _rnea(inertia6, no_gravity, R, p, S, dq_d, cmd.ddq_d[k], ff, Vl, A, F, W[8])
            for s in range(substeps):
                _joint_transforms(chain, q, R, p, S)
                _gravity_torque(inertia6, gravity, R, p, S, g, A, F)
                if _impedance_torque(gains, q_d, dq_d, ff, q, v, g, tau):
                    saturated[k] = True
                if s == 0:
                    tau_first[:] = tau
                _aba(inertia6, armature, gravity, R, p, S, v, tau, a, W)
                for i in range(n):
                    v[i] += h[k] * a[i]
                    q[i] += h[k] * v[i]
        q_d[:] = cmd.q_d[k]
        dq_d[:] = cmd.dq_d[k]
        if not h[k] > 0.0:
            ff[:] = 0.0
            _joint_transforms(chain, q, R, p, S)
            _gravity_torque(inertia6, gravity, R, p, S, g, A, F)
            if _impedance_torque(gains, q_d, dq_d, ff, q, v, g, tau_first):
                saturated[k] = True
        for i in range(n):
            Q[k, i], V[k, i], T[k, i] = q[i], v[i], tau_first[i]
    state.q[:] = q
    state.v[:] = v
    state.q_d[:] = q_d
    state.dq_d[:] = dq_d
