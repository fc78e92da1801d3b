"""An animated, stylised 3-D head that shows a take's rotation at a glance.

The head is a handful of shaded polygons (skull, hair, nose, eyes, ears,
mouth, and a neck that does not move) in one mplot3d ``Poly3DCollection``.
The mesh is built once in head coordinates; each frame only replaces the
vertex array and the face colours, both computed for all frames at once with
numpy, so rendering costs one Agg draw per frame.

Head coordinates follow :mod:`bayeshead.geometry.rotations`: x lateral
(toward the head's left ear), y up, z out of the face; the origin is the
pivot at the top of the neck. A pose maps a head point ``v`` to the world
point ``R @ v`` with ``R = euler_to_matrix(angles)``. The camera looks at the
face of the rest pose from the front, slightly from above and from the
head's left (the viewer's right), with world y up; world x points to the
viewer's right, so a positive yaw turns the nose toward the right of the
image and a positive pitch nods it down.

Matplotlib is imported inside the functions and figures are drawn on the
Agg canvas, so importing bayeshead never touches the user's backend.
"""
from __future__ import annotations

import functools
import numbers
from pathlib import Path

import numpy as np

from bayeshead._errors import InputError
from bayeshead._io import atomic_path
from bayeshead.data.corpus import MOTION_RATE
from bayeshead.geometry.rotations import euler_to_matrix

__all__ = ["head_geometry", "render_preview", "render_strip"]

LANDMARKS = {
    "nose_tip": (0.0, 0.75, 1.22),
    "nose_base": (0.0, 0.75, 0.80),
    "eye_left": (0.30, 1.05, 0.80),
    "eye_right": (-0.30, 1.05, 0.80),
    "ear_left": (0.78, 0.85, -0.05),
    "ear_right": (-0.78, 0.85, -0.05),
    "crown": (0.0, 1.90, 0.0),
}
"""Named points of the head in head coordinates (units: skull half-heights).

The nose runs exactly along +z (``nose_tip - nose_base`` is the face
direction); "left" is the head's own left, on +x.
"""

_SKULL_CENTER = (0.0, 0.90, 0.0)
_SKULL_RADII = (0.78, 1.0, 0.92)
_NOSE_RADIUS = 0.14
_EYE_RADIUS = 0.11
_EAR_RADII = (0.06, 0.22, 0.14)

_SKIN = (0.93, 0.78, 0.65)
_HAIR = (0.36, 0.25, 0.18)
_LIPS = (0.72, 0.33, 0.33)
_EYE_WHITE = (0.97, 0.97, 0.97)
_PUPIL = (0.12, 0.12, 0.16)
_NECK = (0.80, 0.80, 0.82)

_LIGHT = np.array([-0.35, 0.6, 1.0]) / np.linalg.norm([-0.35, 0.6, 1.0])
"""Direction toward the light in world coordinates (front, above, viewer's left)."""
_AMBIENT = 0.38

_VIEW_ELEV, _VIEW_AZIM = 12.0, -72.0
"""Camera in the plot frame; azim -90 would be straight at the face."""
_VIEW_CENTER = np.array([0.0, 0.55, 0.0])
_VIEW_HALF = 1.35
_DPI = 100
_MAX_GIF_FPS = 50.0
"""GIF delays are whole centiseconds and players slow delays below 2 cs down to 10 cs."""


# ----------------------------------------------------------------------------- validation


