"""The soaks' random cases and their workers (run in worker processes by ``test_soak_*.py``).

Every case is drawn from its own seed, so a failure names the seed that reproduces it:
``joint_case(seed)`` / ``upsample_case(seed)``. The log counts come from the environment
(``MIRRORKIT_SOAK_JOINT_LOGS``, ``MIRRORKIT_SOAK_UPSAMPLE_LOGS``; ``make soak`` sets the full ones)
and the worker count from ``MIRRORKIT_SOAK_WORKERS`` (default 2, the cores of this machine).
"""

from __future__ import annotations

import multiprocessing
import os
import time
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from joint_check import Limits, Tally, check

WORKERS = int(os.environ.get("MIRRORKIT_SOAK_WORKERS", "2"))
JOINT_KINDS = ("gentle", "fast", "unreachable", "grazing")
JOINT_ROBOTS = ("panda", "xarm7", "ur5")
PERIOD_NS = 1_000_000  # 1 kHz
#: A joint may end this far past the position margin asked for [rad], as the ``joint_position``
#: check allows (``checks.REL_TOL``): the brake search is exact to ~1e-12 rad. The robot's own
#: limits get no allowance (the motion keeps ``_joint_limits_kernel.POSITION_MARGIN`` inside them).
MARGIN_ROUNDING_RAD = 1e-9


def env_count(name: str, default: int) -> int:
    """A log count from the environment variable ``name`` (default when unset)."""
    value = os.environ.get(name, "")
    return int(value.replace("_", "")) if value else default


def run_parallel(worker: Callable[[range], Any], count: int, chunk: int) -> Iterator[Any]:
    """``worker`` over seeds 0..count−1 in chunks of ``chunk``, in ``WORKERS`` spawned processes
    (fresh interpreters: no state forked from pytest), results in any order."""
    chunks = [range(s, min(s + chunk, count)) for s in range(0, count, chunk)]
    if WORKERS <= 1:
        yield from map(worker, chunks)
        return
    ctx = multiprocessing.get_context("spawn")
    with ctx.Pool(WORKERS) as pool:
        yield from pool.imap_unordered(worker, chunks)


# ------------------------------------------------------------------------------------------------
# Joint motion: random 1 kHz tool targets through mirrorkit.motion.ik.solve_ik

_ROBOTS: dict[str, Any] = {}


def robot(name: str) -> Any:
    """The built-in robot with its default profile (Panda: franka; xarm7, ur5: urdf), cached."""
    from mirrorkit.robot.model import load_robot

    if name not in _ROBOTS:
        _ROBOTS[name] = load_robot(name)
    return _ROBOTS[name]


@dataclass(frozen=True)
class JointCase:
    """One random log of the joint-motion soak (what its seed drew)."""

    seed: int
    robot: str
    kind: str
    samples: int
    start: str
    jumps: int
    noise_m: float
    margin_rad: float
    twist: bool
    params: dict[str, float] = field(default_factory=dict)

    def describe(self) -> str:
        return (
            f"seed {self.seed}: {self.robot} {self.kind}, {self.samples} samples, start {self.start}, "
            f"{self.jumps} jumps, noise {self.noise_m:g} m, position_margin_rad {self.margin_rad:g}, "
            f"twist {self.twist}, IK params {self.params or 'default'}"
        )


def _smooth(
    rng: np.random.Generator, t: np.ndarray, amplitude: float, f_lo: float, f_hi: float
) -> np.ndarray:
    """(M, 3): a sum of three a·(1 − cos 2πft) per axis (at rest at t = 0)."""
    out = np.zeros((t.shape[0], 3))
    for _ in range(3):
        a = rng.uniform(-amplitude, amplitude, 3)
        f = rng.uniform(f_lo, f_hi, 3)
        out += a * (1.0 - np.cos(2.0 * np.pi * f * t[:, None]))
    return out / 3.0


