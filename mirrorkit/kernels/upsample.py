"""The compiled hot loop of :mod:`mirrorkit.upsampling.upsampler` (numba): one output tick at a time.

Imported lazily by :mod:`mirrorkit.upsampling.upsampler` (numba loads on first use). The algorithm and the
velocity-bound argument are in ``docs/algorithm.md``; ``tests/reference_upsample.py`` is the slow
obvious version this one is checked against. The state of a run is one record (:data:`STATE`), so
that a log fed in chunks continues exactly where it stopped; the parameters are one of :data:`PARAMS`.
Quaternions are (w, x, y, z) and kept in scalars inside the loop (no allocation);
angular velocities are in the world frame, so a rotation by ω·dt acts on the left: q ← exp(ω·dt) ⊗ q.
"""

from __future__ import annotations

import math
from typing import Any

import numba as nb

from mirrorkit.kernels import numba_cache as _numba_cache  # noqa: F401  (a damaged cache entry is compiled again)
from mirrorkit.kernels.upsample_layout import (  # noqa: F401  (the layout, re-exported)
    FILTER,
    FILTERED_SLERP,
    IGNORED,
    JUMP,
    PARAMS,
    REJECTED,
    SLERP,
    STATE,
    STATE_FIELDS,
    TARGET,
    BoolArray,
    FloatArray,
    Inputs,
    IntArray,
    Output,
    Params,
    State,
)

#: A guard clamp larger than this (relative, the tolerance of the guarantee) is counted; smaller ones
#: compensate rounding (e.g. of a position far from the origin plus a small step) and only enter the
#: largest excess (``guard_max``).
GUARD_COUNT_REL = 1e-6

# Compiled, cached functions; the small helpers are inlined into the loop (numba IR inlining: they
# sit on the dependency chain of every tick).
_jit = nb.njit(cache=True, nogil=True)
_inline = nb.njit(cache=True, nogil=True, inline="always")


@_inline
def _qmul(
    aw: float, ax: float, ay: float, az: float, bw: float, bx: float, by: float, bz: float
) -> tuple[float, float, float, float]:
    """Hamilton product a ⊗ b."""
    return (
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    )


@_inline
def _canon(w: float, x: float, y: float, z: float) -> tuple[float, float, float, float]:
    """The one of ±q with w > 0 (w = 0: first non-zero vector component > 0); see quat.canonical."""
    key = w
    if key == 0.0:
        key = x
        if key == 0.0:
            key = y
            if key == 0.0:
                key = z
    if key < 0.0:
        return -w, -x, -y, -z
    return w, x, y, z


@_jit
def _axis_angle(w: float, x: float, y: float, z: float) -> tuple[float, float, float, float]:
    """Unit axis and rotation angle θ ∈ [0, π] of a quaternion, the shorter way (canonical sign).

    The axis is 0 when θ = 0. θ is the full rotation angle 2·atan2(|v|, w), not the paper's Θ.
    """
    w, x, y, z = _canon(w, x, y, z)
    s = math.sqrt(x * x + y * y + z * z)
    if s == 0.0:
        return 0.0, 0.0, 0.0, 0.0
    return x / s, y / s, z / s, 2.0 * math.atan2(s, w)


@_inline
def _log(w: float, x: float, y: float, z: float) -> tuple[float, float, float]:
    """Rotation vector (shorter way) of a unit quaternion [rad]: θ·n; see quat.to_rotvec.

    θ = 2·atan2(s, w), s = |(x, y, z)|, with the canonical sign (w ≥ 0). For s ≤ 0.1 (θ ≤ 11.5°,
    the usual size of the filter's error) θ/s = 2·asin(s)/s by its series in s² (unit q: w = √(1 − s²)),
    which needs no sqrt, division or atan2 on this path that every tick runs; the first term left
    out is below 1e-20.
    """
    w, x, y, z = _canon(w, x, y, z)
    s2 = x * x + y * y + z * z
    if s2 <= 0.01:
        # asin(s)/s = Σ C(2n, n)/(4ⁿ(2n + 1))·s²ⁿ, n = 0…8, in Estrin's scheme (short chains).
        s4 = s2 * s2
        s8 = s4 * s4
        lo = (1.0 + s2 / 6.0) + s4 * (3.0 / 40.0 + s2 * (5.0 / 112.0))
        hi = (35.0 / 1152.0 + s2 * (63.0 / 2816.0)) + s4 * (231.0 / 13312.0 + s2 * (143.0 / 10240.0))
        f = 2.0 * (lo + s8 * (hi + s8 * (6435.0 / 557056.0)))
    else:
        s = math.sqrt(s2)
        f = 2.0 * math.atan2(s, w) / s
    return f * x, f * y, f * z


