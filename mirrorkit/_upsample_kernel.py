"""The compiled hot loop of :mod:`mirrorkit.upsample` (numba): one output tick at a time.

Imported lazily by :mod:`mirrorkit.upsample` (numba loads on first use). The algorithm and the
velocity-bound argument are in ``docs/algorithm.md``; ``tests/reference_upsample.py`` is the slow
obvious version this one is checked against. State lives in two flat arrays (float64 and int64) so
that a log fed in chunks continues exactly where it stopped; the ``F_*``/``I_*`` constants below are
their layout. Quaternions are (w, x, y, z) and kept in scalars inside the loop (no allocation);
angular velocities are in the world frame, so a rotation by ω·dt acts on the left: q ← exp(ω·dt) ⊗ q.
"""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np
import numpy.typing as npt


def _use_writable_cache_dir() -> None:
    """Point numba's cache at ``~/.cache/mirrorkit/numba`` when the package directory is read-only.

    numba reads ``NUMBA_CACHE_DIR`` when it is imported, so this runs before ``import numba``; a value
    the user set is kept.
    """
    if "NUMBA_CACHE_DIR" in os.environ or os.access(Path(__file__).parent, os.W_OK):
        return
    base = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    os.environ["NUMBA_CACHE_DIR"] = str(base / "mirrorkit" / "numba")


_use_writable_cache_dir()

import numba as nb  # noqa: E402  (after the cache directory is chosen)

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]
BoolArray = npt.NDArray[np.bool_]

# Methods (ip[IP_METHOD]).
FILTERED_SLERP, SLERP, FILTER = 0, 1, 2
# Per-input status written to ``status``.
IGNORED, TARGET, REJECTED, JUMP = 0, 1, 2, 3

# Float parameters fp[...]: dt [s]; limits ω_max, v_max, α_max, a_max; the filter's g2, c1, c2 and
# lag 1/a_slow (eq. F); the outlier speeds; the settling tolerance.
FP_DT, FP_WMAX, FP_VMAX, FP_ALPHA, FP_AMAX = range(5)
FP_G2, FP_C1, FP_C2, FP_LAG, FP_OUT_V, FP_OUT_W, FP_EPS = range(5, 12)
FP_SIZE = 12
# Integer parameters ip[...]: output period [ns], method, sync, keep stage 1, alpha set, a_max set.
IP_PERIOD, IP_METHOD, IP_SYNC, IP_KEEP, IP_HAS_ALPHA, IP_HAS_AMAX = range(6)
IP_SIZE = 6

# Float state fs[...]: output pose and velocities, the previous inner (first-stage) velocities, the
# stage-1 piece (start q0, unit axis n and angle θ in the world frame, end q_end, duration T_q;
# start p0, end p_end, T_p), the last accepted and the last rejected target.
F_Q = 0  # output q (4)
F_W = 4  # output ω [rad/s] (3)
F_W1 = 7  # inner velocity of the rotation filter, last tick (3)
F_P = 10  # output p [m] (3)
F_V = 13  # output v [m/s] (3)
F_V1 = 16  # inner velocity of the position filter, last tick (3)
F_SQ0 = 19  # stage-1 q0 (4)
F_SN = 23  # stage-1 unit axis n (3)
F_STH = 26  # stage-1 angle θ [rad]
F_SQE = 27  # stage-1 q_end (4)
F_STQ = 31  # stage-1 T_q [s]
F_SP0 = 32  # stage-1 p0 (3)
F_SPE = 35  # stage-1 p_end (3)
F_STP = 38  # stage-1 T_p [s]
F_AP = 39  # last accepted target p (3)
F_AQ = 42  # last accepted target q (4)
F_RP = 46  # last rejected sample p (3)
F_RQ = 49  # last rejected sample q (4)
F_GUARD_MAX = 53  # the largest relative excess a guard removed, |x|/limit − 1
F_SIZE = 54
# Integer state is_[...].
I_K = 0  # index of the next tick
I_T0 = 1  # t0 [ns]
I_STL = 2  # start time of the stage-1 piece [ns]
I_AT = 3  # time of the last accepted target [ns]
I_RT = 4  # time of the last rejected sample [ns]
I_HAS_REJ = 5  # a rejected sample waits for confirmation
I_GUARD = 6  # guard clamps counted
I_ACCEL = 7  # ticks where the acceleration limiting acted (saturation)
I_SIZE = 8

