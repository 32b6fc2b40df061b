"""Repair or mark what a raw stream gets wrong, and say so: nothing is dropped silently.

Each repair yields a :class:`~mirrorkit.core.stream.Finding`:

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
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from mirrorkit.core import quat
from mirrorkit.core.errors import InputError, Place
from mirrorkit.core.stream import (
    Finding,
    FloatArray,
    IntArray,
    PoseStream,
    Source,
    StreamInfo,
    describe_stamp,
    first_out_of_range,
)

#: A quaternion whose norm is off 1 by more than this is not trusted.
UNIT_TOLERANCE = 0.1
#: No tracked hand is this far from the tracker's origin [m].
MAX_PLAUSIBLE_M = 1000.0


def clean(
    stream: PoseStream, streams: Sequence[StreamInfo] = (), *, orientation: bool = True, own: bool = False
) -> tuple[PoseStream, tuple[Finding, ...]]:
    """Return a stream with sorted unique stamps, unit continuous quaternions, and its findings.

    Args:
        stream: The stream as read.
        streams: Every stream of its file, named in the error when no sample is valid.
        orientation: Whether the orientations will be used. Without them (``--orientation off``) a
            sample needs only a finite position; every quaternion becomes the identity.
        own: The caller gives ``stream`` up: its positions and orientations (where writeable) are
            repaired in place instead of in copies (40 MB for 2 hours at 100 Hz), so it must not be
            used afterwards. The same result either way.

    Raises:
        InputError: no samples, no valid sample, or implausible units.
    """
    _check_stamps(stream)
    usable = stream.valid & np.isfinite(stream.p).all(axis=1)  # as read, for the hint of the error

    def mine(a: FloatArray) -> FloatArray:
        return a if own and a.flags.writeable else a.copy()

    s = _Samples(stream.t_ns.copy(), mine(stream.p), mine(stream.q), stream.valid.copy())
    _note_reader_invalid(s)
    if not orientation:
        s.q = _positions_only(s.q, s.valid & np.isfinite(s.p).all(axis=1), s.t, s.findings)
    _mark_non_finite(s)
    no_orientation = _normalise(s)
    _sort_by_time(s)
    _keep_last_of_each_stamp(s)
    if not s.valid.any():
        raise _no_valid_sample(
            stream, streams, s, orientation=orientation, no_orientation=no_orientation, usable=usable
        )
    _make_continuous(s)
    _check_units(s, stream.source)
    return PoseStream(t_ns=s.t, p=s.p, q=s.q, valid=s.valid, source=stream.source), tuple(s.findings)


@dataclass
class _Samples:
    """The arrays being cleaned, step by step, and the findings so far."""

    t: IntArray
    p: FloatArray
    q: FloatArray
    valid: npt.NDArray[np.bool_]
    findings: list[Finding] = field(default_factory=list)

    def keep(self, index: npt.NDArray[np.intp] | npt.NDArray[np.bool_]) -> None:
        """Keep the samples ``index`` selects (an order or a mask)."""
        self.t, self.p, self.q, self.valid = self.t[index], self.p[index], self.q[index], self.valid[index]


def _check_stamps(stream: PoseStream) -> None:
    """Refuse a stream without samples, or with a stamp beyond what mirrorkit reads.

    Raises:
        InputError: naming the stream or the sample.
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


def _note_reader_invalid(s: _Samples) -> None:
    """``invalid_samples``: the samples the reader marked without data."""
    reader_invalid = int(np.count_nonzero(~s.valid))
    if reader_invalid:
        s.findings.append(
            Finding(
                "invalid_samples",
                f"{reader_invalid} samples without data (occlusion or tracking loss)",
                t_ns=int(s.t[np.argmax(~s.valid)]),
                count=reader_invalid,
            )
        )


def _mark_non_finite(s: _Samples) -> None:
    """``non_finite``: samples with NaN or Inf marked invalid (and their values zeroed)."""
    finite = np.isfinite(s.p).all(axis=1) & np.isfinite(s.q).all(axis=1)
    bad = s.valid & ~finite
    if bad.any():
        s.findings.append(_marked("non_finite", "samples with NaN or Inf values marked invalid", s.t, bad))
        s.valid &= finite
    s.p[~finite] = 0.0
    s.q[~finite] = 0.0