@_inline
def _exp(rx: float, ry: float, rz: float) -> tuple[float, float, float, float]:
    """Unit quaternion of a rotation vector [rad] (the exponential map); see quat.from_rotvec."""
    h2 = 0.25 * (rx * rx + ry * ry + rz * rz)  # (θ/2)²
    if h2 < 1e-6:
        # cos and sin(x)/x by their series in x² = (θ/2)²; for x < 1e-3 the first terms left out,
        # x⁶/720 and x⁶/5040, are below 1e-20.
        c = 1.0 - h2 * (0.5 - h2 * (1.0 / 24.0))
        sx = 1.0 - h2 * (1.0 / 6.0 - h2 * (1.0 / 120.0))
    else:
        h = math.sqrt(h2)
        c = math.cos(h)
        sx = math.sin(h) / h
    f = 0.5 * sx
    return c, f * rx, f * ry, f * rz


@_inline
def _stage1_q(st: State, t_ns: int) -> tuple[float, float, float, float]:
    """Stage-1 orientation at t_ns: exp(u·θ·n) ⊗ q0 with u = min((t − t_l)/T_q, 1) (paper eqs. 1, 8)."""
    elapsed = (t_ns - st.s_t_ns) * 1e-9
    if elapsed >= st.s_T_q:
        return st.s_q_end_0, st.s_q_end_1, st.s_q_end_2, st.s_q_end_3
    if st.s_angle == 0.0:
        return st.s_q0_0, st.s_q0_1, st.s_q0_2, st.s_q0_3
    h = 0.5 * (elapsed / st.s_T_q) * st.s_angle
    c = math.cos(h)
    s = math.sin(h)
    return _qmul(
        c, s * st.s_axis_0, s * st.s_axis_1, s * st.s_axis_2, st.s_q0_0, st.s_q0_1, st.s_q0_2, st.s_q0_3
    )


@_inline
def _stage1_p(st: State, t_ns: int) -> tuple[float, float, float]:
    """Stage-1 position at t_ns: p0 + u·(p_end − p0), u = min((t − t_l)/T_p, 1)."""
    elapsed = (t_ns - st.s_t_ns) * 1e-9
    if elapsed >= st.s_T_p:
        return st.s_p_end_0, st.s_p_end_1, st.s_p_end_2
    u = elapsed / st.s_T_p
    return (
        st.s_p0_0 + u * (st.s_p_end_0 - st.s_p0_0),
        st.s_p0_1 + u * (st.s_p_end_1 - st.s_p0_1),
        st.s_p0_2 + u * (st.s_p_end_2 - st.s_p0_2),
    )


@_inline
def _shorter_way(
    qw: float, qx: float, qy: float, qz: float, fw: float, fx: float, fy: float, fz: float
) -> tuple[float, float, float, float, float, float, float, float]:
    """±q, whichever is the shorter way from q_from = (fw, fx, fy, fz) (paper eq. 2), and the relative
    rotation q ⊗ q_from* with that sign.

    The relative rotation's w is q_from·q, so its canonical sign is the paper's rule; at exactly 180°
    (w = 0) the vector part's sign decides, so that −q gives the same result, bit for bit.
    """
    rw, rx, ry, rz = _qmul(qw, qx, qy, qz, fw, -fx, -fy, -fz)
    if _canon(rw, rx, ry, rz) != (rw, rx, ry, rz):
        return -qw, -qx, -qy, -qz, -rw, -rx, -ry, -rz
    return qw, qx, qy, qz, rw, rx, ry, rz


@_jit
def _plausible(
    rpx: float,
    rpy: float,
    rpz: float,
    rqw: float,
    rqx: float,
    rqy: float,
    rqz: float,
    t_ref: int,
    t_ns: int,
    p: FloatArray,
    q: FloatArray,
    par: Params,
) -> bool:
    """Whether (p, q) at t_ns is reachable from the reference sample (rp, rq) at t_ref within the
    outlier speeds."""
    span = (t_ns - t_ref) * 1e-9
    dx = p[0] - rpx
    dy = p[1] - rpy
    dz = p[2] - rpz
    dist = math.sqrt(dx * dx + dy * dy + dz * dz)
    # Angle between the two orientations: of q ⊗ q_ref*.
    rw, rx, ry, rz = _qmul(q[0], q[1], q[2], q[3], rqw, -rqx, -rqy, -rqz)
    angle = 2.0 * math.atan2(math.sqrt(rx * rx + ry * ry + rz * rz), abs(rw))
    return dist <= par.outlier_v * span and angle <= par.outlier_w * span


