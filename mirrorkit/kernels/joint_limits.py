"""Bounds on a joint's next acceleration that keep it within its limits forever (numba).

The executed joint motion is a sequence of samples q_k on a uniform grid of step h [s]; its velocity,
acceleration and jerk are the backward differences that anybody recomputing them from the samples
gets::

    v_k = (q_k − q_{k−1})/h,   a_k = (v_k − v_{k−1})/h,   j_k = (a_k − a_{k−1})/h.

Choosing the next acceleration u = a_{k+1} fixes the next sample: v_{k+1} = v_k + h·u,
q_{k+1} = q_k + h·v_{k+1}. A joint with limits |v| ≤ V, |a| ≤ A, |j| ≤ J, q_min ≤ q ≤ q_max
(Δ = J·h, the largest change of acceleration per step) must choose u in

- the jerk and acceleration box ``a_k − Δ ≤ u ≤ a_k + Δ``, ``|u| ≤ A``;
- the *velocity-viable* interval: after the step, braking the acceleration back to zero as fast as
  the jerk allows must not carry the velocity past ±V (docs/algorithm.md §7, eq. V):
  ``v_{k+1} + h·Σ_{i≥1} max(u − iΔ, 0) ≤ V`` and the mirror image below;
- the *position-viable* interval: from the state after the step, the brake :func:`brake_action`
  (decelerate as hard as the acceleration and jerk limits allow, and ramp the acceleration back so
  that the velocity comes to rest at zero) keeps the joint within [q_min, q_max] until it rests.

Each set is invariant: the brake's own action is always in all three (its continuation is again the
brake), so a state that starts at rest within the limits never runs out of choices, and the joint
motion never breaks a limit, whatever the IK asks for. :func:`acceleration_bounds` returns the
interval, and which limit bounds each side (the cause the report names).

``brake_peaks_slow`` is the slow, obvious reference of the brake (one step at a time) that the tests
check :func:`brake_peaks` against.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from mirrorkit.kernels import numba_cache as _numba_cache  # noqa: F401  (a damaged cache entry is compiled again)

# Which limit bounds a side of the interval (the cause codes of the joint motion).
FREE = 0
BY_POSITION = 1
BY_VELOCITY = 2
BY_ACCELERATION = 3
BY_JERK = 4
BY_TORQUE = 5
BY_TORQUE_RATE = 6
CAUSE_NAMES = ("free", "position", "velocity", "acceleration", "jerk", "torque", "torque-rate")

#: The joint motion stays this fraction inside each velocity, acceleration and jerk limit, so that
#: the 12 significant digits of ``--joints-out`` cannot round a recomputed difference over a limit
#: (at 1 kHz the third difference of a 12-digit q is good to about 0.04·|q| rad/s³).
DESIGN_FACTOR = 1.0 - 1e-3
#: And this far inside each position limit [rad].
POSITION_MARGIN = 1e-9

_MAX_BRAKE_STEPS = 1_000_000
# At rest, to rounding: what is left to travel is below 1e-16 rad.
_REST_V = 1e-14
_REST_A = 1e-12
_BISECTIONS = 60


@nb.njit(cache=True, nogil=True, inline="always")
def ramp_sum(u: float, delta: float) -> float:
    """Σ_{i≥0} max(u − iΔ, 0) for u ≥ 0: the velocity gained, in units of h, while an
    acceleration u is ramped down to zero at Δ per step (u itself included)."""
    if u <= 0.0:
        return 0.0
    m = math.ceil(u / delta) - 1.0  # terms i ≥ 1 with u − iΔ > 0
    if m < 0.0:
        m = 0.0
    return (m + 1.0) * u - (delta * m * (m + 1.0) * 0.5 if m > 0.0 else 0.0)


@nb.njit(cache=True, nogil=True, inline="always")
def ramp_inverse(r: float, delta: float) -> float:
    """The largest u ≥ 0 with ramp_sum(u, Δ) ≤ r (r ≥ 0).

    ramp_sum is (m + 1)u − Δm(m + 1)/2 on [mΔ, (m + 1)Δ] and takes the value Δm(m + 1)/2 at u = mΔ.
    """
    if r <= 0.0:
        return 0.0
    m = float(math.floor((math.sqrt(1.0 + 8.0 * r / delta) - 1.0) * 0.5))
    if m < 0.0:
        m = 0.0
    while delta * (m + 1.0) * (m + 2.0) * 0.5 <= r:  # rounding of the square root
        m += 1.0
    while m > 0.0 and delta * m * (m + 1.0) * 0.5 > r:
        m -= 1.0
    return (r + (delta * m * (m + 1.0) * 0.5 if m > 0.0 else 0.0)) / (m + 1.0)


@nb.njit(cache=True, nogil=True, inline="always")
def velocity_bounds(v: float, vmax: float, delta: float, h: float) -> tuple[float, float]:
    """(u_lo, u_hi): the next accelerations after which the velocity can still be held within
    ±vmax, braking the acceleration at Δ per step (eq. V of the module docstring)."""
    r_hi = (vmax - v) / h
    r_lo = (vmax + v) / h
    u_hi = ramp_inverse(r_hi, delta) if r_hi >= 0.0 else r_hi
    u_lo = -ramp_inverse(r_lo, delta) if r_lo >= 0.0 else -r_lo
    return u_lo, u_hi


@nb.njit(cache=True, nogil=True, inline="always")
def brake_action(v: float, a: float, amax: float, delta: float, h: float) -> float:
    """The brake's next acceleration from velocity v and acceleration a.

    Moving up (v > 0, or v = 0 with a > 0): decrease the acceleration as fast as the jerk allows,
    down to −amax, but never below the acceleration from which it can still be ramped back to zero
    before the velocity crosses zero (eq. V with the bound 0); moving down: the mirror image.
    """
    if v > 0.0 or (v == 0.0 and a > 0.0):
        floor = -ramp_inverse(v / h, delta)
        u = max(a - delta, -amax, floor)
        return min(u, a + delta)
    ceil = ramp_inverse(-v / h, delta)
    u = min(a + delta, amax, ceil)
    return max(u, a - delta)


@nb.njit(cache=True, nogil=True)
def brake_peaks_slow(v: float, a: float, amax: float, delta: float, h: float) -> tuple[float, float]:
    """(highest, lowest) displacement [rad] of the brake from (v, a) until it rests: one step at a
    time (the reference for :func:`brake_peaks`). +inf/−inf if it does not come to rest."""
    x = 0.0
    hi = 0.0
    lo = 0.0
    for _ in range(_MAX_BRAKE_STEPS):
        if v == 0.0 and a == 0.0:
            return hi, lo
        u = brake_action(v, a, amax, delta, h)
        a = u
        v = v + h * u
        x = x + h * v
        hi = max(hi, x)
        lo = min(lo, x)
        if abs(v) <= _REST_V and abs(a) <= _REST_A * amax:
            return hi, lo
    return np.inf, -np.inf


@nb.njit(cache=True, nogil=True)
def brake_peaks(v: float, a: float, amax: float, delta: float, h: float) -> tuple[float, float]:
    """(highest, lowest) displacement [rad] of the brake from (v, a) until it rests.

    The same steps as :func:`brake_peaks_slow`, but the stretch at full deceleration (acceleration
    held at ∓amax while the velocity is far from zero) is summed in closed form.
    """
    x = 0.0
    hi = 0.0
    lo = 0.0
    for _ in range(_MAX_BRAKE_STEPS):
        if v == 0.0 and a == 0.0:
            return hi, lo
        s = 1.0 if (v > 0.0 or (v == 0.0 and a > 0.0)) else -1.0
        if s * a == -amax:
            # Held at full deceleration while the brake's floor stays below −amax, i.e. while
            # s·v ≥ h·ramp_sum(amax): n steps, each removing h·amax of speed.
            v_switch = h * ramp_sum(amax, delta)
            sv = s * v
            if sv - h * amax > v_switch:
                n = math.floor((sv - v_switch) / (h * amax)) - 1.0
                if n >= 1.0:
                    # x += h Σ_{t=1..n} (v − s·t·h·amax)
                    x += h * (n * v - s * h * amax * n * (n + 1.0) * 0.5)
                    v = v - s * n * h * amax
                    hi = max(hi, x)
                    lo = min(lo, x)
        u = brake_action(v, a, amax, delta, h)
        a = u
        v = v + h * u
        x = x + h * v
        hi = max(hi, x)
        lo = min(lo, x)
        if abs(v) <= _REST_V and abs(a) <= _REST_A * amax:
            return hi, lo
    return np.inf, -np.inf


@nb.njit(cache=True, nogil=True, inline="always")
def _position_room(
    u: float, q: float, v: float, amax: float, delta: float, h: float, q_min: float, q_max: float
) -> float:
    """The room left [rad] after taking acceleration u and then braking: the smaller of q_max − the
    highest point and the lowest point − q_min; ≥ 0 when u is position-viable."""
    v1 = v + h * u
    q1 = q + h * v1
    hi, lo = brake_peaks(v1, u, amax, delta, h)
    return min(q_max - (q1 + hi), (q1 + lo) - q_min)


@nb.njit(cache=True, nogil=True)
def _last_viable(
    good: float,
    bad: float,
    room_bad: float,
    tol: float,
    q: float,
    v: float,
    amax: float,
    delta: float,
    h: float,
    q_min: float,
    q_max: float,
) -> float:
    """The viable acceleration nearest ``bad`` between ``good`` (viable) and ``bad`` (not), to
    ``tol``: regula falsi on the room (Illinois variant), always keeping a viable end."""
    room_good = _position_room(good, q, v, amax, delta, h, q_min, q_max)
    if room_good < 0.0:  # rounding at the boundary: the brake's action is as good as it gets
        return good
    f_good, f_bad = room_good, room_bad  # the values interpolated (Illinois halves a stale end)
    side = 0
    for _ in range(_BISECTIONS):
        if abs(bad - good) <= tol or room_good <= 1e-13:
            break
        mid = good + (bad - good) * f_good / (f_good - f_bad)
        if not (min(good, bad) < mid < max(good, bad)):
            mid = 0.5 * (good + bad)
        room = _position_room(mid, q, v, amax, delta, h, q_min, q_max)
        if room >= 0.0:
            good, room_good, f_good = mid, room, room
            if side == 1:
                f_bad *= 0.5
            side = 1
        else:
            bad, f_bad = mid, room
            if side == -1:
                f_good *= 0.5
            side = -1
    return good


#: The brake table's grid (:func:`brake_table`): velocities by accelerations.
TABLE_V = 48
TABLE_A = 24


@nb.njit(cache=True, nogil=True)
def brake_table(vmax: float, amax: float, jmax: float, h: float, abox: float) -> np.ndarray:
    """(2, TABLE_V, TABLE_A): the brake's highest ([0]) and lowest ([1]) displacement [rad] from the
    states of a grid, velocities over ±(vmax + h·abox) by accelerations over ±abox, each made a
    bound over a quadrant: [0][i, j] is the largest highest displacement from the grid states with
    v ≤ v_i and a ≤ a_j, [1][i, j] the smallest lowest one from those with v ≥ v_i and a ≥ a_j.

    The brake goes farther up from a state that moves up faster or accelerates up harder, so the
    highest displacement from any state (v, a) with v ≤ v_i, a ≤ a_j is at most [0][i, j] (to the
    rounding of the discrete brake, which the margin of :func:`_side_is_clear` covers), and
    likewise the lowest; :func:`acceleration_bounds` then searches only the side of a joint whose
    limit such a bound cannot clear.
    """
    table = np.empty((2, TABLE_V, TABLE_A))
    vg = vmax + h * abox
    delta = jmax * h
    for i in range(TABLE_V):
        v = -vg + 2.0 * vg * i / (TABLE_V - 1)
        for j in range(TABLE_A):
            a = -abox + 2.0 * abox * j / (TABLE_A - 1)
            table[0, i, j], table[1, i, j] = brake_peaks(v, a, amax, delta, h)
    for i in range(TABLE_V):  # running max forward in both axes
        for j in range(TABLE_A):
            if i > 0:
                table[0, i, j] = max(table[0, i, j], table[0, i - 1, j])
            if j > 0:
                table[0, i, j] = max(table[0, i, j], table[0, i, j - 1])
    for i in range(TABLE_V - 1, -1, -1):  # running min backward in both axes
        for j in range(TABLE_A - 1, -1, -1):
            if i < TABLE_V - 1:
                table[1, i, j] = min(table[1, i, j], table[1, i + 1, j])
            if j < TABLE_A - 1:
                table[1, i, j] = min(table[1, i, j], table[1, i, j + 1])
    return table


@nb.njit(cache=True, nogil=True, inline="always")
def _side_is_clear(
    table: np.ndarray, up: bool, u: float, q: float, v: float, vmax: float, h: float, abox: float, room: float
) -> bool:
    """Whether the brake after acceleration u certainly stays ``room`` short of the limit on one side
    (``up``: the upper limit, ``room`` = q_max − q; else the lower, ``room`` = q − q_min), by the table
    of :func:`brake_table`; False when the state is off its grid (the search decides)."""
    if table.shape[1] < 2:  # no table: always search
        return False
    vg = vmax + h * abox
    v1 = v + h * u
    fi = (v1 + vg) / (2.0 * vg) * (table.shape[1] - 1)
    fj = (u + abox) / (2.0 * abox) * (table.shape[2] - 1)
    if up:
        i, j = math.ceil(fi), math.ceil(fj)
        if i < 0 or j < 0 or i >= table.shape[1] or j >= table.shape[2]:
            return False
        peak = h * v1 + table[0, i, j]
        return room - peak > 0.05 * abs(table[0, i, j]) + h * vmax + 1e-6
    i, j = math.floor(fi), math.floor(fj)
    if i < 0 or j < 0 or i >= table.shape[1] or j >= table.shape[2]:
        return False
    low = h * v1 + table[1, i, j]
    return room + low > 0.05 * abs(table[1, i, j]) + h * vmax + 1e-6


@nb.njit(cache=True, nogil=True)
def acceleration_bounds(
    q: float,
    v: float,
    a: float,
    q_min: float,
    q_max: float,
    vmax: float,
    amax: float,
    jmax: float,
    h: float,
    reach_hi: float,
    reach_lo: float,
    jbox: float,
    abox: float,
    table: np.ndarray,
) -> tuple[float, float, int, int]:
    """The interval [lo, hi] of next accelerations [rad/s²] that keep one joint viable, and the
    cause code of each side (FREE … BY_JERK).

    Args:
        q, v, a: The joint's position [rad], velocity [rad/s] and acceleration [rad/s²] (backward
            differences).
        q_min, q_max, vmax, amax, jmax: Its limits, already the design values; jmax is the jerk
            the brake and the viable intervals count on.
        h: Step [s].
        reach_hi, reach_lo: The farthest the joint can travel up/down from any state within its
            limits before it rests (brake_peaks from the worst state, plus one step) [rad]: when
            the position limits are farther than that, they cannot bind and are not searched.

        jbox: The jerk this step may take (≥ jmax): the torque rate can allow more than the
            brake counts on, never less (so that the brake's own action stays inside).
        abox: The acceleration this step may take (≥ amax, the one the brake counts on): with
            the torques in the motion the brake plans short of the joint's acceleration limit,
            leaving the rest to the torque window (a brake at full deceleration is one the effort
            limit may not allow).
        table: The joint's :func:`brake_table` (for these vmax, amax, jmax, h, abox): a side whose
            limit the brake certainly clears is not searched. An array of shape (2, 0, 0): no
            table, every side within reach is searched (the same interval, more slowly).

    Returns:
        (lo, hi, cause_lo, cause_hi).
    """
    delta = jmax * h
    lo, cause_lo = a - jbox * h, BY_JERK
    hi, cause_hi = a + jbox * h, BY_JERK
    if -abox > lo:
        lo, cause_lo = -abox, BY_ACCELERATION
    if abox < hi:
        hi, cause_hi = abox, BY_ACCELERATION
    v_lo, v_hi = velocity_bounds(v, vmax, delta, h)
    if v_lo > lo:
        lo, cause_lo = v_lo, BY_VELOCITY
    if v_hi < hi:
        hi, cause_hi = v_hi, BY_VELOCITY
    if lo > hi:
        # Only from a state that is not viable (it never arises from one that is): hold the jerk
        # and acceleration limits, and move the velocity toward its range.
        mid = min(max(0.0, a - delta), a + delta)
        mid = min(max(mid, -abox), abox)
        return mid, mid, cause_lo, cause_hi
    if q_max - q > reach_hi and q - q_min > reach_lo:
        return lo, hi, cause_lo, cause_hi
    # A side whose limit the brake from its end certainly clears (by the table) is viable whole.
    search_hi = not _side_is_clear(table, True, hi, q, v, vmax, h, abox, q_max - q)
    search_lo = not _side_is_clear(table, False, lo, q, v, vmax, h, abox, q - q_min)
    if not (search_hi or search_lo):
        return lo, hi, cause_lo, cause_hi
    # The brake's own action is viable; search each side of it for the end of the viable interval.
    ub = min(max(brake_action(v, a, amax, delta, h), lo), hi)
    tol = 1e-9 * amax
    if search_hi:
        room = _position_room(hi, q, v, amax, delta, h, q_min, q_max)
        if room < 0.0:
            hi, cause_hi = _last_viable(ub, hi, room, tol, q, v, amax, delta, h, q_min, q_max), BY_POSITION
    if search_lo:
        room = _position_room(lo, q, v, amax, delta, h, q_min, q_max)
        if room < 0.0:
            lo, cause_lo = _last_viable(ub, lo, room, tol, q, v, amax, delta, h, q_min, q_max), BY_POSITION
    return lo, hi, cause_lo, cause_hi


@nb.njit(cache=True, nogil=True)
def reach(vmax: float, amax: float, jmax: float, h: float, abox: float) -> float:
    """The farthest a joint can travel before it rests, from any state within its limits [rad]
    (the brake, counting on amax, from full speed and the full acceleration abox toward the limit,
    plus one step at full speed)."""
    hi, _ = brake_peaks(vmax, abox, amax, jmax * h, h)
    return 1.05 * (hi + h * vmax) + 1e-6
