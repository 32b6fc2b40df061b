"""Quaternion helpers: against scipy (which uses x, y, z, w), group axioms, edge cases near 0 and π."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from mirrorkit.core import quat

RNG = np.random.default_rng(7)


def random_unit(n: int) -> np.ndarray:
    return quat.normalize(RNG.normal(size=(n, 4)))


def as_rotation(q: np.ndarray) -> Rotation:
    return Rotation.from_quat(quat.to_xyzw(q))


def test_xyzw_round_trip_and_order() -> None:
    q = random_unit(5)
    assert np.array_equal(quat.from_xyzw(quat.to_xyzw(q)), q)
    assert np.array_equal(quat.to_xyzw([1.0, 2.0, 3.0, 4.0]), [2.0, 3.0, 4.0, 1.0])


def test_multiply_matches_scipy_composition() -> None:
    a, b = random_unit(50), random_unit(50)
    expected = (as_rotation(a) * as_rotation(b)).as_matrix()
    assert np.allclose(as_rotation(quat.multiply(a, b)).as_matrix(), expected, atol=1e-14)


def test_group_axioms() -> None:
    a, b, c = random_unit(20), random_unit(20), random_unit(20)
    left = quat.multiply(quat.multiply(a, b), c)
    right = quat.multiply(a, quat.multiply(b, c))
    assert np.allclose(left, right, atol=1e-15)
    identity = quat.multiply(a, quat.conjugate(a))
    assert np.allclose(identity, [1.0, 0.0, 0.0, 0.0], atol=1e-15)


def test_normalize_and_zero() -> None:
    q = quat.normalize([[2.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0]])
    assert np.array_equal(q[0], [1.0, 0.0, 0.0, 0.0])
    assert np.all(np.isnan(q[1]))


def test_rotation_angle_is_the_full_angle_not_the_half() -> None:
    q = quat.from_rotvec([[0.0, 0.0, 0.3]])
    assert quat.rotation_angle([1.0, 0.0, 0.0, 0.0], q)[0] == pytest.approx(0.3, abs=1e-15)
    assert quat.rotation_angle(q, -q)[0] == 0.0  # q and −q are one rotation
    a, b = random_unit(30), random_unit(30)
    expected = (as_rotation(a).inv() * as_rotation(b)).magnitude()
    assert np.allclose(quat.rotation_angle(a, b), expected, atol=1e-12)


def test_make_continuous_flips_and_counts() -> None:
    q = quat.from_rotvec(np.linspace([0.0, 0.0, 0.0], [0.0, 0.0, 1.0], 6))
    signs = np.array([1, -1, -1, 1, -1, 1])[:, None]
    fixed, flips = quat.make_continuous(q * signs)
    assert np.array_equal(fixed, q)
    assert flips == 4
    again, _ = quat.make_continuous(q * signs, reference=-q[0])
    assert np.array_equal(again, -q)


def test_canonical_picks_a_sign_from_the_rotation_only() -> None:
    q = random_unit(100)
    c = quat.canonical(q)
    assert np.all(c[:, 0] > 0.0)
    assert np.array_equal(quat.canonical(-q), c)
    # At w = 0 the first non-zero vector component decides.
    assert np.array_equal(quat.canonical([0.0, 0.0, -1.0, 2.0]), [0.0, 0.0, 1.0, -2.0])
    assert np.array_equal(quat.canonical([-0.0, 0.0, 0.0, 1.0]), [-0.0, 0.0, 0.0, 1.0])


@pytest.mark.parametrize("scale", [0.0, 1e-12, 1e-6, 1e-3, 0.5, 2.0, 3.1, np.pi - 1e-9])
def test_exp_log_against_scipy(scale: float) -> None:
    axis = RNG.normal(size=(40, 3))
    r = axis / np.linalg.norm(axis, axis=1, keepdims=True) * scale
    q = quat.from_rotvec(r)
    assert np.allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-15)
    ref = quat.from_xyzw(Rotation.from_rotvec(r).as_quat(canonical=False))
    assert np.allclose(q, ref, atol=2e-16)
    assert np.allclose(quat.to_rotvec(q), r, atol=1e-12)
    assert np.allclose(quat.to_rotvec(-q), r, atol=1e-12)  # the shorter way, whatever the sign


def test_log_at_pi_follows_canonical() -> None:
    assert np.allclose(quat.to_rotvec([0.0, 0.0, -1.0, 0.0]), [0.0, np.pi, 0.0])
    assert np.array_equal(quat.to_rotvec([0.0, 0.0, -1.0, 0.0]), quat.to_rotvec([0.0, 0.0, 1.0, 0.0]))


def test_rotate_matches_scipy() -> None:
    q, v = random_unit(20), RNG.normal(size=(20, 3))
    assert np.allclose(quat.rotate(q, v), as_rotation(q).apply(v), atol=1e-14)