@_jit
def _new_target(st: State, par: Params, t_ns: int, p: FloatArray, q: FloatArray, T_s: float) -> None:
    """Start a stage-1 piece at t_ns from the current stage-1 output toward (p, q) (paper eqs. 2, 5–6)."""
    n = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    qw, qx, qy, qz = q[0] / n, q[1] / n, q[2] / n, q[3] / n
    # Where stage 1 is now (evaluated before the piece is replaced): the new piece's start.
    st.s_q0_0, st.s_q0_1, st.s_q0_2, st.s_q0_3 = _stage1_q(st, t_ns)
    p0x, p0y, p0z = _stage1_p(st, t_ns)
    qw, qx, qy, qz, rw, rx, ry, rz = _shorter_way(qw, qx, qy, qz, st.s_q0_0, st.s_q0_1, st.s_q0_2, st.s_q0_3)
    nx, ny, nz, theta = _axis_angle(rw, rx, ry, rz)
    dx, dy, dz = p[0] - p0x, p[1] - p0y, p[2] - p0z
    # Paper eqs. (5)–(6) with the rotation angle θ (twice the paper's Θ): T = max(θ/ω_max, T_s).
    T_q = max(theta / par.omega_max, T_s)
    T_p = max(math.sqrt(dx * dx + dy * dy + dz * dz) / par.v_max, T_s)
    if par.sync:
        T_q = T_p = max(T_q, T_p)
    st.s_axis_0, st.s_axis_1, st.s_axis_2 = nx, ny, nz
    st.s_angle = theta
    st.s_q_end_0, st.s_q_end_1, st.s_q_end_2, st.s_q_end_3 = qw, qx, qy, qz
    st.s_T_q = T_q
    st.s_p0_0, st.s_p0_1, st.s_p0_2 = p0x, p0y, p0z
    st.s_p_end_0, st.s_p_end_1, st.s_p_end_2 = p[0], p[1], p[2]
    st.s_T_p = T_p
    st.s_t_ns = t_ns


@_jit
def _take_input(st: State, par: Params, t_ns: int, p: FloatArray, q: FloatArray, T_s: float) -> int:
    """Gate one new target against the last accepted one (outliers) and follow it; return its status."""
    if _plausible(
        st.accepted_p_0, st.accepted_p_1, st.accepted_p_2,
        st.accepted_q_0, st.accepted_q_1, st.accepted_q_2, st.accepted_q_3,
        st.accepted_t_ns, t_ns, p, q, par,
    ):  # fmt: skip
        status = TARGET
    elif st.has_rejected and _plausible(
        st.rejected_p_0, st.rejected_p_1, st.rejected_p_2,
        st.rejected_q_0, st.rejected_q_1, st.rejected_q_2, st.rejected_q_3,
        st.rejected_t_ns, t_ns, p, q, par,
    ):  # fmt: skip
        status = JUMP  # the previous sample was no outlier: the target did jump, and stayed
    else:
        st.rejected_p_0, st.rejected_p_1, st.rejected_p_2 = p[0], p[1], p[2]
        st.rejected_q_0, st.rejected_q_1, st.rejected_q_2, st.rejected_q_3 = q[0], q[1], q[2], q[3]
        st.rejected_t_ns = t_ns
        st.has_rejected = 1
        return REJECTED
    st.accepted_p_0, st.accepted_p_1, st.accepted_p_2 = p[0], p[1], p[2]
    st.accepted_q_0, st.accepted_q_1, st.accepted_q_2, st.accepted_q_3 = q[0], q[1], q[2], q[3]
    st.accepted_t_ns = t_ns
    st.has_rejected = 0
    if par.method == FILTER:
        # The filter follows the raw target (zero-order hold), kept as the end of stage 1 in the
        # hemisphere of the previous one (the same rule as eq. (2), so the sign of q does not matter).
        n = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
        qw, qx, qy, qz, _, _, _, _ = _shorter_way(
            q[0] / n, q[1] / n, q[2] / n, q[3] / n, st.s_q_end_0, st.s_q_end_1, st.s_q_end_2, st.s_q_end_3
        )
        st.s_q_end_0, st.s_q_end_1, st.s_q_end_2, st.s_q_end_3 = qw, qx, qy, qz
        st.s_p_end_0, st.s_p_end_1, st.s_p_end_2 = p[0], p[1], p[2]
    else:
        _new_target(st, par, t_ns, p, q, T_s)
    return status


