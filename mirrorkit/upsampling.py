"""Up-sampling a low-rate pose stream to a smooth, velocity-limited command: filtered SLERP.

The method of Weitschat, Dietrich and Vogel (docs/algorithm.md), run at the output rate (1 kHz):

1. **Stage 1, velocity-limited SLERP** toward the latest target: at each new target (a sample the
   frequency observer marks as changed) a piece starts from the current stage-1 pose and runs the
   shorter way in T = max(θ/ω_max, T_s) — θ the *rotation angle*, twice the paper's Θ — and the
   same for the position with |Δp|/v_max; with ``sync`` both share T.
2. **Stage 2, the second-order filter** τ·ω̇ = K·e − D·ω (D ≥ √(4Kτ)), e the world-frame rotation
   vector from the output to stage 1, discretised as two convex first-order stages so that the
   output velocity is a convex combination of stage-1 velocities (|ω| ≤ ω_max by construction), then
   integrated exactly, q ← exp(ω·dt) ⊗ q, so that consecutive outputs turn by exactly |ω|·dt.
   Optional acceleration limits clamp the first stage's step; a guard clamps (and counts) any excess
   left by the nonlinearity of SO(3). The argument is in ``docs/algorithm.md``.

:class:`Upsampler` is causal and chunkable: feeding a log in chunks of any size gives the same
output, bit for bit, as feeding it in one piece. The hot loop is the numba kernel
:mod:`mirrorkit._upsample_kernel`, imported on first use.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from functools import cache
from typing import Any

import numpy as np

from mirrorkit import quat
from mirrorkit.errors import ConfigError, InputError, Place
from mirrorkit.limit_profiles import CARTESIAN_PROFILES
from mirrorkit.rate import GAP_FACTOR, FrequencyObserver, changed_mask
from mirrorkit.stream import BoolArray, Finding, FloatArray, IntArray, PoseStream, collapse

METHODS = ("filtered-slerp", "slerp", "filter")

#: Default :attr:`UpsampleParams.max_gap_s` [s]: longer than any occlusion or pause of a real log
#: seen (93 s in a 1.6 Hz localisation topic), far shorter than a recording paused for the night;
#: 300 s at 1 kHz are 300,000 samples.
MAX_GAP_S = 300.0
#: Default :attr:`UpsampleParams.max_samples`: 50,000,000 output samples (13.9 h at 1 kHz, a CSV of
#: about 10 GB). The up-sampler and the checks stream, so memory does not grow with it; the bound
#: stops a grid that would take the disk or the day (docs/cli.md, "Bounds").
MAX_SAMPLES = 50_000_000
#: The tail after the last input lasts at most this long [s], whatever the limits (with limits so low
#: that the output cannot reach the last target by then, it ends unsettled, and a finding says so).
MAX_TAIL_S = 60.0


@dataclass(frozen=True)
class UpsampleParams:
    """Parameters of the up-sampler.

    Attributes:
        rate_hz: Output rate [Hz]; must divide 1e9 so the grid ``t0 + k·period_ns`` is exact.
        omega_max_rad_s: Angular speed limit ω_max [rad/s].
        v_max_m_s: Linear speed limit v_max [m/s].
        alpha_max_rad_s2: Angular acceleration limit [rad/s²], or None for none.
        a_max_m_s2: Linear acceleration limit [m/s²], or None for none.
        method: ``"filtered-slerp"`` (both stages), ``"slerp"`` (stage 1 only) or ``"filter"``
            (stage 2 fed the raw targets, zero-order hold; the paper's unlimited baseline).
        sync: Position and orientation share the interpolation time T (arrive together).
        K: Filter stiffness [1/s] in τ·ω̇ = K·e − D·ω.
        tau: Filter time scale τ [s].
        D: Filter damping [-]; D ≥ √(4·K·τ) (no overshoot).
        outlier_speed_m_s: A new target farther than this speed × time from the last accepted one
            is rejected [m/s] (inf: never).
        outlier_rate_rad_s: The same for the rotation angle [rad/s] (inf: never).
        initial_period_s: T_s before the frequency observer has seen an interval [s].
        max_gap_s: The longest stretch without a valid sample that is filled [s]; a longer one is an
            error (:class:`Upsampler` never fills hours at the output rate).
        max_duration_s: Up-sample only the first this many seconds of the log [s] (None: all).
        max_samples: The most output samples one run may produce; a log that would need more is
            refused before anything is allocated (see :func:`plan_samples`).
    """

    rate_hz: int = 1000
    omega_max_rad_s: float = 2.0
    v_max_m_s: float = 1.0
    alpha_max_rad_s2: float | None = None
    a_max_m_s2: float | None = None
    method: str = "filtered-slerp"
    sync: bool = True
    K: float = 400.0
    tau: float = 1.0
    D: float = 40.0
    outlier_speed_m_s: float = 10.0
    outlier_rate_rad_s: float = 50.0
    initial_period_s: float = 0.01
    max_gap_s: float = MAX_GAP_S
    max_duration_s: float | None = None
    max_samples: int = MAX_SAMPLES

    def __post_init__(self) -> None:
        rate = self.rate_hz
        if isinstance(rate, bool) or not isinstance(rate, (int, np.integer)) or rate <= 0 or 10**9 % rate:
            raise ConfigError(
                f"rate_hz must be a positive integer that divides 1e9, got {rate!r}",
                where="rate_hz",
                hint="e.g. 1000, 500, 250, 200 or 100",
            )
        # Each key's type and range is checked once, by mirrorkit.config.KEYS, on every way in (the
        # config file, --set, the options, mirrorkit.load_config); here only what spans keys.
        if self.omega_max_rad_s * self.period_ns * 1e-9 >= math.pi / 2:
            raise ConfigError(
                f"omega_max_rad_s = {self.omega_max_rad_s!r} turns more than π/2 per output tick at "
                f"{self.rate_hz} Hz",
                where="omega_max_rad_s",
                hint="raise rate_hz or lower omega_max_rad_s",
            )
        damping2, critical2 = self.D * self.D, 4.0 * self.K * self.tau
        if damping2 < (1.0 - 1e-12) * critical2:
            raise ConfigError(
                f"D = {self.D!r} is below √(4·K·τ) = {math.sqrt(4.0 * self.K * self.tau):.6g}: the filter "
                "would oscillate and overshoot the velocity limit",
                where="D",
                hint="raise D or lower K or tau",
            )

    @classmethod
    def from_profile(cls, name: str, **overrides: Any) -> UpsampleParams:
        """Parameters with a robot's Cartesian limits
        (:data:`mirrorkit.limit_profiles.CARTESIAN_PROFILES`), then ``overrides``.

        Raises:
            ConfigError: unknown profile.
        """
        if name not in CARTESIAN_PROFILES:
            raise ConfigError(
                f"unknown profile {name!r}", hint="known profiles: " + ", ".join(CARTESIAN_PROFILES)
            )
        return cls(**{**CARTESIAN_PROFILES[name], **overrides})

    @property
    def period_ns(self) -> int:
        """Output period [ns]."""
        return 10**9 // int(self.rate_hz)

    @property
    def poles(self) -> tuple[float, float]:
        """The filter's real poles (a_fast, a_slow) [1/s]: τs² + Ds + K = τ(s + a_fast)(s + a_slow)."""
        disc = math.sqrt(max(self.D * self.D - 4.0 * self.K * self.tau, 0.0))
        a_fast = (self.D + disc) / (2.0 * self.tau)
        return a_fast, self.K / (self.tau * a_fast)

    @property
    def gains(self) -> tuple[float, float, float, float]:
        """The discrete filter's (g1, g2, c1, c2): g = 1 − exp(−a·dt) per pole, c1 = g1/dt,
        c2 = g1·(1 − g2)/g2 (docs/algorithm.md, eq. F)."""
        dt = self.period_ns * 1e-9
        a_fast, a_slow = self.poles
        g1 = -math.expm1(-a_fast * dt)
        g2 = -math.expm1(-a_slow * dt)
        return g1, g2, g1 / dt, g1 * (1.0 - g2) / g2


@dataclass(frozen=True)
class Trajectory:
    """An up-sampled pose stream on the exact grid ``t0 + k·period_ns``.

    Attributes:
        t_ns: Sample times (M,) int64 [ns].
        p: Positions (M, 3) [m].
        q: Orientations (M, 4), unit (w, x, y, z); consecutive samples in the same hemisphere.
        v: Linear velocity (M, 3) [m/s]: the one that moved p[k−1] to p[k] (0 at k = 0).
        w: Angular velocity (M, 3) [rad/s] in the world (base) frame, the one that turned q[k−1]
            into q[k]: q[k] = exp(w[k]·dt) ⊗ q[k−1].
        p_slerp: Stage-1 positions (M, 3) [m] (the filter's reference), or None when not kept.
        q_slerp: Stage-1 orientations (M, 4) (w, x, y, z), or None when not kept.
    """

    t_ns: IntArray
    p: FloatArray
    q: FloatArray
    v: FloatArray
    w: FloatArray
    p_slerp: FloatArray | None = None
    q_slerp: FloatArray | None = None

    def __post_init__(self) -> None:
        m = self.t_ns.shape[0] if self.t_ns.ndim == 1 else -1
        if self.t_ns.dtype != np.int64 or m < 0:
            raise ValueError(f"t_ns must be int64 of shape (M,), got {self.t_ns.dtype} {self.t_ns.shape}")
        shapes = {"p": (m, 3), "q": (m, 4), "v": (m, 3), "w": (m, 3), "p_slerp": (m, 3), "q_slerp": (m, 4)}
        for name, shape in shapes.items():
            a = getattr(self, name)
            if a is not None and a.shape != shape:
                raise ValueError(f"{name} must have shape {shape}, got {a.shape}")
        if (self.p_slerp is None) != (self.q_slerp is None):
            raise ValueError("p_slerp and q_slerp are kept together or not at all")

    def __len__(self) -> int:
        return int(self.t_ns.shape[0])

    @classmethod
    def concatenate(cls, parts: list[Trajectory] | tuple[Trajectory, ...]) -> Trajectory:
        """One trajectory from consecutive pieces (e.g. the results of :meth:`Upsampler.feed`)."""
        if not parts:
            return _empty_trajectory(False)
        if len(parts) == 1:
            return parts[0]
        keep = parts[0].p_slerp is not None

        def cat(name: str, width: int) -> FloatArray:
            return np.concatenate([getattr(t, name) for t in parts]).reshape(-1, width)

        return cls(
            t_ns=np.concatenate([t.t_ns for t in parts]).astype(np.int64),
            p=cat("p", 3),
            q=cat("q", 4),
            v=cat("v", 3),
            w=cat("w", 3),
            p_slerp=cat("p_slerp", 3) if keep else None,
            q_slerp=cat("q_slerp", 4) if keep else None,
        )


def _empty_trajectory(keep: bool) -> Trajectory:
    z3, z4 = np.zeros((0, 3)), np.zeros((0, 4))
    return Trajectory(np.zeros(0, np.int64), z3, z4, z3, z3, z3 if keep else None, z4 if keep else None)


@dataclass(frozen=True)
class UpsampleStats:
    """What the up-sampler measured of a run (the report's ``summary`` and the output files'
    ``meta`` echo them, in this order).

    Attributes:
        input_rate_hz: The median rate of the accepted targets [Hz] (None with fewer than two).
        samples_in: Input samples seen. samples_out: Output samples. targets: Accepted targets.
        max_omega_rad_s, max_v_m_s: The output's largest |ω| [rad/s] and |v| [m/s].
        max_alpha_rad_s2, max_a_m_s2: Their largest finite-difference rates [rad/s²], [m/s²].
        delay_s: The shift that best aligns the output with the accepted targets [s] (see
            :func:`delay_s`). delay_at_limit: That shift is the end of the search, so the delay
            is at least ``delay_s``.
        guard_clamps, guard_max_excess: See :attr:`Upsampler.guard_clamps`.
        accel_limited_ticks: See :attr:`Upsampler.accel_limited_ticks`.
        outliers_rejected, jumps_followed: Targets rejected as outliers, jumps followed.
        settled: The output reached the last target within the tail.
        input_max_v_m_s, input_max_omega_rad_s, input_median_v_m_s, input_median_omega_rad_s: Of
            the accepted targets (see :func:`input_speeds`) [m/s], [rad/s].
        input_above_v_max, input_above_omega_max: The share of the input's time above each limit
            (0..1).
    """

    input_rate_hz: float | None
    samples_in: int
    samples_out: int
    targets: int
    max_omega_rad_s: float
    max_v_m_s: float
    max_alpha_rad_s2: float
    max_a_m_s2: float
    delay_s: float
    delay_at_limit: bool
    guard_clamps: int
    guard_max_excess: float
    accel_limited_ticks: int
    outliers_rejected: int
    jumps_followed: int
    settled: bool
    input_max_v_m_s: float
    input_max_omega_rad_s: float
    input_median_v_m_s: float
    input_median_omega_rad_s: float
    input_above_v_max: float
    input_above_omega_max: float

    def to_json(self) -> dict[str, Any]:
        """The statistics under their names, in field order."""
        return dataclasses.asdict(self)


@dataclass(frozen=True)
class UpsampleSummary:
    """What up-sampling found and measured (:class:`StreamedUpsample` returns it: the trajectory
    itself went to a writer piece by piece).

    Attributes:
        findings: Outliers rejected, jumps followed, limits a method does not enforce, a tail that
            did not settle.
        stats: What the up-sampler measured (:class:`UpsampleStats`).
        rejected_t_ns: (K,) the times of the input samples rejected as outliers [ns].
    """

    findings: tuple[Finding, ...]
    stats: UpsampleStats
    rejected_t_ns: IntArray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))


