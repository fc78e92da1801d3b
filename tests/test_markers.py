"""Tests of head pose from 3-D markers and the marker CSV format."""
from __future__ import annotations

import warnings

import numpy as np
import pytest
from scipy.spatial.transform import Rotation, Slerp

from bayeshead import InputError
from bayeshead.features.markers import (
    MarkerWarning,
    head_pose_from_markers,
    kabsch_rotations,
    read_marker_csv,
    write_marker_csv,
)
from bayeshead.geometry.rotations import euler_to_rotation

N_MARKERS = 12
SIZE_MM = 100.0


@pytest.fixture
def rng():
    return np.random.default_rng(31415)


def template(rng, n=N_MARKERS, size=SIZE_MM):
    """A rigid marker set in a size-mm box, nose (index 0) at the origin."""
    t = rng.uniform(-size / 2, size / 2, (n, 3))
    t[0] = 0.0
    return t


def move(tmpl, rot: Rotation, rng=None, translation_mm=30.0):
    """Markers (T, n, 3) = R_t @ template + translation_t."""
    m = np.einsum("tij,nj->tni", rot.as_matrix(), tmpl)
    if rng is not None:
        m = m + rng.normal(0, translation_mm, (len(rot), 1, 3))
    return m


def geodesic_deg(angles, truth: Rotation) -> np.ndarray:
    """Angle (degrees) of the rotation between estimated Euler angles and the truth."""
    return np.degrees((euler_to_rotation(angles) * truth.inv()).magnitude())


def test_random_rotations_are_recovered_exactly(rng):
    tmpl = template(rng)
    truth = Rotation.random(200, rng=rng)
    pose = head_pose_from_markers(move(tmpl, truth, rng), reference=tmpl)
    err = geodesic_deg(pose.angles, truth)
    print(f"noise-free max geodesic error {err.max():.2e} deg")
    assert err.max() < 1e-10
    assert not pose.interpolated.any() and np.all(pose.n_markers_used == N_MARKERS)
    # quaternions are the same rotations, sign-continuous
    q = Rotation.from_quat(pose.quaternions, scalar_first=True)
    assert np.degrees((q * truth.inv()).magnitude()).max() < 1e-10
    assert np.all(np.sum(pose.quaternions[1:] * pose.quaternions[:-1], axis=1) >= 0)


def test_angles_follow_the_package_convention(rng):
    tmpl = template(rng)
    angles = rng.uniform(-40, 40, (50, 3))
    pose = head_pose_from_markers(move(tmpl, euler_to_rotation(angles), rng), reference=tmpl)
    np.testing.assert_allclose(pose.angles, angles, atol=1e-9)


def test_default_reference_is_frame_zero(rng):
    tmpl = template(rng)
    truth = Rotation.random(30, rng=rng)
    pose = head_pose_from_markers(move(tmpl, truth, rng))
    # angles are relative to frame 0's pose
    assert geodesic_deg(pose.angles, truth * truth[0].inv()).max() < 1e-10
    np.testing.assert_allclose(pose.angles[0], 0.0, atol=1e-10)


def test_batched_kabsch_matches_align_vectors(rng):
    tmpl = template(rng)
    truth = Rotation.random(40, rng=rng)
    frames = move(tmpl, truth) + rng.normal(0, 2.0, (40, N_MARKERS, 3))
    weights = (rng.uniform(size=(40, N_MARKERS)) > 0.3).astype(float)
    weights[:, :3] = 1.0
    r, _ = kabsch_rotations(frames, tmpl, weights)
    for t in range(40):
        keep = weights[t] > 0
        ref, _ = Rotation.align_vectors(frames[t, keep], tmpl[keep])
        assert np.degrees((Rotation.from_matrix(r[t]) * ref.inv()).magnitude()) < 1e-8
    assert np.allclose(np.linalg.det(r), 1.0)


@pytest.mark.parametrize("centre", ["nose", "centroid"])
def test_head_pose_matches_align_vectors_per_frame(rng, centre):
    tmpl = template(rng)
    truth = Rotation.random(40, rng=rng)
    m = move(tmpl, truth, rng) + rng.normal(0, 2.0, (40, N_MARKERS, 3))
    m[rng.uniform(size=(40, N_MARKERS)) < 0.3] = np.nan
    m[:5, 0] = np.nan  # no nose: centroid fit
    m[:, 1:4] = move(tmpl[1:4], truth)  # keep >= 3 markers in every frame
    pose = head_pose_from_markers(m, reference=tmpl, centre=centre)
    for t in range(40):
        keep = np.all(np.isfinite(m[t]), axis=1)
        if centre == "nose" and keep[0]:
            a, b = m[t, keep] - m[t, 0], tmpl[keep] - tmpl[0]
        else:
            a, b = m[t, keep] - m[t, keep].mean(0), tmpl[keep] - tmpl[keep].mean(0)
        ref, _ = Rotation.align_vectors(a, b)
        assert geodesic_deg(pose.angles[t], ref)[0] < 1e-8
        assert pose.n_markers_used[t] == keep.sum()


