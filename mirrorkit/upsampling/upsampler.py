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
:mod:`mirrorkit.kernels.upsample`, imported on first use.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from functools import cache
from typing import Any

import numpy as np

from mirrorkit.core import quat
from mirrorkit.core.errors import InputError, Place
from mirrorkit.core.stream import BoolArray, Finding, FloatArray, IntArray, PoseStream, collapse
from mirrorkit.prepare.rate import FrequencyObserver
from mirrorkit.upsampling.delay import search_delay
from mirrorkit.upsampling.outliers import outlier_finding
from mirrorkit.upsampling.params import MAX_TAIL_S, UpsampleParams
from mirrorkit.upsampling.statistics import OutputStats, output_stats, speed_findings
from mirrorkit.upsampling.trajectory import Trajectory, UpsampleResult, UpsampleStats, among, empty_trajectory


@cache
def _kernel() -> Any:
    """The kernel's numba module, imported on first use (its functions are compiled, or loaded from
    numba's cache, on their first call)."""
    from mirrorkit.kernels import upsample as kernel  # numba (~0.2 s): not with the pipeline's import (info)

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

    The input must be cleaned (:func:`mirrorkit.prepare.clean.clean`): strictly increasing times across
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
        return Trajectory.concatenate(parts) if parts else empty_trajectory(self.keep_stage1)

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
                hint="clean the stream first (mirrorkit.prepare.clean.clean)",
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
            return empty_trajectory(self.keep_stage1)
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
            sample = (int(inputs.t_ns[j]), inputs.p[j], inputs.q[j])
            self._findings.append(outlier_finding((t_ref, p_ref, q_ref), sample, int(inputs.index[j])))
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


def no_valid_sample(stream: PoseStream) -> InputError:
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
    stream, cut = _checked(stream, par)
    ups = Upsampler(par, keep_stage1=keep_stage1)
    if progress is None:
        pieces = [ups.feed(stream)]
    else:
        pieces = []
        for start in range(0, len(stream), PROGRESS_CHUNK):
            pieces.append(ups.feed(stream.take(slice(start, start + PROGRESS_CHUNK))))
            progress(min(start + PROGRESS_CHUNK, len(stream)) / len(stream))
    traj = Trajectory.concatenate([*pieces, ups.finish()])
    out = OutputStats(par.period_ns * 1e-9)
    out.add(traj)
    targets = np.concatenate(ups._target_times)
    accepted = among(stream.t_ns, targets)
    stats = output_stats(stream, out, targets, accepted, ups, par, search_delay(stream.take(accepted), traj))
    return UpsampleResult(
        trajectory=traj, findings=run_findings(ups, stats, par, cut), stats=stats, rejected_t_ns=rejected(ups)
    )


def upsampled_command(stream: PoseStream, params: UpsampleParams) -> Trajectory:
    """:func:`upsample`'s trajectory alone, without its statistics and delay search (the same
    bits): the command of a stretch of a log that the advice runs (``pipeline.verify_stretches``)."""
    stream, _ = _checked(stream, params)
    ups = Upsampler(params)
    return Trajectory.concatenate([ups.feed(stream), ups.finish()])


def _checked(stream: PoseStream, par: UpsampleParams) -> tuple[PoseStream, Finding | None]:
    """The stream to up-sample (its first ``max_duration_s``, and the finding that says so) once
    refused when it has no valid sample, a long gap or too much output."""
    if not np.any(stream.valid):
        raise no_valid_sample(stream)
    stream, cut = first_part(stream, par)
    refuse_long_gaps(stream, par)
    check_size(stream, par)
    return stream, cut


def rejected(ups: Upsampler) -> IntArray:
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


def check_size(stream: PoseStream, par: UpsampleParams) -> None:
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


def run_findings(
    ups: Upsampler, stats: UpsampleStats, par: UpsampleParams, cut: Finding | None = None
) -> tuple[Finding, ...]:
    """The up-sampler's findings, the input's speeds against the limits, the part of the log left
    out (``cut``), and a bug report if a velocity limit was exceeded; in time order, repeats
    collapsed."""
    findings = list(ups.findings) + speed_findings(stats, par) + ([cut] if cut is not None else [])
    if par.method != "filter" and (
        stats.max_omega_rad_s > par.omega_max_rad_s * (1 + 1e-6)
        or stats.max_v_m_s > par.v_max_m_s * (1 + 1e-6)
    ):
        findings.append(
            Finding("limit_exceeded", "the output exceeds a velocity limit (a bug: please report it)")
        )
    return collapse(sorted(findings, key=_finding_time))
