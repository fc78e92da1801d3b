"""Quaternion algebra, key-points and SQUAD, cross-checked against scipy and numpy-quaternion."""
import importlib
import warnings

import numpy as np
import pytest
import quaternion as npq  # numpy-quaternion: test-only reference implementation
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation, Slerp

from bayeshead import InputError
from bayeshead.geometry import euler_to_quat, euler_to_rotation, rotation_to_euler, sign_continuous
from bayeshead.synthesis import (
    key_frames,
    quat_angle,
    quat_conjugate,
    quat_exp,
    quat_inverse,
    quat_log,
    quat_multiply,
    quat_normalize,
    quat_power,
    slerp,
    smooth_euler,
    squad,
)

# (the package namespace exports the function squad, which hides the module of the same name)
squad_module = importlib.import_module("bayeshead.synthesis.squad")


def _rot(q):
    return Rotation.from_quat(np.reshape(q, (-1, 4)), scalar_first=True)


def _random_walk(rng, n, scale, batch=1, start=None):
    """Unit quaternions (batch, n, 4): a rotation random walk with N(0, scale^2) rotation-vector steps.

    ``scale`` is one number or one per step (``n - 1``).
    """
    rot = Rotation.random(batch, random_state=rng) if start is None else Rotation.concatenate([start] * batch)
    out = [rot.as_quat(scalar_first=True)]
    for k in range(n - 1):
        rot = rot * Rotation.from_rotvec(rng.normal(scale=np.broadcast_to(scale, (n - 1,))[k], size=(batch, 3)))
        out.append(rot.as_quat(scalar_first=True))
    return sign_continuous(np.stack(out, axis=1), axis=-2)


def _reference_squad(q, kf, n_frames):
    """numpy-quaternion's (time-weighted) squad of one key sequence (n, 4) at frames 0..T-1."""
    r = npq.squad(npq.as_quat_array(q), np.asarray(kf, dtype=float), np.arange(n_frames, dtype=float))
    return npq.as_float_array(r)


def _body_rates(quats):
    """Rotation vectors log(q_t^-1 q_{t+1}) (radians per frame), computed by scipy."""
    r = _rot(quats)
    return (r[:-1].inv() * r[1:]).as_rotvec()


# --- quaternion algebra ----------------------------------------------------------


def test_multiply_is_rotation_composition(rng):
    p, q = Rotation.random(50, random_state=rng), Rotation.random(50, random_state=rng)
    got = quat_multiply(p.as_quat(scalar_first=True), q.as_quat(scalar_first=True))
    np.testing.assert_allclose(_rot(got).as_matrix(), (p * q).as_matrix(), atol=1e-14)


def test_inverse_and_conjugate(rng):
    q = rng.normal(size=(20, 4))  # not unit
    np.testing.assert_allclose(quat_multiply(q, quat_inverse(q)), np.tile([1.0, 0, 0, 0], (20, 1)), atol=1e-14)
    u = quat_normalize(q)
    np.testing.assert_allclose(quat_inverse(u), quat_conjugate(u), atol=1e-15)


def test_log_exp_round_trip(rng):
    q = rng.normal(size=(200, 4)) * rng.uniform(0.1, 10.0, size=(200, 1))
    np.testing.assert_allclose(quat_exp(quat_log(q)), q, rtol=1e-13, atol=1e-13)
    # exp then log recovers a vector of norm < pi (the principal branch)
    v = rng.normal(size=(200, 3))
    v *= (rng.uniform(0.0, 3.1, size=200) / np.linalg.norm(v, axis=1))[:, None]
    pure = np.concatenate([np.zeros((200, 1)), v], axis=1)
    np.testing.assert_allclose(quat_log(quat_exp(pure)), pure, atol=1e-13)


def test_log_is_half_rotation_vector(rng):
    r = Rotation.random(30, random_state=rng)
    q = sign_continuous(r.as_quat(scalar_first=True)[:, None, :], axis=-2)[:, 0]
    q *= np.where(q[:, :1] < 0, -1.0, 1.0)  # w >= 0: principal log is rotvec / 2
    np.testing.assert_allclose(quat_log(q)[:, 1:], r.as_rotvec() / 2, atol=1e-14)


