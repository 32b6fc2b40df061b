"""Inverse kinematics along a 1 kHz tool trajectory: damped least squares, warm-started.

At each sample k the configuration of sample k−1 is improved by a fixed number of Gauss–Newton steps
on the 6D pose error (position, and ``log3(R_d Rᵀ)`` for the orientation, both in the base frame,
matching the base-frame Jacobian), each step a box-constrained damped least-squares problem solved
exactly by an active-set method (:func:`mirrorkit.kernels.ik.damped_step`):

- **An executable joint motion.** The box is the viable interval of each joint's next acceleration
  (:mod:`mirrorkit.kernels.joint_limits`): within it the joint keeps its position, velocity,
  acceleration and jerk limits now and can keep them forever, so the joints and their backward
  differences never break a limit, whatever the command asks. A joint held at an edge of its box
  records which limit held it (``bound_by``): the arm falls behind or stays short there, which shows
  as the residual, never as a limit breach. A joint held at a bound leaves its share of the task to
  the others (saturation in the null space); a null-space term pushes joints out of a margin near
  their limits.
- **Robust near singularities.** The damping grows as the smallest singular value σ_min of the
  (weighted) Jacobian falls below ε: λ² = λ_max²(1 − (σ_min/ε)²), plus the Levenberg–Marquardt term
  ½‖e‖² that keeps steps toward far or unreachable targets short.
- **Redundancy.** A null-space pull toward the home configuration (gain ``null_gain`` [1/s]) keeps a
  7-DoF arm from drifting along its self-motion.
- **Unreachable targets** give the closest pose the solver reaches, a large residual, and a finding.

Sample 0 is solved statically from ``q_init`` (default home; no motion bound: the arm is assumed
to start there, at rest); from then on every step is bounded. The iteration count is fixed (no early exit
except at numerical convergence), so q is a smooth function of the targets and finite differences of
q stay clean to the jerk.

Velocities, accelerations and jerks are the backward differences of the joint positions:
``dq[k] = (q[k] − q[k−1])/Δt_k`` and ``ddq[k] = (dq[k] − dq[k−1])/Δt_k``, so that semi-implicit
Euler (``dq[k] = dq[k−1] + ddq[k]Δt``, ``q[k] = q[k−1] + dq[k]Δt``) reproduces q exactly. The first
sample of a trajectory is at rest (``dq[0] = ddq[0] = 0``), unless a previous :class:`IKState` is given.

The *demand* is what following the command exactly would need: at each sample, the joint velocity
that produces the command's tool twist at the reached configuration (damped least squares, the
minimum-norm solution, so a lower bound for a redundant arm), and its backward difference.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field, replace

import numpy as np
import numpy.typing as npt

from mirrorkit.core.errors import ConfigError, InputError, NotWithinLimits, Place
from mirrorkit.core.stream import Finding
from mirrorkit.kernels import ik as _ik_kernel
from mirrorkit.kernels import joint_limits as _jl
from mirrorkit.robot.model import Robot

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]


@dataclass(frozen=True)
class IKParams:
    """Parameters of the solver (the ``[ik]`` table; each field's type and range is checked once,
    by :data:`mirrorkit.config.KEYS`, on every way in).

    Attributes:
        iterations: Gauss–Newton steps per sample (warm-started; 2 converge to < 1 µm at 1 kHz).
        rotation_weight_m_per_rad: Weight of the orientation error against the position error [m/rad].
        damping_max_m: λ_max, the damping at a singularity [m].
        singular_region_m: ε, the smallest singular value below which damping starts [m].
        null_gain_per_s: Gain of the null-space pull toward home [1/s].
        limit_gain_per_s: Gain of the push out of the limit margin [1/s].
        limit_margin_rad: Width of the margin inside each position limit [rad] (at most 10 % of the range).
        static_iterations: Iterations of the initial static solve of sample 0 (no velocity bound).
        static_step_rad: Largest joint step per iteration of that static solve [rad].
        tolerance_m: Error below which a sample counts as numerically converged [m] and [rad].
        tracking_frequency_rad_s: ω of the critically damped task-space loop that brings the tool
            back to the command after it fell behind (K_p = ω², K_d = 2ω) [rad/s].
        tracking_acceleration_max: The largest acceleration that loop asks of the tool to catch up
            [m/s²] (orientation: [rad/s²] times the rotation weight).
        null_acceleration_rad_s2: The largest acceleration of the null-space pull's velocity
            [rad/s²]: a start away from home (a placed or centred motion) is left smoothly.
        residual_tol_mm: Residual above which a sample is reported as not reached [mm].
        residual_tol_deg: Same for the orientation [deg].
        torque_limits: The joint motion keeps the torques (RNEA of the motion, payload included)
            within the effort limits and the torque-rate limit too (docs/algorithm.md §7; on by
            default); off, only the joints' own limits (the torques are then only checked).
    """

    iterations: int = 2
    rotation_weight_m_per_rad: float = 1.0
    damping_max_m: float = 0.05
    singular_region_m: float = 0.04
    null_gain_per_s: float = 1.0
    limit_gain_per_s: float = 10.0
    limit_margin_rad: float = 0.1
    static_iterations: int = 200
    static_step_rad: float = 0.1
    tolerance_m: float = 1e-10
    tracking_frequency_rad_s: float = 20.0
    tracking_acceleration_max: float = 10.0
    null_acceleration_rad_s2: float = 1.0
    residual_tol_mm: float = 1.0
    residual_tol_deg: float = 1.0
    torque_limits: bool = True

    def kernel_params(self) -> _ik_kernel.SolverParams:
        """The parameters as the kernel takes them (the tracking loop's gains from its frequency)."""
        return _ik_kernel.SolverParams(
            iterations=self.iterations,
            rotation_weight=self.rotation_weight_m_per_rad,
            damping_max=self.damping_max_m,
            singular_region=self.singular_region_m,
            null_gain=self.null_gain_per_s,
            limit_gain=self.limit_gain_per_s,
            static_iterations=self.static_iterations,
            static_step=self.static_step_rad,
            tolerance=self.tolerance_m,
            k_p=self.tracking_frequency_rad_s**2,
            k_d=2.0 * self.tracking_frequency_rad_s,
            loop_a_max=self.tracking_acceleration_max,
            null_a_max=self.null_acceleration_rad_s2,
        )


@dataclass(frozen=True, eq=False)
class IKState:
    """Where a solve ended, to continue with the next chunk of the same trajectory.

    Attributes:
        t_ns: Time of the last sample [ns].
        q: (n,) its configuration [rad]; dq: (n,) its velocity [rad/s]; ddq: (n,) its
            acceleration [rad/s²] (backward differences).
        dq_demand: (n,) the demanded joint velocity there [rad/s].
        pull: (n,) the null-space pull's velocity there [rad/s].
        task: (2, 6) the pose errors there and one sample before (weighted by the rotation weight).
        u_min, u_max: (6,) the singular-vector estimates of the damping.
    """

    t_ns: int
    q: FloatArray
    dq: FloatArray
    ddq: FloatArray
    dq_demand: FloatArray
    pull: FloatArray
    task: FloatArray
    u_min: FloatArray
    u_max: FloatArray


@dataclass(frozen=True, eq=False)
class JointTrajectory:
    """The joint motion that follows a tool trajectory.

    Attributes:
        t_ns: (M,) sample times [ns].
        q: (M, n) joint positions [rad]; dq (M, n) [rad/s]; ddq (M, n) [rad/s²]; dddq (M, n)
            [rad/s³] (backward differences).
        residual_mm: (M,) distance between the reached and the target tool position [mm].
        residual_deg: (M,) rotation angle between the reached and the target orientation [deg].
        condition_number: (M,) σ_max/σ_min of the weighted Jacobian at q.
        bound_by: (M, n) int8: the limit that held each joint's step (``_joint_limits_kernel``
            codes: 0 free, 1 position, 2 velocity, 3 acceleration, 4 jerk).
        damped: (M,) True where the arm was near a singularity (damping active).
        dq_demand: (M, n) the joint velocity the command's tool twist needs at q [rad/s].
        tool_p, tool_q: (M, 3) [m], (M, 4) (w, x, y, z): the tool pose at q (its forward kinematics).
        ddq_demand: (M, n) its backward difference [rad/s²].
        findings: What the solve noticed (unreached targets, limits that held, singularities).
        state: Where the solve ended (for chunked use).
    """

    t_ns: IntArray
    q: FloatArray
    dq: FloatArray
    ddq: FloatArray
    dddq: FloatArray
    residual_mm: FloatArray
    residual_deg: FloatArray
    condition_number: FloatArray
    bound_by: npt.NDArray[np.int8]
    damped: npt.NDArray[np.bool_]
    dq_demand: FloatArray
    ddq_demand: FloatArray
    tool_p: FloatArray
    tool_q: FloatArray
    findings: tuple[Finding, ...] = ()
    state: IKState | None = field(default=None, repr=False)

    def __len__(self) -> int:
        return int(self.t_ns.shape[0])


def solve_ik(
    robot: Robot,
    t_ns: npt.ArrayLike,
    p: npt.ArrayLike,
    q_wxyz: npt.ArrayLike,
    *,
    twist: npt.ArrayLike | None = None,
    params: IKParams | None = None,
    q_init: npt.ArrayLike | None = None,
    state: IKState | None = None,
    position_margin_rad: float = 0.0,
) -> JointTrajectory:
    """Executable joint trajectory that follows tool targets in the base frame.

    Args:
        robot: The arm (its limits must include q̈_max and jerk: every profile has them).
        t_ns: (M,) strictly increasing sample times [ns] (1 kHz in the pipeline, evenly spaced).
        p: (M, 3) target tool positions [m], base frame.
        q_wxyz: (M, 4) target tool orientations, unit quaternions (w, x, y, z), base frame.
        twist: (M, 6) the command's tool velocity (linear [m/s], angular [rad/s], base frame), for
            the demand; default zero (no demand).
        params: Solver parameters (defaults: :class:`IKParams`).
        q_init: (n,) start configuration [rad] for the static solve of sample 0; default home.
        state: Continue from the end of a previous chunk (then no static solve; the joint limits
            apply from the first sample).
        position_margin_rad: The joint motion stays this far inside the position limits [rad]
            (the ``joint_position`` check's margin).

    Returns:
        The joint trajectory with residuals, condition numbers, demand and findings.

    Raises:
        ValueError: Shapes disagree, or q_init given with state (the caller broke the contract).
        InputError: Times do not increase, or targets are not finite or not unit.
        NotWithinLimits: q_init outside the joint limits.
    """
    params = params or IKParams()
    if state is not None and q_init is not None:
        raise ValueError("give either q_init (a new trajectory) or state (a continued one), not both")
    t = np.ascontiguousarray(t_ns, dtype=np.int64).reshape(-1)
    m = t.shape[0]
    P = np.ascontiguousarray(p, dtype=np.float64)
    W = np.ascontiguousarray(q_wxyz, dtype=np.float64)
    V = np.zeros((m, 6)) if twist is None else np.ascontiguousarray(twist, dtype=np.float64)
    if P.shape != (m, 3) or W.shape != (m, 4) or V.shape != (m, 6):
        raise ValueError(
            f"IK targets need shapes (M,), (M, 3), (M, 4), (M, 6); got {t.shape}, {P.shape}, {W.shape}, "
            f"{V.shape}"
        )
    if not (np.all(np.isfinite(P)) and np.all(np.isfinite(W)) and np.all(np.isfinite(V))):
        raise InputError("IK targets hold NaN or infinite values", where=Place(sample=_first_bad(P, W)))
    norms = np.linalg.norm(W, axis=1)
    if m and np.max(np.abs(norms - 1.0)) > 1e-6:
        raise InputError(
            "IK target quaternions are not unit", where=Place(sample=int(np.argmax(np.abs(norms - 1))))
        )
    W = W / norms[:, None] if m else W
    if m > 1 and np.any(np.diff(t) <= 0):
        raise InputError(
            "IK sample times do not strictly increase", where=Place(sample=int(np.argmin(np.diff(t))) + 1)
        )
    if state is not None and m and t[0] <= state.t_ns:
        raise InputError("IK chunk starts before the previous one ended", where=f"t_ns {int(t[0])}")

    n = robot.nq
    bounds = design_bounds(robot, _step_s(t, state), position_margin_rad, torque=params.torque_limits)
    if state is not None:
        start = _ik_kernel.SolverState(
            q=state.q.copy(),
            dq=state.dq.copy(),
            ddq=state.ddq.copy(),
            pull=state.pull.copy(),
            task=state.task.copy(),
            u_min=state.u_min.copy(),
            u_max=state.u_max.copy(),
        )
        t_prev = state.t_ns
    else:
        q_start = robot.q_home.copy() if q_init is None else np.array(q_init, dtype=np.float64).reshape(n)
        outside = np.flatnonzero((q_start < robot.limits.q_min) | (q_start > robot.limits.q_max))
        if outside.size:
            j = int(outside[0])
            raise NotWithinLimits(
                f"IK start configuration {q_start.tolist()} is outside the joint limits",
                joint=robot.joint_names[j],
                value=q_start[j],
                lower=robot.limits.q_min[j],
                upper=robot.limits.q_max[j],
            )
        start = _start_state(np.clip(q_start, bounds.q_min, bounds.q_max))
        t_prev = -1
    lim = robot.limits
    margin = np.minimum(params.limit_margin_rad, 0.1 * (lim.q_max - lim.q_min))

    q, res_m, res_rad, cond, flags, bound_by, demand, pose = _kernel(
        robot, _ik_kernel.Targets(t, P, W, V), start, t_prev, bounds, margin, params
    )

    dq, ddq, dddq = _differences(t, q, state)
    ddq_demand = _difference(t, demand, None if state is None else (state.t_ns, state.dq_demand))
    jt = JointTrajectory(
        t_ns=t,
        q=q,
        dq=dq,
        ddq=ddq,
        dddq=dddq,
        residual_mm=res_m * 1e3,
        residual_deg=np.degrees(res_rad),
        condition_number=cond,
        bound_by=bound_by,
        damped=(flags & _ik_kernel.FLAG_DAMPED) != 0,
        dq_demand=demand,
        ddq_demand=ddq_demand,
        tool_p=pose[:, :3],
        tool_q=pose[:, 3:],
        state=IKState(
            t_ns=int(t[-1]),
            q=q[-1].copy(),
            dq=dq[-1].copy(),
            ddq=ddq[-1].copy(),
            dq_demand=demand[-1].copy(),
            pull=start.pull.copy(),
            task=start.task,
            u_min=start.u_min,
            u_max=start.u_max,
        )
        if m
        else state,
    )
    return replace(jt, findings=IKFindings(robot, params, continued=state is not None).add(jt).findings())


def _start_state(q: FloatArray) -> _ik_kernel.SolverState:
    """The kernel's state of a new trajectory at q (n,) [rad], at rest (singular vectors anew)."""
    n = q.shape[0]
    zeros = np.zeros(n)
    return _ik_kernel.SolverState(
        q=q, dq=zeros.copy(), ddq=zeros.copy(), pull=zeros.copy(), task=np.zeros((2, 6)),
        u_min=np.full(6, np.nan), u_max=np.zeros(6),
    )  # fmt: skip


def _solution(m: int, n: int) -> _ik_kernel.Solution:
    """The kernel's output rows for m samples of n joints."""
    return _ik_kernel.Solution(
        q=np.empty((m, n)),
        residual_m=np.empty(m),
        residual_rad=np.empty(m),
        condition=np.empty(m),
        flags=np.zeros(m, dtype=np.int64),
        bound_by=np.zeros((m, n), dtype=np.int8),
        demand=np.empty((m, n)),
        pose=np.empty((m, 7)),
    )


def _kernel(
    robot: Robot,
    targets: _ik_kernel.Targets,
    state: _ik_kernel.SolverState,
    t_prev: int,
    bounds: _ik_kernel.JointBounds,
    margin: FloatArray,
    params: IKParams,
) -> _ik_kernel.Solution:
    """:func:`mirrorkit.kernels.ik.solve_trajectory` with its outputs allocated (``state`` is
    updated in place)."""
    out = _solution(targets.t_ns.shape[0], robot.nq)
    _ik_kernel.solve_trajectory(
        robot.chain, targets, state, t_prev, bounds, robot.q_home, margin, params.kernel_params(), out
    )
    return out


def solve_poses(
    robot: Robot, p: npt.ArrayLike, q_wxyz: npt.ArrayLike, *, params: IKParams | None = None
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """Each pose on its own: where the arm can be, not how it gets there.

    Every pose is solved as the static solve of a first sample (``static_iterations`` of at most
    ``static_step_rad``, no motion bound), warm-started from the previous pose's solution (the
    first from home); used to score placements on a few poses far apart (mirrorkit.motion.placement).

    Args:
        p: (K, 3) tool positions [m], base frame; q_wxyz: (K, 4) unit quaternions (w, x, y, z).

    Returns:
        Configurations (K, n) [rad], residuals (K,) [mm] and [deg], condition numbers (K,).
    """
    params = params or IKParams()
    P = np.ascontiguousarray(p, dtype=np.float64).reshape(-1, 3)
    W = np.ascontiguousarray(q_wxyz, dtype=np.float64).reshape(-1, 4)
    k, n = P.shape[0], robot.nq
    bounds = design_bounds(robot, 1e-3)
    lim = robot.limits
    margin = np.minimum(params.limit_margin_rad, 0.1 * (lim.q_max - lim.q_min))
    out = _solution(k, n)
    q_start = np.clip(robot.q_home, bounds.q_min, bounds.q_max)
    kernel_params = params.kernel_params()
    _ik_kernel.solve_poses(robot.chain, P, W, q_start, bounds, robot.q_home, margin, kernel_params, out)
    joints, mm, deg, cond = out.q, out.residual_m * 1e3, np.degrees(out.residual_rad), out.condition
    return joints, mm, deg, cond


def design_bounds(
    robot: Robot, step_s: float, position_margin_rad: float = 0.0, *, torque: bool = False
) -> _ik_kernel.JointBounds:
    """The limits the joint motion keeps, as the kernel takes them: the position limits less the
    margin (at least ``POSITION_MARGIN``, at most a quarter of the range), the velocity, acceleration
    and jerk limits times ``DESIGN_FACTOR`` (docs/algorithm.md §7), and each joint's braking reach at
    this step [s]. With ``torque``: the effort limits times ``EFFORT_DESIGN_FACTOR``, the
    torque-rate limits (if the profile has them) times ``TORQUE_DESIGN_FACTOR``, and the brake's
    jerk within the torque rate (:func:`brake_jerk`)."""
    lim = robot.limits
    n = robot.nq
    inset = np.clip(position_margin_rad, _jl.POSITION_MARGIN, 0.25 * (lim.q_max - lim.q_min))
    if lim.ddq_max is None or lim.dddq_max is None:
        raise ConfigError("the joint motion needs acceleration and jerk limits (ddq_max, dddq_max)")
    f = _jl.DESIGN_FACTOR
    dq_max, ddq_max, dddq_max = lim.dq_max * f, lim.ddq_max * f, lim.dddq_max * f
    jerk_box, accel_box = dddq_max.copy(), ddq_max.copy()
    tau_max, dtau_max = np.full(n, np.inf), np.full(n, np.inf)
    if torque:
        tau_max = lim.tau_max * EFFORT_DESIGN_FACTOR
        ddq_max = ddq_max * BRAKE_ACCELERATION_SHARE
        if lim.dtau_max is not None:
            dtau_max = lim.dtau_max * TORQUE_DESIGN_FACTOR
            dddq_max = np.minimum(dddq_max, brake_jerk(robot, tuple(dtau_max)))
    limits = list(zip(dq_max.tolist(), ddq_max.tolist(), dddq_max.tolist(), accel_box.tolist(), strict=True))
    reach = np.array([_jl.reach(v, a, j, step_s, box) for v, a, j, box in limits])
    tables = np.stack([_brake_table(v, a, j, step_s, box) for v, a, j, box in limits])
    return _ik_kernel.JointBounds(
        q_min=np.ascontiguousarray(lim.q_min + inset),
        q_max=np.ascontiguousarray(lim.q_max - inset),
        dq_max=np.ascontiguousarray(dq_max),
        ddq_max=np.ascontiguousarray(ddq_max),
        dddq_max=np.ascontiguousarray(dddq_max),
        reach_hi=reach,
        reach_lo=reach.copy(),
        jerk_box=np.ascontiguousarray(jerk_box),
        accel_box=np.ascontiguousarray(accel_box),
        brake_table=tables,
        dtau_max=np.ascontiguousarray(dtau_max),
        tau_max=np.ascontiguousarray(tau_max),
    )


@functools.lru_cache(maxsize=64)
def _brake_table(vmax: float, amax: float, jmax: float, step_s: float, abox: float) -> FloatArray:
    """:func:`mirrorkit.kernels.joint_limits.brake_table` of one joint, made once per limits (read
    only: every solve of the same arm shares it)."""
    table = _jl.brake_table(vmax, amax, jmax, step_s, abox)
    table.setflags(write=False)
    return table


#: The torques of the motion keep this fraction inside the torque-rate and the effort limits: each
#: step is planned at the state it reaches when it holds its acceleration, and reaches one a jerk's
#: step away from it (``_ik_kernel._torque_window``).
TORQUE_DESIGN_FACTOR = 0.95
EFFORT_DESIGN_FACTOR = 0.99
#: The share of a joint's torque-rate budget that its brake may take, in the worst of the sampled
#: configurations (:data:`mirrorkit.robot.dynamics.INERTIA_SAMPLES`): the rest is left to the drift of
#: the torques with the arm's motion and to the other joints.
BRAKE_SHARE = 0.5
#: The share of each torque's rate that the brakes of all joints together may take (where several
#: joints brake toward their limits in the same step, the per-joint share alone adds up to more).
BRAKES_TOGETHER_SHARE = 0.8
#: The share of a joint's acceleration limit its brake counts on when the torques are in the
#: motion: a step may still take the whole limit, so a brake that the effort limit (gravity, the
#: other joints, the velocity terms of a fast arm) holds short of full deceleration still stops
#: in time. Measured on the soak (docs/performance.md): 1.0 leaves 17 of 1,000 hard Panda logs
#: beyond the effort or torque-rate limits, 0.6 (with BRAKES_TOGETHER_SHARE) 6 of 10,000, 0.5 none
#: of 10,000.
BRAKE_ACCELERATION_SHARE = 0.5


@functools.cache
def brake_jerk(robot: Robot, dtau_max: tuple[float, ...]) -> FloatArray:
    """(n,) the jerk the brake of each joint counts on [rad/s³]: ramping joint j's acceleration at
    J_j changes torque i by |M_ij|·J_j, kept within ``BRAKE_SHARE``·τ̇_max,i for every i over
    the configurations of :func:`mirrorkit.robot.dynamics.smallest_inertias` (home and samples within
    the limits), and all joints' ramps together within ``BRAKES_TOGETHER_SHARE``·τ̇_max,i
    (Σ_j |M_ij|·J_j, the same configurations), so that brakes at position or velocity limits do
    not ask for more torque rate than the arm has (brake earlier and softer)."""
    import pinocchio as pin  # lazy, as it was: the robot model loaded it already

    lim = robot.limits
    rng = np.random.default_rng(0)
    data = robot.new_data()
    budget = BRAKE_SHARE * np.asarray(dtau_max)
    jerk = np.full(robot.nq, np.inf)
    masses = []
    for q in [robot.q_home, *rng.uniform(lim.q_min, lim.q_max, (256, robot.nq))]:
        mass = pin.crba(robot.model, data, q)
        mass = np.abs(np.triu(mass) + np.triu(mass, 1).T)
        masses.append(mass)
        with np.errstate(divide="ignore"):  # M_ij = 0: joint j's ramp does not move torque i
            jerk = np.minimum(jerk, np.min(budget[:, None] / mass, axis=0))
    # All brakes at once (several joints pinned at their limits in the same step): scaled down
    # together until their ramps take at most BRAKES_TOGETHER_SHARE of each torque's rate.
    if lim.dddq_max is not None:
        jerk = np.minimum(jerk, lim.dddq_max)
    together = BRAKES_TOGETHER_SHARE * np.asarray(dtau_max)
    with np.errstate(divide="ignore"):
        alpha = min(float(np.min(together / (mass @ jerk))) for mass in masses)
    return jerk * min(alpha, 1.0)


def _step_s(t: IntArray, state: IKState | None) -> float:
    """The longest sample step [s] (the braking reach grows with it), 1 ms without one."""
    stamps = t if state is None else np.concatenate([[state.t_ns], t])
    return float(np.max(np.diff(stamps))) * 1e-9 if stamps.shape[0] > 1 else 1e-3


def _first_bad(P: FloatArray, W: FloatArray) -> int:
    bad = ~(np.all(np.isfinite(P), axis=1) & np.all(np.isfinite(W), axis=1))
    return int(np.argmax(bad))


def _difference(t: IntArray, x: FloatArray, before: tuple[int, FloatArray] | None) -> FloatArray:
    """Backward difference dx/dt of (M, n) samples; the sample before the first is ``before``
    (time [ns], value), or the first sample itself (a trajectory that starts at rest)."""
    out = np.empty_like(x)
    if x.shape[0] == 0:
        return out
    out[1:] = np.diff(x, axis=0)
    out[1:] /= (np.diff(t).astype(np.float64) * 1e-9)[:, None]
    if before is None or t[0] <= before[0]:
        out[0] = 0.0
    else:
        out[0] = (x[0] - before[1]) / ((int(t[0]) - before[0]) * 1e-9)
    return out


def _differences(
    t: IntArray, q: FloatArray, state: IKState | None
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Backward differences dq, ddq, dddq (see the module docstring); at rest before the first sample."""
    t_prev = None if state is None else state.t_ns
    dq = _difference(t, q, None if t_prev is None else (t_prev, state.q))  # type: ignore[union-attr]
    if state is None:
        ddq = _difference(t, dq, (int(t[0]), np.zeros(q.shape[1]))) if q.shape[0] else np.zeros_like(q)
        dddq = _difference(t, ddq, (int(t[0]), np.zeros(q.shape[1]))) if q.shape[0] else np.zeros_like(q)
    else:
        ddq = _difference(t, dq, (state.t_ns, state.dq))
        dddq = _difference(t, ddq, (state.t_ns, state.ddq))
    return dq, ddq, dddq


class IKFindings:
    """What a solve reports — unreached targets, the limits that held joints, singularities —
    gathered over the chunks of one trajectory (any chunks give the same findings).

    Args:
        robot: The arm.
        params: The solver's parameters (the residual tolerances).
        continued: The first chunk continues an earlier trajectory (no start to report).
    """

    def __init__(self, robot: Robot, params: IKParams, *, continued: bool = False) -> None:
        self.robot, self.params, self.continued = robot, params, continued
        self._start: Finding | None = None
        self._seen = False
        self._off = self._held = self._damped = 0
        self._first_off = self._first_held = self._first_damped = 0
        self._max_mm = self._max_deg = -np.inf
        self._max_cond = -np.inf
        self._codes = np.zeros((robot.nq, len(_jl.CAUSE_NAMES)), dtype=np.int64)

    def add(self, jt: JointTrajectory) -> IKFindings:
        """The next chunk of the trajectory."""
        t, mm, deg = jt.t_ns, jt.residual_mm, jt.residual_deg
        if t.shape[0] == 0:
            return self
        p = self.params
        if (
            not self._seen
            and not self.continued
            and (mm[0] > p.residual_tol_mm or deg[0] > p.residual_tol_deg)
        ):
            self._start = Finding(
                "ik_start_unreached",
                f"the first target is not reached from the start configuration: {mm[0]:.1f} mm, "
                f"{deg[0]:.1f} deg off",
                t_ns=int(t[0]),
                details={"residual_mm": float(mm[0]), "residual_deg": float(deg[0])},
            )
        self._seen = True
        self._max_mm, self._max_deg = max(self._max_mm, float(mm.max())), max(self._max_deg, float(deg.max()))
        off = (mm > p.residual_tol_mm) | (deg > p.residual_tol_deg)
        rows = np.any(jt.bound_by != _jl.FREE, axis=1)
        for mask, attr in ((off, "off"), (rows, "held"), (jt.damped, "damped")):
            count = int(np.count_nonzero(mask))
            if count and not getattr(self, f"_{attr}"):
                setattr(self, f"_first_{attr}", int(t[int(np.argmax(mask))]))
            setattr(self, f"_{attr}", getattr(self, f"_{attr}") + count)
        if np.any(jt.damped):
            self._max_cond = max(self._max_cond, float(np.max(jt.condition_number[jt.damped])))
        for code in range(1, len(_jl.CAUSE_NAMES)):
            self._codes[:, code] += np.count_nonzero(jt.bound_by == code, axis=0)
        return self

    def findings(self) -> tuple[Finding, ...]:
        p = self.params
        out: list[Finding] = [] if self._start is None else [self._start]
        if self._off:
            out.append(
                Finding(
                    "ik_unreached",
                    f"{self._off} samples are more than {p.residual_tol_mm:g} mm or "
                    f"{p.residual_tol_deg:g} deg from their target (worst {self._max_mm:.1f} mm, "
                    f"{self._max_deg:.1f} deg): out of reach, at a limit, or faster than the joints allow",
                    t_ns=self._first_off,
                    count=self._off,
                    details={"max_residual_mm": self._max_mm, "max_residual_deg": self._max_deg},
                )
            )
        if self._held:
            counts = [
                (int(self._codes[j, code]), self.robot.joint_names[j], _jl.CAUSE_NAMES[code])
                for j in range(self.robot.nq)
                for code in range(1, len(_jl.CAUSE_NAMES))
                if self._codes[j, code]
            ]
            counts.sort(key=lambda x: (-x[0], x[1], x[2]))
            top = ", ".join(f"{name} {limit} ({c})" for c, name, limit in counts[:4])
            out.append(
                Finding(
                    "joint_limited",
                    f"{self._held} samples: a joint limit held the arm back: {top}",
                    t_ns=self._first_held,
                    count=self._held,
                    details={
                        "held": [{"joint": name, "limit": limit, "samples": c} for c, name, limit in counts]
                    },
                )
            )
        if self._damped:
            out.append(
                Finding(
                    "ik_near_singular",
                    f"{self._damped} samples: the arm was near a singularity (damping active)",
                    t_ns=self._first_damped,
                    count=self._damped,
                    details={"max_condition_number": self._max_cond},
                )
            )
        return tuple(out)
