"""The package rotation convention: round trips, gimbal lock, sign continuity."""
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from bayeshead.geometry import (
    euler_to_matrix,
    euler_to_quat,
    matrix_to_euler,
    quat_to_euler,
    sign_continuous,
    unwrap_degrees,
)


def _rx(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def _ry(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def _rz(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def test_matrix_is_rx_ry_rz_product():
    p, y, r = 12.0, -33.0, 57.0
    want = _rx(np.radians(p)) @ _ry(np.radians(y)) @ _rz(np.radians(r))
    np.testing.assert_allclose(euler_to_matrix([p, y, r]), want, atol=1e-14)


def test_quaternion_is_scalar_first():
    q = euler_to_quat([0.0, 90.0, 0.0])  # 90 degrees about y
    np.testing.assert_allclose(q, [np.sqrt(0.5), 0, np.sqrt(0.5), 0], atol=1e-14)


angles = st.tuples(
    st.floats(-179.0, 179.0), st.floats(-89.0, 89.0), st.floats(-179.0, 179.0)
)


@settings(max_examples=200, deadline=None)
@given(angles)
def test_round_trip_euler_quat_matrix_euler(a):
    a = np.array(a)
    q = euler_to_quat(a)
    m = Rotation.from_quat(q, scalar_first=True).as_matrix()
    np.testing.assert_allclose(m, euler_to_matrix(a), atol=1e-12)
    back = matrix_to_euler(m)
    np.testing.assert_allclose(back, a, atol=1e-8)
    np.testing.assert_allclose(quat_to_euler(q), a, atol=1e-8)


@pytest.mark.parametrize("yaw", [89.9, 89.999, 90.0, -90.0, -89.99])
def test_near_gimbal_lock_rotation_is_exact(yaw):
    # Pitch and roll are not separately determined at |yaw| = 90, but the
    # recovered angles must represent the same rotation.
    a = np.array([20.0, yaw, -35.0])
    back = quat_to_euler(euler_to_quat(a))
    r1, r2 = Rotation.from_matrix(euler_to_matrix(a)), Rotation.from_matrix(euler_to_matrix(back))
    assert (r1.inv() * r2).magnitude() < 1e-7
    if abs(abs(yaw) - 90) > 0.05:
        np.testing.assert_allclose(back, a, atol=1e-4)


def test_batch_shapes():
    a = np.zeros((4, 5, 3))
    assert euler_to_quat(a).shape == (4, 5, 4)
    assert euler_to_matrix(a).shape == (4, 5, 3, 3)
    assert quat_to_euler(euler_to_quat(a)).shape == (4, 5, 3)


def test_bad_shapes():
    with pytest.raises(ValueError, match="shape"):
        euler_to_quat(np.zeros((3, 2)))
    with pytest.raises(ValueError, match="shape"):
        quat_to_euler(np.zeros(3))


def test_sign_continuous(rng):
    # a smooth track of small steps, then random sign flips
    steps = Rotation.from_rotvec(rng.normal(scale=0.05, size=(50, 3)))
    rot, out = Rotation.identity(), []
    for s in steps:
        rot = rot * s
        out.append(rot.as_quat(scalar_first=True))
    out = np.array(out)
    flipped = out * rng.choice([-1.0, 1.0], size=(50, 1))
    fixed = sign_continuous(flipped)
    assert np.all(np.sum(fixed[1:] * fixed[:-1], axis=1) >= 0)
    np.testing.assert_array_equal(fixed[0], flipped[0])
    # same rotations as before the flips
    np.testing.assert_allclose(np.abs(np.sum(fixed * out, axis=1)), 1.0, atol=1e-12)


def test_unwrap_degrees():
    a = np.array([170.0, 179.0, -179.0, -170.0])
    np.testing.assert_allclose(unwrap_degrees(a), [170, 179, 181, 190])


@settings(max_examples=200, deadline=None)
@given(angles)
def test_closed_forms_match_scipy(a):
    a = np.array(a)
    rot = Rotation.from_euler("XYZ", a, degrees=True)
    q = euler_to_quat(a)
    assert min(np.abs(q - rot.as_quat(scalar_first=True)).max(), np.abs(q + rot.as_quat(scalar_first=True)).max()) < 1e-12
    np.testing.assert_allclose(quat_to_euler(rot.as_quat(scalar_first=True)), rot.as_euler("XYZ", degrees=True), atol=1e-7)


def test_unwrap_matches_numpy(rng):
    a = np.cumsum(rng.normal(scale=60, size=(300, 3)), axis=0)
    wrapped = (a + 180) % 360 - 180
    np.testing.assert_allclose(unwrap_degrees(wrapped), np.unwrap(wrapped, period=360, axis=0), atol=1e-9)
