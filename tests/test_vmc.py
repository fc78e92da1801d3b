"""VMC over OSC (bayeshead.live.vmc): Unity axes, the messages a receiver on 127.0.0.1 parses, a closed port."""
from __future__ import annotations

import socket

import numpy as np
import pytest
from pythonosc.osc_bundle import OscBundle
from scipy.spatial.transform import Rotation

from bayeshead._errors import InputError
from bayeshead.live.vmc import DEFAULT_HEAD_POSITION, DEFAULT_PORT, VMCSender, parse_address, unity_quaternions

MIRROR = np.diag([-1.0, 1.0, 1.0])  # bayeshead (x to the subject's left) -> Unity (x to the avatar's right)
RECEIVE_TIMEOUT_S = 2.0


def _unity_matrix(q_xyzw):
    return Rotation.from_quat(q_xyzw).as_matrix()  # scipy: scalar last, the standard (Hamilton) formula


def test_quaternions_are_the_mirrored_rotation_checked_with_scipy():
    rng = np.random.default_rng(0)
    angles = rng.uniform(-60, 60, size=(200, 3))
    q = unity_quaternions(angles)
    assert q.shape == (200, 4)
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-12)
    assert np.all(q[:, 3] >= 0)
    R = Rotation.from_euler("XYZ", angles, degrees=True).as_matrix()  # docs/conventions.md
    expected = MIRROR @ R @ MIRROR
    np.testing.assert_allclose(np.stack([_unity_matrix(x) for x in q]), expected, atol=1e-12)


@pytest.mark.parametrize("angle", [5.0, 20.0])
def test_a_nod_turns_the_face_down_and_a_turn_to_the_left_turns_it_to_unity_minus_x(angle):
    forward = np.array([0.0, 0.0, 1.0])  # out of the face, in both frames
    down = _unity_matrix(unity_quaternions([angle, 0, 0])) @ forward
    assert down[1] == pytest.approx(-np.sin(np.radians(angle)))
    left = _unity_matrix(unity_quaternions([0, angle, 0])) @ forward
    # positive yaw = toward the subject's left = Unity's -x (x is the avatar's right there)
    assert left[0] == pytest.approx(-np.sin(np.radians(angle)))
    tilt = _unity_matrix(unity_quaternions([0, 0, angle])) @ np.array([0.0, 1.0, 0.0])
    # positive roll (right-hand rule about the face axis) moves the top of the head toward the subject's right = Unity's +x
    assert tilt[0] == pytest.approx(np.sin(np.radians(angle)))


def _receiver():
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    sock.settimeout(RECEIVE_TIMEOUT_S)
    return sock


def _receive(sock, n):
    out = []
    for _ in range(n):  # bounded in count, each receive bounded in time
        out.append(OscBundle(sock.recv(65536)))
    return out


def test_a_receiver_on_loopback_parses_the_bundles():
    sock = _receiver()
    try:
        rng = np.random.default_rng(1)
        times = np.arange(6) / 120
        angles = rng.normal(0, 8, size=(6, 3))
        with VMCSender("127.0.0.1", sock.getsockname()[1]) as sender:
            assert sender.send(times, angles) == 6
        bundles = _receive(sock, 6)
    finally:
        sock.close()
    q = unity_quaternions(angles)
    for i, b in enumerate(bundles):
        msgs = {m.address: m for m in b}
        assert list(msgs) == ["/VMC/Ext/Bone/Pos", "/VMC/Ext/T", "/VMC/Ext/OK"]
        bone = msgs["/VMC/Ext/Bone/Pos"]
        assert bone.params[0] == "Head"
        assert all(isinstance(v, float) for v in bone.params[1:]) and len(bone.params) == 8
        np.testing.assert_allclose(bone.params[1:4], DEFAULT_HEAD_POSITION, atol=1e-7)
        quat = np.array(bone.params[4:])
        np.testing.assert_allclose(np.linalg.norm(quat), 1.0, atol=1e-6)  # float32 on the wire
        np.testing.assert_allclose(quat, q[i], atol=1e-6)
        assert msgs["/VMC/Ext/T"].params == [pytest.approx(times[i], abs=1e-6)]
        assert msgs["/VMC/Ext/OK"].params == [1]


def test_a_closed_port_is_counted_not_raised():
    probe = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    probe.bind(("127.0.0.1", 0))
    port = probe.getsockname()[1]
    probe.close()  # nobody listens there now
    with VMCSender("127.0.0.1", port) as sender:
        for k in range(5):
            sender.send([k / 120], [[1.0, 2.0, 3.0]])
    assert sender.n_sent + sender.n_refused == 5
    assert sender.n_refused >= 1  # Linux reports the ICMP "port unreachable" on the next send


@pytest.mark.parametrize("text, expected", [("127.0.0.1:39539", ("127.0.0.1", 39539)), ("localhost", ("localhost", DEFAULT_PORT))])
def test_parse_address(text, expected):
    assert parse_address(text) == expected


@pytest.mark.parametrize("text", [":39540", "127.0.0.1:0", "127.0.0.1:70000", "127.0.0.1:port"])
def test_parse_address_refuses_bad_values(text):
    with pytest.raises(InputError, match="--osc"):
        parse_address(text)


def test_bad_poses_and_position_are_one_line_errors():
    with pytest.raises(InputError, match="head_position"):
        VMCSender("127.0.0.1", 9, head_position=(0, 1))
    with VMCSender("127.0.0.1", 9) as sender:
        with pytest.raises(InputError, match="finite"):
            sender.send([0.0], [[np.nan, 0, 0]])
        with pytest.raises(InputError, match="one time per pose"):
            sender.send([0.0, 1.0], [[0, 0, 0]])
    with pytest.raises(InputError, match="resolve"):
        VMCSender("no-such-host.invalid", 9)