def joint_case(seed: int) -> tuple[JointCase, dict[str, Any]]:
    """The case of ``seed`` and the arguments of its ``solve_ik`` call."""
    from mirrorkit.core import quat
    from mirrorkit.motion.ik import IKParams
    from mirrorkit.robot.model import forward_kinematics

    rng = np.random.default_rng([20261214, seed])
    name = JOINT_ROBOTS[seed % len(JOINT_ROBOTS)]
    arm = robot(name)
    lim = arm.limits
    n = arm.nq
    kind = JOINT_KINDS[int(rng.integers(len(JOINT_KINDS)))]
    m = int(rng.integers(500, 3001))  # 0.5-3 s at 1 kHz
    t = np.arange(m) * 1e-3
    t_ns = int(rng.integers(0, 10**15)) + np.arange(m, dtype=np.int64) * PERIOD_NS

    start = str(rng.choice(["default", "home", "near-home", "random"], p=[0.3, 0.2, 0.3, 0.2]))
    inside = lim.q_min + 0.01 * (lim.q_max - lim.q_min), lim.q_max - 0.01 * (lim.q_max - lim.q_min)
    if start in ("default", "home"):
        q0 = arm.q_home.copy()
    elif start == "near-home":
        q0 = np.clip(arm.q_home + rng.normal(0.0, 0.3, n), *inside)
    else:
        q0 = rng.uniform(*inside)
    p0, w0 = forward_kinematics(arm, q0[None, :])

    noise = 0.0
    if kind == "gentle":
        p = p0 + _smooth(rng, t, 0.05, 0.05, 1.0)
        r = _smooth(rng, t, 0.2, 0.05, 1.0)
    elif kind == "fast":
        p = p0 + _smooth(rng, t, 0.4, 1.0, 6.0)
        r = _smooth(rng, t, 1.5, 1.0, 6.0)
        noise = float(rng.choice([0.0, 1e-4, 1e-3, 5e-3]))
    elif kind == "unreachable":
        shoulder, radius = arm.reach_sphere()
        d = rng.normal(size=3)
        d /= np.linalg.norm(d)
        far = shoulder + d * radius * rng.uniform(1.05, 2.5)
        ramp = np.clip(t / rng.uniform(0.05, 1.5), 0.0, 1.0)
        ramp = 0.5 - 0.5 * np.cos(np.pi * ramp)
        p = p0 + ramp[:, None] * (far - p0) + _smooth(rng, t, 0.1, 0.2, 3.0)
        r = _smooth(rng, t, 1.0, 0.1, 2.0)
        if rng.random() < 0.5:  # an orientation the arm cannot take there either
            w0 = quat.normalize(rng.normal(size=(1, 4)))
    else:  # grazing: the tool poses of joints driven to, along and past their position limits
        goal = q0.copy()
        joints = rng.choice(n, size=int(rng.integers(1, n + 1)), replace=False)
        for j in joints:
            side = lim.q_max[j] if rng.random() < 0.5 else lim.q_min[j]
            inward = -1.0 if side == lim.q_max[j] else 1.0
            goal[j] = side + inward * rng.uniform(-0.15, 0.05)  # up to 0.15 rad beyond, or just short
        ramp = np.clip(t / rng.uniform(0.1, 2.0), 0.0, 1.0)
        ramp = ramp * ramp * (3.0 - 2.0 * ramp)
        qt = q0 + ramp[:, None] * (goal - q0)
        qt += rng.uniform(0.0, 0.1) * np.sin(
            2.0 * np.pi * rng.uniform(0.5, 5.0) * t[:, None] + rng.uniform(0, 6, n)
        )
        p, w_path = forward_kinematics(arm, qt)
        r = np.zeros((m, 3))
        w0 = w_path
    w = quat.multiply(quat.from_rotvec(r), np.broadcast_to(w0, (m, 4)))
    if noise:
        p = p + rng.normal(0.0, noise, (m, 3))
        w = quat.multiply(quat.from_rotvec(rng.normal(0.0, 10.0 * noise, (m, 3))), w)
    jumps = int(rng.choice([0, 0, 1, 2, 3]))
    for k in np.sort(rng.integers(1, m, jumps)):
        p[k:] += rng.normal(0.0, float(rng.choice([0.02, 0.1, 0.4])), 3)
        w[k:] = quat.multiply(quat.from_rotvec(rng.normal(0.0, float(rng.choice([0.1, 0.5, 2.0])), 3)), w[k:])
    w = quat.normalize(w)

    twist = bool(rng.random() < 0.5)
    tw = None
    if twist:
        tw = np.zeros((m, 6))
        tw[1:, :3] = np.diff(p, axis=0) / 1e-3
        tw[1:, 3:] = quat.to_rotvec(quat.multiply(w[1:], quat.conjugate(w[:-1]))) / 1e-3
    margin = float(rng.choice([0.0, 0.0, 0.01, rng.uniform(0.0, 0.2)]))
    params: dict[str, float] = {}
    if rng.random() < 0.25:
        params = {
            "iterations": int(rng.integers(1, 5)),
            "tracking_frequency_rad_s": float(rng.uniform(5.0, 60.0)),
            "tracking_acceleration_max": float(rng.uniform(1.0, 50.0)),
            "limit_margin_rad": float(rng.uniform(0.0, 0.3)),
            "null_gain_per_s": float(rng.uniform(0.0, 5.0)),
            "limit_gain_per_s": float(rng.uniform(0.0, 30.0)),
        }
    case = JointCase(seed, name, kind, m, start, jumps, noise, margin, twist, params)
    kwargs = {
        "t_ns": t_ns,
        "p": p,
        "q_wxyz": w,
        "twist": tw,
        "params": IKParams(**params),  # type: ignore[arg-type]
        "q_init": None if start == "default" else q0,
        "position_margin_rad": margin,
    }
    return case, kwargs