@dataclass(frozen=True)
class UpsampleResult(UpsampleSummary):
    """What :func:`upsample` returns: the summary and the output.

    Attributes:
        trajectory: The output.
    """

    trajectory: Trajectory = field(kw_only=True)


@cache
def _kernel() -> Any:
    """The kernel: its ahead-of-time build for the current sources if there is one (loaded without
    numba, :mod:`mirrorkit._aot`), else the numba module, compiled (or loaded from numba's cache) on
    first use. Both give the same bits."""
    from mirrorkit import _aot

    built = _aot.load()
    if built is not None:
        return built
    from mirrorkit import _upsample_kernel as kernel

    return kernel


#: A sample rests when |ω| [rad/s], |v| [m/s], its angle to the last target [rad] and its distance
#: [m] are all at most this; the output ends at the first resting sample after the last input.
SETTLE_EPS = 1e-6
#: The tail lasts at most the rest of the stage-1 piece plus this many slow time constants 1/a_slow.
TAIL_TIME_CONSTANTS = 60.0

_METHOD_CODES = {"filtered-slerp": 0, "slerp": 1, "filter": 2}
_TAIL_BLOCK = 4096


class Upsampler:
    """Causal, chunkable up-sampler: :meth:`feed` chunks of a cleaned stream, then :meth:`finish`.

    Args:
        params: The parameters (defaults: :class:`UpsampleParams`).
        keep_stage1: Also return the stage-1 (SLERP) samples, ``p_slerp`` and ``q_slerp``.

    The input must be cleaned (:func:`mirrorkit.clean.clean`): strictly increasing times across
    chunks, unit quaternions for valid samples. Signs of the quaternions do not matter.

    Attributes:
        settled: After :meth:`finish`, whether the tail came to rest on the last target.
        outliers_rejected: Targets rejected as outliers so far.
        jumps_followed: Rejected targets that the next sample confirmed (followed).
        kernel_s: Time spent in the compiled kernel so far [s] (for benchmarks).
    """

    def __init__(self, params: UpsampleParams | None = None, *, keep_stage1: bool = False) -> None:
        self.params = params if params is not None else UpsampleParams()
        self.keep_stage1 = keep_stage1
        par = self.params
        self._k = _kernel()
        k = self._k
        _, g2, c1, c2 = par.gains
        self._a_slow = par.poles[1]
        self._period_ns = par.period_ns
        self._dt = self._period_ns * 1e-9
        self._par = np.zeros(1, dtype=k.PARAMS)
        for name, value in (
            ("dt", self._dt),
            ("omega_max", par.omega_max_rad_s),
            ("v_max", par.v_max_m_s),
            ("alpha_max", par.alpha_max_rad_s2 or 0.0),
            ("a_max", par.a_max_m_s2 or 0.0),
            ("g2", g2),
            ("c1", c1),
            ("c2", c2),
            ("lag", 1.0 / self._a_slow),
            ("outlier_v", par.outlier_speed_m_s),
            ("outlier_w", par.outlier_rate_rad_s),
            ("eps", SETTLE_EPS),
            ("period_ns", self._period_ns),
            ("method", _METHOD_CODES[par.method]),
            ("sync", par.sync),
            ("keep", keep_stage1),
            ("has_alpha", par.alpha_max_rad_s2 is not None),
            ("has_amax", par.a_max_m_s2 is not None),
        ):
            self._par[name] = value
        self._state = np.zeros(1, dtype=k.STATE_FIELDS)  # the kernel's; by vector: self._vectors
        self._vectors = self._state.view(k.STATE)
        self._observer = FrequencyObserver(par.initial_period_s)
        self._started = False
        self._finished = False
        self._seen = 0  # inputs fed so far (global index of the next one)
        self._t_last: int | None = None
        self._t_valid: int | None = None  # time of the last valid input
        self._pending = _Inputs.empty()
        self._accepted: tuple[int, FloatArray, FloatArray] | None = None  # last accepted target
        self._target_times: list[IntArray] = []  # times of the accepted targets, per call
        self._rejected_times: list[IntArray] = []  # times of the rejected outliers, per call
        self.settled = True
        self.kernel_s = 0.0
        self._findings: list[Finding] = []
        self.outliers_rejected = 0
        self.jumps_followed = 0
        if par.method == "filter":
            self._findings.append(
                Finding(
                    "limits_not_enforced",
                    "method 'filter' is the paper's unlimited baseline (stage 2 on the raw targets): "
                    "no velocity or acceleration limit is enforced",
                )
            )
        elif par.method == "slerp" and (par.alpha_max_rad_s2 is not None or par.a_max_m_s2 is not None):
            self._findings.append(
                Finding(
                    "limits_not_enforced",
                    "method 'slerp' enforces the velocity limits but not the acceleration limits "
                    "(its velocity jumps at every target)",
                )
            )

    @property
    def findings(self) -> tuple[Finding, ...]:
        """Everything noticed so far, in time order."""
        return tuple(self._findings)

    @property
    def guard_clamps(self) -> int:
        """Clamps by a velocity guard of more than 1e-6 relative (docs/algorithm.md, the guard)."""
        return int(self._state["guard_clamps"][0])

    @property
    def guard_max_excess(self) -> float:
        """The largest relative excess a velocity guard removed, |x|/limit − 1 (0 if none)."""
        return float(self._state["guard_max"][0])

    @property
    def accel_limited_ticks(self) -> int:
        """Ticks where an acceleration limit clamped the filter's first stage."""
        return int(self._state["accel_ticks"][0])

    def feed(self, chunk: PoseStream) -> Trajectory:
        """Take the next samples and return the output ticks up to the chunk's last time.

        Raises:
            InputError: times not strictly increasing (within the chunk or from the last chunk).
            RuntimeError: called after :meth:`finish`.
        """
        parts = list(self.feed_blocks(chunk))
        return Trajectory.concatenate(parts) if parts else _empty_trajectory(self.keep_stage1)

    def feed_blocks(self, chunk: PoseStream, max_ticks: int | None = None) -> Iterator[Trajectory]:
        """:meth:`feed`, with the output in consecutive blocks of at most ``max_ticks`` ticks (a gap in
        the input then never makes one large array). Consume the iterator whole before the next call.

        Raises:
            InputError, RuntimeError: as :meth:`feed`.
        """
        if self._finished:
            raise RuntimeError("Upsampler.feed() after finish(); make a new Upsampler")
        n = len(chunk)
        if n == 0:
            return
        t = chunk.t_ns
        before = t[0] - 1 if self._t_last is None else self._t_last
        if t[0] <= before or np.any(np.diff(t) <= 0):
            raise InputError(
                "sample times are not strictly increasing",
                path=chunk.source.path,
                where=Place(sample=self._seen + int(np.argmax(np.diff(t, prepend=before) <= 0))),
                hint="clean the stream first (mirrorkit.clean.clean)",
            )
        self._check_gaps(chunk)
        changed, period = self._observer.update(t, chunk.p, chunk.q, chunk.valid)
        index = self._seen + np.arange(n, dtype=np.int64)
        self._seen += n
        self._t_last = int(t[-1])
        start = 0
        if not self._started:
            valid = np.flatnonzero(chunk.valid)
            if valid.size == 0:
                return
            first = int(valid[0])
            self._start(int(t[first]), chunk.p[first], chunk.q[first])
            start = first + 1
        new = _Inputs(
            t[start:], chunk.p[start:], chunk.q[start:], changed[start:], period[start:], index[start:]
        )
        inputs = _Inputs.concat(self._pending, new)
        k = self._k
        t0 = int(self._state["t0_ns"][0])
        last_tick = (self._t_last - t0) // self._period_ns
        cut = int(np.searchsorted(inputs.t_ns, t0 + last_tick * self._period_ns, side="right"))
        now, self._pending = inputs.split(cut)
        n_ticks = last_tick - int(self._state["k"][0]) + 1
        block = n_ticks if max_ticks is None else max(1, max_ticks)
        done = 0
        while True:
            # Each block takes the inputs up to its last tick (the kernel's contract), so blocks give
            # the same output as one run.
            ticks = min(block, n_ticks - done)
            tick_last = int(self._state["k"][0]) + ticks - 1
            split = int(np.searchsorted(now.t_ns, t0 + tick_last * self._period_ns, side="right"))
            part, now = now.split(split) if ticks < n_ticks - done else (now, _Inputs.empty())
            out = self._outputs(ticks)
            status = np.zeros(len(part), dtype=np.int64)
            began = time.perf_counter()
            k.advance(part.kernel_inputs(), ticks, False, self._par, self._state, tuple(out), status)
            self.kernel_s += time.perf_counter() - began
            self._note(part, status)
            yield self._trajectory(out, ticks)
            done += ticks
            if done >= n_ticks:
                return

    def _check_gaps(self, chunk: PoseStream) -> None:
        """Refuse a gap longer than ``max_gap_s`` before the ticks over it are allocated."""
        t0 = int(self._state["t0_ns"][0]) if self._started else None
        refuse_long_gaps(chunk, self.params, after_t_ns=self._t_valid, t0_ns=t0, first_index=self._seen)
        at = np.flatnonzero(chunk.valid)
        if at.size:
            self._t_valid = int(chunk.t_ns[at[-1]])

    def finish(self) -> Trajectory:
        """Run on after the last input until the output rests on the last target (the tail).

        The tail ends with the first sample whose |ω| and |v| are at most :data:`SETTLE_EPS` and
        that lies within it of the last target, once stage 1 is over; it is capped at the rest of
        the stage-1 piece plus :data:`TAIL_TIME_CONSTANTS` slow time constants (a Finding says so).
        """
        if self._finished:
            raise RuntimeError("Upsampler.finish() called twice")
        self._finished = True
        if not self._started:
            return _empty_trajectory(self.keep_stage1)
        k = self._k
        now, self._pending = self._pending, _Inputs.empty()
        status = np.zeros(len(now), dtype=np.int64)
        # Every input left is later than the last tick run and not later than the next one.
        k.take_inputs(now.kernel_inputs(), self._par, self._state, status)
        self._note(now, status)
        cap_s = self._tail_cap_s()
        cap = math.ceil((cap_s if cap_s <= MAX_TAIL_S else MAX_TAIL_S) / self._dt)
        parts, done, rested = [], 0, False
        empty = _Inputs.empty().kernel_inputs()
        while done < cap and not rested:
            out = self._outputs(min(_TAIL_BLOCK, cap - done))
            n, rested = k.advance(
                empty, len(out.t_ns), True, self._par, self._state, tuple(out), np.zeros(0, dtype=np.int64)
            )
            parts.append(self._trajectory(out, n))
            done += n
        tail = Trajectory.concatenate(parts)
        self.settled = rested
        if not rested:
            self._findings.append(
                Finding(
                    "tail_not_settled",
                    f"the output did not come to rest on the last target within {cap * self._dt:.3g} s "
                    "after the last input",
                    t_ns=int(tail.t_ns[-1]),
                )
            )
        return tail

    def _tail_cap_s(self) -> float:
        """How long the tail may last [s]: the rest of the stage-1 piece plus :data:`TAIL_TIME_CONSTANTS`
        slow time constants, plus 4·(V/A + √(d/A)) per acceleration-limited channel (d: from the
        output to the target) for an acceleration-limited stop and approach, with margin."""
        st, par = self._vectors[0], self.params
        t_next = int(st["t0_ns"]) + int(st["k"]) * self._period_ns
        remaining = max(
            0.0, max(float(st["s_T_q"]), float(st["s_T_p"])) - (t_next - int(st["s_t_ns"])) * 1e-9
        )
        cap_s = remaining + TAIL_TIME_CONSTANTS / self._a_slow
        if par.method == "filtered-slerp":
            far_q = float(quat.rotation_angle(st["q"], st["s_q_end"]))
            far_p = float(np.linalg.norm(st["p"] - st["s_p_end"]))
            for limit, A, far in (
                (par.omega_max_rad_s, par.alpha_max_rad_s2, far_q),
                (par.v_max_m_s, par.a_max_m_s2, far_p),
            ):
                if A is not None:
                    cap_s += 4.0 * (limit / A + math.sqrt(far / A))
        return cap_s

    def _start(self, t0: int, p: FloatArray, q: FloatArray) -> None:
        """Rest on the first valid sample at t0: the first target, and the start of the grid."""
        st = self._vectors
        q0 = quat.canonical(q / np.linalg.norm(q))
        for name in ("q", "s_q0", "s_q_end", "accepted_q"):
            st[name] = q0
        for name in ("p", "s_p0", "s_p_end", "accepted_p"):
            st[name] = p
        st["s_T_q"] = st["s_T_p"] = 0.0  # at rest: a stage-1 piece that is already over
        st["t0_ns"] = st["s_t_ns"] = st["accepted_t_ns"] = t0
        self._started = True
        self._accepted = (t0, np.asarray(p, dtype=np.float64), q0)
        self._target_times.append(np.array([t0], dtype=np.int64))

    def _outputs(self, n: int) -> Any:
        """The kernel's output rows (``_upsample_kernel.Output``) for n ticks."""
        m = n if self.keep_stage1 else 0
        return self._k.Output(
            np.zeros(n, dtype=np.int64),
            np.zeros((n, 3)),
            np.zeros((n, 4)),
            np.zeros((n, 3)),
            np.zeros((n, 3)),
            np.zeros((m, 3)),
            np.zeros((m, 4)),
        )

    def _trajectory(self, out: tuple[np.ndarray, ...], n: int) -> Trajectory:
        t, p, q, v, w, ps, qs = (a[:n] for a in out)
        keep = self.keep_stage1
        return Trajectory(t, p, q, v, w, ps if keep else None, qs if keep else None)

    def _note(self, inputs: _Inputs, status: IntArray) -> None:
        """Findings for rejected outliers and followed jumps; remember the accepted targets."""
        k = self._k
        accepted = np.flatnonzero((status == k.TARGET) | (status == k.JUMP))
        self._target_times.append(inputs.t_ns[accepted])
        self._rejected_times.append(inputs.t_ns[status == k.REJECTED])
        for j in np.flatnonzero(status == k.JUMP):
            self.jumps_followed += 1
            self._findings.append(
                Finding(
                    "jump_followed",
                    "the target jumped and stayed there (two samples agree): followed within the limits",
                    t_ns=int(inputs.t_ns[j]),
                    count=1,
                    details={"index": int(inputs.index[j])},
                )
            )
        for j in np.flatnonzero(status == k.REJECTED):
            before = accepted[accepted < j]
            if before.size:
                i = int(before[-1])
                t_ref, p_ref, q_ref = int(inputs.t_ns[i]), inputs.p[i], inputs.q[i]
            else:
                assert self._accepted is not None
                t_ref, p_ref, q_ref = self._accepted
            self.outliers_rejected += 1
            span = (int(inputs.t_ns[j]) - t_ref) * 1e-9
            dist = float(np.linalg.norm(inputs.p[j] - p_ref))
            angle = float(quat.rotation_angle(q_ref, inputs.q[j]))
            self._findings.append(
                Finding(
                    "outlier",
                    f"a target {dist:.3g} m and {angle:.3g} rad from the last accepted one after "
                    f"{span * 1e3:.3g} ms ({dist / span:.3g} m/s, {angle / span:.3g} rad/s) was "
                    "rejected as an outlier",
                    t_ns=int(inputs.t_ns[j]),
                    count=1,
                    details={"index": int(inputs.index[j])},
                )
            )
        if accepted.size:
            i = int(accepted[-1])
            self._accepted = (int(inputs.t_ns[i]), inputs.p[i].copy(), inputs.q[i].copy())


