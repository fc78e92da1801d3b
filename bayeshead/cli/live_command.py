"""``bayeshead live MODEL --emotion E (--wav F | --stdin RATE | --mic [DEV])``: head motion while the speech comes in.

Registered by :func:`bayeshead.cli.commands.register` through :func:`register`.
Audio goes through :class:`bayeshead.live.HeadMotionStream` in blocks of
``--block-ms``; every block's new poses are written at once (CSV or JSON
lines, flushed) and, with ``--osc``, sent as VMC messages
(:mod:`bayeshead.live.vmc`).

Stopping: the end of the WAV or of stdin ends the utterance (the stream is
flushed, the last poses written). Ctrl-C, or a reader that closes the pipe,
stops at once: the poses written so far form a valid file (whole lines; with
``-o FILE`` the file is moved into place as usual).
"""
from __future__ import annotations

import argparse
import json
import os
import queue
import sys
import time
from pathlib import Path

import numpy as np

from bayeshead._errors import BayesheadError, InputError
from bayeshead.cli import _types as T
from bayeshead.cli.commands import _say

MAX_BLOCK_MS = 1000.0


_block_ms = T.float_in(0.0, MAX_BLOCK_MS, number="a block length in milliseconds", quantity="a block length",
                       unit=" ms", lo_open=True)


def _lookahead(text: str) -> float:
    from bayeshead.live.stream import MAX_LOOKAHEAD_S

    return T.float_in(0.0, MAX_LOOKAHEAD_S, number="seconds", quantity="seconds")(text)


def _position(text: str) -> tuple[float, float, float]:
    parts = text.split(",")
    try:
        values = tuple(float(p) for p in parts)
    except ValueError:
        values = ()
    if len(values) != 3 or not all(np.isfinite(values)):
        raise argparse.ArgumentTypeError(f"expected X,Y,Z in metres, got {text!r}")
    return values


def _osc(text: str) -> tuple[str, int]:
    from bayeshead.live.vmc import parse_address

    try:
        return parse_address(text)
    except InputError as exc:
        raise argparse.ArgumentTypeError(str(exc).removeprefix("--osc: ")) from None