@dataclass
class JointSoakResult:
    """What one worker found on its seeds."""

    tally: Tally = field(default_factory=Tally)
    margin_violations: int = 0
    margin_excess_rad: float = -np.inf
    margin_first: str | None = None
    by_kind: dict[str, int] = field(default_factory=dict)
    by_robot: dict[str, int] = field(default_factory=dict)
    held: int = 0  # samples where a joint limit held some joint (bound_by != free)
    unreached: int = 0  # logs with samples more than 1 mm / 1 deg from their target
    max_residual_mm: float = 0.0
    infinite_condition: list[int] = field(default_factory=list)  # seeds
    errors: list[str] = field(default_factory=list)
    ik_seconds: float = 0.0

    def add(self, other: JointSoakResult) -> None:
        self.tally.add(other.tally)
        self.margin_violations += other.margin_violations
        self.margin_excess_rad = max(self.margin_excess_rad, other.margin_excess_rad)
        self.margin_first = self.margin_first or other.margin_first
        for mine, theirs in ((self.by_kind, other.by_kind), (self.by_robot, other.by_robot)):
            for k, v in theirs.items():
                mine[k] = mine.get(k, 0) + v
        self.held += other.held
        self.unreached += other.unreached
        self.max_residual_mm = max(self.max_residual_mm, other.max_residual_mm)
        self.errors += other.errors
        self.infinite_condition += other.infinite_condition
        self.ik_seconds += other.ik_seconds


def _timed_solve(arm: Any, case: JointCase, kwargs: dict[str, Any], out: Any) -> Any:
    """``solve_ik`` of a case, its CPU time added to ``out.ik_seconds``; None (the error in
    ``out.errors``) when it raises a mirrorkit error."""
    from mirrorkit.core.errors import MirrorkitError
    from mirrorkit.motion.ik import solve_ik

    began = time.process_time()
    try:
        jt = solve_ik(arm, **kwargs)
    except MirrorkitError as exc:
        out.errors.append(f"{case.describe()}: {type(exc).__name__}: {exc}")
        return None
    out.ik_seconds += time.process_time() - began
    return jt


