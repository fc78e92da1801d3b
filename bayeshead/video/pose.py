"""Rigid head pose (pitch, yaw, roll) from a talking-head video with MediaPipe's Face Landmarker.

Each frame goes through MediaPipe Tasks ``FaceLandmarker`` (VIDEO running
mode: the face is detected once and then tracked; detection runs again when
it is lost). Its *facial transformation matrix* is the pose of MediaPipe's
canonical face model in a camera frame with x to the image's right, y up and
z toward the viewer (the face is at negative z). The canonical model's own
axes are bayeshead's head axes (x toward the head's left ear, y up, z out of
the face), so a face looking straight into the camera has the identity
rotation and the matrix's rotation part is converted to (pitch, yaw, roll)
with the package convention (:mod:`bayeshead.geometry.rotations`) as it
stands. This is the OpenFace importer's frame (OpenFace's camera frame turned
180 degrees about x).

``reference`` chooses the zero of the angles:

- ``"median"`` (default): the clip's median pose, the rotation built from
  the per-angle medians of the absolute angles; the output is the rotation
  relative to it, ``R_ref^T R``, expressed in the head's frame at that pose.
  Turning or tilting the camera multiplies every ``R`` by the same rotation
  on the left, which cancels (tested: a picture turned by 10 degrees changes
  the angles by less than 1 degree RMS, the landmarker's own error).
- ``"first"``: the pose in the first frame with a face, the same way. Less
  steady: the first frame's face crop comes from the detector, and the
  tracker takes about ten frames to settle (up to 1 degree on a still face).
- ``"camera"``: absolute, zero when the face looks straight at the camera.

Frames without a face get angles interpolated on the rotation group (held
at the ends) and are counted and reported (``keep_gaps=True`` leaves NaN).
Several faces: with ``max_faces=1`` (default) MediaPipe tracks one face,
the one its detector scores highest when it (re)acquires a face; with
``max_faces=N`` up to N faces are tracked and the largest (area of its
landmarks' bounding box in pixels) is used in each frame. The latter runs the
face detector on every frame while fewer than N faces are in view, which
costs about half as much time again. The angles are then smoothed by a
short centred Savitzky-Golay filter (:mod:`bayeshead.video.smoothing`).
"""
from __future__ import annotations

import contextlib
import dataclasses
import os
import sys
import warnings
from importlib import resources
from pathlib import Path

import numpy as np

from bayeshead._errors import BayesheadWarning, InputError
from bayeshead.video import smoothing
from bayeshead.video._deps import import_face_landmarker
from bayeshead.video.decode import MAX_SIDE, iter_frames, probe

REFERENCES = ("median", "first", "camera")
"""Accepted values of ``reference``."""
MAX_FACES = 16
"""Upper bound of ``max_faces``."""
SETTLE_MAX_RUNS = 20
"""When a face is (re)acquired, the frame is landmarked again up to this many times (see :class:`_Landmarker`)."""
SETTLE_TOL_DEG = 0.005
"""... until the rotation changes by less than this between two runs (degrees)."""
PROGRESS_MIN_FRAMES = 300
"""With ``progress=None`` a bar is shown (on a terminal) for videos longer than this."""


def default_face_model() -> Path:
    """The ``face_landmarker.task`` bundle shipped in the package (see ``bayeshead/video/data/README.md``)."""
    return Path(str(resources.files("bayeshead.video") / "data" / "face_landmarker.task"))


@dataclasses.dataclass(frozen=True, eq=False)
class HeadPoseTrack:
    """Head pose per video frame.

    Attributes
    ----------
    times : ndarray, shape (N,)
        Seconds from the first frame (presentation time stamps).
    angles : ndarray, shape (N, 3)
        (pitch, yaw, roll) in degrees, package convention, relative to
        ``reference``; NaN in frames without a face when ``keep_gaps``.
    translation : ndarray, shape (N, 3)
        Position of the canonical face model's origin (between the eyes,
        behind the nose bridge) in centimetres in the camera frame (x right,
        y up, z toward the viewer; z < 0), from MediaPipe's default
        perspective camera (63 degree vertical field of view): a scale
        estimate, not calibrated. Absolute whatever the ``reference``;
        interpolated or NaN like the angles.
    detected : ndarray of bool, shape (N,)
        A face was found in the frame.
    confidence : ndarray, shape (N,) or None
        Face detector score in [0, 1] of the face used (0 if the detector
        found none), when requested.
    reference, smooth : str
        The options used.
    source : str
        The video file.
    """

    times: np.ndarray
    angles: np.ndarray
    translation: np.ndarray
    detected: np.ndarray
    confidence: np.ndarray | None
    reference: str
    smooth: str
    source: str

    @property
    def n_frames(self) -> int:
        return int(self.times.shape[0])

    @property
    def n_missing(self) -> int:
        """Frames without a face."""
        return int(np.count_nonzero(~self.detected))

    def to_csv(self, *, translation: bool = False, confidence: bool = False) -> str:
        """``time,pitch,yaw,roll`` CSV text (+ ``tx,ty,tz`` and ``confidence`` columns if asked).

        Plain ``time,pitch,yaw,roll`` (the default) is bayeshead's motion CSV
        (:func:`bayeshead.data.motion_io.read_plain_csv`), unless it has NaN
        (``keep_gaps``).
        """
        from bayeshead.data.motion_io import format_table_csv

        header = ["time", "pitch", "yaw", "roll"]
        cols = [self.times, *self.angles.T]
        if translation:
            header += ["tx", "ty", "tz"]
            cols += list(self.translation.T)
        if confidence:
            if self.confidence is None:
                raise InputError("confidence: the track was estimated without confidence=True")
            header.append("confidence")
            cols.append(self.confidence)
        return format_table_csv(header, cols).replace("nan", "")