# ----------------------------------------------------------------- sources
def _wav_blocks(path: Path, block_ms: float, realtime: bool):
    """(sample rate, generator of float blocks) of a WAV file, paced at real speed with ``realtime``.

    The file is read from disk a second at a time (:class:`~bayeshead.features.audio.WavStream`,
    the samples of :func:`~bayeshead.features.audio.load_audio`), so its length does not bound memory.
    """
    from bayeshead.features.audio import WavStream

    wav = WavStream(path)
    rate, total = int(wav.sample_rate), wav.n_samples
    n = max(1, int(round(rate * block_ms / 1000.0)))
    per_read = n * max(1, rate // n)  # about one second, whole blocks

    def gen():
        start = time.monotonic()
        for lo in range(0, total, per_read):
            chunk = wav.read(lo, lo + per_read)
            for j in range(0, chunk.size, n):
                if realtime:  # a block is available once its last sample has been "spoken"
                    wait = start + min(lo + j + n, total) / rate - time.monotonic()
                    if wait > 0:
                        time.sleep(wait)
                yield chunk[j:j + n]

    return rate, gen()


def _stdin_blocks(rate: int, block_ms: float):
    """Raw 16-bit little-endian mono PCM from stdin, in blocks."""
    n_bytes = 2 * max(1, int(round(rate * block_ms / 1000.0)))
    stream = sys.stdin.buffer

    def gen():
        pending = b""
        while True:
            chunk = stream.read1(n_bytes) if hasattr(stream, "read1") else stream.read(n_bytes)
            if not chunk:
                break
            pending += chunk
            whole = len(pending) - len(pending) % 2
            if whole:
                yield np.frombuffer(pending[:whole], dtype="<i2")
                pending = pending[whole:]
        if pending:
            import warnings

            from bayeshead._errors import BayesheadWarning

            warnings.warn("stdin: ended inside a sample (an odd number of bytes); the last byte was dropped",
                          BayesheadWarning, stacklevel=2)

    return rate, gen()


_MIC_ENDED = object()


def _mic_blocks(device, rate: int | None, block_ms: float):
    """Blocks from a microphone through sounddevice (the ``live`` extra).

    Ctrl-C ends it; so does the input stream finishing on its own (the device
    gone, PortAudio stopping it), which ends the utterance like the end of a file.
    """
    try:
        import sounddevice as sd
    except ImportError:
        raise BayesheadError("--mic needs sounddevice: pip install 'bayeshead[live]'") from None
    except OSError as exc:  # sounddevice imports, but the PortAudio library is missing
        raise BayesheadError(f"--mic: {exc}; install PortAudio (e.g. apt-get install libportaudio2)") from None
    dev = None if device in (None, "") else (int(device) if str(device).isdigit() else device)
    try:
        info = sd.query_devices(dev, "input")
    except (ValueError, sd.PortAudioError) as exc:
        raise InputError(f"--mic: no input device {device!r} ({exc})") from None
    rate = int(rate or info["default_samplerate"])
    n = max(1, int(round(rate * block_ms / 1000.0)))
    q: queue.Queue = queue.Queue()

    def callback(indata, frames, time_info, status):  # runs in PortAudio's thread
        if status:
            q.put(status)
        q.put(indata[:, 0].copy())

    def gen():
        with sd.InputStream(device=dev, channels=1, samplerate=rate, blocksize=n, dtype="float32", callback=callback,
                            finished_callback=lambda: q.put(_MIC_ENDED)):
            _say(f"[live] listening on {info['name']} at {rate} Hz; Ctrl-C stops")
            while True:
                item = q.get()
                if item is _MIC_ENDED:
                    _say("[live] the input stream ended")
                    return
                if isinstance(item, np.ndarray):
                    yield item
                else:
                    import warnings

                    from bayeshead._errors import BayesheadWarning

                    warnings.warn(f"--mic: {item}", BayesheadWarning, stacklevel=2)

    return rate, gen()


# ------------------------------------------------------------------- sinks
class _Writer:
    """Poses as CSV (``time,pitch,yaw,roll``) or JSON lines, one flush per block."""

    def __init__(self, fh, fmt: str):
        self.fh, self.fmt, self.n = fh, fmt, 0
        if fmt == "csv":
            fh.write("time,pitch,yaw,roll\n")
            fh.flush()

    def write(self, times, angles) -> None:
        if len(times) == 0:
            return
        if self.fmt == "csv":
            text = "".join(f"{t:.6f},{a[0]:.6f},{a[1]:.6f},{a[2]:.6f}\n" for t, a in zip(times, angles))
        else:
            text = "".join(
                json.dumps({"time": round(float(t), 6), "pitch": round(float(a[0]), 6), "yaw": round(float(a[1]), 6),
                            "roll": round(float(a[2]), 6)}) + "\n"
                for t, a in zip(times, angles)
            )
        self.fh.write(text)  # whole lines only: a stop between blocks leaves a valid file
        self.fh.flush()
        self.n += len(times)


def _silence_stdout() -> None:
    """After a broken pipe: point stdout at /dev/null so Python's exit flush does not fail again."""
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, sys.stdout.fileno())
    os.close(devnull)


# ----------------------------------------------------------------- command
COMPENSATION_FILE = "stream_compensation.json"


def _folder_compensation(model_dir: Path, model, lookahead, rate: int, praat_frames: int):
    """The model folder's stream compensation if it was measured at this lookahead and ``praat_frames``, else
    None (with a note)."""
    from bayeshead.live import load_compensation
    from bayeshead.live.stream import stream_lag

    path = Path(model_dir) / COMPENSATION_FILE
    if not path.exists():
        return None
    comp = load_compensation(path)
    lag = stream_lag(model, rate, lookahead)[0]
    if comp.lag != lag:
        _say(f"[live] {path} was measured at a lookahead of {comp.lag} frames, not {lag}: not applied "
             "(run 'bayeshead compensate' with this --lookahead)")
        return None
    if comp.praat_frames != praat_frames:
        _say(f"[live] {path} was {comp.describe_praat()}, not with {praat_frames}: not applied "
             "(run 'bayeshead compensate --force' with this --praat-frames)")
        return None
    return comp