def joint_worker(seeds: Iterable[int]) -> JointSoakResult:
    """Solve and check the cases of ``seeds``."""

    out = JointSoakResult()
    for seed in seeds:
        case, kwargs = joint_case(seed)
        arm = robot(case.robot)
        jt = _timed_solve(arm, case, kwargs, out)
        if jt is None:
            continue
        lim = arm.limits
        found = check(jt.t_ns, jt.q, Limits.of(lim), label=case.describe())
        out.tally.add(found)
        if not (np.all(np.isfinite(jt.residual_mm)) and np.all(np.isfinite(jt.residual_deg))):
            out.errors.append(f"{case.describe()}: non-finite residual")
        # An exact singularity (σ_min = 0: the UR5's elbow at its ±π limit) has an infinite
        # condition number: counted, not an error.
        if not np.all(np.isfinite(jt.condition_number)):
            out.infinite_condition.append(case.seed)
        # The margin asked for: position_margin_rad inside each limit (at most a quarter of the
        # range), to MARGIN_ROUNDING_RAD.
        inset = np.clip(case.margin_rad, 0.0, 0.25 * (lim.q_max - lim.q_min))
        excess = np.maximum(lim.q_min + inset - jt.q, jt.q - (lim.q_max - inset))
        out.margin_excess_rad = max(out.margin_excess_rad, float(excess.max()))
        outside = excess > MARGIN_ROUNDING_RAD
        if outside.any():
            out.margin_violations += int(outside.any(axis=1).sum())
            k, j = np.argwhere(outside)[0]
            out.margin_first = out.margin_first or (
                f"{case.describe()}: sample {k} joint {j} q={jt.q[k, j]!r} outside "
                f"[{lim.q_min[j] + inset[j]!r}, {lim.q_max[j] - inset[j]!r}]"
            )
        out.by_kind[case.kind] = out.by_kind.get(case.kind, 0) + 1
        out.by_robot[case.robot] = out.by_robot.get(case.robot, 0) + 1
        out.held += int(np.any(jt.bound_by != 0, axis=1).sum())
        out.unreached += bool(np.any(jt.residual_mm > 1.0))
        out.max_residual_mm = max(out.max_residual_mm, float(jt.residual_mm.max()))
    return out


# ------------------------------------------------------------------------------------------------
# Up-sampler: the guarantee on random logs (moved here from test_soak_upsample.py to run in workers)


def upsample_params(rng: np.random.Generator) -> Any:
    from mirrorkit.upsampling.params import UpsampleParams

    a = float(rng.choice([5.0, 20.0, 50.0]))
    accel = rng.random() < 0.4
    return UpsampleParams(
        rate_hz=int(rng.choice([1000, 1000, 500, 200])),
        method=str(rng.choice(["filtered-slerp", "filtered-slerp", "filtered-slerp", "slerp", "filter"])),
        omega_max_rad_s=float(rng.choice([0.3, 2.0, 2.5, 6.0])),
        v_max_m_s=float(rng.choice([0.1, 1.0, 1.7])),
        alpha_max_rad_s2=float(rng.choice([2.0, 25.0, 100.0])) if accel else None,
        a_max_m_s2=float(rng.choice([1.0, 13.0, 50.0])) if accel else None,
        sync=bool(rng.random() < 0.7),
        K=a * a,
        D=2.0 * a * float(rng.choice([1.0, 1.0, 1.5])),
    )


@dataclass
class UpsampleSoakResult:
    logs: int = 0
    poses: int = 0
    unsettled: int = 0
    clamps: dict[str, int] = field(default_factory=lambda: {"critical": 0, "over-damped": 0})
    excess: dict[str, float] = field(default_factory=lambda: {"critical": 0.0, "over-damped": 0.0})
    failures: list[str] = field(default_factory=list)

    def add(self, other: UpsampleSoakResult) -> None:
        self.logs += other.logs
        self.poses += other.poses
        self.unsettled += other.unsettled
        for k in self.clamps:
            self.clamps[k] += other.clamps[k]
            self.excess[k] = max(self.excess[k], other.excess[k])
        self.failures += other.failures


def upsample_worker(seeds: Iterable[int]) -> UpsampleSoakResult:
    """Up-sample the random logs of ``seeds`` and assert the guarantee of each."""
    from reference_upsample import assert_guarantees, random_log

    from mirrorkit.upsampling.trajectory import Trajectory
    from mirrorkit.upsampling.upsampler import Upsampler

    out = UpsampleSoakResult()
    for seed in seeds:
        rng = np.random.default_rng([20240601, seed])
        params = upsample_params(rng)
        s = random_log(rng, n=int(rng.integers(2, 80)))
        ups = Upsampler(params)
        traj = Trajectory.concatenate([ups.feed(s), ups.finish()])
        try:
            assert_guarantees(traj, params)
        except AssertionError as exc:
            out.failures.append(f"seed {seed}: {params}: {exc}")
        out.logs += 1
        out.poses += len(traj)
        if not ups.settled:
            out.unsettled += 1
            out.failures.append(f"seed {seed}: {params}: the tail did not settle")
        if params.alpha_max_rad_s2 is None and params.method == "filtered-slerp":
            a_fast, a_slow = params.poles
            k = "critical" if a_fast == a_slow else "over-damped"
            out.clamps[k] += ups.guard_clamps
            out.excess[k] = max(out.excess[k], ups.guard_max_excess)
    return out