@dataclass(frozen=True)
class _Inputs:
    """Input samples not yet taken by the kernel (contiguous arrays, as numba wants them)."""

    t_ns: IntArray
    p: FloatArray
    q: FloatArray
    changed: BoolArray
    period: FloatArray
    index: IntArray

    def __post_init__(self) -> None:
        for name in ("t_ns", "p", "q", "changed", "period", "index"):
            object.__setattr__(self, name, np.ascontiguousarray(getattr(self, name)))

    def __len__(self) -> int:
        return int(self.t_ns.shape[0])

    @classmethod
    def empty(cls) -> _Inputs:
        z = np.zeros(0, dtype=np.int64)
        return cls(z, np.zeros((0, 3)), np.zeros((0, 4)), np.zeros(0, dtype=np.bool_), np.zeros(0), z)

    @classmethod
    def concat(cls, a: _Inputs, b: _Inputs) -> _Inputs:
        if len(a) == 0:
            return b
        return cls(
            *(
                np.concatenate([getattr(a, f), getattr(b, f)])
                for f in ("t_ns", "p", "q", "changed", "period", "index")
            )
        )

    def kernel_inputs(self) -> tuple[Any, ...]:
        """The arrays the kernel takes: the fields of ``_upsample_kernel.Inputs``, a plain tuple."""
        return tuple(_kernel().Inputs(self.t_ns, self.p, self.q, self.changed, self.period))

    def split(self, cut: int) -> tuple[_Inputs, _Inputs]:
        fields = ("t_ns", "p", "q", "changed", "period", "index")
        return _Inputs(*(getattr(self, f)[:cut] for f in fields)), _Inputs(
            *(getattr(self, f)[cut:] for f in fields)
        )


