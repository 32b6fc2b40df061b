"""The statistics of an up-sampled command (peak speeds and accelerations, output against input) and
the input's own speeds, computed in blocks, and the findings they give."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from mirrorkit.core import quat
from mirrorkit.core.stream import BoolArray, Finding, FloatArray, IntArray, PoseStream
from mirrorkit.prepare.rate import GAP_FACTOR, changed_mask
from mirrorkit.upsampling.params import UpsampleParams
from mirrorkit.upsampling.trajectory import Trajectory, UpsampleStats

if TYPE_CHECKING:
    from mirrorkit.upsampling.upsampler import Upsampler


class OutputStats:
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


def output_stats(
    stream: PoseStream,
    out: OutputStats,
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
SPEED_BLOCK = 65_536


def input_speeds(stream: PoseStream, accepted: BoolArray | None = None) -> InputSpeeds:
    """Speeds of a cleaned stream between consecutive changes (repeats are not motion).

    Args:
        stream: The cleaned input.
        accepted: The samples to take as the input's motion, (N,) bool (the up-sampler's accepted
            targets, so that a rejected outlier is not taken for speed); default every valid one.
            The whole time is that of every valid sample either way.

    An interval across invalid samples, or longer than :data:`mirrorkit.prepare.rate.GAP_FACTOR` median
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
    for a in range(0, idx.size - 1, SPEED_BLOCK):
        pair = idx[a : a + SPEED_BLOCK + 1]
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


def speed_findings(stats: UpsampleStats, par: UpsampleParams) -> list[Finding]:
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