# ------------------------------------------------------------------------------------------------
# Joint motion with the torques in it ([ik] torque_limits): effort and torque rate, recomputed


@dataclass
class TorqueSoakResult:
    """What one worker found on its seeds: the joint limits (as :class:`JointSoakResult`), and
    the torques recomputed by Pinocchio's RNEA from the backward differences of the positions."""

    tally: Tally = field(default_factory=Tally)
    motions: int = 0
    samples: int = 0
    effort_violations: int = 0  # samples with some |τ_i| > τ_max,i
    rate_violations: int = 0  # samples with some |Δτ_i/Δt| > τ̇_max,i
    worst_effort: float = 0.0  # largest |τ|/τ_max
    worst_rate: float = 0.0  # largest |τ̇|/τ̇_max
    first: str | None = None
    held: int = 0  # samples where a torque row held some joint
    errors: list[str] = field(default_factory=list)
    ik_seconds: float = 0.0

    def add(self, other: TorqueSoakResult) -> None:
        self.tally.add(other.tally)
        for name in ("motions", "samples", "effort_violations", "rate_violations", "held", "ik_seconds"):
            setattr(self, name, getattr(self, name) + getattr(other, name))
        self.worst_effort = max(self.worst_effort, other.worst_effort)
        self.worst_rate = max(self.worst_rate, other.worst_rate)
        self.first = self.first or other.first
        self.errors += other.errors


def torque_worker(seeds: Iterable[int]) -> TorqueSoakResult:
    """The joint soak's Panda cases of ``seeds`` with ``torque_limits``, checked for the joint
    limits and the torque limits (the Panda: libfranka's effort and 1,000 N·m/s)."""
    import dataclasses

    import pinocchio as pin

    arm = robot("panda")
    pool = pin.ModelPool(arm.model, 1)
    lim = arm.limits
    out = TorqueSoakResult()
    for seed in seeds:
        case, kwargs = joint_case(seed)
        if case.robot != "panda":  # the profile with a torque-rate limit
            continue
        kwargs["params"] = dataclasses.replace(kwargs["params"], torque_limits=True)
        jt = _timed_solve(arm, case, kwargs, out)
        if jt is None:
            continue
        out.tally.add(check(jt.t_ns, jt.q, Limits.of(lim), label=case.describe()))
        h = np.diff(jt.t_ns).astype(np.float64)[:, None] * 1e-9
        zero = np.zeros((1, arm.nq))
        v = np.vstack([zero, np.diff(jt.q, axis=0) / h])
        a = np.vstack([zero, np.diff(v, axis=0) / h])
        tau = np.asarray(pin.rneaInParallel(1, pool, jt.q.T.copy(), v.T.copy(), a.T.copy())).T
        rate = np.diff(tau, axis=0) / h
        effort, speed = np.abs(tau) / lim.tau_max, np.abs(rate) / lim.dtau_max
        out.motions += 1
        out.samples += jt.t_ns.size
        out.worst_effort = max(out.worst_effort, float(effort.max()))
        out.worst_rate = max(out.worst_rate, float(speed.max()) if speed.size else 0.0)
        bad_effort, bad_rate = (effort > 1.0).any(axis=1), (speed > 1.0).any(axis=1)
        out.effort_violations += int(bad_effort.sum())
        out.rate_violations += int(bad_rate.sum())
        if (bad_effort.any() or bad_rate.any()) and out.first is None:
            out.first = f"{case.describe()}: effort {effort.max():.4f}x, torque rate {speed.max():.4f}x"
        out.held += int(np.isin(jt.bound_by, (5, 6)).any(axis=1).sum())
    return out
