"""The corpus data model: :class:`Utterance`, :class:`Corpus`, and the corpus file.

An utterance is one sentence spoken with one emotion: head rotation at
:data:`MOTION_RATE` (120 Hz) as Euler angles in degrees (convention in
:mod:`bayeshead.geometry.rotations`), prosody at :data:`PROSODY_RATE` (60 Hz)
with the features :data:`PROSODY_FEATURES`, an optional audio path and
optional 3-D facial markers.

The corpus file is netCDF-4 (HDF5) written through xarray and h5netcdf. The
utterances are ragged, so frames of all utterances are concatenated along one
dimension and each utterance stores its length:

=================  =============================  =========================
variable           dims                           meaning
=================  =============================  =========================
utterance_id       (utterance,)                   unique id (str)
emotion            (utterance,)                   canonical emotion (str)
speaker            (utterance,)                   speaker id (str)
sentence           (utterance,)                   sentence id (str)
audio              (utterance,)                   audio path or "" (str)
motion_length      (utterance,)                   frames at 120 Hz (int64)
prosody_length     (utterance,)                   frames at 60 Hz (int64)
marker_length      (utterance,)                   marker frames (int64)
motion             (motion_frame, angle)          degrees (float64)
prosody            (prosody_frame, feature)       see PROSODY_UNITS
markers            (marker_frame, marker, axis)   marker positions, NaN if
                                                  missing (float64)
=================  =============================  =========================

Global attributes ``bayeshead_file = "corpus"`` and ``format_version``
identify the file; anything else is rejected on load.
"""
from __future__ import annotations

import dataclasses
import os
from collections.abc import Iterable, Iterator, Sequence
from pathlib import Path

import numpy as np

from bayeshead._errors import FileFormatError, InputError
from bayeshead._random import as_generator
from bayeshead.data.emotions import EMOTIONS, normalize_emotion
from bayeshead.geometry.rotations import ANGLE_NAMES

MOTION_RATE = 120
"""Head-motion frame rate in Hz."""
PROSODY_RATE = 60
"""Prosody frame rate in Hz."""
PROSODY_FEATURES = ("f0", "energy", "df0", "denergy", "ddf0", "ddenergy")
"""Names of the prosodic features, in storage order."""
PROSODY_UNITS = ("Hz", "dB", "Hz/s", "dB/s", "Hz/s^2", "dB/s^2")
"""Units of the prosodic features: F0 in Hz, RMS energy in dB re full scale
(20 log10 of the RMS of the waveform in [-1, 1], 25 ms windows)."""

CORPUS_FORMAT_VERSION = 1
_FILE_KIND = "corpus"


def _frozen_array(a, *, name: str, dims: int, last: int | None, where: str) -> np.ndarray:
    arr = np.array(a, dtype=np.float64, copy=True)
    if arr.ndim != dims or (last is not None and arr.shape[-1] != last):
        want = f"(T, {last})" if dims == 2 else f"{dims}-D"
        raise InputError(f"{where}: {name} must have shape {want}, got {arr.shape}")
    arr.setflags(write=False)
    return arr