def test_noise_error_matches_first_order_prediction(rng):
    """With sigma = 1 mm per coordinate the error is as linearised Kabsch predicts.

    Frame vectors are a_i = R b_i + e_i - e_0 (marker and nose noise). To first
    order the rotation error (axis-angle, frame coordinates, c_i = R b_i) is
    d = J^-1 sum_i c_i x (e_i - e_0), J = sum_i (|c_i|^2 I - c_i c_i^T), so
    Cov d = sigma^2 (J^-1 + J^-1 [s]x [s]x^T J^-1), s = sum_i c_i; E|d|^2 is its
    trace, rotation invariant (computed in reference coordinates). Over F
    frames the mean of |d|^2 (a Gaussian quadratic form) has standard error
    sqrt(2 tr(Cov^2) / F); the tolerance is 5 SE plus 2 % for the neglected
    second-order terms (relative size ~ sigma / size = 1 %).
    """
    sigma, frames = 1.0, 800
    tmpl = template(rng)
    truth = Rotation.random(frames, rng=rng)
    noisy = move(tmpl, truth, rng) + rng.normal(0, sigma, (frames, N_MARKERS, 3))
    pose = head_pose_from_markers(noisy, reference=tmpl)
    err = np.radians(geodesic_deg(pose.angles, truth))

    b = tmpl[1:]
    j = np.sum(b**2) * np.eye(3) - b.T @ b
    s = b.sum(axis=0)
    sx = np.array([[0, -s[2], s[1]], [s[2], 0, -s[0]], [-s[1], s[0], 0]])
    jinv = np.linalg.inv(j)
    cov = sigma**2 * (jinv + jinv @ sx @ sx.T @ jinv)
    predicted = np.trace(cov)
    se = np.sqrt(2 * np.trace(cov @ cov) / frames)
    measured = np.mean(err**2)
    rough = sigma / (np.sqrt(np.mean(np.sum(b**2, 1))) * np.sqrt(N_MARKERS))  # noise / (size sqrt(n))
    print(
        f"1 mm noise, {N_MARKERS} markers in {SIZE_MM:.0f} mm: RMS error {np.degrees(np.sqrt(measured)):.4f} deg, "
        f"predicted {np.degrees(np.sqrt(predicted)):.4f} deg, rough {np.degrees(rough):.4f} deg, "
        f"max {np.degrees(err.max()):.4f} deg"
    )
    assert abs(measured - predicted) < 5 * se + 0.02 * predicted

    # Centroid-centred fit: Cov d = sigma^2 J^-1 with J about the centroid.
    pose_c = head_pose_from_markers(noisy, reference=tmpl, centre="centroid")
    err_c = np.radians(geodesic_deg(pose_c.angles, truth))
    bc = tmpl - tmpl.mean(axis=0)
    cov_c = sigma**2 * np.linalg.inv(np.sum(bc**2) * np.eye(3) - bc.T @ bc)
    measured_c, predicted_c = np.mean(err_c**2), np.trace(cov_c)
    se_c = np.sqrt(2 * np.trace(cov_c @ cov_c) / frames)
    print(
        f"centroid-centred: RMS error {np.degrees(np.sqrt(measured_c)):.4f} deg, "
        f"predicted {np.degrees(np.sqrt(predicted_c)):.4f} deg, max {np.degrees(err_c.max()):.4f} deg"
    )
    assert abs(measured_c - predicted_c) < 5 * se_c + 0.02 * predicted_c
    assert measured_c < measured


def test_occluded_markers_are_left_out(rng):
    tmpl = template(rng)
    truth = Rotation.random(60, rng=rng)
    m = move(tmpl, truth, rng)
    m[::3, 4:9] = np.nan  # 7 of 12 markers remain
    m[1::3, 2, 1] = np.nan  # one coordinate missing -> the marker is missing
    with warnings.catch_warnings():
        warnings.simplefilter("error", MarkerWarning)
        pose = head_pose_from_markers(m, reference=tmpl)
    assert geodesic_deg(pose.angles, truth).max() < 1e-10
    assert np.all(pose.n_markers_used[::3] == 7) and np.all(pose.n_markers_used[1::3] == 11)


