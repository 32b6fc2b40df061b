"""Compiled kernels of inverse kinematics along a trajectory (numba): the damped least-squares step
in each joint's viable box, the tracking of the Jacobian's singular values, :func:`solve_trajectory`.

Pure math over plain arrays, no Pinocchio inside: a 1 kHz trajectory calls the kinematics millions of
times, and a Python call per sample costs more than the whole computation. The forward kinematics and
the Jacobian are :mod:`mirrorkit.kernels.kinematics`'s (the chain's arrays are described there).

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
from mirrorkit.kernels.dynamics import _joint_transforms, _rnea
from mirrorkit.kernels.joint_limits import BY_TORQUE, BY_TORQUE_RATE, FREE, acceleration_bounds
from mirrorkit.kernels.kinematics import KinematicChain, fk_jacobian, matrix_to_quat

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]
BoolArray = npt.NDArray[np.bool_]

# Bits of the per-sample flags written by :func:`solve_trajectory`.
FLAG_DAMPED = 4


class Targets(NamedTuple):
    """The command: t_ns (M,) sample times [ns]; p (M, 3) [m], q (M, 4) (w, x, y, z) the tool targets
    in the base frame; twist (M, 6) the command's velocity (linear [m/s], angular [rad/s]), base frame."""

    t_ns: IntArray
    p: FloatArray
    q: FloatArray
    twist: FloatArray


class JointBounds(NamedTuple):
    """The design limits of the joint motion, each (n,): q_min, q_max [rad], dq_max [rad/s],
    ddq_max [rad/s²], dddq_max, the jerk the brake counts on [rad/s³], and each joint's braking
    reach up and down [rad]; jerk_box and accel_box, the jerk [rad/s³] and acceleration [rad/s²]
    a step may take (≥ dddq_max, ≥ ddq_max: those the brake counts on); brake_table (n, 2, V, A),
    each joint's :func:`mirrorkit.kernels.joint_limits.brake_table` (V = A = 0: none); and the
    torque limits the motion keeps, tau_max [N·m] and dtau_max [N·m/s] (inf: not bounded; both
    inf: the torques are not part of the motion, jerk_box = dddq_max and accel_box = ddq_max)."""

    q_min: FloatArray
    q_max: FloatArray
    dq_max: FloatArray
    ddq_max: FloatArray
    dddq_max: FloatArray
    reach_hi: FloatArray
    reach_lo: FloatArray
    jerk_box: FloatArray
    accel_box: FloatArray
    brake_table: FloatArray
    dtau_max: FloatArray
    tau_max: FloatArray


class SolverParams(NamedTuple):
    """The solver's parameters (:meth:`mirrorkit.motion.ik.IKParams.kernel_params`).

    Attributes:
        iterations: Gauss–Newton steps per sample.
        rotation_weight: Weight of the orientation error [m/rad].
        damping_max: λ_max [m]; singular_region: ε [m].
        null_gain, limit_gain: Gains of the null-space pull to home and of the push out of the
            limit margin [1/s].
        static_iterations, static_step: Iterations and largest step [rad] of the static solve.
        tolerance: Error of numerical convergence [m] and [rad].
        k_p, k_d: The tracking loop's gains [1/s²], [1/s]; loop_a_max: its largest acceleration [m/s²].
        null_a_max: The largest acceleration of the null-space pull's velocity [rad/s²].
    """

    iterations: int
    rotation_weight: float
    damping_max: float
    singular_region: float
    null_gain: float
    limit_gain: float
    static_iterations: int
    static_step: float
    tolerance: float
    k_p: float
    k_d: float
    loop_a_max: float
    null_a_max: float


class SolverState(NamedTuple):
    """Where the solve stands, read before the first sample and updated in place after the last.

    Attributes:
        q, dq, ddq: (n,) configuration [rad], velocity [rad/s] and acceleration [rad/s²] (backward
            differences); pull: (n,) the null-space pull's velocity [rad/s].
        task: (2, 6) the pose errors (weighted) at the last sample and the one before.
        u_min, u_max: (6,) singular-vector estimates; NaN in u_min[0] starts them anew.
    """

    q: FloatArray
    dq: FloatArray
    ddq: FloatArray
    pull: FloatArray
    task: FloatArray
    u_min: FloatArray
    u_max: FloatArray


class Solution(NamedTuple):
    """The rows :func:`solve_trajectory` writes, one per sample.

    Attributes:
        q: (M, n) configurations [rad].
        residual_m, residual_rad: (M,) distance [m] and angle [rad] from the target.
        condition: (M,) condition numbers of the weighted Jacobian.
        flags: (M,) int64 flag bits (``FLAG_DAMPED``).
        bound_by: (M, n) int8 the limit each joint's step ended at (``FREE``, ``BY_*`` codes).
        demand: (M, n) the joint velocity that the command's twist needs at the reached
            configuration (damped least squares, minimum norm) [rad/s].
        pose: (M, 7) the tool pose reached, position [m] and quaternion (w, x, y, z).
    """

    q: FloatArray
    residual_m: FloatArray
    residual_rad: FloatArray
    condition: FloatArray
    flags: IntArray
    bound_by: npt.NDArray[np.int8]
    demand: FloatArray
    pose: FloatArray


