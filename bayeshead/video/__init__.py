"""Talking-head video in: head pose per frame and the audio track (``pip install bayeshead[video]``).

- :func:`estimate_head_pose`: pitch, yaw, roll (degrees, package convention)
  per frame with MediaPipe's Face Landmarker (:mod:`bayeshead.video.pose`);
- :func:`read_audio`: the audio track, mono, resampled
  (:mod:`bayeshead.video.decode`);
- :func:`iter_frames`: frames and their presentation times, streamed.

PyAV and MediaPipe are imported on first use; without them these raise
:class:`~bayeshead.InputError` saying what to install.
"""
from bayeshead.video.decode import iter_frames, probe, read_audio
from bayeshead.video.pose import (
    REFERENCES,
    HeadPoseTrack,
    default_face_model,
    estimate_head_pose,
)

__all__ = ["REFERENCES", "HeadPoseTrack", "default_face_model", "estimate_head_pose", "iter_frames", "probe", "read_audio"]