@dataclasses.dataclass(frozen=True, eq=False)
class Utterance:
    """One sentence spoken with one emotion.

    Parameters
    ----------
    utterance_id : str
        Unique id within a corpus.
    emotion : str
        Emotion label (aliases accepted, stored canonical).
    motion : array_like, shape (T, 3)
        Head rotation (pitch, yaw, roll) in degrees at 120 Hz, finite.
    prosody : array_like, shape (T', 6), optional
        Prosody at 60 Hz with :data:`PROSODY_FEATURES`; empty ``(0, 6)`` if not
        extracted yet.
    speaker, sentence : str
        Speaker and sentence ids (default: ``"unknown"`` and the utterance id).
    audio : str or path, optional
        Path to the utterance's WAV file (made absolute).
    markers : array_like, shape (T_m, n_markers, 3), optional
        3-D facial marker positions (NaN where a marker is missing).
    """

    utterance_id: str
    emotion: str
    motion: np.ndarray
    prosody: np.ndarray | None = None
    speaker: str = "unknown"
    sentence: str | None = None
    audio: str | None = None
    markers: np.ndarray | None = None

    def __post_init__(self):
        uid = str(self.utterance_id)
        if not uid or uid != uid.strip():
            raise InputError(f"utterance_id: expected a non-empty id without surrounding spaces, got {uid!r}")
        where = f"utterance {uid}"
        set_ = object.__setattr__
        set_(self, "utterance_id", uid)
        set_(self, "emotion", normalize_emotion(self.emotion, where=f"{where}: emotion"))
        motion = _frozen_array(self.motion, name="motion", dims=2, last=3, where=where)
        if not np.all(np.isfinite(motion)):
            raise InputError(f"{where}: motion has NaN or inf values; expected finite degrees")
        set_(self, "motion", motion)
        prosody = np.empty((0, len(PROSODY_FEATURES))) if self.prosody is None else self.prosody
        prosody = _frozen_array(prosody, name="prosody", dims=2, last=len(PROSODY_FEATURES), where=where)
        if not np.all(np.isfinite(prosody)):
            raise InputError(f"{where}: prosody has NaN or inf values")
        set_(self, "prosody", prosody)
        set_(self, "speaker", str(self.speaker))
        set_(self, "sentence", uid if self.sentence is None else str(self.sentence))
        audio = None if self.audio in (None, "") else os.path.abspath(os.fspath(self.audio))
        set_(self, "audio", audio)
        if self.markers is not None:
            markers = _frozen_array(self.markers, name="markers", dims=3, last=3, where=where)
            set_(self, "markers", markers)

    @property
    def duration(self) -> float:
        """Duration of the head motion in seconds."""
        return self.motion.shape[0] / MOTION_RATE

    @property
    def has_prosody(self) -> bool:
        return self.prosody.shape[0] > 0

    def replace(self, **changes) -> "Utterance":
        """A copy with some fields changed (like :func:`dataclasses.replace`)."""
        return dataclasses.replace(self, **changes)

    def __eq__(self, other) -> bool:
        if not isinstance(other, Utterance):
            return NotImplemented
        same_markers = (self.markers is None and other.markers is None) or (
            self.markers is not None
            and other.markers is not None
            and np.array_equal(self.markers, other.markers, equal_nan=True)
        )
        return (
            self.utterance_id == other.utterance_id
            and self.emotion == other.emotion
            and self.speaker == other.speaker
            and self.sentence == other.sentence
            and self.audio == other.audio
            and np.array_equal(self.motion, other.motion)
            and np.array_equal(self.prosody, other.prosody)
            and same_markers
        )

    __hash__ = None


