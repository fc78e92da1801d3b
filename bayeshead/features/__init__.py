"""Front ends: prosody from audio, head pose from facial markers."""