@_inline
def _guard(
    prev_x: float,
    prev_y: float,
    prev_z: float,
    x: float,
    y: float,
    z: float,
    ex: float,
    ey: float,
    ez: float,
    vmax: float,
    has_amax: bool,
    amax: float,
    dt: float,
    lag: float,
) -> tuple[float, float, float, float, int]:
    """Limit one channel's inner velocity x (the filter's first stage) before the second stage;
    ``prev`` is its value at the last tick.

    Without an acceleration limit: clamp into |x| ≤ vmax — the linear argument says this acts only
    through the nonlinearity of SO(3) (and rounding); the relative excess removed is returned.
    With an acceleration limit A (docs/algorithm.md, acceleration limits):

    1. |x| ≤ min(vmax, v_b), v_b = 2d / (lag + √(lag² + 2d/A)) the speed from which the output can
       still stop within the error d = |e| (braking at A, plus the lag of the second stage);
    2. |x − x_prev| ≤ A·dt: a step toward the clamped x from the last one.

    Both points lie in the ball |x| ≤ vmax, so their convex combination does too: both limits hold
    together. Returns the vector, the guard's relative excess (0 if none) and whether the
    acceleration limiting acted (0/1).
    """
    size2 = x * x + y * y + z * z
    if not has_amax:
        if size2 <= vmax * vmax:
            return x, y, z, 0.0, 0
        size = math.sqrt(size2)
        f = vmax / size
        return x * f, y * f, z * f, size / vmax - 1.0, 0
    size = math.sqrt(size2)
    err = math.sqrt(ex * ex + ey * ey + ez * ez)
    limited = 0
    cap = vmax
    v_b = 2.0 * err / (lag + math.sqrt(lag * lag + 2.0 * err / amax))
    if v_b < cap:
        cap = v_b
    if size > cap:
        if size > cap * (1.0 + GUARD_COUNT_REL):
            limited = 1
        f = cap / size
        x, y, z = x * f, y * f, z * f
    sx = x - prev_x
    sy = y - prev_y
    sz = z - prev_z
    step = math.sqrt(sx * sx + sy * sy + sz * sz)
    if step > amax * dt:
        limited = 1
        f = amax * dt / step
        x = prev_x + f * sx
        y = prev_y + f * sy
        z = prev_z + f * sz
    return x, y, z, 0.0, limited


@_inline
def _clamp_output(x: float, y: float, z: float, vmax: float) -> tuple[float, float, float, float]:
    """The final guard on an output velocity: scale into |x| ≤ vmax; return the relative excess."""
    size2 = x * x + y * y + z * z
    if size2 <= vmax * vmax:
        return x, y, z, 0.0
    size = math.sqrt(size2)
    f = vmax / size
    return x * f, y * f, z * f, size / vmax - 1.0


@_jit
def take_inputs(inputs: tuple[Any, ...], params: Any, state: Any, status: IntArray) -> None:
    """Take every input now (the caller knows they all belong to the next tick); see :func:`advance`."""
    t_in, p_in, q_in, changed, period = inputs
    par, st = params[0], state[0]
    for j in range(t_in.shape[0]):
        if changed[j]:
            status[j] = _take_input(st, par, t_in[j], p_in[j], q_in[j], period[j])