def test_frames_with_too_few_markers_are_slerped_and_flagged(rng):
    tmpl = template(rng)
    # constant angular velocity about a fixed axis: a geodesic, so slerp
    # between measured frames recovers the truth exactly
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    truth = Rotation.from_rotvec(np.outer(np.linspace(0, 1.2, 50), axis))
    m = move(tmpl, truth, rng)
    m[10:14, 2:] = np.nan  # nose + 1 marker left
    m[:3, 1:] = np.nan  # leading frames: hold the first measured pose
    m[-2:, 2:] = np.nan
    with pytest.warns(MarkerWarning, match="9 of 50 frame"):
        pose = head_pose_from_markers(m, reference=tmpl)
    expect = np.zeros(50, dtype=bool)
    expect[10:14] = expect[:3] = expect[-2:] = True
    np.testing.assert_array_equal(pose.interpolated, expect)
    assert pose.n_interpolated == 9 and pose.n_markers_used[11] == 2
    assert geodesic_deg(pose.angles[9:15], truth[9:15]).max() < 1e-9
    held_start = Rotation.concatenate([truth[3]] * 3)
    assert geodesic_deg(pose.angles[:3], held_start).max() < 1e-9
    assert geodesic_deg(pose.angles[-2:], Rotation.concatenate([truth[47]] * 2)).max() < 1e-9


def test_interpolation_matches_scipy_slerp(rng):
    tmpl = template(rng)
    truth = Rotation.random(8, rng=rng)
    m = move(tmpl, truth)
    m[3:6, 1:] = np.nan
    with pytest.warns(MarkerWarning):
        pose = head_pose_from_markers(m, reference=tmpl)
    ref = Slerp([2.0, 6.0], Rotation.concatenate([truth[2], truth[6]]))([3.0, 4.0, 5.0])
    assert geodesic_deg(pose.angles[3:6], ref).max() < 1e-9


def test_missing_nose_uses_the_centroid(rng):
    tmpl = template(rng)
    truth = Rotation.random(20, rng=rng)
    m = move(tmpl, truth, rng)
    m[5:9, 0] = np.nan
    pose = head_pose_from_markers(m, reference=tmpl)
    assert geodesic_deg(pose.angles, truth).max() < 1e-10
    np.testing.assert_array_equal(np.flatnonzero(pose.nose_missing), [5, 6, 7, 8])
    assert not pose.interpolated.any() and np.all(pose.n_markers_used[5:9] == N_MARKERS - 1)


def test_collinear_markers_get_no_pose(rng):
    tmpl = template(rng)
    truth = Rotation.random(6, rng=rng)
    m = move(tmpl, truth)
    line = np.outer([1.0, 2.0, -1.5], [10.0, 5.0, 2.0])  # 3 points on a line through the nose
    tmpl2 = np.vstack([tmpl, line])
    m2 = move(tmpl2, truth)
    m2[2, 1:N_MARKERS] = np.nan  # frame 2: only the nose and the collinear points
    with pytest.warns(MarkerWarning, match="1 of 6"):
        pose = head_pose_from_markers(m2, reference=tmpl2)
    assert pose.interpolated[2] and pose.n_markers_used[2] == 4
    assert m.shape[1] == N_MARKERS


@pytest.mark.parametrize("yaw", [89.0, 89.999, 90.0, -90.0, -89.9999])
def test_near_gimbal_lock(rng, yaw):
    tmpl = template(rng)
    angles = np.column_stack([rng.uniform(-20, 20, 10), np.full(10, yaw), rng.uniform(-20, 20, 10)])
    truth = euler_to_rotation(angles)
    pose = head_pose_from_markers(move(tmpl, truth, rng), reference=tmpl)
    assert geodesic_deg(pose.angles, truth).max() < 1e-8
    np.testing.assert_allclose(pose.angles[:, 1], yaw, atol=1e-6)