@pytest.mark.parametrize("eps", [0.0, 1e-300, 1e-200, 1e-100, 1e-20, 1e-12, 1e-8])
def test_log_exp_near_identity_without_warnings(eps):
    q = np.array([np.sqrt(1.0 - eps * eps), eps, 0.0, 0.0])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        log = quat_log(q)
        back = quat_exp(log)
        half = slerp(np.array([1.0, 0, 0, 0]), q, 0.5)
    # log(q) = (log|q|, atan2(eps, w), 0, 0) = (~0, eps (1 + O(eps^2)), 0, 0): relative accuracy
    assert abs(log[0]) < 1e-15
    np.testing.assert_allclose(log[1:], [eps, 0.0, 0.0], rtol=1e-15, atol=0)
    np.testing.assert_allclose(back, q, rtol=1e-15, atol=0)
    np.testing.assert_allclose(half[1], eps / 2, rtol=1e-15, atol=0)


def test_log_of_minus_one_is_defined():
    log = quat_log(np.array([-1.0, 0, 0, 0]))
    np.testing.assert_allclose(log, [0.0, np.pi, 0.0, 0.0])
    np.testing.assert_allclose(quat_exp(log), [-1.0, 0, 0, 0], atol=1e-15)


def test_zero_quaternion_is_an_input_error():
    with pytest.raises(InputError, match="non-zero"):
        quat_log(np.zeros(4))
    with pytest.raises(InputError, match="non-zero"):
        quat_inverse(np.zeros((2, 4)))
    with pytest.raises(InputError, match="shape"):
        quat_multiply(np.zeros(3), np.zeros(4))


def test_power_and_slerp_against_scipy(rng):
    keys = _random_walk(rng, 2, 0.8, batch=40)  # dot >= 0: the short arc
    u = rng.uniform(0.0, 1.0, size=40)
    got = slerp(keys[:, 0], keys[:, 1], u)
    for k in range(40):
        want = Slerp([0.0, 1.0], _rot(keys[k]))([u[k]])
        assert (want.inv() * _rot(got[k])).magnitude()[0] < 1e-13
    rel = quat_multiply(quat_conjugate(keys[:, 0]), keys[:, 1])
    np.testing.assert_allclose(got, quat_multiply(keys[:, 0], quat_power(rel, u)), atol=1e-15)
    np.testing.assert_allclose(slerp(keys[:, 0], keys[:, 1], 0.0), keys[:, 0], atol=1e-15)
    np.testing.assert_allclose(slerp(keys[:, 0], keys[:, 1], 1.0), keys[:, 1], atol=1e-14)


def test_quat_angle_against_scipy(rng):
    p, q = Rotation.random(30, random_state=rng), Rotation.random(30, random_state=rng)
    got = quat_angle(p.as_quat(scalar_first=True), -q.as_quat(scalar_first=True))
    np.testing.assert_allclose(got, (p.inv() * q).magnitude(), atol=1e-12)


# --- key-points -------------------------------------------------------------------


@pytest.mark.parametrize(
    "n_frames, step, want",
    [(1, 20, [0]), (2, 20, [0, 1]), (15, 20, [0, 14]), (20, 20, [0, 19]), (21, 20, [0, 20]),
     (22, 20, [0, 20, 21]), (361, 20, list(range(0, 361, 20))), (7, 3, [0, 3, 6])],
)
def test_key_frames(n_frames, step, want):
    np.testing.assert_array_equal(key_frames(n_frames, step=step), want)


@pytest.mark.parametrize("bad", [0, -3, 2.5, True, None])
def test_key_frames_bad_arguments(bad):
    with pytest.raises(InputError):
        key_frames(bad)
    with pytest.raises(InputError):
        key_frames(10, step=bad)


# --- SQUAD against numpy-quaternion ------------------------------------------------


@pytest.mark.parametrize("time_weighted", [True, False])
@pytest.mark.parametrize("n_frames, step", [(361, 20), (121, 20), (41, 4), (2, 20), (21, 20)])
def test_squad_matches_numpy_quaternion_on_uniform_keys(rng, n_frames, step, time_weighted):
    # Equal spacing: the time-weighted control points of numpy-quaternion are
    # Shoemake's (DESIGN.md 5.9). Steps of ~0.3 rad per key keep every
    # control-point pair within 180 degrees, where numpy-quaternion's slerp
    # (which turns to the short arc) and the literal formula coincide.
    kf = key_frames(n_frames, step=step)
    q = _random_walk(rng, kf.size, 0.3, batch=4)
    got = squad(q, kf, n_frames, time_weighted=time_weighted)
    want = np.stack([_reference_squad(k, kf, n_frames) for k in q])
    assert np.max(np.abs(got - want)) < 1e-10


