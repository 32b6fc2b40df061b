"""Rigid-body fit from markers: Kabsch against known motions, missing markers, degenerate sets."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from mirrorkit.core.errors import InputError
from mirrorkit.prepare.rigid import RigidFitError, fit_rigid_body, kabsch, matrix_to_quat, reference_shape


def _motion(seed: int, n: int, m: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """A random body of m markers (~10 cm) moved by n random poses: (body, R (n,3,3), t (n,3), points)."""
    rng = np.random.default_rng(seed)
    body = rng.uniform(-0.05, 0.05, size=(m, 3))
    rot = Rotation.random(n, random_state=seed).as_matrix()
    t = rng.uniform(-1.0, 1.0, size=(n, 3))
    points = np.einsum("nij,mj->nmi", rot, body) + t[:, None, :]
    return body, rot, t, points


def _expected(body: np.ndarray, rot: np.ndarray, t: np.ndarray, k0: int) -> tuple[np.ndarray, np.ndarray]:
    """Pose of the fit's body frame: origin at the marker centroid, axes = world at frame k0."""
    r_fit = rot @ rot[k0].T
    p_fit = np.einsum("nij,j->ni", rot, body.mean(axis=0)) + t
    return r_fit, p_fit


def _rot(q_wxyz: np.ndarray) -> np.ndarray:
    return Rotation.from_quat(q_wxyz[..., [1, 2, 3, 0]]).as_matrix()


def test_matrix_to_quat_matches_scipy_and_is_canonical() -> None:
    special = Rotation.from_rotvec(
        [[0, 0, 0], [np.pi, 0, 0], [0, np.pi, 0], [0, 0, np.pi], [np.pi / np.sqrt(2), np.pi / np.sqrt(2), 0]]
    )
    rot = Rotation.concatenate([special, Rotation.random(500, random_state=3)])
    q = matrix_to_quat(rot.as_matrix())
    assert np.allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-12)
    assert (q[:, 0] >= 0).all()
    assert np.allclose(_rot(q), rot.as_matrix(), atol=1e-12)


def test_kabsch_exact_without_noise() -> None:
    body, rot, t, points = _motion(1, 50, 4)
    r_est, t_est, s = kabsch(body, points, np.ones((50, 4)))
    assert np.allclose(r_est, rot, atol=1e-12)
    assert np.allclose(t_est, t, atol=1e-12)
    assert (s[:, 1] > 0).all()


def test_reference_shape_is_the_body_up_to_a_rotation() -> None:
    body, _, _, points = _motion(2, 40, 5)
    ref = reference_shape(points)
    assert np.allclose(ref.mean(axis=0), 0.0, atol=1e-15)
    d_ref = np.linalg.norm(ref[:, None] - ref[None], axis=2)
    d_body = np.linalg.norm(body[:, None] - body[None], axis=2)
    assert np.allclose(d_ref, d_body, atol=1e-12)


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**31), m=st.integers(3, 7), drop=st.floats(0.0, 0.4))
def test_fit_recovers_the_motion_with_missing_markers(seed: int, m: int, drop: float) -> None:
    n = 60
    body, rot, t, points = _motion(seed, n, m)
    rng = np.random.default_rng(seed + 1)
    hidden = rng.random((n, m)) < drop
    hidden[0] = False  # one complete frame defines the body frame
    points[hidden] = np.nan
    fit = fit_rigid_body(points)
    visible = (~hidden).sum(axis=1)
    assert (fit.valid <= (visible >= 3)).all()
    assert (fit.n_markers[fit.valid] == visible[fit.valid]).all()
    r_fit, p_fit = _expected(body, rot, t, k0=0)
    assert np.allclose(_rot(fit.q[fit.valid]), r_fit[fit.valid], atol=1e-8)
    assert np.allclose(fit.p[fit.valid], p_fit[fit.valid], atol=1e-9)
    assert np.nanmax(fit.rms) < 1e-9
    assert np.isnan(fit.rms[~fit.valid]).all()
    assert (fit.q[~fit.valid] == [1, 0, 0, 0]).all()