def _check_options(reference, smooth, smooth_window, max_side):
    if reference not in REFERENCES:
        raise InputError(f"reference: unknown reference {reference!r}; expected one of {', '.join(REFERENCES)}")
    name = smoothing.check_smooth(smooth, smooth_window)
    if max_side is not None and (int(max_side) != max_side or max_side < 64):
        raise InputError(f"max_side: expected an integer of at least 64 pixels or None, got {max_side!r}")
    return name


def _face_model(face_model) -> Path:
    path = default_face_model() if face_model is None else Path(face_model)
    if path.is_dir():
        raise InputError(f"{path}: is a folder; expected a face_landmarker.task file")
    if not path.is_file():
        if face_model is None:
            raise InputError(f"{path}: the shipped face model is missing; reinstall bayeshead or pass face_model=PATH")
        raise InputError(f"{path}: no such face model file; expected a face_landmarker.task bundle")
    return path


@contextlib.contextmanager
def _quiet_stderr():
    """Silence file descriptor 2 (MediaPipe's C++ start-up and shut-down INFO lines).

    The C library logs through its own logger, which no environment variable
    or exported function quiets; only its set-up and tear-down run inside
    this, and their failures still raise Python exceptions.
    """
    try:
        sys.stderr.flush()
        saved = os.dup(2)
    except (OSError, ValueError):  # no usable fd 2 (embedded interpreters): leave it
        yield
        return
    try:
        with open(os.devnull, "wb") as null:
            os.dup2(null.fileno(), 2)
        yield
    finally:
        os.dup2(saved, 2)
        os.close(saved)