#: A guard clamp larger than this (relative, the tolerance of the guarantee) is counted; smaller ones
#: compensate rounding (e.g. of a position far from the origin plus a small step) and only enter the
#: largest excess (F_GUARD_MAX).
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
def _stage1_q(fs: FloatArray, t_l: int, t_ns: int) -> tuple[float, float, float, float]:
    """Stage-1 orientation at t_ns: exp(u·θ·n) ⊗ q0 with u = min((t − t_l)/T_q, 1) (paper eqs. 1, 8)."""
    elapsed = (t_ns - t_l) * 1e-9
    if elapsed >= fs[F_STQ]:
        return fs[F_SQE], fs[F_SQE + 1], fs[F_SQE + 2], fs[F_SQE + 3]
    if fs[F_STH] == 0.0:
        return fs[F_SQ0], fs[F_SQ0 + 1], fs[F_SQ0 + 2], fs[F_SQ0 + 3]
    h = 0.5 * (elapsed / fs[F_STQ]) * fs[F_STH]
    c = math.cos(h)
    s = math.sin(h)
    return _qmul(
        c,
        s * fs[F_SN],
        s * fs[F_SN + 1],
        s * fs[F_SN + 2],
        fs[F_SQ0],
        fs[F_SQ0 + 1],
        fs[F_SQ0 + 2],
        fs[F_SQ0 + 3],
    )


@_inline
def _stage1_p(fs: FloatArray, t_l: int, t_ns: int) -> tuple[float, float, float]:
    """Stage-1 position at t_ns: p0 + u·(p_end − p0), u = min((t − t_l)/T_p, 1)."""
    elapsed = (t_ns - t_l) * 1e-9
    if elapsed >= fs[F_STP]:
        return fs[F_SPE], fs[F_SPE + 1], fs[F_SPE + 2]
    u = elapsed / fs[F_STP]
    return (
        fs[F_SP0] + u * (fs[F_SPE] - fs[F_SP0]),
        fs[F_SP0 + 1] + u * (fs[F_SPE + 1] - fs[F_SP0 + 1]),
        fs[F_SP0 + 2] + u * (fs[F_SPE + 2] - fs[F_SP0 + 2]),
    )


@_inline
def _shorter_way(
    qw: float, qx: float, qy: float, qz: float, fs: FloatArray, off: int
) -> tuple[float, float, float, float, float, float, float, float]:
    """±q, whichever is the shorter way from the quaternion at fs[off] (paper eq. 2), and the
    relative rotation q ⊗ q_from* with that sign.

    The relative rotation's w is q_from·q, so its canonical sign is the paper's rule; at exactly 180°
    (w = 0) the vector part's sign decides, so that −q gives the same result, bit for bit.
    """
    rw, rx, ry, rz = _qmul(qw, qx, qy, qz, fs[off], -fs[off + 1], -fs[off + 2], -fs[off + 3])
    if _canon(rw, rx, ry, rz) != (rw, rx, ry, rz):
        return -qw, -qx, -qy, -qz, -rw, -rx, -ry, -rz
    return qw, qx, qy, qz, rw, rx, ry, rz


@_jit
def _plausible(
    fs: FloatArray,
    off_p: int,
    off_q: int,
    t_ref: int,
    t_ns: int,
    p: FloatArray,
    q: FloatArray,
    fp: FloatArray,
) -> bool:
    """Whether (p, q) at t_ns is reachable from the reference sample at t_ref within the outlier speeds."""
    span = (t_ns - t_ref) * 1e-9
    dx = p[0] - fs[off_p]
    dy = p[1] - fs[off_p + 1]
    dz = p[2] - fs[off_p + 2]
    dist = math.sqrt(dx * dx + dy * dy + dz * dz)
    # Angle between the two orientations: of q ⊗ q_ref*.
    rw, rx, ry, rz = _qmul(q[0], q[1], q[2], q[3], fs[off_q], -fs[off_q + 1], -fs[off_q + 2], -fs[off_q + 3])
    angle = 2.0 * math.atan2(math.sqrt(rx * rx + ry * ry + rz * rz), abs(rw))
    return dist <= fp[FP_OUT_V] * span and angle <= fp[FP_OUT_W] * span