@nb.njit(cache=True, nogil=True)
def pose_error(
    p_d: FloatArray, q_d: FloatArray, R: FloatArray, p: FloatArray, qbuf: FloatArray, e: FloatArray
) -> tuple[float, float]:
    """6D error e = (p_d − p, log3(R_d Rᵀ)) into e (6,), base frame; returns (|e_p| [m], angle [rad]).

    ``log3(R_d Rᵀ)`` is the rotation vector taking the current orientation to the target about
    base-frame axes, the quantity the angular rows of a base-frame Jacobian act on (J_ω q̇ = ω).
    """
    matrix_to_quat(R, qbuf)
    # q_e = q_d ⊗ conj(q)
    w0, x0, y0, z0 = q_d[0], q_d[1], q_d[2], q_d[3]
    w1, x1, y1, z1 = qbuf[0], -qbuf[1], -qbuf[2], -qbuf[3]
    w = w0 * w1 - x0 * x1 - y0 * y1 - z0 * z1
    x = w0 * x1 + x0 * w1 + y0 * z1 - z0 * y1
    y = w0 * y1 - x0 * z1 + y0 * w1 + z0 * x1
    z = w0 * z1 + x0 * y1 - y0 * x1 + z0 * w1
    if w < 0.0:  # the shorter way: q and −q are one rotation
        w, x, y, z = -w, -x, -y, -z
    v = math.sqrt(x * x + y * y + z * z)
    angle = 2.0 * math.atan2(v, w)
    k = angle / v if v > 1e-12 else 2.0
    e[0], e[1], e[2] = p_d[0] - p[0], p_d[1] - p[1], p_d[2] - p[2]
    e[3], e[4], e[5] = k * x, k * y, k * z
    return math.sqrt(e[0] * e[0] + e[1] * e[1] + e[2] * e[2]), angle


@nb.njit(cache=True, nogil=True)
def _cholesky_solve(A: FloatArray, b: FloatArray, L: FloatArray, y: FloatArray) -> bool:
    """Solve A y = b for symmetric positive definite A (m, m) by Cholesky (L: workspace); False if not SPD."""
    m = A.shape[0]
    for i in range(m):
        for j in range(i + 1):
            s = A[i, j]
            for k in range(j):
                s -= L[i, k] * L[j, k]
            if i == j:
                if s <= 0.0:
                    return False
                L[i, i] = math.sqrt(s)
            else:
                L[i, j] = s / L[j, j]
    for i in range(m):
        s = b[i]
        for k in range(i):
            s -= L[i, k] * y[k]
        y[i] = s / L[i, i]
    for i in range(m - 1, -1, -1):
        s = y[i]
        for k in range(i + 1, m):
            s -= L[k, i] * y[k]
        y[i] = s / L[i, i]
    return True


@nb.njit(cache=True, nogil=True)
def _gram(J: FloatArray, free: BoolArray, A: FloatArray) -> None:
    """A = J_F J_Fᵀ (6, 6) over the columns where free is True."""
    n = J.shape[1]
    for r in range(6):
        for c in range(r + 1):
            s = 0.0
            for j in range(n):
                if free[j]:
                    s += J[r, j] * J[c, j]
            A[r, c] = s
            A[c, r] = s


@nb.njit(cache=True, nogil=True)
def _rayleigh(A: FloatArray, u: FloatArray) -> float:
    """uᵀ A u for a unit vector u (6,)."""
    out = 0.0
    for r in range(6):
        for c in range(6):
            out += u[r] * A[r, c] * u[c]
    return out


@nb.njit(cache=True, nogil=True)
def track_singular_values(
    A: FloatArray, u_min: FloatArray, u_max: FloatArray, L: FloatArray, y: FloatArray
) -> tuple[float, float]:
    """One warm-started power and inverse iteration on A = J Jᵀ; returns (σ_min, σ_max) of J.

    ``u_min`` and ``u_max`` (6,) hold the eigenvector estimates from the previous sample and are updated
    in place. At 1 kHz J moves little between samples, so one iteration keeps the Rayleigh quotients
    at the extreme eigenvalues (σ² of J); the tests compare against a full SVD.
    """
    # Power iteration for λ_max.
    nrm = 0.0
    for r in range(6):
        s = 0.0
        for c in range(6):
            s += A[r, c] * u_max[c]
        y[r] = s
        nrm += s * s
    nrm = math.sqrt(nrm)
    if nrm > 0.0:
        for r in range(6):
            u_max[r] = y[r] / nrm
    # Inverse iteration for λ_min, on A + εI so that a singular A still factors.
    eps = 1e-14 * (A[0, 0] + A[1, 1] + A[2, 2] + A[3, 3] + A[4, 4] + A[5, 5]) + 1e-300
    for r in range(6):
        A[r, r] += eps
    ok = _cholesky_solve(A, u_min, L, y)
    for r in range(6):
        A[r, r] -= eps
    if ok:
        nrm = 0.0
        for r in range(6):
            nrm += y[r] * y[r]
        nrm = math.sqrt(nrm)
        for r in range(6):
            u_min[r] = y[r] / nrm
    return _singular_values(A, u_min, u_max)


@nb.njit(cache=True, nogil=True)
def _singular_values(A: FloatArray, u_min: FloatArray, u_max: FloatArray) -> tuple[float, float]:
    """(σ_min, σ_max) of J from the Rayleigh quotients of A = J Jᵀ at the tracked vectors."""
    return math.sqrt(max(_rayleigh(A, u_min), 0.0)), math.sqrt(max(_rayleigh(A, u_max), 0.0))


@nb.njit(cache=True, nogil=True)
def init_singular_vectors(A: FloatArray, u_min: FloatArray, u_max: FloatArray) -> None:
    """Start the tracking of :func:`track_singular_values` from an exact eigendecomposition of A."""
    _, vecs = np.linalg.eigh(A)
    u_min[:] = vecs[:, 0]
    u_max[:] = vecs[:, 5]


