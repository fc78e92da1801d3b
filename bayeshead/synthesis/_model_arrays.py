"""The fitted synthesizer as plain data: (JSON metadata, arrays) and back.

What :meth:`HeadMotionSynthesizer.to_arrays` and ``from_arrays`` do, kept
out of :mod:`bayeshead.synthesis.synthesizer` so that module stays about
the method. The folder format itself (``model.json`` + ``arrays.npz``,
versions, checksums) is :mod:`bayeshead.models.store`.
"""
from __future__ import annotations

import numpy as np

from bayeshead._errors import FileFormatError, InputError
from bayeshead.data.corpus import MOTION_RATE, PROSODY_FEATURES, PROSODY_RATE
from bayeshead.data.emotions import normalize_emotion
from bayeshead.features.normalize import ProsodyStats
from bayeshead.models.bigram import BigramModel
from bayeshead.models.cluster_hmm import ClusterHMMSet
from bayeshead.models.pose_map import MonotonePoseMap
from bayeshead.models.pose_regression import PoseRegression, shrink_factors
from bayeshead.synthesis._options import METHODS


def model_to_arrays(self) -> tuple[dict, dict[str, np.ndarray]]:
    """(JSON-ready metadata, plain arrays) describing the fitted synthesizer ``self``."""
    self._check_fitted()
    speakers = sorted(self.speaker_stats_)
    arrays = {"codebook_means": self.means_, "codebook_covariances": self.covariances_}
    arrays.update({f"hmm_{k}": v for k, v in self.hmms_.to_arrays().items()})
    arrays.update({f"bigram_{k}": v for k, v in self.bigram_.to_arrays().items()})
    arrays["speaker_mean"] = np.stack([self.speaker_stats_[s].mean for s in speakers])
    arrays["speaker_std"] = np.stack([self.speaker_stats_[s].std for s in speakers])
    arrays["speaker_n_frames"] = np.array([self.speaker_stats_[s].n_frames for s in speakers], dtype=np.int64)
    if getattr(self, "train_summary_", None) is not None:
        arrays["train_summary"] = np.asarray(self.train_summary_, dtype=np.float64)
    # raw prosody statistics per emotion (the live stream's start), in the order of meta["emotions"]
    if self.emotion_stats_:
        arrays["emotion_mean"] = np.stack([self.emotion_stats_[e].mean for e in self.emotions_])
        arrays["emotion_std"] = np.stack([self.emotion_stats_[e].std for e in self.emotions_])
        arrays["emotion_n_frames"] = np.array([self.emotion_stats_[e].n_frames for e in self.emotions_], dtype=np.int64)
    # per emotion, in the order of meta["emotions"]; NaN: not recorded
    arrays["insertion"] = np.array([self.insertion_[e] for e in self.emotions_], dtype=np.float64)
    for name in ("segment_rate", "decoded_segment_rate"):
        rates = getattr(self, name + "_")
        arrays[name] = np.array([rates.get(e, np.nan) for e in self.emotions_], dtype=np.float64)
    if self.method == "regression":
        arrays.update({f"pose_{k}": v for k, v in self.pose_regression_.to_arrays().items()})
    if getattr(self, "pose_map_", None) is not None:
        arrays.update({f"posemap_{k}": v for k, v in self.pose_map_.to_arrays().items()})
    meta = {
        "model": "HeadMotionSynthesizer",
        "settings": self._settings(),
        "emotions": list(self.emotions_),
        "speakers": speakers,
        "train_ids": list(self.train_ids_),
        "prosody_features": list(PROSODY_FEATURES),
        "rates_hz": {"motion": MOTION_RATE, "prosody": PROSODY_RATE},
    }
    return meta, arrays


