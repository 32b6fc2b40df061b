"""Rigid-body pose from three or more tracked markers (Kabsch / orthogonal Procrustes) with numpy.

The body frame is fixed by the markers themselves:

- the *reference shape* is the Procrustes mean of the marker constellation over every frame that
  shows all markers (each such frame is rotated and shifted onto the current mean, the aligned
  frames are averaged, three rounds), so a moving body does not blur it as a plain mean of world
  positions would;
- its origin is the centroid of the markers, its axes are parallel to the world axes at the first
  frame that shows every marker (to within the fit residual), so the hand starts near the identity
  orientation.

Each frame is then fitted on its own with the markers it shows: at least ``min_markers`` (three by
default) that are not collinear in the reference shape, else the frame is invalid. Missing markers
are NaN in the input.

Quaternions are unit and scalar first ``(w, x, y, z)``; positions in the unit of the input (the
VICON reader passes metres).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from mirrorkit.core.errors import InputError
from mirrorkit.core.stream import BoolArray, Finding, FloatArray, IntArray

#: Ratio of the second to the first singular value of a centred marker set below which the set is
#: taken as collinear (0.1 mm off the line on a 10 cm body).
COLLINEAR_TOL = 1e-3

_PROCRUSTES_ROUNDS = 3
#: At most this many complete frames (evenly spaced) enter the reference shape.
_REFERENCE_FRAMES = 2000


class RigidFitError(InputError):
    """The markers cannot define a rigid body (too few, never all visible, collinear).

    Attributes:
        markers: The marker names (or indices) concerned, for the message and for callers.
    """

    def __init__(self, what: str, *, markers: Sequence[str] = (), hint: str | None = None) -> None:
        self.markers = tuple(markers)
        super().__init__(what, hint=hint)


@dataclass(frozen=True)
class RigidBodyFit:
    """Per-frame pose of the body frame in the world frame.

    Attributes:
        p: Body origin (marker centroid of the reference shape) in the world, shape (N, 3).
        q: Body orientation as unit quaternions (w, x, y, z), shape (N, 4); identity where invalid.
        valid: Shape (N,) bool; False where fewer than ``min_markers`` usable markers were visible.
        rms: Per-frame RMS distance between the fitted and the observed markers, shape (N,);
            NaN where invalid. Large values mean the markers did not move rigidly.
        n_markers: Markers used per frame, shape (N,) int64.
        reference: Marker positions in the body frame, shape (M, 3).
    """

    p: FloatArray
    q: FloatArray
    valid: BoolArray
    rms: FloatArray
    n_markers: IntArray
    reference: FloatArray


def matrix_to_quat(rot: npt.ArrayLike) -> FloatArray:
    """Rotation matrices to unit quaternions (w, x, y, z) with w >= 0: the compiled kernel's
    Shepperd's method (:func:`mirrorkit.kernels.kinematics.matrix_to_quat`), one matrix at a time.

    Args:
        rot: Shape (..., 3, 3), proper rotations.

    Returns:
        Shape (..., 4).
    """
    # numba (~0.2 s), loaded on first use: a log without markers (info, upsample) does without it
    from mirrorkit.kernels import kinematics as _kinematics_kernel

    r = np.ascontiguousarray(rot, dtype=np.float64)
    flat = r.reshape(-1, 3, 3)
    out = np.empty((flat.shape[0], 4))
    _kinematics_kernel.matrices_to_quats(flat, out)
    return out.reshape(*r.shape[:-2], 4)


def kabsch(
    reference: npt.ArrayLike, observed: npt.ArrayLike, weights: npt.ArrayLike
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Weighted least-squares rotation and translation with ``observed ≈ R @ reference + t``.

    Kabsch (1976): with centred point sets, ``H = Σ w (r - r̄)(x - x̄)ᵀ = U S Vᵀ`` gives
    ``R = V diag(1, 1, det(V Uᵀ)) Uᵀ``; the sign term keeps R proper (no reflection).

    Args:
        reference: Body-frame points, shape (M, 3) or (N, M, 3).
        observed: World points, shape (N, M, 3); entries with zero weight may hold anything finite.
        weights: Shape (N, M), >= 0, at least one positive per frame.

    Returns:
        ``(R, t, s)``: rotations (N, 3, 3), translations (N, 3), singular values of H (N, 3),
        descending (``s[:, 1] ≈ 0`` means the weighted points are collinear).
    """
    x = np.asarray(observed, dtype=np.float64)
    w = np.asarray(weights, dtype=np.float64)
    r = np.broadcast_to(np.asarray(reference, dtype=np.float64), x.shape)
    sw = w.sum(axis=1)
    rbar = np.einsum("nm,nmk->nk", w, r) / sw[:, None]
    xbar = np.einsum("nm,nmk->nk", w, x) / sw[:, None]
    h = np.einsum("nm,nmi,nmj->nij", w, r - rbar[:, None, :], x - xbar[:, None, :])
    u, s, vt = np.linalg.svd(h)
    v = np.swapaxes(vt, -1, -2)
    d = np.sign(np.linalg.det(v @ np.swapaxes(u, -1, -2)))
    d = np.where(d == 0.0, 1.0, d)
    v[..., :, 2] *= d[:, None]
    rot = v @ np.swapaxes(u, -1, -2)
    t = xbar - np.einsum("nij,nj->ni", rot, rbar)
    return rot, t, s


