"""Speed and memory of ``bayeshead pose`` (bayeshead.video.estimate_head_pose) on one core.

usage::

    python benchmarks/bench_video.py                 # 480x360 clips of 2, 8, 32 and 64 s (~3 min on 2 cores)
    python benchmarks/bench_video.py --quick         # 2 and 4 s (~30 s)
    python benchmarks/bench_video.py --output DIR    # also write DIR/video_results.json

Each clip is the shipped CREMA-D clip 1001_DFA_NEU_XX.flv (480x360, 29.97 fps) played forwards
and backwards until it is long enough, encoded as MPEG-4 in a temporary folder. Every measurement
runs in a fresh Python process pinned to one CPU (``os.sched_setaffinity``), so that its peak
resident memory (``ru_maxrss``) is its own and MediaPipe's and FFmpeg's threads share one core.
Reported per clip: frames, the wall time of the whole call, the model's set-up time (measured
apart), frames per second with and without the set-up, and the peak RSS. The targets: at least
150 frames per second at 480x360 without the set-up, and a peak RSS that does not grow with the
length (frames are streamed).
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
REPO = HERE.parent
CLIP = REPO / "tests" / "data" / "crema_d" / "video" / "1001_DFA_NEU_XX.flv"
FPS_TARGET = 150.0


def _make_clip(path: Path, seconds: float) -> int:
    """A 480x360 MPEG-4 clip of about ``seconds`` s: the CREMA-D clip forwards, backwards, ..."""
    import av
    import numpy as np

    with av.open(str(CLIP)) as c:
        frames = [f.to_ndarray(format="rgb24") for f in c.decode(video=0)]
    cycle = frames + frames[-2:0:-1]
    n = int(round(seconds * 30))
    with av.open(str(path), mode="w") as out:
        s = out.add_stream("mpeg4", rate=30)
        s.width, s.height, s.pix_fmt = 480, 360, "yuv420p"
        s.options = {"qscale": "3"}
        for i in range(n):
            vf = av.VideoFrame.from_ndarray(np.ascontiguousarray(cycle[i % len(cycle)]), format="rgb24")
            vf.pts = i
            for p in s.encode(vf):
                out.mux(p)
        for p in s.encode():
            out.mux(p)
    return n


def _child(video: str) -> None:
    """Run in a fresh process on one core; print one JSON line."""
    import resource

    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})
    from bayeshead.video.pose import _Landmarker, default_face_model, estimate_head_pose

    t0 = time.perf_counter()
    with _Landmarker(default_face_model(), confidence=False):
        pass
    init_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    track = estimate_head_pose(video, progress=False)
    total_s = time.perf_counter() - t0
    print(json.dumps({
        "frames": track.n_frames, "total_s": total_s, "init_s": init_s,
        "max_rss_bytes": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024,
    }))


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="benchmarks/bench_video.py", description=__doc__.split("\n\n")[0])
    p.add_argument("--quick", action="store_true", help="short clips only (checks that it runs)")
    p.add_argument("--output", type=Path, default=None, metavar="DIR", help="write DIR/video_results.json")
    p.add_argument("--child", default=None, help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    if args.child:
        _child(args.child)
        return 0
    lengths = (2.0, 4.0) if args.quick else (2.0, 8.0, 32.0, 64.0)
    rows = []
    with tempfile.TemporaryDirectory(prefix="bayeshead-bench-video-") as tmp:
        for seconds in lengths:
            video = Path(tmp) / f"clip_{seconds:g}s.mp4"
            _make_clip(video, seconds)
            proc = subprocess.run([sys.executable, __file__, "--child", str(video)], capture_output=True, text=True, check=False)
            if proc.returncode != 0:
                print(proc.stderr[-2000:], file=sys.stderr)
                return 1
            r = json.loads(proc.stdout.strip().splitlines()[-1])
            r["seconds_of_video"] = seconds
            r["fps_total"] = r["frames"] / r["total_s"]
            r["fps_without_setup"] = r["frames"] / max(r["total_s"] - r["init_s"], 1e-9)
            rows.append(r)
            print(
                f"{seconds:5.0f} s  {r['frames']:5d} frames  total {r['total_s']:6.2f} s  set-up {r['init_s']:4.2f} s  "
                f"{r['fps_total']:6.1f} fps ({r['fps_without_setup']:6.1f} without set-up)  "
                f"peak RSS {r['max_rss_bytes'] / 2**20:6.0f} MiB",
                flush=True,
            )
    best = max(r["fps_without_setup"] for r in rows)
    growth = rows[-1]["max_rss_bytes"] - rows[0]["max_rss_bytes"]
    # an hour of 29.97 fps video on one core, at the longest clip's rate (set-up once per file)
    longest = rows[-1]
    hour_frames = 3600 * 30000 / 1001
    hour_s = hour_frames / longest["fps_without_setup"]
    print(f"an hour of video ({hour_frames:.0f} frames) on one core: about {hour_s / 60:.1f} min "
          f"({hour_s / 3600:.2f} h per hour of video; plus {longest['init_s']:.1f} s of set-up per file)")
    print(f"best {best:.0f} fps without set-up (target >= {FPS_TARGET:g}: {'met' if best >= FPS_TARGET else 'missed'}); "
          f"peak RSS grows by {growth / 2**20:.0f} MiB from {lengths[0]:g} s to {lengths[-1]:g} s; "
          f"load average at the end {os.getloadavg()[0]:.1f}")
    if args.output is not None:
        from bayeshead._io import write_text

        out = {"rows": rows, "fps_target": FPS_TARGET, "hour_of_video_minutes": hour_s / 60, "load_average_1_5_15": list(os.getloadavg()), "quick": args.quick}
        write_text(args.output / "video_results.json", json.dumps(out, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