#: Input samples fed at a time by :func:`upsample` when it reports progress.
PROGRESS_CHUNK = 6000


def _no_valid_sample(stream: PoseStream) -> InputError:
    return InputError(
        "no valid sample to up-sample", path=stream.source.path, hint="check the selection and the log"
    )


def upsample(
    stream: PoseStream,
    params: UpsampleParams | None = None,
    *,
    keep_stage1: bool = False,
    progress: Callable[[float], None] | None = None,
) -> UpsampleResult:
    """Up-sample a cleaned stream: :class:`Upsampler` feed + finish, plus statistics.

    Args:
        progress: Called with the fraction done (0..1) after each piece of
            :data:`PROGRESS_CHUNK` input samples; the output does not depend on it (chunking is
            bit-identical to one piece).

    Raises:
        InputError: the stream has no valid sample.
    """
    par = params if params is not None else UpsampleParams()
    if not np.any(stream.valid):
        raise _no_valid_sample(stream)
    stream, cut = first_part(stream, par)
    refuse_long_gaps(stream, par)
    _check_size(stream, par)
    ups = Upsampler(par, keep_stage1=keep_stage1)
    if progress is None:
        pieces = [ups.feed(stream)]
    else:
        pieces = []
        for start in range(0, len(stream), PROGRESS_CHUNK):
            pieces.append(ups.feed(stream.take(slice(start, start + PROGRESS_CHUNK))))
            progress(min(start + PROGRESS_CHUNK, len(stream)) / len(stream))
    traj = Trajectory.concatenate([*pieces, ups.finish()])
    out = _OutputStats(par.period_ns * 1e-9)
    out.add(traj)
    targets = np.concatenate(ups._target_times)
    accepted = _among(stream.t_ns, targets)
    stats = _stats(stream, out, targets, accepted, ups, par, _delay(stream.take(accepted), traj))
    return UpsampleResult(
        trajectory=traj, findings=_findings(ups, stats, par, cut), stats=stats, rejected_t_ns=_rejected(ups)
    )