@_jit
def advance(
    inputs: tuple[Any, ...],
    n_ticks: int,
    tail: bool,
    params: Any,
    state: Any,
    out: tuple[Any, ...],
    status: IntArray,
) -> tuple[int, bool]:
    """Run up to ``n_ticks`` output ticks, taking each input at the first tick at or after its time.

    Args:
        inputs: The fields of :class:`Inputs`, not yet taken, in time order. All must have a time at
            or before the last tick run (the caller splits the stream so).
        n_ticks: Ticks to run (``tail``: at most this many).
        tail: Stop after the first sample that rests on the last target (docs/algorithm.md, tail).
        params: The parameters, a (1,) array of :data:`PARAMS`. state: The run's state, a (1,)
            array of :data:`STATE_FIELDS`, updated.
        out: The fields of :class:`Output`: rows, at least ``n_ticks``.
        status: Per input, IGNORED/TARGET/REJECTED/JUMP (written).

    Returns:
        The number of ticks run (rows written), and whether the last one rests (``tail`` only).
    """
    par, st = params[0], state[0]
    t_in, p_in, q_in, changed, period = inputs
    out_t, out_p, out_q, out_v, out_w, out_ps, out_qs = out
    dt = par.dt
    method = par.method
    period_ns = par.period_ns
    g2, c1, c2, lag = par.g2, par.c1, par.c2, par.lag
    wmax, vmax = par.omega_max, par.v_max
    has_alpha, alpha, has_amax, amax = par.has_alpha, par.alpha_max, par.has_amax, par.a_max
    limited = method == FILTERED_SLERP
    keep = par.keep
    eps = par.eps
    t0 = st.t0_ns
    k = st.k
    # The output state in scalars for the loop; written back at the end.
    qw, qx, qy, qz = st.q_0, st.q_1, st.q_2, st.q_3
    wx, wy, wz = st.w_0, st.w_1, st.w_2
    px, py, pz = st.p_0, st.p_1, st.p_2
    vx, vy, vz = st.v_0, st.v_1, st.v_2
    n_guard = 0
    n_accel = 0
    guard_max = st.guard_max
    n_in = t_in.shape[0]
    j = 0
    n_out = n_ticks
    rested = False
    for r in range(n_ticks):
        t_k = t0 + k * period_ns
        while j < n_in and t_in[j] <= t_k:
            if changed[j]:
                status[j] = _take_input(st, par, t_in[j], p_in[j], q_in[j], period[j])
            j += 1
        if method == FILTER:
            rqw, rqx, rqy, rqz = st.s_q_end_0, st.s_q_end_1, st.s_q_end_2, st.s_q_end_3
            rpx, rpy, rpz = st.s_p_end_0, st.s_p_end_1, st.s_p_end_2
        else:
            rqw, rqx, rqy, rqz = _stage1_q(st, t_k)
            rpx, rpy, rpz = _stage1_p(st, t_k)
        if method == SLERP:
            # The output is stage 1; its velocity the chord from the last tick (backward difference).
            if k > 0:
                dw, dx, dy, dz = _qmul(rqw, rqx, rqy, rqz, qw, -qx, -qy, -qz)
                ex, ey, ez = _log(dw, dx, dy, dz)
                wx, wy, wz = ex / dt, ey / dt, ez / dt
                vx, vy, vz = (rpx - px) / dt, (rpy - py) / dt, (rpz - pz) / dt
            qw, qx, qy, qz = rqw, rqx, rqy, rqz
            px, py, pz = rpx, rpy, rpz
        out_t[r] = t_k
        out_p[r, 0], out_p[r, 1], out_p[r, 2] = px, py, pz
        out_q[r, 0], out_q[r, 1], out_q[r, 2], out_q[r, 3] = qw, qx, qy, qz
        out_v[r, 0], out_v[r, 1], out_v[r, 2] = vx, vy, vz
        out_w[r, 0], out_w[r, 1], out_w[r, 2] = wx, wy, wz
        if keep:
            out_ps[r, 0], out_ps[r, 1], out_ps[r, 2] = rpx, rpy, rpz
            out_qs[r, 0], out_qs[r, 1], out_qs[r, 2], out_qs[r, 3] = rqw, rqx, rqy, rqz
        k += 1
        if method != SLERP:
            # Stage 2, τ·ω̇ = K·e − D·ω as two first-order stages (docs/algorithm.md, eq. F):
            # e = log(q̃ ⊗ q*) is the world-frame rotation vector from the output to stage 1, the full
            # angle (the paper's e_0 is half of it); the inner velocity ω1 = c1·e − c2·ω, then
            # ω ← ω + g2·(ω1 − ω). Positions the same, with e = p̃ − p.
            ew, ex, ey, ez = _qmul(rqw, rqx, rqy, rqz, qw, -qx, -qy, -qz)
            ex, ey, ez = _log(ew, ex, ey, ez)
            ix, iy, iz = c1 * ex - c2 * wx, c1 * ey - c2 * wy, c1 * ez - c2 * wz
            epx, epy, epz = rpx - px, rpy - py, rpz - pz
            jx, jy, jz = c1 * epx - c2 * vx, c1 * epy - c2 * vy, c1 * epz - c2 * vz
            if limited:
                ix, iy, iz, over_w, lim_w = _guard(
                    st.w_inner_0, st.w_inner_1, st.w_inner_2, ix, iy, iz, ex, ey, ez,
                    wmax, has_alpha, alpha, dt, lag,
                )  # fmt: skip
                jx, jy, jz, over_v, lim_v = _guard(
                    st.v_inner_0, st.v_inner_1, st.v_inner_2, jx, jy, jz, epx, epy, epz,
                    vmax, has_amax, amax, dt, lag,
                )  # fmt: skip
                n_accel += lim_w | lim_v
                n_guard += (over_w > GUARD_COUNT_REL) + (over_v > GUARD_COUNT_REL)
                guard_max = max(guard_max, over_w, over_v)
            st.w_inner_0, st.w_inner_1, st.w_inner_2 = ix, iy, iz
            st.v_inner_0, st.v_inner_1, st.v_inner_2 = jx, jy, jz
            wx, wy, wz = wx + g2 * (ix - wx), wy + g2 * (iy - wy), wz + g2 * (iz - wz)
            vx, vy, vz = vx + g2 * (jx - vx), vy + g2 * (jy - vy), vz + g2 * (jz - vz)
            if limited:
                wx, wy, wz, over_w = _clamp_output(wx, wy, wz, wmax)
                vx, vy, vz, over_v = _clamp_output(vx, vy, vz, vmax)
                n_guard += (over_w > GUARD_COUNT_REL) + (over_v > GUARD_COUNT_REL)
                guard_max = max(guard_max, over_w, over_v)
            # Exact integration over one tick of constant ω: the angle between consecutive outputs is
            # exactly |ω|·dt. One Newton step (3 − |q|²)/2 keeps |q| = 1 to rounding.
            dw, dx, dy, dz = _exp(wx * dt, wy * dt, wz * dt)
            qw, qx, qy, qz = _qmul(dw, dx, dy, dz, qw, qx, qy, qz)
            f = 0.5 * (3.0 - (qw * qw + qx * qx + qy * qy + qz * qz))
            qw, qx, qy, qz = f * qw, f * qx, f * qy, f * qz
            px, py, pz = px + dt * vx, py + dt * vy, pz + dt * vz
        if tail and _rests(st, out_p, out_q, out_v, out_w, r, t_k, method, eps):
            n_out = r + 1
            rested = True
            break
    st.q_0, st.q_1, st.q_2, st.q_3 = qw, qx, qy, qz
    st.w_0, st.w_1, st.w_2 = wx, wy, wz
    st.p_0, st.p_1, st.p_2 = px, py, pz
    st.v_0, st.v_1, st.v_2 = vx, vy, vz
    st.k = k
    st.guard_clamps += n_guard
    st.guard_max = guard_max
    st.accel_ticks += n_accel
    return n_out, rested