def _normalise(s: _Samples) -> bool:
    """Zero and far from unit quaternions marked invalid, the others normalised, the invalid ones
    the identity (``zero_quaternion``, ``non_unit_quaternion``, ``renormalized``).

    Returns:
        Whether every valid sample had a zero quaternion (a positions-only tracker).
    """
    valid, t = s.valid, s.t
    with np.errstate(over="ignore"):  # a component of 1e200 overflows the square: inf, not a warning
        norm = np.linalg.norm(s.q, axis=1)
    zero = valid & (norm < 1e-6)
    no_orientation = bool(zero.any()) and not (valid & ~zero).any()  # positions only, as some odometry
    if zero.any():
        s.findings.append(
            _marked("zero_quaternion", "samples with a zero quaternion marked invalid", t, zero)
        )
        valid &= ~zero
    far = valid & (np.abs(norm - 1.0) > UNIT_TOLERANCE)
    if far.any():
        s.findings.append(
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
        s.findings.append(_marked("renormalized", "quaternions not of unit norm were normalised", t, off))
    np.divide(s.q, norm[:, None], out=s.q, where=valid[:, None])
    s.q[~valid] = (1.0, 0.0, 0.0, 0.0)
    return no_orientation


def _sort_by_time(s: _Samples) -> None:
    """``out_of_order``: stamps going backwards, the samples sorted by time (stable)."""
    step = np.diff(s.t)
    if np.any(step < 0):
        backwards = int(np.count_nonzero(step < 0))
        s.findings.append(
            Finding(
                "out_of_order",
                f"stamps went backwards {backwards} times; samples sorted by time",
                t_ns=int(s.t[1:][step < 0][0]),
                count=backwards,
            )
        )
        s.keep(np.argsort(s.t, kind="stable"))


def _keep_last_of_each_stamp(s: _Samples) -> None:
    """``duplicate_stamp``: among equal stamps the last sample is kept (the tracker's latest word
    on that instant)."""
    last_of_stamp = np.ones(s.t.size, dtype=np.bool_)
    last_of_stamp[:-1] = s.t[1:] != s.t[:-1]
    if not last_of_stamp.all():
        s.findings.append(
            _marked(
                "duplicate_stamp",
                "samples share a stamp with a later one; the last was kept",
                s.t,
                ~last_of_stamp,
            )
        )
        s.keep(last_of_stamp)


def _no_valid_sample(
    stream: PoseStream,
    streams: Sequence[StreamInfo],
    s: _Samples,
    *,
    orientation: bool,
    no_orientation: bool,
    usable: npt.NDArray[np.bool_],
) -> InputError:
    """The error of a stream without a valid sample: why, the file's streams, and what to try
    (``usable``: the samples read valid with a finite position)."""
    src = stream.source
    why = ", ".join(f"{f.count} {f.code.replace('_', ' ')}" for f in s.findings if f.count) or "none valid"
    listing = (
        "; the file's streams: " + ", ".join(f"{x.name} ({x.type}, {x.samples} samples)" for x in streams)
        if streams
        else ""
    )
    positions_usable = orientation and bool(np.any(usable))
    return InputError(
        f"stream {src.name} has no valid sample ({s.t.size} samples: {why})"
        + (": every orientation is (0, 0, 0, 0), the tracker sends positions only" if no_orientation else "")
        + listing,
        path=src.path,
        hint="verify-limits and render read the positions alone with --orientation off"
        if positions_usable
        else "check the selection, or the tracker's export",
    )


def _make_continuous(s: _Samples) -> None:
    """``hemisphere_flip``: q and −q alternating among the valid samples, signs made continuous."""
    qv = s.q[s.valid]
    flipped = np.einsum("ij,ij->i", qv[:-1], qv[1:]) < 0.0
    if flipped.any():
        s.q[s.valid], flips = quat.make_continuous(qv)
        s.findings.append(
            Finding(
                "hemisphere_flip",
                f"quaternion sign flipped {flips} times (q and -q); made continuous",
                t_ns=int(s.t[s.valid][1:][flipped][0]),
                count=flips,
            )
        )


def _check_units(s: _Samples, src: Source) -> None:
    """Refuse positions no tracked hand reaches (millimetres read as metres, or corrupt values).

    Raises:
        InputError: naming the time of the farthest sample and the likely cause.
    """
    far_m = np.max(np.abs(s.p), axis=1) * s.valid
    if float(far_m.max()) > MAX_PLAUSIBLE_M:
        at = int(np.argmax(far_m))
        beyond = int(np.count_nonzero(far_m > MAX_PLAUSIBLE_M))
        typical = float(np.median(far_m[s.valid]))
        if typical <= MAX_PLAUSIBLE_M:  # most samples are where a hand can be: a few are corrupt
            hint = (
                f"{beyond} of {int(np.count_nonzero(s.valid))} valid samples are that far, the others "
                f"typically {typical:.3g} m: those values are corrupt; check the file there"
            )
        elif far_m[at] < 1e3 * MAX_PLAUSIBLE_M:
            hint = "the file's positions are probably millimetres read as metres; check its units"
        else:
            hint = "the values are corrupt; check the file there"
        raise InputError(
            f"positions reach {float(far_m[at]):.4g} m from the origin, implausible for a hand",
            path=src.path,
            where=f"t = {(int(s.t[at]) - int(s.t[s.valid][0])) * 1e-9:.6g} s",
            hint=hint,
        )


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