def _among(t_ns: IntArray, times: IntArray) -> BoolArray:
    """Which of the strictly increasing times ``t_ns`` are in ``times``: ``np.isin``'s answer by
    binary search, without its sort of both arrays (a long log's largest transient)."""
    out = np.zeros(t_ns.size, dtype=np.bool_)
    if t_ns.size and times.size:
        at = np.minimum(np.searchsorted(t_ns, times), t_ns.size - 1)
        out[at[t_ns[at] == times]] = True
    return out


def _rejected(ups: Upsampler) -> IntArray:
    """The times of the input samples the up-sampler rejected as outliers [ns]."""
    return np.concatenate([np.zeros(0, dtype=np.int64), *ups._rejected_times])


def refuse_long_gaps(
    stream: PoseStream,
    params: UpsampleParams,
    *,
    after_t_ns: int | None = None,
    t0_ns: int | None = None,
    first_index: int = 0,
) -> None:
    """Refuse a stretch without a valid sample longer than ``params.max_gap_s``: from one valid
    sample to the next, or to the last sample (valid or not), which the output reaches too.

    Args:
        stream: Samples (a chunk of a stream), sorted by time.
        after_t_ns: Time of the last valid sample before ``stream`` (earlier chunks), or None.
        t0_ns: Time of the first valid sample of the whole stream, for messages; None: this one's.
        first_index: Index of ``stream``'s first sample in the whole stream, for messages.

    Raises:
        InputError: naming the sample after the gap, its times and how to get past it.
    """
    t = stream.t_ns
    at = np.flatnonzero(stream.valid)
    if after_t_ns is None and at.size == 0:
        return  # nothing has started: nothing is filled
    before = [] if after_t_ns is None else [after_t_ns]
    times = np.concatenate([np.array(before, dtype=np.int64), t[at], t[-1:]])
    index = np.concatenate([np.full(len(before), -1), at, [len(stream) - 1]])
    long = np.flatnonzero(np.diff(times) > round(params.max_gap_s * 1e9))
    if not long.size:
        return
    k = int(long[0])
    t0 = int(times[0]) if t0_ns is None else t0_ns
    start_s, end_s = (int(times[k]) - t0) * 1e-9, (int(times[k + 1]) - t0) * 1e-9
    cut = f"up-sample the part before it with --max-duration {start_s:.6g}, or " if start_s >= 1e-3 else ""
    raise InputError(
        f"no valid sample for {end_s - start_s:.6g} s (t = {start_s:.6g} s to {end_s:.6g} s), longer "
        f"than max_gap_s = {params.max_gap_s:g} s: a gap is not filled at {params.rate_hz} Hz",
        path=stream.source.path,
        where=Place(sample=first_index + int(index[k + 1])),
        hint=cut + f"allow the gap with --set upsample.max_gap_s={math.ceil(end_s - start_s)}",
    )


def plan_samples(stream: PoseStream, params: UpsampleParams) -> int:
    """The most output samples :func:`upsample` can produce for ``stream``: the grid from the first
    valid sample to the last sample, plus the longest tail (:data:`MAX_TAIL_S`). Computed before
    anything is allocated."""
    valid = np.flatnonzero(stream.valid)
    if not valid.size:
        return 0
    span = int(stream.t_ns[-1]) - int(stream.t_ns[valid[0]])
    return span // params.period_ns + 1 + math.ceil(MAX_TAIL_S * params.rate_hz)


def _check_size(stream: PoseStream, par: UpsampleParams) -> None:
    """Refuse a log whose output would exceed ``max_samples``.

    Raises:
        InputError: saying the size and how to cap it.
    """
    n = plan_samples(stream, par)
    if n <= par.max_samples:
        return
    valid = np.flatnonzero(stream.valid)
    span_s = (int(stream.t_ns[-1]) - int(stream.t_ns[valid[0]])) * 1e-9
    fits_s = (par.max_samples - 1 - math.ceil(MAX_TAIL_S * par.rate_hz)) / par.rate_hz
    cap = f"--max-duration {fits_s:.6g}, " if fits_s >= 1e-3 else ""
    raise InputError(
        f"the output would hold up to {n:,} samples ({span_s:.6g} s at {par.rate_hz} Hz plus up to "
        f"{MAX_TAIL_S:g} s of tail), more than max_samples = {par.max_samples:,}",
        path=stream.source.path,
        hint=f"cap it with {cap}a lower rate (--set upsample.rate_hz=N), or raise [upsample] max_samples "
        "(memory grows with it, docs/cli.md)",
    )


def first_part(stream: PoseStream, par: UpsampleParams) -> tuple[PoseStream, Finding | None]:
    """The samples within ``max_duration_s`` of the first valid one, and a finding if any were cut."""
    if par.max_duration_s is None:
        return stream, None
    t0 = int(stream.t_ns[np.argmax(stream.valid)])
    end = t0 + round(par.max_duration_s * 1e9)
    keep = stream.t_ns <= end
    if keep.all():
        return stream, None
    left = int(np.count_nonzero(~keep))
    return stream.take(keep), Finding(
        "truncated",
        f"only the first {par.max_duration_s:g} s of the log were up-sampled (max_duration_s); "
        f"{left} later samples, {(int(stream.t_ns[-1]) - end) * 1e-9:.6g} s, were left out",
        t_ns=end,
        count=left,
    )


def _finding_time(f: Finding) -> int:
    return -1 if f.t_ns is None else int(f.t_ns)


def _findings(
    ups: Upsampler, stats: UpsampleStats, par: UpsampleParams, cut: Finding | None = None
) -> tuple[Finding, ...]:
    """The up-sampler's findings, the input's speeds against the limits, the part of the log left
    out (``cut``), and a bug report if a velocity limit was exceeded; in time order, repeats
    collapsed."""
    findings = list(ups.findings) + _speed_findings(stats, par) + ([cut] if cut is not None else [])
    if par.method != "filter" and (
        stats.max_omega_rad_s > par.omega_max_rad_s * (1 + 1e-6)
        or stats.max_v_m_s > par.v_max_m_s * (1 + 1e-6)
    ):
        findings.append(
            Finding("limit_exceeded", "the output exceeds a velocity limit (a bug: please report it)")
        )
    return collapse(sorted(findings, key=_finding_time))


class _OutputStats:
    """The output's sample count and largest |ω|, |v| and their finite-difference rates, gathered
    piece by piece (the same numbers as from the whole output at once)."""

    def __init__(self, dt: float) -> None:
        self.dt = dt
        self.samples = 0
        self._max = np.zeros(4)  # the largest squared |w|, |v|, |Δw|, |Δv|
        self._last: tuple[FloatArray, FloatArray] | None = None

    def add(self, piece: Trajectory) -> None:
        if not len(piece):
            return
        self.samples += len(piece)
        w, v = piece.w, piece.v
        if self._last is not None:
            w, v = np.vstack([self._last[0], w]), np.vstack([self._last[1], v])
        squares = [_square_norms(piece.w), _square_norms(piece.v)]
        if w.shape[0] > 1:
            squares += [_square_norms(np.diff(w, axis=0)), _square_norms(np.diff(v, axis=0))]
        for i, values in enumerate(squares):
            self._max[i] = np.max((self._max[i], np.max(values)))  # NaN stays NaN, as in one np.max
        self._last = (piece.w[-1:].copy(), piece.v[-1:].copy())

    def to_json(self) -> dict[str, float]:
        """``max_omega_rad_s``, ``max_v_m_s``, ``max_alpha_rad_s2``, ``max_a_m_s2``."""
        m = np.sqrt(self._max)  # the largest norm: sqrt is monotonic, so this is exact
        many = self.samples > 1
        return {
            "max_omega_rad_s": float(m[0]),
            "max_v_m_s": float(m[1]),
            "max_alpha_rad_s2": float(m[2]) / self.dt if many else 0.0,
            "max_a_m_s2": float(m[3]) / self.dt if many else 0.0,
        }