class _Landmarker:
    """MediaPipe FaceLandmarker in VIDEO mode, closed on exit (its finaliser fails at interpreter shutdown)."""

    def __init__(self, model: Path, *, confidence: bool, max_faces: int = 1, frame_interval: float = 1 / 30):
        self.mp, fl, BaseOptions, RunningMode = import_face_landmarker()
        options = fl.FaceLandmarkerOptions(
            base_options=BaseOptions(model_asset_path=str(model)),
            running_mode=RunningMode.VIDEO,
            num_faces=int(max_faces),
            output_facial_transformation_matrixes=True,
        )
        try:
            with _quiet_stderr():
                self.task = fl.FaceLandmarker.create_from_options(options)
        except (RuntimeError, ValueError, OSError) as exc:
            reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            raise InputError(f"{model}: not a usable face landmarker model ({reason[:200]})") from None
        try:
            with _quiet_stderr():
                self.detector = _detector(model, self.mp, BaseOptions, RunningMode) if confidence else None
        except BaseException:
            self.task.close()
            raise
        self.last_ms = -1
        self.offset_ms = 0
        self.step_ms = max(1, int(round(1000 * frame_interval)))
        self.tracking = False

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        with _quiet_stderr():
            self.task.close()
            if self.detector is not None:
                self.detector.close()

    def _run(self, image, t: float, *, step: int = 1):
        """The task on one frame, at least ``step`` ms after the previous call (the task needs
        strictly increasing time stamps); later frames are shifted by as much."""
        ms = int(round(t * 1000.0)) + self.offset_ms
        if ms < self.last_ms + step:
            self.offset_ms += self.last_ms + step - ms
            ms = self.last_ms + step
        self.last_ms = ms
        return self.task.detect_for_video(image, ms)

    def _largest(self, result, w: int, h: int):
        """(matrix 4x4, landmark box or None) of the largest face of a result, or None."""
        if not result.facial_transformation_matrixes:
            return None
        faces = result.face_landmarks
        k, box = 0, None
        if len(faces) > 1 or self.detector is not None:
            boxes = [_box(lms, w, h) for lms in faces]
            k = int(np.argmax([(b[2] - b[0]) * (b[3] - b[1]) for b in boxes]))
            box = boxes[k]
        return np.asarray(result.facial_transformation_matrixes[k], dtype=float), box

    def __call__(self, t: float, rgb: np.ndarray):
        """(rotation 3x3, translation 3, confidence) of the largest face, or None.

        When a face is acquired (first frame, or after frames without one), its
        crop comes from the face detector's box, and the tracker's crop (from
        the landmarks) takes about ten frames to settle: on a still face the
        pose drifts by up to a degree meanwhile. So the frame is run again, one
        frame interval later each time (the task filters the crop over time, so
        re-runs 1 ms apart would barely move it), until the rotation changes by
        less than :data:`SETTLE_TOL_DEG`, at most :data:`SETTLE_MAX_RUNS` times.
        The later frames' time stamps are shifted by as much, which keeps their
        spacing.
        """
        from scipy.spatial.transform import Rotation

        h, w = rgb.shape[:2]
        image = self.mp.Image(image_format=self.mp.ImageFormat.SRGB, data=np.ascontiguousarray(rgb))
        found = self._largest(self._run(image, t), w, h)
        if found is not None and not self.tracking:
            for _ in range(SETTLE_MAX_RUNS):
                again = self._largest(self._run(image, t, step=self.step_ms), w, h)
                if again is None:
                    break
                # the matrices are float32: arccos of their trace cannot resolve hundredths of a degree
                before, after = Rotation.from_matrix(found[0][:3, :3]), Rotation.from_matrix(again[0][:3, :3])
                change = (before.inv() * after).magnitude()
                found = again
                if np.degrees(change) < SETTLE_TOL_DEG:
                    break
        self.tracking = found is not None
        if found is None:
            return None
        m, box = found
        score = np.nan
        if self.detector is not None:
            score = _score(self.detector.detect(image), box)
        return m[:3, :3], m[:3, 3], score


def _box(landmarks, width: int, height: int) -> tuple[float, float, float, float]:
    """Bounding box (x0, y0, x1, y1) in pixels of normalised landmarks."""
    xs = np.array([p.x for p in landmarks]) * width
    ys = np.array([p.y for p in landmarks]) * height
    return float(xs.min()), float(ys.min()), float(xs.max()), float(ys.max())


def _detector(model: Path, mp, BaseOptions, RunningMode):
    """MediaPipe FaceDetector on the bundle's face_detector.tflite (for the confidence column)."""
    import zipfile

    from mediapipe.tasks.python.vision import face_detector as fd

    try:
        with zipfile.ZipFile(model) as zf:
            data = zf.read("face_detector.tflite")
    except (zipfile.BadZipFile, KeyError, OSError) as exc:
        raise InputError(f"{model}: has no readable face_detector.tflite for the confidence column ({exc})") from None
    options = fd.FaceDetectorOptions(
        base_options=BaseOptions(model_asset_buffer=data), running_mode=RunningMode.IMAGE, min_detection_confidence=0.1
    )
    return fd.FaceDetector.create_from_options(options)


def _score(result, box) -> float:
    """Highest detector score among detections whose centre lies in the face's landmark box (0 if none)."""
    best = 0.0
    for d in result.detections:
        b = d.bounding_box
        cx, cy = b.origin_x + b.width / 2, b.origin_y + b.height / 2
        if box[0] <= cx <= box[2] and box[1] <= cy <= box[3] and d.categories:
            best = max(best, float(d.categories[0].score))
    return best


def _fill(times, values, ok, *, rotations: bool):
    """Values at frames without a face: slerp (rotations) or linear, held at the ends."""
    from scipy.spatial.transform import Slerp

    if ok.all():
        return values
    out = values.copy()
    idx = np.flatnonzero(ok)
    t_ok = times[idx]
    t_q = np.clip(times[~ok], t_ok[0], t_ok[-1])
    if rotations:
        if idx.size == 1:
            out[~ok] = values[idx[0]]
        else:
            from scipy.spatial.transform import Rotation

            out[~ok] = Slerp(t_ok, Rotation.from_matrix(values[idx]))(t_q).as_matrix()
    else:
        for j in range(values.shape[1]):
            out[~ok, j] = np.interp(t_q, t_ok, values[idx, j])
    return out