@nb.njit(cache=True, nogil=True)
def _solve_free(
    Jw: FloatArray,
    e: FloatArray,
    z: FloatArray,
    x: FloatArray,
    free: BoolArray,
    lam2: float,
    A: FloatArray,
    L: FloatArray,
    rhs: FloatArray,
    y: FloatArray,
) -> None:
    """x_F = z_F + Jw_Fᵀ (Jw_F Jw_Fᵀ + λ²I)⁻¹ (e − Jw_F z_F − Jw_B x_B): the damped least-squares
    optimum over the free joints F with the others held at x_B (written into x)."""
    n = Jw.shape[1]
    for r in range(6):
        s = e[r]
        for j in range(n):
            s -= Jw[r, j] * (z[j] if free[j] else x[j])
        rhs[r] = s
    _gram(Jw, free, A)
    for r in range(6):
        A[r, r] += lam2
    if not _cholesky_solve(A, rhs, L, y):
        y[:] = 0.0
    for j in range(n):
        if free[j]:
            s = z[j]
            for r in range(6):
                s += Jw[r, j] * y[r]
            x[j] = s


@nb.njit(cache=True, nogil=True)
def damped_step(
    Jw: FloatArray,
    e: FloatArray,
    z: FloatArray,
    lo: FloatArray,
    hi: FloatArray,
    lam2: float,
    dq: FloatArray,
    free: BoolArray,
    trial: FloatArray,
    A: FloatArray,
    L: FloatArray,
    rhs: FloatArray,
    y: FloatArray,
) -> None:
    """Box-constrained damped least squares, solved exactly: dq (n,) = argmin ‖Jw Δq − e‖² + λ²‖Δq − z‖²
    subject to lo ≤ Δq ≤ hi.

    Without bounds the optimum is Δq = Jwᵀ (Jw Jwᵀ + λ²I)⁻¹ (e − Jw z) + z, where z moves in the
    null space of the task (exactly when λ = 0). With them, a primal active-set method: from a
    feasible point, step toward the optimum over the free joints up to the first bound and hold that
    joint there (the other joints take over its share of the task, as in saturation in the null
    space, Flacco et al. 2012); at a feasible optimum, release a held joint whose gradient points
    back inside. The result is the optimum of a strictly convex problem, continuous in the data, so
    it does not chatter between sets of saturated joints from one sample to the next.
    ``free`` and ``trial`` (n,) are workspace.
    """
    n = Jw.shape[1]
    for j in range(n):
        dq[j] = min(max(0.0, lo[j]), hi[j])
        free[j] = lo[j] < hi[j]
    for _ in range(4 * n + 4):
        for j in range(n):
            trial[j] = dq[j]
        _solve_free(Jw, e, z, trial, free, lam2, A, L, rhs, y)
        # Longest step α ∈ [0, 1] toward the trial point that keeps the free joints in their box.
        alpha = 1.0
        block = -1
        for j in range(n):
            if free[j]:
                d = trial[j] - dq[j]
                if trial[j] > hi[j] and (hi[j] - dq[j]) < alpha * d:
                    alpha, block = (hi[j] - dq[j]) / d, j
                elif trial[j] < lo[j] and (lo[j] - dq[j]) > alpha * d:
                    alpha, block = (lo[j] - dq[j]) / d, j
        for j in range(n):
            if free[j]:
                dq[j] += alpha * (trial[j] - dq[j])
        if block >= 0:
            dq[block] = hi[block] if trial[block] > hi[block] else lo[block]
            free[block] = False
            continue
        # A feasible optimum over F: release the held joint whose gradient points most inside, if any.
        # ∇_j = (Jwᵀ(Jw Δq − e))_j + λ²(Δq_j − z_j); optimal at an upper bound if ∇_j ≤ 0, at a lower if ≥ 0.
        for r in range(6):
            s = -e[r]
            for j in range(n):
                s += Jw[r, j] * dq[j]
            rhs[r] = s
        worst = 1e-15
        release = -1
        for j in range(n):
            if not free[j] and lo[j] < hi[j]:
                g = lam2 * (dq[j] - z[j])
                for r in range(6):
                    g += Jw[r, j] * rhs[r]
                inward = g if dq[j] >= hi[j] else -g
                if inward > worst:
                    worst, release = inward, j
        if release < 0:
            break
        free[release] = True


@nb.njit(cache=True, nogil=True)
def _null_space_part(
    Jw: FloatArray,
    z: FloatArray,
    free: BoolArray,
    A: FloatArray,
    L: FloatArray,
    rhs: FloatArray,
    y: FloatArray,
) -> None:
    """z ← (I − Jw⁺Jw) z, its part in the null space of the task (Jw⁺ regularised by 1e-9 m²), so
    that the pull toward home never moves the tool, however strongly the step is damped."""
    n = Jw.shape[1]
    free[:] = True
    _gram(Jw, free, A)
    for r in range(6):
        A[r, r] += 1e-9
        s = 0.0
        for j in range(n):
            s += Jw[r, j] * z[j]
        rhs[r] = s
    if not _cholesky_solve(A, rhs, L, y):
        return
    for j in range(n):
        s = 0.0
        for r in range(6):
            s += Jw[r, j] * y[r]
        z[j] -= s


@nb.njit(cache=True, nogil=True)
def _weighted_jacobian(J: FloatArray, rho: float, Jw: FloatArray) -> None:
    """Jw = diag(1, 1, 1, ρ, ρ, ρ) J: the orientation rows in metres per radian."""
    for r in range(6):
        w = rho if r >= 3 else 1.0
        for j in range(J.shape[1]):
            Jw[r, j] = w * J[r, j]