def _square_norms(a: FloatArray) -> FloatArray:
    """Squared norms of the rows of a (N, 3) array, summed as ``np.linalg.norm`` sums them."""
    return a[:, 0] * a[:, 0] + a[:, 1] * a[:, 1] + a[:, 2] * a[:, 2]


def _stats(
    stream: PoseStream,
    out: _OutputStats,
    target_t: IntArray,
    accepted: BoolArray,
    ups: Upsampler,
    par: UpsampleParams,
    delay: tuple[float, bool],
) -> UpsampleStats:
    intervals = np.diff(target_t)
    speeds = input_speeds(stream, accepted)
    share = speeds.share_above(par.v_max_m_s, par.omega_max_rad_s)
    return UpsampleStats(
        input_rate_hz=float(1e9 / np.median(intervals)) if intervals.size else None,
        samples_in=len(stream),
        samples_out=out.samples,
        targets=int(target_t.size),
        **out.to_json(),
        delay_s=delay[0],
        delay_at_limit=delay[1],
        guard_clamps=ups.guard_clamps,
        guard_max_excess=ups.guard_max_excess,
        accel_limited_ticks=ups.accel_limited_ticks,
        outliers_rejected=ups.outliers_rejected,
        jumps_followed=ups.jumps_followed,
        settled=ups.settled,
        input_max_v_m_s=speeds.max_v_m_s,
        input_max_omega_rad_s=speeds.max_omega_rad_s,
        input_median_v_m_s=speeds.median_v_m_s,
        input_median_omega_rad_s=speeds.median_omega_rad_s,
        input_above_v_max=share[0],
        input_above_omega_max=share[1],
    )


@dataclass(frozen=True)
class InputSpeeds:
    """How fast the input moves between consecutive new poses (changes), the gaps left out.

    Attributes:
        dt_s: Length of each interval between changes, (K,) [s].
        v_m_s: Mean linear speed over each interval, (K,) [m/s].
        omega_rad_s: Mean angular speed over each interval, (K,) [rad/s].
        total_s: From the first to the last valid sample (rests and gaps included) [s].
    """

    dt_s: FloatArray
    v_m_s: FloatArray
    omega_rad_s: FloatArray
    total_s: float

    @property
    def max_v_m_s(self) -> float:
        return float(self.v_m_s.max()) if self.v_m_s.size else 0.0

    @property
    def max_omega_rad_s(self) -> float:
        return float(self.omega_rad_s.max()) if self.omega_rad_s.size else 0.0

    @property
    def median_v_m_s(self) -> float:
        return float(np.median(self.v_m_s)) if self.v_m_s.size else 0.0

    @property
    def median_omega_rad_s(self) -> float:
        return float(np.median(self.omega_rad_s)) if self.omega_rad_s.size else 0.0

    def share_above(self, v_max_m_s: float, omega_max_rad_s: float) -> tuple[float, float]:
        """The share (0..1) of the input's whole time moving faster than each limit: (linear, angular)."""
        if self.total_s <= 0.0:
            return 0.0, 0.0
        return (
            float(self.dt_s[self.v_m_s > v_max_m_s].sum()) / self.total_s,
            float(self.dt_s[self.omega_rad_s > omega_max_rad_s].sum()) / self.total_s,
        )


#: Samples :func:`input_speeds` takes at a time.
_SPEED_BLOCK = 65_536


def input_speeds(stream: PoseStream, accepted: BoolArray | None = None) -> InputSpeeds:
    """Speeds of a cleaned stream between consecutive changes (repeats are not motion).

    Args:
        stream: The cleaned input.
        accepted: The samples to take as the input's motion, (N,) bool (the up-sampler's accepted
            targets, so that a rejected outlier is not taken for speed); default every valid one.
            The whole time is that of every valid sample either way.

    An interval across invalid samples, or longer than :data:`mirrorkit.rate.GAP_FACTOR` median
    intervals, is a gap, not motion, and is left out.
    """
    valid_t = stream.t_ns[stream.valid]
    total_s = (int(valid_t[-1]) - int(valid_t[0])) * 1e-9 if valid_t.size else 0.0
    del valid_t
    use = stream.valid if accepted is None else stream.valid & accepted
    idx = np.flatnonzero(changed_mask(stream.p, stream.q, use))
    del use
    if idx.size < 2:
        z = np.zeros(0)
        return InputSpeeds(z, z, z, total_s)
    dt_all = np.diff(stream.t_ns[idx]) * 1e-9
    longest = GAP_FACTOR * float(np.median(dt_all))
    invalid_before = np.cumsum(~stream.valid)
    # Element-wise work in blocks, so that a long log makes no large temporaries (same numbers).
    dt_s, v_m_s, omega_rad_s = np.empty(dt_all.size), np.empty(dt_all.size), np.empty(dt_all.size)
    kept = 0
    for a in range(0, idx.size - 1, _SPEED_BLOCK):
        pair = idx[a : a + _SPEED_BLOCK + 1]
        dt = dt_all[a : a + pair.size - 1]
        keep = (np.diff(invalid_before[pair]) == 0) & (dt <= longest)
        p, q = stream.p[pair], stream.q[pair]
        dt = dt[keep]
        b = kept + dt.size
        dt_s[kept:b] = dt
        v_m_s[kept:b] = np.linalg.norm(np.diff(p, axis=0), axis=1)[keep] / dt
        omega_rad_s[kept:b] = quat.rotation_angle(q[:-1], q[1:])[keep] / dt
        kept = b
    return InputSpeeds(dt_s[:kept], v_m_s[:kept], omega_rad_s[:kept], total_s)


#: The command is reported as catching up when its peak speed is above the input's by this factor.
CATCH_UP_FACTOR = 1.05


def _share(x: float) -> str:
    return "< 1 %" if 0.0 < x < 0.005 else f"{100 * x:.0f} %"


def _speed_findings(stats: UpsampleStats, par: UpsampleParams) -> list[Finding]:
    """The share of the input's time above each velocity limit (``input_above_v_max``,
    ``input_above_omega_max``), and a command faster than the input ever was (``catch_up_v``,
    ``catch_up_omega``). None for method ``filter``, which enforces no limit."""
    if par.method == "filter":
        return []
    out = []
    # Per channel: its name, the limit's name, unit and value, the verb, and the input's share of
    # time above the limit, its median and peak speed, and the command's peak speed.
    channels = (
        ("v", "v_max", "m/s", par.v_max_m_s, "moves", stats.input_above_v_max,
         stats.input_median_v_m_s, stats.input_max_v_m_s, stats.max_v_m_s),
        ("omega", "omega_max", "rad/s", par.omega_max_rad_s, "turns", stats.input_above_omega_max,
         stats.input_median_omega_rad_s, stats.input_max_omega_rad_s, stats.max_omega_rad_s),
    )  # fmt: skip
    for key, limit_name, unit, limit, verb, share, median, peak_in, peak_out in channels:
        if share > 0.0:
            out.append(
                Finding(
                    f"input_above_{limit_name}",
                    f"the input {verb} faster than {limit_name} {limit:g} {unit} for {_share(share)} of its "
                    f"time (median {median:.3g} {unit}, peak {peak_in:.3g} {unit}): the command is limited "
                    "there and falls behind",
                    details={"share": round(share, 6), "input_median": median, "input_peak": peak_in},
                )
            )
        if peak_out > CATCH_UP_FACTOR * peak_in and peak_out > 1e-6:
            out.append(
                Finding(
                    f"catch_up_{key}",
                    f"the command {verb} at up to {peak_out:.3g} {unit}, faster than the input ever did "
                    f"({peak_in:.3g} {unit}): it catches up after falling behind; allowed, within "
                    f"{limit_name} {limit:g} {unit}",
                    details={"command_peak": peak_out, "input_peak": peak_in},
                )
            )
    return out