def estimate_head_pose(
    video,
    *,
    reference: str = "median",
    smooth: str | None = "savgol",
    smooth_window: float = smoothing.DEFAULT_WINDOW_S,
    keep_gaps: bool = False,
    face_model=None,
    confidence: bool = False,
    max_faces: int = 1,
    max_side: int | None = MAX_SIDE,
    progress: bool | None = None,
) -> HeadPoseTrack:
    """Head rotation per frame of a talking-head video (see the module docstring).

    Parameters
    ----------
    video : path
        Any file FFmpeg (PyAV) decodes with a video stream.
    reference : {"median", "first", "camera"}
        Zero of the angles.
    smooth : {"savgol", "none"} or None
        Jitter filter (default a centred Savitzky-Golay filter of degree 2).
    smooth_window : float
        Its window in seconds (default 0.2 s).
    keep_gaps : bool
        Leave NaN in frames without a face instead of interpolating.
    face_model : path, optional
        A ``face_landmarker.task`` bundle (default: the one shipped).
    confidence : bool
        Also run MediaPipe's face detector on every frame for a confidence
        score (about 1.5 ms more per frame).
    max_faces : int
        Faces tracked at once; the largest is used (see the module docstring).
    max_side : int or None
        Frames are scaled down to this longest side (pixels) before landmarking.
    progress : bool or None
        Show a progress bar; None: on a terminal, for videos of more than
        :data:`PROGRESS_MIN_FRAMES` frames.

    Returns
    -------
    HeadPoseTrack

    Raises
    ------
    InputError
        Not a video, no video stream, undecodable, no face in any frame, or a
        bad option; the message names the file. Frames without a face and a
        truncated file are warnings (:class:`~bayeshead.BayesheadWarning`).
    """
    from scipy.spatial.transform import Rotation

    from bayeshead.geometry.rotations import (
        euler_to_rotation,
        rotation_to_euler,
        unwrap_degrees,
    )

    smooth_name = _check_options(reference, smooth, smooth_window, max_side)
    if isinstance(max_faces, bool) or int(max_faces) != max_faces or not 1 <= max_faces <= MAX_FACES:
        raise InputError(f"max_faces: expected an integer in [1, {MAX_FACES}], got {max_faces!r}")
    video = Path(video)
    info = probe(video)
    model = _face_model(face_model)
    expected = int(round(info.duration * info.average_rate)) if info.duration and info.average_rate else None
    if progress is None:
        progress = sys.stderr.isatty() and (expected or 0) > PROGRESS_MIN_FRAMES
    times, rots, trans, scores, ok = [], [], [], [], []
    interval = 1.0 / info.average_rate if info.average_rate else 1.0 / 30.0
    with _Landmarker(model, confidence=confidence, max_faces=max_faces, frame_interval=interval) as landmarker:
        frames = iter_frames(video, max_side=max_side)
        if progress:
            from tqdm.auto import tqdm

            frames = tqdm(frames, total=expected, desc=video.name, unit="frame")
        for t, rgb in frames:
            found = landmarker(t, rgb)
            times.append(t)
            ok.append(found is not None)
            r, tr, s = found if found is not None else (np.eye(3), np.full(3, np.nan), 0.0)
            rots.append(r)
            trans.append(tr)
            scores.append(s)
    times = np.asarray(times)
    ok = np.asarray(ok, dtype=bool)
    n = times.size
    if not ok.any():
        raise InputError(f"{video}: no face found in any of its {n} frames")
    if n < 2:
        raise InputError(f"{video}: has {n} frame; expected a video of at least 2 frames")
    missing = n - int(ok.sum())
    if missing:
        what = "left as NaN" if keep_gaps else "interpolated"
        warnings.warn(
            f"{video}: no face in {missing} of {n} frames ({100 * missing / n:.1f} %); their pose is {what}",
            BayesheadWarning,
            stacklevel=2,
        )
    rot = Rotation.from_matrix(_fill(times, np.asarray(rots), ok, rotations=True))
    trans = _fill(times, np.asarray(trans), ok, rotations=False)
    absolute = unwrap_degrees(rotation_to_euler(rot), axis=0)
    if reference == "camera":
        angles = absolute
    else:
        ref_angles = np.median(absolute[ok], axis=0) if reference == "median" else absolute[np.flatnonzero(ok)[0]]
        ref = euler_to_rotation(ref_angles)
        angles = unwrap_degrees(rotation_to_euler(ref.inv() * rot), axis=0)
    angles = smoothing.smooth_angles(angles, times, smooth=smooth_name, window_s=smooth_window)
    conf = np.asarray(scores, dtype=float) if confidence else None
    if keep_gaps:
        angles[~ok] = np.nan
        trans[~ok] = np.nan
    for a in (times, angles, trans, ok) + ((conf,) if conf is not None else ()):
        a.setflags(write=False)
    return HeadPoseTrack(
        times=times, angles=angles, translation=trans, detected=ok, confidence=conf,
        reference=reference, smooth=smooth_name, source=str(video),
    )
