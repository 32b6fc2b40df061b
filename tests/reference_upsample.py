"""A slow, obvious, pure-Python up-sampler — the executable specification the numba kernel is checked
against (to 1e-12) in ``tests/upsampling/test_upsample.py`` — and the test logs the upsampler tests share.

:func:`reference_upsample` goes one tick at a time, one input sample at a time, written for reading
rather than speed. It shares only the frequency observer (:class:`mirrorkit.prepare.rate.FrequencyObserver`)
and the quaternion helpers with the real implementation; SLERP is written as the paper's eq. (3)
with the sign rule (2), not as the exponential map the kernel uses, and the logarithm with atan2,
not with the kernel's series.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from mirrorkit.core import quat
from mirrorkit.core.stream import PoseStream, Source
from mirrorkit.prepare.rate import FrequencyObserver
from mirrorkit.upsampling.params import UpsampleParams
from mirrorkit.upsampling.trajectory import Trajectory

IGNORED, TARGET, REJECTED, JUMP = 0, 1, 2, 3
GUARD_COUNT_REL = 1e-6
SETTLE_EPS = 1e-6
TAIL_TIME_CONSTANTS = 60.0


def _norm(x: np.ndarray) -> float:
    return math.sqrt(float(np.dot(x, x)))


def _canonical(q: np.ndarray) -> np.ndarray:
    for c in q:
        if c != 0.0:
            return q if c > 0.0 else -q
    return q


@dataclass
class _Segment:
    """One stage-1 piece: from (q0, p0) at t_l toward (q_end, p_end) in T_q, T_p seconds."""

    t_l: int
    q0: np.ndarray
    q_end: np.ndarray
    theta_half: float  # the paper's Θ = arccos(q0·q_end), half the rotation angle
    T_q: float
    p0: np.ndarray
    p_end: np.ndarray
    T_p: float

    def q_at(self, t_ns: int) -> np.ndarray:
        elapsed = (t_ns - self.t_l) * 1e-9
        if elapsed >= self.T_q:
            return self.q_end
        u = elapsed / self.T_q
        if self.theta_half == 0.0:
            return self.q0
        # Paper eq. (3).
        s = math.sin(self.theta_half)
        out = (
            math.sin((1.0 - u) * self.theta_half) * self.q0 + math.sin(u * self.theta_half) * self.q_end
        ) / s
        return out / _norm(out)

    def p_at(self, t_ns: int) -> np.ndarray:
        elapsed = (t_ns - self.t_l) * 1e-9
        return self.p_end if elapsed >= self.T_p else self.p0 + (elapsed / self.T_p) * (self.p_end - self.p0)

    def done(self, t_ns: int) -> bool:
        return (t_ns - self.t_l) * 1e-9 >= max(self.T_q, self.T_p)


@dataclass
class ReferenceResult:
    t_ns: list[int] = field(default_factory=list)
    p: list[np.ndarray] = field(default_factory=list)
    q: list[np.ndarray] = field(default_factory=list)
    v: list[np.ndarray] = field(default_factory=list)
    w: list[np.ndarray] = field(default_factory=list)
    p_stage1: list[np.ndarray] = field(default_factory=list)
    q_stage1: list[np.ndarray] = field(default_factory=list)
    status: list[int] = field(default_factory=list)
    guard_clamps: int = 0
    guard_max_excess: float = 0.0
    accel_limited: int = 0
    settled: bool = False

    def arrays(self) -> dict[str, np.ndarray]:
        return {
            "t_ns": np.array(self.t_ns, dtype=np.int64),
            "p": np.array(self.p).reshape(-1, 3),
            "q": np.array(self.q).reshape(-1, 4),
            "v": np.array(self.v).reshape(-1, 3),
            "w": np.array(self.w).reshape(-1, 3),
            "p_slerp": np.array(self.p_stage1).reshape(-1, 3),
            "q_slerp": np.array(self.q_stage1).reshape(-1, 4),
            "status": np.array(self.status, dtype=np.int64),
        }


def reference_upsample(stream: PoseStream, params: UpsampleParams) -> ReferenceResult:
    """Up-sample ``stream`` tick by tick (see docs/algorithm.md for the method)."""
    res = ReferenceResult(status=[IGNORED] * len(stream))
    period_ns = 10**9 // params.rate_hz
    dt = period_ns * 1e-9
    # Poles of τs² + Ds + K; each becomes a first-order stage x ← x + g·(input − x), g = 1 − e^(−a·dt).
    root = math.sqrt(max(params.D**2 - 4.0 * params.K * params.tau, 0.0))
    a_fast = (params.D + root) / (2.0 * params.tau)
    a_slow = params.K / (params.tau * a_fast)
    g1 = -math.expm1(-a_fast * dt)
    g2 = -math.expm1(-a_slow * dt)
    c1 = g1 / dt
    c2 = g1 * (1.0 - g2) / g2
    method = params.method
    limits = {"q": params.omega_max_rad_s, "p": params.v_max_m_s}
    accel = {"q": params.alpha_max_rad_s2, "p": params.a_max_m_s2}

    changed, period = FrequencyObserver(params.initial_period_s).update(
        stream.t_ns, stream.p, stream.q, stream.valid
    )
    valid_idx = np.flatnonzero(stream.valid)
    if valid_idx.size == 0:
        return res
    i0 = int(valid_idx[0])
    t0 = int(stream.t_ns[i0])
    res.status[i0] = TARGET
    q_out = _canonical(stream.q[i0] / _norm(stream.q[i0]))
    p_out = stream.p[i0].astype(np.float64).copy()
    vel = {"q": np.zeros(3), "p": np.zeros(3)}
    inner_prev = {"q": np.zeros(3), "p": np.zeros(3)}
    seg = _Segment(t0, q_out, q_out, 0.0, 0.0, p_out, p_out, 0.0)  # at rest: a piece already over
    target_q, target_p = q_out, p_out
    accepted = (t0, p_out, q_out)
    rejected: tuple[int, np.ndarray, np.ndarray] | None = None
    prev_stage1 = (q_out, p_out)

    def plausible(t: int, p: np.ndarray, q: np.ndarray, ref: tuple[int, np.ndarray, np.ndarray]) -> bool:
        span = (t - ref[0]) * 1e-9
        angle = float(quat.rotation_angle(ref[2], q))
        return (
            _norm(p - ref[1]) <= params.outlier_speed_m_s * span and angle <= params.outlier_rate_rad_s * span
        )

    def new_target(j: int) -> None:
        nonlocal seg, target_q, target_p
        t = int(stream.t_ns[j])
        q_s, p_s = stream.q[j] / _norm(stream.q[j]), stream.p[j].astype(np.float64)
        target_p = p_s
        # Paper eq. (2): the shorter way, q0·q_s ≥ 0. At exactly 180° (q0·q_s = 0) both ways are as
        # short; the sign of the relative rotation's vector part decides, so −q_s gives the same path.
        # The raw target of ``filter`` is kept in the hemisphere of the previous one by the same rule.
        q0 = target_q if method == "filter" else seg.q_at(t)
        rel = quat.multiply(q_s, quat.conjugate(q0))
        if not np.array_equal(_canonical(rel), rel):
            q_s = -q_s
        if method == "filter":
            target_q = q_s
            return
        p0 = seg.p_at(t)
        dot = float(np.dot(q0, q_s))
        angle = float(quat.rotation_angle(q0, q_s))  # the rotation angle, 2Θ (docs/algorithm.md §1)
        T_s = float(period[j])
        T_q = max(angle / params.omega_max_rad_s, T_s)
        T_p = max(_norm(p_s - p0) / params.v_max_m_s, T_s)
        if params.sync:
            T_q = T_p = max(T_q, T_p)
        theta_half = math.acos(min(dot, 1.0))
        seg = _Segment(t, q0, q_s, theta_half, T_q, p0, p_s, T_p)
        target_q = q_s

    def take_inputs_up_to(t_k: int, j: int) -> int:
        nonlocal accepted, rejected
        n = len(stream)
        while j < n and int(stream.t_ns[j]) <= t_k:
            if changed[j]:
                t, p, q = int(stream.t_ns[j]), stream.p[j], stream.q[j]
                if plausible(t, p, q, accepted):
                    res.status[j] = TARGET
                elif rejected is not None and plausible(t, p, q, rejected):
                    res.status[j] = JUMP
                else:
                    res.status[j] = REJECTED
                    rejected = (t, p, q)
                if res.status[j] != REJECTED:
                    accepted = (t, p, q)
                    rejected = None
                    new_target(j)
            j += 1
        return j

    def excess(relative: float) -> None:
        if relative > GUARD_COUNT_REL:
            res.guard_clamps += 1
        res.guard_max_excess = max(res.guard_max_excess, relative)

    def guard(key: str, x: np.ndarray, error: np.ndarray) -> tuple[np.ndarray, bool]:
        """Limit an inner velocity; return it and whether acceleration limiting acted."""
        size = _norm(x)
        A = accel[key]
        if A is None:
            if size > limits[key]:
                excess(size / limits[key] - 1.0)
                x = x * (limits[key] / size)
            return x, False
        acted = False
        d = _norm(error)
        lag = 1.0 / a_slow
        # The speed from which braking at A (after the second stage's lag) stops within d.
        braking = 2.0 * d / (lag + math.sqrt(lag * lag + 2.0 * d / A))
        cap = min(limits[key], braking)
        if size > cap:
            acted = size > cap * (1.0 + GUARD_COUNT_REL)
            x = x * (cap / size)
        step = x - inner_prev[key]
        if _norm(step) > A * dt:
            acted = True
            x = inner_prev[key] + step * (A * dt / _norm(step))
        return x, acted

    def tick(t_k: int) -> None:
        """Emit the sample of tick k (time t_k), then advance the filter to tick k + 1."""
        nonlocal q_out, p_out, prev_stage1
        if method == "filter":
            q_ref, p_ref = target_q, target_p
        else:
            q_ref, p_ref = seg.q_at(t_k), seg.p_at(t_k)
        if method == "slerp":
            # Stage 1 only; the velocity is the chord from the previous tick (backward difference).
            q_out, p_out = q_ref, p_ref
            if res.t_ns:
                vel["q"] = quat.to_rotvec(quat.multiply(q_ref, quat.conjugate(prev_stage1[0]))) / dt
                vel["p"] = (p_ref - prev_stage1[1]) / dt
            prev_stage1 = (q_ref, p_ref)
        res.t_ns.append(t_k)
        res.p.append(p_out)
        res.q.append(q_out)
        res.v.append(vel["p"])
        res.w.append(vel["q"])
        res.p_stage1.append(p_ref)
        res.q_stage1.append(q_ref)
        if method == "slerp":
            return
        # Stage 2: τ·ω̇ = K·e − D·ω as two first-order stages; e is the world-frame rotation vector
        # from the output to the reference (the full angle, not the paper's half-angle e_0).
        errors = {
            "q": quat.to_rotvec(quat.multiply(q_ref, quat.conjugate(q_out))),
            "p": p_ref - p_out,
        }
        limiting = False
        for key in ("q", "p"):
            inner = c1 * errors[key] - c2 * vel[key]
            if method == "filtered-slerp":
                inner, acted = guard(key, inner, errors[key])
                limiting = limiting or acted
            inner_prev[key] = inner
            new = vel[key] + g2 * (inner - vel[key])
            if method == "filtered-slerp" and _norm(new) > limits[key]:
                excess(_norm(new) / limits[key] - 1.0)
                new = new * (limits[key] / _norm(new))
            vel[key] = new
        res.accel_limited += limiting
        q_next = quat.multiply(quat.from_rotvec(dt * vel["q"]), q_out)
        q_out = q_next / _norm(q_next)
        p_out = p_out + dt * vel["p"]

    def last_sample_settled(t_k: int) -> bool:
        return (
            (method == "filter" or seg.done(t_k))
            and _norm(res.w[-1]) <= SETTLE_EPS
            and _norm(res.v[-1]) <= SETTLE_EPS
            and float(quat.rotation_angle(res.q[-1], target_q)) <= SETTLE_EPS
            and _norm(res.p[-1] - target_p) <= SETTLE_EPS
        )

    j = i0 + 1
    t_last = int(stream.t_ns[-1])
    k = 0
    while t0 + k * period_ns <= t_last:
        j = take_inputs_up_to(t0 + k * period_ns, j)
        tick(t0 + k * period_ns)
        k += 1
    # Tail: every input is taken at the first tick after t_last; then run on until a sample rests on
    # the last target, or for at most the rest of the stage-1 piece plus 60 slow time constants, plus
    # for an acceleration-limited channel 4·(V/A + √(d/A)) (d: from the output to the target).
    j = take_inputs_up_to(t0 + k * period_ns, j)
    remaining = max(0.0, max(seg.T_q, seg.T_p) - (t0 + k * period_ns - seg.t_l) * 1e-9)
    cap_s = remaining + TAIL_TIME_CONSTANTS / a_slow
    far = {"q": float(quat.rotation_angle(q_out, target_q)), "p": _norm(p_out - target_p)}
    for key in ("q", "p"):
        A = accel[key]
        if method == "filtered-slerp" and A is not None:
            cap_s += 4.0 * (limits[key] / A + math.sqrt(far[key] / A))
    cap = math.ceil(cap_s / dt)
    for _ in range(cap):
        t_k = t0 + k * period_ns
        tick(t_k)
        k += 1
        if last_sample_settled(t_k):
            res.settled = True
            break
    return res


# --- Test logs ---------------------------------------------------------------------------------

SOURCE = Source(path="<test>", format="test", name="hand")


def paper_signal(rate_hz: float = 25.0, duration_s: float = 4.0, scale: float = 1.0) -> PoseStream:
    """An artificial hand motion sampled at ``rate_hz``, like the paper's Section III test signal.

    Three sinusoidal rotation-vector components (0.35–0.8 Hz) fast enough at ``scale`` 1 for the
    raw signal to exceed 2 rad/s, and a position on a Lissajous curve.
    """
    n = int(round(duration_s * rate_hz)) + 1
    t_ns = np.round(np.arange(n) * (1e9 / rate_hz)).astype(np.int64)
    t = t_ns * 1e-9
    rv = scale * np.column_stack(
        [
            0.9 * np.sin(2 * np.pi * 0.5 * t),
            0.6 * np.sin(2 * np.pi * 0.35 * t + 1.0),
            0.7 * np.sin(2 * np.pi * 0.8 * t),
        ]
    )
    p = (
        scale
        * 0.3
        * np.column_stack(
            [np.sin(2 * np.pi * 0.4 * t), np.cos(2 * np.pi * 0.3 * t), 0.5 * np.sin(2 * np.pi * 0.9 * t)]
        )
    )
    return PoseStream.from_arrays(t_ns, p, quat.from_rotvec(rv), SOURCE)


def random_log(
    rng: np.random.Generator,
    *,
    rate_hz: float | None = None,
    n: int | None = None,
    step_rad: float | None = None,
    step_m: float | None = None,
    hold: float = 0.2,
    invalid: float = 0.1,
    flips: float = 0.3,
    jitter: bool | None = None,
) -> PoseStream:
    """A random cleaned-looking log: a random walk of poses with held samples, invalid samples,
    random quaternion signs and timing jitter; parameters left None are drawn from ``rng``."""
    rate_hz = float(rng.choice([10.0, 25.0, 30.0, 100.0, 1000.0])) if rate_hz is None else rate_hz
    n = int(rng.integers(2, 40)) if n is None else n
    step_rad = float(rng.choice([0.0, 0.02, 0.1, 0.5, 1.5, 3.0])) if step_rad is None else step_rad
    step_m = float(rng.choice([0.0, 0.005, 0.05, 0.3])) if step_m is None else step_m
    jitter = bool(rng.random() < 0.5) if jitter is None else jitter
    period_ns = int(1e9 / rate_hz)
    steps = np.full(n, period_ns, dtype=np.int64)
    if jitter:
        steps += rng.integers(-period_ns // 4, period_ns // 4 + 1, size=n)
    t_ns = int(rng.integers(0, 10**15)) + np.cumsum(steps)
    q = np.empty((n, 4))
    q[0] = quat.normalize(rng.normal(size=4))
    for i in range(1, n):
        q[i] = quat.multiply(quat.from_rotvec(rng.normal(size=3) * step_rad), q[i - 1])
    p = rng.normal(size=3) + np.cumsum(rng.normal(size=(n, 3)) * step_m, axis=0)
    held = np.flatnonzero(rng.random(n) < hold)
    for i in held[held > 0]:
        q[i], p[i] = q[i - 1], p[i - 1]
    q *= np.where(rng.random(n) < flips, -1.0, 1.0)[:, None]
    valid = rng.random(n) >= invalid
    return PoseStream.from_arrays(t_ns, p, quat.normalize(q), SOURCE, valid=valid)


def assert_guarantees(traj: Trajectory, params: UpsampleParams, *, rel: float = 1e-6) -> None:
    """Assert what :mod:`mirrorkit.upsampling.upsampler` promises of every output (docs/algorithm.md).

    The exact grid; unit quaternions (1e-12) in one hemisphere from sample to sample; the reported
    velocities are the finite differences of the poses; and for the limited methods |ω| ≤ ω_max and
    |v| ≤ v_max at every sample, both as the velocity state and as finite differences of the poses,
    and (``filtered-slerp``) the acceleration limits on both, all to within ``rel`` relative.
    """
    if len(traj) == 0:
        return
    period = params.period_ns
    dt = period * 1e-9
    assert np.all(np.diff(traj.t_ns) == period)
    assert np.max(np.abs(np.linalg.norm(traj.q, axis=1) - 1.0)) <= 1e-12
    assert np.all(np.einsum("ij,ij->i", traj.q[1:], traj.q[:-1]) > 0.0)
    w_fd = quat.to_rotvec(quat.multiply(traj.q[1:], quat.conjugate(traj.q[:-1]))) / dt
    v_fd = np.diff(traj.p, axis=0) / dt
    assert np.allclose(w_fd, traj.w[1:], rtol=0.0, atol=1e-8)
    assert np.allclose(v_fd, traj.v[1:], rtol=0.0, atol=1e-8 * (1.0 + np.max(np.abs(traj.p))))
    if params.method == "filter":
        return
    for state, fd, limit in ((traj.w, w_fd, params.omega_max_rad_s), (traj.v, v_fd, params.v_max_m_s)):
        assert np.max(np.linalg.norm(state, axis=1)) <= limit * (1.0 + rel)
        if fd.shape[0]:
            assert np.max(np.linalg.norm(fd, axis=1)) <= limit * (1.0 + rel)
    if params.method != "filtered-slerp":
        return
    zero = np.zeros((1, 3))
    for state, fd, limit in (
        (traj.w, w_fd, params.alpha_max_rad_s2),
        (traj.v, v_fd, params.a_max_m_s2),
    ):
        if limit is None:
            continue
        assert np.max(np.linalg.norm(np.diff(state, axis=0, prepend=zero), axis=1)) / dt <= limit * (1 + rel)
        if fd.shape[0] > 1:
            assert np.max(np.linalg.norm(np.diff(fd, axis=0), axis=1)) / dt <= limit * (1.0 + rel)