@pytest.mark.parametrize("n_frames", [370, 362, 100])
def test_squad_time_weighted_matches_numpy_quaternion_on_unequal_keys(rng, n_frames):
    # The default key-points have a shorter last interval; plus random spacing. Head motion
    # turns by an amount that grows with time, so the steps here scale with the interval
    # (otherwise a large length ratio pushes the control points more than 180 degrees
    # apart, where numpy-quaternion's short-arc slerp and the literal formula part ways).
    for kf in (key_frames(n_frames), np.unique(np.r_[0, rng.choice(np.arange(1, n_frames - 1), 8), n_frames - 1])):
        q = _random_walk(rng, kf.size, 0.003 * np.diff(kf), batch=3)  # ~20 deg/s per axis
        got = squad(q, kf, n_frames)
        want = np.stack([_reference_squad(k, kf, n_frames) for k in q])
        assert np.max(np.abs(got - want)) < 1e-10


@pytest.mark.parametrize("block", [squad_module._BLOCK, 1, 50])
def test_numpy_path_matches_numpy_quaternion(rng, monkeypatch, block):
    # the numpy fallback (used without numba), also split into many small blocks
    monkeypatch.setattr(squad_module, "_numba_kernel", lambda: None)
    monkeypatch.setattr(squad_module, "_BLOCK", block)
    for kf, n_frames in ((key_frames(373), 373), (np.array([0, 13, 40, 61, 90, 111]), 112)):
        q = _random_walk(rng, kf.size, 0.2, batch=3)
        got = squad(q, kf, n_frames)
        want = np.stack([_reference_squad(k, kf, n_frames) for k in q])
        assert np.max(np.abs(got - want)) < 1e-10


def test_numpy_and_compiled_paths_agree(rng):
    if squad_module._numba_kernel() is None:
        pytest.skip("numba is not installed: only the numpy path exists")
    for kf, n_frames in ((key_frames(733), 733), (np.array([0, 3, 50, 51, 90, 200]), 201)):
        q = _random_walk(rng, kf.size, 0.3, batch=5)
        for tw in (True, False):
            a = squad(q, kf, n_frames, time_weighted=tw)
            b = np.empty_like(a)
            squad_module._squad_numpy(q, kf, tw, b)
            assert np.max(np.abs(a - b)) < 1e-13


@pytest.mark.parametrize("time_weighted", [True, False])
def test_squad_interval_matches_the_whole_curve(rng, time_weighted):
    # one interval at a time from the (up to) four keys around it, as the live stream
    # computes it: the end intervals (no key before / after), unequal spacing, and a
    # trajectory of a single interval
    for kf in (np.array([0, 9]), key_frames(373), np.array([0, 3, 50, 51, 90, 200])):
        n_frames = int(kf[-1]) + 1
        q = sign_continuous(quat_normalize(_random_walk(rng, kf.size, 0.3)[0]), axis=0)
        whole = squad(q, kf, n_frames, time_weighted=time_weighted)
        for i in range(kf.size - 1):
            lo, hi = max(i - 1, 0), min(i + 2, kf.size - 1)
            last = i == kf.size - 2
            got = squad_module.squad_interval(
                q[lo : hi + 1], np.diff(kf[lo : hi + 1]), i - lo, time_weighted=time_weighted, include_end=last
            )
            want = whole[kf[i] : kf[i + 1] + int(last)]
            assert got.shape == want.shape
            assert np.max(np.abs(got - want)) < 1e-12


def test_unweighted_equals_weighted_on_uniform_keys(rng):
    kf = key_frames(241)
    q = _random_walk(rng, kf.size, 0.3, batch=2)
    np.testing.assert_allclose(squad(q, kf, 241, time_weighted=False), squad(q, kf, 241), atol=1e-15)