#: A coordinate beyond this is no marker seen [m]: it would overflow the sums of the fit (LAPACK's
#: SVD loops without end on what results).
MAX_COORDINATE_M = 1e6


def visible_markers(points: FloatArray) -> BoolArray:
    """Which markers are seen: all three coordinates finite and within :data:`MAX_COORDINATE_M`.
    Shape (N, M, 3) -> (N, M)."""
    with np.errstate(invalid="ignore"):
        return np.logical_and.reduce(np.abs(points) <= MAX_COORDINATE_M, axis=2)


def _is_collinear(points: FloatArray) -> bool:
    centred = points - points.mean(axis=0)
    s = np.linalg.svd(centred, compute_uv=False)
    return bool(s[0] == 0.0 or s[1] <= COLLINEAR_TOL * s[0])


def reference_shape(points: npt.ArrayLike, names: Sequence[str] | None = None) -> FloatArray:
    """The body-frame marker constellation (see the module docstring).

    Args:
        points: Marker positions, shape (N, M, 3), NaN where a marker is not visible.
        names: Marker names for messages; defaults to their indices.

    Returns:
        Shape (M, 3): marker positions in the body frame, centroid at the origin.

    Raises:
        RigidFitError: fewer than three markers, no frame showing all of them, or collinear markers.
    """
    x = np.asarray(points, dtype=np.float64)
    m = x.shape[1]
    labels = list(names) if names is not None else [str(i) for i in range(m)]
    if m < 3:
        raise RigidFitError(
            f"a rigid body needs three or more markers, got {m}", markers=labels, hint="name three or more"
        )
    visible = visible_markers(x)
    complete = visible.all(axis=1)
    if not complete.any():
        never = [labels[j] for j in range(m) if not visible[:, j].any()]
        detail = f"; never visible: {', '.join(never)}" if never else ""
        raise RigidFitError(
            f"no frame shows all of the markers {', '.join(labels)}{detail}",
            markers=labels,
            hint="choose markers that are visible together at least once",
        )
    index = np.flatnonzero(complete)
    if len(index) > _REFERENCE_FRAMES:
        index = index[np.linspace(0, len(index) - 1, _REFERENCE_FRAMES).round().astype(np.int64)]
    frames = x[index]
    ref = frames[0] - frames[0].mean(axis=0)
    ones = np.ones(frames.shape[:2])
    for _ in range(_PROCRUSTES_ROUNDS):
        rot, t, _ = kabsch(ref, frames, ones)
        # Each frame brought back into the body frame: R^T (x - t).
        aligned = np.einsum("nji,nmj->nmi", rot, frames - t[:, None, :])
        ref = aligned.mean(axis=0)
        ref -= ref.mean(axis=0)
    # Re-express so that the axes are parallel to the world axes at the first complete frame.
    rot0, _, _ = kabsch(ref, frames[:1], ones[:1])
    ref = ref @ rot0[0].T
    if _is_collinear(ref):
        raise RigidFitError(
            f"the markers {', '.join(labels)} are collinear (or coincide), so they fix no orientation",
            markers=labels,
            hint="choose three or more markers that span a triangle",
        )
    return np.ascontiguousarray(ref)