@_jit
def _new_target(
    fs: FloatArray,
    is_: IntArray,
    fp: FloatArray,
    ip: IntArray,
    t_ns: int,
    p: FloatArray,
    q: FloatArray,
    T_s: float,
) -> None:
    """Start a stage-1 piece at t_ns from the current stage-1 output toward (p, q) (paper eqs. 2, 5–6)."""
    n = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    qw, qx, qy, qz = q[0] / n, q[1] / n, q[2] / n, q[3] / n
    t_l = is_[I_STL]
    # Where stage 1 is now (evaluated before the piece is replaced): the new piece's start.
    fs[F_SQ0], fs[F_SQ0 + 1], fs[F_SQ0 + 2], fs[F_SQ0 + 3] = _stage1_q(fs, t_l, t_ns)
    p0x, p0y, p0z = _stage1_p(fs, t_l, t_ns)
    qw, qx, qy, qz, rw, rx, ry, rz = _shorter_way(qw, qx, qy, qz, fs, F_SQ0)
    nx, ny, nz, theta = _axis_angle(rw, rx, ry, rz)
    dx, dy, dz = p[0] - p0x, p[1] - p0y, p[2] - p0z
    # Paper eqs. (5)–(6) with the rotation angle θ (twice the paper's Θ): T = max(θ/ω_max, T_s).
    T_q = max(theta / fp[FP_WMAX], T_s)
    T_p = max(math.sqrt(dx * dx + dy * dy + dz * dz) / fp[FP_VMAX], T_s)
    if ip[IP_SYNC]:
        T_q = T_p = max(T_q, T_p)
    fs[F_SN], fs[F_SN + 1], fs[F_SN + 2], fs[F_STH] = nx, ny, nz, theta
    fs[F_SQE], fs[F_SQE + 1], fs[F_SQE + 2], fs[F_SQE + 3] = qw, qx, qy, qz
    fs[F_STQ] = T_q
    fs[F_SP0], fs[F_SP0 + 1], fs[F_SP0 + 2] = p0x, p0y, p0z
    fs[F_SPE], fs[F_SPE + 1], fs[F_SPE + 2] = p[0], p[1], p[2]
    fs[F_STP] = T_p
    is_[I_STL] = t_ns


@_jit
def _take_input(
    fs: FloatArray,
    is_: IntArray,
    fp: FloatArray,
    ip: IntArray,
    t_ns: int,
    p: FloatArray,
    q: FloatArray,
    T_s: float,
) -> int:
    """Gate one new target against the last accepted one (outliers) and follow it; return its status."""
    if _plausible(fs, F_AP, F_AQ, is_[I_AT], t_ns, p, q, fp):
        status = TARGET
    elif is_[I_HAS_REJ] and _plausible(fs, F_RP, F_RQ, is_[I_RT], t_ns, p, q, fp):
        status = JUMP  # the previous sample was no outlier: the target did jump, and stayed
    else:
        for i in range(3):
            fs[F_RP + i] = p[i]
        for i in range(4):
            fs[F_RQ + i] = q[i]
        is_[I_RT] = t_ns
        is_[I_HAS_REJ] = 1
        return REJECTED
    for i in range(3):
        fs[F_AP + i] = p[i]
    for i in range(4):
        fs[F_AQ + i] = q[i]
    is_[I_AT] = t_ns
    is_[I_HAS_REJ] = 0
    if ip[IP_METHOD] == FILTER:
        # The filter follows the raw target (zero-order hold), kept as the end of stage 1 in the
        # hemisphere of the previous one (the same rule as eq. (2), so the sign of q does not matter).
        n = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
        qw, qx, qy, qz, _, _, _, _ = _shorter_way(q[0] / n, q[1] / n, q[2] / n, q[3] / n, fs, F_SQE)
        fs[F_SQE], fs[F_SQE + 1], fs[F_SQE + 2], fs[F_SQE + 3] = qw, qx, qy, qz
        for i in range(3):
            fs[F_SPE + i] = p[i]
    else:
        _new_target(fs, is_, fp, ip, t_ns, p, q, T_s)
    return status