class Corpus(Sequence):
    """An ordered collection of :class:`Utterance` with unique ids.

    Parameters
    ----------
    utterances : iterable of Utterance
    name : str
        A label for summaries and reports.
    """

    def __init__(self, utterances: Iterable[Utterance], *, name: str = "corpus"):
        self._utts = tuple(utterances)
        self.name = str(name)
        seen: dict[str, int] = {}
        for i, u in enumerate(self._utts):
            if not isinstance(u, Utterance):
                raise InputError(f"utterances[{i}]: expected an Utterance, got {type(u).__name__}")
            if u.utterance_id in seen:
                raise InputError(f"utterance_id {u.utterance_id!r} appears twice (items {seen[u.utterance_id]} and {i})")
            seen[u.utterance_id] = i
        self._index = seen

    # Sequence protocol -------------------------------------------------
    def __len__(self) -> int:
        return len(self._utts)

    def __getitem__(self, key):
        if isinstance(key, str):
            try:
                return self._utts[self._index[key]]
            except KeyError:
                raise KeyError(f"no utterance with id {key!r} in {self.name}") from None
        if isinstance(key, slice):
            return Corpus(self._utts[key], name=self.name)
        return self._utts[key]

    def __iter__(self) -> Iterator[Utterance]:
        return iter(self._utts)

    def __contains__(self, key) -> bool:
        if isinstance(key, str):
            return key in self._index
        return key in self._utts

    def __eq__(self, other) -> bool:
        if not isinstance(other, Corpus):
            return NotImplemented
        return len(self) == len(other) and all(a == b for a, b in zip(self, other))

    __hash__ = None

    def __repr__(self) -> str:
        counts = ", ".join(f"{e}={n}" for e, n in self.counts().items())
        return f"Corpus({self.name!r}, {len(self)} utterances: {counts})"

    # Views -------------------------------------------------------------
    @property
    def ids(self) -> list[str]:
        return [u.utterance_id for u in self._utts]

    @property
    def emotions(self) -> list[str]:
        """Emotions present, in the package order :data:`EMOTIONS`."""
        present = {u.emotion for u in self._utts}
        return [e for e in EMOTIONS if e in present]

    @property
    def speakers(self) -> list[str]:
        return sorted({u.speaker for u in self._utts})

    @property
    def sentences(self) -> list[str]:
        return sorted({u.sentence for u in self._utts})

    @property
    def has_prosody(self) -> bool:
        """True when every utterance has prosody."""
        return len(self) > 0 and all(u.has_prosody for u in self._utts)

    def counts(self) -> dict[str, int]:
        """Number of utterances per emotion."""
        return {e: sum(u.emotion == e for u in self._utts) for e in self.emotions}

    def select(self, *, emotion=None, speaker=None, sentence=None, ids=None) -> "Corpus":
        """Utterances matching every given criterion (each a value or a collection)."""

        def as_set(v, norm=None):
            if v is None:
                return None
            vals = [v] if isinstance(v, str) else list(v)
            return {norm(x) for x in vals} if norm else {str(x) for x in vals}

        emo = as_set(emotion, lambda x: normalize_emotion(x, where="select(emotion=...)"))
        spk, sen, idset = as_set(speaker), as_set(sentence), as_set(ids)
        keep = [
            u
            for u in self._utts
            if (emo is None or u.emotion in emo)
            and (spk is None or u.speaker in spk)
            and (sen is None or u.sentence in sen)
            and (idset is None or u.utterance_id in idset)
        ]
        return Corpus(keep, name=self.name)

    def split(self, *, test_fraction: float = 0.25, rng=0) -> tuple["Corpus", "Corpus"]:
        """Train/test split by sentence: all renditions of a sentence fall on one side.

        Parameters
        ----------
        test_fraction : float in (0, 1)
            Fraction of sentences held out (rounded, at least one of each side
            when there are two or more sentences).
        rng : Generator, int or None
            Seed of the shuffle; the same seed gives the same split.
        """
        if not 0.0 < float(test_fraction) < 1.0:
            raise InputError(f"test_fraction: expected a number in (0, 1), got {test_fraction}")
        sentences = self.sentences
        if len(sentences) < 2:
            raise InputError(f"split: need at least 2 distinct sentences, got {len(sentences)}")
        order = as_generator(rng).permutation(len(sentences))
        n_test = int(round(test_fraction * len(sentences)))
        n_test = min(max(n_test, 1), len(sentences) - 1)
        test = {sentences[i] for i in order[:n_test]}
        train_c = Corpus([u for u in self._utts if u.sentence not in test], name=f"{self.name}[train]")
        test_c = Corpus([u for u in self._utts if u.sentence in test], name=f"{self.name}[test]")
        return train_c, test_c

    def summary(self) -> dict:
        """A JSON-ready summary: counts, durations, what is present."""
        durations = np.array([u.duration for u in self._utts]) if len(self) else np.zeros(0)
        per = {}
        for e in self.emotions:
            sub = [u for u in self._utts if u.emotion == e]
            d = np.array([u.duration for u in sub])
            per[e] = {
                "utterances": len(sub),
                "seconds": round(float(d.sum()), 3),
                "mean_seconds": round(float(d.mean()), 3),
            }
        return {
            "name": self.name,
            "utterances": len(self),
            "emotions": per,
            "speakers": self.speakers,
            "sentences": len(self.sentences),
            "total_seconds": round(float(durations.sum()), 3),
            "with_prosody": sum(u.has_prosody for u in self._utts),
            "with_audio": sum(u.audio is not None for u in self._utts),
            "with_markers": sum(u.markers is not None for u in self._utts),
            "motion_rate_hz": MOTION_RATE,
            "prosody_rate_hz": PROSODY_RATE,
        }

    def format_summary(self) -> str:
        """Human-readable multi-line summary."""
        s = self.summary()
        lines = [
            f"corpus {s['name']}: {s['utterances']} utterances, {s['sentences']} sentences, "
            f"{len(s['speakers'])} speaker(s), {s['total_seconds']:.1f} s of head motion",
            f"  prosody: {s['with_prosody']}/{s['utterances']}   audio: {s['with_audio']}/{s['utterances']}   "
            f"markers: {s['with_markers']}/{s['utterances']}",
            f"  {'emotion':<10} {'utterances':>10} {'seconds':>9} {'mean s':>7}",
        ]
        for e, d in s["emotions"].items():
            lines.append(f"  {e:<10} {d['utterances']:>10} {d['seconds']:>9.1f} {d['mean_seconds']:>7.2f}")
        return "\n".join(lines)


# ----------------------------------------------------------------------------
# File format
# ----------------------------------------------------------------------------
_STR_VARS = ("utterance_id", "emotion", "speaker", "sentence", "audio")
_LEN_VARS = ("motion_length", "prosody_length", "marker_length")
_EXPECTED_VARS = set(_STR_VARS) | set(_LEN_VARS) | {"motion", "prosody", "markers"}


def _audio_for_file(audio: str | None, folder: Path) -> str:
    """Store audio paths under the corpus file's folder relative to it."""
    if audio is None:
        return ""
    rel = os.path.relpath(audio, os.path.abspath(folder))
    return audio if rel.startswith("..") else Path(rel).as_posix()