def fit_rigid_body(
    points: npt.ArrayLike,
    *,
    names: Sequence[str] | None = None,
    min_markers: int = 3,
    reference: npt.ArrayLike | None = None,
) -> RigidBodyFit:
    """Fit the body pose in every frame.

    Args:
        points: Marker positions, shape (N, M, 3), NaN (or inf) where a marker is not visible.
        names: Marker names for messages.
        min_markers: Fewest visible markers for a frame to be fitted (>= 3).
        reference: Body-frame marker positions, shape (M, 3); default :func:`reference_shape`.

    Returns:
        The per-frame fit; frames with fewer than ``min_markers`` visible markers, or whose visible
        markers are collinear in the reference shape, are invalid.

    Raises:
        RigidFitError: see :func:`reference_shape`.
    """
    x = np.asarray(points, dtype=np.float64)
    if x.ndim != 3 or x.shape[2] != 3:
        raise ValueError(f"points must have shape (N, M, 3), got {x.shape}")
    if min_markers < 3:
        raise ValueError(f"min_markers must be >= 3, got {min_markers}")
    ref = reference_shape(x, names) if reference is None else np.asarray(reference, dtype=np.float64)
    n = x.shape[0]
    visible = visible_markers(x)
    count = visible.sum(axis=1).astype(np.int64)
    ok = count >= min_markers
    if ok.any():
        # Collinearity of the visible subset depends only on which markers are visible: test each
        # visibility pattern once.
        seen = visible[ok]
        if seen.shape[1] < 63:
            codes = seen.astype(np.int64) @ (np.int64(1) << np.arange(seen.shape[1], dtype=np.int64))
            _, first, inverse = np.unique(codes, return_index=True, return_inverse=True)
        else:
            _, first, inverse = np.unique(seen, axis=0, return_index=True, return_inverse=True)
        pattern_ok = np.array([not _is_collinear(ref[pat]) for pat in seen[first]], dtype=np.bool_)
        ok[ok] = pattern_ok[inverse.reshape(-1)]
    p = np.zeros((n, 3))
    q = np.zeros((n, 4))
    q[:, 0] = 1.0
    rms = np.full(n, np.nan)
    idx = np.flatnonzero(ok)
    if len(idx):
        w = visible[idx].astype(np.float64)
        obs = np.where(visible[idx][:, :, None], x[idx], 0.0)
        rot, t, _ = kabsch(ref, obs, w)
        err = np.einsum("nij,mj->nmi", rot, ref) + t[:, None, :] - obs
        rms[idx] = np.sqrt(np.einsum("nm,nmk,nmk->n", w, err, err) / w.sum(axis=1))
        p[idx] = t
        q[idx] = matrix_to_quat(rot)
    return RigidBodyFit(p=p, q=q, valid=ok, rms=rms, n_markers=np.where(ok, count, 0), reference=ref)


#: A rigid-body fit whose 95th-percentile RMS residual exceeds this is reported [m].
RESIDUAL_WARN_M = 0.003


def fit_findings(fit: RigidBodyFit, names: Sequence[str]) -> list[Finding]:
    """What a reader reports about a fit to the markers ``names``: frames fitted with fewer than
    all of them (``marker_subset``), and markers that do not move rigidly (``rigid_fit_residual``,
    95th-percentile RMS residual above :data:`RESIDUAL_WARN_M`)."""
    out = []
    n_all = len(names)
    partial = fit.valid & (fit.n_markers < n_all)
    if partial.any():
        k = int(partial.sum())
        out.append(
            Finding(
                "marker_subset",
                f"the rigid body was fitted with fewer than all {n_all} markers in {k} frame"
                + ("" if k == 1 else "s"),
                count=k,
            )
        )
    if fit.valid.any():
        rms = fit.rms[fit.valid]
        p95 = float(np.percentile(rms, 95))
        if p95 > RESIDUAL_WARN_M:
            out.append(
                Finding(
                    "rigid_fit_residual",
                    f"the markers {', '.join(names)} do not move rigidly: RMS fit residual "
                    f"{1e3 * p95:.1f} mm (95th percentile), {1e3 * float(rms.max()):.1f} mm at most",
                    details={"rms_p95_m": p95, "rms_max_m": float(rms.max())},
                )
            )
    return out
