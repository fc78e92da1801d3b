"""The optional video dependencies (PyAV, MediaPipe), imported on first use."""
from __future__ import annotations

import os

from bayeshead._errors import InputError

INSTALL_HINT = "pip install bayeshead[video]"


def missing(what: str, exc: BaseException) -> InputError:
    return InputError(f"{what} needs the video extra, which is not installed ({exc}); run: {INSTALL_HINT}")


def import_av(what: str = "video input"):
    """The ``av`` module (PyAV), or a one-line :class:`InputError` saying how to install it."""
    try:
        import av
    except ImportError as exc:
        raise missing(what, exc) from None
    return av


def import_face_landmarker(what: str = "head pose from video"):
    """``(mediapipe, face_landmarker module, BaseOptions, VisionTaskRunningMode)``.

    Importing MediaPipe's vision tasks imports OpenCV, which needs the system
    library ``libGL.so.1``; its absence is reported with the apt package to install.
    """
    os.environ.setdefault("GLOG_minloglevel", "2")  # MediaPipe's C++ start-up chatter on stderr
    try:
        import mediapipe as mp
        from mediapipe.tasks.python.core.base_options import BaseOptions
        from mediapipe.tasks.python.vision import face_landmarker
        from mediapipe.tasks.python.vision.core.vision_task_running_mode import (
            VisionTaskRunningMode,
        )
    except ImportError as exc:
        if "libGL" in str(exc):
            raise InputError(
                f"{what}: MediaPipe imports OpenCV, which needs the system library libGL.so.1 ({exc}); "
                "install it (Debian/Ubuntu: apt-get install libgl1)"
            ) from None
        raise missing(what, exc) from None
    return mp, face_landmarker, BaseOptions, VisionTaskRunningMode