def _audio_from_file(stored: str, folder: Path) -> str | None:
    if stored == "":
        return None
    return os.path.abspath(os.path.join(folder, stored))


def corpus_to_dataset(corpus: Corpus, *, folder: Path | None = None):
    """The corpus as an :class:`xarray.Dataset` in the file layout (see module doc)."""
    import xarray as xr

    from bayeshead import __version__

    folder = Path(".") if folder is None else Path(folder)
    utts = list(corpus)
    n_feat = len(PROSODY_FEATURES)
    motion = np.concatenate([u.motion for u in utts]) if utts else np.zeros((0, 3))
    prosody = np.concatenate([u.prosody for u in utts]) if utts else np.zeros((0, n_feat))
    n_markers = {u.markers.shape[1] for u in utts if u.markers is not None}
    if len(n_markers) > 1:
        raise InputError(f"markers: every utterance must have the same number of markers, got {sorted(n_markers)}")
    data = {
        "utterance_id": ("utterance", np.array([u.utterance_id for u in utts], dtype=object)),
        "emotion": ("utterance", np.array([u.emotion for u in utts], dtype=object)),
        "speaker": ("utterance", np.array([u.speaker for u in utts], dtype=object)),
        "sentence": ("utterance", np.array([u.sentence for u in utts], dtype=object)),
        "audio": ("utterance", np.array([_audio_for_file(u.audio, folder) for u in utts], dtype=object)),
        "motion_length": ("utterance", np.array([u.motion.shape[0] for u in utts], dtype=np.int64)),
        "prosody_length": ("utterance", np.array([u.prosody.shape[0] for u in utts], dtype=np.int64)),
        "marker_length": (
            "utterance",
            np.array([0 if u.markers is None else u.markers.shape[0] for u in utts], dtype=np.int64),
        ),
        "motion": (("motion_frame", "angle"), motion),
        "prosody": (("prosody_frame", "feature"), prosody),
    }
    if n_markers:
        data["markers"] = (
            ("marker_frame", "marker", "axis"),
            np.concatenate([u.markers for u in utts if u.markers is not None]),
        )
    ds = xr.Dataset(
        data,
        coords={"angle": list(ANGLE_NAMES), "feature": list(PROSODY_FEATURES)},
        attrs={
            "bayeshead_file": _FILE_KIND,
            "format_version": CORPUS_FORMAT_VERSION,
            "bayeshead_version": __version__,
            "name": corpus.name,
            "motion_rate_hz": MOTION_RATE,
            "prosody_rate_hz": PROSODY_RATE,
            "rotation_convention": "intrinsic XYZ: R = Rx(pitch) Ry(yaw) Rz(roll), degrees",
            "prosody_units": ",".join(PROSODY_UNITS),
        },
    )
    return ds


def save_corpus(corpus: Corpus, path, *, force: bool = True) -> Path:
    """Write ``corpus`` to a netCDF file atomically (temp file, then rename).

    Relative audio paths, and absolute ones under the file's folder, are stored
    relative to that folder.
    """
    from bayeshead._io import atomic_path, check_output_file, write_bytes

    path = check_output_file(path, force=force)
    ds = corpus_to_dataset(corpus, folder=path.parent)
    encoding = {name: {"zlib": True, "complevel": 4} for name in ("motion", "prosody", "markers") if name in ds}
    try:
        # In memory first: HDF5 handles a failing disk write (full disk) badly, with
        # tracebacks from finalisers or a crash; a plain Python write fails cleanly.
        data = ds.to_netcdf(engine="h5netcdf", encoding=encoding, invalid_netcdf=False)
    except ValueError:  # xarray before 2025 writes netCDF-4 bytes only through a file
        data = None
    if data is not None:
        write_bytes(path, data, force=force)
        return path
    with atomic_path(path, force=force) as tmp:
        ds.to_netcdf(tmp, engine="h5netcdf", encoding=encoding, invalid_netcdf=False)
    return path


def load_corpus(path) -> Corpus:
    """Read a corpus file written by :func:`save_corpus`.

    Raises
    ------
    FileFormatError
        If the file is missing, not netCDF/HDF5, not a bayeshead corpus, of
        another format version, or internally inconsistent.
    """
    import xarray as xr

    path = Path(path)
    if path.is_dir():
        raise FileFormatError(f"{path}: is a folder; expected a corpus file (.nc)")
    if not path.is_file():
        raise FileFormatError(f"{path}: no such corpus file")
    if path.stat().st_size == 0:
        raise FileFormatError(f"{path}: file is empty; expected a bayeshead corpus (netCDF)")
    try:
        with xr.open_dataset(path, engine="h5netcdf", decode_cf=False, mask_and_scale=False) as ds:
            ds = ds.load()
    except Exception as exc:  # h5py/h5netcdf raise OSError, ValueError, KeyError, ...
        raise FileFormatError(f"{path}: not a readable netCDF corpus file ({type(exc).__name__}: {exc})") from None
    return dataset_to_corpus(ds, source=path)


