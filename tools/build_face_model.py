"""Build bayeshead/video/data/face_landmarker.task, MediaPipe's face model bundle, reproducibly.

    pip download mediapipe==0.10.21 --no-deps -d WHEELS
    python tools/build_face_model.py --wheel WHEELS/mediapipe-0.10.21-*.whl \
        --geometry tools/face_model/geometry_pipeline_metadata_landmarks.pbtxt \
        -o bayeshead/video/data/face_landmarker.task --license bayeshead/video/data/LICENSE

Needs the video extra (``pip install bayeshead[video]``: the TFLite schema
comes with mediapipe). The same inputs give the same bytes; what is changed
in the models is in bayeshead/video/data/README.md and in
:mod:`bayeshead.video._bundle`. The wheel's tag does not matter (the
``.tflite`` files are the same in every 0.10.21 wheel); cp311
manylinux_2_28_x86_64 was used for the shipped file.
"""
from __future__ import annotations

import argparse
import hashlib
import sys
from pathlib import Path

from bayeshead._errors import InputError
from bayeshead._io import write_bytes
from bayeshead.video._bundle import LICENSE_MEMBER, build_bundle, read_wheel_members


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--wheel", required=True, type=Path, help="the mediapipe 0.10.21 wheel")
    parser.add_argument("--geometry", required=True, type=Path, help="geometry_pipeline_metadata_landmarks.pbtxt")
    parser.add_argument("-o", "--output", required=True, type=Path, help="the .task file to write")
    parser.add_argument("--license", type=Path, default=None, help="also write the wheel's licence (Apache-2.0) here")
    args = parser.parse_args(argv)
    try:
        data = build_bundle(args.wheel, args.geometry)
        write_bytes(args.output, data, force=True)
        if args.license is not None:
            write_bytes(args.license, read_wheel_members(args.wheel)[LICENSE_MEMBER], force=True)
    except (InputError, OSError) as exc:
        print(f"build_face_model: error: {exc}", file=sys.stderr)
        return 1
    print(f"wrote {args.output}: {len(data)} bytes, sha256 {hashlib.sha256(data).hexdigest()}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
