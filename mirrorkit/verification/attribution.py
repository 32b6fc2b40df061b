"""Why the arm could not follow: the failing intervals of a check and what bounded the arm there,
and what following the command exactly would have needed. Pure math over the stages' arrays, fed
in chunks of any size with the same result.

- :func:`intervals`: the runs of samples beyond a check's limit (runs closer than ``MERGE_S`` merged).
- :class:`FailingIntervals`: for each interval, the shares of its samples explained by each cause. For the
  IK residual (the joint motion falls behind or stays short of the command): the target beyond the
  arm's reach (farther from the shoulder than the chain is long); a singularity (the Jacobian's
  condition number above the fail threshold); a joint held at one of its limits (position,
  velocity, acceleration, jerk: the IK's ``bound_by``), counted from ``LOOKBACK_S`` before the
  interval, since the arm falls behind before the error crosses its threshold. A failing interval
  with none of these is a target pose the arm cannot take (``reach``: out of its workspace with
  that orientation). For the tracking error (the simulated torque-controlled arm falls behind the
  joint motion): a torque at its effort limit, else the controller's own lag (its gains).
- :class:`Demand`: per joint, the peak velocity and acceleration that the command needs (the IK's
  ``dq_demand``, ``ddq_demand``) where it is reachable, as a ratio to the limit, and the intervals
  in which it exceeds the limit.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from mirrorkit.kernels.joint_limits import CAUSE_NAMES

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]
BoolArray = npt.NDArray[np.bool_]

#: Runs of failing samples closer than this are one interval [s].
MERGE_S = 0.05
#: A joint limit held this long before an interval counts toward it [s].
LOOKBACK_S = 0.2
#: The report lists at most this many intervals per check (the longest), and causes per interval.
MAX_INTERVALS = 10
MAX_CAUSES = 3


@dataclass(frozen=True)
class Interval:
    """Samples ``start`` … ``stop − 1`` beyond a limit (indices into the check's samples)."""

    start: int
    stop: int


def intervals(beyond: BoolArray, t_ns: IntArray, merge_s: float = MERGE_S) -> list[Interval]:
    """Runs of True in ``beyond`` (M,), merged across gaps shorter than ``merge_s`` [s]."""
    idx = np.flatnonzero(beyond)
    if idx.size == 0:
        return []
    t = t_ns[idx]
    breaks = np.flatnonzero((np.diff(idx) > 1) & (np.diff(t) > merge_s * 1e9))
    starts = np.concatenate([[0], breaks + 1])
    stops = np.concatenate([breaks, [idx.size - 1]])
    return [Interval(int(idx[a]), int(idx[b]) + 1) for a, b in zip(starts, stops, strict=True)]


@dataclass(frozen=True)
class Evidence:
    """Per-sample evidence of what bounds the arm, over a run of the command's samples.

    Attributes:
        t_ns: (K,) sample times [ns].
        bound_by: (K, n) the limit that held each joint (``_joint_limits_kernel`` codes).
        beyond_reach: (K,) the target is farther from the shoulder than the arm reaches.
        singular: (K,) the condition number is above the fail threshold.
        torque_saturated: (K, n) the simulated arm's torque was at its effort limit.
    """

    t_ns: IntArray
    bound_by: npt.NDArray[np.int8]
    beyond_reach: BoolArray
    singular: BoolArray
    torque_saturated: BoolArray

    def counts(self, a: int, b: int) -> npt.NDArray[np.int64]:
        """(C,) how many of samples a … b − 1 hold each kind of evidence: for each joint its four
        limits (codes 1–4), then reach, singularity, then each joint's torque (the columns
        :class:`FailingIntervals` counts)."""
        held = self.bound_by[a:b]
        codes = len(CAUSE_NAMES) - 1
        per_limit = np.stack([np.count_nonzero(held == code, axis=0) for code in range(1, codes + 1)], axis=1)
        return np.concatenate(
            [
                per_limit.reshape(-1),
                [np.count_nonzero(self.beyond_reach[a:b]), np.count_nonzero(self.singular[a:b])],
                np.count_nonzero(self.torque_saturated[a:b], axis=0),
            ]
        ).astype(np.int64)

    def take(self, a: int, b: int) -> Evidence:
        """Samples a … b − 1."""
        return Evidence(
            self.t_ns[a:b],
            self.bound_by[a:b],
            self.beyond_reach[a:b],
            self.singular[a:b],
            self.torque_saturated[a:b],
        )


@dataclass
class _Open:
    """An interval being gathered: global sample indices and its evidence counts (over the window
    from the lookback through its last sample, over the interval, and since its last sample)."""

    start: int
    t_start: int
    window_start: int
    window: npt.NDArray[np.int64]
    interval: npt.NDArray[np.int64]
    pending: npt.NDArray[np.int64]
    last: int = 0
    t_last: int = 0
    worst: float = -np.inf
    t_worst: int = 0


class FailingIntervals:
    """The failing intervals of one check and what bounded the arm in each, fed in chunks of the
    command's samples (any chunks give the same result).

    Args:
        joint_names: The n joint names.
        tracking: The check is the tracking error (see :meth:`_causes`).
        merge_s: Runs of failing samples closer than this are one interval [s].
        lookback_s: Joint limits count from this long before an interval [s].
    """

    def __init__(
        self,
        joint_names: Sequence[str],
        *,
        tracking: bool = False,
        merge_s: float = MERGE_S,
        lookback_s: float = LOOKBACK_S,
    ) -> None:
        self.joint_names = tuple(joint_names)
        self.tracking = tracking
        self.merge_ns = merge_s * 1e9
        self.lookback_ns = int(lookback_s * 1e9)
        self._n = 0  # samples seen
        self._history: Evidence | None = None  # the samples of the last lookback
        self._open: _Open | None = None
        self._done: list[_Open] = []

    def add(self, beyond: BoolArray, values: FloatArray, ev: Evidence) -> None:
        """The next samples: which are beyond the limit, the checked value (its worst per interval
        is reported) and the evidence there."""
        k = ev.t_ns.shape[0]
        if k == 0:
            return
        idx = np.flatnonzero(beyond)
        o = self._open
        p = 0  # samples before p are counted
        if idx.size:
            breaks = np.flatnonzero(np.diff(idx) > 1)
            for a, b in zip(
                np.concatenate([[0], breaks + 1]), np.concatenate([breaks, [idx.size - 1]]), strict=True
            ):
                lo, hi = int(idx[a]), int(idx[b]) + 1  # a run, local indices
                g_lo, t_lo = self._n + lo, int(ev.t_ns[lo])
                run = ev.counts(lo, hi)
                if o is not None and (g_lo - o.last == 1 or t_lo - o.t_last <= self.merge_ns):
                    gap = o.pending + ev.counts(p, lo)
                    o.window += gap + run
                    o.interval += gap + run
                else:
                    if o is not None:
                        self._done.append(o)
                    before, first = self._lookback(ev, lo, t_lo - self.lookback_ns)
                    o = self._open = _Open(g_lo, t_lo, first, before + run, run.copy(), np.zeros_like(run))
                o.pending = np.zeros_like(run)
                o.last, o.t_last = self._n + hi - 1, int(ev.t_ns[hi - 1])
                worst = lo + int(np.argmax(values[lo:hi]))
                if values[worst] > o.worst:
                    o.worst, o.t_worst = float(values[worst]), int(ev.t_ns[worst])
                p = hi
        if o is not None:
            o.pending += ev.counts(p, k)
        # Keep the samples of the last lookback, for an interval that starts in the next chunk.
        hist = ev if self._history is None else _concat(self._history, ev)
        keep = int(np.searchsorted(hist.t_ns, int(ev.t_ns[-1]) - self.lookback_ns))
        self._history = hist.take(keep, hist.t_ns.shape[0])
        self._n += k

    def _lookback(self, ev: Evidence, lo: int, t_from: int) -> tuple[npt.NDArray[np.int64], int]:
        """Counts of the samples from ``t_from`` up to local sample ``lo`` (the kept history and
        this chunk), and the global index of the first of them."""
        w = int(np.searchsorted(ev.t_ns[:lo], t_from))
        counts = ev.counts(w, lo)
        first = self._n + w
        if w == 0 and self._history is not None:
            h = self._history
            hw = int(np.searchsorted(h.t_ns, t_from))
            counts = counts + h.counts(hw, h.t_ns.shape[0])
            first = self._n - (h.t_ns.shape[0] - hw)
        return counts, first

    def result(self, t0_ns: int) -> list[dict[str, Any]]:
        """The longest ``MAX_INTERVALS`` intervals in time order, each with its causes (times [s]
        from ``t0_ns``)."""
        found = [*self._done, *([self._open] if self._open is not None else [])]
        found.sort(key=lambda o: -(o.t_last - o.t_start))
        out = []
        for o in sorted(found[:MAX_INTERVALS], key=lambda o: o.start):
            out.append(
                {
                    "start_s": _s(o.t_start - t0_ns),
                    "end_s": _s(o.t_last - t0_ns),
                    "duration_s": _s(o.t_last - o.t_start),
                    "worst": float(f"{o.worst:.6g}"),
                    "worst_s": _s(o.t_worst - t0_ns),
                    "causes": self._causes(o),
                }
            )
        return out

    def _causes(self, o: _Open) -> list[dict[str, Any]]:
        """What bounded the arm in one interval of the IK residual (or, with ``tracking``, of the
        tracking error): causes with their share of the interval's samples, most first (at most
        ``MAX_CAUSES``, each at least 1 %)."""
        n = len(self.joint_names)
        codes = len(CAUSE_NAMES) - 1
        in_interval, in_window = o.interval, o.window
        n_samples = o.last + 1 - o.start
        window = o.last + 1 - o.window_start
        found: list[dict[str, Any]] = []

        def add(entry: dict[str, Any], samples: int, of: int) -> None:
            if samples >= 0.01 * of:
                found.append({**entry, "samples": samples, "share": round(min(samples / of, 1.0), 3)})

        if self.tracking:
            for j, name in enumerate(self.joint_names):
                add(
                    {"cause": "joint_limit", "joint": name, "limit": "torque"},
                    int(in_interval[n * codes + 2 + j]),
                    n_samples,
                )
            if not found:
                found.append({"cause": "controller", "samples": n_samples, "share": 1.0})
            found.sort(key=lambda c: (-c["share"], -c["samples"], c.get("joint", "")))
            return found[:MAX_CAUSES]
        add({"cause": "reach"}, int(in_interval[n * codes]), n_samples)
        add({"cause": "singularity"}, int(in_interval[n * codes + 1]), n_samples)
        for j, name in enumerate(self.joint_names):
            for code in range(1, codes + 1):
                add(
                    {"cause": "joint_limit", "joint": name, "limit": CAUSE_NAMES[code]},
                    int(in_window[j * codes + code - 1]),
                    window,
                )
        if not found:
            # No limit held, not singular, within reach: the pose itself is out of the arm's workspace.
            found.append({"cause": "reach", "samples": n_samples, "share": 1.0, "pose": True})
        found.sort(key=lambda c: (-c["share"], -c["samples"], c.get("joint", ""), c.get("limit", "")))
        return found[:MAX_CAUSES]


def _concat(a: Evidence, b: Evidence) -> Evidence:
    return Evidence(
        np.concatenate([a.t_ns, b.t_ns]),
        np.concatenate([a.bound_by, b.bound_by]),
        np.concatenate([a.beyond_reach, b.beyond_reach]),
        np.concatenate([a.singular, b.singular]),
        np.concatenate([a.torque_saturated, b.torque_saturated]),
    )


def describe(cause: dict[str, Any]) -> str:
    """One cause in words, e.g. ``panda_joint4 velocity limit (82 %)``."""
    share = f"{100 * cause['share']:.0f} %"
    if cause["cause"] == "joint_limit":
        return f"{cause['joint']} {cause['limit']} limit ({share})"
    if cause["cause"] == "singularity":
        return f"singularity ({share})"
    if cause["cause"] == "controller":
        return "the simulated controller lags the joint motion (its gains, [dynamics])"
    if cause.get("pose"):
        return "reach: the target pose is outside the arm's workspace"
    return f"reach: target beyond the arm's reach ({share})"


def _s(ns: int) -> float:
    return round(ns * 1e-9, 3)


class _Spans:
    """The first ``MAX_INTERVALS`` runs of True, merged across gaps shorter than ``MERGE_S``, as
    (first time, last time) [ns], fed in chunks."""

    def __init__(self) -> None:
        self.spans: list[list[int]] = []
        self._last = -(1 << 62)
        self._last_index = -2
        self._n = 0

    def add(self, t_ns: IntArray, mask: BoolArray) -> None:
        idx = np.flatnonzero(mask)
        if idx.size:
            t = t_ns[idx]
            # Breaks as in :func:`intervals`, the first against the last run of the chunks before.
            gaps = np.flatnonzero((np.diff(idx) > 1) & (np.diff(t) > MERGE_S * 1e9)) + 1
            starts = np.concatenate([[0], gaps])
            ends = np.concatenate([gaps - 1, [idx.size - 1]])
            g0 = self._n + int(idx[0])
            merge = bool(self.spans) and (
                g0 - self._last_index == 1 or int(t[0]) - self._last <= MERGE_S * 1e9
            )
            for a, b in zip(starts.tolist(), ends.tolist(), strict=True):
                if merge:
                    self.spans[-1][1] = int(t[b])
                    merge = False
                elif len(self.spans) <= MAX_INTERVALS:
                    self.spans.append([int(t[a]), int(t[b])])
                else:
                    break
            self._last, self._last_index = int(t[-1]), self._n + int(idx[-1])
        self._n += t_ns.shape[0]


class Demand:
    """Per joint, the peak demanded velocity and acceleration where the command is reachable, their
    ratio to the limit and time, and the intervals in which the demand exceeds the limit, fed in
    chunks.

    Args:
        dq_max, ddq_max: (n,) the limits.
        joint_names: The n names.
    """

    def __init__(self, dq_max: FloatArray, ddq_max: FloatArray, joint_names: Sequence[str]) -> None:
        self.limits = {"velocity": dq_max, "acceleration": ddq_max}
        self.joint_names = tuple(joint_names)
        n = len(self.joint_names)
        self._peak = {key: np.full(n, -1.0) for key in self.limits}
        self._t = {key: np.zeros(n, dtype=np.int64) for key in self.limits}
        self._spans = {key: [_Spans() for _ in range(n)] for key in self.limits}
        self._seen = False

    def add(self, t_ns: IntArray, dq: FloatArray, ddq: FloatArray, reachable: BoolArray) -> None:
        """The next samples: (K,) times [ns], (K, n) demanded velocity [rad/s] and acceleration
        [rad/s²], (K,) where the demand counts (target within reach, not singular)."""
        if t_ns.shape[0] == 0:
            return
        self._seen = True
        for key, x in (("velocity", dq), ("acceleration", ddq)):
            a = np.where(reachable[:, None], np.abs(x), 0.0)
            k = np.argmax(a, axis=0)
            peak = a[k, np.arange(a.shape[1])]
            better = peak > self._peak[key]
            self._peak[key] = np.where(better, peak, self._peak[key])
            self._t[key] = np.where(better, t_ns[k], self._t[key])
            over = a > self.limits[key] * (1.0 + 1e-9)
            for j, spans in enumerate(self._spans[key]):
                spans.add(t_ns, over[:, j])

    def result(self, t0_ns: int) -> list[dict[str, Any]]:
        """Per joint: ``{"joint", "velocity": {...}, "acceleration": {...}}`` with ``peak``,
        ``limit``, ``ratio``, ``t_s`` and ``over_limit_s`` (times [s] from ``t0_ns``)."""
        out = []
        for j, name in enumerate(self.joint_names):
            entry: dict[str, Any] = {"joint": name}
            for key, limit in self.limits.items():
                peak = max(float(self._peak[key][j]), 0.0)
                entry[key] = {
                    "peak": float(f"{peak:.6g}"),
                    "limit": float(limit[j]),
                    "ratio": round(peak / float(limit[j]), 3) if self._seen else 0.0,
                    "t_s": _s(int(self._t[key][j]) - t0_ns) if self._seen else None,
                    "over_limit_s": [[_s(a - t0_ns), _s(b - t0_ns)] for a, b in self._spans[key][j].spans][
                        :MAX_INTERVALS
                    ],
                }
            out.append(entry)
        return out