@_inline
def _guard(
    fs: FloatArray,
    off_prev: int,
    x: float,
    y: float,
    z: float,
    ex: float,
    ey: float,
    ez: float,
    vmax: float,
    has_amax: int,
    amax: float,
    dt: float,
    lag: float,
) -> tuple[float, float, float, float, int]:
    """Limit one channel's inner velocity x (the filter's first stage) before the second stage.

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
    sx = x - fs[off_prev]
    sy = y - fs[off_prev + 1]
    sz = z - fs[off_prev + 2]
    step = math.sqrt(sx * sx + sy * sy + sz * sz)
    if step > amax * dt:
        limited = 1
        f = amax * dt / step
        x = fs[off_prev] + f * sx
        y = fs[off_prev + 1] + f * sy
        z = fs[off_prev + 2] + f * sz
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
def take_inputs(
    t_in: IntArray,
    p_in: FloatArray,
    q_in: FloatArray,
    changed: BoolArray,
    period: FloatArray,
    fp: FloatArray,
    ip: IntArray,
    fs: FloatArray,
    is_: IntArray,
    status: IntArray,
) -> None:
    """Take every input now (the caller knows they all belong to the next tick); see :func:`advance`."""
    for j in range(t_in.shape[0]):
        if changed[j]:
            status[j] = _take_input(fs, is_, fp, ip, t_in[j], p_in[j], q_in[j], period[j])


@_jit
def advance(
    t_in: IntArray,
    p_in: FloatArray,
    q_in: FloatArray,
    changed: BoolArray,
    period: FloatArray,
    n_ticks: int,
    tail: bool,
    fp: FloatArray,
    ip: IntArray,
    fs: FloatArray,
    is_: IntArray,
    out_t: IntArray,
    out_p: FloatArray,
    out_q: FloatArray,
    out_v: FloatArray,
    out_w: FloatArray,
    out_ps: FloatArray,
    out_qs: FloatArray,
    status: IntArray,
) -> tuple[int, bool]:
    """Run up to ``n_ticks`` output ticks, taking each input at the first tick at or after its time.

    Args:
        t_in, p_in, q_in, changed, period: Inputs (n,) not yet taken, in time order; ``changed`` marks
            new targets and ``period`` is the observer's T_s [s] after each. All must have a time at
            or before the last tick run (the caller splits the stream so).
        n_ticks: Ticks to run (``tail``: at most this many).
        tail: Stop after the first sample that rests on the last target (docs/algorithm.md, tail).
        fp, ip: Parameters (``FP_*``, ``IP_*``). fs, is_: State (``F_*``, ``I_*``), updated.
        out_*: Output rows, at least ``n_ticks``; ``out_ps``/``out_qs`` (stage 1) only with ip[IP_KEEP].
        status: Per input, IGNORED/TARGET/REJECTED/JUMP (written).

    Returns:
        The number of ticks run (rows written), and whether the last one rests (``tail`` only).
    """
    dt = fp[FP_DT]
    method = ip[IP_METHOD]
    period_ns = ip[IP_PERIOD]
    g2, c1, c2, lag = fp[FP_G2], fp[FP_C1], fp[FP_C2], fp[FP_LAG]
    wmax, vmax = fp[FP_WMAX], fp[FP_VMAX]
    has_alpha, alpha, has_amax, amax = ip[IP_HAS_ALPHA], fp[FP_ALPHA], ip[IP_HAS_AMAX], fp[FP_AMAX]
    limited = method == FILTERED_SLERP
    keep = ip[IP_KEEP]
    eps = fp[FP_EPS]
    t0 = is_[I_T0]
    k = is_[I_K]
    # The output state in scalars for the loop; written back at the end.
    qw, qx, qy, qz = fs[F_Q], fs[F_Q + 1], fs[F_Q + 2], fs[F_Q + 3]
    wx, wy, wz = fs[F_W], fs[F_W + 1], fs[F_W + 2]
    px, py, pz = fs[F_P], fs[F_P + 1], fs[F_P + 2]
    vx, vy, vz = fs[F_V], fs[F_V + 1], fs[F_V + 2]
    n_guard = 0
    n_accel = 0
    guard_max = fs[F_GUARD_MAX]
    n_in = t_in.shape[0]
    j = 0
    n_out = n_ticks
    rested = False
    for r in range(n_ticks):
        t_k = t0 + k * period_ns
        while j < n_in and t_in[j] <= t_k:
            if changed[j]:
                status[j] = _take_input(fs, is_, fp, ip, t_in[j], p_in[j], q_in[j], period[j])
            j += 1
        if method == FILTER:
            rqw, rqx, rqy, rqz = fs[F_SQE], fs[F_SQE + 1], fs[F_SQE + 2], fs[F_SQE + 3]
            rpx, rpy, rpz = fs[F_SPE], fs[F_SPE + 1], fs[F_SPE + 2]
        else:
            rqw, rqx, rqy, rqz = _stage1_q(fs, is_[I_STL], t_k)
            rpx, rpy, rpz = _stage1_p(fs, is_[I_STL], t_k)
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
                    fs, F_W1, ix, iy, iz, ex, ey, ez, wmax, has_alpha, alpha, dt, lag
                )
                jx, jy, jz, over_v, lim_v = _guard(
                    fs, F_V1, jx, jy, jz, epx, epy, epz, vmax, has_amax, amax, dt, lag
                )
                n_accel += lim_w | lim_v
                n_guard += (over_w > GUARD_COUNT_REL) + (over_v > GUARD_COUNT_REL)
                guard_max = max(guard_max, over_w, over_v)
            fs[F_W1], fs[F_W1 + 1], fs[F_W1 + 2] = ix, iy, iz
            fs[F_V1], fs[F_V1 + 1], fs[F_V1 + 2] = jx, jy, jz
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
        if tail and _rests(fs, is_, out_p, out_q, out_v, out_w, r, t_k, method, eps):
            n_out = r + 1
            rested = True
            break
    fs[F_Q], fs[F_Q + 1], fs[F_Q + 2], fs[F_Q + 3] = qw, qx, qy, qz
    fs[F_W], fs[F_W + 1], fs[F_W + 2] = wx, wy, wz
    fs[F_P], fs[F_P + 1], fs[F_P + 2] = px, py, pz
    fs[F_V], fs[F_V + 1], fs[F_V + 2] = vx, vy, vz
    is_[I_K] = k
    is_[I_GUARD] += n_guard
    fs[F_GUARD_MAX] = guard_max
    is_[I_ACCEL] += n_accel
    return n_out, rested


@_jit
def _rests(
    fs: FloatArray,
    is_: IntArray,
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
    if method != FILTER and (t_k - is_[I_STL]) * 1e-9 < max(fs[F_STQ], fs[F_STP]):
        return False
    w2 = out_w[r, 0] ** 2 + out_w[r, 1] ** 2 + out_w[r, 2] ** 2
    v2 = out_v[r, 0] ** 2 + out_v[r, 1] ** 2 + out_v[r, 2] ** 2
    dx = out_p[r, 0] - fs[F_SPE]
    dy = out_p[r, 1] - fs[F_SPE + 1]
    dz = out_p[r, 2] - fs[F_SPE + 2]
    rw, rx, ry, rz = _qmul(
        out_q[r, 0],
        out_q[r, 1],
        out_q[r, 2],
        out_q[r, 3],
        fs[F_SQE],
        -fs[F_SQE + 1],
        -fs[F_SQE + 2],
        -fs[F_SQE + 3],
    )
    angle = 2.0 * math.atan2(math.sqrt(rx * rx + ry * ry + rz * rz), abs(rw))
    e2 = eps * eps
    return w2 <= e2 and v2 <= e2 and dx * dx + dy * dy + dz * dz <= e2 and angle <= eps