def cmd_compensate(args) -> int:
    import tempfile

    from bayeshead._errors import InputError
    from bayeshead.cli.commands import _check_new, _load_model
    from bayeshead.data.corpus import load_corpus
    from bayeshead.live import fit_compensation
    from bayeshead.synthetic.audio import write_corpus_wavs

    model = _load_model(args.model)
    target = args.model / COMPENSATION_FILE
    if target.exists() and not args.force:
        raise InputError(f"{target}: the model already has a stream compensation; use --force to replace it")
    _check_new(target, True)  # the folder must be writable before the work
    corpus = load_corpus(args.corpus)
    model.check_training_utterances(corpus)
    train = set(model.train_ids_)
    picked, per = [], {}
    for u in corpus:
        if u.utterance_id in train and u.emotion in model.emotions_ and per.get(u.emotion, 0) < args.sentences:
            picked.append(u)
            per[u.emotion] = per.get(u.emotion, 0) + 1
    if not picked:
        raise InputError(f"{args.corpus}: holds none of the model's training sentences; use the corpus it was fitted on")
    _say(f"[compensate] {len(picked)} training sentences ({', '.join(f'{e} {n}' for e, n in per.items())})")
    with tempfile.TemporaryDirectory(prefix="bayeshead-compensate-") as tmp:
        if all(u.audio for u in picked):
            items = [(u.audio, u.emotion) for u in picked]
        else:  # speech rendered from the prosody (the synthetic corpora have no audio)
            _say("[compensate] the corpus has no audio for them: rendering speech from their prosody")
            sub = corpus.select(ids=[u.utterance_id for u in picked])
            items = [(u.audio, u.emotion) for u in write_corpus_wavs(sub, tmp, rng=args.seed)]
        comp = fit_compensation(model, items, lookahead=args.lookahead, praat_frames=args.praat_frames,
                                progress=_say if sys.stderr.isatty() else None)
    print(f"stream compensation at a lookahead of {comp.lag} frames ({comp.lag / 60:.3f} s), {comp.praat_frames} "
          "frame(s) per Praat run: gains on the base pose")
    print(f"{'emotion':<10} {'n':>3} {'pitch':>7} {'yaw':>7} {'roll':>7}")
    for e, g in comp.gains.items():
        print(f"{e:<10} {comp.n_sentences[e]:>3} {g[0]:>7.3f} {g[1]:>7.3f} {g[2]:>7.3f}")
    comp.save(target)
    _say(f"[compensate] stored in {target}; 'bayeshead live' applies it at this lookahead and --praat-frames")
    return 0


