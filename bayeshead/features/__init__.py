"""Front ends: prosody from audio (Praat), head pose from 3-D facial markers."""
from bayeshead.features.audio import Audio, load_audio
from bayeshead.features.markers import MarkerPose, head_pose_from_markers, read_marker_csv
from bayeshead.features.normalize import ProsodyStats, denormalize, normalize, prosody_stats, speaker_stats
from bayeshead.features.prosody import Prosody, extract_prosody

__all__ = [
    "Audio",
    "load_audio",
    "MarkerPose",
    "head_pose_from_markers",
    "read_marker_csv",
    "ProsodyStats",
    "denormalize",
    "normalize",
    "prosody_stats",
    "speaker_stats",
    "Prosody",
    "extract_prosody",
]