@nb.njit(cache=True, nogil=True)
def _torque_at(
    inertia6: FloatArray,
    gravity: FloatArray,
    chain: KinematicChain,
    q: FloatArray,
    v: FloatArray,
    a: FloatArray,
    W: tuple[FloatArray, ...],
    tau: FloatArray,
) -> None:
    """τ (n,) = RNEA(q, v, a), the torque of a sample of the motion; ``W`` from :func:`_torque_workspace`."""
    _joint_transforms(chain, q, W[0], W[1], W[2])
    _rnea(inertia6, gravity, W[0], W[1], W[2], v, a, tau, W[3], W[4], W[5], W[6])


@nb.njit(cache=True, nogil=True)
def _torque_window(
    inertia6: FloatArray,
    gravity: FloatArray,
    chain: KinematicChain,
    q: FloatArray,
    v: FloatArray,
    acc: FloatArray,
    h: float,
    bounds: JointBounds,
    W: tuple[FloatArray, ...],
    Mh: FloatArray,
    tau_k: FloatArray,
    hold: FloatArray,
    low: FloatArray,
    high: FloatArray,
    why_low: npt.NDArray[np.int8],
    why_high: npt.NDArray[np.int8],
) -> None:
    """The torques the next step may reach, as a window low ≤ M̂δ ≤ high on the change δ of the
    acceleration (u = a_k + δ), and which limit makes each side (BY_TORQUE, BY_TORQUE_RATE).

    The next torque is τ_{k+1} = M(q_{k+1})u + n(q_{k+1}, v_{k+1}). At the state the step reaches
    when it holds its acceleration (q̂ = q_k + h·v_k + h²·a_k, v̂ = v_k + h·a_k) it is
    τ_hold + M̂δ, τ_hold = RNEA(q̂, v̂, a_k), to first order in δ: M̂ = M(q̂) + h·∂RNEA/∂v, the
    step's velocity h·δ counted (its position h²·δ is not, nor the second order: the design
    margins cover them). It must stay within the effort limits, |τ| ≤ τ_max, and
    within τ̇_max·h of τ_k = RNEA(q_k, v_k, a_k). Where both cannot hold (the effort is beyond
    reach in one step), the torque rate is kept and the torque moves toward the effort limit.
    ``W`` is the workspace of :func:`_torque_workspace`.
    """
    n = q.shape[0]
    R, p, S, Vl, Al, Fl, tmp6 = W[0], W[1], W[2], W[3], W[4], W[5], W[6]
    _joint_transforms(chain, q, R, p, S)
    _rnea(inertia6, gravity, R, p, S, v, acc, tau_k, Vl, Al, Fl, tmp6)
    q_hat, v_hat = np.empty(n), np.empty(n)
    for j in range(n):
        q_hat[j] = q[j] + h * v[j] + h * h * acc[j]
        v_hat[j] = v[j] + h * acc[j]
    _joint_transforms(chain, q_hat, R, p, S)
    _rnea(inertia6, gravity, R, p, S, v_hat, acc, hold, Vl, Al, Fl, tmp6)
    # Column j of the map δ ↦ τ_{k+1} − τ_hold: a unit change of joint j's acceleration, with the
    # velocity it brings (h per unit; the position's h² is below 1e-5 N·m and left out): M̂ plus
    # h times the velocity terms' derivative, which the wrist's large jerk makes count.
    col, v_col, a_col = np.empty(n), np.empty(n), np.empty(n)
    for j in range(n):
        for c in range(n):
            v_col[c], a_col[c] = v_hat[c], acc[c]
        v_col[j] += h
        a_col[j] += 1.0
        _rnea(inertia6, gravity, R, p, S, v_col, a_col, col, Vl, Al, Fl, tmp6)
        for i in range(n):
            Mh[i, j] = col[i] - hold[i]
    for i in range(n):
        rate = bounds.dtau_max[i] * h
        lo_rate, hi_rate = tau_k[i] - rate - hold[i], tau_k[i] + rate - hold[i]
        lo_eff, hi_eff = -bounds.tau_max[i] - hold[i], bounds.tau_max[i] - hold[i]
        low[i], why_low[i] = (lo_eff, BY_TORQUE) if lo_eff > lo_rate else (lo_rate, BY_TORQUE_RATE)
        high[i], why_high[i] = (hi_eff, BY_TORQUE) if hi_eff < hi_rate else (hi_rate, BY_TORQUE_RATE)
        if low[i] > high[i]:  # the effort limit is more than a step's torque rate away
            if lo_eff > hi_rate:
                low[i], why_low[i] = hi_rate, BY_TORQUE_RATE
                high[i], why_high[i] = hi_rate, BY_TORQUE_RATE
            else:
                low[i], why_low[i] = lo_rate, BY_TORQUE_RATE
                high[i], why_high[i] = lo_rate, BY_TORQUE_RATE


@nb.njit(cache=True, nogil=True)
def _torque_workspace(
    n: int,
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]:
    """For :func:`_torque_window`: R (n, 3, 3), p (n, 3), S, V, A, F (n, 6), a (6,) vector."""
    return (
        np.empty((n, 3, 3)), np.empty((n, 3)), np.empty((n, 6)), np.empty((n, 6)), np.empty((n, 6)),
        np.empty((n, 6)), np.empty(6),
    )  # fmt: skip


#: Largest violation of a constraint that the projection onto the torque window leaves, as a
#: share of its scale (a box side [rad/s²], a torque row [N·m]); and its most steps.
PROJECTION_TOL = 1e-10
PROJECTION_STEPS = 200