def test_fit_with_noise_stays_close() -> None:
    n, m = 400, 5
    body, rot, t, points = _motion(7, n, m)
    rng = np.random.default_rng(8)
    points += rng.normal(scale=2e-4, size=points.shape)  # 0.2 mm
    points[rng.random((n, m)) < 0.2] = np.nan
    fit = fit_rigid_body(points)
    k0 = int(np.flatnonzero(np.isfinite(points).all(axis=(1, 2)))[0])
    r_fit, p_fit = _expected(body, rot, t, k0)
    full = fit.valid & (fit.n_markers == m)
    angle = Rotation.from_matrix(_rot(fit.q[full]) @ np.swapaxes(r_fit[full], 1, 2)).magnitude()
    assert np.median(angle) < 0.01  # rad
    assert np.median(np.linalg.norm(fit.p[full] - p_fit[full], axis=1)) < 5e-4
    assert 1e-4 < np.median(fit.rms[full]) < 4e-4


def test_frames_with_fewer_than_three_markers_are_invalid() -> None:
    _, _, _, points = _motion(4, 5, 4)
    points[1, :2] = np.nan  # two left
    points[2, 0] = np.nan  # three left
    points[3, :, 0] = np.nan  # a marker with one NaN coordinate is not visible
    fit = fit_rigid_body(points)
    assert fit.valid.tolist() == [True, False, True, False, True]
    assert fit.n_markers.tolist() == [4, 0, 3, 0, 4]


def test_min_markers_raises_the_bar() -> None:
    _, _, _, points = _motion(4, 3, 5)
    points[1, 0] = np.nan
    assert fit_rigid_body(points, min_markers=5).valid.tolist() == [True, False, True]


def test_non_rigid_markers_show_in_the_residual() -> None:
    _, _, _, points = _motion(5, 100, 4)
    points[:, 3] += np.sin(np.arange(100) / 5.0)[:, None] * 0.01  # a marker sliding by 1 cm
    fit = fit_rigid_body(points)
    assert fit.valid.all()
    assert np.max(fit.rms) > 2e-3


def test_collinear_markers_are_refused() -> None:
    n = 10
    line = np.array([[0.0, 0.0, 0.0], [0.05, 0.0, 0.0], [0.12, 0.0, 0.0]])
    points = np.broadcast_to(line, (n, 3, 3)) + np.linspace(0, 1, n)[:, None, None]
    with pytest.raises(RigidFitError, match="collinear") as info:
        fit_rigid_body(points, names=["A", "B", "C"])
    assert isinstance(info.value, InputError)
    assert info.value.markers == ("A", "B", "C")
    assert "triangle" in (info.value.hint or "")


def test_coincident_markers_are_refused() -> None:
    points = np.zeros((4, 3, 3))
    with pytest.raises(RigidFitError, match="collinear"):
        fit_rigid_body(points)


def test_frames_whose_visible_markers_are_collinear_are_invalid() -> None:
    # A, B, C on a line and D off it: a frame that shows only A, B, C fixes no orientation.
    body = np.array([[0.0, 0.0, 0.0], [0.05, 0.0, 0.0], [0.1, 0.0, 0.0], [0.0, 0.08, 0.0]])
    points = np.broadcast_to(body, (3, 4, 3)).copy()
    points[1, 3] = np.nan
    fit = fit_rigid_body(points)
    assert fit.valid.tolist() == [True, False, True]


def test_too_few_markers_and_never_complete() -> None:
    _, _, _, points = _motion(6, 5, 3)
    with pytest.raises(RigidFitError, match="three or more markers, got 2"):
        fit_rigid_body(points[:, :2])
    points[:, 1] = np.nan
    with pytest.raises(RigidFitError, match="never visible: B") as info:
        fit_rigid_body(points, names=["A", "B", "C"])
    assert "visible together" in (info.value.hint or "")


def test_bad_arguments_are_programming_errors() -> None:
    with pytest.raises(ValueError, match=r"\(N, M, 3\)"):
        fit_rigid_body(np.zeros((4, 3)))
    with pytest.raises(ValueError, match="min_markers"):
        fit_rigid_body(np.zeros((4, 3, 3)), min_markers=2)


def test_many_frames_use_a_subsample_for_the_reference() -> None:
    body, rot, t, points = _motion(9, 5000, 3)
    fit = fit_rigid_body(points)
    r_fit, p_fit = _expected(body, rot, t, k0=0)
    assert np.allclose(_rot(fit.q), r_fit, atol=1e-8)
    assert np.allclose(fit.p, p_fit, atol=1e-9)