def _check_angles(angles, where: str) -> np.ndarray:
    try:
        a = np.asarray(angles, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{where}: angles must be a numeric (T, 3) array in degrees, got {type(angles).__name__}") from exc
    if a.ndim != 2 or a.shape[1] != 3 or a.shape[0] < 1:
        raise InputError(f"{where}: angles must have shape (T, 3) (pitch, yaw, roll in degrees) with T >= 1, got {a.shape}")
    if not np.all(np.isfinite(a)):
        bad = int(np.flatnonzero(~np.all(np.isfinite(a), axis=1))[0])
        raise InputError(f"{where}: angles must be finite, got {a[bad].tolist()} at frame {bad}")
    return a


def _check_int(value, name: str, lo: int, hi: int) -> int:
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or not lo <= value <= hi:
        raise InputError(f"{name}: expected an integer in [{lo}, {hi}], got {value!r}")
    return int(value)


def _check_fps(fps, hi: float) -> float:
    if isinstance(fps, bool) or not isinstance(fps, numbers.Real) or not (0 < fps <= hi):
        raise InputError(f"fps: expected a number in (0, {hi:g}] frames per second, got {fps!r}")
    return float(fps)


# ----------------------------------------------------------------------------- geometry


def head_geometry(angles) -> dict[str, np.ndarray]:
    """World positions of the head's landmarks for each pose.

    Parameters
    ----------
    angles : array_like, shape (..., 3)
        (pitch, yaw, roll) in degrees, the package convention.

    Returns
    -------
    dict of str to ndarray, shape (..., 3)
        ``R @ v`` for each point ``v`` of :data:`LANDMARKS` (head coordinates,
        origin at the neck pivot); keys as in :data:`LANDMARKS`.
    """
    try:
        a = np.asarray(angles, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InputError(f"head_geometry: angles must be numeric (..., 3) in degrees, got {type(angles).__name__}") from exc
    if a.shape[-1:] != (3,) or not np.all(np.isfinite(a)):
        raise InputError(f"head_geometry: angles must be finite with shape (..., 3), got shape {a.shape}")
    rot = euler_to_matrix(a)
    return {name: rot @ np.asarray(v) for name, v in LANDMARKS.items()}


def _ellipsoid(center, radii, n_lat: int, n_lon: int):
    """Quads (F, 4, 3) of an ellipsoid and the unit-sphere direction of each face centre."""
    theta = np.linspace(0.0, np.pi, n_lat + 1)  # from the top (+y) down
    phi = np.linspace(0.0, 2 * np.pi, n_lon + 1)
    th, ph = np.meshgrid(theta, phi, indexing="ij")
    unit = np.stack([np.sin(th) * np.sin(ph), np.cos(th), np.sin(th) * np.cos(ph)], axis=-1)
    grid = np.asarray(center) + unit * np.asarray(radii)
    quads = np.stack([grid[:-1, :-1], grid[1:, :-1], grid[1:, 1:], grid[:-1, 1:]], axis=2)
    tc, pc = (theta[:-1] + theta[1:]) / 2, (phi[:-1] + phi[1:]) / 2
    tcg, pcg = np.meshgrid(tc, pc, indexing="ij")
    dirs = np.stack([np.sin(tcg) * np.sin(pcg), np.cos(tcg), np.sin(tcg) * np.cos(pcg)], axis=-1)
    return quads.reshape(-1, 4, 3), dirs.reshape(-1, 3)


def _cone(base_center, tip, radius: float, n: int):
    """Side triangles of a cone as degenerate quads (apex, b0, b1, b1), shape (n, 4, 3)."""
    base_center, tip = np.asarray(base_center), np.asarray(tip)
    ang = np.linspace(0.0, 2 * np.pi, n + 1)
    ring = base_center + radius * np.stack([np.cos(ang), np.sin(ang), np.zeros_like(ang)], axis=-1)
    apex = np.broadcast_to(tip, (n, 3))
    return np.stack([apex, ring[:-1], ring[1:], ring[1:]], axis=1)


def _cylinder(center, radius: float, y0: float, y1: float, n: int):
    ang = np.linspace(0.0, 2 * np.pi, n + 1)
    x, z = center[0] + radius * np.sin(ang), center[2] + radius * np.cos(ang)
    lo = np.stack([x, np.full_like(x, y0), z], axis=-1)
    hi = np.stack([x, np.full_like(x, y1), z], axis=-1)
    return np.stack([lo[:-1], lo[1:], hi[1:], hi[:-1]], axis=1)


def _outward_normals(quads, inside) -> np.ndarray:
    """Unit normals of (F, 4, 3) faces, flipped to point away from ``inside`` (F, 3)."""
    n = np.cross(quads[:, 2] - quads[:, 0], quads[:, 3] - quads[:, 1])
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    flip = np.sum(n * (quads.mean(axis=1) - inside), axis=1) < 0
    n[flip] *= -1
    return n


@functools.lru_cache(maxsize=1)
def _mesh():
    """The head mesh in head coordinates, built once.

    Returns (moving faces (F, 4, 3), their normals (F, 3), their colours
    (F, 3), static neck faces (S, 4, 3), neck normals, neck colours).
    """
    parts = []  # (quads, inside point, colours)

    skull, d = _ellipsoid(_SKULL_CENTER, _SKULL_RADII, 16, 28)
    colors = np.tile(_SKIN, (len(skull), 1))
    # hair: the top and the back of the skull; lips: a band low on the face
    hair = (d[:, 1] > 0.42) | ((d[:, 2] < -0.2) & (d[:, 1] > -0.45))
    lips = (d[:, 2] > 0.6) & (np.abs(d[:, 0]) < 0.24) & (d[:, 1] > -0.52) & (d[:, 1] < -0.38)
    colors[hair] = _HAIR
    colors[lips] = _LIPS
    parts.append((skull, np.asarray(_SKULL_CENTER), colors))

    nose = _cone(LANDMARKS["nose_base"], LANDMARKS["nose_tip"], _NOSE_RADIUS, 14)
    parts.append((nose, np.asarray(LANDMARKS["nose_base"]), np.tile(_SKIN, (len(nose), 1))))

    for side in ("left", "right"):
        c = np.asarray(LANDMARKS[f"eye_{side}"])
        eye, d = _ellipsoid(c, (_EYE_RADIUS,) * 3, 6, 10)
        colors = np.tile(_EYE_WHITE, (len(eye), 1))
        colors[d[:, 2] > 0.75] = _PUPIL
        parts.append((eye, c, colors))
        c = np.asarray(LANDMARKS[f"ear_{side}"])
        ear, _ = _ellipsoid(c, _EAR_RADII, 6, 10)
        parts.append((ear, c, np.tile(_SKIN, (len(ear), 1))))

    faces = np.concatenate([p[0] for p in parts])
    normals = np.concatenate([_outward_normals(q, inside) for q, inside, _ in parts])
    colors = np.concatenate([p[2] for p in parts])

    neck_center = np.array([0.0, 0.0, -0.12])
    neck = _cylinder(neck_center, 0.36, -0.95, 0.25, 20)
    neck_normals = _outward_normals(neck, neck_center + np.array([0.0, -0.35, 0.0]))
    neck_colors = np.tile(_NECK, (len(neck), 1))
    out = (faces, normals, colors, neck, neck_normals, neck_colors)
    for arr in out:
        arr.setflags(write=False)
    return out


def _shade(colors, normals) -> np.ndarray:
    """Lambert shading: RGBA (..., F, 4) from RGB (F, 3) and world normals (..., F, 3)."""
    lam = np.clip(normals @ _LIGHT, 0.0, 1.0)
    rgb = colors * (_AMBIENT + (1 - _AMBIENT) * lam)[..., None]
    return np.concatenate([rgb, np.ones(rgb.shape[:-1] + (1,))], axis=-1)


def _to_plot(world) -> np.ndarray:
    """World (x, y up, z toward the camera) to mplot3d's frame (x, -z, y), whose vertical is z.

    A proper rotation (determinant +1), so the picture is not mirrored.
    """
    w = np.asarray(world)
    return np.stack([w[..., 0], -w[..., 2], w[..., 1]], axis=-1)


def _posed(angles):
    """Plot-frame faces (n, F + S, 4, 3) and RGBA colours (n, F + S, 4) for n poses."""
    faces, normals, colors, neck, neck_normals, neck_colors = _mesh()
    rot = euler_to_matrix(angles)  # (n, 3, 3)
    n = rot.shape[0]
    world = np.einsum("nij,fkj->nfki", rot, faces)
    world_normals = np.einsum("nij,fj->nfi", rot, normals)
    all_faces = np.concatenate([world, np.broadcast_to(neck, (n,) + neck.shape)], axis=1)
    rgba = np.concatenate(
        [_shade(colors, world_normals), np.broadcast_to(_shade(neck_colors, neck_normals), (n, len(neck), 4))], axis=1
    )
    return _to_plot(all_faces), rgba


# ----------------------------------------------------------------------------- drawing


def _figure(width_px: int, height_px: int):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    # +0.5 px so the canvas's int() truncation cannot lose a pixel to rounding
    fig = Figure(figsize=((width_px + 0.5) / _DPI, (height_px + 0.5) / _DPI), dpi=_DPI, facecolor="white")
    FigureCanvasAgg(fig)
    return fig


def _head_axes(fig, rect):
    """A 3-D axes with the fixed camera, equal scaling and no axis decorations."""
    ax = fig.add_axes(rect, projection="3d")
    ax.view_init(elev=_VIEW_ELEV, azim=_VIEW_AZIM)
    c = _to_plot(_VIEW_CENTER)
    ax.set_xlim(c[0] - _VIEW_HALF, c[0] + _VIEW_HALF)
    ax.set_ylim(c[1] - _VIEW_HALF, c[1] + _VIEW_HALF)
    ax.set_zlim(c[2] - _VIEW_HALF, c[2] + _VIEW_HALF)
    ax.set_box_aspect((1, 1, 1), zoom=1.25)
    ax.set_axis_off()
    return ax


def _head_collection(ax, faces, rgba):
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    # one collection: mplot3d depth-sorts faces within a collection but not across collections
    # without anti-aliasing neighbouring faces meet without light seams; edges drawn in the
    # face colour would hide the seams too but cost a third of the render time
    coll = Poly3DCollection(faces, facecolors=rgba, edgecolors="none", linewidths=0, antialiased=False)
    ax.add_collection3d(coll)
    return coll


def _pose_label(t: float, a) -> str:
    return f"t = {t:5.2f} s   pitch {a[0]:+5.1f}  yaw {a[1]:+5.1f}  roll {a[2]:+5.1f} deg"


def _frame_indices(n_samples: int, fps: float) -> np.ndarray:
    """Samples (at MOTION_RATE) nearest to the frame times k / fps inside the take."""
    n = int(np.floor((n_samples - 1) * fps / MOTION_RATE + 1e-9)) + 1
    return np.minimum(np.rint(np.arange(n) * MOTION_RATE / fps).astype(int), n_samples - 1)


def _gif_writer(fps: float):
    from matplotlib.animation import PillowWriter

    class _GifWriter(PillowWriter):
        """PillowWriter with exact GIF timing and one shared palette.

        PillowWriter gives every frame ``int(1000 / fps)`` ms and GIF stores
        whole centiseconds, so 30 fps plays as 33.3 fps; here the frame delays
        are whole centiseconds whose running sum follows k / fps. Pillow's
        per-frame palette search dominated the encoding time; one palette
        from a mosaic of frames is about 5x faster and flickers less.
        """

        def finish(self):
            from PIL import Image

            frames = [f.convert("RGB") for f in self._frames]
            picks = np.unique(np.linspace(0, len(frames) - 1, min(8, len(frames))).astype(int))
            w, h = frames[0].size
            mosaic = Image.new("RGB", (w * len(picks), h))
            for j, k in enumerate(picks):
                mosaic.paste(frames[k], (w * j, 0))
            palette = mosaic.quantize(colors=255, method=Image.Quantize.MEDIANCUT)
            # median cut averages the background with near-white text halos; keep pure white
            entries = palette.getpalette()[: 3 * 255]
            palette.putpalette(entries + [0, 0, 0] * (255 - len(entries) // 3) + [255, 255, 255])
            # no dithering: dither patterns change from frame to frame and shimmer
            frames = [f.quantize(palette=palette, dither=Image.Dither.NONE) for f in frames]
            ends = np.rint(np.arange(1, len(frames) + 1) * 100.0 / self.fps)
            delays_ms = (np.diff(ends, prepend=0.0) * 10).astype(int).tolist()
            frames[0].save(self.outfile, format="GIF", save_all=True, append_images=frames[1:],
                           duration=delays_ms, loop=0)

    return _GifWriter(fps=fps)


def _movie_writer(suffix: str, fps: float):
    from matplotlib import animation

    if suffix == ".gif":
        if fps > _MAX_GIF_FPS:
            raise InputError(
                f"fps: GIF players cannot show more than {_MAX_GIF_FPS:g} frames per second, got {fps:g}; "
                "use a lower fps or .mp4"
            )
        return _gif_writer(fps)
    if suffix == ".mp4":
        if not animation.writers.is_available("ffmpeg"):
            raise InputError("path: writing .mp4 needs ffmpeg, which was not found on PATH; use a .gif path instead")
        return animation.FFMpegWriter(fps=fps, codec="libx264", extra_args=["-pix_fmt", "yuv420p"])
    raise InputError(f"path: expected a .gif or .mp4 file for the preview, got suffix {suffix!r}")


def render_preview(angles, path, *, fps: float = 30, size_px: int = 320, title: str | None = None,
                   force: bool = True) -> Path:
    """Render an animation of a head turning through a take.

    Parameters
    ----------
    angles : array_like, shape (T, 3)
        (pitch, yaw, roll) in degrees at ``MOTION_RATE`` (120 Hz).
    path : path-like
        Output file, ``.gif`` (Pillow) or ``.mp4`` (needs ffmpeg on PATH).
        Written atomically: an interrupted render leaves no file behind.
    fps : float
        Frame rate of the animation; the take is sampled at the 120 Hz
        samples nearest to the frame times ``k / fps``. At most 120 (50 for GIF).
    size_px : int
        Width and height of the frames in pixels (rounded up to even for MP4).
    title : str, optional
        Shown above the head; each frame also shows its time and angles.
    force : bool
        Overwrite an existing ``path``; if False an existing file is an error.

    Returns
    -------
    pathlib.Path
        ``path``.

    Raises
    ------
    InputError
        Bad angles, fps or size, an unknown suffix, ``.mp4`` without ffmpeg,
        or an existing file with ``force=False``.
    """
    a = _check_angles(angles, "render_preview")
    path = Path(path)
    fps = _check_fps(fps, float(MOTION_RATE))
    size_px = _check_int(size_px, "size_px", 64, 4096)
    suffix = path.suffix.lower()
    writer = _movie_writer(suffix, fps)
    if suffix == ".mp4":
        size_px += size_px % 2  # yuv420p needs even frame sizes

    idx = _frame_indices(a.shape[0], fps)
    faces, rgba = _posed(a[idx])
    fig = _figure(size_px, size_px)
    scale = size_px / 320
    top = 0.90 if title else 0.95
    ax = _head_axes(fig, (0.0, 0.06, 1.0, top - 0.06))
    coll = _head_collection(ax, faces[0], rgba[0])
    if title:
        fig.text(0.5, 0.985, title, ha="center", va="top", fontsize=9 * scale)
    label = fig.text(0.5, 0.012, "", ha="center", va="bottom", fontsize=7.5 * scale, family="monospace")

    with atomic_path(path, force=force) as tmp:
        with writer.saving(fig, str(tmp), _DPI):
            for k, i in enumerate(idx):
                coll.set_verts(faces[k])
                coll.set_facecolor(rgba[k])
                label.set_text(_pose_label(i / MOTION_RATE, a[i]))
                writer.grab_frame()
    return path


def render_strip(angles, path=None, *, n_frames: int = 6, panel_px: int = 220, force: bool = True):
    """A static strip of the head at evenly spaced times of a take.

    Parameters
    ----------
    angles : array_like, shape (T, 3)
        (pitch, yaw, roll) in degrees at ``MOTION_RATE`` (120 Hz).
    path : path-like, optional
        Where to save the figure (format from the suffix, e.g. ``.png``);
        written atomically.
    n_frames : int
        Number of panels, at most T; the first shows the first sample and
        the last the last sample.
    panel_px : int
        Width of one panel in pixels.
    force : bool
        Overwrite an existing ``path``.

    Returns
    -------
    matplotlib.figure.Figure
        One 3-D axes per panel, titled with the time (s) and the angles (deg).
    """
    a = _check_angles(angles, "render_strip")
    n_frames = _check_int(n_frames, "n_frames", 1, a.shape[0])
    panel_px = _check_int(panel_px, "panel_px", 64, 2048)
    idx = np.rint(np.linspace(0, a.shape[0] - 1, n_frames)).astype(int)
    faces, rgba = _posed(a[idx])
    height = int(round(panel_px * 1.2))
    fig = _figure(panel_px * n_frames, height)
    scale = panel_px / 220
    for k, i in enumerate(idx):
        ax = _head_axes(fig, (k / n_frames, 0.0, 1.0 / n_frames, 0.82))
        _head_collection(ax, faces[k], rgba[k])
        p, y, r = a[i]
        ax.set_title(f"t = {i / MOTION_RATE:.2f} s\npitch {p:+.1f} yaw {y:+.1f} roll {r:+.1f}", fontsize=7.5 * scale)
    if path is not None:
        path = Path(path)
        fmt = path.suffix.lstrip(".").lower() or "png"
        with atomic_path(path, force=force) as tmp:
            fig.savefig(tmp, format=fmt, dpi=_DPI)
    return fig