@nb.njit(cache=True, nogil=True, inline="always")
def _normal(c: int, n: int, Mh: FloatArray, out: FloatArray) -> None:
    """The normal of half-space c of :func:`project_torque`: 0 ≤ c < n: x_c ≤ hi; n ≤ c < 2n:
    −x ≤ −lo; 2n ≤ c < 3n: m_iᵀx ≤ high; 3n ≤ c: −m_iᵀx ≤ −low."""
    i, kind = c % n, c // n
    sign = 1.0 if kind % 2 == 0 else -1.0
    for j in range(n):
        out[j] = 0.0 if kind < 2 else sign * Mh[i, j]
    if kind < 2:
        out[i] = sign


@nb.njit(cache=True, nogil=True, inline="always")
def _slack(c: int, x: FloatArray, lo: FloatArray, hi: FloatArray, Mh: FloatArray, low: FloatArray,
           high: FloatArray) -> float:  # fmt: skip
    """How far half-space c is violated at x (> 0: violated)."""
    n = x.shape[0]
    i, kind = c % n, c // n
    if kind == 0:
        return x[i] - hi[i]
    if kind == 1:
        return lo[i] - x[i]
    w = 0.0
    for j in range(n):
        w += Mh[i, j] * x[j]
    return w - high[i] if kind == 2 else low[i] - w


@nb.njit(cache=True, nogil=True)
def project_torque(
    x: FloatArray,
    lo: FloatArray,
    hi: FloatArray,
    Mh: FloatArray,
    low: FloatArray,
    high: FloatArray,
    lam: FloatArray,
) -> bool:
    """x (n,) ← the point nearest x (Euclidean) with lo ≤ x ≤ hi and low ≤ M̂x ≤ high: the dual
    active-set method of Goldfarb and Idnani (1983) for the Hessian I, over the 4n half-spaces
    c_iᵀx ≤ d_i (:func:`_normal`): from the unconstrained optimum, add the most violated
    half-space, moving x along the part of its normal outside the span of the active normals
    while the active multipliers stay ≥ 0 (dropping one that reaches 0), until none is violated.
    Exact in finitely many steps; ``lam`` (4n,) holds the multipliers. Then x is clipped into
    [lo, hi] exactly (the joint limits come first). Returns False when box and window do not meet
    (the box wins; the torque rows are then as near as the method got)."""
    n = x.shape[0]
    lam[:] = 0.0
    scale = 1e-12
    for i in range(n):
        scale = max(scale, abs(high[i]), abs(low[i]), abs(hi[i]), abs(lo[i]))
    tol = PROJECTION_TOL * scale
    active = np.empty(n, dtype=np.int64)
    m = 0
    N = np.empty((n, n))  # the active normals, one per row
    cp, z, r, b = np.empty(n), np.empty(n), np.empty(n), np.empty(n)
    G, L = np.empty((n, n)), np.empty((n, n))
    feasible = True
    for _ in range(PROJECTION_STEPS):
        p, worst = -1, tol
        for c in range(4 * n):
            if lam[c] > 0.0:
                continue
            g = _slack(c, x, lo, hi, Mh, low, high)
            if g > worst:
                p, worst = c, g
        if p < 0:
            break
        _normal(p, n, Mh, cp)
        mu_p = 0.0
        for _inner in range(4 * n):
            # r = (NᵀN)⁻¹ N c_p over the active rows, z = c_p − Nᵀ r.
            for a in range(m):
                s = 0.0
                for j in range(n):
                    s += N[a, j] * cp[j]
                b[a] = s
                for a2 in range(a + 1):
                    s = 0.0
                    for j in range(n):
                        s += N[a, j] * N[a2, j]
                    G[a, a2] = s
                    G[a2, a] = s
            if m and not _cholesky_solve(G[:m, :m], b[:m], L[:m, :m], r[:m]):
                r[:m] = 0.0
            zz = 0.0
            for j in range(n):
                s = cp[j]
                for a in range(m):
                    s -= N[a, j] * r[a]
                z[j] = s
                zz += s * s
            t2, drop = np.inf, -1
            for a in range(m):
                if r[a] > 0.0 and lam[active[a]] / r[a] < t2:
                    t2, drop = lam[active[a]] / r[a], a
            slack = _slack(p, x, lo, hi, Mh, low, high)
            t1 = slack / zz if zz > 1e-24 * (1.0 + scale * scale) else np.inf
            if t1 == np.inf and drop < 0:
                feasible = False
                break
            t = min(t1, t2)
            for j in range(n):
                x[j] -= t * z[j] if t1 < np.inf else 0.0
            for a in range(m):
                lam[active[a]] -= t * r[a]
            mu_p += t
            lam[p] = mu_p
            if t1 <= t2:  # p is active now
                if m < n:
                    active[m] = p
                    for j in range(n):
                        N[m, j] = cp[j]
                    m += 1
                break
            # Drop the active half-space whose multiplier reached 0, and go on adding p.
            lam[active[drop]] = 0.0
            for a in range(drop, m - 1):
                active[a] = active[a + 1]
                for j in range(n):
                    N[a, j] = N[a + 1, j]
            m -= 1
        if not feasible:
            break
    for j in range(n):
        x[j] = min(max(x[j], lo[j]), hi[j])
    for i in range(n):
        w = 0.0
        for j in range(n):
            w += Mh[i, j] * x[j]
        if w > high[i] + 1e3 * tol or w < low[i] - 1e3 * tol:
            feasible = False
    return feasible