def dataset_to_corpus(ds, *, source="dataset") -> Corpus:
    """Validate a dataset in the file layout and build the :class:`Corpus`."""
    kind = ds.attrs.get("bayeshead_file")
    if kind != _FILE_KIND:
        raise FileFormatError(f"{source}: not a bayeshead corpus file (bayeshead_file={kind!r})")
    version = ds.attrs.get("format_version")
    try:
        version = int(version)
    except (TypeError, ValueError):
        raise FileFormatError(f"{source}: format_version {version!r} is not an integer") from None
    if version != CORPUS_FORMAT_VERSION:
        raise FileFormatError(
            f"{source}: corpus format version {version}; this bayeshead reads version {CORPUS_FORMAT_VERSION}"
        )
    names = set(ds.data_vars)
    unexpected = names - _EXPECTED_VARS
    if unexpected:
        raise FileFormatError(f"{source}: unexpected variable(s) {sorted(unexpected)} in corpus file")
    missing = (_EXPECTED_VARS - {"markers"}) - names
    if missing:
        raise FileFormatError(f"{source}: corpus file lacks variable(s) {sorted(missing)}")
    n = ds.sizes.get("utterance", 0)
    try:
        strs = {k: [str(x) for x in np.asarray(ds[k].values).tolist()] for k in _STR_VARS}
        lens = {k: np.asarray(ds[k].values).astype(np.int64) for k in _LEN_VARS}
        motion = np.asarray(ds["motion"].values, dtype=np.float64)
        prosody = np.asarray(ds["prosody"].values, dtype=np.float64)
        markers = np.asarray(ds["markers"].values, dtype=np.float64) if "markers" in ds else None
    except (TypeError, ValueError) as exc:
        raise FileFormatError(f"{source}: corpus variables have unexpected types ({exc})") from None
    for k, v in list(strs.items()) + list(lens.items()):
        if len(v) != n:
            raise FileFormatError(f"{source}: variable {k} has {len(v)} entries, expected {n}")
    checks = [("motion_length", motion, 3), ("prosody_length", prosody, len(PROSODY_FEATURES))]
    for k, arr, width in checks:
        if arr.ndim != 2 or arr.shape[1] != width:
            raise FileFormatError(f"{source}: {k[:-7]} has shape {arr.shape}, expected (frames, {width})")
        if np.any(lens[k] < 0) or lens[k].sum() != arr.shape[0]:
            raise FileFormatError(f"{source}: {k} sums to {lens[k].sum()} but {k[:-7]} has {arr.shape[0]} frames")
    if markers is not None and (markers.ndim != 3 or lens["marker_length"].sum() != markers.shape[0]):
        raise FileFormatError(f"{source}: markers do not match marker_length")
    if markers is None and lens["marker_length"].sum() != 0:
        raise FileFormatError(f"{source}: marker_length is non-zero but the file has no markers")
    folder = Path(source).parent if isinstance(source, (str, os.PathLike)) else Path(".")
    m_off = np.concatenate([[0], np.cumsum(lens["motion_length"])])
    p_off = np.concatenate([[0], np.cumsum(lens["prosody_length"])])
    k_off = np.concatenate([[0], np.cumsum(lens["marker_length"])])
    utts = []
    for i in range(n):
        mk = None
        if lens["marker_length"][i] > 0:
            mk = markers[k_off[i] : k_off[i + 1]]
        try:
            utts.append(
                Utterance(
                    utterance_id=strs["utterance_id"][i],
                    emotion=strs["emotion"][i],
                    speaker=strs["speaker"][i],
                    sentence=strs["sentence"][i],
                    audio=_audio_from_file(strs["audio"][i], folder),
                    motion=motion[m_off[i] : m_off[i + 1]],
                    prosody=prosody[p_off[i] : p_off[i + 1]],
                    markers=mk,
                )
            )
        except InputError as exc:
            raise FileFormatError(f"{source}: {exc}") from None
    try:
        return Corpus(utts, name=str(ds.attrs.get("name", Path(str(source)).stem)))
    except InputError as exc:
        raise FileFormatError(f"{source}: {exc}") from None