def test_bad_inputs(rng):
    tmpl = template(rng)
    m = move(tmpl, Rotation.random(5, rng=rng))
    with pytest.raises(InputError, match="markers"):
        head_pose_from_markers(m[0])
    with pytest.raises(InputError, match="min_markers"):
        head_pose_from_markers(m, min_markers=2)
    with pytest.raises(InputError, match="centre"):
        head_pose_from_markers(m, centre="middle")
    with pytest.raises(InputError, match="nose_index"):
        head_pose_from_markers(m, nose_index=N_MARKERS)
    with pytest.raises(InputError, match="reference: expected shape"):
        head_pose_from_markers(m, reference=tmpl[:5])
    bad_ref = tmpl.copy()
    bad_ref[0] = np.nan
    with pytest.raises(InputError, match="nose"):
        head_pose_from_markers(m, reference=bad_ref)
    empty = m.copy()
    empty[:, 2:] = np.nan
    with pytest.raises(InputError, match="no frame"):
        head_pose_from_markers(empty, reference=tmpl)


# ----------------------------------------------------------------------------
# CSV
# ----------------------------------------------------------------------------
def test_csv_round_trip(rng, tmp_path):
    tmpl = template(rng, n=5)
    m = move(tmpl, Rotation.random(30, rng=rng), rng) + rng.normal(0, 1e-3, (30, 5, 3))
    m[4, 2] = np.nan
    m[7:9, 0] = np.nan
    times = np.arange(30) / 120.0
    names = ["nose", "chin", "l_brow", "r_brow", "forehead"]
    path = tmp_path / "markers.csv"
    write_marker_csv(path, times, m, names)
    got = read_marker_csv(path)
    np.testing.assert_array_equal(got.times, times)
    np.testing.assert_array_equal(got.markers, m)  # exact, NaN in the same places
    assert got.names == tuple(names)
    t, mk, nm = got  # unpacks as (times, markers, names)
    assert nm == tuple(names) and t is got.times
    pose = head_pose_from_markers(mk, reference=tmpl)
    assert pose.nose_missing[7] and not pose.interpolated.any()


def test_csv_hand_written(tmp_path):
    path = tmp_path / "m.csv"
    path.write_text(
        "\ufefftime, a_x,a_y,a_z,b_x,b_y,b_z\n"
        "0.0,1,2,3,4,5,6\n"
        "\n"
        "0.5,1,,3,NaN,5,6\n",
        encoding="utf-8",
    )
    t, m, names = read_marker_csv(path)
    assert names == ("a", "b") and m.shape == (2, 2, 3)
    np.testing.assert_array_equal(m[0], [[1, 2, 3], [4, 5, 6]])
    assert np.all(np.isnan(m[1]))  # any missing coordinate -> whole marker missing


@pytest.mark.parametrize(
    "text, match",
    [
        ("", "empty marker file"),
        ("t,a_x,a_y,a_z\n0,1,2,3\n", "header column 1 must be 'time'"),
        ("time,a_x,a_y\n0,1,2\n", "triples"),
        ("time,a_x,a_z,a_y\n0,1,2,3\n", r"columns 2-4"),
        ("time,a_x,a_y,a_z,a_x,a_y,a_z\n0,1,2,3,4,5,6\n", "appears twice"),
        ("time,a_x,a_y,a_z\n", "no data rows"),
        ("time,a_x,a_y,a_z\n0,1,2,3\n0.1,1,2\n", "row 3: expected 4 cells"),
        ("time,a_x,a_y,a_z\n0,1,2,3\n0.1,1,oops,3\n", r"row 3, column 'a_y'.*'oops'"),
        ("time,a_x,a_y,a_z\n0,1,2,3\n,1,2,3\n", r"row 3, column 'time'"),
        ("time,a_x,a_y,a_z\n0,1,2,3\n0,1,2,3\n", r"row 3, column 'time'.*increase"),
        ("time,a_x,a_y,a_z\n0,inf,2,3\n", r"row 2, column 'a_x'.*finite"),
    ],
)
def test_malformed_csv(tmp_path, text, match):
    path = tmp_path / "bad.csv"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(InputError, match=match) as info:
        read_marker_csv(path)
    assert "bad.csv" in str(info.value)


def test_csv_missing_file_and_bad_writes(tmp_path):
    with pytest.raises(InputError, match="cannot read"):
        read_marker_csv(tmp_path / "nope.csv")
    with pytest.raises(InputError, match="names"):
        write_marker_csv(tmp_path / "x.csv", [0.0], np.zeros((1, 1, 3)), ["a,b"])
    with pytest.raises(InputError, match="times"):
        write_marker_csv(tmp_path / "x.csv", [0.0, 0.0], np.zeros((2, 1, 3)), ["a"])
    assert not (tmp_path / "x.csv").exists()
