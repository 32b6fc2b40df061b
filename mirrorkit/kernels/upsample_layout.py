"""The data layout of the up-sampler's kernel (:mod:`mirrorkit.kernels.upsample`): its parameter
and state records, its input and output rows, and its codes.

Numpy only, apart from the jitted code (the kernel re-exports it); it was split out for an
ahead-of-time build that no longer exists, and may go back into the kernel when the modules move.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]
BoolArray = npt.NDArray[np.bool_]

# Methods (PARAMS' method).
FILTERED_SLERP, SLERP, FILTER = 0, 1, 2
# Per-input status written to ``status``.
IGNORED, TARGET, REJECTED, JUMP = 0, 1, 2, 3


#: The kernel's parameters, fixed for a run: one record (``np.zeros(1, PARAMS)``).
PARAMS = np.dtype(
    [
        ("dt", np.float64),  # the output period [s]
        ("omega_max", np.float64),  # the velocity limits [rad/s], [m/s]
        ("v_max", np.float64),
        ("alpha_max", np.float64),  # the acceleration limits [rad/s²], [m/s²], when has_alpha / has_amax
        ("a_max", np.float64),
        ("g2", np.float64),  # the filter's gains (docs/algorithm.md, eq. F)
        ("c1", np.float64),
        ("c2", np.float64),
        ("lag", np.float64),  # the filter's lag 1/a_slow [s]
        ("outlier_v", np.float64),  # the outlier speeds [m/s], [rad/s]
        ("outlier_w", np.float64),
        ("eps", np.float64),  # the settling tolerance (mirrorkit.upsampling.upsampler.SETTLE_EPS)
        ("period_ns", np.int64),  # the output period [ns]
        ("method", np.int64),  # FILTERED_SLERP, SLERP or FILTER
        ("sync", np.bool_),  # position and orientation pieces of stage 1 take the same time
        ("keep", np.bool_),  # write the stage-1 samples too (Output.p_stage1, q_stage1)
        ("has_alpha", np.bool_),
        ("has_amax", np.bool_),
    ]
)


#: The state of a run, one record (``np.zeros(1, STATE)``), so that a log fed in chunks continues
#: exactly where it stopped: the output pose and velocities, the inner (first-stage) velocities of
#: the last tick, the stage-1 piece (start q0, unit axis n and angle θ in the world frame, end q_end,
#: duration T_q; start p0, end p_end, T_p; its start time), the last accepted and the last rejected
#: target, the tick counter and the guard's counts.
STATE = np.dtype(
    [
        ("q", np.float64, (4,)),  # output q
        ("w", np.float64, (3,)),  # output ω [rad/s]
        ("w_inner", np.float64, (3,)),  # inner velocity of the rotation filter, last tick
        ("p", np.float64, (3,)),  # output p [m]
        ("v", np.float64, (3,)),  # output v [m/s]
        ("v_inner", np.float64, (3,)),  # inner velocity of the position filter, last tick
        ("s_q0", np.float64, (4,)),  # stage-1 q0
        ("s_axis", np.float64, (3,)),  # stage-1 unit axis n
        ("s_angle", np.float64),  # stage-1 angle θ [rad]
        ("s_q_end", np.float64, (4,)),  # stage-1 q_end
        ("s_T_q", np.float64),  # stage-1 T_q [s]
        ("s_p0", np.float64, (3,)),  # stage-1 p0
        ("s_p_end", np.float64, (3,)),  # stage-1 p_end
        ("s_T_p", np.float64),  # stage-1 T_p [s]
        ("accepted_p", np.float64, (3,)),  # last accepted target
        ("accepted_q", np.float64, (4,)),
        ("rejected_p", np.float64, (3,)),  # last rejected sample
        ("rejected_q", np.float64, (4,)),
        ("guard_max", np.float64),  # the largest relative excess a guard removed, |x|/limit − 1
        ("k", np.int64),  # index of the next tick
        ("t0_ns", np.int64),  # t0 [ns]
        ("s_t_ns", np.int64),  # start time of the stage-1 piece [ns]
        ("accepted_t_ns", np.int64),  # time of the last accepted target [ns]
        ("rejected_t_ns", np.int64),  # time of the last rejected sample [ns]
        ("has_rejected", np.int64),  # a rejected sample waits for confirmation
        ("guard_clamps", np.int64),  # guard clamps counted
        ("accel_ticks", np.int64),  # ticks where the acceleration limiting acted (saturation)
    ]
)


def _scalar_fields(nested: np.dtype[Any]) -> np.dtype[Any]:
    """``nested`` with each vector field NAME split into scalar fields NAME_0, NAME_1, … at the same
    offsets (the same bytes)."""
    names: list[str] = []
    formats: list[np.dtype[Any]] = []
    offsets: list[int] = []
    fields: Any = nested.fields
    for name in nested.names or ():
        field, offset = fields[name][:2]
        count = field.shape[0] if field.shape else 0
        for i in range(max(count, 1)):
            names.append(f"{name}_{i}" if count else name)
            formats.append(field.base)
            offsets.append(offset + i * field.base.itemsize)
    return np.dtype({"names": names, "formats": formats, "offsets": offsets, "itemsize": nested.itemsize})


#: :data:`STATE` with its vectors as scalar fields (``q_0`` … ``q_3`` for ``q``): the record the
#: kernels take, as numba types a record array of scalar fields in C and one of vector fields in
#: Python (~6 µs a call). ``state.view(STATE)`` reads the same bytes by vector.
STATE_FIELDS = _scalar_fields(STATE)

#: A record of :data:`STATE_FIELDS` or :data:`PARAMS` inside the kernels (numba's Record type; for mypy, Any).
State = Any
Params = Any


class Inputs(NamedTuple):
    """Input samples (n,) not yet taken, in time order. The kernels take its fields as a plain tuple
    (``tuple(inputs)``; so :class:`Output`): numba's dispatcher types a plain tuple in C, a NamedTuple
    in Python, which costs ~2 µs a call (the up-sampler calls per block of ticks).

    Attributes:
        t_ns: (n,) times [ns]; p: (n, 3) [m]; q: (n, 4) (w, x, y, z).
        changed: (n,) marks new targets; period: (n,) the observer's T_s after each [s].
    """

    t_ns: IntArray
    p: FloatArray
    q: FloatArray
    changed: BoolArray
    period: FloatArray


class Output(NamedTuple):
    """Output rows, written by :func:`advance`: t_ns (m,) [ns], p (m, 3) [m], q (m, 4) (w, x, y, z),
    v (m, 3) [m/s], w (m, 3) [rad/s] (world frame); p_stage1, q_stage1 the stage-1 samples (only
    with ``keep``, else 0 rows)."""

    t_ns: IntArray
    p: FloatArray
    q: FloatArray
    v: FloatArray
    w: FloatArray
    p_stage1: FloatArray
    q_stage1: FloatArray