def model_from_arrays(cls, meta: dict, arrays: dict):
    """Rebuild a fitted ``cls`` (a :class:`HeadMotionSynthesizer`) from :func:`model_to_arrays` output.

    A model folder of format version 1 (written before the methods
    existed) has no ``method`` setting: it is the paper's method, without
    insertion term, and loads as ``method="paper"``.
    """
    if meta.get("model") != "HeadMotionSynthesizer":
        raise FileFormatError(f"model.json: not a HeadMotionSynthesizer (model={meta.get('model')!r})")
    legacy = meta.get("format_version") == 1
    settings = meta.get("settings")
    if not isinstance(settings, dict):
        raise FileFormatError(f"model.json: settings must be a JSON object, got {type(settings).__name__}")
    settings = dict(settings)
    if legacy:
        settings.setdefault("method", "paper")
    elif "method" not in settings:
        raise FileFormatError(f"model.json: settings.method is missing (expected one of {', '.join(METHODS)})")
    settings.setdefault("cluster_shrink", 1.0)  # folders written before the setting were fitted without shrinkage
    # ... and before these: cluster corrections on the whole window, no prominence features
    settings.setdefault("cluster_window", settings.get("window", 15))
    settings.setdefault("prominence", [])
    settings.setdefault("lateral_side", False)  # ... and before this one: no lateral side
    settings.setdefault("monotone", [])  # ... and before this one: no monotone map
    try:
        self = cls(**settings)
        self.means_ = np.asarray(arrays["codebook_means"], dtype=np.float64)
        self.covariances_ = np.asarray(arrays["codebook_covariances"], dtype=np.float64)
        self.hmms_ = ClusterHMMSet.from_arrays({k[4:]: v for k, v in arrays.items() if k.startswith("hmm_")})
        self.bigram_ = BigramModel.from_arrays({k[7:]: v for k, v in arrays.items() if k.startswith("bigram_")})
        speakers = list(meta["speakers"])
        self.speaker_stats_ = {
            s: ProsodyStats(arrays["speaker_mean"][i], arrays["speaker_std"][i], int(arrays["speaker_n_frames"][i]))
            for i, s in enumerate(speakers)
        }
        self.emotions_ = tuple(normalize_emotion(e) for e in meta["emotions"])
        self.train_ids_ = tuple(str(x) for x in meta["train_ids"])
        self.train_summary_ = None  # absent from folders written before it was stored: nothing to check against
        if "train_summary" in arrays:
            ts = np.asarray(arrays["train_summary"], dtype=np.float64)
            if ts.shape != (len(self.train_ids_), 4) or not np.all(np.isfinite(ts)):
                raise ValueError(f"train_summary has shape {ts.shape}, expected ({len(self.train_ids_)}, 4), finite")
            self.train_summary_ = ts
        # absent from folders written before they were stored (the live stream then starts from the speakers' stats)
        self.emotion_stats_ = {}
        if "emotion_mean" in arrays:
            em, es, en = arrays["emotion_mean"], arrays["emotion_std"], arrays["emotion_n_frames"]
            if np.shape(em) != (len(self.emotions_), len(PROSODY_FEATURES)) or np.shape(es) != np.shape(em) or (
                np.shape(en) != (len(self.emotions_),)
            ):
                raise ValueError(f"emotion statistics have shapes {np.shape(em)}, {np.shape(es)}, {np.shape(en)}")
            self.emotion_stats_ = {
                e: ProsodyStats(np.asarray(em[i], dtype=np.float64), np.asarray(es[i], dtype=np.float64), int(en[i]))
                for i, e in enumerate(self.emotions_)
            }
        n_e = len(self.emotions_)
        per_emotion = {}
        for name in ("insertion", "segment_rate", "decoded_segment_rate"):
            if legacy and name not in arrays:
                per_emotion[name] = np.zeros(n_e) if name == "insertion" else np.full(n_e, np.nan)
                continue
            values = np.asarray(arrays[name], dtype=np.float64)
            if values.shape != (n_e,):
                raise ValueError(f"{name} has shape {values.shape}, expected one value per emotion ({n_e},)")
            per_emotion[name] = values
        if not np.all(np.isfinite(per_emotion["insertion"])):
            raise ValueError("insertion must be finite")
        self.insertion_ = {e: float(v) for e, v in zip(self.emotions_, per_emotion["insertion"])}
        for name in ("segment_rate", "decoded_segment_rate"):
            setattr(self, name + "_", {e: float(v) for e, v in zip(self.emotions_, per_emotion[name]) if np.isfinite(v)})
    except (KeyError, TypeError, ValueError, IndexError) as exc:
        raise FileFormatError(f"model: incomplete or inconsistent parameters ({type(exc).__name__}: {exc})") from None
    k = self.means_.shape[0] if self.means_.ndim == 2 else -1
    if self.means_.shape != (k, 3) or self.covariances_.shape != (k, 3, 3) or k != self.n_clusters:
        raise FileFormatError(f"model: codebook shapes {self.means_.shape}, {self.covariances_.shape} do not match K={self.n_clusters}")
    # the settings must describe the arrays: a hand-edited model.json fails here, not in a later synth
    s = np.shape(self.hmms_.log_start_)[-1]
    if self.n_states != s or isinstance(self.n_states, bool):
        raise FileFormatError(f"model.json: settings.n_states is {self.n_states!r}, the HMM arrays have {s} states")
    try:
        self._check_options()
        for name in ("grammar_scale", "pseudo_count"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not np.isfinite(value) or value < 0:
                raise InputError(f"{name}: expected a finite number >= 0, got {value!r}")
    except InputError as exc:
        raise FileFormatError(f"model.json: settings.{exc}") from None
    self.key_step_ = self._method_key_step()
    if self.method == "regression":
        reg = PoseRegression.from_arrays({k[5:]: v for k, v in arrays.items() if k.startswith("pose_")})
        wanted = (self.window, float(self.lam_global), float(self.lam_cluster), self.min_cluster_frames,
                  shrink_factors(self._method_cluster_shrink()), self._method_cluster_window(), self.emotions_, self.n_clusters,
                  len(PROSODY_FEATURES) + 2 * len(self._method_prominence()), self._method_lateral_side())
        found = (reg.half_width, reg.lam_global, reg.lam_cluster, reg.min_frames, shrink_factors(reg.cluster_shrink),
                 reg._cluster_width(), reg.emotions_, reg.n_clusters_, reg.n_features_, bool(reg.lateral_side))
        if wanted != found:
            raise FileFormatError(
                "model.json: settings (window, lam_global, lam_cluster, min_cluster_frames, cluster_shrink, cluster_window, "
                f"emotions, n_clusters, features, lateral_side) {wanted} do not describe the pose regression arrays {found}"
            )
        self.pose_regression_ = reg
    self.pose_map_ = None
    angles = self._method_monotone()
    if angles:
        pose_map = MonotonePoseMap.from_arrays({k[8:]: v for k, v in arrays.items() if k.startswith("posemap_")})
        if pose_map.angles != angles or pose_map.emotions_ != self.emotions_:
            raise FileFormatError(
                f"model.json: settings.monotone {list(settings['monotone'])} and the emotions {list(self.emotions_)} do not "
                f"describe the monotone map's arrays (angles {list(pose_map.angles)}, emotions {list(pose_map.emotions_)})"
            )
        self.pose_map_ = pose_map
    elif self.method == "regression" and any(k.startswith("posemap_") for k in arrays):
        raise FileFormatError("model.json: settings.monotone is empty, but the arrays hold a monotone map")
    self._composites = {}
    return self