def test_batch_equals_loop_and_shapes(rng):
    kf = key_frames(130)
    q = _random_walk(rng, kf.size, 0.3, batch=6).reshape(2, 3, kf.size, 4)
    got = squad(q, kf, 130)
    assert got.shape == (2, 3, 130, 4)
    for i in range(2):
        for j in range(3):
            np.testing.assert_array_equal(got[i, j], squad(q[i, j], kf, 130))


def test_sign_flips_and_scale_of_keys_do_not_matter(rng):
    kf = key_frames(101)
    q = _random_walk(rng, kf.size, 0.3)[0]
    flipped = q * rng.choice([-1.0, 1.0], size=(kf.size, 1)) * rng.uniform(0.5, 2.0, size=(kf.size, 1))
    a, b = squad(q, kf, 101), squad(flipped, kf, 101)
    assert np.max(quat_angle(a, b)) < 1e-12


def test_edge_cases_single_and_two_frames(rng):
    q = _random_walk(rng, 2, 0.5)[0]
    np.testing.assert_allclose(squad(q[:1], [0], 1), q[:1])
    np.testing.assert_allclose(squad(q, [0, 1], 2), q, atol=1e-15)
    # T < step: first and last frame are the key-points, the curve is the slerp
    out = squad(q, [0, 9], 10)
    want = slerp(q[0], q[1], np.arange(10) / 9)
    np.testing.assert_allclose(out, want, atol=1e-14)


@pytest.mark.parametrize(
    "keys, kf, n_frames, match",
    [
        (np.ones((3, 4)), [0, 5, 9], 11, "key_frames"),
        (np.ones((3, 4)), [1, 5, 10], 11, "key_frames"),
        (np.ones((3, 4)), [0, 5, 5], 6, "key_frames"),
        (np.ones((3, 4)), [0, 10], 11, "key_frames"),
        (np.ones((3, 4)), [0.0, 5.0, 10.0], 11, "key_frames"),
        (np.ones((3, 3)), [0, 5, 10], 11, "keys"),
        (np.zeros((2, 4)), [0, 10], 11, "keys"),
        (np.ones((2, 4)), [0, 10], 0, "n_frames"),
    ],
)
def test_squad_bad_input(keys, kf, n_frames, match):
    with pytest.raises(InputError, match=match):
        squad(keys, kf, n_frames)


# --- properties -------------------------------------------------------------------


@settings(max_examples=40, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    n_frames=st.integers(1, 400),
    step=st.integers(1, 40),
    scale=st.floats(0.0, 1.2),
    time_weighted=st.booleans(),
)
def test_unit_norm_and_exact_key_points(seed, n_frames, step, scale, time_weighted):
    rng = np.random.default_rng(seed)
    kf = key_frames(n_frames, step=step)
    q = _random_walk(rng, kf.size, scale, batch=2)
    out = squad(q, kf, n_frames, time_weighted=time_weighted)
    np.testing.assert_allclose(np.linalg.norm(out, axis=-1), 1.0, atol=1e-13)
    # the (sign-continuous) keys at the key frames, to rounding of their normalisation
    np.testing.assert_allclose(out[:, kf], q, rtol=0, atol=1e-15)


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n_keys=st.integers(3, 7), uniform=st.booleans())
def test_c1_continuity_at_key_points(seed, n_keys, uniform):
    # One-sided body rates at key frame t: w- = log(q_{t-1}^-1 q_t), w+ = log(q_t^-1 q_{t+1}).
    # Taylor: w+ = Omega(t+) + Omega'(t+)/2 + O(1), w- = Omega(t-) - Omega'(t-)/2 + O(1), in
    # frames (O(1) meaning third order in the per-frame step). For a C1 curve
    # Omega(t+) = Omega(t-), so |w+ - w-| <= (|Omega'(t+)| + |Omega'(t-)|)/2 + h.o.t. Omega' is
    # estimated by the one-sided second differences d+ = w++ - w+, d- = w- - w--. The
    # tolerance |d+| + |d-| is twice that first-order bound (margin for the higher-order
    # terms and for estimating Omega' half a frame away). A velocity jump, as the
    # unweighted formula has on unequal intervals, is O(|w|) >> O(|w| / h): see below.
    rng = np.random.default_rng(seed)
    gaps = np.full(n_keys - 1, 300) if uniform else rng.integers(150, 450, size=n_keys - 1)
    kf = np.r_[0, np.cumsum(gaps)]
    q = _random_walk(rng, n_keys, 0.4)
    w = _body_rates(squad(q, kf, kf[-1] + 1)[0])
    for t in kf[1:-1]:
        jump = np.linalg.norm(w[t] - w[t - 1])
        tol = np.linalg.norm(w[t + 1] - w[t]) + np.linalg.norm(w[t - 1] - w[t - 2]) + 1e-13
        assert jump <= tol, (t, jump, tol)