#: :func:`delay_s` looks for the best shift in [0, DELAY_SEARCH_S] [s], first in steps of
#: DELAY_COARSE_S on a sparser set of times, then tick by tick around the best.
DELAY_SEARCH_S = 1.0
DELAY_COARSE_S = 0.01

_Reference = tuple[IntArray, FloatArray, FloatArray]


@dataclass(frozen=True)
class _DelaySearch:
    """The problem of :func:`delay_s` for an output of ``samples`` ticks from ``t0``: the input
    reference, and which output samples each stage compares with it (so that a streamed output can
    hand over just those).

    It keeps the times of the input samples it compares with (``t_in``) and their indices in the
    stream, not copies of their poses: the reference needs only the samples on either side of its
    few thousand times (:meth:`_reference`).
    """

    t0: int
    period: int
    samples: int
    max_shift: int
    last: int
    step: int
    max_points: int
    t_in: IntArray
    index: IntArray
    p: FloatArray
    q: FloatArray
    v2: float
    w2: float

    @classmethod
    def plan(
        cls,
        stream: PoseStream,
        targets: IntArray | None,
        t0: int,
        period: int,
        samples: int,
        max_points: int = 2000,
    ) -> _DelaySearch | None:
        """The search, or None when the delay is 0 (nothing moves, or too few samples).

        Args:
            targets: Compare with the valid samples at these times only (None: every valid sample).
        """
        use = stream.valid if targets is None else stream.valid & _among(stream.t_ns, targets)
        valid = np.flatnonzero(use)
        del use
        if valid.size < 2 or samples < 3:
            return None
        t_in = stream.t_ns[valid]
        dt_in = np.diff(t_in) * 1e-9
        # The mean squared speeds between consecutive samples, element by element in blocks (the
        # same numbers as from whole arrays, without copies of the input's poses). The rotation
        # angle is the same for q and −q, so the signs need not be made continuous here.
        v2_each, w2_each = np.empty(dt_in.size), np.empty(dt_in.size)
        for a in range(0, dt_in.size, _SPEED_BLOCK):
            pair = valid[a : a + _SPEED_BLOCK + 1]
            p, q = stream.p[pair], quat.normalize(stream.q[pair])
            dt = dt_in[a : a + pair.size - 1]
            v2_each[a : a + dt.size] = np.sum(np.diff(p, axis=0) ** 2, axis=1) / dt**2
            w2_each[a : a + dt.size] = (quat.rotation_angle(q[:-1], q[1:]) / dt) ** 2
        v2, w2 = float(np.mean(v2_each)), float(np.mean(w2_each))
        del v2_each, w2_each, dt_in
        if v2 == 0.0 and w2 == 0.0:
            return None
        max_shift = min(int(DELAY_SEARCH_S / (period * 1e-9)), samples // 2)
        last = min((int(t_in[-1]) - t0) // period, samples - 1 - max_shift)
        if last < 1 or max_shift < 2:
            return None
        step = max(1, round(DELAY_COARSE_S / (period * 1e-9)))
        return cls(
            t0, period, samples, max_shift, last, step, max_points, t_in, valid, stream.p, stream.q, v2, w2
        )

    def _reference(self, n: int) -> _Reference:
        """The input at ``n`` grid times: positions linearly interpolated, quaternions by normalised
        linear interpolation of sign-continuous neighbours.

        Only the samples on either side of each time are taken; np.interp finds the same interval
        among them and computes the same value as among all the samples. Their signs are made
        continuous among themselves: each interval's two ends get the relative sign they have in
        the whole sequence, and a sign common to both changes only the sign of the interpolated
        quaternion, which the costs square away (negation is exact).
        """
        ticks = np.unique(np.linspace(0, self.last, min(n, self.last + 1)).round().astype(np.int64))
        t_eval = self.t0 + ticks * self.period
        before = np.searchsorted(self.t_in, t_eval, side="right") - 1
        near = np.unique(np.clip(np.concatenate([before, before + 1]), 0, self.t_in.size - 1))
        t_near, rows = self.t_in[near], self.index[near]
        p_near = self.p[rows]
        q_near, _ = quat.make_continuous(quat.normalize(self.q[rows]))
        p_ref = np.column_stack([np.interp(t_eval, t_near, p_near[:, i]) for i in range(3)])
        q_ref = quat.normalize(np.column_stack([np.interp(t_eval, t_near, q_near[:, i]) for i in range(4)]))
        return ticks, p_ref, q_ref

    def coarse(self) -> tuple[IntArray, _Reference]:
        """The coarse shifts and their reference; compare at ``ticks[None, :] + shifts[:, None]``."""
        return np.arange(0, self.max_shift + 1, self.step), self._reference(self.max_points // 5)

    def fine(self, best: int) -> tuple[IntArray, _Reference]:
        """Every tick around the best coarse shift, and the full reference."""
        shifts = np.arange(max(0, best - self.step), min(self.max_shift, best + self.step) + 1)
        return shifts, self._reference(self.max_points)

    def costs(self, shifts: IntArray, ref: _Reference, p_at: FloatArray, q_at: FloatArray) -> FloatArray:
        """Cost of each shift, given the output's p and q at ``ticks[None, :] + shifts[:, None]``."""
        _, p_ref, q_ref = ref
        c = np.zeros(shifts.size)
        if self.v2 > 0.0:
            c += np.mean(np.sum((p_at - p_ref) ** 2, axis=-1), axis=1) / self.v2
        if self.w2 > 0.0:
            dot = np.einsum("skc,kc->sk", q_at, q_ref)
            c += np.mean(4.0 * (1.0 - np.minimum(dot * dot, 1.0)), axis=1) / self.w2
        return c

    def best_coarse(self, shifts: IntArray, c: FloatArray) -> int:
        return int(shifts[np.argmin(c)])

    def result(self, shifts: IntArray, c: FloatArray) -> tuple[float, bool]:
        """The delay [s] from the fine costs (the best tick, refined by a parabola), and whether it
        is the end of the search."""
        i = int(np.argmin(c))
        frac = 0.0
        if 0 < i < shifts.size - 1:
            curv = c[i - 1] - 2.0 * c[i] + c[i + 1]
            if curv > 0.0:
                frac = 0.5 * (c[i - 1] - c[i + 1]) / curv
        return float((shifts[i] + frac) * self.period * 1e-9), bool(shifts[i] == self.max_shift)


def _at(shifts: IntArray, ref: _Reference) -> IntArray:
    """The output indices a stage of the delay search compares, (shifts, ticks)."""
    return ref[0][None, :] + shifts[:, None]


def delay_s(stream: PoseStream, traj: Trajectory, max_points: int = 2000) -> float:
    """The time shift [s] that best aligns the output with the input (0 when nothing moves).

    See :func:`_delay`, which also says whether the shift is the end of the search.
    """
    return _delay(stream, traj, max_points)[0]


def _delay(stream: PoseStream, traj: Trajectory, max_points: int = 2000) -> tuple[float, bool]:
    """The time shift [s] that best aligns the output with the input, and whether it is the end of
    the search (then the true delay is at least that; 0 when nothing moves).

    The input's valid samples, linearly interpolated (positions; normalised linear interpolation of
    sign-continuous quaternions), are compared with the output shifted by s ≥ 0 whole ticks at up to
    ``max_points`` grid times. The cost is the mean squared distance divided by the input's mean
    squared speed, plus the same for the orientation (chordal: 4·sin²(angle/2) ≈ angle²), so both
    terms are in s² and neither unit dominates. Its minimum over [0, :data:`DELAY_SEARCH_S`] is
    refined by a parabola through the neighbouring ticks (:class:`_DelaySearch`).
    """
    if len(traj) < 3:
        return 0.0, False
    t0, period = int(traj.t_ns[0]), int(traj.t_ns[1] - traj.t_ns[0])
    search = _DelaySearch.plan(stream, None, t0, period, len(traj), max_points)
    if search is None:
        return 0.0, False
    shifts, ref = search.coarse()
    idx = _at(shifts, ref)
    best = search.best_coarse(shifts, search.costs(shifts, ref, traj.p[idx], traj.q[idx]))
    shifts, ref = search.fine(best)
    idx = _at(shifts, ref)
    return search.result(shifts, search.costs(shifts, ref, traj.p[idx], traj.q[idx]))


class _Gather:
    """Picks the output's p and q at given indices out of consecutive pieces."""

    def __init__(self, idx: IntArray) -> None:
        self.shape = idx.shape
        self.unique, self.inverse = np.unique(idx.ravel(), return_inverse=True)
        self.p = np.zeros((self.unique.size, 3))
        self.q = np.zeros((self.unique.size, 4))
        self.seen = 0  # output samples passed so far

    def add(self, piece: Trajectory) -> None:
        a, b = self.seen, self.seen + len(piece)
        lo, hi = np.searchsorted(self.unique, [a, b])
        self.p[lo:hi] = piece.p[self.unique[lo:hi] - a]
        self.q[lo:hi] = piece.q[self.unique[lo:hi] - a]
        self.seen = b

    def values(self) -> tuple[FloatArray, FloatArray]:
        return self.p[self.inverse].reshape(*self.shape, 3), self.q[self.inverse].reshape(*self.shape, 4)


#: :class:`StreamedUpsample` feeds the input in pieces of this duration [s] by default.
STREAM_CHUNK_S = 20.0
#: … and never makes an output block longer than this many ticks (a long gap in the input).
STREAM_MAX_TICKS = 65_536
#: ``upsample`` keeps an output of at most this many bytes in memory from the counting run
#: (:meth:`StreamedUpsample.measure`), 160 MiB: 25 minutes at 1 kHz (112 bytes a sample). A longer
#: one is computed again, piece by piece, so memory stays bounded whatever the log's length.
STREAM_KEEP_BYTES = 160 * 2**20


class StreamedUpsample:
    """Up-sample a cleaned stream of any length in bounded memory: the output goes, piece by piece,
    to a writer, and is never whole in memory.

    :meth:`measure` runs the up-sampler once to count the output samples (a writer such as the NPZ
    one lays out its file from the count) and gather the statistics; :meth:`run` runs it again (the
    output is deterministic), handing every piece to the writer, and returns the same findings and
    statistics as :func:`upsample`, bit for bit. The delay search (:func:`delay_s`) compares a few
    thousand output samples that depend on the output's length; they are picked out of the pieces of
    one more run (the coarse stage) and of the writing run (the fine stage). Each run costs about as
    long as the compiled kernel (70 ns per output sample), a small part of writing the output.

    Args:
        stream: The cleaned input.
        params: The parameters (defaults: :class:`UpsampleParams`).
        chunk_samples: Feed this many input samples at a time; default: :data:`STREAM_CHUNK_S` of
            input time.
        max_ticks: The longest output piece (:data:`STREAM_MAX_TICKS`).
        keep_stage1: The pieces handed to :meth:`run`'s writer also hold the stage-1 (SLERP)
            samples (as :class:`Upsampler`).

    Raises:
        InputError: the stream has no valid sample, a gap longer than ``max_gap_s``, or more output
            than ``max_samples`` (before anything runs).
    """

    def __init__(
        self,
        stream: PoseStream,
        params: UpsampleParams | None = None,
        *,
        chunk_samples: int | None = None,
        max_ticks: int = STREAM_MAX_TICKS,
        keep_stage1: bool = False,
    ) -> None:
        self.params = params if params is not None else UpsampleParams()
        self.keep_stage1 = keep_stage1
        if not np.any(stream.valid):
            raise _no_valid_sample(stream)
        stream, self._cut = first_part(stream, self.params)
        refuse_long_gaps(stream, self.params)
        _check_size(stream, self.params)
        self.stream = stream
        self.max_ticks = max_ticks
        t = stream.t_ns
        if chunk_samples is None:
            edges = t[0] + np.arange(1, int((t[-1] - t[0]) / (STREAM_CHUNK_S * 1e9)) + 1) * int(
                STREAM_CHUNK_S * 1e9
            )
            self._starts = np.unique(np.concatenate([[0], np.searchsorted(t, edges)]))
        else:
            self._starts = np.arange(0, len(stream), max(1, chunk_samples))
        self._measured: tuple[_OutputStats, Upsampler] | None = None
        self._kept: list[Trajectory] | None = None

    def _pieces(self, ups: Upsampler, progress: Callable[[float], None] | None) -> Iterator[Trajectory]:
        """One run of the up-sampler over the stream, as output pieces."""
        n = len(self.stream)
        bounds = [*self._starts.tolist(), n]
        for a, b in itertools.pairwise(bounds):
            yield from ups.feed_blocks(self.stream.take(slice(a, b)), self.max_ticks)
            if progress is not None:
                progress(b / n)
        yield ups.finish()

    def measure(self, progress: Callable[[float], None] | None = None, *, keep_bytes: int = 0) -> int:
        """Run once: the number of output samples (and the statistics, kept for :meth:`run`).

        Args:
            keep_bytes: Keep the output in memory while it takes at most this many bytes, so that
                :meth:`run` hands over these pieces instead of computing them twice more (the same
                bits: the up-sampler is deterministic); a longer output is let go as soon as it
                passes the bound. Not with ``keep_stage1``.
        """
        if keep_bytes and self.keep_stage1:
            raise ValueError("StreamedUpsample.measure(keep_bytes=...) with keep_stage1")
        ups = Upsampler(self.params)
        out = _OutputStats(self.params.period_ns * 1e-9)
        kept: list[Trajectory] | None = [] if keep_bytes > 0 else None
        size = 0
        for piece in self._pieces(ups, progress):
            out.add(piece)
            if kept is not None:
                size += sum(a.nbytes for a in (piece.t_ns, piece.p, piece.q, piece.v, piece.w))
                if size <= keep_bytes:
                    kept.append(piece)
                else:
                    kept = None  # too long: let it go
        self._measured = (out, ups)
        self._kept = kept
        return out.samples

    def _again(self, progress: Callable[[float], None] | None) -> Iterator[Trajectory]:
        """The output once more: the pieces :meth:`measure` kept (handed over once), or a new run."""
        kept, self._kept = self._kept, None
        if kept is None:
            yield from self._pieces(Upsampler(self.params, keep_stage1=self.keep_stage1), progress)
            return
        for i, piece in enumerate(kept):
            yield piece
            if progress is not None:
                progress((i + 1) / len(kept))

    def run(
        self, write: Callable[[Trajectory], None], progress: Callable[[float], None] | None = None
    ) -> UpsampleSummary:
        """Run again, handing each output piece to ``write`` in order; :meth:`measure` first."""
        if self._measured is None:
            raise RuntimeError("StreamedUpsample.run() before measure()")
        out, ups = self._measured
        targets = np.concatenate(ups._target_times)
        stream = self.stream
        search = None
        if out.samples >= 3:
            t0 = int(stream.t_ns[np.flatnonzero(stream.valid)[0]])
            search = _DelaySearch.plan(stream, targets, t0, self.params.period_ns, out.samples)
        fine: tuple[IntArray, _Reference, _Gather] | None = None
        if search is not None:
            shifts, ref = search.coarse()
            coarse = _Gather(_at(shifts, ref))
            if self._kept is not None:
                for piece in self._kept:
                    coarse.add(piece)
            else:
                for piece in self._pieces(Upsampler(self.params), _part(progress, 0.0, 0.3)):
                    coarse.add(piece)
            best = search.best_coarse(shifts, search.costs(shifts, ref, *coarse.values()))
            shifts, ref = search.fine(best)
            fine = (shifts, ref, _Gather(_at(shifts, ref)))
        for piece in self._again(_part(progress, 0.3, 1.0)):
            write(piece)
            if fine is not None:
                fine[2].add(piece)
        delay = (0.0, False)
        if search is not None and fine is not None:
            shifts, ref, gather = fine
            delay = search.result(shifts, search.costs(shifts, ref, *gather.values()))
        del search, fine  # its times and indices of the input: before the statistics make their own
        accepted = _among(stream.t_ns, targets)
        stats = _stats(stream, out, targets, accepted, ups, self.params, delay)
        return UpsampleSummary(
            findings=_findings(ups, stats, self.params, self._cut),
            stats=stats,
            rejected_t_ns=_rejected(ups),
        )


def _part(progress: Callable[[float], None] | None, a: float, b: float) -> Callable[[float], None] | None:
    return None if progress is None else (lambda f: progress(a + (b - a) * f))