@nb.njit(cache=True, nogil=True)
def solve_trajectory(
    chain: KinematicChain,
    targets: Targets,
    state: SolverState,
    t_prev_ns: int,
    bounds: JointBounds,
    q_home: FloatArray,
    margin: FloatArray,
    params: SolverParams,
    out: Solution,
) -> None:
    """Damped least-squares IK along a trajectory whose joint motion stays executable.

    At each sample the joint step Δq = q_{k+1} − q_k is the exact optimum of the box-constrained
    damped least-squares problem on the pose error, in a box that
    :func:`mirrorkit.kernels.joint_limits.acceleration_bounds` derives for each joint from its
    position, velocity, acceleration and jerk limits: Δq = h·v_k + h²·u with u in the viable
    interval of next accelerations. So the executed joints, and their backward differences, never
    break a limit; where the command asks for more, the tool falls behind (the residual).

    On track, each step reaches the next target exactly. Off track (the arm fell behind at a limit,
    or starts away from the command), the step aims short of it, by the correction of a critically
    damped task-space loop: the target of the step is the next command pose minus
    c = (1 − h²K_p)·e_k + (1 − hK_d)·(e_k − e_{k−1}), which makes the error obey
    ë + K_d ė + K_p e = 0 instead of closing in one step; so the arm catches up smoothly, without
    the overshoot of a dead-beat chase. The loop's acceleration K_p·e + K_d·ė is limited in norm.

    Args:
        chain: The arm's chain.
        targets: The command, M samples.
        state: Where the solve stands before the first sample (backward differences); updated in
            place to the state after the last.
        t_prev_ns: time of ``state`` [ns], or −1: then sample 0 is solved statically (no motion
            bound, up to ``params.static_iterations`` iterations of at most ``params.static_step``
            rad per joint) and the arm starts there at rest.
        bounds: The design limits and braking reaches.
        q_home, margin: (n,) home [rad], limit margin of the push away from the limits [rad].
        params: The solver's parameters.
        out: The rows written, one per sample.
    """
    n = q_home.shape[0]
    t_ns, p_d, q_d, twist_d = targets
    task, u_min, u_max = state.task, state.u_min, state.u_max
    out_q, out_res_m, out_res_rad, out_cond, out_flags, out_cause, out_demand, out_pose = out
    m = t_ns.shape[0]
    iterations = params.iterations
    rho = params.rotation_weight
    lam_max = params.damping_max
    eps_sing = params.singular_region
    k_null = params.null_gain
    k_limit = params.limit_gain
    static_iterations = params.static_iterations
    static_step = params.static_step
    tol = params.tolerance
    k_p = params.k_p
    k_d = params.k_d
    loop_a_max = params.loop_a_max
    null_a_max = params.null_a_max
    q_min = bounds.q_min
    q_max = bounds.q_max

    q = state.q.copy()
    v = state.dq.copy()
    acc = state.ddq.copy()
    pull = state.pull.copy()  # the null-space pull's velocity, rate-limited [rad/s]
    q_prev = q.copy()
    R = np.empty((3, 3))
    p = np.empty(3)
    J = np.empty((6, n))
    Jw = np.empty((6, n))
    origins = np.empty((n, 3))
    axes_w = np.empty((n, 3))
    e = np.empty(6)
    qbuf = np.empty(4)
    z = np.zeros(n)
    lo = np.empty(n)
    hi = np.empty(n)
    step_lo = np.empty(n)
    step_hi = np.empty(n)
    why_lo = np.zeros(n, dtype=np.int8)
    why_hi = np.zeros(n, dtype=np.int8)
    dq = np.empty(n)
    free = np.empty(n, dtype=np.bool_)
    trial = np.empty(n)
    A = np.empty((6, 6))
    L = np.empty((6, 6))
    rhs = np.empty(6)
    y = np.empty(6)
    correction = np.zeros(6)
    # The torques in the motion (docs/algorithm.md §7, "Torques in the motion").
    torques = False
    for j in range(n):
        torques = torques or math.isfinite(bounds.dtau_max[j]) or math.isfinite(bounds.tau_max[j])
    inertia6, gravity = chain.inertia6, chain.gravity
    TW = _torque_workspace(n)
    Mh = np.empty((n, n))
    tau_k, hold, t_low, t_high = np.empty(n), np.empty(n), np.empty(n), np.empty(n)
    why_low, why_high = np.zeros(n, dtype=np.int8), np.zeros(n, dtype=np.int8)
    u_box_lo, u_box_hi, delta, lam = np.empty(n), np.empty(n), np.empty(n), np.empty(4 * n)
    held_row = np.zeros(n, dtype=np.int8)
    u_next, v_next, tau_next = np.empty(n), np.empty(n), np.empty(n)
    w_low, w_high = np.empty(n), np.empty(n)
    tau_known = False  # tau_k holds the torque at the state before the step

    fk_jacobian(chain, q, R, p, J, origins, axes_w)
    _weighted_jacobian(J, rho, Jw)
    free[:] = True
    _gram(Jw, free, A)
    if math.isnan(u_min[0]):
        init_singular_vectors(A, u_min, u_max)
    # No tracking step here: a chunk that continues a trajectory sees what the sample before saw.
    sigma_min, sigma_max = _singular_values(A, u_min, u_max)

    t_last = t_prev_ns
    for k in range(m):
        static = t_last < 0
        h = 0.0 if static else (t_ns[k] - t_last) * 1e-9
        if torques and not static and not tau_known:
            _torque_at(inertia6, gravity, chain, q, v, acc, TW, tau_k)
            tau_known = True
        for j in range(n):
            q_prev[j] = q[j]
            if static:
                step_lo[j] = q_min[j] - q[j]
                step_hi[j] = q_max[j] - q[j]
                why_lo[j] = why_hi[j] = FREE
            else:
                u_lo, u_hi, why_lo[j], why_hi[j] = acceleration_bounds(
                    q[j],
                    v[j],
                    acc[j],
                    q_min[j],
                    q_max[j],
                    bounds.dq_max[j],
                    bounds.ddq_max[j],
                    bounds.dddq_max[j],
                    h,
                    bounds.reach_hi[j],
                    bounds.reach_lo[j],
                    bounds.jerk_box[j],
                    bounds.accel_box[j],
                    bounds.brake_table[j],
                )
                u_box_lo[j], u_box_hi[j] = u_lo - acc[j], u_hi - acc[j]
                step_lo[j] = h * v[j] + h * h * u_lo
                step_hi[j] = h * v[j] + h * h * u_hi
        # Adaptive damping from the smallest singular value (Maciejewski & Klein 1988; Chiaverini
        # 1997): λ² = λ_max² (1 − (σ_min/ε)²) inside the singular region σ_min < ε, else 0, plus a
        # floor that keeps the factorisation defined when joints saturate.
        lam2 = 1e-9
        flags = 0
        if sigma_min < eps_sing:
            ratio = sigma_min / eps_sing
            lam2 += lam_max * lam_max * (1.0 - ratio * ratio)
            flags |= FLAG_DAMPED
        # The tracking loop's correction (weighted units), from the errors at the last two samples:
        # the desired next error is e_k + (e_k − e_{k−1}) − h²·a, with the loop's acceleration
        # a = K_p·e_k + K_d·(e_k − e_{k−1})/h limited in norm to a_max (a far target is approached
        # at a bounded acceleration, not pulled at by a spring that grows with the distance).
        a_norm = 0.0
        for r in range(6):
            rate = task[0, r] - task[1, r]
            correction[r] = k_p * task[0, r] + k_d * rate / h if not static else 0.0
            a_norm += correction[r] * correction[r]
        a_norm = math.sqrt(a_norm)
        a_scale = loop_a_max / a_norm if a_norm > loop_a_max else 1.0
        for r in range(6):
            if static:
                correction[r] = 0.0
            else:
                correction[r] = 2.0 * task[0, r] - task[1, r] - h * h * a_scale * correction[r]
        n_iter = static_iterations if static else iterations
        for it in range(n_iter):
            err_p, err_r = pose_error(p_d[k], q_d[k], R, p, qbuf, e)
            if it > 0 and err_p < tol and err_r < tol:  # the first step also carries the null-space pull
                break
            for r in range(3, 6):
                e[r] *= rho
            # Levenberg–Marquardt damping ½‖e‖² (Sugihara 2011) of the whole error to the target:
            # negligible while tracking, it keeps the steps short and the solve calm when the target
            # is far or out of reach (also while the tracking loop aims short of it).
            lam2_it = lam2 + 0.5 * (
                e[0] * e[0] + e[1] * e[1] + e[2] * e[2] + e[3] * e[3] + e[4] * e[4] + e[5] * e[5]
            )
            for r in range(6):
                e[r] -= correction[r]
            for j in range(n):
                taken = q[j] - q_prev[j]  # the part of the sample's step already taken
                lo[j] = step_lo[j] - taken
                hi[j] = step_hi[j] - taken
                if static:
                    lo[j] = max(lo[j], -static_step)
                    hi[j] = min(hi[j], static_step)
                if it == 0 and not static:
                    # Null-space pull toward home, and away from a limit closer than the margin.
                    push = (margin[j] - (q[j] - q_min[j])) if q[j] - q_min[j] < margin[j] else 0.0
                    if q_max[j] - q[j] < margin[j]:
                        push -= margin[j] - (q_max[j] - q[j])
                    # The pull's velocity moves toward its target by at most null_a_max·h per
                    # step, so that a start away from home is left smoothly, not at the jerk limit.
                    wanted = k_null * (q_home[j] - q[j]) + k_limit * push
                    pull[j] += min(max(wanted - pull[j], -null_a_max * h), null_a_max * h)
                    z[j] = h * pull[j]
                else:
                    z[j] = 0.0
            if it == 0 and not static:
                _null_space_part(Jw, z, free, A, L, rhs, y)
            damped_step(Jw, e, z, lo, hi, lam2_it, dq, free, trial, A, L, rhs, y)
            for j in range(n):
                q[j] = min(max(q[j] + dq[j], q_prev[j] + step_lo[j]), q_prev[j] + step_hi[j])
            fk_jacobian(chain, q, R, p, J, origins, axes_w)
            _weighted_jacobian(J, rho, Jw)
        held_row[:] = FREE
        if torques and static:
            tau_known = False  # the arm starts at rest there: its torque is taken at the next step
        elif torques:
            # The torques the step reaches (RNEA at the next sample); beyond the effort or the
            # torque-rate limits, the nearest change of acceleration within the window of the
            # torques and the joint's box (_torque_window, project_torque).
            for j in range(n):
                u_next[j] = ((q[j] - q_prev[j]) - h * v[j]) / (h * h)
                v_next[j] = v[j] + h * u_next[j]
            _torque_at(inertia6, gravity, chain, q, v_next, u_next, TW, tau_next)
            within = True
            for i in range(n):
                if (
                    abs(tau_next[i]) > bounds.tau_max[i]
                    or abs(tau_next[i] - tau_k[i]) > bounds.dtau_max[i] * h
                ):
                    within = False
            if not within:
                _torque_window(
                    inertia6, gravity, chain, q_prev, v, acc, h, bounds, TW, Mh, tau_k, hold, t_low, t_high,
                    why_low, why_high,
                )  # fmt: skip
                # Where box and window do not meet (joints pinned by their brakes), the window is
                # widened by the torque rate, doubling, until they do: the least violation found.
                widen = 0.0
                for _attempt in range(24):
                    for i in range(n):
                        grow = widen * bounds.dtau_max[i] * h if math.isfinite(bounds.dtau_max[i]) else widen
                        w_low[i], w_high[i] = t_low[i] - grow, t_high[i] + grow
                    for j in range(n):
                        delta[j] = u_next[j] - acc[j]
                    if project_torque(delta, u_box_lo, u_box_hi, Mh, w_low, w_high, lam):
                        break
                    widen = 1.0 if widen == 0.0 else 2.0 * widen
                for j in range(n):
                    q[j] = q_prev[j] + h * v[j] + h * h * (acc[j] + delta[j])
                    q[j] = min(max(q[j], q_prev[j] + step_lo[j]), q_prev[j] + step_hi[j])
                for i in range(n):
                    w = 0.0
                    for j in range(n):
                        w += Mh[i, j] * delta[j]
                    slack = 1e-6 * (abs(t_high[i] - t_low[i]) + 1e-9)
                    if w >= t_high[i] - slack:
                        held_row[i] = why_high[i]
                    elif w <= t_low[i] + slack:
                        held_row[i] = why_low[i]
                for j in range(n):
                    u_next[j] = ((q[j] - q_prev[j]) - h * v[j]) / (h * h)
                    v_next[j] = v[j] + h * u_next[j]
                _torque_at(inertia6, gravity, chain, q, v_next, u_next, TW, tau_next)
                fk_jacobian(chain, q, R, p, J, origins, axes_w)
                _weighted_jacobian(J, rho, Jw)
            tau_k[:] = tau_next
        err_p, err_r = pose_error(p_d[k], q_d[k], R, p, qbuf, e)
        for r in range(3):
            out_pose[k, r] = p[r]
        for r in range(4):
            out_pose[k, 3 + r] = qbuf[r]
        for r in range(6):
            task[1, r] = task[0, r] if not static else e[r] * (rho if r >= 3 else 1.0)
            task[0, r] = e[r] * (rho if r >= 3 else 1.0)
        free[:] = True
        _gram(Jw, free, A)
        sigma_min, sigma_max = track_singular_values(A, u_min, u_max, L, y)
        for j in range(n):
            out_q[k, j] = q[j]
            taken = q[j] - q_prev[j]
            slack = 1e-7 * (step_hi[j] - step_lo[j]) + 1e-15
            if taken >= step_hi[j] - slack:
                out_cause[k, j] = why_hi[j]
            elif taken <= step_lo[j] + slack:
                out_cause[k, j] = why_lo[j]
            else:
                out_cause[k, j] = FREE
            if held_row[j] != FREE:  # the joint's torque held the step (the torque-rate, or effort)
                out_cause[k, j] = held_row[j]
            if static:
                v[j] = 0.0
                acc[j] = 0.0
            else:
                v_new = taken / h
                acc[j] = (v_new - v[j]) / h
                v[j] = v_new
        # The joint velocity the command's twist needs here: Jwᵀ (Jw Jwᵀ + λ²I)⁻¹ ẋ_w.
        for r in range(6):
            rhs[r] = twist_d[k, r] * (rho if r >= 3 else 1.0)
            A[r, r] += lam2
        if not _cholesky_solve(A, rhs, L, y):
            y[:] = 0.0
        for r in range(6):
            A[r, r] -= lam2
        for j in range(n):
            s = 0.0
            for r in range(6):
                s += Jw[r, j] * y[r]
            out_demand[k, j] = s
        out_res_m[k] = err_p
        out_res_rad[k] = err_r
        out_cond[k] = sigma_max / sigma_min if sigma_min > 0.0 else np.inf
        out_flags[k] = flags
        t_last = t_ns[k]
    for j in range(n):
        state.q[j] = q[j]
        state.dq[j] = v[j]
        state.ddq[j] = acc[j]
        state.pull[j] = pull[j]


