"""Repair or mark what a raw stream gets wrong, and say so: nothing is dropped silently.

Each repair yields a :class:`~mirrorkit.stream.Finding`:

=====================  ====================================================================
code                   what happened
=====================  ====================================================================
``non_finite``         NaN/Inf in a position or quaternion: the sample is marked invalid
``zero_quaternion``    a quaternion of (near) zero norm: marked invalid
``non_unit_quaternion``  norm off 1 by more than :data:`UNIT_TOLERANCE`: marked invalid
``renormalized``       norm off 1 by more than 1e-6 (but within tolerance): normalised
``out_of_order``       stamps going backwards: samples sorted by time (stable)
``duplicate_stamp``    several samples with one stamp: the last one kept
``hemisphere_flip``    q and −q alternate: signs made continuous
``invalid_samples``    samples the reader marked invalid (occlusion, tracking loss)
``orientation_unused`` positions only (``orientation = False``): samples whose quaternion is
                       missing or unusable are kept for their positions
=====================  ====================================================================

Positions that put the hand kilometres away (millimetres read as metres) are an error.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from mirrorkit import quat
from mirrorkit.errors import InputError, Place
from mirrorkit.stream import Finding, PoseStream, StreamInfo, describe_stamp, first_out_of_range

#: A quaternion whose norm is off 1 by more than this is not trusted.
UNIT_TOLERANCE = 0.1
#: No tracked hand is this far from the tracker's origin [m].
MAX_PLAUSIBLE_M = 1000.0


def clean(
    stream: PoseStream, streams: Sequence[StreamInfo] = (), *, orientation: bool = True
) -> tuple[PoseStream, tuple[Finding, ...]]:
    """Return a stream with sorted unique stamps, unit continuous quaternions, and its findings.

    Args:
        stream: The stream as read.
        streams: Every stream of its file, named in the error when no sample is valid.
        orientation: Whether the orientations will be used. Without them (``--orientation off``) a
            sample needs only a finite position; every quaternion becomes the identity.

    Raises:
        InputError: no samples, no valid sample, or implausible units.
    """
    src = stream.source
    if len(stream) == 0:
        raise InputError(
            f"stream {src.name} has no samples", path=src.path, hint="choose a stream that has data"
        )
    late = first_out_of_range(stream.t_ns)
    if late is not None:
        raise InputError(
            f"time {describe_stamp(int(stream.t_ns[late]))} is outside ±2^62 ns, the range mirrorkit reads",
            path=src.path,
            where=Place(sample=late),
            hint="the stamp is corrupt",
        )
    findings: list[Finding] = []
    t, p, q, valid = stream.t_ns.copy(), stream.p.copy(), stream.q.copy(), stream.valid.copy()

    reader_invalid = int(np.count_nonzero(~valid))
    if reader_invalid:
        first = int(t[np.argmax(~valid)])
        findings.append(
            Finding(
                "invalid_samples",
                f"{reader_invalid} samples without data (occlusion or tracking loss)",
                t_ns=first,
                count=reader_invalid,
            )
        )

    if not orientation:
        q = _positions_only(q, valid & np.isfinite(p).all(axis=1), t, findings)
    finite = np.isfinite(p).all(axis=1) & np.isfinite(q).all(axis=1)
    bad = valid & ~finite
    if bad.any():
        findings.append(_marked("non_finite", "samples with NaN or Inf values marked invalid", t, bad))
        valid &= finite
    p[~finite] = 0.0
    q[~finite] = 0.0

    with np.errstate(over="ignore"):  # a component of 1e200 overflows the square: inf, not a warning
        norm = np.linalg.norm(q, axis=1)
    zero = valid & (norm < 1e-6)
    no_orientation = bool(zero.any()) and not (valid & ~zero).any()  # positions only, as some odometry
    if zero.any():
        findings.append(_marked("zero_quaternion", "samples with a zero quaternion marked invalid", t, zero))
        valid &= ~zero
    far = valid & (np.abs(norm - 1.0) > UNIT_TOLERANCE)
    if far.any():
        findings.append(
            _marked(
                "non_unit_quaternion",
                f"samples with |q| off 1 by more than {UNIT_TOLERANCE} marked invalid",
                t,
                far,
            )
        )
        valid &= ~far
    off = valid & (np.abs(norm - 1.0) > 1e-6)
    if off.any():
        findings.append(_marked("renormalized", "quaternions not of unit norm were normalised", t, off))
    q[valid] = q[valid] / norm[valid, None]
    q[~valid] = (1.0, 0.0, 0.0, 0.0)

    if np.any(np.diff(t) < 0):
        backwards = int(np.count_nonzero(np.diff(t) < 0))
        order = np.argsort(t, kind="stable")
        findings.append(
            Finding(
                "out_of_order",
                f"stamps went backwards {backwards} times; samples sorted by time",
                t_ns=int(t[1:][np.diff(t) < 0][0]),
                count=backwards,
            )
        )
        t, p, q, valid = t[order], p[order], q[order], valid[order]

    # Among equal stamps keep the last sample (the latest word of the tracker on that instant).
    last_of_stamp = np.ones(t.size, dtype=np.bool_)
    last_of_stamp[:-1] = t[1:] != t[:-1]
    if not last_of_stamp.all():
        dropped = ~last_of_stamp
        findings.append(
            _marked(
                "duplicate_stamp", "samples share a stamp with a later one; the last was kept", t, dropped
            )
        )
        t, p, q, valid = t[last_of_stamp], p[last_of_stamp], q[last_of_stamp], valid[last_of_stamp]

    if not valid.any():
        why = ", ".join(f"{f.count} {f.code.replace('_', ' ')}" for f in findings if f.count) or "none valid"
        listing = (
            "; the file's streams: " + ", ".join(f"{s.name} ({s.type}, {s.samples} samples)" for s in streams)
            if streams
            else ""
        )
        positions_usable = orientation and bool(np.any(stream.valid & np.isfinite(stream.p).all(axis=1)))
        raise InputError(
            f"stream {src.name} has no valid sample ({t.size} samples: {why})"
            + (
                ": every orientation is (0, 0, 0, 0), the tracker sends positions only"
                if no_orientation
                else ""
            )
            + listing,
            path=src.path,
            hint="read the positions alone with --orientation off"
            if positions_usable
            else "check the selection, or the tracker's export",
        )

    qv = q[valid]
    flipped = np.einsum("ij,ij->i", qv[:-1], qv[1:]) < 0.0
    if flipped.any():
        q[valid], flips = quat.make_continuous(qv)
        findings.append(
            Finding(
                "hemisphere_flip",
                f"quaternion sign flipped {flips} times (q and -q); made continuous",
                t_ns=int(t[valid][1:][flipped][0]),
                count=flips,
            )
        )

    far_m = np.max(np.abs(p), axis=1) * valid
    if float(far_m.max()) > MAX_PLAUSIBLE_M:
        at = int(np.argmax(far_m))
        raise InputError(
            f"positions reach {float(far_m[at]):.4g} m from the origin, implausible for a hand",
            path=src.path,
            where=f"t = {(int(t[at]) - int(t[valid][0])) * 1e-9:.6g} s",
            hint="the file's positions are probably millimetres read as metres; check its units"
            if far_m[at] < 1e3 * MAX_PLAUSIBLE_M
            else "the value is corrupt; check the file there",
        )

    cleaned = PoseStream(t_ns=t, p=p, q=q, valid=valid, source=src)
    return cleaned, tuple(findings)


def _positions_only(q: np.ndarray, usable: np.ndarray, t: np.ndarray, findings: list[Finding]) -> np.ndarray:
    """Identity quaternions for a positions-only run; a finding if samples with a ``usable``
    position had an unusable quaternion."""
    with np.errstate(invalid="ignore"):
        norm = np.linalg.norm(q, axis=1)
    unusable = usable & ~(np.isfinite(norm) & (np.abs(norm - 1.0) <= UNIT_TOLERANCE))
    if unusable.any():
        findings.append(
            _marked(
                "orientation_unused",
                "samples without a usable orientation kept for their positions (orientation off)",
                t,
                unusable,
            )
        )
    return np.tile(np.array([1.0, 0.0, 0.0, 0.0]), (q.shape[0], 1))


def _marked(code: str, message: str, t: np.ndarray, mask: np.ndarray) -> Finding:
    """A finding about the samples in ``mask``: their count and the first one's time."""
    count = int(np.count_nonzero(mask))
    return Finding(code, f"{count} {message}", t_ns=int(t[np.argmax(mask)]), count=count)