def test_c1_check_detects_the_unweighted_velocity_jump(rng):
    # The negative control for the test above: Shoemake's unweighted control points on
    # intervals of 400, 100, 400 frames give a velocity ratio ~ 4 across the short one.
    kf = np.array([0, 400, 500, 900])
    q = _random_walk(rng, 4, 0.4)
    for tw, should_pass in ((True, True), (False, False)):
        w = _body_rates(squad(q, kf, 901, time_weighted=tw)[0])
        ok = []
        for t in kf[1:-1]:
            jump = np.linalg.norm(w[t] - w[t - 1])
            tol = np.linalg.norm(w[t + 1] - w[t]) + np.linalg.norm(w[t - 1] - w[t - 2]) + 1e-13
            ok.append(jump <= tol)
        assert all(ok) == should_pass


def _gimbal_keys(rng, n_keys):
    # a rotation random walk that starts at |yaw| within 2 degrees of 90 (gimbal lock)
    start = euler_to_rotation([rng.uniform(-180, 180), rng.choice([-1, 1]) * rng.uniform(88, 90), rng.uniform(-180, 180)])
    return _random_walk(rng, n_keys, 0.05, start=start)[0]


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n_frames=st.integers(2, 200), step=st.integers(2, 30))
def test_no_gimbal_artefacts_near_yaw_90(seed, n_frames, step):
    # Euler angles jump near |yaw| = 90; the rotations must not. Bound: to first order in
    # the key spacing SQUAD on an interval is the cubic Hermite curve with end tangents
    # equal to averages of neighbouring chord velocities (each <= V, the largest chord
    # angle per frame), and |p'(u)| <= 1.5 |p1 - p0| + |m0| + |m1| gives a speed <= 3.5 V;
    # 4 V leaves room for the curvature terms (steps of ~3 degrees here).
    rng = np.random.default_rng(seed)
    kf = key_frames(n_frames, step=step)
    q = _gimbal_keys(rng, kf.size)
    z = rng.uniform(-180, 180, size=(n_frames, 3))  # only the key frames may matter
    z[kf] = rotation_to_euler(_rot(q))
    x = smooth_euler(z, step=step)
    rx = euler_to_rotation(x)
    # passes through the key rotations (Euler round trip near gimbal lock: ~1e-8 rad)
    assert np.max((rx[kf].inv() * _rot(q)).magnitude()) < 1e-7
    chord = (_rot(q[:-1]).inv() * _rot(q[1:])).magnitude() / np.diff(kf)
    speed = (rx[:-1].inv() * rx[1:]).magnitude()
    assert np.max(speed) <= 4.0 * np.max(chord) + 1e-7


@settings(max_examples=30, deadline=None)
@given(
    pitch=st.floats(-179.0, 179.0), yaw=st.floats(-80.0, 80.0), roll=st.floats(-179.0, 179.0),
    n_frames=st.integers(1, 90), step=st.integers(1, 25),
)
def test_smooth_euler_of_a_constant_is_the_constant(pitch, yaw, roll, n_frames, step):
    z = np.broadcast_to([pitch, yaw, roll], (2, n_frames, 3))
    np.testing.assert_allclose(smooth_euler(z, step=step), z, atol=1e-9)


def test_smooth_euler_has_no_360_jumps():
    # pitch sweeps 150 -> 210 degrees through the +-180 branch cut of the Euler angles
    n = 121
    z = np.zeros((n, 3))
    z[:, 0] = np.linspace(150.0, 210.0, n)
    x = smooth_euler(z)
    assert np.max(np.abs(np.diff(x, axis=0))) < 1.0
    kf = key_frames(n)
    np.testing.assert_allclose(x[kf], z[kf], atol=1e-9)


