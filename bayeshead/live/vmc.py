"""Head poses to an avatar tool with the VMC protocol (OSC over UDP; docs/formats.md, "VMC").

The Virtual Motion Capture protocol (protocol.vmc.info) is how avatar tools
talk: a *Performer* (VSeeFace, Virtual Motion Capture, ...) listens for
*Assistants* on UDP port :data:`DEFAULT_PORT` (39540). bayeshead is an
Assistant that moves one bone, ``Head``. Every pose is one OSC bundle of

``/VMC/Ext/Bone/Pos (s)"Head" (f)px py pz (f)qx qy qz qw``
    the bone's local position (metres) and rotation, in Unity's frame;
``/VMC/Ext/T (f)time``
    the pose's time in seconds from the start of the speech;
``/VMC/Ext/OK (i)1``
    "the sender is live and its data are valid".

Axes. bayeshead's head frame (docs/conventions.md) is right-handed: x toward
the subject's left ear, y up, z out of the face. Unity's is left-handed:
x to the avatar's right, y up, z forward (out of the face). The change of
frame is the mirror ``x -> -x``, which maps a rotation ``R`` to
``M R M`` (``M = diag(-1, 1, 1)``), i.e. the quaternion
``(w, x, y, z) -> (w, x, -y, -z)``, sent scalar last as VMC expects. So a
positive pitch (a nod, the face down) is a positive rotation about Unity's
x, which in Unity turns the face down too, and a positive yaw (toward the
subject's left) is a negative rotation about Unity's y.

The bone position: VMC carries one with every bone; some Performers apply
it, and a zero position puts the head inside the neck, so the default is
:data:`DEFAULT_HEAD_POSITION`, a typical neck-to-head offset of a
humanoid. Set ``head_position`` to your avatar's.
"""
from __future__ import annotations

import socket

import numpy as np

from bayeshead._errors import BayesheadError, InputError

__all__ = ["DEFAULT_HEAD_POSITION", "DEFAULT_PORT", "VMCSender", "parse_address", "unity_quaternions"]

DEFAULT_PORT = 39540
"""The port a VMC Performer listens on for Assistants."""
DEFAULT_HEAD_POSITION = (0.0, 0.08, 0.0)
"""Local position (metres, Unity's frame) of the Head bone sent with every pose."""
BONE = "Head"


def unity_quaternions(angles) -> np.ndarray:
    """Head angles (..., 3) in degrees -> unit quaternions (..., 4) ``(x, y, z, w)`` in Unity's frame.

    See the module notes for the mirror; the sign of each quaternion is
    chosen with ``w >= 0``.
    """
    from bayeshead.geometry.rotations import euler_to_quat

    a = np.asarray(angles, dtype=float)
    if a.ndim < 1 or a.shape[-1] != 3:
        raise InputError(f"angles: expected shape (..., 3) of (pitch, yaw, roll) in degrees, got {a.shape}")
    q = euler_to_quat(a)  # (w, x, y, z), right-handed head frame
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    q = np.where(q[..., :1] < 0, -q, q)
    return np.stack([q[..., 1], -q[..., 2], -q[..., 3], q[..., 0]], axis=-1)


def parse_address(text: str, *, default_port: int = DEFAULT_PORT) -> tuple[str, int]:
    """``HOST[:PORT]`` -> (host, port); a usage error (InputError) names the value otherwise."""
    host, sep, port_text = str(text).rpartition(":")
    if not sep:
        host, port_text = str(text), str(default_port)
    if not host:
        raise InputError(f"--osc: expected HOST:PORT (e.g. 127.0.0.1:{DEFAULT_PORT}), got {text!r}")
    try:
        port = int(port_text)
    except ValueError:
        port = -1
    if not 1 <= port <= 65535:
        raise InputError(f"--osc: expected a port in [1, 65535] in HOST:PORT, got {text!r}")
    return host, port


class VMCSender:
    """Send head poses to a VMC Performer over UDP.

    Parameters
    ----------
    host : str
        Address of the Performer (e.g. ``"127.0.0.1"``).
    port : int, default 39540
    head_position : (3,) floats, default :data:`DEFAULT_HEAD_POSITION`
        Local position of the Head bone, metres in Unity's frame.

    Notes
    -----
    UDP has no connection: nothing tells the sender whether anyone listens.
    When the operating system reports the port closed (ICMP "port
    unreachable", e.g. no Performer on 127.0.0.1), :meth:`send` counts the
    drop in :attr:`n_refused` instead of failing: a live avatar keeps going
    if the Performer starts late.
    """

    def __init__(self, host: str, port: int = DEFAULT_PORT, *, head_position=DEFAULT_HEAD_POSITION):
        pos = np.asarray(head_position, dtype=float)
        if pos.shape != (3,) or not np.all(np.isfinite(pos)):
            raise InputError(f"head_position: expected 3 finite numbers (metres), got {head_position!r}")
        self.host, self.port = str(host), int(port)
        self.head_position = tuple(float(v) for v in pos)
        try:
            infos = socket.getaddrinfo(self.host, self.port, type=socket.SOCK_DGRAM)
        except socket.gaierror as exc:
            raise InputError(f"--osc: cannot resolve host {self.host!r}: {exc.strerror}") from None
        family, _, _, _, address = infos[0]
        self._address = address
        self._sock = socket.socket(family, socket.SOCK_DGRAM)
        self._sock.connect(address)  # a connected UDP socket reports "port unreachable" on a later send
        self.n_sent = 0
        self.n_refused = 0

    def bundle(self, time: float, angles) -> bytes:
        """The OSC bundle (bytes) of one pose: Bone/Pos of Head, T, OK."""
        from pythonosc.osc_bundle_builder import IMMEDIATELY, OscBundleBuilder
        from pythonosc.osc_message_builder import OscMessageBuilder

        (qx, qy, qz, qw), = unity_quaternions(np.asarray(angles, dtype=float)[None])
        b = OscBundleBuilder(IMMEDIATELY)
        m = OscMessageBuilder("/VMC/Ext/Bone/Pos")
        m.add_arg(BONE, "s")
        for v in (*self.head_position, qx, qy, qz, qw):
            m.add_arg(float(v), "f")
        b.add_content(m.build())
        m = OscMessageBuilder("/VMC/Ext/T")
        m.add_arg(float(time), "f")
        b.add_content(m.build())
        m = OscMessageBuilder("/VMC/Ext/OK")
        m.add_arg(1, "i")
        b.add_content(m.build())
        return b.build().dgram

    def send(self, times, angles) -> int:
        """Send one bundle per pose; returns the number sent (refused ones are counted, not raised)."""
        t = np.asarray(times, dtype=float).reshape(-1)
        a = np.asarray(angles, dtype=float).reshape(-1, 3)
        if t.shape[0] != a.shape[0]:
            raise InputError(f"times and angles: expected one time per pose, got {t.shape[0]} and {a.shape[0]}")
        if not (np.all(np.isfinite(t)) and np.all(np.isfinite(a))):
            raise InputError("angles: expected finite poses, got NaN or infinity")
        sent = 0
        for ti, ai in zip(t, a):
            data = self.bundle(ti, ai)
            try:
                self._sock.send(data)
                sent += 1
            except ConnectionRefusedError:
                self.n_refused += 1
            except OSError as exc:
                raise BayesheadError(f"--osc {self.host}:{self.port}: {exc.strerror or exc}") from None
        self.n_sent += sent
        return sent

    def close(self) -> None:
        self._sock.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False

    def __repr__(self) -> str:
        return f"VMCSender({self.host!r}, {self.port}, sent={self.n_sent}, refused={self.n_refused})"