@nb.njit(cache=True, nogil=True)
def solve_poses(
    chain: KinematicChain,
    p: FloatArray,
    q_wxyz: FloatArray,
    q_start: FloatArray,
    bounds: JointBounds,
    q_home: FloatArray,
    margin: FloatArray,
    params: SolverParams,
    out: Solution,
) -> None:
    """Each of K poses (p (K, 3) [m], q_wxyz (K, 4)) on its own, as the static solve of a first sample
    (:func:`solve_trajectory` with no time before it), warm-started from the previous pose's
    solution, the first from q_start (n,) [rad]; row k of ``out`` for pose k. One compiled loop, so
    that a few poses (placement's preview) do not pay a Python call each."""
    n = q_home.shape[0]
    t = np.zeros(1, dtype=np.int64)
    twist = np.zeros((1, 6))
    q = q_start.copy()
    for k in range(p.shape[0]):
        state = SolverState(
            q.copy(), np.zeros(n), np.zeros(n), np.zeros(n), np.zeros((2, 6)), np.full(6, np.nan), np.zeros(6)
        )
        row = Solution(
            out.q[k : k + 1],
            out.residual_m[k : k + 1],
            out.residual_rad[k : k + 1],
            out.condition[k : k + 1],
            out.flags[k : k + 1],
            out.bound_by[k : k + 1],
            out.demand[k : k + 1],
            out.pose[k : k + 1],
        )
        targets = Targets(t, p[k : k + 1], q_wxyz[k : k + 1], twist)
        solve_trajectory(chain, targets, state, -1, bounds, q_home, margin, params, row)
        q[:] = out.q[k]