@_jit
def _rests(
    st: State,
    out_p: FloatArray,
    out_q: FloatArray,
    out_v: FloatArray,
    out_w: FloatArray,
    r: int,
    t_k: int,
    method: int,
    eps: float,
) -> bool:
    """Whether output row r rests on the last target: stage 1 over, |ω|, |v|, angle and distance ≤ eps."""
    if method != FILTER and (t_k - st.s_t_ns) * 1e-9 < max(st.s_T_q, st.s_T_p):
        return False
    w2 = out_w[r, 0] ** 2 + out_w[r, 1] ** 2 + out_w[r, 2] ** 2
    v2 = out_v[r, 0] ** 2 + out_v[r, 1] ** 2 + out_v[r, 2] ** 2
    dx = out_p[r, 0] - st.s_p_end_0
    dy = out_p[r, 1] - st.s_p_end_1
    dz = out_p[r, 2] - st.s_p_end_2
    rw, rx, ry, rz = _qmul(
        out_q[r, 0], out_q[r, 1], out_q[r, 2], out_q[r, 3],
        st.s_q_end_0, -st.s_q_end_1, -st.s_q_end_2, -st.s_q_end_3,
    )  # fmt: skip
    angle = 2.0 * math.atan2(math.sqrt(rx * rx + ry * ry + rz * rz), abs(rw))
    e2 = eps * eps
    return w2 <= e2 and v2 <= e2 and dx * dx + dy * dy + dz * dz <= e2 and angle <= eps
