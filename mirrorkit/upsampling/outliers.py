"""The up-sampler's outlier gate: the ``outlier`` finding of a rejected target, and the gate over a
whole stream in numpy (:func:`gate_outliers`, for ``info``, which does not up-sample)."""

from __future__ import annotations

import numpy as np

from mirrorkit.core import quat
from mirrorkit.core.stream import BoolArray, Finding, FloatArray, IntArray, PoseStream
from mirrorkit.prepare.rate import changed_mask
from mirrorkit.upsampling.params import UpsampleParams

Sample = tuple[int, FloatArray, FloatArray]


def outlier_finding(ref: Sample, sample: Sample, index: int, verb: str = "was") -> Finding:
    """The ``outlier`` finding of a target (t_ns, p, q) rejected against the last accepted one."""
    span = (sample[0] - ref[0]) * 1e-9
    dist = float(np.linalg.norm(sample[1] - ref[1]))
    angle = float(quat.rotation_angle(ref[2], sample[2]))
    return Finding(
        "outlier",
        f"a target {dist:.3g} m and {angle:.3g} rad from the last accepted one after {span * 1e3:.3g} "
        f"ms ({dist / span:.3g} m/s, {angle / span:.3g} rad/s) {verb} rejected as an outlier",
        t_ns=sample[0],
        count=1,
        details={"index": index},
    )


def gate_outliers(stream: PoseStream, par: UpsampleParams) -> tuple[Finding, ...]:
    """The ``outlier`` findings the up-sampler would give ``stream`` (for ``info``, which does not
    up-sample): its gate over the new targets (valid samples whose pose changed), each checked
    against the last accepted one within ``outlier_speed_m_s`` and ``outlier_rate_rad_s`` × the
    time between, a rejected one taken after all when the next agrees with it (a jump that stays).

    The checks are made where a target is implausible from the one before it (found at once with
    numpy) and after a rejection, so that a long clean log costs a few array operations.
    """
    idx = np.flatnonzero(changed_mask(stream.p, stream.q, stream.valid))
    if idx.size < 2 or (np.isinf(par.outlier_speed_m_s) and np.isinf(par.outlier_rate_rad_s)):
        return ()
    t, p, q = stream.t_ns, stream.p, stream.q

    def plausible(a: IntArray, b: IntArray) -> BoolArray:
        span = (t[b] - t[a]) * 1e-9
        dist = np.linalg.norm(p[b] - p[a], axis=-1)
        angle = quat.rotation_angle(q[a], q[b])
        return (dist <= par.outlier_speed_m_s * span) & (angle <= par.outlier_rate_rad_s * span)

    bad = np.flatnonzero(~plausible(idx[:-1], idx[1:])) + 1  # positions in idx
    findings: list[Finding] = []
    accepted, rejected = 0, -1  # positions in idx of the last accepted and the pending rejected one
    k = 1
    while k < idx.size:
        if rejected < 0 and accepted == k - 1:
            # Every target up to the next implausible step is accepted, each after the one before.
            at = int(np.searchsorted(bad, k))
            if at == bad.size:
                break
            k = int(bad[at])
            accepted = k - 1
        one = np.array([idx[k]])
        if plausible(np.array([idx[accepted]]), one)[0] or (
            rejected >= 0 and plausible(np.array([idx[rejected]]), one)[0]
        ):
            accepted, rejected = k, -1
        else:
            a, j = int(idx[accepted]), int(idx[k])
            findings.append(outlier_finding((int(t[a]), p[a], q[a]), (int(t[j]), p[j], q[j]), j, "would be"))
            rejected = k
        k += 1
    return tuple(findings)