def cmd_live(args) -> int:
    from bayeshead._io import atomic_path
    from bayeshead.cli.commands import _check_new, _emotion_option, _load_model, load_model_calibration
    from bayeshead.cli._synth_outputs import user_gains
    from bayeshead.live import HeadMotionStream

    emotion = _emotion_option(args.emotion, "--emotion")
    to_stdout = (args.output is None and args.osc is None) or str(args.output) == "-"
    out_path = None if args.output is None or str(args.output) == "-" else args.output
    _check_new(out_path, args.force)
    sender = None
    if args.osc is not None:
        from bayeshead.live.vmc import VMCSender

        sender = VMCSender(*args.osc, head_position=args.osc_head_position)
    model = _load_model(args.model)
    calibration = None
    if not args.uncalibrated and args.alpha is None:
        calibration = load_model_calibration(args.model, model)

    if args.wav is not None:
        rate, blocks = _wav_blocks(args.wav, args.block_ms, args.realtime)
        source = str(args.wav)
    elif args.stdin is not None:
        rate, blocks = _stdin_blocks(args.stdin, args.block_ms)
        source = f"stdin ({args.stdin} Hz s16le)"
    else:
        rate, blocks = _mic_blocks(args.mic, args.rate, args.block_ms)
        source = "microphone"
    stream = HeadMotionStream(
        model, emotion, sample_rate=rate, lookahead=args.lookahead, mode=args.mode, alpha=args.alpha,
        calibration=calibration, gains=user_gains(args), sex=args.sex, pitch_floor=args.pitch_floor,
        pitch_ceiling=args.pitch_ceiling, rng=args.seed, praat_frames=args.praat_frames,
        compensation=None if args.uncompensated else _folder_compensation(args.model, model, args.lookahead, rate,
                                                                          args.praat_frames),
    )
    _say(
        f"[live] {emotion} from {source}: lookahead {args.lookahead if args.lookahead is not None else 'default'}, "
        f"delay {stream.delay * 1000:.0f} ms, mode {args.mode}, seed {args.seed}"
        + ("; compensated" if stream.compensation is not None else "")
        + (f"; VMC to {sender.host}:{sender.port}" if sender else "")
    )

    def run(fh) -> str:
        writer = _Writer(fh, args.format) if fh is not None else None
        costs = []

        def emit(poses) -> None:
            if writer is not None:
                writer.write(poses.times, poses.angles)
            if sender is not None and len(poses.times):
                sender.send(poses.times, poses.angles)

        stop = "end of input"
        try:
            for block in blocks:
                t0 = time.perf_counter()
                poses = stream.push(block)
                costs.append(time.perf_counter() - t0)
                emit(poses)
            emit(stream.flush())
        except KeyboardInterrupt:
            stop = "Ctrl-C"
        except BrokenPipeError:
            _silence_stdout()
            stop = "output closed"
        n = stream.frames_out
        cost = (f", compute per block median {np.median(costs) * 1e3:.2f} ms, p99 {np.percentile(costs, 99) * 1e3:.2f} ms"
                if costs else "")
        refused = f"; {sender.n_refused} VMC message(s) refused (no receiver listening?)" if sender and sender.n_refused else ""
        _say(f"[live] stopped ({stop}): {n} poses ({n / 120:.2f} s){cost}{refused}")
        return stop

    try:
        if out_path is not None:
            with atomic_path(out_path, force=args.force) as tmp:
                with open(tmp, "w", encoding="utf-8", newline="") as fh:
                    stop = run(fh)
            _say(f"[live] wrote {out_path}")
        else:
            stop = run(sys.stdout if to_stdout else None)
    finally:
        if sender is not None:
            sender.close()
    return 130 if stop == "Ctrl-C" and args.mic is None else 0