def test_smooth_euler_shapes_and_errors(rng):
    z = rng.normal(size=(3, 2, 50, 3))
    assert smooth_euler(z).shape == (3, 2, 50, 3)
    assert smooth_euler(z[0, 0, :1]).shape == (1, 3)
    with pytest.raises(InputError, match="angles"):
        smooth_euler(np.zeros((5, 2)))
    with pytest.raises(InputError, match="finite"):
        smooth_euler(np.full((5, 3), np.nan))
    with pytest.raises(InputError, match="step"):
        smooth_euler(z, step=0)


def test_smooth_euler_uses_the_key_frames_only(rng):
    z = rng.normal(scale=10.0, size=(101, 3))
    kf = key_frames(101)
    z2 = rng.normal(scale=10.0, size=(101, 3))
    z2[kf] = z[kf]
    np.testing.assert_array_equal(smooth_euler(z), smooth_euler(z2))
    # and equals SQUAD of the key quaternions
    want = squad(euler_to_quat(z[kf]), kf, 101)
    assert np.max(quat_angle(euler_to_quat(smooth_euler(z)), want)) < 1e-12


def test_squad_engines_agree_and_bad_engine(rng):
    """engine="numpy" (never imports numba) and the compiled loop give the same curve to a few ulp."""
    from bayeshead.synthesis.squad import _numba_kernel

    keys = sign_continuous(euler_to_quat(rng.normal(0, 20, size=(2, 7, 3))), axis=-2)
    kf = np.array([0, 10, 20, 30, 40, 50, 57])
    a = squad(keys, kf, 58, engine="numpy")
    if _numba_kernel() is not None:
        np.testing.assert_allclose(squad(keys, kf, 58, engine="numba"), a, rtol=0, atol=1e-12)
    np.testing.assert_allclose(squad(keys, kf, 58), a, rtol=0, atol=1e-12)
    with pytest.raises(InputError, match="engine"):
        squad(keys, kf, 58, engine="gpu")


@pytest.mark.parametrize("case", ["walk", "wrapped", "near_gimbal"])
def test_squad_interval_euler_matches_the_numpy_functions(rng, case):
    # the live stream's interval from Euler keys to Euler angles in plain floats: the same as
    # euler_to_quat + sign_continuous + squad_interval + quat_to_euler on the branch of key i,
    # and, for keys without 360-degree jumps, the whole-trajectory Euler curve
    kf = np.array([0, 10, 20, 33, 40, 50, 61])
    z = np.cumsum(rng.normal(0.0, 6.0, (kf.size, 3)), axis=0)
    if case == "wrapped":
        z[:, 0] += 175.0  # pitch across +-180
        z[3:, 2] += 360.0  # the same roll on another branch
    elif case == "near_gimbal":
        z[:, 1] = 89.99 + rng.normal(0.0, 0.005, kf.size)
    n_frames = int(kf[-1]) + 1
    whole = squad_module._squad_euler(z, kf, n_frames, time_weighted=True, engine="numpy")
    for i in range(kf.size - 1):
        lo, hi = max(i - 1, 0), min(i + 2, kf.size - 1)
        last = i == kf.size - 2
        got = squad_module.squad_interval_euler(z[lo : hi + 1], np.diff(kf[lo : hi + 1]), i - lo, include_end=last)
        q = sign_continuous(euler_to_quat(z[lo : hi + 1]), axis=0)
        quats = squad_module.squad_interval(q, np.diff(kf[lo : hi + 1]), i - lo, include_end=last)
        want = squad_module._euler_on_branch(quats, z[i : i + 1])
        assert got.shape == want.shape == (kf[i + 1] - kf[i] + int(last), 3)
        # near yaw 90 the roll and pitch split is ill-conditioned: compare the rotations there
        if case == "near_gimbal":
            np.testing.assert_allclose(euler_to_quat(got) * np.sign(np.sum(euler_to_quat(got) * euler_to_quat(want), axis=-1))[:, None],
                                       euler_to_quat(want), atol=1e-9)
        else:
            assert np.max(np.abs(got - want)) < 1e-9
        if case == "walk":
            assert np.max(np.abs(got - whole[kf[i] : kf[i + 1] + int(last)])) < 1e-9
