"""Unit-quaternion helpers, scalar first ``(w, x, y, z)``, vectorised over leading axes.

Pure math: no I/O. scipy and ROS use ``(x, y, z, w)``; convert with :func:`to_xyzw` and
:func:`from_xyzw` at the edges only.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]


def from_xyzw(q_xyzw: npt.ArrayLike) -> FloatArray:
    """Reorder (..., 4) quaternions from (x, y, z, w) to (w, x, y, z)."""
    a = np.asarray(q_xyzw, dtype=np.float64)
    return np.ascontiguousarray(a[..., [3, 0, 1, 2]])


def to_xyzw(q_wxyz: npt.ArrayLike) -> FloatArray:
    """Reorder (..., 4) quaternions from (w, x, y, z) to (x, y, z, w)."""
    a = np.asarray(q_wxyz, dtype=np.float64)
    return np.ascontiguousarray(a[..., [1, 2, 3, 0]])


def multiply(a: npt.ArrayLike, b: npt.ArrayLike) -> FloatArray:
    """Hamilton product a ⊗ b of (..., 4) quaternions (w, x, y, z)."""
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    aw, ax, ay, az = np.moveaxis(a, -1, 0)
    bw, bx, by, bz = np.moveaxis(b, -1, 0)
    return np.stack(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ],
        axis=-1,
    )


def conjugate(q: npt.ArrayLike) -> FloatArray:
    """Conjugate (the inverse, for unit quaternions) of (..., 4) quaternions (w, x, y, z)."""
    out = np.array(q, dtype=np.float64)
    out[..., 1:] *= -1.0
    return out


def normalize(q: npt.ArrayLike) -> FloatArray:
    """Scale (..., 4) quaternions to unit norm. Zero quaternions give NaN (callers check first)."""
    a = np.asarray(q, dtype=np.float64)
    with np.errstate(invalid="ignore", divide="ignore"):
        return a / np.linalg.norm(a, axis=-1, keepdims=True)


def rotation_angle(a: npt.ArrayLike, b: npt.ArrayLike) -> FloatArray:
    """Rotation angle between unit quaternions a and b [rad], in [0, π].

    This is the angle of the relative rotation, ``2·arccos(|a·b|)`` — twice the paper's Θ
    (docs/algorithm.md §1). Computed with ``atan2`` for accuracy near 0 and π.
    """
    rel = multiply(conjugate(a), b)
    vec = np.linalg.norm(rel[..., 1:], axis=-1)
    return 2.0 * np.arctan2(vec, np.abs(rel[..., 0]))


def make_continuous(q: npt.ArrayLike, reference: npt.ArrayLike | None = None) -> tuple[FloatArray, int]:
    """Flip signs so consecutive quaternions lie in the same hemisphere (q and −q are one rotation).

    Args:
        q: Shape (N, 4), unit quaternions (w, x, y, z).
        reference: Optional quaternion the first sample should agree with (for chunked use).

    Returns:
        The continuous sequence and the number of samples whose sign was flipped.
    """
    a = np.array(q, dtype=np.float64).reshape(-1, 4)
    if a.shape[0] == 0:
        return a, 0
    neg = np.empty(a.shape[0], dtype=np.bool_)
    first = a[:1] if reference is None else np.asarray(reference, dtype=np.float64).reshape(1, 4)
    np.less(np.einsum("ij,ij->i", first, a[:1]), 0.0, out=neg[:1])
    np.less(np.einsum("ij,ij->i", a[:-1], a[1:]), 0.0, out=neg[1:])
    # A flip between k-1 and k propagates to every later sample: parity of the cumulative count.
    flip = np.cumsum(neg) % 2 == 1
    np.negative(a, out=a, where=flip[:, None])
    return a, int(np.count_nonzero(neg))


def canonical(q: npt.ArrayLike) -> FloatArray:
    """The one of ±q with w > 0 (w = 0: the first non-zero vector component > 0), for (..., 4) (w, x, y, z).

    q and −q are one rotation; this picks a representative that depends only on the rotation, so
    that code built on it is bit-for-bit invariant to the sign of its input (negation is exact).
    """
    a = np.array(q, dtype=np.float64)
    key = a[..., 0].copy()
    for i in (1, 2, 3):
        key = np.where(key == 0.0, a[..., i], key)
    a[key < 0.0] *= -1.0
    return a


def from_rotvec(r: npt.ArrayLike) -> FloatArray:
    """Unit quaternions (..., 4) (w, x, y, z) of rotation vectors (..., 3) [rad] (the exponential map).

    ``exp(r) = (cos(|r|/2), sin(|r|/2)·r/|r|)``; near zero the series of sin(x)/x keeps full accuracy.
    """
    r = np.asarray(r, dtype=np.float64)
    half = 0.5 * np.linalg.norm(r, axis=-1)
    small = half < 1e-4
    safe = np.where(small, 1.0, half)
    # sin(x)/x = 1 − x²/6 + x⁴/120 − …; the x⁶ term is below 1e-26 for x < 1e-4.
    sinc = np.where(small, 1.0 - half**2 / 6.0 + half**4 / 120.0, np.sin(safe) / safe)
    return np.concatenate([np.cos(half)[..., None], (0.5 * sinc)[..., None] * r], axis=-1)


def to_rotvec(q: npt.ArrayLike) -> FloatArray:
    """Rotation vectors (..., 3) [rad] of unit quaternions (..., 4) (w, x, y, z) (the logarithm map).

    Takes the shorter way (the result has norm in [0, π]): q and −q give the same vector, except at
    exactly π where the sign follows :func:`canonical`. This is the full rotation angle times the
    axis — twice the paper's Θ (docs/algorithm.md §1).
    """
    c = canonical(q)
    s = np.linalg.norm(c[..., 1:], axis=-1)
    w = c[..., 0]
    small = s < 1e-8
    safe_s = np.where(small, 1.0, s)
    safe_w = np.where(small, w, 1.0)
    # angle/s = 2·atan2(s, w)/s → 2/w·(1 − s²/(3w²)) as s → 0 (w ≈ 1 there).
    factor = np.where(small, 2.0 / safe_w * (1.0 - s**2 / (3.0 * safe_w**2)), 2.0 * np.arctan2(s, w) / safe_s)
    return factor[..., None] * c[..., 1:]


def rotate(q: npt.ArrayLike, v: npt.ArrayLike) -> FloatArray:
    """Rotate vectors (..., 3) by unit quaternions (..., 4) (w, x, y, z): ``q ⊗ (0, v) ⊗ q*``."""
    v = np.asarray(v, dtype=np.float64)
    pure = np.concatenate([np.zeros((*v.shape[:-1], 1)), v], axis=-1)
    return multiply(multiply(q, pure), conjugate(q))[..., 1:]