def register(sub) -> None:
    """Add ``live`` to the top-level sub-commands."""
    from bayeshead.cli import _synth_outputs as O
    from bayeshead.live._prosody import PRAAT_FRAME_CHOICES, PRAAT_FRAMES
    from bayeshead.live.vmc import DEFAULT_HEAD_POSITION, DEFAULT_PORT

    p = sub.add_parser(
        "live", help="head motion while the speech comes in (WAV, raw PCM on stdin, or a microphone); CSV/JSONL and VMC over OSC",
        description="Stream speech into head motion with a bounded delay. Poses are written as they are produced.",
    )
    p.add_argument("model", type=Path, help="model folder from 'bayeshead fit'")
    p.add_argument("--emotion", required=True, help="emotion of the head motion (neutral, sadness, happiness, anger)")
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--wav", type=Path, help="speech WAV file (as fast as possible, or at real speed with --realtime)")
    src.add_argument("--stdin", type=T.bounded_int(1000, 384000), metavar="RATE",
                     help="raw 16-bit little-endian mono PCM on stdin at RATE Hz")
    src.add_argument("--mic", nargs="?", const="", default=None, metavar="DEVICE",
                     help="record from a microphone (default device, or a name/index; needs bayeshead[live])")
    p.add_argument("--rate", type=T.bounded_int(1000, 384000), default=None, help="--mic sample rate (default: the device's)")
    p.add_argument("--realtime", action="store_true", help="--wav: feed the audio at real speed")
    p.add_argument("--block-ms", type=_block_ms, default=10.0, metavar="MS", help="audio block length in ms (default 10)")
    p.add_argument("--lookahead", type=_lookahead, default=None, metavar="S",
                   help="seconds of speech the decoder waits for before a pose is final, in [0, 2]; adds to the delay "
                   "(default: the largest that keeps the delay within 250 ms, 0 for the default method)")
    p.add_argument("--praat-frames", type=int, choices=PRAAT_FRAME_CHOICES, default=PRAAT_FRAMES, metavar="N",
                   help="60 Hz frames made final per Praat run, 1 or 2: 2 needs about 40 %% less compute, 1 agrees a little "
                   f"better with 'synth --wav'; the delay is the same (default {PRAAT_FRAMES})")
    p.add_argument("--mode", choices=("map", "posterior"), default="map",
                   help="map: the most probable motion; posterior: one sampled take (default map)")
    p.add_argument("--alpha", type=T.nonneg_float, default=None, help="noise attenuation (default: the model's, or a calibration draw)")
    p.add_argument("--uncalibrated", action="store_true", help="ignore the model's calibration posterior")
    p.add_argument("--uncompensated", action="store_true",
                   help=f"ignore the model folder's {COMPENSATION_FILE} (from 'bayeshead compensate')")
    p.add_argument("--seed", type=T.seed, default=0, help="random seed (default 0)")
    O.add_gain_arguments(p)
    p.add_argument("--sex", choices=("female", "male"), default=None, help="pitch range of the speaker (default 75-500 Hz)")
    p.add_argument("--pitch-floor", type=T.positive_float, default=None, metavar="HZ", help="lowest F0 of the speaker")
    p.add_argument("--pitch-ceiling", type=T.positive_float, default=None, metavar="HZ", help="highest F0 of the speaker")
    p.add_argument("--osc", type=_osc, default=None, metavar="HOST:PORT",
                   help=f"send the poses as VMC messages (OSC over UDP) to a Performer, e.g. 127.0.0.1:{DEFAULT_PORT}")
    p.add_argument("--osc-head-position", type=_position, default=DEFAULT_HEAD_POSITION, metavar="X,Y,Z",
                   help="local position of the Head bone sent with VMC, metres in Unity's frame "
                   f"(default {','.join(f'{v:g}' for v in DEFAULT_HEAD_POSITION)})")
    p.add_argument("--format", choices=("csv", "jsonl"), default="csv", help="output format (default csv)")
    p.add_argument("-o", "--output", type=Path, default=None, metavar="FILE",
                   help="write the poses here ('-': stdout; default stdout, or nothing with --osc)")
    p.add_argument("--force", action="store_true", help="overwrite an existing output file")
    p.set_defaults(func=cmd_live, parser=p)

    p = sub.add_parser(
        "compensate", help="measure the gains that bring the live stream's amplitude to the offline one",
        description="Run the live stream and 'synth --wav' on the model's training speech (no noise) and store, per "
        f"emotion and angle, the gain that scales the stream's base pose to the offline amplitude, as {COMPENSATION_FILE} "
        "in the model folder. 'bayeshead live' applies it at the lookahead and --praat-frames it was measured at.",
    )
    p.add_argument("model", type=Path, help="model folder (the gains are stored in it)")
    p.add_argument("corpus", type=Path, help="corpus with the model's training sentences (their audio, or their prosody "
                   "rendered as speech when the corpus has no audio)")
    p.add_argument("--lookahead", type=_lookahead, default=None, metavar="S",
                   help="the stream's lookahead in seconds (default: the stream's default)")
    p.add_argument("--praat-frames", type=int, choices=PRAAT_FRAME_CHOICES, default=PRAAT_FRAMES, metavar="N",
                   help=f"the stream's 60 Hz frames per Praat run, 1 or 2 (default {PRAAT_FRAMES})")
    p.add_argument("--sentences", type=T.bounded_int(2, 100000), default=30, metavar="N",
                   help="training sentences per emotion (default 30)")
    p.add_argument("--seed", type=T.seed, default=0, help="seed of the rendered speech (default 0)")
    p.add_argument("--force", action="store_true", help="replace an existing stream compensation")
    p.set_defaults(func=cmd_compensate)
